"""Property tests (hypothesis) of the event-driven path on small packings.

* random material (mu, Kt/Kn) and protocol (amplitude, cycles): the run
  finishes, ``pwl verify`` finds every invariant holding, the energy balance
  closes to 1e-9;
* an amplitude far below the first slip is a closed elastic loop;
* mirror symmetry in x, scaling of lengths, scaling of stiffnesses and loads.

Preparing a packing costs seconds, so the default tests draw from two
prepared packings (the session's 30-disk one and a 12-disk one) and vary the
material by ``dataclasses.replace`` (the preparation is frictionless and
leaves ``dt = 0``, so any mu and Kt give an equilibrium); the ``slow`` test
prepares a fresh packing of random size and seed per example.
"""
import dataclasses
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pwl
from pwl.analysis.verify import verify_run
from pwl.path.runner import run
from pwl.system.contacts import Wall
from pwl.system.protocol import sine

from _packings import prepared

FAST = settings(max_examples=10, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@pytest.fixture(scope="module")
def packing12():
    return prepared(12, seed=2)


@pytest.fixture(scope="module")
def pool(packing12, packing30):
    return [packing12, packing30]


def with_material(packing, **kw):
    return dataclasses.replace(packing, material=dataclasses.replace(packing.material, **kw))


def _run_and_verify(packing, protocol):
    with tempfile.TemporaryDirectory() as d:
        result = run(packing, protocol, outdir=d)
        report = verify_run(d)
    return result, report


def _check_valid(result, report):
    s = result.summary
    assert s["finished"], s
    assert s["failure"] == "", s["failure"]
    assert report.ok, report.first_failure
    assert abs(s["energy_balance_error"]) < 1e-9
    assert s["dissipated"] >= 0.0


materials = dict(mu=st.floats(0.1, 1.0), ratio=st.floats(0.2, 1.0))
protocols = dict(amp=st.floats(0.02, 0.3), cycles=st.sampled_from([0.5, 1.0]))


@FAST
@given(which=st.integers(0, 1), **materials, **protocols)
def test_random_runs_verify(pool, which, mu, ratio, amp, cycles):
    p = with_material(pool[which], mu=mu, kt=ratio * pool[which].material.kn)
    result, report = _run_and_verify(p, sine(amp * p.pressure, cycles))
    _check_valid(result, report)


@pytest.mark.slow
@settings(max_examples=10, deadline=None, derandomize=True, database=None)
@given(n=st.integers(8, 30), seed=st.integers(0, 10_000), **materials, **protocols)
def test_random_prepared_runs_verify(n, seed, mu, ratio, amp, cycles):
    # A tiny fresh packing may legitimately fail (e.g. n=8, seed=254 at 0.21 P0:
    # singular stiffness): that must be a logged failure, not an exception.
    p = pwl.prepare(n, seed=seed, mu=mu, kt=ratio)
    result, report = _run_and_verify(p, sine(amp * p.pressure, cycles))
    s = result.summary
    assert s["finished"]
    assert report.ok, report.first_failure
    assert abs(s["energy_balance_error"]) < 1e-9
    if s["failure"]:
        assert result.events[-1]["kind"] == "failure"


def test_singular_initial_stiffness_is_not_an_exception():
    p = prepared(9, seed=1)
    result = run(p, sine(0.25 * p.pressure, 0.5))
    assert result.summary["finished"]


@FAST
@given(which=st.integers(0, 1), **materials)
def test_tiny_amplitude_is_a_closed_elastic_loop(pool, which, mu, ratio):
    p = with_material(pool[which], mu=mu, kt=ratio * pool[which].material.kn)
    result, report = _run_and_verify(p, sine(1e-9 * p.pressure, 1))
    _check_valid(result, report)
    s = result.summary
    assert set(s["counts"]) == {"reversal"}, s["counts"]  # no slip, no open, no close
    assert s["dissipated"] == 0.0
    # the loop closes: zero net work, the strain comes back, a single stiffness
    assert abs(s["work"]) <= 1e-9 * s["elastic_energy0"]
    pieces = result.pieces
    g_max = max(abs(r["gamma1"]) for r in pieces)
    assert g_max > 0
    assert abs(pieces[-1]["gamma1"]) <= 1e-9 * g_max
    ks = np.array([r["k"] for r in pieces])
    assert np.all(ks > 0)
    np.testing.assert_allclose(ks, ks[0], rtol=1e-9)
    assert all(r["ms"] == 0.0 and r["n_sliding"] == 0 for r in pieces)


# ----------------------------------------------------------------------------
# transformations: compare the logs of two runs
# ----------------------------------------------------------------------------

def _compare(ra, rb, *, load=1.0, work=1.0, mirrored=False, rtol=1e-8):
    """Run b is run a transformed: loads x ``load``, work x ``work``, same strains and Ms."""
    ea, eb = ra.events, rb.events
    assert [e["kind"] for e in ea] == [e["kind"] for e in eb]
    assert [e["contact"] for e in ea] == [e["contact"] for e in eb]
    assert [e.get("status") for e in ea] == [e.get("status") for e in eb]
    pa, pb = ra.pieces, rb.pieces
    assert len(pa) == len(pb)
    g_scale = max(abs(r["gamma1"]) for r in pa)
    f_scale = max(abs(r["dsig1"]) for r in pa)
    for a, b in zip(pa, pb):
        assert (a["n_sliding"], a["n_open"], a["n_stick"]) == (b["n_sliding"], b["n_open"], b["n_stick"])
        assert a["ms"] == b["ms"]
        for key in ("gamma0", "gamma1"):
            assert abs(a[key] - b[key]) <= rtol * g_scale, (key, a[key], b[key])
        for key in ("dsig0", "dsig1"):
            assert abs(load * a[key] - b[key]) <= rtol * load * f_scale, (key, a[key], b[key])
        assert b["k"] == pytest.approx(load * a["k"], rel=rtol)
    for a, b in zip(ea, eb):
        assert abs(a["gamma"] - b["gamma"]) <= rtol * g_scale
        assert abs(load * a["dsig"] - b["dsig"]) <= rtol * load * f_scale
        if "sgn_dt" in a and a["kind"] in ("stick_to_slip", "slip_reversal"):
            assert b["sgn_dt"] == (-a["sgn_dt"] if mirrored else a["sgn_dt"])
    sa, sb = ra.summary, rb.summary
    assert sb["work"] == pytest.approx(work * sa["work"], rel=1e-7)
    assert sb["dissipated"] == pytest.approx(work * sa["dissipated"], rel=1e-7, abs=1e-12 * abs(work * sa["work"]))


def mirror_x(p):
    """The packing mirrored in x: x -> x_left + x_right - x, left and right walls swapped.

    The mirror flips the tangent ``t = (n_y, -n_x)`` (the mirrored normal
    ``(-n_x, n_y)`` has tangent ``(n_y, n_x)``, minus the mirrored ``t``), so
    ``Dt`` changes sign.
    """
    b = p.box
    pos = p.positions.copy()
    pos[:, 0] = b.x_left + b.x_right - pos[:, 0]
    j = p.contacts_j.copy()
    left, right = j == Wall.LEFT, j == Wall.RIGHT
    j[left], j[right] = Wall.RIGHT, Wall.LEFT
    return dataclasses.replace(p, positions=pos, contacts_j=j, dt=-p.dt)


# What is invariant under the mirror.  The left wall is fixed and the right
# wall is a dof loaded by P0 Ly0, so the mirrored problem is not the mirror
# image of the original problem: in the image the *left* wall would move.
# The two differ by a rigid translation of all disks and both side walls by
# the right wall's displacement u_R(dsig).  That translation leaves every
# disk-disk and disk-side-wall contact unchanged and slides the disks along
# the top and bottom walls; with frictionless walls (mu_wall = 0, the
# default: Kt = 0 there) it costs nothing, so the translated image is in
# equilibrium, satisfies the contact law with the same statuses, and (the
# path being unique) it is the mirrored run.  Hence for mu_wall = 0: the
# same event sequence (kinds, contact indices, statuses) at the same
# (dsig, gamma) — gamma only involves dLx and dLy —, the same Ms and k on
# every piece, the same work and dissipation, and sgn Dt flipped on every
# slip row.  With mu_wall > 0 the translation loads the top/bottom springs
# and none of this holds.
@settings(max_examples=4, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.integers(0, 1), **materials, amp=st.floats(0.05, 0.3))
def test_mirror_in_x_gives_the_mirrored_log(pool, which, mu, ratio, amp):
    p = with_material(pool[which], mu=mu, kt=ratio * pool[which].material.kn)
    assert p.material.mu_wall == 0.0
    proto = sine(amp * p.pressure, 1)
    ra, rb = run(p, proto), run(mirror_x(p), proto)
    assert ra.summary["counts"].get("stick_to_slip", 0) > 0  # something to compare
    _compare(ra, rb, mirrored=True)


def scale_lengths(p, L):
    b = p.box
    return dataclasses.replace(
        p, positions=p.positions * L, radii=p.radii * L,
        box=pwl.Box(b.x_left * L, b.x_right * L, b.y_bottom * L, b.y_top * L),
        dn=p.dn * L, dt=p.dt * L)


@pytest.mark.parametrize("L", [2.0, 0.37, 13.0])
def test_scaling_lengths_leaves_strains_ms_and_events(pool, L):
    # Forces Kn dn scale with L, wall forces P0 L too: P0, dsig unchanged, work x L^2.
    p = with_material(pool[0], mu=0.4, kt=0.6)
    proto = sine(0.25 * p.pressure, 1)
    ra, rb = run(p, proto), run(scale_lengths(p, L), proto)
    assert ra.summary["counts"].get("stick_to_slip", 0) > 0
    _compare(ra, rb, load=1.0, work=L * L)


@pytest.mark.parametrize("s", [4.0, 1e-3, 7.3])
def test_scaling_stiffness_and_loads_leaves_strains_and_ms(pool, s):
    # Kn, Kt, P0, A times s: the same displacements, every force and load x s.
    p = with_material(pool[1], mu=0.3, kt=0.5)
    q = dataclasses.replace(with_material(p, kn=s * p.material.kn, kt=s * p.material.kt),
                            pressure=s * p.pressure)
    ra = run(p, sine(0.2 * p.pressure, 1))
    rb = run(q, sine(0.2 * q.pressure, 1))
    assert ra.summary["counts"].get("stick_to_slip", 0) > 0
    _compare(ra, rb, load=s, work=s)
