"""Nonlinear contact geometry: normals and gaps from positions, neighbour search.

Contract
--------
Pure functions of disk positions, radii and wall positions (no state):

* :func:`contact_geometry` returns, for given contact pairs, the unit normal
  ``n`` pointing **from j to i** and the gap ``dn = |x_i - x_j| - r_i - r_j``
  (disk pairs) or the distance to the wall minus ``r_i`` (walls).
  ``dn < 0`` is overlap.
* :func:`potential_contacts` lists every pair (and disk-wall pair) whose gap
  is below ``cutoff``; pairs are ordered with ``i < j`` for disks and
  sorted, so the output is deterministic.

Wall normals point into the box: left ``(1, 0)``, right ``(-1, 0)``,
bottom ``(0, 1)``, top ``(0, -1)``.
"""
from __future__ import annotations

import numpy as np

from pwl.system.contacts import Wall
from pwl.system.packing import Box

__all__ = ["WALL_NORMALS", "contact_geometry", "potential_contacts", "tangents"]

WALL_NORMALS = {
    int(Wall.LEFT): (1.0, 0.0),
    int(Wall.RIGHT): (-1.0, 0.0),
    int(Wall.BOTTOM): (0.0, 1.0),
    int(Wall.TOP): (0.0, -1.0),
}


def tangents(normals: np.ndarray) -> np.ndarray:
    """Tangent ``t = n x z = (n_y, -n_x)`` for each normal, shape (M, 2)."""
    return np.stack([normals[:, 1], -normals[:, 0]], axis=1)


def _wall_gap(positions: np.ndarray, radii: np.ndarray, box: Box, i: np.ndarray, code: int) -> np.ndarray:
    x, y, r = positions[i, 0], positions[i, 1], radii[i]
    return {
        int(Wall.LEFT): x - box.x_left - r,
        int(Wall.RIGHT): box.x_right - x - r,
        int(Wall.BOTTOM): y - box.y_bottom - r,
        int(Wall.TOP): box.y_top - y - r,
    }[code]


def contact_geometry(positions: np.ndarray, radii: np.ndarray, box: Box, i: np.ndarray,
                     j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normals and gaps of the given contacts.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    radii : ndarray, shape (N,)
    box : pwl.system.packing.Box
    i, j : ndarray of int, shape (M,)
        Contact bodies, ``j < 0`` a wall code.

    Returns
    -------
    normals : ndarray, shape (M, 2)
        Unit normal from j to i.
    dn : ndarray, shape (M,)
        Gap (< 0 overlap).
    """
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    normals = np.zeros((i.size, 2))
    dn = np.zeros(i.size)
    pair = j >= 0
    d = positions[i[pair]] - positions[j[pair]]
    dist = np.hypot(d[:, 0], d[:, 1])
    normals[pair] = d / dist[:, None]
    dn[pair] = dist - radii[i[pair]] - radii[j[pair]]
    for code, nrm in WALL_NORMALS.items():
        sel = j == code
        normals[sel] = nrm
        dn[sel] = _wall_gap(positions, radii, box, i[sel], code)
    return normals, dn


def potential_contacts(positions: np.ndarray, radii: np.ndarray, box: Box,
                       cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """All disk-disk and disk-wall pairs with gap below ``cutoff``.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    radii : ndarray, shape (N,)
    box : pwl.system.packing.Box
    cutoff : float
        Largest gap (length units) of a listed pair.

    Returns
    -------
    i, j : ndarray of int, shape (M,)
        Sorted by (i, j) with disks before walls for each i; ``i < j`` for
        disk pairs.
    """
    from scipy.spatial import cKDTree  # (only where pairs are listed: a model is built without it)

    tree = cKDTree(positions)
    reach = 2.0 * float(radii.max()) + cutoff
    pairs = tree.query_pairs(reach, output_type="ndarray")
    if pairs.size == 0:
        pairs = np.zeros((0, 2), dtype=np.int64)
    a, b = pairs[:, 0], pairs[:, 1]
    gap = np.hypot(*(positions[a] - positions[b]).T) - radii[a] - radii[b]
    keep = gap < cutoff
    ii = [np.minimum(a, b)[keep]]
    jj = [np.maximum(a, b)[keep]]
    n = positions.shape[0]
    every = np.arange(n)
    for code in WALL_NORMALS:
        g = _wall_gap(positions, radii, box, every, code)
        sel = every[g < cutoff]
        ii.append(sel)
        jj.append(np.full(sel.size, code))
    i = np.concatenate(ii).astype(np.int64)
    j = np.concatenate(jj).astype(np.int64)
    # disks (j >= 0) first in increasing j, then walls -1, -2, -3, -4
    key_j = np.where(j >= 0, j, n - j)
    order = np.lexsort((key_j, i))
    return i[order], j[order]
