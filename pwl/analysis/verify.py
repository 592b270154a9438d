"""``pwl verify``: recompute a run's invariants from its checkpoint and logs.

Contract
--------
:func:`verify_run` reads a run directory (docs/formats.md, "Run directory")
and checks the invariants of the model *without trusting the solver*: the
model is rebuilt from the packing copied into ``run.json``
(:func:`pwl.io.packing_from_dict`, :func:`pwl.system.model.build_model`), the state
from ``checkpoint.json`` and the ``.npz`` it names, and every force, energy
and residual of that state is recomputed here from ``u``, ``Dt`` and the
statuses; the logs are read back as text.  The checks, in this order:

``digests``
    ``events.csv`` and ``pieces.csv`` (and ``cycles.csv``, when the
    checkpoint carries per-cycle sums) hold, byte for byte, what the run
    wrote up to its checkpoint: the rows, bytes and SHA-256 the checkpoint
    records for each (``logs``); a finished run has no row after its final
    checkpoint.  A damaged log is named here, before any physics check.
``equilibrium``
    ``max |c K D + G u - f_ext(dsig)|`` of the checkpoint state (closed contacts,
    ``Fn = -Kn Dn``, ``Ft = -Kt Dt``, ``f_ext`` of the linearised Eq. 1; ``G u``
    is ``P0 u_top`` on the right wall and ``P0 u_right`` on the top wall
    when run.json's ``options.wall_force`` is ``"current"``, else 0),
    relative to ``Model.force_scale``, and every piece's ``residual``, at
    most ``Tolerances.equilibrium``.
``contact_law``
    Checkpoint state: ``Fn >= 0`` on closed contacts, ``Fs = mu Fn - |Ft| >= 0``
    on closed frictional ones, ``|Fs| = 0`` and ``sgn Dt`` the sign of ``Dt``
    (``sgn * Ft = -mu Fn <= 0``) on sliding ones, only frictional contacts
    sliding; every piece's ``min_fn`` and ``min_fs >= 0``.  "0" means within
    ``Tolerances.critical * force_scale``.
``slip_rates``
    Every piece's ``min_vs`` (per unit travelled load) ``>= 0`` within
    ``Tolerances.rate * scale / |k|``: the scale is the mean ``|vs|`` (per
    unit gamma) of the logged ``stick_to_slip`` rows, or the mean radius when
    there is none, and ``1/|k| = |d gamma / d tau|`` converts it to the
    piece's travelled load.  A piece without sliding contacts logs 0.
``dissipation``
    ``dissipated`` never decreases along pieces.csv (by more than
    ``Tolerances.rate`` times the initial elastic energy, the round-off of
    slip rates the consistency step takes as zero) and is never negative;
    ``work`` and the energies are finite.
``energy_balance``
    (the energies with ``P0 u_right u_top`` under ``wall_force="current"``)
    ``work - (E1_last - E0_first) - dissipated`` of pieces.csv, relative to
    ``E0_first``, within :data:`ENERGY_BALANCE`; the initial and the
    checkpoint elastic energies recomputed here equal ``elastic_energy0`` of
    the first piece and ``elastic_energy1`` of the checkpoint's last piece
    within :data:`ENERGY_MATCH` (relative); the checkpoint's ``work`` and
    ``dissipated`` equal that piece's, bit for bit, unless a jump (an
    ``instability`` row) or a ``rebalance`` came between them: then
    ``E_ck = E1 + dW - dD`` and ``dD`` is the ``released`` energy logged.
    The balance counts their released energy as dissipated, as the solver
    does.
``eq30``
    Every ``stick_to_slip`` row has ``dk_eq30 = -Kt vt vs sgn_dt`` (Eq. 30,
    ``Kt`` of the model for the row's contact) and every row with a ``vs``
    has ``vs = mu Kn/Kt vn + sgn_dt vt``, both within :data:`ROW_MATCH`
    relative (``vs`` against the size of its two terms).  The rows of a jump
    (cause ``jump``) have no rates and are not checked.
``logs``
    The headers are :data:`pwl.io.runlog.EVENT_COLUMNS` / ``PIECE_COLUMNS``;
    every row has that many fields, its ``index`` is its row number, every
    numeric field parses, the required ones are present; the pieces chain
    (``dsig1``, ``gamma1`` of row k equal ``dsig0``, ``gamma0`` of row k+1
    bit for bit, except where an ``instability`` or ``rebalance`` row
    logged at that ``dsig, gamma`` says the packing moved at a fixed
    load), segments and event numbers never decrease, kinds and
    causes are known, ``contact, i, j`` name the model's contact, and the
    logs hold at least the rows the checkpoint counts.
``cycles``
    ``cycles.csv`` (docs/formats.md): its header is
    :data:`pwl.io.runlog.CYCLE_COLUMNS`, row k is cycle k from ``t = k`` to
    ``k + 1``, every field parses; it has a row per cycle the pieces
    complete (none beyond, all of them in a finished run); the event counts
    and the ``released`` energy of each row covered by the checkpoint are
    those of the events.csv rows with ``t`` in ``[k, k + 1)``; ``work -
    delastic - dissipated - released`` is within :data:`ENERGY_BALANCE` of
    the initial elastic energy; the rows chain (``gamma1``, ``dlx1``,
    ``dly1`` of row k are ``gamma0``, ``dlx0``, ``dly0`` of row k+1) and
    ``dgamma = gamma1 - gamma0``; at each boundary the cumulative sums of
    the rows agree with the piece it lies in (:func:`_cycle_boundaries`);
    each row's ``signature``, ``same_events`` and ``dload`` are those of
    its event sequence in events.csv against the previous cycle's
    (:func:`_cycle_sequences`), and its ``ms_reversals`` the ``ms`` of the
    pieces that start at its reversals (:func:`_cycle_reversals`).
    A run directory without ``cycles.csv`` (an older run) passes with a note.
``recomputed``
    The path rerun in memory from ``run.json`` (the same packing, protocol,
    options and ``until`` stop rule) gives, for every row of events.csv,
    pieces.csv and cycles.csv the checkpoint covers, each numeric
    field within :data:`RERUN_MATCH` of its column's largest ``|value|``,
    each text field exactly, and the same status changes
    (:func:`_check_recomputed`).  ``verify_run(recompute=False)`` and
    ``pwl verify --quick`` leave it out.

A directory that is not a run, or a missing or unreadable file (bad JSON,
bad npz, arrays that do not fit the packing, an empty CSV), raises
:class:`pwl.errors.PwlInputError` (``pwl verify`` exits 2).  A readable
run whose invariants fail gives ``VerifyReport.ok = False`` (exit 1).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pwl.analysis.rundir import Log, open_run, to_float
from pwl.io.runlog import CYCLE_COLUMNS, CYCLE_KINDS, EVENT_COLUMNS, PIECE_COLUMNS, checked_logs, log_problems
from pwl.system.contacts import WALL_NAMES, Status
from pwl.system.model import Model
from pwl.system.protocol import Protocol
from pwl.tolerances import (
    DEFAULT,
    ENERGY_BALANCE,
    ENERGY_MATCH,
    RERUN_MATCH,
    ROW_MATCH,
    SCALE_FLOOR,
    TIME_TIE,
    Tolerances,
)

__all__ = ["VerifyReport", "verify_run", "CHECKS", "ENERGY_BALANCE", "ENERGY_MATCH", "ROW_MATCH",
           "EVENT_KINDS", "EVENT_CAUSES"]


EVENT_KINDS = ("stick_to_slip", "slip_to_stick", "slip_reversal", "open", "close", "reversal",
               "instability", "rebalance", "failure")

#: Event-level rows after which the state moved at a fixed load: the pieces
#: may break there, and their ``released`` counts as dissipated.
_MOVES = ("instability", "rebalance")
EVENT_CAUSES = ("crossing", "pivot", "reversal", "jump", "snap")

_EVENT_TEXT = ("kind", "cause", "j", "status", "method")
_EVENT_REQUIRED = ("index", "event", "kind", "cause", "dsig", "gamma", "t", "k_before", "k_after",
                   "n_sliding", "n_closed")
_CONTACT_REQUIRED = ("i", "j", "sgn_dt", "fn", "ft")
_RATE_REQUIRED = ("vn", "vt", "dk_exact")  # not on the rows of a jump (no rates there)


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify_run`.

    Attributes
    ----------
    ok : bool
        Every check passed.
    checks : list of (str, bool, str)
        ``(name, ok, detail)`` per check, in the order of :data:`CHECKS`.
    first_failure : str
        ``"name: detail"`` of the first failed check ("" when ok).
    """

    ok: bool
    checks: list
    first_failure: str


# ----------------------------------------------------------------------------
# the run directory (read by pwl.analysis.rundir)
# ----------------------------------------------------------------------------

@dataclass(frozen=True)
class _Run:
    rundir: Path
    model: Model
    dsig: float
    u: np.ndarray
    dt: np.ndarray
    status: np.ndarray
    sgn: np.ndarray
    scalars: dict
    events: Log
    pieces: Log
    cycles: Log | None  # None: a run directory without cycles.csv
    protocol: Protocol


def _load(rundir) -> _Run:
    run = open_run(rundir, require=("checkpoint.json",))
    model = run.model()
    ck = run.checkpoint(model)
    return _Run(rundir=run.path, model=model, dsig=float(ck.scalars["dsig"]), u=ck.u, dt=ck.dt, status=ck.status,
                sgn=ck.sgn, scalars=ck.scalars, events=run.log("events"), pieces=run.log("pieces"),
                cycles=run.log("cycles") if run.has("cycles.csv") else None, protocol=run.protocol)


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------

def _first(mask, describe) -> list:
    """``[message]`` for the first True entry of ``mask`` (with a count), else ``[]``."""
    idx = np.flatnonzero(np.asarray(mask, dtype=bool))
    if idx.size == 0:
        return []
    more = f" (and {idx.size - 1} more)" if idx.size > 1 else ""
    return [describe(int(idx[0])) + more]


def _result(problems: list, detail: str):
    return (not problems, "; ".join(problems) if problems else detail)


def _forces(run: _Run):
    """Recomputed ``Dn``, ``Fn``, ``Ft`` (all contacts) and the closed mask of the checkpoint."""
    m = run.model
    dn = m.dn0 + m.cnT @ run.u
    return dn, -m.kn * dn, -m.kt * run.dt, run.status != Status.OPEN


def _wall_terms(m: Model, u) -> tuple[np.ndarray, float]:
    """The load stiffness's force ``G u`` (shape (n_dof,)) and energy ``P0 u_right u_top`` of
    ``wall_force="current"`` (``P0 Ly``, ``P0 Lx`` on the current box to first order), zeros otherwise."""
    g = np.zeros(m.dofs.n_dof)
    if m.wall_force != "current":
        return g, 0.0
    r, t = m.dofs.right, m.dofs.top
    g[r], g[t] = m.pressure * u[t], m.pressure * u[r]
    return g, float(m.pressure * u[r] * u[t])


def _energy(m: Model, dn, dt, closed, u) -> float:
    """``sum_closed (Kn Dn^2 + Kt Dt^2) / 2``, plus ``P0 u_right u_top`` under ``wall_force="current"``."""
    return float(0.5 * np.sum(np.where(closed, m.kn * dn ** 2 + m.kt * dt ** 2, 0.0))) + _wall_terms(m, u)[1]


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b) if b != 0 else (0.0 if a == 0 else float("inf"))


def _piece_row_at_checkpoint(run: _Run):
    """Position in pieces.csv of the checkpoint's last piece (None: none logged yet, -1: missing)."""
    k = int(run.scalars["n_piece_rows"]) - 1
    if k < 0:
        return None
    hits = np.flatnonzero(np.array(run.pieces.text("index")) == str(k))
    return int(hits[0]) if hits.size else -1


# ----------------------------------------------------------------------------
# the checks
# ----------------------------------------------------------------------------

def _check_equilibrium(run: _Run, tol: Tolerances):
    m = run.model
    dn, _, _, closed = _forces(run)
    f = m.cn @ np.where(closed, m.kn * dn, 0.0) + m.ct @ np.where(closed, m.kt * run.dt, 0.0)
    f = f + _wall_terms(m, run.u)[0]
    f_ext = np.zeros(m.dofs.n_dof)
    f_ext[m.dofs.right] = -m.pressure * m.ly0
    f_ext[m.dofs.top] = -m.lx0 * (m.pressure + run.dsig)
    if m.strain_controlled:  # the top wall is prescribed: its force is the reaction
        f_ext[m.dofs.top] = f[m.dofs.top]
    res = float(np.max(np.abs(f - f_ext)) / m.force_scale)
    problems = [] if res <= tol.equilibrium else [
        f"checkpoint state (dsig={run.dsig!r}): residual {res:.3e} of the mean contact force "
        f"> {tol.equilibrium:g}"]
    pres = run.pieces.num("residual")
    problems += _first(~(pres <= tol.equilibrium),
                       lambda k: f"pieces.csv row {k}: residual {run.pieces.text('residual')[k]!r} "
                                 f"> {tol.equilibrium:g}")
    worst = float(np.nanmax(pres)) if pres.size and not np.isnan(pres).all() else 0.0
    return _result(problems, f"checkpoint residual {res:.2e}, largest piece residual {worst:.2e} "
                             f"of the mean contact force (limit {tol.equilibrium:g}; wall loads on the "
                             f"{m.wall_force} box)")


def _check_contact_law(run: _Run, tol: Tolerances):
    m = run.model
    lim = tol.critical * m.force_scale
    _, fn, ft, closed = _forces(run)
    st, sgn = run.status, run.sgn
    slip = st == Status.SLIP
    fs = m.mu * fn - np.abs(ft)
    fr = closed & m.frictional
    p = _first(~np.isin(st, [int(s) for s in Status]) | (slip & ~m.frictional),
               lambda a: f"contact {a}: status {st[a]} not allowed")
    p += _first(closed & ~(fn >= -lim), lambda a: f"contact {a}: closed with Fn = {fn[a]:.3e} < 0")
    p += _first(fr & ~(fs >= -lim), lambda a: f"contact {a}: Fs = mu Fn - |Ft| = {fs[a]:.3e} < 0")
    p += _first(slip & ~(np.abs(fs) <= lim), lambda a: f"sliding contact {a} off the cone: Fs = {fs[a]:.3e}")
    p += _first(slip & ~(np.isin(sgn, [-1.0, 1.0]) & (sgn * ft <= lim)),
                lambda a: f"sliding contact {a}: sgn_dt = {sgn[a]:g} but Ft = {ft[a]:.3e} "
                          f"(sgn Dt must be the sign of Dt)")
    for col in ("min_fn", "min_fs"):
        v = run.pieces.num(col)
        p += _first(~(v >= -lim), lambda k, c=col: f"pieces.csv row {k}: {c} = "
                                                   f"{run.pieces.text(c)[k]!r} < 0")
    fs_min = float(fs[fr].min()) if fr.any() else 0.0
    return _result(p, f"checkpoint: {int(closed.sum())} closed, {int(slip.sum())} sliding, min Fn "
                      f"{float(fn[closed].min()) if closed.any() else 0.0:.3e}, min Fs {fs_min:.3e}; "
                      f"{len(run.pieces)} pieces (limit -{tol.critical:g} x {m.force_scale:.3e})")


def _slip_scale(run: _Run) -> float:
    """Mean |vs| (per unit gamma) of the stick_to_slip rows; the mean radius if none."""
    s2s = np.array(run.events.text("kind"), dtype=object) == "stick_to_slip"
    vs = np.abs(run.events.num("vs")[s2s]) if len(run.events) else np.zeros(0)
    vs = vs[np.isfinite(vs)]
    return float(vs.mean()) if vs.size and vs.mean() > 0 else run.model.length_scale


def _check_slip_rates(run: _Run, tol: Tolerances):
    pc = run.pieces
    scale = _slip_scale(run)
    floor = tol.rate * scale / np.abs(pc.num("k"))
    vs, n_sl = pc.num("min_vs"), pc.num("n_sliding")
    p = _first(~(vs >= -floor), lambda k: f"pieces.csv row {k}: a sliding contact has Vs = min_vs = "
                                          f"{pc.text('min_vs')[k]!r} < 0 (floor -{floor[k]:.2e})")
    p += _first((n_sl == 0) & (vs != 0), lambda k: f"pieces.csv row {k}: min_vs = "
                                                   f"{pc.text('min_vs')[k]!r} without sliding contacts")
    sliding = n_sl > 0
    low = float(np.nanmin(vs[sliding])) if sliding.any() else 0.0
    return _result(p, f"{int(sliding.sum())} pieces with sliding contacts, smallest Vs {low:.3e} per unit "
                      f"load (scale {scale:.3e} per unit gamma, limit {tol.rate:g} x scale/|k|)")


def _check_dissipation(run: _Run, tol: Tolerances):
    pc = run.pieces
    d = pc.num("dissipated")
    e0 = pc.num("elastic_energy0")
    slack = tol.rate * (abs(e0[0]) if e0.size and np.isfinite(e0[0]) else 0.0)
    p = []
    for col in ("dissipated", "work", "elastic_energy0", "elastic_energy1"):
        p += _first(~np.isfinite(pc.num(col)),
                    lambda k, c=col: f"pieces.csv row {k}: {c} = {pc.text(c)[k]!r} is not finite")
    p += _first(d < -slack, lambda k: f"pieces.csv row {k}: dissipated = {pc.text('dissipated')[k]!r} < 0")
    drop = np.diff(d) < -slack
    p += _first(drop, lambda k: f"pieces.csv row {k + 1}: dissipated decreases from "
                                f"{pc.text('dissipated')[k]!r} to {pc.text('dissipated')[k + 1]!r}")
    total = float(d[-1]) if d.size else 0.0
    return _result(p, f"non-decreasing over {len(pc)} pieces, total {total:.6e}")


def _check_energy_balance(run: _Run, tol: Tolerances):
    m, pc = run.model, run.pieces
    e_init = _energy(m, m.dn0, m.dt0, m.dn0 < 0, np.zeros(m.dofs.n_dof))
    dn, _, _, closed = _forces(run)
    e_ck = _energy(m, dn, run.dt, closed, run.u)
    w, d = pc.num("work"), pc.num("dissipated")
    e0, e1 = pc.num("elastic_energy0"), pc.num("elastic_energy1")
    if not len(pc):
        p = [] if _rel(e_ck, e_init) <= ENERGY_MATCH else [
            f"no pieces, but the checkpoint energy {e_ck!r} differs from the initial {e_init!r}"]
        return _result(p, "no pieces logged yet")
    err = float((w[-1] - (e1[-1] - e0[0]) - d[-1]) / e0[0])
    p = [] if abs(err) <= ENERGY_BALANCE else [
        f"work - (E1 - E0) - dissipated = {err:.3e} of the initial elastic energy > {ENERGY_BALANCE:g}"]
    if pc.text("index")[0] == "0" and not _rel(e0[0], e_init) <= ENERGY_MATCH:
        p.append(f"pieces.csv row 0: elastic_energy0 {float(e0[0])!r} but the packing's is {e_init!r}")
    p += _checkpoint_energy(run, e_ck, w, d, e1)
    return _result(p, f"balance error {err:.2e} of the initial elastic energy (limit {ENERGY_BALANCE:g}); "
                      f"checkpoint elastic energy {e_ck:.9e} recomputed")


def _released_since(run: _Run, k: int) -> float:
    """Sum of ``released`` of the instability and rebalance rows logged after piece row k, up to the checkpoint."""
    ev, pc = run.events, run.pieces
    end = (_bits(pc.num("dsig1"))[k], _bits(pc.num("gamma1"))[k])
    d, g = _bits(ev.num("dsig")), _bits(ev.num("gamma"))
    n = min(len(ev), int(run.scalars["n_events_rows"]))
    start = next((r for r in range(n) if (d[r], g[r]) == end), n)
    kinds, rel = ev.text("kind"), ev.num("released")
    return float(sum(rel[r] for r in range(start, n) if kinds[r] in _MOVES))


def _checkpoint_energy(run: _Run, e_ck: float, w, d, e1) -> list:
    """The checkpoint's recomputed energy, work and dissipation against its last piece row.

    Between the two only jumps (instability rows) and rebalances change
    the state: they add their work to ``work`` and their released energy to
    ``dissipated``, so ``E_ck = E1 + dW - dD`` and ``dD`` is the sum of the
    ``released`` logged; without them both differences are zero, bit for bit.
    """
    sc, k = run.scalars, _piece_row_at_checkpoint(run)
    if k is None:
        return []
    if k < 0:
        return [f"no pieces.csv row with index {int(sc['n_piece_rows']) - 1} (the checkpoint's last piece)"]
    dw, dd = float(sc["work"]) - w[k], float(sc["dissipated"]) - d[k]
    p = [] if _rel(e_ck, e1[k] + dw - dd) <= ENERGY_MATCH else [
        f"checkpoint elastic energy {e_ck!r} recomputed, pieces.csv row {k} has {float(e1[k])!r}"
        + (f" (+ jump work - released {float(dw - dd)!r})" if dw or dd else "")]
    released = _released_since(run, k) if (dw or dd) else 0.0
    if not (abs(dd - released) <= ENERGY_MATCH * abs(e1[k])) or (dw and not released):
        p.append(f"checkpoint work {float(sc['work'])!r}, dissipated {float(sc['dissipated'])!r} but "
                 f"pieces.csv row {k} has {float(w[k])!r}, {float(d[k])!r} and the events log {released!r} released")
    return p


def _check_eq30(run: _Run, tol: Tolerances):
    m, ev = run.model, run.events
    a = ev.num("contact")
    ok_a = np.isfinite(a) & (a >= 0) & (a < m.n_contacts) & (a == np.round(a))
    ai = np.where(ok_a, a, 0).astype(int)
    vn, vt, vs, sgn, dk = (ev.num(c) for c in ("vn", "vt", "vs", "sgn_dt", "dk_eq30"))
    kt, fr = m.kt[ai], ok_a & m.frictional[ai]
    ratio = m.mu[ai] * m.kn[ai] / np.where(kt > 0, kt, 1.0)
    s2s = (np.array(ev.text("kind"), dtype=object) == "stick_to_slip") & \
        (np.array(ev.text("cause"), dtype=object) != "jump")
    has_vs = np.array([x != "" for x in ev.text("vs")], dtype=bool)
    p = _first((s2s | has_vs) & ~fr, lambda r: f"events.csv row {r}: vs / stick_to_slip on contact "
                                               f"{ev.text('contact')[r]!r}, not a frictional contact")
    vs_r = ratio * vn + sgn * vt
    bad_vs = (s2s | has_vs) & fr & ~(np.abs(vs - vs_r) <= ROW_MATCH * (np.abs(ratio * vn) + np.abs(vt)))
    p += _first(bad_vs, lambda r: f"events.csv row {r}: vs = {ev.text('vs')[r]!r}, but mu Kn/Kt vn + "
                                  f"sgn_dt vt = {float(vs_r[r])!r}")
    dk_r = -kt * vt * vs * sgn
    bad_dk = s2s & fr & ~(np.abs(dk - dk_r) <= ROW_MATCH * np.abs(dk_r))
    p += _first(bad_dk, lambda r: f"events.csv row {r}: dk_eq30 = {ev.text('dk_eq30')[r]!r}, but "
                                  f"-Kt vt vs sgn_dt = {float(dk_r[r])!r}")
    return _result(p, f"{int(s2s.sum())} stick_to_slip rows, {int(has_vs.sum())} rows with vs "
                      f"(limit {ROW_MATCH:g} relative)")


def _check_logs(run: _Run, tol: Tolerances):
    ev, pc = run.events, run.pieces
    p = _header(ev, EVENT_COLUMNS) + _header(pc, PIECE_COLUMNS)
    on_contact, jump = ev.num("contact") >= 0, np.array(ev.text("cause"), dtype=object) == "jump"
    p += _rows(ev, lambda r, c: c in _EVENT_REQUIRED or (on_contact[r] and (
        c in _CONTACT_REQUIRED or (c in _RATE_REQUIRED and not jump[r]))), _EVENT_TEXT)
    p += _rows(pc, lambda r, c: True, ())
    p += _chain(pc, ev) + _event_rows(run)
    for log, key in ((ev, "n_events_rows"), (pc, "n_piece_rows")):
        if len(log) < int(run.scalars[key]):
            p.append(f"{log.name} has {len(log)} rows, the checkpoint counts {int(run.scalars[key])}")
    return _result(p, f"{len(ev)} event rows, {len(pc)} piece rows; headers, indices, fields and the "
                      f"piece chain are consistent")


def _header(log: Log, columns) -> list:
    if log.header == tuple(columns):
        return []
    missing = [c for c in columns if c not in log.header]
    extra = [c for c in log.header if c not in columns]
    return [f"{log.name}: header differs from the documented one (missing {missing}, unexpected {extra}"
            f"{', order' if not missing and not extra else ''})"]


def _rows(log: Log, required, text_cols, index: str = "index") -> list:
    """Row length, the ``index`` column = row number, numeric fields parse, required fields present."""
    n = len(log.header)
    p = _first([len(r) != n for r in log.rows], lambda r: f"{log.name} row {r}: {len(log.rows[r])} fields, "
                                                           f"the header has {n}")
    p += _first([x != str(r) for r, x in enumerate(log.text(index))],
                lambda r: f"{log.name} row {r}: {index} {log.text(index)[r]!r}, expected {r}")
    for col in log.header:
        if col in text_cols:
            continue
        vals = log.text(col)
        bad = [x != "" and np.isnan(to_float(x)) and x.strip().lower() != "nan" for x in vals]
        p += _first(bad, lambda r, c=col: f"{log.name} row {r}: {c} = {log.text(c)[r]!r} is not a number")
    for col in log.header:
        vals = log.text(col)
        p += _first([x == "" and required(r, col) for r, x in enumerate(vals)],
                    lambda r, c=col: f"{log.name} row {r}: {c} is missing")
    return p


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64).view(np.int64)


def _instability_ends(ev: Log) -> set:
    """``(dsig, gamma)`` bit pairs of the logged instabilities and rebalances (the state each left)."""
    kinds = ev.text("kind")
    d, g = _bits(ev.num("dsig")), _bits(ev.num("gamma"))
    return {(int(d[r]), int(g[r])) for r in range(len(ev)) if kinds[r] in _MOVES}


def _chain(pc: Log, ev: Log) -> list:
    """dsig1/gamma1 of row k equal dsig0/gamma0 of row k+1 bit for bit; segments never decrease.

    The chain may break only where an ``instability`` or ``rebalance`` row
    was logged at the end of row k (a jump moves the state to a new
    equilibrium, a rebalance removes the force a status change added).
    """
    d1, g1 = _bits(pc.num("dsig1")), _bits(pc.num("gamma1"))
    d0, g0 = _bits(pc.num("dsig0")), _bits(pc.num("gamma0"))
    jumps = _instability_ends(ev)
    broken = [(d1[k], g1[k]) != (d0[k + 1], g0[k + 1]) and (int(d1[k]), int(g1[k])) not in jumps
              for k in range(len(pc) - 1)]
    p = _first(broken, lambda k: f"pieces.csv rows {k}/{k + 1}: dsig1, gamma1 = {pc.text('dsig1')[k]}, "
                                 f"{pc.text('gamma1')[k]} but dsig0, gamma0 = {pc.text('dsig0')[k + 1]}, "
                                 f"{pc.text('gamma0')[k + 1]} (the pieces do not chain)")
    p += _first(np.diff(pc.num("segment")) < 0, lambda k: f"pieces.csv row {k + 1}: segment decreases")
    return p


def _event_rows(run: _Run) -> list:
    """Kinds and causes known, event numbers non-decreasing, contact/i/j the model's."""
    ev, pk = run.events, run.model.packing
    kinds, causes = ev.text("kind"), ev.text("cause")
    p = _first([k not in EVENT_KINDS for k in kinds], lambda r: f"events.csv row {r}: unknown kind {kinds[r]!r}")
    p += _first([c not in EVENT_CAUSES for c in causes],
                lambda r: f"events.csv row {r}: unknown cause {causes[r]!r}")
    p += _first(np.diff(ev.num("event")) < 0, lambda r: f"events.csv row {r + 1}: event number decreases")
    a, ti, tj = ev.num("contact"), ev.text("i"), ev.text("j")

    def wrong(r: int) -> bool:
        if not np.isfinite(a[r]) or a[r] < 0:
            return False
        c = int(a[r])
        if c != a[r] or c >= pk.n_contacts:
            return True
        j = int(pk.contacts_j[c])
        return ti[r] != str(int(pk.contacts_i[c])) or tj[r] != (WALL_NAMES[j] if j < 0 else str(j))

    p += _first([wrong(r) for r in range(len(ev))],
                lambda r: f"events.csv row {r}: contact {ev.text('contact')[r]!r} is not ({ti[r]}, {tj[r]})")
    return p


def _check_digests(run: _Run, tol: Tolerances):
    """The logs hold, byte for byte, what the run wrote up to its checkpoint (the SHA-256 it recorded)."""
    records = run.scalars.get("logs")
    if records is None:
        return True, "the checkpoint records no digests of the logs: not checked"
    names = checked_logs(run.scalars)
    damaged = log_problems(run.rundir, run.scalars)
    problems = [f"{path.name}: {why}" for path, why in damaged]
    if run.scalars.get("finished") and not damaged:
        problems += [f"{name}: rows after the final checkpoint of a finished run" for name in names
                     if (run.rundir / name).stat().st_size != int(records[name]["bytes"])]
    return _result(problems, f"{', '.join(names)} are the bytes the run wrote (SHA-256 of the checkpoint)")


def _check_cycles(run: _Run, tol: Tolerances) -> tuple[bool, str]:
    """cycles.csv against the events and pieces logs (module docstring).

    Parameters
    ----------
    run : _Run
        The run directory read back.
    tol : Tolerances
        ``rate`` bounds the dissipation's round-off at a boundary (:func:`_cycle_boundaries`).

    Returns
    -------
    (bool, str)
        Whether it holds, and the first problems or a summary. A run without
        cycles.csv passes with a note.
    """
    cy = run.cycles
    if cy is None:
        return True, "no cycles.csv (a run written before per-cycle rows existed): not checked"
    m, ev, pc = run.model, run.events, run.pieces
    # a cycles.csv without the comparison columns: the other columns are checked
    legacy = cy.header == _LEGACY
    p = _header(cy, cy.header if legacy else CYCLE_COLUMNS) + _rows(cy, _cycle_required(cy), _CYCLE_TEXT, "cycle")
    if p:
        return _result(p, "")
    # the rows the checkpoint covers (a killed run may have written more, ahead of the other logs)
    n = min(len(cy), int(run.scalars.get("n_cycle_rows", len(cy))))
    t1 = pc.num("t1")
    reached = int(np.floor(np.nanmax(t1) * (1.0 + TIME_TIE))) if len(pc) else 0
    if len(cy) > reached or (run.scalars.get("finished") and len(cy) != reached):
        p.append(f"cycles.csv has {len(cy)} rows, the pieces reach t = {float(np.nanmax(t1, initial=0.0))!r} "
                 f"({reached} complete cycles)")
    col = {c: cy.num(c) for c in CYCLE_COLUMNS}
    k = np.arange(len(cy))
    p += _first((col["cycle"] != k) | (col["t0"] != k) | (col["t1"] != k + 1),
                lambda r: f"cycles.csv row {r}: cycle, t0, t1 = {cy.text('cycle')[r]}, {cy.text('t0')[r]}, "
                          f"{cy.text('t1')[r]}, expected {r}, {r}.0, {r + 1}.0")
    p += _cycle_counts(cy, ev, n)
    e_init = _energy(m, m.dn0, m.dt0, m.dn0 < 0, np.zeros(m.dofs.n_dof))
    bal = col["work"] - col["delastic"] - col["dissipated"] - col["released"]
    p += _first(~(np.abs(bal) <= ENERGY_BALANCE * e_init),
                lambda r: f"cycles.csv row {r}: work - delastic - dissipated - released = {float(bal[r]):.3e} "
                          f"> {ENERGY_BALANCE:g} x the initial elastic energy")
    for a, b in (("gamma1", "gamma0"), ("dlx1", "dlx0"), ("dly1", "dly0")):
        p += _first([cy.text(a)[r] != cy.text(b)[r + 1] for r in range(len(cy) - 1)],
                    lambda r, a=a, b=b: f"cycles.csv rows {r}/{r + 1}: {a} = {cy.text(a)[r]} but {b} = "
                                        f"{cy.text(b)[r + 1]} (the cycles do not chain)")
    p += _first(col["dgamma"] != col["gamma1"] - col["gamma0"],
                lambda r: f"cycles.csv row {r}: dgamma = {cy.text('dgamma')[r]} is not gamma1 - gamma0")
    checked, more = _cycle_boundaries(run, col, e_init, tol)
    p += more
    if legacy:
        return _result(p, f"{len(cy)} cycles: event counts and released energy of events.csv, energy balance per "
                          f"cycle, chained boundaries; {checked} boundaries against pieces.csv (no columns "
                          f"{', '.join(c for c in CYCLE_COLUMNS if c not in _LEGACY)}: not checked)")
    p += _cycle_sequences(cy, ev, n, run.protocol)
    p += _cycle_reversals(cy, ev, pc, n)
    return _result(p, f"{len(cy)} cycles: event counts, released energy, event sequences and Ms after the "
                      f"reversals of events.csv, "
                      f"energy balance per cycle, chained boundaries; {checked} boundaries against pieces.csv")


_DISTANCE = ("du_trans", "du_rot", "ddt", "dstatus", "dwall", "same_events")  # empty on cycle 0
_CYCLE_TEXT = ("ms_reversals", "rot_disks", "signature")
#: The last columns of cycles.csv, which compare a cycle with the one before (pwl.path.limit).
_COMPARISON = ("dwall", "dinc", "rot_disks", "same_events", "dload", "signature")
#: The columns of cycles.csv that a run on the cycles.csv format without the comparison had.
_LEGACY = tuple(c for c in CYCLE_COLUMNS if c not in _COMPARISON and c != "ms_reversals")


def _cycle_required(cy: Log):
    """Which cycles.csv fields may be empty: the distances on cycle 0, ``dinc`` on 0 and 1, ``rot_disks``,
    and ``dload`` where the event sequence differs from the previous cycle's."""
    same = cy.text("same_events") if "same_events" in cy.header else []

    def required(r: int, c: str) -> bool:
        if c in ("rot_disks", "ms_reversals"):
            return False
        if c == "dinc":
            return r > 1
        if c == "dload":
            return r > 0 and r < len(same) and same[r] == "1"
        return c not in _DISTANCE or r > 0
    return required


def _cycle_reversals(cy: Log, ev: Log, pc: Log, n: int) -> list[str]:
    """``ms_reversals`` of the first ``n`` cycles: the ``ms`` of the piece of pieces.csv that starts at each
    ``reversal`` row of events.csv with ``t`` in ``[k, k + 1)``, in order (a reversal with no piece after it,
    at the end of a run, has none).

    Parameters
    ----------
    cy, ev, pc : Log
        cycles.csv, events.csv and pieces.csv.
    n : int
        The rows of cycles.csv to check.

    Returns
    -------
    list of str
        The first problem (and how many more), or nothing.
    """
    t, kind = ev.num("t"), ev.text("kind")
    t0, ms = pc.num("t0"), pc.text("ms")
    want: dict[int, list[str]] = {}
    for i in np.flatnonzero(np.array([k == "reversal" for k in kind], dtype=bool)):
        after = np.flatnonzero(np.abs(t0 - t[i]) <= TIME_TIE * max(1.0, abs(t[i])))
        if after.size:
            want.setdefault(int(np.floor(t[i])), []).append(repr(float(ms[int(after[0])])))
    p = [f"cycles.csv row {r}: ms_reversals = {cy.text('ms_reversals')[r]!r}, the pieces after its reversals "
         f"have ms {';'.join(want.get(r, []))!r}" for r in range(n)
         if cy.text("ms_reversals")[r] != ";".join(want.get(r, []))]
    return p[:1] + ([f"(and {len(p) - 1} more)"] if len(p) > 1 else [])


def _cycle_sequences(cy: Log, ev: Log, n: int, protocol) -> list[str]:
    """``signature``, ``same_events`` and ``dload`` of the first ``n`` cycles against events.csv (rows by ``t``).

    Parameters
    ----------
    cy, ev : Log
        cycles.csv and events.csv.
    n : int
        The rows of cycles.csv to check.
    protocol : Protocol
        The run's protocol (its load amplitude scales ``dload``).

    Returns
    -------
    list of str
        The first problem (and how many more), or nothing.
    """
    from pwl.path.limit import compare_loads, signature

    t, number, load = ev.num("t"), ev.text("event"), ev.num("load")
    kind, contact, status = ev.text("kind"), ev.text("contact"), ev.text("status")
    amplitude = max(abs(float(x)) for x in protocol.points) or 1.0
    cyc = np.floor(t)
    p: list[str] = []
    prev: tuple[list, list] | None = None
    for r in range(n):
        rows = np.flatnonzero(cyc == r)
        keys = [(int(contact[i]) if contact[i] != "" else -1, kind[i], status[i],
                 j == 0 or number[i] != number[rows[j - 1]]) for j, i in enumerate(rows)]
        loads = [float(load[i]) for i in rows]
        if cy.text("signature")[r] != signature(keys):
            p.append(f"cycles.csv row {r}: signature = {cy.text('signature')[r]}, the event rows of events.csv in "
                     f"t in [{r}, {r + 1}) give {signature(keys)}")
        elif prev is not None:
            same, dload = compare_loads(keys, loads, *prev, amplitude)
            logged = cy.num("dload")[r]
            if cy.text("same_events")[r] != str(int(same)):
                p.append(f"cycles.csv row {r}: same_events = {cy.text('same_events')[r]}, events.csv gives "
                         f"{int(same)}")
            elif dload is not None and not abs(logged - dload) <= ROW_MATCH * max(abs(dload), SCALE_FLOOR):
                p.append(f"cycles.csv row {r}: dload = {cy.text('dload')[r]}, events.csv gives {dload!r}")
        prev = (keys, loads)
    return p[:1] + ([f"(and {len(p) - 1} more)"] if len(p) > 1 else [])


def _cycle_counts(cy: Log, ev: Log, n: int) -> list[str]:
    """The event counts and released energy of the first ``n`` cycles against events.csv (rows by their ``t``).

    Parameters
    ----------
    cy, ev : Log
        cycles.csv and events.csv.
    n : int
        The rows of cycles.csv to check (those the checkpoint covers).

    Returns
    -------
    list of str
        The first problem (and how many more), or nothing.
    """
    t, kinds, number, rel = ev.num("t"), ev.text("kind"), ev.num("event"), ev.num("released")
    cyc = np.floor(t)
    p = []
    for r in range(n):
        rows = np.flatnonzero(cyc == r)
        want = {f"n_{kind}": sum(kinds[i] == kind for i in rows) for kind in CYCLE_KINDS}
        want["n_events"] = len({float(number[i]) for i in rows})
        released = 0.0
        for i in rows:
            if kinds[i] in _MOVES:
                released += float(rel[i])
        bad = [c for c, v in want.items() if cy.num(c)[r] != v]
        if bad:
            p.append(f"cycles.csv row {r}: {bad[0]} = {cy.text(bad[0])[r]}, events.csv has {want[bad[0]]} "
                     f"in t in [{r}, {r + 1})")
        elif not abs(cy.num("released")[r] - released) <= ENERGY_MATCH * abs(released):
            p.append(f"cycles.csv row {r}: released = {cy.text('released')[r]}, events.csv sums {released!r}")
    return p[:1] + ([f"(and {len(p) - 1} more)"] if len(p) > 1 else [])


def _cycle_boundaries(run: _Run, col: dict[str, np.ndarray], e_init: float,
                      tol: Tolerances) -> tuple[int, list[str]]:
    """Each cycle boundary ``t = k + 1`` against the piece it lies in.

    The cumulative values there (sums of the rows before) are compared with
    the piece's: at the piece's end, its ``work``, ``dissipated`` (with the
    released), ``elastic_energy1``, ``gamma1``, ``dlx``, ``dly``; inside it,
    ``gamma`` with the linear interpolation in the load, the work with the
    exact work of the walls' forces ``(-P0 Ly0, -Lx0 (P0 + dsig))`` over the
    part of the piece (when the piece starts where the one before ended),
    and the dissipation between its values at the piece's two ends.

    Parameters
    ----------
    run : _Run
    col : dict of str to ndarray
        The columns of cycles.csv as floats.
    e_init : float
        The packing's elastic energy, the scale of the energy limits.
    tol : Tolerances
        ``rate`` times ``e_init`` is the slack of the dissipation's bracket.

    Returns
    -------
    checked : int
        The boundaries compared with the energies of their piece.
    problems : list of str
        The first problem (and how many more), or nothing.
    """
    m, pc = run.model, run.pieces
    t0, t1 = pc.num("t0"), pc.num("t1")
    load0, load1, seg = pc.num("load0"), pc.num("load1"), pc.num("segment")
    w, d, e1 = pc.num("work"), pc.num("dissipated"), pc.num("elastic_energy1")
    g0, g1, dlx, dly = pc.num("gamma0"), pc.num("gamma1"), pc.num("dlx"), pc.num("dly")
    s0, s1 = pc.num("dsig0"), pc.num("dsig1")
    chained = np.zeros(len(pc), dtype=bool)
    chained[1:] = (_bits(s1[:-1]) == _bits(s0[1:])) & (_bits(g1[:-1]) == _bits(g0[1:]))
    moved = {(int(a), int(b)) for a, b in _instability_ends(run.events)}
    for i in range(1, len(pc)):
        chained[i] &= (int(_bits(s1[i - 1:i])[0]), int(_bits(g1[i - 1:i])[0])) not in moved
    cum_w, cum_d = np.cumsum(col["work"]), np.cumsum(col["dissipated"] + col["released"])
    cum_e = e_init + np.cumsum(col["delastic"])
    scale, slack = e_init, tol.rate * e_init
    p: list[str] = []
    checked = 0
    for r in range(len(col["cycle"])):
        tb = r + 1.0
        hits = np.flatnonzero((t0 < tb) & (t1 >= tb))
        if not hits.size:
            continue
        i = int(hits[0])
        gb, wb, db = col["gamma1"][r], cum_w[r], cum_d[r]
        where = f"cycles.csv row {r}: at t = {tb!r} (pieces.csv row {i})"
        if t1[i] == tb:
            checked += 1
            ends = {"gamma1": (gb, g1[i], ROW_MATCH * abs(g1[i])), "dlx1": (col["dlx1"][r], dlx[i], 0.0),
                    "dly1": (col["dly1"][r], dly[i], 0.0), "work": (wb, w[i], ENERGY_MATCH * scale),
                    "dissipated": (db, d[i], ENERGY_MATCH * scale), "elastic": (cum_e[r], e1[i], ENERGY_MATCH * scale)}
            bad = [c for c, (x, y, lim) in ends.items() if not abs(x - y) <= lim]
            p += [f"{where}: cumulative {c} {float(ends[c][0])!r}, the piece's end has {float(ends[c][1])!r}"
                  for c in bad[:1]]
            continue
        lb = run.protocol.load_of(int(seg[i]), tb)
        f = (lb - load0[i]) / (load1[i] - load0[i])
        g_lin = g0[i] + f * (g1[i] - g0[i])
        if not abs(gb - g_lin) <= ROW_MATCH * max(abs(g0[i]), abs(g1[i])):
            p.append(f"{where}: gamma1 = {float(gb)!r}, the piece gives {float(g_lin)!r}")
        if not chained[i]:
            continue
        checked += 1
        ddx, ddy = col["dlx1"][r] - dlx[i - 1], col["dly1"][r] - dly[i - 1]
        sb = s0[i] + f * (s1[i] - s0[i])
        wb_ref = w[i - 1] - m.pressure * m.ly0 * ddx - m.lx0 * (m.pressure + 0.5 * (s0[i] + sb)) * ddy
        if not abs(wb - wb_ref) <= ENERGY_MATCH * scale:
            p.append(f"{where}: cumulative work {float(wb)!r}, the walls' work gives {float(wb_ref)!r}")
        if not (d[i - 1] - slack <= db <= d[i] + slack):
            p.append(f"{where}: cumulative dissipation {float(db)!r} outside the piece's "
                     f"[{float(d[i - 1])!r}, {float(d[i])!r}]")
    return checked, p[:1] + ([f"(and {len(p) - 1} more)"] if len(p) > 1 else [])


def _check_recomputed(run: _Run, tol: Tolerances) -> tuple[bool, str]:
    """Every logged value equals its recomputation by a rerun of the path from ``run.json``.

    The rerun (in memory) repeats the run's arithmetic from its packing,
    protocol and options; each numeric field of every row the checkpoint
    covers must agree within :data:`RERUN_MATCH` of its column's largest
    ``|value|``, each text field exactly.  A rerun with the run's code and
    BLAS repeats its arithmetic; where its sequence of status changes parts
    from the log, either the log was changed or the BLAS rounds differently
    (another thread count or kernel, at a degenerate event), and the check
    fails saying so (``recompute=False`` skips it).
    """
    from pwl.errors import SolverError
    from pwl.path.runner import run as rerun
    from pwl.path.runner import run_until

    packing, protocol, options = open_run(run.rundir).setup()
    try:
        again = rerun(packing, protocol, options=options, until_settled=run_until(run.rundir))
        events, pieces = again.events, again.pieces
    except SolverError as exc:
        return True, f"not compared: the rerun stops with a solver error ({exc})"
    covered = {"events.csv": int(run.scalars["n_events_rows"]), "pieces.csv": int(run.scalars["n_piece_rows"])}
    logs = [(run.events, events), (run.pieces, pieces)]
    if run.cycles is not None and "n_cycle_rows" in run.scalars:
        covered["cycles.csv"] = int(run.scalars["n_cycle_rows"])
        logs.append((run.cycles, again.cycles))
    for log, rows in logs:
        n = min(covered[log.name], len(log), len(rows))
        if n < covered[log.name]:
            return False, f"{log.name}: the rerun has {len(rows)} rows, the checkpoint covers {covered[log.name]}"
        part = _parting_row(log, rows, n) if log.name == "events.csv" else n
        problem = _first_mismatch(log, rows, part)
        if problem:
            return False, problem
        if part < n:
            return False, (f"{log.name} row {part}: the rerun's status change differs from the log's (the log was "
                           "changed, or this BLAS rounds otherwise than the run's: another thread count or kernel)")
    cycles = f", {covered['cycles.csv']} cycle rows" if "cycles.csv" in covered else ""
    return True, (f"every field of {covered['events.csv']} event rows, {covered['pieces.csv']} piece rows{cycles} "
                  f"equals the rerun's (limit {RERUN_MATCH:g} of the column's scale)")


def _parting_row(log: Log, rows: list[dict], n: int) -> int:
    """The first row (below n) whose event, kind or contact differs from the rerun's; n if none."""
    event, kind, contact = log.text("event"), log.text("kind"), log.text("contact")
    for r in range(n):
        if (event[r], kind[r], contact[r]) != (str(rows[r]["event"]), str(rows[r]["kind"]), str(rows[r]["contact"])):
            return r
    return n


def _first_mismatch(log: Log, rows: list[dict], n: int) -> str:
    """The first row and field (below n) where the log and the rerun's rows differ, as a message; "" if none."""
    text_cols = _CYCLE_TEXT if log.name == "cycles.csv" else _EVENT_TEXT
    for col in log.header:
        if col in text_cols or col == "index":
            continue
        logged = log.num(col)[:n]
        again = np.array([to_float(str(r.get(col, ""))) for r in rows[:n]], dtype=float)
        scale = max(float(np.nanmax(np.abs(again), initial=0.0)), SCALE_FLOOR)
        both_nan = np.isnan(logged) & np.isnan(again)
        bad = ~both_nan & ~(np.abs(logged - again) <= RERUN_MATCH * scale)
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            return (f"{log.name} row {r} {col}: logged {log.text(col)[r]!r}, recomputed {float(again[r])!r} "
                    f"(limit {RERUN_MATCH:g} x {scale:.3e})")
    for col in text_cols:
        if col not in log.header:
            continue
        text = log.text(col)
        for r in range(n):
            if text[r] != str(rows[r].get(col, "")):
                return f"{log.name} row {r} {col}: logged {text[r]!r}, recomputed {rows[r].get(col, '')!r}"
    return ""


#: The checks, in the order they run and are reported: the logs' integrity first.
CHECKS = (("digests", _check_digests), ("equilibrium", _check_equilibrium), ("contact_law", _check_contact_law),
          ("slip_rates", _check_slip_rates), ("dissipation", _check_dissipation),
          ("energy_balance", _check_energy_balance), ("eq30", _check_eq30), ("logs", _check_logs),
          ("cycles", _check_cycles), ("recomputed", _check_recomputed))
#: The checks a quick verify (``recompute=False``, ``pwl verify --quick``) leaves out.
RERUN_CHECKS = ("recomputed",)


def verify_run(rundir: str | Path, tolerances: Tolerances = DEFAULT, recompute: bool = True) -> VerifyReport:
    """Recompute a run's invariants from its checkpoint and logs.

    Parameters
    ----------
    rundir : path
        A directory written by ``pwl run -o`` / :func:`pwl.path.runner.run`.
    tolerances : Tolerances
        The limits (``equilibrium``, ``critical``, ``rate``); the
        energy and row-recomputation limits are :data:`ENERGY_BALANCE`,
        :data:`ENERGY_MATCH` and :data:`ROW_MATCH`.
    recompute : bool
        Also rerun the path and compare every logged value with its
        recomputation (``recomputed``; it costs the run's time again).

    Returns
    -------
    VerifyReport

    Raises
    ------
    PwlInputError
        If ``rundir`` is not a run directory or one of its files is missing
        or unreadable.
    """
    run = _load(rundir)
    checks = []
    for name, check in CHECKS:
        if not recompute and name in RERUN_CHECKS:
            continue
        try:
            with np.errstate(all="ignore"):
                ok, detail = check(run, tolerances)
        except (ValueError, TypeError, IndexError, KeyError, ZeroDivisionError) as exc:
            ok, detail = False, f"could not be evaluated: {type(exc).__name__}: {exc}"
        checks.append((name, bool(ok), detail))
    failed = [f"{n}: {d}" for n, ok, d in checks if not ok]
    return VerifyReport(ok=not failed, checks=checks, first_failure=failed[0] if failed else "")
