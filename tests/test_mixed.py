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


def _solvable_by_lp(q, M, rel=1e-9):
    """Whether ``w = q + M z`` has a solution, by one linear feasibility problem per support.

    Every solution has a support ``B`` (``z_N = 0``) with ``w_B = 0``: so the
    LCP is solvable iff for some ``B`` the polyhedron ``z_B >= 0, M_BB z_B =
    -q_B, q_N + M_NB z_B >= 0`` is not empty, which a linear program decides
    whether or not ``M_BB`` is singular (principal pivoting and enumeration
    of bases assume it is not).  ``rel`` loosens every constraint by that
    times the data's size, so a "no" is robust.
    """
    from itertools import product

    from scipy.optimize import linprog
    k = q.size
    slack = rel * max(1.0, np.abs(q).max(), np.abs(M).max())
    for bits in product([False, True], repeat=k):
        B = np.array(bits)
        if not B.any():
            if (q >= -slack).all():
                return True
            continue
        MB, MN = M[np.ix_(B, B)], M[np.ix_(~B, B)]
        A_ub = np.vstack([MB, -MB, -MN])
        b_ub = np.concatenate([-q[B] + slack, q[B] + slack, q[~B] + slack])
        if linprog(np.zeros(B.sum()), A_ub=A_ub, b_ub=b_ub, bounds=(0, None), method="highs").status == 0:
            return True
    return False


def test_the_lp_route_finds_a_solution_where_one_exists():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4))
    M = A @ A.T + np.eye(4)                       # positive definite: a unique solution for every q
    assert _solvable_by_lp(rng.normal(size=4), M)
    assert not _solvable_by_lp(np.array([-1.0, 1.0]), np.array([[-1.0, 0.0], [0.0, 1.0]]))  # w_0 = -1 - z_0


def _dense_mixed(model, effective, lcp):
    """``(q, M)`` of a mixed LCP from the dense all-stick ``H_e`` of Eq. 17 (tests/_dense.py)."""
    from pwl.system.matrices import status_matrix, stiffness_diagonal

    from _dense import dense_c
    C = dense_c(model)
    status = np.where(effective, Status.STICK, Status.OPEN)
    _, pins, _ = model.structure(effective)
    S = status_matrix(status, np.ones(model.n_contacts), model.mu, model.kn, model.kt).toarray()
    H = C @ np.diag(stiffness_diagonal(model.kn, model.kt, model.mu)) @ S @ C.T
    H[pins, pins] += model.pin_stiffness
    c, normal = lcp.contact, lcp.kind == mixed.NORMAL
    cn, ct = model.cn.toarray()[:, c], model.ct.toarray()[:, c]
    Q = np.where(normal, model.kn[c] * cn, lcp.kind * model.kt[c] * ct)
    P = _p(model, lcp).T
    D = lcp.M + _p(model, lcp) @ lcp.Z                # the direct part, checked in its own test above
    return -lcp.direction * P.T @ np.linalg.solve(H, model.gdot), D - P.T @ np.linalg.solve(H, Q)


@pytest.mark.parametrize("case", ["25 disks, seed 7, A = 0.2 P0", "24 disks, mu = 0.0806, A = 0.4601 P0"])
def test_every_instability_is_proved_and_its_proof_checks_by_linear_programming(case, monkeypatch):
    """An ``instability`` row names the proof that its status problem has no solution; the mixed LCP of
    each, recomputed from the dense Eq. 17 stiffness, has none by one LP per support either."""
    import pwl.path.consistency as consistency
    from pwl.errors import SolverError
    from pwl.path.runner import run
    from pwl.system.protocol import sine

    from _packings import prepared
    if case.startswith("25"):
        packing, amplitude, cycles = prepared(25, seed=7), 0.2, 2.0
    else:
        packing, amplitude, cycles = prepared(24, seed=344918, mu=0.0806, kt=0.9949), 0.4601, 2.0
    model = build_model(packing)
    built, proved = [], []
    real_build, real_decide = mixed.build, consistency._decide_mixed

    def build(model_, rs, *args):
        lcp = real_build(model_, rs, *args)
        built.append((lcp, rs.effective.copy()))
        return lcp

    def decide(step):
        out = real_decide(step)
        if step.mixed is not None and step.mixed.certificate:
            proved.append(built[-1])
        return out

    monkeypatch.setattr(mixed, "build", build)
    monkeypatch.setattr(consistency, "_decide_mixed", decide)
    rows = []
    try:
        rows = run(packing, sine(amplitude * packing.pressure, cycles)).events
    except SolverError as exc:  # the 24-disk case: its relaxation ends inadmissible, and the run stops
        assert "not written" in str(exc)
    assert proved
    assert all(r["method"].startswith("mixed-") for r in rows if r["kind"] == "instability")
    for lcp, effective in proved:
        q, M = _dense_mixed(model, effective, lcp)
        np.testing.assert_allclose(lcp.q, q, rtol=0, atol=1e-9 * _scale(q))
        np.testing.assert_allclose(lcp.M, M, rtol=0, atol=1e-9 * _scale(M))
        assert not _solvable_by_lp(q, M)
