"""The measured claims of a run (pwl.analysis.report) and ``pwl report``."""
import json
import math

import numpy as np
import pytest

from pwl.analysis.report import (
    _measure_loop,
    loop_asymmetry,
    measure,
    shoelace_area,
    sign_split,
    weighted_line,
    write_report,
)
from pwl.cli.main import main
from pwl.path.runner import run
from pwl.system.protocol import sine

from _packings import prepared

KEYS = ("asymmetry", "parabola", "stiffness", "reversals", "ms_monotonic", "slip_events", "energy", "dem_ms")


@pytest.fixture(scope="module")
def rundir(tmp_path_factory):
    packing = prepared(60, seed=1)
    out = tmp_path_factory.mktemp("report") / "run"
    run(packing, sine(0.2 * packing.pressure, 2), outdir=out)
    return out


@pytest.fixture(scope="module")
def measured(rundir):
    return measure(rundir, eps=1e-3)


def _leaves(x, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, x


# ---------------------------------------------------------------- helpers on synthetic data

def test_shoelace_known_polygons():
    assert shoelace_area([0, 1, 1, 0], [0, 0, 1, 1]) == pytest.approx(1.0)        # ccw unit square
    assert shoelace_area([0, 0, 2, 2], [0, 3, 3, 0]) == pytest.approx(-6.0)       # cw 2 x 3
    assert shoelace_area([0, 4, 0], [0, 0, 3]) == pytest.approx(6.0)              # right triangle
    th = np.linspace(0, 2 * np.pi, 2001)[:-1]
    assert shoelace_area(3 * np.cos(th), 2 * np.sin(th)) == pytest.approx(6 * np.pi, rel=1e-5)


def _ellipse_branches(skew=0.0, n=200):
    """A loop about the 45-degree axis (scaled like gamma, dsig); skew > 0 breaks the mirror symmetry."""
    th_l = np.linspace(np.pi, 2 * np.pi, n)
    th_u = np.linspace(0.0, np.pi, n)[::-1]
    a, b = 1.0, 0.2

    def pts(th, f):
        along, across = a * np.cos(th), b * np.sin(th) * f
        return 1e-3 * (along - across) / np.sqrt(2), 2e-4 * (along + across) / np.sqrt(2)

    xl, yl = pts(th_l, 1 + skew * np.cos(th_l))
    xu, yu = pts(th_u, 1 - skew * np.cos(th_u))
    return xl, yl, xu, yu


def test_asymmetry_of_symmetric_loop_is_zero():
    r = loop_asymmetry(*_ellipse_branches(0.0))
    assert r["asymmetry"] == pytest.approx(0.0, abs=1e-9)
    assert r["axis_angle_deg"] == pytest.approx(45.0, abs=1e-6)
    assert r["width"] > 0


def test_asymmetry_of_skewed_loop_is_positive():
    assert loop_asymmetry(*_ellipse_branches(0.8))["asymmetry"] > 0.05


def test_weighted_line_recovers_a_linear_fall():
    x = np.linspace(0, 1e-3, 12)
    r = weighted_line(x, 1.0 - 300.0 * x, np.linspace(1, 2, 12))
    assert r["slope"] == pytest.approx(-300.0)
    assert r["r2"] == pytest.approx(1.0)


def test_sign_split_known():
    s = sign_split([-1.0, -2.0, 3.0, 0.0], [-5.0, 2.0, 1.0, 0.0])
    assert (s["soften"], s["harden"], s["zero"], s["agree"]) == (2, 1, 1, 3)
    assert s["frac_soften"] + s["frac_harden"] + s["frac_zero"] == pytest.approx(1.0)
    assert s["frac_agree"] == pytest.approx(0.75)


def test_synthetic_parabola_and_linear_stiffness():
    """Pieces on two known parabolas: the fits recover them, and chord slopes fall linearly."""
    p0, kn = 1e-3, 1.0
    cl, cu = (-1e5, 400.0, -0.2), (2e5, 100.0, -0.2)       # dsig/P0 = c2 g^2 + c1 g + c0
    g_up = np.linspace(0.0, 1e-3, 15) ** 1.3 / (1e-3) ** 0.3  # uneven spacing
    g_dn = np.linspace(1e-3, 0.0, 11)
    s_up, s_dn = p0 * np.polyval(cl, g_up), p0 * np.polyval(cu, g_dn)
    g = np.concatenate([g_up, g_dn[1:]])
    s = np.concatenate([s_up, s_dn[1:]])
    pieces = {"gamma0": g[:-1], "gamma1": g[1:], "dsig0": s[:-1], "dsig1": s[1:]}
    pieces["k"] = (pieces["dsig1"] - pieces["dsig0"]) / (pieces["gamma1"] - pieces["gamma0"])
    r = _measure_loop(pieces, np.arange(g.size - 1), p0, kn)
    for name, c in (("loading", cl), ("unloading", cu)):
        f = r["parabola"][name]
        assert f["r2"] == pytest.approx(1.0, abs=1e-10)
        assert (f["c2"], f["c1"], f["c0"]) == pytest.approx(c, rel=1e-6, abs=1e-9)
        st = r["stiffness"][name]
        assert st["slope"] == pytest.approx(2 * c[0] * p0 / kn, rel=1e-8)   # chord slope c1 + 2 c2 mid
        assert st["r2"] == pytest.approx(1.0, abs=1e-10)
    assert r["stiffness"]["loading"]["fall_rate"] > 0 and r["stiffness"]["loading"]["first_is_max"]
    assert r["asymmetry"]["asymmetry"] > 0


# ---------------------------------------------------------------- on a run

def test_measure_has_every_key_with_finite_numbers(measured):
    for key in KEYS:
        assert key in measured and measured[key] not in (None, {}, [])
    for path, v in _leaves({k: measured[k] for k in KEYS}):
        assert v is not None, f"{path} is not a finite number"
        if isinstance(v, float):
            assert math.isfinite(v), path
    assert set(measured["parabola"]) == {"loading", "unloading"}
    assert measured["full_cycle"]


def test_energy_balance_over_the_cycle(measured):
    en = measured["energy"]
    assert en["dissipated"] > 0 and en["loop_area"] > 0
    assert abs(en["work"] - en["elastic_change"] - en["dissipated"]) <= 1e-9 * abs(en["dissipated"]) + 1e-18
    assert abs(en["decomposition_error"]) < 1e-8                # W = -Lx0 int dsig dLy - P0 terms
    assert 0.5 < en["ratio_dissipated_to_area"] < 2.0


def test_slip_fractions_sum_to_one(measured):
    e = measured["slip_events"]
    assert e["n"] > 0
    for name in ("eq30", "exact"):
        s = e[name]
        assert s["frac_soften"] + s["frac_harden"] + s["frac_zero"] == pytest.approx(1.0)
        assert s["soften"] + s["harden"] + s["zero"] == e["n"]
    assert 0.0 <= e["frac_agree"] <= 1.0


def test_reversals_and_dem(measured):
    revs = measured["reversals"]
    assert len(revs) == 4
    for v in revs:
        assert v["replay_matches"]                               # status replay = logged n_sliding
        assert v["exactly_zero"] == (v["n_sliding"] == 0)
    d = measured["dem_ms"]
    assert d["available"] and any(r["user"] for r in d["rows"])
    for r in d["rows"]:
        assert r["missed_exact"] == 0                            # a sliding contact has Fs = 0 < eps
        assert r["n_sliding"] == d["n_sliding_exact"] + r["extra_weak"]


def test_write_report_and_cli(rundir, tmp_path):
    summary = (rundir / "summary.json").read_text()
    md = write_report(rundir)
    assert md == rundir / "report.md" and "## 1." in md.read_text()
    assert json.loads((rundir / "report.json").read_text())["energy"]["loop_area"] > 0
    after = json.loads((rundir / "summary.json").read_text())
    assert after.pop("report") == json.loads((rundir / "report.json").read_text())
    assert after == json.loads(summary)  # nothing else of the solver's record changed
    (rundir / "report.md").unlink()
    assert main(["report", str(rundir), "--eps", "0.01"]) == 0
    assert "(user)" in (rundir / "report.md").read_text()
    assert main(["report", str(tmp_path)]) == 2
