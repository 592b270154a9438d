"""The one reader of a run directory, for every analysis of a finished run.

Contract
--------
:func:`open_run` checks that a path is a run directory written by ``pwl run``
(docs/formats.md, "Run directory") and returns a :class:`RunDir`, which
reads each file once, on demand:

* ``run.json`` — :attr:`RunDir.meta`, :attr:`RunDir.packing`,
  :attr:`RunDir.protocol`, :meth:`RunDir.setup` (packing, protocol and
  options, parsed as the solver's resume does, which loads the solver),
  :meth:`RunDir.model`;
* ``events.csv`` / ``pieces.csv`` / ``cycles.csv`` — :meth:`RunDir.log`, a
  :class:`Log` read back as text with numeric columns parsed on demand
  (a run directory may have no ``cycles.csv``: :meth:`RunDir.has`);
* ``checkpoint.json`` and the ``.npz`` it names — :meth:`RunDir.checkpoint`,
  its arrays checked against the packing's shapes;
* ``summary.json`` — :meth:`RunDir.summary`.

:func:`load_run` gives the column view the figures and the report use
(:class:`RunData`).  ``pwl verify``, ``pwl report``, ``pwl plot`` and
``pwl check-reference`` read runs through this module only.

Every missing or unreadable file raises :class:`pwl.errors.PwlInputError`
naming the file and saying how to recover; nothing here writes.
"""
from __future__ import annotations

import csv
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pwl.errors import PwlInputError
from pwl.io import runlog
from pwl.system.model import Model, build_model
from pwl.system.packing import Packing

if TYPE_CHECKING:
    from pwl.path.solver import RunOptions
    from pwl.system.protocol import Protocol

__all__ = ["FIX", "DAMAGED", "TEXT_COLUMNS", "NEEDED_COLUMNS", "to_float", "read_json", "read_log", "Log",
           "Checkpoint", "RunDir", "open_run", "RunData", "load_run"]

FIX = "give the directory written by pwl run -o (or pwl.run(..., outdir=...))"
DAMAGED = "the run directory is damaged: re-run it, or resume from an intact copy"
#: Columns of the logs that hold text, not numbers.
TEXT_COLUMNS = ("kind", "cause", "status", "j", "method")
#: The columns of each log that the figures and the report read: :func:`load_run` refuses a log without one.
NEEDED_COLUMNS = {
    "pieces": ("segment", "dsig0", "dsig1", "gamma0", "gamma1", "t0", "t1", "k", "n_sliding", "ms",
               "elastic_energy0", "elastic_energy1", "dissipated", "work", "dlx", "dly"),
    "events": ("event", "kind", "dsig", "t", "contact", "status", "vn", "vt", "vs", "sgn_dt", "fn", "dk_eq30",
               "dk_exact", "n_sliding", "n_closed"),
}
_ARRAYS = ("u", "dt", "status", "sgn")


def to_float(text: str) -> float:
    """``float(text)``, NaN where it does not parse."""
    try:
        return float(text)
    except ValueError:
        return float("nan")


class Log:
    """A CSV log read back as text; numeric columns parsed on demand.

    Parameters
    ----------
    name : str
        The file name (``events.csv`` or ``pieces.csv``).
    header : list of str
        The header line.
    rows : list of list of str
        The data rows, as written (a damaged row may have fewer fields).
    """

    def __init__(self, name: str, header: list[str], rows: list[list[str]]):
        self.name, self.header, self.rows = name, tuple(header), rows
        self._num: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.rows)

    def text(self, col: str) -> list[str]:
        """Fields of a column ("" where the column or the field is missing)."""
        if col not in self.header:
            return [""] * len(self.rows)
        k = self.header.index(col)
        return [r[k] if k < len(r) else "" for r in self.rows]

    def num(self, col: str) -> np.ndarray:
        """A column as floats, shape ``(len(self),)`` (NaN where blank, missing or unparseable)."""
        if col not in self._num:
            self._num[col] = np.array([to_float(x) for x in self.text(col)], dtype=float)
        return self._num[col]

    def columns(self) -> dict[str, np.ndarray]:
        """Every column of the header as an array: text columns as str, the others as float (NaN if blank)."""
        return {c: (np.array(self.text(c), dtype=str) if c in TEXT_COLUMNS else self.num(c)) for c in self.header}

    def raw(self) -> dict[str, list[str]]:
        """Every column of the header as its list of fields."""
        return {c: self.text(c) for c in self.header}


@dataclass(frozen=True)
class Checkpoint:
    """The state of a run's last checkpoint.

    Attributes
    ----------
    scalars : dict
        ``checkpoint.json`` (load, segment, totals, row counts, ...).
    u : ndarray, shape (n_dof,)
    dt : ndarray, shape (M,)
    status : ndarray of int, shape (M,)
    sgn : ndarray, shape (M,)
    """

    scalars: dict
    u: np.ndarray
    dt: np.ndarray
    status: np.ndarray
    sgn: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        """``{"u", "dt", "status", "sgn"}`` as a dict."""
        return {"u": self.u, "dt": self.dt, "status": self.status, "sgn": self.sgn}


def read_json(path: Path) -> Any:
    """A JSON file of a run directory (:func:`pwl.io.runlog.read_json`), with the analysis's fix."""
    return runlog.read_json(path, DAMAGED)


def read_log(path: Path) -> Log:
    """A CSV log of a run directory; a missing, unreadable or empty one raises :class:`PwlInputError`."""
    if not path.is_file():
        raise PwlInputError(str(path), "missing", DAMAGED)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise PwlInputError(str(path), f"cannot read: {exc}", DAMAGED) from None
    if not lines:
        raise PwlInputError(str(path), "empty file (no header line)", DAMAGED)
    return Log(path.name, lines[0], lines[1:])


class RunDir:
    """A run directory, its files read once each, on demand (module docstring).

    Use :func:`open_run` to make one.
    """

    def __init__(self, path: Path, meta: dict):
        self.path = path
        self.meta = meta
        self._logs: dict[str, Log] = {}
        self._packing: Packing | None = None

    def has(self, name: str) -> bool:
        """Whether the file ``name`` exists in the run directory."""
        return (self.path / name).is_file()

    @property
    def packing(self) -> Packing:
        """The packing copied into ``run.json``."""
        if self._packing is None:
            from pwl.io import packing_from_dict
            if "packing" not in self.meta:
                raise PwlInputError(str(self.path / "run.json"), "not a pwl.run file with a packing", FIX)
            try:
                self._packing = packing_from_dict(self.meta["packing"])
            except PwlInputError as exc:
                raise PwlInputError(f"{self.path / 'run.json'}: packing.{exc.field}", exc.problem,
                                    exc.fix) from None
        return self._packing

    @property
    def control(self) -> str:
        """``"stress"`` or ``"strain"``, as the run was made."""
        options = self.meta.get("options", {})
        return str(options.get("control", "stress")) if isinstance(options, dict) else "stress"

    @property
    def wall_force(self) -> str:
        """``"initial"`` or ``"current"``: the box the run's wall loads act on."""
        options = self.meta.get("options", {})
        return str(options.get("wall_force", "initial")) if isinstance(options, dict) else "initial"

    @property
    def protocol(self) -> Protocol:
        """The protocol of ``run.json`` (as :meth:`setup` reads it, without the solver's options)."""
        from pwl.system.protocol import Protocol
        try:
            return Protocol.from_dict(self.meta["protocol"])
        except (KeyError, TypeError, ValueError) as exc:
            raise PwlInputError(str(self.path / "run.json"), f"protocol: damaged ({type(exc).__name__}: {exc})",
                                DAMAGED) from None

    def model(self) -> Model:
        """The linearised model of the run's packing under its control and wall loads."""
        return build_model(self.packing, self.control, self.wall_force)

    def setup(self) -> tuple[Packing, Protocol, RunOptions]:
        """``(packing, protocol, options)`` as the solver's resume reads them (:func:`pwl.path.runner.run_setup`)."""
        from pwl.path.runner import run_setup
        return run_setup(self.path)

    def log(self, name: str) -> Log:
        """``"events"``, ``"pieces"`` or ``"cycles"``: the log ``name.csv``."""
        if name not in self._logs:
            self._logs[name] = read_log(self.path / f"{name}.csv")
        return self._logs[name]

    def summary(self) -> dict | None:
        """``summary.json``, or None while the run has not written one."""
        if not self.has("summary.json"):
            return None
        out = read_json(self.path / "summary.json")
        if not isinstance(out, dict):
            raise PwlInputError(str(self.path / "summary.json"), "not a JSON object", DAMAGED)
        return out

    def checkpoint(self, model: Model | None = None) -> Checkpoint:
        """The last checkpoint, its arrays checked against ``model`` (default: :meth:`model`)."""
        path = self.path / "checkpoint.json"
        if not path.is_file():
            raise PwlInputError(str(self.path), "is not a pwl run directory (no checkpoint.json)", FIX)
        sc = read_json(path)
        ok = isinstance(sc, dict) and all(
            isinstance(sc.get(k), (int, float)) and not isinstance(sc.get(k), bool)
            for k in ("dsig", "work", "dissipated", "n_events_rows", "n_piece_rows"))
        if not ok:
            raise PwlInputError(str(path), "missing or non-numeric dsig/work/dissipated/row counts", DAMAGED)
        a = self._arrays(sc)
        m = model if model is not None else self.model()
        shapes = {"u": m.dofs.n_dof, "dt": m.n_contacts, "status": m.n_contacts, "sgn": m.n_contacts}
        for key, n in shapes.items():
            integer = key == "status"
            kind_ok = np.issubdtype(a[key].dtype, np.integer if integer else np.floating)
            if a[key].shape != (n,) or not kind_ok:
                raise PwlInputError(f"{self.path / sc['arrays']}: {key}",
                                    f"expected {'integers' if integer else 'floats'} of shape ({n},), got "
                                    f"{a[key].dtype} {a[key].shape}", "the checkpoint does not fit run.json's packing")
        return Checkpoint(scalars=sc, u=a["u"].astype(float), dt=a["dt"].astype(float),
                          status=a["status"].astype(int), sgn=a["sgn"].astype(float))

    def _arrays(self, scalars: dict) -> dict[str, np.ndarray]:
        name = scalars.get("arrays")
        path = self.path / str(name)
        if not isinstance(name, str) or Path(name).name != name or not path.is_file():
            raise PwlInputError(str(self.path / "checkpoint.json"), f"names no array file in the run ({name!r})",
                                DAMAGED)
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: np.asarray(z[k]) for k in _ARRAYS}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise PwlInputError(str(path), f"cannot read the checkpoint arrays: {exc}", DAMAGED) from None


def open_run(path: str | Path, require: tuple[str, ...] = ()) -> RunDir:
    """Open a run directory.

    Parameters
    ----------
    path : str or Path
        The directory written by ``pwl run -o``.
    require : tuple of str
        File names besides ``run.json`` that must exist (e.g. ``"checkpoint.json"``).

    Returns
    -------
    RunDir

    Raises
    ------
    PwlInputError
        If ``path`` is not a run directory, a required file is missing, or
        ``run.json`` is not a ``pwl.run`` file.
    """
    path = Path(path)
    for name in ("run.json", *require):
        if not (path / name).is_file():
            raise PwlInputError(str(path), f"is not a pwl run directory (no {name})", FIX)
    meta = read_json(path / "run.json")
    if not isinstance(meta, dict) or meta.get("format") != "pwl.run":
        raise PwlInputError(str(path / "run.json"), "not a pwl.run file", FIX)
    return RunDir(path, meta)


@dataclass
class RunData:
    """A run directory in columns, for the figures and the report (see :func:`load_run`).

    Parameters
    ----------
    rundir : Path or None
        The run directory; None for a run kept in memory (:func:`pwl.run` without ``outdir``).
    pieces, events : dict of str to ndarray
        Every log column as an array of shape ``(n_rows,)`` (:meth:`Log.columns`).
    packing : Packing
        The packing of ``run.json``.
    protocol, options : dict
        As written in ``run.json``.
    state : dict or None
        The checkpoint arrays ``u``, ``dt``, ``status``, ``sgn`` (None if absent or unreadable).
    """

    rundir: Path | None
    pieces: dict
    events: dict
    packing: Packing
    protocol: dict
    options: dict
    state: dict | None

    @property
    def pressure(self) -> float:
        """The packing's pressure P0."""
        return float(self.packing.pressure)


def load_run(rundir: str | Path) -> RunData:
    """Read ``run.json``, ``pieces.csv``, ``events.csv`` and, when readable, the checkpoint of a run.

    Parameters
    ----------
    rundir : str or Path
        The directory written by ``pwl run -o``.

    Returns
    -------
    RunData

    Raises
    ------
    PwlInputError
        If it is not a run directory, or a log lacks a column of
        :data:`NEEDED_COLUMNS` (a damaged or foreign log).
    """
    run = open_run(rundir, require=("pieces.csv", "events.csv"))
    for name, needed in NEEDED_COLUMNS.items():
        log = run.log(name)
        missing = [c for c in needed if c not in log.header]
        if missing:
            raise PwlInputError(str(run.path / log.name), f"no column {', '.join(missing)} in its header", DAMAGED)
    state = None
    if run.has("checkpoint.json"):
        try:
            state = run.checkpoint().arrays()
        except PwlInputError:
            state = None
    return RunData(rundir=run.path, pieces=run.log("pieces").columns(), events=run.log("events").columns(),
                   packing=run.packing, protocol=run.meta.get("protocol", {}), options=run.meta.get("options", {}),
                   state=state)
