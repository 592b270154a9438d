"""The wall loads on the current box (``wall_force="current"``, docs/theory.md "Load and strain").

Each check takes a route of its own to the option's load stiffness
``G = P0 (e_right e_top^T + e_top e_right^T)``:

* finite differences of the total potential energy
  ``Pi(u) = E_springs(u) + pins + P0 (Lx0 + u_right)(Ly0 + u_top) + dsig Lx0 u_top``
  (the potential of the constant pressure P0 on the box area) against the
  model's stiffness and internal force;
* a two-disk frictionless system in a rectangular box solved by hand (springs
  in series along x, two parallel columns along y, the wall forces ``P0 Ly``
  and ``Lx0 dsig + P0 Lx`` on the current box);
* the energy balance per piece and Eq. 27' (``V*^T K S V* + v*^T G v* = gv k``)
  on a frictional run with events, rebalances and a forced instability,
  and ``pwl verify`` on such runs, which fails when run.json names the
  other wall load;
* the default (``"initial"``) unchanged: the model, and a run, are those of
  a model built without the option.
"""
import json
from dataclasses import replace

import numpy as np
import pytest

import pwl
import pwl.path.solver as solver
from pwl.analysis.verify import verify_run
from pwl.errors import PwlInputError
from pwl.path.relax import relax
from pwl.path.runner import resume, run
from pwl.path.solver import RunOptions
from pwl.system.contacts import Status, Wall
from pwl.system.model import build_model
from pwl.system.protocol import sine
from pwl.tolerances import Tolerances

from _forcing import force_tresca_route
from _rundirs import Kill, kill_at

CURRENT = RunOptions(wall_force="current")


def _potential(m, u, dsig, closed, pins):
    """Pi(u) of the module docstring: every closed contact sticking, Dt from dt0."""
    dn = m.dn0 + m.cnT @ u
    dt = m.dt0 + m.ctT @ u
    springs = 0.5 * np.sum(np.where(closed, m.kn * dn ** 2 + m.kt * dt ** 2, 0.0))
    pin = 0.5 * m.pin_stiffness * np.sum(u[pins] ** 2)
    r, t = m.dofs.right, m.dofs.top
    area = (m.lx0 + u[r]) * (m.ly0 + u[t])
    return springs + pin + m.pressure * area + dsig * m.lx0 * u[t]


def test_the_stiffness_and_the_force_are_the_derivatives_of_the_potential_with_p0_area(packing50):
    m = build_model(packing50, wall_force="current")
    closed = m.dn0 < 0
    _, pins, _ = m.structure(closed)
    H = m.elastic_stiffness(closed).toarray()
    rng = np.random.default_rng(4)
    u = 1e-3 * rng.standard_normal(m.dofs.n_dof)
    dsig = 0.1 * m.pressure
    r, t = m.dofs.right, m.dofs.top
    # a disk touching the right wall, one touching the top wall, and the two walls
    p = m.packing
    d_right = int(p.contacts_i[np.flatnonzero((p.contacts_j == Wall.RIGHT) & closed)[0]])
    d_top = int(p.contacts_i[np.flatnonzero((p.contacts_j == Wall.TOP) & closed)[0]])
    dofs = [r, t, int(m.dofs.disk_dof[d_right]), int(m.dofs.disk_dof[d_top]) + 1]
    h = 1e-4
    scale = np.abs(H).max()
    for a in dofs:
        ea = np.zeros(m.dofs.n_dof)
        ea[a] = h
        for b in dofs:
            eb = np.zeros(m.dofs.n_dof)
            eb[b] = h
            fd = (_potential(m, u + ea + eb, dsig, closed, pins) - _potential(m, u + ea - eb, dsig, closed, pins)
                  - _potential(m, u - ea + eb, dsig, closed, pins)
                  + _potential(m, u - ea - eb, dsig, closed, pins)) / (4 * h * h)
            assert fd == pytest.approx(H[a, b], abs=1e-6 * scale), (a, b)
    assert H[r, t] == pytest.approx(m.pressure, rel=1e-12)  # no contact joins the two walls
    # the gradient: internal force minus the load-only f_ext (pins are not forces of the model)
    dn, dt = m.dn0 + m.cnT @ u, m.dt0 + m.ctT @ u
    grad = m.internal_force(dn, dt, closed, u) - m.external_force(dsig)
    for a in dofs:
        ea = np.zeros(m.dofs.n_dof)
        ea[a] = h
        fd = (_potential(m, u + ea, dsig, closed, []) - _potential(m, u - ea, dsig, closed, [])) / (2 * h)
        assert fd == pytest.approx(grad[a], abs=1e-7 * np.abs(grad).max()), a
    # the initial-box model lacks exactly G
    H0 = build_model(packing50).elastic_stiffness(closed).toarray()
    G = np.zeros_like(H0)
    G[r, t] = G[t, r] = m.pressure
    assert np.abs(H - H0 - G).max() <= 1e-15 * scale


def _two_disks(p0=2e-3, kn=1.0):
    """Two frictionless unit disks side by side in a box they touch on all four walls, in exact equilibrium
    at P0: the x chain (left wall, disk 0, disk 1, right wall) carries P0 Ly0 through three springs, each
    disk's column (bottom, disk, top) P0 Lx0 / 2 through two."""
    dx = dy = 0.0
    for _ in range(200):  # the overlaps fix the box and the box the overlaps: a contraction
        lx, ly = 4.0 - 3 * dx, 2.0 - 2 * dy
        dx, dy = p0 * ly / kn, p0 * lx / (2 * kn)
    lx, ly = 4.0 - 3 * dx, 2.0 - 2 * dy
    L, R, B, T = (int(w) for w in (Wall.LEFT, Wall.RIGHT, Wall.BOTTOM, Wall.TOP))
    return pwl.Packing(
        positions=np.array([[1.0 - dx, 1.0 - dy], [3.0 - 2 * dx, 1.0 - dy]]), radii=np.ones(2),
        rattler=np.zeros(2, dtype=bool), box=pwl.Box(0.0, lx, 0.0, ly),
        material=pwl.Material(kn=kn, kt=0.5, mu=0.0, mu_wall=0.0), pressure=p0,
        contacts_i=np.array([0, 0, 0, 0, 1, 1, 1], dtype=np.int64),
        contacts_j=np.array([1, L, B, T, R, B, T], dtype=np.int64),
        dn=np.array([-dx, -dx, -dy, -dy, -dx, -dy, -dy]), dt=np.zeros(7))


@pytest.mark.parametrize("wall_force", ["initial", "current"])
def test_two_disks_follow_the_hand_solved_response(wall_force):
    """By hand: the x chain has compliance 3/Kn, the two y columns together 1/Kn; the walls carry
    ``dF_right = P0 du_top`` (current box) and ``dF_top = Lx0 dsig + P0 du_right``, so
    ``du_top = -(Lx0 dsig / Kn) / (1 - 3 P0^2/Kn^2)``, ``du_right = -3 P0 du_top / Kn``
    (``du_right = 0``, ``du_top = -Lx0 dsig / Kn`` on the initial box)."""
    p = _two_disks()
    kn, p0, lx0, ly0 = p.material.kn, p.pressure, p.box.lx, p.box.ly
    dsig = 0.3 * p0
    result = run(p, pwl.points([0.0, 0.3]).absolute(p0), options=RunOptions(wall_force=wall_force))
    assert result.summary["finished"] and set(result.summary["counts"]) <= {"reversal"}  # no status change
    last = result.pieces[-1]
    if wall_force == "current":
        uy = -(lx0 * dsig / kn) / (1 - 3 * p0 ** 2 / kn ** 2)
        ux = -3 * p0 * uy / kn
    else:
        uy, ux = -lx0 * dsig / kn, 0.0
    assert last["dly"] == pytest.approx(uy, rel=1e-12)
    assert last["dlx"] == pytest.approx(ux, rel=1e-9, abs=1e-15 * abs(uy))
    assert last["gamma1"] == pytest.approx(ux / lx0 - uy / ly0, rel=1e-12)
    assert last["k"] == pytest.approx(dsig / (ux / lx0 - uy / ly0), rel=1e-12)
    # the stored energy: the springs' plus P0 du_right du_top; the work is the load-only f_ext's
    e_springs = 0.5 * kn * (3 * (p0 * ly0 / kn + p0 * uy / kn * (wall_force == "current")) ** 2
                            + 4 * ((p0 * lx0 + lx0 * dsig + p0 * ux) / (2 * kn)) ** 2)
    stored = e_springs + (p0 * ux * uy if wall_force == "current" else 0.0)
    assert last["elastic_energy1"] == pytest.approx(stored, rel=1e-10)
    work = -p0 * ly0 * ux - lx0 * (p0 + dsig / 2) * uy
    assert last["work"] == pytest.approx(work, rel=1e-10)
    assert result.summary["energy_balance_error"] == pytest.approx(0.0, abs=1e-12)


@pytest.fixture(scope="module")
def current_run(packing50, tmp_path_factory):
    d = tmp_path_factory.mktemp("current") / "run"
    result = run(packing50, sine(0.2 * packing50.pressure, 1), outdir=d, options=CURRENT)
    return d, result


def test_the_energy_balance_and_eq27_hold_per_piece(current_run, packing50):
    d, result = current_run
    s = result.summary
    assert s["finished"] and s["counts"].get("stick_to_slip", 0) > 3 and s["counts"].get("open", 0) > 0
    e0 = s["elastic_energy0"]
    prev_w = prev_d = 0.0
    m = build_model(packing50, wall_force="current")
    for row in result.pieces:
        dw, dd = row["work"] - prev_w, row["dissipated"] - prev_d
        assert dw - (row["elastic_energy1"] - row["elastic_energy0"]) - dd == pytest.approx(0.0, abs=1e-12 * e0)
        prev_w, prev_d = row["work"], row["dissipated"]
        # Eq. 27' with the load stiffness: d/dgamma of (c K D + G u) . v* = gv k
        assert row["vksv"] == pytest.approx(row["gv"] * row["k"], rel=1e-9)
        # the stored energy is not the springs' alone: P0 dlx dly is in it
        assert m.load_energy(np.where(np.arange(m.dofs.n_dof) == m.dofs.right, row["dlx"],
                                      np.where(np.arange(m.dofs.n_dof) == m.dofs.top, row["dly"], 0.0))) \
            == pytest.approx(packing50.pressure * row["dlx"] * row["dly"], rel=1e-15)
    assert abs(s["energy_balance_error"]) < 1e-12
    assert s["max_residual"] < 1e-9


def test_the_option_moves_the_path_and_the_default_is_the_model_without_it(current_run, packing50):
    _, cur = current_run
    ini = run(packing50, sine(0.2 * packing50.pressure, 1))
    default = run(packing50, sine(0.2 * packing50.pressure, 1), options=RunOptions(wall_force="initial"))
    assert [r["gamma1"] for r in ini.pieces] == [r["gamma1"] for r in default.pieces]
    # the term is P0 times the wall displacements: of order P0/Kn of the strain, not zero
    g_cur = max(abs(r["gamma1"]) for r in cur.pieces)
    g_ini = max(abs(r["gamma1"]) for r in ini.pieces)
    assert 1e-5 < abs(g_cur / g_ini - 1) < 0.1


def test_verify_passes_and_checks_the_recorded_option(current_run, tmp_path):
    d, _ = current_run
    assert json.loads((d / "run.json").read_text())["options"]["wall_force"] == "current"
    report = verify_run(d, recompute=False)
    assert report.ok, report.first_failure
    # the same logs read as a run on the initial box: the checkpoint is not in its equilibrium
    import shutil
    e = tmp_path / "edited"
    shutil.copytree(d, e)
    meta = json.loads((e / "run.json").read_text())
    meta["options"]["wall_force"] = "initial"
    (e / "run.json").write_text(json.dumps(meta))
    report = verify_run(e, recompute=False)
    assert not report.ok
    failed = {name for name, ok, _ in report.checks if not ok}
    assert {"equilibrium", "energy_balance"} <= failed


def test_a_resumed_run_keeps_the_option(packing50, tmp_path):
    proto = sine(0.2 * packing50.pressure, 1)
    opts = replace(CURRENT, checkpoint_every=4)
    run(packing50, proto, outdir=tmp_path / "a", options=opts)

    killer = kill_at(11)

    with pytest.raises(Kill):
        run(packing50, proto, outdir=tmp_path / "b", options=opts, progress=killer)
    resume(tmp_path / "b")
    for name in ("events.csv", "pieces.csv", "cycles.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    report = verify_run(tmp_path / "b")
    assert report.ok, report.first_failure


def test_rebalances_and_a_forced_instability_keep_the_balance(packing50, monkeypatch, tmp_path):
    real = solver.resolve
    calls = {"n": 0}

    def flaky(*args, **kw):
        res = real(*args, **kw)
        calls["n"] += 1
        if calls["n"] == 6:  # no consistent set at the sixth event: the solver relaxes
            return replace(res, solved=False, reason="forced by the test")
        return res

    monkeypatch.setattr(solver, "resolve", flaky)
    opts = replace(CURRENT, tolerances=Tolerances(rebalance=0.0))
    result = run(packing50, sine(0.2 * packing50.pressure, 1), outdir=tmp_path / "r", options=opts)
    s = result.summary
    assert s["instabilities"] == 1 and s["counts"].get("rebalance", 0) > 0
    assert s["finished"] and abs(s["energy_balance_error"]) < 1e-9 and s["max_residual"] < 1e-9
    report = verify_run(tmp_path / "r", recompute=False)
    assert report.ok, report.first_failure


@pytest.mark.parametrize("route", ["active_set", "tresca"])
def test_relax_lands_on_an_equilibrium_of_the_current_box(packing50, monkeypatch, route):
    """As test_relax.py's check, with the potential ``E - f.u`` of the dead load replaced by Pi of the
    module docstring (P0 on the current box area) and the residual formed by hand."""
    if route == "tresca":
        calls = force_tresca_route(monkeypatch)
    states = []
    run(packing50, sine(0.2 * packing50.pressure, 0.25), options=CURRENT, progress=states.append)
    s = states[-1]
    weak = replace(packing50, material=replace(packing50.material, mu=0.6 * packing50.material.mu))
    m = build_model(weak, wall_force="current")
    jump = relax(m, s.u, s.dt, s.status, s.sgn, s.dsig, 1.0, 0.0)
    assert jump is not None
    if route == "tresca":
        assert calls == [False, True]  # the polish started from the Tresca statuses
    r, t = m.dofs.right, m.dofs.top
    dn1 = m.dn0 + m.cnT @ jump.u
    cl = jump.status != Status.OPEN
    f = m.cn @ np.where(cl, m.kn * dn1, 0.0) + m.ct @ np.where(cl, m.kt * jump.dt, 0.0)
    walls = np.zeros(m.dofs.n_dof)  # P0 Ly and Lx0 (P0 + dsig) + P0 dLx on the current box
    walls[r] = -m.pressure * (m.ly0 + jump.u[t])
    walls[t] = -m.lx0 * (m.pressure + jump.dsig) - m.pressure * jump.u[r]
    assert np.abs(f - walls).max() < 1e-9 * m.force_scale
    # without the load stiffness that state is off equilibrium by P0 times the wall displacement
    assert np.abs(f - m.external_force(jump.dsig)).max() > 1e-6 * m.force_scale

    def pi(u, dt, status):
        dn = m.dn0 + m.cnT @ u
        c = status != Status.OPEN
        e = 0.5 * np.sum(np.where(c, m.kn * dn ** 2 + m.kt * dt ** 2, 0.0))
        return e + m.pressure * (m.lx0 + u[r]) * (m.ly0 + u[t]) + jump.dsig * m.lx0 * u[t]

    assert jump.released == pytest.approx(pi(s.u, s.dt, s.status) - pi(jump.u, jump.dt, jump.status), rel=1e-9)
    assert jump.released > 0


def test_bad_wall_force_is_a_clear_error(packing50):
    with pytest.raises(PwlInputError, match="wall_force"):
        pwl.run(packing50, amplitude=0.2, cycles=1, wall_force="final")
    with pytest.raises(PwlInputError, match="stress-control option"):
        pwl.run(packing50, amplitude=1e-4, cycles=1, control="strain", wall_force="current")
    with pytest.raises(PwlInputError, match="wall_force"):
        build_model(packing50, wall_force="box")


def test_the_api_and_the_report_name_the_option(packing50, tmp_path):
    r = pwl.run(packing50, amplitude=0.2, cycles=0.25, wall_force="current", outdir=tmp_path / "r")
    assert r.summary["options"]["wall_force"] == "current"
    from pwl.analysis.report import write_report
    write_report(tmp_path / "r")
    assert "wall loads on the current box" in (tmp_path / "r" / "report.md").read_text()


def test_the_cli_option_is_recorded_verified_and_refused_where_it_does_not_apply(packing50, tmp_path, capsys):
    from pwl.cli.main import main
    f = tmp_path / "p.json"
    pwl.save_packing(packing50, f)
    d = tmp_path / "run"
    assert main(["run", str(f), "--amplitude", "0.2", "--cycles", "0.5", "--wall-force", "current", "-q",
                 "-o", str(d)]) == 0
    assert json.loads((d / "run.json").read_text())["options"]["wall_force"] == "current"
    assert main(["verify", str(d), "--quick"]) == 0
    capsys.readouterr()
    # under strain control, and beside --resume (which keeps run.json's), a one-line error, exit 2
    assert main(["run", str(f), "--control", "strain", "--amplitude", "1e-4", "--wall-force", "current", "-q",
                 "-o", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "wall_force" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main(["run", "--resume", str(d), "--wall-force", "current"]) == 2
    assert "--wall-force" in capsys.readouterr().err


def test_check_reference_refuses_a_run_on_the_current_box(current_run):
    from pwl.validation.branch import check_reference
    d, _ = current_run
    with pytest.raises(PwlInputError, match="initial box only"):
        check_reference(d)
