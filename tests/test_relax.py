"""The relaxation of pwl.path.relax and the solver's instability path.

Genuine instabilities are rare at A = 0.2 P0 (one 25-disk packing of the
scans has two, tested in test_cases.py), so the path is also exercised in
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

import pwl.path.relax as relax_module
import pwl.path.solver as solver
from pwl.path.observables import elastic_energy, equilibrium_residual
from pwl.path.relax import relax
from pwl.path.runner import run
from pwl.system.contacts import Status
from pwl.system.model import build_model
from pwl.system.protocol import sine

from _forcing import force_tresca_route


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
        calls = force_tresca_route(monkeypatch)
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
    du1, dn1, dt1, st1 = relax_module._seated(m, u, du, status, m.dn0, np.zeros(m.n_contacts))
    seated = carried | (st1 != status)  # the carried contacts, and any it had to close
    assert np.array_equal(st1[closed], status[closed])
    assert np.abs(m.kn * dn1)[seated].max() <= 1e-12 * m.force_scale
    i, j = m.packing.contacts_i, m.packing.contacts_j
    on_rattler = rattler[i] | ((j >= 0) & rattler[np.maximum(j, 0)])
    assert np.array_equal(dn1, m.dn0 + m.cnT @ du1)
    assert np.array_equal(dt1, np.where(on_rattler, 0.0, m.ctT @ du1))  # no force on a rattler
    structure = np.setdiff1d(np.arange(m.dofs.n_dof), pinned)
    assert np.array_equal(du1[structure], du[structure])


def test_a_rattler_seated_into_an_open_contact_is_seated_on_both(packing50):
    """A disk x on one closed contact a, with an open contact b just apart:
    seated on a alone it would be pushed into b (25 disks, seed 7, -0.153 P0).
    The seat closes b and shuts both gaps: x's translation is then the
    solution of the 2 x 2 system of the two normals' rows (numpy.linalg.solve);
    on a alone it is a's closed form, which the setup uses to pick a and b."""
    m = build_model(packing50)
    p = m.packing
    i, j = p.contacts_i, p.contacts_j
    closed0 = m.dn0 < 0
    pol = relax_module.POLISHABLE * m.force_scale

    def rows(c, d):  # contact c's normal row at disk d's translations
        return m.cnT[c][:, m.dofs.disk_dof[d] + np.arange(2)].toarray().ravel()

    def other(c, d):
        return int(j[c] if i[c] == d else i[c])

    def setup():
        for x in range(p.n_disks):
            mine = np.flatnonzero(closed0 & ((i == x) | (j == x)) & (j >= 0))
            for a in mine:
                for b in mine[mine != a]:
                    closed = closed0 & (i != x) & (j != x)
                    closed[a] = True  # x hangs on a; b is left open
                    rattler = m.structure(closed)[2]
                    if not rattler[x] or rattler[[other(a, x), other(b, x)]].any():
                        continue
                    # move b's other disk along b's normal until b is apart by twice
                    # POLISHABLE in force (a contact nearer is seated on as it is)
                    du = np.zeros(m.dofs.n_dof)
                    r = rows(b, other(b, x))
                    gap = 2 * pol / m.kn[b]
                    du[m.dofs.disk_dof[other(b, x)] + np.arange(2)] = (gap - m.dn0[b]) * r / (r @ r)
                    ra = rows(a, x)
                    w = -m.dn0[a] * ra / (ra @ ra)  # seated on a alone
                    if -m.kn[b] * (rows(b, x) @ w) > 10 * pol:  # ... it would be in b
                        return x, a, b, closed, du
        raise AssertionError("no disk that its seat on one contact pushes into another")

    x, a, b, closed, du = setup()
    status = np.where(closed, Status.STICK, Status.OPEN).astype(np.int8)
    u = np.zeros(m.dofs.n_dof)
    # b apart by 2 pol, which is what the test needs (more than pol): the gap is a
    # difference of terms of the size of dn0[b], so its round-off is eps kn |dn0[b]|,
    # 1e-7 of 2 pol with OpenBLAS Haswell on an AMD EPYC; 1e-3 pol is far from both
    np.testing.assert_allclose(-m.kn[b] * (m.dn0 + m.cnT @ du)[b], -2 * pol,
                               rtol=0, atol=1e-3 * pol)
    du1, dn1, dt1, st1 = relax_module._seated(m, u, du, status, m.dn0, np.zeros(m.n_contacts))
    assert np.flatnonzero(st1 != status).tolist() == [b] and st1[b] == Status.STICK
    t = m.dofs.disk_dof[x] + np.arange(2)
    gaps = (m.dn0 + m.cnT @ du)[[a, b]]
    w = np.linalg.solve(np.vstack([rows(a, x), rows(b, x)]), -gaps)
    np.testing.assert_allclose(du1[t], w, rtol=1e-10)
    assert np.abs(m.kn * dn1)[[a, b]].max() <= 1e-12 * m.force_scale


def test_the_polish_holds_a_disk_whose_contacts_all_slide(packing50):
    """A disk whose closed contacts all slide has a free rotation in the
    linear system of the active-set iteration (Ft = -sgn mu Fn does not
    depend on it): singular as it stands.  The polish holds the rotation at
    du_pin: where the singular system has solutions du_true + t e_rot, it
    returns the one at the held t, whatever that is (an exact identity);
    where the sliding forces leave a torque, none exists and the check
    refuses it."""
    import scipy.sparse.linalg as spla
    model = build_model(packing50)
    p = packing50
    closed = model.dn0 < 0
    status = np.where(closed, Status.STICK, Status.OPEN).astype(np.int8)
    i, j = p.contacts_i, p.contacts_j
    rattler = model.structure(closed)[2]
    disk = next(d for d in range(p.n_disks) if not rattler[d]
                and (closed & model.frictional & ((i == d) | (j == d))).sum() >= 3
                and not (closed & ~model.frictional & ((i == d) | (j == d))).any())
    status[closed & ((i == disk) | (j == disk))] = Status.SLIP
    sgn = np.ones(model.n_contacts)
    dn, dt = model.dn0, np.zeros(model.n_contacts)
    rot = model.dofs.disk_dof[disk] + 2
    stick = (status == Status.STICK) & model.frictional
    assert rot in relax_module._free_rotations(model, stick)
    A0, f00, _ = relax_module._linear_system(model, status, sgn, dn, dt)
    with pytest.raises(RuntimeError):
        spla.splu(A0)  # the free rotation's column is zero
    # a right-hand side with solutions: du_true (zero at every pinned dof) plus any rotation
    pinned = np.flatnonzero(np.isin(np.arange(model.dofs.n_dof), model.structure(closed)[1])
                            | (np.arange(model.dofs.n_dof) == rot))
    du_true = 1e-3 * model.length_scale * np.random.default_rng(4).standard_normal(model.dofs.n_dof)
    du_true[pinned] = 0.0
    f_ext = f00 + A0 @ du_true
    for held in (0.0, 1e-3 * model.length_scale):
        du_pin = np.zeros(model.dofs.n_dof)
        du_pin[rot] = held
        A, f0, st = relax_module._linear_system(model, status, sgn, dn, dt, du_pin=du_pin)
        du = spla.splu(A).solve(f_ext - f0)
        expect = du_true.copy()
        expect[rot] = held
        assert np.abs(du - expect).max() <= 1e-9 * np.abs(du_true).max()
        assert relax_module._rotations_held(model, st, du, du_pin)
    # a generic load: the sliding contacts' torque is not balanced, the rotation moves off
    f_ext = model.external_force(model.stress(dn, dt, closed, 0.01 * p.pressure))
    du_pin = np.zeros(model.dofs.n_dof)
    A, f0, st = relax_module._linear_system(model, status, sgn, dn, dt, du_pin=du_pin)
    du = spla.splu(A).solve(f_ext - f0)
    assert not relax_module._rotations_held(model, st, du, du_pin)


def test_the_updated_newton_factor_solves_the_fresh_hessian(packing50):
    """_hessian_lu carries its factor across changes of the stiff sets by rank-one
    updates: after each change (a few contacts, then more than an update takes,
    then back) it factors the Hessian assembled afresh from the sets, and
    solves it as accurately as a fresh sparse LU does."""
    import scipy.sparse as sp

    from pwl.linalg.factor import sparse_lu
    m = build_model(packing50)
    free = np.ones(m.dofs.n_dof, dtype=bool)
    keep = sp.diags(free.astype(float))
    reg = np.where(free, relax_module.NEWTON_REGULARISATION * m.kn.mean(), 1.0)
    rng = np.random.default_rng(6)
    comp, stick = m.dn0 < 0, (m.dn0 < 0) & m.frictional
    factors, ids = {}, []
    for flips in (0, 1, 3, 7, relax_module.HESSIAN_UPDATE + 5, 2, 0):
        for sets in (comp, stick):
            sets[rng.choice(sets.size, size=flips, replace=False)] ^= True
        lu = relax_module._hessian_lu(m, comp, stick, keep, reg, factors)
        ids.append(id(lu))
        H = (m.cn @ sp.diags(np.where(comp, m.kn, 0.0)) @ m.cnT
             + m.ct @ sp.diags(np.where(stick, m.kt, 0.0)) @ m.ctT + sp.diags(reg))
        # the factored matrix is this Hessian, and its solve has a backward error
        # at rounding, as a fresh factorisation's (the flat directions, regularised
        # at 1e-12, make the forward error of either up to 1e-5 of |x|)
        assert abs(lu.matrix() - H).max() <= 1e-14 * abs(H).max()
        b = rng.standard_normal(m.dofs.n_dof)
        for x in (lu.solve(b), sparse_lu(sp.csc_matrix(H)).solve(b)):
            assert np.abs(H @ x - b).max() <= 1e-14 * abs(H).max() * np.abs(x).max()
    # updates keep the factor; a change beyond HESSIAN_UPDATE contacts factorises afresh
    assert ids[1] == ids[2] == ids[3] == ids[0] and ids[4] != ids[3] and ids[5] == ids[4] == ids[6]


def test_a_trial_force_on_the_cone_keeps_its_stick_or_slip_status(packing50):
    """The return mapping of the active-set iteration flips stick/slip only
    beyond ``POLISHABLE`` of the cone (else it cycled on round-off, see
    ``_update_statuses``): trial forces built by hand at given distances
    from the cone, for sticking and sliding contacts, both signs."""
    m = build_model(packing50)
    a = np.flatnonzero(m.frictional & (m.dn0 < 0))[:8]
    slack = relax_module.POLISHABLE * m.force_scale
    dn1 = m.dn0.copy()
    fn = -m.kn[a] * dn1[a]
    # |Ft_trial| - mu Fn: sticking 0.5 and 2 slack out; sliding (+1) 0.5 out, 0.5 and 2 in;
    # sliding (-1) 0.5 out and 0.5 in; sliding (-1) with its trial reversed, 0.5 out
    excess = np.array([0.5, 2.0, 0.5, -0.5, -2.0, 0.5, -0.5, 0.5]) * slack
    side = np.array([1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 1.0])  # sign of the trial Dt
    status = np.full(m.n_contacts, Status.STICK, dtype=np.int8)
    status[a[2:]] = Status.SLIP
    sgn = np.ones(m.n_contacts)
    sgn[a[5:7]] = -1.0
    sgn[a[7]] = -1.0  # slides backwards, its trial now beyond the cone forwards: it turns
    dt_trial = np.zeros(m.n_contacts)
    dt_trial[a] = side * (m.mu[a] * fn + excess) / m.kt[a]  # Ft_trial = -kt dt_trial
    new, s = relax_module._update_statuses(m, status, sgn, dn1, dt_trial)
    want = [Status.STICK, Status.SLIP, Status.SLIP, Status.SLIP, Status.STICK, Status.SLIP, Status.SLIP,
            Status.SLIP]
    assert [Status(int(x)) for x in new[a]] == want
    assert s[a[7]] == 1.0 and s[a[5]] == s[a[6]] == -1.0  # the reversed one turns with its trial


def test_a_contact_at_zero_force_keeps_its_open_or_closed_status(packing50):
    """The same margin for the normal status: a closed contact stays closed up
    to a tension of ``POLISHABLE`` of the mean force and an open one open up
    to that overlap force; beyond it they change (6400 disks at -0.057 P0:
    open, it overlapped by 8e-15; closed and sliding, it pulled by 4e-21)."""
    m = build_model(packing50)
    a = np.flatnonzero(m.frictional & (m.dn0 < 0))[:4]
    slack = relax_module.POLISHABLE * m.force_scale
    fn = np.array([-0.5, -2.0, 0.5, 2.0]) * slack  # closed: pulled a little, more; open: pressed
    status = np.full(m.n_contacts, Status.STICK, dtype=np.int8)
    status[a[2:]] = Status.OPEN
    dn1 = m.dn0.copy()
    dn1[a] = -fn / m.kn[a]
    new, _ = relax_module._update_statuses(m, status, np.ones(m.n_contacts), dn1, np.zeros(m.n_contacts))
    assert [Status(int(x)) for x in new[a]] == [Status.STICK, Status.OPEN, Status.OPEN, Status.STICK]
