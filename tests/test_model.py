"""pwl.system.model: the linearised model, and the prepared rattlers in it.

The prepared packing's rattlers carry no load, so every disk gets dofs and a
rattler is a dynamic rattler from the start: when a wall or a neighbour
reaches it, the contact closes but adds no stiffness (the rattler is carried,
at zero force), until the closed set holds it.  With the rattler as a fixed
obstacle (the defect this replaces) the same close event stiffened the sample.
"""
import numpy as np
import pytest

from pwl.path.runner import run
from pwl.system.contacts import Status
from pwl.system.model import build_model
from pwl.system.protocol import sine

from _packings import prepared


@pytest.fixture(scope="module")
def packing():
    p = prepared(30, seed=3)
    assert p.rattler.any()
    return p


def test_every_disk_has_dofs_and_prepared_rattlers_start_as_dynamic(packing):
    m = build_model(packing)
    assert m.dofs.n_dof == 3 * packing.n_disks + 2
    _, pinned, rattler = m.structure(packing.dn < 0)
    assert np.array_equal(rattler, packing.rattler)
    d = m.dofs.disk_dof[packing.rattler]
    assert set(np.concatenate([d, d + 1, d + 2]).tolist()) <= set(pinned.tolist())


def test_a_wall_reaching_a_prepared_rattler_adds_no_stiffness(packing):
    states = []
    result = run(packing, sine(0.2 * packing.pressure, 0.25), progress=states.append)
    rattler_closes = [r for r in result.events if r["kind"] == "close"
                      and packing.rattler[r["i"]] and isinstance(r["j"], str)]
    assert rattler_closes, "the instance must have a wall reaching a rattler"
    for r in rattler_closes:
        same_event = [x for x in result.events if x["event"] == r["event"]]
        if len(same_event) == 1:
            assert r["k_after"] == pytest.approx(r["k_before"], rel=1e-12)
    # the carried rattler keeps its gap at zero: no overlap, no force
    m = build_model(packing)
    a = rattler_closes[0]["contact"]
    later = [s for s in states if s.n_events > rattler_closes[0]["event"] and s.status[a] != Status.OPEN]
    for s in later:
        dn = m.dn0 + m.cnT @ s.u
        assert abs(dn[a]) <= 1e-12 * m.length_scale
