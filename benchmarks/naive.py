"""The naive reference of the benchmark: a full refactor and dense Lemke at every event.

Contract
--------
:func:`naive_run` follows the same path as :func:`pwl.path.runner.run` with
the per-event economies of pwl taken out, so that ``python -m benchmarks``
can say how much they are worth, measured in the same run:

* **a full refactor at every event**: ``RunOptions(linear_algebra="refactor",
  checkpoint_every=1)``.  After every event the solver factors ``H_e`` of the
  current closed set afresh (a new :class:`pwl.path.rates.RateSolver`: one
  sparse LU of the whole matrix, every cached solve dropped) and solves the
  next piece's rates from scratch; every open or close tried inside the
  status problem refactors the whole matrix again instead of a low-rank
  update;
* **dense Lemke for every status LCP**: each LCP the consistency step forms
  (the friction LCP of every assignment tried, the mixed LCP) is solved by
  :func:`lemke`, the textbook complementary pivoting on the dense tableau
  ``[I, -M, -d | q]`` with the covering vector ``d = 1``, instead of
  principal pivoting from the current statuses.  Where Lemke's method ends on
  a ray or at its pivot limit (it can, although a solution exists, for the
  non-symmetric matrices of friction), the LCP goes to
  :func:`pwl.linalg.lcp.solve_lcp`, so that the naive route decides every
  event that pwl decides.

Everything else (the event search, the staging of the status problem, the
rattlers, the logs) is pwl's own loop, so the two routes take the same path
up to round-off where every status LCP has one solution (tests/test_naive.py
checks the events of a 50-disk cycle).  The module is part of the
benchmarks, not of the package.
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np

import pwl.path.consistency as consistency_mod
from pwl.linalg.lcp import LCPResult, is_solution, solve_lcp
from pwl.path.runner import RunResult, run
from pwl.path.solver import RunOptions
from pwl.system.packing import Packing
from pwl.system.protocol import Protocol

#: The options of the naive route (module docstring).
NAIVE_OPTIONS = RunOptions(linear_algebra="refactor", checkpoint_every=1)
#: Lemke's pivot limit per LCP, in multiples of the LCP's size.
PIVOTS_PER_VARIABLE = 20
#: Relative pivot tolerance of :func:`lemke` (a column entry counts as positive above this times its column's size).
PIVOT_RTOL = 1e-12


def lemke(q: np.ndarray, M: np.ndarray, max_pivots: int | None = None) -> tuple[np.ndarray | None, int]:
    """Lemke's complementary pivoting for ``w = q + M z >= 0, z >= 0, z^T w = 0``, on the dense tableau.

    Parameters
    ----------
    q : ndarray, shape (k,)
    M : ndarray, shape (k, k)
    max_pivots : int, optional
        Default ``PIVOTS_PER_VARIABLE * k``.

    Returns
    -------
    z : ndarray, shape (k,), or None
        The solution, or None where the method ends on a ray or at the limit.
    pivots : int
        Pivots made (the artificial variable's entry included).
    """
    k = q.size
    if k == 0 or np.all(q >= 0):
        return np.zeros(k), 0
    limit = PIVOTS_PER_VARIABLE * k if max_pivots is None else max_pivots
    # columns: w (0..k-1), z (k..2k-1), z0 (2k); rows: w - M z - d z0 = q
    T = np.hstack([np.eye(k), -M, -np.ones((k, 1)), q[:, None]]).astype(float)
    basic = np.arange(k)
    row = int(np.argmin(q))
    entering, pivots = 2 * k, 0
    while pivots <= limit:
        leaving = int(basic[row])
        T[row] /= T[row, entering]
        others = np.arange(k) != row
        T[others] -= np.outer(T[others, entering], T[row])
        basic[row] = entering
        pivots += 1
        if leaving == 2 * k:  # z0 left the basis: a complementary solution
            z = np.zeros(k)
            in_z = (basic >= k) & (basic < 2 * k)
            z[basic[in_z] - k] = T[in_z, -1]
            return np.maximum(z, 0.0), pivots
        entering = leaving + k if leaving < k else leaving - k  # the complement of the variable that left
        col = T[:, entering]
        positive = col > PIVOT_RTOL * max(float(np.abs(col).max()), 1.0)
        if not positive.any():
            return None, pivots  # a ray
        ratio = np.full(k, np.inf)
        ratio[positive] = T[positive, -1] / col[positive]
        rmin = float(ratio.min())  # (below zero by round-off where a basic value is -0 to a few ulps)
        best = np.flatnonzero(ratio <= rmin + 1e-12 * abs(rmin) + 1e-300)
        if not best.size:
            return None, pivots  # (a NaN in the tableau)
        z0_row = best[basic[best] == 2 * k]  # a tie with z0 ends the method
        row = int(z0_row[0] if z0_row.size else best[0])
    return None, pivots


def naive_lcp(q, M, start=None, *, tol: float, **kwargs) -> LCPResult:
    """A status LCP solved by :func:`lemke`; where it finds no solution, by :func:`pwl.linalg.lcp.solve_lcp`.

    The signature is that of :func:`~pwl.linalg.lcp.solve_lcp`, for which it
    stands in (:func:`naive_status_problem`).
    """
    q, M = np.asarray(q, dtype=float), np.asarray(M, dtype=float)
    z, pivots = lemke(q, M)
    if z is not None and is_solution(q, M, z, tol):
        basis = z > 0
        return LCPResult(z=z, w=q + M @ z, basis=basis, solved=True, method="lemke", pivots=pivots,
                         history=tuple(range(pivots)), reason="")
    return solve_lcp(q, M, start, tol=tol, **kwargs)


@contextlib.contextmanager
def naive_status_problem() -> Iterator[None]:
    """Inside the block, the consistency step solves its LCPs by :func:`naive_lcp`."""
    real = consistency_mod.solve_lcp
    consistency_mod.solve_lcp = naive_lcp
    try:
        yield
    finally:
        consistency_mod.solve_lcp = real


def naive_run(packing: Packing, protocol: Protocol, **kwargs) -> RunResult:
    """:func:`pwl.path.runner.run` by the naive route (module docstring); ``kwargs`` as there, but ``options``.

    Returns
    -------
    RunResult
    """
    with naive_status_problem():
        return run(packing, protocol, options=NAIVE_OPTIONS, **kwargs)
