"""The matrices of the paper's Section 3 (Eqs. 10-17) in the conventions of docs/theory.md.

Contract
--------
* Degrees of freedom (:class:`DofMap`): every disk not excluded has three,
  ``(x, y, r*theta)`` — the rotation is stored as the arc length so that all
  columns of ``c`` are dimensionless and ``V = c^T v`` is a velocity — then the
  right wall (x) and the top wall (y).  The left and bottom walls are fixed
  supports.  :class:`~pwl.system.model.Model` gives every disk dofs (rattlers are
  pinned there instead); ``DofMap.from_rattlers`` can exclude disks.
* Contact ``a`` owns columns ``2a`` (normal) and ``2a+1`` (tangential) of
  ``c`` (shape ``(n_dof, 2M)``).  Column ``2a`` has ``n`` on i's (x, y) rows,
  ``-n`` on j's, column ``2a+1`` has ``t`` and ``-t`` and ``+1`` on both
  rotation rows (Eqs. 6 and 9 with ``n`` from j to i, ``t = (n_y, -n_x)``).
  A wall adds ``-n`` (x or y component) to its own dof row in the normal
  column only: walls carry no rotation and slide freely along themselves.
* With these choices ``f = cF`` (Eq. 11) is the generalised force on the
  dofs (torques divided by r, conjugate to ``r theta``) and ``V = c^T v``
  (Eq. 13) gives ``(Vn, Vt)`` per contact as in Eq. 6.
* Equilibrium is ``f_ext = c K D`` (Eq. 16 with Eqs. 11-12); its rate is
  ``dg = H v`` with ``H = c K S c^T`` (Eq. 17).
* ``K`` is ``diag(Kn, Kt, ...)`` with ``Kt = 0`` on frictionless contacts
  (mu = 0: no tangential spring), ``S`` is block diagonal (Eq. 15).

Everything here is numpy/scipy only and returns scipy.sparse matrices in
CSC/CSR form.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pwl.system.contacts import OPEN, SLIP, Wall
from pwl.system.geometry import tangents

__all__ = ["DofMap", "contact_matrix", "stiffness_diagonal", "status_matrix",
           "stiffness_matrix", "external_force"]


@dataclass(frozen=True)
class DofMap:
    """Map of bodies to degree-of-freedom indices.

    Attributes
    ----------
    disk_dof : ndarray of int, shape (N,)
        Index of the x dof of each disk (y is +1, r*theta +2); -1 for rattlers.
    right, top : int
        Dof indices of the right wall (x) and top wall (y).
    n_dof : int
    """

    disk_dof: np.ndarray
    right: int
    top: int
    n_dof: int

    @classmethod
    def from_rattlers(cls, rattler: np.ndarray) -> "DofMap":
        active = ~np.asarray(rattler, dtype=bool)
        disk_dof = np.full(active.size, -1, dtype=np.int64)
        disk_dof[active] = 3 * np.arange(int(active.sum()))
        n3 = 3 * int(active.sum())
        return cls(disk_dof=disk_dof, right=n3, top=n3 + 1, n_dof=n3 + 2)

    def wall_dof(self, code: int) -> int:
        """Dof of a wall code, or -1 for the fixed left/bottom walls."""
        return {int(Wall.RIGHT): self.right, int(Wall.TOP): self.top}.get(int(code), -1)


def contact_matrix(normals: np.ndarray, radii: np.ndarray, i: np.ndarray, j: np.ndarray,
                   dofs: DofMap) -> sp.csc_matrix:
    """The contact matrix c of Eq. 11, shape (n_dof, 2M).

    Parameters
    ----------
    normals : ndarray, shape (M, 2)
        Unit normals from j to i (reference configuration).
    radii : ndarray, shape (N,)
        Unused for the arc-length rotation dofs (entries are 1); kept in the
        signature so a caller can switch to angle dofs without new plumbing.
    i, j : ndarray of int, shape (M,)
    dofs : DofMap

    Returns
    -------
    c : scipy.sparse.csc_matrix, shape (n_dof, 2M)
    """
    m = i.size
    t = tangents(normals)
    rows, cols, vals = [], [], []

    def put(dof, col, val):
        ok = dof >= 0
        rows.append(dof[ok])
        cols.append(col[ok])
        vals.append(val[ok])

    cn, ct = 2 * np.arange(m), 2 * np.arange(m) + 1
    di = dofs.disk_dof[i]
    for k in (0, 1):
        put(di + k * (di >= 0), cn, normals[:, k])
        put(di + k * (di >= 0), ct, t[:, k])
    put(np.where(di >= 0, di + 2, -1), ct, np.ones(m))
    pair = j >= 0
    dj = np.where(pair, dofs.disk_dof[np.where(pair, j, 0)], -1)
    for k in (0, 1):
        put(np.where(dj >= 0, dj + k, -1), cn, -normals[:, k])
        put(np.where(dj >= 0, dj + k, -1), ct, -t[:, k])
    put(np.where(dj >= 0, dj + 2, -1), ct, np.ones(m))
    wall_rows = np.array([dofs.wall_dof(code) if code < 0 else -1 for code in j], dtype=np.int64)
    axis = np.where(j == int(Wall.RIGHT), 0, 1)
    put(wall_rows, cn, -normals[np.arange(m), axis])
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(dofs.n_dof, 2 * m))


def stiffness_diagonal(kn: np.ndarray, kt: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Diagonal of K, shape (2M,): ``[Kn_0, Kt_0, Kn_1, Kt_1, ...]``.

    ``Kt`` is set to 0 where ``mu == 0`` (a frictionless contact has no
    tangential spring, docs/theory.md).
    """
    kdiag = np.empty(2 * kn.size)
    kdiag[0::2] = kn
    kdiag[1::2] = np.where(mu > 0, kt, 0.0)
    return kdiag


def status_matrix(status: np.ndarray, sgn_dt: np.ndarray, mu: np.ndarray, kn: np.ndarray,
                  kt: np.ndarray) -> sp.csr_matrix:
    """Block-diagonal status matrix S of Eq. 15, shape (2M, 2M).

    Parameters
    ----------
    status : ndarray of Status, shape (M,)
    sgn_dt : ndarray, shape (M,)
        Slip direction ``sgn Dt`` (+1 or -1), used for sliding contacts.
    mu, kn, kt : ndarray, shape (M,)

    Returns
    -------
    S : scipy.sparse.csr_matrix
        Identity block for sticking, ``[[1, 0], [-mu Kn/Kt sgnDt, 0]]`` for
        sliding, zero for open contacts.
    """
    m = status.size
    closed = status != OPEN
    slip = status == SLIP
    a = np.arange(m)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(slip, -mu * kn / np.where(kt > 0, kt, 1.0) * sgn_dt, 0.0)
    rows = np.concatenate([2 * a[closed], 2 * a[closed & ~slip] + 1, 2 * a[slip] + 1])
    cols = np.concatenate([2 * a[closed], 2 * a[closed & ~slip] + 1, 2 * a[slip]])
    vals = np.concatenate([np.ones(closed.sum()), np.ones((closed & ~slip).sum()), ratio[slip]])
    return sp.csr_matrix((vals, (rows, cols)), shape=(2 * m, 2 * m))


def stiffness_matrix(c: sp.spmatrix, kdiag: np.ndarray, S: sp.spmatrix) -> sp.csc_matrix:
    """H = c K S c^T of Eq. 17, shape (n_dof, n_dof)."""
    return sp.csc_matrix(c @ sp.diags(kdiag) @ S @ c.T)


def external_force(dofs: DofMap, lx0: float, ly0: float, pressure: float,
                   dsig: float = 0.0) -> np.ndarray:
    """f_ext of Eq. 16 under the linearised stress control of Eq. 1.

    The walls are pushed inward: ``-P0 Ly0`` on the right wall dof and
    ``-Lx0 (P0 + dsig)`` on the top wall dof; zero on disks.
    """
    f = np.zeros(dofs.n_dof)
    f[dofs.right] = -pressure * ly0
    f[dofs.top] = -lx0 * (pressure + dsig)
    return f
