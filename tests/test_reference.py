"""The event-driven path against the small-step incremental reference (issue 6).

What is checked, and why this form
----------------------------------
The reference (:mod:`pwl.validation.reference`) is backward Euler with a Coulomb return
mapping.  On a piecewise-linear exact path it is *exact at its grid points*
for every step that contains no status change, and also for steps that
contain only stick->slip changes, openings, or reversals on a grid point
(the exact end state satisfies the same finite equations).  For the packing
used here (25 disks, seed 1, 0 -> 0.2 P0 -> 0: three stick->slip crossings
and a reversal) we measured a grid-point gamma error of ~1e-16 (gamma ~ 1e-3)
at 50, 100 and 200 steps per segment: no O(step) term at all.  So, as the
issue allows, the O(step) check is made on the reference's *linear
interpolant* between its grid points:

* at the event loads of the event-driven run (inside reference steps) the
  interpolation error is bounded by ``(s_max - s_min) * h / 4`` (``s`` the
  piece slopes dgamma/ddsig) -- the sharp bound for a kink in a step of
  length h -- at all three step sizes, and it is non-zero;
* at the midpoints of steps that contain no event the interpolant is exact
  (relative 1e-9): the error is concentrated in the event steps.

A slip->stick change inside a step charges the tangential spring with the
motion before the change, an error proportional to the step that persists
in Dt: on 25-disk seed 7 (contact 42 sticks as contact 0 slides, at
0.02003 P0 on unloading) the grid error is 1.9e-4, 9.5e-5, 4.7e-5 of the
gamma scale at 50/100/200 steps, first order.  A closure is exact at the
grid points (the pre-closure motion is taken off the spring).

Seeds 1-20 of 25 disks (0 -> 0.2 P0 -> 0), measured: every reference run
settles, the sliding counts match at every grid point off the event steps,
and the grid error is below 1e-8 of the gamma scale except seeds 7 and 11
(slip->stick inside steps; seed 11: 1.9e-3, 6e-4, 6e-4, below h / P0 of the
scale).  Seed 7 needs the joint flip (contact 0 slides as contact 42
sticks); seeds 2 and 10 the most-sticking choice (a wedged disk locks as a
strut, as in the event solver); seed 9 a contact whose slip sign flips back
and forth to be tried stuck.  Full cycles: see the known limits in the
docstring of :mod:`pwl.validation.reference` (17 of the 20 agree; seed 7 settles only
with the enumeration of its critical contacts, and its gamma agrees, but
its sliding counts differ on zero-force disks, like seed 6; on seeds 6, 7
and 13 the paths agree up to the first branch point, where such a disk
loses its load and the quasi-static path stops being unique; on 6 and 13
they part after it, on 7 no longer:
``test_reference_full_cycle_up_to_the_branch_point``).
"""
import numpy as np
import pytest

from pwl.path.runner import run
from pwl.system.protocol import turning_points
from pwl.validation.branch import first_branch, judged_grid
from pwl.validation.reference import counts_compared, incremental_path, protocol_loads

from _packings import prepared

STEPS = (50, 100, 200)


def _event_gamma(pieces, segment, x):
    """gamma and n_sliding of the event-driven path at load x on segment."""
    for q in pieces:
        if q["segment"] != segment:
            continue
        lo, hi = sorted((q["dsig0"], q["dsig1"]))
        if hi > lo and lo - 1e-15 * abs(hi) <= x <= hi + 1e-15 * abs(hi):
            g = q["gamma0"] + (q["gamma1"] - q["gamma0"]) * (x - q["dsig0"]) / (q["dsig1"] - q["dsig0"])
            return g, q["n_sliding"], q["ms"]
    raise AssertionError(f"load {x} not inside any piece of segment {segment}")


def _event_segment(protocol, e):
    """Segment of an event row (t = segment + fraction for a points protocol)."""
    n = protocol.n_segments
    return min(int(np.floor(e["t"] + 1e-12)), n - 1) if e["t"] < n else n - 1


@pytest.fixture(scope="module")
def case():
    packing = prepared(25, seed=1)
    protocol = turning_points([0.0, 0.2 * packing.pressure, 0.0])
    return packing, protocol, run(packing, protocol)


def _compare(packing, protocol, result, n):
    loads, seg = protocol_loads(protocol, n)
    ref = incremental_path(packing, loads)
    g_ref = np.array([s.gamma for s in ref])
    scale = max(abs(q["gamma1"]) for q in result.pieces)
    g_ev = np.array([_event_gamma(result.pieces, max(s, 0), x)[0] for s, x in zip(seg, loads)])
    err = np.abs(g_ref - g_ev)
    grid_err = float(np.max(err))
    ev_loads = np.array([e["dsig"] for e in result.events])
    tol = 1e-12 * packing.pressure
    out = {"loads": loads, "seg": seg, "ref": ref, "err": err, "grid_err": grid_err, "scale": scale,
           "h": float(np.max(np.abs(np.diff(protocol.points)))) / n}  # the longest step
    # interpolant of the reference at the event loads (inside their steps)
    kink_err = []
    for e in result.events:
        s = _event_segment(protocol, e)
        idx = np.flatnonzero(seg == s)
        for k in idx:
            a, b = loads[k - 1], loads[k]
            if min(a, b) - tol <= e["dsig"] <= max(a, b) + tol:
                gi = g_ref[k - 1] + (g_ref[k] - g_ref[k - 1]) * (e["dsig"] - a) / (b - a)
                kink_err.append(abs(gi - e["gamma"]))
                break
    out["kink_err"] = float(max(kink_err))
    # midpoints of steps without an event, and the sliding counts there
    compared = counts_compared(loads, ev_loads, tol)
    mid_err, mismatches, mismatch_idx, checked = 0.0, [], [], 0
    for k in range(1, loads.size):
        a, b = loads[k - 1], loads[k]
        if np.any((ev_loads >= min(a, b) - tol) & (ev_loads <= max(a, b) + tol)):
            continue
        m = 0.5 * (a + b)
        ge, _, _ = _event_gamma(result.pieces, seg[k], m)
        mid_err = max(mid_err, abs(0.5 * (g_ref[k - 1] + g_ref[k]) - ge))
        # sliding counts: away from events, also not in the steps next to one
        if not compared[k]:
            continue
        _, n_sl, ms = _event_gamma(result.pieces, seg[k], b)
        checked += 1
        if ref[k].n_sliding != n_sl or abs(ref[k].ms - ms) > 1e-12:
            mismatches.append((float(b), ref[k].n_sliding, n_sl))
            mismatch_idx.append(k)
    out.update(mid_err=mid_err, mismatches=mismatches, mismatch_idx=mismatch_idx, checked=checked)
    return out


@pytest.fixture(scope="module")
def comparisons(case):
    packing, protocol, result = case
    return [_compare(packing, protocol, result, n) for n in STEPS]


def test_reference_converges_and_reports(case, comparisons):
    _, _, result = case
    for c in comparisons:
        assert all(s.residual < 1e-10 for s in c["ref"])
        assert c["ref"][0].load == 0.0 and c["ref"][-1].load == 0.0
    # the path has sliding in it, so the comparison is not trivial
    assert max(q["n_sliding"] for q in result.pieces) >= 1
    assert max(s.n_sliding for s in comparisons[0]["ref"]) >= 1


def test_gamma_agrees_with_error_of_order_step(case, comparisons):
    _, _, result = case
    slopes = [(q["gamma1"] - q["gamma0"]) / (q["dsig1"] - q["dsig0"])
              for q in result.pieces if q["dsig1"] != q["dsig0"]]
    spread = max(slopes) - min(slopes)
    for c in comparisons:
        # exact at the grid points (see the module docstring)
        assert c["grid_err"] <= 1e-9 * c["scale"], c["grid_err"]
        # O(h) at the kinks, with the sharp constant of a kink
        assert c["kink_err"] <= spread * c["h"] / 4 * (1 + 1e-6) + 1e-12 * c["scale"]
        assert c["kink_err"] > 1e-9 * c["scale"]
        # and nowhere else: concentrated in the steps that contain an event
        assert c["mid_err"] <= 1e-9 * c["scale"], c["mid_err"]
    errs = np.array([c["kink_err"] for c in comparisons])
    hs = np.array([c["h"] for c in comparisons])
    # the kink error is not monotone in h (it depends on where the event falls
    # in its step); the envelope is: max error / h stays bounded
    assert np.all(errs / hs <= spread / 4 * (1 + 1e-6))


def test_sliding_count_matches_away_from_events(comparisons):
    for c in comparisons:
        # most grid points are checked: all but the steps at and next to the events
        assert c["checked"] > 0.7 * (c["loads"].size - 1)
        assert not c["mismatches"], c["mismatches"][:5]


def test_counts_compared_skips_the_event_steps_and_their_neighbours():
    loads = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 5.0, 4.0])
    # event inside step 3 (2 -> 3): steps 2, 3, 4 skipped; event on the grid
    # point 6 (end of step 6, start of 7): steps 5 to 8 skipped (8 ends one step away)
    got = counts_compared(loads, [2.5, 6.0], 1e-12)
    assert got.tolist() == [False, True, False, False, False, False, False, False, False]
    assert counts_compared(loads, [], 1e-12).tolist() == [False] + [True] * 8


def test_fixed_step_errors_clearly(case):
    from pwl.errors import SolverError
    from pwl.system.model import build_model
    from pwl.validation.reference import incremental_step
    packing = case[0]
    m = build_model(packing)
    status = np.where(m.dn0 < 0, 1, 0).astype(np.int8)
    with pytest.raises(SolverError, match="did not settle"):
        # one iteration cannot settle a step that changes statuses
        incremental_step(m, np.zeros(m.dofs.n_dof), m.dt0.copy(), status, np.ones(m.n_contacts),
                         0.2 * packing.pressure, max_iter=1)
    with pytest.raises(SolverError, match="did not settle"):
        incremental_path(m, [0.0, 0.2 * packing.pressure], max_iter=1, max_bisect=0)
    with pytest.raises(ValueError, match="loads"):
        incremental_path(m, [0.1, 0.2])


def test_wedged_disk_takes_the_most_sticking_branch(monkeypatch):
    """25 disks, seed 10: a disk wedged at zero force between disks 0 and 17.

    On loading it is squeezed (its contacts slide at zero force); on
    unloading it can either come loose or lock as a strut.  Both are
    solutions of the reference's finite steps.  The event solver's LCP locks
    it (hysteresis with no sliding on unloading); the reference's
    most-sticking rule does the same, and then the two agree at every grid
    point to the tether's residual.  With only the first fixed point of each
    step the reference takes the other branch, 16 % off in gamma: the check
    can fail, and the choice is what decides it.
    """
    import pwl.validation.reference as ref_mod
    packing = prepared(25, seed=10)
    protocol = turning_points([0.0, 0.2 * packing.pressure, 0.0])
    result = run(packing, protocol)
    c = _compare(packing, protocol, result, 50)
    assert c["grid_err"] <= 1e-8 * c["scale"], c["grid_err"]
    assert not c["mismatches"], c["mismatches"][:5]
    # the end state is not the start: a locked strut keeps gamma > 0 at dsig = 0
    assert result.pieces[-1]["gamma1"] > 0.1 * c["scale"]
    monkeypatch.setattr(ref_mod, "_sticking_starts", lambda *a: [])
    loose = _compare(packing, protocol, result, 50)
    assert loose["grid_err"] > 1e-2 * loose["scale"]


def test_slip_to_stick_inside_a_step_is_first_order():
    """25 disks, seed 7: the grid error of a slip->stick change inside a step halves with the step."""
    packing = prepared(25, seed=7)
    protocol = turning_points([0.0, 0.2 * packing.pressure, 0.0])
    result = run(packing, protocol)
    assert any(e["kind"] == "slip_to_stick" and e["cause"] != "reversal" for e in result.events)
    cs = [_compare(packing, protocol, result, n) for n in STEPS]
    errs = np.array([c["grid_err"] / c["scale"] for c in cs])
    assert errs[0] > 1e-6  # a real O(h) error, not round-off
    order = np.log2(errs[:-1] / errs[1:])  # STEPS double
    assert np.all((order > 0.8) & (order < 1.2)), (errs, order)
    for c in cs:
        assert not c["mismatches"], c["mismatches"][:5]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 4, 5, 8, 9, 11])
def test_reference_other_packings(seed):
    """Packings with openings, closures, wedged disks: counts match, and the grid error is first order.

    The bound is C h with C = gamma scale / P0 (the O(h) of a slip->stick
    change inside a step; seed 11 at 50 steps: 1.9e-3 of the scale against
    4e-3); the other seeds are exact at the grid points to 1e-8.
    """
    packing = prepared(25, seed=seed)
    protocol = turning_points([0.0, 0.2 * packing.pressure, 0.0])
    result = run(packing, protocol)
    cs = [_compare(packing, protocol, result, n) for n in STEPS]
    for c in cs:
        assert c["grid_err"] <= c["h"] / packing.pressure * c["scale"]
        assert not c["mismatches"], c["mismatches"][:5]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 11, 19])
def test_reference_full_cycle(seed):
    """A full cycle (0, A, -A, 0): seed 3 a rattler whose pusher recedes (its
    contact must open, not drag it back); seed 11 a swap of two contacts far
    apart (10 sticks as 44 slides); seed 19 a contact whose slip sign alone
    flips, tried stuck."""
    from pwl.system.protocol import sine
    packing = prepared(25, seed=seed)
    protocol = sine(0.2 * packing.pressure, 1)
    result = run(packing, protocol)
    for n in STEPS:
        c = _compare(packing, protocol, result, n)
        assert c["grid_err"] <= c["h"] / packing.pressure * c["scale"], (n, c["grid_err"])
        assert not c["mismatches"], c["mismatches"][:5]


def _agree_before_the_branch(packing, protocol, c, branch):
    """The O(h) bound and the sliding counts on the grid loads before the branch
    point; returns whether the paths part after it (bound or counts)."""
    judged = judged_grid(c["loads"], c["seg"], protocol.points, branch, 1e-12 * packing.pressure)
    bound = c["h"] / packing.pressure * c["scale"]
    assert judged.sum() > c["loads"].size // 2
    assert c["err"][judged].max() <= bound, (c["h"], c["err"][judged].max())
    assert not [m for m, k in zip(c["mismatches"], c["mismatch_idx"]) if judged[k]]
    return c["grid_err"] > bound or bool(c["mismatches"])


@pytest.mark.slow
@pytest.mark.parametrize("seed, disk, load, parts", [(6, 11, -0.191, True), (13, 1, -0.112, True)])
def test_reference_full_cycle_up_to_the_branch_point(seed, disk, load, parts):
    """Seeds 6 and 13: a disk loses its load, and the path may branch there
    (known limits in the docstring of pwl.validation.reference, where the disk and the
    load were found).  The path agrees up to that branch point at every step
    size.  On seed 6 the two solvers keep different contacts of the disk shut
    and part after it (in gamma): the restriction to the unique part is
    needed; where they part, the reference's path is a solution too: every
    step is in equilibrium with the contact laws (its residual, below
    1e-10).  On seed 13 they parted by one sliding count until a disk held by
    two contacts of which one is frictionless (a wall) counted as a rattler,
    then took the same branch at every step size; since a disk on two
    frictional contacts whose chord leaves a friction cone counts as a
    rattler too (pwl.system.contacts), they part again after it, in Ms: the event
    solver carries disk 1 on both its contacts (contact 4, to disk 3, shut at
    zero force) where the reference's tether opens contact 4, one closed
    contact fewer (-0.152 to -0.168 P0 at 50 steps)."""
    from pwl.system.protocol import sine
    packing = prepared(25, seed=seed)
    protocol = sine(0.2 * packing.pressure, 1)
    result = run(packing, protocol)
    branch = first_branch(packing, protocol)
    assert branch.disks == (disk,) and abs(branch.load / packing.pressure - load) < 5e-4
    parted = []
    for n in STEPS:
        c = _compare(packing, protocol, result, n)
        assert all(s.residual < 1e-10 for s in c["ref"])
        parted.append(_agree_before_the_branch(packing, protocol, c, branch))
    assert any(parted) == parts


@pytest.mark.slow
def test_reference_full_cycle_settles_where_four_contacts_change_at_once(monkeypatch):
    """25 disks, seed 7, full cycle: at -0.19651 P0 four contacts change at once
    (34 sticks as 46 slides; 22 and 45, at zero force on disk 21, swap too).
    From the start statuses the full updates put the structure near a
    mechanism and change most contacts at every iterate, so no status set
    repeats; the step's critical contacts are enumerated instead
    (:func:`pwl.validation.reference._enumerate`).  Without it the path cannot follow;
    with it gamma is within the O(h) bound at every step size (measured
    2.7e-3, 3.7e-4, 3.4e-4 of the scale at 50/100/200 steps).  The sliding
    counts agree up to the branch point, where disk 21 loses its load
    (-0.153 P0).  They differed after it on the zero-force disks 11 and 21
    (known limits in the docstring of :mod:`pwl.validation.reference`) until a disk on
    two frictional contacts whose chord leaves a friction cone counted as a
    rattler (pwl.system.contacts): disk 21 is one after the branch point, and the
    two paths now agree after it too, at every step size.
    """
    import pwl.validation.reference as ref_mod
    from pwl.errors import SolverError
    from pwl.system.protocol import sine
    packing = prepared(25, seed=7)
    protocol = sine(0.2 * packing.pressure, 1)
    result = run(packing, protocol)
    branch = first_branch(packing, protocol)  # disk 21 at -0.153 P0, before the four changes
    assert 21 in branch.disks
    parted = []
    for n in STEPS:
        c = _compare(packing, protocol, result, n)
        assert c["grid_err"] <= c["h"] / packing.pressure * c["scale"], (n, c["grid_err"])
        parted.append(_agree_before_the_branch(packing, protocol, c, branch))
    assert not any(parted)

    def no_enumeration(*args):
        raise SolverError("enumeration disabled")
    monkeypatch.setattr(ref_mod, "_enumerate", no_enumeration)
    with pytest.raises(SolverError, match="did not settle.*enumeration disabled"):
        incremental_path(packing, protocol_loads(protocol, 50)[0])
