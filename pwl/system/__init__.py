"""The linearised mechanical system: the packing and the matrices of Eq. 17.

Owns the frozen state of a packing (:mod:`~pwl.packing`), contact
geometry (:mod:`~pwl.system.geometry`), contact statuses and rattlers
(:mod:`~pwl.system.contacts`), the sparse matrices ``c``, ``K``, ``S`` and the
degrees of freedom (:mod:`~pwl.system.matrices`), the assembled model
(:mod:`~pwl.system.model`) and the load protocol (:mod:`~pwl.system.protocol`).

May import: :mod:`pwl.linalg`, :mod:`pwl.errors`, :mod:`pwl.tolerances`
(and numpy, scipy, networkx).  Nothing here knows about the event path,
files or the command line.
"""
