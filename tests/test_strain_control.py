"""Strain control against stress control: one quasi-static path, two linear systems.

On a monotone first loading (stiffness > 0) the stress-controlled and the
strain-controlled runs must pass through the same states: the same status
changes in the same order, at the same (dsig, gamma).  The two runs solve
different systems (the top wall's row is an equilibrium equation in one and
a kinematic constraint in the other), so this is an independent check of
both.
"""
import numpy as np
import pytest

from pwl.path.runner import run
from pwl.path.solver import RunOptions
from pwl.system.protocol import turning_points

from _packings import prepared


def test_monotone_loading_same_path_under_both_controls(packing50):
    p = packing50
    stress = run(p, turning_points([0.0, 0.2 * p.pressure]))
    eps_end = -stress.pieces[-1]["dly"] / p.box.ly
    strain = run(p, turning_points([0.0, eps_end]), options=RunOptions(control="strain"))
    a = [(e["kind"], e["contact"]) for e in stress.events]
    b = [(e["kind"], e["contact"]) for e in strain.events]
    assert len(a) > 3
    assert a == b
    for ea, eb in zip(stress.events, strain.events):
        assert eb["dsig"] == pytest.approx(ea["dsig"], rel=1e-8, abs=1e-12 * p.pressure)
        assert eb["gamma"] == pytest.approx(ea["gamma"], rel=1e-8)
    ka = np.array([r["k"] for r in stress.pieces])
    kb = np.array([r["k"] for r in strain.pieces])
    np.testing.assert_allclose(kb, ka, rtol=1e-8)
    assert strain.pieces[-1]["dsig1"] == pytest.approx(0.2 * p.pressure, rel=1e-8)
    assert abs(strain.summary["energy_balance_error"]) < 1e-9
    assert strain.summary["max_residual"] < 1e-9


def test_strain_control_cycles_and_verifies(packing50, tmp_path):
    from pwl.analysis.verify import verify_run
    from pwl.system.protocol import sine
    p = packing50
    out = tmp_path / "strain"
    result = run(p, sine(2e-4, 1), outdir=out, options=RunOptions(control="strain"))
    assert result.summary["finished"]
    assert result.summary["counts"].get("stick_to_slip", 0) > 0
    report = verify_run(out)
    assert report.ok, report.first_failure


def test_strain_control_passes_a_stress_peak_where_stress_control_stops():
    """Beyond ~2 P0 stress control meets an instability it cannot leave by a small
    relaxation and ends the run (logged, no traceback); strain control follows the
    path through a piece of negative stiffness.  (The 50-disk seed-3 packing: the
    seed-1 one of the other tests reaches no peak by eps = 1e-2, and on the
    seed-2 one the relaxation finds no equilibrium at eps = 7.2e-3: README,
    Known limitations.)"""
    from pwl.system.protocol import turning_points
    p = prepared(50, seed=3)
    stress = run(p, turning_points([0.0, 3 * p.pressure]))
    assert stress.summary["finished"] and stress.summary["failure"]
    assert stress.events[-1]["kind"] == "failure"
    strain = run(p, turning_points([0.0, 1e-2]), options=RunOptions(control="strain"))
    assert strain.summary["finished"] and not strain.summary["failure"]
    assert min(r["k"] for r in strain.pieces) < 0
    assert max(r["dsig1"] for r in strain.pieces) > stress.pieces[-1]["dsig1"]
    assert abs(strain.summary["energy_balance_error"]) < 1e-9
