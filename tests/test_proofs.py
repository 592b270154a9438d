"""The symbolic proofs in ``proofs/``: all hold, ``python -m proofs`` passes, and each
proof fails when one of the formulas it uses is altered."""
from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest
import sympy as sp

import proofs
from proofs import eq05_08, eq15, eq17, eq18_27, eq28_30, fig3

ROOT = Path(__file__).resolve().parents[1]


def _failed(results):
    return [(label, text) for label, ok, text in results if not ok]


def _ok(results, label):
    """Verdict of the entry whose label is ``label`` (exactly one must exist)."""
    hits = [ok for lab, ok, _ in results if lab == label]
    assert len(hits) == 1, f"{label!r} not reported exactly once: {[r[0] for r in results]}"
    return hits[0]


def _shape(results):
    assert results, "check() returned nothing"
    for entry in results:
        assert isinstance(entry, tuple) and len(entry) == 3
        label, ok, text = entry
        assert isinstance(label, str) and isinstance(ok, bool) and isinstance(text, str)


@pytest.fixture(scope="module")
def results():
    return {name: importlib.import_module(f"proofs.{name}").check() for name in proofs.MODULES}


# --------------------------------------------------------------------------- all hold


def test_modules_listed():
    assert proofs.MODULES == ["eq05_08", "eq15", "eq17", "eq18_27", "eq28_30", "fig3"]


@pytest.mark.parametrize("name", proofs.MODULES)
def test_check_all_true(results, name):
    _shape(results[name])
    assert not _failed(results[name])


def test_python_m_proofs_exits_zero():
    run = subprocess.run([sys.executable, "-m", "proofs"], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    lines = run.stdout.strip().splitlines()
    assert lines and all(line.startswith("PASS") for line in lines[:-1])
    assert lines[-1].endswith("passed") and "FAILED" not in lines[-1]


# --------------------------------------------------------------------------- perturbations


def test_eq05_08_fails_without_sgn_in_eq8():
    def eq8_no_sign(mu, kn, kt, vn, vt, s):
        return sp.Matrix([vn, -mu * kn / kt * vn])

    res = eq05_08.check(eq8=eq8_no_sign)
    _shape(res)
    assert not _ok(res, "Eq8 dFs/dt=0 (s symbolic)")
    assert not _ok(res, "Eq8 dFs/dt=0 (s=-1)")
    assert not _ok(res, "Eq8 derived from Fs=0")
    assert _ok(res, "Eq5 dFs/dt=-Kt Vs")  # untouched by the change


def test_eq05_08_fails_with_wrong_vs():
    res = eq05_08.check(eq7=lambda mu, kn, kt, vn, vt, s: mu * kn / kt * vn - vt * s)
    assert not _ok(res, "Eq5 dFs/dt=-Kt Vs")


def test_eq15_fails_with_swapped_off_diagonal_sign():
    def slip_plus(mu, kn, kt, s):
        return sp.Matrix([[1, 0], [+mu * kn / kt * s, 0]])

    res = eq15.check(slip_block=slip_plus)
    _shape(res)
    assert not _ok(res, "Eq15 slip block = Eq8 (s symbolic)")
    assert not _ok(res, "Eq15 slip block = Eq8 (s=+1)")
    assert not _ok(res, "Eq29 from Eq15")
    assert _ok(res, "Eq15 stick block = Eq5")


def test_eq17_fails_with_wrong_rotation_sign():
    def c_minus_rotation_on_j(system):
        c = system.c()
        for a, ct in enumerate(system.contacts):
            if not ct.is_wall:
                c[3 * ct.j + 2, 2 * a + 1] = -c[3 * ct.j + 2, 2 * a + 1]
        return c

    res = eq17.check(c_builder=c_minus_rotation_on_j)
    _shape(res)
    assert not _ok(res, "Eq13 V = c^T v")
    assert not _ok(res, "Eq11 f = cF")
    assert not _ok(res, "Eq11 free pair net torque")
    assert not _ok(res, "Eq17 (all sticking)")
    assert _ok(res, "Eq6 = kinematics")  # Eq. 6 vs kinematics does not use c


def test_eq17_fails_with_tangent_on_wall_dof():
    def c_wall_tangent(system):
        c = system.c()
        a = 3  # contact (1, right): walls slide freely, so its tangential column has no wall entry
        c[system.right, 2 * a + 1] = 1
        return c

    res = eq17.check(c_builder=c_wall_tangent)
    assert not _ok(res, "Eq13 V = c^T v")
    assert not _ok(res, "Eq11 f = cF")


def test_eq18_27_fails_with_wrong_volume_factor():
    res = eq18_27.check(cv_factor=eq18_27.Ly0 / eq18_27.Lx0)
    _shape(res)
    assert not _ok(res, "Eq27 constant-volume factor")
    assert not _ok(res, "Eq20 injected power, pwl gamma")
    assert _ok(res, "Eq27 routes A and B agree")  # the exact factor does not use it


def test_eq18_27_fails_with_wrong_dissipation():
    res = eq18_27.check(dissipation=lambda kt, dt, s, vs: kt * dt * vs)  # |Dt| -> Dt
    assert not _ok(res, "Eq22 power = dE/dt + slip dissipation")
    assert not _ok(res, "Eq8 block dissipation = Kt|Dt|Vs")


def test_eq28_30_fails_with_flipped_eq30():
    res = eq28_30.check(eq30=lambda: -eq28_30.eq30_expr())
    _shape(res)
    assert not _ok(res, "Eq30 block (s symbolic)")
    assert not _ok(res, "Eq30 block (s=+1)")
    assert not _ok(res, "Eq30 block (s=-1)")
    assert not _ok(res, "Eq30 full system")
    assert any(not ok for lab, ok, _ in res if lab.startswith("Eq28 = Eq30 exact numbers"))


def test_eq28_30_fails_with_wrong_sherman_morrison():
    def sm_plus(v, w, p):
        return v + w * (p.T * v)[0] / (1 + (p.T * w)[0])

    res = eq28_30.check(sherman_morrison=sm_plus)
    assert not _ok(res, "SM 2x2 vs direct inverse")
    assert not _ok(res, "SM residual (3x3)")
    assert all(not ok for lab, ok, _ in res if lab.startswith("SM exact numbers"))


def test_fig3_fails_with_atan_a_hardening():
    res = fig3.check(hardening=lambda a: sp.atan(a))
    _shape(res)
    assert not _ok(res, "Fig3 hardening = pi/2 - atan(a)")
    assert not _ok(res, "Fig3 Monte-Carlo hardening (a=1/3)")
    assert not _ok(res, "Fig3 Monte-Carlo hardening (a=3)")
    assert _ok(res, "Fig3 Monte-Carlo hardening (a=1)")  # atan(1) = pi/2 - atan(1)


def test_check_never_raises_on_a_broken_formula():
    def broken(*args):
        raise RuntimeError("broken formula")

    res = eq05_08.check(eq8=broken)
    _shape(res)
    assert any(not ok and "broken formula" in text for _, ok, text in res)


# --------------------------------------------------------------------------- numeric API


def test_numeric_api_small_example():
    # Eq. 30 sign rule: Vs > 0 and Vt sgnDt > 0 soften
    assert eq28_30.eq30_numeric(0.5, 2.0, 1.0, 1.0) == pytest.approx(-1.0)
    assert eq28_30.eq30_numeric(0.5, 2.0, 1.0, -1.0) == pytest.approx(1.0)
    # no coupling (H^-1 q orthogonal to everything): no exact change
    assert eq28_30.exact_dk_lambda_numeric(1.0, 0.0, 0.0) == 0.0
    assert eq28_30.exact_dk_numeric(2.0, 1.0, 1.0, 0.0, 0.0, 0.0) == 0.0
    assert eq28_30.exact_dk_macro_numeric(1.0, 1.0, 0.0, 0.0) == 0.0
    # 1-dof sanity: H = h, g = Gamma = 1, q p^T = dh: k' = h - dh, k_micro = k
    h, dh = 3.0, 1.0
    q, p = dh, 1.0
    v, w = 1 / h, q / h
    args = dict(g_dot_v=v, gamma_dot_v=v, vs=p * v, g_hinv_q=w, gamma_hinv_q=w, p_hinv_q=p * w)
    assert eq28_30.exact_dk_numeric(**args) == pytest.approx(-dh)
    assert eq28_30.exact_dk_macro_numeric(v, p * v, w, p * w) == pytest.approx(-dh)


def test_main_exits_nonzero_on_a_failure(monkeypatch, capsys):
    from proofs import __main__ as runner

    monkeypatch.setattr(eq15, "check", lambda: [("Eq15 injected", False, "forced failure")])
    monkeypatch.setattr(fig3, "check", lambda: [("Fig3 injected", True, "forced pass")])
    for name in ("eq05_08", "eq17", "eq18_27", "eq28_30"):
        monkeypatch.setattr(importlib.import_module(f"proofs.{name}"), "check", lambda: [])
    assert runner.main([]) == 1
    out = capsys.readouterr().out
    assert "FAIL  eq15     Eq15 injected" in out and "1 FAILED" in out
