"""Figures of a run directory (pwl.analysis.plots) and ``pwl plot``."""
import numpy as np
import pytest

from pwl.analysis.plots import FIGURES, classify, fit_parabola, last_cycle, slip_points
from pwl.analysis.rundir import load_run
from pwl.cli.main import main
from pwl.errors import PwlInputError
from pwl.path.runner import run
from pwl.system.protocol import sine

from _packings import prepared

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def rundir(tmp_path_factory):
    packing = prepared(40, seed=2)
    out = tmp_path_factory.mktemp("plots") / "run"
    run(packing, sine(0.2 * packing.pressure, 2), outdir=out)
    return out


def _check_files(files, outdir):
    assert len(files) == 2 * len(FIGURES)
    for name, _ in FIGURES:
        png, svg = outdir / f"{name}.png", outdir / f"{name}.svg"
        assert png in files and svg in files
        assert png.read_bytes()[:8] == PNG_MAGIC
        assert "<svg" in svg.read_text()[:2000]


def test_last_cycle_is_one_closed_loop(rundir):
    data = load_run(rundir)
    idx = last_cycle(data)
    p = data.pieces
    # 2 cycles: reversals at t = 0.25, 0.75, 1.25, 1.75 -> the loop from 0.75 to 1.75
    assert p["t0"][idx[0]] == pytest.approx(0.75)
    assert p["t1"][idx[-1]] == pytest.approx(1.75)
    assert np.all(np.diff(idx) == 1)


def test_slip_points_have_nonnegative_vs(rundir):
    data = load_run(rundir)
    pts = slip_points(data)
    assert np.all(pts["vs"] >= 0)
    # orientation keeps Eq. 30's sign: dk = -Kt x Vs
    kt = data.packing.material.kt
    nz = pts["dk_eq30"] != 0
    assert np.array_equal(np.sign(-kt * pts["x"] * pts["vs"])[nz], np.sign(pts["dk_eq30"])[nz])


def test_fit_parabola_recovers_known_coefficients():
    rng = np.random.default_rng(0)
    x = rng.uniform(-3e-4, 3e-4, 50)
    c_true = np.array([-1.5e5, 850.0, 0.01])
    y = c_true[0] * x ** 2 + c_true[1] * x + c_true[2]
    c, r2 = fit_parabola(x, y)
    np.testing.assert_allclose(c, c_true, rtol=1e-8)
    assert r2 == pytest.approx(1.0, abs=1e-12)
    # noise lowers R^2 below 1
    _, r2n = fit_parabola(x, y + rng.normal(0, 0.01, x.size))
    assert 0 < r2n < 1


def test_classify_agrees_with_eq30():
    rng = np.random.default_rng(1)
    kn, kt, mu = 1.0, 0.5, 0.5
    a = kt / (mu * kn)
    counts = {"non-sliding": 0, "softening": 0, "hardening": 0}
    for x, y in rng.normal(0, 1, (2000, 2)):
        vs = mu * kn / kt * y + x          # Vs = mu Kn/Kt Vn + Vt sgnDt
        dk = -kt * x * vs                   # Eq. 30
        region = classify(x, y, a)
        counts[region] += 1
        if vs < 0:
            assert region == "non-sliding"
        else:
            assert region == ("softening" if dk < 0 else "hardening")
    assert min(counts.values()) > 100


def test_cli_plot_writes_every_figure(rundir, capsys):
    """``pwl plot RUNDIR`` = plot_run(RUNDIR) and the cycles figure: every figure as PNG and SVG in RUNDIR/figures.

    (One full rendering only, to keep the file fast; ``-o DIR`` is passed
    straight to plot_run's ``outdir``.)"""
    assert main(["plot", str(rundir)]) == 0
    printed = [type(rundir)(p) for p in capsys.readouterr().out.split()]
    cycles = [rundir / "figures" / "cycles.png", rundir / "figures" / "cycles.svg"]  # the cycles figure
    assert printed[-2:] == cycles and cycles[0].read_bytes()[:8] == PNG_MAGIC
    _check_files(printed[:-2], rundir / "figures")


def test_cli_plot_not_a_run(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "not a pwl run directory" in err and "Traceback" not in err
    with pytest.raises(PwlInputError):
        load_run(tmp_path)
