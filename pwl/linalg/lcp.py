"""A small dense solver for the linear complementarity problem (LCP).

Contract
--------
Given ``q`` of shape (k,) and a dense ``M`` of shape (k, k) -- any sign
pattern, not necessarily symmetric, not necessarily a P-matrix, possibly with
negative diagonal entries -- :func:`solve_lcp` looks for ``z`` with::

    z >= 0,   w = q + M z >= 0,   z_i w_i = 0 for every i.

It tries three methods in this order and records the one that decided in
:attr:`LCPResult.method`:

1. ``"pivoting"``: single principal pivoting from the ``start`` basis with
   Murty's least-index rule.  Every pivot flips one index in or out of the
   basis B (the set where z is basic, i.e. the "flipped"/sliding set).  It
   stops on a repeated basis (``"cycle"``), on a singular principal minor
   ``M_BB`` or after ``max_pivots`` flips.  For a P-matrix it always
   terminates with the unique solution.
2. ``"lemke"``: Lemke's complementary pivoting with covering vector
   ``e = ones`` and a lexicographic ratio test (so degenerate problems do
   not cycle), on a float64 tableau.  Its final basis is re-solved directly
   from ``q`` and ``M``.  Ending on a secondary ray (``"ray"``) is *not* a
   proof that no solution exists, since M need not be copositive-plus.
3. ``"enumeration"``: if ``k <= enumerate_max``, all 2^k complementary
   bases, as the leaves of a binary tree of principal pivots vectorised over
   the frontier (about ``2^(k+1) k`` flops in all; k = 20 takes about a
   second for a generic M).  A node whose pivot is untrusted (small, or a
   singular minor) is re-rooted on a tableau computed directly from ``q``
   and ``M``; where that is impossible its leaves are solved directly (slow
   when most minors are singular: a few seconds at k = 20).  Leaves that pass
   a loose screen are re-solved directly and checked exactly, so the tree
   only prunes and never decides.  The first feasible basis in order of
   increasing ``|B|`` and then lexicographic order of the sorted basic
   indices is returned.
4. ``"pivoting"`` again, from each of the caller's ``restarts`` (other
   initial bases, e.g. the solution of a neighbouring problem), only when
   all of the above failed.
5. ``"milp"``: when all of the above failed, the LCP as a mixed-integer
   feasibility problem (:func:`lcp_milp`, HiGHS), which finds a solution
   (checked exactly) or proves that there is none.

Guarantees:

* ``solved=True`` implies ``is_solution(q, M, z, tol)`` (checked on the
  original data before returning).
* ``solved=False`` with ``method="enumeration"`` means that no basis with a
  nonsingular ``M_BB`` gives a solution, and neither does the minimum-norm
  (pseudo-inverse) point of any basis with a singular ``M_BB``.  A feasible
  point elsewhere in the affine solution set of a singular ``M_BB`` can be
  missed.
* ``solved=False`` with ``certificate="milp"`` means that no solution has
  ``max(|z|, |w|) <= 1 / LCP_MILP_TMIN`` in the units of the scaled problem
  (:func:`lcp_milp`): the MILP's optimum is proved to be 0.
* ``solved=False`` with ``certificate=""`` means undecided: every method
  failed without a proof (the MILP reached its node limit).

Tolerances
----------
``tol`` is relative.  For a problem (q, M) and a candidate ``z``:

* ``s_q = max(1, max|q|)`` is the scale of every q-like quantity (q, w):
  ``q`` counts as ``>= 0`` (trivial solution ``z = 0``) when
  ``q_i >= -tol * s_q`` for all i, and ``w`` is feasible when
  ``w_i >= -tol * s_q``.
* ``s_z(z) = max(1, max|z|)`` is the scale of z-like quantities:
  ``z`` is feasible when ``z_i >= -tol * s_z``.

``z`` solves the LCP iff ``|min(z_i / s_z, w_i / s_q)| <= tol`` for every i,
with ``w = q + M z`` recomputed from the data, i.e. ``z`` and ``w`` are
feasible and for every i either ``z_i`` or ``w_i`` is within tolerance of
zero.  (The w-scale deliberately ignores ``|M| |z|``: a huge ``z`` from a
nearly singular minor must not pass by its own size.)

A principal minor ``M_BB`` is singular (pivoting stops there) when its
reciprocal 1-norm condition number (LAPACK estimate) is below
:data:`SINGULAR_RCOND`; this threshold does not depend on ``tol``.  Lemke
runs on ``q / s_q`` and ``M / max|M|`` (the LCP is invariant under these
scalings up to a rescaling of z), and accepts a pivot element when it exceeds
``tol`` times ``max(1, max|column|)``.
"""
from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt
from scipy.linalg import blas, lapack

from pwl.tolerances import (
    DEFAULT,
    LCP_MILP_TMIN,
    LCP_PIVOT_RTOL,
    LCP_REROOT_RCOND,
    LCP_SCREEN_TOL,
    LCP_SINGULAR_RCOND,
    LCP_TOL,
)

__all__ = ["LCPResult", "solve_lcp", "lcp_milp", "is_solution", "all_solutions", "MILP_NODE_LIMIT",
           "SINGULAR_RCOND", "ALL_SOLUTIONS_MAX_K"]

#: A principal minor with reciprocal condition number below this is singular.
SINGULAR_RCOND = LCP_SINGULAR_RCOND

#: ``all_solutions`` refuses problems larger than this (cost is 2^k solves).
ALL_SOLUTIONS_MAX_K = 20

#: Branch-and-bound nodes :func:`lcp_milp` may use (a work cap, so that the
#: verdict does not depend on the machine's speed).
MILP_NODE_LIMIT = 1000

# Target number of array entries per batch in the enumeration.
_CHUNK_ENTRIES = 2 ** 21


# A broken node of the enumeration tree with at least this many levels below
# it is re-rooted: its tableau is recomputed directly, if that is
# well-conditioned (reciprocal condition number >= LCPLCP_REROOT_RCOND).
_REROOT_MIN_DEPTH = 3


@dataclass(frozen=True)
class LCPResult:
    """Outcome of :func:`solve_lcp`.

    Attributes
    ----------
    z : ndarray, shape (k,)
        The solution if ``solved``, else zeros.
    w : ndarray, shape (k,)
        ``q + M z`` for the ``z`` above.
    basis : ndarray of bool, shape (k,)
        True where z is basic (the flipped/sliding set).  On failure, the
        ``start`` basis.
    solved : bool
        True iff ``is_solution(q, M, z, tol)`` holds.
    method : str
        ``"pivoting"``, ``"lemke"``, ``"enumeration"`` (the method that
        decided, including an enumeration that proved there is no
        solution) or ``"none"`` (undecided).
    pivots : int
        Number of single pivots made by the deciding method: principal
        pivots (status flips) for ``"pivoting"`` and for failures, tableau
        pivots of complementary variables (``z0`` excluded) for ``"lemke"``,
        0 for ``"enumeration"``.
    history : tuple of int
        The indices flipped (for Lemke: the index of each entering
        variable), in order; ``len(history) == pivots``.
    reason : str
        ``''`` if solved, else why not, e.g. ``"cycle"``, ``"ray"`` or
        ``"no solution (enumerated 2^k sets)"`` with the reasons of the
        earlier methods appended.
    certificate : str
        For an unsolved problem, the kind of proof that it has no solution:
        ``"enumeration"`` (every basis tried), ``"milp"`` (:func:`lcp_milp`),
        or ``""`` (undecided: no proof).
    """

    z: np.ndarray
    w: np.ndarray
    basis: np.ndarray
    solved: bool
    method: str
    pivots: int
    history: tuple[int, ...]
    reason: str
    certificate: str = ""


@dataclass(frozen=True)
class _Attempt:
    """Private outcome of one method: ``z`` is None on failure."""

    z: np.ndarray | None
    basis: np.ndarray
    history: tuple[int, ...]
    reason: str


# ----------------------------------------------------------------------------
# Scales and the solution test
# ----------------------------------------------------------------------------

def _q_scale(q: np.ndarray) -> float:
    """``max(1, max|q|)`` for q of shape (k,)."""
    return max(1.0, float(np.max(np.abs(q), initial=0.0)))


def _scaled(q: np.ndarray, M: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scaled z and w of candidate solutions.

    Parameters
    ----------
    q : ndarray, shape (k,)
    M : ndarray, shape (k, k)
    Z : ndarray, shape (n, k)
        One candidate z per row.

    Returns
    -------
    Zs, Ws : ndarray, shape (n, k)
        ``z / s_z`` and ``w / s_q`` per candidate (scales of the module
        docstring); NaN where a candidate is not finite.
    """
    with np.errstate(all="ignore"):
        W = q + Z @ M.T
        s_z = np.maximum(1.0, np.max(np.abs(Z), axis=1, initial=0.0))
        return Z / s_z[:, None], W / _q_scale(q)


def _minmap(q: np.ndarray, M: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Scaled min-map residual ``min(z / s_z, w / s_q)``, shape (n, k)."""
    return np.minimum(*_scaled(q, M, Z))


def _feasible_rows(q: np.ndarray, M: np.ndarray, Z: np.ndarray, tol: float) -> np.ndarray:
    """Bool (n,): which rows of Z (n, k) solve the LCP to tolerance ``tol``."""
    return np.all(np.abs(_minmap(q, M, Z)) <= tol, axis=1)


def is_solution(q: npt.ArrayLike, M: npt.ArrayLike, z: npt.ArrayLike, tol: float = LCP_TOL) -> bool:
    """Check feasibility and complementarity of ``z``.

    Parameters
    ----------
    q : array_like, shape (k,)
    M : array_like, shape (k, k)
    z : array_like, shape (k,)
    tol : float
        Relative tolerance, scaled as in the module docstring.

    Returns
    -------
    bool
        True iff ``z >= -tol s_z``, ``w = q + M z >= -tol s_q`` and, for
        every i, ``min(z_i / s_z, w_i / s_q) <= tol``.
    """
    q, M = _as_problem(q, M)
    z = np.asarray(z, dtype=float).reshape(1, -1)
    if z.shape[1] != q.size:
        raise ValueError(f"z has {z.shape[1]} entries, expected {q.size}")
    return bool(_feasible_rows(q, M, z, tol)[0])


# ----------------------------------------------------------------------------
# Input checks and results
# ----------------------------------------------------------------------------

def _as_problem(q: npt.ArrayLike, M: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Float64 copies of q (k,) and M (k, k); ValueError if they are bad."""
    q = np.array(q, dtype=float).reshape(-1)
    M = np.array(M, dtype=float)
    k = q.size
    if M.size == 0 and k == 0:
        return q, M.reshape(0, 0)
    if M.shape != (k, k):
        raise ValueError(f"M has shape {M.shape}, expected ({k}, {k})")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(M))):
        raise ValueError("q and M must be finite")
    return q, M


def _as_start(start: npt.ArrayLike | None, k: int) -> np.ndarray:
    """Return the start basis as a bool array (k,) (default all False)."""
    if start is None:
        return np.zeros(k, dtype=bool)
    start = np.asarray(start, dtype=bool).reshape(-1)
    if start.size != k:
        raise ValueError(f"start has {start.size} entries, expected {k}")
    return start.copy()


def _result(q: np.ndarray, M: np.ndarray, attempt: _Attempt, method: str, solved: bool,
            reason: str) -> LCPResult:
    """Build an :class:`LCPResult` from a private attempt."""
    k = q.size
    z = attempt.z if solved else np.zeros(k)
    assert z is not None  # a solved attempt carries its z
    return LCPResult(z=z, w=q + M @ z, basis=attempt.basis.copy(),
                     solved=solved, method=method,
                     pivots=len(attempt.history),
                     history=tuple(attempt.history), reason=reason)


# ----------------------------------------------------------------------------
# Complementary basic solutions and principal pivoting
# ----------------------------------------------------------------------------

def _complementary_solution(q: np.ndarray, M: np.ndarray, basis: np.ndarray) -> np.ndarray | None:
    """Complementary basic solution of a basis, or None if M_BB is singular.

    Parameters
    ----------
    q : ndarray, shape (k,)
    M : ndarray, shape (k, k)
    basis : ndarray of bool, shape (k,)

    Returns
    -------
    ndarray, shape (k,) or None
        ``z`` with ``z_B = -M_BB^{-1} q_B`` and ``z_N = 0``.
    """
    z = np.zeros(q.size)
    idx = np.flatnonzero(basis)
    if idx.size == 0:
        return z
    A = M.T[np.ix_(idx, idx)].T  # M_BB, gathered straight into Fortran order (one copy, not two)
    lu, piv, info = lapack.dgetrf(A)
    if info != 0:
        return None
    rcond, _ = lapack.dgecon(lu, np.linalg.norm(A, 1))
    if not rcond >= SINGULAR_RCOND:
        return None
    x, _ = lapack.dgetrs(lu, piv, -q[idx])
    z[idx] = x
    return z


def _least_violation(q: np.ndarray, M: np.ndarray, z: np.ndarray, basis: np.ndarray,
                     tol: float) -> tuple[int, bool]:
    """Least index whose status is inconsistent, or -1 if none; and whether
    ``z`` solves the LCP to ``tol`` (:func:`_feasible_rows`, from the same
    scaled z and w).

    An index i in B is inconsistent if ``z_i < -tol s_z``, one not in B if
    ``w_i < -tol s_q`` (scales of the module docstring).
    """
    zs, ws = _scaled(q, M, z[None, :])
    bad = np.flatnonzero(np.where(basis, zs[0], ws[0]) < -tol)
    if bad.size:
        return int(bad[0]), False
    return -1, bool(np.all(np.abs(np.minimum(zs[0], ws[0])) <= tol))


_BRIEF = 8  # basis members a failure reason names before it abbreviates


def _brief(basis: np.ndarray) -> str:
    """``basis`` as the text of a failure reason: its members, or, for a
    basis of more than ``_BRIEF`` members, the first ones and the count, so
    that a reason stays one readable line at any problem size."""
    members = [int(i) for i in np.flatnonzero(basis)]
    if len(members) <= _BRIEF:
        return "(" + ", ".join(map(str, members)) + ")"
    head = ", ".join(map(str, members[:_BRIEF]))
    return f"({head}, ... {len(members)} indices in all)"


def _principal_pivoting(q: np.ndarray, M: np.ndarray, start: np.ndarray, tol: float,
                        max_pivots: int) -> _Attempt:
    """Murty's least-index single principal pivoting from ``start``.

    Returns
    -------
    _Attempt
        ``z`` is the verified solution, or None with the reason.
    """
    basis = start.copy()
    seen: set[bytes] = set()
    history: list[int] = []
    while True:
        key = basis.tobytes()
        if key in seen:
            return _Attempt(None, basis, tuple(history), "cycle")
        seen.add(key)
        z = _complementary_solution(q, M, basis)
        if z is None:
            return _Attempt(None, basis, tuple(history),
                            f"singular principal minor M_BB, B={_brief(basis)}")
        i, ok = _least_violation(q, M, z, basis, tol)
        if i < 0:
            return _Attempt(z if ok else None, basis, tuple(history),
                            "" if ok else "ill-conditioned basis")
        if len(history) >= max_pivots:
            return _Attempt(None, basis, tuple(history),
                            f"pivot limit ({max_pivots})")
        basis[i] = not basis[i]
        history.append(i)


# ----------------------------------------------------------------------------
# Lemke's method
# ----------------------------------------------------------------------------

def _pivot(T: np.ndarray, row: int, col: int) -> None:
    """Gauss-Jordan pivot of tableau T (k, n), C-contiguous, on entry (row, col), in place.

    The rank-one elimination is one BLAS ``dger`` on ``T.T`` (Fortran
    order), which writes into ``T`` without an outer-product temporary.
    """
    T[row] /= T[row, col]
    factors = T[:, col].copy()
    factors[row] = 0.0
    out = blas.dger(-1.0, T[row].copy(), factors, a=T.T, overwrite_a=True)
    if not np.shares_memory(out, T):  # (dger copies an a it cannot overwrite)
        T[...] = out.T


def _lex_min_row(R: np.ndarray, rows: np.ndarray, tol: float) -> int:
    """Entry of ``rows`` whose row of R (len(rows), n) is lexicographically
    least.

    Values within ``tol * max(1, |min|)`` of the column minimum tie.
    """
    keep = np.arange(rows.size)
    for j in range(R.shape[1]):
        vals = R[keep, j]
        low = vals.min()
        keep = keep[vals <= low + tol * max(1.0, abs(low))]
        if keep.size == 1:
            break
    return int(rows[keep[0]])


def _lemke_ratio_row(T: np.ndarray, col: int, basic: np.ndarray, tol: float) -> int:
    """Leaving row for entering column ``col``, or -1 on a ray.

    Lexicographic minimum ratio test on ``[rhs, B^{-1}]``; a row holding
    ``z0`` wins every tie in the rhs ratio (it ends the method).
    """
    k = T.shape[0]
    d = T[:, col]
    rows = np.flatnonzero(d > tol * max(1.0, float(np.max(np.abs(d)))))
    if rows.size == 0:
        return -1
    ratio = T[rows, -1] / d[rows]
    low = ratio.min()
    tied = rows[ratio <= low + tol * max(1.0, abs(low))]
    z0_rows = tied[basic[tied] == 2 * k]
    if z0_rows.size:
        return int(z0_rows[0])
    if tied.size == 1:
        return int(tied[0])  # no tie: what the lexicographic test would return
    R = np.column_stack([T[tied, -1], T[tied, :k]]) / d[tied, None]
    return _lex_min_row(R, tied, tol)


def _lemke_tableau(qn: np.ndarray, Mn: np.ndarray, tol: float,
                   max_pivots: int) -> tuple[np.ndarray | None, list[int], str]:
    """Run Lemke on the tableau ``[I, -M, -e, q]``.

    Returns
    -------
    basic : ndarray of int, shape (k,) or None
        Variable in each row at termination (w_i = i, z_i = k + i,
        z0 = 2k); None on failure.
    history : list of int
    reason : str
    """
    k = qn.size
    T = np.hstack([np.eye(k), -Mn, -np.ones((k, 1)), qn[:, None]])
    basic = np.arange(k)
    entering = 2 * k
    history: list[int] = []
    rows = np.arange(k)
    row = _lex_min_row(np.column_stack([T[:, -1], T[:, :k]]), rows, tol)
    for _ in range(max_pivots):
        leaving = int(basic[row])
        _pivot(T, row, entering)
        basic[row] = entering
        if entering != 2 * k:
            history.append(entering % k)
        if leaving == 2 * k:
            return basic, history, ""
        entering = leaving + k if leaving < k else leaving - k
        row = _lemke_ratio_row(T, entering, basic, tol)
        if row < 0:
            return None, history, "ray"
    return None, history, f"pivot limit ({max_pivots})"


def _lemke(q: np.ndarray, M: np.ndarray, tol: float, max_pivots: int) -> _Attempt:
    """Lemke's method; the final basis is re-solved on the original data.

    Returns
    -------
    _Attempt
    """
    k = q.size
    if np.all(q >= -tol * _q_scale(q)):
        return _Attempt(np.zeros(k), np.zeros(k, bool), (), "")
    m_scale = float(np.max(np.abs(M), initial=0.0))
    if m_scale == 0.0:
        return _Attempt(None, np.zeros(k, bool), (), "M = 0 and q has a "
                        "negative entry")
    qn, Mn = q / _q_scale(q), M / m_scale
    basic, history, reason = _lemke_tableau(qn, Mn, tol, max_pivots)
    if basic is None:
        return _Attempt(None, np.zeros(k, bool), tuple(history), reason)
    basis = np.zeros(k, dtype=bool)
    basis[basic[(basic >= k) & (basic < 2 * k)] - k] = True
    z = _complementary_solution(q, M, basis)
    if z is None or not _feasible_rows(q, M, z[None, :], tol)[0]:
        return _Attempt(None, basis, tuple(history),
                        "final basis singular or infeasible on re-solve")
    return _Attempt(z, basis, tuple(history), "")


# ----------------------------------------------------------------------------
# Enumeration
# ----------------------------------------------------------------------------
#
# All 2^k bases are visited as the leaves of a binary tree: at depth p the
# membership of index p is decided; flipping it is one principal pivot of the
# tableau (q_bar, M_bar) on the diagonal entry (p, p), an O(k (k - p)) update
# vectorised over the whole frontier.  Only the columns of M_bar still to be
# pivoted on are kept.  A pivot is untrusted when
# |M_bar_pp| < LCP_PIVOT_RTOL * max|M_bar[:, p]| (in particular a singular
# principal minor); the node is then broken and, if enough levels remain,
# re-rooted: its undecided memberships are kept or one is flipped, and its
# tableau is recomputed directly.  Leaves still broken are solved directly.
# Every leaf that passes a loose screen on q_bar is re-solved directly from
# (q, M) and checked with the exact solution test.  The tree runs on the
# normalised problem (q / s_q, M / max|M|).


@dataclass(frozen=True)
class _Front:
    """Frontier of the enumeration tree at depth p (indices < p decided).

    Attributes
    ----------
    members : ndarray of bool, shape (n, k)
    qbar : ndarray, shape (n, k)
        Basic-variable values of each node's complementary basic solution.
    cols : ndarray, shape (n, k, k - p)
        Columns p.. of each node's principal pivot transform of M.
    broken : ndarray of bool, shape (n,)
    """

    members: np.ndarray
    qbar: np.ndarray
    cols: np.ndarray
    broken: np.ndarray

    def split(self) -> list[_Front]:
        """The two halves of the frontier (by node)."""
        h = self.members.shape[0] // 2
        return [_Front(self.members[s], self.qbar[s], self.cols[s],
                       self.broken[s]) for s in (slice(0, h), slice(h, None))]


def _ppt_step(front: _Front, p: int) -> _Front:
    """Decide index p for every node: keep its membership, or flip it by one
    principal pivot on p (the same update whether p enters or leaves)."""
    c = front.cols[:, :, 0]
    rest = front.cols[:, :, 1:]
    piv = c[:, p]
    ok = np.abs(piv) > LCP_PIVOT_RTOL * np.max(np.abs(c), axis=1)
    safe = np.where(ok, piv, 1.0)
    with np.errstate(all="ignore"):
        qbar = front.qbar - c * (front.qbar[:, p] / safe)[:, None]
        qbar[:, p] = -front.qbar[:, p] / safe
        rowp = rest[:, p, :] / safe[:, None]
        cols = rest - c[:, :, None] * rowp[:, None, :]
        cols[:, p, :] = -rowp
    members = front.members.copy()
    members[:, p] = ~members[:, p]
    return _Front(np.concatenate([front.members, members]),
                  np.concatenate([front.qbar, qbar]),
                  np.concatenate([rest, cols]),
                  np.concatenate([front.broken, front.broken | ~ok]))


def _rooted_tableau(qn: np.ndarray, Mn: np.ndarray, trial: np.ndarray,
                    p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Principal pivot transforms computed directly for a batch of bases.

    With ``D = diag(basis)`` the basic columns of ``[I, -M]`` form
    ``B = (I - D) - M D`` and the nonbasic ones ``N = D - M (I - D)``, so
    ``q_bar = B^{-1} q`` and ``M_bar = -B^{-1} N``.

    Parameters
    ----------
    qn : ndarray, shape (k,)
    Mn : ndarray, shape (k, k)
    trial : ndarray of bool, shape (n, k)
        The bases.
    p : int
        Only columns p.. of ``M_bar`` are returned.

    Returns
    -------
    good : ndarray of bool, shape (n,)
        Bases with reciprocal condition number of B >= ``LCP_REROOT_RCOND``.
    qbar : ndarray, shape (n_good, k)
    cols : ndarray, shape (n_good, k, k - p)
    """
    k = qn.size
    eye = np.eye(k)
    r = trial[:, None, :]
    B = np.where(r, -Mn, eye)
    good = np.linalg.det(B) != 0.0
    Binv = np.linalg.inv(B[good])
    norm1 = np.abs(B[good]).sum(axis=1).max(axis=1)
    rcond = 1.0 / (norm1 * np.abs(Binv).sum(axis=1).max(axis=1))
    good[good] = rcond >= LCP_REROOT_RCOND
    Binv = Binv[rcond >= LCP_REROOT_RCOND]
    N = np.where(r[good][:, :, p:], eye[:, p:], -Mn[:, p:])
    return good, Binv @ qn, -(Binv @ N)


def _reroot(qn: np.ndarray, Mn: np.ndarray, front: _Front, p: int) -> _Front:
    """Give broken nodes at depth p fresh tableaux computed from (q, M).

    A broken node keeps its decided indices (< p); its undecided ones are
    kept or one of them is flipped, whichever first gives a well-conditioned
    basis.  Nodes where none does stay broken.
    """
    todo = np.flatnonzero(front.broken)
    if todo.size == 0:
        return front
    members, qbar = front.members.copy(), front.qbar.copy()
    cols, broken = front.cols.copy(), front.broken.copy()
    for flip in [None, *range(p, qn.size)]:
        trial = members[todo]
        if flip is not None:
            trial[:, flip] = ~trial[:, flip]
        good, qt, ct = _rooted_tableau(qn, Mn, trial, p)
        hit = todo[good]
        members[hit], qbar[hit], cols[hit] = trial[good], qt, ct
        broken[hit] = False
        todo = todo[~good]
        if todo.size == 0:
            break
    return _Front(members, qbar, cols, broken)


def _tree_leaves(qn: np.ndarray, Mn: np.ndarray, front: _Front, p: int) -> Iterator[_Front]:
    """Yield the leaf frontiers (all indices decided) below ``front``."""
    n, k = front.members.shape
    if p == k:
        yield front
    elif n > 1 and 2 * n * k * (k - p) > _CHUNK_ENTRIES:
        for half in front.split():
            yield from _tree_leaves(qn, Mn, half, p)
    else:
        child = _ppt_step(front, p)
        if k - 1 - p >= _REROOT_MIN_DEPTH:
            child = _reroot(qn, Mn, child, p + 1)
        yield from _tree_leaves(qn, Mn, child, p + 1)


def _screen(leaves: _Front, tol: float, z_unit: float) -> np.ndarray:
    """Bool (n,): leaves worth re-solving (broken, or q_bar nearly >= 0).

    ``q_bar`` belongs to the normalised problem ``(q / s_q, M / max|M|)``,
    where z is measured in units of ``z_unit = s_q / max|M|``.  The screen is
    loose: tolerance ``max(tol, LCP_SCREEN_TOL)`` times
    ``max(1, 1 / z_unit, max|q_bar|)``, which bounds both scales of the
    exact test.
    """
    with np.errstate(all="ignore"):
        scale = np.maximum(max(1.0, 1.0 / z_unit),
                           np.max(np.abs(leaves.qbar), axis=1))
        low = np.min(leaves.qbar, axis=1, initial=np.inf)
        near = low >= -max(tol, LCP_SCREEN_TOL) * scale
    return leaves.broken | near


def _chunk_candidates(q: np.ndarray, M: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Complementary basic solutions of a batch of bases of one size.

    Parameters
    ----------
    q : ndarray, shape (k,)
    M : ndarray, shape (k, k)
    idx : ndarray of int, shape (n, m)
        Each row lists the basic indices of one basis.

    Returns
    -------
    ndarray, shape (n, k)
        ``z`` per basis; a singular ``M_BB`` (reciprocal condition number
        below :data:`SINGULAR_RCOND`, the test of
        :func:`_complementary_solution`) gets its minimum-norm
        (pseudo-inverse) point, checked later like any other candidate.
        An exactly singular integer minor can have a round-off determinant
        of 1e-16; ``solve`` would then return some other point of its
        solution set.
    """
    n, m = idx.shape
    Z = np.zeros((n, q.size))
    if m == 0:
        return Z
    A = M[idx[:, :, None], idx[:, None, :]]
    b = -q[idx][..., None]
    x = np.empty((n, m))
    with np.errstate(all="ignore"):
        sv = np.linalg.svd(A, compute_uv=False)
        singular = ~(sv[:, -1] / sv[:, 0] >= SINGULAR_RCOND)  # a zero minor (nan) too
        x[~singular] = np.linalg.solve(A[~singular], b[~singular])[..., 0]
        x[singular] = (np.linalg.pinv(A[singular]) @ b[singular])[..., 0]
    Z[np.arange(n)[:, None], idx] = x
    return Z


def _verify(q: np.ndarray, M: np.ndarray, members: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Re-solve candidate bases directly and keep the exact solutions.

    Parameters
    ----------
    members : ndarray of bool, shape (n, k)

    Returns
    -------
    members, Z : ndarray, shapes (n', k)
        The feasible bases and their solutions.
    """
    sizes = members.sum(axis=1)
    keep_m, keep_z = [members[:0]], [np.zeros((0, q.size))]
    for m in np.unique(sizes):
        group = members[sizes == m]
        step = max(1, _CHUNK_ENTRIES // (m * m + q.size))
        for start in range(0, group.shape[0], step):
            chunk = group[start:start + step]
            idx = np.nonzero(chunk)[1].reshape(chunk.shape[0], m)
            Z = _chunk_candidates(q, M, idx)
            ok = _feasible_rows(q, M, Z, tol)
            keep_m.append(chunk[ok])
            keep_z.append(Z[ok])
    return np.concatenate(keep_m), np.concatenate(keep_z)


def _feasible_bases(q: np.ndarray, M: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Every feasible complementary basis, in order.

    Returns
    -------
    members : ndarray of bool, shape (n, k)
    Z : ndarray, shape (n, k)
        Ordered by increasing ``|B|``, then lexicographically in the sorted
        basic indices.
    """
    k = q.size
    m_scale = float(np.max(np.abs(M), initial=0.0)) or 1.0
    qn, Mn = q / _q_scale(q), M / m_scale
    root = _Front(np.zeros((1, k), dtype=bool), qn[None, :].copy(),
                  Mn[None, :, :].copy(), np.zeros(1, dtype=bool))
    found_m, found_z = [np.zeros((0, k), dtype=bool)], [np.zeros((0, k))]
    for leaves in _tree_leaves(qn, Mn, root, 0):
        cand = leaves.members[_screen(leaves, tol, _q_scale(q) / m_scale)]
        members, Z = _verify(q, M, cand, tol)
        found_m.append(members)
        found_z.append(Z)
    members, Z = np.concatenate(found_m), np.concatenate(found_z)
    order = np.lexsort((-_lex_code(members), members.sum(axis=1)))
    return members[order], Z[order]


def _lex_code(members: np.ndarray) -> np.ndarray:
    """Integer code (n,) with index 0 as the most significant bit.

    Among bases of equal size, a lexicographically smaller tuple of sorted
    indices has a larger code.
    """
    k = members.shape[1]
    weights = np.left_shift(np.int64(1), np.arange(k - 1, -1, -1,
                                                   dtype=np.int64))
    return members.astype(np.int64) @ weights


def all_solutions(q: npt.ArrayLike, M: npt.ArrayLike, tol: float = LCP_TOL) -> list[LCPResult]:
    """Every complementary basis solution, by enumeration of 2^k bases.

    Meant for tests and small problems (k <= 12 is quick).

    Parameters
    ----------
    q : array_like, shape (k,)
    M : array_like, shape (k, k)
    tol : float
        Relative tolerance, as in :func:`is_solution`.

    Returns
    -------
    list of LCPResult
        One per feasible basis (method ``"enumeration"``), in order of
        increasing ``|B|`` then lexicographic.  A degenerate solution can
        appear once for each basis that produces it.

    Raises
    ------
    ValueError
        If ``k > ALL_SOLUTIONS_MAX_K``.
    """
    q, M = _as_problem(q, M)
    if q.size > ALL_SOLUTIONS_MAX_K:
        raise ValueError(f"k={q.size} > {ALL_SOLUTIONS_MAX_K}: 2^k bases")
    members, Z = _feasible_bases(q, M, tol)
    return [_result(q, M, _Attempt(z, basis, (), ""), "enumeration", True, "")
            for basis, z in zip(members, Z)]


# ----------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------

def solve_lcp(q: npt.ArrayLike, M: npt.ArrayLike, start: npt.ArrayLike | None = None, *, tol: float = LCP_TOL,
              max_pivots: int = DEFAULT.max_pivots, enumerate_max: int = 20,
              restarts: Sequence[npt.ArrayLike] = (), milp: bool = False,
              milp_nodes: int = MILP_NODE_LIMIT) -> LCPResult:
    """Solve ``z >= 0, w = q + M z >= 0, z^T w = 0``.

    Parameters
    ----------
    q : array_like, shape (k,)
    M : array_like, shape (k, k)
        Dense, any sign pattern.
    start : array_like of bool, shape (k,), optional
        Initial basis for principal pivoting (the current statuses, True
        where z is expected basic).  Default all False.
    tol : float
        Relative tolerance (module docstring gives the scales).
    max_pivots : int
        Pivot limit for each of principal pivoting and Lemke.
    enumerate_max : int
        Enumerate all 2^k bases when the pivoting methods fail and
        ``k <= enumerate_max``.
    restarts : sequence of array_like of bool, shape (k,), optional
        Further initial bases for principal pivoting, tried in order only
        when every method above failed (so they never change a result that
        was found without them).  Least-index pivoting is not guaranteed to
        terminate when ``M`` is not a P-matrix, and Lemke's ray is no proof
        that no solution exists; a basis near a solution (the caller's
        solution of a neighbouring problem) can still reach one in a few
        pivots.  A solution found so has method ``"pivoting"``.
    milp : bool, default False
        When everything above failed, decide the problem as a mixed-integer
        program (:func:`lcp_milp`): a solution (method ``"milp"``), or a
        proof that none exists (``certificate="milp"``), or undecided.
    milp_nodes : int, default MILP_NODE_LIMIT
        The MILP's branch-and-bound nodes at most (a work cap independent of
        the machine's speed).

    Returns
    -------
    LCPResult
        ``solved=True`` implies ``is_solution(q, M, result.z, tol)``.  If
        ``q >= -tol s_q`` (or k = 0) the result is ``z = 0`` with an empty
        basis and 0 pivots, whatever ``start`` is.

    Raises
    ------
    ValueError
        If the shapes disagree or q, M are not finite.
    """
    q, M = _as_problem(q, M)
    start = _as_start(start, q.size)
    k = q.size
    if k == 0 or np.all(q >= -tol * _q_scale(q)):
        trivial = _Attempt(np.zeros(k), np.zeros(k, dtype=bool), (), "")
        return _result(q, M, trivial, "pivoting", True, "")
    piv = _principal_pivoting(q, M, start, tol, max_pivots)
    if piv.z is not None:
        return _result(q, M, piv, "pivoting", True, "")
    lem = _lemke(q, M, tol, max_pivots)
    if lem.z is not None:
        return _result(q, M, lem, "lemke", True, "")
    res = _enumeration_stage(q, M, start, tol, enumerate_max,
                             f"pivoting: {piv.reason}; lemke: {lem.reason}",
                             piv.history)
    if res.solved:
        return res
    reasons = []
    for other in restarts:
        again = _principal_pivoting(q, M, _as_start(other, k), tol, max_pivots)
        if again.z is not None:
            return _result(q, M, again, "pivoting", True, "")
        reasons.append(again.reason)
    if reasons:
        res = replace(res, reason=f"{res.reason}; pivoting from {len(reasons)} other start(s): "
                                  + ", ".join(reasons))
    if not milp:
        return res
    return _milp_stage(q, M, start, tol, res, milp_nodes)


def lcp_milp(q: npt.ArrayLike, M: npt.ArrayLike, *, node_limit: int = MILP_NODE_LIMIT
             ) -> tuple[str, np.ndarray | None, float]:
    """The LCP as a mixed-integer feasibility problem: a solution, or a proof that none exists.

    With ``s_q = max(1, max|q|)`` and ``s_M = max(1, max|M|)``, scaled
    ``q' = q / s_q`` and ``M' = M / s_M``, HiGHS (``scipy.optimize.milp``)
    maximises ``t`` over ``z', y in {0, 1}^k``::

        0 <= z' <= y,   0 <= w' = q' t + M' z' <= 1 - y,   0 <= t <= 1.

    The bounds are not guessed: a solution ``z`` of the LCP, scaled by
    ``1 / max(|z'|, |w'|)``, is feasible with ``t > 0``; conversely any
    feasible point with ``t > 0`` divided by ``t`` solves it.  So the
    optimum ``t* = 0`` proves that no solution has ``max(|z'|, |w'|) <= 1 /
    LCP_MILP_TMIN`` (scaled units; :data:`pwl.tolerances.LCP_MILP_TMIN`).

    Parameters
    ----------
    q : array_like, shape (k,)
    M : array_like, shape (k, k)
    node_limit : int
        Branch-and-bound nodes at most (a work cap, independent of the machine's speed).

    Returns
    -------
    verdict : str
        ``"solution"``, ``"infeasible"`` (the proof above) or ``"undecided"``
        (node limit, or HiGHS failed).
    z : ndarray, shape (k,), or None
        The candidate ``z`` (unscaled) for ``"solution"``, else None.
    bound : float
        HiGHS's dual bound on ``t`` (its certificate for ``"infeasible"``).
    """
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import csr_array, hstack, identity

    qv, Mv = _as_problem(q, M)
    k = qv.size
    s_q, s_m = _q_scale(qv), max(1.0, float(np.max(np.abs(Mv), initial=0.0)))
    qs, Ms = qv / s_q, Mv / s_m
    eye = identity(k, format="csr")
    col = csr_array(qs.reshape(k, 1))
    # rows: z' - y <= 0;  0 <= q' t + M' z';  q' t + M' z' + y <= 1
    A = [hstack([eye, -eye, csr_array((k, 1))]), hstack([csr_array(Ms), csr_array((k, k)), col]),
         hstack([csr_array(Ms), eye, col])]
    constraints = [LinearConstraint(A[0], -np.inf, 0.0), LinearConstraint(A[1], 0.0, np.inf),
                   LinearConstraint(A[2], -np.inf, 1.0)]
    cost = np.zeros(2 * k + 1)
    cost[-1] = -1.0
    integrality = np.concatenate([np.zeros(k), np.ones(k), np.zeros(1)])
    bounds = Bounds(np.zeros(2 * k + 1), np.ones(2 * k + 1))
    with _stdout_silenced():
        out = milp(cost, constraints=constraints, integrality=integrality, bounds=bounds,
                   options={"node_limit": int(node_limit), "presolve": True, "mip_rel_gap": 0.0})
    bound = float(-out.mip_dual_bound) if getattr(out, "mip_dual_bound", None) is not None else float("nan")
    if out.x is not None and out.status in (0, 1) and -out.fun > LCP_MILP_TMIN:
        tstar = float(out.x[-1])
        return "solution", out.x[:k] / tstar * (s_q / s_m), bound
    if out.status == 0 and np.isfinite(bound) and bound <= LCP_MILP_TMIN:
        return "infeasible", None, bound
    return "undecided", None, bound  # (z = y = t = 0 is feasible: HiGHS never proves the MILP infeasible)


@contextlib.contextmanager
def _stdout_silenced() -> Iterator[None]:
    """File descriptor 1 sent to /dev/null: HiGHS's MIP solver writes diagnostic lines there
    (``HighsMipSolverData::...``) that ``disp=False`` does not silence."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _milp_stage(q: np.ndarray, M: np.ndarray, start: np.ndarray, tol: float, failed: LCPResult,
                node_limit: int = MILP_NODE_LIMIT) -> LCPResult:
    """Last resort of :func:`solve_lcp`: :func:`lcp_milp` with ``node_limit``, its candidate checked exactly."""
    verdict, z, bound = lcp_milp(q, M, node_limit=node_limit)
    if verdict == "solution":
        assert z is not None  # (a "solution" verdict carries its candidate)
        basis = z > LCP_SCREEN_TOL * max(1.0, float(np.abs(z).max()))
        direct = _complementary_solution(q, M, basis)
        for cand in ([direct] if direct is not None else []) + [np.maximum(z, 0.0)]:
            if is_solution(q, M, cand, tol):
                return _result(q, M, _Attempt(cand, basis, (), ""), "milp", True, "")
        return replace(failed, reason=f"{failed.reason}; milp: its candidate fails the exact check")
    if verdict == "infeasible":
        return replace(failed, method="milp", certificate="milp",
                       reason=f"no solution (MILP: max t = {bound:.1e} <= {LCP_MILP_TMIN:g}); {failed.reason}")
    return replace(failed, reason=f"{failed.reason}; milp: undecided (node limit {node_limit})")


def _enumeration_stage(q: np.ndarray, M: np.ndarray, start: np.ndarray, tol: float, enumerate_max: int,
                       earlier: str, history: Sequence[int]) -> LCPResult:
    """Last stage of :func:`solve_lcp`: enumerate, or give up if k is large."""
    k = q.size
    failed = _Attempt(None, start, tuple(history), "")
    if k > enumerate_max:
        reason = (f"undecided: {earlier}; enumeration skipped "
                  f"(k={k} > enumerate_max={enumerate_max})")
        return _result(q, M, failed, "none", False, reason)
    members, Z = _feasible_bases(q, M, tol)
    if members.shape[0] == 0:
        reason = f"no solution (enumerated 2^{k} sets); {earlier}"
        return replace(_result(q, M, failed, "enumeration", False, reason), certificate="enumeration")
    basis, z = members[0].copy(), Z[0].copy()
    return _result(q, M, _Attempt(z, basis, (), ""), "enumeration", True, "")
