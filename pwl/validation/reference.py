"""A small-step incremental reference for the quasi-static path.

Contract
--------
:func:`incremental_path` follows a packing along a sequence of loads (dsig,
stress control) in *fixed* steps, with no event detection at all.  Each
step solves the finite-increment static problem from the previous converged
state (backward Euler with a Coulomb return mapping):

* unknown: the dof increment ``du``;
* every potential contact: trial ``Dn' = Dn + cn^T du``; closed iff
  ``Dn' < 0`` (unilateral), ``Fn' = -kn Dn'``;
* tangential trial ``Dt_tr = Dt + ct^T du`` (``Dt = 0`` on a contact that was
  open); stick if ``kt |Dt_tr| <= mu Fn'`` (``Dt' = Dt_tr``), else slide
  with ``s = sgn Dt_tr``: ``Dt' = s mu Fn' / kt``, i.e. ``Ft' = -s mu Fn'``;
* equilibrium ``c K D' = f_ext(load)`` over the closed contacts.

It is solved by a primal-dual active-set (semi-smooth Newton) iteration:
for guessed statuses the equilibrium is linear in ``du`` (assembled and
solved with ``scipy.sparse.linalg.splu``), the statuses are then re-read
from the trial quantities, until they repeat.  Once a set of statuses
repeats, one contact changes at a time (round robin; a sliding contact
whose sign alone changes is tried stuck); where one contact alone flips
back and forth, a second contact flips with it (two contacts must swap:
one slides as the other sticks; neighbours are tried first).  Where
several contacts change at once, some at zero force, the full updates can
put the structure near a mechanism and then change most contacts at every
iterate, so that no status set ever repeats; on the shortest step of a
bisection the step's few critical contacts are then enumerated instead
(:func:`_enumerate`), most-sticking first.

Zero-force disks.  Every disk dof has a tether, :data:`TETHER` times the
mean Kn, on its increment: a disk the closed set cannot hold moves with
what pushes it at a force of relative order TETHER, and a rotation whose
contacts all slide stays put.  The motion of a rattler at zero force is
not fixed by the springs; the reference takes the event solver's
documented convention (:func:`pwl.path.rates.carry`): no friction on the
contacts of rattlers (:meth:`pwl.system.model.Model.structure` of the trial
closed set), so the tether gives the least translation that keeps their
gaps shut, and no rotation.  The tether leaves an equilibrium residual of
relative order ``TETHER * |du| / overlap``, about 1e-11 here.  A gap within
the slip tie of zero counts as closed at zero force (a squeezed disk sits
at a gap of the tether's size, of either sign), except on a rattler, whose
contact opens at any positive gap (its pusher recedes; the tether must not
drag it back).

Several solutions.  With friction the finite-step problem can have more
than one solution: a disk wedged at zero force between two neighbours can
stay squeezed (its contacts sliding, or one opening) or lock as a strut
(both sticking, in compression), and at zero force any slip pattern of a
rattler is admissible.  The reference takes the *most-sticking* one: from
the first fixed point, further fixed points are sought from starts in
which its loose zero-force contacts stick (:func:`_sticking_starts`), and
the one with fewest sliding plus open contacts is kept.  On 25-disk seeds
2 and 10 the other branch is 3.7 % (seed 2) or 16 % (seed 10) off in
gamma, and the event solver's LCP takes the same branch as the reference.

Closures.  A contact that closes inside a step loads its tangential
spring only with the motion after it closes: before that, the step moves
as it would with its start statuses, so ``theta ct^T du_open`` is taken off
its trial elongation, ``theta`` being where the gap of that motion reaches
zero (:func:`_pre_closure_shift`).  A rattler's contact that starts to grip
because its disk joins the structure takes the same, with the ``theta`` of
that closure.

The reference shares only :mod:`pwl.system.model` (the contact matrix, the
constants and the rattler rule) with the event-driven solver, never its
rate, event or consistency logic.

Accuracy
--------
Within a step that contains no status change the incremental equations are
exactly those of the piecewise-linear path, so the step is exact (to the
tether's residual).  A stick->slip change or an opening inside a step is
exact at the step's end too (the end state of the exact path satisfies the
same finite equations), and so is a closure that is its step's only change
(the pre-closure motion is linear).  A slip->stick change strictly inside
a step is not: the tangential spring is charged with the part of
``ct^T du`` accumulated before the change, an ``O(step)`` error that then
persists in ``Dt``.  Measured on the 25-disk packings of seeds 1-20
(0 -> 0.2 P0 -> 0): the grid points agree to 1e-8 of the gamma scale except
on seeds 7 and 11, whose slip->stick changes inside steps give errors that
halve with the step.  Between grid points the reference is linear, so near
any kink of the exact path its interpolant is off by ``O(step)`` as well.

Known limits (full cycles 0 -> A -> -A -> 0, A = 0.2 P0, same seeds, 50
steps per segment): 17 of 20 agree (sliding counts and gamma to h / P0 of
its scale).  Seed 8 has an instability and a failure, which the event
solver logs and the reference cannot follow.  Seeds 6 and 13 part, and
seed 7 parted until the chord rule for two-contact disks below, on
*zero-force disks*, which neither solver treats as rattlers (two of their
contacts stay shut, so they stay in the wall-anchored 2-core and
:func:`pwl.path.rates.carry` is not involved).  When such a disk loses its
load, the forces of its contacts vanish together (at one load, to
round-off in the solver, to about 1e-9 of the step in the reference,
the tether's order), and which contacts open, which stay shut at zero
force, and whether those stick or slide, is not fixed by the springs.
The two solvers keep a shut contact at zero force by different rules:

* the event solver keeps it shut while its normal force rate is >= 0 in
  the rate problem: the disk is in ``H_e`` and follows its neighbours at
  zero force.  At the load where the forces vanish together it opens the
  contacts its crossing test triggers (all whose crossing is within
  ``event_tie`` of the first) and keeps the others shut (its natural
  guess), taking the first consistent assignment by Hamming distance
  from that guess, in index order (:mod:`pwl.path.consistency`);
* the reference keeps it shut if its end-of-step force is above
  ``-tie`` (a tension within the tie counts as zero force).  On a disk
  whose forces vanish in the step the end forces of its contacts are of
  the order of the tether and of round-off (the step matrix has a
  condition number of about 1 / TETHER), 1e-15 to 5e-13 on seed 13
  against a tie of 2.5e-13, of either sign, so which of them stay shut is
  decided at that level; a shut zero-force contact whose tangential trial exceeds
  ``mu Fn' + tie`` slides.

Both are consistent at zero force, to that level.  The solver's choice
is not always a solution of the reference's step: on seed 13 (below),
started from it, the two contacts it keeps end the step at tensions of
4.7e-13 and 4.9e-13 (the disk follows its neighbours, its springs
relaxed to zero) and open, and the most-sticking search cannot reach
it.  A closing tolerance wide enough to keep them would be a looser tie,
not a rule; tried and dropped: a slack of the tether's whole pull,
``TETHER * mean Kn * |du|`` (too small, 5e-14 on that disk), and
sticking starts for the contacts of a disk that ends the step unloaded
(no effect on seeds 6 and 13).  Adopting the solver's rule would need
the finite step to hold such a contact at zero gap and zero force
together, a bilateral zero-force constraint, which springs and a tether
express only to the round-off level where the choice is made.

Neither choice is wrong: such a disk is in equilibrium wherever it moves
without closing a gap, so statics fixes neither its motion nor the load
at which it takes load again, and the quasi-static path has more than one
continuation from the load where it loses its load (a *branch point*,
:func:`pwl.path.observables.unloaded_disks`).  The comparison is therefore
judged up to the first branch point of the event path
(:func:`pwl.validation.branch.first_branch`, :func:`pwl.validation.branch.judged_grid`),
and what follows is reported unjudged.  On seeds 6, 7 and 13 the first
branch point is the disk named below (on 6 and 13 at the load named
there; on 7 at -0.153 P0), and before it the paths
agree (bound and counts, 50/100/200 steps); seed 19 has one too (disk 2
at -0.091 P0) and agrees beyond it as well.  Measured:

* seed 6: disk 11 (contact 12 to disk 3, 38 to disk 15, 39 to the left
  wall, frictionless) loses its load at -0.191 P0 on the way to -A.  The
  three crossings are tied in the solver, which keeps 12 (stuck) and 38
  (sliding) shut and opens 39; the reference opens 38 and keeps 12 and
  39.  On reloading, 38 closes again in the reference at -0.176 P0 and
  the disk takes load, while in the solver it stays unloaded until 39
  closes at -0.089 P0: gamma differs by 1.2e-2 of its scale in between,
  6.9e-3 at the end;
* seed 13: disk 1 (contact 4 to disk 3, 5 to disk 10, 6 to the top wall)
  at -0.112 P0: the solver opened 4 (its trigger) and kept 5 stuck and 6
  shut; the reference opens 6 and keeps 4 stuck and 5 sliding at a force
  of 1e-15.  The sliding count differed by one until the disk re-engages,
  at -0.116 P0 on reloading in both; gamma agreed to 1e-6 of its scale.
  Opening 4 leaves the disk on 5 and the frictionless wall contact 6,
  which hold no load (:mod:`pwl.system.contacts`): since such a disk counts as a
  rattler, the solver's consistency step opens 6 instead (a pivot), as the
  reference does, and the two agreed over the whole cycle at 50, 100 and
  200 steps.  Since a disk on two frictional contacts whose chord leaves a
  friction cone counts as a rattler too (:mod:`pwl.system.contacts`), disk 1 on
  4 and 5 is one: the solver carries it with both shut at zero force, the
  reference's tether opens 4, and Ms differs by that one closed contact
  from -0.152 to -0.168 P0 (50 steps; sliding counts and gamma agree);
* seed 7: at -0.19651 P0 four contacts change at once (34 sticks as 46
  slides, and 22 and 45, at zero force on disk 21, swap); the iteration
  does not settle there and the enumeration (:func:`_enumerate`) does.
  It keeps 22 sliding and 45 stuck (as few changes as possible; the
  solver's LCP swaps them).  Gamma is within the bound (2.7e-3, 3.7e-4,
  3.4e-4 of its scale at 50, 100, 200 steps).  Without the chord rule
  the counts differ from about -0.19 P0 on, at 8, 41, 121 grid loads, on
  the zero-force disks 21 (contacts 22, 45, 55) and 11 (4, 27, 40; the
  tether lets it wander at zero force, with 4 and 27 sliding, where the
  solver keeps 27 stuck and 40 shut); with it, disk 21 on 22 and 45 is a
  rattler and the two paths agree over the whole cycle.  At disk
  21's loss of load (-0.153 P0) the event solver keeps 22 and 45 shut and
  carries the rattler on both (45 opens with it held still, but the
  rattler pushed by 22 runs into it: :func:`pwl.path.consistency._run_into`).

With the chord rule, on twenty 25-disk packings prepared with one BLAS
thread (not all the same as the stored ones above): 18 of 20 agree over the full cycle
at 50 steps (seed 13 parts, seed 8 fails), against 17 of 20 without it
(seeds 3 and 7 part, seed 8 fails).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from pwl.errors import SolverError
from pwl.system.contacts import Status, touching
from pwl.system.model import Model, build_model
from pwl.system.packing import Packing
from pwl.system.protocol import Protocol
from pwl.tolerances import REFERENCE_TOL, SHIFT_TOL, TETHER

MAX_STICKING_STARTS = 6
"""Loose zero-force contacts of a step tried one at a time as sticking starts."""
ALT_MAX_ITER = 40
"""Active-set iterations allowed from a sticking start before it is dropped."""
MAX_ENUMERATION = 8192
"""Status combinations of a step's critical contacts that :func:`_enumerate` tries at most."""

__all__ = ["RefState", "incremental_path", "protocol_loads", "incremental_step", "counts_compared"]


@dataclass(frozen=True)
class RefState:
    """One converged state of the incremental reference.

    Attributes
    ----------
    load : float
        dsig.
    gamma : float
        ``u[right]/Lx0 - u[top]/Ly0``.
    n_sliding : int
        Number of sliding contacts.
    n_closed_frictional : int
        Closed frictional contacts.
    ms : float
        ``n_sliding / n_closed_frictional`` (0 when none is closed).
    u : ndarray, shape (n_dof,)
    dt : ndarray, shape (M,)
        Tangential elongations (0 on open contacts).
    status : ndarray of int8, shape (M,)
        :class:`pwl.system.contacts.Status` values.
    sgn : ndarray, shape (M,)
        Slip sign of sliding contacts (+1 elsewhere).
    iterations : int
        Active-set iterations of the step that produced this state.
    residual : float
        Relative equilibrium residual ``|c K D - f_ext| / |f_ext|``.
    """

    load: float
    gamma: float
    n_sliding: int
    n_closed_frictional: int
    ms: float
    u: np.ndarray
    dt: np.ndarray
    status: np.ndarray
    sgn: np.ndarray
    iterations: int = 0
    residual: float = 0.0


def protocol_loads(protocol: Protocol, steps_per_segment: int) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-step loads through a protocol's turning points.

    Returns
    -------
    loads : ndarray
        ``points[0]`` followed by ``steps_per_segment`` equal steps per
        segment, each ending exactly on its turning point.
    segment : ndarray of int
        Segment of each load (-1 for the start).
    """
    if int(steps_per_segment) < 1:
        raise ValueError("steps_per_segment must be >= 1")
    pts = [float(x) for x in protocol.points]
    loads, seg = [pts[0]], [-1]
    for k, (a, b) in enumerate(zip(pts, pts[1:])):
        loads.extend(np.linspace(a, b, int(steps_per_segment) + 1)[1:].tolist())
        seg.extend([k] * int(steps_per_segment))
    return np.asarray(loads), np.asarray(seg, dtype=np.int64)


def counts_compared(loads: npt.ArrayLike, event_loads: npt.ArrayLike, tol: float) -> np.ndarray:
    """Grid loads at which a sliding count is compared with the event-driven path.

    The count at ``loads[k]`` (the end of the step ``loads[k-1] -> loads[k]``)
    is compared only *away from events*: not in the step that contains an
    event load, nor in the steps next to it, i.e. no event load lies within
    one step length ``h = |loads[k] - loads[k-1]|`` (plus ``tol``) of the
    step.  An ``O(h)`` error in a tangential spring (a slip->stick change
    inside an earlier step, module docstring) moves the reference's later
    events by up to about a step, so a count next to an event is not a
    test of the path.  Used by ``tests/test_reference.py`` and
    :func:`pwl.validation.branch.check_reference`.

    Parameters
    ----------
    loads : sequence of float
        The reference's grid loads (e.g. :func:`protocol_loads`).
    event_loads : sequence of float
        dsig of every event of the event-driven run.
    tol : float
        Absolute slack on the load comparisons.

    Returns
    -------
    ndarray of bool, shape (len(loads),)
        True where the count is compared (never at ``k = 0``, the start).
    """
    loads = np.asarray(loads, dtype=float)
    ev = np.asarray(event_loads, dtype=float).ravel()
    out = np.zeros(loads.size, dtype=bool)
    for k in range(1, loads.size):
        a, b = loads[k - 1], loads[k]
        near = abs(b - a) + tol
        out[k] = not np.any((ev >= min(a, b) - near) & (ev <= max(a, b) + near))
    return out


def _gamma(model: Model, u: np.ndarray) -> float:
    return float(u[model.dofs.right] / model.lx0 - u[model.dofs.top] / model.ly0)


def _make_state(model: Model, load, u, dt, status, sgn, iterations, residual) -> RefState:
    closed_f = (status != Status.OPEN) & model.frictional
    n_sl = int(np.count_nonzero(status == Status.SLIP))
    n_cf = int(np.count_nonzero(closed_f))
    return RefState(load=float(load), gamma=_gamma(model, u), n_sliding=n_sl,
                    n_closed_frictional=n_cf, ms=(n_sl / n_cf if n_cf else 0.0),
                    u=u.copy(), dt=dt.copy(), status=status.astype(np.int8), sgn=sgn.copy(),
                    iterations=int(iterations), residual=float(residual))


def _solve_linear(model: Model, status, sgn, dn, dt, f_ext):
    """du for fixed statuses (open / stick / slip with sign sgn).

    Every closed contact carries its springs; every disk dof has a tether
    of stiffness :data:`TETHER` times the mean Kn, so that a disk the closed
    set cannot hold (a rattler, a rotation whose contacts all slide) moves
    with whatever pushes it at a force of relative order TETHER, instead of
    being fixed in place.
    """
    closed = status != Status.OPEN
    grip = _gripping(model, closed)
    stick = grip & (status == Status.STICK)
    slip = grip & (status == Status.SLIP)
    kn_c = np.where(closed, model.kn, 0.0)
    kt_s = np.where(stick, model.kt, 0.0)
    # sliding: kt Dt' = s mu Fn' = -s mu kn (Dn + cn^T du)
    a_sl = np.where(slip, sgn * model.mu * model.kn, 0.0)
    A = (model.cn @ sp.diags(kn_c) @ model.cnT + model.ct @ sp.diags(kt_s) @ model.ctT
         - model.ct @ sp.diags(a_sl) @ model.cnT)
    A = sp.csc_matrix(A + sp.diags(_tether(model)))
    rhs = (f_ext - model.cn @ (kn_c * dn) - model.ct @ (kt_s * dt) + model.ct @ (a_sl * dn))
    try:
        lu = spla.splu(A)
    except RuntimeError as exc:  # exactly singular
        raise SolverError(f"incremental reference: singular step matrix ({exc})") from exc
    du = lu.solve(rhs)
    if not np.all(np.isfinite(du)):
        raise SolverError("incremental reference: non-finite increment (singular step matrix)")
    return du


def _tether(model: Model) -> np.ndarray:
    """Diagonal tether stiffness: TETHER * mean Kn on every disk dof, 0 on the walls."""
    d = np.full(model.dofs.n_dof, TETHER * float(model.kn.mean()))
    d[[model.dofs.right, model.dofs.top]] = 0.0
    return d


def _gripping(model: Model, closed: np.ndarray) -> np.ndarray:
    """Closed frictional contacts whose friction acts: not touching a rattler of the closed set.

    A rattler (:meth:`pwl.system.model.Model.structure`) is held by nothing, so
    its motion at zero force is not determined by the springs.  The
    reference takes the event solver's documented convention
    (:func:`pwl.path.rates.carry`): no friction on its contacts, so the tether
    moves it by the least translation that keeps the closed gaps shut, and
    its rotation stays zero.  (With friction at the tether's tiny normal
    forces the rattler would be dragged sideways instead: another, equally
    admissible motion at zero force, which is not the solver's.)
    """
    _, _, rattler = model.structure(closed)
    i, j = model.packing.contacts_i, model.packing.contacts_j
    return closed & model.frictional & ~touching(rattler, i, j)


def _trial_status(model: Model, dn, dt, du, tie):
    """Statuses, signs and end values read from the trial quantities of ``du``."""
    dn1 = dn + model.cnT @ du
    dt_tr = dt + model.ctT @ du
    # a gap within the slip tie of zero stays closed (at zero force): a disk
    # squeezed between sliding contacts sits at a gap of either sign, of the
    # tether's size.  Not on a rattler: a positive gap there is the tether
    # holding it back as its pusher recedes, and the contact opens.
    closed = dn1 < tie / float(model.kn.mean())
    grip = _gripping(model, closed)
    closed &= grip | ~model.frictional | (dn1 < 0)
    grip &= closed
    fn1 = np.where(closed, np.maximum(-model.kn * dn1, 0.0), 0.0)
    ft_tr = model.kt * np.abs(dt_tr)
    slide = grip & (ft_tr > model.mu * fn1 + tie)
    status = np.where(closed, np.where(slide, Status.SLIP, Status.STICK), Status.OPEN).astype(np.int8)
    sgn = np.where(slide, np.where(dt_tr < 0, -1.0, 1.0), 1.0)
    kt_safe = np.where(model.kt > 0, model.kt, 1.0)
    dt1 = np.where(slide, sgn * model.mu * fn1 / kt_safe, np.where(closed, dt_tr, 0.0))
    dt1 = np.where(closed & ~grip, 0.0, dt1)  # frictionless or on a rattler: no tangential spring
    return status, sgn, dn1, dt1


def _closing_fraction(dn, dn1, was_open):
    """``theta = dn / (dn - dn1)``: where in the step a gap ``dn > 0`` reaches 0, if it ends at ``dn1``.

    NaN where the contact does not close: closed at the start (``was_open``
    false: a gap within the slip tie of zero counts as closed) or open at the end.
    """
    closing = was_open & (dn > 0) & (dn1 < 0)
    return np.where(closing, dn / np.where(closing, dn - dn1, 1.0), np.nan)


def _try(step, guess, gsgn, shift):
    """Solve for fixed statuses and re-read them: ``(du, new, nsgn, dn1, dt1, changed, shift)``.

    ``step`` is ``(model, dn, dt, f_ext, tie, gripped, theta_open, pre_t, was_closed)``
    (see :func:`incremental_step`); ``shift`` is the pre-closure tangential
    motion taken off each spring's trial (:func:`_pre_closure_shift`), the
    returned one that of the new statuses.
    """
    model, dn, dt, f_ext, tie = step[:5]
    du = _solve_linear(model, guess, gsgn, dn, dt - shift, f_ext)
    new, nsgn, dn1, dt1 = _trial_status(model, dn, dt - shift, du, tie)
    changed = (new != guess) | ((new == Status.SLIP) & (nsgn != gsgn))
    return du, new, nsgn, dn1, dt1, changed, _pre_closure_shift(step, new, dn1)


def _pre_closure_shift(step, status, dn1):
    """Tangential motion of a step that comes before a contact closes (or starts to grip).

    A contact open at the step's start and closed at its end closes at
    ``theta`` of the step; its spring is loaded by the motion after that
    only.  Before it closes, the step moves as it would with the start
    statuses (``du_open``, linear), so the motion to take off is
    ``theta ct^T du_open``, with ``theta`` where the gap of ``du_open``
    reaches zero (where ``du_open`` does not close it, from the end gap
    ``dn1``).  A rattler's contact that starts to grip because a closure
    makes its disk part of the structure takes the earliest such closure on
    its disks.  Exact when the closure is the step's only change.
    """
    model, dn, _, _, _, gripped, theta_open, pre_t, was_closed = step
    closed = status != Status.OPEN
    theta = np.where(np.isnan(theta_open), _closing_fraction(dn, dn1, ~was_closed), theta_open)
    theta = np.where(closed, theta, np.nan)
    starting = _gripping(model, closed) & ~gripped & model.frictional & np.isnan(theta)
    if starting.any() and not np.all(np.isnan(theta)):
        p = model.packing
        i, j = p.contacts_i, np.where(p.contacts_j >= 0, p.contacts_j, p.n_disks)  # walls: spare slot
        first = np.full(p.n_disks + 1, np.inf)
        t = np.where(np.isnan(theta), np.inf, theta)
        np.minimum.at(first, i, t)
        np.minimum.at(first, j, t)
        first[p.n_disks] = np.inf
        th = np.minimum(first[i], first[j])
        theta = np.where(starting & np.isfinite(th), th, theta)
    return np.where(np.isnan(theta), 0.0, theta * pre_t)


def _joint_flip(step, guess, gsgn, shift, k):
    """Statuses consistent after flipping contact ``k`` together with a second contact, or None.

    Used when the single flips settle into contact ``k`` alone flipping back
    and forth: neither of its statuses is consistent with the others, the
    consistent set changes a second contact with it (one slides as the
    other sticks).  A contact whose slip sign flips back and forth is first
    tried alone, stuck.  Then tried: each closed frictional contact (those
    sharing a disk with ``k`` first; the pair can be far apart), to the
    other of stick / slip (both slip signs), with ``k`` in either of its
    two statuses.
    """
    model = step[0]
    p = model.packing
    ends = [d for d in (p.contacts_i[k], p.contacts_j[k]) if d >= 0]
    near = np.isin(p.contacts_i, ends) | np.isin(p.contacts_j, ends)
    other = (guess != Status.OPEN) & model.frictional
    other[k] = False
    # neighbours first, then the rest: a swap can pair contacts far apart
    partners = np.concatenate([np.flatnonzero(other & near), np.flatnonzero(other & ~near)])
    kst, ksg = _try(step, guess, gsgn, shift)[1:3]
    if guess[k] == Status.SLIP and kst[k] == Status.SLIP:  # slides back and forth: try it stuck
        g = guess.copy()
        g[k] = Status.STICK
        if not _try(step, g, gsgn, shift)[5].any():
            return g, gsgn.copy()
    for k_status, k_sign in ((guess[k], gsgn[k]), (kst[k], ksg[k])):
        for c in partners:
            alts = ([(Status.SLIP, 1.0), (Status.SLIP, -1.0)] if guess[c] == Status.STICK
                    else [(Status.STICK, 1.0)])
            for c_status, c_sign in alts:
                g, s = guess.copy(), gsgn.copy()
                g[k], s[k], g[c], s[c] = k_status, k_sign, c_status, c_sign
                if not _try(step, g, s, shift)[5].any():
                    return g, s
    return None


def incremental_step(model: Model, u: np.ndarray, dt: np.ndarray, status: np.ndarray, sgn: np.ndarray, load: float, *,
                     tol: float = REFERENCE_TOL, max_iter: int = 100, exhaustive: bool = False
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, float]:
    """One finite-increment step to ``load`` from a converged state.

    The statuses are iterated to a fixed point from the step's start
    statuses (:func:`_settle`).  Where that fixed point has contacts that
    were at zero force at the step's start and now slide or have opened,
    other fixed points are sought from starts in which they stick
    (:func:`_sticking_starts`); the one with the fewest sliding plus open
    contacts is taken.  The finite-step problem with friction can have
    several solutions: a disk wedged between two neighbours at zero force
    can stay squeezed (both contacts sliding, or one opening) or lock as a
    strut (both sticking, in compression), and each is consistent.  The
    reference takes the most-sticking one; see the module docstring.

    With ``exhaustive``, a step whose iteration settles from neither start
    has its critical contacts enumerated instead (:func:`_enumerate`);
    :func:`incremental_path` asks for it on the shortest step of a
    bisection only.

    Returns ``(u, dt, status, sgn, iterations, residual)``.

    Raises
    ------
    SolverError
        If the active-set iteration does not settle in ``max_iter``
        iterations (the statuses keep changing or cycle) and, with
        ``exhaustive``, no enumerated combination is consistent; or the
        step matrix is singular.
    """
    dn = model.dn0 + model.cnT @ u
    dt = np.where(status != Status.OPEN, dt, 0.0)
    f_ext = model.external_force(load)
    tie = tol * model.force_scale
    was_closed = status != Status.OPEN
    gripped = _gripping(model, was_closed)
    # the step's motion with the start statuses: what happens before a closure
    du_open = _solve_linear(model, status, sgn, dn, dt, f_ext)
    theta_open = _closing_fraction(dn, dn + model.cnT @ du_open, ~was_closed)
    step = (model, dn, dt, f_ext, tie, gripped, theta_open, model.ctT @ du_open, was_closed)
    zero_force = dn >= -tie / float(model.kn.mean())
    try:
        best = _settle(step, status.copy(), sgn.copy(), load, max_iter)
    except SolverError:
        # no fixed point from the start statuses: start again with the
        # zero-force frictional contacts (closed, or closing in the step)
        # stuck; a wedged disk can have no squeezed solution at all
        near = zero_force & model.frictional & ((status != Status.OPEN) | ~np.isnan(theta_open))
        guess = np.where(near, Status.STICK, status).astype(np.int8)
        try:
            best = _settle(step, guess, sgn.copy(), load, max_iter)
        except SolverError as exc:
            if not exhaustive:
                raise
            # the iteration wanders (a near-mechanism makes its full updates
            # change most contacts at once): enumerate the critical contacts
            try:
                best = _enumerate(step, status, sgn, zero_force, load)
            except SolverError as exc2:
                raise SolverError(f"{exc}; {exc2}") from None
    it = best[-1]
    for guess in _sticking_starts(best[1], status, zero_force):
        try:  # a start that does not settle soon is dropped: the first fixed point stands
            alt = _settle(step, guess, best[2].copy(), load, min(max_iter, ALT_MAX_ITER))
        except SolverError:
            continue
        it += alt[-1]
        if _looseness(alt[1]) < _looseness(best[1]):
            best = alt
    du, new, nsgn, dn1, dt1, _ = best
    r = model.contact_force(dn1, dt1, new != Status.OPEN) - f_ext
    return u + du, dt1, new, nsgn, it, float(np.linalg.norm(r) / np.linalg.norm(f_ext))


def _enumerate(step, status, sgn, zero_force, load):
    """The most-sticking consistent statuses over a step's critical contacts, by enumeration.

    For when the fixed-point iteration does not settle: at a point where
    several contacts change at once (some at zero force), the full updates
    can put the structure near a mechanism, and every iterate then changes
    most contacts.  The step's *critical* contacts are those that can change
    in a short step: sliding (may stick), closed at zero force (may open,
    or slide either way), closing in the step (``theta_open``), and those
    the first trial from the start statuses changes.  Every other contact
    keeps its start status.  Each critical contact takes its start status
    or one of its alternatives (sliding: stick; sticking at zero force or
    changed by the first trial: slide either way; at zero force or
    opening: open; open and closing: stick, slide either way), and the
    combinations are tried in order of increasing looseness
    (:func:`_looseness`), then of fewer changes from the start; the first
    consistent one (the trial re-reads the same statuses and the
    pre-closure shifts settle) is taken: the most-sticking solution over
    these contacts, as in :func:`incremental_step`.

    Raises SolverError if none of the first :data:`MAX_ENUMERATION`
    combinations is consistent, or if there are more than 64 times as
    many (too many even to sort; a step that long is bisected first).
    """
    model, theta_open = step[0], step[6]
    zero_shift = np.zeros(status.size)
    _, new0, nsgn0, _, _, changed0, _ = _try(step, status, sgn, zero_shift)
    closed = status != Status.OPEN
    fric = model.frictional
    crit = (status == Status.SLIP) | (closed & zero_force) | changed0 | ~np.isnan(theta_open)
    idx = np.flatnonzero(crit)
    options = []
    for c in idx:
        opts = [(int(status[c]), float(sgn[c]))]
        slides = [(int(Status.SLIP), 1.0), (int(Status.SLIP), -1.0)]
        if status[c] == Status.SLIP:
            opts.append((int(Status.STICK), 1.0))
        elif status[c] == Status.STICK:
            if fric[c] and (zero_force[c] or new0[c] == Status.SLIP):
                opts.extend(slides)
        else:  # open, and closing in the step or in the first trial
            opts.append((int(Status.STICK), 1.0))
            if fric[c]:
                opts.extend(slides)
        if closed[c] and (zero_force[c] or new0[c] == Status.OPEN):
            opts.append((int(Status.OPEN), 1.0))
        if (int(new0[c]), float(nsgn0[c])) not in opts and changed0[c]:
            opts.append((int(new0[c]), float(nsgn0[c])))
        options.append(opts)
    n_comb = int(np.prod([len(o) for o in options], dtype=float))
    if n_comb > 64 * MAX_ENUMERATION:  # not even worth sorting
        raise SolverError(f"incremental reference: {idx.size} critical contacts ({n_comb} status "
                          f"combinations) at dsig={load:.17g}: too many to enumerate")
    base = _looseness(np.delete(status, idx))
    loose = (Status.SLIP, Status.OPEN)

    def key(combo):
        return (base + sum(st in loose for st, _ in combo),
                sum(o != opts[0] for o, opts in zip(combo, options)))

    scale = SHIFT_TOL * max(float(np.max(np.abs(step[7]))), np.finfo(float).tiny)
    tried = 0
    for n, combo in enumerate(sorted(itertools.product(*options), key=key)):
        if n >= MAX_ENUMERATION:
            break
        g, gs = status.copy(), sgn.copy()
        for c, (st, sg) in zip(idx, combo):
            g[c], gs[c] = st, sg
        shift = zero_shift
        for _ in range(4):  # the pre-closure shifts, iterated with the (fixed) statuses
            tried += 1
            try:
                du, new, nsgn, dn1, dt1, changed, nshift = _try(step, g, gs, shift)
            except SolverError:  # singular for these statuses
                break
            if changed.any():
                break
            if np.max(np.abs(nshift - shift)) <= scale:
                return du, new, nsgn, dn1, dt1, tried
            shift = nshift
    raise SolverError(f"incremental reference: no consistent statuses among the first "
                      f"{min(n_comb, MAX_ENUMERATION)} of {n_comb} combinations of {idx.size} "
                      f"critical contacts at dsig={load:.17g}")


def _sticking_starts(new, status, zero_force):
    """Status guesses that stick the loose zero-force contacts of a fixed point ``new``.

    Loose: sliding, or opened in the step; zero force: open or at zero
    force at the step's start (``zero_force``), where the finite-step
    problem can have several solutions.  One start sticks them all, and
    (up to :data:`MAX_STICKING_STARTS` of them) one sticks each alone.
    """
    loose = ((new == Status.SLIP) | ((new == Status.OPEN) & (status != Status.OPEN))) & zero_force
    idx = np.flatnonzero(loose)
    if idx.size == 0:
        return []
    starts = [np.where(loose, Status.STICK, new).astype(np.int8)]
    if 1 < idx.size <= MAX_STICKING_STARTS:
        for k in idx:
            g = new.copy()
            g[k] = Status.STICK
            starts.append(g)
    return starts


def _looseness(status) -> int:
    """Sliding plus open contacts: the measure the most-sticking solution minimises."""
    return int(np.count_nonzero((status == Status.SLIP) | (status == Status.OPEN)))


def _settle(step, guess, gsgn, load, max_iter):
    """Iterate statuses from ``guess`` to a fixed point: ``(du, status, sgn, dn1, dt1, iterations)``.

    All that the trial quantities call for at once; once a set of statuses
    repeats, one contact at a time (round robin; a sliding contact whose
    sign alone changes is tried stuck); where one contact alone flips back
    and forth, jointly with a second contact (:func:`_joint_flip`).
    The pre-closure shifts (:func:`_pre_closure_shift`) are iterated with the statuses.
    """
    seen = set()
    single, cursor, flips = False, -1, []
    shift = np.zeros(guess.size)
    scale = SHIFT_TOL * max(float(np.max(np.abs(step[7]))), np.finfo(float).tiny)
    for it in range(1, max_iter + 1):
        du, new, nsgn, dn1, dt1, changed, nshift = _try(step, guess, gsgn, shift)
        moved = np.max(np.abs(nshift - shift)) > scale
        shift = nshift
        if not changed.any():
            if not moved:
                return du, new, nsgn, dn1, dt1, it
            continue
        key = (new.tobytes(), np.where(new == Status.SLIP, nsgn, 0.0).tobytes())
        single = single or key in seen
        seen.add(key)
        if not single:
            guess, gsgn = new, nsgn
            continue
        idx = np.flatnonzero(changed)  # next changed contact after the last flipped, cyclically
        after = idx[idx > cursor]
        k = cursor = int(after[0] if after.size else idx[0])
        flips.append(k)
        if flips[-3:] == [k, k, k]:
            joint = _joint_flip(step, guess, gsgn, shift, k)
            if joint is not None:
                guess, gsgn = joint
                continue
        guess, gsgn = guess.copy(), gsgn.copy()
        if guess[k] == Status.SLIP and new[k] == Status.SLIP:  # only its slip sign changes:
            guess[k] = Status.STICK  # the slip direction is undecided, so try it stuck
        else:
            guess[k], gsgn[k] = new[k], nsgn[k]
    raise SolverError(f"incremental reference: active-set iteration did not settle in {max_iter} "
                      f"iterations at dsig={load:.17g} (statuses keep changing; try a smaller step)")


def incremental_path(packing: Packing | Model, loads: npt.ArrayLike, *, tol: float = REFERENCE_TOL,
                     max_iter: int = 50, max_bisect: int = 10) -> list[RefState]:
    """Follow the load sequence ``loads`` in fixed steps from the reference state.

    Parameters
    ----------
    packing : Packing or Model
        The packing (its reference configuration is the state at dsig = 0).
    loads : sequence of float
        dsig at every step; ``loads[0]`` must be 0 (the reference state).
        Consecutive loads may go up or down (e.g. :func:`protocol_loads`).
    tol : float
        Slip-threshold tie tolerance, relative to the mean contact force:
        a contact with ``kt|Dt_tr| - mu Fn' <= tol * force_scale`` sticks.
    max_iter : int
        Cap of active-set iterations per step.
    max_bisect : int
        When the active set does not settle (it can cycle when several
        contacts change within one step, or an iterate is singular), the
        step is split in two halves, recursively, at most this deep; past
        that a :class:`~pwl.errors.SolverError` is raised.  A bisected step
        reports ``iterations > max_iter``.  The shortest steps (depth
        ``max_bisect``) whose iteration does not settle have their
        critical contacts enumerated (:func:`_enumerate`) before the
        error.  ``max_bisect=0`` gives the strictly fixed-step scheme.

    Returns
    -------
    list of RefState
        One per entry of ``loads``.
    """
    model = packing if isinstance(packing, Model) else build_model(packing)
    loads = np.asarray(loads, dtype=float)
    if loads.ndim != 1 or loads.size < 1 or not np.all(np.isfinite(loads)):
        raise ValueError("loads must be a non-empty 1-D sequence of finite numbers")
    if loads[0] != 0.0:
        raise ValueError("loads[0] must be 0: the path starts from the reference state")
    u = np.zeros(model.dofs.n_dof)
    status = np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)
    dt = np.where(status != Status.OPEN, model.dt0, 0.0)
    sgn = np.where(dt < 0, -1.0, 1.0)
    out = [_make_state(model, 0.0, u, dt, status, sgn, 0, 0.0)]
    prev = 0.0
    for load in loads[1:]:
        u, dt, status, sgn, it, res = _advance(model, u, dt, status, sgn, prev, float(load),
                                               tol, max_iter, max_bisect)
        out.append(_make_state(model, load, u, dt, status, sgn, it, res))
        prev = float(load)
    return out


def _advance(model, u, dt, status, sgn, a, b, tol, max_iter, depth):
    """Step from load a to b; if the active set fails, bisect the step (``depth`` times at most).

    ``iterations`` of a bisected step is ``max_iter`` plus those of its substeps.
    """
    try:
        return incremental_step(model, u, dt, status, sgn, b, tol=tol, max_iter=max_iter,
                                exhaustive=depth <= 0)
    except SolverError:
        if depth <= 0:
            raise
    mid = 0.5 * (a + b)
    u1, dt1, st1, sg1, it1, _ = _advance(model, u, dt, status, sgn, a, mid, tol, max_iter, depth - 1)
    u2, dt2, st2, sg2, it2, res = _advance(model, u1, dt1, st1, sg1, mid, b, tol, max_iter, depth - 1)
    return u2, dt2, st2, sg2, max_iter + it1 + it2, res
