"""pwl.build.equilibrate: a perturbed prepared packing back to exact equilibrium."""
import argparse
from dataclasses import replace

import numpy as np
import pytest

import pwl
from pwl.build.equilibrate import equilibrate
from pwl.cli.interop import add_equilibrate
from pwl.errors import PwlInputError
from pwl.io import load_packing, save_packing

from _packings import prepared

NOISE = 1e-6


@pytest.fixture(scope="module")
def base():
    return prepared(40, seed=1)


@pytest.fixture(scope="module")
def perturbed(base):
    rng = np.random.default_rng(7)
    noise = NOISE * base.radii.mean() * rng.standard_normal(base.positions.shape)
    noise[base.rattler] = 0.0
    return replace(base, positions=base.positions + noise, dt=np.full(base.n_contacts, 1e-7))


def _plain_residual(p):
    """Independent force balance from positions only (plain numpy, no pwl geometry)."""
    x, r, b, kn = p.positions, p.radii, p.box, p.material.kn
    f = np.zeros_like(x)
    fr = ft = 0.0
    forces = []
    for a, c in zip(p.contacts_i, p.contacts_j):
        if c >= 0:
            d = x[a] - x[c]
            dist = np.sqrt(d @ d)
            ov = r[a] + r[c] - dist
            if ov > 0:
                f[a] += kn * ov * d / dist
                f[c] -= kn * ov * d / dist
                forces.append(kn * ov)
            continue
        gap = {-1: x[a, 0] - b.x_left, -2: b.x_right - x[a, 0],
               -3: x[a, 1] - b.y_bottom, -4: b.y_top - x[a, 1]}[int(c)] - r[a]
        if gap < 0:
            fn = -kn * gap
            forces.append(fn)
            f[a] += fn * np.array({-1: (1, 0), -2: (-1, 0), -3: (0, 1), -4: (0, -1)}[int(c)])
            fr += fn if c == -2 else 0.0
            ft += fn if c == -4 else 0.0
    mean = np.mean(forces)
    walls = max(abs(fr - p.pressure * b.ly), abs(ft - p.pressure * b.lx))
    return max(np.abs(f[~p.rattler]).max(), walls) / mean


def test_equilibrate_restores_exact_equilibrium(base, perturbed):
    out, info = equilibrate(perturbed)
    assert 1e-5 < info["residual_before"] < 1e-1
    assert info["residual_after"] <= 1e-10
    assert _plain_residual(out) <= 1e-9
    # the displacement is of the order of the perturbation
    assert 0.1 * NOISE < info["max_displacement"] < 100 * NOISE
    # identity: same disks, same potential contacts
    assert np.array_equal(out.radii, perturbed.radii)
    assert np.array_equal(out.contacts_i, perturbed.contacts_i)
    assert np.array_equal(out.contacts_j, perturbed.contacts_j)
    assert out.box.x_left == perturbed.box.x_left and out.box.y_bottom == perturbed.box.y_bottom
    # frictionless equilibrium: dt reset and reported
    assert np.all(out.dt == 0) and info["dt_reset"] == perturbed.n_contacts
    assert out.meta["equilibrate"]["residual_after"] == info["residual_after"]
    # close to the original equilibrium (it is the same minimum)
    assert np.abs(out.positions - base.positions).max() < 100 * NOISE * base.radii.mean()


def test_equilibrated_packing_runs_and_verifies(perturbed, tmp_path):
    from pwl.analysis.verify import verify_run
    from pwl.path.runner import run
    from pwl.system.protocol import sine
    out, _ = equilibrate(perturbed)
    res = run(out, sine(0.1 * out.pressure, cycles=1), outdir=tmp_path / "run")
    assert res.summary["finished"]
    report = verify_run(tmp_path / "run")
    assert report.ok, report.first_failure


def test_gross_perturbation_is_refused(base):
    x = base.positions.copy()
    k = int(np.flatnonzero(~base.rattler)[5])
    x[k, 0] += 0.5 * base.radii[k]
    with pytest.raises(PwlInputError, match="not a near-equilibrium state"):
        equilibrate(replace(base, positions=x))


def test_bad_bound(perturbed):
    with pytest.raises(PwlInputError, match="max_displacement"):
        equilibrate(perturbed, max_displacement=-1.0)


def test_cli(perturbed, tmp_path, capsys):
    src, dst = tmp_path / "in.json", tmp_path / "out.json"
    save_packing(perturbed, src)
    parser = argparse.ArgumentParser()
    add_equilibrate(parser.add_subparsers())
    args = parser.parse_args(["equilibrate", str(src), "-o", str(dst)])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "residual before" in text and "after" in text and "dt of" in text
    assert load_packing(dst).meta["equilibrate"]["residual_after"] <= 1e-10
    args = parser.parse_args(["equilibrate", str(src), "-o", str(dst), "--max-displacement", "1e-9"])
    with pytest.raises(PwlInputError):
        args.func(args)


def test_run_refuses_a_packing_out_of_equilibrium_and_names_equilibrate(tmp_path, capsys):
    from pwl.cli.main import main
    from pwl.path.runner import run
    from pwl.system.protocol import sine
    p = prepared(30, seed=3)
    bad = replace(p, dn=p.dn * (1 + 1e-6 * np.arange(p.n_contacts) / p.n_contacts))
    with pytest.raises(PwlInputError, match="pwl equilibrate"):
        run(bad, sine(0.2 * p.pressure, 1))
    path = tmp_path / "bad.json"
    pwl.save_packing(bad, path)
    assert main(["run", str(path), "-q", "-o", str(tmp_path / "r")]) == 2
    assert "pwl equilibrate" in capsys.readouterr().err
