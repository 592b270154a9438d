"""cycles.csv: one row per completed protocol cycle, each column checked by a route of its own.

The run is 3 cycles of ``sine(0.2 P0, 3)`` on the 50-disk packing (seed 1),
with a checkpoint every 4 events; the cycle boundaries ``t = k`` lie inside
pieces (a sine crosses ``dsig = 0`` mid-piece).  The independent routes:

* the prefix runs ``sine(0.2 P0, k)``, whose protocol ends exactly at
  ``t = k``: their final states are the states at the boundaries, so their
  cumulative work, dissipation and elastic energy there and their ``u``,
  ``Dt`` and statuses give the rows' energies and state distances;
* events.csv read as text: the counts and the released energy by ``t``;
* pieces.csv read as text: the walls' work ``(-P0 Ly0, -Lx0 (P0 + dsig))``
  along the pieces and the trapezoid integral of ``dsig d gamma``, each split
  at the boundary by the test's own linear interpolation in the load.
"""
from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from pwl.analysis.verify import verify_run
from pwl.errors import PwlInputError
from pwl.io.runlog import CYCLE_COLUMNS, CYCLE_KINDS
from pwl.path.runner import resume, run
from pwl.path.solver import RunOptions
from pwl.system.contacts import OPEN, STICK
from pwl.system.model import build_model
from pwl.system.protocol import sine, turning_points
from pwl.tolerances import CYCLE_BALANCE, ENERGY_MATCH, ROW_MATCH

from _packings import prepared
from _rundirs import Kill, csv_rows, kill_at

CYCLES = 3
OPTIONS = RunOptions(checkpoint_every=4)


@pytest.fixture(scope="module")
def packing(packing50):
    return packing50  # (conftest's 50-disk packing, seed 1)


@pytest.fixture(scope="module")
def runs(packing, tmp_path_factory):
    """The 3-cycle run in a directory, and the prefix runs ending at t = 1, 2 (in memory)."""
    outdir = tmp_path_factory.mktemp("cycles") / "run"
    a = 0.2 * packing.pressure
    main = run(packing, sine(a, CYCLES), outdir=outdir, options=OPTIONS)
    prefix = {k: run(packing, sine(a, k), options=OPTIONS) for k in range(1, CYCLES)}
    return outdir, main, prefix


def _boundary_totals(outdir, prefix) -> list[tuple[float, float, float]]:
    """(work, dissipated incl. released, elastic energy) at t = 0..CYCLES, from the prefix runs' ends."""
    pieces = csv_rows(outdir / "pieces.csv")
    out = [(0.0, 0.0, float(pieces[0]["elastic_energy0"]))]
    for k in range(1, CYCLES):
        last = prefix[k].pieces[-1]
        out.append((prefix[k].state.work, prefix[k].state.dissipated, last["elastic_energy1"]))
    last = pieces[-1]
    out.append((float(last["work"]), float(last["dissipated"]), float(last["elastic_energy1"])))
    return out


def _event_sums(outdir) -> list[dict[str, float]]:
    """Per cycle (by the rows' t): count per kind, distinct event numbers, released of instability/rebalance."""
    sums: list[dict[str, float]] = [{"n_events": 0, "released": 0.0, "numbers": set()} for _ in range(CYCLES)]
    for r in csv_rows(outdir / "events.csv"):
        c = sums[math.floor(float(r["t"]))]
        c["numbers"].add(r["event"])
        c[r["kind"]] = c.get(r["kind"], 0) + 1
        if r["kind"] in ("instability", "rebalance"):
            c["released"] += float(r["released"])
    for c in sums:
        c["n_events"] = len(c.pop("numbers"))
    return sums


def _split(p: dict[str, str], f: float) -> dict[str, float]:
    """dsig, gamma, dlx, dly at fraction ``f`` (of the load) of a piece: linear, as the path is along a piece."""
    return {"dsig": float(p["dsig0"]) + f * (float(p["dsig1"]) - float(p["dsig0"])),
            "gamma": float(p["gamma0"]) + f * (float(p["gamma1"]) - float(p["gamma0"]))}


def _path_points(outdir) -> list[list[tuple[float, float, float, float]]]:
    """Per cycle, the (t, gamma, dsig, load) points of the path: piece ends, split at whole t."""
    cycles: list[list[tuple[float, float, float, float]]] = [[] for _ in range(CYCLES)]
    for p in csv_rows(outdir / "pieces.csv"):
        t0, t1 = float(p["t0"]), float(p["t1"])
        l0, l1 = float(p["load0"]), float(p["load1"])
        start = (t0, float(p["gamma0"]), float(p["dsig0"]), l0)
        end = (t1, float(p["gamma1"]), float(p["dsig1"]), l1)
        k = math.floor(t0)
        if t1 > k + 1:  # straddles t = k + 1, where the sine's load is 0
            f = (0.0 - l0) / (l1 - l0)
            s = _split(p, f)
            mid = (k + 1.0, s["gamma"], s["dsig"], 0.0)
            cycles[k] += [start, mid]
            cycles[k + 1] += [mid, end]
        else:
            cycles[min(k, CYCLES - 1)] += [start, end]
    return cycles


def test_rows_count_events_and_energies_of_the_logs(runs):
    """(a) counts of events.csv, energies of the prefix runs, the walls' work of pieces.csv, the balance."""
    outdir, main, prefix = runs
    rows = csv_rows(outdir / "cycles.csv")
    assert list(rows[0].keys()) == list(CYCLE_COLUMNS)
    assert len(rows) == CYCLES and main.cycles and len(main.cycles) == CYCLES
    sums, totals = _event_sums(outdir), _boundary_totals(outdir, prefix)
    for k, r in enumerate(rows):
        assert (int(r["cycle"]), float(r["t0"]), float(r["t1"])) == (k, k, k + 1)
        assert int(r["n_events"]) == sums[k]["n_events"] > 0
        for kind in CYCLE_KINDS:
            assert int(r[f"n_{kind}"]) == sums[k].get(kind, 0), kind
        released = sums[k]["released"]
        assert float(r["released"]) == pytest.approx(released, rel=ENERGY_MATCH, abs=0.0)
        (w0, d0, e0), (w1, d1, e1) = totals[k], totals[k + 1]
        work, diss, de = float(r["work"]), float(r["dissipated"]), float(r["delastic"])
        assert work == pytest.approx(w1 - w0, rel=CYCLE_BALANCE)
        assert diss == pytest.approx(d1 - d0 - released, rel=CYCLE_BALANCE)
        assert de == pytest.approx(e1 - e0, rel=CYCLE_BALANCE)
        # the energy balance of the cycle
        size = abs(work) + abs(de) + abs(diss) + abs(released)
        assert abs(work - de - diss - released) <= CYCLE_BALANCE * size
    # the walls' work along pieces.csv: the pieces of this run chain (no jump), so each starts at the last end
    pieces = csv_rows(outdir / "pieces.csv")
    m = build_model(_packing_of(outdir))
    assert all(a["gamma1"] == b["gamma0"] for a, b in zip(pieces, pieces[1:]))  # (no jump: the pieces chain)
    walls = [0.0] * CYCLES
    last = (0.0, 0.0)  # dlx, dly
    for p in pieces:
        t0, t1, l0, l1 = (float(p[c]) for c in ("t0", "t1", "load0", "load1"))
        s0, s1 = float(p["dsig0"]), float(p["dsig1"])
        end = (float(p["dlx"]), float(p["dly"]))
        parts = [(math.floor(t0), 0.0, 1.0)]
        if t1 > math.floor(t0) + 1:
            f = (0.0 - l0) / (l1 - l0)
            parts = [(math.floor(t0), 0.0, f), (math.floor(t0) + 1, f, 1.0)]
        for k, fa, fb in parts:
            xa, ya = (last[i] + fa * (end[i] - last[i]) for i in range(2))
            xb, yb = (last[i] + fb * (end[i] - last[i]) for i in range(2))
            sa, sb = s0 + fa * (s1 - s0), s0 + fb * (s1 - s0)
            walls[min(k, CYCLES - 1)] += (-m.pressure * m.ly0 * (xb - xa)
                                          - m.lx0 * (m.pressure + 0.5 * (sa + sb)) * (yb - ya))
        last = end
    scale = abs(float(pieces[0]["elastic_energy0"]))
    for k, r in enumerate(rows):
        assert abs(float(r["work"]) - walls[k]) <= ENERGY_MATCH * scale, k


def _packing_of(outdir):
    from pwl.path.runner import run_setup
    return run_setup(outdir)[0]


def test_energy_balance_per_cycle_with_instabilities(tmp_path):
    """(a) a run with instabilities (25 disks, seed 7): work - delastic - dissipated = released, per cycle."""
    p = prepared(25, seed=7)
    result = run(p, sine(0.2 * p.pressure, CYCLES), outdir=tmp_path / "run")
    rows = csv_rows(tmp_path / "run" / "cycles.csv")
    sums = _event_sums(tmp_path / "run")
    assert sum(int(r["n_instability"]) for r in rows) == result.summary["instabilities"] > 0
    for k, r in enumerate(rows):
        work, de, diss = float(r["work"]), float(r["delastic"]), float(r["dissipated"])
        released = sums[k]["released"]
        assert int(r["n_instability"]) == sums[k].get("instability", 0)
        size = abs(work) + abs(de) + abs(diss) + abs(released)
        assert abs(work - de - diss - released) <= CYCLE_BALANCE * size, k
    assert verify_run(tmp_path / "run").ok


def test_loop_area_is_the_trapezoid_integral_of_the_pieces(runs):
    """(b) loop_area against the test's own trapezoid sum of dsig d gamma over the cycle's points, closed."""
    outdir, _, _ = runs
    rows = csv_rows(outdir / "cycles.csv")
    for k, pts in enumerate(_path_points(outdir)):
        pts = pts + [pts[0]]  # closed
        terms = [0.5 * (a[2] + b[2]) * (b[1] - a[1]) for a, b in zip(pts, pts[1:])]
        area = sum(terms)
        assert float(rows[k]["loop_area"]) == pytest.approx(area, abs=ROW_MATCH * sum(abs(x) for x in terms))
        assert float(rows[k]["ms_max"]) == max(float(p["ms"]) for p in csv_rows(outdir / "pieces.csv")
                                               if float(p["t0"]) < k + 1 and float(p["t1"]) > k)
    # the strain at the boundaries, by the same interpolation
    for k in range(1, CYCLES):
        pt = _path_points(outdir)[k][0]
        assert pt[0] == k
        assert float(rows[k]["gamma0"]) == pytest.approx(pt[1], rel=ROW_MATCH)
        assert float(rows[k - 1]["gamma1"]) == float(rows[k]["gamma0"])


def test_state_distance_is_that_of_the_prefix_runs_final_states(runs, packing):
    """(c) du_trans, du_rot, ddt, dstatus of cycle k against the states of the runs ending at t = k - 1, k."""
    outdir, _, prefix = runs
    m = build_model(packing)
    status0 = np.where(m.dn0 < 0, STICK, OPEN)
    states = [(np.zeros(m.dofs.n_dof), m.dt0, status0)] + [
        (prefix[k].state.u, prefix[k].state.dt, prefix[k].state.status) for k in range(1, CYCLES)]
    rows = csv_rows(outdir / "cycles.csv")
    assert all(rows[0][c] == "" for c in ("du_trans", "du_rot", "ddt", "dstatus"))
    disks = m.dofs.disk_dof[m.dofs.disk_dof >= 0]
    r = float(packing.radii.mean())
    for k in range(1, CYCLES):
        (ua, dta, sta), (ub, dtb, stb) = states[k - 1], states[k]
        du = ub - ua
        want = {"du_trans": np.abs(np.concatenate([du[disks], du[disks + 1]])).max() / r,
                "du_rot": np.abs(du[disks + 2]).max() / r, "ddt": np.abs(dtb - dta).max() / r}
        for c, v in want.items():
            assert float(rows[k][c]) == pytest.approx(v, rel=ROW_MATCH), (k, c)
        assert int(rows[k]["dstatus"]) == int(np.count_nonzero(sta != stb))
        assert float(rows[k]["dlx0"]) == pytest.approx(ub[m.dofs.right], rel=ROW_MATCH)
        assert float(rows[k]["dly0"]) == pytest.approx(ub[m.dofs.top], rel=ROW_MATCH)
    assert float(rows[1]["du_trans"]) > 0


@pytest.mark.parametrize("at", [3, 21, 40])
def test_resumed_run_writes_the_same_cycles(packing, runs, tmp_path, at):
    """(d) killed at an event (in cycle 0, 1 or 2) and resumed: cycles.csv byte for byte as uninterrupted."""
    outdir, main, _ = runs
    assert main.summary["events"] > 40

    killer = kill_at(at)

    with pytest.raises(Kill):
        run(packing, sine(0.2 * packing.pressure, CYCLES), outdir=tmp_path / "b", options=OPTIONS, progress=killer)
    resume(tmp_path / "b")
    for name in ("events.csv", "pieces.csv", "cycles.csv"):
        assert (outdir / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_resume_refuses_an_edited_cycles_log(packing, tmp_path):
    """(d) the checkpoint's record of cycles.csv is checked as the other logs' are."""
    killer = kill_at(40)

    with pytest.raises(Kill):
        run(packing, sine(0.2 * packing.pressure, CYCLES), outdir=tmp_path, options=OPTIONS, progress=killer)
    assert json.loads((tmp_path / "checkpoint.json").read_text())["logs"]["cycles.csv"]["rows"] == 1
    path = tmp_path / "cycles.csv"
    path.write_bytes(path.read_bytes().replace(b"\n0,0.0,1.0,", b"\n0,0.0,1.5,", 1))
    with pytest.raises(PwlInputError, match="cycles.csv"):
        resume(tmp_path)


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_verify_checks_cycles(runs, tmp_path):
    """(e) pwl verify: the run passes; a tampered row fails ``cycles`` (and ``digests``); no cycles.csv passes."""
    outdir, _, _ = runs
    report = verify_run(outdir)
    assert report.ok, report.first_failure
    names = [c[0] for c in report.checks]
    assert names.index("cycles") == names.index("logs") + 1
    assert "cycles.csv" in dict((n, d) for n, _, d in report.checks)["digests"]
    rows = csv_rows(outdir / "cycles.csv")
    for col, value in (("work", repr(float(rows[1]["work"]) * 1.001)), ("n_open", str(int(rows[1]["n_open"]) + 1)),
                       ("dissipated", repr(float(rows[1]["dissipated"]) * 0.999)),
                       ("gamma1", repr(float(rows[1]["gamma1"]) * 1.0001)), ("signature", "0" * 16),
                       ("same_events", str(1 - int(rows[1]["same_events"])))):
        bad = _copy(outdir, tmp_path / f"bad_{col}")
        text = (bad / "cycles.csv").read_text().splitlines(keepends=True)
        fields = text[2].rstrip("\n").split(",")
        fields[list(CYCLE_COLUMNS).index(col)] = value
        text[2] = ",".join(fields) + "\n"
        (bad / "cycles.csv").write_text("".join(text))
        checks = {n: ok for n, ok, _ in verify_run(bad, recompute=False).checks}  # the rerun is not needed here
        assert not checks["cycles"] and not checks["digests"], col
        # the cycles check fails on its own, whatever the digests say
        ck = json.loads((bad / "checkpoint.json").read_text())
        del ck["logs"]["cycles.csv"], ck["cycles"]
        (bad / "checkpoint.json").write_text(json.dumps(ck))
        checks = {n: ok for n, ok, _ in verify_run(bad, recompute=False).checks}
        assert not checks["cycles"] and checks["digests"], col
    old = _copy(outdir, tmp_path / "old")
    (old / "cycles.csv").unlink()
    ck = json.loads((old / "checkpoint.json").read_text())
    for key in ("cycles", "n_cycle_rows"):
        del ck[key]
    del ck["logs"]["cycles.csv"]
    (old / "checkpoint.json").write_text(json.dumps(ck))
    report = verify_run(old)
    assert report.ok, report.first_failure
    assert "not checked" in dict((n, d) for n, _, d in report.checks)["cycles"]


def test_run_without_cycles_in_its_checkpoint_resumes_without_them(packing, runs, tmp_path):
    """A run killed before cycles.csv existed (no ``cycles`` in its checkpoint) resumes, writing the same logs."""
    outdir, _, _ = runs

    killer = kill_at(21)

    with pytest.raises(Kill):
        run(packing, sine(0.2 * packing.pressure, CYCLES), outdir=tmp_path, options=OPTIONS, progress=killer)
    (tmp_path / "cycles.csv").unlink()
    ck = json.loads((tmp_path / "checkpoint.json").read_text())
    for key in ("cycles", "n_cycle_rows"):
        del ck[key]
    del ck["logs"]["cycles.csv"]
    (tmp_path / "checkpoint.json").write_text(json.dumps(ck))
    resume(tmp_path)
    assert not (tmp_path / "cycles.csv").exists()
    for name in ("events.csv", "pieces.csv"):
        assert (outdir / name).read_bytes() == (tmp_path / name).read_bytes(), name
    assert verify_run(tmp_path).ok


def test_turning_point_protocol_cycles_end_at_piece_ends(packing, tmp_path):
    """A ``points`` protocol: t = k at turning point k, a piece's end; the reversal there is in cycle k."""
    a = 0.1 * packing.pressure
    result = run(packing, turning_points([0.0, a, -a, 0.0]), outdir=tmp_path)
    rows = csv_rows(tmp_path / "cycles.csv")
    assert len(rows) == 3
    assert [int(r["n_events"]) > 0 for r in rows] == [True] * 3
    pieces = result.pieces
    assert sum(float(r["work"]) for r in rows) == pytest.approx(pieces[-1]["work"], rel=ROW_MATCH)
    assert float(rows[-1]["gamma1"]) == pieces[-1]["gamma1"]
    report = verify_run(tmp_path)
    assert report.ok, report.first_failure


def test_ms_reversals_are_the_ms_of_the_pieces_after_the_reversals(runs):
    """``ms_reversals``: per cycle, the ``ms`` of the pieces.csv row that starts where each reversal row of
    events.csv is (pieces and events read as text); a sine's cycle has two."""
    outdir, _, _ = runs
    rows = csv_rows(outdir / "cycles.csv")
    pieces = csv_rows(outdir / "pieces.csv")
    want: dict[int, list[str]] = {}
    for e in csv_rows(outdir / "events.csv"):
        if e["kind"] == "reversal":
            after = [p["ms"] for p in pieces if p["t0"] == e["t"]]
            want.setdefault(math.floor(float(e["t"])), []).append(after[0])
    for k, r in enumerate(rows):
        assert r["ms_reversals"].split(";") == want[k], k
        assert len(want[k]) == 2


def test_resume_from_the_checkpoint_at_a_reversal_keeps_its_ms(packing, runs, tmp_path):
    """The checkpoint at a turning point is taken before the piece after the reversal: killed just after it, the
    resumed run still gives that piece's ms to ms_reversals, and the logs are byte for byte as uninterrupted."""
    outdir, _, _ = runs
    first = next(int(e["event"]) for e in csv_rows(outdir / "events.csv") if e["kind"] == "reversal")

    killer = kill_at(first + 2)  # the event after the reversal

    # checkpoints at turning points only (a checkpoint refreshes the factor: the reference takes the same ones)
    options = RunOptions(checkpoint_every=1000)
    run(packing, sine(0.2 * packing.pressure, CYCLES), outdir=tmp_path / "ref", options=options)
    with pytest.raises(Kill):
        run(packing, sine(0.2 * packing.pressure, CYCLES), outdir=tmp_path / "b", options=options, progress=killer)
    assert json.loads((tmp_path / "b" / "checkpoint.json").read_text())["cycles"]["after_reversal"] == 0
    resume(tmp_path / "b")
    for name in ("events.csv", "pieces.csv", "cycles.csv"):
        assert (tmp_path / "ref" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
