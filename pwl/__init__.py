"""pwl: exact, event-driven quasi-static mechanics of frictional 2D disk packings.

The public API:

* :func:`prepare` — a packing in exact equilibrium at pressure P0;
* :func:`load_packing`, :func:`save_packing` — the packing JSON format;
* :class:`Packing`, :class:`Material`, :class:`Box` — the frozen state;
* :class:`Tolerances` — every numerical tolerance, in one place.

The names are imported on first use (PEP 562), so that ``import pwl`` and
the command line start without loading numpy and scipy until a command
needs them.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pwl.errors import DegeneracyWarning, PwlInputError, SolverError
from pwl.version import __version__

if TYPE_CHECKING:
    import os

    from pwl.build.prepare import PrepareOptions, prepare
    from pwl.system.packing import Box, Material, Packing
    from pwl.tolerances import DEFAULT as DEFAULT_TOLERANCES
    from pwl.tolerances import Tolerances

#: Public name -> (module, attribute), imported on first access.
_LAZY = {"prepare": ("pwl.build.prepare", "prepare"), "PrepareOptions": ("pwl.build.prepare", "PrepareOptions"),
         "Packing": ("pwl.system.packing", "Packing"), "Material": ("pwl.system.packing", "Material"),
         "Box": ("pwl.system.packing", "Box"), "Tolerances": ("pwl.tolerances", "Tolerances"),
         "DEFAULT_TOLERANCES": ("pwl.tolerances", "DEFAULT")}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attribute = _LAZY[name]
        value = getattr(importlib.import_module(module), attribute)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pwl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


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
