"""Every numerical tolerance of pwl, in one place.

Contract
--------
All tolerances are *relative* and each names the scale it is relative to.
Nothing in pwl compares floats against a literal; it asks a
:class:`Tolerances` instance.  Tests use the same instance (``DEFAULT``) and
never loosen it.

Scales
------
``force_scale``
    The mean normal force of the closed contacts of the prepared packing.
``length_scale``
    The mean disk radius.
``load_scale``
    The pressure ``P0`` (the load parameter is ``dsig``, a stress).
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Tolerances", "DEFAULT"]


@dataclass(frozen=True)
class Tolerances:
    """Named tolerances, each relative to the scale given in its description.

    Attributes
    ----------
    equilibrium : float
        Largest allowed force residual on any disk or wall, relative to the
        mean contact force.  Preparation polishes below it; the solver and
        ``pwl verify`` check it after every event.
    prepare_residual : float
        Largest residual (relative to the mean contact force) a prepared
        packing may have.  The Newton polish goes on while it still halves
        the residual (down to the float64 round-off floor, of the order
        of ``eps * L * Kn / <Fn>``: 5e-12 at 400 disks by that estimate,
        where prepared packings end at 2.1e-11 to 2.2e-11) and fails if it
        stagnates above this.
    critical : float
        A closed contact is *critical* (takes part in the status LCP) when
        its friction margin Fs or normal force Fn is below this times the
        mean contact force.
    rate : float
        Rates (dFs/dsig, Vs, Vn ...) below this times their scale are zero
        when deciding consistency; the scale of a rate is the mean absolute
        value of that rate over the contacts of the current piece.
    event_tie : float
        Two candidate events whose loads differ by less than this times
        ``P0`` are one event.
    pivot : float
        The slip-rate capacitance ``M = I - P^T H_e^-1 Q`` (dimensionless)
        of the sliding set counts as singular when ``1 / cond(M)`` is below
        this: a free rotation (issue 3, case 3).  Non-negative slip rates
        (NNLS) are then taken and a DegeneracyWarning names the event, the load
        and ``1 / cond(M)``.
    rebalance : float
        When the statuses an event takes change the contact force on a dof
        by more than this times the mean contact force (a slider snapped
        onto its cone, a contact opened, each within ``critical`` of its
        threshold), the solver removes that force by the piece's own linear
        response at the same load, and logs a ``rebalance`` row
        (:func:`pwl.solver._rebalance`); after a relaxation, the whole
        residual its end state has.  Without it a few such snaps on one
        disk (after a relaxation, hundreds of contacts are critical) add up
        past ``equilibrium``, which equals ``critical``.  It sits below the
        round-off residual of a prepared packing (about 2e-11) and above
        the round-off of ordinary events (up to 7e-12 in the test
        packings), so it rarely acts on them (once, at a reversal, in
        1.25 cycles of the 400-disk benchmark packing; never at 1600
        disks); rebalances come where many contacts are within
        ``critical``: after relaxations, and 15 or 16 in a 1.25-cycle run
        of 6400 disks.
    jump_step : float
        After a genuine instability the load is pushed by this times ``P0``
        before the relaxation to the new equilibrium (:mod:`pwl.relax`).
        When the state a relaxation reaches has no consistent status set
        either, the next relaxation pushes ``JUMP_GROWTH`` (10) times
        further (:func:`pwl.solver._jump_step`), up to ``jump_step_max``:
        a push this small moves the contacts it changes by about as much as
        ``critical``, so they stay critical and the same degenerate status
        problem comes back (10^4 disks, seed 1: 20 relaxations in a row at
        -0.063 P0, each releasing 1.65e-13, 10 contacts changed).
    jump_step_max : float
        The largest push, times ``P0`` (and never more than half the way to
        the protocol's next turning point).
    refactor_rank : int
        Refactor the sparse LU when the Woodbury correction reaches this rank.
    refactor_condition : float
        Refactor when the condition estimate of the Woodbury capacitance
        matrix exceeds this.
    max_pivots : int
        Hard cap on principal pivots at one event; exceeding it ends the run
        with an error naming the event.
    enumerate_max : int
        When principal pivoting and Lemke both fail, the status LCP is
        decided by enumerating all 2^k sliding sets if k <= this (2^16 sets
        take a fraction of a second; 2^20 take seconds each, which made
        runs past a stress peak slow).  Above it the event is an
        instability.
    max_events : int
        Hard cap on events in one run.
    """

    equilibrium: float = 1e-9
    prepare_residual: float = 1e-10
    critical: float = 1e-9
    rate: float = 1e-10
    event_tie: float = 1e-12
    pivot: float = 1e-10
    rebalance: float = 1e-11
    jump_step: float = 1e-9
    jump_step_max: float = 1e-5
    refactor_rank: int = 64
    refactor_condition: float = 1e8
    max_pivots: int = 2000
    enumerate_max: int = 16
    max_events: int = 1_000_000


DEFAULT = Tolerances()
