"""Forced instabilities, shared by the solver's tests: the consistency steps
on the way down are told they have no consistent status set, so the
instability path (relaxations, their rows and counts) runs whatever the
packing; and the relaxation's convex Tresca route, forced by failing its
first active-set iteration."""
from dataclasses import replace

import pwl.path.relax as relax_module
import pwl.path.solver as solver


def force_no_consistent_set(monkeypatch, once: bool = True) -> None:
    """Make the consistency steps of the A -> -A segment report no consistent
    status set: only the first of them (``once``), or all."""
    real, done = solver.resolve, []

    def flaky(*args, **kw):
        res = real(*args, **kw)
        if args[6] < 0 and not (once and done):  # args[6]: the direction of travel
            done.append(True)
            return replace(res, solved=False, reason="forced by the test")
        return res

    monkeypatch.setattr(solver, "resolve", flaky)


def force_tresca_route(monkeypatch) -> list[bool]:
    """Fail relax()'s first active-set iteration, so that the Tresca route runs and the active-set
    iteration polishes its statuses.  Returns the list that records, per active-set call, whether
    it started from given statuses (``du_pin``): ``[False, True]`` after one relaxation."""
    real, calls = relax_module._active_set, []

    def first_fails(*args, **kw):
        calls.append(kw.get("du_pin") is not None)
        return None if len(calls) == 1 else real(*args, **kw)

    monkeypatch.setattr(relax_module, "_active_set", first_fails)
    return calls
