"""The packing: disks, walls, material and potential contacts, as a frozen state.

Contract
--------
:class:`Packing` is an immutable description of a 2D packing of disks in a
rectangular box of four walls, in the conventions of docs/theory.md:

* disk ``k`` has centre ``positions[k]`` and radius ``radii[k]``;
* the box is ``x_left <= x <= x_right``, ``y_bottom <= y <= y_top``;
* ``contacts_i[a]``, ``contacts_j[a]`` name the bodies of potential contact
  ``a`` (``j < 0`` is a wall, see :class:`pwl.system.contacts.Wall`), ``dn[a]`` is
  its normal spring elongation (``< 0`` overlap, closed) or its gap (``> 0``,
  open) and ``dt[a]`` its tangential spring elongation (0 for open contacts);
* ``rattler[k]`` flags disks that carry no load (see
  :func:`pwl.system.contacts.find_rattlers`).  They are kept, not deleted.

A Packing is created by :func:`pwl.build.prepare.prepare` or read by
:func:`pwl.io.load_packing`; it never changes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Material", "Box", "Packing"]


@dataclass(frozen=True)
class Material:
    """Contact law parameters (Eqs. 3-4).

    Parameters
    ----------
    kn, kt : float
        Normal and tangential spring constants (> 0 and >= 0).
    mu : float
        Friction coefficient between disks (>= 0).
    mu_wall : float
        Friction coefficient between disks and walls (>= 0; 0 = frictionless).
    """

    kn: float = 1.0
    kt: float = 0.5
    mu: float = 0.5
    mu_wall: float = 0.0


@dataclass(frozen=True)
class Box:
    """Positions of the four walls.

    Parameters
    ----------
    x_left, x_right : float
        x of the left and the right wall (``x_left < x_right``).
    y_bottom, y_top : float
        y of the bottom and the top wall (``y_bottom < y_top``).
    """

    x_left: float
    x_right: float
    y_bottom: float
    y_top: float

    @property
    def lx(self) -> float:
        """The box width ``x_right - x_left``."""
        return self.x_right - self.x_left

    @property
    def ly(self) -> float:
        """The box height ``y_top - y_bottom``."""
        return self.y_top - self.y_bottom


@dataclass(frozen=True)
class Packing:
    """A packing in (or near) static equilibrium (docs/formats.md, the packing file).

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
        Disk centres.
    radii : ndarray, shape (N,)
        Disk radii.
    rattler : ndarray of bool, shape (N,)
        The disks that carry no load in the prepared state.
    box : Box
        The walls.
    material : Material
        The contact law.
    pressure : float
        The confining pressure P0.
    contacts_i, contacts_j : ndarray of int, shape (M,)
        The bodies of each potential contact: ``i`` a disk, ``j`` a disk
        ``> i`` or a wall code (``-1`` left, ``-2`` right, ``-3`` bottom,
        ``-4`` top).
    dn, dt : ndarray, shape (M,)
        Normal elongation (``< 0``: overlap, closed) or gap (``> 0``: open),
        and tangential elongation.
    meta : dict
        Free-form provenance (seed, generator, residual ...).
    """

    positions: np.ndarray
    radii: np.ndarray
    rattler: np.ndarray
    box: Box
    material: Material
    pressure: float
    contacts_i: np.ndarray
    contacts_j: np.ndarray
    dn: np.ndarray
    dt: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n_disks(self) -> int:
        return int(self.radii.shape[0])

    @property
    def n_contacts(self) -> int:
        return int(self.contacts_i.shape[0])

    @property
    def closed(self) -> np.ndarray:
        """Closed contacts (overlap), shape (M,) bool."""
        return self.dn < 0.0

    def mu_per_contact(self) -> np.ndarray:
        """Friction coefficient of each contact, shape (M,)."""
        return np.where(self.contacts_j < 0, self.material.mu_wall, self.material.mu)
