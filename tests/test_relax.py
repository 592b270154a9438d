"""The relaxation of pwl.relax and the solver's instability path.

Genuine instabilities are rare at A = 0.2 P0 (one 100-disk packing of the
scans has one, tested in test_cases.py), so the path is also exercised in
two independent ways here:

* relax() from a state made inadmissible by weakening friction must land on
  an admissible equilibrium (checked with the same residual and contact-law
  functions pwl verify uses) and release energy (the total potential
  E - f_ext.u cannot increase in a dissipative relaxation);
* the solver, told at one event that no consistent set exists, must log the
  instability, jump, count it and still close its energy balance.
"""
from dataclasses import replace

import numpy as np
import pytest

import pwl.solver as solver
from pwl.contacts import Status
from pwl.model import build_model
from pwl.observables import elastic_energy, equilibrium_residual
from pwl.protocol import sine
import pwl.relax as relax_module
from pwl.relax import relax
from pwl.runner import run


@pytest.fixture(scope="module")
def loaded_state(packing50):
    """A state half-way up the first loading, with friction mobilised."""
    states = []
    run(packing50, sine(0.2 * packing50.pressure, 0.25), progress=states.append)
    return states[-1]


@pytest.mark.parametrize("route", ["active_set", "tresca"])
def test_relax_restores_an_admissible_equilibrium(packing50, loaded_state, monkeypatch, route):
    """Both routes of relax(): the active-set iteration from the current
    statuses, and (forced here by failing the first) the convex Tresca route
    whose statuses the active-set iteration then polishes."""
    if route == "tresca":
        real, calls = relax_module._active_set, []

        def first_fails(*args, **kw):
            calls.append(kw.get("du_pin") is not None)
            return None if len(calls) == 1 else real(*args, **kw)

        monkeypatch.setattr(relax_module, "_active_set", first_fails)
    p, s = packing50, loaded_state
    weak = replace(p, material=replace(p.material, mu=0.6 * p.material.mu))
    m = build_model(weak)
    dn = m.dn0 + m.cnT @ s.u
    closed = s.status != Status.OPEN
    fn, ft = -m.kn * dn, -m.kt * s.dt
    assert ((np.abs(ft) > m.mu * fn) & closed).any()        # inadmissible to start with
    jump = relax(m, s.u, s.dt, s.status, s.sgn, s.dsig, 1.0, 0.0)
    assert jump is not None
    if route == "tresca":
        assert calls == [False, True]  # the polish started from the Tresca statuses
    dn1 = m.dn0 + m.cnT @ jump.u
    assert equilibrium_residual(m, dn1, jump.dt, jump.status, jump.dsig) < 1e-9
    cl = jump.status != Status.OPEN
    fn1, ft1 = -m.kn * dn1, -m.kt * jump.dt
    F = m.force_scale
    assert fn1[cl].min() >= -1e-9 * F
    assert (m.mu * fn1 - np.abs(ft1))[cl & m.frictional].min() >= -1e-9 * F
    assert dn1[~cl].min() >= -1e-9 * F / m.kn.mean()        # open contacts do not overlap
    # the potential E - f_ext.u decreases by exactly the released energy
    f = m.external_force(jump.dsig)
    pot0 = elastic_energy(m, dn, s.dt, s.status) - f @ s.u
    pot1 = elastic_energy(m, dn1, jump.dt, jump.status) - f @ jump.u
    assert jump.released == pytest.approx(pot0 - pot1, rel=1e-9)
    assert jump.released > 0


def test_solver_logs_and_counts_an_instability(packing50, monkeypatch):
    real = solver.resolve
    calls = {"n": 0}

    def flaky(*args, **kw):
        res = real(*args, **kw)
        calls["n"] += 1
        if calls["n"] == 6:  # pretend the sixth event has no consistent set
            return replace(res, solved=False, reason="forced by the test")
        return res

    monkeypatch.setattr(solver, "resolve", flaky)
    result = run(packing50, sine(0.2 * packing50.pressure, 1))
    s = result.summary
    assert s["instabilities"] == 1
    rows = [r for r in result.events if r["kind"] == "instability"]
    assert len(rows) == 1 and rows[0]["released"] >= -1e-12 * s["elastic_energy0"]
    assert s["finished"] and abs(s["energy_balance_error"]) < 1e-9
    assert s["max_residual"] < 1e-9


def test_the_end_state_seats_its_rattlers(packing50, rattler_tree):
    """The linear systems pin the rattlers while their neighbours move; the
    end state puts them back on their closed contacts (all gaps shut, so no
    force), moving nothing else."""
    closed, rattler, tree = rattler_tree
    m = build_model(packing50)
    status = np.where(closed, Status.STICK, Status.OPEN).astype(np.int8)
    carried = closed & ~m.structure(closed)[0]
    du = 1e-3 * np.abs(m.dn0[closed]).mean() * np.random.default_rng(4).standard_normal(m.dofs.n_dof)
    pinned = np.concatenate([m.dofs.disk_dof[rattler] + k for k in range(3)])
    du[pinned] = 0.0
    u = np.zeros(m.dofs.n_dof)
    before = m.dn0 + m.cnT @ du
    assert np.abs(before[tree]).min() > 0.0
    du1, dn1, dt1 = relax_module._seated(m, u, du, status, m.dn0, np.zeros(m.n_contacts))
    assert np.abs(m.kn * dn1)[carried].max() <= 1e-12 * m.force_scale
    assert np.array_equal(dn1, m.dn0 + m.cnT @ du1) and np.array_equal(dt1, m.ctT @ du1)
    structure = np.setdiff1d(np.arange(m.dofs.n_dof), pinned)
    assert np.array_equal(du1[structure], du[structure])
