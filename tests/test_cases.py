"""The four degenerate situations of issue 3, each built or found and checked.

(1) one-at-a-time flipping cycles although a consistent set exists;
(2) a contact closes already sliding, with sgn Dt from its tangential rate;
(3) a disk whose closed contacts all slide has a free rotation (H singular,
    forces determined);
(4) a weakly held contact inconsistent both open and closed when flipped
    alone, resolved by a joint change of several apex contacts.

Cases (1), (2) and (4) occur in ordinary generated packings (the seeds
below were found by scanning 25- to 100-disk packings); every event of those runs
is also checked against the dense Eq. 17 route in test_solver.py's helper.
"""
from dataclasses import replace

import numpy as np
import pytest

import pwl
import pwl.path.consistency as consistency
from pwl.linalg.lcp import _principal_pivoting, is_solution
from pwl.path.rates import RateSolver
from pwl.path.runner import run
from pwl.system.contacts import Status
from pwl.system.matrices import status_matrix, stiffness_diagonal
from pwl.system.model import build_model
from pwl.system.protocol import sine

from _dense import dense_c, dense_rates, violations
from _packings import prepared


def _recorded_run(packing, cycles=1):
    """Run, recording every LCP (q, M, start, result) and every Resolution."""
    lcps, resolutions = [], []
    real_lcp, real_resolve = consistency.solve_lcp, consistency.resolve

    def lcp(q, M, start=None, **kw):
        res = real_lcp(q, M, start, **kw)
        lcps.append((q, M, start, kw, res))
        return res

    def resolve(*args, **kw):
        res = real_resolve(*args, **kw)
        resolutions.append(res)
        return res

    mp = pytest.MonkeyPatch()
    mp.setattr(consistency, "solve_lcp", lcp)
    mp.setattr("pwl.path.solver.resolve", resolve)
    try:
        model = build_model(packing)
        C = dense_c(model)
        proto = sine(0.2 * packing.pressure, cycles)
        bad, states = [], {}

        def check(state):
            states[state.n_events] = state
            if not state.finished:
                v = violations(model, state, proto.direction(state.segment), C)
                if v:
                    bad.append((state.n_events, v))

        result = run(packing, proto, progress=check)
    finally:
        mp.undo()
    return result, lcps, resolutions, bad, states


@pytest.fixture(scope="module")
def seed5():
    return _recorded_run(prepared(50, seed=5), cycles=2)


@pytest.fixture(scope="module")
def seed25_7():
    return _recorded_run(prepared(25, seed=7), cycles=2)


def test_case1_single_flips_cycle_but_a_consistent_set_exists(seed5):
    result, lcps, _, bad, _ = seed5
    assert bad == []
    cycling = []
    for q, M, start, kw, res in lcps:
        piv = _principal_pivoting(q, M, start, kw["tol"], kw["max_pivots"])
        if piv.z is None and "cycle" in piv.reason:
            cycling.append((piv, res, q, M))
    assert cycling, "expected an event where one-at-a-time flipping cycles"
    for piv, res, q, M in cycling:
        # the same contact flips back and forth ...
        assert len(piv.history) > len(set(piv.history))
        # ... while a consistent set exists and is found (by Lemke here)
        assert res.solved and is_solution(q, M, res.z, 1e-10)
        assert res.method in ("lemke", "enumeration")


def test_case2_contact_closes_sliding_with_the_sign_of_its_rate(seed5):
    result, _, _, bad, states = seed5
    assert bad == []
    rows = [r for r in result.events if r["kind"] == "close" and r["status"] == "slip"]
    assert rows, "expected a contact that closes already sliding"
    model = build_model(prepared(50, seed=5))
    for r in rows:
        a, state = r["contact"], states[r["event"] + 1]
        direction = model_direction(state)
        # closing sticking is not consistent (it would pull, or exceed the cone) ...
        stick = state.status.copy()
        stick[a] = Status.STICK
        vn, vt, ddt, _ = dense_rates(model, stick, state.sgn, direction)
        dfn, dft = -model.kn[a] * vn[a], -model.kt[a] * ddt[a]
        assert dfn < 0 or abs(dft) > model.mu[a] * dfn
        # ... it closes sliding: approaching, with a tangential rate above mu Kn/Kt times the
        # approach rate (Vs >= 0), and sgn Dt is the sign of that tangential rate
        vn, vt, _, _ = dense_rates(model, state.status, state.sgn, direction)
        tol = 1e-9 * np.abs(vn).mean()
        assert vn[a] <= tol
        assert abs(vt[a]) >= model.mu[a] * model.kn[a] / model.kt[a] * -vn[a] - tol
        assert r["sgn_dt"] == np.sign(vt[a]) == state.sgn[a]


def model_direction(state):
    """Loading direction of the paper's sine protocol on the state's segment."""
    return sine(1.0, 2).direction(state.segment)


def test_case3_all_sliding_disk_has_a_free_rotation(packing50):
    """H is singular (the disk's rotation is free) but the forces are determined.

    With every closed contact of a disk sliding, the rotation of that disk
    changes no force (Ft is slaved to Fn), so the rotation column of
    H = cKSc^T vanishes.  The slip-rate formulation on the all-stick H_e
    sees this as a singular capacitance and takes non-negative slip rates
    (NNLS).  A load in the range of H (here built as H w) must give force
    rates equal to those of w, whatever rotation is chosen.
    """
    p = packing50
    model = build_model(p)
    closed = p.dn < 0
    i, j = p.contacts_i, p.contacts_j
    for disk in range(p.n_disks):
        mine = closed & ((i == disk) | (j == disk))
        if not p.rattler[disk] and mine.sum() >= 3 and (j[mine] >= 0).all():
            break
    status = np.where(closed, Status.STICK, Status.OPEN)
    status[mine] = Status.SLIP
    sgn = np.where(np.arange(p.n_contacts) % 2 == 0, 1.0, -1.0)
    C = dense_c(model)
    KS = np.diag(stiffness_diagonal(model.kn, model.kt, model.mu)) @ \
        status_matrix(status, sgn, model.mu, model.kn, model.kt).toarray()
    H = C @ KS @ C.T
    rot = model.dofs.disk_dof[disk] + 2
    assert np.abs(H[:, rot]).max() == 0.0          # the rotation column of H vanishes
    w = np.random.default_rng(0).normal(size=model.dofs.n_dof)
    loaded = replace(model, gdot=H @ w)
    with pytest.warns(pwl.DegeneracyWarning, match="free rotation"):
        rates = RateSolver(loaded, status).rates(status, sgn, 1.0)
    scale = np.abs(loaded.gdot).max()
    assert np.abs(H @ rates.v - loaded.gdot).max() < 1e-8 * scale
    np.testing.assert_allclose(KS @ C.T @ rates.v, KS @ C.T @ w, atol=1e-8 * scale)


def test_case4_joint_normal_change_or_instability(seed25_7):
    """A 25-disk packing (seed 7) has both outcomes of case (4) within two cycles:
    events whose consistent statuses change several apex contacts together, and
    two instabilities, at -0.089 and -0.131 P0 on the second cycle, releasing
    7.3e-3 and 3.6e-3 of the initial elastic energy."""
    result, _, resolutions, bad, _ = seed25_7
    assert bad == []
    joint = [r for r in resolutions if r.solved and r.flips >= 2]
    assert joint, "expected an event solved only by changing several apex contacts together"
    for r in joint:
        if r.method.startswith("mixed-"):
            # the mixed LCP decides every apex contact at once: its assignment is the one tried
            assert r.assignments == 1
        else:
            # the natural guess and every single flip of the enumerated apex contacts
            # (those not on a disk that stays a rattler) were tried first and failed
            assert r.assignments > 1 + r.apex.size - r.n_local
    # ... and an event where no joint set exists either: a genuine instability
    assert any(not r.solved for r in resolutions)
    s = result.summary
    assert s["instabilities"] >= 1 and s["finished"] and not s["failure"]
    assert 0.0 < s["costs"]["relaxation_seconds"] <= s["costs"]["seconds_status_update"]
    rows = [r for r in result.events if r["kind"] == "instability"]
    assert all(r["released"] >= 0 for r in rows)
    assert abs(s["energy_balance_error"]) < 1e-9 and s["max_residual"] < 1e-9


@pytest.mark.slow
def test_400_disk_seed5_passes_its_instabilities():
    """400 disks, seed 5: on the first loading no consistent status set exists
    (2^17 friction sets enumerated), and the relaxation's Coulomb fixed point
    only settles with damped steps; the run must go on through it and verify."""
    import tempfile

    from pwl.analysis.verify import verify_run
    p = prepared(400, seed=5)
    with tempfile.TemporaryDirectory() as d:
        result = run(p, sine(0.2 * p.pressure, 2), outdir=d)
        assert not result.summary["failure"], result.summary["failure"]
        assert result.summary["instabilities"] >= 1
        report = verify_run(d)
        assert report.ok, report.first_failure


def test_a_disk_unloaded_onto_two_contacts_outside_the_cones_is_carried(seed25_7):
    """25 disks, seed 7: at -0.153 P0 disk 21 loses its load onto two
    frictional contacts whose chord leaves a friction cone, a rattler from
    then on (pwl.system.contacts).  The event is solved, not an instability: one of
    the two contacts opens with the rattler held still, but the rattler,
    carried by the other, runs into it (consistency._run_into).  Checked by
    a dense route: the held-still rates of Eq. 17 (tests/_dense.py), and the
    rattler's translation that keeps both gaps shut, by numpy.linalg.solve on
    the two normals' rows; with it no open contact of the disk closes."""
    from pwl.system.contacts import find_rattlers_fast
    result, _, _, _, states = seed25_7
    p = prepared(25, seed=7)
    m = build_model(p)
    i, j = p.contacts_i, p.contacts_j
    proto = sine(0.2 * p.pressure, 2)
    for n in sorted(states):
        s = states[n]
        closed = s.status != Status.OPEN
        chord = m.structure(closed)[2] & ~find_rattlers_fast(p.n_disks, i, j, closed, m.frictional)
        if chord.any() and not s.finished:
            break
    else:
        raise AssertionError("no disk made a rattler by the chord rule")
    (d,) = np.flatnonzero(chord)
    mine = (i == d) | (j == d)
    two = np.flatnonzero(mine & closed)
    assert two.size == 2 and m.frictional[two].all()
    # the event that made it one was solved: no instability up to it
    assert not [e for e in result.events if e["kind"] == "instability" and e["event"] <= n]
    vn, _, _, _ = dense_rates(m, s.status, s.sgn, proto.direction(s.segment))
    assert (vn[two] > 0).any()  # held still, one of them would open
    t = m.dofs.disk_dof[d] + np.arange(2)
    rows = m.cnT[two][:, t].toarray()
    w = np.linalg.solve(rows, -vn[two])
    moved = vn + m.cnT[:, t] @ w
    np.testing.assert_allclose(moved[two], 0.0, atol=1e-12 * np.abs(vn).max())
    gap = m.kn * (m.dn0 + m.cnT @ s.u) <= 1e-9 * m.force_scale
    touching_open = np.flatnonzero(mine & ~closed & gap)
    assert (moved[touching_open] >= -1e-12 * np.abs(vn).max()).all()
