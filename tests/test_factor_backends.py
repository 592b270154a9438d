"""Tests of pwl.linalg.backends: the factors of the base matrix (CHOLMOD, QDLDL, SuperLU) and their choice.

Every installed LDL^T backend is compared with SuperLU and with dense LAPACK on
the all-stick stiffness of a prepared packing (stress and strain control), under
Woodbury updates, and on a short run's logs; a backend that is not installed
here is skipped with the reason.  The choice (argument, PWL_FACTOR, auto), the
hand-over of nonsymmetric and indefinite matrices to SuperLU and the refusal of
singular ones are checked on hand-built matrices.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp

import pwl
from pwl.errors import PwlInputError
from pwl.linalg import backends
from pwl.linalg.factor import LowRankLU
from pwl.system.model import build_model
from pwl.tolerances import LU_SINGULAR_RTOL, RERUN_MATCH, SCALE_FLOOR

LDL = ("qdldl", "cholmod")
EPS = np.finfo(float).eps


def need(name: str) -> None:
    """Skip unless backend ``name`` is installed here."""
    if not backends.available()[name]:
        how = backends._PACKAGES[name][1]
        pytest.skip(f"factor backend {name!r} is not installed here ({how})")


@pytest.fixture
def clean_env(monkeypatch):
    monkeypatch.delenv(backends.ENV, raising=False)
    return monkeypatch


def stiffness(packing, control: str):
    model = build_model(packing, control=control)
    return model, model.elastic_stiffness(model.dn0 < 0)


def backward_error(A, x: np.ndarray, b: np.ndarray) -> float:
    """``||A x - b|| / (||A|| ||x|| + ||b||)`` (infinity norms): the normwise backward error."""
    r = A @ x - b
    return float(np.abs(r).max() / (abs(A).sum(axis=1).max() * np.abs(x).max() + np.abs(b).max()))


# ----------------------------------------------------------- the real matrices
@pytest.mark.parametrize("control", ["stress", "strain"])
@pytest.mark.parametrize("name", LDL)
def test_ldl_solves_the_stiffness_like_lapack(packing50, control, name):
    """Each LDL^T backend, SuperLU and dense LAPACK solve H_e x = b alike: a backward error of a few eps, and
    the solutions within cond(H_e) times that of each other (cond from the dense SVD, an independent route)."""
    need(name)
    model, A = stiffness(packing50, control)
    rng = np.random.default_rng(3)
    B = np.column_stack([model.gdot, rng.standard_normal(A.shape[0])])
    f = backends.factorize(A, LU_SINGULAR_RTOL, name)
    assert f.kind == name  # the strain-controlled row is eliminated, not handed to SuperLU
    dense = A.toarray()
    ref = np.linalg.solve(dense, B)
    cond = np.linalg.cond(dense)
    for b, r in zip(B.T, ref.T):
        x = f.solve(b)
        assert x.shape == b.shape
        assert backward_error(A, x, b) < 100 * EPS
        assert np.linalg.norm(x - r) / np.linalg.norm(r) < 100 * cond * EPS
    X = f.solve(B)
    assert X.shape == B.shape
    assert np.linalg.norm(X - ref) / np.linalg.norm(ref) < 100 * cond * EPS
    lu = backends.factorize(A, LU_SINGULAR_RTOL, "superlu")
    assert lu.kind == "superlu"
    assert np.linalg.norm(X - lu.solve(B)) / np.linalg.norm(ref) < 100 * cond * EPS
    # a symmetric positive definite matrix has no more fill in L than SuperLU in L + U
    assert f.fill < lu.fill


@pytest.mark.parametrize("name", LDL)
def test_woodbury_on_top_of_each_backend(packing50, name):
    """LowRankLU with an LDL^T base: contacts opened and closed one by one (the solver's rank-2 updates) and
    the refactors between them solve like a dense solve of the updated matrix."""
    need(name)
    model, A = stiffness(packing50, "stress")
    f = LowRankLU(A, backend=name, max_rank=6)
    g = LowRankLU(A, backend="superlu", max_rank=6)
    dense = A.toarray()
    closed = np.flatnonzero(model.dn0 < 0)
    for k, c in enumerate(closed[::7][:12]):
        U = np.column_stack([model.cn[:, [c]].toarray().ravel(), model.ct[:, [c]].toarray().ravel()])
        sign = -1.0 if k % 3 else 1.0  # mostly openings; a closing adds a contact twice
        W = sign * U * np.array([model.kn[c], model.kt[c]])
        before = np.linalg.solve(dense, U)
        got = f.solve_and_update(U, W)
        g.update(U, W)
        assert np.linalg.norm(got - before) / np.linalg.norm(before) < 1e-10
        dense = dense + U @ W.T
        want = np.linalg.solve(dense, model.gdot)
        assert np.linalg.norm(f.solve(model.gdot) - want) / np.linalg.norm(want) < 1e-10
        assert np.linalg.norm(f.solve(model.gdot) - g.solve(model.gdot)) / np.linalg.norm(want) < 1e-10
    assert f.n_refactors > 0 and f.backend == name  # the refactored bases are symmetric to round-off


@pytest.mark.parametrize("name", LDL)
def test_short_run_same_path(packing30, clean_env, name):
    """One cycle of a 30-disk packing with each backend: the same events (kind, contact, status) and pieces,
    every number within RERUN_MATCH of its column's size (a rerun's round-off, pwl.tolerances)."""
    need(name)
    runs = {}
    for b in ("superlu", name):
        clean_env.setenv(backends.ENV, b)
        runs[b] = pwl.run(packing30, amplitude=0.2, cycles=1)
    a, c = runs["superlu"], runs[name]
    assert a.summary["events"] == c.summary["events"] > 5
    force = build_model(packing30).force_scale
    # columns that are round-off themselves: the residual (relative to the force scale, far below the
    # equilibrium limit) and the smallest friction margin at a piece's end (zero up to round-off at a
    # crossing): compared at the force scale, not at their column's
    roundoff = {"residual": 1.0 / force, "min_fs": 1.0}
    for table in ("events", "pieces"):
        x, y = getattr(a, table), getattr(c, table)
        assert x.dtype.names == y.dtype.names and len(x) == len(y)
        for col in x.dtype.names:
            u, v = x[col], y[col]
            if u.dtype.kind == "f":
                assert np.array_equal(np.isnan(u), np.isnan(v)), (table, col)
                ok = np.isfinite(u)
                scale = force * roundoff[col] if col in roundoff else np.abs(u[ok]).max(initial=0.0)
                assert np.all(np.abs(u[ok] - v[ok]) <= RERUN_MATCH * max(scale, SCALE_FLOOR)), (table, col)
            else:
                assert np.array_equal(u, v), (table, col)


# ----------------------------------------------------------- hand-built matrices
def spd_tridiagonal(n: int) -> sp.csc_matrix:
    return sp.csc_matrix(sp.diags([-1.0, 2.5, -1.0], [-1, 0, 1], shape=(n, n)))


@pytest.mark.parametrize("name", LDL)
def test_hand_solved_and_handed_over(name):
    """A 2 x 2 by hand; a nonsymmetric and an indefinite matrix go to SuperLU and are still solved."""
    need(name)
    A = sp.csc_matrix(np.array([[4.0, 2.0], [2.0, 3.0]]))  # det 8: x = [3 -2; -2 4] b / 8
    f = backends.factorize(A, LU_SINGULAR_RTOL, name)
    assert f.kind == name
    np.testing.assert_allclose(f.solve(np.array([1.0, 0.0])), [3 / 8, -2 / 8], rtol=1e-15)
    assert np.prod(f.pivots) == pytest.approx(8.0, rel=1e-15)  # det A = prod D, in either elimination order
    for M in (np.array([[4.0, 1.0], [2.0, 3.0]]), np.array([[1.0, 2.0], [2.0, 1.0]])):  # nonsymmetric, indefinite
        g = backends.factorize(sp.csc_matrix(M), LU_SINGULAR_RTOL, name)
        assert g.kind == "superlu"
        np.testing.assert_allclose(M @ g.solve(np.array([1.0, 2.0])), [1.0, 2.0], rtol=1e-14)
    # a constrained row (a prescribed dof) on top of a symmetric block: eliminated, then LDL^T
    n = 6
    M = spd_tridiagonal(n).toarray()
    M[2] = 0.0
    M[2, 2] = 5.0
    g = backends.factorize(sp.csc_matrix(M), LU_SINGULAR_RTOL, name)
    assert g.kind == name
    b = np.arange(1.0, n + 1)
    np.testing.assert_allclose(g.solve(b), np.linalg.solve(M, b), rtol=1e-13)


@pytest.mark.parametrize("name", ["superlu", *LDL])
def test_singular_refused(name):
    """A singular matrix (a zero column), one singular to round-off, and one whose smallest pivot is below
    LU_SINGULAR_RTOL of the largest all raise LinAlgError, with every backend."""
    need(name)
    n = 5
    zero = spd_tridiagonal(n).tolil()
    zero[3, :] = 0.0
    zero[:, 3] = 0.0
    v = np.ones(n) / np.sqrt(n)
    near = sp.csc_matrix(np.eye(n) - np.outer(v, v))  # a projector: eigenvalue 0 up to round-off
    tiny = sp.csc_matrix(sp.block_diag([np.array([[1.0, 0.5], [0.5, 0.25 + 1e-14]]), np.eye(3)]))  # a pivot ~1e-14
    for A in (sp.csc_matrix(zero), near, tiny):
        with pytest.raises(np.linalg.LinAlgError):
            backends.factorize(A, LU_SINGULAR_RTOL, name)
    with pytest.raises(np.linalg.LinAlgError):
        LowRankLU(near, backend=name)


# ----------------------------------------------------------- the choice
def test_choice_order_and_override(clean_env):
    have = backends.available()
    assert have["superlu"]
    first = next(b for b in ("cholmod", "qdldl", "superlu") if have[b])
    assert backends.choose() == backends.choose("auto") == first
    clean_env.setenv(backends.ENV, "superlu")
    assert backends.choose() == "superlu"
    assert LowRankLU(spd_tridiagonal(4)).backend == "superlu"
    assert backends.choose("auto") == first  # the argument wins over the environment
    clean_env.setenv(backends.ENV, " Auto ")
    assert backends.choose() == first


def test_unknown_or_missing_backend_is_a_clear_error(clean_env):
    """An unknown name, and a named backend that is not installed, are PwlInputErrors naming the field and
    the fix, from the argument and from PWL_FACTOR."""
    with pytest.raises(PwlInputError, match=r"backend: unknown factor 'umfpack' \(use one of auto, cholmod"):
        LowRankLU(spd_tridiagonal(3), backend="umfpack")
    clean_env.setenv(backends.ENV, "pardiso")
    with pytest.raises(PwlInputError, match="PWL_FACTOR: unknown factor 'pardiso'"):
        backends.choose()
    clean_env.delenv(backends.ENV)
    missing = {**backends.available(), "cholmod": False}
    clean_env.setattr(backends, "available", lambda: missing)
    with pytest.raises(PwlInputError, match=r"backend: factor 'cholmod' is not installed here .*libsuitesparse-dev"):
        LowRankLU(spd_tridiagonal(3), backend="cholmod")
    clean_env.setenv(backends.ENV, "cholmod")
    with pytest.raises(PwlInputError, match=r"PWL_FACTOR: factor 'cholmod' is not installed.*unset PWL_FACTOR"):
        backends.choose()
    assert backends.choose("auto") in ("qdldl", "superlu")


def test_cli_bad_backend_exit_2(packing30, tmp_path):
    """pwl run with PWL_FACTOR set to an unknown name: exit code 2 and one line on stderr, no traceback."""
    from pwl.io.packing_json import save_packing
    path = tmp_path / "p.json"
    save_packing(packing30, path)
    env = {**os.environ, backends.ENV: "nope"}
    out = subprocess.run([sys.executable, "-m", "pwl", "run", str(path), "--amplitude", "0.2", "--cycles", "1",
                          "-o", str(tmp_path / "run")], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert "PWL_FACTOR: unknown factor 'nope'" in out.stderr
