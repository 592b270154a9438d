"""Sparse factor of a base matrix plus low-rank (Woodbury) corrections.

Contract
--------
:class:`LowRankLU` represents a real, square, sparse, generally nonsymmetric
matrix ``A`` of shape ``(n, n)`` that changes by low-rank updates
``A <- A + U W^T`` (``U``, ``W`` of shape ``(n, r)``, typically ``r = 1`` or
``2``).  It keeps

* a sparse direct factor (:func:`pwl.linalg.backends.factorize`: CHOLMOD's or
  QDLDL's LDL^T of a symmetric positive definite matrix, else SuperLU's LU;
  the backend is chosen once, at construction, by the ``backend`` argument,
  the ``PWL_FACTOR`` environment variable or the fastest installed) of a
  *base* matrix ``A0`` (the matrix at the last refactor), and
* every correction since then, stacked as dense ``n x R`` arrays ``U``, ``W``
  so that ``A = A0 + U W^T`` (``R`` is :attr:`LowRankLU.rank`), with their
  nonzero rows gathered apart (:class:`_NonzeroRows`): the products
  ``W^T x`` reads those rows only.

Solves use the Woodbury identity, with ``Z = A0^{-1} U`` and the capacitance
``C = I + W^T Z`` (``R x R``)::

    A^{-1} b  = A0^{-1} b - Z C^{-1} W^T A0^{-1} b

``Z`` grows by one sparse solve per new column at each update.  A caller that needs
``A^{-1} U`` of the matrix before an update (to carry its own solves across
it) gets it from :meth:`LowRankLU.solve_and_update` with the update's solve
``A0^{-1} U``, at no extra sparse solve.  The low-rank change
``U W^T`` is never inverted and no dense ``n x n`` array is ever formed.

Refactor rule
-------------
The current matrix is assembled (:meth:`LowRankLU.matrix`) and factorised
afresh, dropping all corrections, when

1. ``mode="refactor"`` (the reference mode: every update refactors; it
   still computes ``Z`` and ``C`` of the new columns, one extra solve per
   column, for the singularity test below), or
2. an update would make the correction rank exceed ``max_rank`` (the new
   update is folded into the new base, so the rank restarts at 0), or
3. the condition estimate of the capacitance ``C`` exceeds
   ``max_condition``: the update made ``A`` nearly singular relative to the
   base (a ``C`` singular to working precision means ``A`` is singular: no
   refactor is attempted, see below).  The estimate is
   ``max(sigma_max(C), 1) / min(sigma_min(C), 1)``, i.e. ``np.linalg.cond(C)``
   whenever ``sigma_min <= 1 <= sigma_max`` and never less; the plain
   ``cond`` would miss a near-zero scalar capacitance (``cond`` of a 1 x 1
   matrix is always 1), and ``det A = det A0 * det C``.

Both modes, and all backends, give the same results in exact arithmetic; in
floating point they agree to roughly ``cond(A) * cond(C) * eps`` (about 1e-12
relative on well-conditioned problems).

Singularity
-----------
* A singular (or non-square) initial matrix raises
  :class:`numpy.linalg.LinAlgError` / :class:`ValueError` at construction.
* ``A`` counts as singular (with ``rtol = singular_rtol``, default 1e-12)
  when, after an update, the capacitance satisfies
  ``sigma_min(C) <= rtol * (1 + ||C - I||_F)`` (singular to working
  precision relative to the nonsingular base: ``det A = det A0 * det C``,
  and ``||C - I||`` sets the roundoff scale of ``C``), or when a
  factorisation fails: SuperLU finds an exactly zero pivot, or the
  smallest pivot (``|U_ii|`` of an LU, ``D_ii`` of an LDL^T) is at most
  ``rtol`` times the largest.  The capacitance test is checked first (it is the reliable one
  for matrices singular up to roundoff; the pivot test is a safety net) and
  is applied in both modes.
* An update that makes ``A`` singular does **not** raise: the update is
  recorded (:meth:`matrix` returns the singular matrix), :attr:`singular` is
  True, and every :meth:`solve` /
  :meth:`refactor` raises :class:`numpy.linalg.LinAlgError` with a message
  until a later update makes ``A`` nonsingular again (for instance the exact
  negation of the offending update).  No garbage is returned.

All arrays are float64.  ``matrix()`` is only as sparse as the corrections:
dense ``U``/``W`` columns give dense blocks.
"""
from __future__ import annotations

import warnings
from typing import Literal, TypeAlias, cast

import numpy as np
import numpy.typing as npt
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from pwl.linalg.backends import SPLU_OPTIONS, BaseFactor, choose, factorize
from pwl.tolerances import DEFAULT, LU_SINGULAR_RTOL

__all__ = ["LowRankLU", "SPLU_OPTIONS", "sparse_lu"]

Mode = Literal["woodbury", "refactor"]
#: A dense or scipy.sparse operand (scipy has no type stubs: its classes are ``Any`` to mypy).
MatrixLike: TypeAlias = npt.ArrayLike | sp.spmatrix | sp.sparray
_MODES = ("woodbury", "refactor")


def sparse_lu(A: sp.csc_matrix) -> spla.SuperLU:
    """``scipy.sparse.linalg.splu`` of ``A`` with :data:`SPLU_OPTIONS` (the SuperLU backend's factor)."""
    return spla.splu(A, **SPLU_OPTIONS)


def _capacitance_measures(C: np.ndarray) -> tuple[float, float]:
    """Condition estimate and singularity ratio of a capacitance matrix.

    The condition estimate is ``max(sigma_max, 1) / min(sigma_min, 1)``:
    equal to the 2-norm condition number ``np.linalg.cond(C)`` whenever
    ``sigma_min <= 1 <= sigma_max``, and never smaller.  Unlike ``cond`` it
    also flags a small scalar capacitance (rank 1, where ``cond`` is always
    1).  The singularity ratio is ``sigma_min / (1 + ||C - I||_F)``: the
    smallest singular value relative to the roundoff scale of
    ``C = I + W^T Z``.

    Parameters
    ----------
    C : ndarray, shape (R, R)

    Returns
    -------
    kappa : float
        Condition estimate; 1.0 for an empty matrix, inf if singular or not
        finite.
    ratio : float
        Singularity ratio; 1.0 for an empty matrix, 0.0 if not finite.
    """
    if C.size == 0:
        return 1.0, 1.0
    if not np.all(np.isfinite(C)):
        return float("inf"), 0.0
    s = np.linalg.svd(C, compute_uv=False)
    lo, hi = min(float(s[-1]), 1.0), max(float(s[0]), 1.0)
    kappa = hi / lo if lo > 0.0 else float("inf")
    scale = 1.0 + float(np.linalg.norm(C - np.eye(C.shape[0])))
    return kappa, float(s[-1]) / scale


def _minus_product(x: np.ndarray, Z: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``x - Z @ s``, in place in ``x`` when ``x`` is Fortran-ordered (no
    temporary of the size of ``x``: at 6400 disks and four right-hand sides
    the plain expression costs a quarter of a sparse solve)."""
    c = x[:, None] if x.ndim == 1 else x
    if c.flags.f_contiguous and c.shape[1] and c.dtype == np.float64:
        out = sla.blas.dgemm(-1.0, Z, s.reshape(Z.shape[1], c.shape[1]), beta=1.0, c=c, overwrite_c=True)
        if np.shares_memory(out, c):
            return x
        return out.reshape(x.shape)
    return x - Z @ s


class _NonzeroRows:
    """The rows of the correction columns (``U`` or ``W``) that hold nonzeros.

    Each correction column has a handful of nonzeros (a contact's normal and
    tangent, a pin), so ``W^T x`` needs ``x`` at those rows only:
    :meth:`product_t` gathers them instead of reading the dense ``n x R``
    block (at 6400 disks, R = 64, that read costs 5 % of a sparse solve).
    """

    def __init__(self) -> None:
        self.rows = np.zeros(0, dtype=np.intp)
        self.block = np.zeros((0, 0))  # the correction block at ``rows``, shape (len(rows), R)

    def append(self, X: np.ndarray, R: int) -> None:
        """Take the columns ``:R`` of ``X`` (n, cap), the last ones new."""
        k = self.block.shape[1]
        new = np.flatnonzero(np.any(X[:, k:R] != 0.0, axis=1))
        rows = np.union1d(self.rows, new)
        if rows.size != self.rows.size:
            self.rows = rows
            self.block = np.ascontiguousarray(X[rows, :R])
        else:
            self.block = np.hstack([self.block, X[rows, k:R]])

    def product_t(self, x: np.ndarray, first: int = 0) -> np.ndarray:
        """``X[:, first:R].T @ x`` for x of shape (n,) or (n, m)."""
        return self.block[:, first:].T @ x[self.rows]


def _grown(buf: np.ndarray, cap: int) -> np.ndarray:
    """Copy of ``buf`` (n, c) with room for ``cap`` columns, F order."""
    new = np.empty((buf.shape[0], cap), order="F")
    new[:, : buf.shape[1]] = buf
    return new


class LowRankLU:
    """Sparse LU of a base matrix plus stacked low-rank corrections.

    Represents ``A = A0 + U W^T`` and solves with ``A`` and ``A^T`` by the
    Woodbury identity (see the module docstring for the full contract and
    the refactor rule).

    Parameters
    ----------
    A0 : scipy.sparse matrix or array_like, shape (n, n)
        Initial matrix (real, square, nonsingular).  It is copied.
    max_rank : int, default 64
        Largest correction rank kept before refactoring.
    max_condition : float, default 1e8
        Largest accepted condition estimate of the capacitance matrix
        ``C = I + W^T A0^{-1} U``: ``max(sigma_max, 1) / min(sigma_min, 1)``,
        computed at each update by a small SVD.
    mode : {"woodbury", "refactor"}, default "woodbury"
        ``"refactor"`` refactors at every update (the reference mode).
    singular_rtol : float, default 1e-12
        Relative threshold below which a matrix counts as singular, for the
        capacitance and the factor's pivots (see the module docstring; 0
        keeps only exact singularity).
    backend : {"auto", "cholmod", "qdldl", "superlu"} or None, default None
        The factor of the base matrix (:mod:`pwl.linalg.backends`); None
        reads the ``PWL_FACTOR`` environment variable, and ``"auto"`` (its
        default) takes the fastest installed.  The LDL^T backends hand a
        nonsymmetric or indefinite matrix to SuperLU.

    Raises
    ------
    ValueError
        If ``A0`` is not square / finite or an option is invalid.
    pwl.errors.PwlInputError
        If ``backend`` (or ``PWL_FACTOR``) is unknown or not installed.
    numpy.linalg.LinAlgError
        If ``A0`` is singular.
    """

    def __init__(self, A0: MatrixLike, *, max_rank: int = DEFAULT.refactor_rank,
                 max_condition: float = DEFAULT.refactor_condition, mode: Mode = "woodbury",
                 singular_rtol: float = LU_SINGULAR_RTOL, backend: str | None = None) -> None:
        if mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
        if int(max_rank) < 0 or not max_condition >= 1.0 or singular_rtol < 0:
            raise ValueError("need max_rank >= 0, max_condition >= 1, "
                             "singular_rtol >= 0")
        A = sp.csc_matrix(A0, dtype=np.float64, copy=True)
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
            raise ValueError(f"A0 must be square and non-empty, got {A.shape}")
        if not np.all(np.isfinite(A.data)):
            raise ValueError("A0 has non-finite entries")
        self._n = A.shape[0]
        self._mode, self._max_rank = mode, int(max_rank)
        self._max_condition = float(max_condition)
        self._singular_rtol = float(singular_rtol)
        self._backend = choose(backend)
        try:
            self._lu: BaseFactor = factorize(A, singular_rtol, self._backend)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(
                f"LowRankLU: initial matrix is singular: {exc}") from exc
        self._base = A
        self._n_refactors = 0
        self._error: str | None = None
        self._U, self._W, self._Z = (
            np.empty((self._n, 0), order="F") for _ in range(3))
        self._reset_corrections()

    # ------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Matrix dimension ``n``."""
        return self._n

    @property
    def mode(self) -> str:
        """``"woodbury"`` or ``"refactor"``."""
        return self._mode

    @property
    def rank(self) -> int:
        """Current total correction rank ``R`` (columns of ``U``)."""
        return self._R

    @property
    def backend(self) -> str:
        """The backend that factorised the current base matrix (``"cholmod"``,
        ``"qdldl"`` or ``"superlu"``; :mod:`pwl.linalg.backends`)."""
        return self._lu.kind

    @property
    def n_refactors(self) -> int:
        """Number of refactorisations since construction (not counting it)."""
        return self._n_refactors

    @property
    def singular(self) -> bool:
        """True when the current matrix was found singular (solves raise)."""
        return self._error is not None

    def __repr__(self) -> str:
        return (f"LowRankLU(n={self._n}, rank={self._R}, mode={self._mode!r}, backend={self.backend!r}, "
                f"n_refactors={self._n_refactors}, singular={self.singular})")

    # ---------------------------------------------------------------- public
    def update(self, U: MatrixLike, W: MatrixLike, *, _base_solve: np.ndarray | None = None) -> None:
        """Apply ``A <- A + U W^T``.

        Parameters
        ----------
        U, W : ndarray or scipy.sparse matrix, shape (n,) or (n, r)
            Correction factors (stored dense); ``r = 0`` is a no-op.

        Notes
        -----
        May refactor (see the refactor rule).  Never raises for a singular
        result: :attr:`singular` becomes True and solves raise instead.
        """
        Uc, Wc = self._as_columns(U, "U"), self._as_columns(W, "W")
        if Uc.shape[1] != Wc.shape[1]:
            raise ValueError(f"U and W need the same number of columns, got "
                             f"{Uc.shape[1]} and {Wc.shape[1]}")
        if Uc.shape[1] == 0:
            return
        self._append(Uc, Wc)
        self._sync(_base_solve)
        if self._cap_ratio <= self._singular_rtol:
            self._error = (
                "LowRankLU: the update made the matrix singular relative to "
                f"the base (capacitance sigma_min / (1 + ||C - I||) = "
                f"{self._cap_ratio:.3e} <= singular_rtol="
                f"{self._singular_rtol:g}, rank {self._R})")
        elif (self._mode == "refactor" or self._R > self._max_rank
              or self._cond > self._max_condition):
            self._try_refactor()
        else:
            self._error = None

    def solve_and_update(self, U: MatrixLike, W: MatrixLike) -> np.ndarray:
        """``A^{-1} U`` for the current ``A``, then :meth:`update` with ``(U, W)``.

        The two share one solve with the base factor (the update needs
        ``A0^{-1} U`` for its capacitance), so this costs one solve less
        than :meth:`solve` followed by :meth:`update`; the numbers are the
        same.

        Parameters
        ----------
        U, W : ndarray, shape (n,) or (n, r)

        Returns
        -------
        ndarray, shape (n, r)
            ``A^{-1} U`` before the update.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the current matrix (before the update) is singular.
        """
        Uc, Wc = self._as_columns(U, "U"), self._as_columns(W, "W")
        self._check_nonsingular()
        x = self._lu.solve(Uc)
        R = self._R
        out = x
        if R:
            s = sla.lu_solve(self._C_lu, self._w_rows.product_t(x), check_finite=False)
            out = _minus_product(x.copy(order="F"), self._Z[:, :R], s)
        self.update(Uc, Wc, _base_solve=x)
        return out

    def solve(self, b: MatrixLike) -> np.ndarray:
        """Solve ``A x = b``.

        Parameters
        ----------
        b : array_like, shape (n,) or (n, m)

        Returns
        -------
        ndarray, shape like ``b``
            ``A^{-1} b``.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the current matrix is singular.
        """
        b = self._as_rhs(b)
        self._check_nonsingular()
        x = self._lu.solve(b)
        R = self._R
        if R == 0:
            return x
        s = sla.lu_solve(self._C_lu, self._w_rows.product_t(x), check_finite=False)
        return _minus_product(x, self._Z[:, :R], s)

    def matrix(self) -> sp.csc_matrix:
        """The current matrix ``A0 + U W^T`` assembled.

        Returns
        -------
        scipy.sparse.csc_matrix, shape (n, n)
            A new matrix (explicit zeros removed); as sparse as the
            corrections allow.
        """
        R = self._R
        if R == 0:
            A = self._base.copy()
        else:
            Us = sp.csc_matrix(self._U[:, :R])
            Ws = sp.csc_matrix(self._W[:, :R])
            A = sp.csc_matrix(self._base + Us @ Ws.T)
        A.sum_duplicates()
        A.eliminate_zeros()
        return A

    def refactor(self) -> None:
        """Factorise the current matrix and drop all corrections.

        Raises
        ------
        numpy.linalg.LinAlgError
            If the current matrix is singular (the state is kept: the
            corrections stay and :attr:`singular` is True).  Not retried
            once :attr:`singular` is True.
        """
        self._check_nonsingular()
        if not self._try_refactor():
            raise np.linalg.LinAlgError(self._error)

    # -------------------------------------------------------------- internal
    def _reset_corrections(self) -> None:
        """Drop corrections (keep buffers)."""
        self._R = self._nz = 0
        self._w_rows = _NonzeroRows()
        self._C = np.eye(0)
        self._C_lu: tuple[np.ndarray, np.ndarray] | None = None
        self._cond, self._cap_ratio = 1.0, 1.0

    def _as_columns(self, X: MatrixLike, name: str) -> np.ndarray:
        """``X`` as a finite float64 array of shape (n, r)."""
        if sp.issparse(X):
            X = cast(sp.spmatrix, X).toarray()
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            X = X[:, None]
        if X.ndim != 2 or X.shape[0] != self._n:
            raise ValueError(f"{name} must have shape (n,) or (n, r) with "
                             f"n={self._n}, got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{name} has non-finite entries")
        return X

    def _as_rhs(self, b: MatrixLike) -> np.ndarray:
        """``b`` as a float64 array of shape (n,) or (n, m)."""
        b = np.asarray(cast(sp.spmatrix, b).toarray() if sp.issparse(b) else b, dtype=np.float64)
        if b.ndim not in (1, 2) or b.shape[0] != self._n:
            raise ValueError(f"right-hand side must have shape (n,) or (n, m) "
                             f"with n={self._n}, got {b.shape}")
        return b

    def _check_nonsingular(self) -> None:
        """Raise LinAlgError if the current matrix was found singular."""
        if self._error is not None:
            raise np.linalg.LinAlgError(self._error)

    def _append(self, U: np.ndarray, W: np.ndarray) -> None:
        """Append correction columns, growing the buffers if needed."""
        R, r = self._R, U.shape[1]
        cap = self._U.shape[1]
        if R + r > cap:
            new_cap = max(R + r, 2 * cap, 4)
            self._U, self._W, self._Z = (
                _grown(buf, new_cap)
                for buf in (self._U, self._W, self._Z))
        self._U[:, R:R + r] = U
        self._W[:, R:R + r] = W
        self._R = R + r
        self._w_rows.append(self._W, R + r)

    def _sync(self, base_solve: np.ndarray | None = None) -> None:
        """Extend ``Z`` and the capacitance ``C`` to all ``R`` columns
        (``base_solve``: ``A0^{-1}`` of the new columns, when known)."""
        k, R = self._nz, self._R
        if k == R:
            return
        if base_solve is not None and base_solve.shape[1] == R - k:
            Znew = base_solve
        else:
            Znew = self._lu.solve(self._U[:, k:R])
        self._Z[:, k:R] = Znew
        WtZ = self._w_rows.product_t(Znew)  # (W^T Znew), shape (R, R - k)
        C = np.empty((R, R))
        C[:k, :k] = self._C
        C[:, k:] = WtZ
        C[k:, k:] += np.eye(R - k)
        C[k:, :k] = self._w_rows.product_t(self._Z[:, :k], first=k)
        self._C, self._nz = C, R
        self._factor_capacitance()

    def _factor_capacitance(self) -> None:
        """Condition estimate and (if acceptable) LU of ``C``."""
        self._cond, self._cap_ratio = _capacitance_measures(self._C)
        self._C_lu = None
        if self._cond <= self._max_condition:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", sla.LinAlgWarning)
                self._C_lu = sla.lu_factor(self._C, check_finite=False)

    def _try_refactor(self) -> bool:
        """Refactor the current matrix; on failure record the error.

        Returns
        -------
        bool
            True on success; False if the current matrix is singular (the
            base factorisation and corrections are then kept unchanged).
        """
        A = self.matrix()
        try:
            lu = factorize(A, self._singular_rtol, self._backend)
        except np.linalg.LinAlgError as exc:
            self._error = (f"LowRankLU: the current matrix (base plus rank-"
                           f"{self._R} correction) is singular: {exc}")
            return False
        self._base, self._lu = A, lu
        self._reset_corrections()
        self._n_refactors += 1
        self._error = None
        return True
