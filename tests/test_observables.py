"""pwl.path.observables.unloaded_disks: disks in the structure that carry no load."""
import dataclasses

import numpy as np
import pytest

import pwl
from pwl.path.observables import unloaded_disks
from pwl.system.contacts import Status
from pwl.system.model import build_model

from _packings import prepared


@pytest.fixture(scope="module")
def model():
    return build_model(prepared(25, seed=1))


def _start(model):
    return np.zeros(model.dofs.n_dof), np.where(model.dn0 < 0, Status.STICK, Status.OPEN).astype(np.int8)


def _disk_with_contacts(model, status, at_least=3):
    """A non-rattler disk with at least ``at_least`` closed contacts, and those contacts."""
    p = model.packing
    closed = status != Status.OPEN
    for d in np.flatnonzero(~p.rattler):
        mine = np.flatnonzero(closed & ((p.contacts_i == d) | (p.contacts_j == d)))
        if mine.size >= at_least:
            return int(d), mine
    raise AssertionError("no such disk")


def _zero_force(model, contacts, force=0.0):
    """The model with normal force ``force`` on ``contacts`` (Fn = -Kn Dn)."""
    dn0 = model.dn0.copy()
    dn0[contacts] = -force / model.kn[contacts]
    return dataclasses.replace(model, dn0=dn0)


def test_a_prepared_packing_has_none(model):
    u, status = _start(model)
    assert unloaded_disks(model, u, status).size == 0


def test_a_disk_whose_contacts_all_lose_their_force(model):
    u, status = _start(model)
    d, mine = _disk_with_contacts(model, status)
    # the neighbours keep their other, loaded contacts: only d is unloaded
    assert unloaded_disks(_zero_force(model, mine), u, status).tolist() == [d]
    # one contact still loaded: d carries load
    assert unloaded_disks(_zero_force(model, mine[1:]), u, status).size == 0
    # the zero-force test is the status LCP's: |Fn| <= critical * force_scale
    tie = pwl.tolerances.DEFAULT.critical * model.force_scale
    assert unloaded_disks(_zero_force(model, mine, 0.5 * tie), u, status).tolist() == [d]
    assert unloaded_disks(_zero_force(model, mine, 2.0 * tie), u, status).size == 0


def test_a_rattler_of_the_closed_set_is_not_unloaded(model):
    u, status = _start(model)
    d, mine = _disk_with_contacts(model, status)
    status = status.copy()
    status[mine[1:]] = Status.OPEN  # one closed contact left: a dynamic rattler
    assert model.structure(status != Status.OPEN)[2][d]
    assert d not in unloaded_disks(_zero_force(model, mine), u, status)
