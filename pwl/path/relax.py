"""Relaxation after a genuine instability: a jump to a new equilibrium at fixed load.

Contract
--------
When no consistent status set exists (docs/algorithm.md) the quasi-static
path ends and the packing jumps.  :func:`relax` finds the equilibrium it
jumps to, within the linearised model (``c`` fixed):

1. the load is advanced by ``delta = Tolerances.jump_step * P0`` in the
   direction of travel (the state at the instability is itself an
   equilibrium, just not one the path can leave continuously, so an
   infinitesimal push is what starts the jump; when the state reached has
   no consistent status set either, the solver's next relaxation pushes
   further, :func:`pwl.path.solver._jump_step`);
2. at that fixed (dead) load, the finite-increment static problem with
   unilateral normal contact and Coulomb friction is solved by a
   primal-dual active-set iteration (a semi-smooth Newton method): for a
   guess of every contact's status (open, stick, slip with a sign) the
   equilibrium ``c F(u + du) = f_ext`` is linear in ``du`` (Coulomb return
   mapping: a sliding contact carries ``Ft = -sgn mu Fn``); the statuses are
   then updated from the trial forces, until they repeat.  If the full
   updates cycle, the iteration goes on with one status change at a time
   (the least index first).  If it still cycles, or meets a singular
   system, the statuses come from a convex route instead (:func:`_tresca`:
   Tresca friction at fixed bounds, iterated to ``mu Fn``), and the same
   iteration polishes them to the exact Coulomb equilibrium.  A contact
   that closes in the jump starts its tangential spring at the start of the
   jump (``Dt = 0`` there), so it takes the jump's tangential motion (the
   usual convention of an implicit step).  The dynamic rattlers of the end
   state, pinned in these systems, are then seated on their closed
   contacts (:func:`_seated`): they carry no force.
3. the energy released is ``W - dE``: the work of the dead load over the
   jump minus the change of elastic energy.  (Under strain control the top
   wall is held at the pushed position: its row of the system is the
   constraint and its reaction does the, tiny, work of the push.)  It is what the (unresolved)
   dynamics of the jump dissipates; the solver adds it to the dissipation so
   the energy balance still closes, and logs it.

The iteration is capped (``MAX_ITERATIONS``); if it does not settle the run
ends with an error naming the event.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from pwl.linalg.factor import LowRankLU, sparse_lu
from pwl.path.observables import elastic_energy
from pwl.path.rates import carry
from pwl.system.contacts import Status, touching
from pwl.system.model import Model
from pwl.tolerances import BISECTION_RTOL, DIVERGED, NEWTON_REGULARISATION, POLISHABLE, SCALE_FLOOR, SETTLE

__all__ = ["Jump", "relax", "MAX_ITERATIONS"]

MAX_ITERATIONS = 200


@dataclass(frozen=True)
class Jump:
    """Result of :func:`relax`.

    Attributes
    ----------
    u, dt, status, sgn : ndarray
        The new state's arrays.
    dsig : float
        The load of the new equilibrium.
    work, released : float
        Work of the load over the jump, and energy released ``W - dE``.
    iterations : int
    changed : ndarray of int
        Contacts whose status changed in the jump.
    """

    u: np.ndarray
    dt: np.ndarray
    status: np.ndarray
    sgn: np.ndarray
    dsig: float
    work: float
    released: float
    iterations: int
    changed: np.ndarray


@dataclass(frozen=True)
class _Start:
    """The state a relaxation starts from, and the loads on it.

    Attributes
    ----------
    u : ndarray, shape (n_dof,)
    dt : ndarray, shape (M,)
        Tangential springs at the start.
    status : ndarray of int8, shape (M,)
    dn0 : ndarray, shape (M,)
        Normal gaps at the start.
    dt_base : ndarray, shape (M,)
        ``dt`` on closed contacts, 0 on open ones.
    f_ext : ndarray, shape (n_dof,)
        External force at the load of the jump.
    load : float
        The load of the jump.
    applied0 : ndarray, shape (n_dof,)
        The applied force at the start (dead loads and a prescribed wall's reaction).
    """

    u: np.ndarray
    dt: np.ndarray
    status: np.ndarray
    dn0: np.ndarray
    dt_base: np.ndarray
    f_ext: np.ndarray
    load: float
    applied0: np.ndarray


def _linear_system(m: Model, status: np.ndarray, sgn: np.ndarray, dn: np.ndarray, dt_base: np.ndarray,
                   du_pin: np.ndarray | None = None) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    """A du = b for fixed statuses: forces are affine in du.

    Pinned dofs (dynamic rattlers, rotations without an effective closed
    frictional contact and, in the polish, those without a sticking one,
    :func:`_free_rotations`) are held at ``du_pin`` (0 when not given):
    their rows are decoupled, so ``f0`` carries ``-pin * du_pin`` there.
    """
    closed = status != Status.OPEN
    eff, pins, _ = m.structure(closed)
    st = np.where(eff, status, Status.OPEN)
    stick = (st == Status.STICK) & m.frictional
    slip = (st == Status.SLIP) & m.frictional
    cl = st != Status.OPEN
    kn_c = np.where(cl, m.kn, 0.0)
    # Fn = -kn (dn + cn^T du); Ft stick = -kt (dt + ct^T du); Ft slip = -sgn mu Fn
    A = m.cn @ sp.diags(kn_c) @ m.cnT + m.ct @ sp.diags(np.where(stick, m.kt, 0.0)) @ m.ctT \
        + m.ct @ sp.diags(np.where(slip, -sgn * m.mu * m.kn, 0.0)) @ m.cnT
    f0 = m.cn @ (kn_c * dn) + m.ct @ (np.where(stick, m.kt * dt_base, 0.0)
                                     + np.where(slip, -sgn * m.mu * m.kn * dn, 0.0))
    d = np.zeros(m.dofs.n_dof)
    d[pins] = m.pin_stiffness
    if du_pin is not None:
        d[_free_rotations(m, stick)] = m.pin_stiffness
    A = sp.csr_matrix(A + sp.diags(d))
    if m.current_box:
        A = sp.csr_matrix(A + m.load_stiffness())
    if du_pin is not None:
        f0 = f0 - d * du_pin
    if m.strain_controlled:  # the top wall is prescribed: its row is the constraint
        keep = np.ones(m.dofs.n_dof)
        keep[m.dofs.top] = 0.0
        e = 1.0 - keep
        A = sp.diags(keep) @ A + sp.diags(e)
        f0 = f0 * keep
    return sp.csc_matrix(A), f0, st


def _free_rotations(m: Model, stick: np.ndarray) -> np.ndarray:
    """Rotation dofs of the disks with no sticking contact (:meth:`pwl.system.model.Model.free_rotations`).

    A sliding contact's force ``Ft = -sgn mu Fn`` does not depend on the
    disk's rotation, so a disk whose closed contacts all slide has a zero
    column in the system of :func:`_linear_system`: any rotation gives the
    same forces.  The polish after the Tresca route (``du_pin`` given) holds
    it at the Tresca iterate's, which minimised the friction potential;
    without that hold the system is singular there (the 6400-disk packing
    of seed 1 has such a disk at +0.182 P0 under one BLAS thread: on two
    closed contacts at zero force, both sliding).  Where the sliding contacts leave a torque on the disk no
    rotation balances it and the system has no solution: the polish checks
    that (:func:`_rotations_held`).  The iteration from the path's statuses
    keeps its fallback to the Tresca route on a singular system.
    """
    return m.free_rotations(stick)


def _rotations_held(m: Model, st_eff: np.ndarray, du: np.ndarray, du_pin: np.ndarray) -> bool:
    """True when the free rotations of the polish (:func:`_free_rotations`)
    stayed where they were held: the pin's force ``pin (du - du_pin)`` is
    the torque the disk's sliding contacts leave unbalanced, and a solution
    of the singular system exists only where it is zero (to ``POLISHABLE``
    of the mean force)."""
    rot = _free_rotations(m, (st_eff == Status.STICK) & m.frictional)
    if rot.size == 0:
        return True
    torque = m.pin_stiffness * np.abs(du[rot] - du_pin[rot]).max()
    return bool(torque <= POLISHABLE * m.force_scale)


def _update_statuses(m: Model, status: np.ndarray, sgn: np.ndarray, dn1: np.ndarray,
                     dt_trial: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """New statuses from trial forces (return mapping); returns (status, sgn).

    A contact within ``POLISHABLE`` of the mean force of a threshold keeps
    its status: a closed one stays closed up to that tension, an open one
    open up to that overlap force, and a frictional one whose trial force
    is that close to the cone keeps its stick or slip status (a sliding one
    if the trial leaves the cone on its side).  At the threshold both
    statuses are consistent to that tolerance, and without the margin the
    iteration flipped such a contact back and forth on round-off until it
    gave up, a false failure of the run: 10^4 disks, seed 1, at +0.019 P0
    (sticking, a trial force 2e-11 of the mean force outside the cone;
    sliding, 3.5e-9 inside), and 6400 disks at -0.057 P0 (open, an overlap
    force of 8e-15; closed and sliding, a tension of 4e-21).
    """
    fn = -m.kn * dn1
    ft_trial = -m.kt * dt_trial
    new, s = status.copy(), sgn.copy()
    slack = POLISHABLE * m.force_scale
    closing = np.where(status != Status.OPEN, fn >= -slack, fn > slack)
    new[~closing] = Status.OPEN
    fr = closing & m.frictional
    excess = np.abs(ft_trial) - m.mu * fn
    held_slip = (status == Status.SLIP) & (np.sign(dt_trial) == sgn) & (excess >= -slack)
    held_stick = (status == Status.STICK) & (excess <= slack)
    over = fr & (held_slip | (~held_stick & (excess > 0)))
    new[closing & ~over] = Status.STICK
    new[over] = Status.SLIP
    s[over] = np.sign(dt_trial[over])
    return new, np.where(s == 0, 1.0, s)


def relax(m: Model, u: np.ndarray, dt: np.ndarray, status: np.ndarray, sgn: np.ndarray, dsig: float,
          direction: float, step: float) -> Jump | None:
    """Jump from an unstable equilibrium to the equilibrium at ``dsig + direction*step``.

    The active-set iteration starts from the current statuses; if it cycles
    or meets a singular system (a status guess in which a disk's closed
    contacts all slide, with no torque-free equilibrium), the statuses are
    taken instead from the convex Tresca route (:func:`_tresca`) and the
    active-set iteration polishes that state to the exact Coulomb
    equilibrium.  ``None``: no equilibrium was found (the sample failed).
    """
    load = dsig + direction * step
    dn0 = m.dn0 + m.cnT @ u
    closed0 = status != Status.OPEN
    dt_base = np.where(closed0, dt, 0.0)
    applied0 = m.applied_force(dn0, dt_base, closed0, dsig)
    f_ext = m.external_force(m.stress(dn0, dt_base, closed0, load))
    if m.strain_controlled:
        f_ext[m.dofs.top] = direction * step * m.gdot[m.dofs.top]  # prescribed du_top
    # the load stiffness (wall_force="current"): G (u + du) joins the contact forces, G in the systems
    f_ext = f_ext - m.load_force(u)
    base = _Start(u=u, dt=dt, status=status, dn0=dn0, dt_base=dt_base, f_ext=f_ext, load=load,
                  applied0=applied0)
    jump = _active_set(m, base, status, sgn)
    if jump is not None:
        return jump
    start = _tresca(m, dn0, dt_base, f_ext)
    if start is None:
        return None
    du, st, sg = start
    return _active_set(m, base, st, sg, du_pin=du)


def _seated(m: Model, u: np.ndarray, du: np.ndarray, status: np.ndarray, dn0: np.ndarray,
            dt_base: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Put the dynamic rattlers of the end state exactly on their carried contacts.

    The linear systems pin the rattlers (:func:`_linear_system`), so their
    neighbours move under them in the jump and their closed contacts would
    carry force; the Tresca minimisation leaves a rattler's gaps at zero only to its
    tolerance (``POLISHABLE`` in force).  A rattler carries no load, so it is
    translated (:func:`pwl.path.rates.carry` on positions) until the gaps of its
    closed contacts, and of its contacts within ``POLISHABLE`` of zero force,
    are zero to rounding.

    Seating can push a rattler into an open contact (a disk sandwiched
    between two neighbours, seated on one of them: 25 disks, seed 7, at
    -0.153 P0).  Such a contact, apart before the seat and overlapping by
    more than ``POLISHABLE`` after it, is closed (sticking) and seated on
    too, a few rounds (``MAX_SEAT_ROUNDS``).  (An open contact already in
    overlap is the iteration's to close, not the seat's: a converged
    iteration leaves none.)  The contacts of the disks that were rattlers
    start their tangential springs at the seated state (``Dt = 0``): they
    carry no force, and if the closed contacts make such a disk part of the
    structure, it joins it unloaded.

    Returns
    -------
    du, dn1, dt_trial : ndarray
        The seated state's increment, gaps and trial tangential displacements.
    status : ndarray of int8, shape (M,)
        The end statuses with the seated-on contacts closed (a copy).
    """
    status = status.copy()
    closed = status != Status.OPEN
    effective, _, rattler = m.structure(closed)
    i, j = m.packing.contacts_i, m.packing.contacts_j
    on_rattler = touching(rattler, i, j)
    fn = -m.kn * (dn0 + m.cnT @ du)
    near = np.abs(fn) <= POLISHABLE * m.force_scale
    apart = fn <= POLISHABLE * m.force_scale  # not in overlap before the seat
    seat = (closed & ~effective) | near
    du = carry(m, rattler, u + du, seat, offset=m.dn0) - u
    for _ in range(MAX_SEAT_ROUNDS):
        hit = on_rattler & apart & ~seat & (-m.kn * (dn0 + m.cnT @ du) > POLISHABLE * m.force_scale)
        if not hit.any():
            break
        seat |= hit
        status[hit] = Status.STICK
        du = carry(m, rattler, u + du, seat, offset=m.dn0) - u
    dt_trial = np.where(on_rattler, 0.0, dt_base + m.ctT @ du)
    return du, dn0 + m.cnT @ du, dt_trial, status


def _active_set(m: Model, base: _Start, st: np.ndarray, sg: np.ndarray, du_pin: np.ndarray | None = None
                ) -> Jump | None:
    """The primal-dual active-set iteration from statuses (st, sg) (module doc, step 2)."""
    u, dn0, dt_base, f_ext = base.u, base.dn0, base.dt_base, base.f_ext
    st, sg = st.copy(), sg.copy()
    seen: set[tuple[bytes, bytes]] = set()
    single = False
    for it in range(1, MAX_ITERATIONS + 1):
        A, f0, st_eff = _linear_system(m, st, sg, dn0, dt_base, du_pin)
        try:
            du = sparse_lu(A).solve(f_ext - f0)
        except RuntimeError:
            return None
        if du_pin is not None and not _rotations_held(m, st_eff, du, du_pin):
            return None  # a free rotation's torque is not balanced: no solution
        dn1 = dn0 + m.cnT @ du
        dt_trial = dt_base + m.ctT @ du
        new, new_sg = _update_statuses(m, st_eff, sg, dn1, dt_trial)
        carried = (st != Status.OPEN) & (st_eff == Status.OPEN)
        new[carried] = st[carried]  # contacts on dynamic rattlers keep their status
        cur = np.where(carried, st, st_eff)
        changed = np.flatnonzero((new != cur) | ((new == Status.SLIP) & (new_sg != sg)))
        if changed.size == 0:
            du, dn1, dt_trial, new = _seated(m, u, du, new, dn0, dt_base)
            return _jump(m, base, du, new, new_sg, dn1, dt_trial, it)
        if single:  # least-index single updates after a cycle of the full updates
            keep = np.ones(new.size, dtype=bool)
            keep[changed[0]] = False
            new, new_sg = np.where(keep, cur, new), np.where(keep, sg, new_sg)
        key = (new.tobytes(), new_sg.tobytes())
        if key in seen:
            if single:
                return None
            single, seen = True, set()
            continue
        seen.add(key)
        st, sg = new, new_sg
    return None


def _tresca(m: Model, dn0: np.ndarray, dt_base: np.ndarray,
            f_ext: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Statuses of the jump's end state by the convex route.

    With the friction bounds ``g = mu Fn`` held fixed (Tresca friction) the
    finite-increment problem is the minimisation of the convex, C1,
    piecewise-quadratic potential

        Pi(du) = sum 1/2 Kn min(Dn, 0)^2 + sum h_g(Dt) - f . du,

    ``h_g`` the Huber function of the elastic-plastic tangential spring
    (``1/2 Kt Dt^2`` inside the cone, ``g |Dt| - g^2/(2 Kt)`` outside).  It
    is minimised by a regularised semi-smooth Newton method with an exact
    line search (globally convergent on a convex function), and ``g`` is
    updated from the new normal forces until it settles (the Coulomb fixed
    point; damped steps, :func:`_damping`).  Dynamic
    rattlers need no pins here: a rattler is pushed out of overlap and its
    position is otherwise left alone.
    The load stiffness of ``wall_force="current"`` (indefinite, of order
    ``P0``) is left out of ``Pi``, which stays convex: this route only
    proposes statuses, and the active-set polish solves the systems with it.

    Returns ``(du, status, sgn)`` of the settled iterate, or of the one
    closest to settling when the fixed point repels (the polish then decides),
    or ``None`` when not even the first minimum exists (the load is beyond
    what the packing can hold).
    """
    free = np.ones(m.dofs.n_dof, dtype=bool)
    du: np.ndarray | None  # None once _minimise diverges
    du = np.zeros(m.dofs.n_dof)
    f = f_ext.copy()
    if m.strain_controlled:  # the top wall is prescribed
        free[m.dofs.top] = False
        du[m.dofs.top], f[m.dofs.top] = f_ext[m.dofs.top], 0.0
    g = np.where(m.frictional, m.mu * np.maximum(-m.kn * dn0, 0.0), 0.0)
    best: tuple[float, np.ndarray | None] = (np.inf, None)
    factors: dict[str, Any] = {}  # _hessian_lu's: "key", "lu", "comp", "stick"
    for it in range(MAX_ITERATIONS):
        du = _minimise(m, dn0, dt_base, f, g, du, free, factors)
        if du is None:
            break
        dn = dn0 + m.cnT @ du
        g_new = np.where(m.frictional, m.mu * np.maximum(-m.kn * dn, 0.0), 0.0)
        change = np.abs(g_new - g).max()
        if change < best[0]:
            best = (change, du)
        if change <= SETTLE * m.force_scale:
            break
        g = g + _damping(it) * (g_new - g)
    if best[1] is None:
        return None
    # settled, or (a repelling fixed point: wedging makes friction feed the normal
    # forces) the closest iterate: the active-set polish is Newton's method on it
    du = best[1]
    dn, dt_trial = dn0 + m.cnT @ du, dt_base + m.ctT @ du
    status = np.where(dn < 0, Status.STICK, Status.OPEN).astype(np.int8)
    st, sg = _update_statuses(m, status, np.ones(m.n_contacts), dn, dt_trial)
    return du, st.astype(np.int8), sg


def _damping(iteration: int) -> float:
    """Step of the fixed-point update of the friction bounds ``g <- g + w (mu Fn - g)``.

    Plain substitution (``w = 1``) first; the iteration is a contraction only
    for small mu, and where it oscillates (its map has a slope below -1) the
    damped steps ``w = 1/2`` and then ``1/4`` make it one again.
    """
    return 1.0 if iteration < 20 else 0.5 if iteration < 80 else 0.25




def _friction_force(m: Model, x: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``h_g'(x)``: the elastic-plastic tangential spring force ``Kt x`` clipped to ``[-g, g]``."""
    return np.where(m.frictional, np.clip(m.kt * x, -g, g), 0.0)


def _minimise(m: Model, dn0: np.ndarray, dt_base: np.ndarray, f: np.ndarray, g: np.ndarray, du: np.ndarray,
              free: np.ndarray, factors: dict[str, Any]) -> np.ndarray | None:
    """Minimise Pi(du) at fixed g (see :func:`_tresca`); None if it diverges or stalls.

    The generalised Hessian depends only on which contacts are on their stiff
    side (``comp``, ``stick``); ``factors`` keeps the LU of the last one, so a
    Newton step with the same sets, within this call or the next friction-bound
    round, reuses it (the same matrix: the same factor, bit for bit).
    Each Newton direction is followed by an exact line search: along it
    ``dPi/dt`` is piecewise linear and increasing (Pi is convex), so its
    root is bracketed by doubling and found by regula falsi (:func:`_line_search`), without comparing
    values of Pi (their differences sink below rounding near the minimum).
    """
    def gradient(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dn, dt = dn0 + m.cnT @ x, dt_base + m.ctT @ x
        grad = m.cn @ (m.kn * np.minimum(dn, 0.0)) + m.ct @ _friction_force(m, dt, g) - f
        # the generalised Hessian takes the stiff side of contacts at a kink
        # (within POLISHABLE), so a kink does not look like a flat direction
        comp = m.kn * dn <= POLISHABLE * m.force_scale
        stick = m.frictional & (np.abs(m.kt * dt) <= g + POLISHABLE * m.force_scale)
        return np.where(free, grad, 0.0), comp, stick

    reg = np.where(free, NEWTON_REGULARISATION * m.kn.mean(), 1.0)
    keep = sp.diags(free.astype(float))
    grad, comp, stick = gradient(du)
    for _ in range(MAX_ITERATIONS):
        if np.abs(grad).max() <= SETTLE * m.force_scale:
            return du
        step = -_hessian_lu(m, comp, stick, keep, reg, factors).solve(grad)
        t = _line_search(_slope_along(m, dn0 + m.cnT @ du, m.cnT @ step, dt_base + m.ctT @ du,
                                      m.ctT @ step, g, float(f @ step)),
                         DIVERGED * m.length_scale / max(np.abs(step).max(), SCALE_FLOOR))
        if t is None:
            return None  # unbounded below: a mechanism under the dead load
        new = du + t * step
        grad_new, comp, stick = gradient(new)
        if np.array_equal(new, du):
            break  # no progress in float64: the polish takes it from here
        du, grad = new, grad_new
    return du if np.abs(grad).max() <= POLISHABLE * m.force_scale else None


def _hessian_lu(m: Model, comp: np.ndarray, stick: np.ndarray, keep: sp.dia_matrix, reg: np.ndarray,
                factors: dict[str, Any]) -> LowRankLU:
    """Factor of the regularised generalised Hessian for the stiff sets (comp, stick),
    kept in ``factors`` (a dict, the caller's for one Tresca route).

    The sets of one Newton step differ from the last step's in a few
    contacts (1-40 of thousands), so the factor of the last Hessian is
    updated by one rank-one term per changed contact
    (:class:`~pwl.linalg.factor.LowRankLU`, which refactors by its own rule: a
    total rank beyond ``HESSIAN_RANK`` or an ill-conditioned capacitance, as
    when a contact stiffens a flat direction).  An update costs about one
    sparse solve per changed contact and a factorisation 15-30 solves
    (1600-6400 disks), so more than ``HESSIAN_UPDATE`` changes at once, and
    the first step, factorise afresh.  The same sets return the same
    factor.
    """
    key = (comp.tobytes(), stick.tobytes())
    if factors.get("key") == key:
        return factors["lu"]
    lu = factors.get("lu")
    if lu is not None:
        dc = np.flatnonzero(comp != factors["comp"])
        ds = np.flatnonzero(stick != factors["stick"])
        if dc.size + ds.size <= HESSIAN_UPDATE:
            U = keep @ np.hstack([m.cn[:, dc].toarray(), m.ct[:, ds].toarray()])
            k = np.concatenate([np.where(comp[dc], m.kn[dc], -m.kn[dc]),
                                np.where(stick[ds], m.kt[ds], -m.kt[ds])])
            lu.update(U, U * k)
            if not lu.singular:
                factors.update(key=key, comp=comp.copy(), stick=stick.copy())
                return lu
    H = m.cn @ sp.diags(np.where(comp, m.kn, 0.0)) @ m.cnT + m.ct @ sp.diags(np.where(stick, m.kt, 0.0)) @ m.ctT
    lu = LowRankLU(sp.csc_matrix(keep @ H @ keep + sp.diags(reg)), max_rank=HESSIAN_RANK, singular_rtol=0.0)
    factors.update(key=key, lu=lu, comp=comp.copy(), stick=stick.copy())
    return lu


def _slope_along(m: Model, dn: np.ndarray, dn_step: np.ndarray, dt: np.ndarray, dt_step: np.ndarray, g: np.ndarray,
                 f_step: float) -> Callable[[float], float]:
    """``t -> dPi(du + t step)/dt``: per-contact arithmetic, no sparse products."""
    def slope(t: float) -> float:
        normal = np.dot(m.kn * np.minimum(dn + t * dn_step, 0.0), dn_step)
        tangential = np.dot(_friction_force(m, dt + t * dt_step, g), dt_step)
        return float(normal + tangential - f_step)
    return slope


def _line_search(slope: Callable[[float], float], t_max: float) -> float | None:
    """Root of the increasing piecewise-linear ``slope(t)`` on ``(0, t_max]``; None if none."""
    lo, hi, s_lo = 0.0, 1.0, slope(0.0)
    if s_lo >= 0.0:
        return 0.0
    s_hi = slope(hi)
    while s_hi < 0.0:
        lo, s_lo, hi = hi, s_hi, 2.0 * hi
        if hi > t_max:
            return None
        s_hi = slope(hi)
    side = 0
    for _ in range(100):  # regula falsi, Illinois variant: exact on a linear piece, and a
        # retained end whose slope is halved keeps a kink from stalling it
        mid = lo - s_lo * (hi - lo) / (s_hi - s_lo)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        s_mid = slope(mid)
        if s_mid == 0.0:
            return mid
        if s_mid < 0.0:
            lo, s_lo = mid, s_mid
            s_hi, side = (0.5 * s_hi if side == -1 else s_hi), -1
        else:
            hi, s_hi = mid, s_mid
            s_lo, side = (0.5 * s_lo if side == 1 else s_lo), 1
        if hi - lo <= BISECTION_RTOL * hi:
            break
    return hi if abs(s_hi) <= abs(s_lo) else lo


HESSIAN_RANK = 64  # total rank of the Newton Hessian's updates before it is factorised afresh
HESSIAN_UPDATE = 16  # at most this many changed contacts are an update of the Newton Hessian
MAX_SEAT_ROUNDS = 4  # rounds of _seated: a seated rattler pushed into an open contact


def _jump(m: Model, base: _Start, du: np.ndarray, status: np.ndarray, sgn: np.ndarray, dn1: np.ndarray,
          dt_trial: np.ndarray, it: int) -> Jump:
    """The end state of a converged active-set iteration, with the work and the energy released."""
    u, status0, dt0, load, applied0 = base.u, base.status, base.dt, base.load, base.applied0
    slip = status == Status.SLIP
    dt1 = np.where(status == Status.STICK, dt_trial, 0.0)
    dt1 = np.where(slip, sgn * m.mu * (-m.kn * dn1) / np.where(m.kt > 0, m.kt, 1.0), dt1)
    effective = m.structure(status != Status.OPEN)[0]
    dt1 = np.where(m.frictional & effective, dt1, 0.0)  # a rattler's contacts carry no force
    e0 = elastic_energy(m, m.dn0 + m.cnT @ u, dt0, status0, u)
    e1 = elastic_energy(m, dn1, dt1, status, u + du)
    # dead loads do work f . du; a prescribed top wall's reaction varies over the jump
    # (linearly in du_top, which is tiny): trapezoid
    applied1 = m.applied_force(dn1, dt1, status != Status.OPEN, load)
    work = float(np.dot(0.5 * (applied0 + applied1), du))
    return Jump(u=u + du, dt=dt1, status=status.astype(np.int8), sgn=sgn, dsig=float(load),
                work=work, released=work - (e1 - e0), iterations=it,
                changed=np.flatnonzero(status != status0))
