"""Public entry point of a run: validate, set up the sink, call the solver.

Contract
--------
:func:`run` follows a packing along a protocol and returns a
:class:`RunResult`; with ``outdir`` it streams the logs there (see
:mod:`pwl.io.runlog` and docs/formats.md) and :func:`resume` continues a killed
run from its last checkpoint with a bit-identical log.
"""
from __future__ import annotations

import os
import platform
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pwl.errors import PwlInputError
from pwl.io.runlog import (
    CYCLE_COLUMNS,
    EVENT_COLUMNS,
    PIECE_COLUMNS,
    RECOVER,
    CsvLog,
    load_checkpoint,
    log_problems,
    read_json,
    save_checkpoint,
    write_json,
)
from pwl.path.cycles import CycleTracker
from pwl.path.limit import HOLD, LimitWatch, Verdict
from pwl.path.observables import elastic_energy
from pwl.path.rates import Rates
from pwl.path.solver import Context, Row, RunOptions, State, initial_state, solve
from pwl.system.model import Model, build_model
from pwl.system.packing import Packing
from pwl.system.protocol import PACKING_LOAD, Protocol
from pwl.tolerances import Tolerances
from pwl.version import __version__

__all__ = ["run", "resume", "RunResult", "state_at_event", "replay_to_event", "run_setup", "run_until",
           "check_outdir", "initial_residual", "verdict_dict"]

#: A run directory's path, as :func:`run` and :func:`resume` take it.
PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class RunResult:
    """What :func:`run` and :func:`resume` return.

    Parameters
    ----------
    events, pieces : list of dict
        The log rows (as written to events.csv / pieces.csv) of this call:
        after :func:`resume`, only the rows it added; empty when the run
        was asked not to keep them (``keep_rows=False``, the logs are then
        on disk only and memory does not grow with the number of events).
    summary : dict
        As written to summary.json.
    state : State
        The final solver state.
    cycles : list of dict
        The rows of cycles.csv (one per completed protocol cycle,
        :mod:`pwl.path.cycles`) this call wrote, kept as ``events`` are.
    verdict : Verdict or None
        How the run ends, cycle by cycle (:mod:`pwl.path.limit`), over all its
        cycles (a resumed run's earlier ones included); None for a resumed
        run whose checkpoint has no cycles.csv.
    """

    events: list[Row]
    pieces: list[Row]
    summary: dict[str, Any]
    state: State
    cycles: list[Row] = field(default_factory=list)
    verdict: Verdict | None = None


class _MemorySink:
    """Keeps the rows in memory; ``tracker`` (set by the runner) makes the per-cycle rows."""

    def __init__(self) -> None:
        self.events_rows: list[Row] = []
        self.piece_rows: list[Row] = []
        self.cycle_rows: list[Row] = []
        self.tracker: CycleTracker | None = None
        self.watch: LimitWatch | None = None  # the verdict, fed every cycle row

    def cycle(self, row: Row) -> None:
        self.cycle_rows.append(row)
        if self.watch is not None:
            self.watch.feed(row)

    def piece(self, row: Row, start: State, end: State, rates: Rates) -> None:
        row["index"] = len(self.piece_rows)
        self.piece_rows.append(row)
        if self.tracker is not None:
            self.tracker.piece(row, start, end, rates)

    def events(self, rows: list[Row]) -> None:
        for r in rows:
            r["index"] = len(self.events_rows)
            self.events_rows.append(r)
        if self.tracker is not None:
            self.tracker.events(rows)

    def checkpoint(self, state: State, extra: dict[str, Any] | None = None) -> None:
        pass

    def close(self) -> None:
        pass


class _DirSink(_MemorySink):
    """Streams rows to CSV (and keeps them if ``keep``), writes checkpoints."""

    def __init__(self, outdir: Path, rows: tuple[int, int, int | None] | None = None, keep: bool = True,
                 records: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.outdir, self.keep = outdir, keep
        self._arrays: str | None = None  # the checkpoint's array file, once this sink has written one
        ev_rows, pc_rows, cy_rows = rows if rows else (None, None, None)
        records = records or {}
        # every log is checked before any is cut back or written
        self.ev = CsvLog(outdir / "events.csv", EVENT_COLUMNS, rows=ev_rows, record=records.get("events.csv"))
        self.pc = CsvLog(outdir / "pieces.csv", PIECE_COLUMNS, rows=pc_rows, record=records.get("pieces.csv"))
        # a resumed run whose checkpoint records no cycles.csv (a run directory without one) goes on without one
        self.cy = None if rows and cy_rows is None else CsvLog(
            outdir / "cycles.csv", CYCLE_COLUMNS, rows=cy_rows, record=records.get("cycles.csv"), batch=1)

    def cycle(self, row: Row) -> None:
        if self.keep:
            self.cycle_rows.append(row)
        if self.cy is not None:
            self.cy.write(row)
        if self.watch is not None:
            self.watch.feed(row)

    def piece(self, row: Row, start: State, end: State, rates: Rates) -> None:
        row["index"] = self.pc.rows
        if self.keep:
            self.piece_rows.append(row)
        self.pc.write(row)
        if self.tracker is not None:
            self.tracker.piece(row, start, end, rates)

    def events(self, rows: list[Row]) -> None:
        for r in rows:
            r["index"] = self.ev.rows
            if self.keep:
                self.events_rows.append(r)
            self.ev.write(r)
        if self.tracker is not None:
            self.tracker.events(rows)

    def checkpoint(self, state: State, extra: dict[str, Any] | None = None) -> None:
        self.ev.flush()
        self.pc.flush()
        arrays = {"u": state.u, "dt": state.dt, "status": state.status, "sgn": state.sgn}
        logs = {"events.csv": self.ev.record(), "pieces.csv": self.pc.record()}
        cycles: dict[str, Any] = {}
        if self.cy is not None and self.tracker is not None:
            self.cy.flush()
            logs["cycles.csv"] = self.cy.record()
            cycle_arrays, saved = self.tracker.saved()
            arrays.update(cycle_arrays)
            cycles = {"n_cycle_rows": self.cy.rows, "cycles": saved}
        scalars = {"dsig": state.dsig, "segment": state.segment, "work": state.work,
                   "dissipated": state.dissipated, "n_events": state.n_events,
                   "n_pieces": state.n_pieces, "finished": state.finished,
                   "n_events_rows": self.ev.rows, "n_piece_rows": self.pc.rows, **cycles,
                   "logs": logs, **(extra or {})}
        self._arrays = save_checkpoint(self.outdir, arrays, scalars, self._arrays)

    def close(self) -> None:
        self.ev.close()
        self.pc.close()
        if self.cy is not None:
            self.cy.close()


def _validate(packing: object, protocol: object, options: RunOptions) -> None:
    if not isinstance(packing, Packing):
        raise PwlInputError("packing", f"expected a pwl Packing, got {type(packing).__name__}",
                            "use pwl.prepare(...) or pwl.load_packing(path)")
    if not isinstance(protocol, Protocol):
        raise PwlInputError("protocol", "expected a pwl Protocol", "use pwl.sine(A, cycles) or pwl.points([0, ...])")
    if len(protocol.points) < 2:
        raise PwlInputError("protocol", f"has {len(protocol.points)} turning points, a run needs at least two",
                            "use pwl.sine(A, cycles) or pwl.points([0, ...])")
    # the solver starts at the protocol's first point from the packing's state, which is at load 0
    if protocol.points[0] != PACKING_LOAD:
        raise PwlInputError("protocol", f"starts at {float(protocol.points[0])!r}, not at the packing's load "
                            f"{PACKING_LOAD!r} (a packing is in equilibrium at dsig = 0)",
                            "start the turning points at 0, e.g. pwl.points([0, 0.2, 0])")
    options.validate()


def check_outdir(outdir: PathLike, field: str = "outdir", resume_with: str = "pwl.resume(outdir)") -> None:
    """Refuse a run directory that cannot receive a new run, before anything is computed or written.

    A new run goes into a new or an empty directory; an existing run is
    continued by a resume, never written over.

    Parameters
    ----------
    outdir : path
        The run directory asked for.
    field : str
        The name the error gives it: the argument ``"outdir"``, or the CLI's ``"--output"``.
    resume_with : str
        How the fix says to continue a run found there.

    Raises
    ------
    PwlInputError
        If ``outdir`` exists and is not a directory, holds a run (``run.json``),
        is a non-empty directory, or its nearest existing parent is not writable.
    """
    path = Path(outdir)
    if path.exists() and not path.is_dir():
        raise PwlInputError(field, f"{str(path)!r} exists and is not a directory",
                            "give a new or empty directory for the run")
    if path.is_dir():
        if (path / "run.json").exists():
            raise PwlInputError(field, f"{str(path)!r} already holds a run",
                                f"continue it with {resume_with}, or choose a new directory")
        if any(path.iterdir()):
            raise PwlInputError(field, f"{str(path)!r} is not empty and is not a run directory",
                                f"give a new or empty directory; an existing run is continued with {resume_with}")
    parent = path.absolute()
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise PwlInputError(field, f"cannot create {str(path)!r}: {str(parent)!r} is not a writable directory",
                            "choose another path")


def run(packing: Packing, protocol: Protocol, *, outdir: PathLike | None = None, options: RunOptions | None = None,
        progress: Callable[[State], object] | None = None, keep_rows: bool = True,
        note: Callable[[str], object] | None = None, until_settled: int | None = None) -> RunResult:
    """Follow the exact quasi-static path of a packing along a protocol.

    Parameters
    ----------
    packing : Packing
        A packing in equilibrium (e.g. from :func:`pwl.prepare`).
    protocol : Protocol
        Load path of dsig (e.g. :func:`pwl.system.protocol.sine`); a
        relative one (:func:`pwl.sine`, :func:`pwl.points`) is resolved
        against the packing's pressure first (:meth:`Protocol.absolute`).
    outdir : path, optional
        Run directory: a new or an empty directory (created if missing,
        :func:`check_outdir`); an existing run is continued by :func:`resume`.
    options : RunOptions, optional
    progress : callable, optional
        Called as ``progress(state)`` after every event.
    keep_rows : bool, default True
        With ``outdir``, False keeps the log rows on disk only (the CLI's
        choice), so that memory stays proportional to the packing.
    note : callable, optional
        Called as ``note(text)`` inside a long event: before each
        relaxation of an instability (an event of a large packing can spend
        minutes in its consistency searches and relaxations,
        docs/limitations.md), so a progress display can say so.
    until_settled : int, optional
        Stop once the verdict of :mod:`pwl.path.limit` has held for this many
        cycles (its ``hold``): after the event that ends the piece in which
        the last of them completes; the run is then finished, its summary's
        ``stopped`` is ``"settled"``.  None runs the whole protocol.  Recorded
        in run.json (``until``), so a resume and ``pwl verify`` stop alike.

    Returns
    -------
    RunResult

    Raises
    ------
    PwlInputError
        A packing or protocol of the wrong type, a protocol that does not
        start at the packing's load 0, an unusable ``outdir``, a packing
        not in equilibrium (:func:`initial_residual`), or an ``until_settled``
        below 1.
    """
    options = options or RunOptions()
    _validate(packing, protocol, options)
    if until_settled is not None and (isinstance(until_settled, bool) or not isinstance(until_settled, int)
                                      or until_settled < 1):
        raise PwlInputError("until_settled", f"must be a whole number of cycles >= 1, got {until_settled!r}",
                            f"e.g. {HOLD} (pwl.path.limit.HOLD)")
    protocol = protocol.absolute(packing.pressure, options.control)
    if outdir is not None:
        check_outdir(outdir)
    model = build_model(packing, options.control, options.wall_force)
    _check_equilibrium(model, options.tolerances)
    sink = _MemorySink()
    if outdir is not None:
        outdir = Path(outdir)
        outdir.mkdir(parents=True, exist_ok=True)
        from pwl.io import packing_to_dict
        write_json(outdir / "run.json", {"format": "pwl.run", "version": 1, "pwl": __version__,
                                         "protocol": protocol.to_dict(),
                                         "options": _options_dict(options),
                                         "until": _until_dict(until_settled),
                                         "packing": packing_to_dict(packing)})
        sink = _DirSink(outdir, keep=keep_rows)
    state = initial_state(model, protocol)
    sink.tracker = CycleTracker(model, protocol, sink.cycle, state)
    sink.watch = LimitWatch(until_settled or HOLD)
    sink.checkpoint(state, {"max_residual": 0.0, "seconds": 0.0, "failure": "", "failure_kind": ""})
    return _finish(model, protocol, options, sink, state, progress, outdir, {}, note, until_settled)


def _until_dict(until_settled: int | None) -> dict[str, Any] | None:
    return None if until_settled is None else {"rule": "settled", "hold": int(until_settled)}


def run_until(outdir: PathLike) -> int | None:
    """The ``until_settled`` a run directory's run.json records (None: the whole protocol)."""
    until = read_json(Path(outdir) / "run.json").get("until")
    if until is None:
        return None
    try:
        return int(until["hold"])
    except (KeyError, TypeError, ValueError) as exc:
        raise _damaged(outdir, exc) from None


def initial_residual(model: Model) -> float:
    """The force residual a run starts from, relative to the mean contact force.

    The contact forces are those stored in the packing (``dn``, ``dt``; closed
    contacts stick), against the walls' loads at ``dsig = 0``: the
    equilibrium :func:`run` checks before it starts, and ``pwl info`` prints.

    Parameters
    ----------
    model : Model
        The model of the packing (:func:`pwl.system.model.build_model`).

    Returns
    -------
    float
        ``max |c K D - f_ext|`` over the dofs divided by ``model.force_scale``.
    """
    from pwl.path.observables import equilibrium_residual
    from pwl.system.contacts import Status
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN)
    return equilibrium_residual(model, model.dn0, model.dt0, status, PACKING_LOAD, np.zeros(model.dofs.n_dof))


def _check_equilibrium(model: Model, tol: Tolerances) -> None:
    """The exact path starts from an equilibrium: refuse a packing that is not in one."""
    res = initial_residual(model)
    if res > tol.equilibrium:
        raise PwlInputError("packing", f"not in equilibrium: force residual {res:.2e} of the mean "
                            f"contact force > {tol.equilibrium:g}",
                            "bring it to exact equilibrium first with: pwl equilibrate IN.json -o OUT.json")


def _options_dict(options: RunOptions) -> dict[str, Any]:
    return {"linear_algebra": options.linear_algebra, "checkpoint_every": options.checkpoint_every,
            "control": options.control, "wall_force": options.wall_force,
            "tolerances": dict(options.tolerances.__dict__)}


def _damaged(outdir: PathLike, exc: BaseException) -> PwlInputError:
    return PwlInputError(str(outdir), f"run directory is damaged ({type(exc).__name__}: {exc})",
                         "start a new run")


def run_setup(outdir: Path) -> tuple[Packing, Protocol, RunOptions]:
    """``(packing, protocol, options)`` of a run directory, from its run.json."""
    from pwl.io import packing_from_dict
    if not (outdir / "run.json").exists() or not (outdir / "checkpoint.json").exists():
        raise PwlInputError(str(outdir), "is not a pwl run directory (no run.json/checkpoint.json)",
                            "give the directory written by pwl run -o (or pwl.run(..., outdir=...))")
    meta = read_json(outdir / "run.json")
    try:
        o = meta["options"]
        options = RunOptions(linear_algebra=o["linear_algebra"], checkpoint_every=o["checkpoint_every"],
                             control=o.get("control", "stress"), wall_force=o.get("wall_force", "initial"),
                             tolerances=Tolerances(**o["tolerances"]))
        return packing_from_dict(meta["packing"]), Protocol.from_dict(meta["protocol"]), options
    except PwlInputError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise _damaged(outdir, exc) from None


def resume(outdir: PathLike, progress: Callable[[State], object] | None = None, keep_rows: bool = True,
           note: Callable[[str], object] | None = None) -> RunResult:
    """Continue a run from its last checkpoint (logs truncated to it).

    Parameters
    ----------
    outdir : path
        A run directory written by :func:`run`.
    progress : callable, optional
        Called as ``progress(state)`` after every event.
    keep_rows : bool, default True
        As in :func:`run`; the rows kept are those this call adds.
    note : callable, optional
        As in :func:`run`.

    Returns
    -------
    RunResult

    Raises
    ------
    PwlInputError
        If ``outdir`` is not a run directory, is damaged, or its logs do
        not match the checkpoint's records.
    """
    outdir = Path(outdir)
    packing, protocol, options = run_setup(outdir)
    try:
        arrays, sc = load_checkpoint(outdir)
        state = State(dsig=sc["dsig"], segment=sc["segment"], u=arrays["u"], dt=arrays["dt"],
                      status=arrays["status"], sgn=arrays["sgn"], work=sc["work"],
                      dissipated=sc["dissipated"], n_events=sc["n_events"], n_pieces=sc["n_pieces"],
                      finished=sc["finished"])
    except PwlInputError:
        raise
    except (KeyError, TypeError, ValueError, OSError) as exc:
        raise _damaged(outdir, exc) from None
    model = build_model(packing, options.control, options.wall_force)
    until = run_until(outdir)
    records = sc.get("logs") if isinstance(sc.get("logs"), dict) else None
    # a checkpoint without cycles.csv, or without the previous cycle's events, goes on without extending it
    cycles = "cycles" in sc and isinstance(sc["cycles"], dict) and "previous" in sc["cycles"]
    if records is not None:
        _check_logs(outdir, sc)
    try:
        tracker = CycleTracker.restored(model, protocol, lambda row: None, state, arrays, sc["cycles"]) \
            if cycles else None
        n_cycle_rows = int(sc["n_cycle_rows"]) if cycles else None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise _damaged(outdir, exc) from None
    sink = _DirSink(outdir, rows=(sc["n_events_rows"], sc["n_piece_rows"], n_cycle_rows), keep=keep_rows,
                    records=records)
    if tracker is not None and n_cycle_rows is not None:
        tracker.write = sink.cycle
        sink.tracker = tracker
        from pwl.io.runlog import read_csv
        watch = LimitWatch(until or HOLD)
        columns = read_csv(outdir / "cycles.csv")
        for r in range(n_cycle_rows):  # the rows the checkpoint covers (checked above)
            watch.feed({c: v[r] for c, v in columns.items()})
        sink.watch = watch
    return _finish(model, protocol, options, sink, state, progress, outdir, sc, note, until)


def _check_logs(outdir: Path, scalars: dict[str, Any]) -> None:
    """Refuse a resume whose logs do not match the checkpoint's records, before any file is touched."""
    problems = log_problems(outdir, scalars)
    if problems:
        path, problem = problems[0]
        raise PwlInputError(str(path), problem, RECOVER)


class _Stop(Exception):
    pass


class _Settled(Exception):
    """Raised after an event once the verdict has held for the run's ``until_settled`` cycles."""

    def __init__(self, state: State) -> None:
        super().__init__("settled")
        self.state = state


def state_at_event(rundir: PathLike, event: int) -> State:
    """The solver state right after event ``event`` of a run directory, by replaying it.

    Parameters
    ----------
    rundir : path
        A run directory (its run.json gives the packing, protocol and options).
    event : int
        An event number of its events.csv (the ``event`` column).

    Returns
    -------
    State
        As :func:`replay_to_event`.
    """
    packing, protocol, options = run_setup(Path(rundir))
    return replay_to_event(packing, protocol, options, event)


def replay_to_event(packing: Packing, protocol: Protocol, options: RunOptions, event: int) -> State:
    """The solver state right after event ``event`` of the run of ``(packing, protocol, options)``.

    The run is repeated in memory up to that event; the path is
    deterministic, so the state is the one the run had (to the arithmetic
    of an uninterrupted run).

    Parameters
    ----------
    packing : Packing
        The packing the run started from.
    protocol : Protocol
        The run's (absolute) protocol.
    options : RunOptions
        The run's options.
    event : int
        An event number, ``0 <= event < summary["events"]``.

    Returns
    -------
    State
        ``u`` (shape ``(n_dof,)``), ``dt``, ``status``, ``sgn`` (shape
        ``(n_contacts,)``), ``dsig``, ``segment`` and the totals.

    Raises
    ------
    PwlInputError
        If the run has no event ``event`` (the field is ``"event"``).
    """
    found: list[State] = []

    def stop(state: State) -> None:
        if state.n_events == event + 1:
            found.append(state)
            raise _Stop()

    if event < 0:
        raise PwlInputError("event", f"must be >= 0, got {event}",
                            "choose a number from the event column of events.csv")
    try:
        result = run(packing, protocol, options=options, progress=stop, keep_rows=False)
    except _Stop:
        return found[0]
    raise PwlInputError("event", f"the run has events 0..{result.state.n_events - 1}, not {event}",
                        "choose a number from the event column of events.csv")


def _finish(model: Model, protocol: Protocol, options: RunOptions, sink: _MemorySink, state: State,
            progress: Callable[[State], object] | None, outdir: PathLike | None, previous: dict[str, Any],
            note: Callable[[str], object] | None = None, until_settled: int | None = None) -> RunResult:
    """Run the solver from ``state``; ``previous`` holds the checkpoint's totals.

    With ``until_settled``, the solver is stopped after the first event at
    which the verdict (``sink.watch``) has held for that many cycles.
    """
    ctx = Context(model, protocol, options, sink)
    ctx.note = note
    ctx.max_residual = float(previous.get("max_residual", 0.0))
    ctx.failure = previous.get("failure", "")
    ctx.failure_kind = previous.get("failure_kind", "")
    ctx.branch = previous.get("first_branch_point")
    ctx.seconds_before = float(previous.get("seconds", 0.0))
    ctx.costs.update({k: v for k, v in previous.get("costs", {}).items() if k in ctx.costs})
    e0 = elastic_energy(model, model.dn0, model.dt0, initial_state(model, protocol).status,
                        np.zeros(model.dofs.n_dof))
    watch = sink.watch
    step = progress
    if until_settled is not None and watch is not None:
        def step(s: State) -> None:
            if progress is not None:
                progress(s)
            if watch.verdict().settled:
                raise _Settled(s)

    stopped = str(previous.get("stopped", ""))
    try:
        try:
            final = state if state.finished else solve(ctx, state, step)
        except _Settled as stop:
            final, stopped = replace(stop.state, finished=True), "settled"
        totals = {**ctx.totals(), "stopped": stopped}
        seconds = totals["seconds"]
        sink.checkpoint(final, totals)
    finally:
        sink.close()
    kinds = _count_kinds(outdir, sink)
    summary = _summary(ctx, final, e0, seconds, protocol, options, kinds)
    verdict = None if watch is None else watch.verdict(ctx.failure)
    summary["stopped"] = stopped
    summary["until"] = _until_dict(until_settled)
    summary["limit"] = None if verdict is None else verdict_dict(verdict)
    if outdir is not None:
        write_json(Path(outdir) / "summary.json", summary)
    return RunResult(events=sink.events_rows, pieces=sink.piece_rows, summary=summary, state=final,
                     cycles=sink.cycle_rows, verdict=verdict)


def verdict_dict(v: Verdict) -> dict[str, Any]:
    """A verdict as summary.json's ``limit`` holds it (JSON-ready)."""
    return {"verdict": v.verdict, "since": v.since, "events_from": v.events_from, "held": v.held, "hold": v.hold,
            "cycles": v.cycles,
            "dissipated": v.dissipated, "dload": v.dload, "dstate": v.dstate, "dinc": v.dinc,
            "increment": dict(v.increment), "gamma": v.gamma, "evidence": v.evidence()}


def _count_kinds(outdir: PathLike | None, sink: _MemorySink) -> dict[str, int]:
    if outdir is not None:
        from pwl.io.runlog import read_csv
        kinds_list = read_csv(Path(outdir) / "events.csv").get("kind", [])
    else:
        kinds_list = [r["kind"] for r in sink.events_rows]
    kinds: dict[str, int] = {}
    for k in kinds_list:
        kinds[k] = kinds.get(k, 0) + 1
    return kinds


def _summary(ctx: Context, s: State, e0: float, seconds: float, protocol: Protocol, options: RunOptions,
             kinds: dict[str, int]) -> dict[str, Any]:
    m = ctx.model
    dn = m.dn0 + m.cnT @ s.u
    e1 = elastic_energy(m, dn, s.dt, s.status, s.u)
    return {
        "format": "pwl.summary", "version": 1, "pwl": __version__,
        "python": platform.python_version(), "numpy": np.__version__,
        "finished": bool(s.finished), "failure": ctx.failure, "failure_kind": ctx.failure_kind,
        "events": s.n_events, "pieces": s.n_pieces, "counts": kinds,
        "instabilities": kinds.get("instability", 0),
        "first_branch_point": ctx.branch,
        "max_residual": ctx.max_residual,
        "energy_balance_error": (s.work - (e1 - e0) - s.dissipated) / e0,
        "work": s.work, "dissipated": s.dissipated, "elastic_energy0": e0, "elastic_energy1": e1,
        "seconds": seconds,
        "costs": {**ctx.costs, "seconds_per_event": seconds / max(s.n_events, 1)},
        "protocol": protocol.to_dict(), "options": _options_dict(options),
        "n_disks": m.packing.n_disks, "n_contacts": m.n_contacts,
    }
