"""Forced instabilities, shared by the solver's tests: the consistency steps
on the way down are told they have no consistent status set, so the
instability path (relaxations, their rows and counts) runs whatever the
packing."""
from dataclasses import replace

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
