"""Consistent statuses at an event: the joint normal/tangential status problem.

Contract
--------
At an event the *critical* contacts are every sliding contact (``Fs = 0``),
every sticking frictional contact with ``Fs`` within ``Tolerances.critical``
of zero on one branch (and within ``Tolerances.cone`` of its cone's
half-width ``mu Fn``), and the *apex* contacts (``Fn = 0`` closed, or gap 0
open).  :func:`resolve` finds statuses for them such that

* a sliding contact has ``Vs >= 0`` and ``dFs = 0``,
* a sticking one has ``dFs >= 0`` on its critical branch(es),
* a closed apex contact has ``dFn >= 0``, an open one a non-closing gap
  (a closed contact on a dynamic rattler carries the rattler: it needs a
  closing tendency with the rattler held still, or the rattler, carried by
  its other contacts, must run into it: :func:`_run_into`),

i.e. it solves the status problem of docs/theory.md ("The split used by the solver").
Friction is the LCP ``w = q + M xi`` of :mod:`pwl.path.rates`, solved by single
principal pivots (each a one-contact stick/slip flip) with the least-index
rule, then Lemke, then enumeration (:func:`pwl.linalg.lcp.solve_lcp`).  An apex
contact contributes both slip branches ``s = +1, -1`` (it may close sliding,
with ``sgn Dt`` from its rate).  Its normal status
(open/closed) is a rank-2 change of ``H_e``; the normal statuses of the apex
contacts are searched jointly with the friction LCP, by increasing Hamming
distance from the natural guess (a closing contact closed, an opening one
open), so a disk inconsistent both open and closed when flipped alone
(case 4) is resolved when a joint consistent set exists.  Beyond
``MAX_APEX_ENUMERATION`` apex contacts the search first flips the
inconsistent ones (an active-set iteration on the normal statuses), and it
tries at most ``MAX_ASSIGNMENTS`` assignments, and no more once
``MAX_LCP_FAILURES`` in a row had a friction LCP without a solution (the
event is then an instability).  Apex contacts of disks that
stay rattlers whatever the assignment (:func:`_local`) change no rate and no
``H_e``: they are not enumerated but set from the rates of each try.

When the search finds no consistent set, the event's status problem is
posed as one mixed LCP of the releases and slips of every critical contact
(:mod:`pwl.path.mixed`, :func:`_decide_mixed`); its solution's assignment is
checked as the search's are (its friction LCP started from the mixed
solution's sliding set), and where it has none, the proof of that (an
enumeration of its bases or a MILP) is the unsolved step's ``certificate``.
The search comes first because it holds the rule for ties: where several
status sets are consistent (an apex contact that may stay closed or open
at a reversal), the one nearest the natural guess is taken; the mixed LCP's
pivoting lands on any of them.
When no consistent set is found, :class:`Resolution` has ``solved = False``:
the quasi-static path does not continue (an instability, proved or not).

At a reversal the paper predicts that every sliding contact gets ``Vs < 0``
and sticks: that holds under the *pre-reversal* S.  Once the
other contacts stick, the reversed load can push a contact further along
the same side of its cone; the LCP then keeps it sliding, and sticking it
would violate ``Fs >= 0`` (tests/test_solver.py checks this with a dense
solve at every reversal).  This is the paper's own second explanation of a
non-zero Ms at t = 100.5.  pwl does not force the contacts to stick.
"""
from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from pwl.linalg.lcp import LCPResult, solve_lcp
from pwl.path import mixed
from pwl.path.events import Forces
from pwl.path.rates import RateSolver
from pwl.system.contacts import OPEN, SLIP, STICK, touching
from pwl.system.model import Model
from pwl.tolerances import SCALE_FLOOR, Tolerances

__all__ = ["Resolution", "resolve", "critical_sets"]

MAX_APEX_ENUMERATION = 8
MAX_APEX_FLIPS = 200
MAX_CARRY_ROUNDS = 4  # rattler-pushes-rattler rounds of _decide_local
MAX_ASSIGNMENTS = 300  # normal assignments tried per event at most (2^8 = 256 fit)
#: Beyond ``MAX_APEX_ENUMERATION`` apex contacts the search stops after this many
#: assignments in a row whose friction LCP itself has no solution that pivoting
#: or Lemke finds.  Each such try is a rank update and a Lemke run to a ray (at
#: 10^4 disks k = 860: about a second); in a 6400-disk cycle no event that was
#: solved needed more than 18 assignments, and the one that was not tried 232.
MAX_LCP_FAILURES = 32
#: The MILP stage (:func:`_decide_undecided`) decides at most this many assignments ...
MAX_MILP_ASSIGNMENTS = 4
#: ... whose friction LCP has at most this many variables.
MILP_MAX_K = 40
#: The event's mixed LCP (:func:`_decide_mixed`), one per event and reached only where the
#: search found no consistent set, is decided by the MILP up to this many variables ...
MIXED_MILP_MAX_K = 100
#: ... with this many branch-and-bound nodes at most: a 44-variable mixed LCP of 400 disks
#: (seed 1, A = 0.5 P0) is undecided at 1000 nodes (2.6 s) and solved within 20000 (3.4 s).
MIXED_MILP_NODES = 20000

#: The triggers of an event: ``(contact, kind)`` (:attr:`pwl.path.events.Event.triggers`).
Triggers = Sequence[tuple[int, str]]
#: The warm start of a consistency step (:func:`_try`): ``{"sliding": {(contact, branch), ...}}``.
Warm = dict[str, set[tuple[int, float]]]
#: An accepted assignment's ``(status, sgn, velocities or None)`` (:func:`_try`).
Found = tuple[np.ndarray, np.ndarray, np.ndarray | None]


@dataclass(frozen=True)
class Resolution:
    """Outcome of :func:`resolve`.

    Attributes
    ----------
    status, sgn : ndarray, shape (M,)
        New statuses and slip signs (copies; unchanged where not critical).
    solved : bool
    method : str
        LCP method that decided ("pivoting", "lemke", "enumeration", "trivial").
    pivots : int
        Single status flips made by the pivoting.
    critical : ndarray of int
        The critical contacts.
    reason : str
        Why no consistent set was found (empty when solved).
    assignments : int
        Open/closed assignments of the apex contacts tried (1 = the natural
        guess was consistent).
    apex : ndarray of int
        The apex contacts (Fn = 0 closed or gap = 0 open).
    flips : int
        Hamming distance of the accepted normal assignment from the natural
        guess (>= 2: only a joint change of several apex contacts was
        consistent), over the enumerated apex contacts.
    n_local : int
        Apex contacts on disks that stay rattlers whatever the assignment,
        decided each on its own and not enumerated (:func:`_local`).
    velocities : ndarray, shape (n_dof,), or None
        The accepted try's velocities of the effective structure (before the
        rattlers' carry), when they are those of the new statuses: the slip
        rates came from a fresh solve of the sliders' own system (principal
        pivoting or enumeration, every basic variable sliding) and the
        sliders are all the new statuses' (none on a rattler's contact, say).
        None otherwise.  H_e is left as that try had it.
    undecided : int
        For an unsolved step: the tried assignments whose friction LCP ended
        with neither a solution nor a proof that it has none (0: every tried
        assignment was decided inconsistent).
    certificate : str
        For an unsolved step, the proof that the event's mixed LCP
        (:mod:`pwl.path.mixed`) has no solution: ``"mixed-enumeration"``
        (every basis tried) or ``"mixed-milp"``
        (:func:`pwl.linalg.lcp.lcp_milp`); ``""`` where none was found.  It
        is also the step's ``method``, ``"none"`` without one.
    """

    status: np.ndarray
    sgn: np.ndarray
    solved: bool
    method: str
    pivots: int
    critical: np.ndarray
    reason: str = ""
    assignments: int = 0
    apex: np.ndarray | None = None
    flips: int = 0
    n_local: int = 0
    velocities: np.ndarray | None = None
    undecided: int = 0
    certificate: str = ""


def critical_sets(model: Model, f: Forces, status: np.ndarray, sgn: np.ndarray,
                  triggers: Triggers, tol: Tolerances) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Friction-critical contacts with their branch, and apex contacts.

    Returns
    -------
    fric : ndarray of int, branch : ndarray of float, apex : ndarray of int
    """
    crit = tol.critical * model.force_scale
    closed = status != OPEN
    kinds: dict[int, set[str]] = {}
    for a, kind in triggers:
        kinds.setdefault(a, set()).add(kind)
    trig_open = np.array([a for a, k in kinds.items() if "open" in k or "close" in k], dtype=int)
    apex = closed & (f.fn <= crit)
    apex |= ~closed & (model.kn * f.dn <= crit)
    apex[trig_open] = True
    fs_plus, fs_minus = model.mu * f.fn + f.ft, model.mu * f.fn - f.ft
    margin = np.minimum(fs_plus, fs_minus)
    near = ((margin <= crit) & (margin <= tol.cone * model.mu * f.fn)) | (status == SLIP)
    for a, k in kinds.items():
        near[a] |= bool(k & {"slip_plus", "slip_minus"})
    fric = np.flatnonzero(closed & model.frictional & near & ~apex)
    branch = np.where(status[fric] == SLIP, sgn[fric],
                      np.where(fs_plus[fric] <= fs_minus[fric], 1.0, -1.0))
    return fric, branch, np.flatnonzero(apex)


def _assignments(apex: np.ndarray, natural: np.ndarray) -> Iterator[np.ndarray]:
    """Closed/open assignments of the apex contacts, by Hamming distance."""
    n = apex.size
    reach = n if n <= MAX_APEX_ENUMERATION else 2
    for d in range(reach + 1):
        for flip in itertools.combinations(range(n), d):
            closed = natural.copy()
            closed[list(flip)] = ~closed[list(flip)]
            yield closed


def _search(apex: np.ndarray, natural: np.ndarray, feedback: dict[str, np.ndarray | None]) -> Iterator[np.ndarray]:
    """Normal assignments to try: all of them by Hamming distance from the
    natural guess (:func:`_assignments`) up to ``MAX_APEX_ENUMERATION`` apex
    contacts; beyond, flips of the inconsistent ones first (:func:`_flips`),
    then Hamming distance 2 at most.  :func:`resolve` stops after
    ``MAX_ASSIGNMENTS`` of them (many simultaneous apex contacts: each try is
    a rank update and a friction LCP), or after ``MAX_LCP_FAILURES`` tries in
    a row whose friction LCP failed, and then reports no consistent set.

    The flip phase is the active-set iteration of the normal statuses:
    ``feedback["bad"]`` (set by the caller after each try) marks the apex
    contacts whose rates contradict their assigned status; all of them are
    flipped, and after a repeated assignment one at a time (least index
    first), from the natural guess, for at most ``MAX_APEX_FLIPS`` tries.
    """
    if apex.size <= MAX_APEX_ENUMERATION:
        yield from _assignments(apex, natural)
        return
    yield from _flips(natural, feedback)
    yield from _assignments(apex, natural)


def _flips(natural: np.ndarray, feedback: dict[str, np.ndarray | None]) -> Iterator[np.ndarray]:
    closed, single = natural.copy(), False
    seen: set[bytes] = set()
    for _ in range(MAX_APEX_FLIPS):
        if closed.tobytes() in seen:
            if single:
                return
            single, seen = True, set()
        seen.add(closed.tobytes())
        feedback["bad"] = None
        yield closed
        bad = feedback.get("bad")
        if bad is None or not bad.any():
            return  # friction LCP failed or the assignment was consistent
        flip = np.flatnonzero(bad)[:1] if single else np.flatnonzero(bad)
        closed = closed.copy()
        closed[flip] = ~closed[flip]


def _variables(model: Model, fric: np.ndarray, branch: np.ndarray, apex: np.ndarray, apex_closed: np.ndarray,
               effective: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ap = apex[apex_closed & model.frictional[apex] & effective[apex]]
    a = np.concatenate([fric, ap, ap]).astype(int)
    s = np.concatenate([branch, np.ones(ap.size), -np.ones(ap.size)])
    return a, s


def _local(model: Model, status: np.ndarray, apex: np.ndarray) -> np.ndarray:
    """Apex contacts on disks that stay rattlers whatever the apex statuses (shape of apex).

    The wall-anchored core (:mod:`pwl.system.contacts`) only grows when contacts close, so a disk that
    is a rattler with every apex contact closed is one for every assignment:
    its contacts never enter H_e and their statuses change no rate.  Each is
    decided on its own (:func:`_decide_local`) instead of being enumerated.
    """
    closed = status != OPEN
    closed[apex] = True
    _, _, rattler = model.structure(closed)
    i, j = model.packing.contacts_i[apex], model.packing.contacts_j[apex]
    return touching(rattler, i, j)


def _decide_local(step: _Step, v: np.ndarray, vn: np.ndarray, apex_closed: np.ndarray, vscale: float) -> np.ndarray:
    """Statuses of the local apex contacts for the rates v (normal rates vn) of the others.

    A local contact is closed (it carries its rattler) iff its gap closes
    with the rattler held still; an open one that its carried rattler runs
    into closes too (a few rounds, for chains of rattlers).
    """
    model, rs, apex, local = step.model, step.rs, step.apex, step.local
    ac = apex_closed.copy()
    ac[local] = vn[apex[local]] <= vscale
    closed_after = step.status != OPEN
    for _ in range(MAX_CARRY_ROUNDS):
        closed_after[apex] = ac
        v_moved = rs.carry(v, closed_after & ~rs.effective)
        hit = local & ~ac & ((model.cnT @ v_moved)[apex] < -vscale)
        if not hit.any():
            break
        ac[hit] = True
    return ac


def _warm_start(warm: Warm | None, a: np.ndarray, s: np.ndarray) -> list[np.ndarray]:
    """The sliding set of the last solved friction LCP of this event, on the variables (a, s).

    ``warm`` (kept by :func:`resolve`, set by :func:`_try`) maps each sliding
    variable ``(contact, branch)`` of that solution; a variable it does not
    have starts out of the basis.  Empty when there is none yet.
    """
    if not warm:
        return []
    slid = warm["sliding"]
    return [np.array([(c, b) in slid for c, b in zip(a.tolist(), s.tolist())], dtype=bool)]


def _try(step: _Step, fric: np.ndarray, branch: np.ndarray, apex_closed: np.ndarray,
         warm: Warm | None, from_warm: bool = False) -> tuple[Found | None, LCPResult, np.ndarray | None]:
    """Solve the friction LCP for one normal assignment; None if inconsistent.

    ``fric``, ``branch``: the critical friction variables that stay in the
    problem.  ``step.local`` (shape of apex) marks the apex contacts decided
    here from the rates (:func:`_decide_local`); ``apex_closed`` holds a
    provisional value for them.  ``warm`` (a dict, or None) carries the sliding set of the last
    friction LCP of this event that had a solution: when pivoting from the
    current statuses, Lemke and enumeration all fail, principal pivoting
    starts again from it (:func:`_warm_start`; the assignments differ in a
    few apex contacts, so their solutions are close).  Without it, 6400
    disks, seed 1, at -0.0573 P0 had no consistent set: with every apex
    contact closed the friction LCP (k = 220) made the least-index pivoting
    cycle and Lemke end on a ray, though it has solutions; from the sliding
    set of the assignment with one apex contact open, one pivot reaches one.
    With ``from_warm``, pivoting starts from that set rather than from the
    current statuses: the assignment of a solved mixed LCP comes with the
    sliding set that solves it (:func:`_decide_mixed`), and the friction LCP
    of that assignment may have other solutions, found first from the
    statuses, whose normal rates contradict it.
    """
    model, rs, status, sgn, apex, local, tol = (step.model, step.rs, step.status, step.sgn, step.apex,
                                                 step.local, step.tol)
    direction = step.direction
    a, s = _variables(model, fric, branch, apex, apex_closed, rs.effective)
    q, M = rs.lcp_data(a, s, direction)
    start = (status[a] == SLIP) & (sgn[a] == s)
    if from_warm and warm:
        start = _warm_start(warm, a, s)[0]
    res = solve_lcp(q, M, start, tol=tol.rate, max_pivots=tol.max_pivots,
                    enumerate_max=tol.enumerate_max, restarts=_warm_start(warm, a, s),
                    milp=step.milp and a.size <= MILP_MAX_K)
    if not res.solved:
        return None, res, None
    slide = res.basis & (res.z > 0)
    if warm is not None:
        warm["sliding"] = set(zip(a[slide].tolist(), s[slide].tolist()))
    if np.unique(a[slide]).size < a[slide].size:
        return None, res, None  # both branches of one apex contact: degenerate, reject
    v = rs.velocities(a[slide], s[slide], res.z[slide], direction)
    vn_all = model.cnT @ v
    vscale = tol.rate * max(np.abs(vn_all).mean(), SCALE_FLOOR)
    if local.any():
        apex_closed = _decide_local(step, v, vn_all, apex_closed, vscale)
        rs.set_closed(apex[local], apex_closed[local])  # no change of H_e (see _local)
    # rattlers move with the contacts that carry them; a carried contact itself is
    # judged with its rattler held still (it needs a closing tendency)
    closed_after = status != OPEN
    closed_after[apex] = apex_closed
    carried = closed_after & ~rs.effective
    v_moved = rs.carry(v, carried) if carried.any() else v
    vn_moved = model.cnT @ v_moved if carried.any() else vn_all
    vn = np.where(carried[apex], vn_all[apex], vn_moved[apex])
    ok = np.where(apex_closed, vn <= vscale, vn >= -vscale)
    # a closed local contact is closed by _decide_local's rule: its gap closes with the
    # rattler held still, or the carried rattler runs into it (a pushed chain of rattlers
    # meeting a disk that moves away: held still, that contact would open)
    ok |= local & apex_closed
    ok |= _run_into(model, rs, v, carried, apex, ~ok & apex_closed & carried[apex], vscale)
    if not ok.all():
        return None, res, ~ok
    new_status, new_sgn = status.copy(), sgn.copy()
    new_status[np.concatenate([fric, apex[apex_closed]]).astype(int)] = STICK
    new_status[apex[~apex_closed]] = OPEN
    new_status[a[slide]] = SLIP
    new_sgn[a[slide]] = s[slide]
    fresh = (res.method in ("pivoting", "enumeration") and np.array_equal(slide, res.basis)
             and np.array_equal(np.flatnonzero(new_status == SLIP), np.sort(a[slide])))
    return (new_status, new_sgn, v if fresh else None), res, None


def _run_into(model: Model, rs: RateSolver, v: np.ndarray, carried: np.ndarray, apex: np.ndarray,
              pushed: np.ndarray, vscale: float) -> np.ndarray:
    """Which of the closed carried apex contacts ``pushed`` (shape of apex) the
    rattler, carried by the other carried contacts, runs into.

    The rule of :func:`_decide_local` for the apex contacts that are
    enumerated: a carried contact whose gap opens with its rattler held
    still is still consistent closed when the rattler, pushed by the others,
    closes it (a disk squeezed between a pusher and a neighbour that moves
    away more slowly).  Without it, a disk that loses its load onto two
    contacts whose chord leaves a friction cone (a rattler from then on,
    :mod:`pwl.system.contacts`) had no consistent assignment, and the solver logged
    an instability that released no energy (25 disks, seed 7, -0.153 P0).
    """
    out = np.zeros(apex.size, dtype=bool)
    if not pushed.any():
        return out
    others = carried.copy()
    others[apex[pushed]] = False
    v_push = rs.carry(v, others) if others.any() else v
    out[pushed] = (model.cnT @ v_push)[apex[pushed]] < -vscale
    return out


def resolve(model: Model, rs: RateSolver, f: Forces, status: np.ndarray, sgn: np.ndarray,
            triggers: Triggers, direction: float, tol: Tolerances) -> Resolution:
    """Make the statuses of all critical contacts consistent (see module doc).

    The assignments come from :func:`_search`.  One whose friction LCP
    failed before any friction LCP of the event had a solution had no warm
    start (:func:`_try`, :func:`_warm_start`).  When no assignment is
    consistent, the first ``MAX_LCP_FAILURES`` of those are tried once more,
    from the first sliding set the event solved (that of the solved
    assignment nearest the natural guess in the search order) before the
    event is declared unstable: a fallback, like the restarts themselves,
    so no event resolved without it changes.  Without it the natural guess,
    tried first, never had a warm start: 6400 disks, seed 1, at -0.0644 P0
    (event 1278), the all-closed assignment of 12 coupled apex contacts is
    consistent, but its friction LCP (k = 230) made the pivoting cycle and
    Lemke end on a ray; from the sliding set of the fourth assignment tried
    (one apex contact open, and inconsistent) one pivot solves it.  Every
    other assignment within Hamming distance 2 opens a contact that its
    rattler, carried by its other contacts, runs into, so the event, and
    each of the 20 relaxations after it, had no consistent set and the run
    stopped.

    ``rs`` is left factored for the accepted closed set (or the original one
    when no consistent set exists).
    """
    fric, branch, apex = critical_sets(model, f, status, sgn, triggers, tol)
    closed_now = status[apex] != OPEN
    step = _Step(model, rs, status, sgn, fric, branch, apex, _natural(apex, closed_now, triggers),
                 _local(model, status, apex), np.union1d(fric, apex), direction, tol)
    found, cold, first = _search_pass(step)
    if found is None and first is not None:
        found = _retry_cold(step, cold, first)
    if found is None:
        found = _decide_mixed(step)
    if found is None and step.undecided:
        found = _decide_undecided(step)
    if found is not None:
        return found
    rs.set_closed(apex, closed_now)
    cert = f"mixed-{step.mixed.certificate}" if step.mixed is not None and step.mixed.certificate else ""
    return Resolution(status.copy(), sgn.copy(), False, cert or "none", step.pivots, step.critical,
                      step.reason, step.tried, apex, 0, int(step.local.sum()), undecided=step.still_undecided(),
                      certificate=cert)


def _natural(apex: np.ndarray, closed_now: np.ndarray, triggers: Triggers) -> np.ndarray:
    """The natural guess of the apex contacts: as they are, but a trigger's open or close done."""
    natural = closed_now.copy()
    trig = dict(triggers)
    for k, a in enumerate(apex):
        natural[k] = {"open": False, "close": True}.get(trig.get(int(a), ""), bool(closed_now[k]))
    return natural


@dataclass
class _Step:
    """One consistency step's data (:func:`resolve`) and the tallies of its search.

    ``natural``, ``local`` have the shape of ``apex``; ``bad_of`` maps each
    tried assignment of the coupled apex contacts (its bytes) to the apex
    contacts its rates contradicted (or None).
    """

    model: Model
    rs: RateSolver
    status: np.ndarray
    sgn: np.ndarray
    fric: np.ndarray
    branch: np.ndarray
    apex: np.ndarray
    natural: np.ndarray
    local: np.ndarray
    critical: np.ndarray
    direction: float
    tol: Tolerances
    pivots: int = 0
    tried: int = 0
    failed_lcps: int = 0  # friction LCPs failed in a row
    reason: str = "no consistent normal assignment"
    bad_of: dict[bytes, np.ndarray | None] = field(default_factory=dict)
    #: decide friction LCPs that every pivoting method missed by the MILP (:func:`_decide_undecided`)
    milp: bool = False
    #: the assignments whose friction LCP no method decided (no solution found, no proof of none)
    undecided: list[np.ndarray] = field(default_factory=list)
    #: of those, the ones the MILP stage proved to have no solution
    proved: int = 0
    #: the mixed LCP's outcome (:func:`_decide_mixed`), once tried
    mixed: LCPResult | None = None

    def still_undecided(self) -> int:
        """The tried assignments whose friction LCP is neither solved nor proved unsolvable."""
        return len({c.tobytes() for c in self.undecided}) - self.proved

    def attempt(self, coupled: np.ndarray, warm: Warm,
                from_warm: bool = False) -> tuple[Resolution | None, LCPResult | None, np.ndarray | None]:
        """Try one assignment of the coupled apex contacts (``warm``: :func:`_try`).

        Returns (Resolution or None, LCPResult or None, bad): bad marks the
        coupled apex contacts whose rates contradict the assignment.
        """
        self.tried += 1
        apex_closed = self.natural.copy()
        apex_closed[~self.local] = coupled
        self.rs.set_closed(self.apex, apex_closed)
        found, res, why, bad = _try_assignment(self, apex_closed, warm, from_warm)
        bad = None if bad is None else bad[~self.local]
        self.bad_of[coupled.tobytes()] = bad
        self.pivots += res.pivots if res is not None else 0
        if res is not None:  # (None: rejected before the LCP, which counts neither way)
            self.failed_lcps = self.failed_lcps + 1 if not res.solved else 0
            if not res.solved and not res.certificate and not self.milp:
                self.undecided.append(coupled.copy())
        self.reason = why or self.reason
        if found is None:
            return None, res, bad
        assert res is not None  # an accepted assignment had its friction LCP solved (_try)
        method = res.method if (self.fric.size or self.apex.size) else "trivial"
        flips = int((coupled != self.natural[~self.local]).sum())
        return (Resolution(found[0], found[1], True, method, self.pivots, self.critical, "", self.tried,
                           self.apex, flips, int(self.local.sum()), found[2]), res, bad)


def _search_pass(step: _Step) -> tuple[Resolution | None, list[np.ndarray], set[tuple[int, float]] | None]:
    """The assignments of :func:`_search`, each tried once, warm-started from
    the last solved sliding set (:func:`_try`).

    Returns (Resolution or None, the assignments whose friction LCP failed
    with nothing to restart from, the event's first solved sliding set or None).
    """
    feedback: dict[str, np.ndarray | None] = {}
    warm: Warm = {}
    cold: list[np.ndarray] = []
    first: set[tuple[int, float]] | None = None
    coupled_apex, many = step.apex[~step.local], int((~step.local).sum()) > MAX_APEX_ENUMERATION
    for coupled in itertools.islice(_search(coupled_apex, step.natural[~step.local], feedback), MAX_ASSIGNMENTS):
        key = coupled.tobytes()
        if key in step.bad_of:  # tried already (and inconsistent)
            feedback["bad"] = step.bad_of[key]
            continue
        if many and step.failed_lcps >= MAX_LCP_FAILURES:
            step.reason = f"{step.reason}; the friction LCP failed for {step.failed_lcps} normal assignments in a row"
            break
        had_warm = bool(warm)
        found, res, feedback["bad"] = step.attempt(coupled, warm)
        if found is not None:
            return found, cold, first
        if res is not None and not res.solved and not had_warm:
            cold.append(coupled)  # its friction LCP failed with no sliding set to restart from
        if warm and not had_warm:
            first = set(warm["sliding"])  # the event's first solved sliding set
    return None, cold, first


def _decide_undecided(step: _Step) -> Resolution | None:
    """The assignments whose friction LCP pivoting, Lemke and enumeration left undecided, decided
    by the MILP (:func:`pwl.linalg.lcp.lcp_milp`): at most ``MAX_MILP_ASSIGNMENTS`` in the order
    tried, and only friction LCPs of at most ``MILP_MAX_K`` variables (a MILP of 36 variables takes
    up to a second; one of 58 from a 400-disk event did not finish in 10 s).

    A last resort, like the restarts: an event resolved without it does not
    change.  Least-index pivoting may cycle and Lemke end on a ray on these
    matrices (the two branches of an apex contact have diagonal entries at or
    below zero), though a solution exists; the MILP finds it or proves that
    the assignment has none.
    """
    step.milp = True
    reason = step.reason
    todo = list({c.tobytes(): c for c in step.undecided}.values())[:MAX_MILP_ASSIGNMENTS]
    proved = 0
    for coupled in todo:
        found, res, _ = step.attempt(coupled, {})
        if found is not None:
            return found
        proved += res is not None and bool(res.certificate)
    step.proved = proved
    step.reason = (f"{reason}; {len(todo)} undecided assignment(s) tried again with the MILP for friction "
                   f"LCPs of at most {MILP_MAX_K} variables ({proved} proved without solution): none is consistent")
    return None


def _decide_mixed(step: _Step) -> Resolution | None:
    """The event's status problem as one mixed LCP (:mod:`pwl.path.mixed`), its solution checked.

    Every apex contact is closed in ``H_e``; the releases and slips of the
    critical contacts are solved at once, and the normal assignment that
    solution gives is then tried as any other (:meth:`_Step.attempt`, warm
    started from its sliding set), so that the rattlers' carry and the
    local contacts are judged by the same rules.
    """
    model, rs = step.model, step.rs
    rs.set_closed(step.apex, True)
    ap = step.apex[rs.effective[step.apex]]
    keep = rs.effective[step.fric]
    try:
        lcp = mixed.build(model, rs, step.fric[keep], step.branch[keep], ap, step.direction)
    except np.linalg.LinAlgError:
        return None
    tol = step.tol
    c = lcp.contact
    start = np.where(lcp.kind == mixed.NORMAL, step.status[c] == OPEN,
                     (step.status[c] == SLIP) & (step.sgn[c] == lcp.kind))
    res = solve_lcp(lcp.q, lcp.M, start, tol=tol.rate, max_pivots=tol.max_pivots,
                    enumerate_max=tol.enumerate_max, milp=lcp.q.size <= MIXED_MILP_MAX_K,
                    milp_nodes=MIXED_MILP_NODES)
    step.mixed = res
    if not res.solved:
        return None
    contacts, opened, slip = mixed.statuses(lcp, res.z, tol.rate * max(float(np.abs(res.z).max()), SCALE_FLOOR))
    closed = {int(c): not o for c, o in zip(contacts.tolist(), opened.tolist())}
    coupled = np.array([closed.get(int(a), bool(n)) for a, n in zip(step.apex[~step.local].tolist(),
                                                                   step.natural[~step.local].tolist())], dtype=bool)
    sliding = {(int(c), float(b)) for c, b in zip(contacts.tolist(), slip.tolist()) if b != 0.0}
    found, _, _ = step.attempt(coupled, {"sliding": sliding}, from_warm=True)
    if found is not None:
        return replace(found, method=f"mixed-{found.method}")
    return None


def _retry_cold(step: _Step, cold: list[np.ndarray], first: set[tuple[int, float]]) -> Resolution | None:
    """The first ``MAX_LCP_FAILURES`` cold failures again, from the sliding
    set ``first`` (:func:`resolve` says why); a Resolution or None."""
    for coupled in cold[:MAX_LCP_FAILURES]:
        found, _, _ = step.attempt(coupled, {"sliding": first})
        if found is not None:
            return found
    return None


def _try_assignment(step: _Step, apex_closed: np.ndarray, warm: Warm,
                    from_warm: bool = False) -> tuple[Found | None, LCPResult | None, str, np.ndarray | None]:
    """One normal assignment: decouple dynamic rattlers, then the friction LCP (``warm``: :func:`_try`)."""
    rs = step.rs
    lost = (step.status != OPEN) & ~rs.effective
    lost[step.apex] = False
    if lost.any():
        return None, None, "a loaded contact would be decoupled from a new rattler", None
    keep = rs.effective[step.fric]
    try:
        found, res, bad = _try(step, step.fric[keep], step.branch[keep], apex_closed, warm, from_warm)
    except np.linalg.LinAlgError as exc:
        return None, None, f"singular stiffness for this assignment ({exc})", None
    return found, res, "" if found is not None else (res.reason or "inconsistent normal rates"), bad
