"""pwl: exact, event-driven quasi-static mechanics of frictional 2D disk packings.

The public API:

* :func:`prepare` — a packing in exact equilibrium at pressure P0;
* :func:`load_packing`, :func:`save_packing` — the packing JSON format;
* :class:`Packing`, :class:`Material`, :class:`Box` — the frozen state;
* :class:`Tolerances` — every numerical tolerance, in one place.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from pwl.build.prepare import PrepareOptions, prepare
from pwl.errors import DegeneracyWarning, PwlInputError, SolverError
from pwl.system.packing import Box, Material, Packing
from pwl.tolerances import DEFAULT as DEFAULT_TOLERANCES
from pwl.tolerances import Tolerances
from pwl.version import __version__

if TYPE_CHECKING:
    import os


def load_packing(path: str | os.PathLike) -> Packing:
    """Read and validate a packing JSON file (see docs/formats.md)."""
    from pwl.io import load_packing as _load
    return _load(path)


def save_packing(packing: Packing, path: str | os.PathLike) -> None:
    """Write a packing JSON file (floats round-trip bit for bit)."""
    from pwl.io import save_packing as _save
    return _save(packing, path)


__all__ = ["prepare", "PrepareOptions", "load_packing", "save_packing", "Packing", "Material",
           "Box", "Tolerances", "DEFAULT_TOLERANCES", "PwlInputError", "DegeneracyWarning",
           "SolverError", "__version__"]
