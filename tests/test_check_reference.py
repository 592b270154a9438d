"""``pwl check-reference RUNDIR``: a finished run against the small-step reference (pwl.validation.branch)."""
import argparse
import csv

import pytest

from pwl.cli.check import add_check_reference
from pwl.errors import PwlInputError
from pwl.path.runner import run
from pwl.system.protocol import sine, turning_points
from pwl.validation.branch import Branch, check_reference, first_branch, judged_grid

from _packings import prepared


@pytest.fixture(scope="module")
def rundir(tmp_path_factory):
    p = prepared(20, seed=1)
    out = tmp_path_factory.mktemp("check") / "run"
    run(p, turning_points([0.0, 0.2 * p.pressure, -0.1 * p.pressure, 0.0]), outdir=out)
    return out


def _parser():
    parser = argparse.ArgumentParser(prog="pwl")
    add_check_reference(parser.add_subparsers(dest="command"))
    return parser


def _main(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


def test_passes_on_a_20_disk_run(rundir, capsys):
    assert _main(["check-reference", str(rundir), "--steps", "50"]) == 0
    out = capsys.readouterr().out
    assert "largest gamma deviation at the judged grid loads" in out and out.strip().endswith("PASS")
    res = check_reference(rundir, steps=50)
    assert res.passed and res.checked > 100 and not res.mismatches
    # the reference is exact at its grid points here (see tests/test_reference.py)
    assert res.deviation <= 1e-9 * res.gamma_scale
    assert 0 < res.bound < 1e-2 * res.gamma_scale


def _tampered(rundir, bad, segments=None):
    """A copy of ``rundir`` at ``bad`` with every gamma of pieces.csv 10 % off
    (on the given segments only, if named)."""
    import shutil
    shutil.copytree(rundir, bad)
    path = bad / "pieces.csv"
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
        fields = list(rows[0].keys())
    for r in rows:
        if segments is None or int(r["segment"]) in segments:
            r["gamma0"], r["gamma1"] = repr(float(r["gamma0"]) * 1.1), repr(float(r["gamma1"]) * 1.1)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    return bad


def test_detects_a_tampered_path(rundir, tmp_path):
    # a 10 % error in every gamma (1 % passes the loose O(h) bound at 20 steps)
    bad = _tampered(rundir, tmp_path / "bad")
    assert _main(["check-reference", str(bad), "--steps", "50"]) == 1


def test_user_mistakes(rundir, tmp_path, monkeypatch):
    with pytest.raises(PwlInputError, match="not a pwl run directory"):
        _main(["check-reference", str(tmp_path)])
    with pytest.raises(SystemExit):
        _parser().parse_args(["check-reference", str(rundir), "--steps", "0"])
    with pytest.raises(PwlInputError, match="^steps: must be >= 1") as info:  # the argument, not the option
        check_reference(rundir, steps=0)
    assert "--steps" not in str(info.value)
    import pwl.validation.branch
    monkeypatch.setattr(pwl.validation.branch, "MAX_DISKS", 10)
    with pytest.raises(PwlInputError, match="smaller run"):
        _main(["check-reference", str(rundir)])


def test_refuses_an_unfinished_run(rundir, tmp_path):
    import shutil
    half = tmp_path / "half"
    shutil.copytree(rundir, half)
    (half / "summary.json").unlink()
    with pytest.raises(PwlInputError, match="not finished"):
        check_reference(half)


@pytest.fixture(scope="module")
def branching_run(tmp_path_factory):
    """25 disks, seed 13, full cycle: disk 1 loses its load at -0.112 P0 on the way
    to -A, so the path may branch there (the known limits in the docstring of
    pwl.validation.reference).  Since a disk held by two contacts of which one is
    frictionless counts as a rattler, the two solvers take the same branch."""
    p = prepared(25, seed=13)
    out = tmp_path_factory.mktemp("branch") / "run"
    protocol = sine(0.2 * p.pressure, 1)
    run(p, protocol, outdir=out)
    return p, protocol, out


def test_the_branch_point_is_the_zero_force_disk(branching_run):
    p, protocol, _ = branching_run
    b = first_branch(p, protocol)
    assert b.disks == (1,) and b.segment == 1  # segment 1: A -> -A
    assert abs(b.load / p.pressure + 0.112) < 5e-4


def test_judges_the_path_up_to_the_branch_point(branching_run, capsys):
    _, _, out = branching_run
    assert _main(["check-reference", str(out), "--steps", "50"]) == 0
    text = capsys.readouterr().out
    assert "branch point: after event" in text and "the two paths agree there too" in text
    res = check_reference(out, steps=50)
    assert res.passed and res.branch is not None and res.checked > 50
    assert 0 < res.judged < res.grid
    # beyond it, unjudged, the paths agree too: the same counts, gamma within the bound
    assert not res.mismatches_beyond and res.deviation_all <= res.bound


def test_a_tampered_path_before_the_branch_point_fails(branching_run, tmp_path):
    _, _, out = branching_run
    bad = _tampered(out, tmp_path / "bad", segments={0})  # the first loading segment only
    res = check_reference(bad, steps=50)
    assert res.branch is not None and not res.passed and res.deviation > res.bound


def test_a_path_that_parts_beyond_the_branch_point_passes_and_says_so(branching_run, tmp_path, capsys):
    """Beyond the branch point the event path may take another branch: a path
    10 % off there (the last segment, -A -> 0) is not judged, and reported."""
    _, _, out = branching_run
    other = _tampered(out, tmp_path / "other", segments={2})
    assert _main(["check-reference", str(other), "--steps", "50"]) == 0
    assert "the two paths part there" in capsys.readouterr().out
    res = check_reference(other, steps=50)
    assert res.passed and res.deviation <= res.bound < res.deviation_all


def test_judged_grid_by_hand():
    # turning points 0 -> 1 -> -1; grid of 4 steps per segment
    loads = [0.0, 0.25, 0.5, 0.75, 1.0, 0.5, 0.0, -0.5, -1.0]
    seg = [-1, 0, 0, 0, 0, 1, 1, 1, 1]
    points = [0.0, 1.0, -1.0]
    assert judged_grid(loads, seg, points, None, 1e-12).all()
    b = Branch(event=3, segment=1, load=0.2, disks=(4,))  # on the way down, between 0.5 and 0
    assert judged_grid(loads, seg, points, b, 1e-12).tolist() == [True] * 6 + [False] * 3
    b = Branch(event=1, segment=0, load=0.5, disks=(4,))  # exactly on a grid load: not before it
    assert judged_grid(loads, seg, points, b, 1e-12).tolist() == [True, True] + [False] * 7
