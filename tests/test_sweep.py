"""pwl sweep: a 2-worker LocalCluster grid, rerun skipping, failed points, the plot, the CLI lists."""
import argparse
import json

import pytest

from pwl.errors import PwlInputError

pytest.importorskip("distributed")

from pwl.analysis.sweep import plot_columns, read_table, run_key, sweep  # noqa: E402
from pwl.cli.sweep import add_sweep, parse_list  # noqa: E402

GRID = {"seed": [1, 2], "n_disks": [12], "mu": [0.3, 0.5], "cycles": [0.5]}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    # the failing point (amplitude -1: sine() raises) runs alongside the good ones
    grid = {**GRID, "amplitude": [0.2]}
    table = sweep(grid, out, n_workers=2, progress=False)
    bad = sweep({"seed": [1], "n_disks": [12], "amplitude": [-1.0], "cycles": [0.5]}, out / "bad",
                n_workers=2, progress=False)
    return out, table, bad


def test_table_has_one_ok_row_per_point(swept):
    out, table, _ = swept
    rows = read_table(table)
    assert len(rows) == 4
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows), rows
    got = {(int(r["seed"]), float(r["mu"])) for r in rows}
    assert got == {(1, 0.3), (1, 0.5), (2, 0.3), (2, 0.5)}
    for r in rows:
        assert int(r["n_disks"]) == 12 and float(r["cycles"]) == 0.5 and float(r["amplitude"]) == 0.2
        assert float(r["kt_ratio"]) == 0.5 and r["reused"] == "False"
        assert r["key"] == run_key({"seed": int(r["seed"]), "n_disks": 12, "mu": float(r["mu"]),
                                    "kt_ratio": 0.5, "amplitude": 0.2, "cycles": 0.5})
        assert int(r["count_reversal"]) == 1 and int(r["reversals"]) == 1
        summary = json.loads((out / "runs" / r["key"] / "run" / "summary.json").read_text())
        assert r["outcome"] == {"": "completed", "sample": "sample failed"}[summary["failure_kind"]]
        assert float(r["seconds"]) > 0
        # the measures come from the run: the row equals the run dir's row.json (floats by repr)
        saved = json.loads((out / "runs" / r["key"] / "row.json").read_text())
        assert repr(saved["stiffness_loading_k_first"]) == r["stiffness_loading_k_first"]
        assert (out / "runs" / r["key"] / "run" / "summary.json").exists()


def test_rerun_skips_finished_runs(swept):
    out, table, _ = swept
    rowfiles = sorted((out / "runs").glob("*/row.json"))
    assert len(rowfiles) == 4
    before = {p: p.stat().st_mtime_ns for p in rowfiles}
    # no cluster is needed when nothing is left to run
    table2 = sweep({**GRID, "amplitude": [0.2]}, out, n_workers=2, progress=False)
    rows = read_table(table2)
    assert len(rows) == 4 and all(r["status"] == "ok" and r["reused"] == "True" for r in rows)
    assert {p: p.stat().st_mtime_ns for p in rowfiles} == before


def test_failed_point_is_an_error_row(swept, tmp_path):
    _, _, bad = swept
    (row,) = read_table(bad)
    assert row["status"] == "error" and "amplitude" in row["error"]
    # mixed grid: a failing point does not stop the others; rerun retries nothing (row.json exists)
    table = sweep({"seed": [1], "n_disks": [12], "mu": [0.5], "amplitude": [0.2, -1.0], "cycles": [0.5]},
                  tmp_path, n_workers=2, progress=False)
    rows = {float(r["amplitude"]): r for r in read_table(table)}
    assert rows[0.2]["status"] == "ok" and rows[-1.0]["status"] == "error"
    assert (tmp_path / "runs" / rows[-1.0]["key"] / "row.json").exists()


def test_plot_file_written(swept, tmp_path):
    _, table, _ = swept
    path = plot_columns(table, "mu", "stiffness_loading_k_first", tmp_path / "p.png")
    assert path.exists() and path.stat().st_size > 1000
    with pytest.raises(PwlInputError, match="^y: no column"):  # the argument; pwl sweep says --plot y
        plot_columns(table, "mu", "no_such_column", tmp_path / "q.png")


def test_cli_lists_and_parser(tmp_path):
    assert parse_list("1-3,7", "--seeds", int) == [1, 2, 3, 7]
    assert parse_list("0.1,0.5", "--mu") == [0.1, 0.5]
    for bad in ("1-", "a", "3-1", "1,1"):
        with pytest.raises(PwlInputError):
            parse_list(bad, "--seeds", int)
    ap = argparse.ArgumentParser()
    add_sweep(ap.add_subparsers())
    args = ap.parse_args(["sweep", "-o", str(tmp_path), "--seeds", "1-20", "--plot", "mu"])
    assert callable(args.func)
    with pytest.raises(PwlInputError):
        args.func(args)  # --plot needs two columns, refused before any run


def test_without_dask_a_clear_input_error(monkeypatch, tmp_path):
    import sys
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(PwlInputError, match=r"pip install pwl\[sweep\]"):
        sweep(GRID, tmp_path, progress=False)


@pytest.mark.parametrize("kind, outcome", [("", "completed"), ("sample", "sample failed"),
                                           ("solver", "solver stopped")])
def test_a_row_says_how_its_run_ended(kind, outcome):
    """The ``outcome`` column tells the three ends of a run apart, as ``pwl run``'s exit code 0 / 3 / 4 does."""
    from pwl.analysis.sweep import flatten
    row = flatten({"failure_kind": kind, "finished": True}, {}, 1.0)
    assert row["outcome"] == outcome


def test_rows_carry_the_verdict_and_the_ratchet():
    """The verdict columns come from summary.json's ``limit`` (here a hand-written one)."""
    from pwl.analysis.sweep import flatten
    limit = {"verdict": "ratcheting", "since": 12, "events_from": 10, "cycles": 17, "dissipated": 2.5e-6,
             "increment": {"dgamma": 3e-4, "dwall": 0.01, "du_rot": 2e-5, "rot_disks": "4;9"}}
    row = flatten({"limit": limit, "stopped": "settled"}, {}, 17.0)
    assert (row["verdict"], row["limit_cycle"], row["limit_events_from"], row["cycles_run"]) == \
        ("ratcheting", 12, 10, 17)
    assert (row["limit_dissipated"], row["ratchet_dgamma"], row["ratchet_rot_disks"]) == (2.5e-6, 3e-4, "4;9")
    assert row["stopped"] == "settled"
    failed = flatten({"limit": {"verdict": "failed", "since": 3}}, {}, 1.0)
    assert failed["verdict"] == "failed" and failed["limit_cycle"] is None


def test_shakedown_map_has_one_marker_per_run(tmp_path):
    """The map of a hand-written table: one marker per row, coloured by the verdict, the legend in order."""
    import matplotlib.pyplot as plt

    from pwl.analysis.sweep import VERDICT_COLOURS, shakedown_map
    verdicts = ["elastic shakedown", "alternating plasticity", "ratcheting", "not settled", "failed"]
    lines = ["seed,mu,amplitude,status,verdict"]
    for k, v in enumerate(verdicts):
        for seed in (1, 2):
            lines.append(f"{seed},{0.3 if k % 2 else 0.5},{0.1 * (k + 1)},ok,{v}")
    lines.append("3,0.5,0.9,error,")
    (tmp_path / "table.csv").write_text("\n".join(lines) + "\n")
    fig = shakedown_map(tmp_path / "table.csv")
    ax = fig.axes[0]
    assert len(ax.collections) == 11
    assert [t.get_text() for t in ax.get_legend().get_texts()] == verdicts + ["error"]
    colours = {tuple(c.get_facecolor()[0][:3]) for c in ax.collections[:2]}
    from matplotlib.colors import to_rgb
    assert colours == {to_rgb(VERDICT_COLOURS["elastic shakedown"])}
    plt.close(fig)
