"""Specification of a damaged run directory: what ``--resume`` and ``pwl verify`` do with it.

The checkpoint records, for each log, the rows and bytes it covers and their
SHA-256 (docs/formats.md, ``checkpoint.json``).  Each case below is one way a
run directory is damaged after a kill, and the behaviour asked for:

* logs longer than the checkpoint (the normal state after a kill) are cut
  back and the resumed logs are byte-identical to an uninterrupted run's;
* a deleted log, a log cut below the checkpoint (by rows or by bytes) and a
  log whose covered rows were edited are refused by ``--resume`` with a
  one-line error naming the file (exit 2), and nothing is written;
* ``pwl verify`` names the damaged log in its first check, ``digests``,
  before any physics check;
* a change of any numeric field of any covered row of either log fails
  ``pwl verify``.
"""
from __future__ import annotations

import csv
import io
import json
import shutil

import pytest

from pwl.analysis.verify import verify_run
from pwl.cli.main import main
from pwl.errors import PwlInputError
from pwl.io.runlog import EVENT_COLUMNS, PIECE_COLUMNS
from pwl.path.runner import resume, run
from pwl.path.solver import RunOptions
from pwl.system.protocol import sine

from _packings import prepared
from _rundirs import Kill, kill_at, reseal

OPTIONS = RunOptions(checkpoint_every=3)
TEXT = {"kind", "cause", "status", "j", "method"}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """An uninterrupted run and one killed after event 12 (checkpoints every 3 events)."""
    packing = prepared(30, seed=1)
    proto = sine(0.2 * packing.pressure, 2)
    base = tmp_path_factory.mktemp("runs")
    run(packing, proto, outdir=base / "whole", options=OPTIONS)

    kill = kill_at(12)

    with pytest.raises(Kill):
        run(packing, proto, outdir=base / "killed", options=OPTIONS, progress=kill)
    return base / "whole", base / "killed"


def _copy(src, tmp_path, name="r"):
    dst = tmp_path / name
    shutil.copytree(src, dst)
    return dst


def _covered(d, log):
    return json.loads((d / "checkpoint.json").read_text())["logs"][log]


def _refused(capsys, d, *words):
    """``pwl run --resume d`` refuses with one line naming every word; the directory is unchanged."""
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    code = main(["run", "--resume", str(d), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("pwl: error:"), err
    for w in words:
        assert w in err[0], err[0]
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    return err[0]


def test_logs_longer_than_the_checkpoint_are_cut_back_and_resume_byte_identical(runs, tmp_path):
    whole, killed = runs
    d = _copy(killed, tmp_path)
    covered = _covered(d, "pieces.csv")
    with open(d / "pieces.csv", "ab") as fh:  # a row written after the checkpoint, half flushed
        fh.write(b"99,0,0.5,0.")
    assert (d / "pieces.csv").stat().st_size > covered["bytes"]
    resume(d)
    for name in ("events.csv", "pieces.csv"):
        assert (d / name).read_bytes() == (whole / name).read_bytes(), name
    assert verify_run(d).ok


def test_a_deleted_log_is_refused(runs, tmp_path, capsys):
    d = _copy(runs[1], tmp_path)
    (d / "events.csv").unlink()
    _refused(capsys, d, "events.csv", "missing", "start it again")


@pytest.mark.parametrize("log", ["events.csv", "pieces.csv"])
def test_a_log_cut_below_the_checkpoint_by_rows_is_refused(runs, tmp_path, capsys, log):
    d = _copy(runs[1], tmp_path)
    lines = (d / log).read_bytes().split(b"\n")
    keep = max(_covered(d, log)["rows"] // 2, 1)
    (d / log).write_bytes(b"\n".join(lines[:keep + 1]) + b"\n")  # head -n
    _refused(capsys, d, log, f"holds {keep} rows", "fewer than")


def test_a_log_cut_by_bytes_is_refused(runs, tmp_path, capsys):
    d = _copy(runs[1], tmp_path)
    size = (d / "pieces.csv").stat().st_size
    with open(d / "pieces.csv", "rb+") as fh:  # truncate -s -N: a half row is left
        fh.truncate(size - (size - _covered(d, "pieces.csv")["bytes"]) - 1000)
    _refused(capsys, d, "pieces.csv", "fewer than")


def test_an_edited_covered_row_is_refused(runs, tmp_path, capsys):
    d = _copy(runs[1], tmp_path)
    text = (d / "events.csv").read_text()
    i = text.index("\n", text.index("\n") + 1) + 1  # the second data row
    j = text.index(",", text.index(",", i) + 1)  # its third field
    (d / "events.csv").write_text(text[:j] + ",x" + text[j + 1:])
    _refused(capsys, d, "events.csv", "SHA-256")


def test_verify_names_a_damaged_log_first(runs, tmp_path):
    d = _copy(runs[0], tmp_path)
    data = (d / "events.csv").read_bytes()
    (d / "events.csv").write_bytes(data[: len(data) // 2])
    report = verify_run(d)
    assert not report.ok
    assert report.first_failure.startswith("digests: events.csv"), report.first_failure


def test_verify_refuses_rows_after_the_final_checkpoint(runs, tmp_path):
    d = _copy(runs[0], tmp_path)
    with open(d / "pieces.csv", "ab") as fh:
        fh.write((d / "pieces.csv").read_bytes().split(b"\n")[-2] + b"\n")
    report = verify_run(d)
    assert report.first_failure.startswith("digests: pieces.csv: rows after the final checkpoint")


def _numeric_cells(path, columns):
    rows = list(csv.reader(io.StringIO(path.read_text())))
    assert tuple(rows[0]) == columns
    out = {}
    for c, name in enumerate(columns):
        if name in TEXT:
            continue
        values = []
        for r, row in enumerate(rows[1:], start=1):
            try:
                values.append((abs(float(row[c])), r))
            except ValueError:
                continue
        values = [(v, r) for v, r in values if v == v and v > 0]  # finite, non-zero
        if values:  # the largest |value|: 1 % of it is a change no round-off makes
            out[name] = (max(values)[1], c)
    return rows, out


def _tamper_cases():
    cases = []
    for log, columns in (("events.csv", EVENT_COLUMNS), ("pieces.csv", PIECE_COLUMNS)):
        cases += [(log, columns, name) for name in columns if name not in TEXT]
    return cases


@pytest.mark.parametrize("resealed", [False, True], ids=["digest", "resealed"])
@pytest.mark.parametrize("log, columns, column", _tamper_cases(),
                         ids=[f"{c[0]}:{c[2]}" for c in _tamper_cases()])
def test_a_one_percent_change_of_any_numeric_field_fails_verify(runs, tmp_path, log, columns, column, resealed):
    """Every numeric column of both logs: 1 % on its largest value (or 1 on an all-zero column).

    As written the change fails ``digests``; with the digests resealed to the
    changed bytes it fails ``recomputed`` (the rerun of the path), or an
    earlier physics check."""
    d = _copy(runs[0], tmp_path)
    rows, cells = _numeric_cells(d / log, columns)
    r, c = cells.get(column, (1, columns.index(column)))
    old = rows[r][c]
    try:
        value = float(old)
        rows[r][c] = repr(value * 1.01) if value != 0 else "1"
    except ValueError:
        rows[r][c] = "1"
    out = io.StringIO(newline="")
    csv.writer(out, lineterminator="\n").writerows(rows)
    (d / log).write_text(out.getvalue())
    assert rows[r][c] != old
    if resealed:
        reseal(d)
    report = verify_run(d)
    assert not report.ok, f"{log} row {r} {column}: {old} -> {rows[r][c]} passed verify"
    assert report.first_failure.startswith("digests") != resealed, report.first_failure


def test_a_resume_without_records_is_refused_if_the_log_is_missing(runs, tmp_path):
    """A checkpoint without digests (records absent) still refuses a missing log instead of writing a new one."""
    d = _copy(runs[1], tmp_path)
    sc = json.loads((d / "checkpoint.json").read_text())
    del sc["logs"]
    (d / "checkpoint.json").write_text(json.dumps(sc))
    (d / "pieces.csv").unlink()
    with pytest.raises(PwlInputError, match="pieces.csv.*missing"):
        resume(d)
