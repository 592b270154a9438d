"""A run as a researcher uses it from Python: :func:`run`, :func:`resume`, :func:`load_run`.

Contract
--------
* :func:`run` follows a packing along a protocol (a :class:`~pwl.system.protocol.Protocol`,
  or ``amplitude=``/``cycles=``, or ``points=``, in multiples of P0 as on
  the command line) and returns a :class:`Run`.  With ``outdir`` the logs
  are streamed to that run directory, as ``pwl run -o`` writes them; without
  it they are kept in memory only.
* :func:`resume` continues a killed run directory; :func:`load_run` reads a
  finished one.  Both return a :class:`Run`.
* A :class:`Run` holds the logs as numpy structured arrays (:class:`Table`,
  one field per column of docs/formats.md: text columns ``kind``, ``cause``,
  ``status``, ``j``, ``method`` as ``str``, every other column as
  ``float64``, NaN where the log leaves a field blank), the summary, the
  packing, the protocol and options, and replays the run to any event
  (:meth:`Run.state_at`).  A run made in memory and the same run read back
  from its directory give equal tables.
* The figure functions of :mod:`pwl.analysis.plots` take a :class:`Run`.

These are the names :mod:`pwl` exports as ``pwl.run``, ``pwl.resume`` and
``pwl.load_run``.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pwl.analysis import rundir as _rundir
from pwl.errors import PwlInputError
from pwl.io.runlog import CYCLE_COLUMNS, EVENT_COLUMNS, PIECE_COLUMNS, format_row
from pwl.system.packing import Packing
from pwl.system.protocol import Protocol, sine, turning_points

if TYPE_CHECKING:
    import pandas

    from pwl.path.solver import RunOptions, State

__all__ = ["Table", "Run", "run", "resume", "load_run", "table"]

PathLike = str | os.PathLike[str]
_COLUMNS = {"events": EVENT_COLUMNS, "pieces": PIECE_COLUMNS, "cycles": CYCLE_COLUMNS}


class Table(np.ndarray):
    """One log of a run as a numpy structured array, one field per column.

    ``table["k"]`` is a column (shape ``(n_rows,)``), ``table[3]`` a row and
    :attr:`columns` the header.  A column is a plain ``ndarray``: text
    columns are ``str``, every other column ``float64`` (NaN where the log
    leaves the field blank).  Made by :func:`table`.
    """

    def __getitem__(self, key: Any) -> Any:
        out = super().__getitem__(key)
        # a column (or anything without fields) is a plain array, so that its arithmetic gives plain values
        if isinstance(out, np.ndarray) and out.dtype.names is None:
            return out.view(np.ndarray)
        return out

    @property
    def columns(self) -> tuple[str, ...]:
        """The column names, in the order of the log's header."""
        return tuple(self.dtype.names or ())

    def to_pandas(self) -> pandas.DataFrame:
        """The table as a :class:`pandas.DataFrame` (``pip install 'pwl[pandas]'``).

        Returns
        -------
        pandas.DataFrame
            One column per field, one row per log row.

        Raises
        ------
        ImportError
            If pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Table.to_pandas needs pandas: pip install 'pwl[pandas]'") from None
        return pd.DataFrame({name: np.asarray(self[name]) for name in self.columns})


def table(log: _rundir.Log) -> Table:
    """A log read back as text (:class:`pwl.analysis.rundir.Log`) as a :class:`Table`.

    Parameters
    ----------
    log : Log
        The log's header and rows of text fields.

    Returns
    -------
    Table
        Shape ``(len(log),)``, one field per header column.
    """
    cols = log.columns()
    dtype = [(name, cols[name].dtype if name in _rundir.TEXT_COLUMNS else np.float64) for name in log.header]
    out = np.empty(len(log), dtype=dtype)
    for name in log.header:
        out[name] = cols[name]
    return out.view(Table)


def _memory_log(name: str, rows: Sequence[dict]) -> _rundir.Log:
    columns = _COLUMNS[name]
    return _rundir.Log(f"{name}.csv", list(columns), [format_row(r, columns) for r in rows])


class Run:
    """A run: its logs, summary, packing, protocol and options.

    Made by :func:`run`, :func:`resume` or :func:`load_run`, not directly.

    Attributes
    ----------
    events : Table
        events.csv: one row per contact that changes status, and per
        turning point, instability, rebalance and failure.
    pieces : Table
        pieces.csv: one row per linear piece of the path.
    cycles : Table or None
        cycles.csv: one row per completed protocol cycle (None for a run
        directory without that file).
    summary : dict
        summary.json (None while a run directory has none: a killed run).
    packing : Packing
        The packing the run started from.
    protocol : Protocol
        The absolute protocol the run followed (loads in F/L, or strains).
    options : RunOptions
        The solver options.
    rundir : Path or None
        The run directory, None for a run kept in memory.
    """

    def __init__(self, logs: dict[str, _rundir.Log | None], summary: dict | None, packing: Packing,
                 protocol: Protocol, options: RunOptions, rundir: Path | None,
                 final: dict[str, np.ndarray] | None) -> None:
        self._logs = logs
        self._tables: dict[str, Table] = {}
        self.summary = summary
        self.packing = packing
        self.protocol = protocol
        self.options = options
        self.rundir = rundir
        self._final = final
        self._data: _rundir.RunData | None = None

    def _table(self, name: str) -> Table | None:
        log = self._logs.get(name)
        if log is None:
            return None
        if name not in self._tables:
            self._tables[name] = table(log)
        return self._tables[name]

    @property
    def events(self) -> Table:
        """events.csv as a :class:`Table`."""
        out = self._table("events")
        assert out is not None
        return out

    @property
    def pieces(self) -> Table:
        """pieces.csv as a :class:`Table`."""
        out = self._table("pieces")
        assert out is not None
        return out

    @property
    def cycles(self) -> Table | None:
        """cycles.csv as a :class:`Table`, None where the run directory has none."""
        return self._table("cycles")

    @property
    def pressure(self) -> float:
        """The packing's pressure P0 (F/L)."""
        return float(self.packing.pressure)

    def state_at(self, event: int) -> State:
        """The solver state right after event ``event``, by replaying the run in memory.

        Parameters
        ----------
        event : int
            A value of the ``event`` column of :attr:`events`.

        Returns
        -------
        State
            ``u`` (shape ``(n_dof,)``: the displacements of the disks' ``x, y,
            r theta`` and of the right and top walls), ``dt``, ``status``,
            ``sgn`` (shape ``(n_contacts,)``), ``dsig`` and the totals
            (:func:`pwl.path.runner.replay_to_event`).

        Raises
        ------
        PwlInputError
            If the run has no such event.
        """
        from pwl.path.runner import replay_to_event
        return replay_to_event(self.packing, self.protocol, self.options, int(event))

    def data(self) -> _rundir.RunData:
        """The run in the column view of :mod:`pwl.analysis.rundir` (what the figures read).

        Returns
        -------
        RunData
            Every column of events.csv and pieces.csv as an array of shape ``(n_rows,)``.
        """
        if self._data is None:
            self._data = self._column_view()
        return self._data

    def _column_view(self) -> _rundir.RunData:
        if self.rundir is not None:
            return _rundir.load_run(self.rundir)
        from pwl.path.runner import _options_dict
        return _rundir.RunData(rundir=None, pieces=self._logs["pieces"].columns(),  # type: ignore[union-attr]
                               events=self._logs["events"].columns(),  # type: ignore[union-attr]
                               packing=self.packing, protocol=self.protocol.to_dict(),
                               options=_options_dict(self.options), state=self._final)

    def __repr__(self) -> str:
        where = str(self.rundir) if self.rundir is not None else "in memory"
        return (f"<pwl.Run {where}: {self.packing.n_disks} disks, {len(self.events)} event rows, "
                f"{len(self.pieces)} pieces>")


def _protocol(protocol: Protocol | None, amplitude: float | None, cycles: float | None,
              points: Sequence[float] | None) -> Protocol:
    given = [name for name, value in (("protocol", protocol), ("amplitude", amplitude), ("points", points))
             if value is not None]
    if len(given) > 1:
        raise PwlInputError(given[1], f"given together with {given[0]}",
                            "give one of: a protocol, amplitude= (and cycles=), or points=")
    if cycles is not None and amplitude is None:
        raise PwlInputError("cycles", "given without amplitude", "e.g. amplitude=0.2, cycles=2")
    if protocol is not None:
        return protocol
    if amplitude is not None:
        return sine(amplitude, 2.0 if cycles is None else cycles, relative=True)
    if points is not None:
        return turning_points(points, relative=True)
    raise PwlInputError("protocol", "missing", "give a protocol (pwl.sine(0.2, 2)), or amplitude=0.2, cycles=2, "
                        "or points=[0, 0.2, 0]")


def run(packing: Packing, protocol: Protocol | None = None, *, amplitude: float | None = None,
        cycles: float | None = None, points: Sequence[float] | None = None, control: str | None = None,
        wall_force: str | None = None, outdir: PathLike | None = None, options: RunOptions | None = None,
        progress: Callable[[State], object] | None = None) -> Run:
    """Follow the exact quasi-static path of a packing and return the run.

    Parameters
    ----------
    packing : Packing
        A packing in equilibrium (:func:`pwl.prepare`, :func:`pwl.load_packing`).
    protocol : Protocol, optional
        The load path: :func:`pwl.sine` or :func:`pwl.points` (multiples
        of P0), or an absolute :class:`~pwl.system.protocol.Protocol`.
    amplitude : float, optional
        Instead of ``protocol``: the sine ``dsig = amplitude P0 sin(2 pi t)``
        (under ``control="strain"``, the strain amplitude).
    cycles : float, optional
        With ``amplitude``: a positive multiple of 0.25 (default 2).
    points : sequence of float, optional
        Instead of ``protocol``: turning points in multiples of P0 (strains
        under ``control="strain"``), starting at 0.
    control : {"stress", "strain"}, optional
        Stress control of the top wall (default), or its axial strain
        ``-dLy/Ly0``; overrides ``options.control``.
    wall_force : {"initial", "current"}, optional
        The box the wall loads act on: the prepared one (default, the
        paper's linearised Eq. 1) or the current one to first order (a load
        stiffness ``P0`` between the two wall dofs, docs/theory.md; stress
        control only); overrides ``options.wall_force``.
    outdir : path, optional
        A new or empty run directory to write the logs to (``pwl run -o``);
        without it the logs are kept in memory only.
    options : RunOptions, optional
        Solver options (:class:`pwl.RunOptions`).
    progress : callable, optional
        Called as ``progress(state)`` after every event.

    Returns
    -------
    Run
        Its tables, summary and packing; ``run.rundir`` is ``outdir``.

    Raises
    ------
    PwlInputError
        A bad argument (named as the argument: ``"amplitude"``, ``"outdir"``,
        ...), a packing not in equilibrium, or an ``outdir`` that holds a
        run already (continue it with :func:`resume`).
    """
    from dataclasses import replace

    from pwl.path.runner import run as _run
    from pwl.path.solver import RunOptions
    options = options or RunOptions()
    if control is not None:
        if control not in ("stress", "strain"):
            raise PwlInputError("control", f"must be 'stress' or 'strain', got {control!r}", "e.g. control='strain'")
        options = replace(options, control=control)
    if wall_force is not None:
        if wall_force not in ("initial", "current"):
            raise PwlInputError("wall_force", f"must be 'initial' or 'current', got {wall_force!r}",
                                "e.g. wall_force='current'")
        options = replace(options, wall_force=wall_force)
    proto = _protocol(protocol, amplitude, cycles, points)
    if isinstance(packing, Packing) and isinstance(proto, Protocol):
        proto = proto.absolute(packing.pressure, options.control)
    if outdir is not None:
        _run(packing, proto, outdir=outdir, options=options, progress=progress, keep_rows=False)
        return load_run(outdir)
    result = _run(packing, proto, options=options, progress=progress)
    s = result.state
    final = {"u": s.u, "dt": s.dt, "status": s.status, "sgn": s.sgn}
    logs: dict[str, _rundir.Log | None] = {"events": _memory_log("events", result.events),
                                           "pieces": _memory_log("pieces", result.pieces),
                                           "cycles": _memory_log("cycles", result.cycles)}
    return Run(logs, result.summary, packing, proto, options, None, final)


def resume(rundir: PathLike, progress: Callable[[State], object] | None = None) -> Run:
    """Continue a killed run from its last checkpoint and return the whole run.

    Parameters
    ----------
    rundir : path
        A run directory written by :func:`run` with ``outdir`` (or ``pwl run -o``).
    progress : callable, optional
        Called as ``progress(state)`` after every event.

    Returns
    -------
    Run
        The run directory read back (:func:`load_run`); a finished run is
        returned as it is.

    Raises
    ------
    PwlInputError
        If ``rundir`` is not a run directory, or its logs do not match its checkpoint.
    """
    from pwl.path.runner import resume as _resume
    _resume(rundir, progress=progress, keep_rows=False)
    return load_run(rundir)


def load_run(rundir: PathLike) -> Run:
    """Read a run directory.

    Parameters
    ----------
    rundir : path
        A directory written by :func:`run` with ``outdir`` or by ``pwl run -o``.

    Returns
    -------
    Run
        Its tables (read on first use), summary (None for a killed run),
        packing, protocol and options.

    Raises
    ------
    PwlInputError
        If ``rundir`` is not a run directory or one of its files is damaged.
    """
    rd = _rundir.open_run(Path(rundir), require=("events.csv", "pieces.csv", "checkpoint.json"))
    packing, protocol, options = rd.setup()
    logs: dict[str, _rundir.Log | None] = {name: rd.log(name) for name in ("events", "pieces")}
    logs["cycles"] = rd.log("cycles") if rd.has("cycles.csv") else None
    return Run(logs, rd.summary(), packing, protocol, options, rd.path, None)
