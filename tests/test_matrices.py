"""The contact matrix c, K, S and H against independent routes.

* columns of c against finite differences of the nonlinear gap and of the
  rigid-body displacement of the material contact points;
* f = cF balances forces and torques over a free pair;
* the prepared packing satisfies f_ext = c K D;
* S blocks against Eq. 15 written out by hand.
"""
import numpy as np

from pwl.system.contacts import Status
from pwl.system.geometry import contact_geometry, tangents
from pwl.system.matrices import (
    DofMap,
    contact_matrix,
    external_force,
    status_matrix,
    stiffness_diagonal,
    stiffness_matrix,
)
from pwl.system.packing import Box


def _rot(v, angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1)


def _moved(packing, dofs, k, eps):
    """Positions, box and rotations after moving dof k by eps."""
    pos = packing.positions.copy()
    theta = np.zeros(packing.n_disks)
    box = packing.box
    if k == dofs.right:
        box = Box(box.x_left, box.x_right + eps, box.y_bottom, box.y_top)
    elif k == dofs.top:
        box = Box(box.x_left, box.x_right, box.y_bottom, box.y_top + eps)
    else:
        disk = int(np.flatnonzero(dofs.disk_dof == k - k % 3)[0])
        if k % 3 < 2:
            pos[disk, k % 3] += eps
        else:
            theta[disk] = eps / packing.radii[disk]
    return pos, box, theta


def _material_slip(packing, pos, box, theta):
    """Tangential displacement of the material contact points (rigid kinematics)."""
    i, j = packing.contacts_i, packing.contacts_j
    n0, _ = contact_geometry(packing.positions, packing.radii, packing.box, i, j)
    t0 = tangents(n0)
    arm_i = -packing.radii[i][:, None] * n0
    disp_i = pos[i] - packing.positions[i] + _rot(arm_i, theta[i]) - arm_i
    pair = j >= 0
    jj = np.where(pair, j, 0)
    arm_j = packing.radii[jj][:, None] * n0
    disp_j = np.where(pair[:, None], pos[jj] - packing.positions[jj] + _rot(arm_j, theta[jj]) - arm_j, 0.0)
    return np.einsum("ij,ij->i", disp_i - disp_j, t0)


def test_columns_match_finite_differences(packing30):
    p = packing30
    dofs = DofMap.from_rattlers(p.rattler)
    normals, dn0 = contact_geometry(p.positions, p.radii, p.box, p.contacts_i, p.contacts_j)
    c = contact_matrix(normals, p.radii, p.contacts_i, p.contacts_j, dofs).toarray()
    eps = 1e-7
    for k in range(dofs.n_dof):
        plus, minus = _moved(p, dofs, k, eps), _moved(p, dofs, k, -eps)
        dgap = (contact_geometry(plus[0], p.radii, plus[1], p.contacts_i, p.contacts_j)[1]
                - contact_geometry(minus[0], p.radii, minus[1], p.contacts_i, p.contacts_j)[1]) / (2 * eps)
        dslip = (_material_slip(p, *plus) - _material_slip(p, *minus)) / (2 * eps)
        np.testing.assert_allclose(c[k, 0::2], dgap, atol=1e-6, err_msg=f"normal column, dof {k}")
        np.testing.assert_allclose(c[k, 1::2], dslip, atol=1e-6, err_msg=f"tangential column, dof {k}")


def test_free_pair_force_and_torque_balance():
    # two disks exactly touching, so both contact points coincide
    radii = np.array([1.0, 0.9])
    n = np.array([np.cos(2.3), np.sin(2.3)])
    pos = np.array([[0.3, 0.2], [0.3, 0.2]])
    pos[1] = pos[0] - (radii[0] + radii[1]) * n
    dofs = DofMap.from_rattlers(np.array([False, False]))
    c = contact_matrix(n[None, :], radii, np.array([0]), np.array([1]), dofs).toarray()
    F = np.array([0.7, -0.3])
    f = c @ F
    fi, fj = f[0:2], f[3:5]
    np.testing.assert_allclose(fi + fj, 0.0, atol=1e-15)
    # torques from the generalised forces on r*theta dofs, and the moment of the
    # forces about the origin, applied at the centres
    tau = radii[0] * f[2] + radii[1] * f[5]
    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]
    moment = cross(pos[0], fi) + cross(pos[1], fj)
    np.testing.assert_allclose(tau + moment, 0.0, atol=1e-14)
    # the force on i is Fn n + Ft t (Eq. 9) with t = (n_y, -n_x)
    np.testing.assert_allclose(fi, F[0] * n + F[1] * np.array([n[1], -n[0]]), atol=1e-15)


def test_prepared_packing_satisfies_equilibrium(packing50):
    p = packing50
    dofs = DofMap.from_rattlers(p.rattler)
    normals, _ = contact_geometry(p.positions, p.radii, p.box, p.contacts_i, p.contacts_j)
    c = contact_matrix(normals, p.radii, p.contacts_i, p.contacts_j, dofs)
    closed = p.dn < 0
    D = np.zeros(2 * p.n_contacts)
    D[0::2] = np.where(closed, p.dn, 0.0)
    kdiag = stiffness_diagonal(np.full(p.n_contacts, p.material.kn), np.full(p.n_contacts, p.material.kt),
                               p.mu_per_contact())
    fext = external_force(dofs, p.box.lx, p.box.ly, p.pressure)
    mean_f = (-p.material.kn * p.dn[closed]).mean()
    assert np.abs(c @ (kdiag * D) - fext).max() <= 1e-10 * mean_f


def test_status_blocks_are_eq15():
    mu, kn, kt = np.array([0.5, 0.5, 0.4, 0.3]), np.array([1.0, 1.0, 2.0, 1.0]), np.array([0.5, 0.5, 0.7, 0.2])
    status = np.array([Status.STICK, Status.SLIP, Status.SLIP, Status.OPEN])
    sgn = np.array([1.0, 1.0, -1.0, 1.0])
    S = status_matrix(status, sgn, mu, kn, kt).toarray()
    expected = np.zeros((8, 8))
    expected[0:2, 0:2] = [[1, 0], [0, 1]]
    expected[2:4, 2:4] = [[1, 0], [-0.5 * 1.0 / 0.5 * 1, 0]]
    expected[4:6, 4:6] = [[1, 0], [-0.4 * 2.0 / 0.7 * -1, 0]]
    np.testing.assert_allclose(S, expected, rtol=0, atol=1e-15)


def test_H_is_symmetric_only_without_sliding(packing30):
    p = packing30
    dofs = DofMap.from_rattlers(p.rattler)
    normals, _ = contact_geometry(p.positions, p.radii, p.box, p.contacts_i, p.contacts_j)
    c = contact_matrix(normals, p.radii, p.contacts_i, p.contacts_j, dofs)
    m = p.n_contacts
    kn, kt, mu = np.full(m, 1.0), np.full(m, 0.5), p.mu_per_contact()
    kdiag = stiffness_diagonal(kn, kt, mu)
    status = np.where(p.dn < 0, Status.STICK, Status.OPEN)
    H = stiffness_matrix(c, kdiag, status_matrix(status, np.ones(m), mu, kn, kt)).toarray()
    np.testing.assert_allclose(H, H.T, atol=1e-14)
    k = int(np.flatnonzero((p.dn < 0) & (p.contacts_j >= 0))[0])
    status[k] = Status.SLIP
    H2 = stiffness_matrix(c, kdiag, status_matrix(status, np.ones(m), mu, kn, kt)).toarray()
    assert np.abs(H2 - H2.T).max() > 1e-3
    # the change is rank one (Eq. 29: K(S'-S) has one non-zero row)
    assert np.linalg.matrix_rank(H2 - H, tol=1e-12) == 1
