"""High-precision replay of a float64 event path.

Contract
--------
:func:`replay` re-runs the *event sequence* of a float64 run of
:func:`pwl.path.runner.run` in mpmath arithmetic (``dps`` decimal digits, 50 by
default) for small packings (up to about 10 disks: the matrices are dense
``mpmath.matrix`` objects):

* the constant data (``c``, ``Kn``, ``Kt``, ``mu``, ``dn0``, ``dt0``, the box)
  are those of :func:`pwl.system.model.build_model`, converted *exactly*
  (``mpmath.mpf(float)`` is exact);
* for every piece it takes the statuses the float64 run chose (from the
  run's progress states, :func:`float_run`; or rebuilt from the ``status``
  column of the event rows), assembles ``H = c K S c^T`` densely (sticking:
  ``Kn cn cn^T + Kt ct ct^T``; sliding: ``Kn cn cn^T - s mu Kn ct cn^T``;
  ``pin_stiffness`` on the pinned dofs of :meth:`pwl.system.model.Model.structure`,
  and on a rotation whose frictional contacts all slide, as
  :mod:`pwl.validation.reference` does) and solves ``H v = dir gdot`` by LU at ``dps``
  digits; dynamic rattlers are carried by their closed contacts (cluster
  by cluster, the minimum-norm translations that shut the carried gaps), as
  :meth:`pwl.path.rates.RateSolver.carry` does;
* it computes, in high precision, the step to the next status change with
  the table of :mod:`pwl.path.events` (``Fs+ = 0``, ``Fs- = 0``, ``Fn = 0``, gap
  ``= 0``, the turning point), advances ``u``, ``Dt`` and the load exactly,
  and applies the float run's next statuses the way the solver does
  (springs of opened/closed contacts reset, sliders snapped onto the cone,
  contacts whose friction root was hit snapped onto the cone).

It checks, per event,

(a) that the earliest root is the one the float run logged: every
    ``crossing`` row of the event (and its ``reversal`` row) is a candidate
    whose high-precision root lies within ``tie`` (relative to the load
    range) of the earliest one;
(b) that the event loads agree: ``|load_mp - load_float|`` relative to
    ``|load|`` (events with ``|load| >= 1e-3`` of the load range) and to the
    load range (all events);
(c) that the statuses chosen are consistent in high precision: ``Vs >= 0``
    on every sliding contact, ``dFs >= 0`` on every critical sticking
    contact (``Fs`` below ``Tolerances.critical`` times the force scale
    and ``Tolerances.cone`` times ``mu Fn``),
    ``dFn >= 0`` on every critical closed contact, ``vn >= 0`` on every
    open contact with a (near-)zero gap, and ``Fn >= 0``, ``Fs >= 0``,
    gap ``>= 0`` at the event (each relative to its scale).  The worst
    normalised value is reported; a value below ``-consistency`` is a
    violation.

Runs with an ``instability`` (a relaxation jump) or a ``failure`` are not
replayed (:class:`ReplayError`), nor strain-controlled runs.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import mpmath
import numpy as np

from pwl.path.rates import clusters
from pwl.system.contacts import Status
from pwl.system.model import Model, build_model
from pwl.system.packing import Packing
from pwl.system.protocol import Protocol
from pwl.tolerances import DEFAULT, REPLAY_CONSISTENCY, REPLAY_TIE, Tolerances

if TYPE_CHECKING:
    from pwl.path.runner import RunResult
    from pwl.path.solver import RunOptions, State

__all__ = ["ReplayError", "FloatState", "EventCheck", "ReplayReport", "float_run",
           "states_from_events", "replay", "MAX_DISKS"]

MAX_DISKS = 12
_KINDS = ("slip_plus", "slip_minus", "open", "close")
#: What makes an event: ``("turning",)`` or ``(contact, kind)``.
_Trigger = tuple[str] | tuple[int, str]


class ReplayError(ValueError):
    """The run cannot be replayed (too large, an instability, a failure, strain control)."""


@dataclass(frozen=True)
class FloatState:
    """What the replay needs of the float64 state after one event."""

    dsig: float
    segment: int
    status: np.ndarray
    sgn: np.ndarray
    finished: bool
    n_events: int
    gamma: float = float("nan")


@dataclass
class EventCheck:
    """The comparison at one event."""

    event: int
    load_float: float
    load_mp: float
    rel_load: float          # |dload| / |load| (nan where |load| < 1e-3 range)
    range_load: float        # |dload| / load range
    logged: tuple            # (contact, kind) of the crossing rows, ("turning",) for a reversal
    earliest: tuple          # high-precision argmin (contact, kind) or ("turning",)
    near: tuple              # candidates within the tie of the earliest root
    same_trigger: bool | None  # None: nothing logged to compare with
    gamma_diff: float = float("nan")
    consistency: float = float("inf")  # worst normalised rate condition of the next piece
    worst: str = ""
    admissibility: float = float("inf")  # worst normalised Fn, Fs, gap at the event
    worst_value: str = ""


@dataclass
class ReplayReport:
    """Result of :func:`replay`."""

    checks: list = field(default_factory=list)
    dps: int = 50

    @property
    def max_rel_load(self) -> float:
        v = [c.rel_load for c in self.checks if np.isfinite(c.rel_load)]
        return float(max(v)) if v else 0.0

    @property
    def max_range_load(self) -> float:
        return float(max((c.range_load for c in self.checks), default=0.0))

    @property
    def trigger_mismatches(self) -> list:
        return [c for c in self.checks if c.same_trigger is False]

    @property
    def min_consistency(self) -> float:
        return float(min((c.consistency for c in self.checks), default=np.inf))

    @property
    def min_admissibility(self) -> float:
        return float(min((c.admissibility for c in self.checks), default=np.inf))

    @property
    def max_gamma_diff(self) -> float:
        v = [c.gamma_diff for c in self.checks if np.isfinite(c.gamma_diff)]
        return float(max(v)) if v else 0.0

    def ok(self, load_tol: float = REPLAY_TIE, consistency: float = REPLAY_CONSISTENCY) -> bool:
        return (not self.trigger_mismatches and self.max_rel_load <= load_tol
                and self.max_range_load <= load_tol and self.min_consistency >= -consistency
                and self.min_admissibility >= -consistency)

    def summary(self) -> str:
        w = min(self.checks, key=lambda c: c.consistency) if self.checks else None
        wv = min(self.checks, key=lambda c: c.admissibility) if self.checks else None
        return (f"{len(self.checks)} events replayed at {self.dps} digits: max relative load "
                f"difference {self.max_rel_load:.3g} (range-relative {self.max_range_load:.3g}), "
                f"max gamma difference {self.max_gamma_diff:.3g}, "
                f"{len(self.trigger_mismatches)} trigger mismatches, worst rate condition "
                f"{self.min_consistency:.3g}" + (f" ({w.worst}, event {w.event})" if w and w.worst else "")
                + f", worst admissibility {self.min_admissibility:.3g}"
                + (f" ({wv.worst_value}, event {wv.event})" if wv and wv.worst_value else ""))


def float_run(packing: Packing, protocol: Protocol,
              options: RunOptions | None = None) -> tuple[RunResult, list[FloatState]]:
    """The float64 run with the state after every event: ``(result, states)``."""
    from pwl.path.observables import gamma
    from pwl.path.runner import run
    states: list[FloatState] = []
    model = build_model(packing)

    def cb(s: State) -> None:
        states.append(FloatState(dsig=float(s.dsig), segment=int(s.segment), status=s.status.copy(),
                                 sgn=s.sgn.copy(), finished=bool(s.finished), n_events=int(s.n_events),
                                 gamma=float(gamma(model, s.u))))
    result = run(packing, protocol, options=options, progress=cb)
    return result, states


def states_from_events(packing: Packing, protocol: Protocol, events: Iterable[Mapping[str, Any]]) -> list[FloatState]:
    """Statuses after every event rebuilt from the event rows' ``status``/``sgn_dt`` columns.

    Only events that logged a row are seen (an event whose consistency step
    changed nothing writes no row), and the last state is the end of the
    protocol.  Prefer :func:`float_run`'s states.
    """
    model = build_model(packing)
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    sgn = np.where(model.dt0 < 0, -1.0, 1.0)
    names = {"open": Status.OPEN, "stick": Status.STICK, "slip": Status.SLIP}
    groups: dict = {}
    for e in events:
        groups.setdefault(int(e["event"]), []).append(e)
    out, segment = [], 0
    for k in sorted(groups):
        rows = groups[k]
        status, sgn = status.copy(), sgn.copy()
        for e in rows:
            if e["kind"] == "reversal":
                segment += 1
            a = int(e["contact"])
            if a >= 0 and e["status"] != "":
                status[a] = names[str(e["status"])]
                if status[a] == Status.SLIP:
                    sgn[a] = float(e["sgn_dt"])
        out.append(FloatState(dsig=float(rows[0]["load"]), segment=segment, status=status, sgn=sgn,
                              finished=False, n_events=k + 1, gamma=float(rows[0]["gamma"])))
    out.append(FloatState(dsig=float(protocol.points[-1]), segment=protocol.n_segments, status=status,
                          sgn=sgn, finished=True, n_events=len(out)))
    return out


class _Mp:
    """The model's constant data in mpmath numbers (exact conversions of the float64 data)."""

    def __init__(self, model: Model):
        mpf = mpmath.mpf
        self.model = model
        self.n = model.dofs.n_dof
        self.m = model.n_contacts

        def cols(A):
            A = A.tocsc()
            return [[(int(r), mpf(float(v))) for r, v in
                     zip(A.indices[A.indptr[a]:A.indptr[a + 1]], A.data[A.indptr[a]:A.indptr[a + 1]])]
                    for a in range(A.shape[1])]
        self.cn, self.ct = cols(model.cn), cols(model.ct)
        self.kn = [mpf(float(x)) for x in model.kn]
        self.kt = [mpf(float(x)) for x in model.kt]
        self.mu = [mpf(float(x)) for x in model.mu]
        self.dn0 = [mpf(float(x)) for x in model.dn0]
        self.dt0 = [mpf(float(x)) for x in model.dt0]
        self.gdot = [mpf(float(x)) for x in model.gdot]
        self.pin = mpf(float(model.pin_stiffness))
        self.fr = [bool(x) for x in model.frictional]

    @staticmethod
    def dot(col, x):
        return mpmath.fsum(v * x[r] for r, v in col)

    def rates(self, status, sgn, direction):
        """v, vn, vt, ddt of the piece (lists of mpf)."""
        mdl, n = self.model, self.n
        closed = status != Status.OPEN
        effective, pinned, rattler = mdl.structure(closed)
        H = mpmath.zeros(n, n)
        held = np.zeros(n, dtype=bool)
        for a in np.flatnonzero(effective):
            cn, ct = self.cn[a], self.ct[a]
            for r, x in cn:
                for c, y in cn:
                    H[r, c] += self.kn[a] * x * y
            if status[a] == Status.SLIP:
                f = mpmath.mpf(float(sgn[a])) * self.mu[a] * self.kn[a]
                for r, x in ct:
                    for c, y in cn:
                        H[r, c] -= f * x * y
            elif self.kt[a] != 0:
                for r, x in ct:
                    for c, y in ct:
                        H[r, c] += self.kt[a] * x * y
                for d in mdl.rotation_dof[a]:
                    if d >= 0:
                        held[d] = True
        pins = set(int(d) for d in pinned)
        for d in (mdl.dofs.disk_dof[mdl.dofs.disk_dof >= 0] + 2):
            if not held[d]:
                pins.add(int(d))  # no sticking frictional contact: the rotation rate is free
        for dof in pins:
            H[dof, dof] += self.pin
        rhs = mpmath.matrix([direction * g for g in self.gdot])
        v = mpmath.lu_solve(H, rhs)
        v = [v[k] for k in range(n)]
        carried = closed & ~effective
        if carried.any():
            v = self._carry(v, carried, rattler)
        vn = [self.dot(self.cn[a], v) for a in range(self.m)]
        vt = [self.dot(self.ct[a], v) for a in range(self.m)]
        ddt = []
        for c in range(self.m):
            if not self.fr[c] or status[c] == Status.OPEN or carried[c]:
                ddt.append(mpmath.mpf(0))
            elif status[c] == Status.SLIP:
                ddt.append(-self.mu[c] * self.kn[c] / self.kt[c] * mpmath.mpf(float(sgn[c])) * vn[c])
            else:
                ddt.append(vt[c])
        return v, vn, vt, ddt

    def _carry(self, v, carried, rattler):
        """Carry the rattlers, cluster by cluster: the minimum-norm translations
        that shut the cluster's carried gaps, ``w = B^T (B B^T)^-1 r`` (least
        squares by the normal equations if it has more gaps than translations)."""
        p, dofs = self.model.packing, self.model.dofs
        v = list(v)
        i, j = p.contacts_i, p.contacts_j
        jj = np.maximum(j, 0)
        on_i, on_j = carried & rattler[i], carried & (j >= 0) & rattler[jj]
        label = clusters(p.n_disks, i[on_i & on_j], jj[on_i & on_j])
        for cluster in np.unique(label[np.flatnonzero(rattler)]):
            cols = np.flatnonzero((on_i & (label[i] == cluster)) | (on_j & (label[jj] == cluster)))
            if cols.size == 0:
                continue
            d = [int(dofs.disk_dof[disk]) + k for disk in np.flatnonzero(rattler & (label == cluster))
                 for k in (0, 1)]
            B = mpmath.matrix([[dict(self.cn[a]).get(c, mpmath.mpf(0)) for c in d] for a in cols])
            r = mpmath.matrix([-self.dot(self.cn[a], v) for a in cols])
            if len(cols) <= len(d):
                x = B.T * mpmath.lu_solve(B * B.T, r)
            else:
                x = mpmath.lu_solve(B.T * B, B.T * r)
            for k, c in enumerate(d):
                v[c] += x[k]
        return v


def _mean_abs(xs):
    xs = list(xs)
    return mpmath.fsum(abs(x) for x in xs) / len(xs) if xs else mpmath.mpf(0)


def replay(packing: Packing, protocol: Protocol, events: Sequence[Mapping[str, Any]], *,
           states: Sequence[FloatState] | None = None, dps: int = 50,
           tolerances: Tolerances = DEFAULT, tie: float = REPLAY_TIE) -> ReplayReport:
    """Replay the float64 event path at ``dps`` digits and compare (see the module docstring).

    Parameters
    ----------
    packing, protocol
        Those of the float64 run (stress control).
    events : list of dict
        The run's event rows (``result.events`` or events.csv read back).
    states : list of FloatState, optional
        The float states after every event (:func:`float_run`); rebuilt from
        ``events`` when missing (:func:`states_from_events`).
    dps : int
        Decimal digits of the replay.
    tie : float
        Candidates within ``tie`` times the load range of the earliest root
        count as tied with it for check (a).

    Raises
    ------
    ReplayError
        More than :data:`MAX_DISKS` disks, an instability/failure in the log.
    """
    if packing.n_disks > MAX_DISKS:
        raise ReplayError(f"{packing.n_disks} disks: the dense high-precision replay is for at most "
                          f"{MAX_DISKS} disks")
    bad = [e["kind"] for e in events if e["kind"] in ("instability", "failure")]
    if bad:
        raise ReplayError(f"the run has a {bad[0]} event: not replayable")
    model = build_model(packing)
    if states is None:
        states = states_from_events(packing, protocol, events)
    rows: dict = {}
    for e in events:
        rows.setdefault(int(e["event"]), []).append(e)
    report = ReplayReport(dps=dps)
    with mpmath.workdps(dps):
        _replay(model, protocol, rows, states, tolerances, tie, report)
    return report


def _logged(rows: Iterable[Mapping[str, Any]]) -> tuple[_Trigger, ...]:
    out: list[_Trigger] = []
    for e in rows:
        if e["kind"] == "reversal":
            out.append(("turning",))
        elif e["cause"] == "crossing":
            a = int(e["contact"])
            if e["kind"] == "stick_to_slip":
                out.append((a, "slip_plus" if float(e["sgn_dt"]) > 0 else "slip_minus"))
            elif e["kind"] in ("open", "close"):
                out.append((a, e["kind"]))
    return tuple(out)


def _replay(model, protocol, rows, states, tol, tie, report):
    mp, mpf = _Mp(model), mpmath.mpf
    M = mp.m
    p0 = mpf(float(model.pressure))
    pts = [mpf(float(x)) for x in protocol.points]
    load_range = max(abs(x) for x in pts) or p0
    fscale0 = mpf(float(model.force_scale))
    lscale = mpf(float(model.length_scale))
    rate_tol = mpf(tol.rate)
    crit = mpf(tol.critical)
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    sgn = np.where(model.dt0 < 0, -1.0, 1.0)
    u = [mpf(0)] * mp.n
    dt = [mp.dt0[a] if status[a] != Status.OPEN else mpf(0) for a in range(M)]
    load, segment = pts[0], 0
    direction = 1 if pts[1] > pts[0] else -1
    v, vn, vt, ddt = mp.rates(status, sgn, direction)
    for k, fs in enumerate(states):
        # forces and candidate roots of the piece
        closed = status != Status.OPEN
        dn = [mp.dn0[a] + mp.dot(mp.cn[a], u) for a in range(M)]
        fn = [-mp.kn[a] * dn[a] if closed[a] else mpf(0) for a in range(M)]
        ft = [-mp.kt[a] * dt[a] if closed[a] else mpf(0) for a in range(M)]
        dfn = [-mp.kn[a] * vn[a] if closed[a] else mpf(0) for a in range(M)]
        dft = [-mp.kt[a] * ddt[a] if closed[a] else mpf(0) for a in range(M)]
        fsc = rate_tol * max(_mean_abs(dfn[a] for a in range(M) if closed[a]), mpf("1e-300"))
        gsc = rate_tol * max(_mean_abs(vn), mpf("1e-300"))
        cands = []  # (step, contact, kind)

        def root(val, rate, floor, a, kind):
            if rate < -floor:
                cands.append((max(val, mpf(0)) / -rate, a, kind))
        for a in range(M):
            if closed[a]:
                if status[a] == Status.STICK and mp.fr[a]:
                    root(mp.mu[a] * fn[a] + ft[a], mp.mu[a] * dfn[a] + dft[a], fsc, a, "slip_plus")
                    root(mp.mu[a] * fn[a] - ft[a], mp.mu[a] * dfn[a] - dft[a], fsc, a, "slip_minus")
                root(fn[a], dfn[a], fsc, a, "open")
            else:
                root(dn[a], vn[a], gsc, a, "close")
        target = pts[segment + 1]
        remaining = abs(target - load)
        best = min([remaining] + [c[0] for c in cands])
        near_tol = mpf(tie) * load_range
        snap_tol = mpf(tol.event_tie) * p0
        near: list[_Trigger] = [(c[1], c[2]) for c in cands if c[0] <= best + near_tol]
        if remaining <= best + near_tol:
            near.append(("turning",))
        earliest = ("turning",) if remaining == best else min(
            ((c[1], c[2]) for c in cands if c[0] == best), default=("turning",))
        turning = remaining <= best + snap_tol
        # advance along the piece
        u = [u[i] + best * v[i] for i in range(mp.n)]
        dt = [dt[a] + best * ddt[a] for a in range(M)]
        load = target if turning else load + direction * best
        dn = [mp.dn0[a] + mp.dot(mp.cn[a], u) for a in range(M)]
        for c in cands:  # contacts whose friction root was hit: onto the cone
            if c[0] <= best + snap_tol and c[2] in ("slip_plus", "slip_minus"):
                s = 1 if c[2] == "slip_plus" else -1
                dt[c[1]] = s * mp.mu[c[1]] * (-mp.kn[c[1]] * dn[c[1]]) / mp.kt[c[1]]
        logged = _logged(rows.get(fs.n_events - 1, [])) if not fs.finished else (("turning",),)
        same = None
        if logged:
            same = all(x in near for x in logged)
        lf = fs.dsig
        dl = abs(load - mpf(lf))
        rel = float(dl / abs(load)) if abs(load) >= mpf("1e-3") * load_range else float("nan")
        gmp = u[model.dofs.right] / mpf(float(model.lx0)) - u[model.dofs.top] / mpf(float(model.ly0))
        chk = EventCheck(event=fs.n_events - (0 if fs.finished else 1), load_float=lf, load_mp=float(load),
                         rel_load=rel, range_load=float(dl / load_range), logged=logged, earliest=earliest,
                         near=tuple(near), same_trigger=same,
                         gamma_diff=float(abs(gmp - mpf(fs.gamma))) if np.isfinite(fs.gamma) else float("nan"))
        report.checks.append(chk)
        if turning:
            segment += 1
        if fs.finished or segment >= protocol.n_segments:
            break
        # the float run's statuses for the next piece, applied as the solver does
        new_status, new_sgn = fs.status.astype(np.int8), np.asarray(fs.sgn, dtype=float)
        for a in range(M):
            if (status[a] == Status.OPEN) != (new_status[a] == Status.OPEN):
                dt[a] = mpf(0)
            if new_status[a] == Status.SLIP:
                dt[a] = mpf(float(new_sgn[a])) * mp.mu[a] * (-mp.kn[a] * dn[a]) / mp.kt[a]
        status, sgn = new_status, new_sgn
        direction = 1 if pts[segment + 1] > pts[segment] else -1
        v, vn, vt, ddt = mp.rates(status, sgn, direction)
        (chk.consistency, chk.worst), (chk.admissibility, chk.worst_value) = _consistency(
            mp, status, sgn, dn, dt, vn, vt, ddt, fscale0, lscale, crit, mpf(tol.cone))


def _consistency(mp, status, sgn, dn, dt, vn, vt, ddt, fscale, lscale, crit, cone):
    """Worst normalised rate condition and worst normalised value (Fn, Fs, gap) of a piece.

    Both are >= 0 (up to round-off) when the statuses are consistent.
    """
    mpf, M = mpmath.mpf, mp.m
    closed = status != Status.OPEN
    fn = [-mp.kn[a] * dn[a] for a in range(M)]
    ft = [-mp.kt[a] * dt[a] for a in range(M)]
    dfn = [-mp.kn[a] * vn[a] for a in range(M)]
    dft = [-mp.kt[a] * ddt[a] for a in range(M)]
    rscale = max(_mean_abs(dfn[a] for a in range(M) if closed[a]), mpf("1e-300"))
    vscale = max(_mean_abs(abs(vn[a]) + abs(vt[a]) for a in range(M) if closed[a]), mpf("1e-300"))
    gscale = max(_mean_abs(vn), mpf("1e-300"))
    worst, what = [mpf("inf"), mpf("inf")], ["", ""]

    def see(x, label, which=0):
        if x < worst[which]:
            worst[which], what[which] = x, label
    for a in range(M):
        if closed[a]:
            see(fn[a] / fscale, f"Fn of contact {a}", 1)
            if fn[a] <= crit * fscale:
                see(dfn[a] / rscale, f"dFn of critical contact {a}")
            if mp.fr[a]:
                fsp, fsm = mp.mu[a] * fn[a] + ft[a], mp.mu[a] * fn[a] - ft[a]
                see(min(fsp, fsm) / fscale, f"Fs of contact {a}", 1)
                if status[a] == Status.SLIP:
                    s = mpf(float(sgn[a]))
                    vs = mp.mu[a] * mp.kn[a] / mp.kt[a] * vn[a] + s * vt[a]
                    see(vs / vscale, f"Vs of sliding contact {a}")
                elif status[a] == Status.STICK:
                    if fsp <= crit * fscale and fsp <= cone * mp.mu[a] * fn[a]:
                        see((mp.mu[a] * dfn[a] + dft[a]) / rscale, f"dFs+ of critical sticking contact {a}")
                    if fsm <= crit * fscale and fsm <= cone * mp.mu[a] * fn[a]:
                        see((mp.mu[a] * dfn[a] - dft[a]) / rscale, f"dFs- of critical sticking contact {a}")
        else:
            see(dn[a] / lscale, f"gap of contact {a}", 1)
            if dn[a] <= crit * lscale:
                see(vn[a] / gscale, f"vn of closing-critical open contact {a}")
    return (float(worst[0]), what[0]), (float(worst[1]), what[1])
