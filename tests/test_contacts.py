"""Contact identities and rattler detection on hand-made contact graphs.

:func:`pwl.system.contacts.find_rattlers` is given the ``i``/``j``/``loaded``
arrays directly (no geometry), so each test states its graph explicitly.
"""
from enum import IntEnum

import numpy as np
import pytest

from pwl.system.contacts import WALL_NAMES, Status, Wall, find_rattlers, find_rattlers_fast, wall_code

L, R, B, T = int(Wall.LEFT), int(Wall.RIGHT), int(Wall.BOTTOM), int(Wall.TOP)


def rattlers(n, contacts, loaded=None, frictional=None):
    """``find_rattlers`` on a list of (i, j) pairs; returns the rattler indices
    (and checks that ``find_rattlers_fast`` finds the same)."""
    i = np.array([c[0] for c in contacts], dtype=np.int64)
    j = np.array([c[1] for c in contacts], dtype=np.int64)
    if loaded is None:
        loaded = np.ones(len(contacts), dtype=bool)
    flags = find_rattlers(n, i, j, np.asarray(loaded, dtype=bool), frictional)
    assert flags.dtype == bool and flags.shape == (n,)
    fast = find_rattlers_fast(n, i, j, np.asarray(loaded, dtype=bool), frictional)
    np.testing.assert_array_equal(fast, flags)
    return set(np.flatnonzero(flags).tolist())


def test_disk_with_one_contact_is_a_rattler():
    # disk 0 is wedged in the bottom-left corner; disk 1 only touches disk 0
    assert rattlers(2, [(0, L), (0, B), (0, 1)]) == {1}


def test_disk_with_one_wall_contact_is_a_rattler():
    assert rattlers(1, [(0, B)]) == {0}


def test_disk_with_no_contacts_is_a_rattler():
    assert rattlers(3, []) == {0, 1, 2}


def test_pruning_cascades_along_a_chain():
    # A (0) touches only B (1); B touches A and one wall.  B has two contacts,
    # but once A is pruned it has one left, so both are rattlers.
    assert rattlers(2, [(0, 1), (1, L)]) == {0, 1}


def test_longer_chain_cascades_to_the_end():
    # 0 - 1 - 2 - 3 - left wall: everything goes, one disk at a time
    assert rattlers(4, [(0, 1), (1, 2), (2, 3), (3, L)]) == {0, 1, 2, 3}


def test_chain_between_two_walls_is_kept():
    # left - 0 - 1 - 2 - right: every disk has two load-bearing contacts
    assert rattlers(3, [(0, L), (0, 1), (1, 2), (2, R)]) == set()


def test_disk_between_left_and_right_walls_is_not_a_rattler():
    assert rattlers(1, [(0, L), (0, R)]) == set()


def test_two_contacts_hold_a_disk_only_if_both_are_frictional():
    """Torque balance: a frictionless contact's force passes through the
    centre, so the other's has no tangential part; two central forces are
    collinear only at opposite contacts, so generically both vanish.

    The path of the 30-disk packing of seed 1 with mu = 0 stalls when such a
    disk is kept in the structure: its two zero forces wander by rounding
    across Fn = 0, one status change after another at the same load."""
    chain = [(0, L), (0, 1), (1, R)]
    assert rattlers(2, chain, frictional=[True, True, True]) == set()
    assert rattlers(2, chain, frictional=[False, True, True]) == {0, 1}  # 0 goes, then 1
    assert rattlers(2, chain, frictional=[True, True, False]) == {0, 1}
    # three contacts hold a disk whatever their friction
    assert rattlers(1, [(0, L), (0, R), (0, B)], frictional=[False, False, False]) == set()


def test_disk_between_a_wall_and_a_held_disk():
    # disk 0 held by left and bottom; disk 1 touches disk 0 and the top wall
    assert rattlers(2, [(0, L), (0, B), (0, 1), (1, T)]) == set()


def test_floating_triangle_is_pruned():
    """Three mutually touching disks that touch nothing else.

    Each disk has two contacts, so the 2-core alone would keep the triangle;
    but it is not connected to the walls, carries no load from them, and
    would leave free modes in the stiffness: it must be flagged.
    """
    got = rattlers(5, [(0, L), (0, R), (2, 3), (2, 4), (3, 4)])
    assert got == {1, 2, 3, 4}


def test_unloaded_contacts_are_ignored():
    # disk 0 would be held by left and right, but its right contact is unloaded
    assert rattlers(1, [(0, L), (0, R)], loaded=[True, False]) == {0}
    # all contacts unloaded: every disk is a rattler
    assert rattlers(2, [(0, L), (0, 1), (1, R)], loaded=[False, False, False]) == {0, 1}
    # an unloaded contact does not rescue a chain
    assert rattlers(2, [(0, L), (0, 1), (1, R)], loaded=[True, True, False]) == {0, 1}


def test_order_of_contacts_does_not_matter():
    contacts = [(0, L), (0, 1), (1, 2), (2, R), (3, 2)]
    ref = rattlers(4, contacts)
    assert ref == {3}
    assert rattlers(4, contacts[::-1]) == ref


def test_status_is_an_int_enum():
    assert issubclass(Status, IntEnum)
    assert {s.name for s in Status} == {"OPEN", "STICK", "SLIP"}
    assert len({int(s) for s in Status}) == 3
    assert Status(int(Status.SLIP)) is Status.SLIP


def test_wall_codes_are_negative_and_round_trip_names():
    assert set(WALL_NAMES.values()) == {"left", "right", "bottom", "top"}
    assert set(WALL_NAMES) == set(Wall)
    for code, name in WALL_NAMES.items():
        assert int(code) < 0
        assert wall_code(name) == int(code)
        assert WALL_NAMES[Wall(wall_code(name))] == name
    assert len({wall_code(n) for n in WALL_NAMES.values()}) == 4


def test_unknown_wall_name_raises():
    with pytest.raises((KeyError, ValueError)):
        wall_code("front")


def test_fast_rattlers_agree_with_networkx():
    """The numpy/csgraph pruning is a second algorithm for the same criterion."""
    rng = np.random.default_rng(7)
    for trial in range(200):
        n = int(rng.integers(1, 25))
        m = int(rng.integers(0, 3 * n))
        i = rng.integers(0, n, size=m)
        j = rng.integers(-4, n, size=m)
        keep = i != j
        i, j = i[keep], j[keep]
        pairs = {}
        for a, b in zip(i, j):
            key = (min(a, b), max(a, b)) if b >= 0 else (a, b)
            pairs[key] = True
        ii = np.array([k[0] if k[1] < 0 or k[0] < k[1] else k[1] for k in pairs], dtype=int)
        jj = np.array([k[1] for k in pairs], dtype=int)
        loaded = rng.random(ii.size) < 0.8
        np.testing.assert_array_equal(find_rattlers_fast(n, ii, jj, loaded),
                                      find_rattlers(n, ii, jj, loaded), err_msg=f"trial {trial}")
        frictional = rng.random(ii.size) < 0.7
        np.testing.assert_array_equal(find_rattlers_fast(n, ii, jj, loaded, frictional),
                                      find_rattlers(n, ii, jj, loaded, frictional),
                                      err_msg=f"trial {trial}, with frictionless contacts")
        angle = rng.uniform(0, 2 * np.pi, ii.size)
        normals = np.column_stack([np.cos(angle), np.sin(angle)])
        mu = np.where(frictional, rng.choice([0.1, 0.5, 1.0], ii.size), 0.0)
        np.testing.assert_array_equal(find_rattlers_fast(n, ii, jj, loaded, frictional, normals, mu),
                                      find_rattlers(n, ii, jj, loaded, frictional, normals, mu),
                                      err_msg=f"trial {trial}, with the chord rule")


def test_two_contacts_hold_a_disk_only_if_their_chord_is_inside_both_cones():
    """Disk 0 sits on disk 1 (contact a, normal from 1 to 0 at angle theta_a)
    and touches disk 2 (contact b).  Two forces on a disk balance only along
    the chord of their points, at (pi - phi)/2 from each normal (phi the
    central angle): held iff that is within atan(mu) of both normals.

    Kept in the structure, such a disk stops a run: in the 6400-disk packing
    of seed 1, at +0.011 P0 after the first cycle, the relaxation's
    active-set polish cycles between its two zero-force contacts."""
    from pwl.system.contacts import find_rattlers, find_rattlers_fast
    mu = 0.5
    limit = np.pi - 2 * np.arctan(mu)  # smallest central angle that holds: 126.87 degrees
    # disks 1 and 2 each touch three walls (held whatever disk 0 does); disk 0 rests on both
    i = np.array([1, 1, 1, 2, 2, 2, 0, 0])
    j = np.array([L, B, R, L, B, R, 1, 2])
    loaded = np.ones(8, dtype=bool)
    frictional = np.ones(8, dtype=bool)
    walls = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])  # from the wall to the disk
    for phi, held in [(limit + 0.01, True), (limit - 0.01, False), (np.pi, True), (np.pi / 2, False)]:
        normals = np.vstack([walls, walls, np.zeros((2, 2))])
        # the points of contacts 6 and 7 on disk 0 at -pi/2 -+ phi/2: normals (from j to i) opposite
        for c, ang in ((6, -np.pi / 2 - phi / 2), (7, -np.pi / 2 + phi / 2)):
            normals[c] = -np.array([np.cos(ang), np.sin(ang)])
        mus = np.full(8, mu)
        for find in (find_rattlers, find_rattlers_fast):
            flags = find(3, i, j, loaded, frictional, normals, mus)
            assert bool(flags[0]) is (not held), (find.__name__, np.degrees(phi))
            assert not flags[1:].any()


def test_touching_by_hand():
    """Contacts 0-1, 1-2, 2-left wall, 0-bottom wall; disk 1 flagged: the two contacts of disk 1."""
    from pwl.system.contacts import touching
    i = np.array([0, 1, 2, 0])
    j = np.array([1, 2, L, B])
    assert touching(np.array([False, True, False]), i, j).tolist() == [True, True, False, False]
    # a flagged disk 0 (index 0, the one np.maximum(j, 0) maps walls to) does not flag the wall contact 2
    assert touching(np.array([True, False, False]), i, j).tolist() == [True, False, False, True]


def _random_graph(rng, n):
    """A random contact graph on n disks (at most one contact per pair of
    bodies), with friction flags, normals and mu for the chord rule."""
    m = int(rng.integers(n, 3 * n + 1))
    pairs = {}
    for a, b in zip(rng.integers(0, n, size=m), rng.integers(-4, n, size=m)):
        if a != b:
            pairs[(min(a, b), max(a, b)) if b >= 0 else (a, b)] = True
    i = np.array([k[0] if k[1] < 0 or k[0] < k[1] else k[1] for k in pairs], dtype=int)
    j = np.array([k[1] for k in pairs], dtype=int)
    frictional = rng.random(i.size) < 0.9
    angle = rng.uniform(0, 2 * np.pi, i.size)
    normals = np.column_stack([np.cos(angle), np.sin(angle)])
    mu = np.where(frictional, rng.choice([0.3, 1.0, 3.0], i.size), 0.0)
    return i, j, frictional, normals, mu


def test_local_rattler_update_agrees_with_a_fresh_search():
    """Along random walks of one to three flips at a time, whenever
    ``rattlers_after`` decides, its rattlers are ``find_rattlers_fast``'s of the
    new closed set.  It must also decide for a good share of the steps (a
    version that always declines would pass the first check alone): a fifth
    here, where many flips touch rattlers and decline (in the 400-disk
    benchmark it decides about three calls in five)."""
    from pwl.system.contacts import disk_incidence, rattlers_after
    rng = np.random.default_rng(11)
    decided = steps = 0
    for trial in range(60):
        n = int(rng.integers(4, 30))
        i, j, fr, normals, mu = _random_graph(rng, n)
        if i.size < 3:
            continue
        inc = disk_incidence(n, i, j)
        for rule in ((fr, None, None), (fr, normals, mu)):
            closed = rng.random(i.size) < 0.85
            rat = find_rattlers_fast(n, i, j, closed, *rule)
            for _ in range(30):
                new = closed.copy()
                flip = rng.choice(i.size, size=int(rng.integers(1, 4)), replace=False)
                new[flip] = ~new[flip]
                fresh = find_rattlers_fast(n, i, j, new, *rule)
                local = rattlers_after(n, i, j, closed, rat, new, inc, *rule)
                steps += 1
                if local is not None:
                    decided += 1
                    np.testing.assert_array_equal(local, fresh, err_msg=f"trial {trial}")
                closed, rat = new, fresh
    assert decided > 0.2 * steps, (decided, steps)


def test_local_rattler_update_declines_at_a_bridge():
    """Two triangles of disks: 0-1-2 with 0 and 1 on the bottom wall, and
    3-4-5, joined to the first only by the contact 2-3.  Opening 2-3 leaves
    every disk with two or more contacts, yet cuts the second ring off the
    walls (it floats: three rattlers), so no local test may keep the old
    rattlers."""
    from pwl.system.contacts import disk_incidence, rattlers_after
    # ring A: 0-1, 1-2, 2-0, with 0 and 1 on the bottom; ring B: 3-4, 4-5, 5-3, floating but for 2-3
    i = np.array([0, 1, 0, 0, 1, 2, 3, 4, 3])
    j = np.array([1, 2, 2, B, B, 3, 4, 5, 5])
    n = 6
    inc = disk_incidence(n, i, j)
    closed = np.ones(i.size, dtype=bool)
    rat = find_rattlers_fast(n, i, j, closed)
    assert not rat.any()
    opened = closed.copy()
    opened[5] = False  # 2-3: every disk keeps two or more contacts, but B floats
    fresh = find_rattlers_fast(n, i, j, opened)
    assert set(np.flatnonzero(fresh)) == {3, 4, 5}
    assert rattlers_after(n, i, j, closed, rat, opened, inc) is None
    # opening 0-1 instead: 0 and 1 keep the bottom and disk 2, a common neighbour: decided, unchanged
    other = closed.copy()
    other[0] = False
    local = rattlers_after(n, i, j, closed, rat, other, inc)
    assert local is not None and not local.any()
    np.testing.assert_array_equal(local, find_rattlers_fast(n, i, j, other))
