"""The event's mixed LCP (pwl.path.mixed) against independent routes.

The releases and slips of the mixed LCP are checked against the dense
Eq. 17 route of tests/_dense.py, which knows nothing of release variables:
an apex contact released in the normal direction with its tangential spring
slipping freely (``w_n = w_+ = 0``) must move the packing exactly as the
same contact *open*; a contact slipping on one branch (``w_s = 0``) exactly
as that contact *sliding*, with the status matrix S of Eq. 15.  The
friction-only part must be the friction LCP of pwl.path.rates, a second
implementation of the same formula.
"""
import numpy as np
import pytest

from pwl.path import mixed
from pwl.path.rates import RateSolver
from pwl.system.contacts import Status
from pwl.system.model import build_model

from _dense import dense_rates


@pytest.fixture(scope="module")
def setup(packing50):
    """The model, its all-closed statuses and two interior contacts of one well-held disk."""
    p = packing50
    model = build_model(p)
    status = np.where(p.dn < 0, Status.STICK, Status.OPEN).astype(np.int8)
    closed = status != Status.OPEN
    i, j = p.contacts_i, p.contacts_j
    for disk in range(p.n_disks):
        mine = np.flatnonzero(closed & ((i == disk) | (j == disk)))
        if not p.rattler[disk] and mine.size >= 4 and (j[mine] >= 0).all():
            break
    return model, status, mine[:2]


def _scale(v):
    return np.abs(v).max()


def test_friction_part_is_the_friction_lcp(setup):
    model, status, _ = setup
    fric = np.flatnonzero(status != Status.OPEN)[:6]
    branch = np.array([1.0, -1.0, 1.0, 1.0, -1.0, -1.0])
    rs = RateSolver(model, status)
    for direction in (1.0, -1.0):
        lcp = mixed.build(model, rs, fric, branch, np.zeros(0, dtype=int), direction)
        q, M = rs.lcp_data(fric, branch, direction)
        np.testing.assert_allclose(lcp.q, q, rtol=0, atol=1e-12 * _scale(q))
        np.testing.assert_allclose(lcp.M, M, rtol=0, atol=1e-12 * _scale(M))


def test_released_apex_contact_moves_as_the_open_contact(setup):
    """``lam`` and the net slip that make ``dFn = dFt = 0``: the velocities of the contact opened."""
    model, status, (a, _) = setup
    rs = RateSolver(model, status)
    lcp = mixed.build(model, rs, np.zeros(0, dtype=int), np.zeros(0), np.array([a]), 1.0)
    assert lcp.kind.tolist() == [mixed.NORMAL, 1, -1]
    # w_n = 0 and w_+ = 0 with lam and xi+ (xi- = 0): the net slip may come out of either sign
    x2 = np.linalg.solve(lcp.M[:2, :2], -lcp.q[:2])
    x = np.array([x2[0], max(x2[1], 0.0), max(-x2[1], 0.0)])
    w = lcp.q + lcp.M @ x
    assert np.abs(w).max() <= 1e-10 * _scale(lcp.q)       # both slip margins vanish: dFt = 0 too
    opened = status.copy()
    opened[a] = Status.OPEN
    _, _, _, v_open = dense_rates(model, opened, np.ones(model.n_contacts), 1.0)
    np.testing.assert_allclose(lcp.velocities(x), v_open, rtol=0, atol=1e-9 * _scale(v_open))


@pytest.mark.parametrize("branch", [1.0, -1.0])
def test_one_slipping_branch_moves_as_the_sliding_contact(setup, branch):
    model, status, (_, b) = setup
    rs = RateSolver(model, status)
    lcp = mixed.build(model, rs, np.array([b]), np.array([branch]), np.zeros(0, dtype=int), -1.0)
    xi = -lcp.q[0] / lcp.M[0, 0]
    sliding = status.copy()
    sliding[b] = Status.SLIP
    sgn = np.full(model.n_contacts, branch)
    _, _, _, v_slip = dense_rates(model, sliding, sgn, -1.0)
    np.testing.assert_allclose(lcp.velocities(np.array([xi])), v_slip, rtol=0, atol=1e-9 * _scale(v_slip))


def test_apex_block_shares_one_tangential_spring(setup):
    """Both branches slipping equally change nothing; a release moves both slip margins by mu Kn / Kt."""
    model, status, (a, _) = setup
    rs = RateSolver(model, status)
    lcp = mixed.build(model, rs, np.zeros(0, dtype=int), np.zeros(0), np.array([a]), 1.0)
    np.testing.assert_allclose(lcp.M @ np.array([0.0, 1.0, 1.0]), 0.0, atol=1e-12)
    np.testing.assert_allclose(lcp.velocities(np.array([0.0, 1.0, 1.0])), lcp.velocities(np.zeros(3)),
                               atol=1e-12 * _scale(lcp.ve))
    ratio = model.mu[a] * model.kn[a] / model.kt[a]
    direct = lcp.M + _p(model, lcp) @ lcp.Z      # D = M + P^T H_e^-1 Q, P from the definitions
    np.testing.assert_allclose(direct, [[1.0, 0.0, 0.0], [ratio, 1.0, -1.0], [ratio, -1.0, 1.0]], atol=1e-12)


def _p(model, lcp):
    """Rows ``P`` (k, n_dof) of the mixed LCP, from the definitions of the module doc."""
    cn, ct = model.cn.toarray().T[lcp.contact], model.ct.toarray().T[lcp.contact]
    c = lcp.contact
    ratio = model.mu[c] * model.kn[c] / model.kt[c]
    normal = lcp.kind == mixed.NORMAL
    return np.where(normal[:, None], cn, ratio[:, None] * cn + lcp.kind[:, None] * ct)


def test_statuses_read_off_a_solution():
    lcp = mixed.MixedLCP(contact=np.array([4, 7, 7, 7, 9, 9, 9]), kind=np.array([-1, 0, 1, -1, 0, 1, -1]),
                         q=np.zeros(7), M=np.eye(7), Z=np.zeros((1, 7)), ve=np.zeros(1), direction=1.0)
    # contact 4 slides on -1; 7 slides on + while closed; 9 is released (its slips are free)
    contacts, opened, slip = mixed.statuses(lcp, np.array([2.0, 0.0, 3.0, 0.0, 1.0, 5.0, 4.0]), 1e-12)
    assert contacts.tolist() == [4, 7, 9]
    assert opened.tolist() == [False, False, True]
    assert slip.tolist() == [-1.0, 1.0, 0.0]
    # both branches of a closed contact slipping at dFn = dFt = 0: it grazes, i.e. opens
    _, opened, slip = mixed.statuses(lcp, np.array([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]), 1e-12)
    assert opened.tolist() == [False, True, False] and slip.tolist() == [0.0, 0.0, 0.0]
