"""Sparse direct factors of a base matrix: CHOLMOD, QDLDL or SuperLU, one interface.

Contract
--------
:func:`factorize` returns a :class:`BaseFactor` of a real, square, sparse
matrix ``A`` of shape ``(n, n)``: its :meth:`~BaseFactor.solve` returns
``A^{-1} b`` for ``b`` of shape ``(n,)`` or ``(n, m)``, in the shape of
``b``, and its :attr:`~BaseFactor.kind` names the factor that was used.
The backends, fastest first (docs/performance.md, "The factor"):

``"cholmod"``
    CHOLMOD's simplicial LDL^T with AMD ordering, through scikit-sparse
    (``pip install '.[cholmod]'``, which builds against the system's
    SuiteSparse: Debian's ``libsuitesparse-dev``).
``"qdldl"``
    QDLDL's LDL^T with AMD ordering (the ``qdldl`` package, a dependency
    of pwl with wheels on PyPI).
``"superlu"``
    SuperLU (``scipy.sparse.linalg.splu``) with
    :data:`pwl.linalg.factor.SPLU_OPTIONS`: threshold partial pivoting, any
    nonsingular matrix.

Which backend: the ``backend`` argument, else the environment variable
:data:`ENV` (``PWL_FACTOR``), else ``"auto"``: the first of ``cholmod``,
``qdldl``, ``superlu`` whose package imports.  A backend that is named
(argument or environment) but does not import raises
:class:`~pwl.errors.PwlInputError`, as does an unknown name.

The two LDL^T backends take the matrices they can factorise stably without
pivoting, the symmetric positive definite ones, and hand every other matrix
to SuperLU (the returned factor's ``kind`` then says ``"superlu"``):

* *symmetric* means ``max |A - A^T| <= SYMMETRY_RTOL * max |A|``
  (:data:`pwl.tolerances.SYMMETRY_RTOL`: the round-off of a sum of a few
  products, as in the base plus the low-rank corrections assembled at a
  refactor); the factor is of ``(A + A^T) / 2``, which is ``A`` to that
  round-off;
* rows that hold a single entry, on the diagonal (a prescribed dof, such as
  the top wall's constraint row under strain control), are eliminated first:
  with ``c`` those rows and ``s`` the rest, ``x_c = b_c / A_cc`` and
  ``A_ss x_s = b_s - A_sc x_c``, and the symmetry and definiteness are those
  of ``A_ss``;
* *positive definite* means every pivot ``D_ii`` of the LDL^T is positive
  and finite (a zero or negative pivot hands the matrix to SuperLU, which
  factorises an indefinite matrix with pivoting and refuses a singular one).

Singularity: every backend raises :class:`numpy.linalg.LinAlgError` when its
smallest pivot in absolute value (``|U_ii|`` of SuperLU; ``D_ii`` and the
eliminated ``A_cc`` of the LDL^T backends) is at most ``singular_rtol``
times the largest, or when SuperLU finds an exactly zero pivot.

The backends agree to round-off: ``||x - x'|| / ||x||`` of the order of
``cond(A) * eps`` (tests/test_factor_backends.py compares them).  The
packages are imported at the first factorisation, not with pwl.
"""
from __future__ import annotations

import functools
import os
from collections.abc import Callable
from importlib.util import find_spec
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from pwl.errors import PwlInputError
from pwl.tolerances import SYMMETRY_RTOL

__all__ = ["BACKENDS", "ENV", "BaseFactor", "available", "choose", "factorize", "SPLU_OPTIONS"]

#: The names :func:`choose` accepts; ``"auto"`` is the fastest one installed.
BACKENDS = ("auto", "cholmod", "qdldl", "superlu")
#: The environment variable that picks the backend when no argument does.
ENV = "PWL_FACTOR"
#: The package that provides each backend, and how to install it.
_PACKAGES = {"cholmod": ("sksparse", "pip install '.[cholmod]' (needs SuiteSparse: apt-get install "
                                     "libsuitesparse-dev)"),
             "qdldl": ("qdldl", "pip install qdldl"),
             "superlu": ("scipy", "pip install scipy")}

#: SuperLU's options for every factorisation: the ordering of ``A + A^T``
#: (minimum degree) and diagonal pivots preferred unless smaller than 0.1 of
#: their column's largest entry (threshold partial pivoting, so any
#: nonsingular matrix is factorised stably).  The stiffness matrices are
#: symmetric (or nearly: a prescribed wall's constraint row), and for them this
#: gives less than half the fill of the column ordering ``COLAMD`` of plain
#: partial pivoting (1600 and 6400 disks, all-stick stiffness: fill
#: 563k -> 266k and 3.16M -> 1.44M entries).
SPLU_OPTIONS = {"permc_spec": "MMD_AT_PLUS_A", "diag_pivot_thresh": 0.1,
                "options": {"SymmetricMode": True}}


class _NotDefinite(Exception):
    """The matrix is not symmetric positive definite: SuperLU takes it."""


@functools.cache
def available() -> dict[str, bool]:
    """Which backends can be used here (their package is importable; looked up once).

    Returns
    -------
    dict
        ``{name: importable}`` for ``"cholmod"``, ``"qdldl"``, ``"superlu"``.
    """
    out = {}
    for name, (module, _) in _PACKAGES.items():
        try:
            out[name] = find_spec(module) is not None
        except (ImportError, ValueError):
            out[name] = False
    if out["cholmod"]:
        try:
            import sksparse.cholmod  # noqa: F401  (the package may be there without its compiled module)
        except ImportError:
            out["cholmod"] = False
    return out


def choose(backend: str | None = None) -> str:
    """The backend to use: ``backend``, else ``$PWL_FACTOR``, else the fastest installed.

    Parameters
    ----------
    backend : str or None
        One of :data:`BACKENDS`, or None to read :data:`ENV`.

    Returns
    -------
    str
        ``"cholmod"``, ``"qdldl"`` or ``"superlu"``.

    Raises
    ------
    PwlInputError
        An unknown name, or a named backend whose package is not installed.
    """
    field = "backend"
    if backend is None:
        backend, field = os.environ.get(ENV, "").strip().lower() or "auto", ENV
    if backend not in BACKENDS:
        raise PwlInputError(field, f"unknown factor {backend!r}", f"use one of {', '.join(BACKENDS)}")
    have = available()
    if backend == "auto":
        return next(name for name in ("cholmod", "qdldl", "superlu") if have[name])
    if not have[backend]:
        raise PwlInputError(field, f"factor {backend!r} is not installed here (no module "
                                   f"{_PACKAGES[backend][0]!r})",
                            f"{_PACKAGES[backend][1]}, or unset {ENV} / choose 'auto'")
    return backend


class BaseFactor:
    """A factorisation of ``A`` (n x n): ``solve(b) = A^{-1} b``.

    Attributes
    ----------
    kind : str
        The backend that factorised ``A``: ``"cholmod"``, ``"qdldl"`` or
        ``"superlu"`` (a nonsymmetric or indefinite matrix is SuperLU's
        whichever backend was asked for).
    n : int
        Dimension.
    fill : int
        Nonzeros of the factor (``L`` of an LDL^T, ``L + U`` less the unit
        diagonal of an LU).
    pivots : ndarray, shape (n,)
        Absolute values of the pivots (the singularity test's numbers).
    """

    def __init__(self, kind: str, n: int, fill: int, pivots: np.ndarray,
                 solve: Callable[[np.ndarray], np.ndarray]) -> None:
        self.kind, self.n, self.fill, self.pivots = kind, n, fill, pivots
        self._solve = solve

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``A^{-1} b``.

        Parameters
        ----------
        b : ndarray, shape (n,) or (n, m)

        Returns
        -------
        ndarray, shape like ``b``
        """
        return self._solve(np.asarray(b, dtype=np.float64))

    def __repr__(self) -> str:
        return f"BaseFactor(kind={self.kind!r}, n={self.n}, fill={self.fill})"


def _check_pivots(pivots: np.ndarray, singular_rtol: float, kind: str) -> None:
    """Raise LinAlgError when the pivots say singular (see the module docstring)."""
    dmax = float(pivots.max()) if pivots.size else 0.0
    dmin = float(pivots.min()) if pivots.size else 0.0
    if not np.isfinite(dmax) or dmax == 0.0 or dmin <= singular_rtol * dmax:
        raise np.linalg.LinAlgError(
            f"matrix is numerically singular: smallest {kind} pivot {dmin:.3e}, "
            f"largest {dmax:.3e} (ratio <= singular_rtol={singular_rtol:g})")


def _superlu(A: sp.csc_matrix, singular_rtol: float) -> BaseFactor:
    try:
        lu = spla.splu(A, **SPLU_OPTIONS)
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise np.linalg.LinAlgError(f"sparse LU failed, matrix is singular ({exc})") from exc
    d = np.abs(lu.U.diagonal())
    _check_pivots(d, singular_rtol, "LU")
    return BaseFactor("superlu", A.shape[0], int(lu.L.nnz + lu.U.nnz - A.shape[0]), d, lu.solve)


def _ldl_qdldl(S: sp.csc_matrix) -> tuple[Callable[[np.ndarray], np.ndarray], np.ndarray, int]:
    """QDLDL of the symmetric ``S``: (solve, pivots D, fill of L)."""
    import qdldl
    try:
        solver = qdldl.Solver(sp.triu(S, format="csc"), upper=True)
    except (RuntimeError, ValueError) as exc:  # a zero pivot ("not quasi-definite"), no stored entry ("empty")
        raise _NotDefinite(str(exc)) from exc
    L, d, _ = solver.factors()

    def solve(b: np.ndarray) -> np.ndarray:
        if b.ndim == 1:
            return np.asarray(solver.solve(b))
        out = np.empty(b.shape, order="F")
        for k in range(b.shape[1]):
            out[:, k] = solver.solve(np.ascontiguousarray(b[:, k]))
        return out
    return solve, np.asarray(d, dtype=np.float64), int(L.nnz) + S.shape[0]


def _ldl_cholmod(S: sp.csc_matrix) -> tuple[Callable[[np.ndarray], np.ndarray], np.ndarray, int]:
    """CHOLMOD's simplicial LDL^T of the symmetric ``S``: (solve, pivots D, fill of L)."""
    from sksparse.cholmod import CholmodError, cholesky
    try:
        f = cholesky(S, mode="simplicial", ordering_method="amd")
    except CholmodError as exc:
        raise _NotDefinite(str(exc)) from exc
    d = np.asarray(f.D(), dtype=np.float64)
    _definite(d)  # (before L_D: CHOLMOD refuses to hand out an indefinite factor)
    L, _ = f.L_D()

    def solve(b: np.ndarray) -> np.ndarray:
        return np.asarray(f.solve_A(b))
    return solve, d, int(L.nnz)


_LDL = {"qdldl": _ldl_qdldl, "cholmod": _ldl_cholmod}


def _constrained_rows(R: sp.csr_matrix) -> np.ndarray:
    """The rows of ``R`` (canonical CSR) whose only stored nonzero is their diagonal entry."""
    nonzero = R.data != 0.0
    count = np.add.reduceat(nonzero, R.indptr[:-1]) if R.nnz else np.zeros(R.shape[0], dtype=np.intp)
    count[np.diff(R.indptr) == 0] = 0  # (reduceat gives the next row's first entry for an empty row)
    single = np.flatnonzero(count == 1)
    if single.size == 0:
        return single
    first = np.array([R.indptr[i] + int(np.flatnonzero(nonzero[R.indptr[i]:R.indptr[i + 1]])[0]) for i in single],
                     dtype=np.intp)
    return single[R.indices[first] == single]


def _symmetric(S: sp.csc_matrix) -> sp.csc_matrix:
    """``S`` if exactly symmetric, ``(S + S^T) / 2`` if symmetric to round-off
    (:data:`~pwl.tolerances.SYMMETRY_RTOL`); else raise _NotDefinite.

    ``S`` canonical CSC: it is exactly symmetric when its CSR arrays (those of
    ``S^T`` in CSC) are its own.
    """
    T = S.tocsr()
    if (np.array_equal(S.indptr, T.indptr) and np.array_equal(S.indices, T.indices)
            and np.array_equal(S.data, T.data)):
        return S
    D = S - S.T
    asym = float(abs(D).max()) if D.nnz else 0.0
    scale = float(abs(S).max()) if S.nnz else 0.0
    if not asym <= SYMMETRY_RTOL * scale:
        raise _NotDefinite(f"not symmetric (max |A - A^T| = {asym:.3e}, max |A| = {scale:.3e})")
    return sp.csc_matrix((S + S.T) * 0.5)


def _definite(d: np.ndarray) -> None:
    """Raise _NotDefinite unless every LDL^T pivot is positive and finite."""
    if not (np.all(np.isfinite(d)) and np.all(d > 0.0)):
        raise _NotDefinite("a pivot of LDL^T is not positive")


def _ldl(A: sp.csc_matrix, kind: str, singular_rtol: float) -> BaseFactor:
    """The LDL^T backend ``kind`` of ``A`` (canonical CSC) with its constrained rows eliminated
    (module docstring)."""
    n = A.shape[0]
    R = A.tocsr()
    c = _constrained_rows(R)
    if c.size == 0:
        plain, d, fill = _LDL[kind](_symmetric(A))
        _definite(d)
        _check_pivots(d, singular_rtol, "LDL^T")
        return BaseFactor(kind, n, fill, d, plain)
    s = np.setdiff1d(np.arange(n), c)
    if s.size == 0:
        raise _NotDefinite("diagonal matrix")  # (SuperLU's, for one code path)
    dc = np.asarray(R[c][:, c].diagonal(), dtype=np.float64)
    Asc = sp.csr_matrix(R[s][:, c])
    S = sp.csc_matrix(R[s][:, s])
    S.sum_duplicates()
    inner, d, fill = _LDL[kind](_symmetric(S))
    _definite(d)
    pivots = np.concatenate([np.abs(dc), d])
    _check_pivots(pivots, singular_rtol, "LDL^T")

    def solve(b: np.ndarray) -> np.ndarray:
        xc = b[c] / (dc if b.ndim == 1 else dc[:, None])
        out = np.empty(b.shape, order="F")
        out[c] = xc
        out[s] = inner(np.asarray(b[s] - Asc @ xc))
        return out
    return BaseFactor(kind, n, fill + c.size, pivots, solve)


def factorize(A: Any, singular_rtol: float, backend: str | None = None) -> BaseFactor:
    """Factorise ``A`` with the chosen backend (see the module docstring).

    Parameters
    ----------
    A : scipy.sparse matrix, shape (n, n)
        Real, square, finite.
    singular_rtol : float
        Relative pivot threshold: ``A`` is refused when its smallest pivot
        is at most this times its largest.
    backend : str or None
        One of :data:`BACKENDS`; None reads :data:`ENV` (:func:`choose`).

    Returns
    -------
    BaseFactor
        ``kind`` is the backend that factorised ``A``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``A`` is exactly or numerically singular.
    PwlInputError
        An unknown or uninstalled backend (:func:`choose`).
    """
    kind = choose(backend)
    A = sp.csc_matrix(A, dtype=np.float64)
    if kind != "superlu":
        A = A.copy()
        A.sum_duplicates()  # (canonical: sorted indices, no duplicates; in the copy)
        try:
            return _ldl(A, kind, singular_rtol)
        except _NotDefinite:
            pass
    return _superlu(A, singular_rtol)
