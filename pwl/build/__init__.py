"""Making packings: preparation at a pressure and equilibration of outside ones.

Owns :mod:`~pwl.build.prepare` (random disks compressed isotropically to P0,
then a Newton polish) and :mod:`~pwl.build.equilibrate` (Newton steps that
bring a near-equilibrium packing to exact equilibrium).

May import: :mod:`pwl.system`, :mod:`pwl.errors`, :mod:`pwl.tolerances`.
"""
