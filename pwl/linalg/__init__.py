"""Linear algebra of the event path, free of mechanics.

Owns the sparse LU factor with low-rank (Woodbury) updates
(:mod:`~pwl.linalg.factor`) and the linear complementarity solvers
(:mod:`~pwl.linalg.lcp`).

May import: :mod:`pwl.errors`, :mod:`pwl.tolerances` (and numpy, scipy).
"""
