"""Helpers of the tests that kill, resume and damage run directories."""
from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path


class Kill(Exception):
    """Raised by :func:`kill_at`'s callback: the run stops where a kill would stop it."""


def kill_at(n_events: int):
    """A ``progress`` callback for ``run`` that raises :class:`Kill` once the run has ``n_events`` events."""
    def progress(state) -> None:
        if state.n_events == n_events:
            raise Kill()
    return progress


def csv_rows(path) -> list[dict[str, str]]:
    """The rows of a run's CSV log as dicts of strings (csv.DictReader)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def reseal(d: Path) -> None:
    """Record in checkpoint.json the digests of the logs as they are now (the first ``rows`` rows of each),
    as a tamperer who recomputes them would: ``pwl verify``'s other checks must then see the change."""
    path = d / "checkpoint.json"
    sc = json.loads(path.read_text())
    for name, rec in sc.get("logs", {}).items():
        data = (d / name).read_bytes()
        lines = data.split(b"\n")
        prefix = b"\n".join(lines[:rec["rows"] + 1]) + b"\n" if len(lines) > rec["rows"] + 1 else data
        rec.update(bytes=len(prefix), sha256=hashlib.sha256(prefix).hexdigest())
    path.write_text(json.dumps(sc))
