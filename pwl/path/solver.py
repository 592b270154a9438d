"""The event-driven solver: the exact piecewise-linear quasi-static path.

Contract
--------
:func:`pwl.path.runner.run` is the thin public entry point: it validates
its inputs, sets up the log sink and a :class:`Context`, and calls
:func:`solve`, the one solver loop.  The loop, in the order of
``lars_path``:

1. **direction** — the rates of the current piece (:mod:`pwl.path.rates`);
2. **step** — the exact travelled load to the next event
   (:mod:`pwl.path.events`), the protocol's turning point included;
3. **linear update** — advance ``u``, ``Dt``, the load, the work and the
   dissipation exactly along the piece, and log the piece;
4. **status/factor update** — at the event make every critical status
   consistent (:mod:`pwl.path.consistency`; open/close are rank-2 updates of the
   factor), remove the force the new statuses added if it is more than
   round-off (:func:`_rebalance`), compute the next piece's rates and log
   one row per status change with the paper's Eq. 30 beside the exact
   stiffness change.

Every step either advances the load or resolves an event; a run of more
than ``MAX_STALL`` consecutive events at the same load is an error naming
the event (no silent loop).

Under stress control a singular stiffness means the sample has failed: the
run ends with a ``failure`` event.  When no consistent status set exists
(a genuine instability) the run logs an
``instability`` event, jumps to a new equilibrium at (almost) the same load
by the relaxation of :mod:`pwl.path.relax`, logs the status changes of the jump
(cause ``jump``) and the energy it released, makes the new statuses
consistent and goes on.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar
from typing import Protocol as _Interface

import numpy as np

from pwl.errors import PwlInputError, SolverError
from pwl.linalg.factor import Mode
from pwl.path.consistency import Resolution, critical_sets, resolve
from pwl.path.events import Event, Forces, candidate_steps, forces, next_event
from pwl.path.observables import (
    dgamma,
    elastic_energy,
    equilibrium_residual,
    gamma,
    piece_dissipation,
    piece_work,
    stiffness,
    unloaded_disks,
    vksv,
)
from pwl.path.rates import Rates, RateSolver, carry, csr_rows
from pwl.path.relax import Jump, relax
from pwl.system.contacts import OPEN, SLIP, STICK, WALL_NAMES, Status, find_rattlers_fast
from pwl.system.model import Model
from pwl.system.protocol import Protocol
from pwl.tolerances import DEFAULT, Tolerances

__all__ = ["State", "initial_state", "RunOptions", "Context", "solve", "MAX_STALL", "COST_KEYS"]

MAX_STALL = 200

#: A log row: column -> value (:data:`pwl.io.runlog.EVENT_COLUMNS`, :data:`pwl.io.runlog.PIECE_COLUMNS`).
Row = dict[str, Any]
_T = TypeVar("_T")

#: Per-run costs in summary.json (docs/formats.md): seconds in each step of
#: the loop, and counts of the work the status update did;
#: ``relaxation_seconds`` is the part of ``seconds_status_update`` spent in
#: the jumps after instabilities (:mod:`pwl.path.relax`).
COST_KEYS = ("seconds_step", "seconds_linear_update", "seconds_status_update", "seconds_logging",
             "assignments", "lcp_pivots", "relaxations", "relaxation_seconds")


@dataclass(frozen=True)
class State:
    """Solver state after an event (all that a resume needs).

    Parameters
    ----------
    dsig : float
        The load parameter: dsig under stress control, the axial strain
        ``eps = -dLy/Ly0`` under strain control (the logged ``dsig`` is then
        the top-wall reaction stress, the logged ``load`` this value).
    segment : int
        Current protocol segment.
    u : ndarray, shape (n_dof,)
        Dof displacement from the reference configuration.
    dt : ndarray, shape (M,)
        Tangential spring elongations (0 on open contacts).
    status : ndarray of int8, shape (M,)
    sgn : ndarray, shape (M,)
        ``sgn Dt`` of sliding contacts (+1 elsewhere).
    work, dissipated : float
        Cumulative external work and slip dissipation.
    n_events, n_pieces : int
        Event counter (status-change groups) and piece counter.
    finished : bool
        The protocol has been followed to its end.
    """

    dsig: float
    segment: int
    u: np.ndarray
    dt: np.ndarray
    status: np.ndarray
    sgn: np.ndarray
    work: float = 0.0
    dissipated: float = 0.0
    n_events: int = 0
    n_pieces: int = 0
    finished: bool = False


def initial_state(model: Model, protocol: Protocol) -> State:
    status = np.where(model.dn0 < 0, STICK, OPEN).astype(np.int8)
    return State(dsig=float(protocol.points[0]), segment=0, u=np.zeros(model.dofs.n_dof),
                 dt=model.dt0.copy(), status=status, sgn=np.where(model.dt0 < 0, -1.0, 1.0))


@dataclass(frozen=True)
class RunOptions:
    """Options of a run.

    Parameters
    ----------
    linear_algebra : {"woodbury", "refactor"}
        ``"woodbury"`` (default) or ``"refactor"`` (reference: refactor at
        every open/close event).
    tolerances : Tolerances
    checkpoint_every : int
        Write a checkpoint every this many events (and at every turning
        point).  A checkpoint also restarts the factorisation, so a resumed
        run repeats the same arithmetic.
    control : str
        ``"stress"`` (the paper: the protocol is in dsig, a singular
        stiffness ends the run as a failure) or ``"strain"`` (the protocol
        is in the axial strain ``eps = -dLy/Ly0`` of the top wall, whose
        force becomes a reaction; the right wall keeps ``P0 Ly0``), so a run
        can pass a stress peak.
    wall_force : str
        ``"initial"`` (the paper's linearised Eq. 1: the wall loads on the
        prepared box) or ``"current"`` (``P0`` on the current box to first
        order, the load stiffness of :class:`pwl.system.model.Model`; stress
        control only).
    """

    linear_algebra: Mode = "woodbury"
    tolerances: Tolerances = field(default=DEFAULT)
    checkpoint_every: int = 500
    control: str = "stress"
    wall_force: str = "initial"

    def validate(self) -> None:
        if self.control not in ("stress", "strain"):
            raise PwlInputError("control", f"unknown control {self.control!r}", "use 'stress' or 'strain'")
        if self.wall_force not in ("initial", "current"):
            raise PwlInputError("wall_force", f"unknown wall force {self.wall_force!r}", "use 'initial' or 'current'")
        if self.wall_force == "current" and self.control != "stress":
            raise PwlInputError("wall_force", "the wall forces on the current box are a stress-control option",
                                "use wall_force='initial' (--wall-force initial) under strain control")
        if self.linear_algebra not in ("woodbury", "refactor"):
            raise PwlInputError("linear_algebra", f"unknown mode {self.linear_algebra!r}",
                                "use 'woodbury' or 'refactor'")
        if self.checkpoint_every < 1:
            raise PwlInputError("checkpoint_every", "must be >= 1")


class Sink(_Interface):
    """Where the loop sends its log rows and checkpoints (:mod:`pwl.path.runner`'s sinks)."""

    def piece(self, row: Row, start: State, end: State, rates: Rates) -> None: ...

    def events(self, rows: list[Row]) -> None: ...

    def checkpoint(self, state: State, extra: dict[str, Any] | None = None) -> None: ...


class Context:
    """What the loop needs besides the state: model, protocol, factor, sink."""

    def __init__(self, model: Model, protocol: Protocol, opts: RunOptions, sink: Sink) -> None:
        self.model, self.protocol, self.opts, self.sink = model, protocol, opts, sink
        self.tol = opts.tolerances
        self.rs: RateSolver | None = None
        self.max_residual = 0.0
        self.failure = ""
        self.failure_kind = ""  # "sample": the sample failed; "solver": the solver could not go on
        #: the first state with an unloaded disk (:func:`_branch_point`), None before it
        self.branch: dict[str, Any] | None = None
        self.seconds_before = 0.0
        self.t0 = time.perf_counter()
        self.costs = dict.fromkeys(COST_KEYS, 0.0)
        self.note: Callable[[str], object] | None = None  # note(text) inside a long event (pwl.path.runner.run)
        self._vksv_memo: list[tuple[Rates, np.ndarray, float]] = []  # [(rates, status, value)], the last two
        self._dn_memo: list[tuple[np.ndarray, np.ndarray]] = []  # [(u, dn)], the last two
        self._csr_rows: Any = None  # pwl.path.rates.csr_rows of the model, built at the first refresh
        self._forces_memo: tuple[Rates, np.ndarray, Forces] | None = None  # (rates, status, forces), the last
        self._rattler_memo: tuple[bytes, np.ndarray] | None = None  # (closed set, plain rattlers), the last
        #: the largest |entry| of c: a contact force change moves no dof by more than this times it
        #: ``mu Kn / Kt`` per contact (1 where Kt = 0): ``Vs = ratio Vn + sgn Vt`` (Eq. 8)
        self.slide_ratio = model.mu * model.kn / np.where(model.kt > 0, model.kt, 1.0)
        self.arm = float(max(np.abs(model.cn.data).max(initial=0.0), np.abs(model.ct.data).max(initial=0.0)))

    def vksv(self, rates: Rates, status: np.ndarray) -> float:
        """:func:`~pwl.path.observables.vksv` of a piece, kept for the last two
        (rates, status) objects: a piece's value is asked for by its piece
        row, by the change rows of the events at both of its ends."""
        for r, st, value in self._vksv_memo:
            if r is rates and st is status:
                return value
        value = vksv(self.model, rates, status)
        self._vksv_memo = [(rates, status, value)] + self._vksv_memo[:1]
        return value

    def dn(self, u: np.ndarray) -> np.ndarray:
        """``Dn = dn0 + cn^T u`` (read-only), kept for the last two ``u`` arrays:
        an event asks for its state's Dn about eight times (the piece row,
        the forces, the snaps, the rebalance test, the change rows, the next
        step).  States are never changed in place, so the array is the key."""
        for key, value in self._dn_memo:
            if key is u:
                return value
        value = self.model.dn0 + self.model.cnT @ u
        value.setflags(write=False)
        self._dn_memo = [(u, value)] + self._dn_memo[:1]
        return value

    def forces(self, s: State, rates: Rates) -> Forces:
        """:func:`~pwl.path.events.forces` of a state in the piece of ``rates``.
        The step and the status update of one event ask for the forces of two
        states with the same statuses (the same array) in the same piece: the
        second takes the rates ``dfn``, ``dft`` of the first."""
        memo = self._forces_memo
        like = memo[2] if memo is not None and memo[0] is rates and memo[1] is s.status else None
        f = forces(self.model, s.u, s.dt, s.status, rates, dn=self.dn(s.u), like=like)
        self._forces_memo = (rates, s.status, f)
        return f

    def plain_rattlers(self, closed: np.ndarray) -> np.ndarray:
        """The rattlers of a closed set by the plain rule
        (:func:`~pwl.system.contacts.find_rattlers_fast` without normals, as
        :func:`~pwl.path.observables.unloaded_disks` takes them), kept for the
        last closed set: stick/slip events keep it."""
        key = closed.tobytes()
        if self._rattler_memo is None or self._rattler_memo[0] != key:
            p = self.model.packing
            self._rattler_memo = (key, find_rattlers_fast(p.n_disks, p.contacts_i, p.contacts_j, closed,
                                                          self.model.frictional))
        return self._rattler_memo[1]

    def stress(self, s: State) -> float:
        """dsig of a state (its load under stress control, the top reaction under strain control)."""
        m = self.model
        if not m.strain_controlled:  # (no Dn needed: every row and piece asks)
            return float(s.dsig)
        return m.stress(self.dn(s.u), s.dt, s.status != OPEN, s.dsig)

    def applied(self, s: State) -> np.ndarray:
        """The force the walls apply at a state (:meth:`pwl.system.model.Model.applied_force`)."""
        return self.model.external_force(self.stress(s))

    def totals(self) -> dict[str, Any]:
        """Run totals a checkpoint carries so a resumed run's summary is complete."""
        return {"max_residual": self.max_residual, "failure": self.failure, "failure_kind": self.failure_kind,
                "first_branch_point": self.branch,
                "seconds": self.seconds_before + time.perf_counter() - self.t0,
                "costs": dict(self.costs)}

    def timed(self, key: str, fn: Callable[..., _T], *args: Any) -> _T:
        """``fn(*args)``, its wall time added to ``costs[key]``."""
        t = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self.costs[key] += time.perf_counter() - t

    def refresh(self, state: State) -> None:
        """Factor H_e afresh for the state's closed set (start, checkpoints)."""
        t = self.tol
        if self._csr_rows is None:
            self._csr_rows = csr_rows(self.model)
        self.rs = RateSolver(self.model, state.status, mode=self.opts.linear_algebra,
                             max_rank=t.refactor_rank, max_condition=t.refactor_condition,
                             pivot=t.pivot, rows=self._csr_rows)
        self.rs.where = (state.n_events, state.dsig)

    def direction(self, state: State) -> float:
        return self.protocol.direction(min(state.segment, self.protocol.n_segments - 1))

    def rates(self, state: State) -> Rates:
        assert self.rs is not None  # (refresh() sets it; solve() calls it first)
        return self.rs.rates(state.status, state.sgn, self.direction(state))


def _snap_sliding(model: Model, dn: np.ndarray, dt: np.ndarray, status: np.ndarray, sgn: np.ndarray) -> np.ndarray:
    """Put every sliding contact exactly on the Coulomb cone: ``Dt = sgn mu Fn / Kt``."""
    slip = status == SLIP
    out = dt.copy()
    out[slip] = sgn[slip] * model.mu[slip] * (-model.kn[slip] * dn[slip]) / model.kt[slip]
    return out


def _advance(ctx: Context, s: State, rates: Rates, step: float, target: float | None) -> State:
    """Linear update along the piece; logs the piece row (step 3 of the loop)."""
    m = ctx.model
    dsig1 = target if target is not None else s.dsig + rates.direction * step
    u1 = s.u + step * rates.v
    dt1 = s.dt + step * rates.ddt
    diss = s.dissipated + piece_dissipation(m, rates, s.status, s.sgn, s.dt, step)
    s1 = replace(s, dsig=float(dsig1), u=u1, dt=dt1, dissipated=diss, n_pieces=s.n_pieces + (step > 0))
    f1 = ctx.applied(s1)
    s1 = replace(s1, work=s.work + piece_work(m, rates, ctx.applied(s), f1, step))
    if step > 0:
        # the end states and rates let the sink split a piece at a cycle boundary (pwl.path.cycles)
        ctx.sink.piece(_piece_row(ctx, s, s1, rates, f1), s, s1, rates)
    return s1


def _piece_row(ctx: Context, s0: State, s1: State, rates: Rates, applied1: np.ndarray | None = None) -> Row:
    """The pieces.csv row of the piece from ``s0`` to ``s1`` (``applied1``: ``ctx.applied(s1)``)."""
    m, st = ctx.model, s0.status
    dn0, dn1 = ctx.dn(s0.u), ctx.dn(s1.u)
    closed = st != OPEN
    fr = closed & m.frictional
    slip = st == SLIP
    n_open, n_stick, n_slip = np.bincount(st, minlength=3)[[OPEN, STICK, SLIP]].tolist()
    fn, ft = -m.kn * dn1, -m.kt * s1.dt
    res = equilibrium_residual(m, dn1, s1.dt, st, s1.dsig, s1.u, applied1)
    ctx.max_residual = max(ctx.max_residual, res)
    vs = ctx.slide_ratio * rates.vn + s0.sgn * rates.vt
    dg = dgamma(m, rates.v)
    return {
        "index": s0.n_pieces, "segment": s0.segment, "dsig0": ctx.stress(s0), "dsig1": ctx.stress(s1),
        "load0": s0.dsig, "load1": s1.dsig,
        "gamma0": gamma(m, s0.u), "gamma1": gamma(m, s1.u),
        "t0": ctx.protocol.t_of(s0.segment, s0.dsig), "t1": ctx.protocol.t_of(s0.segment, s1.dsig),
        "k": stiffness(m, rates, st), "vksv": ctx.vksv(rates, st),
        "gv": float(-m.lx0 * rates.v[m.dofs.top] / dg),
        "n_stick": n_stick, "n_sliding": n_slip,
        "n_open": n_open, "ms": n_slip / max(int(np.count_nonzero(fr)), 1),
        "elastic_energy0": elastic_energy(m, dn0, s0.dt, st, s0.u),
        "elastic_energy1": elastic_energy(m, dn1, s1.dt, st, s1.u),
        "dissipated": s1.dissipated, "work": s1.work, "residual": res,
        "min_fn": float(fn[closed].min()) if closed.any() else 0.0,
        "min_fs": float((m.mu * fn - np.abs(ft))[fr].min()) if fr.any() else 0.0,
        "min_vs": float(vs[slip].min()) if slip.any() else 0.0,
        "dlx": float(s1.u[m.dofs.right]), "dly": float(s1.u[m.dofs.top]),
    }


_KIND = {(STICK, SLIP): "stick_to_slip", (SLIP, STICK): "slip_to_stick",
         (SLIP, SLIP): "slip_reversal"}


#: the status names of the logs, by status value
_NAME = {int(st): st.name.lower() for st in Status}


def _change_kind(old: int, new: int) -> str:
    if new == OPEN:
        return "open"
    if old == OPEN:
        return "close"
    return _KIND[(old, new)]


def _cause(a: int, kind: str, ev: Event, turning: bool) -> str:
    crossed = {"stick_to_slip": ("slip_plus", "slip_minus"), "open": ("open",), "close": ("close",)}
    if any(b == a and k in crossed.get(kind, ()) for b, k in ev.triggers):
        return "crossing"
    return "reversal" if turning else "pivot"


def _change_rows(ctx: Context, s_old: State, s_new: State, pre: Rates, post: Rates, ev: Event,
                 res: Resolution) -> list[Row]:
    """One log row per status change at this event, with Eqs. 23 and 30 (docs/theory.md)."""
    m = ctx.model
    changed = np.flatnonzero((s_old.status != s_new.status) |
                             ((s_new.status == SLIP) & (s_old.sgn != s_new.sgn)))
    dg_pre = dgamma(m, pre.v)
    k_pre, k_post = stiffness(m, pre, s_old.status), stiffness(m, post, s_new.status)
    dk_exact = ctx.vksv(post, s_new.status) - ctx.vksv(pre, s_old.status)
    dn = ctx.dn(s_new.u)
    rows: list[Row] = []
    base = _base_row(ctx, s_new, "", "", res, k_pre, k_post) if changed.size else None
    for a in changed:
        assert base is not None  # (changed is not empty)
        kind = _change_kind(int(s_old.status[a]), int(s_new.status[a]))
        sgn = s_new.sgn[a] if s_new.status[a] == SLIP else s_old.sgn[a]
        vn, vt = pre.vn[a] / dg_pre, pre.vt[a] / dg_pre
        row = dict(base, kind=kind, cause=_cause(int(a), kind, ev, ev.turning))
        row.update(contact=int(a), i=int(m.packing.contacts_i[a]), j=_body(m.packing.contacts_j[a]),
                   status=_NAME[int(s_new.status[a])],
                   vn=vn, vt=vt, sgn_dt=float(sgn), fn=float(-m.kn[a] * dn[a]) if kind != "open" else 0.0,
                   ft=float(-m.kt[a] * s_new.dt[a]), dk_exact=dk_exact)
        if m.frictional[a]:
            vs = m.mu[a] * m.kn[a] / m.kt[a] * vn + sgn * vt
            row.update(vs=vs)
            if kind == "stick_to_slip":
                row.update(dk_eq30=float(-m.kt[a] * vt * vs * sgn))
        rows.append(row)
    return rows


def _body(j: int) -> str | int:
    return WALL_NAMES[int(j)] if j < 0 else int(j)


def _base_row(ctx: Context, s: State, kind: str, cause: str, res: Resolution | None, k_pre: float,
              k_post: float) -> Row:
    m, st = ctx.model, s.status
    return {"event": s.n_events, "kind": kind, "cause": cause, "dsig": ctx.stress(s), "load": s.dsig,
            "gamma": gamma(m, s.u),
            "t": ctx.protocol.t_of(min(s.segment, ctx.protocol.n_segments - 1), s.dsig),
            "contact": -1, "k_before": k_pre, "k_after": k_post,
            "n_sliding": int(np.count_nonzero(st == SLIP)), "n_closed": int(np.count_nonzero(st != OPEN)),
            "method": res.method if res is not None else "", "pivots": res.pivots if res is not None else 0,
            "n_critical": int(res.critical.size) if res is not None else 0,
            "assignments": res.assignments if res is not None else 0}


def _snap_triggers(ctx: Context, s: State, ev: Event) -> State:
    """Put contacts whose friction root was hit exactly on the cone."""
    m, dt = ctx.model, s.dt.copy()
    dn = ctx.dn(s.u)
    for a, kind in ev.triggers:
        if kind in ("slip_plus", "slip_minus") and m.frictional[a]:
            sg = 1.0 if kind == "slip_plus" else -1.0
            dt[a] = sg * m.mu[a] * (-m.kn[a] * dn[a]) / m.kt[a]
    return replace(s, dt=dt)


def _apply(ctx: Context, s: State, res: Resolution) -> State:
    """Take the consistent statuses: reset springs of opened/closed contacts, snap sliders."""
    m = ctx.model
    was_open, now_open = s.status == OPEN, res.status == OPEN
    dt = np.where(was_open != now_open, 0.0, s.dt)
    dn = ctx.dn(s.u)
    dt = _snap_sliding(m, dn, dt, res.status, res.sgn)
    return replace(s, status=res.status.astype(np.int8), sgn=res.sgn, dt=dt)


def _rebalance(ctx: Context, before: State | None, after: State) -> tuple[State, list[Row]]:
    """Remove the force the event's new statuses added; ``(state, rows)``.

    Taking the consistent statuses moves contact forces by up to
    ``Tolerances.critical`` (:func:`_apply`: a slider snapped onto its cone,
    an opened contact's last force), and a few such steps on one disk can
    add up past ``Tolerances.equilibrium``, which is the same number.  When
    the largest change on a dof exceeds ``Tolerances.rebalance`` times the
    mean contact force, the piece's own linear response to the opposite
    force (:meth:`pwl.path.rates.RateSolver.response`, at the same load and with
    the same statuses) takes it away, and the sliders are put on their cones
    again.  The state moves by the order of the change over the stiffness;
    the move is logged as one event-level ``rebalance`` row at the state
    before it (as an ``instability`` row is), with the work the walls did
    and ``released = W - dE`` added to ``dissipated`` (the slip of the
    sliders, to first order), so the pieces and the energy balance chain
    through it (``pwl verify``).

    The dynamic rattlers cannot take a force (their dofs are pinned in
    ``H_e``): they are seated instead, translated until their carried
    contacts' gaps are zero (:func:`pwl.path.rates.carry` with ``offset = dn0``,
    as :func:`pwl.path.relax` seats them), and those contacts' springs reset, so
    that they carry nothing.

    ``before = None`` (after a jump, :func:`_jump`) removes the whole
    residual ``c K D + G u - f_ext`` instead: the relaxation's end state is an
    equilibrium only up to what the consistency step after it changed (a
    disk that becomes a rattler there stays pressed on its contacts: by
    9.8e-10 of the mean force on the left wall in the 6400-disk run of
    seed 1, which would be that run's largest residual).
    """
    m = ctx.model
    df = _force_added(ctx, before, after)
    if df is None:
        return after, []
    seated = _seated(ctx, after)
    closed = after.status != OPEN
    dn = ctx.dn(after.u)
    if seated is not after:
        df += m.contact_force(ctx.dn(seated.u), seated.dt, closed) - m.contact_force(dn, after.dt, closed)
    assert ctx.rs is not None  # (set by ctx.refresh)
    fix = ctx.rs.response(after.status, after.sgn, -df)  # (zero on the pinned dofs and a prescribed wall)
    u1 = seated.u + fix.v
    dt1 = _snap_sliding(m, ctx.dn(u1), seated.dt + fix.ddt, after.status, after.sgn)
    s1 = replace(after, u=u1, dt=dt1)
    work = float(0.5 * (ctx.applied(after) + ctx.applied(s1)) @ (u1 - after.u))
    e0 = elastic_energy(m, dn, after.dt, after.status, after.u)
    released = work - (elastic_energy(m, ctx.dn(u1), dt1, after.status, u1) - e0)
    row = _base_row(ctx, after, "rebalance", "snap", None, float("nan"), float("nan"))
    row.update(released=released)
    return replace(s1, work=after.work + work, dissipated=after.dissipated + released), [row]


def _force_added(ctx: Context, before: State | None, after: State) -> np.ndarray | None:
    """The force on the dofs that :func:`_rebalance` removes, shape (n_dof,),
    or None when it is within ``Tolerances.rebalance`` (see there)."""
    m, limit = ctx.model, ctx.tol.rebalance * ctx.model.force_scale
    dn = ctx.dn(after.u)
    if before is None:
        df = m.internal_force(dn, after.dt, after.status != OPEN, after.u) - ctx.applied(after)
    else:
        c0, c1 = before.status != OPEN, after.status != OPEN
        kdn = m.kn * dn
        dfn = np.where(c1, kdn, 0.0) - np.where(c0, kdn, 0.0)
        dft = np.where(c1, m.kt * after.dt, 0.0) - np.where(c0, m.kt * before.dt, 0.0)
        if ctx.arm * (np.abs(dfn).sum() + np.abs(dft).sum()) <= limit:
            return None  # no dof can have more (the usual case: round-off)
        df = m.cn @ dfn + m.ct @ dft
    if m.strain_controlled:
        df[m.dofs.top] = 0.0  # the reaction of the prescribed wall
    return df if np.abs(df).max() > limit else None


def _seated(ctx: Context, s: State) -> State:
    """The dynamic rattlers translated onto their carried contacts (gaps zero,
    :func:`pwl.path.rates.carry` with ``offset = dn0``), those springs reset."""
    assert ctx.rs is not None  # (set by ctx.refresh)
    carried = (s.status != OPEN) & ~ctx.rs.effective
    if not carried.any():
        return s
    u = carry(ctx.model, ctx.rs.rattler, s.u, carried, offset=ctx.model.dn0)
    return replace(s, u=u, dt=np.where(carried, 0.0, s.dt))


def _next(ctx: Context, s: State, rates: Rates) -> tuple[Event, float]:
    """Step 2: the exact travelled load to the next event."""
    m = ctx.model
    f = ctx.forces(s, rates)
    steps = candidate_steps(m, f, s.status, rates, ctx.tol)
    target = ctx.protocol.points[s.segment + 1]
    return next_event(steps, abs(target - s.dsig), ctx.tol, m.pressure), target


def _event(ctx: Context, s: State, pre: Rates, ev: Event) -> tuple[State, Rates, list[Row]]:
    """Step 4: consistent statuses at the event, the next piece's rates, log rows."""
    m = ctx.model
    if ev.turning:
        s = replace(s, segment=s.segment + 1)
    s = _snap_triggers(ctx, s, ev)
    direction = ctx.direction(s)
    assert ctx.rs is not None  # (set by ctx.refresh; _jump refreshes it)
    ctx.rs.where = (s.n_events, s.dsig)
    if s.segment >= ctx.protocol.n_segments:
        return replace(s, finished=True), pre, []  # the end of the protocol
    res = resolve(m, ctx.rs, ctx.forces(s, pre), s.status, s.sgn,
                  ev.triggers, direction, ctx.tol)
    ctx.costs["assignments"] += res.assignments
    ctx.costs["lcp_pivots"] += res.pivots
    jump_rows: list[Row] = []
    if not res.solved:
        s, res, jump_rows = _jump(ctx, s, pre, res, direction)
    s_new, fix_rows = _rebalance(ctx, None if jump_rows else s, _apply(ctx, s, res))
    post = ctx.rs.rates(s_new.status, s_new.sgn, direction, res.velocities)  # (a rebalance keeps them)
    rows = jump_rows + _change_rows(ctx, s, s_new, pre, post, ev, res) + fix_rows
    if ev.turning:
        rows.insert(0, _base_row(ctx, s_new, "reversal", "reversal", res, stiffness(m, pre, s.status),
                                 stiffness(m, post, s_new.status)))
    return replace(s_new, n_events=s.n_events + 1), post, rows


MAX_JUMPS = 20
#: Each further relaxation of one instability pushes this many times further
#: (:func:`_jump_step`).
JUMP_GROWTH = 10.0


class _NoEquilibrium(Exception):
    """No equilibrium near the current load: under stress control, the sample failed.

    ``degenerate``: the relaxations did find equilibria, only none with a
    consistent status set (``MAX_JUMPS`` in a row): the event solver cannot
    pass the spot, which says nothing of the sample's strength.
    """

    def __init__(self, message: str, degenerate: bool = False, undecided: int = 0, certified: bool = False) -> None:
        super().__init__(message)
        self.degenerate = degenerate
        self.undecided = undecided
        self.certified = certified


def _jump(ctx: Context, s: State, pre: Rates, res: Resolution, direction: float) -> tuple[State, Resolution, list[Row]]:
    """No consistent set: relax to a new equilibrium (pwl.path.relax), until one is consistent.

    A relaxation that leaves the statuses and the critical sets as an
    earlier one of this instability left them poses the same status problem
    (:func:`_problem_key`), whose search is not repeated.
    """
    m = ctx.model
    rows: list[Row] = []
    failed: dict[tuple[bytes, ...], Resolution] = {}
    for k in range(MAX_JUMPS):
        if ctx.note is not None:
            ctx.note(f"event {s.n_events}: no consistent status set at dsig/P0 = {s.dsig / m.pressure:+.4f}, "
                     f"relaxation {k + 1} (at most {MAX_JUMPS})")
        ctx.costs["relaxations"] += 1
        step = _jump_step(ctx, s, k)
        jump = ctx.timed("relaxation_seconds", relax, m, s.u, s.dt, s.status, s.sgn, s.dsig, direction, step)
        if jump is None and step < _jump_step(ctx, s, k + 1):
            continue  # the active set misses the jump from so close to the unstable state: push further
        if jump is None:
            raise _NoEquilibrium(f"event {s.n_events}: no consistent status set at dsig={s.dsig!r} "
                                 f"({res.reason}) and no equilibrium was found at loads up to "
                                 f"{step / m.pressure:.1e} P0 further", undecided=res.undecided,
                                 certified=bool(res.certificate))
        problem = _inadmissible(ctx, s, jump)
        if problem:
            raise SolverError(f"event {s.n_events}: the relaxation at dsig={s.dsig!r} reached a state that "
                              f"{problem}; the state is not written (a solver error, not a property of the "
                              "sample)")
        row = _base_row(ctx, s, "instability", "crossing", res, stiffness(m, pre, s.status), float("nan"))
        row.update(released=jump.released, contact=-1)
        old = s
        s = replace(s, u=jump.u, dt=jump.dt, status=jump.status, sgn=jump.sgn, dsig=jump.dsig,
                    work=s.work + jump.work, dissipated=s.dissipated + jump.released)
        rows.append(row)
        rows += _jump_rows(ctx, old, s, jump)
        try:
            ctx.refresh(s)
        except np.linalg.LinAlgError as exc:
            # a floppy all-stick structure at the relaxation's end: statuses the relaxation chose,
            # not a stiffness of the path (that of the last piece is in the row above)
            raise SolverError(f"event {old.n_events}: the relaxation at dsig={old.dsig!r} reached statuses "
                              f"whose all-stick stiffness is singular ({exc}); the state is not written (a "
                              "solver error, not a property of the sample)") from None
        zero = Rates(v=np.zeros(m.dofs.n_dof), vn=np.zeros(m.n_contacts), vt=np.zeros(m.n_contacts),
                     ddt=np.zeros(m.n_contacts), direction=direction)
        f = forces(m, s.u, s.dt, s.status, zero)
        key = _problem_key(m, f, s.status, s.sgn, ctx.tol)
        if key in failed:
            res = failed[key]  # an earlier relaxation's status problem: the same answer
            continue
        assert ctx.rs is not None  # (set by ctx.refresh above)
        res = resolve(m, ctx.rs, f, s.status, s.sgn, (), direction, ctx.tol)
        if res.solved:
            return s, res, rows
        failed[key] = res
    raise _NoEquilibrium(f"event {s.n_events}: {MAX_JUMPS} relaxations in a row at dsig={s.dsig!r} "
                         "never reached a state the path can leave", degenerate=True)


def _inadmissible(ctx: Context, s: State, jump: Jump) -> str:
    """What a relaxation's end state breaks ("" if nothing): the contact law, or the energy balance.

    At the tolerances of ``pwl verify``: on closed contacts ``Fn >= 0`` and
    ``Fs = mu Fn - |Ft| >= 0`` within ``critical`` times the mean contact
    force, and the released energy ``W - dE >= 0`` within ``rate`` times the
    elastic energy before the jump.  A state that breaks them is no
    equilibrium of the contact law, whatever the relaxation converged to.
    """
    m, tol = ctx.model, ctx.tol
    closed = jump.status != OPEN
    fn = -m.kn * (m.dn0 + m.cnT @ jump.u)
    ft = -m.kt * jump.dt
    slack = tol.critical * m.force_scale
    problems = []
    bad_fn = np.flatnonzero(closed & (fn < -slack))
    if bad_fn.size:
        problems.append(f"has {bad_fn.size} closed contacts in tension (contact {bad_fn[0]}: Fn = {fn[bad_fn[0]]:.3e})")
    bad_fs = np.flatnonzero(closed & m.frictional & (m.mu * fn - np.abs(ft) < -slack))
    if bad_fs.size:
        problems.append(f"has {bad_fs.size} contacts outside their friction cone (contact {bad_fs[0]}: "
                        f"Fs = {m.mu[bad_fs[0]] * fn[bad_fs[0]] - abs(ft[bad_fs[0]]):.3e})")
    e_before = elastic_energy(m, ctx.dn(s.u), s.dt, s.status, s.u)
    if not np.isfinite(jump.released) or jump.released < -tol.rate * e_before:
        problems.append(f"releases {jump.released:.3e} of energy (the elastic energy was {e_before:.3e})")
    return "; ".join(problems)


def _problem_key(model: Model, f: Forces, status: np.ndarray, sgn: np.ndarray, tol: Tolerances) -> tuple[bytes, ...]:
    """What the consistency step after a relaxation depends on (hashable).

    After ``ctx.refresh`` the rate solver is a function of the statuses, and
    :func:`pwl.path.consistency.resolve` (no triggers, one direction of travel)
    sees the forces only through :func:`pwl.path.consistency.critical_sets`; so
    two relaxations with equal keys pose the same problem and get the same
    answer.  At 6400 disks (seed 1, -0.1086 P0) the 20 relaxations of one
    instability pose few distinct problems, each search taking about 27 s:
    a replay of them takes 192 s with this memo, about 10 minutes without.
    """
    fric, branch, apex = critical_sets(model, f, status, sgn, (), tol)
    return tuple(np.ascontiguousarray(x).tobytes() for x in (status, sgn, fric, branch, apex))


def _jump_step(ctx: Context, s: State, k: int) -> float:
    """The load push of the ``k``-th relaxation (from 0) of one instability.

    ``jump_step * P0`` first, then ``JUMP_GROWTH`` times more each time, up
    to ``jump_step_max * P0`` and, beyond the first, to half the way to the
    protocol's next turning point (``Tolerances.jump_step`` says why).
    """
    t, p0 = ctx.tol, ctx.model.pressure
    first = t.jump_step * p0
    if k == 0:
        return first
    grown = min(first * JUMP_GROWTH ** k, t.jump_step_max * p0)
    if s.segment < ctx.protocol.n_segments:
        grown = min(grown, 0.5 * abs(ctx.protocol.points[s.segment + 1] - s.dsig))
    return max(grown, first)


def _jump_rows(ctx: Context, old: State, new: State, jump: Jump) -> list[Row]:
    m = ctx.model
    rows: list[Row] = []
    dn = ctx.dn(new.u)
    for a in jump.changed:
        row = _base_row(ctx, new, _change_kind(int(old.status[a]), int(new.status[a])), "jump",
                        None, float("nan"), float("nan"))
        row.update(contact=int(a), i=int(m.packing.contacts_i[a]), j=_body(m.packing.contacts_j[a]),
                   status=_NAME[int(new.status[a])], sgn_dt=float(new.sgn[a]),
                   fn=float(-m.kn[a] * dn[a]) if new.status[a] != OPEN else 0.0,
                   ft=float(-m.kt[a] * new.dt[a]))
        rows.append(row)
    return rows


def _fail(ctx: Context, s: State, rates: Rates, exc: np.linalg.LinAlgError | _NoEquilibrium) -> State:
    """End the run with a logged ``failure`` event (stress control: the sample failed)."""
    if ctx.model.strain_controlled and isinstance(exc, _NoEquilibrium):
        raise SolverError(str(exc)) from None
    k = stiffness(ctx.model, rates, s.status)
    ctx.sink.events([_base_row(ctx, s, "failure", "crossing", None, k, float("nan"))])
    kind = _failure_kind(ctx, exc, k)
    if isinstance(exc, np.linalg.LinAlgError):
        what, end = "the stiffness became singular", "the sample failed"
    elif exc.degenerate:
        what, end = ("the relaxations found equilibria but none with a consistent status set (a "
                     "degenerate instability this solver cannot pass, docs/limitations.md)",
                     "the run stopped; the sample did not fail there")
    elif kind == "solver":
        what, end = (f"the relaxation found no equilibrium beyond this load after a status problem that the "
                     f"solver could not prove unsolvable (its mixed LCP undecided; {exc.undecided} friction "
                     f"LCP(s) of the search undecided), at a tangent stiffness "
                     f"k/Kn = {k / float(np.mean(ctx.model.kn)):.3g} > 0",
                     "the run stopped; no failure of the sample is proved there")
    else:
        what, end = ("the relaxation found no equilibrium beyond this load (a snap-through or the "
                     "strength; --control strain follows the path past a peak)", "the sample failed")
    ctx.failure = f"{what} at dsig={s.dsig!r} ({exc}): {end}"
    ctx.failure_kind = kind
    return replace(s, finished=True, n_events=s.n_events + 1)


def _failure_kind(ctx: Context, exc: np.linalg.LinAlgError | _NoEquilibrium, k: float) -> str:
    """``"sample"`` where the sample failed, ``"solver"`` where the solver could not go on.

    Under stress control the sample fails where its tangent stiffness is at
    most zero (a singular stiffness), or where no equilibrium follows an
    instability whose status problem is proved to have no solution (the
    mixed LCP's certificate, :class:`pwl.path.consistency.Resolution`).
    No equilibrium after an unproved instability, at a positive tangent
    stiffness, proves nothing of the sample; nor do relaxations that find
    equilibria without a consistent status set.
    """
    if isinstance(exc, np.linalg.LinAlgError):
        return "sample"
    if exc.degenerate:
        return "solver"
    positive = k > ctx.tol.rate * float(np.mean(ctx.model.kn))
    return "sample" if exc.certified or not positive else "solver"


def _branch_point(ctx: Context, s: State) -> None:
    """Record the first state with an unloaded disk (:func:`pwl.path.observables.unloaded_disks`).

    From there on the quasi-static path is not unique (docs/limitations.md,
    "Branch points"): another solver, or this one under another summation
    order, may follow another continuation.  The run's summary names the
    event (``-1``: the initial state), its ``t`` and load, and the disks.
    """
    if ctx.branch is not None or s.finished:
        return
    disks = unloaded_disks(ctx.model, s.u, s.status, ctx.tol, dn=ctx.dn(s.u), rattlers=ctx.plain_rattlers)
    if disks.size:
        seg = min(s.segment, ctx.protocol.n_segments - 1)
        ctx.branch = {"event": s.n_events - 1, "t": ctx.protocol.t_of(seg, s.dsig), "dsig": ctx.stress(s),
                      "disks": disks.tolist()}


def solve(ctx: Context, s: State, progress: Callable[[State], object] | None = None) -> State:
    """Follow the path from ``s`` to the end of the protocol (or a failure) and return the final state.

    The loop: direction, step, linear update, status/factor update (module
    docstring).  ``progress(state)``, if given, is called after every event.
    Called by :func:`pwl.path.runner.run` and :func:`~pwl.path.runner.resume`,
    which validate the inputs first.
    """
    try:
        ctx.refresh(s)
        rates = ctx.rates(s)
    except np.linalg.LinAlgError as exc:  # a floppy mode in the packing itself
        zero = np.zeros(ctx.model.n_contacts)
        return _fail(ctx, s, Rates(np.zeros(ctx.model.dofs.n_dof), zero, zero, zero, 1.0), exc)
    stall, last_ck = 0, s.n_events
    _branch_point(ctx, s)
    while not s.finished:
        ev, target = ctx.timed("seconds_step", _next, ctx, s, rates)
        s = ctx.timed("seconds_linear_update", _advance, ctx, s, rates, ev.step,
                      target if ev.turning else None)
        try:
            s, rates, rows = ctx.timed("seconds_status_update", _event, ctx, s, rates, ev)
        except (np.linalg.LinAlgError, _NoEquilibrium) as exc:
            return _fail(ctx, s, rates, exc)
        ctx.timed("seconds_logging", ctx.sink.events, rows)
        _branch_point(ctx, s)
        stall = 0 if ev.step > 0 else stall + 1
        if stall > MAX_STALL:
            raise SolverError(f"event {s.n_events}: {stall} consecutive events at dsig={s.dsig!r} "
                              "without advancing the load (pivoting does not progress)")
        if s.n_events > ctx.tol.max_events:
            raise SolverError(f"event {s.n_events}: more than max_events={ctx.tol.max_events} events")
        if progress is not None:
            progress(s)
        if not s.finished and (ev.turning or s.n_events - last_ck >= ctx.opts.checkpoint_every):
            ctx.refresh(s)
            rates = ctx.rates(s)
            ctx.sink.checkpoint(s, ctx.totals())
            last_ck = s.n_events
    return s
