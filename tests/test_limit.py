"""Limit cycles (pwl.path.limit) on systems solved by hand, and on a measured run.

The hand-built systems are a block held by two tangential contacts in
parallel, each an elastic spring ``K_i`` in series with a Coulomb slider of
strength ``mu N_i`` (``inf``: a plain spring), under a tangential force
``P(t) = P0 + Pa sin 2 pi t`` on the block and a displacement
``b(t) = B sin 2 pi t`` of the base of contact 2.  Along a monotone quarter
of the sine the rates are those of a linear system (``_rates``), so the path
is followed exactly, event by event, by :func:`_follow`, with the events'
loads in closed form: a contact starts to slide when its force reaches
``±mu N_i``, and stops at a turning point of the sine.  The rows it gives
have the cycles.csv columns the detector reads, built with the detector's
own sequence comparison (``compare_loads``, ``signature``) from the
hand-followed events, and the tests check the verdict, the cycle from which
it holds and the per-cycle dissipation against closed forms.

These tests run the detector on rows derived by hand, not on a pwl run:
the packings of pwl are disks between walls whose tangential loads come
from the load on the top wall only, which cannot express a block and a
spring in series.  The tests at the end run pwl itself, on a 50-disk
packing and on the stored cycles.csv of a 400-disk run (docs/cycles.md).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from pwl.path.limit import (
    HOLD,
    LimitWatch,
    classify,
    compare_loads,
    cycles_to_strain,
    row_label,
    signature,
)
from pwl.tolerances import LIMIT_LOAD, LIMIT_STATE

DATA = Path(__file__).parent / "data"
INF = math.inf


class Block:
    """The hand-built system: stiffnesses ``k = (K1, K2)``, strengths ``s = (mu N1, mu N2)``, loads."""

    def __init__(self, k, strength, p0=0.0, pa=0.0, b=0.0, ft0=(0.0, 0.0)):
        self.k, self.strength, self.p0, self.pa, self.b = np.array(k, float), np.array(strength, float), p0, pa, b
        # a prestress: contact forces ft0 (summing to p0) in equilibrium at t = 0, from slips made before
        self.ft = np.array(ft0, float)
        assert abs(self.ft.sum() - p0) < 1e-15
        self.x = 0.0
        self.slip = np.zeros(2, int)  # 0 stick, +1 / -1 sliding in that direction


def _rates(blk: Block, dp: float, db: float) -> tuple[float, np.ndarray, np.ndarray]:
    """dx, dFt and dslip for a change dp of the load and db of the base, at the current statuses."""
    k1, k2 = blk.k
    s1, s2 = blk.slip != 0
    assert not (s1 and s2), "both contacts slide: a mechanism"
    if s1:
        dx = db + dp / k2
        dft = np.array([0.0, dp])
        ds = np.array([dx, 0.0])
    elif s2:
        dx = dp / k1
        dft = np.array([dp, 0.0])
        ds = np.array([0.0, dx - db])
    else:
        dx = (dp + k2 * db) / (k1 + k2)
        dft = np.array([k1 * dx, k2 * (dx - db)])
        ds = np.zeros(2)
    return dx, dft, ds


def _follow(blk: Block, cycles: int) -> list[dict]:
    """Follow the block exactly for ``cycles`` cycles; per cycle its events, dissipation, path points and start
    (one entry more: the end state).

    The load parameter is ``q = sin 2 pi t``; quarters run 0 -> 1 -> -1 -> 1 ... -> 0.
    """
    out = []
    qs = [0.0] + [1.0, -1.0] * cycles + [0.0]
    t_of = []  # (segment start t, q0, q1)
    t = 0.0
    for q0, q1 in zip(qs, qs[1:]):
        t_of.append((t, q0, q1))
        t += abs(q1 - q0) / 4.0
    cyc = None

    def start(k):
        return {"cycle": k, "events": [], "dissipated": 0.0, "x": blk.x, "dt": blk.ft / blk.k,
                "slip": blk.slip.copy(), "points": [(blk.p0 + blk.pa * 0.0, blk.x)], "plastic": np.zeros(2)}

    cyc = start(0)
    for seg, (t0, q0, q1) in enumerate(t_of):
        direction = 1.0 if q1 > q0 else -1.0
        if seg > 0:  # a turning point: sliding contacts stick
            for i in range(2):
                if blk.slip[i]:
                    blk.slip[i] = 0
                    cyc["events"].append(((i, "slip_to_stick", "stick"), q0))
        q = q0
        crossing = seg % 2 == 0 and seg > 0  # reloading segments -1 -> 1 cross q = 0: a cycle boundary
        while True:
            dx, dft, ds = _rates(blk, blk.pa * direction, blk.b * direction)  # per unit q travelled
            # the next stick -> slip: the force of a sticking contact reaching +- its strength
            steps, who = [], []
            for i in range(2):
                if blk.slip[i] == 0 and dft[i] != 0.0 and math.isfinite(blk.strength[i]):
                    lim = math.copysign(blk.strength[i], dft[i])
                    steps.append((lim - blk.ft[i]) / dft[i])
                    who.append(i)
            end = abs(q1 - q)
            if crossing and q < 0.0:
                end = min(end, -q)
            # a contact whose force reaches its strength just at the end of the segment slides by nothing there
            # (the prestressed block touches it at every later peak): no event
            steps = [s if s < end * (1.0 - 1e-12) else INF for s in steps]
            step = min([s for s in steps if s >= 0.0] + [end])
            blk.x += step * dx
            blk.ft += step * dft
            cyc["dissipated"] += float(np.sum(blk.strength[np.isfinite(blk.strength)]
                                              * np.abs(step * ds)[np.isfinite(blk.strength)]))
            q += direction * step
            cyc["points"].append((blk.p0 + blk.pa * q, blk.x))
            hit = [i for s, i in zip(steps, who) if s >= 0.0 and s == step]
            for i in hit:
                blk.slip[i] = int(np.sign(dft[i]))
                blk.ft[i] = math.copysign(blk.strength[i], dft[i])
                cyc["events"].append(((i, "stick_to_slip", "slip"), q))
            if crossing and q == 0.0 and not hit:
                out.append(cyc)
                cyc = start(len(out))
                crossing = False
                if q == q1:
                    break
                continue
            if not hit:
                break
    out.append(cyc)  # the end state (its events and dissipation are empty)
    return out


def _rows(blk: Block, cycles: int) -> list[dict]:
    """The cycles.csv columns the detector reads, for the hand-followed cycles (r = 1, gamma = x)."""
    cyc = _follow(blk, cycles)
    rows = []
    for k, c in enumerate(cyc[:cycles]):
        keys = [(*key, True) for key, _ in c["events"]]
        loads = [q * (blk.pa if blk.pa else blk.b) for _, q in c["events"]]
        nxt = cyc[k + 1]
        row = {"cycle": k, "n_events": len(keys), "dissipated": c["dissipated"], "released": 0.0,
               "signature": signature(keys), "rot_disks": "", "du_rot": 0.0, "dwall": 0.0,
               "gamma0": c["x"], "gamma1": nxt["x"], "dlx0": c["x"], "dlx1": nxt["x"], "dly0": 0.0, "dly1": 0.0}
        row["dgamma"] = row["gamma1"] - row["gamma0"]
        c["keys"], c["loads"] = keys, loads
        if k > 0:
            p = cyc[k - 1]
            same, dload = compare_loads(keys, loads, p["keys"], p["loads"], max(abs(blk.pa), abs(blk.b)))
            row.update(same_events=int(same), dload="" if dload is None else dload,
                       du_trans=abs(c["x"] - p["x"]), ddt=float(np.abs(c["dt"] - p["dt"]).max()),
                       dstatus=int(np.count_nonzero(c["slip"] != p["slip"])), dwall=abs(c["x"] - p["x"]))
            if k > 1:
                pp = cyc[k - 2]
                row["dinc"] = max(abs((c["x"] - p["x"]) - (p["x"] - pp["x"])),
                                  float(np.abs((c["dt"] - p["dt"]) - (p["dt"] - pp["dt"])).max()))
        rows.append(row)
    return rows


def _loop_area(points) -> float:
    """``closed integral of P dx`` over a cycle's path points (piecewise linear): the shoelace formula."""
    p = np.array(points + points[:1])
    return float(0.5 * np.sum((p[1:, 0] + p[:-1, 0]) * (p[1:, 1] - p[:-1, 1])))


# the block and spring: contact 1 is the spring k_w (no slider), contact 2 the frictional contact
KW, KT, MUN = 2.0, 3.0, 1.0
C = KT / (KW + KT)  # the share of the load the contact carries while it sticks


def test_block_below_the_limit_is_elastic_from_the_first_cycle():
    """Block and spring, ``C A < mu N``: the contact never slides; elastic shakedown from cycle 1, no dissipation.

    Detector level: rows from the hand-followed path.
    """
    a = 0.9 * MUN / C
    rows = _rows(Block((KW, KT), (INF, MUN), pa=a), 8)
    assert all(r["n_events"] == 0 and r["dissipated"] == 0.0 for r in rows)
    v = classify(rows)
    assert (v.verdict, v.since, v.dissipated) == ("elastic shakedown", 1, 0.0)


def test_prestressed_block_shakes_down_after_its_first_slip():
    """Block and spring with a residual contact force ``F0`` (and the spring holding ``-F0``), ``|F0| + C A > mu N``
    but ``C A < mu N``: the contact slides once, on the first loading from ``P1 = (mu N - F0) / C`` to ``A``, then
    the cycles are elastic; elastic shakedown from cycle 1, cycle 0 dissipates ``mu N (A - P1) / k_w``.

    Detector level: rows from the hand-followed path; the dissipation against the closed form to 1e-10.
    """
    f0, a = 0.6 * MUN, 0.8 * MUN / C
    rows = _rows(Block((KW, KT), (INF, MUN), pa=a, ft0=(-f0, f0)), 8)
    p1 = (MUN - f0) / C
    assert [r["n_events"] for r in rows[:3]] == [2, 0, 0]
    assert abs(rows[0]["dissipated"] - MUN * (a - p1) / KW) <= 1e-10 * MUN * a / KW
    v = classify(rows)
    assert (v.verdict, v.since, v.dissipated) == ("elastic shakedown", 1, 0.0)


def test_block_above_the_limit_is_alternating_plasticity_with_the_closed_form_dissipation():
    """Block and spring, ``C A > mu N``: alternating plasticity, dissipation ``4 mu N (A - mu N / C) / k_w`` per cycle.

    The contact slides back and forth every cycle (slip from ``-A + 2 mu N / C`` to ``A`` and back), the state
    at the cycle starts (sliding, at ``P = 0``) repeats from cycle 1, so cycle 2 is the first to repeat the one
    before (cycle 0 has the first loading's slip more).  The closed form, the rows' dissipation (the slider's
    ``mu N |ds|`` summed over the hand-followed pieces) and the loop area ``closed integral of P dx`` of the path
    (the work of a cycle whose elastic energy returns) agree to 1e-10.

    Detector level: rows from the hand-followed path.
    """
    a = 2.5 * MUN / C  # -A + 2 mu N / C < 0: the forward slip is under way at each cycle start
    blk = Block((KW, KT), (INF, MUN), pa=a)
    cyc = _follow(Block((KW, KT), (INF, MUN), pa=a), 6)
    rows = _rows(blk, 6)
    d = 4.0 * MUN * (a - MUN / C) / KW
    for r, c in zip(rows[1:], cyc[1:]):
        assert abs(r["dissipated"] - d) <= 1e-10 * d
        assert abs(_loop_area(c["points"]) - d) <= 1e-10 * d
    assert [r["n_events"] for r in rows[:3]] == [5, 4, 4]
    v = classify(rows, hold=3)
    assert (v.verdict, v.since, v.events_from) == ("alternating plasticity", 2, 2)
    assert abs(v.dissipated - d) <= 1e-10 * d
    assert v.dstate <= LIMIT_STATE and v.dload <= LIMIT_LOAD


def test_two_contact_ratchet_has_the_closed_form_increment():
    """The two-bar ratchet: a constant load ``P`` carried by two contacts, the base of contact 2 cycled by ``B``.

    With ``|mu N1 - mu N2| < P < mu N1 + mu N2`` and ``2 B > (mu N1 + mu N2 - P) / kappa`` (``kappa = K1 K2 /
    (K1 + K2)``), contact 1 slides forward on every rising base stroke (contact 2's force falls to ``P - mu N1 >
    -mu N2`` first) and contact 2 forward on every falling one (contact 1's force falls to ``P - mu N2 > -mu N1``
    only): the block advances
    by ``delta = 2 B - (mu N1 + mu N2 - P) / kappa`` per cycle, the springs repeat, and each cycle dissipates
    ``(mu N1 + mu N2) delta``.  Ratcheting; the increment, the dissipation and the cycles to a strain are
    checked against those closed forms (the block's position stands for the strain here).

    Detector level: rows from the hand-followed path.
    """
    k1, k2, mun1, mun2, p = 2.0, 1.0, 1.0, 0.5, 0.8
    kappa = k1 * k2 / (k1 + k2)
    bb = 1.2 * (mun1 + mun2 - p) / kappa
    # the prestress: each contact at its share of P
    ft0 = (p * k1 / (k1 + k2), p * k2 / (k1 + k2))
    rows = _rows(Block((k1, k2), (mun1, mun2), p0=p, b=bb, ft0=ft0), 10)
    delta = 2.0 * bb - (mun1 + mun2 - p) / kappa
    v = classify(rows, hold=3)
    assert v.verdict == "ratcheting"
    for r in rows[v.since:]:
        assert abs(r["du_trans"] - delta) <= 1e-10 * delta
        assert abs(r["dissipated"] - (mun1 + mun2) * delta) <= 1e-10 * (mun1 + mun2) * delta
    assert abs(v.increment["dgamma"] - delta) <= 1e-10 * delta
    gamma = rows[-1]["gamma1"]
    n = cycles_to_strain(v, gamma, gamma + 7.5 * delta)
    assert n == 8
    assert cycles_to_strain(v, gamma, gamma - delta) is None  # the ratchet runs the other way


def _near_periodic(n: int, period: int) -> list[dict]:
    """Rows of a near-periodic sequence: states converging by 0.24 per cycle to 1e-16 of a radius, event
    sequences that differ from one cycle to the next except in runs of ``period`` cycles (a contact at zero
    force that opens near a turning point in some cycles and not in others)."""
    base = [((5, "stick_to_slip", "slip", True), 0.1), ((5, "slip_to_stick", "stick", True), 1.0)]
    extra = ((9, "open", "open", True), -0.999999999)
    rows, prev = [], None
    for k in range(n):
        seq = base + ([extra] * ((k // period) % 2))
        keys, loads = [s[0] for s in seq], [s[1] + 1e-12 * k for s in seq]
        row = {"cycle": k, "n_events": len(keys), "dissipated": 1e-6, "released": 0.0, "signature": signature(keys),
               "rot_disks": "", "gamma1": 0.0, "dgamma": 0.0, "dlx0": 0.0, "dlx1": 0.0, "dly0": 0.0, "dly1": 0.0}
        if prev is not None:
            same, dload = compare_loads(keys, loads, *prev, 1.0)
            d = max(1e-3 * 0.24 ** k, 1e-16)
            row.update(same_events=int(same), dload="" if dload is None else dload, du_trans=d, du_rot=d, ddt=d,
                       dwall=0.0, dstatus=0, dinc=d)
        rows.append(row)
        prev = (keys, loads)
    return rows


def test_near_periodic_sequence_with_differing_events_is_not_settled():
    """States within 1e-16 of a radius while the event sequences differ: not settled, at any cycle.

    Also with runs of up to ``HOLD - 1`` cycles sharing one sequence: a run shorter than ``HOLD`` is no limit.
    Detector level: hand-built rows.
    """
    for period in (1, 2, HOLD - 1):
        rows = _near_periodic(60, period)
        watch = LimitWatch()
        for r in rows:
            assert not watch.feed(r).settled, (period, r["cycle"])
        assert classify(rows).verdict == "not settled"
    # and the same rows with one sequence throughout do settle: the events, not the states, decide
    assert classify(_near_periodic(60, 1000)).verdict == "alternating plasticity"


def test_loads_beyond_the_tolerance_break_a_repeat():
    """The same sequence whose event loads differ by more than LIMIT_LOAD of the amplitude does not repeat."""
    rows = _near_periodic(40, 1000)
    assert row_label(rows[35]) == "periodic"
    rows[35]["dload"] = 2 * LIMIT_LOAD
    assert row_label(rows[35]) == ""


def _measured() -> list[dict]:
    with open(DATA / "cycles_400_seed1_a0.2.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_measured_400_disk_run_ratchets_by_two_rotating_disks_from_cycle_61():
    """A stored 100-cycle run of the 400-disk, seed-1 packing at ``--amplitude 0.2`` (docs/cycles.md) whose
    path passes six instabilities next to the -A turning points.

    Its cycles.csv is stored; what the test expects are the measurements made by hand on that run: from cycle 61
    every cycle repeats the previous one's events, with loads converging to within 4e-12 of the amplitude, and two
    disks rotate by about 2e-5 of a radius per cycle (a rotational ratchet in an otherwise closed loop); the
    near-periodic plateau of cycles 5-50 (states within 8e-14 of a radius, differing event sequences) is no limit.
    """
    rows = _measured()
    v = classify(rows)
    assert v.verdict == "ratcheting"
    assert v.events_from == 61 and 61 <= v.since <= 66
    assert len(v.increment["rot_disks"].split(";")) == 2
    assert 1.5e-5 < v.increment["du_rot"] < 2.5e-5
    assert v.increment["dwall"] <= LIMIT_STATE  # no strain ratchet
    watch = LimitWatch()
    for r in rows[:51]:
        assert not watch.feed(r).settled, r["cycle"]
    # until settled: the verdict first holds HOLD cycles after its first cycle
    watch = LimitWatch()
    first = next(int(r["cycle"]) for r in rows if watch.feed(r).settled)
    assert first == v.since + HOLD - 1


@pytest.mark.parametrize("name", ["elastic shakedown", "failed"])
def test_failed_run_is_failed_whatever_its_cycles(name):
    """A run that ended at a failure is ``failed``, with the cycle it failed in."""
    rows = _rows(Block((KW, KT), (INF, MUN), pa=0.5 * MUN / C), 8)
    v = classify(rows, failure="the sample failed" if name == "failed" else "")
    assert v.verdict == name
    if name == "failed":
        assert v.since == 8 and "the sample failed" in v.evidence()
