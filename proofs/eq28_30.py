"""Eqs. 28-30 and the exact (Sherman-Morrison) stiffness change at a stick-to-slip event.

Definitions used: ``S' - S`` from the Eq. 15 blocks (:mod:`proofs.eq15`),
``K``, Eq. 7 for Vs, the symbolic system of ``_builder``, ``H = c K S c^T``
(Eq. 17), ``H v = gdot`` per unit load ``lambda`` (docs/theory.md),
``gamma = Gamma . r`` with ``Gamma = e_right/Lx0 - e_top/Ly0``.

Derived:

1. Eq. 30 from Eq. 28: ``V^T K (S'-S) V = -Kt Vt Vs sgnDt`` for one block,
   for ``s = +1``, ``s = -1`` and symbolic ``s`` (``s**2 = 1``); on the whole
   symbolic two-disk system only the flipping contact's block enters.
2. The rank-one form (docs/theory.md, "The split used by the solver"): ``c K (S'-S) c^T = -q p^T`` with
   ``q = s Kt c_t``, ``p = (mu Kn/Kt) c_n + s c_t``; ``p . v = Vs`` and
   ``q . v = s Kt Vt``, so Eq. 28 is ``v^T (H' - H) v = -(q.v)(p.v)``.
3. Sherman-Morrison: ``v' = v + H^-1 q (p.v) / (1 - p.H^-1 q)`` solves
   ``(H - q p^T) v' = gdot``; checked against direct symbolic inversion
   (generic 2x2; generic 3x3 via adjugates), with the determinant lemma
   ``det H' = det H (1 - p.H^-1 q)``.
4. Exact change per unit lambda of ``V^T K S V = gdot . v``:
   ``gdot.v' - gdot.v = beta Vs / (1 - rho)``, ``beta = gdot.H^-1 q``,
   ``rho = p.H^-1 q``, ``Vs = p.v``.  For a symmetric pre-event H (no
   contact sliding before) ``beta = s Kt Vt``, and the difference from
   Eq. 30 (per unit lambda) is ``s Kt Vt Vs (2 - rho)/(1 - rho)``: per unit
   load, ``gdot.v = gdot.H^-1 gdot`` is a compliance, and it *grows* when a
   contact softens, opposite to Eq. 30.
5. Exact change per unit gamma (what Eq. 30 predicts): with ``G = gdot.v``,
   ``Y = Gamma.v = dgamma/dlambda`` (so ``k = 1/Y`` and ``V* = V/Y``),
   ``eta = Gamma.H^-1 q`` and ``alpha = Vs/(1 - rho)``:
   ``dk_micro = (G + alpha beta)/(Y + alpha eta)**2 - G/Y**2`` and
   ``dk_macro = 1/(Y + alpha eta) - 1/Y``.  Its first-order term (update
   scaled by epsilon) equals Eq. 30 when ``Gamma`` is parallel to ``gdot``
   (a strain conjugate to the load) and H is symmetric; the derived
   first-order difference is printed otherwise.
6. Everything in 5 is checked in exact arithmetic on the two-disk system
   (direct solves before and after the flip vs the closed forms), and the
   lambdified numeric functions below are checked against those numbers.

Numeric API (for tying solver logs; all scalars are plain floats or numpy arrays)
---------------------------------------------------------------------------------
``eq30_numeric(kt, vt, vs, sgn)``
    Eq. 30, ``-kt*vt*vs*sgn``: ``kt`` the contact's Kt, ``vt`` and ``vs`` its
    pre-event tangential velocity Vt and Eq. 7 slip velocity Vs, ``sgn`` =
    sgnDt.  Pass per-unit-gamma V* for the paper's prediction of
    ``d k_micro``; per-unit-lambda V gives ``v^T (H'-H) v``.  (Homogeneous of
    degree 2 in V: per gamma = per lambda / Y**2.)
``exact_dk_lambda_numeric(vs, g_hinv_q, p_hinv_q)``
    exact change of ``gdot . v`` (= V^T K S V per unit lambda):
    ``vs`` = p.v pre-event per unit lambda, ``g_hinv_q`` = gdot . H^-1 q,
    ``p_hinv_q`` = p . H^-1 q (H the pre-event stiffness).
``exact_dk_numeric(g_dot_v, gamma_dot_v, vs, g_hinv_q, gamma_hinv_q, p_hinv_q)``
    exact change of ``V*^T K S V*`` per unit gamma across the event:
    ``g_dot_v`` = gdot . v, ``gamma_dot_v`` = Gamma . v = dgamma/dlambda
    (= 1/k), ``vs`` = p . v (all pre-event, per unit lambda),
    ``g_hinv_q``, ``gamma_hinv_q`` = Gamma . H^-1 q, ``p_hinv_q`` as above.
``exact_dk_gamma_numeric(k_micro, k, vs_star, g_hinv_q, gamma_hinv_q, p_hinv_q)``
    the same change from per-gamma inputs: ``k_micro`` = V*^T K S V*,
    ``k`` = d dsig/d gamma, ``vs_star`` = Vs per unit gamma (all pre-event).
``exact_dk_macro_numeric(gamma_dot_v, vs, gamma_hinv_q, p_hinv_q)``
    exact change of the macroscopic ``k = 1/(Gamma . v)``.
Here ``q = sgnDt Kt c_t`` and ``p = (mu Kn/Kt) c_n + sgnDt c_t`` are built
from the flipping contact's columns of c, ``gdot = d f_ext/d lambda``
(``-Lx0`` on the top-wall dof), ``Gamma = e_right/Lx0 - e_top/Ly0``.
The sympy expressions are :func:`eq30_expr`, :func:`exact_dk_lambda_expr`,
:func:`exact_dk_expr`, :func:`exact_dk_gamma_expr`, :func:`exact_dk_macro_expr`.

Run ``python -m proofs.eq28_30``.
"""
from __future__ import annotations

import sympy as sp

from ._builder import Proof, eq7_vs, sign_relation, slip_block, stick_block, two_disk_box, two_disk_system

TITLE = "Eqs. 28-30 and the exact Sherman-Morrison stiffness change"

# symbols of the closed forms
mu, Kn, Kt = sp.symbols("mu K_n K_t", positive=True)
Vn, Vt, Vs = sp.symbols("V_n V_t V_s", real=True)
s = sp.Symbol("s", real=True)  # sgn Dt
beta, rho, eta = sp.symbols("beta rho eta", real=True)  # g.H^-1 q, p.H^-1 q, Gamma.H^-1 q
G, Y = sp.symbols("G Y", real=True)  # g.v, Gamma.v (pre-event, per unit lambda)
kmic, kmac, Vs_star = sp.symbols("k_micro k V_s_star", real=True)
SIGN = [sign_relation(s)]


# ---------------------------------------------------------------------------
# closed forms and their numeric versions
# ---------------------------------------------------------------------------


def eq30_expr():
    """Eq. 30: ``-Kt Vt Vs sgnDt`` in the symbols ``K_t, V_t, V_s, s``."""
    return -Kt * Vt * Vs * s


def exact_dk_lambda_expr():
    """Exact change of ``gdot . v`` per unit lambda: ``beta Vs / (1 - rho)``."""
    return beta * Vs / (1 - rho)


def exact_dk_expr():
    """Exact change of ``V*^T K S V*`` (per unit gamma) in ``G, Y, V_s, beta, eta, rho``."""
    alpha = Vs / (1 - rho)
    return (G + alpha * beta) / (Y + alpha * eta) ** 2 - G / Y**2


def exact_dk_gamma_expr():
    """Same change from per-gamma inputs ``k_micro, k, V_s_star, beta, eta, rho``."""
    a = Vs_star / (1 - rho)
    return (kmic + a * beta * kmac) / (1 + a * eta) ** 2 - kmic


def exact_dk_macro_expr():
    """Exact change of the macroscopic ``k = 1/Y``: ``1/(Y + alpha eta) - 1/Y``."""
    return 1 / (Y + Vs / (1 - rho) * eta) - 1 / Y


_eq30_f = sp.lambdify((Kt, Vt, Vs, s), eq30_expr(), modules="numpy")
_lam_f = sp.lambdify((Vs, beta, rho), exact_dk_lambda_expr(), modules="numpy")
_dk_f = sp.lambdify((G, Y, Vs, beta, eta, rho), exact_dk_expr(), modules="numpy")
_dkg_f = sp.lambdify((kmic, kmac, Vs_star, beta, eta, rho), exact_dk_gamma_expr(), modules="numpy")
_mac_f = sp.lambdify((Y, Vs, eta, rho), exact_dk_macro_expr(), modules="numpy")


def eq30_numeric(kt, vt, vs, sgn):
    """Eq. 30, ``-kt vt vs sgn`` (see the module docstring for the arguments)."""
    return _eq30_f(kt, vt, vs, sgn)


def exact_dk_lambda_numeric(vs, g_hinv_q, p_hinv_q):
    """Exact change of gdot.v per unit lambda; ``vs`` = p.v, ``g_hinv_q`` = gdot.H^-1 q,
    ``p_hinv_q`` = p.H^-1 q (pre-event)."""
    return _lam_f(vs, g_hinv_q, p_hinv_q)


def exact_dk_numeric(g_dot_v, gamma_dot_v, vs, g_hinv_q, gamma_hinv_q, p_hinv_q):
    """Exact change of V*^T K S V* per unit gamma from per-lambda pre-event scalars."""
    return _dk_f(g_dot_v, gamma_dot_v, vs, g_hinv_q, gamma_hinv_q, p_hinv_q)


def exact_dk_gamma_numeric(k_micro, k, vs_star, g_hinv_q, gamma_hinv_q, p_hinv_q):
    """Exact change of V*^T K S V* from per-gamma pre-event scalars."""
    return _dkg_f(k_micro, k, vs_star, g_hinv_q, gamma_hinv_q, p_hinv_q)


def exact_dk_macro_numeric(gamma_dot_v, vs, gamma_hinv_q, p_hinv_q):
    """Exact change of the macroscopic k = 1/(Gamma.v)."""
    return _mac_f(gamma_dot_v, vs, gamma_hinv_q, p_hinv_q)


def sherman_morrison(v, w, p):
    """``v' = v + w (p.v)/(1 - p.w)`` with ``w = H^-1 q`` (solution of ``(H - q p^T) v' = g``)."""
    return v + w * (p.T * v)[0] / (1 - (p.T * w)[0])


# ---------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------


def _block_section(p, eq30):
    p.say("", "Step 1. Eq. 28 for one block gives Eq. 30.")
    d = slip_block(mu, Kn, Kt, s) - stick_block(mu, Kn, Kt, s)  # Eq. 29 (proofs.eq15)
    V = sp.Matrix([Vn, Vt])
    dk = (V.T * sp.diag(Kn, Kt) * d * V)[0]
    vs = eq7_vs(mu, Kn, Kt, Vn, Vt, s)
    e30 = eq30().subs(Vs, vs)
    p.show("  V^T K (S'-S) V", sp.factor(dk))
    p.show("  Eq. 30 with Vs = mu Kn/Kt Vn + Vt s", sp.expand(e30))
    p.equal("Eq30 block (s symbolic)", dk, e30, "V^T K(S'-S) V = -Kt Vt Vs s, s**2 = 1", SIGN)
    for sv in (1, -1):
        p.equal(f"Eq30 block (s={sv:+d})", dk.subs(s, sv), e30.subs(s, sv),
                f"same with sgnDt = {sv:+d} substituted")


def _system_section(p, eq30):
    p.say("", "Step 2. On the symbolic two-disk system: only the flipping contact enters, "
              "and c K (S'-S) c^T = -q p^T.")
    sysm = two_disk_system()
    c, K = sysm.c(), sysm.K()
    v = sysm.velocity_symbols()
    ss = sp.symbols("s_0:5", real=True)
    before = [("slip", ss[0]), ("stick", ss[1]), ("stick", ss[2]), ("open", ss[3]),
              ("stick", ss[4])]
    a = 2  # contact 0-1 goes from sticking to sliding
    after = list(before)
    after[a] = ("slip", ss[a])
    dS = sysm.S(after) - sysm.S(before)
    V = c.T * v
    ct = sysm.contacts[a]
    rel = sysm.relations_with(*ss)
    Vn_a, Vt_a = V[2 * a], V[2 * a + 1]
    vs_a = eq7_vs(ct.mu, ct.kn, ct.kt, Vn_a, Vt_a, ss[a])
    dk = (V.T * K * dS * V)[0]
    e30 = eq30().subs({Kt: ct.kt, Vt: Vt_a, Vs: vs_a, s: ss[a]})
    p.equal("Eq30 full system", dk, e30,
            "V^T K (S'-S) V over all contacts = Eq. 30 of contact 0-1", rel)
    cn, ctc = sysm.columns(a, c)
    q = ss[a] * ct.kt * ctc
    pv = ct.mu * ct.kn / ct.kt * cn + ss[a] * ctc
    p.show("  q = s Kt c_t", q.T)
    p.show("  p = (mu Kn/Kt) c_n + s c_t", pv.T)
    p.zero("Eq29 c K(S'-S) c^T = -q p^T", c * K * dS * c.T + q * pv.T,
           "stick-to-slip is the rank-one change H' = H - q p^T (docs/theory.md)", rel)
    p.equal("Eq7 p.v = Vs", (pv.T * v)[0], vs_a, "p . v is the contact's Eq. 7 Vs", rel)
    p.equal("Eq30 q.v = s Kt Vt", (q.T * v)[0], ss[a] * ct.kt * Vt_a, "q . v = s Kt Vt", rel)
    p.equal("Eq30 = -(q.v)(p.v)", -(q.T * v)[0] * (pv.T * v)[0], e30,
            "v^T (H'-H) v = -(q.v)(p.v) = Eq. 30 (per unit lambda with the pre-event v)", rel)


def _gen(n, tag=""):
    H = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"h{tag}_{i}{j}", real=True))
    vec = lambda name: sp.Matrix(sp.symbols(f"{name}{tag}_0:{n}", real=True))  # noqa: E731
    return H, vec("q"), vec("p"), vec("g")


def _sm_section(p, sm):
    p.say("", "Step 3. Sherman-Morrison against direct symbolic inversion.")
    H, q, pp, g = _gen(2)
    Hi = H.inv()
    v, w = Hi * g, Hi * q
    direct = (H - q * pp.T).inv() * g
    p.show("  generic 2x2: direct (H - q p^T)^-1 g, first entry", sp.factor(direct[0]))
    p.equal("SM 2x2 vs direct inverse", sm(v, w, pp), direct,
            "v + H^-1 q (p.v)/(1 - p.H^-1 q) = (H - q p^T)^-1 g, generic 2x2")
    H, q, pp, g = _gen(3)
    A, d = H.adjugate(), H.det()  # H^-1 = A/d
    Hp = H - q * pp.T
    Ap, dp = Hp.adjugate(), Hp.det()
    sig = (pp.T * A * q)[0]  # = d * rho
    p.zero("SM determinant lemma (3x3)", dp - (d - sig),
           "det(H - q p^T) = det H (1 - p.H^-1 q), generic 3x3")
    # any v, w with g = H v, q = H w: the residual of (H - q p^T) v' = g, for generic 3x3 H
    vv = sp.Matrix(sp.symbols("v_0:3", real=True))
    ww = sp.Matrix(sp.symbols("w_0:3", real=True))
    vsm = sm(vv, ww, pp)
    p.zero("SM residual (3x3)", (H - (H * ww) * pp.T) * vsm - H * vv,
           "with g = H v, q = H w: (H - q p^T) v_SM - g = 0, generic 3x3")
    p.say("", "Step 4. Exact change of gdot.v (= V^T K S V per unit lambda).")
    lam_direct_num = (g.T * Ap * g)[0] * d - (g.T * A * g)[0] * dp  # (g.v' - g.v) d det(H')
    # closed form with H^-1 = A/d, times d det(H') = d (d - sig) (determinant lemma above);
    # simplified on placeholders B = g.A.q, T = p.A.g, Sg = p.A.q, Dd = d, then expanded
    B_, T_, Sg_, Dd_ = sp.symbols("B T Sg Dd")
    closed = sp.cancel(exact_dk_lambda_expr().subs({beta: B_ / Dd_, rho: Sg_ / Dd_, Vs: T_ / Dd_})
                       * Dd_ * (Dd_ - Sg_))
    p.show("  beta Vs/(1 - rho) * det H * det H' in placeholders", closed)
    closed = closed.subs({B_: (g.T * A * q)[0], T_: (pp.T * A * g)[0], Sg_: sig, Dd_: d})
    p.zero("Exact d(g.v) per lambda (3x3)", sp.expand(lam_direct_num - closed),
           "g.v' - g.v = (g.H^-1 q)(p.v)/(1 - p.H^-1 q), generic 3x3 (direct adjugate inverse)")
    p.show("  exact_dk_lambda_expr()", exact_dk_lambda_expr())

    p.say("  Symmetric pre-event H: g.H^-1 q = (H^-1 g).q = v.q = s Kt Vt.")
    Hs = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"hs_{min(i, j)}{max(i, j)}", real=True))
    As = Hs.adjugate()
    p.zero("Exact beta = v.q (symmetric H)", (g.T * As * q)[0] - ((As * g).T * q)[0],
           "for H = H^T, g.H^-1 q = (H^-1 g).q")
    p.show("  exact - Eq.30 (per unit lambda, any pre-event H)",
           sp.factor(exact_dk_lambda_expr() - eq30_expr()))
    ex_sym = exact_dk_lambda_expr().subs(beta, s * Kt * Vt)
    diff = sp.factor(ex_sym - eq30_expr())
    p.show("  exact - Eq.30 (per unit lambda, symmetric H)", diff)
    p.equal("Exact - Eq30 per lambda (symmetric H)", diff,
            s * Kt * Vt * Vs * (2 - rho) / (1 - rho),
            "difference = s Kt Vt Vs (2 - rho)/(1 - rho); first order: exact = -Eq.30 per lambda")
    p.say("  (per unit load gdot.v = gdot.H^-1 gdot is a compliance: it grows when a "
          "contact softens, so per unit lambda the exact change has the opposite sign.)")


def _gamma_section(p):
    p.say("", "Step 5. Exact change per unit gamma, and when Eq. 30 is its first-order term.")
    p.show("  exact_dk_expr()", exact_dk_expr())
    p.show("  exact_dk_macro_expr()", exact_dk_macro_expr())
    # per-gamma inputs are the per-lambda ones rescaled: k = 1/Y, k_micro = G/Y**2, Vs* = Vs/Y
    p.equal("Exact per-gamma inputs form", exact_dk_gamma_expr().subs(
        {kmic: G / Y**2, kmac: 1 / Y, Vs_star: Vs / Y}), exact_dk_expr(),
        "exact_dk_gamma_expr(k_micro=G/Y^2, k=1/Y, Vs*=Vs/Y) = exact_dk_expr()")
    eps = sp.Symbol("epsilon", real=True)
    scaled = exact_dk_expr().subs({beta: eps * beta, eta: eps * eta, rho: eps * rho})
    first = sp.simplify(sp.diff(scaled, eps).subs(eps, 0))
    p.show("  first-order term in the update size epsilon (q -> epsilon q)", first)
    # Gamma parallel to gdot: Gamma = gdot / c0, so Y = G/c0, eta = beta/c0; symmetric: beta = s Kt Vt
    c0 = sp.Symbol("c_0", nonzero=True)
    par = first.subs({Y: G / c0, eta: beta / c0}).subs(beta, s * Kt * Vt)
    e30_gamma = eq30_expr() / Y**2  # Eq. 30 with V* = V/Y
    p.equal("Eq30 = first order (Gamma || gdot, H sym.)", par, e30_gamma.subs(Y, G / c0),
            "with a load-conjugate strain and symmetric H, Eq. 30 is the exact change to "
            "first order", SIGN)
    gen_diff = sp.factor(first.subs(beta, s * Kt * Vt) - e30_gamma)
    p.show("  first-order exact - Eq.30, symmetric H, general Gamma", gen_diff)
    p.holds("Eq30 first-order gap is a derived formula",
            sp.simplify(gen_diff.subs(eta, s * Kt * Vt * Y / G)) == 0 and gen_diff != 0,
            "gap = 2 Vs (s Kt Vt Y - G eta)/Y^3: vanishes iff eta = s Kt Vt Y/G")


def _exact_numbers_section(p, eq30, sm):
    p.say("", "Step 6. Exact numbers: two-disk system, direct solves vs the closed forms.",
          "  (statuses are chosen for the algebra, not taken from a load path: Vs* and k may "
          "have either sign here; the identities do not depend on it)")
    try:
        import numpy as np
    except Exception as exc:  # pragma: no cover
        p.holds("Exact numbers numpy import", False, repr(exc))
        return
    ex = two_disk_system(exact_numbers=True)
    lx0, ly0 = two_disk_box(ex)
    c, K = ex.c(), ex.K()
    g = sp.zeros(ex.n_dof, 1)
    g[ex.top] = -lx0
    Gam = sp.zeros(ex.n_dof, 1)
    Gam[ex.right], Gam[ex.top] = 1 / lx0, -1 / ly0
    cases = [
        ("all sticking -> 0-bottom slides (s=+1)", [("stick", 1)] * 5, 1, 1),
        ("0-1 sliding (s=-1) -> 0-left slides (s=-1)",
         [("stick", 1), ("stick", 1), ("slip", -1), ("stick", 1), ("stick", 1)], 0, -1),
    ]
    for name, before, a, sa in cases:
        after = list(before)
        after[a] = ("slip", sa)
        H, Hp = ex.H(before), ex.H(after)
        v, vp = H.LUsolve(g), Hp.LUsolve(g)
        ct = ex.contacts[a]
        cn, ctc = ex.columns(a, c)
        q = sa * ct.kt * ctc
        pv = ct.mu * ct.kn / ct.kt * cn + sa * ctc
        w = H.LUsolve(q)
        vals = {G: (g.T * v)[0], Y: (Gam.T * v)[0], Vs: (pv.T * v)[0], beta: (g.T * w)[0],
                eta: (Gam.T * w)[0], rho: (pv.T * w)[0]}
        p.say(f"  case: {name}")
        p.equal(f"SM exact numbers ({name})", sm(v, w, pv), vp,
                "Sherman-Morrison v' equals the direct solve of H' v' = gdot")
        Vst, Vstp = c.T * v / vals[Y], c.T * vp / (Gam.T * vp)[0]
        km = (Vst.T * K * ex.S(before) * Vst)[0]
        kmp = (Vstp.T * K * ex.S(after) * Vstp)[0]
        k0, k1 = 1 / vals[Y], 1 / (Gam.T * vp)[0]
        ex_dk = exact_dk_expr().subs(vals)
        e30 = eq30().subs({Kt: ct.kt, Vt: Vst[2 * a + 1],
                           Vs: eq7_vs(ct.mu, ct.kn, ct.kt, Vst[2 * a], Vst[2 * a + 1], sa),
                           s: sa})
        p.show("    Vs* of the flipping contact (pre-event)",
               eq7_vs(ct.mu, ct.kn, ct.kt, Vst[2 * a], Vst[2 * a + 1], sa))
        p.show("    k_micro before, after", (km, kmp))
        p.show("    k before, after", (k0, k1))
        p.show("    exact d k_micro, Eq. 30 (pre-event V*)", (kmp - km, e30))
        p.equal(f"Exact dk_micro closed form ({name})", ex_dk, kmp - km,
                "exact_dk_expr at the pre-event scalars = V*'^T K S' V*' - V*^T K S V*")
        p.equal(f"Exact dk_macro closed form ({name})", exact_dk_macro_expr().subs(vals),
                k1 - k0, "exact_dk_macro_expr = k' - k")
        p.equal(f"Exact dk_lambda closed form ({name})", exact_dk_lambda_expr().subs(vals),
                (g.T * vp)[0] - vals[G], "beta Vs/(1 - rho) = g.v' - g.v")
        p.equal(f"Eq28 = Eq30 exact numbers ({name})",
                (Vst.T * K * (ex.S(after) - ex.S(before)) * Vst)[0], e30,
                "V*^T K (S'-S) V* = -Kt Vt* Vs* sgnDt")
        p.say(f"    Eq. 30 and the exact change agree in sign: "
              f"{bool(sp.sign(e30) == sp.sign(kmp - km))}")
        f = {key: float(val) for key, val in vals.items()}
        num_ok = np.allclose(
            [exact_dk_numeric(f[G], f[Y], f[Vs], f[beta], f[eta], f[rho]),
             exact_dk_gamma_numeric(float(km), float(k0), f[Vs] / f[Y], f[beta], f[eta], f[rho]),
             exact_dk_macro_numeric(f[Y], f[Vs], f[eta], f[rho]),
             exact_dk_lambda_numeric(f[Vs], f[beta], f[rho]),
             eq30_numeric(float(ct.kt), float(Vst[2 * a + 1]),
                          float(eq7_vs(ct.mu, ct.kn, ct.kt, Vst[2 * a], Vst[2 * a + 1], sa)),
                          float(sa))],
            [float(kmp - km), float(kmp - km), float(k1 - k0), float((g.T * vp)[0] - vals[G]),
             float(e30)], rtol=1e-12, atol=1e-15)
        p.holds(f"Numeric API ({name})", num_ok,
                "the lambdified functions reproduce the exact numbers (floats, rtol 1e-12)")


def derive(verbose=False, eq30=eq30_expr, sherman_morrison=sherman_morrison):
    """Run the derivation.  ``eq30()`` (an expression in K_t, V_t, V_s, s) and
    ``sherman_morrison(v, w, p)`` may be altered copies (tests)."""
    p = Proof(TITLE, verbose)
    p.run(_block_section, "Eq30 block section", eq30)
    p.run(_system_section, "Eq30 system section", eq30)
    p.run(_sm_section, "Sherman-Morrison section", sherman_morrison)
    p.run(_gamma_section, "Exact per-gamma section")
    p.run(_exact_numbers_section, "Exact numbers section", eq30, sherman_morrison)
    return p


def check(**overrides):
    """List of ``(label, ok, text)``; never raises.  Overrides: ``eq30``, ``sherman_morrison``."""
    return derive(False, **overrides).results


def main():
    return derive(True).exit_code()


if __name__ == "__main__":
    raise SystemExit(main())
