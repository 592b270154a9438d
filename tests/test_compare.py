"""``pwl compare``: a DEM time series against a run's exact path (pwl.analysis.compare).

The synthetic DEM series here are the exact path, evaluated by this file's
own lookup (the piece whose time range holds t, linear in the load on it),
plus known errors that the comparison must recover.
"""
import csv
import json
import math

import numpy as np
import pytest

from pwl.analysis.compare import DemSeries, ExactPath, compare, fit_error, loop_area, parse_columns, read_dem_csv
from pwl.cli.main import main
from pwl.errors import PwlInputError
from pwl.path.runner import run
from pwl.system.protocol import sine

from _packings import prepared

AMP = 0.2


@pytest.fixture(scope="module")
def rundir(tmp_path_factory):
    packing = prepared(30, seed=3)
    out = tmp_path_factory.mktemp("compare") / "run"
    run(packing, sine(AMP * packing.pressure, 2), outdir=out)
    return out


def _pieces(rundir):
    with open(rundir / "pieces.csv") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _exact_by_time(p, t, dsig):
    """gamma of the piece whose [t0, t1] holds t, linear in the load on it."""
    out = np.empty(t.size)
    for n, (tt, d) in enumerate(zip(t, dsig)):
        k = min(int(np.searchsorted(p["t1"], tt, side="left")), p["t1"].size - 1)
        d0, d1, g0, g1 = p["dsig0"][k], p["dsig1"][k], p["gamma0"][k], p["gamma1"][k]
        out[n] = g0 if d1 == d0 else g0 + (d - d0) / (d1 - d0) * (g1 - g0)
    return out


def _series(rundir, per_cycle=400):
    p = _pieces(rundir)
    p0 = json.loads((rundir / "run.json").read_text())["packing"]["pressure"]
    t = np.arange(2 * per_cycle + 1) / per_cycle
    dsig = AMP * p0 * np.sin(2 * np.pi * t)
    dsig[np.abs(dsig) < 1e-18 * p0] = 0.0
    return p, p0, t, dsig, _exact_by_time(p, t, dsig)


def _write(path, header, cols):
    with open(path, "w") as fh:
        fh.write(",".join(header) + "\n")
        for row in zip(*cols):
            fh.write(",".join(repr(float(x)) for x in row) + "\n")


def test_loop_area_of_a_lagging_sine_is_pi_a_g_sin_phi():
    # dsig = A sin(x), gamma = G sin(x - phi): the loop integral is pi A G sin(phi)
    x = np.linspace(0, 2 * np.pi, 4001)[:-1]
    a, g, phi = 2.0, 3.0, 0.3
    assert loop_area(a * np.sin(x), g * np.sin(x - phi)) == pytest.approx(np.pi * a * g * np.sin(phi), rel=1e-5)
    assert loop_area(a * np.sin(x), g * np.sin(x + phi)) == pytest.approx(-np.pi * a * g * np.sin(phi), rel=1e-5)


def test_fit_error_recovers_offset_in_phase_and_lag_and_a_delay():
    t = np.linspace(0, 2, 801)
    dsig = 0.5 * np.sin(2 * np.pi * t)
    got = fit_error(t, 0.003 + 0.01 * np.sin(2 * np.pi * t) + 0.02 * np.cos(2 * np.pi * t), dsig)
    assert got["offset"] == pytest.approx(0.003, abs=1e-6)
    assert got["in_phase"] == pytest.approx(0.01, abs=1e-5)
    assert got["lag"] == pytest.approx(0.02, rel=1e-3)
    # a response delayed by delta, in units of its peak-to-peak range 2: e = (sin(x - 2 pi delta) - sin x) / 2
    delta = 1e-3
    e = (np.sin(2 * np.pi * (t - delta)) - np.sin(2 * np.pi * t)) / 2
    assert fit_error(t, e, dsig)["delay_cycles"] == pytest.approx(delta, rel=1e-2)


def test_exact_path_at_samples_matches_a_lookup_by_time(rundir):
    p, p0, t, dsig, g = _series(rundir)
    path = ExactPath(p)
    assert np.allclose(path.gamma_at(t, dsig), g, rtol=0, atol=1e-12 * np.abs(g).max())


def test_compare_recovers_a_known_error_and_the_exact_numbers(rundir):
    p, p0, t, dsig, g = _series(rundir)
    rng = g.max() - g.min()
    e_in, e_lag, e_off = 0.01, -0.004, 0.002
    g_dem = g + rng * (e_off + e_in * np.sin(2 * np.pi * t) + e_lag * np.cos(2 * np.pi * t))
    with open(rundir / "cycles.csv") as fh:
        areas = {int(r["cycle"]): float(r["loop_area"]) for r in csv.DictReader(fh)}
    res = compare(ExactPath(p), DemSeries(t=t, dsig=dsig, gamma=g_dem, ms=None), areas)
    err = res["error"]
    assert res["range"] == pytest.approx(rng, rel=1e-6)
    assert err["in_phase"] == pytest.approx(e_in, abs=2e-5)
    assert err["lag"] == pytest.approx(e_lag, abs=2e-5)
    assert err["offset"] == pytest.approx(e_off, abs=2e-5)
    assert err["max_abs"] == pytest.approx(e_off + math.hypot(e_in, e_lag), rel=1e-3)
    # the same samples without error: the DEM's numbers are the exact path's
    res0 = compare(ExactPath(p), DemSeries(t=t, dsig=dsig, gamma=g, ms=None), areas)
    assert res0["error"]["max_abs"] < 1e-9
    assert len(res0["reversals"]) == 4
    for r in res0["reversals"]:
        assert abs(r["k_rel_diff"]) < 5e-3  # interpolation between samples only
        assert r["k_exact"] > 0
    assert [c["cycle"] for c in res0["cycles"]] == [0, 1]
    for c in res0["cycles"]:
        assert c["area_dem"] == pytest.approx(c["area_exact_at_samples"], rel=1e-12)
        assert c["area_exact_at_samples"] == pytest.approx(c["area_exact"], rel=2e-2)  # the solver's cycles.csv


def test_cli_on_the_default_columns_and_on_other_names(rundir, tmp_path, capsys):
    p, p0, t, dsig, g = _series(rundir, per_cycle=200)
    ms = np.interp(t, p["t0"], p["ms"])
    g_dem = g * 1.01
    _write(tmp_path / "dem.csv", ["t", "dsig", "gamma", "ms", "extra"], [t, dsig, g_dem, ms, 0 * t])
    assert main(["compare", str(rundir), str(tmp_path / "dem.csv"), "-o", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "in phase with the load" in out and "loop area" in out
    a = json.loads((tmp_path / "a" / "compare.json").read_text())
    assert (tmp_path / "a" / "compare.png").stat().st_size > 1000
    # another code's names and units: time in its own unit, q = dsig/P0, the paper's strain sign
    period = 5e4
    _write(tmp_path / "other.csv", ["time", "q", "eps_paper", "Ms"], [t * period, dsig / p0, -g_dem, ms])
    assert main(["compare", str(rundir), str(tmp_path / "other.csv"), "-o", str(tmp_path / "b"),
                 "--columns", "t=time,dsig=q,gamma=eps_paper,ms=Ms", "--period", str(period),
                 "--dsig-scale", repr(p0), "--gamma-sign", "-1"]) == 0
    b = json.loads((tmp_path / "b" / "compare.json").read_text())
    assert b["error"]["in_phase"] == pytest.approx(a["error"]["in_phase"], rel=1e-9)
    assert b["error"]["max_abs"] == pytest.approx(a["error"]["max_abs"], rel=1e-9)
    assert [r["k_dem"] for r in b["reversals"]] == pytest.approx([r["k_dem"] for r in a["reversals"]], rel=1e-9)
    assert [r["ms_dem_after"] for r in b["reversals"]] == [r["ms_dem_after"] for r in a["reversals"]]
    # gamma 1 % too large: an error of 1 % of gamma, whose in-phase amplitude is half the range
    assert a["error"]["in_phase"] == pytest.approx(0.005, rel=0.2)


def test_cli_errors_name_the_option_or_the_file(rundir, tmp_path, capsys):
    _write(tmp_path / "x.csv", ["time", "q", "strain"], [np.arange(5.0), np.zeros(5), np.zeros(5)])
    assert main(["compare", str(rundir), str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert "x.csv" in err and "--columns" in err and "Traceback" not in err
    assert main(["compare", str(rundir), str(tmp_path / "x.csv"), "--columns", "t"]) == 2
    assert "--columns" in capsys.readouterr().err
    assert main(["compare", str(rundir), str(tmp_path / "x.csv"), "--columns", "time=t"]) == 2
    assert "unknown name" in capsys.readouterr().err
    assert main(["compare", str(rundir), str(tmp_path / "x.csv"), "--columns", "t=time,dsig=q,gamma=strain",
                 "--gamma-sign", "2"]) == 2
    assert "--gamma-sign" in capsys.readouterr().err
    assert main(["compare", str(tmp_path), str(tmp_path / "x.csv")]) == 2  # not a run directory
    # samples outside the run's times (t in time units, no --period)
    _write(tmp_path / "late.csv", ["t", "dsig", "gamma"], [10 + np.arange(5.0), np.zeros(5), np.zeros(5)])
    assert main(["compare", str(rundir), str(tmp_path / "late.csv")]) == 2
    assert "--period" in capsys.readouterr().err


def test_a_strain_controlled_run_is_refused(rundir, tmp_path, capsys):
    import shutil
    other = tmp_path / "strain"
    shutil.copytree(rundir, other)
    meta = json.loads((other / "run.json").read_text())
    meta["options"]["control"] = "strain"
    (other / "run.json").write_text(json.dumps(meta))
    _write(tmp_path / "d.csv", ["t", "dsig", "gamma"], [np.arange(5.0) / 4, np.zeros(5), np.zeros(5)])
    assert main(["compare", str(other), str(tmp_path / "d.csv")]) == 2
    assert "strain-controlled" in capsys.readouterr().err


def test_read_dem_csv_refuses_bad_rows(tmp_path):
    (tmp_path / "a.csv").write_text("t,dsig,gamma\n0,0,0\n0.1,1,x\n0.2,0,0\n0.3,0,0\n")
    with pytest.raises(PwlInputError, match=r"a\.csv:3"):
        read_dem_csv(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text("t,dsig,gamma\n0,0,0\n0.2,1,0\n0.1,0,0\n0.3,0,0\n")
    with pytest.raises(PwlInputError, match="time decreases"):
        read_dem_csv(tmp_path / "b.csv")
    assert parse_columns(None)["gamma"] == "gamma"
    assert parse_columns(" gamma = e ")["gamma"] == "e"


def test_a_dem_that_does_not_move_gives_nan_stiffness_not_a_crash(rundir):
    p, p0, t, dsig, g = _series(rundir, per_cycle=100)
    res = compare(ExactPath(p), DemSeries(t=t, dsig=dsig, gamma=np.zeros_like(t), ms=None))
    assert res["error"]["max_abs"] > 0.4  # the whole exact path is the error
    assert all(math.isnan(r["k_dem"]) for r in res["reversals"])
    assert all(math.isnan(c["area_rel_diff"]) or c["area_rel_diff"] == -1.0 for c in res["cycles"])
