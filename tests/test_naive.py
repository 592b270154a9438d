"""The benchmark's naive reference (benchmarks/naive.py): its Lemke and its path.

* :func:`lemke` against principal pivoting (:func:`pwl.linalg.lcp.solve_lcp`,
  another algorithm) on LCPs with one solution (``M`` positive definite),
  and on a hand-solved problem with no solution (a ray);
* the naive route factors ``H_e`` afresh at every event (counted) and
  solves its status LCPs by Lemke;
* the naive route and pwl's give the same events of a 50-disk and a
  100-disk cycle up to round-off: the same kinds, contacts and statuses,
  loads and strains within :data:`pwl.tolerances.RERUN_MATCH` of their
  column's size (two routes to one path, which differ by round-off only).
"""
from __future__ import annotations

import numpy as np
import pytest

import pwl.path.solver as solver_mod
from pwl.linalg.lcp import is_solution, solve_lcp
from pwl.path.runner import run
from pwl.system.protocol import sine
from pwl.tolerances import LCP_TOL, RERUN_MATCH

from _packings import prepared

naive = pytest.importorskip("benchmarks.naive")


@pytest.mark.parametrize("seed", range(8))
def test_lemke_finds_the_one_solution(seed):
    rng = np.random.default_rng(seed)
    k = 12
    A = rng.normal(size=(k, k))
    M = A @ A.T + 0.1 * np.eye(k) + 0.5 * (A - A.T)  # positive definite, not symmetric: one solution
    q = rng.normal(size=k)
    z, pivots = naive.lemke(q, M)
    assert z is not None and pivots > 0
    assert is_solution(q, M, z, LCP_TOL)
    other = solve_lcp(q, M)
    assert other.solved
    np.testing.assert_allclose(z, other.z, rtol=1e-9, atol=1e-12)


def test_lemke_ends_on_a_ray_without_a_solution():
    # w = -1 - z >= 0 has no z >= 0: Lemke's z0 enters, then z1 has no blocking row
    z, _ = naive.lemke(np.array([-1.0]), np.array([[-1.0]]))
    assert z is None


def test_lemke_of_a_feasible_q_is_zero():
    z, pivots = naive.lemke(np.array([1.0, 0.0]), np.array([[1.0, 5.0], [-3.0, 2.0]]))
    assert z is not None and pivots == 0 and not z.any()


def _events(result):
    return [(e["kind"], e["contact"], e.get("status")) for e in result.events]


@pytest.mark.parametrize("n", [50, 100])
def test_the_naive_route_takes_pwls_path(n, monkeypatch):
    p = prepared(n, 1)
    proto = sine(0.2 * p.pressure, 1.25)
    fast = run(p, proto)
    factors = []
    real = solver_mod.RateSolver

    class Counted(real):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            factors.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(solver_mod, "RateSolver", Counted)
    slow = naive.naive_run(p, proto)
    events = slow.summary["events"]
    assert events == fast.summary["events"] > 10
    assert len(factors) >= events  # a fresh factor of H_e after every event
    assert _events(slow) == _events(fast)
    methods = [e["method"] for e in slow.events]
    assert "lemke" in methods and "pivoting" not in methods  # pwl's own pivoting only where Lemke fails
    for column in ("dsig", "gamma"):
        a = np.array([e[column] for e in fast.events], dtype=float)
        b = np.array([e[column] for e in slow.events], dtype=float)
        assert np.abs(a - b).max() <= RERUN_MATCH * np.abs(a).max()
