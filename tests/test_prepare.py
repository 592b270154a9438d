"""Packing preparation: the issue's acceptance check, redone independently.

The check reads the written JSON with plain :func:`json.load` (not pwl's
loader) and recomputes gaps, forces and balances from the positions, radii,
walls and ``kn`` alone with code written here (not :mod:`pwl.system.geometry`), so a
sign or convention error shared by pwl's modules cannot hide itself.

Tolerances
----------
``DN_TOL = 1e-12`` mean radii for written ``dn`` against the recomputed gap:
coordinates are at most ~40 mean radii (400 disks), whose ulp is ~7e-15, and
two different but correct evaluations of ``hypot(dx, dy) - r_i - r_j`` differ
by a few ulp (~1e-14), so 1e-12 leaves a margin of ~100.  It is also tight
enough to matter: a force error ``kn * 1e-12`` is ~4e-10 of the mean contact
force (~2.5e-3 kn at P0 = 1e-3 kn), below the 1e-9 balance tolerance, so the
written ``dn`` and the geometry give the same equilibrium verdict.

``BALANCE_TOL = 1e-9`` of the mean contact force: the issue's acceptance
criterion (and ``Tolerances.equilibrium``).
"""
import importlib
import json
import math
import time

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

import pwl
from pwl.cli.main import main as cli_main
from pwl.errors import PwlInputError, SolverError
from pwl.system.contacts import find_rattlers
from pwl.system.packing import Box
from pwl.tolerances import DEFAULT

DN_TOL = 1e-12          # in mean radii, see the module docstring
BALANCE_TOL = 1e-9      # of the mean contact force
GAP_CUTOFF = 0.1        # documented potential-contact cutoff, in mean radii
WALLS = ("left", "right", "bottom", "top")
WALL_NORMAL = {"left": (1.0, 0.0), "right": (-1.0, 0.0), "bottom": (0.0, 1.0), "top": (0.0, -1.0)}


# ----------------------------------------------------------------------------
# independent recomputation from the JSON document
# ----------------------------------------------------------------------------

def _geometry(doc):
    box = doc["box"]
    x = np.array([[d["x"], d["y"]] for d in doc["disks"]], dtype=float)
    r = np.array([d["r"] for d in doc["disks"]], dtype=float)
    rattler = np.array([d.get("rattler", False) for d in doc["disks"]], dtype=bool)
    return box, x, r, rattler


def _wall_gap(box, xi, ri, wall):
    """Distance from the centre to the wall minus the radius."""
    return {"left": xi[0] - box["x_left"] - ri,
            "right": box["x_right"] - xi[0] - ri,
            "bottom": xi[1] - box["y_bottom"] - ri,
            "top": box["y_top"] - xi[1] - ri}[wall]


def _gap_and_normal(box, x, r, i, j):
    """Gap of contact (i, j) and the unit normal pointing from j to i."""
    if isinstance(j, str):
        return _wall_gap(box, x[i], r[i], j), WALL_NORMAL[j]
    dx, dy = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
    dist = math.sqrt(dx * dx + dy * dy)
    return dist - r[i] - r[j], (dx / dist, dy / dist)


def _all_gaps_brute_force(box, x, r):
    """Every disk pair and disk-wall gap, O(N^2): {(i, j): gap}."""
    n = r.size
    gaps = {}
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
            gaps[(i, j)] = math.sqrt(dx * dx + dy * dy) - r[i] - r[j]
        for w in WALLS:
            gaps[(i, w)] = _wall_gap(box, x[i], r[i], w)
    return gaps


def _balance(doc, dn_of):
    """Net force on every disk and total normal force on each wall.

    ``dn_of[a]`` is the normal elongation used for contact ``a``; the force is
    ``Fn = -kn dn`` for ``dn < 0``, pushing i away from j along the normal.
    """
    box, x, r, _ = _geometry(doc)
    kn = doc["material"]["kn"]
    net = np.zeros_like(x)
    wall_load = dict.fromkeys(WALLS, 0.0)
    forces = []
    for a, c in enumerate(doc["contacts"]):
        i, j = c["i"], c["j"]
        _, (nx_, ny_) = _gap_and_normal(box, x, r, i, j)
        fn = -kn * dn_of[a] if dn_of[a] < 0 else 0.0
        if fn > 0:
            forces.append(fn)
        net[i] += (fn * nx_, fn * ny_)
        if isinstance(j, str):
            wall_load[j] += fn
        else:
            net[j] -= (fn * nx_, fn * ny_)
    return net, wall_load, float(np.mean(forces))


def independent_check(doc):
    """The issue's acceptance check on a packing JSON document (plain dict)."""
    assert doc["format"] == "pwl.packing"
    box, x, r, rattler = _geometry(doc)
    n = r.size
    mean_r = float(r.mean())
    p0 = doc["pressure"]
    lx, ly = box["x_right"] - box["x_left"], box["y_top"] - box["y_bottom"]
    contacts = doc["contacts"]

    # --- gaps: written dn against the geometry, all dt zero, no duplicates
    gap = np.array([_gap_and_normal(box, x, r, c["i"], c["j"])[0] for c in contacts])
    written = np.array([c["dn"] for c in contacts])
    assert np.abs(written - gap).max() <= DN_TOL * mean_r
    assert all(c["dt"] == 0 for c in contacts)
    keys = [(c["i"], c["j"]) if isinstance(c["j"], str) else tuple(sorted((c["i"], c["j"])))
            for c in contacts]
    assert len(set(keys)) == len(keys)

    # --- equilibrium from the recomputed gaps, and from the written dn
    for dn_of in (gap, written):
        net, wall_load, mean_f = _balance(doc, dn_of)
        tol = BALANCE_TOL * mean_f
        assert np.abs(net[~rattler]).max() <= tol
        assert abs(wall_load["right"] - p0 * ly) <= tol
        assert abs(wall_load["top"] - p0 * lx) <= tol
        # the fixed walls carry the reactions; each disk's residual is <= tol,
        # so the sum over the non-rattlers is <= n tol
        assert abs(wall_load["left"] - p0 * ly) <= n * tol
        assert abs(wall_load["bottom"] - p0 * lx) <= n * tol

    # --- rattlers: no overlap with anything (brute force over all bodies)
    every = _all_gaps_brute_force(box, x, r)
    for (i, j), g in every.items():
        if rattler[i] or (not isinstance(j, str) and rattler[j]):
            assert g >= 0, f"rattler overlap in pair {(i, j)}: {g!r}"
    # every non-rattler is held by at least two closed contacts
    held = np.zeros(n, dtype=int)
    for (i, j), g in every.items():
        if g < 0:
            held[i] += 1
            if not isinstance(j, str):
                held[j] += 1
    assert (held[~rattler] >= 2).all()

    # --- potential contacts: complete below the cutoff, nothing at/above it
    cutoff = GAP_CUTOFF * mean_r
    eps = DN_TOL * mean_r  # pairs within round-off of the cutoff may go either way
    listed = set(keys)
    missing = [k for k, g in every.items() if g < cutoff - eps and k not in listed]
    assert not missing, f"pairs below the gap cutoff not listed: {missing[:5]}"
    extra = [k for k, g in zip(keys, gap) if g >= cutoff + eps]
    assert not extra, f"listed contacts at or above the gap cutoff: {extra[:5]}"
    assert all(k in every for k in listed)  # no contact with an unknown body


def _saved_doc(packing, tmp_path, name="p.json"):
    path = tmp_path / name
    pwl.save_packing(packing, path)
    with open(path, encoding="utf-8") as fh:
        return json.load(fh), path


@pytest.fixture(scope="module")
def packing60():
    return pwl.prepare(60, seed=1)


@pytest.mark.parametrize("fixture", ["packing60", "packing30", "packing50"])
def test_acceptance_check_small(fixture, request, tmp_path):
    packing = request.getfixturevalue(fixture)
    doc, _ = _saved_doc(packing, tmp_path)
    independent_check(doc)
    assert doc["meta"]["options"]["gap_cutoff"] == GAP_CUTOFF  # the documented default
    assert any(c["dn"] > 0 for c in doc["contacts"]), "open potential contacts are written"


@pytest.mark.slow
def test_acceptance_check_400(tmp_path):
    t0 = time.perf_counter()
    packing = pwl.prepare(400, seed=1)
    elapsed = time.perf_counter() - t0
    doc, _ = _saved_doc(packing, tmp_path)
    independent_check(doc)
    # the issue asks for < 30 s on a quiet 2-core machine; leave room for a loaded one
    assert elapsed < 60, f"prepare(400) took {elapsed:.1f} s"


# ----------------------------------------------------------------------------
# determinism
# ----------------------------------------------------------------------------

def test_same_seed_gives_identical_file(tmp_path):
    once, again = pwl.prepare(30, seed=3), pwl.prepare(30, seed=3)
    _, a = _saved_doc(once, tmp_path, "a.json")
    _, b = _saved_doc(again, tmp_path, "b.json")
    assert a.read_bytes() == b.read_bytes()


def test_different_seed_gives_different_positions(packing30):
    other = pwl.prepare(30, seed=4)
    assert not np.array_equal(other.positions, packing30.positions)
    assert not np.array_equal(other.radii, packing30.radii)


# ----------------------------------------------------------------------------
# options
# ----------------------------------------------------------------------------

@pytest.mark.parametrize("args, kwargs, field", [
    ((0,), {}, "n_disks"),
    ((10,), {"pressure": -1.0}, "pressure"),
    ((10,), {"polydispersity": 1.5}, "polydispersity"),
])
def test_invalid_options_name_the_field(args, kwargs, field):
    with pytest.raises(PwlInputError) as err:
        pwl.prepare(*args, **kwargs)
    assert err.value.field == field
    assert field in str(err.value)


@pytest.mark.parametrize("fixture", ["packing30", "packing50"])
def test_radii_in_range_default(fixture, request):
    packing = request.getfixturevalue(fixture)
    p, r = 0.2, 1.0
    assert ((1 - p) * r <= packing.radii).all() and (packing.radii <= (1 + p) * r).all()


def test_radii_in_range_custom():
    packing = pwl.prepare(12, seed=5, radius=2.0, polydispersity=0.1)
    assert (1.8 <= packing.radii).all() and (packing.radii <= 2.2).all()
    assert np.unique(packing.radii).size == packing.radii.size


# ----------------------------------------------------------------------------
# Newton polish: the wall-consistent phase, the error on failure, BLAS threads
# ----------------------------------------------------------------------------

_prepare_mod = importlib.import_module("pwl.build.prepare")  # pwl.prepare is the function


@pytest.fixture(scope="module")
def minimised25():
    """The L-BFGS state of prepare(25, seed=1), before the polish."""
    opts = _prepare_mod.PrepareOptions(n_disks=25, seed=1)
    radii, pos, box_len = _prepare_mod._initial_state(opts)
    pos, lx, ly, _ = _prepare_mod._lbfgs(radii, pos, box_len, opts, None)
    return pos, radii, Box(0.0, float(lx), 0.0, float(ly)), opts


def test_wall_consistent_steps_reach_the_target(minimised25):
    pos, radii, box, opts = minimised25
    x, bx, rattler, rel, ok = _prepare_mod._polish_steps(pos, box, radii, opts, DEFAULT, 50, True)
    assert ok and rel <= DEFAULT.prepare_residual
    assert bx.x_left == 0.0 and bx.y_bottom == 0.0
    assert not np.array_equal(x, pos)


def test_wall_consistent_step_moves_walls_by_representable_amounts(minimised25):
    pos, radii, box, opts = minimised25
    i, j = _prepare_mod._closed_set(pos, radii, box, 0.0)
    rattler = find_rattlers(radii.size, i, j, np.ones(i.size, bool))
    live = ~rattler[i] & ((j < 0) | ~rattler[np.maximum(j, 0)])
    i, j, act = i[live], j[live], ~rattler
    grad, hess, _ = _prepare_mod.newton_system(pos, radii, box, i, j, opts.kn, opts.pressure, act)
    nd = 2 * int(act.sum())
    step = _prepare_mod._wall_consistent_step(hess, grad, box, nd)
    full = np.linalg.solve(hess.toarray(), -grad)
    for wall, k in ((box.x_right, -2), (box.y_top, -1)):
        assert (wall + step[k]) - wall == step[k]  # applied exactly: no rounding left over
        assert step[k] == pytest.approx(full[k], rel=1e-6)
    # the disk part solves the disk rows for the applied wall move
    h = hess.toarray()
    np.testing.assert_allclose(h[:nd, :nd] @ step[:nd] + h[:nd, nd:] @ step[nd:], -grad[:nd],
                               atol=1e-12 * np.abs(grad).max())


def test_polish_continues_with_wall_consistent_steps_when_plain_ones_stop(minimised25):
    """Two plain steps end above the target; the polish finishes with phase 2."""
    pos, radii, box, opts = minimised25
    *_, rel_plain, ok = _prepare_mod._polish_steps(pos, box, radii, opts, DEFAULT, 2, False)
    assert not ok
    x, bx, rattler, rel = _prepare_mod._newton_polish(pos, radii, box, opts, DEFAULT, max_iter=2)
    assert rel <= DEFAULT.prepare_residual and rattler is not None


def test_polish_that_cannot_converge_raises_solver_error(minimised25):
    pos, radii, box, opts = minimised25
    with pytest.raises(SolverError) as err:
        _prepare_mod._newton_polish(pos, radii, box, opts, DEFAULT, max_iter=1)
    msg = str(err.value)
    assert "prepare_residual" in msg and "try another seed" in msg


def test_cli_reports_a_failed_polish_without_traceback(monkeypatch, tmp_path, capsys):
    real = _prepare_mod._newton_polish
    monkeypatch.setattr(_prepare_mod, "_newton_polish",
                        lambda *a, **k: real(*a, **{**k, "max_iter": 1}))
    code = cli_main(["prepare", "--disks", "25", "--seed", "1", "-o", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert code != 0 and "Newton polish did not reach" in err and "Traceback" not in err
    assert not (tmp_path / "p.json").exists()


def test_serial_blas_rule_is_the_one_thread_packing(monkeypatch):
    """Above SERIAL_BLAS_ABOVE variables prepare runs BLAS on one thread."""
    with threadpool_limits(1, user_api="blas"):
        one_thread = pwl.prepare(25, seed=1)
    monkeypatch.setattr(_prepare_mod, "SERIAL_BLAS_ABOVE", 0)
    ruled = pwl.prepare(25, seed=1)
    assert np.array_equal(ruled.positions, one_thread.positions)
    assert np.array_equal(ruled.dn, one_thread.dn) and ruled.box == one_thread.box
