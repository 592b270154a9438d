"""File formats of pwl (documented in docs/formats.md).

Owns the packing JSON format (:mod:`~pwl.io.packing_json`, re-exported
here), the run directory's streamed logs and checkpoints
(:mod:`~pwl.io.runlog`), LAMMPS data and dump files (:mod:`~pwl.io.lammps`),
legacy VTK and contact CSV (:mod:`~pwl.io.vtk`), and the Yade export script
(``pwl/io/scripts/yade_to_pwl.py``, run inside Yade).

May import: :mod:`pwl.system`, :mod:`pwl.linalg`, :mod:`pwl.errors`,
:mod:`pwl.tolerances`.
"""
from __future__ import annotations

from pwl.io.packing_json import FORMAT_VERSION, load_packing, packing_from_dict, packing_to_dict, save_packing

__all__ = ["save_packing", "load_packing", "packing_to_dict", "packing_from_dict",
           "FORMAT_VERSION"]
