"""Contact identities, statuses and the contact graph.

Contract
--------
* A contact is the pair ``(i, j)`` with ``i`` a disk index and ``j`` either a
  disk index ``> i`` or a wall code (negative int, see :class:`Wall`).
  The normal ``n`` points **from j to i**, the tangent is
  ``t = n x z = (n_y, -n_x)`` (docs/theory.md, "Signs").
* :class:`Status` is the status of one contact: open, sticking (non-sliding)
  or sliding.  The slip direction ``sgn Dt`` is stored separately.
* :func:`find_rattlers` prunes the contact graph (networkx) iteratively:
  a disk is a rattler when it has fewer than two load-bearing contacts with
  bodies that are themselves not rattlers (walls never are), or exactly
  two, not both frictional.  Two is the
  right threshold for the *frictional* problem solved by pwl: a disk held by
  two contacts that carry force is in equilibrium only with the two forces
  collinear, and with sticking tangential springs both its translations and
  its rotation are restrained, so its stiffness block is regular.  After the
  pruning, clusters not connected to a wall (e.g. a floating triangle, a
  2-core of its own) are rattlers too: no load reaches them.  A disk
  with one contact cannot carry any force at all.  Nor, generically, can a
  disk held by two contacts of which one is frictionless: that force passes
  through the centre, so torque balance leaves the other without a
  tangential force, and two forces through the centre are collinear only
  at diametrically opposite contacts.  Such a disk is a rattler too (the
  3-contact rule of frictionless isostaticity, for the disks it concerns:
  a frictionless run, mu = 0 or Kt = 0, has no stable two-contact disk).
  Kept in the structure, its two zero forces would only wander by
  rounding across Fn = 0 and stall the path (tests/test_contacts.py).
  With the contact normals and friction coefficients given (the solver's
  model does), the same holds for two frictional contacts whose chord
  leaves a friction cone: two forces balance on a disk only along the
  chord of their points, at ``(pi - phi)/2`` from each normal (``phi`` the
  central angle between the points), so the disk carries load only if
  ``tan((pi - phi)/2) <= mu`` at both (``phi >= 126.9`` degrees for mu = 0.5).
  Kept in the structure, such a disk has two zero-force contacts whose
  statuses a relaxation's active-set polish cannot settle
  (tests/test_contacts.py).  Preparation (:mod:`pwl.build.prepare`, :mod:`pwl.build.equilibrate`)
  keeps the plain rule (fewer than two contacts, and the wall
  connectivity), so prepared packings do not depend on the friction
  coefficients or the normals.
"""
from __future__ import annotations

from enum import IntEnum

import numpy as np
import scipy.sparse as sp

__all__ = ["Status", "OPEN", "STICK", "SLIP", "Wall", "WALL_NAMES", "wall_code", "find_rattlers", "find_rattlers_fast",
           "touching", "disk_incidence", "rattlers_after"]


class Status(IntEnum):
    """Status of a potential contact: open, sticking or sliding (docs/theory.md)."""

    OPEN = 0
    STICK = 1
    SLIP = 2


#: The statuses as plain ints, for comparisons with and assignments to
#: status arrays in the solver's inner loop: numpy probes an IntEnum
#: member's class for its array protocols, and on Python 3.11 every probe
#: is a call of EnumType.__getattr__, so ``status == Status.OPEN`` takes
#: 15 us on 3000 contacts against 1.9 us for ``status == OPEN``.
OPEN, STICK, SLIP = int(Status.OPEN), int(Status.STICK), int(Status.SLIP)


class Wall(IntEnum):
    """Wall codes used in the ``j`` array of contacts (always negative)."""

    LEFT = -1
    RIGHT = -2
    BOTTOM = -3
    TOP = -4


WALL_NAMES: dict[int, str] = {Wall.LEFT: "left", Wall.RIGHT: "right", Wall.BOTTOM: "bottom", Wall.TOP: "top"}
_CODE_OF = {name: int(code) for code, name in WALL_NAMES.items()}


def wall_code(name: str) -> int:
    """Return the integer code of a wall name ("left", "right", "bottom", "top")."""
    return _CODE_OF[name]


def touching(flags: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Contacts with a flagged disk at either end (walls, ``j < 0``, are never flagged).

    Parameters
    ----------
    flags : ndarray of bool, shape (N,)
        Per disk (e.g. the rattlers).
    i, j : ndarray of int, shape (M,)
        The contacts' bodies.

    Returns
    -------
    ndarray of bool, shape (M,)
    """
    return flags[i] | ((j >= 0) & flags[np.maximum(j, 0)])


def _chord_holds(e_a: np.ndarray, e_b: np.ndarray, mu_min: np.ndarray) -> np.ndarray:
    """Whether two contacts of one disk can carry load alone (shape of mu_min).

    ``e_a``, ``e_b`` (k, 2) point from the disk's centre to the two contact
    points.  Two forces in equilibrium on a disk are equal and opposite
    along the chord joining their points, which makes the angle
    ``(pi - phi) / 2`` with each normal (``phi`` the central angle between
    the points): within both friction cones iff ``tan((pi - phi)/2) <=
    mu_min``, i.e. ``cos phi <= -(1 - mu^2) / (1 + mu^2)``.  Outside, the
    disk carries no load (its contact forces can only be zero).
    """
    cos_phi = e_a[:, 0] * e_b[:, 0] + e_a[:, 1] * e_b[:, 1]  # (einsum's setup cost 10x this)
    return cos_phi <= -(1.0 - mu_min ** 2) / (1.0 + mu_min ** 2)


def _to_contact(normals: np.ndarray, i: np.ndarray, disk: int | np.ndarray) -> np.ndarray:
    """Unit vectors from a contact's disk ``disk`` to the contact point (normals from j to i)."""
    return np.where((np.asarray(i) == disk)[..., None], -normals, normals)


def find_rattlers(n_disks: int, i: np.ndarray, j: np.ndarray, loaded: np.ndarray,
                  frictional: np.ndarray | None = None, normals: np.ndarray | None = None,
                  mu: np.ndarray | None = None) -> np.ndarray:
    """Flag rattlers by iterative pruning of the load-bearing contact graph.

    Parameters
    ----------
    n_disks : int
        Number of disks N.
    i, j : ndarray of int, shape (M,)
        Contact bodies; ``j < 0`` are walls.
    loaded : ndarray of bool, shape (M,)
        Whether each contact is closed and carries force.
    frictional : ndarray of bool, shape (M,), optional
        Whether each contact has friction (all, when not given).  A disk
        held by exactly two contacts needs both to be frictional.
    normals, mu : ndarray, shapes (M, 2) and (M,), optional
        Unit normals (from j to i) and friction coefficients.  When given, a
        disk held by exactly two contacts also needs the chord between them
        inside both friction cones (:func:`_chord_holds`).

    Returns
    -------
    rattler : ndarray of bool, shape (N,)
        True for disks with fewer than two load-bearing contacts with
        non-rattlers (or exactly two, not both frictional, or whose chord
        leaves a friction cone) once all rattlers are pruned.
    """
    import networkx as nx  # the reference rattler rule only: the solver's path does not load networkx

    fr = np.ones(len(i), dtype=bool) if frictional is None else np.asarray(frictional, dtype=bool)
    g = nx.Graph()  # a pair of bodies has at most one contact
    g.add_nodes_from(range(n_disks))
    # Walls never rattle: link the four wall nodes in a cycle so that each
    # has degree >= 2 whatever touches it.
    walls = [("wall", int(w)) for w in Wall]
    nx.add_cycle(g, walls, frictional=True)
    for c in np.flatnonzero(loaded):
        a, b = int(i[c]), int(j[c])
        g.add_edge(a, ("wall", b) if b < 0 else b, frictional=bool(fr[c]), contact=int(c))

    def holds(d: int) -> bool:
        edges = list(g.edges(d, data=True))
        if len(edges) != 2:
            return len(edges) >= 3
        if not all(data["frictional"] for _, _, data in edges):
            return False
        if normals is None:
            return True
        assert mu is not None  # (given with normals)
        ca, cb = (data["contact"] for _, _, data in edges)
        e = [_to_contact(normals[c], i[c], d) for c in (ca, cb)]
        return bool(_chord_holds(e[0][None], e[1][None], np.array([min(mu[ca], mu[cb])]))[0])

    while True:
        drop = [d for d in g if isinstance(d, int) and not holds(d)]
        if not drop:
            break
        g.remove_nodes_from(drop)
    # a cluster not connected to the walls (a floating ring) carries no load
    anchored = nx.node_connected_component(g, walls[0])
    keep = {n for n in anchored if isinstance(n, int)}
    return np.array([d not in keep for d in range(n_disks)], dtype=bool)


def find_rattlers_fast(n_disks: int, i: np.ndarray, j: np.ndarray, loaded: np.ndarray,
                       frictional: np.ndarray | None = None, normals: np.ndarray | None = None,
                       mu: np.ndarray | None = None) -> np.ndarray:
    """Same criterion as :func:`find_rattlers`, with numpy peeling and scipy csgraph.

    The solver calls this at every open/close; the networkx version is the
    reference the tests compare it with.
    """
    from scipy.sparse.csgraph import connected_components  # (csgraph loads scipy.sparse.linalg)

    fr = np.ones(len(i), dtype=bool) if frictional is None else np.asarray(frictional, dtype=bool)
    loaded = np.asarray(loaded, dtype=bool)
    i, j, fr = np.asarray(i)[loaded], np.asarray(j)[loaded], fr[loaded]
    if normals is not None:
        normals, mu = np.asarray(normals)[loaded], np.asarray(mu)[loaded]
    a = i
    b = np.where(j >= 0, j, n_disks)  # every wall is one anchored node n_disks
    alive = np.ones(n_disks + 1, dtype=bool)
    while True:
        edge = alive[a] & alive[b]
        deg = np.bincount(a[edge], minlength=n_disks + 1) + np.bincount(b[edge], minlength=n_disks + 1)
        fe = edge & fr
        fdeg = np.bincount(a[fe], minlength=n_disks + 1) + np.bincount(b[fe], minlength=n_disks + 1)
        pair = (deg == 2) & (fdeg == 2)
        if normals is not None:
            assert mu is not None  # (an array since normals are given: taken at the loaded contacts above)
            pair[:n_disks] &= _pairs_hold(n_disks, a, b, edge, pair, normals, mu)
        holds = (deg >= 3) | pair
        drop = alive[:n_disks] & ~holds[:n_disks]
        if not drop.any():
            break
        alive[:n_disks][drop] = False
    edge = alive[a] & alive[b]
    _, label = connected_components(_adjacency(n_disks + 1, a[edge], b[edge]), directed=True,
                                    connection="weak")  # (weak: as if undirected)
    return ~(alive[:n_disks] & (label[:n_disks] == label[n_disks]))


def _adjacency(n: int, a: np.ndarray, b: np.ndarray) -> sp.csr_matrix:
    """The directed graph of the edges ``a -> b`` as CSR, shape (n, n), built
    from its rows directly: a COO matrix that ``connected_components``
    converts itself took half of :func:`find_rattlers_fast`'s time."""
    indptr, order = _grouped(a, n)
    return sp.csr_matrix((np.ones(a.size), b[order].astype(np.int32), indptr.astype(np.int32)), shape=(n, n))


def _grouped(keys: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR row pointers of items grouped by their keys in ``range(n)``, and the
    stable order that groups them: items ``order[indptr[k]:indptr[k + 1]]``
    have key ``k``."""
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(keys, minlength=n), out=indptr[1:])
    return indptr, np.argsort(keys, kind="stable")


def _pairs_hold(n_disks: int, a: np.ndarray, b: np.ndarray, edge: np.ndarray, pair: np.ndarray, normals: np.ndarray,
                mu: np.ndarray) -> np.ndarray:
    """:func:`_chord_holds` for every disk with exactly two live frictional
    contacts (``pair``, shape (N + 1,), the last node the walls); True
    elsewhere (shape (N,))."""
    out = np.ones(n_disks, dtype=bool)
    on_i = np.flatnonzero(edge & pair[a])  # a is always a disk
    on_j = np.flatnonzero(edge & pair[b] & (b < n_disks))
    if on_i.size + on_j.size == 0:
        return out
    ends = np.concatenate([a[on_i], b[on_j]])  # a pair disk and one of its two contacts, per row
    rows = np.concatenate([on_i, on_j])
    toward = np.concatenate([-normals[on_i], normals[on_j]])  # from the disk to the contact point
    order = np.argsort(ends, kind="stable")
    ends, rows, toward = ends[order], rows[order], toward[order]
    first, second = slice(0, None, 2), slice(1, None, 2)  # two rows per disk, adjacent
    out[ends[first]] = _chord_holds(toward[first], toward[second],
                                    np.minimum(mu[rows[first]], mu[rows[second]]))
    return out


#: :func:`rattlers_after` decides locally only when at most this many
#: contacts between non-rattlers open (each costs a few small array steps).
LOCAL_OPENINGS = 8


def disk_incidence(n_disks: int, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The contacts at each disk as CSR arrays ``(indptr, contacts)``:
    ``contacts[indptr[d]:indptr[d + 1]]`` are the contacts with disk ``d`` at
    either end (wall ends, ``j < 0``, belong to no disk)."""
    i, j = np.asarray(i), np.asarray(j)
    ends = np.concatenate([i, j[j >= 0]])
    ids = np.concatenate([np.arange(i.size), np.flatnonzero(j >= 0)])
    indptr, order = _grouped(ends, n_disks)
    return indptr, ids[order]


def rattlers_after(n_disks: int, i: np.ndarray, j: np.ndarray, before: np.ndarray, rattler: np.ndarray,
                   after: np.ndarray, incidence: tuple[np.ndarray, np.ndarray], frictional: np.ndarray | None = None,
                   normals: np.ndarray | None = None, mu: np.ndarray | None = None) -> np.ndarray | None:
    """The rattlers of the closed set ``after`` when a local test proves them
    those of ``before`` (``rattler``, :func:`find_rattlers_fast` of it); None
    when it cannot (the caller searches afresh).

    With S the non-rattlers of ``before`` and the walls (one anchored node),
    the rattlers stay the same when

    1. no contact closes at a rattler (closing elsewhere only joins S to
       itself: the largest holding set cannot grow, since the new edges
       touch no disk outside it);
    2. each disk of S at a contact that opens between two members of S
       still holds on its closed contacts within S (the criterion of
       :func:`find_rattlers`): then S is still a holding set, and the
       largest one lies within the old one;
    3. the two ends of each such opened contact still share a neighbour in
       S (a path of two closed contacts), so S stays connected to the
       walls, and the old floating clusters stay cut off from it (their
       contacts to S would be closings at rattlers).

    Contacts that open at a rattler change nothing.  Any other change, or
    more than ``LOCAL_OPENINGS`` openings within S, returns None.

    Parameters
    ----------
    n_disks : int
    i, j : ndarray of int, shape (M,)
    before, after : ndarray of bool, shape (M,)
        Closed sets.
    rattler : ndarray of bool, shape (N,)
        The rattlers of ``before``.
    incidence : tuple
        :func:`disk_incidence` of ``i``, ``j``.
    frictional, normals, mu :
        As for :func:`find_rattlers`.
    """
    change = np.flatnonzero(before != after)
    if change.size == 0:
        return rattler
    frictional = np.ones(len(i), dtype=bool) if frictional is None else frictional
    at_rattler = touching(rattler, i[change], j[change])
    if (after[change] & at_rattler).any():
        return None
    opened = change[~at_rattler & ~after[change]].tolist()  # (closings at non-rattlers pass as they are)
    if not opened:
        return rattler
    if len(opened) > LOCAL_OPENINGS:
        return None
    indptr, contacts = incidence
    live = after & ~touching(rattler, i, j)  # the closed contacts within S

    def edges(d: int) -> np.ndarray:
        cs = contacts[indptr[d]:indptr[d + 1]]
        return cs[live[cs]]

    def neighbours(d: int) -> set[int]:
        cs = edges(d)
        return set(np.where(i[cs] == d, np.where(j[cs] >= 0, j[cs], n_disks), i[cs]).tolist())

    def holds(d: int) -> bool:
        cs = edges(d)
        if cs.size != 2:
            return cs.size >= 3
        if not frictional[cs].all():
            return False
        if normals is None:
            return True
        assert mu is not None  # (given with normals)
        toward = _to_contact(normals[cs], i[cs], d)
        return bool(_chord_holds(toward[:1], toward[1:], np.array([mu[cs].min()]))[0])

    for c in opened:
        a, b = int(i[c]), int(j[c])
        if not holds(a) or (b >= 0 and not holds(b)):
            return None
        near = neighbours(a)
        if b >= 0:
            bypass = bool(near & neighbours(b))
        else:  # the walls: another wall contact of a, or a neighbour on a wall
            bypass = n_disks in near or any(n_disks in neighbours(x) for x in near)
        if not bypass:
            return None
    return rattler
