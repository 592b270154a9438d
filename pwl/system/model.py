"""The linearised model of a packing: everything the solver needs that never changes.

Contract
--------
:class:`Model` is built once from a :class:`~pwl.system.packing.Packing` and is
frozen.  It holds the contact matrix of the reference configuration split in
its normal and tangential columns, the per-contact constants, the reference
box and the load direction.  Under the paper's small-strain assumption
(Section 4) ``c`` is constant along the whole path, so:

* the normal elongation (closed) or gap (open) of every potential contact is
  ``Dn = dn0 + cn^T u`` with ``u`` the dof displacement from the reference;
* the tangential elongation ``Dt`` is history dependent and lives in the
  solver state.

:meth:`Model.elastic_stiffness` assembles ``H_e = c K c^T`` over the closed
contacts with every frictional contact sticking (docs/theory.md), plus a
*pin* of stiffness ``mean Kn`` on every free dof (:meth:`Model.structure`):

* a rotation dof with no closed frictional contact (e.g. a disk touching
  only frictionless walls).  Nothing loads it, so pinning it changes no
  other dof's solution and only fixes the choice ``omega = 0`` for it;
* every dof of a *dynamic rattler*: a disk that the closed set leaves with
  fewer than two load-bearing contacts, or with two that cannot hold
  load (:mod:`pwl.system.contacts`), the prepared
  packing's rattlers included (every disk has dofs).  It is frozen
  (``v = 0``), its contacts are decoupled, and its gaps are still tracked;
  when a gap closes on it, the consistency step re-engages it if the closed
  set holds it again.

The wall loads (:attr:`Model.wall_force`):

* ``"initial"`` (the paper's linearised Eq. 1): the right wall carries
  ``P0 Ly0`` and the top wall ``Lx0 (P0 + dsig)``, the box lengths of the
  reference configuration;
* ``"current"``: the constant pressure ``P0`` acts on the current box, ``P0 Ly``
  and ``P0 Lx``, to first order in the wall displacements (``Lx = Lx0 +
  u_right``, ``Ly = Ly0 + u_top``); the second-order ``dsig u_right`` is
  dropped, so the top wall carries ``Lx0 dsig`` on top of ``P0 Lx``.  The
  ``P0`` terms are the gradient of the potential ``P0 A(u)`` of the box
  area ``A = (Lx0 + u_right)(Ly0 + u_top)``: its linear part is the
  ``P0`` part of :meth:`Model.external_force` (a function of the load
  alone), its quadratic part ``P0 u_right u_top`` is the *load stiffness*
  ``G = P0 (e_right e_top^T + e_top e_right^T)``, which joins the contact
  stiffness everywhere a force, a stiffness or an energy is formed from a
  displacement: :meth:`Model.internal_force` (``c K D + G u``),
  :meth:`Model.elastic_stiffness` (``H_e + G``), :meth:`Model.load_energy`
  (``u^T G u / 2``, part of the stored energy).  Stress control only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pwl.errors import PwlInputError
from pwl.system.contacts import disk_incidence, find_rattlers_fast, rattlers_after, touching
from pwl.system.geometry import contact_geometry
from pwl.system.matrices import DofMap, contact_matrix
from pwl.system.packing import Packing

__all__ = ["Model", "build_model", "WALL_FORCES"]


@dataclass(frozen=True)
class Model:
    """Constant data of the linearised problem.

    Attributes
    ----------
    packing : Packing
    dofs : DofMap
    cn, ct : scipy.sparse.csc_matrix, shape (n_dof, M)
        Normal and tangential columns of c.
    cnT, ctT : scipy.sparse.csr_matrix, shape (M, n_dof)
    kn, kt, mu : ndarray, shape (M,)
        ``kt`` is 0 on frictionless contacts.
    frictional : ndarray of bool, shape (M,)
        ``mu > 0 and kt > 0``: the contacts that can slide.
    dn0, dt0 : ndarray, shape (M,)
        Reference normal elongation / gap and tangential elongation.
    rotation_dof : ndarray of int, shape (M, 2)
        Rotation dofs of bodies i and j of each contact (-1: none).
    lx0, ly0, pressure : float
    gdot : ndarray, shape (n_dof,)
        Right-hand side per unit load: under stress control ``d f_ext /
        d dsig`` (``-Lx0`` on the top wall dof); under strain control the
        prescribed top-wall velocity ``-Ly0`` (the top row of H_e is then the
        constraint ``v_top = gdot_top``).
    force_scale : float
        Mean normal force of the closed contacts of the reference state.
    length_scale : float
        Mean radius.
    control : {"stress", "strain"}
        What the protocol prescribes: the stress difference, or the top
        wall's strain.
    normals : ndarray, shape (M, 2), optional
        Unit contact normals (from j to i) of the reference configuration:
        the structure's two-contact rule needs them (:meth:`structure`).
    wall_force : {"initial", "current"}
        The box the wall loads act on (module docstring): the reference box
        (linearised Eq. 1) or, to first order in the wall displacements, the
        current one (the load stiffness ``G``).
    """

    packing: Packing
    dofs: DofMap
    cn: sp.csc_matrix
    ct: sp.csc_matrix
    cnT: sp.csr_matrix
    ctT: sp.csr_matrix
    kn: np.ndarray
    kt: np.ndarray
    mu: np.ndarray
    frictional: np.ndarray
    dn0: np.ndarray
    dt0: np.ndarray
    rotation_dof: np.ndarray
    lx0: float
    ly0: float
    pressure: float
    gdot: np.ndarray
    force_scale: float
    length_scale: float
    control: str = "stress"
    normals: np.ndarray | None = None
    wall_force: str = "initial"

    @property
    def n_contacts(self) -> int:
        return int(self.kn.size)

    @property
    def strain_controlled(self) -> bool:
        return self.control == "strain"

    def external_force(self, dsig: float) -> np.ndarray:
        """f_ext at stress dsig (linearised Eq. 1), shape (n_dof,).

        A function of the load alone under both wall loads: under
        ``wall_force="current"`` the displacement-dependent part of the
        walls' force is ``-G u`` (:meth:`internal_force`).
        """
        f = np.zeros(self.dofs.n_dof)
        f[self.dofs.right] = -self.pressure * self.ly0
        f[self.dofs.top] = -self.lx0 * (self.pressure + dsig)
        return f

    def contact_force(self, dn: np.ndarray, dt: np.ndarray, closed: np.ndarray) -> np.ndarray:
        """``c K D`` over the closed contacts, shape (n_dof,)."""
        return self.cn @ np.where(closed, self.kn * dn, 0.0) + self.ct @ np.where(closed, self.kt * dt, 0.0)

    @property
    def current_box(self) -> bool:
        """The wall loads act on the current box (``wall_force == "current"``)."""
        return self.wall_force == "current"

    def _need_u(self, u: np.ndarray | None) -> np.ndarray | None:
        if u is None and self.current_box:
            raise ValueError("wall_force='current': the load stiffness needs the displacement u")
        return u

    def load_stiffness(self) -> sp.csc_matrix:
        """``G = P0 (e_right e_top^T + e_top e_right^T)`` (zero under ``"initial"``), shape (n_dof, n_dof)."""
        n, r, t = self.dofs.n_dof, self.dofs.right, self.dofs.top
        p0 = self.pressure if self.current_box else 0.0
        return sp.csc_matrix((np.array([p0, p0]), (np.array([r, t]), np.array([t, r]))), shape=(n, n))

    def load_force(self, u: np.ndarray | None) -> np.ndarray:
        """``G u``, shape (n_dof,): ``P0 u_top`` on the right wall, ``P0 u_right`` on the top wall.

        Zero under ``"initial"`` (``u`` may then be None).
        """
        f = np.zeros(self.dofs.n_dof)
        if self.current_box:
            u = self._need_u(u)
            assert u is not None
            f[self.dofs.right] = self.pressure * u[self.dofs.top]
            f[self.dofs.top] = self.pressure * u[self.dofs.right]
        return f

    def load_energy(self, u: np.ndarray | None) -> float:
        """``u^T G u / 2 = P0 u_right u_top`` (0 under ``"initial"``; ``u`` may then be None)."""
        if not self.current_box:
            return 0.0
        u = self._need_u(u)
        assert u is not None
        return float(self.pressure * u[self.dofs.right] * u[self.dofs.top])

    def internal_force(self, dn: np.ndarray, dt: np.ndarray, closed: np.ndarray,
                       u: np.ndarray | None = None) -> np.ndarray:
        """``c K D + G u``, shape (n_dof,): what balances :meth:`external_force` in equilibrium.

        ``u`` (shape (n_dof,)) is needed under ``wall_force="current"`` only.
        """
        f = self.contact_force(dn, dt, closed)
        if self.current_box:
            f += self.load_force(u)
        return f

    def stress(self, dn: np.ndarray, dt: np.ndarray, closed: np.ndarray, load: float) -> float:
        """dsig of a state: the load itself under stress control, else from the top-wall reaction."""
        if not self.strain_controlled:
            return float(load)
        return float(-self.contact_force(dn, dt, closed)[self.dofs.top] / self.lx0 - self.pressure)

    def applied_force(self, dn: np.ndarray, dt: np.ndarray, closed: np.ndarray, load: float) -> np.ndarray:
        """The force the walls apply at a state (the reaction on a prescribed top wall)."""
        return self.external_force(self.stress(dn, dt, closed, load))

    def structure(self, closed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Effective closed contacts and pinned dofs of a closed set.

        The result of the last call is kept and returned again (read-only
        arrays) when the same closed set is asked for once more, which is
        most calls: an event asks for one closed set several times.

        Disks that the closed set leaves without load (fewer than two closed
        contacts with the wall-anchored network, or two not both frictional
        or whose chord leaves a friction cone,
        :func:`~pwl.system.contacts.find_rattlers_fast`)
        become *dynamic rattlers*: all three of their dofs are pinned and
        their contacts are decoupled (treated as open in H_e).  Rotation dofs
        with no effective closed frictional contact are pinned too.

        Returns
        -------
        effective : ndarray of bool, shape (M,)
        pinned : ndarray of int
            Sorted dof indices.
        rattler : ndarray of bool, shape (N,)
            Dynamic rattlers, the prepared packing's rattlers among them.
        """
        closed = np.asarray(closed, dtype=bool)
        key = closed.tobytes()
        last = self.__dict__.get("_structure_last")
        if last is not None and last[0] == key:
            return last[1]
        out = self._structure(closed, None if last is None else (np.frombuffer(last[0], dtype=bool), last[1]))
        for a in out:
            a.setflags(write=False)
        object.__setattr__(self, "_structure_last", (key, out))  # a cache, not state: frozen stays true
        return out

    def _structure(self, closed: np.ndarray,
                   last: tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`structure` computed, from the ``last`` (closed set, result)
        when :func:`~pwl.system.contacts.rattlers_after` proves its rattlers the
        same (most opens and closes), else by a fresh search."""
        p = self.packing
        i, j = p.contacts_i, p.contacts_j
        rat = None
        if last is not None:
            incidence = self.__dict__.get("_incidence")
            if incidence is None:
                incidence = disk_incidence(p.n_disks, i, j)
                object.__setattr__(self, "_incidence", incidence)
            rat = rattlers_after(p.n_disks, i, j, last[0], last[1][2], closed, incidence, self.frictional,
                                 self.normals, self.mu)
        if rat is None:
            rat = find_rattlers_fast(p.n_disks, i, j, closed, self.frictional, self.normals, self.mu)
        effective = closed & ~touching(rat, i, j)
        d = self.dofs.disk_dof[rat]
        pinned = set((np.concatenate([d, d + 1, d + 2])).tolist())
        pinned.update(self.free_rotations(effective & self.frictional).tolist())
        return effective, np.array(sorted(pinned), dtype=np.int64), rat

    def free_rotations(self, holding: np.ndarray) -> np.ndarray:
        """Rotation dofs of the disks that no contact of ``holding`` touches.

        ``holding`` (bool, shape (M,)) marks the contacts that restrain a
        rotation: the effective closed frictional ones for H_e, the sticking
        ones in a relaxation's systems (:func:`pwl.path.relax._linear_system`).
        Returns an int array, in disk order.
        """
        has = np.zeros(self.dofs.n_dof, dtype=bool)
        r = self.rotation_dof[holding].ravel()
        has[r[r >= 0]] = True
        rot = self.dofs.disk_dof[self.dofs.disk_dof >= 0] + 2
        return rot[~has[rot]]

    def elastic_stiffness(self, closed: np.ndarray) -> sp.csc_matrix:
        """H_e = c K c^T over the effective closed contacts, all sticking, plus pins (plus ``G``)."""
        effective, pinned, _ = self.structure(closed)
        w = effective.astype(float)
        H = (self.cn @ sp.diags(w * self.kn) @ self.cnT
             + self.ct @ sp.diags(w * self.kt) @ self.ctT)
        d = np.zeros(self.dofs.n_dof)
        d[pinned] = self.pin_stiffness
        H = sp.csr_matrix(H + sp.diags(d))
        if self.current_box:
            H = sp.csr_matrix(H + self.load_stiffness())
        if self.strain_controlled:  # the top-wall row becomes the constraint v_top = gdot_top
            keep = np.ones(self.dofs.n_dof)
            keep[self.dofs.top] = 0.0
            e = np.zeros(self.dofs.n_dof)
            e[self.dofs.top] = 1.0
            H = sp.diags(keep) @ H + sp.diags(e)
        return sp.csc_matrix(H)

    @property
    def pin_stiffness(self) -> float:
        """Stiffness of the pins of free dofs: the mean Kn (any value gives the same v)."""
        return float(self.kn.mean())


def _rotation_dofs(dofs: DofMap, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    ri = np.where(dofs.disk_dof[i] >= 0, dofs.disk_dof[i] + 2, -1)
    dj = np.where(j >= 0, dofs.disk_dof[np.maximum(j, 0)], -1)
    rj = np.where(dj >= 0, dj + 2, -1)
    return np.stack([ri, rj], axis=1)


WALL_FORCES = ("initial", "current")


def build_model(packing: Packing, control: str = "stress", wall_force: str = "initial") -> Model:
    """Linearise a packing about its reference configuration.

    ``control="stress"`` (the paper): the load parameter is dsig, the top
    wall carries ``Lx0 (P0 + dsig)``.  ``control="strain"``: the load
    parameter is the axial strain ``eps = -dLy/Ly0`` of the top wall, whose
    force is then a reaction; the right wall keeps ``P0 Ly0`` in both.

    Parameters
    ----------
    packing : Packing
        The packing; its positions are the reference configuration.
    control : {"stress", "strain"}
        What the protocol prescribes.
    wall_force : {"initial", "current"}
        The box the wall loads act on (module docstring); ``"current"``
        under stress control only.

    Returns
    -------
    Model
        The contact matrix split in ``cn``, ``ct`` (shape ``(n_dof, M)``), the
        per-contact constants (shape ``(M,)``), the box and ``gdot``
        (shape ``(n_dof,)``).

    Raises
    ------
    PwlInputError
        If a closed contact touches a rattler (a rattler must carry no load),
        or if the packing has no closed contact, or for an unknown
        ``control`` or ``wall_force``, or ``wall_force="current"`` under
        strain control.
    """
    p = packing
    i, j = p.contacts_i, p.contacts_j
    closed = p.dn < 0
    bad = np.flatnonzero(closed & touching(p.rattler, i, j))
    if bad.size:
        raise PwlInputError(f"contacts[{bad[0]}]", "a closed contact touches a rattler",
                            "re-run pwl prepare, or unflag the disk as rattler")
    if not closed.any():
        raise PwlInputError("contacts", "no closed contact: nothing carries the load",
                            "prepare the packing at a positive pressure")
    # every disk has dofs: the prepared rattlers are dynamic rattlers from the
    # start (pinned and decoupled by structure()), carried when a neighbour or a
    # wall reaches them and re-engaged when the closed set holds them
    dofs = DofMap.from_rattlers(np.zeros(p.n_disks, dtype=bool))
    normals, _ = contact_geometry(p.positions, p.radii, p.box, i, j)
    c = contact_matrix(normals, p.radii, i, j, dofs)
    cn, ct = sp.csc_matrix(c[:, 0::2]), sp.csc_matrix(c[:, 1::2])
    m = p.n_contacts
    mu = p.mu_per_contact()
    kn = np.full(m, p.material.kn)
    kt = np.where(mu > 0, p.material.kt, 0.0)
    if control not in ("stress", "strain"):
        raise PwlInputError("control", f"unknown control {control!r}", "use 'stress' or 'strain'")
    if wall_force not in WALL_FORCES:
        raise PwlInputError("wall_force", f"unknown wall force {wall_force!r}", "use 'initial' or 'current'")
    if wall_force == "current" and control != "stress":
        raise PwlInputError("wall_force", "the wall forces on the current box are a stress-control option",
                            "use wall_force='initial' (--wall-force initial) under strain control")
    gdot = np.zeros(dofs.n_dof)
    gdot[dofs.top] = -p.box.lx if control == "stress" else -p.box.ly
    return Model(packing=p, dofs=dofs, cn=cn, ct=ct, cnT=sp.csr_matrix(cn.T), ctT=sp.csr_matrix(ct.T),
                 kn=kn, kt=kt, mu=mu, frictional=(mu > 0) & (kt > 0), dn0=p.dn.copy(),
                 dt0=np.where(closed, p.dt, 0.0), rotation_dof=_rotation_dofs(dofs, i, j),
                 lx0=p.box.lx, ly0=p.box.ly, pressure=p.pressure, gdot=gdot,
                 force_scale=float((-kn[closed] * p.dn[closed]).mean()),
                 length_scale=float(p.radii.mean()), control=control, normals=normals,
                 wall_force=wall_force)
