"""Independent checks of the event path.

Owns the small-step reference solver without event logic
(:mod:`~pwl.validation.reference`), the high-precision replay of a logged
path (:mod:`~pwl.validation.replay`) and the comparison of a finished run
with the reference up to its first branch point
(:mod:`~pwl.validation.branch`).

May import: :mod:`pwl.analysis`, :mod:`pwl.path` and everything below them.
"""

#: ``pwl check-reference`` follows runs of at most this many disks (the
#: small-step reference solves a dense system per step).
MAX_DISKS = 40
