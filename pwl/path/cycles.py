"""Per-cycle observables, streamed: one ``cycles.csv`` row per completed protocol cycle.

Contract
--------
Protocol cycle ``k`` spans the cycle time ``t`` in ``[k, k + 1)``
(:meth:`pwl.system.protocol.Protocol.t_of`, the ``t0``/``t1`` of pieces.csv);
it is complete when the path reaches ``t = k + 1``.  :class:`CycleTracker`
is fed every piece (with the solver states at its two ends and its rates)
and every event row, in the order the solver logs them, and hands one row
(:data:`pwl.io.runlog.CYCLE_COLUMNS`) to its ``write`` callable per
completed cycle.  Nothing is stored per event: the tracker keeps the state
at the start of the current cycle and the running sums of that cycle,
which :meth:`CycleTracker.saved` gives to a checkpoint and
:meth:`CycleTracker.restored` takes back, so that a resumed run writes the
same rows as an uninterrupted one.

A cycle boundary inside a piece is found at the load :meth:`Protocol.load_of`
gives (``0.0`` for a sine); the state there is advanced from the piece's
start by the solver's own linear update (``u + step v``, ``Dt + step ddt``,
:func:`pwl.path.observables.piece_work` and
:func:`~pwl.path.observables.piece_dissipation`), so it is the state a run
whose protocol ended there would have, and the work, dissipation and
elastic energy there are exact (they are quadratic in the load along a
piece, not linear).  The elastic energy is the stored one of
:func:`~pwl.path.observables.elastic_energy`: with ``wall_force="current"``
it holds the load stiffness's ``P0 u_right u_top``, and the work is that of
the load-only ``f_ext``, so ``work = delta elastic + dissipated`` per cycle
under both wall loads.  A boundary at a piece's end is that end, before the
event logged there: the events at ``t = k`` belong to cycle ``k``.  Event
rows are counted in the cycle of their ``t`` (rows logged after the current
cycle started, in it at least); a boundary that a jump passed between two
pieces is taken at the start of the piece after the jump.

Each row also compares the cycle with the one before it, for
:mod:`pwl.path.limit`: its event sequence (the rows' :func:`~pwl.path.limit.event_key`
in log order, ``signature``) against the previous cycle's (``same_events``,
and ``dload``, how far apart the loads of the matched events are), and the
increment of the state between the two cycles' starts against the increment
before it (``dinc``).  The tracker keeps the event sequences of the current
and the previous cycle and the starts of the current and the previous
cycle, no more.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pwl.io.runlog import CYCLE_KINDS
from pwl.path.limit import compare_loads, event_key, signature
from pwl.path.observables import elastic_energy, gamma, piece_dissipation, piece_work
from pwl.path.rates import Rates
from pwl.path.solver import Row, State
from pwl.system.contacts import OPEN
from pwl.system.model import Model
from pwl.system.protocol import Protocol
from pwl.tolerances import LIMIT_STATE

__all__ = ["CycleTracker", "Boundary", "state_distance", "increment_distance", "CYCLE_ARRAYS", "ROT_DISKS"]

#: The arrays a checkpoint's ``.npz`` holds for the tracker: the state at the
#: start of the current cycle, and the ``u`` and ``Dt`` at the start of the
#: previous one (empty in cycle 0).
CYCLE_ARRAYS = ("cycle_u", "cycle_dt", "cycle_status", "cycle_prev_u", "cycle_prev_dt")

#: At most this many disks are named in a row's ``rot_disks``.
ROT_DISKS = 8

#: The scalar values of a :class:`Boundary`, in the order a checkpoint stores them.
_VALUES = ("t", "work", "dissipated", "elastic", "gamma", "dsig", "dlx", "dly")


@dataclass(frozen=True)
class Boundary:
    """The path at a cycle boundary ``t = k``.

    Attributes
    ----------
    t : float
        The cycle time (``k``).
    work, dissipated : float
        Cumulative external work and dissipation (slip plus released) since the start of the run (F·L).
    elastic : float
        Elastic energy (F·L).
    gamma, dsig : float
        Strain and stress (F/L) there.
    dlx, dly : float
        Right- and top-wall displacements (L).
    u, dt, status : ndarray
        The dof displacements, tangential springs and statuses.
    """

    t: float
    work: float
    dissipated: float
    elastic: float
    gamma: float
    dsig: float
    dlx: float
    dly: float
    u: np.ndarray
    dt: np.ndarray
    status: np.ndarray


def state_distance(model: Model, a: Boundary, b: Boundary) -> tuple[float, float, float, int]:
    """The distance of two states of a packing.

    Parameters
    ----------
    model : Model
    a, b : Boundary
        The two states.

    Returns
    -------
    du_trans : float
        ``max |u_b - u_a|`` over the x and y translations of the non-rattler disks, over the mean radius.
    du_rot : float
        ``max |r theta_b - r theta_a|`` over their rotation dofs (arc length), over the mean radius.
    ddt : float
        ``max |Dt_b - Dt_a|`` over the contacts, over the mean radius.
    dstatus : int
        The number of contacts whose status differs.
    """
    d = model.dofs.disk_dof[model.dofs.disk_dof >= 0]
    du = np.abs(b.u - a.u)
    r = model.length_scale
    trans = float(max(du[d].max(initial=0.0), du[d + 1].max(initial=0.0))) / r
    rot = float(du[d + 2].max(initial=0.0)) / r
    ddt = float(np.abs(b.dt - a.dt).max(initial=0.0)) / r
    return trans, rot, ddt, int(np.count_nonzero(a.status != b.status))


def increment_distance(model: Model, prev: Boundary, a: Boundary, b: Boundary) -> tuple[float, float, str]:
    """How the increment of the state from ``a`` to ``b`` compares with that from ``prev`` to ``a``.

    Parameters
    ----------
    model : Model
    prev, a, b : Boundary
        Three consecutive cycle starts.

    Returns
    -------
    dwall : float
        ``max(|dlx_b - dlx_a|, |dly_b - dly_a|)`` over the mean radius: the walls' drift.
    dinc : float
        ``max |(x_b - x_a) - (x_a - x_prev)|`` over every dof (translations,
        rotations ``r theta``, walls) and every tangential spring, over the mean radius.
    rot_disks : str
        The non-rattler disks whose rotation ``|r theta_b - r theta_a|`` exceeds
        :data:`~pwl.tolerances.LIMIT_STATE` of the mean radius, largest first,
        separated by ``;`` (at most :data:`ROT_DISKS`).
    """
    r = model.length_scale
    dwall = max(abs(b.dlx - a.dlx), abs(b.dly - a.dly)) / r
    dinc = max(float(np.abs((b.u - a.u) - (a.u - prev.u)).max(initial=0.0)),
               float(np.abs((b.dt - a.dt) - (a.dt - prev.dt)).max(initial=0.0))) / r
    return dwall, dinc, rotating_disks(model, a, b)


def rotating_disks(model: Model, a: Boundary, b: Boundary) -> str:
    """The disks whose rotation from ``a`` to ``b`` exceeds ``LIMIT_STATE`` radii, as ``rot_disks`` lists them."""
    disks = np.flatnonzero(model.dofs.disk_dof >= 0)
    rot = np.abs(b.u[model.dofs.disk_dof[disks] + 2] - a.u[model.dofs.disk_dof[disks] + 2]) / model.length_scale
    order = np.argsort(-rot, kind="stable")
    return ";".join(str(int(disks[i])) for i in order[:ROT_DISKS] if rot[i] > LIMIT_STATE)


class CycleTracker:
    """Running per-cycle sums of a run; writes one row per completed cycle.

    Parameters
    ----------
    model : Model
    protocol : Protocol
    write : callable
        Called as ``write(row)`` with each completed cycle's row (a dict keyed by
        :data:`pwl.io.runlog.CYCLE_COLUMNS`).
    start : State
        The state at ``t = 0`` (the run's initial state); ignored by :meth:`restored`.
    """

    def __init__(self, model: Model, protocol: Protocol, write: Callable[[Row], object], start: State) -> None:
        self.model, self.protocol, self.write = model, protocol, write
        self.cycle = 0
        self.start = self._boundary(start, 0.0)
        self.area = 0.0
        self.last = (self.start.gamma, self.start.dsig)  # the last (gamma, dsig) point of the path
        self.ms_max = 0.0
        #: du_trans, du_rot, ddt, dstatus, dwall, dinc, rot_disks of the current start (none for cycle 0)
        self.distance: list[Any] | None = None
        self.prev_start: Boundary | None = None  # the start of the previous cycle
        self.previous: tuple[list[list[Any]], list[float]] | None = None  # its event keys and loads
        self.amplitude = max(abs(float(p)) for p in protocol.points) or 1.0
        #: event counts per cycle index (a jump can log rows past a boundary before its cycle starts)
        self.counts: dict[int, dict[str, Any]] = {}
        #: the cycle of a reversal whose next piece (its ms goes to ms_reversals) is still to come
        self.after_reversal: int | None = None

    # ------------------------------------------------------------------
    # the state at a point of a piece
    # ------------------------------------------------------------------

    def _stress(self, u: np.ndarray, dt: np.ndarray, status: np.ndarray, load: float) -> float:
        """dsig at a state, as :meth:`pwl.path.solver.Context.stress` gives it."""
        m = self.model
        if not m.strain_controlled:
            return float(load)
        return m.stress(m.dn0 + m.cnT @ u, dt, status != OPEN, load)

    def _boundary(self, s: State, t: float) -> Boundary:
        m = self.model
        dn = m.dn0 + m.cnT @ s.u
        return Boundary(t=float(t), work=float(s.work), dissipated=float(s.dissipated),
                        elastic=elastic_energy(m, dn, s.dt, s.status, s.u), gamma=gamma(m, s.u),
                        dsig=self._stress(s.u, s.dt, s.status, s.dsig), dlx=float(s.u[m.dofs.right]),
                        dly=float(s.u[m.dofs.top]), u=s.u, dt=s.dt, status=s.status)

    def _inside(self, s0: State, rates: Rates, segment: int, t: float) -> Boundary:
        """The boundary at cycle time ``t`` inside the piece that starts at ``s0``: the solver's linear update."""
        m = self.model
        load = self.protocol.load_of(segment, t)
        step = abs(load - s0.dsig)
        u, dt = s0.u + step * rates.v, s0.dt + step * rates.ddt
        f0 = m.external_force(self._stress(s0.u, s0.dt, s0.status, s0.dsig))
        f1 = m.external_force(self._stress(u, dt, s0.status, load))
        s = State(dsig=load, segment=segment, u=u, dt=dt, status=s0.status, sgn=s0.sgn,
                  work=s0.work + piece_work(m, rates, f0, f1, step),
                  dissipated=s0.dissipated + piece_dissipation(m, rates, s0.status, s0.sgn, s0.dt, step))
        return self._boundary(s, t)

    # ------------------------------------------------------------------
    # the feed
    # ------------------------------------------------------------------

    def _to(self, point: tuple[float, float]) -> None:
        """Extend the path's trapezoid sum of ``dsig d gamma`` to ``point``."""
        (g0, s0), (g1, s1) = self.last, point
        self.area += 0.5 * (s0 + s1) * (g1 - g0)
        self.last = point

    def piece(self, row: Row, start: State, end: State, rates: Rates) -> None:
        """Take a piece: its log row and the states at its two ends (``end`` before the event there).

        Parameters
        ----------
        row : dict
            The piece's pieces.csv row.
        start, end : State
            The solver states at the piece's start and end.
        rates : Rates
            The piece's rates.
        """
        self._to((row["gamma0"], row["dsig0"]))
        if self.after_reversal is not None:  # the piece right after a reversal
            c = self.counts.setdefault(self.after_reversal, {"n_events": 0, "last_event": -1, "released": 0.0,
                                                             "keys": [], "loads": []})
            c.setdefault("ms_reversals", []).append(float(row["ms"]))
            self.after_reversal = None
        if row["t0"] < self.cycle + 1:
            self.ms_max = max(self.ms_max, row["ms"])
        while row["t1"] >= self.cycle + 1:
            t = float(self.cycle + 1)
            if row["t1"] == t:
                b = self._boundary(end, t)
            elif row["t0"] >= t:  # a jump carried the path past t: the boundary is the piece's start
                b = self._boundary(start, t)
            else:
                b = self._inside(start, rates, row["segment"], t)
            self._to((b.gamma, b.dsig))
            self._finish(b)
            self.ms_max = row["ms"] if row["t1"] > t else 0.0
        self._to((row["gamma1"], row["dsig1"]))

    def events(self, rows: list[Row]) -> None:
        """Take event rows: counted in the cycle of their ``t``."""
        for r in rows:
            c = self.counts.setdefault(max(math.floor(r["t"]), self.cycle), {"n_events": 0, "last_event": -1,
                                                                             "released": 0.0, "keys": [],
                                                                             "loads": []})
            first = r["event"] != c["last_event"]
            if first:
                c["n_events"] += 1
                c["last_event"] = r["event"]
            c["keys"].append(list(event_key(r, first)))
            c["loads"].append(float(r["load"]))
            if r["kind"] == "reversal":
                self.after_reversal = max(math.floor(r["t"]), self.cycle)
            if r["kind"] in CYCLE_KINDS:
                c[r["kind"]] = c.get(r["kind"], 0) + 1
            if r["kind"] in ("instability", "rebalance"):
                c["released"] += r["released"]

    def _finish(self, b: Boundary) -> None:
        """Write the row of the current cycle, which ends at ``b``; start the next one there."""
        a, c = self.start, self.counts.pop(self.cycle, {"released": 0.0})
        released = float(c.get("released", 0.0))
        keys, loads = c.get("keys", []), c.get("loads", [])
        self._to((a.gamma, a.dsig))  # close the loop
        row: Row = {"cycle": self.cycle, "t0": a.t, "t1": b.t, "n_events": c.get("n_events", 0),
                    **{f"n_{k}": c.get(k, 0) for k in CYCLE_KINDS},
                    "gamma0": a.gamma, "gamma1": b.gamma, "dgamma": b.gamma - a.gamma,
                    "dlx0": a.dlx, "dly0": a.dly, "dlx1": b.dlx, "dly1": b.dly,
                    "work": b.work - a.work, "dissipated": (b.dissipated - a.dissipated) - released,
                    "released": released, "delastic": b.elastic - a.elastic, "loop_area": self.area,
                    "ms_max": self.ms_max, "ms_reversals": ";".join(repr(x) for x in c.get("ms_reversals", []))}
        if self.distance is not None:
            row.update(zip(("du_trans", "du_rot", "ddt", "dstatus", "dwall", "dinc", "rot_disks"), self.distance))
        row.setdefault("rot_disks", "")
        if self.previous is not None:
            same, dload = compare_loads(keys, loads, *self.previous, self.amplitude)
            row.update({"same_events": int(same), "dload": "" if dload is None else dload})
        row["signature"] = signature(keys)
        self.write(row)
        trans, rot, ddt, dst = state_distance(self.model, a, b)
        dinc: float | str = ""  # no increment before the first one
        if self.prev_start is None:
            dwall = max(abs(b.dlx - a.dlx), abs(b.dly - a.dly)) / self.model.length_scale
            disks = rotating_disks(self.model, a, b)
        else:
            dwall, dinc, disks = increment_distance(self.model, self.prev_start, a, b)
        self.distance = [trans, rot, ddt, dst, dwall, dinc, disks]
        self.cycle += 1
        self.prev_start, self.previous = a, (keys, loads)
        self.start, self.area, self.last = b, 0.0, (b.gamma, b.dsig)

    # ------------------------------------------------------------------
    # checkpoints
    # ------------------------------------------------------------------

    def saved(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """What a checkpoint stores of the tracker: ``(arrays, scalars)`` (JSON-ready scalars)."""
        s, p = self.start, self.prev_start
        empty = np.zeros(0)
        arrays = dict(zip(CYCLE_ARRAYS, (s.u, s.dt, s.status, empty if p is None else p.u,
                                         empty if p is None else p.dt)))
        scalars = {"cycle": self.cycle, "start": [getattr(s, k) for k in _VALUES], "area": self.area,
                   "last": list(self.last), "ms_max": self.ms_max, "distance": self.distance,
                   "counts": {str(k): v for k, v in self.counts.items()},
                   "previous": None if self.previous is None else list(self.previous),
                   "after_reversal": self.after_reversal}
        return arrays, scalars

    @classmethod
    def restored(cls, model: Model, protocol: Protocol, write: Callable[[Row], object], state: State,
                 arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> CycleTracker:
        """The tracker a checkpoint saved (:meth:`saved`).

        Parameters
        ----------
        model, protocol, write
            As for the constructor.
        state : State
            The checkpoint's solver state (shapes only: the tracker's values come from the checkpoint).
        arrays, scalars : dict
            The checkpoint's arrays (:data:`CYCLE_ARRAYS` among them) and its ``cycles`` entry.

        Returns
        -------
        CycleTracker
        """
        t = cls(model, protocol, write, state)
        u, dt, status, pu, pdt = (np.asarray(arrays[k]) for k in CYCLE_ARRAYS)
        values = dict(zip(_VALUES, (float(x) for x in scalars["start"])))
        t.start = Boundary(**values, u=u, dt=dt, status=status)
        if pu.size:  # only u and dt of the previous start are used (increment_distance)
            t.prev_start = replace(t.start, u=pu, dt=pdt)
        p = scalars["previous"]
        t.previous = None if p is None else ([list(k) for k in p[0]], [float(x) for x in p[1]])
        t.cycle, t.area, t.ms_max = int(scalars["cycle"]), float(scalars["area"]), float(scalars["ms_max"])
        g, sg = (float(x) for x in scalars["last"])
        t.last = (g, sg)
        d = scalars["distance"]
        t.distance = None if d is None else [float(d[0]), float(d[1]), float(d[2]), int(d[3]), float(d[4]),
                                             "" if d[5] == "" else float(d[5]), str(d[6])]
        t.counts = {int(k): dict(v) for k, v in scalars["counts"].items()}
        a = scalars.get("after_reversal")
        t.after_reversal = None if a is None else int(a)
        return t
