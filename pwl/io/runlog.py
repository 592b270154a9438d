"""Run directory: streamed CSV logs, the checkpoint and the summary.

Contract
--------
A run directory holds

* ``events.csv`` — one row per status change (columns :data:`EVENT_COLUMNS`);
* ``pieces.csv`` — one row per piece (columns :data:`PIECE_COLUMNS`);
* ``cycles.csv`` — one row per completed protocol cycle (columns :data:`CYCLE_COLUMNS`);
* ``checkpoint.json`` + the ``checkpoint-*.npz`` it names — the solver state after the
  last checkpointed event and the number of log rows written then;
* ``summary.json`` — written at the end of the run;
* ``run.json`` — the run's parameters and a copy of the packing, written
  first, so ``pwl run --resume`` needs nothing else.

Floats are written with ``repr`` (shortest round-trip form), so reading a
log back with ``float()`` gives the same bits.  Rows are flushed in small
batches, so a killed run keeps what it had.  The checkpoint records, for
each log, the rows and bytes it covers and their SHA-256 (``logs``); on
resume each log is checked against that record before anything is written
(a missing, shorter or edited log is refused), cut back to it, and the run
continues, giving the same bytes as an uninterrupted run.  See
docs/formats.md.
"""
from __future__ import annotations

import csv
import hashlib
import json
import os
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pwl.errors import PwlInputError

__all__ = ["EVENT_COLUMNS", "PIECE_COLUMNS", "CYCLE_COLUMNS", "CYCLE_KINDS",
           "RECOVER", "RECOVER_CHECKPOINT", "CsvLog", "checked_logs", "log_problems", "check_log", "resume_at",
           "log_prefix_digest", "write_json", "read_json", "save_checkpoint", "load_checkpoint", "read_csv",
           "format_row"]

EVENT_COLUMNS = ("index", "event", "kind", "cause", "dsig", "load", "gamma", "t", "contact", "i", "j", "status",
                 "vn", "vt", "vs", "sgn_dt", "fn", "ft", "dk_eq30", "dk_exact", "k_before",
                 "k_after", "n_sliding", "n_closed", "method", "pivots", "n_critical", "assignments", "released")
PIECE_COLUMNS = ("index", "segment", "dsig0", "dsig1", "load0", "load1", "gamma0", "gamma1", "t0", "t1", "k", "vksv",
                 "gv", "n_stick", "n_sliding", "n_open", "ms", "elastic_energy0", "elastic_energy1",
                 "dissipated", "work", "residual", "min_fn", "min_fs", "min_vs", "dlx", "dly")

#: Event kinds counted per cycle in :data:`CYCLE_COLUMNS` (a column ``n_<kind>`` each).
CYCLE_KINDS = ("stick_to_slip", "slip_to_stick", "slip_reversal", "open", "close", "instability", "rebalance")
CYCLE_COLUMNS = ("cycle", "t0", "t1", "n_events", *(f"n_{k}" for k in CYCLE_KINDS), "gamma0", "gamma1", "dgamma",
                 "dlx0", "dly0", "dlx1", "dly1", "work", "dissipated", "released", "delastic", "loop_area", "ms_max",
                 "ms_reversals", "du_trans", "du_rot", "ddt", "dstatus", "dwall", "dinc", "rot_disks", "same_events",
                 "dload", "signature")


def _fmt(x: object) -> str:
    kind = type(x)  # (the exact types of nearly every field first: one dispatch, no isinstance chain)
    if kind is float:
        return repr(x)
    if kind is str:
        return x  # type: ignore[return-value]  # (kind is str)
    if kind is int:
        return str(x)
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    if isinstance(x, (np.integer,)):
        return str(int(x))
    return str(x)


def format_row(row: dict, columns: Iterable[str]) -> list[str]:
    """The fields of a log row as the CSV logs write them.

    Parameters
    ----------
    row : dict
        A row as the solver makes it; a missing column is an empty field.
    columns : iterable of str
        The log's header.

    Returns
    -------
    list of str
        One field per column: floats by ``repr`` (they read back bit for bit).
    """
    get = row.get
    return [_fmt(get(c, "")) for c in columns]


#: How to recover from a checkpoint that cannot be read.
RECOVER_CHECKPOINT = ("the run cannot be resumed from it: start it again with pwl run, or resume a copy of the "
                      "run directory whose checkpoint is intact")

#: How to recover from a log that does not match its checkpoint.
RECOVER = ("the run cannot be resumed from it: start it again with pwl run, or resume a copy of the "
           "run directory whose logs are intact")


class CsvLog:
    """Append-only CSV log with a fixed header, written and flushed every ``batch`` rows.

    Rows are kept in memory until the next :meth:`flush` (every ``batch``
    rows, and at each checkpoint): one write and one digest update per
    batch.  The log keeps the SHA-256 of every byte it has written; :meth:`record`
    gives ``{"rows", "bytes", "sha256"}``, which the checkpoint stores.  A
    log reopened for a resume (``record`` given) is first checked against
    that record (:func:`resume_at`): a file shorter than the record, or whose
    first ``bytes`` bytes have another digest, is refused; longer ones (rows
    written after the checkpoint by a run that was then killed) are cut back
    to it.

    Parameters
    ----------
    path : Path
    columns : sequence of str
        The header.
    rows : int, optional
        Reopen an existing log holding this many rows (a resume); None starts a new one.
    record : dict, optional
        The checkpoint's record of the log (with ``rows``); checked before anything is written.
        Without it a resume cuts the file to ``rows`` rows unchecked.
    batch : int
        Rows between flushes.
    """

    def __init__(self, path: Path, columns: Iterable[str], *, rows: int | None = None, record: dict | None = None,
                 batch: int = 64) -> None:
        self.path, self.columns, self.batch = Path(path), tuple(columns), batch
        if rows is None:
            header = (",".join(self.columns) + "\n").encode()
            with open(self.path, "wb") as fh:
                fh.write(header)
            self._hash, self.bytes, self.rows = hashlib.sha256(header), len(header), 0
        elif record is not None:
            self._hash = resume_at(self.path, record)
            self.bytes, self.rows = int(record["bytes"]), int(record["rows"])
        else:
            if not self.path.is_file():
                raise PwlInputError(str(self.path), f"missing: the checkpoint covers {rows} rows of it", RECOVER)
            self._truncate(rows)
            data = self.path.read_bytes()
            self._hash, self.bytes, self.rows = hashlib.sha256(data), len(data), rows
        self._fh = open(self.path, "ab")
        self._pending: list[str] = []  # rows formatted since the last flush

    def _truncate(self, rows: int) -> None:
        with open(self.path, "rb+") as fh:
            lines = fh.read().split(b"\n")
            keep = b"\n".join(lines[: rows + 1]) + b"\n"
            fh.seek(0)
            fh.write(keep)
            fh.truncate()

    def write(self, row: dict) -> None:
        self._pending.append(",".join(format_row(row, self.columns)))
        self.rows += 1
        if len(self._pending) >= self.batch:
            self.flush()

    def record(self) -> dict:
        """``{"rows", "bytes", "sha256"}`` of every row written so far (flushes first, so the file holds them)."""
        self.flush()
        return {"rows": self.rows, "bytes": self.bytes, "sha256": self._hash.hexdigest()}

    def flush(self) -> None:
        """Write the pending rows to the file and the operating system."""
        if self._pending:
            data = ("\n".join(self._pending) + "\n").encode()
            self._pending = []
            self._fh.write(data)
            self._hash.update(data)
            self.bytes += len(data)
        self._fh.flush()

    def close(self) -> None:
        self.flush()
        self._fh.close()


def _complete_rows(path: Path) -> int:
    with open(path, "rb") as fh:
        return max(fh.read().count(b"\n") - 1, 0)


def log_prefix_digest(path: Path, size: int) -> Any:
    """The SHA-256 (a hashlib object) of the first ``size`` bytes of ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        left = size
        while left > 0:
            chunk = fh.read(min(left, 1 << 20))
            if not chunk:
                break
            h.update(chunk)
            left -= len(chunk)
    return h


def checked_logs(scalars: dict) -> tuple[str, ...]:
    """The logs a checkpoint's ``logs`` records cover: events and pieces, and cycles.csv when the
    checkpoint carries the per-cycle sums (``cycles``; a run without cycles.csv has none)."""
    return ("events.csv", "pieces.csv", *(("cycles.csv",) if "cycles" in scalars else ()))


def log_problems(rundir: Path, scalars: dict) -> list[tuple[Path, str]]:
    """``(file, problem)`` for every covered log that does not match its record (:func:`check_log`),
    or whose record in ``checkpoint.json`` is missing or incomplete; empty when all match."""
    records = scalars.get("logs")
    records = records if isinstance(records, dict) else {}
    out = []
    for name in checked_logs(scalars):
        record = records.get(name)
        if not isinstance(record, dict) or not {"rows", "bytes", "sha256"} <= record.keys():
            out.append((rundir / "checkpoint.json", f"logs.{name}: missing or incomplete record"))
            continue
        problem = check_log(rundir / name, record)
        if problem:
            out.append((rundir / name, problem))
    return out


def check_log(path: Path, record: dict) -> str:
    """What is wrong with a log against its checkpoint ``record``; "" when its first ``bytes`` bytes match.

    A missing file, one shorter than the record, or one whose covered bytes
    have another SHA-256 is damaged; a longer one is not (the rows after the
    checkpoint are those of a run killed after it).
    """
    rows, size = int(record["rows"]), int(record["bytes"])
    if not path.is_file():
        return f"missing: the checkpoint covers {rows} rows of it"
    have = path.stat().st_size
    if have < size:
        return (f"holds {_complete_rows(path)} rows ({have} bytes), fewer than the {rows} rows ({size} bytes) "
                "the checkpoint covers: it was cut or replaced")
    if log_prefix_digest(path, size).hexdigest() != record["sha256"]:
        return (f"its first {rows} rows (the {size} bytes the checkpoint covers) are not those the run wrote "
                "(SHA-256 differs): it was edited or replaced")
    return ""


def resume_at(path: Path, record: dict) -> Any:
    """Check a log against its checkpoint ``record`` (:func:`check_log`), cut it back to it, return its digest.

    Raises
    ------
    PwlInputError
        If the log is damaged; nothing is written then.
    """
    problem = check_log(path, record)
    if problem:
        raise PwlInputError(str(path), problem, RECOVER)
    size = int(record["bytes"])
    h = log_prefix_digest(path, size)
    if path.stat().st_size > size:
        with open(path, "rb+") as fh:
            fh.truncate(size)
    return h


def write_json(path: Path, obj: object) -> None:
    """Write JSON atomically (tmp file + rename); NaN written as null.

    The text is compact (no indentation, ``","`` and ``":"`` separators),
    which json's C encoder writes; any JSON reader reads it.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    text = json.dumps(_clean(obj), separators=(",", ":"), allow_nan=False)
    with open(tmp, "w") as fh:
        fh.write(text + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


#: JSON scalars that :func:`_clean` returns as they are (floats too when finite)
_PLAIN = frozenset((int, str, bool, type(None)))


def _plain_items(values: list) -> bool:
    """Every item is a Python int, str, bool, None or finite float (so the list is JSON-ready as it is)."""
    return all((t := type(v)) in _PLAIN or (t is float and v - v == 0.0) for v in values)  # (inf - inf, nan: nan)


def _clean(obj: object) -> Any:
    """``obj`` with numpy values as Python ones and non-finite floats as None (JSON-ready)."""
    kind = type(obj)
    if kind is float:
        return obj if obj - obj == 0.0 else None  # type: ignore[operator]  # (kind is float)
    if kind in _PLAIN:
        return obj
    if kind is list and _plain_items(obj):  # type: ignore[arg-type]  # (kind is list)
        return obj
    if isinstance(obj, np.ndarray) and obj.dtype.kind in "iub":
        return obj.tolist()  # (integers and booleans: always finite)
    if isinstance(obj, np.ndarray) and obj.dtype.kind == "f" and bool(np.isfinite(obj).all()):
        return obj.tolist()
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if np.isfinite(x) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    return obj


def read_json(path: Path, fix: str = "start a new run, or restore the file from the directory's backup") -> Any:
    """Read a JSON file of a run directory; a missing or damaged one is a user error whose fix is ``fix``."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:  # (UnicodeDecodeError and JSONDecodeError are ValueErrors)
        raise PwlInputError(str(path), f"missing or damaged ({exc})", fix) from None


def save_checkpoint(rundir: Path, arrays: dict, scalars: dict, previous: str | None = None) -> str:
    """Write the arrays to a new ``checkpoint-<n>.npz``, then ``checkpoint.json``; return the ``.npz`` name.

    The JSON file names its array file and is replaced atomically: it is the
    commit point, so a run killed at any moment leaves a consistent pair.
    The previous array file (``previous``, the name this function returned
    last time; read from ``checkpoint.json`` when not given) is removed then.
    """
    rundir = Path(rundir)
    old = previous
    if old is None and (rundir / "checkpoint.json").exists():
        old = read_json(rundir / "checkpoint.json").get("arrays")
    name = f"checkpoint-{int(scalars['n_events_rows'])}-{int(scalars['n_piece_rows'])}.npz"
    tmp = rundir / ("tmp-" + name)
    np.savez(tmp, **arrays)
    os.replace(tmp, rundir / name)
    write_json(rundir / "checkpoint.json", {**scalars, "arrays": name})
    if old and old != name and (rundir / old).exists():
        os.remove(rundir / old)
    return name


def load_checkpoint(rundir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The arrays and the scalars of a run directory's last checkpoint.

    Parameters
    ----------
    rundir : Path
        A run directory (``checkpoint.json`` and the ``.npz`` it names).

    Returns
    -------
    arrays : dict of str to ndarray
        Every array of the ``.npz`` file, copied out of it.
    scalars : dict
        ``checkpoint.json``.

    Raises
    ------
    PwlInputError
        If ``checkpoint.json`` is missing, unreadable or names no array file
        of the directory, or that file is missing, truncated or not an
        ``.npz`` archive (a user error of a damaged directory, not a traceback).
    """
    rundir = Path(rundir)
    scalars = read_json(rundir / "checkpoint.json")
    name = scalars.get("arrays") if isinstance(scalars, dict) else None
    if not isinstance(name, str) or Path(name).name != name:
        raise PwlInputError(str(rundir / "checkpoint.json"), f"names no array file of the run ({name!r})",
                            RECOVER_CHECKPOINT)
    path = rundir / name
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k].copy() for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise PwlInputError(str(path), f"cannot read the checkpoint arrays ({type(exc).__name__}: {exc})",
                            RECOVER_CHECKPOINT) from None
    return arrays, scalars


def read_csv(path: Path) -> dict[str, list[str]]:
    """Read a pwl CSV log into a dict of column -> list of str."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = rows[0].keys() if rows else []
    return {c: [r[c] for r in rows] for c in cols}
