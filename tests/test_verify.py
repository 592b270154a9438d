"""``pwl verify``: a real run passes every check, and each check catches its own corruption.

One small run (40 disks, one cycle) is made per module; every corruption test
works on a copy of its directory and changes exactly one thing.
"""
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

import pwl
import pwl.path.runner
import pwl.system.protocol
from pwl.analysis.verify import CHECKS, verify_run
from pwl.cli.main import main
from pwl.errors import PwlInputError
from pwl.path.solver import RunOptions
from pwl.tolerances import Tolerances

from _packings import prepared
from _rundirs import Kill, kill_at, reseal

NAMES = [name for name, _ in CHECKS]


@pytest.fixture(scope="module")
def packing40():
    return prepared(40, seed=2)


@pytest.fixture(scope="module")
def rundir(packing40, tmp_path_factory):
    d = tmp_path_factory.mktemp("verify") / "run"
    pwl.path.runner.run(packing40, pwl.system.protocol.sine(0.2 * packing40.pressure, 1), outdir=d)
    return d


@pytest.fixture
def copy(rundir, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(rundir, d)
    return d


# -- editing helpers ------------------------------------------------------------

def _edit_csv(path, edit):
    """``edit(header, rows)`` changes the rows (lists of str) in place or returns new ones."""
    lines = path.read_text().splitlines()
    header, rows = lines[0].split(","), [line.split(",") for line in lines[1:]]
    rows = edit(header, rows) or rows
    path.write_text("\n".join(",".join(r) for r in [header] + rows) + "\n")


def _set_field(path, pick, column, value):
    """Set ``column`` of the first row for which ``pick(row_dict)`` holds; returns its position."""
    found = []

    def edit(header, rows):
        c = header.index(column)
        for k, r in enumerate(rows):
            if pick(dict(zip(header, r)), k):
                r[c] = value(r[c], dict(zip(header, r)), rows[k - 1] if k else None, header)
                found.append(k)
                return
    _edit_csv(path, edit)
    assert found, f"no row to corrupt in {path.name}"
    return found[0]


def _edit_checkpoint(d, edit):
    sc = json.loads((d / "checkpoint.json").read_text())
    with np.load(d / sc["arrays"]) as z:
        arrays = {k: z[k].copy() for k in z.files}
    edit(arrays)
    np.savez(d / sc["arrays"], **arrays)


def _bump_leading_digit(text):
    k = next(i for i, ch in enumerate(text) if ch in "123456789")
    return text[:k] + str(int(text[k]) % 9 + 1) + text[k + 1:]


# -- the corruptions ------------------------------------------------------------

def _corrupt_u(d):
    _edit_checkpoint(d, lambda a: a["u"].__setitem__(-1, a["u"][-1] + 1e-6))  # the top wall


def _flip_sliding_sgn(d):
    def edit(a):
        slip = np.flatnonzero(a["status"] == 2)
        assert slip.size, "the final state has no sliding contact"
        a["sgn"][slip[0]] *= -1.0
    _edit_checkpoint(d, edit)


def _negative_min_fs(d):
    _set_field(d / "pieces.csv", lambda r, k: k == 2, "min_fs", lambda v, *_: "-1e-06")


def _negative_min_vs(d):
    _set_field(d / "pieces.csv", lambda r, k: int(r["n_sliding"]) > 0, "min_vs", lambda v, *_: "-0.5")


def _decreasing_dissipation(d):
    def edit(header, rows):
        c = header.index("dissipated")
        k = next(k for k in range(1, len(rows) - 1) if float(rows[k - 1][c]) > 0)
        rows[k][c] = repr(float(rows[k - 1][c]) / 2)
    _edit_csv(d / "pieces.csv", edit)


def _last_work(d):
    n = len((d / "pieces.csv").read_text().splitlines()) - 1
    _set_field(d / "pieces.csv", lambda r, k: k == n - 1, "work", lambda v, *_: repr(2 * float(v)))


def _dk_eq30_digit(d):
    _set_field(d / "events.csv", lambda r, k: r["kind"] == "stick_to_slip", "dk_eq30",
               lambda v, *_: _bump_leading_digit(v))


def _drop_piece_row(d):
    _edit_csv(d / "pieces.csv", lambda header, rows: rows[:3] + rows[4:])


CORRUPTIONS = [
    (_corrupt_u, "equilibrium"),
    (_flip_sliding_sgn, "contact_law"),
    (_negative_min_fs, "contact_law"),
    (_negative_min_vs, "slip_rates"),
    (_decreasing_dissipation, "dissipation"),
    (_last_work, "energy_balance"),
    (_dk_eq30_digit, "eq30"),
    (_drop_piece_row, "logs"),
]


# -- tests ------------------------------------------------------------------------

def test_a_real_run_passes_every_check(rundir, capsys):
    report = verify_run(rundir)
    assert [c[0] for c in report.checks] == NAMES == ["digests", "equilibrium", "contact_law", "slip_rates",
                                                      "dissipation", "energy_balance", "eq30", "logs", "cycles",
                                                      "recomputed"]
    assert report.ok, report.first_failure
    assert report.first_failure == ""
    assert all(ok and detail for _, ok, detail in report.checks)
    assert main(["verify", str(rundir)]) == 0
    out = capsys.readouterr()
    assert "all invariants hold" in out.out and out.err == ""


def test_the_run_exercises_what_is_checked(rundir):
    """The fixture has stick_to_slip rows (eq30) and a sliding contact in its final state."""
    kinds = (rundir / "events.csv").read_text()
    assert "stick_to_slip" in kinds
    sc = json.loads((rundir / "checkpoint.json").read_text())
    with np.load(rundir / sc["arrays"]) as z:
        assert (z["status"] == 2).any()


@pytest.mark.parametrize("corrupt, name", CORRUPTIONS, ids=[f.__name__.strip("_") for f, _ in CORRUPTIONS])
def test_each_check_catches_its_corruption(copy, corrupt, name, capsys):
    """Each physics check on its own: the corrupted logs are resealed, as a tamperer who
    recomputes the checkpoint's digests would, so that ``digests`` passes (its own
    cases are in tests/test_damaged_runs.py)."""
    corrupt(copy)
    reseal(copy)
    report = verify_run(copy)
    status = {n: ok for n, ok, _ in report.checks}
    assert not report.ok
    assert not status[name], report.checks
    assert all(status[n] for n in NAMES[:NAMES.index(name)]), report.checks
    assert report.first_failure.startswith(name + ":")
    assert main(["verify", str(copy)]) == 1
    err = capsys.readouterr().err
    assert f"first failure: {name}:" in err and "Traceback" not in err


def test_a_header_from_another_version_fails_logs(copy):
    _edit_csv(copy / "events.csv", lambda header, rows: header.__setitem__(header.index("method"), "solver"))
    reseal(copy)
    report = verify_run(copy)
    assert report.first_failure.startswith("logs: events.csv: header differs")
    assert "'method'" in report.first_failure and "'solver'" in report.first_failure


def test_not_a_run_directory(tmp_path, capsys):
    with pytest.raises(PwlInputError, match="not a pwl run directory"):
        verify_run(tmp_path)
    assert main(["verify", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pwl: error:") and "Traceback" not in err
    assert main(["verify", str(tmp_path / "missing")]) == 2


def _garbage_npz(d):
    sc = json.loads((d / "checkpoint.json").read_text())
    (d / sc["arrays"]).write_bytes(b"not a zip file")


@pytest.mark.parametrize("damage", [
    lambda d: (d / "events.csv").unlink(),
    lambda d: (d / "pieces.csv").write_text(""),
    lambda d: (d / "checkpoint.json").write_text("{ not json"),
    _garbage_npz,
    lambda d: _edit_checkpoint(d, lambda a: a.__setitem__("u", a["u"][:-1])),
    lambda d: (d / "run.json").write_text(json.dumps({"format": "pwl.run", "packing": {"format": "x"}})),
], ids=["no-events", "empty-pieces", "bad-checkpoint-json", "garbage-npz", "short-u", "bad-packing"])
def test_a_damaged_file_is_an_input_error(copy, damage, capsys):
    damage(copy)
    with pytest.raises(PwlInputError):
        verify_run(copy)
    assert main(["verify", str(copy)]) == 2
    err = capsys.readouterr().err
    assert "pwl: error:" in err and "Traceback" not in err


def test_a_killed_run_and_its_resume_verify(packing40, tmp_path):
    """Logs longer than the checkpoint (a killed run) still verify; so does the resumed run."""
    d = tmp_path / "killed"

    progress = kill_at(8)

    with pytest.raises(Kill):
        pwl.path.runner.run(packing40, pwl.system.protocol.sine(0.2 * packing40.pressure, 1), outdir=d,
                       options=RunOptions(checkpoint_every=3), progress=progress)
    sc = json.loads((d / "checkpoint.json").read_text())
    rows = len((d / "pieces.csv").read_text().splitlines()) - 1
    assert 0 < sc["n_piece_rows"] < rows
    report = verify_run(d)
    assert report.ok, report.first_failure
    pwl.path.runner.resume(d)
    report = verify_run(d)
    assert report.ok, report.first_failure


@pytest.fixture(scope="module")
def packing50_5():
    return prepared(50, seed=5)


REBALANCE_ALWAYS = RunOptions(tolerances=Tolerances(rebalance=0.0))


def _table(path):
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    return [dict(zip(header, line.split(","))) for line in lines[1:]]


@pytest.fixture(scope="module")
def rebalanced(packing50_5, tmp_path_factory):
    """A run with ``Tolerances.rebalance = 0``: every event whose new
    statuses move a force at all is rebalanced (the default leaves round-off
    alone), 17 events on this packing, 8 of which move ``gamma``."""
    d = tmp_path_factory.mktemp("verify") / "rebalanced"
    pwl.path.runner.run(packing50_5, pwl.system.protocol.sine(0.2 * packing50_5.pressure, 1), outdir=d,
                   options=REBALANCE_ALWAYS)
    return d


def test_rebalances_chain_through_the_logs(rebalanced, tmp_path):
    """A run with rebalance rows verifies; its pieces break exactly there,
    and without those rows the chain check fails (or, where a rebalance sat
    between the last piece and the checkpoint, the energy check)."""
    report = verify_run(rebalanced)
    assert report.ok, report.first_failure
    moved = [r for r in _table(rebalanced / "events.csv") if r["kind"] == "rebalance"]
    assert len(moved) >= 3 and all(r["cause"] == "snap" and r["contact"] == "-1" for r in moved)
    pr = _table(rebalanced / "pieces.csv")
    breaks = [k for k in range(len(pr) - 1) if pr[k]["gamma1"] != pr[k + 1]["gamma0"]]
    ends = {(r["dsig"], r["gamma"]) for r in moved}
    assert breaks and all((pr[k]["dsig1"], pr[k]["gamma1"]) in ends for k in breaks)
    d = tmp_path / "run"
    shutil.copytree(rebalanced, d)

    def drop(header, rows):
        k = header.index("kind")
        kept = [r for r in rows if r[k] != "rebalance"]
        for n, r in enumerate(kept):
            r[0] = str(n)
        return kept

    _edit_csv(d / "events.csv", drop)
    sc = json.loads((d / "checkpoint.json").read_text())
    sc["n_events_rows"] -= sum(int(r["index"]) < sc["n_events_rows"] for r in moved)
    (d / "checkpoint.json").write_text(json.dumps(sc))
    status = {n: ok for n, ok, _ in verify_run(d).checks}
    assert not status["logs"]


def test_a_killed_run_with_rebalances_and_its_resume_verify(packing50_5, tmp_path):
    """A run killed right after a rebalance that moved ``gamma`` (so its
    checkpoint's state is the rebalanced one, beyond the last piece row)
    verifies, and so does its resume.

    The event to kill after is found in an uninterrupted run with the killed
    run's options: a checkpoint refactors H_e, so ``checkpoint_every`` moves
    the round-off, and with ``Tolerances.rebalance = 0`` the round-off
    decides which events rebalance."""
    d, full = tmp_path / "killed", tmp_path / "full"
    protocol = pwl.system.protocol.sine(0.2 * packing50_5.pressure, 1)
    options = replace(REBALANCE_ALWAYS, checkpoint_every=1)
    pwl.path.runner.run(packing50_5, protocol, outdir=full, options=options)
    pr = _table(full / "pieces.csv")
    ends = {(pr[k]["dsig1"], pr[k]["gamma1"]) for k in range(len(pr) - 1) if pr[k]["gamma1"] != pr[k + 1]["gamma0"]}
    first = next(int(r["event"]) for r in _table(full / "events.csv")
                 if r["kind"] == "rebalance" and (r["dsig"], r["gamma"]) in ends)

    progress = kill_at(first + 2)  # (called before the event's checkpoint)

    with pytest.raises(Kill):
        pwl.path.runner.run(packing50_5, protocol, outdir=d, options=options, progress=progress)
    sc = json.loads((d / "checkpoint.json").read_text())
    assert sc["n_events"] == first + 1
    last = _table(d / "events.csv")[sc["n_events_rows"] - 1]
    assert last["kind"] == "rebalance" and int(last["event"]) == first
    report = verify_run(d)
    assert report.ok, report.first_failure
    pwl.path.runner.resume(d)
    report = verify_run(d)
    assert report.ok, report.first_failure
