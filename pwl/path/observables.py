"""Macroscopic and energetic observables of a state or a piece.

Contract
--------
Pure functions of the model, the state arrays and the piece rates:

* strain: ``gamma = dLx/Lx0 - dLy/Ly0`` (the paper's Eq. 2 with the sign
  flipped so that compression along y gives ``gamma > 0`` and a positive
  stiffness; docs/theory.md says why);
* elastic energy ``E = sum_closed (Kn Dn^2 + Kt Dt^2) / 2``, plus the
  load stiffness's ``P0 u_right u_top`` under ``wall_force="current"``
  (:class:`~pwl.system.model.Model`; the functions that need it take ``u``);
* the equilibrium residual ``max |c K D + G u - f_ext|`` relative to the mean
  contact force;
* the microscopic stiffness ``V*^T K S V* (+ v*^T G v*)`` (Eq. 27) and the macroscopic
  ``k = d dsig / d gamma`` of a piece, linked exactly by
  ``V*^T K S V* = (gdot . v*) d dsig / d gamma`` (docs/theory.md, Eq. 27');
* the *unloaded disks* of a state: disks in the load-bearing structure (not
  rattlers of its closed set) whose closed contacts all carry zero normal
  force.  Such a disk is in equilibrium wherever it moves without closing
  a gap, so statics does not fix its motion: the quasi-static path is not
  unique from there on (:func:`unloaded_disks`).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pwl.path.rates import Rates
from pwl.system.contacts import OPEN, SLIP, find_rattlers_fast
from pwl.system.model import Model
from pwl.tolerances import DEFAULT, Tolerances

__all__ = ["gamma", "dgamma", "elastic_energy", "equilibrium_residual", "vksv", "stiffness",
           "piece_work", "piece_dissipation", "unloaded_disks"]


def gamma(model: Model, u: np.ndarray) -> float:
    """Deviatoric strain of displacement u."""
    return float(u[model.dofs.right] / model.lx0 - u[model.dofs.top] / model.ly0)


def dgamma(model: Model, v: np.ndarray) -> float:
    """d gamma / d tau for velocity v."""
    return float(v[model.dofs.right] / model.lx0 - v[model.dofs.top] / model.ly0)


def elastic_energy(model: Model, dn: np.ndarray, dt: np.ndarray, status: np.ndarray,
                   u: np.ndarray | None = None) -> float:
    """The stored energy: the springs' plus :meth:`~pwl.system.model.Model.load_energy` of ``u``.

    ``u`` (shape (n_dof,)) is needed under ``wall_force="current"`` only.
    """
    per_contact = model.kn * dn * dn + model.kt * dt * dt  # (one masked gather, not four)
    e = float(0.5 * per_contact[status != OPEN].sum())
    return e + model.load_energy(u) if model.current_box else e


def equilibrium_residual(model: Model, dn: np.ndarray, dt: np.ndarray, status: np.ndarray,
                         load: float, u: np.ndarray | None = None, applied: np.ndarray | None = None) -> float:
    """``max |c K D + G u - f_ext|`` over the dofs, relative to the mean contact force.

    Under strain control the top wall's force is the reaction, so its row
    is balanced by definition and only the other dofs count.  ``u`` (shape
    (n_dof,)) is needed under ``wall_force="current"`` only.  ``applied``
    (shape (n_dof,)): the state's :meth:`~pwl.system.model.Model.applied_force`
    when the caller has it.
    """
    closed = status != OPEN
    f = model.internal_force(dn, dt, closed, u)
    if applied is None:
        applied = model.applied_force(dn, dt, closed, load)
    return float(np.abs(f - applied).max() / model.force_scale)


def unloaded_disks(model: Model, u: np.ndarray, status: np.ndarray,
                   tol: Tolerances = DEFAULT, dn: np.ndarray | None = None,
                   rattlers: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Disks that are not rattlers of the closed set but carry no load.

    A disk is *unloaded* when it has closed contacts, every one of them
    with ``|Fn| <= tol.critical * force_scale`` (the zero-force test of the
    status LCP, so ``|Ft| <= mu Fn`` is zero too), and
    :meth:`~pwl.system.model.Model.structure` does not make it a dynamic rattler
    (it keeps two or more closed contacts with the wall-anchored network).
    Forces in equilibrium are then independent of its position: any motion
    of it that closes no gap keeps every contact law and the equilibrium,
    so its path, and with it the load at which it takes load again, is not
    fixed by statics.  The event solver follows one such path (its rule is
    in :mod:`pwl.path.consistency`); another valid solver can follow another.

    The rattlers here are those of the plain rule (no chord test,
    :func:`~pwl.system.contacts.find_rattlers_fast` without normals): a disk on
    two zero-force frictional contacts whose chord leaves a friction cone
    is a dynamic rattler of the structure, carried by the solver's
    convention (:func:`pwl.path.rates.carry`), and which of its two contacts
    stay shut is no more fixed by statics; it counts as unloaded.

    Parameters
    ----------
    model : Model
    u : ndarray, shape (n_dof,)
        Dof displacement.
    status : ndarray of int8, shape (M,)
    tol : Tolerances
    dn : ndarray, shape (M,), optional
        ``dn0 + cn^T u`` when the caller has it.
    rattlers : callable, optional
        ``rattlers(closed)``: the plain-rule rattlers (bool, shape (N,)) of a
        closed set, when the caller keeps them (the solver's cache,
        :meth:`pwl.path.solver.Context.plain_rattlers`).

    Returns
    -------
    ndarray of int
        Sorted disk indices.
    """
    closed = status != OPEN
    fn = -model.kn * (model.dn0 + model.cnT @ u if dn is None else dn)
    loaded_contact = closed & (np.abs(fn) > tol.critical * model.force_scale)
    if not (closed & ~loaded_contact).any():  # no closed contact at zero force: every touched disk is loaded
        return np.zeros(0, dtype=np.intp)
    p = model.packing
    rattler = (find_rattlers_fast(p.n_disks, p.contacts_i, p.contacts_j, closed, model.frictional)
               if rattlers is None else rattlers(closed))
    n = model.packing.n_disks
    touched = np.zeros(n, dtype=bool)
    loaded = np.zeros(n, dtype=bool)
    for end in (model.packing.contacts_i, model.packing.contacts_j):
        disk = end >= 0  # j < 0 is a wall
        touched[end[disk & closed]] = True
        loaded[end[disk & loaded_contact]] = True
    return np.flatnonzero(touched & ~loaded & ~rattler)


def vksv(model: Model, rates: Rates, status: np.ndarray) -> float:
    """``V*^T K S V*`` of a piece (Eq. 27), V* per unit gamma, plus ``v*^T G v*`` (the load stiffness)."""
    per_contact = model.kn * rates.vn * rates.vn + model.kt * rates.vt * rates.ddt
    per_tau2 = per_contact[status != OPEN].sum()
    if model.current_box:
        per_tau2 += 2.0 * model.pressure * rates.v[model.dofs.right] * rates.v[model.dofs.top]
    return float(per_tau2 / dgamma(model, rates.v) ** 2)


def stiffness(model: Model, rates: Rates, status: np.ndarray | None = None) -> float:
    """Macroscopic ``k = d dsig / d gamma`` of a piece.

    Under strain control dsig is the top-wall reaction, whose rate needs the
    piece's statuses (the effective closed contacts).
    """
    dg = dgamma(model, rates.v)
    if dg == 0.0:  # no motion (e.g. a run that ends before its first piece)
        return float("nan")
    if not model.strain_controlled:
        return float(rates.direction / dg)
    closed = status != OPEN
    dforce = model.cn @ np.where(closed, model.kn * rates.vn, 0.0) + \
        model.ct @ np.where(closed, model.kt * rates.ddt, 0.0)
    return float(-dforce[model.dofs.top] / model.lx0 / dg)


def piece_work(model: Model, rates: Rates, f0: np.ndarray, f1: np.ndarray, step: float) -> float:
    """External work over a piece: ``int f_ext . v dtau`` (exact: f_ext is linear in tau).

    ``f0``, ``f1`` are the applied forces at the two ends of the piece.
    """
    return float(step * np.dot(0.5 * (f0 + f1), rates.v))


def piece_dissipation(model: Model, rates: Rates, status: np.ndarray, sgn: np.ndarray,
                      dt0: np.ndarray, step: float) -> float:
    """Slip dissipation ``int Kt |Dt| Vs dtau`` over a piece (exact: |Dt| is linear)."""
    slip = np.flatnonzero(status == SLIP)  # (one index for the eight gathers)
    if not slip.size:
        return 0.0
    m = model
    vs = m.mu[slip] * m.kn[slip] / m.kt[slip] * rates.vn[slip] + sgn[slip] * rates.vt[slip]
    dt0s = dt0[slip]
    dt1 = dt0s + step * rates.ddt[slip]
    mean_abs = 0.5 * (np.abs(dt0s) + np.abs(dt1))
    return float(step * np.sum(m.kt[slip] * mean_abs * vs))
