"""The exact quasi-static path: the event-driven solver and what it measures.

Owns the rates of a piece (:mod:`~pwl.path.rates`), the candidate steps to
the next event (:mod:`~pwl.path.events`), the consistent statuses at an
event (:mod:`~pwl.path.consistency`), the relaxation after an instability
(:mod:`~pwl.path.relax`), the solver loop (:mod:`~pwl.path.solver`), its
public entry point with the run directory sink (:mod:`~pwl.path.runner`)
and the observables of a state (:mod:`~pwl.path.observables`).

May import: :mod:`pwl.system`, :mod:`pwl.linalg`, :mod:`pwl.io`,
:mod:`pwl.errors`, :mod:`pwl.tolerances`, :mod:`pwl.version`.
"""
