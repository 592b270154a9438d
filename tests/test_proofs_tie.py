"""The proved formulas of proofs.eq28_30 against the numbers a real run logs (proofs/tie.py).

One run: 100 disks (``pwl.prepare(100, seed=1)``), one cycle of
``0.2 P0 sin(2 pi t)``.  For every ``stick_to_slip`` event V* is recomputed
from the solver's own matrices (dense ``H = c K S c^T`` with the model's pins)
and

* (a) the proved Eq. 30 (``eq30_numeric``) and (b) ``V*^T K (S'-S) V*`` from
  ``pwl.system.matrices.status_matrix`` equal the logged ``dk_eq30`` to 1e-12
  relative (cond(H) ~ 1e3 here, so two backward-stable solves agree to
  ~1e-13 in V*);
* (c) the proved exact change (``exact_dk_numeric``, ``exact_dk_gamma_numeric``)
  equals the logged ``dk_exact`` to 1e-9 relative to ``|dk_exact|``.  Why
  1e-9: ``dk_exact`` is the difference of two ``V*^T K S V*`` values up to
  ~1e3 times larger than it, so the expected error is
  ``cond(H) eps max|k_micro| / |dk|``; that a-priori estimate is computed per
  event (``TieRow.bound``, at most ~5e-11 here) and asserted to be below
  1e-9 as well, so the tolerance is justified by the data, not assumed.

Perturbations: Eq. 30 with a flipped sign, or without ``sgnDt``, must not
match, and the exact formula fed per-travelled-load velocities (the solver's
``H v = dir gdot``) instead of per-unit-lambda ones must fail on unloading.
"""
from __future__ import annotations

import numpy as np
import pytest

from proofs import tie
from proofs.eq28_30 import exact_dk_numeric
from pwl.system.protocol import sine

from _packings import prepared

MIN_EVENTS = 10  # the run has 21 stick_to_slip events, 16 of them single-change
RTOL_EQ30 = 1e-12
RTOL_EXACT = 1e-9


@pytest.fixture(scope="module")
def run100():
    packing = prepared(100, seed=1)
    proto = sine(0.2 * packing.pressure, 1)
    model, result, states = tie.record_run(packing, proto)
    return model, proto, result, states


@pytest.fixture(scope="module")
def report(run100):
    model, proto, result, states = run100
    return tie.tie_events(model, proto, result.events, states)


def _worst(errs):
    return max(errs) if errs else float("nan")


def test_enough_events_and_both_conventions_covered(report):
    rows = report.rows
    assert report.n_stick_to_slip == len(rows) >= MIN_EVENTS
    assert len(report.single) >= MIN_EVENTS, (report.n_multi, report.n_jump)
    # every stick_to_slip row is accounted for: compared for (c) or counted as skipped
    assert len(report.single) + report.n_multi + report.n_jump == len(rows)
    # the sign conventions are exercised: loading and unloading, sgnDt = +1 and -1
    assert {r.direction for r in report.single} == {1.0, -1.0}
    assert {r.sgn for r in report.single} == {1.0, -1.0}
    # the recomputed V* of the flipping contact is the logged one
    assert _worst([r.v_rel for r in rows]) < 1e-12
    # round-off zeros (a contact of a zero-force disk starting to slide, V at
    # round-off) occur only in multi-change events; elsewhere the floor of the
    # (a)/(b) error never applies, so those comparisons are the plain relative ones
    zeros = [r for r in rows if r not in _resolved(rows)]
    assert all(r.n_changes > 1 for r in zeros), [(r.event, r.logged_eq30) for r in zeros]
    assert len(_resolved(report.single)) == len(report.single)


def _resolved(rows):
    """Rows whose Eq. 30 value is far above round-off (1e6 times the (a)/(b) floor)."""
    return [r for r in rows if abs(r.logged_eq30) > 1e6 * tie.RTOL_EQ30 * r.scale]


def test_eq30_a_matches_logged(report):
    bad = [(r.event, r.err_eq30) for r in report.rows if not r.err_eq30 <= RTOL_EQ30]
    assert not bad, bad


def test_eq28_b_status_matrices_match_logged(report):
    bad = [(r.event, r.err_dk_s) for r in report.rows if not r.carried and not r.err_dk_s <= RTOL_EQ30]
    assert not bad, bad
    # a contact carried by a rattler is not in S: the one-block S' - S cannot be its change
    assert all(r.err_dk_s > RTOL_EQ30 for r in report.rows if r.carried)


@pytest.mark.parametrize("which", ["exact", "exact_gamma", "exact_direct"])
def test_exact_c_matches_logged(report, which):
    errs = [(r.event, getattr(r, f"err_{which}")) for r in report.single]
    assert len(errs) >= MIN_EVENTS
    bad = [(e, x) for e, x in errs if not x <= RTOL_EXACT]
    assert not bad, bad


def test_exact_tolerance_is_justified(report):
    bounds = [r.bound for r in report.single]
    assert all(np.isfinite(bounds)) and max(bounds) < RTOL_EXACT, bounds


def test_exact_macro_stiffness_change(report):
    bad = [(r.event, r.err_macro) for r in report.single if not r.err_macro <= RTOL_EXACT]
    assert not bad, bad


def test_verdicts_all_pass(report):
    res = tie.verdicts(report, min_events=MIN_EVENTS)
    assert res and all(isinstance(t, tuple) and len(t) == 3 for t in res)
    assert all(ok for _, ok, _ in res), [r for r in res if not r[1]]


# --------------------------------------------------------------------------- perturbations


def _label_ok(results, label):
    hits = [ok for lab, ok, _ in results if lab == label]
    assert len(hits) == 1
    return hits[0]


def test_eq30_with_flipped_sign_does_not_match(run100):
    model, proto, result, states = run100
    rep = tie.tie_events(model, proto, result.events, states,
                         eq30=lambda kt, vt, vs, sgn: kt * vt * vs * sgn)
    assert all(r.err_eq30 > 1.0 for r in _resolved(rep.rows))  # off by 2x wherever not round-off
    assert not _label_ok(tie.verdicts(rep), "Tie Eq30 (a) eq30_numeric")
    assert _label_ok(tie.verdicts(rep), "Tie Eq28 (b) V*^T K (S'-S) V*")  # untouched


def test_eq30_without_sgn_does_not_match(run100):
    model, proto, result, states = run100
    rep = tie.tie_events(model, proto, result.events, states,
                         eq30=lambda kt, vt, vs, sgn: -kt * vt * vs)
    neg = [r for r in rep.rows if r.sgn < 0]
    assert neg and all(r.err_eq30 > 1.0 for r in neg)
    assert not _label_ok(tie.verdicts(rep), "Tie Eq30 (a) eq30_numeric")


def test_exact_formula_needs_per_lambda_inputs(report):
    """Feeding the per-travelled-load rates (H v = dir gdot, with the fixed gdot) negates
    exact_dk_numeric on unloading: the docstring's 'per unit lambda' is essential."""
    unloading = [r for r in report.single if r.direction < 0]
    loading = [r for r in report.single if r.direction > 0]
    assert unloading and loading
    for r in report.single:
        s, d = r.scalars, r.direction
        per_tau = exact_dk_numeric(d * s["G"], d * s["Y"], d * s["Vs"], s["beta"], s["eta"], s["rho"])
        if d > 0:
            assert abs(per_tau - r.logged_exact) <= RTOL_EXACT * abs(r.logged_exact)
        else:
            assert abs(per_tau + r.logged_exact) <= RTOL_EXACT * abs(r.logged_exact)
            assert abs(per_tau - r.logged_exact) > abs(r.logged_exact)


# --------------------------------------------------------------------------- pwl proofs


def test_cli_proofs_exit_codes(monkeypatch, capsys, report):
    import proofs.__main__ as pm
    from pwl.cli.main import main

    monkeypatch.setattr(pm, "MODULES", ["eq15"])  # one fast module; the full run is test_proofs.py's
    assert main(["proofs"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out and all(line.startswith("PASS") for line in out[:-1]) and out[-1].endswith("passed")

    monkeypatch.setattr(tie, "check", lambda **kw: tie.verdicts(report))
    assert main(["proofs", "--tie"]) == 0
    out = capsys.readouterr().out
    assert "Tie exact (c) exact_dk_numeric" in out and "FAIL" not in out

    monkeypatch.setattr(tie, "check", lambda **kw: [("Tie fake", False, "a failing verdict")])
    assert main(["proofs", "--tie"]) == 1
    assert "FAIL" in capsys.readouterr().out

    from proofs import eq15
    monkeypatch.setattr(eq15, "check", lambda: [("Eq15 fake", False, "a failing verdict")])
    assert main(["proofs"]) == 1
    assert "FAIL" in capsys.readouterr().out
