"""Fault injection: a 400-disk run killed at random moments, with and without damage to its logs.

Every resume must give logs byte-identical to the uninterrupted run's, or be
refused with a one-line error naming the damaged log (exit 2) and leave the
directory as it was: never exit 0 with rows lost.  Slow (a few dozen CLI
processes): ``python -m pytest -m slow tests/test_fault_injection.py``.
"""
from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _packings import path_of

pytestmark = pytest.mark.slow

PACKING = path_of(400, 1)
ARGS = ["--amplitude", "0.2", "--cycles", "1", "-q"]
KILLS = 20


def _pwl(*args: str) -> list[str]:
    return [sys.executable, "-m", "pwl", *args]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run and the time it takes, process start included (the second of two runs:
    the first may compile the package's bytecode)."""
    base = tmp_path_factory.mktemp("ref")
    subprocess.run(_pwl("run", str(PACKING), *ARGS, "-o", str(base / "warm")), check=True)
    out = base / "r"
    t0 = time.perf_counter()
    subprocess.run(_pwl("run", str(PACKING), *ARGS, "-o", str(out)), check=True)
    return out, time.perf_counter() - t0


def _killed(tmp_path: Path, fraction: float, seconds: float) -> Path | None:
    """A run SIGKILLed once its first checkpoint is written plus ``fraction`` of the time left to its end.

    None if it finished first.
    """
    out = tmp_path / "r"
    t0 = time.perf_counter()
    proc = subprocess.Popen(_pwl("run", str(PACKING), *ARGS, "-o", str(out)))
    while proc.poll() is None and not (out / "checkpoint.json").exists():
        time.sleep(0.005)
    left = max(seconds - (time.perf_counter() - t0), 0.0)
    time.sleep(fraction * left)
    if proc.poll() is not None:
        return None
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    return out


def _same_logs(a: Path, b: Path) -> bool:
    return all((a / n).read_bytes() == (b / n).read_bytes() for n in ("events.csv", "pieces.csv"))


def _resume(d: Path) -> subprocess.CompletedProcess:
    return subprocess.run(_pwl("run", "--resume", str(d), "-q"), capture_output=True, text=True)


def _damage_delete(d: Path) -> str:
    (d / "events.csv").unlink()
    return "events.csv"


def _damage_head(d: Path) -> str:
    rec = json.loads((d / "checkpoint.json").read_text())["logs"]["pieces.csv"]
    lines = (d / "pieces.csv").read_bytes().split(b"\n")
    (d / "pieces.csv").write_bytes(b"\n".join(lines[:max(rec["rows"] // 2, 1) + 1]) + b"\n")
    return "pieces.csv"


def _damage_truncate(d: Path) -> str:
    rec = json.loads((d / "checkpoint.json").read_text())["logs"]["events.csv"]
    with open(d / "events.csv", "rb+") as fh:
        fh.truncate(max(rec["bytes"] - 400, 1))
    return "events.csv"


def _damage_edit(d: Path) -> str:
    data = bytearray((d / "pieces.csv").read_bytes())
    rec = json.loads((d / "checkpoint.json").read_text())["logs"]["pieces.csv"]
    at = data.index(b"\n") + 3  # inside the first data row, which every checkpoint covers
    data[at] = ord("7") if data[at] != ord("7") else ord("8")
    (d / "pieces.csv").write_bytes(bytes(data))
    assert at < rec["bytes"]
    return "pieces.csv"


DAMAGES = [None, _damage_delete, _damage_head, _damage_truncate, _damage_edit]


def test_every_kill_resumes_byte_identical_or_is_refused(reference, tmp_path):
    ref, seconds = reference
    rng = random.Random(20261222)
    outcomes = {"identical": 0, "refused": 0, "finished_before_kill": 0}
    k = 0
    for attempt in range(3 * KILLS):
        if k == KILLS:
            break
        case = tmp_path / f"attempt{attempt}"
        case.mkdir()
        d = _killed(case, rng.uniform(0.0, 0.7), seconds)
        if d is None:
            outcomes["finished_before_kill"] += 1
            continue
        k += 1
        damage = DAMAGES[k % len(DAMAGES)]
        if damage is None or not json.loads((d / "checkpoint.json").read_text())["logs"]["events.csv"]["rows"]:
            if damage is not None:  # nothing covered by the checkpoint yet to damage: plain resume
                damage = None
        named = damage(d) if damage is not None else None
        before = {p.name: p.read_bytes() for p in d.iterdir()}
        res = _resume(d)
        if named is None:
            assert res.returncode == 0, res.stderr
            assert _same_logs(d, ref), f"kill {k}: resumed logs differ from the uninterrupted run"
            outcomes["identical"] += 1
        else:
            err = res.stderr.strip().splitlines()
            assert res.returncode == 2 and len(err) == 1 and named in err[0], (k, damage.__name__, res.stderr)
            assert {p.name: p.read_bytes() for p in d.iterdir()} == before, f"kill {k}: a refused resume wrote"
            outcomes["refused"] += 1
    assert k == KILLS and outcomes["identical"] >= 3 and outcomes["refused"] >= 3, outcomes


def test_a_killed_copy_resumes_byte_identical_after_a_second_kill(reference, tmp_path):
    """Kill, resume, kill the resume, resume again: still the uninterrupted run's bytes."""
    ref, seconds = reference
    d = None
    for fraction in (0.3, 0.5, 0.7):
        shutil.rmtree(tmp_path / "r", ignore_errors=True)
        d = _killed(tmp_path, fraction, seconds)
        if d is not None:
            break
    if d is None:
        pytest.skip("the run finished before every kill")
    proc = subprocess.Popen(_pwl("run", "--resume", str(d), "-q"))
    time.sleep(0.3)
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    res = _resume(d)
    assert res.returncode == 0, res.stderr
    assert _same_logs(d, ref)
