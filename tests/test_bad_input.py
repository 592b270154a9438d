"""Specification of bad input: every user input is checked at the door.

One test per case.  A user mistake on the command line ends with exit code 2
and exactly one line on stderr, ``pwl: error: <field>: <problem> (<fix>)``,
with no traceback; the field is the option as the user typed it (``--points``,
``--kt-ratio``, ``--output``) and the problem shows the value in the user's
units.  The library (:func:`pwl.prepare`, :func:`pwl.path.runner.run`) raises
:class:`pwl.errors.PwlInputError` naming its argument (``protocol``,
``outdir``).  The cases:

1. a negative ``--seed`` of ``pwl prepare``;
2. ``pwl prepare -o DIR`` on an existing directory, refused before the work;
3. ``pwl run -o FILE`` on an existing file;
4. ``pwl run --resume R`` on a truncated checkpoint ``.npz``;
5. ``pwl report`` and ``pwl plot`` on a run with no full cycle (a 2-disk
   packing): both write their files, exit 0 and say on one stderr line
   ``pwl: note: ... has no full cycle ...``; report.md says it too;
6. a protocol that does not start at the packing's load 0 (``--points 1,2``;
   the library's ``protocol``);
7. an empty or malformed ``--points``;
8. options that ``--resume`` ignores (PACKING, ``-o``);
9. ``-o`` on a non-empty directory that is not a run directory;
10. ``--amplitude -0.2`` shown as typed, not times P0;
11. ``--kt-ratio`` named as typed, not ``kt``;
12. LAMMPS import errors print plain numbers, not ``np.float64(...)``;
13. ``pwl info`` and ``pwl run`` print the same residual for a packing whose
    stored ``dn`` disagrees with its forces;
14. ``pwl report`` on an unfinished run points to ``pwl run --resume RUNDIR``;
15. ``pwl prepare --disks N`` is refused when the estimated peak memory
    exceeds the machine's, and says what it does (and its estimate) otherwise.
"""
from __future__ import annotations

import json
import re

import pytest

import pwl
import pwl.build.prepare as prepare_module
from pwl.cli.main import main
from pwl.errors import PwlInputError
from pwl.path.runner import run
from pwl.system.protocol import sine, turning_points

from _packings import prepared
from _rundirs import Kill, kill_at


def _one_line_error(capsys, argv: list[str]) -> str:
    """Run the CLI; assert exit 2, one ``pwl: error:`` line on stderr, no traceback; return the line."""
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("pwl: error:"), err
    return lines[0]


@pytest.fixture
def packing_file(tmp_path):
    """The 30-disk packing of ``pwl prepare --disks 30 --seed 1`` as a file."""
    path = tmp_path / "p.json"
    pwl.save_packing(prepared(30, seed=1), path)
    return path


@pytest.fixture
def rundir(tmp_path):
    """A finished quarter-cycle run of the 30-disk packing."""
    packing = prepared(30, seed=1)
    out = tmp_path / "R"
    run(packing, sine(0.2 * packing.pressure, 0.25), outdir=out)
    return out


def _tree(path):
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def test_prepare_negative_seed_is_a_one_line_error(tmp_path, capsys):
    line = _one_line_error(capsys, ["prepare", "--disks", "5", "--seed", "-1", "-q",
                                    "-o", str(tmp_path / "p.json")])
    assert "--seed" in line and "-1" in line
    assert not (tmp_path / "p.json").exists()


def test_prepare_into_an_existing_directory_is_refused_before_the_work(tmp_path, capsys, monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("prepare ran before the output was checked")

    monkeypatch.setattr(prepare_module, "prepare", no_work)
    out = tmp_path / "d"
    out.mkdir()
    line = _one_line_error(capsys, ["prepare", "--disks", "5", "-q", "-o", str(out)])
    assert "--output" in line and "directory" in line and str(out) in line
    assert list(out.iterdir()) == []


def test_run_into_an_existing_file_is_a_one_line_error(packing_file, tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("keep me")
    line = _one_line_error(capsys, ["run", str(packing_file), "-q", "-o", str(f)])
    assert "--output" in line and str(f) in line and "not a directory" in line
    assert f.read_text() == "keep me"


def test_resume_from_a_truncated_checkpoint_is_a_one_line_error(rundir, capsys):
    npz = rundir / json.loads((rundir / "checkpoint.json").read_text())["arrays"]
    npz.write_bytes(npz.read_bytes()[:100])
    before = _tree(rundir)
    line = _one_line_error(capsys, ["run", "--resume", str(rundir), "-q"])
    assert npz.name in line and "checkpoint" in line
    assert _tree(rundir) == before


def test_report_and_plot_of_a_run_without_a_full_cycle_say_so(tmp_path, capsys):
    """The documented behaviour: both commands do their work, exit 0 and print one note line."""
    packing = prepared(2, seed=1)
    out = tmp_path / "R2"
    run(packing, sine(0.2 * packing.pressure, 2), outdir=out)
    for argv in (["report", str(out)], ["plot", str(out)]):
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 0, err
        assert "Traceback" not in err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("pwl: note:"), err
        assert str(out) in lines[0] and "no full cycle" in lines[0]
    assert "no full cycle" in (out / "report.md").read_text(encoding="utf-8")
    assert json.loads((out / "report.json").read_text())["full_cycle"] is False
    assert (out / "figures" / "fig1_loop.png").is_file()


def test_a_protocol_that_does_not_start_at_the_packing_load_is_refused(packing_file, tmp_path, capsys):
    line = _one_line_error(capsys, ["run", str(packing_file), "--points", "1,2", "-q",
                                    "-o", str(tmp_path / "r")])
    assert "--points" in line and "'1'" in line and "start" in line and "0" in line
    assert not (tmp_path / "r").exists()
    packing = prepared(30, seed=1)
    with pytest.raises(PwlInputError) as exc:
        run(packing, turning_points([packing.pressure, 2 * packing.pressure]))
    assert exc.value.field == "protocol" and "start" in (exc.value.fix or "")


def test_empty_or_malformed_points_are_a_one_line_error(packing_file, tmp_path, capsys):
    for text in ("", "0,,1", "0,a"):
        line = _one_line_error(capsys, ["run", str(packing_file), "--points", text, "-q",
                                        "-o", str(tmp_path / "r")])
        assert "--points" in line and repr(text) in line
        assert not (tmp_path / "r").exists()


def test_options_that_resume_ignores_are_refused(rundir, packing_file, tmp_path, capsys):
    before = _tree(rundir)
    line = _one_line_error(capsys, ["run", str(packing_file), "--resume", str(rundir), "-q"])
    assert "--resume" in line and "PACKING" in line and str(packing_file) in line
    line = _one_line_error(capsys, ["run", "--resume", str(rundir), "-o", str(tmp_path / "X"), "-q"])
    assert "--resume" in line and "--output" in line and str(tmp_path / "X") in line
    assert not (tmp_path / "X").exists()
    assert _tree(rundir) == before


def test_output_into_a_non_empty_directory_that_is_not_a_run_is_refused(packing_file, tmp_path, capsys):
    out = tmp_path / "ne"
    out.mkdir()
    (out / "a").write_text("mine")
    line = _one_line_error(capsys, ["run", str(packing_file), "-q", "-o", str(out)])
    assert "--output" in line and str(out) in line and "not empty" in line and "--resume" in line
    assert _tree(out) == {"a": b"mine"}
    with pytest.raises(PwlInputError) as exc:
        run(prepared(30, seed=1), sine(0.2e-3, 0.25), outdir=out)
    assert exc.value.field == "outdir"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["run", str(packing_file), "-q", "--cycles", "0.25", "-o", str(empty)]) == 0


def test_negative_amplitude_is_shown_as_typed(packing_file, tmp_path, capsys):
    line = _one_line_error(capsys, ["run", str(packing_file), "--amplitude", "-0.2", "-q",
                                    "-o", str(tmp_path / "r")])
    assert "--amplitude" in line and "-0.2" in line and "0.0002" not in line


def test_negative_kt_ratio_names_the_option(tmp_path, capsys):
    line = _one_line_error(capsys, ["prepare", "--disks", "5", "--kn", "2", "--kt-ratio", "-0.5", "-q",
                                    "-o", str(tmp_path / "p.json")])
    assert line.startswith("pwl: error: --kt-ratio:") and "-0.5" in line and "-1.0" not in line


def test_lammps_import_errors_print_plain_numbers(tmp_path, capsys):
    lines = ["LAMMPS data file", "", "2 atoms", "1 atom types", "", "0.0 10.0 xlo xhi", "0.0 10.0 ylo yhi",
             "-0.5 0.5 zlo zhi", "", "Atoms # sphere", "", "1 1 2.0 1.0 3.0 3.0 0.0", "2 1 2.0 1.0 5.0 3.0 0.0"]
    material = ["--kn", "1", "--kt", "0.5", "--mu", "0.5", "--pressure", "1e-3", "-o", str(tmp_path / "o.json")]
    for row, want in (("1 1 -2.0 1.0 3.0 3.0 0.0", "got -1.0"), ("1 1 2.0 1.0 -3.0 3.0 0.0", "(-3.0, 3.0)")):
        src = tmp_path / "in.data"
        src.write_text("\n".join(lines[:11] + [row] + lines[12:]) + "\n")
        line = _one_line_error(capsys, ["import", str(src)] + material)
        assert want in line and "np." not in line and f"{src}:12" in line


def test_info_and_run_print_the_same_residual(tmp_path, capsys):
    doc = pwl.io.packing_to_dict(prepared(30, seed=1))
    closed = next(c for c in doc["contacts"] if c["dn"] < 0)
    closed["dn"] *= 2
    f = tmp_path / "dn.json"
    f.write_text(json.dumps(doc))
    assert main(["info", str(f)]) == 0
    info = capsys.readouterr().out
    line = _one_line_error(capsys, ["run", str(f), "-q", "-o", str(tmp_path / "r")])
    shown = re.search(r"residual ([0-9.e+-]+) of the mean contact force", info).group(1)
    refused = re.search(r"residual ([0-9.e+-]+) of the mean contact force", line).group(1)
    assert shown == refused
    assert float(shown) > pwl.DEFAULT_TOLERANCES.equilibrium


def test_report_on_an_unfinished_run_points_to_resume(tmp_path, capsys):
    kill = kill_at(2)

    packing = prepared(30, seed=1)
    out = tmp_path / "killed"
    with pytest.raises(Kill):
        run(packing, sine(0.2 * packing.pressure, 2), outdir=out, progress=kill)
    line = _one_line_error(capsys, ["report", str(out)])
    assert f"pwl run --resume {out}" in line and "start a new run" not in line


def test_prepare_refuses_a_size_beyond_the_machine_memory(tmp_path, capsys, monkeypatch):
    """The estimate of :func:`pwl.build.prepare.peak_memory` against a machine of 16 GiB."""
    monkeypatch.setattr(prepare_module, "machine_memory", lambda: 16 * 2 ** 30, raising=False)
    line = _one_line_error(capsys, ["prepare", "--disks", "10000000", "-q", "-o", str(tmp_path / "p.json")])
    assert "--disks" in line and "10000000" in line and "GiB" in line and "16.0 GiB" in line
    assert not (tmp_path / "p.json").exists()
    # an accepted size says what it does, with its estimate, from the start
    assert main(["prepare", "--disks", "30", "--seed", "1", "-o", str(tmp_path / "p.json")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[0].startswith("prepare: 30 disks") and "estimated peak memory" in err[0], err


def test_prepare_refuses_to_replace_a_file_without_force(tmp_path, capsys, monkeypatch):
    """An existing packing file is not overwritten unless --force is given (no lost data)."""
    out = tmp_path / "p.json"
    out.write_text("precious")
    line = _one_line_error(capsys, ["prepare", "--disks", "5", "-q", "-o", str(out)])
    assert "--output" in line and "exists" in line and "--force" in line
    assert out.read_text() == "precious"
    assert main(["prepare", "--disks", "12", "--seed", "2", "-q", "--force", "-o", str(out)]) == 0
    assert out.read_text().startswith("{")
