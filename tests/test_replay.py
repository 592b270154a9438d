"""High-precision replay of the float64 event path (pwl.validation.replay).

The float64 run's statuses are replayed at 50 digits (mpmath, dense H =
c K S c^T); the event sequence must be the same (every logged crossing is
the earliest high-precision root, up to ties), the event loads must agree
to 1e-10 relative, and the chosen statuses must be consistent in high
precision.
"""
import numpy as np
import pytest

from pwl.io import packing_from_dict
from pwl.system.model import build_model
from pwl.system.protocol import turning_points
from pwl.validation.replay import ReplayError, float_run, replay, states_from_events

from _packings import prepared

LOAD_TOL = 1e-10


def _check(report, n_min=1):
    assert len(report.checks) >= n_min
    assert not report.trigger_mismatches, report.trigger_mismatches[:3]
    assert report.max_rel_load <= LOAD_TOL, report.summary()
    assert report.max_range_load <= LOAD_TOL, report.summary()
    assert report.min_consistency >= -1e-9, report.summary()
    assert report.min_admissibility >= -1e-9, report.summary()
    assert report.max_gamma_diff <= 1e-12, report.summary()
    assert report.ok()


def disk_between_walls():
    """One disk pressed equally by the four walls, with a self-balanced tangential prestress.

    delta = 2^-8, Kn = 1, Kt = 1/2, mu_wall = 1/2, P0 = delta / 2 (so each wall
    carries P0 L): every number is exact in binary.  The tangential forces
    (tau = 2^-11 on each contact, a shear couple) balance by construction.
    The top contact's normal force is Lx0 (P0 + dsig) and its tangential force
    stays tau, so it slides (Fs- = 0) at exactly dsig = P0 (tau / (mu delta) - 1)
    = -0.75 P0.
    """
    d, tau, kt = 2.0 ** -8, 2.0 ** -11, 0.5
    return packing_from_dict({
        "format": "pwl.packing", "version": 1, "pressure": d / 2,
        "box": {"x_left": 0.0, "x_right": 2.0, "y_bottom": 0.0, "y_top": 2.0},
        "material": {"kn": 1.0, "kt": kt, "mu": 0.5, "mu_wall": 0.5},
        "disks": [{"x": 1.0, "y": 1.0, "r": 1.0 + d}],
        "contacts": [{"i": 0, "j": "left", "dn": -d, "dt": tau / kt},
                     {"i": 0, "j": "right", "dn": -d, "dt": tau / kt},
                     {"i": 0, "j": "bottom", "dn": -d, "dt": -tau / kt},
                     {"i": 0, "j": "top", "dn": -d, "dt": -tau / kt}]})


def triangle():
    """Two disks on the bottom wall, one on top of them, between the four walls.

    Normal forces chosen for equilibrium: top T = Lx0 P0, the two inclined
    contacts T / sqrt(3), bottom T / 2 each, side walls P0 Ly0 and the
    bottom pair P0 Ly0 - T / (2 sqrt 3); no tangential force.
    """
    P0, s3 = 1e-3, np.sqrt(3.0)
    T = 4 * P0
    F, L, N = T / s3, P0 * (2 + s3), T / 2
    G = L - F / 2
    return packing_from_dict({
        "format": "pwl.packing", "version": 1, "pressure": P0,
        "box": {"x_left": 0.0, "x_right": 4.0, "y_bottom": 0.0, "y_top": 2.0 + s3},
        "material": {"kn": 1.0, "kt": 0.5, "mu": 0.5, "mu_wall": 0.5},
        "disks": [{"x": 1.0, "y": 1.0, "r": 1.0}, {"x": 3.0, "y": 1.0, "r": 1.0},
                  {"x": 2.0, "y": 1.0 + s3, "r": 1.0}],
        "contacts": [{"i": 0, "j": "left", "dn": -L, "dt": 0.0}, {"i": 1, "j": "right", "dn": -L, "dt": 0.0},
                     {"i": 0, "j": "bottom", "dn": -N, "dt": 0.0}, {"i": 1, "j": "bottom", "dn": -N, "dt": 0.0},
                     {"i": 0, "j": 1, "dn": -G, "dt": 0.0}, {"i": 0, "j": 2, "dn": -F, "dt": 0.0},
                     {"i": 1, "j": 2, "dn": -F, "dt": 0.0}, {"i": 2, "j": "top", "dn": -T, "dt": 0.0}]})


@pytest.mark.parametrize("build", [disk_between_walls, triangle])
def test_hand_built_in_equilibrium(build):
    p = build()
    m = build_model(p)
    r = m.contact_force(m.dn0, m.dt0, m.dn0 < 0) - m.external_force(0.0)
    assert np.abs(r).max() <= 1e-15 * m.force_scale


def test_disk_between_walls_exact_slip_load():
    p = disk_between_walls()
    pr = turning_points([0.0, -0.9 * p.pressure, 0.2 * p.pressure])
    result, states = float_run(p, pr)
    rep = replay(p, pr, result.events, states=states)
    _check(rep, 3)
    slip = [c for c in rep.checks if c.logged == ((3, "slip_minus"),)]
    assert len(slip) == 1
    assert slip[0].load_mp == -0.75 * p.pressure  # the analytic load, exact in binary
    assert abs(slip[0].load_float / p.pressure + 0.75) <= 1e-14


def test_triangle_two_wall_slips():
    p = triangle()
    pr = turning_points([0.0, 0.9 * p.pressure, -0.9 * p.pressure, 0.0])
    result, states = float_run(p, pr)
    kinds = [e["kind"] for e in result.events]
    assert kinds.count("stick_to_slip") == 2 and kinds.count("slip_to_stick") == 2
    rep = replay(p, pr, result.events, states=states)
    _check(rep, 5)
    assert {c.logged for c in rep.checks} >= {((3, "slip_minus"),), ((2, "slip_plus"),)}


@pytest.fixture(scope="module")
def rich():
    """10 disks, seed 2: openings, closures and several slips in one cycle."""
    p = prepared(10, seed=2)
    pr = turning_points([0.0, 0.25 * p.pressure, -0.25 * p.pressure, 0.0])
    return (p, pr) + float_run(p, pr)


def test_prepared_rich_packing(rich):
    p, pr, result, states = rich
    kinds = {e["kind"] for e in result.events}
    assert {"open", "close", "stick_to_slip", "slip_to_stick"} <= kinds
    rep = replay(p, pr, result.events, states=states)
    _check(rep, 10)


@pytest.mark.parametrize("n,seed", [(6, 1), (8, 1), pytest.param(10, 3, marks=pytest.mark.slow),
                                    pytest.param(10, 1, marks=pytest.mark.slow)])
def test_prepared_packings(n, seed):
    p = prepared(n, seed=seed)
    pr = turning_points([0.0, 0.25 * p.pressure, -0.25 * p.pressure, 0.0])
    result, states = float_run(p, pr)
    rep = replay(p, pr, result.events, states=states)
    _check(rep, 3)


def test_states_rebuilt_from_events_match(rich):
    p, pr, result, states = rich
    rebuilt = states_from_events(p, pr, result.events)
    assert len(rebuilt) == len(states)
    for a, b in zip(states, rebuilt):
        assert np.array_equal(a.status, b.status) and a.dsig == b.dsig
    _check(replay(p, pr, result.events), 10)


def test_higher_precision_changes_nothing():
    p = disk_between_walls()
    pr = turning_points([0.0, -0.9 * p.pressure, 0.0])
    result, states = float_run(p, pr)
    a = replay(p, pr, result.events, states=states, dps=30)
    b = replay(p, pr, result.events, states=states, dps=60)
    assert [c.load_mp for c in a.checks] == [c.load_mp for c in b.checks]


def test_refuses_large_and_failed_runs(monkeypatch):
    import pwl.validation.replay
    p = disk_between_walls()
    monkeypatch.setattr(pwl.validation.replay, "MAX_DISKS", 0)
    with pytest.raises(ReplayError, match="disks"):
        replay(p, turning_points([0.0, 1e-4]), [])
    monkeypatch.undo()
    with pytest.raises(ReplayError, match="failure"):
        replay(p, turning_points([0.0, 1e-4]), [{"kind": "failure", "event": 0}])


def test_detects_a_wrong_event_load():
    p = triangle()
    pr = turning_points([0.0, 0.9 * p.pressure, -0.9 * p.pressure, 0.0])
    result, states = float_run(p, pr)
    k = next(i for i, s in enumerate(states) if not s.finished and s.n_events == 2)
    s = states[k]
    states = list(states)
    states[k] = type(s)(**{**s.__dict__, "dsig": s.dsig * (1 + 1e-8)})
    rep = replay(p, pr, result.events, states=states)
    assert rep.max_rel_load > 1e-9 and not rep.ok()


def test_the_high_precision_carry_agrees_with_the_float_carry(packing50, rattler_tree):
    """A cluster of three rattlers carried by two routes: float least squares
    (pwl.path.rates.carry) and the 50-digit minimum-norm solve of the replay."""
    import mpmath

    from pwl.path.rates import carry
    from pwl.validation.replay import _Mp

    closed, rattler, tree = rattler_tree
    model = build_model(packing50)
    carried = closed & ~model.structure(closed)[0]
    v = np.random.default_rng(3).standard_normal(model.dofs.n_dof)
    with mpmath.workdps(50):
        exact = _Mp(model)._carry([mpmath.mpf(float(x)) for x in v], carried, rattler)
        exact = np.array([float(x) for x in exact])
    assert not np.array_equal(exact, v)
    assert np.abs(carry(model, rattler, v, carried) - exact).max() <= 1e-13 * np.abs(v).max()
