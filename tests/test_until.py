"""``pwl run --until settled`` (``run(until_settled=...)``) on a real run, its resume, verify and CLI errors.

The run is the 50-disk packing (seed 1) under ``sine(0.05 P0, 40)``: its
contacts open and close every cycle while, after a transient, none slides.
Independent routes: events.csv and pieces.csv read as text (which kinds of
event each cycle has, the cumulative dissipation along the pieces).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pwl.analysis.verify import verify_run
from pwl.cli.main import main
from pwl.path.limit import HOLD
from pwl.path.runner import resume, run
from pwl.path.solver import RunOptions
from pwl.system.protocol import sine

from _rundirs import Kill, csv_rows, kill_at

AMPLITUDE, MAX_CYCLES = 0.05, 40
OPTIONS = RunOptions(checkpoint_every=4)


@pytest.fixture(scope="module")
def packing(packing50):
    return packing50  # (conftest's 50-disk packing, seed 1)


@pytest.fixture(scope="module")
def settled(packing, tmp_path_factory):
    outdir = tmp_path_factory.mktemp("until") / "run"
    result = run(packing, sine(AMPLITUDE * packing.pressure, MAX_CYCLES), outdir=outdir, options=OPTIONS,
                 until_settled=HOLD)
    return outdir, result


def test_until_settled_stops_at_the_elastic_shakedown(settled):
    """The run stops HOLD cycles into its limit, which the logs show to be one without slip.

    Real pwl run.  From the cycle the verdict holds from, events.csv has open and close rows only (no stick ->
    slip, no instability) and the cumulative dissipation of pieces.csv no longer grows: no contact slides.
    """
    outdir, result = settled
    summary = json.loads((outdir / "summary.json").read_text())
    limit = summary["limit"]
    assert summary["stopped"] == "settled" and summary["finished"]
    assert summary["until"] == {"rule": "settled", "hold": HOLD}
    assert limit["verdict"] == "elastic shakedown"
    since = limit["since"]
    cycles = csv_rows(outdir / "cycles.csv")
    assert len(cycles) == since + HOLD == limit["cycles"] < MAX_CYCLES
    events = csv_rows(outdir / "events.csv")
    late = [r["kind"] for r in events if since <= float(r["t"]) < since + HOLD]
    assert late and set(late) <= {"open", "close", "reversal"}
    assert any(r["kind"] == "stick_to_slip" for r in events if float(r["t"]) < since)
    pieces = csv_rows(outdir / "pieces.csv")
    tail = [float(p["dissipated"]) for p in pieces if float(p["t0"]) >= since]
    assert tail and max(tail) == min(tail)
    # the run stops after the event that ends the piece in which cycle since + HOLD - 1 completes
    t1 = [float(p["t1"]) for p in pieces]
    assert math.floor(t1[-1]) == since + HOLD and all(t < since + HOLD for t in t1[:-1])
    assert result.verdict is not None and result.verdict.since == since


def test_until_settled_run_verifies_and_resumes_to_the_same_bytes(packing, settled, tmp_path):
    """Killed mid-run and resumed: the same logs byte for byte and the same stop; pwl verify (with its rerun,
    which follows run.json's ``until``) passes.  Real pwl run."""
    outdir, result = settled
    report = verify_run(outdir)
    assert report.ok, report.first_failure
    at = result.summary["events"] // 2

    killer = kill_at(at)

    with pytest.raises(Kill):
        run(packing, sine(AMPLITUDE * packing.pressure, MAX_CYCLES), outdir=tmp_path / "b", options=OPTIONS,
            progress=killer, until_settled=HOLD)
    again = resume(tmp_path / "b")
    for name in ("events.csv", "pieces.csv", "cycles.csv"):
        assert (outdir / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert again.summary["stopped"] == "settled"
    assert again.summary["limit"] == result.summary["limit"]
    # a finished, settled run resumes to nothing more
    resume(tmp_path / "b")
    assert (outdir / "events.csv").read_bytes() == (tmp_path / "b" / "events.csv").read_bytes()


@pytest.mark.parametrize("argv, option", [
    (["--max-cycles", "5"], "--max-cycles"),
    (["--hold", "2"], "--hold"),
    (["--until", "settled", "--cycles", "3"], "--cycles"),
    (["--until", "settled", "--points", "0,0.1,0"], "--points"),
])
def test_until_options_that_do_not_go_together_are_one_line_errors(tmp_path, capsys, argv, option):
    """Each names the option and the fix, exit 2, before the packing is read."""
    code = main(["run", str(tmp_path / "missing.json"), "-o", str(tmp_path / "r"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(f"pwl: error: {option}:") and len(err.splitlines()) == 1


def test_resume_refuses_until_options(settled, capsys):
    """A resume follows run.json's ``until``: --until/--max-cycles/--hold are refused."""
    outdir, _ = settled
    assert main(["run", "--resume", str(outdir), "--until", "settled"]) == 2
    assert "--until" in capsys.readouterr().err


def test_until_below_one_is_refused(packing):
    with pytest.raises(Exception, match="until_settled"):
        run(packing, sine(AMPLITUDE * packing.pressure, 1), until_settled=0)


def test_report_has_a_cycles_section_with_the_runs_verdict(settled):
    """pwl report's section 9: the summary's verdict, the first and the limit loop side by side, every cycle
    (a short run is not thinned).  Real pwl run."""
    from pwl.analysis.report import write_report
    outdir, result = settled
    md = write_report(outdir).read_text()
    assert "## 9. Cycles" in md and "**elastic shakedown**" in md
    r = json.loads((outdir / "report.json").read_text())["cycles"]
    assert r["limit"]["verdict"] == result.summary["limit"]["verdict"]
    assert r["limit"]["since"] == result.summary["limit"]["since"]
    assert set(r["compare"]) == {"first", "limit"}
    assert r["compare"]["limit"]["t0"] >= r["limit"]["since"]
    # no slip in the limit's loop: the pieces there dissipate nothing
    assert r["compare"]["limit"]["energy"]["dissipated"] == 0.0 < r["compare"]["first"]["energy"]["dissipated"]
    assert [row["cycle"] for row in r["table"]] == [str(k) for k in range(r["n_cycles"])]
    # Ms just after the reversals of cycle 0 and of the limit's first cycle: those of their cycles.csv rows
    rows = csv_rows(outdir / "cycles.csv")
    for name, k in (("first", 0), ("limit", r["limit"]["since"])):
        got = r["compare"][name]["ms_reversals"]
        assert [repr(x) for x in got] == rows[k]["ms_reversals"].split(";") and len(got) == 2


def test_thinned_keeps_the_ends_and_the_marks():
    from pwl.analysis.limits import thinned
    assert thinned(10) == list(range(10))
    rows = thinned(1000, (613, None))
    assert len(rows) < 70 and {0, 4, 612, 613, 614, 995, 999} <= set(rows)


def test_cycles_figure_marks_the_limit(settled, tmp_path):
    """pwl plot's cycles figure: each panel function returns the figure of the axes it is given, and the limit
    is in the legend (tests/test_plots.py checks the files pwl plot writes)."""
    import matplotlib.pyplot as plt

    from pwl.analysis.limits import run_cycles
    from pwl.analysis.plots import plot_cycle_distance, plot_cycles
    outdir, _ = settled
    cycles = run_cycles(outdir)
    fig, axes = plt.subplots(3, 1)
    assert plot_cycles(cycles, ax=axes) is fig
    fig2, ax = plt.subplots()
    assert plot_cycle_distance(cycles, ax=ax) is fig2
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert any(t.startswith("elastic shakedown from cycle") for t in labels)
    plt.close("all")


def test_near_periodic_cycles_of_the_measured_run_are_its_plateau():
    """The stored 400-disk cycles.csv: the cycles with close states but no repeat lie in the plateau (5-50)."""
    from pwl.path.limit import near_periodic
    with open(Path(__file__).parent / "data" / "cycles_400_seed1_a0.2.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    plateau = near_periodic(rows)
    assert plateau and 5 <= min(plateau) and max(plateau) <= 50 and 16 in plateau


@pytest.mark.slow
@pytest.mark.parametrize("col", ["dinc", "rot_disks"])
def test_verify_rerun_catches_a_changed_comparison_column(settled, tmp_path, col):
    """A column no other check recomputes, changed and resealed: the rerun's cycles.csv differs.  Real pwl run."""
    import shutil

    from _rundirs import reseal
    outdir, _ = settled
    bad = tmp_path / "bad"
    shutil.copytree(outdir, bad)
    lines = (bad / "cycles.csv").read_text().splitlines(keepends=True)
    header = lines[0].rstrip("\n").split(",")
    fields = lines[4].rstrip("\n").split(",")
    k = header.index(col)
    fields[k] = repr(float(fields[k]) * 1.01) if col == "dinc" else "7"
    lines[4] = ",".join(fields) + "\n"
    (bad / "cycles.csv").write_text("".join(lines))
    reseal(bad)
    checks = {n: (ok, d) for n, ok, d in verify_run(bad).checks}
    assert checks["digests"][0]
    assert not checks["recomputed"][0] and f"cycles.csv row 3 {col}" in checks["recomputed"][1]


def test_cli_run_until_settled_prints_the_verdict(packing, tmp_path, capsys):
    """``pwl run --until settled --max-cycles N``: exit 0, the verdict and the stop on the summary lines, and the
    same logs as the API's run (the fixture).  Real pwl run."""
    from pwl.io import save_packing
    save_packing(packing, tmp_path / "p.json")
    code = main(["run", str(tmp_path / "p.json"), "--amplitude", str(AMPLITUDE), "--until", "settled",
                 "--max-cycles", str(MAX_CYCLES), "--to-strain", "0.01", "-o", str(tmp_path / "r"), "-q"])
    out = capsys.readouterr().out
    assert code == 0
    assert "verdict: elastic shakedown from cycle" in out and f"the verdict has held for {HOLD} cycles" in out
    assert "--to-strain 0.01: no extrapolation (the verdict is elastic shakedown)" in out
    run_json = json.loads((tmp_path / "r" / "run.json").read_text())
    assert run_json["until"] == {"rule": "settled", "hold": HOLD}


@pytest.mark.slow
def test_rotational_ratchet_of_a_50_disk_run_against_its_prefix_runs(packing):
    """The 50-disk packing at A = 0.2 P0 ratchets by rotations of single disks; the prefix runs ``sine(A, k)``,
    whose protocols end exactly at ``t = k``, give the states at three consecutive cycle starts of the limit:
    the rotations of the named disks advance by the same increment, which is the rows' ``du_rot``, and every
    other dof and spring returns within LIMIT_STATE of a radius.  Real pwl runs (about a minute)."""
    from pwl.system.model import build_model
    from pwl.tolerances import LIMIT_STATE
    a = 0.2 * packing.pressure
    result = run(packing, sine(a, 60), until_settled=HOLD)
    v = result.verdict
    assert v is not None and v.verdict == "ratcheting", v.evidence()
    disks = [int(d) for d in v.increment["rot_disks"].split(";")]
    m = build_model(packing, "stress")
    r = m.length_scale
    k0 = v.since
    states = [run(packing, sine(a, k)).state for k in (k0, k0 + 1, k0 + 2)]
    inc = [states[1].u - states[0].u, states[2].u - states[1].u]
    rot = m.dofs.disk_dof[disks] + 2
    assert np.all(np.abs(inc[0][rot]) > LIMIT_STATE * r)
    assert np.abs(inc[1] - inc[0]).max() <= LIMIT_STATE * r
    assert abs(np.abs(inc[0][rot]).max() / r - float(result.cycles[k0 + 1]["du_rot"])) <= LIMIT_STATE
    others = np.ones(inc[0].size, dtype=bool)
    others[rot] = False
    assert np.abs(inc[0][others]).max() <= LIMIT_STATE * r
    assert np.abs(states[1].dt - states[0].dt).max() <= LIMIT_STATE * r
