"""pwl.path.events: candidate roots by hand, and the first event of a packing
checked against the forces recomputed at its load."""
import numpy as np
import pytest

from pwl.path.events import KINDS, CandidateSteps, Forces, _roots, candidate_steps, forces, next_event
from pwl.path.rates import RateSolver
from pwl.system.contacts import OPEN, STICK
from pwl.system.model import build_model
from pwl.tolerances import DEFAULT

from _packings import prepared


def test_roots_by_hand():
    # 2 - tau: root 2; a rate above -floor does not count; a value already
    # (round-off) below zero and decreasing: root 0; not allowed; increasing.
    value = np.array([2.0, 2.0, -1e-3, 2.0, 2.0])
    rate = np.array([-1.0, -1e-4, -4.0, -2.0, 1.0])
    allowed = np.array([True, True, True, False, True])
    out = _roots(value, rate, np.array(1e-3), allowed)
    np.testing.assert_array_equal(out, [2.0, np.inf, 0.0, np.inf, np.inf])


def test_roots_broadcast_one_floor_per_row():
    value = np.array([[1.0, 1.0], [1.0, 1.0]])
    rate = np.array([[-0.5, -0.5], [-0.5, -0.5]])
    floor = np.array([[0.1], [1.0]])  # the second row's rates are too slow
    out = _roots(value, rate, floor, np.ones((2, 2), bool))
    np.testing.assert_array_equal(out, [[2.0, 2.0], [np.inf, np.inf]])


def test_next_event_takes_ties_and_the_turning_point():
    steps = {"slip_plus": np.array([3.0, 1.0, np.inf]), "slip_minus": np.array([np.inf, 5.0, 1.0 + 1e-15]),
             "open": np.array([np.inf] * 3), "close": np.array([])}
    ev = next_event(steps, 10.0, DEFAULT, pressure=1.0)
    assert ev.step == 1.0 and not ev.turning
    assert ev.triggers == ((1, "slip_plus"), (2, "slip_minus"))
    capped = next_event(steps, 0.5, DEFAULT, pressure=1.0)
    assert capped.step == 0.5 and capped.turning and capped.triggers == ()


@pytest.mark.parametrize("seed", range(4))
def test_the_table_search_gives_the_kind_by_kind_event(seed):
    """next_event searches a CandidateSteps as one (4, M) table; a plain dict of
    the same rows takes the kind-by-kind loop.  Both give the same step, the
    same triggers in the same order (kinds in KINDS order, contacts ascending)
    and the same turning flag, with ties inside event_tie, exact duplicates,
    zeros, infinities, and the turning point before, at and after the first root."""
    rng = np.random.default_rng(seed)
    m = 60
    table = rng.choice([0.0, 0.3, 0.3 + 1e-14, 0.5, 1.0, np.inf], size=(4, m), p=[0.02, 0.05, 0.05, 0.1, 0.1, 0.68])
    table[rng.integers(4), rng.integers(m)] = 0.3  # at least one tie group
    steps = CandidateSteps(zip(KINDS, table))
    steps.table = table
    for remaining in (0.1, 0.3, 0.3 + 5e-15, 2.0):
        fast = next_event(steps, remaining, DEFAULT, pressure=1.0)
        slow = next_event(dict(zip(KINDS, table.copy())), remaining, DEFAULT, pressure=1.0)
        assert fast == slow
        assert isinstance(fast.triggers[0][0] if fast.triggers else 0, int)
    assert len(next_event(steps, 2.0, DEFAULT, pressure=1.0).triggers) >= 2


def test_candidate_steps_rows_are_the_table(packing50):
    model = build_model(packing50)
    status = np.where(model.dn0 < 0, STICK, OPEN).astype(np.int8)
    rates = RateSolver(model, status).rates(status, np.ones(model.n_contacts), 1.0)
    f = forces(model, np.zeros(model.dofs.n_dof), model.dt0, status, rates)
    steps = candidate_steps(model, f, status, rates, DEFAULT)
    assert list(steps) == list(KINDS) and steps.table.shape == (4, model.n_contacts)
    for k, kind in enumerate(KINDS):
        assert np.shares_memory(steps[kind], steps.table) and np.array_equal(steps[kind], steps.table[k])


def _first_piece(packing, direction):
    model = build_model(packing)
    status = np.where(model.dn0 < 0, STICK, OPEN).astype(np.int8)
    sgn = np.where(model.dt0 < 0, -1.0, 1.0)
    rates = RateSolver(model, status).rates(status, sgn, direction)
    u0, dt0 = np.zeros(model.dofs.n_dof), model.dt0.copy()
    f0 = forces(model, u0, dt0, status, rates)
    return model, status, rates, u0, dt0, f0


def _functions(model, f, status):
    """The four governing functions of each contact, where they govern (else +inf)."""
    stick = (status == STICK) & model.frictional
    closed = status != OPEN
    inf = np.full(f.fn.shape, np.inf)
    return {"slip_plus": np.where(stick, model.mu * f.fn + f.ft, inf),
            "slip_minus": np.where(stick, model.mu * f.fn - f.ft, inf),
            "open": np.where(closed, f.fn, inf),
            "close": np.where(~closed, f.dn, inf)}


def _scales(model, status, f0):
    fscale = np.abs(f0.fn[status != OPEN]).mean()
    return {"slip_plus": fscale, "slip_minus": fscale, "open": fscale,
            "close": np.abs(model.dn0[status != OPEN]).mean()}


# The independent route of both tests: the state moved to a step's load, its
# forces recomputed from u and Dt (Eq. 3), not from the linear functions.
# Loading and unloading of two packings: between them every kind has roots.
CASES = [(n, seed, d) for n, seed in ((30, 3), (50, 1)) for d in (1.0, -1.0)]
CRIT = DEFAULT.critical  # a contact within it of its threshold (times the scale) is critical


@pytest.mark.parametrize("n, seed, direction", CASES)
def test_every_candidate_step_zeroes_its_function(n, seed, direction):
    model, status, rates, u0, dt0, f0 = _first_piece(prepared(n, seed=seed), direction)
    steps = candidate_steps(model, f0, status, rates, DEFAULT)
    scale, checked = _scales(model, status, f0), 0
    for kind in KINDS:
        for a in np.flatnonzero(np.isfinite(steps[kind])):
            t = steps[kind][a]
            f = forces(model, u0 + t * rates.v, dt0 + t * rates.ddt, status, rates)
            value = _functions(model, f, status)[kind][a]
            assert abs(value) <= CRIT * scale[kind], (kind, a, t, value)
            checked += 1
    assert checked > 0


def test_every_kind_has_a_root_in_the_cases():
    kinds = set()
    for n, seed, direction in CASES:
        model, status, rates, _, _, f0 = _first_piece(prepared(n, seed=seed), direction)
        steps = candidate_steps(model, f0, status, rates, DEFAULT)
        kinds |= {k for k in KINDS if np.isfinite(steps[k]).any()}
    assert kinds == set(KINDS)


@pytest.mark.parametrize("n, seed, direction", CASES)
def test_the_first_event_zeroes_its_trigger_and_nothing_has_crossed(n, seed, direction):
    model, status, rates, u0, dt0, f0 = _first_piece(prepared(n, seed=seed), direction)
    ev = next_event(candidate_steps(model, f0, status, rates, DEFAULT), np.inf, DEFAULT, model.pressure)
    assert 0 < ev.step < np.inf and ev.triggers
    f1 = forces(model, u0 + ev.step * rates.v, dt0 + ev.step * rates.ddt, status, rates)
    at, scale = _functions(model, f1, status), _scales(model, status, f0)
    for a, kind in ev.triggers:
        assert abs(at[kind][a]) <= CRIT * scale[kind], (a, kind, at[kind][a])
    for kind in KINDS:
        assert at[kind].min() >= -CRIT * scale[kind], kind
    # and the trigger was positive before: the event is a crossing, not a start
    before = _functions(model, f0, status)
    assert all(before[kind][a] > CRIT * scale[kind] for a, kind in ev.triggers)


def test_forces_like_another_state_of_the_piece_equal_fresh_forces(packing50):
    """forces(..., like=f0) takes f0's rates: for a second state of the same
    piece (same statuses and rates) every field equals the fresh computation."""
    model = build_model(packing50)
    status = np.where(model.dn0 < 0, STICK, OPEN).astype(np.int8)
    rates = RateSolver(model, status).rates(status, np.ones(model.n_contacts), 1.0)
    u0 = np.zeros(model.dofs.n_dof)
    f0 = forces(model, u0, model.dt0, status, rates)
    u1, dt1 = u0 + 1e-3 * rates.v, model.dt0 + 1e-3 * rates.ddt
    fresh, like = forces(model, u1, dt1, status, rates), forces(model, u1, dt1, status, rates, like=f0)
    for name in ("dn", "fn", "ft", "dfn", "dft"):
        assert np.array_equal(getattr(like, name), getattr(fresh, name))
    assert not np.array_equal(fresh.fn, f0.fn)  # (the state part is the second state's)


def _at_zero(f, a, model, fn=None, rate_minus=None, dfn=None):
    """``f`` with contact ``a`` on its cone (Fs- = 0, d Fs- = ``rate_minus``) or at zero normal
    force (Fn = Ft = 0, dFn = ``dfn``)."""
    fn_, ft, dfn_, dft = f.fn.copy(), f.ft.copy(), f.dfn.copy(), f.dft.copy()
    if rate_minus is not None:
        ft[a] = model.mu[a] * f.fn[a]
        dft[a] = model.mu[a] * f.dfn[a] - rate_minus
    if dfn is not None:
        fn_[a], ft[a], dfn_[a] = 0.0, 0.0, dfn
    return Forces(dn=f.dn, fn=fn_, ft=ft, dfn=dfn_, dft=dft)


def _band(model, f, status, a):
    """The status problem's acceptance in force units for contact ``a`` at zero (the module doc
    of pwl.path.events): ``rate * (Kt, Kn) * max(1, q_max)``, q_max the largest friction-margin
    rate over Kt and normal force rate over Kn of the closed contacts, computed here from the
    forces by their definitions (Fs+- = mu Fn +- Ft)."""
    closed = status != OPEN
    fr = closed & model.frictional
    q = [1.0]
    for c in np.flatnonzero(closed):
        q.append(abs(f.dfn[c]) / model.kn[c])
        if fr[c]:
            q += [abs(model.mu[c] * f.dfn[c] + s * f.dft[c]) / model.kt[c] for s in (1.0, -1.0)]
    return DEFAULT.rate * model.kt[a] * max(q), DEFAULT.rate * model.kn[a] * max(q)


def _fastest_sticking(model, status, f0):
    cand = np.flatnonzero((status == STICK) & model.frictional & (f0.fn > 0))
    return int(cand[np.argmax(np.abs(f0.dfn[cand]))])  # the fastest normal force: the widest band


def test_a_contact_kept_sticking_on_its_cone_is_not_triggered_again_at_once():
    # The status problem accepts a margin rate w >= -rate * max(1, max|q|) with
    # q the margin rates over Kt (and Kn) of the critical contacts (pwl.linalg.lcp);
    # a contact it kept sticking at zero margin with a rate inside that band must
    # not give a root at step 0, and one outside it must.
    model, status, rates, _, _, f0 = _first_piece(prepared(30, seed=3), 1.0)
    a = _fastest_sticking(model, status, f0)
    band, _ = _band(model, _at_zero(f0, a, model, rate_minus=0.0), status, a)
    fscale = DEFAULT.rate * np.abs(f0.dfn[status != OPEN]).mean()
    assert band > 2 * fscale  # a rate between them: the piece's own rate scale takes it as a root
    inside = candidate_steps(model, _at_zero(f0, a, model, rate_minus=-0.5 * (band + fscale)), status, rates, DEFAULT)
    assert inside["slip_minus"][a] == np.inf
    outside = candidate_steps(model, _at_zero(f0, a, model, rate_minus=-2.0 * band), status, rates, DEFAULT)
    assert outside["slip_minus"][a] == 0.0


def test_a_contact_kept_closed_at_zero_force_is_not_opened_again_at_once():
    # The same for the normal force of a closed contact a at Fn = 0 (an apex
    # contact the status problem kept closed).
    model, status, rates, _, _, f0 = _first_piece(prepared(30, seed=3), 1.0)
    a = _fastest_sticking(model, status, f0)
    _, band = _band(model, _at_zero(f0, a, model, dfn=0.0), status, a)
    fscale = DEFAULT.rate * np.abs(f0.dfn[status != OPEN]).mean()
    assert band > 2 * fscale
    for dfn, root in ((-0.5 * (band + fscale), np.inf), (-2.0 * band, 0.0)):
        f = _at_zero(f0, a, model, dfn=dfn)
        assert candidate_steps(model, f, status, rates, DEFAULT)["open"][a] == root, dfn
