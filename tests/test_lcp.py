"""Tests of pwl.linalg.lcp: hand-solved cases, P-matrices against brute force,
cycling of a naive pivot rule, unsolvable problems and properties."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pwl.linalg import lcp
from pwl.linalg.lcp import all_solutions, is_solution, solve_lcp

# ----------------------------------------------------------------------------
# Independent helpers (no code shared with pwl.linalg.lcp)
# ----------------------------------------------------------------------------

def check_solution(q, M, z, atol=1e-8):
    """Plain feasibility/complementarity check with an absolute tolerance
    scaled by the data (independent of lcp.is_solution)."""
    q, M, z = (np.asarray(a, dtype=float) for a in (q, M, z))
    w = q + M @ z
    scale = max(1.0, np.abs(q).max(initial=0.0), np.abs(z).max(initial=0.0))
    return (np.all(z >= -atol * scale) and np.all(w >= -atol * scale)
            and np.all(np.minimum(np.abs(z), np.abs(w)) <= atol * scale))


def brute_force_bases(q, M, tol=1e-10):
    """Feasible bases by a plain loop over itertools.combinations.

    z_B is the least-squares solution of M_BB z_B = -q_B (the minimum-norm
    point when M_BB is singular), the documented convention of lcp.
    """
    k = len(q)
    found = []
    for m in range(k + 1):
        for B in itertools.combinations(range(k), m):
            z = np.zeros(k)
            if m:
                B_ = list(B)
                z[B_] = np.linalg.lstsq(M[np.ix_(B_, B_)], -q[B_],
                                        rcond=None)[0]
            if is_solution(q, M, z, tol):
                found.append(B)
    return found


def naive_most_violated(q, M, max_iter=100):
    """Simple principal pivoting flipping the *most* violated index.

    Returns "solved", "cycle" or "singular".
    """
    k = len(q)
    basis = np.zeros(k, dtype=bool)
    seen = set()
    for _ in range(max_iter):
        key = basis.tobytes()
        if key in seen:
            return "cycle"
        seen.add(key)
        B = np.flatnonzero(basis)
        z = np.zeros(k)
        if B.size:
            A = M[np.ix_(B, B)]
            if abs(np.linalg.det(A)) < 1e-12:
                return "singular"
            z[B] = np.linalg.solve(A, -q[B])
        w = q + M @ z
        v = np.where(basis, z, w)
        if v.min() >= -1e-12:
            return "solved"
        i = int(np.argmin(v))
        basis[i] = not basis[i]
    return "limit"


def basis_of(result):
    return tuple(int(i) for i in np.flatnonzero(result.basis))


# ----------------------------------------------------------------------------
# P-matrix generators
# ----------------------------------------------------------------------------

def spd(rng, k):
    """Symmetric positive definite: A A^T / k + 0.1 I."""
    A = rng.normal(size=(k, k))
    return A @ A.T / k + 0.1 * np.eye(k)


def pd_nonsymmetric(rng, k):
    """Positive definite (x^T M x > 0), not symmetric: SPD + skew part."""
    S = 3.0 * rng.normal(size=(k, k))
    return spd(rng, k) + S - S.T


def diag_dominant(rng, k):
    """Strictly row diagonally dominant with positive diagonal."""
    M = rng.normal(size=(k, k))
    np.fill_diagonal(M, 0.0)
    np.fill_diagonal(M, np.abs(M).sum(axis=1) + rng.uniform(0.1, 1.0, k))
    return M


# ----------------------------------------------------------------------------
# Hand-solved cases
# ----------------------------------------------------------------------------

def test_hand_2x2():
    # M = [[2, 1], [1, 2]] is SPD, so the solution is unique.
    # q = (-1, 2).  Try B = {0}: 2 z0 - 1 = 0 -> z0 = 1/2; then
    # w1 = 2 + 1 * (1/2) = 5/2 >= 0.  So z = (1/2, 0), w = (0, 5/2).
    # Least-index pivoting from B = {} flips index 0 (w0 = -1 < 0) once.
    q, M = [-1.0, 2.0], [[2.0, 1.0], [1.0, 2.0]]
    r = solve_lcp(q, M)
    assert r.solved and r.method == "pivoting"
    np.testing.assert_allclose(r.z, [0.5, 0.0], atol=1e-14)
    np.testing.assert_allclose(r.w, [0.0, 2.5], atol=1e-14)
    assert basis_of(r) == (0,) and r.history == (0,) and r.pivots == 1
    assert r.reason == ""


def test_hand_3x3():
    # M = [[2, 1, 0], [0, 2, 1], [1, 0, 2]]: strictly row diagonally
    # dominant with positive diagonal -> P-matrix -> unique solution.
    # q = (-2, 1, -4).  Try B = {0, 2}: z1 = 0 and
    #   row 0: -2 + 2 z0          = 0 -> z0 = 1
    #   row 2: -4 + z0 + 2 z2     = 0 -> z2 = 3/2
    #   row 1:  w1 = 1 + 0*z0 + 1*z2 = 5/2 >= 0.
    # So z = (1, 0, 3/2), w = (0, 5/2, 0).
    q = np.array([-2.0, 1.0, -4.0])
    M = np.array([[2.0, 1.0, 0.0], [0.0, 2.0, 1.0], [1.0, 0.0, 2.0]])
    r = solve_lcp(q, M)
    assert r.solved and r.method == "pivoting"
    np.testing.assert_allclose(r.z, [1.0, 0.0, 1.5], atol=1e-14)
    np.testing.assert_allclose(r.w, [0.0, 2.5, 0.0], atol=1e-14)
    assert basis_of(r) == (0, 2)
    sols = all_solutions(q, M)
    assert [basis_of(s) for s in sols] == [(0, 2)]


# ----------------------------------------------------------------------------
# P-matrices: pivoting solves them, agreeing with brute force
# ----------------------------------------------------------------------------

@pytest.mark.parametrize("make", [spd, pd_nonsymmetric, diag_dominant])
@pytest.mark.parametrize("seed", range(20))
def test_p_matrix_pivoting_matches_enumeration(make, seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 11))
    M = make(rng, k)
    q = rng.normal(size=k) * 10.0 ** rng.uniform(-2, 2)
    r = solve_lcp(q, M)
    assert r.solved and r.method == "pivoting", r.reason
    assert check_solution(q, M, r.z)
    sols = all_solutions(q, M)
    assert len(sols) == 1  # a P-matrix LCP has exactly one solution
    scale = max(1.0, np.abs(sols[0].z).max())
    np.testing.assert_allclose(r.z, sols[0].z, atol=1e-9 * scale)
    assert basis_of(r) == basis_of(sols[0])
    # Lemke on its own (an independent route) finds the same solution.
    lem = lcp._lemke(q, M, 1e-10, 2000)
    np.testing.assert_allclose(lem.z, r.z, atol=1e-9 * scale)


@pytest.mark.parametrize("seed", range(5))
def test_p_matrix_larger_k(seed):
    rng = np.random.default_rng(100 + seed)
    k = 60
    M = pd_nonsymmetric(rng, k)
    q = rng.normal(size=k)
    r = solve_lcp(q, M)
    assert r.solved and r.method == "pivoting"
    assert check_solution(q, M, r.z)
    assert r.pivots == len(r.history)


def test_start_basis_honoured():
    rng = np.random.default_rng(7)
    k = 8
    M = diag_dominant(rng, k)
    q = -rng.uniform(0.5, 1.5, k)
    q[::3] *= -1.0
    first = solve_lcp(q, M)
    assert first.solved and first.pivots > 0
    again = solve_lcp(q, M, start=first.basis)
    assert again.solved and again.method == "pivoting"
    assert again.pivots == 0 and again.history == ()
    np.testing.assert_allclose(again.z, first.z, atol=1e-12)
    # A wrong start still leads to the (unique) solution.
    other = solve_lcp(q, M, start=~first.basis)
    assert other.solved
    np.testing.assert_allclose(other.z, first.z, atol=1e-12)


# ----------------------------------------------------------------------------
# Cycling of naive rules
# ----------------------------------------------------------------------------

def test_most_violated_rule_cycles_least_index_solves():
    # Found by searching small integer matrices (seeded) for a case where
    # flipping the most violated index cycles.  M = [[1, 1], [3, 2]],
    # q = (-2, -3).  Naive rule:
    #   B = {}:     w = (-2, -3), most violated is 1        -> B = {1}
    #   B = {1}:    z1 = 3/2, w0 = -2 + 3/2 = -1/2          -> B = {0, 1}
    #   B = {0, 1}: det = -1, z = (-1, 3), most violated z0 -> B = {1}: cycle.
    # Least index rule: B = {} -> flip 0 -> B = {0}: z0 = 2,
    #   w1 = -3 + 3 * 2 = 3 >= 0: solved with z = (2, 0), w = (0, 3).
    q = np.array([-2.0, -3.0])
    M = np.array([[1.0, 1.0], [3.0, 2.0]])
    assert naive_most_violated(q, M) == "cycle"
    r = solve_lcp(q, M)
    assert r.solved and r.method == "pivoting" and r.history == (0,)
    np.testing.assert_allclose(r.z, [2.0, 0.0], atol=1e-14)
    assert check_solution(q, M, r.z)
    assert [basis_of(s) for s in all_solutions(q, M)] == [(0,)]


def test_least_index_cycles_lemke_solves():
    # M = [[3, 3], [2, 1]], q = (-2, -2).  Least index pivoting:
    #   B = {}     -> w0 = -2 < 0, flip 0
    #   B = {0}    -> z0 = 2/3, w1 = -2 + 4/3 = -2/3 < 0, flip 1
    #   B = {0, 1} -> z = -M^{-1} q = (4/3, -2/3), z1 < 0, flip 1 -> {0}: cycle
    # The solution is B = {1}: z1 = 2 (w1 = -2 + z1 = 0), w0 = -2 + 6 = 4,
    # and it is unique (B = {}, {0}, {0, 1} are infeasible as above).
    q = np.array([-2.0, -2.0])
    M = np.array([[3.0, 3.0], [2.0, 1.0]])
    assert naive_most_violated(q, M) == "cycle"
    piv = lcp._principal_pivoting(q, M, np.zeros(2, bool), 1e-10, 2000)
    assert piv.z is None and piv.reason == "cycle"
    r = solve_lcp(q, M)
    assert r.solved and r.method == "lemke"
    np.testing.assert_allclose(r.z, [0.0, 2.0], atol=1e-14)
    np.testing.assert_allclose(r.w, [4.0, 0.0], atol=1e-14)
    assert [basis_of(s) for s in all_solutions(q, M)] == [(1,)]


def test_a_singular_minor_of_a_large_basis_is_named_briefly():
    # M = 0 makes every nonempty principal minor singular, so pivoting from
    # the full basis stops at once; the reason names 8 of the 30 members.
    k = 30
    piv = lcp._principal_pivoting(-np.ones(k), np.zeros((k, k)), np.ones(k, bool), 1e-10, 2000)
    assert piv.z is None and piv.history == ()
    assert piv.reason == ("singular principal minor M_BB, "
                          "B=(0, 1, 2, 3, 4, 5, 6, 7, ... 30 indices in all)")


def test_singular_minor_then_lemke():
    # M = [[0, 1], [-1, 0]] (skew, so Lemke processes it), q = (-1, 1).
    # Pivoting flips 0 and meets M_00 = 0 (singular).  Solution: w0 = -1 +
    # z1 >= 0 needs z1 > 0, so w1 = 1 - z0 = 0, z0 = 1 > 0, so w0 = 0, z1 = 1.
    q = np.array([-1.0, 1.0])
    M = np.array([[0.0, 1.0], [-1.0, 0.0]])
    piv = lcp._principal_pivoting(q, M, np.zeros(2, bool), 1e-10, 2000)
    assert piv.z is None and piv.reason == "singular principal minor M_BB, B=(0)"
    r = solve_lcp(q, M)
    assert r.solved and r.method == "lemke"
    np.testing.assert_allclose(r.z, [1.0, 1.0], atol=1e-14)


# ----------------------------------------------------------------------------
# Negative diagonal, unsolvable, trivial and undecided problems
# ----------------------------------------------------------------------------

def test_negative_diagonal_no_solution():
    # w = -1 - z < 0 for every z >= 0.
    r = solve_lcp([-1.0], [[-1.0]], milp=False)
    assert not r.solved and r.method == "enumeration" and r.certificate == "enumeration"
    assert "enumerat" in r.reason and "no solution" in r.reason
    np.testing.assert_array_equal(r.z, [0.0])
    assert all_solutions([-1.0], [[-1.0]]) == []


def test_negative_diagonal_with_solution():
    # z = 0 gives w = 1 >= 0.
    r = solve_lcp([1.0], [[-1.0]])
    assert r.solved and r.pivots == 0
    np.testing.assert_array_equal(r.z, [0.0])
    # Two solutions in all: z = 0 (B = {}) and z = 1 (B = {0}, w = 0).
    sols = all_solutions([1.0], [[-1.0]])
    assert [basis_of(s) for s in sols] == [(), (0,)]
    np.testing.assert_allclose(sols[1].z, [1.0])


def test_negative_diagonal_solution_needs_pivot():
    # M = [[-1, 2], [1, 1]], q = (-1, -1).
    #   B = {}:     w = q < 0, infeasible.
    #   B = {0}:    -1 - z0 = 0 -> z0 = -1 < 0, infeasible.
    #   B = {1}:    z1 = 1, w0 = -1 + 2 = 1 >= 0: a solution.
    #   B = {0, 1}: det = -3, z = (1/3, 2/3) >= 0, w = 0: a solution.
    q, M = np.array([-1.0, -1.0]), np.array([[-1.0, 2.0], [1.0, 1.0]])
    r = solve_lcp(q, M)
    assert r.solved and r.pivots >= 1 and check_solution(q, M, r.z)
    sols = all_solutions(q, M)
    assert [basis_of(s) for s in sols] == [(1,), (0, 1)]
    np.testing.assert_allclose(sols[0].z, [0.0, 1.0], atol=1e-14)
    np.testing.assert_allclose(sols[1].z, [1 / 3, 2 / 3], atol=1e-14)


def test_undecided_when_enumeration_disabled():
    # w = -1 for every z: pivoting meets M_BB = 0, Lemke has M = 0.
    r = solve_lcp([-1.0], [[0.0]], enumerate_max=0, milp=False)
    assert not r.solved and r.method == "none" and r.certificate == ""
    assert "singular" in r.reason and "enumeration skipped" in r.reason


def _cycle_and_ray(seed: int = 0, k: int = 3):
    """A small integer LCP with a solution that pivoting (from B = {}) and Lemke both miss."""
    rng = np.random.default_rng(seed)
    while True:
        M = rng.integers(-3, 4, (k, k)).astype(float)
        q = rng.integers(-3, 4, k).astype(float)
        r = solve_lcp(q, M, enumerate_max=0, milp=False)
        if not r.solved and "cycle" in r.reason and "ray" in r.reason and all_solutions(q, M):
            return q, M, r


def test_restart_reaches_a_solution_pivoting_and_lemke_miss():
    """``restarts``: principal pivoting from other bases, after every other method failed.

    A basis one flip from a solution's (a neighbouring problem's solution, as
    :mod:`pwl.path.consistency` passes) reaches it; a start that cycles again is
    named in the reason.
    """
    q, M, undecided = _cycle_and_ray()
    k = q.size
    target = all_solutions(q, M)[0].basis
    near = []
    for i in range(k):
        b = target.copy()
        b[i] = not b[i]
        near.append(b)
    r = solve_lcp(q, M, enumerate_max=0, restarts=[np.zeros(k, bool)] + near, milp=False)
    assert r.solved and r.method == "pivoting" and is_solution(q, M, r.z)
    again = solve_lcp(q, M, enumerate_max=0, restarts=[np.zeros(k, bool)], milp=False)
    assert not again.solved and again.reason.startswith(undecided.reason)
    assert "pivoting from 1 other start(s): cycle" in again.reason


def test_restarts_do_not_change_a_result_found_without_them():
    q, M, _ = _cycle_and_ray()
    plain = solve_lcp(q, M)  # enumeration decides (k <= enumerate_max)
    with_restarts = solve_lcp(q, M, restarts=[np.ones(q.size, bool)])
    assert plain.solved and with_restarts.method == plain.method == "enumeration"
    np.testing.assert_array_equal(with_restarts.z, plain.z)


def test_trivial_cases():
    r = solve_lcp(np.zeros(0), np.zeros((0, 0)))
    assert r.solved and r.z.shape == (0,) and r.pivots == 0
    r = solve_lcp([1.0, 0.0], [[-5.0, 1.0], [2.0, -3.0]], start=[True, True])
    assert r.solved and r.pivots == 0 and not r.basis.any()
    np.testing.assert_array_equal(r.z, [0.0, 0.0])


def test_bad_input():
    with pytest.raises(ValueError):
        solve_lcp([1.0, 2.0], [[1.0]])
    with pytest.raises(ValueError):
        solve_lcp([1.0], [[1.0]], start=[True, False])
    with pytest.raises(ValueError):
        solve_lcp([np.nan], [[1.0]])


def test_is_solution():
    M = np.array([[2.0, 1.0], [1.0, 2.0]])
    q = np.array([-1.0, 2.0])
    assert is_solution(q, M, [0.5, 0.0])
    assert not is_solution(q, M, [0.0, 0.0])       # w0 = -1
    assert not is_solution(q, M, [0.6, 0.0])       # z0 w0 != 0
    assert not is_solution(q, M, [0.5, -0.1])      # z1 < 0
    assert is_solution(q, M, [0.5 + 1e-12, 0.0])   # within tolerance


# ----------------------------------------------------------------------------
# Enumeration at k = 18
# ----------------------------------------------------------------------------

def test_enumeration_k18_no_solution():
    # Row 0 of M is <= 0 and q0 = -1, so w0 <= -1 for every z >= 0.
    rng = np.random.default_rng(18)
    k = 18
    M = rng.normal(size=(k, k))
    M[0] = -np.abs(M[0])
    q = rng.normal(size=k)
    q[0] = -1.0
    r = solve_lcp(q, M, milp=False)
    assert not r.solved and r.method == "enumeration" and r.certificate == "enumeration"
    assert "2^18" in r.reason
    proved = solve_lcp(q, M, milp=True)  # the MILP has the last word, and proves it too
    assert not proved.solved and proved.certificate == "milp" and "2^18" in proved.reason


def test_enumeration_k18_planted_solution():
    # A P-matrix with a planted solution z*, w* (complementary supports):
    # q = w* - M z*.  The enumeration alone (no pivots allowed) must find it.
    rng = np.random.default_rng(81)
    k = 18
    M = pd_nonsymmetric(rng, k)
    on = rng.random(k) < 0.5
    z_star = np.where(on, rng.uniform(0.5, 1.5, k), 0.0)
    w_star = np.where(on, 0.0, rng.uniform(0.5, 1.5, k))
    q = w_star - M @ z_star
    r = solve_lcp(q, M, max_pivots=0)
    assert r.solved and r.method == "enumeration"
    np.testing.assert_allclose(r.z, z_star, atol=1e-9)
    np.testing.assert_array_equal(r.basis, on)


@pytest.mark.parametrize("seed", range(6))
def test_enumeration_with_many_singular_minors(seed):
    # Entries in {-1, 0, 1}: many singular principal minors, so the
    # enumeration meets untrusted pivots and has to re-root or solve directly.
    rng = np.random.default_rng(300 + seed)
    k = 9
    M = rng.integers(-1, 2, (k, k)).astype(float)
    q = rng.integers(-2, 3, k).astype(float)
    assert [basis_of(s) for s in all_solutions(q, M)] == \
        brute_force_bases(q, M)


# ----------------------------------------------------------------------------
# Properties
# ----------------------------------------------------------------------------

@st.composite
def integer_lcps(draw, k_max=6):
    k = draw(st.integers(1, k_max))
    ints = st.integers(-3, 3)
    q = np.array(draw(st.lists(ints, min_size=k, max_size=k)), dtype=float)
    M = np.array(draw(st.lists(ints, min_size=k * k, max_size=k * k)),
                 dtype=float).reshape(k, k)
    return q, M


@settings(max_examples=150, deadline=None)
@given(integer_lcps())
def test_property_solver_agrees_with_enumeration(problem):
    q, M = problem
    sols = all_solutions(q, M)
    r = solve_lcp(q, M)
    if sols:
        assert r.solved
    if r.solved:
        assert is_solution(q, M, r.z)
        assert check_solution(q, M, r.z)
        np.testing.assert_allclose(r.w, q + M @ r.z)
    else:
        assert not sols and r.certificate == "enumeration"
    for s in sols:
        assert check_solution(q, M, s.z)


@settings(max_examples=120, deadline=None)
@given(integer_lcps(k_max=5))
# an exactly singular minor (rows 1 and 3 of B = (1, 2, 3) equal) whose
# determinant comes out 1.1e-16: it must get the minimum-norm point too
@example((np.array([0.0, -1.0, 0.0, -1.0]),
          np.array([[0.0, 0, 0, 0], [0, 2, -1, -1], [0, 3, -2, 1], [0, 2, -1, -1]])))
def test_property_all_solutions_matches_brute_force(problem):
    q, M = problem
    sols = all_solutions(q, M)
    assert [basis_of(s) for s in sols] == brute_force_bases(q, M)
    keys = [(len(basis_of(s)), basis_of(s)) for s in sols]
    assert keys == sorted(keys)


@settings(max_examples=100, deadline=None)
@given(integer_lcps())
def test_property_enumeration_returns_first_basis(problem):
    q, M = problem
    r = solve_lcp(q, M, max_pivots=0)
    sols = all_solutions(q, M)
    assert r.solved == bool(sols)
    if r.solved and r.method == "enumeration":
        assert basis_of(r) == basis_of(sols[0])
        np.testing.assert_allclose(r.z, sols[0].z)


@settings(max_examples=100, deadline=None)
@given(integer_lcps(), st.integers(0, 2 ** 6 - 1))
def test_property_any_start(problem, start_code):
    q, M = problem
    k = q.size
    start = np.array([(start_code >> i) & 1 for i in range(k)], dtype=bool)
    r = solve_lcp(q, M, start=start, enumerate_max=0, milp=False)
    if r.solved:
        assert is_solution(q, M, r.z) and check_solution(q, M, r.z)
        assert r.method in ("pivoting", "lemke")
    else:
        assert r.method == "none"


# ----------------------------------------------------------------------------
# The mixed-integer route: a solution, or a proof that there is none
# ----------------------------------------------------------------------------

def test_milp_is_the_last_resort_where_pivoting_and_lemke_miss():
    """A problem whose least-index pivoting cycles and whose Lemke path ends on a ray, with a
    solution: without enumeration the MILP finds one, checked independently."""
    q, M, undecided = _cycle_and_ray()
    r = solve_lcp(q, M, enumerate_max=0, milp=True)
    assert r.solved and r.method == "milp" and r.certificate == ""
    assert check_solution(q, M, r.z)


def test_milp_certifies_a_problem_without_solution():
    """w = -1 - z, w = -1 (M = 0) and w0 = -1 - z1: no z >= 0 has w >= 0; the MILP proves it (max t = 0)
    where pivoting, Lemke and (disabled) enumeration decide nothing."""
    for q, M in (([-1.0], [[-1.0]]), ([-1.0], [[0.0]]), ([-1.0, -1.0], [[0.0, -1.0], [-1.0, 0.0]])):
        r = solve_lcp(q, M, enumerate_max=0, milp=True)
        assert not r.solved and r.certificate == "milp" and "no solution (MILP" in r.reason
        assert brute_force_bases(np.array(q), np.array(M)) == []


def _softening_pair(a: float):
    """Two coupled slip variables whose own slip lowers their margins (negative diagonal).

    ``w = q + M z`` with ``q = (a, a)`` and ``M = [[-1, 1/2], [1/2, -1]]``: for
    ``a >= 0``, ``z = 0`` is a solution; for ``a < 0`` no ``z >= 0`` has
    ``w >= 0`` (``w0 + w1 = 2a - (z0 + z1) / 2 < 0``), the form of an unstable
    friction LCP, which no pivoting method can decide and the MILP proves.
    """
    return np.array([a, a]), np.array([[-1.0, 0.5], [0.5, -1.0]])


@pytest.mark.parametrize("a, solvable", [(-0.3, False), (0.3, True)])
def test_a_softening_pair_has_a_solution_exactly_when_its_load_allows(a, solvable):
    q, M = _softening_pair(a)
    r = solve_lcp(q, M, enumerate_max=0, milp=True)
    assert r.solved == solvable == bool(brute_force_bases(q, M))
    if not solvable:
        assert r.certificate == "milp"


@settings(max_examples=150, deadline=None)
@given(integer_lcps(k_max=6))
def test_property_milp_agrees_with_brute_force(problem):
    """lcp_milp finds a solution wherever a basis (its minimum-norm point) solves the problem,
    its solutions pass the independent check, and a proof of none comes only where brute force
    finds none."""
    q, M = problem
    verdict, z, bound = lcp.lcp_milp(q, M)
    bases = brute_force_bases(q, M)
    assert verdict != "undecided"
    if bases:
        assert verdict == "solution"
    if verdict == "solution":
        assert z is not None and check_solution(q, M, z, atol=1e-6)
    else:
        assert not bases and bound <= 1e-5
