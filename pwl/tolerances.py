"""Every numerical tolerance of pwl, in one place.

Contract
--------
All tolerances are *relative* and each names the scale it is relative to.
Nothing in pwl compares floats against a literal: a threshold a run may
tune is a field of :class:`Tolerances` (the instance travels with the run
and is recorded in ``run.json``); a threshold of a numerical method, which
no run tunes, is a named constant of this module, documented with its scale
below.  Integer work caps (iteration counts, enumeration sizes, cache sizes)
are not tolerances: they live beside the loop they bound.  Tests use the
same instance (``DEFAULT``) and the same constants, and never loosen them.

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

__all__ = ["Tolerances", "DEFAULT", "SCALE_FLOOR", "LU_SINGULAR_RTOL", "CAPACITANCE_CONDITION", "LSTSQ_RCOND",
           "SCREEN_MARGIN", "LCP_TOL", "LCP_MILP_TMIN", "LCP_SINGULAR_RCOND", "LCP_PIVOT_RTOL", "LCP_SCREEN_TOL",
           "LCP_REROOT_RCOND", "SYMMETRY_RTOL",
           "SETTLE", "BISECTION_RTOL", "NEWTON_REGULARISATION", "POLISHABLE", "DIVERGED", "LBFGS_FTOL",
           "LBFGS_GTOL", "RATTLER_CLEARANCE", "RATTLER_GAP", "QUARTER_TOL", "ENERGY_BALANCE", "ENERGY_MATCH",
           "CYCLE_BALANCE", "ROW_MATCH", "RERUN_MATCH", "TIME_TIE", "TETHER", "SHIFT_TOL", "REFERENCE_TOL",
           "KINK_MARGIN", "KINK_FLOOR", "REPLAY_TIE", "REPLAY_CONSISTENCY", "COMPARE_WINDOW",
           "COMPARE_TIME_SLACK", "LIMIT_LOAD", "LIMIT_STATE"]


@dataclass(frozen=True)
class Tolerances:
    """Named tolerances, each relative to the scale given in its description.

    Parameters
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
    cone : float
        A sticking contact is friction-critical only when its margin ``Fs``
        is also at most this fraction of its cone's half-width ``mu Fn``.
        A contact whose force is itself of the order of ``critical`` has
        an absolute margin below ``critical`` wherever it sits in its cone;
        inside it, its margin reaches zero only together with ``Fn``, at an
        apex event, and posed as a slip its status problem has no solution
        (a disk losing its load on two contacts, both 7e-9 of the mean force,
        both with ``|Ft| = 0.8 mu Fn``).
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
        this: a free rotation.  Non-negative slip rates
        (NNLS) are then taken and a DegeneracyWarning names the event, the load
        and ``1 / cond(M)``.
    rebalance : float
        When the statuses an event takes change the contact force on a dof
        by more than this times the mean contact force (a slider snapped
        onto its cone, a contact opened, each within ``critical`` of its
        threshold), the solver removes that force by the piece's own linear
        response at the same load, and logs a ``rebalance`` row
        (:func:`pwl.path.solver._rebalance`); after a relaxation, the whole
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
        before the relaxation to the new equilibrium (:mod:`pwl.path.relax`).
        When the state a relaxation reaches has no consistent status set
        either, the next relaxation pushes ``JUMP_GROWTH`` (10) times
        further (:func:`pwl.path.solver._jump_step`), up to ``jump_step_max``:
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
    cone: float = 1e-3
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


# ---------------------------------------------------------------------------
# Thresholds of the numerical methods (not tuned per run)
# ---------------------------------------------------------------------------

#: Floor of a scale that divides or multiplies a tolerance (absolute; far
#: below any physical scale): a scale that is exactly zero (no sliding
#: contact, no rate) then gives a tolerance of zero instead of NaN.
SCALE_FLOOR = 1e-300

# linear algebra (pwl.linalg, pwl.path.rates)

#: The sparse LU counts its matrix as singular when a pivot is below this
#: times the largest pivot (dimensionless, relative).
LU_SINGULAR_RTOL = 1e-12
#: A matrix is symmetric for the LDL^T factors (:mod:`pwl.linalg.backends`)
#: when ``max |A - A^T|`` is at most this times ``max |A|``: the round-off of
#: the few products summed into an entry of the base plus its low-rank
#: corrections (about 450 eps; a genuinely nonsymmetric stiffness, the
#: strain-controlled wall's row, is off by order one).
SYMMETRY_RTOL = 1e-13
#: The Woodbury capacitance ``C = I + W^T A^-1 U`` of a rate update is
#: refactored instead of updated when ``cond(C)`` exceeds this (dimensionless).
CAPACITANCE_CONDITION = 1e8
#: Cut-off of the least-squares fallback for the slip rates of a free
#: rotation: singular values below this times the largest are dropped.
LSTSQ_RCOND = 1e-12
#: The condition screen of the slip-rate capacitance decides it regular only
#: below this fraction of ``1 / Tolerances.pivot``: the margin covers the
#: rounding of the estimate and of the SVD it replaces (both relative errors
#: about ``cond * eps``).
SCREEN_MARGIN = 0.5

# linear complementarity (pwl.linalg.lcp): q and M are scaled to unit size
# before these apply

#: Complementarity and sign violations accepted in an LCP solution, relative
#: to the size of ``q`` and ``M``.
LCP_TOL = 1e-10
#: A principal minor with reciprocal condition number below this is singular.
LCP_SINGULAR_RCOND = 1e-12
#: A pivot of the enumeration tree below this times its column's size is not trusted.
LCP_PIVOT_RTOL = 1e-3
#: Loosest tolerance of the enumeration screen (candidates are re-checked at ``LCP_TOL``).
LCP_SCREEN_TOL = 1e-7
#: :func:`pwl.linalg.lcp.lcp_milp` proves that an LCP has no solution when the
#: largest ``t`` of its scaled feasibility problem is at most this: no solution
#: then has ``max(|z|, |w|)`` below ``1 / LCP_MILP_TMIN`` in the units of the
#: scaled problem (``q / max(1, max|q|)``, ``M / max(1, max|M|)``).  It sits
#: above HiGHS's feasibility tolerance (1e-6 on integer rows).
LCP_MILP_TMIN = 1e-5
#: A broken node of the enumeration tree is re-rooted only if its tableau,
#: recomputed directly, has a reciprocal condition number at least this.
LCP_REROOT_RCOND = 1e-8

# relaxation after an instability (pwl.path.relax)

#: The load-rate iteration has settled when the force change is below this
#: times the mean contact force.
SETTLE = 1e-13
#: The bisection for the step length stops when the bracket is below this
#: times its upper end (about 5 ulp).
BISECTION_RTOL = 1e-15
#: Regularisation of the Newton Hessian, times the mean Kn: it fixes the
#: flat directions of rattlers.
NEWTON_REGULARISATION = 1e-12
#: Gradient, relative to the mean contact force, from which the Newton
#: polish can finish.
POLISHABLE = 1e-9
#: Displacements beyond this many mean radii: the linearised model has no
#: minimum (the relaxation diverged).
DIVERGED = 10.0

# preparation (pwl.build.prepare)

#: L-BFGS stops when the relative enthalpy change of a step is below this.
LBFGS_FTOL = 1e-16
#: L-BFGS stops when the largest gradient component is below this times P0
#: (the Newton polish then brings the residual to the round-off floor).
LBFGS_GTOL = 1e-12
#: A rattler is moved off an overlap by the overlap times ``1 +`` this
#: (relative) ...
RATTLER_CLEARANCE = 1e-6
#: ... plus this times the mean radius.
RATTLER_GAP = 1e-9

# protocol (pwl.system.protocol)

#: ``cycles`` of a sine protocol must be a whole number of quarter cycles
#: within this (in quarter cycles).
QUARTER_TOL = 1e-9

# verification (pwl.analysis.verify) and analysis of the logs

#: Energy balance of the logs, relative to the initial elastic energy.
ENERGY_BALANCE = 1e-9
#: A recomputed elastic energy against the logged one, relative.
ENERGY_MATCH = 1e-12
#: A value recomputed from the other values of the same log row, relative.
ROW_MATCH = 1e-12
#: A logged value against its recomputation by a rerun of the path
#: (``pwl verify``'s ``recomputed``), relative to the largest ``|value|`` of its
#: column: a rerun with the same code repeats the arithmetic, and one with
#: another BLAS thread count differs by round-off only.
RERUN_MATCH = 1e-9
#: Energy balance of one protocol cycle (cycles.csv: ``work - delastic -
#: dissipated - released``), relative to the sum of the sizes of those four
#: terms: the round-off of a cycle's sums and the contact forces an event's
#: snaps move unlogged (each within ``Tolerances.critical`` of a threshold).
CYCLE_BALANCE = 1e-10
#: Two times of the logs (in protocol cycles) are one when they differ by
#: less than this times ``max(1, |t|)``.
TIME_TIE = 1e-12

# independent references (pwl.validation)

#: Tether stiffness of every disk dof in the small-step reference, times the
#: mean Kn (:mod:`pwl.validation.reference`).
TETHER = 1e-10
#: A shift of the reference's step below this times the step's largest
#: displacement is round-off.
SHIFT_TOL = 1e-12
#: The reference step's Coulomb decision: a contact with
#: ``Kt |Dt_trial| - mu Fn <= REFERENCE_TOL * force_scale`` sticks.
REFERENCE_TOL = 1e-10
#: The kink bound of ``pwl check-reference`` is widened by this (relative)
#: for its own rounding ...
KINK_MARGIN = 1e-6
#: ... plus this times the largest ``|gamma|`` of the run.
KINK_FLOOR = 1e-9
#: Candidate events of the high-precision replay within this times the
#: load range of the earliest root are one (:mod:`pwl.validation.replay`);
#: the replay's event loads may differ from the float64 path's by this,
#: relative.
REPLAY_TIE = 1e-10
#: The replay accepts consistency and admissibility margins down to minus
#: this (relative to the rate scale of the replayed event).
REPLAY_CONSISTENCY = 1e-9

# comparison with a DEM run (pwl.analysis.compare)

#: The stiffness after an extremum is the secant over this fraction of the
#: protocol's peak-to-peak load, from the extremum on (and Ms "after" a
#: reversal is read at the window's end).
COMPARE_WINDOW = 0.05
#: A DEM sample belongs to the run's time range, and to a cycle ``[k, k+1]``,
#: within this fraction of the median sample spacing.
COMPARE_TIME_SLACK = 0.5

# limit cycles (pwl.path.cycles, pwl.path.limit)

#: A cycle repeats the previous one only if the loads of its events (same
#: contacts, kinds and order) agree within this, relative to the protocol's
#: load amplitude (largest ``|load|`` of its turning points).  On the
#: 400-disk packing of docs/cycles.md, the cycles of its limit agree within
#: 5e-12 of the amplitude; the near-periodic plateau before it has runs of
#: up to four cycles with one event sequence whose loads differ by 3.9e-10
#: or more (contacts at zero force open near a turning point, where a state
#: difference of 1e-13 of a radius moves the load of the event by that).
LIMIT_LOAD = 1e-10
#: Two start-of-cycle states are one (no drift), and two increments of the
#: state per cycle are one (a constant drift), when no translation, rotation
#: (arc length ``r theta``), wall displacement or tangential spring differs by
#: more than this times the mean radius.  Repeated cycles of a 400-disk
#: packing converge to within 4e-16 of a radius; the state of a cycle that
#: still changes (a converging plateau) moves by more, and is told apart by
#: its event sequence (:mod:`pwl.path.limit`), not by this alone.
LIMIT_STATE = 1e-11
