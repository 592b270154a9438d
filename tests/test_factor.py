"""Tests of pwl.linalg.factor.LowRankLU (sparse LU + Woodbury corrections)."""
from __future__ import annotations

from functools import partial

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from pwl.linalg.factor import LowRankLU


# ---------------------------------------------------------------- helpers
def random_matrix(n: int, rng: np.random.Generator) -> sp.csc_matrix:
    """Sparse random nonsymmetric matrix + n*I (well conditioned)."""
    R = sp.random(n, n, density=min(1.0, 5.0 / n), random_state=rng,
                  data_rvs=lambda k: rng.uniform(-1, 1, k))
    return sp.csc_matrix(R * (n / 10.0) + n * sp.eye(n))


def laplacian_matrix(n: int, rng: np.random.Generator) -> sp.csc_matrix:
    """2D Laplacian (Dirichlet) plus a nonsymmetric (convection) term."""
    m = int(np.ceil(np.sqrt(n)))
    T = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    D = sp.diags([-0.3, 0.3], [-1, 1], shape=(m, m))
    I = sp.eye(m)
    L = sp.kron(I, T) + sp.kron(T, I) + sp.kron(I, D) + 0.5 * sp.kron(D, I)
    L = L + 0.1 * sp.eye(m * m)
    P = sp.random(m * m, m * m, density=2.0 / (m * m), random_state=rng)
    return sp.csc_matrix(L + 0.05 * P)


def sparse_columns(n: int, r: int, rng: np.random.Generator,
                   scale: float) -> np.ndarray:
    """Dense (n, r) array of sparse columns (like columns of a c matrix)."""
    X = np.zeros((n, r))
    for j in range(r):
        idx = rng.choice(n, size=int(rng.integers(1, 5)), replace=False)
        X[idx, j] = rng.uniform(-1, 1, idx.size) * scale
    return X


def update_sequence(A0: sp.spmatrix, count: int, rng: np.random.Generator,
                    scale: float, max_cond: float = 1e6):
    """`count` rank-1/2 updates keeping the dense matrix well conditioned.

    Yields ``(U, W, dense, ref)``: the update, the dense matrix after it and
    ``ref(b, trans)``, a dense LU reference solve with that matrix.
    """
    n = A0.shape[0]
    dense = A0.toarray()
    done = 0
    while done < count:
        r = int(rng.integers(1, 3))
        U = sparse_columns(n, r, rng, scale)
        W = sparse_columns(n, r, rng, 1.0)
        cand = dense + U @ W.T
        lu = sla.lu_factor(cand)
        rcond, info = sla.lapack.dgecon(lu[0], np.linalg.norm(cand, 1),
                                        norm="1")
        if info == 0 and rcond > 1.0 / max_cond:
            dense = cand
            done += 1
            yield U, W, dense, partial(dense_solve, lu)


def dense_solve(lu, b: np.ndarray, trans: int = 0) -> np.ndarray:
    """Reference solve with a dense LU (trans=1: transpose)."""
    return sla.lu_solve(lu, b, trans=trans)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


MATRICES = {"random": random_matrix, "laplacian": laplacian_matrix}


# ------------------------------------------------------------------ tests
@pytest.mark.parametrize("kind, n, scale", [("random", 120, 30.0),
                                            ("laplacian", 196, 2.0)])
@pytest.mark.parametrize("mode", ["woodbury", "refactor"])
def test_matches_dense_over_sequence(kind, n, scale, mode):
    rng = np.random.default_rng(1)
    A0 = MATRICES[kind](n, rng)
    n = A0.shape[0]
    f = LowRankLU(A0, mode=mode)
    for U, W, dense, ref in update_sequence(A0, 30, rng, scale):
        f.update(U, W)
        b = rng.standard_normal(n)
        assert rel(f.solve(b), ref(b)) < 1e-10
        M = f.matrix()
        assert isinstance(M, sp.csc_matrix)
        assert np.abs(M.toarray() - dense).max() <= 1e-12 * np.abs(dense).max()
    if mode == "woodbury":
        assert f.n_refactors == 0 and f.rank > 30
        assert 1.0 <= f._cond < 1e8
    else:
        assert f.n_refactors == 30 and f.rank == 0


@pytest.mark.parametrize("kind, n, scale", [("random", 150, 30.0),
                                            ("laplacian", 121, 2.0)])
def test_woodbury_agrees_with_refactor(kind, n, scale):
    rng = np.random.default_rng(7)
    A0 = MATRICES[kind](n, rng)
    n = A0.shape[0]
    fw, fr = LowRankLU(A0), LowRankLU(A0, mode="refactor")
    for U, W, _, _ in update_sequence(A0, 30, rng, scale):
        fw.update(U, W)
        fr.update(U, W)
        b = rng.standard_normal(n)
        assert rel(fw.solve(b), fr.solve(b)) < 1e-12


@pytest.mark.parametrize("mode", ["woodbury", "refactor"])
def test_solve_and_update_is_solve_then_update(mode):
    """One shared base solve gives the same numbers as solve() then update():
    the returned A^{-1} U of the matrix before, and the same factor after."""
    rng = np.random.default_rng(5)
    A0 = random_matrix(120, rng)
    f, g = LowRankLU(A0, mode=mode, max_rank=9), LowRankLU(A0, mode=mode, max_rank=9)
    for U, W, dense, ref in update_sequence(A0, 15, rng, 30.0):
        before = g.solve(U)
        g.update(U, W)
        got = f.solve_and_update(U, W)
        assert np.array_equal(got, before)
        b = rng.standard_normal(120)
        assert np.array_equal(f.solve(b), g.solve(b))
        assert rel(f.solve(b), ref(b)) < 1e-10
    assert f.rank == g.rank and f.n_refactors == g.n_refactors
    if mode == "woodbury":
        assert f.n_refactors > 0  # the rank limit was crossed on the way


def test_sparse_inputs_accepted():
    rng = np.random.default_rng(3)
    A0 = random_matrix(60, rng)
    C = sp.csc_matrix(sparse_columns(60, 4, rng, 5.0))
    f = LowRankLU(A0)
    f.update(C[:, 0:2], C[:, 2:4])          # sparse (n, 2)
    f.update(C[:, 0].toarray().ravel(), C[:, 3])  # (n,) and sparse (n, 1)
    D = C.toarray()
    dense = (A0.toarray() + D[:, :2] @ D[:, 2:].T
             + np.outer(D[:, 0], D[:, 3]))
    b = rng.standard_normal(60)
    assert rel(f.solve(b), np.linalg.solve(dense, b)) < 1e-10
    assert f.rank == 3


def test_refactor_rule_max_rank():
    rng = np.random.default_rng(11)
    A0 = random_matrix(100, rng)
    f = LowRankLU(A0, max_rank=4)
    for U, W, dense, ref in update_sequence(A0, 12, rng, 30.0):
        f.update(U, W)
        assert f.rank <= 4
        b = rng.standard_normal(100)
        assert rel(f.solve(b), ref(b)) < 1e-10
    assert f.n_refactors > 0 and f.rank <= 4


def test_refactor_rule_condition():
    """A capacitance above max_condition triggers a refactor."""
    n = 30
    A0 = sp.diags(np.arange(1.0, n + 1)).tocsc()
    f = LowRankLU(A0, max_condition=10.0)
    e = np.zeros(n)
    e[4] = 1.0
    f.update(-4.9 * e, e)                   # A[4,4]: 5 -> 0.1, C = 0.02
    assert f.n_refactors == 1 and f.rank == 0
    b = np.ones(n)
    x = f.solve(b)
    assert np.isclose(x[4], 10.0)
    f.update(0.5 * e, e)                    # C = 1 + 0.5 / 0.1 = 6 < 10
    assert f.n_refactors == 1 and f.rank == 1
    assert np.isclose(f._cond, 6.0)
    assert np.isclose(f.solve(b)[4], 1.0 / 0.6)
    f.update(-(0.6 - 6e-9) * e, e)          # A[4,4] -> 6e-9: legit, refactor
    assert f.n_refactors == 2 and f.rank == 0 and not f.singular
    assert np.isclose(f.solve(b)[4], 1.0 / 6e-9, rtol=1e-6)


@pytest.mark.parametrize("mode", ["woodbury", "refactor"])
def test_singular_update_raises(mode):
    n = 20
    d = np.arange(1.0, n + 1)
    f = LowRankLU(sp.diags(d).tocsc(), mode=mode)
    b = np.ones(n)
    x_orig = f.solve(b)
    e = np.zeros(n)
    e[7] = 1.0
    f.update(-d[7] * e, e)                  # zeroes A[7, 7]: exactly singular
    assert f.singular
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        f.solve(b)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        f.refactor()
    assert f.matrix()[7, 7] == 0.0
    f.update(d[7] * e, e)                   # undo: nonsingular again
    assert not f.singular
    assert rel(f.solve(b), x_orig) < 1e-14


@pytest.mark.parametrize("mode", ["woodbury", "refactor"])
@pytest.mark.parametrize("kind", ["random", "laplacian"])
def test_numerically_singular_update_raises(kind, mode):
    """Singular up to roundoff (C ~ 1e-16), where splu alone may not notice."""
    for seed in range(15):
        rng = np.random.default_rng(seed)
        A0 = MATRICES[kind](100, rng)
        n = A0.shape[0]
        f = LowRankLU(A0, mode=mode)
        u = sparse_columns(n, 1, rng, 1.0)[:, 0]
        z = np.linalg.solve(A0.toarray(), u)
        j = int(np.argmax(np.abs(z)))
        w = np.zeros(n)
        w[j] = -1.0 / z[j]                  # 1 + w^T A0^{-1} u = 0
        f.update(u, w)
        assert f.singular
        with pytest.raises(np.linalg.LinAlgError, match="singular"):
            f.solve(np.ones(n))


def test_singular_initial_matrix():
    A = sp.diags([1.0, 0.0, 2.0]).tocsc()
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        LowRankLU(A)


@pytest.mark.parametrize("mode", ["woodbury", "refactor"])
def test_update_then_negation(mode):
    rng = np.random.default_rng(2)
    A0 = laplacian_matrix(144, rng)
    n = A0.shape[0]
    f = LowRankLU(A0, mode=mode)
    B = rng.standard_normal((n, 3))
    x0 = f.solve(B)
    for U, W, _, _ in update_sequence(A0, 5, rng, 2.0):
        f.update(U, W)
        assert rel(f.solve(B), x0) > 1e-6
        f.update(-U, W)
        assert rel(f.solve(B), x0) < 1e-12
    assert np.abs((f.matrix() - A0).toarray()).max() < 1e-12


@pytest.mark.parametrize("mode", ["woodbury", "refactor"])
def test_multiple_rhs(mode):
    rng = np.random.default_rng(4)
    A0 = random_matrix(80, rng)
    f = LowRankLU(A0, mode=mode)
    for U, W, _, ref in update_sequence(A0, 6, rng, 30.0):
        f.update(U, W)
    B = rng.standard_normal((80, 5))
    X = f.solve(B)
    assert X.shape == (80, 5)
    assert rel(X, ref(B)) < 1e-10
    for k in range(5):
        assert rel(f.solve(B[:, k]), X[:, k]) < 1e-13
    assert f.solve(B[:, :1]).shape == (80, 1)


def test_bad_inputs():
    A0 = sp.eye(5, format="csc")
    with pytest.raises(ValueError):
        LowRankLU(sp.random(4, 5, density=0.5))
    with pytest.raises(ValueError):
        LowRankLU(A0, mode="nope")
    f = LowRankLU(A0)
    with pytest.raises(ValueError):
        f.update(np.ones(4), np.ones(4))
    with pytest.raises(ValueError):
        f.update(np.ones((5, 2)), np.ones((5, 1)))
    with pytest.raises(ValueError):
        f.solve(np.ones(6))
    f.update(np.zeros((5, 0)), np.zeros((5, 0)))
    assert f.rank == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(50, 120),
       max_rank=st.integers(0, 8))
def test_property_random_sequences(seed, n, max_rank):
    rng = np.random.default_rng(seed)
    A0 = random_matrix(n, rng)
    f = LowRankLU(A0, max_rank=max_rank)
    for U, W, dense, ref in update_sequence(A0, 8, rng, 30.0):
        f.update(U, W)
        assert f.rank <= max(max_rank, 0)
    b = rng.standard_normal(n)
    assert rel(f.solve(b), ref(b)) < 1e-10


def test_nonzero_rows_product_is_the_dense_product():
    """W^T x from the correction columns' nonzero rows only equals the dense
    product, over appends that bring new rows and appends that bring none,
    for one and several right-hand sides and from a first column on."""
    from pwl.linalg.factor import _NonzeroRows
    rng = np.random.default_rng(3)
    n = 80
    X = np.zeros((n, 12), order="F")
    rows = _NonzeroRows()
    R = 0
    for step in range(6):
        r = 2
        if step % 2:  # rows seen already only (the block grows by columns)
            X[:, R:R + r] = 0.0
            X[rows.rows[:3], R:R + r] = rng.standard_normal((3, r))
        else:
            X[:, R:R + r] = sparse_columns(n, r, rng, 1.0)
        size = rows.rows.size
        R += r
        rows.append(X, R)
        assert (rows.rows.size == size) == bool(step % 2)
        for x in (rng.standard_normal(n), rng.standard_normal((n, 3))):
            assert np.allclose(rows.product_t(x), X[:, :R].T @ x, rtol=1e-14, atol=1e-14)
            assert np.allclose(rows.product_t(x, first=2), X[:, 2:R].T @ x, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("order", ["F", "C"])
def test_minus_product_in_place_or_not(order):
    """x - Z s: in place for Fortran-ordered x (and vectors), a new array otherwise."""
    from pwl.linalg.factor import _minus_product
    rng = np.random.default_rng(4)
    Z = np.asfortranarray(rng.standard_normal((30, 5)))
    for m in (None, 3):
        x = rng.standard_normal(30) if m is None else np.array(rng.standard_normal((30, m)), order=order)
        s = rng.standard_normal(5) if m is None else rng.standard_normal((5, m))
        expect = x - Z @ s
        before = x.copy()
        got = _minus_product(x, Z, s)
        assert got.shape == expect.shape
        assert np.abs(got - expect).max() <= 1e-13 * np.abs(expect).max()
        if m is None or order == "F":
            assert got is x  # written in place
        else:
            assert got is not x and np.array_equal(x, before)
