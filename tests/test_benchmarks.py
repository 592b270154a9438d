"""The benchmark runner's output (never its speed): run once at a tiny size.

The per-cycle window is checked against an independent count: the events
of a plain run of the same protocol from its first reversal row on.
"""
import json

import pytest

import pwl
from pwl.protocol import sine
from pwl.runner import run

from _forcing import force_no_consistent_set

bench = pytest.importorskip("benchmarks.__main__")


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
    first = next(e["event"] for e in result.events if e["kind"] == "reversal")
    assert row["events"] == result.summary["events"] - first > 0
    assert row["woodbury_seconds"] > 0 and row["refactor_seconds"] > 0
    assert row["seconds_per_event"] == pytest.approx(row["woodbury_seconds"] / row["events"])
    assert row["per_event_over_floor"] == pytest.approx(row["seconds_per_event"] / row["solve_floor_seconds"])
    assert row["refactor_over_woodbury"] == pytest.approx(row["refactor_seconds"] / row["woodbury_seconds"])
    assert row["woodbury_cpu_seconds"] > 0 and row["refactor_cpu_seconds"] > 0
    assert row["refactor_over_woodbury_cpu"] == pytest.approx(row["refactor_cpu_seconds"] / row["woodbury_cpu_seconds"])
    assert row["woodbury_peak_rss_mib"] > 10
    # the event times: one per window event, the median and p90 between the fastest and the mean's bound
    assert 0 < row["median_event_seconds"] <= row["p90_event_seconds"] <= row["woodbury_seconds"]
    assert row["median_event_over_floor"] == pytest.approx(row["median_event_seconds"] / row["solve_floor_seconds"])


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
