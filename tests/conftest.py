"""Shared fixtures: small prepared packings, built once per session.

Hypothesis profiles: by default the property tests draw new examples on
every run (they explore); ``HYPOTHESIS_PROFILE=ci`` (set by .ci/run) draws
the same examples every time, so that CI does not pass or fail by chance.
"""
import os

import numpy as np
import pytest
from hypothesis import settings

from pwl.system.model import build_model

from _packings import prepared

settings.register_profile("ci", derandomize=True, database=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(scope="session")
def packing30():
    return prepared(30, seed=3)


@pytest.fixture(scope="session")
def packing50():
    return prepared(50, seed=1)


@pytest.fixture(scope="session")
def rattler_tree(packing50):
    """A closed set in which disk x hangs off the structure by one contact and
    carries two rattlers y, w that touch nothing else: the cluster {x, y, w}
    with three carried contacts, all three on x.  Returns (closed, rattler,
    tree): the closed set, its rattlers and the three contacts."""
    model = build_model(packing50)
    p = model.packing
    closed = model.dn0 < 0
    i, j = p.contacts_i, p.contacts_j
    for x in range(p.n_disks):
        mine = np.flatnonzero(closed & ((i == x) | (j == x)))
        nb = [(int(a), int(j[a]) if i[a] == x else int(i[a])) for a in mine]
        nb = [(a, d) for a, d in nb if d >= 0]
        if len(nb) < 3:
            continue
        tree = [a for a, _ in nb[:3]]
        y, w = nb[1][1], nb[2][1]
        cut = closed.copy()
        for d in (x, y, w):
            cut[(i == d) | (j == d)] = False
        cut[tree] = True
        rattler = model.structure(cut)[2]
        if rattler[[x, y, w]].all():
            return cut, rattler, tree
    raise AssertionError("no disk with three closed contacts to other disks")
