"""The command line: ``pwl prepare``, ``pwl info`` and their error handling.

Run in-process through :func:`pwl.cli.main.main` (fast), and once as a real
subprocess (``python -m pwl --help``) to check the entry point itself.
"""
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

import pwl
from pwl.cli.main import main
from pwl.io import FORMAT_VERSION, packing_to_dict


def test_help_as_subprocess(tmp_path):
    out = subprocess.run([sys.executable, "-m", "pwl", "--help"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "prepare" in out.stdout and "info" in out.stdout
    assert "Traceback" not in out.stderr


def test_no_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2
    assert "usage" in capsys.readouterr().err


def test_prepare_then_info(tmp_path, capsys):
    f = tmp_path / "p.json"
    assert main(["prepare", "--disks", "20", "--seed", "2", "-o", str(f)]) == 0
    out = capsys.readouterr().out
    assert "rattlers" in out and "residual" in out
    assert "20 disks" in out
    packing = pwl.load_packing(f)
    assert packing.n_disks == 20
    assert packing.meta["seed"] == 2

    assert main(["info", str(f)]) == 0
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    info = cap.out
    n_rat = int(packing.rattler.sum())
    n_closed = int((packing.dn < 0).sum())
    assert f"20 disks ({n_rat} rattlers)" in info
    assert f"{n_closed} closed + {packing.n_contacts - n_closed} open" in info
    box = packing.box
    assert f"box {box.lx:.6g} x {box.ly:.6g}" in info
    phi = math.pi * float(np.sum(packing.radii ** 2)) / (box.lx * box.ly)
    assert f"packing fraction {phi:.4f}" in info
    assert "coordination" in info
    z = float(re.search(r"coordination of non-rattlers ([0-9.]+)", info).group(1))
    assert 2.0 <= z <= 6.0
    residual = float(re.search(r"residual ([0-9.e+-]+)", info).group(1))
    assert residual <= pwl.DEFAULT_TOLERANCES.equilibrium


def test_info_reports_a_broken_equilibrium(packing30, tmp_path, capsys):
    # shift one non-rattler disk: the residual pwl run checks (the stored forces along the
    # moved normals) must exceed its bound, and the stored dn differ from the gaps
    k = int(np.flatnonzero(~packing30.rattler)[0])
    pos = packing30.positions.copy()
    pos[k, 0] += 1e-4
    moved = pwl.Packing(**{**packing30.__dict__, "positions": pos})
    f = tmp_path / "moved.json"
    pwl.save_packing(moved, f)
    assert main(["info", str(f)]) == 0
    out = capsys.readouterr().out
    residual = float(re.search(r"residual ([0-9.e+-]+)", out).group(1))
    assert residual > pwl.DEFAULT_TOLERANCES.equilibrium and "pwl run refuses it" in out
    drift = float(re.search(r"largest difference ([0-9.e+-]+) of the mean radius", out).group(1))
    assert drift > 1e-5


# ----------------------------------------------------------------------------
# bad files: exit 2, the field named, no traceback
# ----------------------------------------------------------------------------

def _missing_pressure(doc):
    del doc["pressure"]


def _missing_kn(doc):
    del doc["material"]["kn"]


def _negative_radius(doc):
    doc["disks"][3]["r"] = -0.5


def _nan_literal(doc):
    doc["disks"][1]["x"] = float("nan")  # json.dumps writes the literal NaN


def _version_too_new(doc):
    doc["version"] = FORMAT_VERSION + 1


@pytest.mark.parametrize("spoil, field", [
    (_missing_pressure, "pressure"),
    (_missing_kn, "material.kn"),
    (_negative_radius, "disks[3].r"),
    (_nan_literal, "disks[1].x"),
    (_version_too_new, "version"),
])
def test_info_rejects_bad_file(spoil, field, packing30, tmp_path, capsys):
    doc = packing_to_dict(packing30)
    spoil(doc)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(doc, allow_nan=True), encoding="utf-8")
    if spoil is _nan_literal:
        assert "NaN" in f.read_text(encoding="utf-8")
    assert main(["info", str(f)]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    assert "Traceback" not in cap.err
    assert cap.err.startswith("pwl: error: ")
    assert cap.err.count("\n") == 1  # one line
    assert field in cap.err


def test_info_nonexistent_file(tmp_path, capsys):
    f = tmp_path / "does_not_exist.json"
    assert main(["info", str(f)]) == 2
    err = capsys.readouterr().err
    assert "does_not_exist.json" in err and "cannot read" in err
    assert "Traceback" not in err


def test_info_not_json(tmp_path, capsys):
    f = tmp_path / "garbage.json"
    f.write_text("{not json", encoding="utf-8")
    assert main(["info", str(f)]) == 2
    err = capsys.readouterr().err
    assert "not valid JSON" in err and "Traceback" not in err


@pytest.mark.parametrize("value", ["-3", "0", "abc"])
def test_prepare_bad_disks_is_a_usage_error(value, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["prepare", "--disks", value, "-o", str(tmp_path / "p.json")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--disks" in err and "Traceback" not in err
    assert not (tmp_path / "p.json").exists()


def test_prepare_bad_option_value_exits_2(tmp_path, capsys):
    # passes argparse (a finite float) but fails PrepareOptions.validate
    assert main(["prepare", "--disks", "5", "--pressure", "-1", "-q",
                 "-o", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert "pressure" in err and "Traceback" not in err
    assert not (tmp_path / "p.json").exists()


def test_prepare_into_missing_directory_is_a_user_error(tmp_path, capsys):
    code = main(["prepare", "--disks", "5", "-q", "-o", str(tmp_path / "nope" / "p.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert "--output" in err and "Traceback" not in err


@pytest.mark.parametrize("argv, option", [(["run", "p.json", "--amplitude", "abc", "-o", "r"], "--amplitude"),
                                          (["prepare", "--disks", "0", "-o", "p.json"], "--disks"),
                                          (["run", "p.json", "--cycles", "nan", "-o", "r"], "--cycles")])
def test_an_option_value_argparse_refuses_is_one_line(argv, option, tmp_path, capsys, monkeypatch):
    """A value the argument types refuse gives one line ``pwl: error: ...`` naming the option, exit 2."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    lines = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("pwl: error:") and option in lines[0] and "--help" in lines[0]
