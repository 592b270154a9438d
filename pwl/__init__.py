"""pwl: exact, event-driven quasi-static mechanics of frictional 2D disk packings.

The public API:

* :func:`prepare` — a packing in exact equilibrium at pressure P0;
  :func:`load_packing`, :func:`save_packing` — the packing JSON format;
* :func:`sine`, :func:`points` — load protocols in multiples of P0, the
  units of ``pwl run --amplitude`` and ``--points``;
* :func:`run` — the exact path of a packing along a protocol, into a run
  directory or in memory; :func:`resume` continues a killed run directory;
  :func:`load_run` reads one.  Each returns a :class:`Run`, whose logs are
  numpy structured arrays (:class:`Table`);
* :class:`Packing`, :class:`Material`, :class:`Box` — the frozen state;
  :class:`Protocol`, :class:`RunOptions` — the run's inputs;
* :class:`Tolerances` — every numerical tolerance, in one place.

The figures are in :mod:`pwl.analysis.plots` (each returns a matplotlib
``Figure`` and accepts ``ax=``).  The names are imported on first use
(PEP 562), so that ``import pwl`` and the command line start without loading
numpy and scipy until a command needs them.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pwl.errors import DegeneracyWarning, PwlInputError, SolverError
from pwl.version import __version__

if TYPE_CHECKING:
    import os
    from collections.abc import Iterable

    from pwl.analysis.runs import Run, Table, load_run, resume, run
    from pwl.build.prepare import PrepareOptions, prepare
    from pwl.path.solver import RunOptions
    from pwl.system.packing import Box, Material, Packing
    from pwl.system.protocol import Protocol
    from pwl.tolerances import DEFAULT as DEFAULT_TOLERANCES
    from pwl.tolerances import Tolerances

#: Public name -> (module, attribute), imported on first access.
_LAZY = {"prepare": ("pwl.build.prepare", "prepare"), "PrepareOptions": ("pwl.build.prepare", "PrepareOptions"),
         "Packing": ("pwl.system.packing", "Packing"), "Material": ("pwl.system.packing", "Material"),
         "Box": ("pwl.system.packing", "Box"), "Tolerances": ("pwl.tolerances", "Tolerances"),
         "DEFAULT_TOLERANCES": ("pwl.tolerances", "DEFAULT"),
         "run": ("pwl.analysis.runs", "run"), "resume": ("pwl.analysis.runs", "resume"),
         "load_run": ("pwl.analysis.runs", "load_run"), "Run": ("pwl.analysis.runs", "Run"),
         "Table": ("pwl.analysis.runs", "Table"), "RunOptions": ("pwl.path.solver", "RunOptions"),
         "Protocol": ("pwl.system.protocol", "Protocol")}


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
    """Read and validate a packing JSON file (docs/formats.md).

    Parameters
    ----------
    path : path
        A file written by ``pwl prepare``, :func:`save_packing`, ``pwl import`` or ``pwl equilibrate``.

    Returns
    -------
    Packing

    Raises
    ------
    PwlInputError
        If the file is missing, is not JSON, or a field is invalid (the error names the field).
    """
    from pwl.io import load_packing as _load
    return _load(path)


def save_packing(packing: Packing, path: str | os.PathLike) -> None:
    """Write a packing JSON file (floats round-trip bit for bit).

    Parameters
    ----------
    packing : Packing
    path : path
        The file to write.
    """
    from pwl.io import save_packing as _save
    _save(packing, path)


def sine(amplitude: float, cycles: float) -> Protocol:
    """The paper's protocol ``dsig = amplitude P0 sin(2 pi t)``, ``t`` from 0 to ``cycles``.

    The same units as ``pwl run --amplitude A --cycles C``: the amplitude is
    a multiple of the packing's pressure P0 (under ``control="strain"`` a
    strain), resolved when :func:`run` meets the packing.

    Parameters
    ----------
    amplitude : float
        ``dsig_max / P0 > 0`` (e.g. 0.2).
    cycles : float
        A positive multiple of 0.25 (0.25 is the first loading quarter only).

    Returns
    -------
    Protocol
        A relative protocol, turning points ``0, A, -A, A, ..., 0``.

    Raises
    ------
    PwlInputError
        A non-positive amplitude, or ``cycles`` not a positive multiple of 0.25.
    """
    from pwl.system.protocol import sine as _sine
    return _sine(amplitude, cycles, relative=True)


def points(values: Iterable[float]) -> Protocol:
    """A protocol through the given turning points, in multiples of P0 (``pwl run --points``).

    Parameters
    ----------
    values : iterable of float
        At least two turning points, the first 0, consecutive ones distinct,
        in multiples of the packing's pressure P0 (strains under
        ``control="strain"``).

    Returns
    -------
    Protocol
        A relative protocol of ``kind == "points"``.

    Raises
    ------
    PwlInputError
        Fewer than two points, a non-finite point or two equal consecutive ones.
    """
    from pwl.system.protocol import turning_points
    return turning_points(values, relative=True)


__all__ = ["prepare", "PrepareOptions", "load_packing", "save_packing", "sine", "points", "run", "resume",
           "load_run", "Run", "Table", "Protocol", "RunOptions", "Packing", "Material",
           "Box", "Tolerances", "DEFAULT_TOLERANCES", "PwlInputError", "DegeneracyWarning",
           "SolverError", "__version__"]
