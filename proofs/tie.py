"""Tie the proved formulas of :mod:`proofs.eq28_30` to the numbers a solver run logs.

This module is numeric (numpy floats), not a derivation: it evaluates the
*proved* closed forms (the lambdified ``eq30_numeric``, ``exact_dk_numeric``,
``exact_dk_gamma_numeric``, ``exact_dk_macro_numeric``) on quantities it
recomputes independently from the solver's own matrices, and compares them
with the values the solver logged for every ``stick_to_slip`` event.

Inputs
------
A run's event rows (``result.events``, columns of ``pwl.io.runlog.EVENT_COLUMNS``)
and the solver states passed to ``progress`` (:func:`record_run` collects
both).  The state *before* event ``e`` is the one with ``n_events == e``
(``pwl.path.solver.initial_state`` for ``e = 0``: statuses do not change inside a
piece and the rates depend on the statuses and the loading direction only),
the state *after* it has ``n_events == e + 1``.

What is recomputed (dense, from ``pwl.system.model`` and ``pwl.system.matrices``)
-------------------------------------------------------------------
``H = c K S c^T`` (Eq. 17) for the pre-event statuses, with the pins of
``Model.structure`` on the diagonal (rattler dofs, free rotations), the way
``tests/_dense.py`` builds it.  Then, per unit load **lambda** (``H v = gdot``,
whatever the loading direction):

* ``Y = Gamma . v = dgamma/dlambda`` with ``Gamma = e_right/Lx0 - e_top/Ly0``,
  and ``V* = c^T v / Y`` (per unit gamma).  ``V*`` does not depend on the
  direction: per travelled load ``tau`` (``H v_tau = dir gdot``, what the
  solver uses) both ``c^T v`` and ``Y`` change sign on unloading.
* (a) Eq. 30: ``eq30_numeric(Kt, Vt*, Vs*, sgnDt)`` with ``sgnDt`` the
  post-event slip sign of the contact (the sign of ``Dt`` on the cone it
  reached, logged as ``sgn_dt``) and ``Vs* = mu Kn/Kt Vn* + sgnDt Vt*``.
* (b) Eq. 28 directly: ``V*^T K (S' - S) V*`` with ``S``, ``S'`` from
  ``pwl.system.matrices.status_matrix``; ``S'`` differs from ``S`` only in the
  flipping contact's block (sticking -> sliding with ``sgnDt``).
* (c) the exact change of ``V*^T K S V*`` (Sherman-Morrison closed form),
  valid when the contact is the event's **only** status change
  (``H' = H - q p^T``): with ``q = sgnDt Kt c_t``,
  ``p = (mu Kn/Kt) c_n + sgnDt c_t``, ``w = H^-1 q``:
  ``exact_dk_numeric(gdot.v, Gamma.v, p.v, gdot.w, Gamma.w, p.w)`` and the
  per-gamma form ``exact_dk_gamma_numeric(k_micro, k, Vs*, ...)``; besides,
  the same change from a direct dense solve with ``S'`` (no closed form), and
  the macroscopic ``k' - k`` from ``exact_dk_macro_numeric`` against the
  logged ``k_after - k_before``.  Events with several changes (or a jump)
  are counted and skipped for (c).

Convention trap (why per unit lambda)
-------------------------------------
``exact_dk_expr`` is *odd* under ``(G, Y, Vs) -> -(G, Y, Vs)`` with
``beta, eta, rho`` fixed: feeding it the solver's per-``tau`` velocities
(``H v = dir gdot``) with the fixed ``gdot`` negates the answer on every
unloading segment.  The docstring of ``proofs.eq28_30`` says "per unit
lambda", and that is what is used here; the per-gamma form
``exact_dk_gamma_numeric`` is direction-free (``k = 1/Y`` per lambda equals
the solver's ``direction / dgamma_tau``).

Tolerances
----------
(a), (b) against the logged ``dk_eq30``: ``1e-12`` relative.  ``H`` of a
100-disk packing has ``cond ~ 1e3``, so two backward-stable solves (the
solver's sparse LU + Woodbury, numpy's dense LU) agree to ``~cond*eps ~
1e-13`` in ``V*``, and Eq. 30 is a product of such numbers.

(c) against the logged ``dk_exact``: ``1e-9`` relative to ``|dk_exact|``.
``dk_exact`` is a *difference* of two ``V*^T K S V*`` values that are up to
``~1e3`` times larger than it, so the expected error is
``cond(H) * eps * max|k_micro| / |dk|``; :attr:`TieRow.bound` is that
estimate per event.  For the 100-disk run it is at most ~5e-11, below the
tolerance on every event (tests/test_proofs_tie.py asserts it), so the
tolerance is justified event by event, not assumed.  The estimate is a worst
case (measured errors are ~1e3 times smaller); in larger packings it can
exceed 1e-9 on events with ``|dk| << k_micro`` (seen: 8.8e-9 at 200 disks).
:func:`verdicts` also checks that every error of (c) is within its event's
estimate.

Round-off zeros: in larger packings a pivot can flip a contact whose ``V*``
is zero in exact arithmetic (seen at 200 disks: a contact of a disk with
only two closed contacts, flipped by a pivot at the same load); the logged
``dk_eq30`` is then ~1e-26, pure round-off, and a relative error means
nothing.  (a) and (b) are therefore measured relative to
``max(|dk_eq30|, 1e-12 * Kt rms(V*)^2)``: for every ordinary event (all 13
of the 100-disk run) the first term is larger by ~1e10, so the comparison
is the plain relative one.

Run ``python -m proofs.tie`` (100 disks, seed 1, one cycle; 3-15 s, most
of it ``pwl.build.prepare``) or ``pwl proofs --tie``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .eq28_30 import eq30_numeric, exact_dk_gamma_numeric, exact_dk_macro_numeric, exact_dk_numeric

__all__ = ["TieRow", "TieReport", "record_run", "states_by_event", "tie_events", "check", "main",
           "RTOL_EQ30", "RTOL_EXACT"]

RTOL_EQ30 = 1e-12
RTOL_EXACT = 1e-9
EPS = float(np.finfo(float).eps)


@dataclass
class TieRow:
    """One stick_to_slip event row, recomputed.

    ``eq30`` (a) and ``dk_s`` (b) are compared with ``logged_eq30``;
    ``exact``, ``exact_gamma`` (c, NaN when skipped) and ``exact_direct`` with
    ``logged_exact``; ``dk_macro`` with ``logged_dk_macro`` (k_after - k_before).
    ``scalars`` holds the per-lambda inputs of (c): G, Y, Vs, beta, eta, rho.
    """

    event: int
    contact: int
    direction: float
    sgn: float
    n_changes: int
    logged_eq30: float
    eq30: float
    dk_s: float
    logged_exact: float
    exact: float = math.nan
    exact_gamma: float = math.nan
    exact_direct: float = math.nan
    dk_macro: float = math.nan
    logged_dk_macro: float = math.nan
    k_micro: float = math.nan
    cond: float = math.nan
    bound: float = math.nan
    v_rel: float = math.nan
    scale: float = 0.0
    carried: bool = False  # the contact was carried by a rattler: not in S before the event
    scalars: dict = field(default_factory=dict)
    skipped: str = ""

    @staticmethod
    def rel(x, ref, floor=0.0):
        den = max(abs(ref), floor)
        return abs(x - ref) / den if den > 0 else abs(x - ref)

    @property
    def err_eq30(self) -> float:
        return self.rel(self.eq30, self.logged_eq30, RTOL_EQ30 * self.scale)

    @property
    def err_dk_s(self) -> float:
        return self.rel(self.dk_s, self.logged_eq30, RTOL_EQ30 * self.scale)

    @property
    def err_exact(self) -> float:
        return self.rel(self.exact, self.logged_exact)

    @property
    def err_exact_gamma(self) -> float:
        return self.rel(self.exact_gamma, self.logged_exact)

    @property
    def err_exact_direct(self) -> float:
        return self.rel(self.exact_direct, self.logged_exact)

    @property
    def err_macro(self) -> float:
        return self.rel(self.dk_macro, self.logged_dk_macro)


@dataclass
class TieReport:
    rows: list
    n_stick_to_slip: int
    n_multi: int  # stick_to_slip rows in events with several status changes (skipped for c)
    n_jump: int  # stick_to_slip rows in events that contain a relaxation jump

    @property
    def single(self):
        return [r for r in self.rows if not r.skipped]


def record_run(packing, protocol, options=None):
    """Run ``pwl.path.runner.run`` recording every state; returns ``(model, result, states)``."""
    from pwl.path.runner import run
    from pwl.system.model import build_model

    states = []
    result = run(packing, protocol, options=options, progress=states.append)
    return build_model(packing), result, states


def states_by_event(model, protocol, states):
    """``{n_events: State}``, with the initial state under 0 (first state kept per count:
    the protocol's end repeats the last count with unchanged statuses)."""
    from pwl.path.solver import initial_state

    out = {0: initial_state(model, protocol)}
    for s in states:
        out.setdefault(s.n_events, s)
    return out


class _Dense:
    """Dense c, K and the pre/post stiffness of the solver's model."""

    def __init__(self, model):
        from pwl.system.matrices import stiffness_diagonal

        m = self.m = model
        self.C = np.zeros((m.dofs.n_dof, 2 * m.n_contacts))
        self.C[:, 0::2] = m.cn.toarray()
        self.C[:, 1::2] = m.ct.toarray()
        self.kdiag = stiffness_diagonal(m.kn, m.kt, m.mu)
        self.Gamma = np.zeros(m.dofs.n_dof)
        self.Gamma[m.dofs.right] = 1.0 / m.lx0
        self.Gamma[m.dofs.top] = -1.0 / m.ly0

    def S(self, status, sgn):
        from pwl.system.matrices import status_matrix

        m = self.m
        return status_matrix(status, sgn, m.mu, m.kn, m.kt).toarray()

    def H(self, S, pins):
        H = self.C @ (self.kdiag[:, None] * S) @ self.C.T
        H[pins, pins] += self.m.pin_stiffness
        return H


def _changes(s0, s1):
    from pwl.system.contacts import Status

    return np.flatnonzero((s0.status != s1.status) |
                          ((s1.status == Status.SLIP) & (s0.sgn != s1.sgn)))


def tie_events(model, protocol, events, states, *, eq30=eq30_numeric):
    """Recompute (a), (b), (c) for every stick_to_slip row of ``events``.

    ``eq30(kt, vt, vs, sgn)`` may be an altered copy (tests).  Raises
    ``AssertionError`` if the states do not fit the log (the contact not
    sticking before / sliding after, or a different slip sign).
    """
    from pwl.path.rates import carry
    from pwl.system.contacts import Status

    d = _Dense(model)
    m = model
    by = states_by_event(model, protocol, states)
    jump_events = {r["event"] for r in events if r["kind"] == "instability" or r.get("cause") == "jump"}
    rows, n_s2s, n_multi, n_jump = [], 0, 0, 0
    for r in events:
        if r["kind"] != "stick_to_slip":
            continue
        n_s2s += 1
        e, a = int(r["event"]), int(r["contact"])
        s0, s1 = by[e], by[e + 1]
        assert s0.status[a] == Status.STICK and s1.status[a] == Status.SLIP, \
            f"event {e}: contact {a} is not sticking before / sliding after in the states"
        sg = float(s1.sgn[a])
        assert sg == float(r["sgn_dt"]), f"event {e}: logged sgn_dt {r['sgn_dt']} != state {sg}"
        direction = protocol.direction(min(s0.segment, protocol.n_segments - 1))
        eff, pins, rattler = m.structure(s0.status != Status.OPEN)
        st0 = np.where(eff, s0.status, Status.OPEN)
        S0 = d.S(st0, s0.sgn)
        H = d.H(S0, pins)
        v = np.linalg.solve(H, m.gdot)  # per unit lambda (H v = gdot), any direction
        v = carry(m, rattler, v, (s0.status != Status.OPEN) & ~eff)  # rattlers move with their pushers
        Y = float(d.Gamma @ v)
        V = d.C.T @ v / Y  # V* per unit gamma
        kt, ratio = m.kt[a], m.mu[a] * m.kn[a] / m.kt[a]
        vn, vt = V[2 * a], V[2 * a + 1]
        vs = ratio * vn + sg * vt
        # (b) S' from the status matrices: only contact a's block changes
        st1, sgn1 = st0.copy(), s0.sgn.copy()
        st1[a], sgn1[a] = Status.SLIP, sg
        S1 = d.S(st1, sgn1)
        # a contact carried by a rattler is not in S before the event (it re-engages
        # sliding): Eq. 28's S' - S is then not its one-block change, so (b) is not defined
        dk_s = float(V @ (d.kdiag[:, None] * (S1 - S0)) @ V)
        changes = _changes(s0, s1)
        closed = st0 != Status.OPEN
        vrms = float(np.sqrt(np.mean(np.concatenate([V[0::2][closed], V[1::2][closed]]) ** 2)))
        vfloor = vrms  # V of a zero-force contact is compared on the scale of the others
        row = TieRow(event=e, contact=a, direction=direction, sgn=sg, n_changes=int(changes.size),
                     logged_eq30=float(r["dk_eq30"]), eq30=float(eq30(kt, vt, vs, sg)), dk_s=dk_s,
                     logged_exact=float(r["dk_exact"]), scale=float(kt * vrms**2),
                     v_rel=max(TieRow.rel(vn, r["vn"], vfloor), TieRow.rel(vt, r["vt"], vfloor),
                               TieRow.rel(vs, r["vs"], vfloor)))
        row.carried = not eff[a]
        rows.append(row)
        if e in jump_events:
            n_jump += 1
            row.skipped = "event contains a relaxation jump"
            continue
        if changes.size != 1:
            n_multi += 1
            row.skipped = f"{changes.size} status changes in the event"
            continue
        # (c) the proved exact change: H' = H - q p^T
        cn, ctc = d.C[:, 2 * a], d.C[:, 2 * a + 1]
        q = sg * kt * ctc
        p = ratio * cn + sg * ctc
        w = np.linalg.solve(H, q)
        sc = dict(G=float(m.gdot @ v), Y=Y, Vs=float(p @ v), beta=float(m.gdot @ w),
                  eta=float(d.Gamma @ w), rho=float(p @ w))
        k_micro = float(V @ (d.kdiag * (S0 @ V)))
        row.scalars = sc
        row.k_micro = k_micro
        row.exact = float(exact_dk_numeric(sc["G"], sc["Y"], sc["Vs"], sc["beta"], sc["eta"], sc["rho"]))
        row.exact_gamma = float(exact_dk_gamma_numeric(k_micro, 1.0 / Y, vs, sc["beta"], sc["eta"],
                                                       sc["rho"]))
        row.dk_macro = float(exact_dk_macro_numeric(sc["Y"], sc["Vs"], sc["eta"], sc["rho"]))
        row.logged_dk_macro = float(r["k_after"]) - float(r["k_before"])
        # the same change from a direct post-event solve (no closed form)
        v1 = np.linalg.solve(d.H(S1, pins), m.gdot)
        V1 = d.C.T @ v1 / float(d.Gamma @ v1)
        k_micro1 = float(V1 @ (d.kdiag * (S1 @ V1)))
        row.exact_direct = k_micro1 - k_micro
        row.cond = float(np.linalg.cond(H))
        row.bound = row.cond * EPS * max(abs(k_micro), abs(k_micro1)) / abs(row.logged_exact)
    return TieReport(rows=rows, n_stick_to_slip=n_s2s, n_multi=n_multi, n_jump=n_jump)


def _max(values):
    values = [x for x in values if not math.isnan(x)]
    return max(values) if values else math.nan


def verdicts(rep: TieReport, *, min_events=10, rtol_eq30=RTOL_EQ30, rtol_exact=RTOL_EXACT):
    """``(label, ok, text)`` verdicts of a report (the proofs' check() format)."""
    rows, single = rep.rows, rep.single
    out = []

    def add(label, errs, tol, what, n):
        worst = _max(errs)
        ok = n > 0 and all(x <= tol for x in errs)
        out.append((label, bool(ok), f"{what}: worst rel. error {worst:.1e} <= {tol:g} "
                                     f"over {n} stick_to_slip events"))

    out.append(("Tie event count", len(single) >= min_events and rep.n_stick_to_slip == len(rows),
                f"{rep.n_stick_to_slip} stick_to_slip events, {len(single)} single-change "
                f"(>= {min_events}), {rep.n_multi} multi-change and {rep.n_jump} with a jump skipped "
                "for the exact formula"))
    add("Tie Eq30 (a) eq30_numeric", [r.err_eq30 for r in rows], rtol_eq30,
        "proved Eq. 30 at the recomputed V* = logged dk_eq30", len(rows))
    in_s = [r for r in rows if not r.carried]
    add("Tie Eq28 (b) V*^T K (S'-S) V*", [r.err_dk_s for r in in_s], rtol_eq30,
        "status matrices S, S' at the recomputed V* = logged dk_eq30 (contacts carried by a "
        f"rattler, {len(rows) - len(in_s)}, are not in S)", len(in_s))
    add("Tie exact (c) exact_dk_numeric", [r.err_exact for r in single], rtol_exact,
        "Sherman-Morrison closed form (per lambda) = logged dk_exact", len(single))
    add("Tie exact (c) exact_dk_gamma_numeric", [r.err_exact_gamma for r in single], rtol_exact,
        "per-gamma closed form = logged dk_exact", len(single))
    add("Tie exact direct post-event solve", [r.err_exact_direct for r in single], rtol_exact,
        "dense solve with S' = logged dk_exact", len(single))
    add("Tie exact macro dk", [r.err_macro for r in single], rtol_exact,
        "exact_dk_macro_numeric = logged k_after - k_before", len(single))
    # the float64 error model of (c): every error within its event's a-priori estimate
    worst = _max([r.bound for r in single])
    within = all(max(r.err_exact, r.err_exact_gamma, r.err_exact_direct) <= r.bound for r in single)
    n_just = sum(r.bound < rtol_exact for r in single)
    out.append(("Tie exact within float64 estimate", bool(single) and within,
                f"every (c) error <= cond(H) eps max|k_micro|/|dk| of its event (largest estimate "
                f"{worst:.1e}; the {rtol_exact:g} tolerance is justified a priori on {n_just} of "
                f"{len(single)} events)"))
    return out


def check(disks=100, seed=1, cycles=1.0, amplitude=0.2, min_events=10):
    """Run the tie on a fresh packing; a list of ``(label, ok, text)``, never raises."""
    try:
        import pwl
        from pwl.system.protocol import sine

        packing = pwl.prepare(disks, seed=seed)
        proto = sine(amplitude * packing.pressure, cycles)
        model, result, states = record_run(packing, proto)
        rep = tie_events(model, proto, result.events, states)
        return verdicts(rep, min_events=min_events)
    except Exception as exc:  # check() never raises
        return [("Tie (run)", False, f"raised {exc!r}")]


def _table(rep: TieReport) -> None:
    print(f"{'event':>5} {'a':>4} {'dir':>3} {'sgn':>3} {'logged dk_eq30':>16} {'(a)':>8} {'(b)':>8} "
          f"{'logged dk_exact':>16} {'(c)':>8} {'(c) gamma':>9} {'direct':>8} {'bound':>8}")
    for r in rep.rows:
        tail = (f"{r.err_exact:8.1e} {r.err_exact_gamma:9.1e} {r.err_exact_direct:8.1e} {r.bound:8.1e}"
                if not r.skipped else f"skipped: {r.skipped}")
        print(f"{r.event:5d} {r.contact:4d} {r.direction:+3.0f} {r.sgn:+3.0f} {r.logged_eq30:16.8e} "
              f"{r.err_eq30:8.1e} {r.err_dk_s:8.1e} {r.logged_exact:16.8e} {tail}")


def main(argv=None) -> int:
    import pwl
    from pwl.system.protocol import sine

    packing = pwl.prepare(100, seed=1)
    proto = sine(0.2 * packing.pressure, 1)
    model, result, states = record_run(packing, proto)
    rep = tie_events(model, proto, result.events, states)
    print("Tie of proofs.eq28_30 to a run: 100 disks (seed 1), one cycle of 0.2 P0 sin(2 pi t)")
    print("columns (a), (b): rel. error vs logged dk_eq30; (c), direct: vs logged dk_exact")
    _table(rep)
    failed = 0
    for label, ok, text in verdicts(rep):
        failed += not ok
        print(f"{'PASS' if ok else 'FAIL'}  tie      {label}: {text}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
