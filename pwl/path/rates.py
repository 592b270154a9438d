"""The rate problem: velocities of a piece for given statuses, and the status LCP.

Contract
--------
:class:`RateSolver` keeps a :class:`~pwl.linalg.factor.LowRankLU` of the all-stick
stiffness ``H_e`` (docs/theory.md) for the current closed set and
caches ``v_e = H_e^{-1} gdot`` and ``z_a = H_e^{-1} ct[:, a]``.  With slip
rates ``xi`` of the sliding contacts as unknowns

    H_e v = dir * gdot + sum_b s_b Kt_b ct_b xi_b,    Vs_a = P_a . v,
    P_a = (mu Kn / Kt)_a cn_a + s_a ct_a,

so ``w = dFs/dtau / Kt = q + M xi`` with ``q = -P^T v_e dir`` and
``M = I - P^T H_e^{-1} Q``.  Opening or closing a contact is a rank-2 update
of ``H_e``; a stick/slip flip changes only which columns enter ``M``, so the
LU is never touched by friction.  ``tau`` is the path parameter
(``|d dsig|``), ``dir = +-1`` the loading direction, so every rate here is
per unit of *travelled* load and ``Vs >= 0`` means "slides forward".

Closed contacts on a *dynamic rattler* (:meth:`pwl.system.model.Model.structure`)
carry no force; the rattler is carried along by them (:meth:`RateSolver.carry`).

A singular capacitance ``M_BB`` (a disk whose closed contacts all slide has a
free rotation: H is singular although the forces are determined) is solved
for non-negative slip rates (:func:`scipy.optimize.nnls`; the minimum-norm
point can slide a contact backwards), which fixes the free rotation; the
forces do not depend on the choice.

The shortcuts of this module give the very floating-point numbers of the
plain computation (tests/test_rates.py checks them bit for bit): ``q`` and
``M`` come from the rows ``a`` of ``cn^T``, ``ct^T`` only (:class:`_CsrRows`,
the same sums in the same order as scipy's sparse products) and are kept for
every variable seen since ``H_e`` last changed (:class:`_LcpCache`: each
entry belongs to one variable pair), the slip-rate
capacitance is screened by a condition estimate before its SVD
(:func:`_regular_lu`, the same decision) and the last carry is kept,
with the last few carry maps (:class:`Carry`, built once per carried set).
"""
from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.linalg import blas, lapack

from pwl.errors import DegeneracyWarning
from pwl.linalg.factor import LowRankLU, Mode
from pwl.system.contacts import OPEN, SLIP, STICK
from pwl.system.model import Model
from pwl.tolerances import CAPACITANCE_CONDITION, DEFAULT, LSTSQ_RCOND, SCREEN_MARGIN

__all__ = ["Carry", "Rates", "RateSolver", "carry", "clusters", "csr_rows"]

#: ``block(rows_a, rows_s, cols_a, cols_s) -> (q_rows, B)`` of :meth:`_LcpCache.take`.
_Block = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
#: ``(row position, column, value)`` of the nonzeros of some rows (:func:`_row_entries`).
_Entries = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Rates:
    """Rates of one piece, per unit travelled load tau.

    Attributes
    ----------
    v : ndarray, shape (n_dof,)
    vn, vt : ndarray, shape (M,)
        ``V = c^T v`` split in normal and tangential parts (Eq. 13).
    ddt : ndarray, shape (M,)
        ``dDt/dtau``: ``vt`` sticking, ``-mu Kn/Kt sgnDt vn`` sliding
        (Eq. 8), 0 open.
    direction : float
        +1 loading, -1 unloading.
    """

    v: np.ndarray
    vn: np.ndarray
    vt: np.ndarray
    ddt: np.ndarray
    direction: float


def _columns(A: sp.csc_matrix, a: Sequence[int] | np.ndarray) -> np.ndarray:
    """Columns ``a`` of a CSC matrix as a dense Fortran array, shape (n, len(a)).

    The same numbers as ``A[:, a].toarray()`` without scipy's sparse
    indexing, which built a new matrix per call (a tenth of the LCP data's
    time at 400 disks).
    """
    col, row, val = _row_entries(A, np.asarray(a, dtype=np.int64))  # (CSC columns are CSR rows)
    out = np.zeros((A.shape[0], len(a)), order="F")
    out[row, col] = val
    return out


def _regular_lu(M: np.ndarray, pivot: float) -> tuple[np.ndarray, np.ndarray] | None:
    """LAPACK's ``(lu, piv)`` of ``M`` when ``1 / cond_2(M) >= pivot`` is
    beyond doubt, else None ("not decided here": the caller computes
    ``cond`` by an SVD).

    ``cond_2(M) <= k cond_1(M)`` for k x k, and ``gecon`` estimates
    ``cond_1`` from the LU in O(k^2) (Higham's method, an underestimate that
    is almost always within a factor 3).  The screen passes when ``k`` times
    ten times the estimate is below ``SCREEN_MARGIN / pivot`` (:data:`pwl.tolerances.SCREEN_MARGIN`): decisions at
    the threshold, where the factor matters, go to the SVD.  The LU is the
    one the slip rates are then solved with: one factorisation instead of an
    inverse for a Frobenius bound (``2 k^3`` flops) and a solve beside it.
    """
    k = M.shape[0]
    lu, piv, info = lapack.dgetrf(M)
    if info != 0:
        return None  # an exactly zero pivot, or a bad argument
    with np.errstate(over="ignore", invalid="ignore"):
        rcond, info = lapack.dgecon(lu, float(np.abs(M).sum(axis=0).max()), norm="1")
        regular = info == 0 and rcond > 0 and 10.0 * k / rcond * pivot < SCREEN_MARGIN
    return (lu, piv) if regular else None


#: :meth:`RateSolver.carry` keeps this many carry maps (:class:`Carry`): in
#: a 400-disk cycle, four in five carries reuse one of the last eight.
_CARRY_OPERATORS = 8



class _CsrRows:
    """Rows of a CSR matrix, multiplied without forming the full product.

    ``product_t(rows, X.T)`` is ``(T @ X)[rows].T`` with the same numbers as
    scipy's full product: each row's nonzeros are summed in CSR order,
    starting from 0, as ``csr_matvec`` and ``csr_matvecs`` do.  Its cost is
    that of the rows asked for (the LCP needs a few rows of ``cn^T Z``, the
    full product has one per contact).  The nonzeros are kept padded to the
    longest row: ``cols``, ``vals`` of shape (M, width), ``count`` (M,);
    ``valid`` (M, width) marks the nonzeros, and ``ends`` is ``cols`` with
    the padding at column ``n`` (one past the last), for marking the
    columns that rows touch without a compress.
    """

    def __init__(self, T: sp.csr_matrix) -> None:
        count = np.diff(T.indptr)
        width = int(count.max(initial=0))
        self.count = count
        self.n = int(T.shape[1])
        self.cols = np.zeros((count.size, width), dtype=T.indices.dtype)
        self.vals = np.zeros((count.size, width))
        for p in range(width):
            has = count > p
            self.cols[has, p] = T.indices[T.indptr[:-1][has] + p]
            self.vals[has, p] = T.data[T.indptr[:-1][has] + p]
        self.valid = np.arange(width) < count[:, None]
        self.ends = np.where(self.valid, self.cols, self.n)

    def dense_t(self, rows: np.ndarray) -> np.ndarray:
        """``T[rows].T`` as a dense Fortran array, shape (n, len(rows)): the
        columns ``rows`` of ``T^T`` (the same numbers as :func:`_columns` of it)."""
        valid = self.valid[rows]
        out = np.zeros((self.n, rows.size), order="F")
        out[self.cols[rows][valid], valid.nonzero()[0]] = self.vals[rows][valid]
        return out

    def nonzero_cols(self, rows: np.ndarray) -> np.ndarray:
        """Columns of the nonzeros of the given rows (unsorted, repeated)."""
        cols, count = self.cols[rows], self.count[rows]
        return cols[np.arange(cols.shape[1]) < count[:, None]]

    def product_t(self, rows: np.ndarray, XT: np.ndarray, where: np.ndarray | None = None) -> np.ndarray:
        """``((T @ XT.T)[rows]).T``, shape (k, len(rows)), for XT of shape (k, n) (or (n,)).

        The transposed layout gathers from the contiguous rows of ``XT``
        (one solve each).  With ``where`` (sorted, containing the
        :meth:`nonzero_cols` of the rows) ``XT`` holds only the columns
        ``where`` of the full operand.
        """
        cols, vals = self.cols[rows], self.vals[rows]
        if where is not None:
            cols = np.searchsorted(where, cols)  # (a padding entry lands anywhere: its value is 0)
        # one gather and a sum along the padded rows: a row of c has at most six
        # nonzeros, and numpy adds fewer than eight terms in order, so each
        # row's products are added in CSR order, then exact zeros
        return (XT[..., cols] * vals).sum(axis=-1)


def csr_rows(model: Model) -> tuple[_CsrRows, _CsrRows]:
    """The padded rows of ``cn^T`` and ``ct^T`` (:class:`_CsrRows`) that a
    :class:`RateSolver` multiplies with; they depend on the model only, so a
    caller that builds several solvers builds them once."""
    return _CsrRows(model.cnT), _CsrRows(model.ctT)


class _SolveBlock:
    """Cached solves ``z_a = H_e^{-1} ct[:, a]``, the columns of one block.

    ``block[:, col[a]]`` holds ``z_a`` (Fortran order, so each is
    contiguous); ``block`` has spare columns, the first ``k`` are in use.
    ``used`` records the contacts asked for since the last :meth:`keep`:
    an update of ``H_e`` carries those and drops the rest.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.clear()

    def clear(self) -> None:
        self.block = np.empty((self.n, 0), order="F")
        self.col: dict[int, int] = {}
        self.used: set[int] = set()

    def columns(self, a: list[int], solve: Callable[[list[int]], np.ndarray]) -> list[int]:
        """Column indices of the contacts ``a``; ``solve(missing)`` gives the
        solves not cached yet, shape (n, len(missing))."""
        missing = [b for b in dict.fromkeys(a) if b not in self.col]
        if missing:
            k = len(self.col)
            if k + len(missing) > self.block.shape[1]:
                grown = np.empty((self.n, max(2 * self.block.shape[1], k + len(missing), 8)), order="F")
                grown[:, :k] = self.block[:, :k]
                self.block = grown
            self.block[:, k:k + len(missing)] = solve(missing)
            self.col.update((b, k + n) for n, b in enumerate(missing))
        self.used.update(a)
        return [self.col[b] for b in a]

    def used_keys(self) -> list[int]:
        """The cached contacts used since the last :meth:`keep`, in column order."""
        return [b for b in self.col if b in self.used]

    def keep(self, keys: list[int]) -> np.ndarray:
        """Keep only ``keys`` (cached contacts, in column order) and return
        their solves, the block's leading columns, a Fortran-contiguous view
        to update in place (the block is compacted, in place, only when some
        columns go)."""
        idx = [self.col[b] for b in keys]
        if idx != list(range(len(self.col))):
            if all(i < j for i, j in zip(idx, idx[1:])):
                # each kept column moves forward (idx ascending: i >= t), in place: a
                # gathered copy allocated a new n_dof x k array per update, whose page
                # faults cost 3x these moves at 6400 disks
                for t, i in enumerate(idx):
                    if i != t:
                        self.block[:, t] = self.block[:, i]
            else:
                self.block = np.asfortranarray(self.block[:, idx])
            self.col = {b: n for n, b in enumerate(keys)}
        self.used = set()
        return self.block[:, :len(keys)]


class _LcpCache:
    """``q`` (direction +1) and ``M`` of the friction LCP over every variable
    (contact, branch) asked for since ``H_e`` last changed.

    ``M`` is only ever sliced, so a status flip or a new near-critical
    contact costs the rows and columns of the new variables, not a new
    k x k matrix.  Arrays have spare room: the first ``n`` entries are in
    use.  Beyond ``MAX_VARIABLES`` it starts afresh (memory stays bounded).
    """

    MAX_VARIABLES = 2048

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.index: dict[tuple[int, float], int] = {}
        self.a, self.s = np.zeros(0, dtype=int), np.zeros(0)
        self.q, self.M = np.zeros(0), np.zeros((0, 0))

    def take(self, a: np.ndarray, s: np.ndarray, block: _Block) -> list[int]:
        """Positions of the variables (a, s), the new ones computed with
        ``block(rows_a, rows_s, cols_a, cols_s) -> (q_rows, B)``."""
        pairs = list(zip(a.tolist(), s.tolist()))
        new = [p for p in dict.fromkeys(pairs) if p not in self.index]
        if new:
            if len(self.index) + len(new) > self.MAX_VARIABLES:
                self.clear()
                new = list(dict.fromkeys(pairs))
            self._extend(new, block)
        return [self.index[p] for p in pairs]

    def _extend(self, new: list[tuple[int, float]], block: _Block) -> None:
        n0, n1 = len(self.index), len(self.index) + len(new)
        na = np.array([p[0] for p in new], dtype=int)
        ns = np.array([p[1] for p in new], dtype=float)
        if n1 > self.q.size:
            cap = max(2 * self.q.size, n1, 64)
            q, M, a, s = np.zeros(cap), np.zeros((cap, cap)), np.zeros(cap, dtype=int), np.zeros(cap)
            q[:n0], M[:n0, :n0], a[:n0], s[:n0] = self.q[:n0], self.M[:n0, :n0], self.a[:n0], self.s[:n0]
            self.q, self.M, self.a, self.s = q, M, a, s
        self.a[n0:n1], self.s[n0:n1] = na, ns
        q_new, B = block(na, ns, self.a[:n1], self.s[:n1])  # new rows, all columns
        self.q[n0:n1] = q_new
        self.M[n0:n1, :n1] = -B
        diag = np.arange(n0, n1)
        self.M[diag, diag] = 1.0 - B[diag - n0, diag]
        if n0:
            self.M[:n0, n0:n1] = -block(self.a[:n0], self.s[:n0], na, ns)[1]  # old rows, new columns
        self.index.update((p, n0 + k) for k, p in enumerate(new))


class RateSolver:
    """Factor of ``H_e`` and the cached solves that the rates and the LCP need.

    ``rows``: :func:`csr_rows` of the model, when the caller keeps them.
    """

    def __init__(self, model: Model, status: np.ndarray, *, mode: Mode = "woodbury",
                 max_rank: int = DEFAULT.refactor_rank, max_condition: float = DEFAULT.refactor_condition,
                 pivot: float = DEFAULT.pivot, rows: tuple[_CsrRows, _CsrRows] | None = None) -> None:
        self.model = model
        self.mode = mode
        self.pivot = pivot
        self.where: tuple[int, float] = (-1, float("nan"))  # (event, load) for warnings, set by the solver
        self._closed = status != OPEN
        self._effective, pinned, self.rattler = model.structure(self._closed)
        self._pins = set(pinned.tolist())
        self.lu = LowRankLU(model.elastic_stiffness(self._closed), mode=mode, max_rank=max_rank,
                            max_condition=max_condition)
        self._ve: np.ndarray | None = None
        self._z = _SolveBlock(model.dofs.n_dof)
        self._lcp = _LcpCache()
        self._rows_n, self._rows_t = rows if rows is not None else csr_rows(model)
        with np.errstate(divide="ignore", invalid="ignore"):  # (``-mu Kn / Kt``, Eq. 8; 1 for Kt = 0)
            self._slip_coef = -model.mu * model.kn / np.where(model.kt > 0, model.kt, 1.0)
        self._carried: tuple[tuple[bytes, bytes, bytes], np.ndarray] | None = None  # (key, result) of the last carry
        self._carry_ops: dict[tuple[bytes, bytes], Carry] = {}  # the last few carry maps, oldest first

    # -- H_e updates ---------------------------------------------------------
    @property
    def effective(self) -> np.ndarray:
        """Contacts that are closed in H_e (closed and not touching a dynamic rattler)."""
        return self._effective

    def set_closed(self, contacts: npt.ArrayLike, closed: bool | np.ndarray) -> None:
        """Open or close contacts: rank-2 updates of H_e per contact, plus pin changes."""
        new = self._closed.copy()
        new[np.asarray(contacts, dtype=int)] = closed
        if np.array_equal(new, self._closed):
            return
        m = self.model
        effective, pinned, rattler = m.structure(new)
        cols_u: list[np.ndarray] = []
        cols_w: list[np.ndarray] = []
        change = np.flatnonzero(effective != self._effective)
        if change.size:  # columns (cn_a, ct_a) per contact, weighted by +-(kn_a, kt_a)
            sign = np.where(effective[change], 1.0, -1.0)
            U = np.empty((m.dofs.n_dof, 2 * change.size), order="F")
            U[:, 0::2], U[:, 1::2] = self._rows_n.dense_t(change), self._rows_t.dense_t(change)
            W = U * np.column_stack([sign * m.kn[change], sign * m.kt[change]]).ravel()
            if m.strain_controlled:
                U[m.dofs.top] = 0.0  # keep the constraint row of the prescribed top wall
            cols_u.append(U)
            cols_w.append(W)
        pins = set(pinned.tolist())
        for dof, pin_sign in [(d, 1.0) for d in pins - self._pins] + [(d, -1.0) for d in self._pins - pins]:
            e = np.zeros((m.dofs.n_dof, 1))
            e[dof] = 1.0
            cols_u.append(e)
            cols_w.append(pin_sign * m.pin_stiffness * e)
        self._closed, self._effective, self._pins, self.rattler = new, effective, pins, rattler
        if cols_u:
            self._lcp.clear()
            self._update(np.hstack(cols_u), np.hstack(cols_w))

    def _update(self, U: np.ndarray, W: np.ndarray) -> None:
        """``H_e <- H_e + U W^T``, the cached solves carried across (Woodbury).

        ``x' = x - (H_e^{-1} U) (I + W^T H_e^{-1} U)^{-1} W^T x`` costs r
        solves instead of one per cached column, and those r solves are the
        ones the factor's own update needs (:meth:`LowRankLU.solve_and_update`).
        Only the columns used since the previous update are carried (the
        sliding contacts, mostly), so the cache stays small.  The reference
        mode (``refactor``) and an update that makes the capacitance nearly
        singular drop the cache instead.
        """
        keys = self._z.used_keys()  # carry only what was used since
        if self.mode == "refactor" or (not keys and self._ve is None) or self.lu.singular:
            # (a singular H_e, left by an assignment the consistency step rejected,
            # has no solves to carry: the next update may well undo it)
            self._ve = None
            self._z.clear()
            self.lu.update(U, W)
            return
        Zu = self.lu.solve_and_update(U, W)
        C = np.eye(U.shape[1]) + W.T @ Zu
        if np.linalg.cond(C) > CAPACITANCE_CONDITION:
            self._ve = None
            self._z.clear()
            return
        rows = np.flatnonzero(np.any(W != 0.0, axis=1))  # W^T x needs x at W's few rows only
        Wr = W[rows]
        if self._ve is not None:
            self._ve = self._ve - Zu @ np.linalg.solve(C, Wr.T @ self._ve[rows])
        X = self._z.keep(keys)
        if X.shape[1]:  # X -= Zu S in place (the block is n_dof x k; no temporary of its size)
            S = np.linalg.solve(C, Wr.T @ X[rows])
            out = blas.dgemm(-1.0, Zu, S, beta=1.0, c=X, overwrite_c=True)
            if not np.shares_memory(out, X):  # (dgemm copies a c it cannot overwrite)
                X[...] = out

    # -- cached solves -------------------------------------------------------
    def v_elastic(self) -> np.ndarray:
        """``H_e^{-1} gdot``, shape (n_dof,)."""
        if self._ve is None:
            self._ve = self.lu.solve(self.model.gdot)
        return self._ve

    def z(self, a: int) -> np.ndarray:
        """``H_e^{-1} ct[:, a]``, shape (n_dof,): a view of the cache, valid
        until the next update of ``H_e``."""
        col = self._z.columns([a], self._solve_ct)[0]
        return self._z.block[:, col]

    def zs(self, a: np.ndarray) -> list[int]:
        """Column indices of the solves ``z_b``, b in ``a``, in ``self._z.block``
        (the missing ones solved together, in one multi-column solve)."""
        return self._z.columns(a.tolist(), self._solve_ct)

    def tangential_solves(self, a: np.ndarray) -> np.ndarray:
        """``H_e^{-1} ct[:, a]``, shape (n_dof, len(a)): a copy from the cache (:meth:`zs`)."""
        cols = self.zs(a)  # (first: it may grow the block; zs marks them used, so they are carried too)
        return self._z.block[:, cols]

    def _solve_ct(self, a: list[int]) -> np.ndarray:
        return self.lu.solve(self._rows_t.dense_t(np.asarray(a, dtype=np.intp)))

    # -- slip variables --------------------------------------------------------
    def p_dot(self, a: np.ndarray, s: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``P_a . x`` for variables (a, s), x shape (n_dof,) or (n_dof, k),
        from the full products ``cn^T x``, ``ct^T x`` (rows ``a`` taken)."""
        m = self.model
        ratio = m.mu[a] * m.kn[a] / m.kt[a]
        n, t = (m.cnT @ x)[a], (m.ctT @ x)[a]
        return n * (ratio if x.ndim == 1 else ratio[:, None]) + t * (s if x.ndim == 1 else s[:, None])

    def lcp_data(self, a: np.ndarray, s: np.ndarray, direction: float) -> tuple[np.ndarray, np.ndarray]:
        """``q`` (k,) and ``M`` (k, k) of the friction LCP for variables (a, s).

        Taken from the LCP cache (:class:`_LcpCache`), which computes only
        the rows and columns of variables it has not seen since ``H_e`` last
        changed (:meth:`_lcp_block`, the rows route).  Each entry is a sum
        over one variable pair that does not depend on the other variables,
        so the numbers are those of a fresh computation from the full
        products ``cn^T Z``, ``ct^T Z`` or from the rows of ``a`` alone
        (tests/test_rates.py checks both, bit for bit).
        """
        if a.size == 0:
            return np.zeros(0), np.eye(0)
        self._z.used.update(a.tolist())  # their solves are carried across the next update
        take = self._lcp.take(a, s, self._lcp_block)
        rows = self._lcp.M.take(take, axis=0)  # (two takes: M[np.ix_(take, take)] without building the grid)
        return direction * self._lcp.q[take], rows.take(take, axis=1)

    def _lcp_block(self, ra: np.ndarray, rs: np.ndarray, ca: np.ndarray,
                   cs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``q`` of the row variables (direction +1) and ``(P_r . z_c) s_c Kt_c``,
        shape (len(ra), len(ca)), the part of ``M`` off its identity, from
        the rows ``ra`` only."""
        m = self.model
        touched = np.zeros(m.dofs.n_dof + 1, dtype=bool)  # the dofs of the rows' nonzeros, sorted, once each
        touched[self._rows_n.ends[ra]] = True
        touched[self._rows_t.ends[ra]] = True
        dofs = touched[:-1].nonzero()[0]  # (the last entry: the padding's)
        G = np.empty((ca.size + 1, dofs.size))  # row j: z_{ca_j} at dofs; last row: ve
        cols = self.zs(ca)
        # z_c at the dofs, gathered from the block's flat (column-major) storage straight into G's rows
        flat = self._z.block.T.reshape(-1)  # (a view: the block is Fortran-contiguous)
        np.take(flat, (np.asarray(cols) * self._z.n)[:, None] + dofs[None, :], out=G[:-1])
        G[-1] = self.v_elastic()[dofs]
        nT = self._rows_n.product_t(ra, G, dofs)
        tT = self._rows_t.product_t(ra, G, dofs)
        ratio = m.mu[ra] * m.kn[ra] / m.kt[ra]
        q = -(nT[-1] * ratio + tT[-1] * rs)
        return q, (nT[:-1].T * ratio[:, None] + tT[:-1].T * rs[:, None]) * (cs * m.kt[ca])[None, :]

    def velocities(self, a: np.ndarray, s: np.ndarray, xi: np.ndarray, direction: float) -> np.ndarray:
        """``v`` for slip rates ``xi`` of variables (a, s)."""
        return self._plus_slip(direction * self.v_elastic(), a, s, xi)  # (a new array)

    def _plus_slip(self, v: np.ndarray, a: np.ndarray, s: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """``v + sum_b s_b Kt_b xi_b z_b`` in place (v a fresh array of the caller's)."""
        if a.size:
            cols = self.zs(a)  # then one product with the block's leading columns
            coef = np.zeros(len(self._z.col))
            np.add.at(coef, cols, s * self.model.kt[a] * xi)
            v += self._z.block[:, :coef.size] @ coef
        return v

    def slip_rates(self, a: np.ndarray, s: np.ndarray, direction: float) -> np.ndarray:
        """Slip rates when every variable (a, s) slides: ``M xi = -q``.

        A singular M (free rotation, case 3) gets a non-negative solution
        (:func:`scipy.optimize.nnls`), the minimum-norm one where none exists.
        """
        if a.size == 0:
            return np.zeros(0)
        q, M = self.lcp_data(a, s, direction)
        return self._solve_slip(M, -q)

    def _solve_slip(self, M: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``M xi = b``, shape (k,), for the slip rates (see :meth:`slip_rates`)."""
        lu = _regular_lu(M, self.pivot)
        if lu is not None:  # what the test below decides too, without its SVD
            return lapack.dgetrs(lu[0], lu[1], b)[0]
        try:
            cond = np.linalg.cond(M)
        except np.linalg.LinAlgError:
            cond = np.inf
        if cond * self.pivot < 1.0:
            return np.linalg.solve(M, b)
        warnings.warn(DegeneracyWarning("singular slip-rate capacitance (a free rotation): "
                                        "non-negative slip rates taken", *self.where, 1.0 / cond),
                      stacklevel=3)
        # the slip rates of a free rotation are not unique; the forces are.  The
        # minimum-norm point can slide a contact backwards (xi < 0, Vs < 0), so a
        # non-negative solution is taken (the LCP that chose these sliders has one)
        from scipy.optimize import nnls  # (a rare branch: pwl run starts without scipy.optimize)
        xi, residual = nnls(M, b)
        if residual <= self.pivot * max(1.0, float(np.abs(b).max())):
            return xi
        return np.linalg.lstsq(M, b, rcond=LSTSQ_RCOND)[0]

    def carry(self, v: np.ndarray, carried: np.ndarray) -> np.ndarray:
        """Translate the dynamic rattlers with the contacts that push them (:func:`carry`).

        The last result is kept and returned again (a copy) for the same v,
        carried set and rattlers: the consistency step asks for it twice per
        try (:func:`pwl.path.consistency._decide_local`, then the rate test).  The
        last ``_CARRY_OPERATORS`` maps (:class:`Carry`, one per carried set
        and rattlers) are kept too: the assignments of one consistency step,
        and the events that follow, mostly carry the same sets.
        """
        which = (carried.tobytes(), self.rattler.tobytes())
        key = (v.tobytes(),) + which
        if self._carried is None or self._carried[0] != key:
            op = self._carry_ops.pop(which, None) or Carry(self.model, self.rattler, carried)
            self._carry_ops[which] = op  # the most recent last
            while len(self._carry_ops) > _CARRY_OPERATORS:
                self._carry_ops.pop(next(iter(self._carry_ops)))
            self._carried = (key, op(v))
        return self._carried[1].copy()

    def rates(self, status: np.ndarray, sgn: np.ndarray, direction: float,
              velocities: np.ndarray | None = None) -> Rates:
        """Rates of the piece with the given statuses.

        ``velocities`` (shape (n_dof,)), when given, are the piece's
        :meth:`velocities` already solved for these sliders (the consistency
        step's accepted try, :class:`pwl.path.consistency.Resolution`): only the
        rattlers' carry and the spring rates are added.
        """
        if velocities is not None:
            return self._rates_of(velocities.copy(), status, sgn, direction)
        a = np.flatnonzero(status == SLIP)
        s = sgn[a]
        xi = self.slip_rates(a, s, direction)
        return self._rates_of(self.velocities(a, s, xi, direction), status, sgn, direction)

    def response(self, status: np.ndarray, sgn: np.ndarray, force: np.ndarray) -> Rates:
        """The piece's linear response to a force increment at a fixed load.

        ``v`` solves the rate problem with ``force`` in place of
        ``dir * gdot``: ``H_e v = force + sum_b s_b Kt_b ct_b xi_b`` with
        the sliders' ``Vs = P . v`` balanced as in :meth:`slip_rates` (the
        sliding set is kept, whatever the signs of ``xi``), so the contact
        forces change by ``force`` and every slider stays on its cone to
        first order.  ``force`` is taken as zero on the pinned dofs (dynamic
        rattlers and free rotations carry no force) and, under strain
        control, on the prescribed top wall (its row is the reaction).

        Parameters
        ----------
        status, sgn : ndarray, shape (M,)
            The statuses of the factor's closed set and the sliders' ``sgn Dt``.
        force : ndarray, shape (n_dof,)

        Returns
        -------
        Rates
            The response (``direction`` 0): displacement ``v``, ``vn``,
            ``vt`` and the spring changes ``ddt``, per unit of ``force``.
        """
        m = self.model
        f = np.array(force, dtype=float)
        f[sorted(self._pins)] = 0.0
        if m.strain_controlled:
            f[m.dofs.top] = 0.0
        v = self.lu.solve(f)
        a = np.flatnonzero(status == SLIP)
        if a.size:
            s = sgn[a]
            xi = self._solve_slip(self.lcp_data(a, s, 1.0)[1], self.p_dot(a, s, v))  # -q = P . H_e^-1 f
            v = self._plus_slip(v, a, s, xi)  # the z_b that lcp_data has just cached
        return self._rates_of(v, status, sgn, 0.0)

    def _rates_of(self, v: np.ndarray, status: np.ndarray, sgn: np.ndarray, direction: float) -> Rates:
        """Rates from the velocities of the effective structure: the rattlers carried, ``ddt``."""
        m = self.model
        carried = (status != OPEN) & ~self._effective
        if carried.any():
            v = self.carry(v, carried)
        vn, vt = m.cnT @ v, m.ctT @ v
        # Eq. 8 on the frictional contacts (0 elsewhere): vt sticking (not carried), -mu Kn/Kt sgn vn sliding
        fric = m.frictional
        ddt = np.where((status == STICK) & ~carried & fric, vt, 0.0)
        ddt = np.where((status == SLIP) & fric, self._slip_coef * sgn * vn, ddt)
        return Rates(v=v, vn=vn, vt=vt, ddt=ddt, direction=direction)


def carry(model: Model, rattler: np.ndarray, v: np.ndarray, carried: np.ndarray,
          offset: np.ndarray | None = None) -> np.ndarray:
    """Translate dynamic rattlers with the contacts that push them (zero force).

    A rattler touched by closed contacts that cannot hold it is carried:
    its translation keeps those gaps at zero, its rotation stays zero, and
    it exerts no force on anyone.  Rattlers joined by carried contacts are
    translated together, one *cluster* at a time: the translations ``w`` of
    a cluster's disks are the minimum-norm least-squares solution of
    ``offset + cn^T (v + w) = 0`` on all the cluster's carried contacts
    (rates with no offset; positions, :func:`pwl.path.relax`'s seating with
    ``v = u``, with ``offset = dn0``).

    The solution is exact (the gaps are zero to rounding): rattlers are the
    disks peeled off the wall-anchored core (:func:`pwl.system.contacts.find_rattlers_fast`),
    each disk is peeled with at most one contact to what is left (two, not
    both frictional, whose normals then span the plane unless the contacts
    are diametrically opposite), so, ordered by peeling, a cluster's rows
    are block-triangular in the disks' translations, with full row rank.
    (Disk by disk, a rattler with three carried contacts, two of them to
    other rattlers, could not be kept on all three.)  A floating cluster, a
    2-core that does not reach the walls, adds its own contacts, which a
    common translation keeps as they are.

    The map is linear in ``v`` and ``offset`` and depends only on the
    rattlers and the carried set: :class:`Carry` builds it once, and
    :meth:`RateSolver.carry` keeps the last few.

    Parameters
    ----------
    rattler : ndarray of bool, shape (N,)
    v : ndarray, shape (n_dof,)
    carried : ndarray of bool, shape (M,)
        Closed contacts on rattlers.
    offset : ndarray, shape (M,), optional
    """
    return Carry(model, rattler, carried)(v, offset)


class Carry:
    """The carry of one set of rattlers and carried contacts, as a linear map.

    ``v -> v - G (cn_c^T v + offset_c)``, ``c`` the carried contacts and
    ``G`` (n_dof x len(c), its nonzeros ``g_dof``, ``g_row``, ``g_val`` in
    the order of CSR storage) the minimum-norm least-squares solution
    operator of each cluster, placed at its disks' translations
    (:func:`carry` states the problem).  A lone rattler on one carried
    contact (most of them) has the 1 x 2 problem's closed form, the
    translation along the contact normal ``b`` that shuts the gap,
    ``b / |b|^2``; the other clusters' pseudo-inverses are computed together
    (:func:`_cluster_pinv`).

    Parameters
    ----------
    model : Model
    rattler : ndarray of bool, shape (N,)
    carried : ndarray of bool, shape (M,)
    """

    def __init__(self, model: Model, rattler: np.ndarray, carried: np.ndarray) -> None:
        m = model
        self.cols = cols = np.flatnonzero(carried)
        if cols.size == 0:
            return
        i, j = m.packing.contacts_i[cols], m.packing.contacts_j[cols]
        jj = np.maximum(j, 0)
        on_i, on_j = rattler[i], (j >= 0) & rattler[jj]
        label = clusters(m.packing.n_disks, i[on_i & on_j], jj[on_i & on_j])
        row_cluster = np.where(on_i, label[i], label[jj])  # both ends of a row share a cluster
        disks = np.unique(np.concatenate([i[on_i], jj[on_j]]))
        per_disks = np.bincount(label[disks], minlength=m.packing.n_disks)
        per_rows = np.bincount(row_cluster, minlength=m.packing.n_disks)
        lone = (per_rows[row_cluster] == 1) & (per_disks[row_cluster] == 1)
        self.entries = row, idx, val = _row_entries(m.cnT, cols)  # row r: contact cols[r]'s normal
        d = m.dofs.disk_dof[np.where(on_i, i, jj)]
        bx = np.bincount(row, weights=val * (idx == d[row]), minlength=cols.size)[lone]
        by = np.bincount(row, weights=val * (idx == d[row] + 1), minlength=cols.size)[lone]
        norm2 = bx * bx + by * by
        at = np.flatnonzero(lone)
        parts: list[tuple[np.ndarray, ...]] = [(d[lone], at, bx / norm2), (d[lone] + 1, at, by / norm2)]
        if not lone.all():
            parts.append(_cluster_pinv(m, disks, label, row_cluster, ~lone, self.entries))
        g_dof, g_row, g_val = (np.concatenate(p) for p in zip(*parts))
        # G's nonzeros by dof, then row: the order of a CSR matrix's canonical form, so that
        # np.bincount sums each dof's terms as a sparse product would (from 0, in row order)
        order = np.lexsort((g_row, g_dof))
        self.g_dof, self.g_row, self.g_val = g_dof[order], g_row[order], g_val[order]
        self.n_dof = m.dofs.n_dof

    def __call__(self, v: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
        """The carried ``v`` (a new array, shape (n_dof,)); ``offset`` shape (M,)."""
        if self.cols.size == 0:
            return v
        row, idx, val = self.entries
        vn0 = np.bincount(row, weights=val * v[idx], minlength=self.cols.size)
        if offset is not None:
            vn0 += offset[self.cols]
        return v - np.bincount(self.g_dof, weights=self.g_val * vn0[self.g_row], minlength=self.n_dof)


def _cluster_pinv(m: Model, disks: np.ndarray, label: np.ndarray, row_cluster: np.ndarray,
                  rest: np.ndarray, entries: _Entries) -> tuple[np.ndarray, ...]:
    """Entries (dof, row, value) of the clusters' minimum-norm solution operators.

    The clusters are those of the carried rows ``rest``.  Each cluster's
    block ``B`` (its rows by its disks' translations) is written into a
    zero-padded stack of blocks of one shape, and the stack goes through one
    batched pseudo-inverse: padding a block with zero rows and columns pads
    its pseudo-inverse the same way.  Clusters are stacked by their shapes
    rounded up to powers of two, so a large cluster does not pad all the
    small ones to its size.
    """
    row, idx, val = entries
    rows = np.flatnonzero(rest)
    clusters, row_c = np.unique(row_cluster[rows], return_inverse=True)
    cd = disks[np.isin(label[disks], clusters)]  # the clusters' disks (sorted)
    cd_c = np.searchsorted(clusters, label[cd])
    order = np.argsort(cd_c, kind="stable")
    cd, cd_c = cd[order], cd_c[order]
    cd_pos = np.arange(cd.size) - np.searchsorted(cd_c, cd_c)  # place in its cluster
    order = np.argsort(row_c, kind="stable")
    rows, row_c = rows[order], row_c[order]
    r_pos = np.arange(rows.size) - np.searchsorted(row_c, row_c)
    dd = m.dofs.disk_dof[cd]
    col = np.full(m.dofs.n_dof, -1)
    col[dd], col[dd + 1] = 2 * cd_pos, 2 * cd_pos + 1
    at_row = np.full(row_cluster.size, -1)
    at_row[rows] = np.arange(rows.size)
    e = (at_row[row] >= 0) & (col[idx] >= 0)  # the entries at the clusters' translations
    e_row, e_col, e_val = at_row[row[e]], col[idx[e]], val[e]
    shape = np.stack([_pow2(np.bincount(row_c, minlength=clusters.size)),
                      _pow2(2 * np.bincount(cd_c, minlength=clusters.size))], axis=1)
    out = []
    for key in np.unique(shape, axis=0):
        slot = np.full(clusters.size, -1)
        group = np.flatnonzero((shape == key).all(axis=1))
        slot[group] = np.arange(group.size)
        B = np.zeros((group.size, key[0], key[1]))
        mine = slot[row_c[e_row]] >= 0
        np.add.at(B, (slot[row_c[e_row[mine]]], r_pos[e_row[mine]], e_col[mine]), e_val[mine])
        P = np.linalg.pinv(B)  # (group, key[1], key[0])
        # every (disk, row) pair of one cluster, read off the padded grid (its size is B's)
        disk_at = np.full((group.size, key[1] // 2), -1)
        dk = np.flatnonzero(slot[cd_c] >= 0)
        disk_at[slot[cd_c[dk]], cd_pos[dk]] = dk
        row_at = np.full((group.size, key[0]), -1)
        rk = np.flatnonzero(slot[row_c] >= 0)
        row_at[slot[row_c[rk]], r_pos[rk]] = rk
        s, p, r = np.nonzero((disk_at[:, :, None] >= 0) & (row_at[:, None, :] >= 0))
        di, ri = disk_at[s, p], row_at[s, r]
        for comp in (0, 1):
            out.append((dd[di] + comp, rows[ri], P[s, 2 * p + comp, r]))
    return tuple(np.concatenate(x) for x in zip(*out))


def _pow2(n: np.ndarray) -> np.ndarray:
    """The least power of two at least ``n`` (elementwise, n >= 1)."""
    return 1 << np.ceil(np.log2(np.maximum(n, 1))).astype(int)


def _row_entries(T: sp.csr_matrix, rows: np.ndarray) -> _Entries:
    """The nonzeros of the given rows of a CSR matrix as (row position, column, value)
    (of a CSC matrix's columns: (column position, row, value))."""
    start, count = T.indptr[rows], np.diff(T.indptr)[rows]
    row = np.repeat(np.arange(rows.size), count)
    pos = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + np.repeat(start, count)
    return row, T.indices[pos], T.data[pos]


def clusters(n_disks: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cluster label per disk: disks joined by the edges (a, b) share one (shape (N,)).

    Union-find over the edges, which are few (contacts between two rattlers):
    each disk's label is the least disk of its cluster.
    """
    label = np.arange(n_disks)
    if a.size == 0:
        return label
    parent: dict[int, int] = {}

    def root(x: int) -> int:
        while parent.get(x, x) != x:
            x = parent[x]
        return x

    for x, y in zip(a.tolist(), b.tolist()):
        rx, ry = root(x), root(y)
        if rx != ry:
            parent[max(rx, ry)] = min(rx, ry)
    for x in parent:
        label[x] = root(x)
    return label
