"""The status problem of an event as one mixed LCP: normal release and slip of every critical contact.

Contract
--------
With every apex contact closed in ``H_e`` (:class:`pwl.path.rates.RateSolver`),
each critical contact contributes unknown release rates: a friction-critical
contact its slip ``xi`` on its critical branch ``s``; an apex contact (``Fn =
Ft = 0``) a normal release ``lam`` (the part of the opening rate its normal
spring does not follow) and slips ``xi+``, ``xi-`` on both branches of its
one tangential spring.  For unknowns ``x`` and margins ``w``

    H_e v = dir gdot + Q x,      w = q + M x,      x >= 0, w >= 0, x^T w = 0,
    q = -dir P^T H_e^{-1} gdot,  M = D - P^T H_e^{-1} Q,

with, per variable (contact ``a``, ``ratio = mu Kn / Kt``):

=============  ==========================  ===================  ==========================
variable       row ``P``                   column ``Q``         margin ``w``
=============  ==========================  ===================  ==========================
slip ``s``     ``ratio cn_a + s ct_a``     ``s Kt_a ct_a``      ``(mu dFn + s dFt) / Kt``
release        ``cn_a``                    ``Kn_a cn_a``        ``dFn / Kn``
=============  ==========================  ===================  ==========================

(``dFn = -Kn cn^T v + Kn lam``, ``dFt = -Kt ct^T v + Kt (xi+ - xi-)``), and the
direct part ``D``: 1 on the diagonal, ``-1`` between the two branches of one
apex contact (they share the spring: ``[[1, -1], [-1, 1]]``), and ``ratio`` from
an apex contact's release to its two slip margins (``mu dFn`` moves with
``lam``).  The margins are those of the contact law: a closed contact keeps
``dFn >= 0`` unless it opens (``lam > 0``, then ``dFn = 0`` and, its margins
being ``+-dFt / Kt``, ``dFt = 0``); a slipping branch has ``dFs = 0``; a
sticking one ``dFs >= 0``.  So one solution gives every critical contact's
status at once, without a search over the apex contacts' open/closed
assignments: :func:`statuses` reads them off (an apex contact with
``lam > 0``, or with both branches slipping at ``dFn = dFt = 0``, opens; one
branch slipping slides; else it sticks).

Numerical modules only: numpy and the factor of ``H_e``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pwl.path.rates import RateSolver
from pwl.system.model import Model

__all__ = ["MixedLCP", "build", "statuses", "NORMAL"]

#: The ``kind`` of a normal-release variable (slip variables have kind ``+1`` or ``-1``, their branch).
NORMAL = 0


@dataclass(frozen=True)
class MixedLCP:
    """The event's status problem ``w = q + M x`` (see the module doc).

    Attributes
    ----------
    contact : ndarray of int, shape (k,)
        The contact of each variable.
    kind : ndarray of int, shape (k,)
        ``+1`` / ``-1`` a slip on that branch, ``NORMAL`` (0) a normal release.
    q : ndarray, shape (k,)
    M : ndarray, shape (k, k)
    Z : ndarray, shape (n_dof, k)
        ``H_e^{-1} Q``: the velocities of unit release rates.
    ve : ndarray, shape (n_dof,)
        ``H_e^{-1} gdot``.
    direction : float
    """

    contact: np.ndarray
    kind: np.ndarray
    q: np.ndarray
    M: np.ndarray
    Z: np.ndarray
    ve: np.ndarray
    direction: float

    def velocities(self, x: np.ndarray) -> np.ndarray:
        """``v = dir H_e^{-1} gdot + H_e^{-1} Q x``, shape (n_dof,), for release rates ``x`` (k,)."""
        return self.direction * self.ve + self.Z @ x


def _ratio(model: Model, contact: np.ndarray) -> np.ndarray:
    """``mu Kn / Kt`` of each contact, shape (k,) (0 for a frictionless one)."""
    kt = model.kt[contact]
    return np.where(model.frictional[contact], model.mu[contact] * model.kn[contact] / np.where(kt > 0, kt, 1.0), 0.0)


def _rows(kind: np.ndarray, ratio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of ``cn`` and ``ct`` in ``P`` (rows), each shape (k,); ``ratio`` of :func:`_ratio`."""
    normal = kind == NORMAL
    p_n = np.where(normal, 1.0, ratio)
    p_t = np.where(normal, 0.0, kind.astype(float))
    return p_n, p_t


def _direct(contact: np.ndarray, kind: np.ndarray, ratio: np.ndarray) -> np.ndarray:
    """The direct part ``D`` of ``M``, shape (k, k) (module doc); ``ratio`` of :func:`_ratio`."""
    k = contact.size
    D = np.eye(k)
    same = contact[:, None] == contact[None, :]
    slip = kind != NORMAL
    both = same & slip[:, None] & slip[None, :] & (kind[:, None] == -kind[None, :])
    D[both] = -1.0
    release = same & slip[:, None] & (kind[None, :] == NORMAL)
    D[release] = np.broadcast_to(ratio[:, None], (k, k))[release]
    return D


def _solves(model: Model, rs: RateSolver, contact: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """``H_e^{-1} Q``, shape (n_dof, k): the slips' columns ``s Kt z`` from the rate solver's
    cache of ``z = H_e^{-1} ct`` (the friction LCP's own solves), the releases' ``Kn H_e^{-1} cn`` solved."""
    Z = np.empty((model.dofs.n_dof, contact.size))
    slip = np.flatnonzero(kind != NORMAL)
    if slip.size:
        Z[:, slip] = rs.tangential_solves(contact[slip]) * (kind[slip] * model.kt[contact[slip]])
    normal = np.flatnonzero(kind == NORMAL)
    if normal.size:
        c = contact[normal]
        Z[:, normal] = rs.lu.solve(model.cn[:, c].toarray()) * model.kn[c]
    return Z


def build(model: Model, rs: RateSolver, fric: np.ndarray, branch: np.ndarray, apex: np.ndarray,
          direction: float) -> MixedLCP:
    """The mixed LCP of friction-critical contacts ``fric`` (branches ``branch``) and apex contacts ``apex``.

    Parameters
    ----------
    model : Model
    rs : RateSolver
        Factored with every contact of ``apex`` closed and effective.
    fric : ndarray of int, shape (nf,)
    branch : ndarray of float, shape (nf,)
    apex : ndarray of int, shape (na,)
        Apex contacts; frictionless ones get the release variable only.
    direction : float
        ``+1`` loading, ``-1`` unloading.

    Returns
    -------
    MixedLCP
        ``k = nf + na + 2 * (frictional apex contacts)`` variables, in the
        order: ``fric``; the releases of ``apex``; their ``+`` slips; their ``-`` slips.
    """
    fa = apex[model.frictional[apex]]
    contact = np.concatenate([fric, apex, fa, fa]).astype(int)
    kind = np.concatenate([np.asarray(branch, dtype=float), np.zeros(apex.size),
                           np.ones(fa.size), -np.ones(fa.size)]).astype(int)
    Z = _solves(model, rs, contact, kind)
    ve = rs.v_elastic()
    ratio = _ratio(model, contact)
    p_n, p_t = _rows(kind, ratio)
    X = np.column_stack([Z, ve])  # (one product with each of cn^T, ct^T for M and q)
    PX = p_n[:, None] * (model.cnT @ X)[contact] + p_t[:, None] * (model.ctT @ X)[contact]
    M = _direct(contact, kind, ratio) - PX[:, :-1]
    q = -direction * PX[:, -1]
    return MixedLCP(contact, kind, q, M, Z, ve, direction)


def statuses(lcp: MixedLCP, x: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The statuses a solution ``x`` gives the critical contacts.

    Parameters
    ----------
    lcp : MixedLCP
    x : ndarray, shape (k,)
        A solution of the LCP.
    floor : float
        Release rates at or below ``floor`` count as zero.

    Returns
    -------
    contacts : ndarray of int, shape (n,)
        The critical contacts, sorted.
    opened : ndarray of bool, shape (n,)
        Open after the event (a release, or both branches slipping).
    slip : ndarray of float, shape (n,)
        The sliding branch (``+1`` / ``-1``), 0 where the contact sticks or opens.
    """
    contacts = np.unique(lcp.contact)
    pos = np.searchsorted(contacts, lcp.contact)
    active = x > floor
    released = np.zeros(contacts.size, dtype=bool)
    np.logical_or.at(released, pos, active & (lcp.kind == NORMAL))
    plus = np.zeros(contacts.size, dtype=bool)
    minus = np.zeros(contacts.size, dtype=bool)
    np.logical_or.at(plus, pos, active & (lcp.kind == 1))
    np.logical_or.at(minus, pos, active & (lcp.kind == -1))
    opened = released | (plus & minus)
    slip = np.where(opened, 0.0, np.where(plus, 1.0, np.where(minus, -1.0, 0.0)))
    return contacts, opened, slip
