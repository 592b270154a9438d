"""Adversarial inputs: each gives a correct run or a clear error, never a hang or a traceback.

Runs are on small packings (at most 30 disks) so that a loop would show as
a ``max_events``/stall SolverError, not as a hang.  CLI cases go through
:func:`pwl.cli.main.main` in-process; a user mistake must return 2 with a single
``pwl: error:`` line on stderr.
"""
import dataclasses
import json

import numpy as np
import pytest

import pwl
from pwl.analysis.verify import verify_run
from pwl.cli.main import EXIT_SAMPLE_FAILED, main
from pwl.errors import PwlInputError
from pwl.path.runner import run
from pwl.system.contacts import Wall
from pwl.system.protocol import sine

from _packings import prepared


@pytest.fixture(scope="module")
def packing12():
    return prepared(12, seed=2)


@pytest.fixture(scope="module")
def file12(packing12, tmp_path_factory):
    f = tmp_path_factory.mktemp("adv") / "p12.json"
    pwl.save_packing(packing12, f)
    return f


def with_material(packing, **kw):
    return dataclasses.replace(packing, material=dataclasses.replace(packing.material, **kw))


def _verified(packing, protocol, outdir):
    result = run(packing, protocol, outdir=outdir)
    report = verify_run(outdir)
    assert result.summary["finished"]
    assert report.ok, report.first_failure
    assert abs(result.summary["energy_balance_error"]) < 1e-9
    return result


def _user_error(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pwl: error:"), err
    return lines[0]


# ----------------------------------------------------------------------------
# material extremes
# ----------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [1, 3])
@pytest.mark.parametrize("mat", [dict(mu=0.0), dict(kt=0.0)], ids=["mu0", "kt0"])
def test_frictionless_is_a_valid_run_without_slip(tmp_path, mat, seed):
    """Frictionless runs of packings prepared with friction.  On seed 3 a
    two-disk cluster unloads at once and the run passes it by a relaxation
    (whose active-set iteration alone cycles there)."""
    p = prepared(30, seed=seed)
    result = _verified(with_material(p, **mat), sine(0.2 * p.pressure, 1), tmp_path / "r")
    s = result.summary
    assert s["failure"] == ""
    assert not {"stick_to_slip", "slip_to_stick", "slip_reversal"} & set(s["counts"])
    # nothing slides, so all dissipation is the energy released by jumps (a
    # frictionless snap-through releases elastic energy too)
    released = [r["released"] for r in result.events if r["kind"] == "instability"]
    assert all(x >= 0 for x in released)
    assert s["dissipated"] == pytest.approx(sum(released), rel=1e-12, abs=0.0)
    assert (s["instabilities"] > 0) == (seed == 3)
    assert all(r["n_sliding"] == 0 for r in result.pieces)
    assert s["counts"].get("open", 0) > 0  # the run did something


@pytest.mark.slow
@pytest.mark.parametrize("mat", [dict(mu=0.0), dict(kt=0.0)], ids=["mu0", "kt0"])
def test_frictionless_small_packing_ends_cleanly(packing12, mat):
    """The 12-disk packing made frictionless passes about 1660 relaxations in one
    cycle (25 s each way): slow.  The default suite checks frictionless runs on
    30 disks (:func:`test_frictionless_is_a_valid_run_without_slip`)."""
    result = run(with_material(packing12, **mat), sine(0.2 * packing12.pressure, 1))
    assert result.summary["finished"]


def test_huge_mu_slides_only_where_fn_vanishes(packing12, tmp_path):
    # mu = 1e6: a contact can slide only when Fn < |Ft| / 1e6, i.e. just before it
    # opens or just after it closes; nothing else slides.
    p = with_material(packing12, mu=1e6)
    result = _verified(p, sine(0.2 * p.pressure, 1), tmp_path / "r")
    f_mean = float(np.mean(-p.material.kn * p.dn[p.dn < 0]))
    slips = [e for e in result.events if e["kind"] == "stick_to_slip"]
    for e in slips:
        assert e["fn"] <= 1e-5 * f_mean, e
    # (the dissipation is not small: mu Fn = 1e6 Fn is still of the order of |Ft|)


def test_huge_mu_without_openings_nothing_slides(packing12, tmp_path):
    p = with_material(packing12, mu=1e6)
    result = _verified(p, sine(0.01 * p.pressure, 1), tmp_path / "r")
    assert set(result.summary["counts"]) == {"reversal"}
    assert result.summary["dissipated"] == 0.0


# ----------------------------------------------------------------------------
# degenerate packings
# ----------------------------------------------------------------------------

def test_one_disk(tmp_path):
    p = prepared(1, seed=1)
    assert p.n_disks == 1
    result = _verified(p, sine(0.2 * p.pressure, 1), tmp_path / "r")
    assert set(result.summary["counts"]) == {"reversal"}
    assert abs(result.pieces[-1]["gamma1"]) <= 1e-9 * max(abs(r["gamma1"]) for r in result.pieces)


def _disk_in_a_box(mu_wall, overlap=1e-3):
    """One disk of radius 1 pressed by all four walls, each overlap ``overlap``."""
    side = 2.0 - 2 * overlap
    kn = 1.0
    return pwl.Packing(
        positions=np.array([[side / 2, side / 2]]), radii=np.array([1.0]), rattler=np.array([False]),
        box=pwl.Box(0.0, side, 0.0, side), material=pwl.Material(kn=kn, kt=0.5, mu=0.5, mu_wall=mu_wall),
        pressure=kn * overlap / side,  # right-wall force P0 Ly = Kn overlap
        contacts_i=np.zeros(4, dtype=np.int64),
        contacts_j=np.array([Wall.LEFT, Wall.RIGHT, Wall.BOTTOM, Wall.TOP], dtype=np.int64),
        dn=np.full(4, -overlap), dt=np.zeros(4))


@pytest.mark.parametrize("mu_wall", [0.0, 0.5])
def test_hand_built_disk_touching_walls(tmp_path, mu_wall):
    p = _disk_in_a_box(mu_wall)
    f = tmp_path / "p.json"
    pwl.save_packing(p, f)
    p = pwl.load_packing(f)
    result = _verified(p, sine(0.2 * p.pressure, 1), tmp_path / "r")
    assert result.summary["failure"] == ""
    # The right wall keeps P0 Ly0, so dLx = 0 and gamma = -dLy/Ly0.  The extra top force
    # Lx0 dsig goes through the top spring (Kn) in series with the bottom spring in
    # parallel with the two side-wall tangential springs (Kt each if mu_wall > 0; the
    # rotation stays 0 by symmetry): -dLy = Lx0 dsig (1/Kn + 1/(Kn + 2 Kt_wall)).
    kn = p.material.kn
    kt_wall = p.material.kt if mu_wall > 0 else 0.0
    expected = p.box.ly / (p.box.lx * (1 / kn + 1 / (kn + 2 * kt_wall)))
    assert all(r["k"] == pytest.approx(expected, rel=1e-9) for r in result.pieces)


def _all_rattlers(flag):
    """Three disks touching nothing (every potential contact open)."""
    pos = np.array([[2.0, 2.0], [5.0, 2.0], [2.0, 5.0]])
    return pwl.Packing(
        positions=pos, radii=np.ones(3), rattler=np.full(3, flag), box=pwl.Box(0.0, 8.0, 0.0, 8.0),
        material=pwl.Material(), pressure=1e-3,
        contacts_i=np.array([0, 0], dtype=np.int64), contacts_j=np.array([1, int(Wall.LEFT)], dtype=np.int64),
        dn=np.array([1.0, 1.0]), dt=np.zeros(2))


@pytest.mark.parametrize("flag", [True, False], ids=["flagged", "unflagged"])
def test_all_rattlers_is_a_clear_error(tmp_path, capsys, flag):
    p = _all_rattlers(flag)
    with pytest.raises(PwlInputError, match="no closed contact"):
        run(p, sine(0.2 * p.pressure, 1))
    f = tmp_path / "p.json"
    pwl.save_packing(p, f)
    line = _user_error(capsys, ["run", str(f), "-q", "-o", str(tmp_path / "r")])
    assert "no closed contact" in line


def test_two_disk_packing_gives_no_traceback(tmp_path, capsys):
    p = prepared(2, seed=1)
    f = tmp_path / "p2.json"
    pwl.save_packing(p, f)
    code = main(["run", str(f), "-q", "--cycles", "1", "-o", str(tmp_path / "r")])
    assert "Traceback" not in capsys.readouterr().err
    kind = json.loads((tmp_path / "r" / "summary.json").read_text())["failure_kind"]
    assert code == {"": 0, "sample": EXIT_SAMPLE_FAILED}[kind]


# ----------------------------------------------------------------------------
# bad files and bad options
# ----------------------------------------------------------------------------

def _spoil(doc, where, value):
    if where == "disk.x":
        doc["disks"][3]["x"] = value
    elif where == "disk.r":
        doc["disks"][0]["r"] = value
    elif where == "contact.dn":
        doc["contacts"][2]["dn"] = value
    elif where == "contact.dt":
        doc["contacts"][1]["dt"] = value
    elif where == "pressure":
        doc["pressure"] = value
    elif where == "material.mu":
        doc["material"]["mu"] = value
    elif where == "box.x_right":
        doc["box"]["x_right"] = value


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("where", ["disk.x", "disk.r", "contact.dn", "contact.dt", "pressure",
                                   "material.mu", "box.x_right"])
def test_non_finite_value_in_a_file(file12, tmp_path, capsys, where, value):
    doc = json.loads(file12.read_text())
    _spoil(doc, where, value)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(doc))  # writes NaN / Infinity / -Infinity literals
    for argv in (["run", str(f), "-q", "-o", str(tmp_path / "r")], ["info", str(f)]):
        line = _user_error(capsys, argv)
        assert "finite" in line
    assert not (tmp_path / "r").exists()


def test_overflowing_number_in_a_file(file12, tmp_path, capsys):
    text = file12.read_text()
    doc = json.loads(text)
    bad = text.replace(f'"pressure": {doc["pressure"]!r}', '"pressure": 1e999')
    assert bad != text
    f = tmp_path / "bad.json"
    f.write_text(bad)
    assert "pressure" in _user_error(capsys, ["run", str(f), "-q", "-o", str(tmp_path / "r")])


@pytest.mark.parametrize("args,field", [
    (["--cycles", "0.3"], "cycles"),
    (["--cycles", "0"], "cycles"),
    (["--amplitude", "-0.2"], "amplitude"),
    (["--amplitude", "0"], "amplitude"),
    (["--points", "0,0.1,0.1"], "points"),
    (["--points", "0"], "points"),
    (["--points", "0,abc"], "--points"),
])
def test_bad_run_options(file12, tmp_path, capsys, args, field):
    out = tmp_path / "r"
    line = _user_error(capsys, ["run", str(file12), "-q", "-o", str(out)] + args)
    assert field in line
    assert not (out / "run.json").exists()


def test_run_without_output(file12, capsys):
    assert "--output" in _user_error(capsys, ["run", str(file12), "-q"])


def test_resume_on_a_non_run_dir(tmp_path, capsys):
    (tmp_path / "x.txt").write_text("not a run")
    assert "not a pwl run directory" in _user_error(capsys, ["run", "-q", "--resume", str(tmp_path)])
    assert "not a pwl run directory" in _user_error(capsys, ["run", "-q", "--resume",
                                                             str(tmp_path / "missing")])


@pytest.fixture(scope="module")
def failed_run(file12, tmp_path_factory):
    """A CLI run at A = 5 P0, beyond the strength of the 12-disk packing."""
    out = tmp_path_factory.mktemp("fail") / "r"
    code = main(["run", str(file12), "-q", "--amplitude", "5", "--cycles", "1", "-o", str(out)])
    return code, out


def test_amplitude_beyond_failure_via_cli(failed_run, capsys):
    """A run that ends at the sample's strength is a result with its own exit code (``pwl --help``)."""
    code, out = failed_run
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failure_kind"] == "sample" and "the sample failed" in summary["failure"]
    assert code == EXIT_SAMPLE_FAILED == 3
    assert summary["finished"] and summary["failure"]
    assert "failure" in summary["counts"]
    report = verify_run(out)
    assert report.ok, report.first_failure


def test_amplitude_beyond_failure_via_api(packing12):
    result = run(packing12, sine(5 * packing12.pressure, 1))
    s = result.summary
    assert s["finished"] and s["failure"]
    assert result.events[-1]["kind"] == "failure"
    assert abs(s["energy_balance_error"]) < 1e-9
    assert result.events[-1]["dsig"] < 5 * packing12.pressure


def test_output_dir_already_holding_a_run(failed_run, file12, capsys):
    _, out = failed_run
    before = (out / "events.csv").read_bytes()
    line = _user_error(capsys, ["run", str(file12), "-q", "--cycles", "1", "-o", str(out)])
    assert "already holds a run" in line
    assert (out / "events.csv").read_bytes() == before


def test_resume_a_finished_run_is_a_no_op(failed_run, capsys):
    _, out = failed_run
    before = (out / "events.csv").read_bytes()
    assert main(["run", "-q", "--resume", str(out)]) == EXIT_SAMPLE_FAILED  # the run's outcome, again
    assert "Traceback" not in capsys.readouterr().err
    assert (out / "events.csv").read_bytes() == before


@pytest.mark.parametrize("name", ["run.json", "checkpoint.json"])
def test_resume_with_a_damaged_file(failed_run, tmp_path, capsys, name):
    import shutil
    _, out = failed_run
    d = tmp_path / "r"
    shutil.copytree(out, d)
    (d / name).write_text('{"format": ')
    _user_error(capsys, ["run", "-q", "--resume", str(d)])
