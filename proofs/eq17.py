"""Eqs. 6, 9, 11, 13, 16, 17 on a small symbolic packing, in pwl/system/matrices.py conventions.

The system (``_builder.two_disk_system``): disk 0 touches the left wall, the
bottom wall and disk 1; disk 1 touches the right wall and the top wall.  The
disk-disk normal is a symbolic unit vector ``(n_x, n_y)``
(``n_x**2 + n_y**2 = 1``), radii ``r_0, r_1``, every contact has its own
``Kn_a, Kt_a, mu_a``, every sliding contact its own sign ``s_a``.  The
contact matrix ``c`` is built exactly as ``pwl.system.matrices.contact_matrix``
builds it (dofs ``(x, y, r*theta)`` per disk, right wall x, top wall y).

Derived:

1. **Eq. 13 / Eq. 6 from kinematics.**  The velocity of each body's material
   point at the contact point ``p = x_i - r_i n`` is ``v + omega z x (p - x)``
   (a wall only translates along its axis).  Projecting the relative velocity
   on ``n`` and ``t`` gives Eq. 6 as printed, and ``c^T v`` gives the same.
2. **Eq. 11 / Eq. 9 from statics.**  Summing ``Fn n + Ft t`` on i, its
   opposite on j, and the torques ``(p - x) x F`` gives Eq. 9 (torque
   ``r Ft`` on *both* bodies) and equals ``c F`` (torque / r on the
   ``r*theta`` rows; the force on a moving wall along its axis).
3. **Free pair.** For two free disks joined by one contact, ``f = c F`` has
   zero net force and zero net torque about the origin (torque of
   ``f`` at the centres plus ``r * (cF)_{r theta}``).
4. **Eq. 17.**  With ``f_ext(t) = c K D(t)`` (Eqs. 11, 12, 16) and ``dD/dt``
   given per contact by Eq. 5 (sticking), Eq. 8 (sliding) or 0 (open), with V
   from step 1: ``d f_ext/dt = c K S c^T v`` for mixed statuses.
5. ``H = c K S c^T`` is symmetric when every closed contact sticks and not
   symmetric when one slides (exact numbers).
6. **Tie to the code.**  The symbolic ``c``, ``S`` and ``K`` evaluated at the
   exact-number system equal ``pwl.system.matrices.contact_matrix``,
   ``status_matrix`` and ``stiffness_diagonal`` (compared as floats, 1e-12).

Run ``python -m proofs.eq17``.
"""
from __future__ import annotations

import sympy as sp

from ._builder import BOTTOM, LEFT, RIGHT, TOP, Proof, eq5_rates, eq8_rates, free_pair_system, two_disk_system

TITLE = "Eq. 17 (and Eqs. 6, 9, 11, 13) on a symbolic two-disk packing"

t_ = sp.Symbol("t", real=True)


def default_c(system):
    """The contact matrix as built by the builder (pwl/system/matrices.py conventions)."""
    return system.c()


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def _zcross(omega, d):
    """``omega z x d`` for a 2-vector ``d``."""
    return sp.Matrix([-omega * d[1], omega * d[0]])


def _contact_point(system, ct):
    return system.centres[ct.i] - system.radii[ct.i] * sp.Matrix(ct.n)


def kinematic_V(system, v):
    """(Vn, Vt) per contact from rigid-body kinematics at the contact point."""
    out = []
    for ct in system.contacts:
        n, t = sp.Matrix(ct.n), sp.Matrix(ct.t)
        p = _contact_point(system, ct)

        def point_velocity(b):
            if b < 0:  # a wall translates along its own axis only
                return system.body_velocity(v, b)
            omega = v[3 * b + 2] / system.radii[b]  # v holds u = r omega
            return system.body_velocity(v, b) + _zcross(omega, p - system.centres[b])

        w = point_velocity(ct.i) - point_velocity(ct.j)
        out += [w.dot(n), w.dot(t)]
    return sp.Matrix(out)


def eq6_V(system, v):
    """Eq. 6 as printed: ``Vn = (v_i - v_j).n``, ``Vt = (v_i - v_j).t + r_i w_i + r_j w_j``."""
    out = []
    for ct in system.contacts:
        n, t = sp.Matrix(ct.n), sp.Matrix(ct.t)
        dv = system.body_velocity(v, ct.i) - system.body_velocity(v, ct.j)
        rot = v[3 * ct.i + 2] + (v[3 * ct.j + 2] if ct.j >= 0 else 0)  # r omega = u
        out += [dv.dot(n), dv.dot(t) + rot]
    return sp.Matrix(out)


def physical_forces(system, F):
    """Generalised force on every dof from Eq. 9 physics (torque from the contact point).

    Returns ``(f, torque)`` where ``f`` is the generalised force vector (torque/r
    on the ``r*theta`` rows, the axis component on moving wall dofs) and
    ``torque`` the list of physical torques per disk.
    """
    f = sp.zeros(system.n_dof, 1)
    torque = [sp.Integer(0)] * system.n_disks
    for a, ct in enumerate(system.contacts):
        n, t = sp.Matrix(ct.n), sp.Matrix(ct.t)
        Fi = F[2 * a] * n + F[2 * a + 1] * t  # force on i; j gets -Fi
        p = _contact_point(system, ct)
        for b, force in ((ct.i, Fi), (ct.j, -Fi)):
            if b >= 0:
                f[3 * b] += force[0]
                f[3 * b + 1] += force[1]
                torque[b] += _cross(p - system.centres[b], force)
            else:
                dof = system.wall_dof(b)
                if dof is not None:
                    f[dof] += force[0] if b == RIGHT else force[1]
    for b in range(system.n_disks):
        f[3 * b + 2] = torque[b] / system.radii[b]
    return f, torque


def _kinematics_section(p, c_builder):
    sysm = two_disk_system()
    rel = sysm.relations
    c = c_builder(sysm)
    v = sysm.velocity_symbols()
    p.say("", "Step 1. V = c^T v reproduces Eq. 6, and Eq. 6 is rigid-body kinematics.",
          "  Contacts: " + ", ".join(ct.name for ct in sysm.contacts),
          "  dofs: (x0, y0, r0 th0, x1, y1, r1 th1, x_right, y_top); "
          "disk-disk normal (n_x, n_y) from disk 1 to disk 0, unit.")
    p.show("  c", c)
    Vk = kinematic_V(sysm, v)
    V6 = eq6_V(sysm, v)
    Vc = c.T * v
    p.show("  (Vn, Vt) of contact 0-1 from kinematics, reduced",
           sp.Matrix([sp.factor(sp.expand(x).subs(sysm.contacts[2].n[1]**2,
                                                  1 - sysm.contacts[2].n[0]**2))
                      for x in Vk[4:6]]).T)
    p.show("  (Vn, Vt) of contact 0-1 from c^T v", Vc[4:6, :].T)
    p.equal("Eq6 = kinematics", V6, Vk,
            "Eq. 6 equals (v + omega z x (p - x)) projected on n, t at p = x_i - r_i n", rel)
    p.equal("Eq13 V = c^T v", Vc, Vk, "c^T v equals the kinematic (Vn, Vt) of every contact", rel)


def _statics_section(p, c_builder):
    sysm = two_disk_system()
    rel = sysm.relations
    c = c_builder(sysm)
    F = sp.Matrix([sym for a in range(sysm.m) for sym in sp.symbols(f"Fn_{a} Ft_{a}", real=True)])
    p.say("", "Step 2. f = c F (Eq. 11) is the resultant of the contact forces (Eq. 9).")
    fphys, torque = physical_forces(sysm, F)
    for b in range(sysm.n_disks):
        eq9 = sysm.radii[b] * sum(
            (F[2 * a + 1] for a, ct in enumerate(sysm.contacts) if b in (ct.i, ct.j)),
            sp.Integer(0))
        p.show(f"  torque on disk {b} from (p - x) x F, reduced",
               sp.factor(sp.expand(torque[b]).subs(sysm.contacts[2].n[1]**2,
                                                   1 - sysm.contacts[2].n[0]**2)))
        p.equal(f"Eq9 torque disk {b}", torque[b], eq9,
                "torque = r * sum of Ft over the disk's contacts, same sign on i and j", rel)
    p.show("  c F", (c * F).T)
    p.equal("Eq11 f = cF", c * F, fphys,
            "c F equals the summed forces, torque/r, and wall axis forces", rel)

    p.say("", "Step 3. A free pair: f = cF has zero net force and zero net torque about 0.")
    pair = free_pair_system()
    cp = c_builder(pair)
    f = cp * sp.Matrix(sp.symbols("Fn_0 Ft_0", real=True))
    net_f = sp.Matrix([f[0] + f[3], f[1] + f[4]])
    net_tau = sum((_cross(pair.centres[b], sp.Matrix([f[3 * b], f[3 * b + 1]]))
                   + pair.radii[b] * f[3 * b + 2] for b in (0, 1)), sp.Integer(0))
    p.show("  net force", net_f.T)
    p.show("  net torque about 0 (centres' moments + r (cF)_theta)", sp.factor(sp.expand(net_tau)))
    p.say("  (zero because n is a unit vector: n x t = -(n_x**2 + n_y**2) = -1)")
    p.zero("Eq11 free pair net force", net_f, "sum of the pair's forces is 0", pair.relations)
    p.zero("Eq11 free pair net torque", net_tau,
           "x_0 x f_0 + r_0 tau_0/r_0 + x_1 x f_1 + r_1 tau_1/r_1 = 0 "
           "(x_1 = x_0 - (r_0 + r_1) n)", pair.relations)


def _eq17_section(p, c_builder):
    sysm = two_disk_system()
    c = c_builder(sysm)
    v = sysm.velocity_symbols()
    K = sysm.K()
    Vk = kinematic_V(sysm, v)
    s = sp.symbols("s_0:5", real=True)
    cases = {
        "all sticking": [("stick", s[a]) for a in range(5)],
        "mixed (0-left slides, 0-1 slides, 1-right open, 1-top slides)":
            [("slip", s[0]), ("stick", s[1]), ("slip", s[2]), ("open", s[3]), ("slip", s[4])],
    }
    p.say("", "Step 4. Eq. 17: d/dt (c K D(t)) with dD/dt from Eqs. 5/8 equals c K S c^T v.")
    for name, statuses in cases.items():
        D, rates = [], []
        for a, (ct, (kind, sa)) in enumerate(zip(sysm.contacts, statuses)):
            if kind == "open":  # no springs: D = 0, no rate
                D += [sp.Integer(0), sp.Integer(0)]
                rates += [None, None]
                continue
            D += [sp.Function(f"Dn_{a}")(t_), sp.Function(f"Dt_{a}")(t_)]
            r = (eq5_rates(Vk[2 * a], Vk[2 * a + 1]) if kind == "stick"
                 else eq8_rates(ct.mu, ct.kn, ct.kt, Vk[2 * a], Vk[2 * a + 1], sa))
            rates += [r[0], r[1]]
        D = sp.Matrix(D)
        fext = c * K * D  # Eq. 16 with Eqs. 11-12: f_ext = -cF = c K D
        dfext = fext.diff(t_)
        sub = {sp.Derivative(d, t_): r for d, r in zip(D, rates) if r is not None}
        lhs = dfext.subs(sub)
        rhs = sysm.H(statuses, c=c) * v
        p.say(f"  case: {name}")
        p.show("    d f_ext/dt on the right-wall dof (after substituting dD/dt)",
               sp.expand(lhs[sysm.right]))
        p.equal(f"Eq17 ({name})", lhs, rhs,
                "d/dt(c K D) with Eqs. 5/8 and kinematic V equals c K S c^T v",
                sysm.relations_with(*s))


def _symmetry_section(p, c_builder):
    p.say("", "Step 5. H is symmetric with all contacts sticking, not with one sliding.")
    sysm = two_disk_system()
    c = c_builder(sysm)
    H = sysm.H([("stick", 1)] * 5, c=c)
    p.zero("Eq17 H symmetric (all stick)", H - H.T, "H - H^T = 0 when no contact slides",
           sysm.relations)
    ex = two_disk_system(exact_numbers=True)
    Hs = ex.H([("stick", 1), ("stick", 1), ("slip", 1), ("stick", 1), ("stick", 1)],
              c=c_builder(ex))
    asym = Hs - Hs.T
    p.show("  H - H^T with contact 0-1 sliding (exact numbers)", asym)
    p.holds("Eq17 H not symmetric (one slides)", asym != sp.zeros(*asym.shape),
            "a sliding contact makes H non-symmetric")


def _tie_section(p):
    p.say("", "Step 6. Tie the convention to pwl.system.matrices (floats only in this comparison).")
    try:
        import numpy as np

        from pwl.system.contacts import Status, Wall
        from pwl.system.matrices import DofMap, contact_matrix, status_matrix, stiffness_diagonal
    except Exception as exc:
        p.holds("Tie pwl.system.matrices import", False, f"cannot import pwl.system.matrices: {exc!r}")
        return
    p.holds("Tie wall codes", (int(Wall.LEFT), int(Wall.RIGHT), int(Wall.BOTTOM), int(Wall.TOP))
            == (LEFT, RIGHT, BOTTOM, TOP), "pwl.system.contacts.Wall codes equal the builder's")
    ex = two_disk_system(exact_numbers=True)
    normals = np.array([[float(x) for x in ct.n] for ct in ex.contacts])
    i = np.array([ct.i for ct in ex.contacts])
    j = np.array([ct.j for ct in ex.contacts])
    radii = np.array([float(r) for r in ex.radii])
    dofs = DofMap.from_rattlers(np.zeros(2, dtype=bool))
    c_code = contact_matrix(normals, radii, i, j, dofs).toarray()
    c_sym = np.array(ex.c().tolist(), dtype=float)
    p.show("  pwl contact_matrix", sp.Matrix(c_code.round(12)))
    p.holds("Tie c = pwl.system.matrices.contact_matrix",
            c_code.shape == c_sym.shape and np.allclose(c_code, c_sym, rtol=0, atol=1e-12),
            "symbolic c (exact numbers) equals contact_matrix to 1e-12")
    kn = np.array([float(ct.kn) for ct in ex.contacts])
    kt = np.array([float(ct.kt) for ct in ex.contacts])
    mu = np.array([float(ct.mu) for ct in ex.contacts])
    k_code = stiffness_diagonal(kn, kt, mu)
    k_sym = np.array([float(x) for x in ex.K().diagonal()])
    p.holds("Tie K = pwl.system.matrices.stiffness_diagonal", np.allclose(k_code, k_sym, atol=1e-12),
            "diag(Kn, Kt, ...) agrees")
    statuses = [("slip", 1), ("stick", 1), ("slip", -1), ("open", 1), ("stick", 1)]
    code = {"stick": Status.STICK, "slip": Status.SLIP, "open": Status.OPEN}
    st = np.array([code[k] for k, _ in statuses])
    sg = np.array([float(sv) for _, sv in statuses])
    s_code = status_matrix(st, sg, mu, kn, kt).toarray()
    s_sym = np.array(ex.S(statuses).tolist(), dtype=float)
    p.holds("Tie S = pwl.system.matrices.status_matrix", np.allclose(s_code, s_sym, atol=1e-12),
            "block-diagonal S (slip +1, stick, slip -1, open, stick) agrees")


def derive(verbose=False, c_builder=default_c):
    """Run the derivation.  ``c_builder(system) -> Matrix`` may build an altered c (tests)."""
    p = Proof(TITLE, verbose)
    p.run(_kinematics_section, "Eq6/13 section", c_builder)
    p.run(_statics_section, "Eq9/11 section", c_builder)
    p.run(_eq17_section, "Eq17 section", c_builder)
    p.run(_symmetry_section, "Eq17 symmetry section", c_builder)
    p.run(_tie_section, "Tie section")
    return p


def check(**overrides):
    """List of ``(label, ok, text)``; never raises.  Override: ``c_builder``."""
    return derive(False, **overrides).results


def main():
    return derive(True).exit_code()


if __name__ == "__main__":
    raise SystemExit(main())
