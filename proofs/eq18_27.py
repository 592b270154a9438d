"""Eqs. 18-27: power balance, slip dissipation, and the microscopic stiffness V*^T K S V*.

Definitions used: equilibrium ``f_ext = c K D`` (Eq. 16 with Eqs. 11-12),
``dD/dt = S V`` (Eq. 14), ``V = c^T v`` (Eq. 13), Eq. 7 for Vs, the linearised
stress control of Eq. 1 (docs/theory.md): the walls are pushed inward by
``Fx = P0 Ly0`` (right wall) and ``Fy = Lx0 (P0 + dsig)`` (top wall), i.e.
``f_ext = -Fx`` on the right-wall dof, ``-Fy`` on the top-wall dof, and the
load parameter ``lambda = dsig`` has ``gdot = d f_ext / d lambda = -Lx0`` on
the top-wall dof.  The strain is pwl's ``gamma = dLx/Lx0 - dLy/Ly0``.

**Sign note.** The paper's Eq. 2 prints ``gamma = Ly/Ly0 - Lx/Lx0``;
pwl uses the opposite sign, so that compression along y gives
``gamma > 0`` and a positive stiffness.  Step 2 below shows why the printed
pair of Eqs. 18/22 forces that choice: the paper's Eq. 18 is *minus* the
power injected by the walls, while Eq. 22 is the injected power.

Derived:

1. ``f_ext . v = (K D) . V`` (Eq. 22 with ``P = -F.V``), and
   ``(K D) . V = d/dt (1/2 D^T K D) + sum over sliding contacts of
   Kt |Dt| Vs`` (from Eq. 8; zero extra for sticking ones).
2. ``f_ext . v = -(Fx dLx/dt + Fy dLy/dt) = -P_Eq18``; at constant volume to
   first order ``f_ext . v = (Lx0 Ly0 / 2) dsig dgamma/dt`` with pwl's
   gamma (``= (Lx0 Ly0/2) dsig dgamma_paper/dt`` for the printed Eq. 18).
3. Eq. 25: ``dV*/dgamma = 0`` (``r`` linear in gamma in a piece) and Eq. 27:
   ``d/dgamma [(K D) . V*] = V*^T K S V*`` when ``dD/dgamma = S V*``.
4. The exact link to the macroscopic ``k = d dsig / d gamma``:
   ``V*^T K S V* = (gdot . v*_gamma) dlambda/dgamma = -Lx0 (dLy/dgamma) k``,
   derived twice (from the power balance, and from ``H v_lambda = gdot``,
   also checked in exact numbers with a sliding contact, H non-symmetric).
   With constant volume ``dLy/dgamma = -Ly0/2`` so the factor is
   ``Lx0 Ly0 / 2``.

Run ``python -m proofs.eq18_27``.
"""
from __future__ import annotations

import sympy as sp

from ._builder import Proof, eq7_vs, two_disk_box, two_disk_system

TITLE = "Eqs. 18-27: power balance, slip dissipation, V*^T K S V* and the factor Lx0 Ly0/2"

t_ = sp.Symbol("t", real=True)
gam = sp.Symbol("gamma", real=True)
Lx0, Ly0, P0 = sp.symbols("L_x0 L_y0 P_0", positive=True)
dsig, k = sp.symbols("Delta_sigma k", real=True)
vLx, vLy = sp.symbols("dLx/dt dLy/dt", real=True)

#: the constant-volume factor V*^T K S V* / k (docs/theory.md, Eq. 27')
CV_FACTOR = Lx0 * Ly0 / 2


def slip_dissipation(kt, dt_, s, vs):
    """Slip dissipation rate of one sliding contact: ``Kt |Dt| Vs`` with ``|Dt| = s Dt``."""
    return kt * s * dt_ * vs


MIXED = "0-left slides, 0-1 slides, 1-right open, 1-top slides"


def _statuses(s):
    return [("slip", s[0]), ("stick", s[1]), ("slip", s[2]), ("open", s[3]), ("slip", s[4])]


def _power_section(p, dissipation):
    sysm = two_disk_system()
    c, K = sysm.c(), sysm.K()
    v = sysm.velocity_symbols()
    s = sp.symbols("s_0:5", real=True)
    st = _statuses(s)
    rel = sysm.relations_with(*s)
    p.say("", "Step 1. Power balance (Eqs. 16, 22) and its split into storage + slip "
              f"dissipation, on the two-disk system with {MIXED}.")
    # D(t): open contacts carry no springs
    Dfun = []
    for a, (kind, _) in enumerate(st):
        Dfun += ([sp.Integer(0)] * 2 if kind == "open" else
                 [sp.Function(f"Dn_{a}")(t_), sp.Function(f"Dt_{a}")(t_)])
    D = sp.Matrix(Dfun)
    V = c.T * v
    fext = c * K * D
    P_ext = (fext.T * v)[0]
    F = -K * D
    P22 = -(F.T * V)[0]
    p.say("  P = -F . V with F = -K D (Eq. 22) is (K D) . V; with f_ext = c K D (Eq. 16):")
    p.equal("Eq22 f_ext.v = (KD).V", P_ext, P22,
            "with f_ext = c K D, f_ext . v = (K D) . (c^T v) = -F . V")
    E = (D.T * K * D)[0] / 2
    S = sysm.S(st)
    dE = sp.diff(E, t_).subs({sp.Derivative(d, t_): r for d, r in zip(D, S * V) if d != 0})
    diss = sp.Integer(0)
    for a, ((kind, sa), ct) in enumerate(zip(st, sysm.contacts)):
        if kind == "slip":
            vs = eq7_vs(ct.mu, ct.kn, ct.kt, V[2 * a], V[2 * a + 1], sa)
            diss += dissipation(ct.kt, D[2 * a + 1], sa, vs)
    p.equal("Eq22 power = dE/dt + slip dissipation", P_ext, dE + diss,
            "f_ext.v = d/dt(1/2 D^T K D) + sum_sliding Kt |Dt| Vs  (dD/dt = S V)", rel)

    p.say("  Per sliding contact (one block):")
    mu, Kn, Kt = sp.symbols("mu K_n K_t", positive=True)
    Dn, Dt, Vn, Vt, s1 = sp.symbols("D_n D_t V_n V_t s", real=True)
    Kb = sp.diag(Kn, Kt)
    Db, Vb = sp.Matrix([Dn, Dt]), sp.Matrix([Vn, Vt])
    Sb = sp.Matrix([[1, 0], [-mu * Kn / Kt * s1, 0]])
    gap = sp.factor(((Kb * Db).T * Vb - (Kb * Db).T * Sb * Vb)[0])
    p.show("    (KD).V - (KD).(S V)", gap)
    vs1 = eq7_vs(mu, Kn, Kt, Vn, Vt, s1)
    p.show("    Kt |Dt| Vs = Kt (s Dt) Vs", sp.expand(Kt * s1 * Dt * vs1))
    p.equal("Eq8 block dissipation = Kt|Dt|Vs", gap, dissipation(Kt, Dt, s1, vs1),
            "(KD).V - (KD).SV = Kt Dt (Vt + mu Kn/Kt Vn s) = Kt |Dt| Vs  (s**2 = 1)",
            [(s1, s1**2 - 1)])
    p.say("    Sliding contacts have Vs >= 0, so the dissipation Kt |Dt| Vs is >= 0.")


def _eq18_section(p, cv_factor):
    p.say("", "Step 2. External power vs Eq. 18, and the sign of gamma.")
    Fx, Fy = P0 * Ly0, Lx0 * (P0 + dsig)  # linearised Eq. 1 (inward magnitudes)
    P_inj = (-Fx) * vLx + (-Fy) * vLy  # f_ext . v on the wall dofs (v_R = dLx/dt, v_T = dLy/dt)
    P18 = Fx * vLx + Fy * vLy
    p.show("  f_ext . v (walls pushed inward)", sp.expand(P_inj))
    p.show("  Eq. 18 as printed, Fx dLx/dt + Fy dLy/dt", sp.expand(P18))
    p.zero("Eq18 injected power = -Eq18", P_inj + P18,
           "the power the walls inject is minus the printed Eq. 18")
    cv = sp.solve(sp.Eq(Ly0 * vLx + Lx0 * vLy, 0), vLx)[0]  # d(Lx Ly)/dt = 0 to first order
    p.show("  constant volume to first order: dLx/dt", cv)
    gdot_design = vLx / Lx0 - vLy / Ly0
    gdot_paper = -gdot_design
    P_cv = sp.simplify(P_inj.subs(vLx, cv))
    p.show("  f_ext . v at constant volume", P_cv)
    p.show("  ... / (dsig * dgamma/dt) with pwl gamma = dLx/Lx0 - dLy/Ly0",
           sp.simplify(P_cv / (dsig * gdot_design.subs(vLx, cv))))
    p.show("  ... / (dsig * dgamma/dt) with the paper's Eq. 2 gamma",
           sp.simplify(P_cv / (dsig * gdot_paper.subs(vLx, cv))))
    p.equal("Eq20 injected power, pwl gamma", P_cv, cv_factor * dsig * gdot_design.subs(vLx, cv),
            "f_ext . v = (Lx0 Ly0/2) dsig dgamma/dt with gamma = dLx/Lx0 - dLy/Ly0 (docs/theory.md)")
    p.equal("Eq20 printed Eq18, paper gamma", sp.simplify(P18.subs(vLx, cv)),
            cv_factor * dsig * gdot_paper.subs(vLx, cv),
            "printed Eq. 18 = (Lx0 Ly0/2) dsig dgamma_paper/dt: consistent with printed Eq. 2, "
            "but it is minus the injected power of Eq. 22, hence pwl's sign flip")
    p.say("  (The printed Eq. 20, P = gamma_dot dsig, omits this factor Lx0 Ly0/2.)")


def _eq27_section(p):
    p.say("", "Step 3. Eqs. 24-27 within a piece: dV*/dgamma = 0 and "
              "d/dgamma[(KD).V*] = V*^T K S V*.")
    sysm = two_disk_system()
    c, K = sysm.c(), sysm.K()
    s = sp.symbols("s_0:5", real=True)
    st = _statuses(s)
    S = sysm.S(st)
    vstar = sp.Matrix([sp.Symbol(f"w_{q}", real=True) for q in range(sysm.n_dof)])  # dr/dgamma
    r0 = sp.Matrix([sp.Symbol(f"r0_{q}", real=True) for q in range(sysm.n_dof)])
    g0 = sp.Symbol("gamma_0", real=True)
    r = r0 + vstar * (gam - g0)  # gamma = Gamma . r + const, c constant: r linear in gamma
    Vstar = c.T * r.diff(gam)
    p.zero("Eq25 dV*/dgamma = 0", Vstar.diff(gam), "V* = c^T dr/dgamma is constant in a piece")
    D = []
    for a, (kind, _) in enumerate(st):
        D += ([sp.Integer(0)] * 2 if kind == "open" else
              [sp.Function(f"Dn_{a}")(gam), sp.Function(f"Dt_{a}")(gam)])
    D = sp.Matrix(D)
    power_per_gamma = ((K * D).T * Vstar)[0]  # Eq. 24: (KD).V*
    kmicro = sp.diff(power_per_gamma, gam).subs(
        {sp.Derivative(d, gam): rr for d, rr in zip(D, S * Vstar) if d != 0})
    p.equal("Eq27 k_micro = V*^T K S V*", kmicro, (Vstar.T * K * S * Vstar)[0],
            "d/dgamma[(KD).V*] with dD/dgamma = S V* (Eq. 25) is V*^T K S V*",
            sysm.relations_with(*s))


def _factor_section(p, cv_factor):
    p.say("", "Step 4. The exact factor linking V*^T K S V* to k = d dsig/d gamma.")
    # Route A: power balance per unit gamma (exact; Lx', Ly' constant in a piece)
    Lxp, Lyp = sp.symbols("dLx/dgamma dLy/dgamma", real=True)
    lam = sp.Function("lambda")(gam)
    fext_dot_vstar = (-P0 * Ly0) * Lxp + (-Lx0 * (P0 + lam)) * Lyp  # (KD).V* by Step 1
    kA = sp.diff(fext_dot_vstar, gam).subs(sp.Derivative(lam, gam), k)
    p.show("  route A: d/dgamma (f_ext . v*)", kA)
    # Route B: H v_lambda = gdot, v*_gamma = v_lambda dlambda/dgamma
    p.say("  route B: H v_l = gdot  =>  v*^T H v* = (dl/dg)^2 v_l^T (H v_l) "
          "= (dl/dg) (gdot . v*_gamma), gdot . v*_gamma = -Lx0 dLy/dgamma")
    Hg = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"h_{i}{j}", real=True))  # generic, non-symmetric
    vl = sp.Matrix(sp.symbols("vl_0:3", real=True))  # any v_lambda, and gdot := H v_lambda
    gg = Hg * vl
    kap = sp.Symbol("kappa", real=True)  # dlambda/dgamma
    p.zero("Eq27 v*^T H v* = kappa (gdot.v*) (generic H)",
           (kap * vl).T * Hg * (kap * vl) - kap * gg.T * (kap * vl),
           "for any H (symmetric or not) and v_lambda with H v_lambda = gdot, generic 3x3")
    kB = -Lx0 * Lyp * k  # kappa (gdot . v*_gamma) with gdot = -Lx0 e_top, kappa = k
    p.equal("Eq27 routes A and B agree", kA, kB,
            "V*^T K S V* = -Lx0 (dLy/dgamma) k both from power balance and from H v = gdot")

    p.say("  exact numbers: two-disk system, contact 0-1 sliding (H non-symmetric)")
    ex = two_disk_system(exact_numbers=True)
    lx0, ly0 = two_disk_box(ex)
    st = [("stick", 1), ("stick", 1), ("slip", 1), ("stick", 1), ("stick", 1)]
    H = ex.H(st)
    g = sp.zeros(ex.n_dof, 1)
    g[ex.top] = -lx0
    v_l = H.LUsolve(g)
    dgam_dl = v_l[ex.right] / lx0 - v_l[ex.top] / ly0
    kappa = 1 / dgam_dl
    v_g = v_l * kappa
    Vs_ = ex.c().T * v_g
    kmicro = (Vs_.T * ex.K() * ex.S(st) * Vs_)[0]
    p.show("  Lx0, Ly0", (lx0, ly0))
    p.show("  k = dsig/dgamma", kappa)
    p.show("  V*^T K S V*", kmicro)
    p.show("  dLy/dgamma", v_g[ex.top])
    p.equal("Eq27 exact numbers", kmicro, kappa * (g.T * v_g)[0],
            "V*^T K S V* = (gdot . v*_gamma) dlambda/dgamma in exact arithmetic")
    p.equal("Eq27 exact numbers, -Lx0 dLy/dgamma k", kmicro, -lx0 * v_g[ex.top] * kappa,
            "... = -Lx0 (dLy/dgamma) k")
    p.show("  (V*^T K S V*/k) / (Lx0 Ly0/2): how far constant volume is off here",
           sp.nsimplify(kmicro / kappa / (lx0 * ly0 / 2)))

    p.say("  constant volume: Ly0 dLx + Lx0 dLy = 0 and dgamma = dLx/Lx0 - dLy/Ly0 = 1")
    sol = sp.solve([sp.Eq(Ly0 * Lxp + Lx0 * Lyp, 0), sp.Eq(Lxp / Lx0 - Lyp / Ly0, 1)],
                   [Lxp, Lyp], dict=True)[0]
    p.show("  dLx/dgamma, dLy/dgamma", (sol[Lxp], sol[Lyp]))
    factor = sp.simplify(kB.subs(sol) / k)
    p.show("  V*^T K S V* / k at constant volume", factor)
    p.equal("Eq27 constant-volume factor", factor, cv_factor,
            "V*^T K S V* = (Lx0 Ly0/2) k  (with the paper's gamma sign it would be -Lx0 Ly0/2)")


def _tie_section(p):
    p.say("", "Step 5. Tie gdot to pwl.system.matrices.external_force (floats only here).")
    try:
        import numpy as np

        from pwl.system.matrices import DofMap, external_force
    except Exception as exc:
        p.holds("Tie pwl.system.matrices.external_force import", False, f"cannot import: {exc!r}")
        return
    ex = two_disk_system(exact_numbers=True)
    lx0, ly0 = (float(x) for x in two_disk_box(ex))
    dofs = DofMap.from_rattlers(np.zeros(2, dtype=bool))
    p0 = 1e-3
    f0 = external_force(dofs, lx0, ly0, p0, 0.0)
    f1 = external_force(dofs, lx0, ly0, p0, 1.0)
    g = np.zeros(dofs.n_dof)
    g[dofs.top] = -lx0
    fl = np.zeros(dofs.n_dof)
    fl[dofs.right], fl[dofs.top] = -p0 * ly0, -lx0 * p0
    p.holds("Tie gdot = d external_force / d dsig", np.allclose(f1 - f0, g, atol=1e-12),
            "gdot is -Lx0 on the top-wall dof, 0 elsewhere")
    p.holds("Tie f_ext(dsig=0) = (-P0 Ly0, -P0 Lx0) on walls", np.allclose(f0, fl, atol=1e-15),
            "the linearised Eq. 1 used in Step 2 is the code's")


def derive(verbose=False, cv_factor=CV_FACTOR, dissipation=slip_dissipation):
    """Run the derivation.  ``cv_factor`` (expression in ``L_x0, L_y0``) and
    ``dissipation(kt, dt, s, vs)`` may be altered copies (tests)."""
    p = Proof(TITLE, verbose)
    p.say("Sign convention: gamma = dLx/Lx0 - dLy/Ly0 (docs/theory.md), the opposite "
          "of the paper's printed Eq. 2 (gamma = Ly/Ly0 - Lx/Lx0).")
    p.run(_power_section, "Eq22 section", dissipation)
    p.run(_eq18_section, "Eq18/20 section", cv_factor)
    p.run(_eq27_section, "Eq24-27 section")
    p.run(_factor_section, "Eq27 factor section", cv_factor)
    p.run(_tie_section, "Tie section")
    return p


def check(**overrides):
    """List of ``(label, ok, text)``; never raises.  Overrides: ``cv_factor``, ``dissipation``."""
    return derive(False, **overrides).results


def main():
    return derive(True).exit_code()


if __name__ == "__main__":
    raise SystemExit(main())
