"""A run's cycles and its verdict, read back from its directory (``pwl report``, ``pwl plot``, ``pwl sweep``).

Contract
--------
:func:`run_cycles` reads ``cycles.csv`` (no rows for a run directory without
one) and classifies it with :func:`pwl.path.limit.classify`, with the
run's own ``hold`` (``run.json``'s ``until``, else
:data:`pwl.path.limit.HOLD`) and its failure (``summary.json``), so the
verdict is the one the run's summary states.  :func:`thinned` picks the rows
of a long run that a table shows.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pwl.analysis.rundir import open_run
from pwl.path.limit import HOLD, Verdict, classify

__all__ = ["RunCycles", "run_cycles", "thinned", "TABLE_ROWS"]

#: A report's table of cycles shows at most about this many rows.
TABLE_ROWS = 40


@dataclass(frozen=True)
class RunCycles:
    """The cycles of a run.

    Attributes
    ----------
    rows : list of dict
        cycles.csv rows as text, cycle 0 first (empty without cycles.csv).
    columns : dict of str to ndarray
        The same as float columns, shape ``(len(rows),)`` (NaN where empty).
    verdict : Verdict or None
        None without cycles.csv, or with one without the columns that compare
        a cycle with the one before (``same_events`` ...).
    """

    rows: list[dict[str, str]]
    columns: dict[str, np.ndarray]
    verdict: Verdict | None


def run_cycles(rundir: str | Path) -> RunCycles:
    """The cycles.csv rows of a run directory and their verdict (module docstring).

    Parameters
    ----------
    rundir : path
        A run directory.

    Returns
    -------
    RunCycles
    """
    run = open_run(rundir)
    if not run.has("cycles.csv"):
        return RunCycles([], {}, None)
    log = run.log("cycles")
    raw = log.raw()
    rows = [{c: raw[c][r] for c in log.header} for r in range(len(log))]
    cols = {c: log.num(c) for c in log.header if c not in ("rot_disks", "signature")}
    if "same_events" not in log.header:  # a cycles.csv without the comparison columns: no verdict
        return RunCycles(rows, cols, None)
    until = run.meta.get("until") or {}
    summary = run.summary() or {}
    hold = int(until.get("hold", HOLD))
    return RunCycles(rows, cols, classify(rows, hold, str(summary.get("failure", "") or "")))


def thinned(n: int, marks: tuple[int | None, ...] = (), keep: int = TABLE_ROWS) -> list[int]:
    """The rows of an ``n``-row table to show: all when ``n <= keep``, else the first and last five, every
    ``ceil(n / keep)``-th row, and the ``marks`` (and the rows either side of each).

    Parameters
    ----------
    n : int
    marks : tuple of int or None
        Rows that must appear (the limit's first cycle ...); None is ignored.
    keep : int

    Returns
    -------
    list of int
        Sorted row numbers.
    """
    if n <= keep:
        return list(range(n))
    step = -(-n // keep)
    pick = set(range(5)) | set(range(max(n - 5, 0), n)) | set(range(0, n, step))
    for m in marks:
        if m is not None:
            pick |= {r for r in (m - 1, m, m + 1) if 0 <= r < n}
    return sorted(pick)
