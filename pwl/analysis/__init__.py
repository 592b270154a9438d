"""Runs as Python objects, and reading and judging finished runs.

Owns the Python API of a run (:mod:`~pwl.analysis.runs`: ``pwl.run``,
``pwl.resume``, ``pwl.load_run``), the one reader of run directories (:mod:`~pwl.analysis.rundir`), the
invariant checks (:mod:`~pwl.analysis.verify`), the paper's measured claims
(:mod:`~pwl.analysis.report`), the figures (:mod:`~pwl.analysis.plots`) and
grids of runs (:mod:`~pwl.analysis.sweep`).

May import: :mod:`pwl.path`, :mod:`pwl.build`, :mod:`pwl.io`,
:mod:`pwl.system`, :mod:`pwl.linalg`, the top-level modules.
"""
