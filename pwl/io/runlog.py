"""Run directory: streamed CSV logs, the checkpoint and the summary.

Contract
--------
A run directory holds

* ``events.csv`` — one row per status change (columns :data:`EVENT_COLUMNS`);
* ``pieces.csv`` — one row per piece (columns :data:`PIECE_COLUMNS`);
* ``checkpoint.json`` + the ``checkpoint-*.npz`` it names — the solver state after the
  last checkpointed event and the number of log rows written then;
* ``summary.json`` — written at the end of the run;
* ``run.json`` — the run's parameters and a copy of the packing, written
  first, so ``pwl run --resume`` needs nothing else.

Floats are written with ``repr`` (shortest round-trip form), so reading a
log back with ``float()`` gives the same bits.  Rows are flushed in small
batches, so a killed run keeps what it had; on resume the logs are
truncated to the row counts of the checkpoint and the run continues, giving
the same bytes as an uninterrupted run.  See docs/formats.md.
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from pwl.errors import PwlInputError

__all__ = ["EVENT_COLUMNS", "PIECE_COLUMNS", "CsvLog", "write_json", "read_json",
           "save_checkpoint", "load_checkpoint", "read_csv"]

EVENT_COLUMNS = ("index", "event", "kind", "cause", "dsig", "load", "gamma", "t", "contact", "i", "j", "status",
                 "vn", "vt", "vs", "sgn_dt", "fn", "ft", "dk_eq30", "dk_exact", "k_before",
                 "k_after", "n_sliding", "n_closed", "method", "pivots", "n_critical", "assignments", "released")
PIECE_COLUMNS = ("index", "segment", "dsig0", "dsig1", "load0", "load1", "gamma0", "gamma1", "t0", "t1", "k", "vksv",
                 "gv", "n_stick", "n_sliding", "n_open", "ms", "elastic_energy0", "elastic_energy1",
                 "dissipated", "work", "residual", "min_fn", "min_fs", "min_vs", "dlx", "dly")


def _fmt(x) -> str:
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    if isinstance(x, (np.integer,)):
        return str(int(x))
    return str(x)


class CsvLog:
    """Append-only CSV log with a fixed header, flushed every ``batch`` rows."""

    def __init__(self, path: Path, columns, *, rows: int | None = None, batch: int = 64):
        self.path, self.columns, self.batch = Path(path), tuple(columns), batch
        if rows is None or not self.path.exists():
            with open(self.path, "w", newline="") as fh:
                fh.write(",".join(self.columns) + "\n")
            self.rows = 0
        else:
            self._truncate(rows)
            self.rows = rows
        self._fh = open(self.path, "a", newline="")
        self._pending = 0

    def _truncate(self, rows: int) -> None:
        with open(self.path, "rb+") as fh:
            lines = fh.read().split(b"\n")
            keep = b"\n".join(lines[: rows + 1]) + b"\n"
            fh.seek(0)
            fh.write(keep)
            fh.truncate()

    def write(self, row: dict) -> None:
        self._fh.write(",".join(_fmt(row.get(c, "")) for c in self.columns) + "\n")
        self.rows += 1
        self._pending += 1
        if self._pending >= self.batch:
            self.flush()

    def flush(self) -> None:
        self._fh.flush()
        self._pending = 0

    def close(self) -> None:
        self._fh.flush()
        self._fh.close()


def write_json(path: Path, obj) -> None:
    """Write JSON atomically (tmp file + rename); NaN written as null."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    text = json.dumps(_clean(obj), indent=1, allow_nan=False)
    with open(tmp, "w") as fh:
        fh.write(text + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _clean(obj):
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


def read_json(path: Path):
    """Read a JSON file of a run directory; a missing or damaged one is a user error."""
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:
        raise PwlInputError(str(path), f"missing or damaged ({exc})",
                            "start a new run, or restore the file from the directory's backup") from None


def save_checkpoint(rundir: Path, arrays: dict, scalars: dict) -> None:
    """Write the arrays to a new ``checkpoint-<n>.npz``, then ``checkpoint.json``.

    The JSON file names its array file and is replaced atomically: it is the
    commit point, so a run killed at any moment leaves a consistent pair.
    """
    rundir = Path(rundir)
    old = read_json(rundir / "checkpoint.json").get("arrays") if (rundir / "checkpoint.json").exists() else None
    name = f"checkpoint-{int(scalars['n_events_rows'])}-{int(scalars['n_piece_rows'])}.npz"
    tmp = rundir / ("tmp-" + name)
    np.savez(tmp, **arrays)
    os.replace(tmp, rundir / name)
    write_json(rundir / "checkpoint.json", {**scalars, "arrays": name})
    if old and old != name and (rundir / old).exists():
        os.remove(rundir / old)


def load_checkpoint(rundir: Path):
    rundir = Path(rundir)
    scalars = read_json(rundir / "checkpoint.json")
    with np.load(rundir / scalars["arrays"]) as z:
        arrays = {k: z[k].copy() for k in z.files}
    return arrays, scalars


def read_csv(path: Path) -> dict:
    """Read a pwl CSV log into a dict of column -> list of str."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = rows[0].keys() if rows else []
    return {c: [r[c] for r in rows] for c in cols}
