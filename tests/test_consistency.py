"""pwl.path.consistency's search over the normal assignments of the apex contacts.

The statuses it finds are checked against a dense solve of Eq. 17 at every
event in tests/test_solver.py and on the hand-built cases of
tests/test_cases.py; here, how long the search goes on when no assignment's
friction LCP has a solution.
"""
import numpy as np

import pwl.path.consistency as consistency
from pwl.linalg.lcp import LCPResult
from pwl.path.events import forces
from pwl.path.rates import Rates, RateSolver
from pwl.system.contacts import Status
from pwl.system.model import build_model
from pwl.tolerances import DEFAULT


def _apex_setup(packing, n_apex):
    """The prepared state with ``n_apex`` contacts made apex (an ``open``
    trigger each, on distinct disks): (model, rs, forces, status, sgn, triggers)."""
    model = build_model(packing)
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    sgn = np.ones(model.n_contacts)
    rs = RateSolver(model, status)
    zero = np.zeros(model.n_contacts)
    f = forces(model, np.zeros(model.dofs.n_dof), model.dt0, status,
               Rates(np.zeros(model.dofs.n_dof), zero, zero, zero, 1.0))
    p = model.packing
    inner = np.flatnonzero((status != Status.OPEN) & (p.contacts_j >= 0))
    disks, picked = set(), []
    for a in inner:  # contacts of distinct disks, so none of them is local to a rattler
        ends = {int(p.contacts_i[a]), int(p.contacts_j[a])}
        if not ends & disks:
            picked.append(int(a))
            disks |= ends
        if len(picked) == n_apex:
            break
    return model, rs, f, status, sgn, [(a, "open") for a in picked]


def _failing_search(packing, n_apex, monkeypatch):
    """resolve() at the state of :func:`_apex_setup`, every friction LCP failing: the tries made."""
    model, rs, f, status, sgn, triggers = _apex_setup(packing, n_apex)
    tries, decided = [], []
    failed = LCPResult(np.zeros(1), np.zeros(1), np.zeros(1, bool), False, "none", 3, (0, 0, 0), "ray")

    def lcp_fails(step, apex_closed, warm, from_warm=False):
        (decided if step.milp else tries).append(apex_closed.copy())
        return None, failed, "ray", None

    monkeypatch.setattr(consistency, "_try_assignment", lcp_fails)
    monkeypatch.setattr(consistency, "_decide_mixed", lambda step: None)  # the search's own stages only
    res = consistency.resolve(model, rs, f, status, sgn, triggers, 1.0, DEFAULT)
    assert not res.solved and res.assignments == len(tries) + len(decided)
    assert (~consistency._local(model, status, res.apex)).sum() == n_apex
    # every LCP failed undecided: the first MAX_MILP_ASSIGNMENTS of them are given to the MILP, in order
    assert [d.tobytes() for d in decided] == [t.tobytes() for t in tries[:consistency.MAX_MILP_ASSIGNMENTS]]
    return tries, res


def test_many_apex_contacts_stop_after_the_lcp_failures_in_a_row(packing50, monkeypatch):
    """Beyond MAX_APEX_ENUMERATION apex contacts, MAX_LCP_FAILURES failed
    friction LCPs in a row end the search (without the rule: MAX_ASSIGNMENTS)."""
    n = consistency.MAX_APEX_ENUMERATION + 4
    tries, res = _failing_search(packing50, n, monkeypatch)
    assert len(tries) == consistency.MAX_LCP_FAILURES
    assert len({t.tobytes() for t in tries}) == len(tries)  # distinct assignments
    assert "in a row" in res.reason


def test_few_apex_contacts_are_enumerated_in_full(packing50, monkeypatch):
    """Up to MAX_APEX_ENUMERATION apex contacts every assignment is tried,
    failed LCPs or not: 2^n of them."""
    n = 6
    assert 2 ** n > consistency.MAX_LCP_FAILURES
    tries, _ = _failing_search(packing50, n, monkeypatch)
    assert len(tries) == 2 ** n


def test_warm_start_is_the_last_solved_sliding_set_on_the_new_variables():
    """:func:`pwl.path.consistency._warm_start`: the variables (contact, branch) that
    slid in the last solved friction LCP start in the basis, new ones out
    (an apex contact closed in this assignment only: both branches out)."""
    a = np.array([4, 7, 9, 12, 12])
    s = np.array([1.0, -1.0, 1.0, 1.0, -1.0])
    assert consistency._warm_start({}, a, s) == []
    assert consistency._warm_start(None, a, s) == []
    warm = {"sliding": {(7, -1.0), (9, -1.0), (3, 1.0)}}  # (9, -1): the other branch of 9
    (start,) = consistency._warm_start(warm, a, s)
    np.testing.assert_array_equal(start, [False, True, False, False, False])


def _cold_search(packing, monkeypatch, natural_solves_warm: bool):
    """resolve() where only the warm-started LCP of the natural guess is solved and consistent.

    Every friction LCP fails without a warm start but that of the assignment
    with the third apex contact flipped, which is solved (its sliding set
    becomes the warm start) and inconsistent; the natural guess is
    consistent when it has a warm start (``natural_solves_warm``), else its
    LCP fails again.  Returns the tries made, (assignment, warm start given),
    the natural guess (coupled apex contacts) and the Resolution.
    """
    n = consistency.MAX_APEX_ENUMERATION + 4
    model, rs, f, status, sgn, triggers = _apex_setup(packing, n)
    tries, natural = [], np.zeros(n, dtype=bool)  # every trigger opens its contact
    failed = LCPResult(np.zeros(1), np.zeros(1), np.zeros(1, bool), False, "none", 3, (0, 0, 0), "ray")
    solved = LCPResult(np.ones(1), np.zeros(1), np.ones(1, bool), True, "lemke", 2, (0, 0), "")

    def lcp(step, apex_closed, warm, from_warm=False):
        apex, local = step.apex, step.local
        coupled = apex_closed[~local]
        if step.milp:  # (the MILP stage, after every pivoting route: not counted here)
            return None, failed, "ray", None
        tries.append((coupled.copy(), bool(warm)))
        flipped = np.flatnonzero(coupled != natural)
        if flipped.tolist() == [2]:
            warm["sliding"] = {(int(apex[~local][2]), 1.0)}
            bad = np.zeros(apex.size, dtype=bool)
            bad[np.flatnonzero(~local)[2]] = True
            return None, solved, "inconsistent normal rates", bad
        if flipped.size == 0 and warm and natural_solves_warm:
            new = status.copy()
            new[apex[~apex_closed]] = Status.OPEN
            return (new, sgn.copy(), None), solved, "", None
        return None, failed, "ray", None

    monkeypatch.setattr(consistency, "_try_assignment", lcp)
    monkeypatch.setattr(consistency, "_decide_mixed", lambda step: None)  # the search's own stages only
    res = consistency.resolve(model, rs, f, status, sgn, triggers, 1.0, DEFAULT)
    assert (~consistency._local(model, status, res.apex)).sum() == n
    return tries, natural, res


def test_a_failed_cold_lcp_is_tried_again_from_the_first_warm_start(packing50, monkeypatch):
    """When no assignment is consistent, one whose friction LCP failed before
    any LCP of the event was solved is tried again, from the first solved
    sliding set (6400 disks, seed 1, event 1278: the consistent natural guess
    was otherwise never retried and the run stopped)."""
    tries, natural, res = _cold_search(packing50, monkeypatch, natural_solves_warm=True)
    assert res.solved and res.flips == 0 and res.assignments == len(tries)
    # natural (cold: fails), flips of contacts 0, 1 (fail), 2 (solved, inconsistent), then
    # MAX_LCP_FAILURES failures in a row end the search, and the natural guess is tried again
    assert len(tries) == 4 + consistency.MAX_LCP_FAILURES + 1
    np.testing.assert_array_equal(tries[0][0], natural)
    np.testing.assert_array_equal(tries[-1][0], natural)
    assert [w for _, w in tries[:4]] == [False] * 4 and all(w for _, w in tries[4:])


def test_cold_lcp_failures_are_tried_again_only_once_and_last(packing50, monkeypatch):
    tries, natural, res = _cold_search(packing50, monkeypatch, natural_solves_warm=False)
    assert not res.solved and res.assignments == len(tries) + consistency.MAX_MILP_ASSIGNMENTS  # (+ the MILP's)
    keys = [t.tobytes() for t, _ in tries]
    assert len(tries) == 4 + consistency.MAX_LCP_FAILURES + 3
    assert keys[0] == natural.tobytes() and keys[-3:] == keys[:3]  # the three cold failures, in order
    assert len(set(keys)) == len(keys) - 3


def test_an_event_that_pivoting_leaves_undecided_is_decided_by_the_milp(packing50, monkeypatch, tmp_path):
    """Every friction LCP of one event made to fail undecided (a cycle and a ray, no proof) unless the
    MILP may decide it: the event resolves, with no instability, and the path is the one the plain
    search finds (the MILP decides the assignments in the search's order, the natural guess first)."""
    from pwl.analysis.verify import verify_run
    from pwl.path.runner import run
    from pwl.system.protocol import sine

    proto = sine(0.2 * packing50.pressure, 0.75)
    plain = run(packing50, proto)
    real, spoiled = consistency.solve_lcp, []

    def undecided_unless_milp(q, M, start=None, *, milp=True, **kw):
        if not milp and not spoiled and np.asarray(q).size > 0:
            res = real(q, M, start, milp=False, **kw)
            if res.solved and res.z.any():  # the first event with sliding: its LCPs fail, undecided
                spoiled.append(True)
        if not milp and spoiled and len(spoiled) == 1:
            failed = real([-1.0], [[0.0]], milp=False)  # (an undecided result: no certificate)
            return LCPResult(np.zeros(len(q)), np.asarray(q, float), np.zeros(len(q), bool), False, "none",
                             failed.pivots, failed.history, "forced: cycle; ray")
        if milp:
            spoiled.append(True)  # the MILP stage ran: later events solve as usual
        return real(q, M, start, milp=milp, **kw)

    monkeypatch.setattr(consistency, "solve_lcp", undecided_unless_milp)
    forced = run(packing50, proto, outdir=tmp_path / "r")
    assert len(spoiled) >= 2  # an event was forced, and the MILP stage decided it
    assert forced.summary["instabilities"] == 0 and forced.summary["finished"]
    assert [(e["kind"], e["contact"]) for e in forced.events] == [(e["kind"], e["contact"]) for e in plain.events]
    assert verify_run(tmp_path / "r", recompute=False).ok  # (a plain rerun takes the unforced path)
