"""Figure 3: the line Vs = 0, the sliding half-plane, and the softening/hardening wedges.

Definitions used: Eq. 7 (``Vs``), Eq. 30 (``dk = -Kt Vt Vs sgnDt``, from
:mod:`proofs.eq28_30`).  The plane of Figure 3 has ``X = Vt sgnDt`` across
and ``Y = Vn`` up; ``a = Kt/(mu Kn)`` is the slope of the paper's dotted line.

Derived:

1. ``Vs = 0`` is the line ``Vn = -(Kt/(mu Kn)) Vt sgnDt`` (the caption), i.e.
   ``Y = -a X``; in the plane ``Vs = X + Y/a`` and Eq. 30 reads
   ``dk = -Kt X Vs``.  So among sliding contacts (``Vs > 0``) softening is
   ``X > 0`` and hardening ``X < 0``.
2. For a direction ``theta`` (``X = cos theta``, ``Y = sin theta``):
   ``a Vs = sqrt(1 + a**2) sin(theta + psi)`` with ``psi = atan(a)`` in
   ``(0, pi/2)``; the sliding arc is ``(-psi, pi - psi)`` and the angular
   measures (of the full ``2 pi``) are:
   sliding ``pi``, softening ``pi/2 + atan(a)``, hardening
   ``pi/2 - atan(a) = atan(1/a) = atan(mu Kn/Kt)``, non-sliding ``pi``.
   (The hardening wedge is *not* ``atan(a)``, except at ``a = 1``.)
   Softening exceeds hardening by ``2 atan(a) > 0`` for every ``a > 0``: the
   paper's "on average, sliding contacts soften".
3. A Monte-Carlo count with directions uniform on the circle (numpy, fixed
   seed; the only floats in :mod:`proofs`), classifying each sample by the
   signs of Eq. 7's Vs and Eq. 30's dk for random sgnDt, agrees with the
   derived fractions within 5 standard errors for several ``a``.

Run ``python -m proofs.fig3``.
"""
from __future__ import annotations

import sympy as sp

from ._builder import Proof, eq7_vs, sign_relation
from .eq28_30 import Kt as KT30
from .eq28_30 import Vs as VS30
from .eq28_30 import Vt as VT30
from .eq28_30 import eq30_expr
from .eq28_30 import s as S30

TITLE = "Figure 3: Vs = 0 line, sliding half-plane, softening and hardening wedges"

mu, Kn, Kt = sp.symbols("mu K_n K_t", positive=True)
Vn, Vt, X, Y = sp.symbols("V_n V_t X Y", real=True)
s = sp.Symbol("s", real=True)
a = sp.Symbol("a", positive=True)  # Kt / (mu Kn)
theta = sp.Symbol("theta", real=True)
SIGN = [sign_relation(s)]

#: the caption of Figure 3
CAPTION_LINE = -(Kt / (mu * Kn)) * Vt * s


def _measure(l1, u1, l2, u2):
    """Length of ``(l1, u1) & (l2, u2)``."""
    return sp.Max(0, sp.Min(u1, u2) - sp.Max(l1, l2))


def derived_regions():
    """Angular measures (sliding, softening, hardening, non-sliding) as functions of ``a``.

    The sliding arc ``(-psi, pi - psi)`` with ``psi = atan(a)`` is intersected
    with ``X > 0`` (``(-pi/2, pi/2)``) and ``X < 0`` (``(pi/2, 3 pi/2)``).  To let
    sympy order the endpoints, ``psi`` is written ``pi/(2 (1 + b))`` with
    ``b > 0`` (which covers ``psi`` in ``(0, pi/2)``, i.e. every ``a > 0``) and
    mapped back afterwards.
    """
    b = sp.Symbol("b", positive=True)
    psi_b = sp.pi / (2 * (1 + b))
    lo, hi = -psi_b, sp.pi - psi_b
    slide = _measure(lo, hi, -sp.pi / 2, 3 * sp.pi / 2)  # the window is one full turn
    soft = _measure(lo, hi, -sp.pi / 2, sp.pi / 2)
    hard = _measure(lo, hi, sp.pi / 2, 3 * sp.pi / 2)
    psi = sp.Symbol("psi", positive=True)
    back = {b: sp.pi / (2 * psi) - 1}
    out = [sp.simplify(m.subs(back)).subs(psi, sp.atan(a)) for m in (slide, soft, hard)]
    return out[0], out[1], out[2], 2 * sp.pi - out[0]


def _line_section(p):
    p.say("", "Step 1. The line Vs = 0 and Eq. 30 in the plane (X, Y) = (Vt sgnDt, Vn).")
    vs = eq7_vs(mu, Kn, Kt, Vn, Vt, s)
    sol = sp.solve(sp.Eq(vs, 0), Vn)
    p.show("  solve(Vs = 0, Vn)", sol)
    p.holds("Fig3 Vs=0 unique line", len(sol) == 1, "Vs is linear in Vn: one line")
    p.equal("Fig3 Vs=0 line = caption", sol[0], CAPTION_LINE,
            "Vn = -(Kt/(mu Kn)) Vt sgnDt as in the caption", SIGN)
    # X = Vt s  <=>  Vt = s X  (s**2 = 1)
    vs_plane = sp.expand(vs.subs({Vt: s * X, Vn: Y}))
    p.show("  Vs with Vt = s X, Vn = Y", vs_plane)
    p.equal("Fig3 Vs = X + Y/a", vs_plane, (X + Y / a).subs(a, Kt / (mu * Kn)),
            "in the plane Vs = X + (mu Kn/Kt) Y = X + Y/a", SIGN)
    dk = eq30_expr().subs({KT30: Kt, VT30: s * X, VS30: sp.Symbol("V_s"), S30: s})
    p.show("  Eq. 30 with Vt = s X", dk)
    p.equal("Fig3 dk = -Kt X Vs", dk, -Kt * X * sp.Symbol("V_s"),
            "Eq. 30 is -Kt X Vs: with Vs > 0 softening <=> X > 0, hardening <=> X < 0", SIGN)


def _angle_section(p, softening, hardening):
    p.say("", "Step 2. Angular measure of each region on the circle of directions.")
    psi = sp.atan(a)
    phase = sp.expand(sp.expand_trig(sp.sqrt(1 + a**2) * sp.sin(theta + psi)))
    p.show("  sqrt(1 + a^2) sin(theta + atan a)", phase)
    p.equal("Fig3 a Vs = sqrt(1+a^2) sin(theta+atan a)",
            phase, a * (X + Y / a).subs({X: sp.cos(theta), Y: sp.sin(theta)}),
            "so Vs > 0 <=> theta in (-atan a, pi - atan a) mod 2 pi (atan a in (0, pi/2))")
    slide, soft, hard, nons = derived_regions()
    p.show("  sliding", slide)
    p.show("  softening", soft)
    p.show("  hardening", hard)
    p.show("  non-sliding", nons)
    p.equal("Fig3 sliding = pi", slide, sp.pi, "the sliding region is a half-plane")
    p.equal("Fig3 softening = pi/2 + atan(a)", soft, softening(a), "softening wedge")
    p.equal("Fig3 hardening = pi/2 - atan(a)", hard, hardening(a), "hardening wedge")
    # pi/2 - atan(a) = atan(1/a) for a > 0: same derivative and same value at a = 1
    h_alt = sp.atan(1 / a)
    p.zero("Fig3 hardening = atan(1/a): derivative", sp.diff(hard - h_alt, a),
           "d/da (pi/2 - atan a - atan(1/a)) = 0 on a > 0")
    p.zero("Fig3 hardening = atan(1/a): value at a=1", (hard - h_alt).subs(a, 1),
           "... and it vanishes at a = 1, so hardening = atan(1/a) = atan(mu Kn/Kt)")
    guess = sp.solve(sp.Eq(hard, sp.atan(a)), a)
    p.show("  a where the hardening wedge equals atan(a)", guess)
    p.holds("Fig3 softening > hardening", sp.simplify(soft - hard).is_positive is True,
            f"softening - hardening = {sp.simplify(soft - hard)} > 0 for every a > 0")
    share = sp.simplify(soft / slide)
    p.show("  share of sliding directions that soften", share)
    p.show("  ... at the defaults mu = 1/2, Kt/Kn = 1/2 (a = 1)", share.subs(a, 1))


def _monte_carlo_section(p, softening, hardening, n=200_000, seed=20240604):
    p.say("", "Step 3. Monte-Carlo check (floats; numpy, fixed seed): directions uniform "
              "on the circle, random sgnDt, classify by the signs of Eq. 7 and Eq. 30.")
    try:
        import numpy as np
    except Exception as exc:  # pragma: no cover
        p.holds("Fig3 Monte-Carlo numpy import", False, repr(exc))
        return
    from .eq28_30 import eq30_numeric

    rng = np.random.default_rng(seed)
    vs_f = sp.lambdify((mu, Kn, Kt, Vn, Vt, s), eq7_vs(mu, Kn, Kt, Vn, Vt, s), "numpy")
    for mu_v, kn_v, kt_v in ((sp.Rational(1, 2), 1, sp.Rational(1, 2)),
                             (sp.Rational(1, 2), 1, sp.Rational(1, 6)),
                             (sp.Rational(1, 5), 1, sp.Rational(3, 5))):
        a_v = sp.Rational(kt_v, mu_v * kn_v)
        th = rng.uniform(0.0, 2 * np.pi, n)
        sg = rng.choice([-1.0, 1.0], n)
        Xs, Ys = np.cos(th), np.sin(th)
        vt, vn = sg * Xs, Ys  # X = Vt sgnDt, Y = Vn
        vs = vs_f(float(mu_v), float(kn_v), float(kt_v), vn, vt, sg)
        dk = eq30_numeric(float(kt_v), vt, vs, sg)
        frac = {"sliding": np.mean(vs > 0), "softening": np.mean((vs > 0) & (dk < 0)),
                "hardening": np.mean((vs > 0) & (dk > 0))}
        pred = {"sliding": sp.Rational(1, 2),
                "softening": softening(a_v) / (2 * sp.pi),
                "hardening": hardening(a_v) / (2 * sp.pi)}
        for key in ("sliding", "softening", "hardening"):
            pv = float(pred[key])
            se = np.sqrt(max(pv * (1 - pv), 1e-12) / n)
            ok = abs(frac[key] - pv) < 5 * se
            p.holds(f"Fig3 Monte-Carlo {key} (a={a_v})", ok,
                    f"MC {frac[key]:.5f} vs derived {pv:.5f} (5 s.e. = {5 * se:.5f})")


def softening_wedge(x):
    """Derived softening measure ``pi/2 + atan(a)``."""
    return sp.pi / 2 + sp.atan(x)


def hardening_wedge(x):
    """Derived hardening measure ``pi/2 - atan(a) = atan(mu Kn/Kt)``."""
    return sp.pi / 2 - sp.atan(x)


def derive(verbose=False, softening=softening_wedge, hardening=hardening_wedge):
    """Run the derivation.  ``softening(a)``, ``hardening(a)`` may be altered (tests)."""
    p = Proof(TITLE, verbose)
    p.run(_line_section, "Fig3 line section")
    p.run(_angle_section, "Fig3 angle section", softening, hardening)
    p.run(_monte_carlo_section, "Fig3 Monte-Carlo section", softening, hardening)
    return p


def check(**overrides):
    """List of ``(label, ok, text)``; never raises.  Overrides: ``softening``, ``hardening``."""
    return derive(False, **overrides).results


def main():
    return derive(True).exit_code()


if __name__ == "__main__":
    raise SystemExit(main())
