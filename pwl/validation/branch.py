"""A finished run against the small-step reference, judged up to its first branch point.

Contract
--------
:func:`check_reference` reads a finished, stress-controlled run directory
(``run.json`` for the packing and the protocol, ``pieces.csv`` and
``events.csv`` for the event-driven path), reruns the packing with the
small-step incremental reference of :mod:`pwl.validation.reference`
(:func:`~pwl.validation.reference.incremental_path`, ``N`` equal steps per protocol
segment, no event detection) and compares:

* **gamma deviation**: the largest ``|gamma_ref - gamma_event|`` at the
  reference's grid loads, the event-driven gamma interpolated linearly
  within its piece (pieces.csv);
* **sliding-count mismatches**: the grid loads, at the end of steps that
  neither contain an event load nor lie next to one, where the reference's
  number of sliding contacts differs from the piece's ``n_sliding``.  (An
  ``O(h)`` error in a tangential spring, from a slip->stick change inside
  a step, moves the reference's later events by up to about a step; the
  rule is :func:`pwl.validation.reference.counts_compared`.)

The bound: the reference is exact at its grid points for steps without a
status change, and for steps whose only changes are stick->slip, openings
or reversals on a grid point; a slip->stick change or a closure inside a
step charges the tangential spring with ``O(h)`` of motion (module
docstring of :mod:`pwl.validation.reference`).  The documented bound is the kink bound
of ``tests/test_reference.py``:

    bound = (s_max - s_min) * h / 4 + 1e-9 * gamma_scale

with ``s`` the piece slopes ``dgamma/ddsig`` of the event-driven path, ``h``
the largest reference step and ``gamma_scale`` the largest ``|gamma|`` of the
run.

Branch points.  Where the event-driven path leaves a disk *unloaded*
(:func:`pwl.path.observables.unloaded_disks`: in the load-bearing structure,
every closed contact at zero force), statics no longer fixes that disk's
motion, nor the load at which it takes load again: the quasi-static
problem has more than one solution from there on, and the reference's
finite steps may follow another one than the event solver's rule (the
known limits in the docstring of :mod:`pwl.validation.reference`: seeds 6 and 7 of
25 disks).  The event path is rerun in memory (``run.json``; the runs
are small) to find the first such event, the *branch point*
(:func:`first_branch`).  The bound and the counts are then judged on the
grid loads before the reference step that contains it
(:func:`judged_grid`); the deviation after it is printed, not judged.
Without a branch point the whole path is judged.

The command exits 0 when the judged deviation is within the bound *and* no
judged sliding count differs away from events, 1 otherwise; a user mistake (not a
run directory, an unfinished or strain-controlled run, a run with
``wall_force="current"``, more than
:data:`MAX_DISKS` disks, ``--steps`` < 1, a reference that cannot follow the
path at that step) raises :class:`pwl.errors.PwlInputError` (exit 2).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pwl.analysis.rundir import open_run
from pwl.errors import PwlInputError, SolverError
from pwl.tolerances import BISECTION_RTOL, KINK_FLOOR, KINK_MARGIN
from pwl.validation import MAX_DISKS

if TYPE_CHECKING:
    from pwl.path.solver import RunOptions, State
    from pwl.system.packing import Packing
    from pwl.system.protocol import Protocol

__all__ = ["MAX_DISKS", "Branch", "CheckResult", "check_reference", "first_branch", "judged_grid"]



@dataclass(frozen=True)
class Branch:
    """The first event after which the event-driven path leaves a disk unloaded.

    Attributes
    ----------
    event : int
        Event number (events.csv); -1 for the initial state.
    segment : int
        Protocol segment of the state after the event.
    load : float
        dsig of that state.
    disks : tuple of int
        The unloaded disks (:func:`pwl.path.observables.unloaded_disks`).
    """

    event: int
    segment: int
    load: float
    disks: tuple


@dataclass
class CheckResult:
    """Outcome of :func:`check_reference`.

    ``deviation``, ``mismatches`` and ``checked`` are over the *judged*
    grid loads (all of them without a branch point, else those before
    the reference step that contains it); ``deviation_all`` over every
    grid load.
    """

    steps: int
    h: float
    deviation: float           # largest |gamma_ref - gamma_event| at the judged grid loads
    deviation_load: float      # where it occurs
    bound: float
    gamma_scale: float
    mismatches: list = field(default_factory=list)  # (load, n_sliding ref, n_sliding event)
    checked: int = 0           # judged grid loads checked for the sliding count
    branch: Branch | None = None
    deviation_all: float = 0.0  # largest deviation at any grid load, beyond a branch point too
    mismatches_beyond: list = field(default_factory=list)  # count mismatches beyond the branch point
    checked_beyond: int = 0
    judged: int = 0            # grid loads judged
    grid: int = 0              # grid loads in all

    @property
    def passed(self) -> bool:
        return self.deviation <= self.bound and not self.mismatches

    def text(self) -> str:
        lines = [f"reference: {self.steps} steps per segment (h = {self.h:.6g})"]
        if self.branch is not None:
            b = self.branch
            lines += [f"branch point: after event {b.event} (dsig = {b.load:.9g}, segment {b.segment}) "
                      f"disk(s) {', '.join(map(str, b.disks))} carry no load but are not rattlers; the "
                      "quasi-static path is not unique beyond it",
                      f"judged: the {self.judged} of {self.grid} grid loads before the reference step "
                      "that contains it"]
        lines += [f"largest gamma deviation at the judged grid loads: {self.deviation:.3e} at dsig = "
                  f"{self.deviation_load:.9g} (bound {self.bound:.3e}; gamma scale {self.gamma_scale:.3e})",
                  f"sliding count differs at {len(self.mismatches)} of {self.checked} judged grid loads "
                  "away from event loads"]
        for load, nr, ne in self.mismatches[:5]:
            lines.append(f"  dsig = {load:.9g}: reference {nr} sliding, event-driven {ne}")
        if self.branch is not None:
            agree = self.deviation_all <= self.bound and not self.mismatches_beyond
            lines.append(f"beyond the branch point (not judged): largest gamma deviation "
                         f"{self.deviation_all:.3e}, sliding count differs at {len(self.mismatches_beyond)} "
                         f"of {self.checked_beyond} grid loads: the two paths "
                         + ("agree there too" if agree else "part there"))
        lines.append("PASS" if self.passed else "FAIL")
        return "\n".join(lines)


def first_branch(packing: Packing, protocol: Protocol, options: RunOptions | None = None) -> Branch | None:
    """Rerun the event-driven path in memory and return its first branch point.

    The states after every event are examined with
    :func:`pwl.path.observables.unloaded_disks` (the initial state first);
    ``None`` if no state of the path has an unloaded disk.
    """
    from pwl.path.observables import unloaded_disks
    from pwl.path.runner import run
    from pwl.path.solver import initial_state
    from pwl.system.model import build_model
    from pwl.tolerances import DEFAULT
    model = build_model(packing)
    tol = options.tolerances if options is not None else DEFAULT
    found: list[Branch] = []

    class _Found(Exception):
        """The first branch point is found: the rest of the path is not needed."""

    def look(state: State, event: int) -> None:
        disks = unloaded_disks(model, state.u, state.status, tol)
        if disks.size:
            found.append(Branch(event=event, segment=int(state.segment), load=float(state.dsig),
                                disks=tuple(int(d) for d in disks)))
            raise _Found()

    try:
        look(initial_state(model, protocol), -1)
        run(packing, protocol, options=options, progress=lambda s: look(s, int(s.n_events) - 1))
    except _Found:
        pass
    return found[0] if found else None


def judged_grid(loads: np.ndarray, seg: np.ndarray, points: np.ndarray, branch: Branch | None,
                tol: float) -> np.ndarray:
    """Grid loads before the reference step that contains ``branch``.

    Parameters
    ----------
    loads, seg : ndarray, shape (K,)
        Grid loads and their segments (:func:`pwl.validation.reference.protocol_loads`;
        segment -1 is the start).
    points : ndarray
        The protocol's turning points.
    branch : Branch or None
    tol : float
        Load tolerance: a grid load within it of the branch load is not
        before it.

    Returns
    -------
    ndarray of bool, shape (K,)
        All true without a branch point.
    """
    loads, seg = np.asarray(loads, dtype=float), np.asarray(seg)
    if branch is None:
        return np.ones(loads.size, dtype=bool)
    pts = np.asarray(points, dtype=float)
    s = min(branch.segment, pts.size - 2)
    direction = np.sign(pts[s + 1] - pts[s])
    return (seg < s) | ((seg == s) & ((branch.load - loads) * direction > tol))


def _float_col(cols, name):
    return np.array([float(x) for x in cols[name]])


def _load_run(rundir: Path):
    """``(packing, protocol, options, pieces, events)`` of a finished, checkable run."""
    run = open_run(rundir)
    for name in ("pieces.csv", "events.csv", "summary.json"):
        if not run.has(name):
            raise PwlInputError(str(rundir), f"has no {name}: the run is not finished",
                                "finish it with pwl run --resume first")
    packing, protocol, options = run.setup()
    control = options.control
    summary = run.summary() or {}
    pieces, events = run.log("pieces").raw(), run.log("events").raw()
    if control != "stress":
        raise PwlInputError("control", f"the run is {control}-controlled",
                            "check-reference follows stress-controlled runs only")
    if options.wall_force != "initial":
        raise PwlInputError("wall_force", f"the run's wall loads act on the {options.wall_force} box",
                            "check-reference follows runs with the wall loads on the initial box only")
    if not summary.get("finished", False):
        raise PwlInputError(str(rundir), "the run is not finished", "finish it with pwl run --resume")
    kinds = set(events.get("kind", []))
    for bad in ("failure", "instability"):
        if bad in kinds:
            raise PwlInputError(str(rundir), f"the run has a {bad} event, which the small-step "
                                "reference does not follow", "check a run below the strength of the sample")
    if packing.n_disks > MAX_DISKS:
        raise PwlInputError("packing", f"{packing.n_disks} disks: the small-step reference is for at "
                            f"most {MAX_DISKS} disks", "check a smaller run, e.g. pwl prepare --disks 20")
    return packing, protocol, options, pieces, events


def _piece_arrays(pieces):
    return {k: (_float_col(pieces, k) if k != "segment" else np.array([int(x) for x in pieces[k]]))
            for k in ("segment", "dsig0", "dsig1", "gamma0", "gamma1", "n_sliding")}


def _event_value(P, segment, x):
    """(gamma, n_sliding) of the event-driven path at load x on ``segment``."""
    sel = np.flatnonzero(P["segment"] == segment)
    for q in sel:
        a, b = P["dsig0"][q], P["dsig1"][q]
        lo, hi = min(a, b), max(a, b)
        slack = BISECTION_RTOL * max(abs(lo), abs(hi))
        if hi > lo and lo - slack <= x <= hi + slack:
            g = P["gamma0"][q] + (P["gamma1"][q] - P["gamma0"][q]) * (x - a) / (b - a)
            return float(g), int(P["n_sliding"][q])
    return None


def check_reference(rundir: str | Path, steps: int = 100) -> CheckResult:
    """Compare a finished run with the small-step reference (see the module docstring)."""
    from pwl.validation.reference import counts_compared, incremental_path, protocol_loads
    if int(steps) < 1:
        raise PwlInputError("steps", f"must be >= 1, got {steps}", "e.g. steps=100")
    packing, protocol, options, pieces, events = _load_run(Path(rundir))
    if not pieces or not pieces.get("segment"):
        raise PwlInputError(str(rundir), "pieces.csv is empty", "rerun pwl run")
    branch = first_branch(packing, protocol, options)
    P = _piece_arrays(pieces)
    loads, seg = protocol_loads(protocol, int(steps))
    try:
        ref = incremental_path(packing, loads)
    except SolverError as exc:
        raise PwlInputError("steps", f"the small-step reference cannot follow the path at {steps} "
                            f"steps per segment ({exc})", "try another number of steps") from None
    pts = np.asarray(protocol.points, dtype=float)
    h = float(np.max(np.abs(np.diff(pts)))) / int(steps)
    ev_loads = np.array([float(x) for x in events.get("dsig", [])])
    tol = options.tolerances.event_tie * packing.pressure
    compared = counts_compared(loads, ev_loads, tol)
    judged = judged_grid(loads, seg, pts, branch, tol)
    dev, dev_load, dev_all = 0.0, float(loads[0]), 0.0
    counted: dict[bool, list[Any]] = {True: [[], 0], False: [[], 0]}  # judged / beyond: (mismatches, checked)
    for k, (x, s) in enumerate(zip(loads, seg)):
        got = _event_value(P, max(int(s), 0), float(x))
        if got is None:
            raise PwlInputError(str(rundir), f"pieces.csv does not cover dsig = {x!r} on segment {s}",
                                "rerun pwl run")
        d = abs(ref[k].gamma - got[0])
        dev_all = max(dev_all, d)
        if judged[k] and d > dev:  # beyond the branch point: reported, not judged
            dev, dev_load = d, float(x)
        if not compared[k]:  # away from events only (pwl.validation.reference.counts_compared)
            continue
        tally = counted[bool(judged[k])]
        tally[1] += 1
        if ref[k].n_sliding != got[1]:
            tally[0].append((float(x), ref[k].n_sliding, got[1]))
    (mismatches, checked), (beyond, checked_beyond) = counted[True], counted[False]
    dsig = P["dsig1"] - P["dsig0"]
    ok = dsig != 0
    slopes = (P["gamma1"] - P["gamma0"])[ok] / dsig[ok]
    spread = float(slopes.max() - slopes.min()) if slopes.size else 0.0
    scale = float(max(np.abs(P["gamma0"]).max(), np.abs(P["gamma1"]).max()))
    bound = spread * h / 4 * (1 + KINK_MARGIN) + KINK_FLOOR * scale
    return CheckResult(steps=int(steps), h=h, deviation=float(dev), deviation_load=dev_load, bound=bound,
                       gamma_scale=scale, mismatches=mismatches, checked=checked, branch=branch,
                       deviation_all=float(dev_all), judged=int(judged.sum()), grid=int(loads.size),
                       mismatches_beyond=beyond, checked_beyond=checked_beyond)
