"""Bring a near-equilibrium packing (e.g. a DEM export) to exact equilibrium.

Contract
--------
:func:`equilibrate` takes a :class:`~pwl.system.packing.Packing` that is close to,
but not exactly in, static equilibrium -- a DEM code stops with a residual
of 1e-4 to 1e-6 of the mean contact force -- and returns the same packing
in exact equilibrium under the same walls and the same pressure:

* the same disks (order, radii) and the same list of potential contacts
  (``contacts_i``, ``contacts_j`` unchanged); only positions, the right and
  top wall positions, ``dn``, ``dt`` and the rattler flags change;
* the left and bottom walls stay where they are; the right and top walls
  carry ``P0 Ly`` and ``P0 Lx`` as in :func:`pwl.build.prepare.prepare`;
* the equilibrium is that of the **frictionless** normal-spring enthalpy
  ``sum_closed 1/2 Kn dn^2 + P0 Lx Ly``, like pwl's prepared states: every
  tangential spring elongation ``dt`` of the input is reset to 0 (the
  returned ``info["dt_reset"]`` counts the contacts whose ``dt`` was not 0
  and the CLI says so).  A DEM state held partly by friction therefore
  moves more than its residual suggests; the displacement bound catches
  the states for which the frictionless equilibrium is far away;
* method: Newton steps with the exact Hessian of that enthalpy on the
  closed set of the *listed* potential contacts of the non-rattlers
  (:func:`pwl.build.prepare.newton_system`), the closed set and the rattlers
  (:func:`pwl.system.contacts.find_rattlers`) recomputed after every step, until
  the residual is below ``Tolerances.prepare_residual`` and stops halving
  (round-off floor).  A contact may open or close on the way (counted in
  ``info``); a pair that is *not* listed and ends up overlapping is refused
  (the contact list would no longer describe the packing).  Rattlers are
  then moved off any overlap (:func:`pwl.build.prepare.free_rattlers`);
* refusal: :class:`~pwl.errors.PwlInputError` when the largest displacement
  of a disk or a moving wall exceeds ``max_displacement`` mean radii (also
  checked after every Newton step), or when Newton does not converge: the
  input was then not a near-equilibrium state.

Residuals are those of :func:`pwl.build.prepare.force_residual` (forces recomputed
from the geometry, on the non-rattler disks and the right and top walls),
divided by the mean closed-contact normal force.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse.linalg as spla

from pwl.build.prepare import force_residual, free_rattlers, newton_system
from pwl.errors import PwlInputError
from pwl.system.contacts import find_rattlers
from pwl.system.geometry import contact_geometry, potential_contacts
from pwl.system.packing import Box, Packing
from pwl.tolerances import DEFAULT, Tolerances

__all__ = ["equilibrate", "relative_residual"]


def relative_residual(positions: np.ndarray, radii: np.ndarray, box: Box, i: np.ndarray, j: np.ndarray, kn: float,
                      pressure: float, rattler: np.ndarray) -> float:
    """Largest force residual (non-rattler disks, right/top walls) / mean normal force."""
    disk_res, wall_res, fn = force_residual(positions, radii, box, i, j, kn, pressure, rattler)
    closed = fn > 0
    if not closed.any():
        return float("inf")
    worst = max(float(np.abs(disk_res[~rattler]).max(initial=0.0)), float(np.abs(wall_res).max()))
    return worst / float(fn[closed].mean())


def _displacement(x0, box0, x, box, scale):
    """Largest displacement of a disk or of the right/top wall, in mean radii."""
    disks = float(np.hypot(*(x - x0).T).max(initial=0.0))
    walls = max(abs(box.x_right - box0.x_right), abs(box.y_top - box0.y_top))
    return max(disks, walls) / scale


def _refuse(disp, max_displacement, where):
    raise PwlInputError(
        "packing", f"not a near-equilibrium state: equilibrating it moves a disk or wall by "
        f"{disp:.3g} mean radii {where} (bound {max_displacement:g})",
        "relax the packing further in the DEM code first, or raise max_displacement "
        "(pwl equilibrate --max-displacement) if such a change is intended")


def equilibrate(packing: Packing, *, max_displacement: float = 0.05,
                tolerances: Tolerances = DEFAULT, max_iter: int = 50) -> tuple[Packing, dict]:
    """Exact frictionless equilibrium of a near-equilibrium packing, same identity.

    Parameters
    ----------
    packing : Packing
    max_displacement : float
        Largest displacement allowed (disks and the right and top walls), in
        units of the mean radius.
    tolerances : Tolerances
        ``prepare_residual`` is the target residual.
    max_iter : int
        Newton steps before giving up.

    Returns
    -------
    packing : Packing
        Same disks and potential contacts; new positions, box, ``dn``,
        ``dt = 0``, rattlers; ``meta["equilibrate"]`` holds ``info``.
    info : dict
        ``residual_before``, ``residual_after`` (relative to the mean contact
        force), ``max_displacement`` (mean radii), ``iterations``,
        ``opened``, ``closed`` (contacts that changed from closed to open and
        back), ``dt_reset`` (contacts whose ``dt`` was reset to 0),
        ``rattlers_before``, ``rattlers_after``.

    Raises
    ------
    PwlInputError
        If the packing has no closed contact, the displacement exceeds
        ``max_displacement``, Newton does not converge, or an unlisted pair
        ends up overlapping.
    """
    if not (max_displacement > 0 and np.isfinite(max_displacement)):
        raise PwlInputError("max_displacement", f"must be a positive number, got {max_displacement!r}",
                            "use e.g. 0.05 (mean radii)")
    p = packing
    kn, pressure = p.material.kn, p.pressure
    radii = np.asarray(p.radii, dtype=float)
    ci, cj = np.asarray(p.contacts_i), np.asarray(p.contacts_j)
    scale = float(radii.mean())
    x0, box0 = np.array(p.positions, dtype=float), p.box
    _, dn_in = contact_geometry(x0, radii, box0, ci, cj)
    closed_in = dn_in < 0
    if not closed_in.any():
        raise PwlInputError("contacts", "no closed contact: nothing carries the load",
                            "the packing must be compressed (some listed contacts with dn < 0)")
    before = relative_residual(x0, radii, box0, ci, cj, kn, pressure, np.asarray(p.rattler, bool))

    x, bx, prev, rel = x0.copy(), box0, np.inf, np.inf
    for it in range(max_iter + 1):
        _, dn = contact_geometry(x, radii, bx, ci, cj)
        closed = dn < 0
        rattler = find_rattlers(radii.size, ci, cj, closed)
        live = closed & ~rattler[ci] & ((cj < 0) | ~rattler[np.maximum(cj, 0)])
        i, j = ci[live], cj[live]
        rel = relative_residual(x, radii, bx, i, j, kn, pressure, rattler)
        if rel <= tolerances.prepare_residual and rel > 0.5 * prev:
            break
        if it == max_iter:
            raise PwlInputError("packing", f"Newton did not converge in {max_iter} steps "
                                f"(residual {rel:.3g} of the mean force)",
                                "the packing is not a near-equilibrium state; relax it further first")
        prev = rel
        act = ~rattler
        grad, hess, _ = newton_system(x, radii, bx, i, j, kn, pressure, act)
        try:
            step = spla.splu(hess).solve(-grad)
        except RuntimeError:  # singular: a mechanism of the closed set
            raise PwlInputError("packing", "the closed contacts leave a floppy mode (singular "
                                "stiffness)", "the packing is not a jammed near-equilibrium "
                                "state; compress or relax it further first") from None
        if not np.all(np.isfinite(step)):
            raise PwlInputError("packing", "Newton step is not finite",
                                "the packing is not a near-equilibrium state")
        x[act] += step[: 2 * int(act.sum())].reshape(-1, 2)
        bx = Box(bx.x_left, bx.x_right + step[-2], bx.y_bottom, bx.y_top + step[-1])
        disp = _displacement(x0, box0, x, bx, scale)
        if disp > max_displacement:
            _refuse(disp, max_displacement, f"after {it + 1} Newton step(s)")

    x = free_rattlers(x, radii, bx, rattler)
    disp = _displacement(x0, box0, x, bx, scale)
    if disp > max_displacement:
        _refuse(disp, max_displacement, "(freeing the rattlers)")
    _, dn = contact_geometry(x, radii, bx, ci, cj)
    # no unlisted pair may overlap
    ai, aj = potential_contacts(x, radii, bx, 0.0)
    _, adn = contact_geometry(x, radii, bx, ai, aj)
    listed = set(zip(ci.tolist(), cj.tolist()))
    extra = [(a, b) for a, b, d in zip(ai.tolist(), aj.tolist(), adn) if d < 0 and (a, b) not in listed]
    if extra:
        a, b = extra[0]
        raise PwlInputError("contacts", f"after equilibration the pair ({a}, {b}) overlaps but is "
                            f"not a listed potential contact ({len(extra)} such pair(s))",
                            "list potential contacts with a larger gap cutoff when importing")
    after = relative_residual(x, radii, bx, ci, cj, kn, pressure, rattler)
    closed = dn < 0
    info = {
        "residual_before": float(before),
        "residual_after": float(after),
        "max_displacement": float(disp),
        "iterations": int(it),
        "opened": int((closed_in & ~closed).sum()),
        "closed": int((~closed_in & closed).sum()),
        "dt_reset": int(np.count_nonzero(np.asarray(p.dt))),
        "rattlers_before": int(np.asarray(p.rattler).sum()),
        "rattlers_after": int(rattler.sum()),
    }
    meta = {**p.meta, "residual": float(after), "equilibrate": dict(info)}
    out = replace(p, positions=x, box=bx, rattler=rattler, contacts_i=ci.copy(),
                  contacts_j=cj.copy(), dn=dn, dt=np.zeros(ci.size), meta=meta)
    return out, info
