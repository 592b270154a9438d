"""The benchmark runner's output (never its speed): run once at a tiny size.

The per-cycle window is checked against an independent count: the events
of a plain run of the same protocol from its first reversal row on.
"""
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import pwl
from pwl.linalg.backends import choose
from pwl.path.runner import run
from pwl.path.solver import RunOptions
from pwl.system.protocol import sine

from _forcing import force_no_consistent_set

bench = pytest.importorskip("benchmarks.__main__")
naive = pytest.importorskip("benchmarks.naive")


def _window_events(result):
    """Events of a plain run from its first reversal row on: the benchmark's window."""
    first = next(e["event"] for e in result.events if e["kind"] == "reversal")
    return result.summary["events"] - first


def test_one_cycle_row_and_cache(tmp_path):
    out = tmp_path / "bench.json"
    assert bench.main(["--sizes", "20", "--repeat", "1", "--cache", str(tmp_path / "c"), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    row = doc["rows"][0]
    assert doc["blas"] and all(b["num_threads"] >= 1 for b in doc["blas"])
    p = pwl.prepare(20, seed=1)  # prepared here, as the benchmark does (not the stored one)
    # the cached packing is the prepared one
    assert bench.load_packing(tmp_path / "c" / "packing_20_seed1.json").positions.tolist() == p.positions.tolist()
    result = run(p, sine(0.2 * p.pressure, 1.25))
    assert row["events"] == row["woodbury_events"] == _window_events(result) > 0
    # the refactor mode's events and failure are its own (the modes round differently)
    refactor = run(p, sine(0.2 * p.pressure, 1.25), options=RunOptions(linear_algebra="refactor"))
    assert row["refactor_events"] == _window_events(refactor) > 0
    assert row["refactor_failure"] == refactor.summary["failure"] == ""
    assert row["woodbury_seconds"] > 0 and row["refactor_seconds"] > 0
    assert row["seconds_per_event"] == pytest.approx(row["woodbury_seconds"] / row["events"])
    assert row["per_event_over_floor"] == pytest.approx(row["seconds_per_event"] / row["solve_floor_seconds"])
    # the floor is a solve with the run's own factor: a stress-controlled all-stick stiffness is
    # symmetric positive definite, so the chosen backend factorises it
    assert row["factor"] == choose()
    assert row["refactor_over_woodbury"] == pytest.approx(row["refactor_seconds"] / row["woodbury_seconds"])
    assert row["woodbury_cpu_seconds"] > 0 and row["refactor_cpu_seconds"] > 0
    assert row["refactor_over_woodbury_cpu"] == pytest.approx(row["refactor_cpu_seconds"] / row["woodbury_cpu_seconds"])
    assert row["woodbury_peak_rss_mib"] > 10
    # the event times: one per window event, the median and p90 between the fastest and the mean's bound
    assert 0 < row["median_event_seconds"] <= row["p90_event_seconds"] <= row["woodbury_seconds"]
    assert row["median_event_over_floor"] == pytest.approx(row["median_event_seconds"] / row["solve_floor_seconds"])
    # the naive reference (benchmarks/naive.py): its own window, per event against pwl's
    slow = naive.naive_run(p, sine(0.2 * p.pressure, 1.25))
    assert row["naive_events"] == _window_events(slow) > 0 and row["naive_failure"] == ""
    assert row["naive_seconds_per_event"] == pytest.approx(row["naive_seconds"] / row["naive_events"])
    assert row["naive_over_pwl"] == pytest.approx(row["naive_seconds_per_event"] / row["seconds_per_event"])
    # import pwl in fresh processes, the fastest of IMPORT_REPEAT
    assert doc["import_pwl_seconds"] > 0


def test_event_times_are_one_per_window_event(packing50):
    """The window's event times: one per event of the window (not the
    protocol's last call, which is no event), summing to at most its time."""
    seconds, events, facts = bench.time_cycle(packing50, "woodbury")
    assert facts["window_events_timed"] == events > 0
    assert facts["median_event_seconds"] * events <= 2 * seconds  # (a median is at most twice a positive mean)


def test_a_run_over_its_time_limit_is_recorded_not_awaited(tmp_path, capsys):
    assert bench.main(["--sizes", "20", "--modes", "woodbury", "--repeat", "1", "--timeout", "0.01",
                       "--cache", str(tmp_path)]) == 0
    assert "stopped after its 0 s time limit" in capsys.readouterr().out


def test_a_stopped_run_reports_its_window_so_far(packing50, tmp_path, monkeypatch):
    """The progress file of a run (--timeout's partial window) holds the
    window's events and seconds so far: at the end of a whole run, its
    window's events, in at most the run's time."""
    monkeypatch.setattr(bench, "PROGRESS_EVERY", 0.0)  # (a write at every event of the window)
    progress = tmp_path / "progress.json"
    seconds, events, _ = bench.time_cycle(packing50, "woodbury", progress)
    so_far = json.loads(progress.read_text())
    assert so_far["partial_events"] == events and 0 < so_far["partial_seconds"] <= seconds


def test_relaxations_in_the_window_are_counted_and_timed(packing50, monkeypatch):
    """One instability forced on the way down (tests/_forcing.py) falls in the
    cycle window; the window's relaxations are those of a plain run with the
    same forcing."""
    p = packing50
    force_no_consistent_set(monkeypatch)
    plain = run(p, sine(0.2 * p.pressure, 1.25)).summary
    assert plain["instabilities"] == 1 and not plain["failure"]
    force_no_consistent_set(monkeypatch)
    seconds, events, facts = bench.time_cycle(p, "woodbury")
    assert facts["relaxations"] == plain["costs"]["relaxations"] >= 1
    assert 0 < facts["relaxation_seconds"] < seconds and facts["failure"] == ""


def test_the_table_says_when_the_modes_windows_differ():
    base = {"n_disks": 7, "events": 10, "woodbury_seconds": 1.0, "refactor_seconds": 2.0,
            "seconds_per_event": 0.1, "solve_floor_seconds": 0.01, "refactor_over_woodbury": 2.0}
    assert "unequal windows" not in bench.table([{**base, "refactor_events": 10, "refactor_failure": ""}])
    assert "window had 12 events" in bench.table([{**base, "refactor_events": 12, "refactor_failure": ""}])
    failed = bench.table([{**base, "refactor_events": 4, "refactor_failure": "event 4: no equilibrium"}])
    assert "the refactor run failed, so R/W compares unequal windows: event 4: no equilibrium" in failed
    assert "naive run's window" not in bench.table([{**base, "naive_events": 10, "naive_failure": ""}])
    assert "naive run's window had 11 events" in bench.table([{**base, "naive_events": 11, "naive_failure": ""}])


def test_the_json_holds_each_size_measured_before_a_later_one_fails(tmp_path, monkeypatch):
    out = tmp_path / "bench.json"
    real = bench._subprocess_row

    def second_size_fails(n, mode, repeat, cache, timeout):
        if n == 30:
            raise SystemExit("benchmark N=30 woodbury failed")
        return real(n, mode, repeat, cache, timeout)

    monkeypatch.setattr(bench, "_subprocess_row", second_size_fails)
    with pytest.raises(SystemExit):
        bench.main(["--sizes", "20", "30", "--modes", "woodbury", "--repeat", "1",
                    "--cache", str(tmp_path), "-o", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert [r["n_disks"] for r in rows] == [20] and rows[0]["events"] > 0


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="reads /proc")
def test_a_terminated_runner_takes_its_measuring_child_with_it(tmp_path):
    """SIGTERM to ``python -m benchmarks`` while a (size, mode) is measured in
    its subprocess: the child is killed too, not left running."""
    bench.cached_packing(20, tmp_path)  # so that the parent goes straight to the child
    repo = Path(bench.__file__).resolve().parents[1]
    parent = subprocess.Popen([sys.executable, "-m", "benchmarks", "--sizes", "20", "--modes", "woodbury",
                               "--repeat", "100000", "--cache", str(tmp_path)], cwd=repo,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def children():
        found = []
        for d in Path("/proc").iterdir():
            try:
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"--one" in cmd and str(tmp_path).encode() in cmd:
                found.append(int(d.name))
        return found

    deadline = time.monotonic() + 60
    while not children() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert children(), "the measuring child never started"
    parent.send_signal(signal.SIGTERM)
    assert parent.wait(timeout=30) == 128 + signal.SIGTERM
    deadline = time.monotonic() + 10
    while children() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert children() == []
