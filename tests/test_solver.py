"""The event-driven path against independent routes.

* at every event the chosen statuses are consistent, checked with a dense
  solve of Eq. 17 as printed (tests/_dense.py), not with pwl.path.rates;
* equilibrium and the energy balance hold (exact identities);
* Woodbury and refactor modes give the same event sequence;
* a resumed run writes the same bytes as an uninterrupted one;
* at a reversal a contact keeps sliding only if sticking it would violate
  Coulomb (dense all-stick check);
* below the first slip the response is the direct elastic solve.
"""
import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from pwl.path.observables import gamma as gamma_of
from pwl.path.rates import carry
from pwl.path.runner import resume, run
from pwl.path.solver import RunOptions
from pwl.system.contacts import Status
from pwl.system.model import build_model
from pwl.system.protocol import sine, turning_points
from pwl.tolerances import DEFAULT

from _dense import dense_c, dense_rates, violations
from _forcing import force_no_consistent_set
from _packings import prepared, spread_sliders
from _rundirs import Kill, kill_at


def _checked_run(packing, protocol, every_event=True, **kw):
    """Run with a dense consistency check after every event (or only at reversals)."""
    model = build_model(packing)
    C = dense_c(model)
    found, reversals = [], []

    def check(state):
        if state.finished:
            return
        at_reversal = any(abs(state.dsig - x) == 0 for x in protocol.points[1:-1])
        if every_event or at_reversal:
            v = violations(model, state, protocol.direction(state.segment), C)
            if v:
                found.append((state.n_events, state.dsig, v))
        if at_reversal:
            reversals.append(state)

    result = run(packing, protocol, progress=check, **kw)
    return result, model, found, reversals


@pytest.fixture(scope="module")
def run50(packing50):
    return _checked_run(packing50, sine(0.2 * packing50.pressure, 2))


@pytest.fixture(scope="module")
def run100():
    """100 disks, seed 3: its fourth reversal (t = 1.75) keeps one contact sliding."""
    p = prepared(100, 3)
    return _checked_run(p, sine(0.2 * p.pressure, 2))


@pytest.mark.parametrize("n,seed", [(50, 3), (100, 2)])
def test_statuses_consistent_at_every_event(n, seed):
    p = prepared(n, seed)
    result, _, found, _ = _checked_run(p, sine(0.2 * p.pressure, 1))
    assert result.summary["finished"]
    assert result.summary["events"] > 5
    assert found == []


def test_run50_consistent_balanced_and_energy_conserving(run50):
    result, model, found, _ = run50
    s = result.summary
    assert found == []
    assert s["finished"] and not s["failure"]
    assert s["max_residual"] <= DEFAULT.equilibrium
    assert abs(s["energy_balance_error"]) <= 1e-9
    assert s["counts"].get("stick_to_slip", 0) > 3
    # pieces chain exactly and dissipation never decreases
    P = result.pieces
    assert all(a["dsig1"] == b["dsig0"] for a, b in zip(P, P[1:]))
    assert all(b["dissipated"] >= a["dissipated"] for a, b in zip(P, P[1:]))
    # within a piece k is the secant slope (linearity of the piece)
    for row in P:
        if row["gamma1"] != row["gamma0"] and abs(row["dsig1"] - row["dsig0"]) > 1e-3 * model.pressure:
            secant = (row["dsig1"] - row["dsig0"]) / (row["gamma1"] - row["gamma0"])
            assert secant == pytest.approx(row["k"], rel=1e-6)


def _sliders_after_reversals(model, reversals):
    """Contacts sliding right after each reversal, each checked to be necessary.

    The paper (after Eq. 17) predicts that every sliding contact sticks when the
    load reverses, since all rates change sign under the old S, and names two
    reasons why Ms may still not vanish: zero-force contacts, and contacts that
    slide again because the others stuck.  A contact sliding after a reversal
    is necessary when the all-stick statuses would drive it out of the Coulomb
    cone (dFs < 0, dense solve of Eq. 17): then no consistent status set with
    zero sliders exists at that reversal, and a solver that reported zero would
    be wrong.
    """
    counts = []
    for state in reversals:
        slip = np.flatnonzero(state.status == Status.SLIP)
        counts.append(slip.size)
        if slip.size == 0:
            continue
        d = -1.0 if state.dsig > 0 else 1.0
        all_stick = np.where(state.status == Status.SLIP, Status.STICK, state.status)
        vn, vt, ddt, _ = dense_rates(model, all_stick, state.sgn, d)
        for a in slip:
            dfs = model.mu[a] * (-model.kn[a] * vn[a]) + state.sgn[a] * (-model.kt[a] * ddt[a])
            assert dfs < 0, f"contact {a} slides after the reversal although sticking is consistent"
    return counts


def test_reversal_keeps_only_necessary_sliders(run50, run100):
    """After a reversal a contact may slide only if sticking it violates Fs >= 0."""
    kept = []
    for result, model, found, reversals in (run50, run100):
        assert found == []
        assert len(reversals) >= 2
        kept += _sliders_after_reversals(model, reversals)
    # 100/seed 3 keeps a slider at its fourth reversal, so the check above ran
    assert max(kept) > 0


@pytest.mark.slow
def test_reversals_of_the_400_disk_demo():
    """The issue-3 case (400 disks, seed 1, A = 0.2 P0, two cycles): every slider
    left after a reversal is one that the LCP cannot stick."""
    p = prepared(400, 1)
    result, model, found, reversals = _checked_run(p, sine(0.2 * p.pressure, 2), every_event=False)
    assert result.summary["finished"] and found == []
    counts = _sliders_after_reversals(model, reversals)
    assert len(counts) == 4 and max(counts) > 0


@pytest.mark.parametrize("n,seed", [(50, 1), (100, 2)])
def test_woodbury_and_refactor_agree(n, seed):
    p = prepared(n, seed)
    proto = sine(0.2 * p.pressure, 1)
    a = run(p, proto, options=RunOptions(linear_algebra="woodbury"))
    b = run(p, proto, options=RunOptions(linear_algebra="refactor"))
    ka = [(e["kind"], e["contact"], e.get("status")) for e in a.events]
    kb = [(e["kind"], e["contact"], e.get("status")) for e in b.events]
    assert ka == kb
    for ea, eb in zip(a.events, b.events):
        assert ea["dsig"] == pytest.approx(eb["dsig"], rel=1e-10, abs=1e-10 * p.pressure)


def test_woodbury_and_refactor_agree_400():
    p = prepared(400, 1)
    proto = sine(0.2 * p.pressure, 1)
    a = run(p, proto, options=RunOptions(linear_algebra="woodbury"))
    b = run(p, proto, options=RunOptions(linear_algebra="refactor"))
    assert [(e["kind"], e["contact"]) for e in a.events] == [(e["kind"], e["contact"]) for e in b.events]
    for ea, eb in zip(a.events, b.events):
        assert ea["dsig"] == pytest.approx(eb["dsig"], rel=1e-10, abs=1e-10 * p.pressure)


def test_resume_is_bit_identical(packing50, tmp_path):
    proto = sine(0.2 * packing50.pressure, 1)
    opts = RunOptions(checkpoint_every=4)
    run(packing50, proto, outdir=tmp_path / "a", options=opts)

    killer = kill_at(11)

    with pytest.raises(Kill):
        run(packing50, proto, outdir=tmp_path / "b", options=opts, progress=killer)
    resume(tmp_path / "b")
    for name in ("events.csv", "pieces.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    # the work counts of summary.json's costs are carried over the resume exactly
    a, b = (json.loads((tmp_path / d / "summary.json").read_text())["costs"] for d in "ab")
    for key in ("assignments", "lcp_pivots", "relaxations"):
        assert a[key] == b[key], key


def test_rows_on_disk_only_write_the_same_logs(packing50, tmp_path):
    """keep_rows=False (the CLI's choice) keeps no rows in memory and writes the same bytes."""
    proto = sine(0.2 * packing50.pressure, 1)
    kept = run(packing50, proto, outdir=tmp_path / "a")
    lean = run(packing50, proto, outdir=tmp_path / "b", keep_rows=False)
    assert kept.events and lean.events == [] and lean.pieces == []
    for name in ("events.csv", "pieces.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert lean.summary["counts"] == kept.summary["counts"]


def test_summary_costs_add_up(run50):
    s = run50[0].summary
    c = s["costs"]
    parts = sum(c[k] for k in c if k.startswith("seconds_") and k != "seconds_per_event")
    assert 0.0 < parts <= s["seconds"]
    assert c["seconds_per_event"] == pytest.approx(s["seconds"] / s["events"])
    # every event but the last (the end of the protocol) resolves at least one assignment
    assert c["assignments"] >= s["events"] - 1
    assert c["relaxations"] >= s["instabilities"]
    assert 0.0 <= c["relaxation_seconds"] <= c["seconds_status_update"]


def test_tiny_amplitude_is_the_direct_elastic_solve(packing50):
    p = packing50
    model = build_model(p)
    amp = 1e-9 * p.pressure
    result = run(p, sine(amp, 1))
    kinds = set(result.summary["counts"])
    assert kinds <= {"reversal"}
    closed = p.dn < 0
    v = spla.spsolve(model.elastic_stiffness(closed).tocsc(), model.gdot)
    dg = v[model.dofs.right] / model.lx0 - v[model.dofs.top] / model.ly0
    for row in result.pieces:
        assert row["k"] == pytest.approx(1.0 / dg, rel=1e-9)  # k = d dsig / d gamma either way
    # a closed elastic loop: no dissipation, no net work
    assert result.pieces[-1]["dissipated"] == 0.0
    assert abs(result.pieces[-1]["work"]) <= 1e-9 * result.summary["elastic_energy0"]


def test_general_turning_points(packing50):
    p = packing50
    proto = turning_points([0.0, 0.1 * p.pressure, -0.05 * p.pressure, 0.15 * p.pressure])
    result = run(p, proto)
    assert result.summary["finished"]
    assert [r["dsig"] for r in result.events if r["kind"] == "reversal"] == list(proto.points[1:-1])
    assert result.pieces[-1]["dsig1"] == proto.points[-1]


def test_gv_links_vksv_and_k_on_every_piece(run50):
    """V*^T K S V* = (gdot . v*) k exactly (docs/theory.md, Eq. 27'), loading and unloading."""
    result = run50[0]
    for row in result.pieces:
        assert row["vksv"] == pytest.approx(row["gv"] * row["k"], rel=1e-9)


def _rebalance_context(packing, status=None):
    """(model, ctx, s): the prepared state of ``packing`` and a solver context
    factored for ``status`` (default: the prepared statuses), for
    :func:`pwl.path.solver._rebalance`."""
    from pwl.path.solver import Context, initial_state

    model = build_model(packing)
    protocol = sine(0.2 * packing.pressure, 1)
    ctx = Context(model, protocol, RunOptions(), sink=None)
    s = initial_state(model, protocol)
    ctx.refresh(s if status is None else replace(s, status=status))
    return model, ctx, s


def test_a_rebalance_takes_away_the_force_of_a_snap(packing50):
    """Three sticking contacts of the prepared packing are made to slide, so
    their springs snap onto the cone (:func:`pwl.path.solver._apply`'s step, here
    a force change of the order of the contact forces, far more than the
    ``critical`` an event allows).  The rebalance must leave the prepared
    residual (no more than ``rebalance`` added), the sliders on their cones,
    the load where it was, and log one ``rebalance`` row at the state before
    it whose ``released`` is what the energies and the walls' work say."""
    from pwl.path.observables import elastic_energy, equilibrium_residual
    from pwl.path.solver import _rebalance, _snap_sliding

    model, ctx, s = _rebalance_context(packing50)
    dn = model.dn0 + model.cnT @ s.u
    a = spread_sliders(model, s.status)[:3]
    status, sgn = s.status.copy(), s.sgn.copy()
    status[a] = Status.SLIP
    snapped = replace(s, status=status, sgn=sgn, dt=_snap_sliding(model, dn, s.dt, status, sgn))
    res0 = equilibrium_residual(model, dn, s.dt, s.status, s.dsig)
    assert equilibrium_residual(model, dn, snapped.dt, status, s.dsig) > 1e3 * DEFAULT.equilibrium
    fixed, rows = _rebalance(ctx, s, snapped)
    dn1 = model.dn0 + model.cnT @ fixed.u
    assert equilibrium_residual(model, dn1, fixed.dt, status, s.dsig) <= res0 + DEFAULT.rebalance
    fn, ft = -model.kn[a] * dn1[a], -model.kt[a] * fixed.dt[a]
    assert np.allclose(ft, -sgn[a] * model.mu[a] * fn, rtol=1e-14, atol=0)
    assert fixed.dsig == s.dsig and not np.array_equal(fixed.u, s.u)
    assert [r["kind"] for r in rows] == ["rebalance"] and rows[0]["cause"] == "snap"
    assert rows[0]["gamma"] == gamma_of(model, s.u) and rows[0]["dsig"] == s.dsig
    du = fixed.u - s.u
    work = model.external_force(s.dsig) @ du  # the load stays: work = f_ext . du
    de = elastic_energy(model, dn1, fixed.dt, status) - elastic_energy(model, dn, snapped.dt, status)
    assert fixed.work - s.work == pytest.approx(work, rel=1e-12)
    assert rows[0]["released"] == pytest.approx(work - de, rel=1e-9, abs=1e-12 * abs(de))
    assert fixed.dissipated - s.dissipated == rows[0]["released"]


def test_after_a_jump_a_rebalance_takes_away_the_whole_residual(packing50):
    """After a jump the state may be off balance by about 1e-9 of the mean
    force (what the consistency step after the relaxation changed);
    ``_rebalance(ctx, None, s)`` removes the whole residual, the prepared
    packing's round-off with it, down to ``rebalance``, with three contacts
    sliding on their cones."""
    from pwl.path.observables import equilibrium_residual
    from pwl.path.solver import _rebalance, _snap_sliding

    model = build_model(packing50)
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    a = spread_sliders(model, status)[:3]
    status[a] = Status.SLIP
    model, ctx, s = _rebalance_context(packing50, status)
    rng = np.random.default_rng(3)
    u = s.u + 1e-9 * model.force_scale / model.kn.mean() * rng.standard_normal(model.dofs.n_dof)
    dn = model.dn0 + model.cnT @ u
    jumped = replace(s, u=u, status=status, dt=_snap_sliding(model, dn, s.dt, status, s.sgn))
    before = equilibrium_residual(model, dn, jumped.dt, status, s.dsig)
    assert before > 1e2 * DEFAULT.rebalance
    fixed, rows = _rebalance(ctx, None, jumped)
    dn1 = model.dn0 + model.cnT @ fixed.u
    assert equilibrium_residual(model, dn1, fixed.dt, status, s.dsig) <= DEFAULT.rebalance
    assert [r["kind"] for r in rows] == ["rebalance"]
    assert np.allclose(-model.kt[a] * fixed.dt[a], -s.sgn[a] * model.mu[a] * -model.kn[a] * dn1[a],
                       rtol=1e-14, atol=0)


def test_a_rebalance_seats_the_dynamic_rattlers(packing50, rattler_tree):
    """A cluster of dynamic rattlers pressed into its carried contacts takes
    no force from the response (its dofs are pinned in H_e): the rebalance
    seats it (every carried gap zero) and the residual goes below
    ``rebalance``, the rattlers' dofs included."""
    from pwl.path.observables import equilibrium_residual
    from pwl.path.solver import _rebalance

    closed, rattler, tree = rattler_tree
    status = np.where(closed, Status.STICK, Status.OPEN).astype(np.int8)
    model, ctx, s = _rebalance_context(packing50, status)
    carried = closed & ~ctx.rs.effective
    assert set(tree) <= set(np.flatnonzero(carried))
    seated = carry(model, ctx.rs.rattler, s.u, carried, offset=model.dn0)  # gaps zero
    dof = model.dofs.disk_dof
    u = seated.copy()
    for d in np.flatnonzero(rattler):
        u[dof[d]:dof[d] + 2] += 1e-9 * model.force_scale / model.kn.mean()  # pressed in
    pressed = replace(s, u=u, status=status, dt=np.where(closed, s.dt, 0.0))
    dn = model.dn0 + model.cnT @ u
    assert equilibrium_residual(model, dn, pressed.dt, status, s.dsig) > 1e2 * DEFAULT.rebalance
    fixed, rows = _rebalance(ctx, None, pressed)
    dn1 = model.dn0 + model.cnT @ fixed.u
    assert rows and np.abs(dn1[carried]).max() <= 1e-15 * np.abs(model.dn0).max()
    assert equilibrium_residual(model, dn1, fixed.dt, status, s.dsig) <= DEFAULT.rebalance


def test_the_accepted_try_gives_the_rates_a_fresh_solve_gives(packing50, monkeypatch):
    """After an event the next piece's rates come from the consistency step's
    accepted try (its LCP's slip rates, Resolution.velocities) instead of a
    new solve of the sliders' system: at every event where they do, they
    equal the fresh solve to the rate tolerance (the relative size below
    which no decision of the solver tells rates apart)."""
    from pwl.path.rates import RateSolver
    fresh_rates, reused = RateSolver.rates, []

    def compared(self, status, sgn, direction, velocities=None):
        got = fresh_rates(self, status, sgn, direction, velocities)
        if velocities is not None:
            want = fresh_rates(self, status, sgn, direction)
            for x, y in ((got.v, want.v), (got.vn, want.vn), (got.vt, want.vt), (got.ddt, want.ddt)):
                assert np.abs(x - y).max() <= DEFAULT.rate * np.abs(want.v).max()
            reused.append(int((status == Status.SLIP).sum()))
        return got

    monkeypatch.setattr(RateSolver, "rates", compared)
    result = run(packing50, sine(0.2 * packing50.pressure, 1.25))
    assert len(reused) >= 0.9 * result.summary["events"] and max(reused) >= 3


def test_each_further_relaxation_of_an_instability_pushes_ten_times_further(packing50, monkeypatch):
    """When the state a relaxation reaches has no consistent status set
    either, the next one pushes JUMP_GROWTH times further, up to
    ``jump_step_max`` and never past half the way to the turning point:
    here three states in a row are refused (a stub of the consistency
    step), so the pushes are 1, 10, 100 and 1000 times ``jump_step * P0``,
    and the load ends at their sum.  Each relaxation is a real one
    (pwl.path.relax), logged as an instability row with its release."""
    import pwl.path.solver as solver_mod

    model, ctx, s = _rebalance_context(packing50)
    real_resolve, real_relax, pushes = solver_mod.resolve, solver_mod.relax, []

    def refusing(*args):
        res = real_resolve(*args)
        return res if len(pushes) > 3 else replace(res, solved=False, reason="refused by the test")

    def recorded(*args):
        pushes.append(args[-1])
        return real_relax(*args)

    monkeypatch.setattr(solver_mod, "resolve", refusing)
    monkeypatch.setattr(solver_mod, "relax", recorded)
    # the stub answers by how often it was asked, not by the problem: no problem is
    # "the same" here (the next test checks _problem_key with the real answers)
    fresh = iter(range(10 ** 6))
    monkeypatch.setattr(solver_mod, "_problem_key", lambda *a: next(fresh))
    pre = ctx.rates(s)
    first = real_resolve(model, ctx.rs, solver_mod.forces(model, s.u, s.dt, s.status, pre), s.status,
                         s.sgn, (), 1.0, DEFAULT)
    s1, res, rows = solver_mod._jump(ctx, s, pre, first, 1.0)
    p0 = model.pressure
    assert pushes == pytest.approx([DEFAULT.jump_step * p0 * 10 ** k for k in range(4)], rel=1e-12)
    assert res.solved and s1.dsig == pytest.approx(s.dsig + sum(pushes), rel=1e-12)
    assert [r["kind"] for r in rows].count("instability") == 4
    # the growth stops at jump_step_max, and at half the way to the turning point
    assert solver_mod._jump_step(ctx, s, 8) == pytest.approx(DEFAULT.jump_step_max * p0, rel=1e-12)
    near = replace(s, dsig=ctx.protocol.points[1] - 1e-7 * p0)
    assert solver_mod._jump_step(ctx, near, 5) == pytest.approx(0.5e-7 * p0, rel=1e-6)
    assert solver_mod._jump_step(ctx, near, 0) == DEFAULT.jump_step * p0


def test_a_relaxation_that_finds_no_equilibrium_is_pushed_further_before_the_run_ends(packing50, monkeypatch):
    """The active set can miss the jump from a push of ``jump_step * P0`` (400 disks, seed 8, A = 0.5 P0
    at -0.407 P0 finds it only from 1e-5 P0); a relaxation with no equilibrium is then tried again from a
    push JUMP_GROWTH times further, and only the one that finds an equilibrium is logged.  Here the
    relaxations are refused (a stub) below 1000 ``jump_step * P0``, real from there on."""
    import pwl.path.solver as solver_mod

    model, ctx, s = _rebalance_context(packing50)
    real_relax, pushes = solver_mod.relax, []
    p0 = model.pressure

    def missing(*args):
        pushes.append(args[-1])
        return real_relax(*args) if args[-1] >= 999 * DEFAULT.jump_step * p0 else None

    monkeypatch.setattr(solver_mod, "relax", missing)
    pre = ctx.rates(s)
    first = solver_mod.resolve(model, ctx.rs, solver_mod.forces(model, s.u, s.dt, s.status, pre), s.status,
                               s.sgn, (), 1.0, DEFAULT)
    s1, res, rows = solver_mod._jump(ctx, s, pre, replace(first, solved=False), 1.0)
    assert pushes == pytest.approx([DEFAULT.jump_step * p0 * 10 ** k for k in range(4)], rel=1e-12)
    assert res.solved and s1.dsig == pytest.approx(s.dsig + pushes[-1], rel=1e-12)
    assert [r["kind"] for r in rows].count("instability") == 1
    # no equilibrium up to the largest push: the run ends there
    monkeypatch.setattr(solver_mod, "relax", lambda *a: None)
    with pytest.raises(solver_mod._NoEquilibrium, match=r"up to 1\.0e-05 P0"):
        solver_mod._jump(ctx, s, pre, replace(first, solved=False), 1.0)


def test_a_long_event_notes_each_relaxation(packing50, monkeypatch):
    """``note`` hears of every relaxation of an instability (the progress line
    of a minutes-long event), naming the event and its load; ``progress``
    still comes once per event.  The instability is forced
    (tests/_forcing.py): the first event on the way down is told it has no
    consistent status set."""
    force_no_consistent_set(monkeypatch)
    notes, states = [], []
    p = packing50
    result = run(p, sine(0.2 * p.pressure, 0.75), note=notes.append, progress=states.append)
    jumps = [e for e in result.events if e["kind"] == "instability"]
    assert len(jumps) == result.summary["costs"]["relaxations"] == len(notes) >= 1
    for row, text in zip(jumps, notes):
        assert text.startswith(f"event {row['event']}: no consistent status set at dsig/P0 = "
                               f"{row['load'] / p.pressure:+.4f}")
    assert "relaxation 1 (at most" in notes[0]
    # one progress call per event, none for the notes (and the protocol's end, which is no event)
    counts = [s.n_events for s in states]
    assert counts[:-1] == list(range(1, len(counts))) and counts[-1] == counts[-2]


def test_relaxations_that_never_reach_a_consistent_state_stop_the_run_not_the_sample(packing50, monkeypatch):
    """Every consistency step on the way down told it has no consistent set:
    the relaxations find equilibria (loads a little further each time), none
    of which the path can leave, and after ``MAX_JUMPS`` of them the run ends.
    Its failure names that, and does not call it the sample's failure (a
    relaxation that finds no equilibrium at all does)."""
    import pwl.path.solver as solver
    force_no_consistent_set(monkeypatch, once=False)
    p = packing50
    result = run(p, sine(0.2 * p.pressure, 0.75))
    s = result.summary
    assert s["costs"]["relaxations"] == solver.MAX_JUMPS
    assert f"{solver.MAX_JUMPS} relaxations in a row" in s["failure"]
    assert "none with a consistent status set" in s["failure"] and "the sample did not fail" in s["failure"]
    assert "the sample failed" not in s["failure"] and result.events[-1]["kind"] == "failure"
    assert s["failure_kind"] == "solver"  # pwl run exits EXIT_SOLVER (4), not EXIT_SAMPLE_FAILED


def test_the_cli_exit_code_tells_a_solver_stop_from_a_finished_run(packing50, tmp_path, monkeypatch, capsys):
    """``pwl run`` exits 0 for a completed protocol and 4 (EXIT_SOLVER) where the solver could not go on."""
    from pwl.cli.main import EXIT_OK, EXIT_SOLVER, main
    from pwl.io import save_packing
    save_packing(packing50, tmp_path / "p.json")
    args = ["run", str(tmp_path / "p.json"), "--amplitude", "0.2", "--cycles", "0.75", "-q"]
    assert main(args + ["-o", str(tmp_path / "ok")]) == EXIT_OK
    force_no_consistent_set(monkeypatch, once=False)
    assert main(args + ["-o", str(tmp_path / "stuck")]) == EXIT_SOLVER == 4
    assert "the sample did not fail" in capsys.readouterr().out


def _same_rows(a, b):
    """Event rows equal field by field (NaN equal to NaN)."""
    def eq(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y))
    return len(a) == len(b) and all(r.keys() == s.keys() and all(eq(r[k], s[k]) for k in r)
                                    for r, s in zip(a, b))


def test_a_relaxation_posing_an_earlier_status_problem_is_not_searched_again(packing50, monkeypatch):
    """After a relaxation, the consistency step is a function of the statuses
    and the critical sets (pwl.path.solver._problem_key).  With every step on the
    way down forced to fail, the real answers of equal keys are equal, the
    repeated ones are not searched again, and the run is the same, row for
    row, as one that searches after every relaxation."""
    import pwl.path.solver as solver
    real, real_relax, key_of, seen, relaxed = solver.resolve, solver.relax, solver._problem_key, [], []

    def relaxing(*args):
        relaxed.append(True)
        return real_relax(*args)

    def recording(*args, **kw):
        res = real(*args, **kw)
        if relaxed:  # the step after a relaxation
            relaxed.clear()
            m, _, f, status, sgn, _, _, tol = args
            seen.append((key_of(m, f, status, sgn, tol), res))
        return res

    monkeypatch.setattr(solver, "relax", relaxing)
    monkeypatch.setattr(solver, "resolve", recording)
    force_no_consistent_set(monkeypatch, once=False)
    p = packing50
    memo = run(p, sine(0.2 * p.pressure, 0.75))
    searched_memo, seen[:], relaxed[:] = len(seen), [], []
    fresh = iter(range(10 ** 6))
    monkeypatch.setattr(solver, "_problem_key", lambda *a: next(fresh))
    every = run(p, sine(0.2 * p.pressure, 0.75))
    assert memo.summary["costs"]["relaxations"] == every.summary["costs"]["relaxations"] == len(seen)
    first = {}
    for key, res in seen:
        old = first.setdefault(key, res)
        assert (old.solved, old.reason, old.assignments) == (res.solved, res.reason, res.assignments)
        assert np.array_equal(old.status, res.status) and np.array_equal(old.sgn, res.sgn)
    assert searched_memo == len(first) < len(seen)
    assert _same_rows(memo.events, every.events) and memo.summary["failure"] == every.summary["failure"]


@pytest.mark.parametrize("spoil", ["tension", "outside_cone", "negative_release"])
def test_a_relaxation_that_breaks_the_contact_law_is_a_solver_error(packing50, tmp_path, monkeypatch, spoil):
    """A jump's end state is checked before it is written: a relaxation that converged to a state in
    tension, off a friction cone or releasing negative energy (24 disks, seed 344918, mu 0.0806:
    forces of 1800 P0, Fn = -14.5 and a dissipation of -2.3e5 were written as a finished run) stops
    the run with a solver error, and no summary.json says the run finished."""
    import pwl.path.solver as solver
    from pwl.cli.main import EXIT_SOLVER, main
    from pwl.errors import SolverError
    from pwl.io import save_packing
    real = solver.relax

    def spoiled(m, *args):
        jump = real(m, *args)
        closed = np.flatnonzero((jump.status != Status.OPEN) & m.frictional)
        a = int(closed[0])
        if spoil == "tension":  # pull one closed contact apart
            return replace(jump, u=jump.u + m.cn[:, a].toarray().ravel() * 10 * m.length_scale)
        if spoil == "outside_cone":
            dt = jump.dt.copy()
            dt[a] = 100 * m.force_scale / m.kt[a]
            return replace(jump, dt=dt)
        return replace(jump, released=-1.0)

    force_no_consistent_set(monkeypatch)
    monkeypatch.setattr(solver, "relax", spoiled)
    with pytest.raises(SolverError, match="the relaxation at dsig=.* reached a state that"):
        run(packing50, sine(0.2 * packing50.pressure, 0.75), outdir=tmp_path / "lib")
    assert not (tmp_path / "lib" / "summary.json").exists()
    save_packing(packing50, tmp_path / "p.json")
    force_no_consistent_set(monkeypatch)  # (the first forcing is spent)
    code = main(["run", str(tmp_path / "p.json"), "--amplitude", "0.2", "--cycles", "0.75", "-q",
                 "-o", str(tmp_path / "cli")])
    assert code == EXIT_SOLVER and not (tmp_path / "cli" / "summary.json").exists()


def test_an_admissible_relaxation_passes_the_check(packing50, monkeypatch):
    """The check does not refuse what the relaxation ordinarily gives (the forced instability's jump)."""
    force_no_consistent_set(monkeypatch)
    result = run(packing50, sine(0.2 * packing50.pressure, 0.75))
    assert result.summary["finished"] and result.summary["instabilities"] >= 1


@pytest.mark.parametrize("certificate, kind", [("mixed-milp", "sample"), ("", "solver")])
def test_no_equilibrium_after_an_unproved_instability_is_not_the_samples_failure(packing50, monkeypatch,
                                                                                 certificate, kind):
    """Under stress control the run ends "the sample failed" where no equilibrium follows an instability
    whose status problem is proved to have no solution; without that proof, at a positive tangent
    stiffness, it is the solver that stops."""
    import pwl.path.solver as solver
    real = solver.resolve

    def unsolved(*args, **kw):
        res = real(*args, **kw)
        if args[6] < 0:  # the A -> -A segment: no consistent set, proved or not
            return replace(res, solved=False, reason="forced by the test", undecided=3, certificate=certificate)
        return res

    monkeypatch.setattr(solver, "resolve", unsolved)
    monkeypatch.setattr(solver, "relax", lambda *a: None)  # and no equilibrium at a larger load
    s = run(packing50, sine(0.2 * packing50.pressure, 0.75)).summary
    assert s["failure_kind"] == kind
    assert ("the sample failed" in s["failure"]) == (kind == "sample")
    if kind == "solver":
        assert "could not prove unsolvable" in s["failure"] and "k/Kn = " in s["failure"]


def test_the_first_branch_point_is_the_first_state_with_an_unloaded_disk(packing50, tmp_path):
    """summary.json's first_branch_point is the first state after which some disk of the structure carries
    no load (each state's unloaded disks recomputed here), and a resumed run reports the same one."""
    from pwl.path.observables import unloaded_disks
    from pwl.system.model import build_model

    model = build_model(packing50)
    proto = sine(0.5 * packing50.pressure, 1.0)
    seen = []

    def watch(state):
        disks = unloaded_disks(model, state.u, state.status)
        if disks.size and not seen:
            seen.append((state.n_events - 1, disks.tolist()))

    whole = run(packing50, proto, progress=watch).summary["first_branch_point"]
    assert seen, "the packing meets no branch point: the test needs one"
    assert (whole["event"], whole["disks"]) == seen[0]
    stop = whole["event"] + 3

    def interrupt(state):
        if state.n_events == stop:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run(packing50, proto, outdir=tmp_path / "r", progress=interrupt,
            options=RunOptions(checkpoint_every=1))
    assert resume(tmp_path / "r").summary["first_branch_point"] == whole


def test_a_relaxation_ending_in_a_singular_structure_is_a_solver_error(monkeypatch):
    """A relaxation whose end statuses have a singular all-stick stiffness stops the run as a solver
    error naming the event, not as "the sample failed" (the tangent stiffness of the path was positive)."""
    import pwl.path.solver as solver
    from pwl.errors import SolverError

    from _packings import prepared
    packing = prepared(25, seed=7)
    real_relax, real_refresh, relaxed = solver.relax, solver.Context.refresh, []

    def relax(*args):
        jump = real_relax(*args)
        relaxed.append(jump is not None)
        return jump

    def refresh(ctx, state):
        if relaxed:
            raise np.linalg.LinAlgError("forced by the test")
        real_refresh(ctx, state)

    monkeypatch.setattr(solver, "relax", relax)
    monkeypatch.setattr(solver.Context, "refresh", refresh)
    with pytest.raises(SolverError, match=r"event \d+: the relaxation .* singular \(forced by the test\)"):
        run(packing, sine(0.2 * packing.pressure, 2))
    assert relaxed == [True]


def test_the_kept_rattlers_are_those_of_each_closed_set(packing50):
    """Context.plain_rattlers keeps the last closed set's rattlers for the
    branch-point watch: going back and forth between closed sets, each answer
    is the fresh find_rattlers_fast of its set (and unloaded_disks the same)."""
    from pwl.path.observables import unloaded_disks
    from pwl.path.solver import Context
    from pwl.system.contacts import find_rattlers_fast
    model = build_model(packing50)
    p = model.packing
    ctx = Context(model, sine(0.2 * p.pressure, 1.0), RunOptions(), sink=None)
    closed0 = model.dn0 < 0
    rng = np.random.default_rng(6)
    sets = [closed0]
    for _ in range(4):
        c = closed0.copy()
        c[rng.choice(np.flatnonzero(closed0), size=8, replace=False)] = False
        sets.append(c)
    for c in sets + sets[::-1] + [sets[2], sets[2]]:
        fresh = find_rattlers_fast(p.n_disks, p.contacts_i, p.contacts_j, c, model.frictional)
        assert np.array_equal(ctx.plain_rattlers(c), fresh)
        status = np.where(c, Status.STICK, Status.OPEN).astype(np.int8)
        u = np.zeros(model.dofs.n_dof)
        loose = replace(DEFAULT, critical=1e3)  # every closed contact at "zero" force
        kept = unloaded_disks(model, u, status, loose, rattlers=ctx.plain_rattlers)
        assert kept.size and np.array_equal(kept, unloaded_disks(model, u, status, loose))
