"""An independent dense route to the rates of a state (shared by solver tests).

It assembles H = c K S c^T with pwl.system.matrices (Eq. 17 as printed: the status
matrix S of Eq. 15, not the slip-rate/Woodbury formulation of pwl.path.rates) and
solves it with numpy.linalg, then checks the consistency conditions of
docs/theory.md (the status problem) for the critical contacts.
"""
import numpy as np

from pwl.system.contacts import Status
from pwl.system.matrices import status_matrix, stiffness_diagonal


def dense_c(model):
    C = np.zeros((model.dofs.n_dof, 2 * model.n_contacts))
    C[:, 0::2] = model.cn.toarray()
    C[:, 1::2] = model.ct.toarray()
    return C


def dense_rates(model, status, sgn, direction, C=None):
    """(vn, vt, ddt, v) per unit travelled load for the given statuses."""
    C = dense_c(model) if C is None else C
    eff, pins, _ = model.structure(status != Status.OPEN)
    S = status_matrix(np.where(eff, status, Status.OPEN), sgn, model.mu, model.kn, model.kt).toarray()
    H = C @ np.diag(stiffness_diagonal(model.kn, model.kt, model.mu)) @ S @ C.T
    H[pins, pins] += 1.0
    try:
        v = np.linalg.solve(H, direction * model.gdot)
    except np.linalg.LinAlgError:
        v = np.linalg.lstsq(H, direction * model.gdot, rcond=1e-13)[0]
    V = C.T @ v
    dD = S @ V
    return V[0::2], V[1::2], dD[1::2], v


def violations(model, state, direction, C=None, rel=1e-8):
    """Consistency violations of a state's statuses, as a list of (what, contacts).

    A closed contact touching a dynamic rattler is left out of the rate
    conditions: the dense solve holds the rattler still (its dofs pinned),
    while the solver carries it along its closed contacts (``rates.carry``)
    and keeps a contact closed that the carried rattler runs into
    (``consistency._decide_local``, ``consistency._run_into``), so its held-still rate says nothing
    about it; its friction status is not part of H_e either.  Open contacts
    are checked with the rattler held still, as the solver first decides
    them, and the contact law at every closed contact.
    """
    m, s = model, state
    vn, vt, ddt, _ = dense_rates(m, s.status, s.sgn, direction, C)
    closed = s.status != Status.OPEN
    _, _, rattler = m.structure(closed)
    i, j = m.packing.contacts_i, m.packing.contacts_j
    structural = ~(rattler[i] | ((j >= 0) & rattler[np.maximum(j, 0)]))
    dn = m.dn0 + m.cnT @ s.u
    fn, ft = -m.kn * dn, -m.kt * s.dt
    dfn, dft = -m.kn * vn, -m.kt * ddt
    crit = 1e-9 * m.force_scale
    rate_f = rel * np.abs(dfn[closed]).mean()
    rate_v = rel * np.abs(vn).mean()
    out = []
    slip = (s.status == Status.SLIP) & structural
    vs = m.mu * m.kn / np.where(m.kt > 0, m.kt, 1) * vn + s.sgn * vt
    if (vs[slip] < -rate_v).any():
        out.append(("sliding with Vs < 0", np.flatnonzero(slip & (vs < -rate_v))))
    stick = (s.status == Status.STICK) & m.frictional & structural
    for sg in (1.0, -1.0):
        bad = stick & (m.mu * fn + sg * ft < crit) & (m.mu * dfn + sg * dft < -rate_f)
        if bad.any():
            out.append((f"sticking at Fs=0 with dFs<0 (branch {sg:+.0f})", np.flatnonzero(bad)))
    bad = closed & structural & (fn < crit) & (dfn < -rate_f)
    if bad.any():
        out.append(("closed at Fn=0 with dFn<0", np.flatnonzero(bad)))
    bad = ~closed & (m.kn * dn < crit) & (vn < -rate_v)
    if bad.any():
        out.append(("open at gap 0 and closing", np.flatnonzero(bad)))
    if (fn[closed] < -crit).any() or (m.mu * fn - np.abs(ft))[closed & m.frictional].min(initial=0) < -crit:
        out.append(("contact law violated", np.flatnonzero(closed & (fn < -crit))))
    return out
