"""Packing preparation: isotropic compression to pressure P0, exact equilibrium.

Contract
--------
:func:`prepare` returns a :class:`~pwl.system.packing.Packing` whose closed contacts
balance every non-rattler disk and the right and top walls (loads ``P0 Ly``
and ``P0 Lx``) to ``Tolerances.prepare_residual`` of the mean contact force,
recomputed from the nonlinear geometry (positions, radii, walls, kn).

Algorithm
---------
1. Radii uniform in ``[1-p, 1+p] r``; centres uniform in a square box at
   packing fraction ``phi0`` (default 0.6) from ``numpy.random.default_rng(seed)``.
2. Minimise the enthalpy ``sum_closed 1/2 Kn dn^2 + P0 Lx Ly`` with
   frictionless normal springs over disk positions and the right and top
   wall positions by L-BFGS, in *box-reduced* coordinates
   ``x = x_left + s Lx`` so that an affine compression is one direction.
3. Flag rattlers (:func:`pwl.system.contacts.find_rattlers`) on the closed
   contacts, then Newton on the fixed contact set of the non-rattlers
   (exact Hessian of the enthalpy, sparse direct solve) until the residual
   stops halving (round-off floor) below ``prepare_residual``; the contact set is recomputed after each
   step and the loop repeats if it changed.  If plain Newton steps stall
   above the target (from about 6400 disks: the walls' step is below half
   their ulp and rounds away while the disks move as if it had), the
   polish goes on with wall-consistent steps, whose disk part is solved for
   the wall move actually made (:func:`_newton_polish`).  A polish that
   still fails raises :class:`~pwl.errors.SolverError`.
4. Move each rattler off any overlap it still has (rattlers carry no load).
5. List potential contacts: every pair with gap below ``gap_cutoff`` (in
   units of the mean radius; default 0.1), closed ones with their overlap
   and ``dt = 0`` (the frictionless state is sticking with zero tangential
   spring), open ones with their gap.

BLAS threads
------------
With ``2 N + 2 > SERIAL_BLAS_ABOVE`` (10000) L-BFGS variables, i.e. from
N = 5000 disks, the whole preparation runs with BLAS limited to one thread
(``threadpoolctl``); below, the thread count is left as it is.  Measured
(L-BFGS-B, maxcor 30, on a quadratic, ms per evaluation, default two
threads / one thread, on this 2-core machine):

* quiet machine: equal within 6 % at every size from 4000 to 20002
  variables (12802: 2.59 / 2.63);
* one core busy with another process: 4.0 / 1.8 at 9000, 4.3 / 2.0 at
  10000, 6.2 / 2.1 at 10002 and 7.4 / 2.7 at 12802 variables.  The step
  between 10000 and 10002 is OpenBLAS splitting its level-1 routines
  (ddot, daxpy), which it does only for vectors longer than 10000; the
  slowdown below it (and the byte change below it) must come from
  other threaded calls.  With both cores busy: 1.0-4.5 / 0.4-0.6 at 802 and
  2.3-11.6 / 1.0-1.4 at 3202 variables (two runs).

The thread count changes the bytes of a prepared packing at any size (25
disks, seed 1: 1080 L-BFGS evaluations with two threads, 1066 with one),
and the seeded tests depend on those bytes, so the limit cannot start at
small N.  It starts where the level-1 split adds to the loss, below the
sizes the benchmark needs (6400, 10^4) and above every seeded case, so
no packing below 5000 disks depends on the rule; a lower start would also
speed up smaller preparations on a loaded machine, at the price of their
bytes.  Packings of N >= 5000 disks are the same on any core count;
smaller ones depend on it (see :func:`prepare`).

Memory
------
The peak is the Newton polish: its sparse LU factor (SuperLU, COLAMD
order) holds ``nnz(L + U)`` of 425, 708 and 900 per disk on the contact
network of a triangular lattice of 10^4, 10^5 and 4 10^5 disks (it grows
like ``N^0.2``), next to the COO triplets of the Hessian; the L-BFGS stage
needs 1.4 KiB per disk (30 correction pairs, at 10^5 and 4 10^5 disks).
Measured peaks above the interpreter (``ru_maxrss``): 7.6, 10.2 and 11.9
KiB per disk for the polish of those lattices, 8.2 KiB per disk for a whole
:func:`prepare` of 4000 disks.  :func:`peak_memory` is
``N (PEAK_BYTES_PER_DISK + PEAK_FILL_BYTES N^PEAK_FILL_EXPONENT)``, fitted
above all of these (8.4 KiB per disk at 4000, 12.0 at 10^5, 23 at 10^7);
:func:`prepare` refuses a size whose estimate exceeds the machine's physical
memory (:func:`machine_memory`) before it allocates anything.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize as so
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from pwl.errors import PwlInputError, SolverError
from pwl.system.contacts import Wall, find_rattlers, touching
from pwl.system.geometry import contact_geometry, potential_contacts
from pwl.system.packing import Box, Material, Packing
from pwl.tolerances import DEFAULT, LBFGS_FTOL, LBFGS_GTOL, RATTLER_CLEARANCE, RATTLER_GAP, Tolerances

__all__ = ["PrepareOptions", "prepare", "force_residual", "newton_system", "free_rattlers", "peak_memory",
           "machine_memory", "check_memory", "format_bytes"]

#: Above this many L-BFGS variables (``2 N + 2``) :func:`prepare` runs BLAS on
#: one thread.  Above it OpenBLAS also splits ddot and daxpy between threads,
#: and on a loaded 2-core machine the default threads make the L-BFGS-B
#: iteration 2.7-3x slower (2.2x just below).  Below it the thread count is
#: left alone: it changes the bytes of every prepared packing, even at 25
#: disks (module docstring).
SERIAL_BLAS_ABOVE = 10000

#: Bytes per disk of :func:`peak_memory` that do not grow with N (the
#: Hessian's triplets, the contact arrays, the positions; module docstring, Memory).
PEAK_BYTES_PER_DISK = 4608
#: Bytes per disk of the LU factor's fill at one disk, times ``N ** PEAK_FILL_EXPONENT``.
PEAK_FILL_BYTES = 768
#: Growth of the LU factor's fill per disk with N (fitted on 10^4 to 4 10^5 disks).
PEAK_FILL_EXPONENT = 0.2


@dataclass(frozen=True)
class PrepareOptions:
    """Parameters of :func:`prepare` (defaults of the paper's setup).

    Parameters
    ----------
    n_disks : int
        Number of disks N.
    seed : int
        Seed of the random configuration and radii (>= 0).
    polydispersity : float
        p: radii uniform in [1-p, 1+p] x radius, 0 <= p < 1.
    radius : float
        Mean radius.
    pressure : float
        P0, in units of kn (force per length in 2D).
    kn, kt : float
        Normal and tangential spring constants.
    mu, mu_wall : float
        Disk-disk and disk-wall friction coefficients.
    phi0 : float
        Initial packing fraction of the random configuration.
    gap_cutoff : float
        Potential-contact cutoff on the gap, in mean radii.
    """

    n_disks: int = 400
    seed: int = 1
    polydispersity: float = 0.2
    radius: float = 1.0
    pressure: float = 1e-3
    kn: float = 1.0
    kt: float = 0.5
    mu: float = 0.5
    mu_wall: float = 0.0
    phi0: float = 0.6
    gap_cutoff: float = 0.1

    def validate(self) -> None:
        # The fixes name no argument: the CLI raises them again under its option names.
        checks = [
            ("n_disks", self.n_disks >= 1, "use at least 1 disk"),
            ("seed", self.seed >= 0, "use a seed >= 0: numpy.random.default_rng takes no negative seed"),
            ("polydispersity", 0 <= self.polydispersity < 1, "use a value in [0, 1)"),
            ("radius", self.radius > 0, "use a positive radius"),
            ("pressure", self.pressure > 0, "use a positive pressure, e.g. 1e-3"),
            ("kn", self.kn > 0, "use a positive stiffness"),
            ("kt", self.kt >= 0, "use a stiffness >= 0"),
            ("mu", self.mu >= 0, "use a friction coefficient >= 0"),
            ("mu_wall", self.mu_wall >= 0, "use a friction coefficient >= 0"),
            ("phi0", 0 < self.phi0 < 0.9, "use 0 < phi0 < 0.9"),
            ("gap_cutoff", self.gap_cutoff > 0, "use a positive cutoff, e.g. 0.1"),
        ]
        for name, ok, fix in checks:
            value = getattr(self, name)
            if not ok or (isinstance(value, float) and not np.isfinite(value)):
                raise PwlInputError(name, f"invalid value {value!r}", fix)


# ----------------------------------------------------------------------------
# memory
# ----------------------------------------------------------------------------

def peak_memory(n_disks: int) -> int:
    """Estimated peak memory of :func:`prepare` for ``n_disks`` disks, in bytes.

    Parameters
    ----------
    n_disks : int
        Number of disks N.

    Returns
    -------
    int
        ``N (PEAK_BYTES_PER_DISK + PEAK_FILL_BYTES N^PEAK_FILL_EXPONENT)``,
        the Newton polish's peak above the interpreter (module docstring,
        Memory); the L-BFGS stage needs less.
    """
    n = max(int(n_disks), 0)
    return int(n * (PEAK_BYTES_PER_DISK + PEAK_FILL_BYTES * n ** PEAK_FILL_EXPONENT))


def machine_memory() -> int | None:
    """Physical memory of this machine in bytes, or None where the system does not say.

    Returns
    -------
    int or None
        ``os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")``.
    """
    try:
        pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None
    return int(pages) * int(size) if pages > 0 and size > 0 else None


def format_bytes(n_bytes: float) -> str:
    """``n_bytes`` in the largest binary unit that keeps it at least 1 (``"23.4 GiB"``).

    Parameters
    ----------
    n_bytes : float

    Returns
    -------
    str
    """
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB")
    value, k = float(n_bytes), 0
    while value >= 1024 and k < len(units) - 1:
        value, k = value / 1024, k + 1
    return f"{value:.1f} {units[k]}"


def _largest_fitting(limit: int) -> int:
    """The largest N whose :func:`peak_memory` is at most ``limit`` bytes (bisection, it grows with N)."""
    lo, hi = 0, 1
    while peak_memory(hi) <= limit:
        lo, hi = hi, 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if peak_memory(mid) <= limit else (lo, mid)
    return lo


def check_memory(n_disks: int, field: str = "n_disks") -> None:
    """Refuse a size whose estimated peak memory exceeds the machine's physical memory.

    Parameters
    ----------
    n_disks : int
        Number of disks N.
    field : str
        The name the error gives the size (``"n_disks"``; the CLI passes ``"--disks"``).

    Raises
    ------
    PwlInputError
        If :func:`peak_memory` exceeds :func:`machine_memory` (never when the
        machine's memory is unknown).
    """
    have = machine_memory()
    need = peak_memory(n_disks)
    if have is None or need <= have:
        return
    raise PwlInputError(field, f"{n_disks} disks need an estimated {format_bytes(need)} at the peak of the "
                        f"preparation (the Newton polish's sparse factor), more than the "
                        f"{format_bytes(have)} of memory of this machine",
                        f"use at most {_largest_fitting(have)} disks here; pwl.build.prepare.peak_memory "
                        f"gives the estimate")


# ----------------------------------------------------------------------------
# enthalpy in reduced coordinates (L-BFGS stage)
# ----------------------------------------------------------------------------

def _unpack(z, n):
    s = z[: 2 * n].reshape(n, 2)
    return s, z[2 * n], z[2 * n + 1]


def _enthalpy(z, radii, kn, pressure, tree_cache):
    """Enthalpy and gradient in reduced coordinates ``z = (s, Lx, Ly)``."""
    n = radii.size
    s, lx, ly = _unpack(z, n)
    x = s * np.array([lx, ly])
    e = pressure * lx * ly
    gx = np.zeros_like(x)
    pairs = cKDTree(x).query_pairs(2.0 * radii.max(), output_type="ndarray")
    if pairs.size:
        a, b = pairs[:, 0], pairs[:, 1]
        d = x[a] - x[b]
        dist = np.hypot(d[:, 0], d[:, 1])
        dn = dist - radii[a] - radii[b]
        on = dn < 0
        a, b, d, dist, dn = a[on], b[on], d[on], dist[on], dn[on]
        e += 0.5 * kn * np.dot(dn, dn)
        fvec = (kn * dn / dist)[:, None] * d
        np.add.at(gx, a, fvec)
        np.add.at(gx, b, -fvec)
    glx, gly = pressure * ly, pressure * lx
    for axis, length in ((0, lx), (1, ly)):
        lo = np.minimum(x[:, axis] - radii, 0.0)             # left / bottom overlap
        hi = np.minimum(length - x[:, axis] - radii, 0.0)    # right / top overlap
        e += 0.5 * kn * (np.dot(lo, lo) + np.dot(hi, hi))
        gx[:, axis] += kn * (lo - hi)
        if axis == 0:
            glx += kn * hi.sum()
        else:
            gly += kn * hi.sum()
    gs = gx * np.array([lx, ly])
    glx += np.dot(gx[:, 0], s[:, 0])
    gly += np.dot(gx[:, 1], s[:, 1])
    return e, np.concatenate([gs.ravel(), [glx, gly]])


def _lbfgs(radii, x0, box_len, opts, progress):
    n = radii.size
    z0 = np.concatenate([(x0 / box_len).ravel(), box_len])
    calls = [0]

    def fun(z):
        calls[0] += 1
        if progress is not None:  # every evaluation: the display limits its own rate
            progress(calls[0])
        return _enthalpy(z, radii, opts.kn, opts.pressure, None)

    res = so.minimize(fun, z0, jac=True, method="L-BFGS-B",
                      options=dict(maxiter=50000, maxfun=100000, ftol=LBFGS_FTOL,
                                   gtol=LBFGS_GTOL * opts.pressure, maxcor=30))
    s, lx, ly = _unpack(res.x, n)
    return s * np.array([lx, ly]), lx, ly, calls[0]


# ----------------------------------------------------------------------------
# residual and Newton polish in real coordinates
# ----------------------------------------------------------------------------

def force_residual(positions: np.ndarray, radii: np.ndarray, box: Box, i: np.ndarray, j: np.ndarray, kn: float,
                   pressure: float, rattler: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Force residuals on every non-rattler disk and on the two moving walls.

    The normal forces are recomputed from the geometry (``Fn = -kn dn`` for
    ``dn < 0``); tangential springs are not included (the prepared state is
    frictionless).

    Returns
    -------
    disk_res : ndarray, shape (N, 2)
        Net contact force on each disk (zero rows for rattlers are not
        forced: a rattler's row is whatever its contacts give).
    wall_res : ndarray, shape (2,)
        Net contact force minus the applied load on the right (x) and top
        (y) walls: ``sum Fn - P0 Ly`` and ``sum Fn - P0 Lx``.
    fn : ndarray, shape (M,)
        Recomputed normal forces.
    """
    normals, dn = contact_geometry(positions, radii, box, i, j)
    fn = np.where(dn < 0, -kn * dn, 0.0)
    fvec = fn[:, None] * normals
    disk_res = np.zeros_like(positions)
    np.add.at(disk_res, i, fvec)
    pair = j >= 0
    np.add.at(disk_res, j[pair], -fvec[pair])
    wall_res = np.array([fn[j == int(Wall.RIGHT)].sum() - pressure * box.ly,
                         fn[j == int(Wall.TOP)].sum() - pressure * box.lx])
    return disk_res, wall_res, fn


def _relative_residual(positions, radii, box, i, j, kn, pressure, rattler):
    disk_res, wall_res, fn = force_residual(positions, radii, box, i, j, kn, pressure, rattler)
    closed = fn > 0
    mean_f = fn[closed].mean() if closed.any() else 1.0
    worst = max(np.abs(disk_res[~rattler]).max(initial=0.0), np.abs(wall_res).max())
    return worst / mean_f


def newton_system(positions: np.ndarray, radii: np.ndarray, box: Box, i: np.ndarray, j: np.ndarray, kn: float,
                  pressure: float, active: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix, np.ndarray]:
    """Gradient and exact Hessian of the enthalpy on a fixed contact set."""
    n_act = int(active.sum())
    var = np.full(radii.size, -1)
    var[active] = 2 * np.arange(n_act)
    nv = 2 * n_act + 2
    xr, yt = nv - 2, nv - 1
    normals, dn = contact_geometry(positions, radii, box, i, j)
    grad = np.zeros(nv)
    rows, cols, vals = [], [], []

    def add(r, c, v):
        rows.append(np.asarray(r))
        cols.append(np.asarray(c))
        vals.append(np.asarray(v, float))

    pair = j >= 0
    a, b, nrm, d = var[i[pair]], var[j[pair]], normals[pair], dn[pair]
    dist = d + radii[i[pair]] + radii[j[pair]]
    for p in (0, 1):
        np.add.at(grad, a + p, kn * d * nrm[:, p])
        np.add.at(grad, b + p, -kn * d * nrm[:, p])
        for q in (0, 1):
            blk = kn * (nrm[:, p] * nrm[:, q] + d / dist * ((p == q) - nrm[:, p] * nrm[:, q]))
            add(a + p, a + q, blk)
            add(b + p, b + q, blk)
            add(a + p, b + q, -blk)
            add(b + p, a + q, -blk)
    for code, axis, sign, wall in ((Wall.LEFT, 0, 1, None), (Wall.BOTTOM, 1, 1, None),
                                   (Wall.RIGHT, 0, -1, xr), (Wall.TOP, 1, -1, yt)):
        sel = j == int(code)
        v, d = var[i[sel]] + axis, dn[sel]
        np.add.at(grad, v, sign * kn * d)
        add(v, v, np.full(v.size, kn))
        if wall is not None:
            grad[wall] += kn * d.sum()
            add(np.full(v.size, wall), v, np.full(v.size, -kn))
            add(v, np.full(v.size, wall), np.full(v.size, -kn))
            add([wall], [wall], [kn * v.size])
    grad[xr] += pressure * box.ly
    grad[yt] += pressure * box.lx
    add([xr, yt], [yt, xr], [pressure, pressure])
    hess = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(nv, nv))
    return grad, hess, var


def _closed_set(positions, radii, box, reach):
    i, j = potential_contacts(positions, radii, box, reach)
    _, dn = contact_geometry(positions, radii, box, i, j)
    keep = dn < 0
    return i[keep], j[keep]


def _wall_consistent_step(hess, grad, box, n_disk_vars):
    """Newton step whose disk part is solved for the wall move actually made.

    The two wall unknowns (right, top) are the last two.  The wall step ``w``
    comes from the Schur complement on them; the walls are moved to
    ``fl(x_right + w_x)``, ``fl(y_top + w_y)``; the disk step is then solved
    for the applied (rounded) wall displacement, not the requested one.  When
    ``|w|`` is below half an ulp of the wall coordinate the walls stay put and
    the disks are balanced against the walls where they are.
    """
    nd = n_disk_vars
    h = hess.tocsc()
    lu = spla.splu(h[:nd, :nd].tocsc())
    hdw = h[:nd, nd:].toarray()
    a = lu.solve(hdw)
    c = lu.solve(grad[:nd])
    schur = h[nd:, nd:].toarray() - hdw.T @ a
    w = np.linalg.solve(schur, -grad[nd:] + hdw.T @ c)
    applied = np.array([(box.x_right + w[0]) - box.x_right, (box.y_top + w[1]) - box.y_top])
    disks = lu.solve(-(grad[:nd] + hdw @ applied))
    return np.concatenate([disks, applied])


def _polish_steps(x, bx, radii, opts, tol: Tolerances, max_iter, wall_consistent, progress=None):
    """Up to ``max_iter`` Newton steps; returns ``(x, box, rattler, rel, converged)``.

    Converged: the residual is at most ``tol.prepare_residual`` and no longer
    halves (the float64 floor of this kind of step).  ``progress(step)``, if
    given, is called before each step.
    """
    x, prev = x.copy(), np.inf
    for step_number in range(max_iter):
        if progress is not None:
            progress(step_number)
        i, j = _closed_set(x, radii, bx, 0.0)
        rattler = find_rattlers(radii.size, i, j, np.ones(i.size, bool))
        live = ~touching(rattler, i, j)
        i, j = i[live], j[live]
        rel = _relative_residual(x, radii, bx, i, j, opts.kn, opts.pressure, rattler)
        if rel <= tol.prepare_residual and rel > 0.5 * prev:
            return x, bx, rattler, rel, True
        prev = rel
        act = ~rattler
        grad, hess, var = newton_system(x, radii, bx, i, j, opts.kn, opts.pressure, act)
        try:
            if wall_consistent:
                step = _wall_consistent_step(hess, grad, bx, 2 * int(act.sum()))
            else:
                step = spla.splu(hess).solve(-grad)
        except RuntimeError:  # SuperLU: exactly singular factor
            raise SolverError(f"prepare: the stiffness of the closed contacts is singular "
                              f"(a floppy mode) at residual {rel:.3g} of the mean force; "
                              f"try another seed or a higher pressure") from None
        x[act] += step[: 2 * int(act.sum())].reshape(-1, 2)
        bx = Box(bx.x_left, bx.x_right + step[-2], bx.y_bottom, bx.y_top + step[-1])
    return x, bx, None, rel, False


def _newton_polish(positions, radii, box, opts, tol: Tolerances, max_iter=50, progress=None):
    """Newton on the closed contact set of the non-rattlers; returns the new state.

    Two phases of at most ``max_iter`` steps each, both stopping when the
    residual is at most ``tol.prepare_residual`` and no longer halves:

    1. plain Newton steps (the full step rounded into the coordinates);
    2. only if phase 1 ends above the target: wall-consistent steps
       (:func:`_wall_consistent_step`) from where phase 1 stopped.

    Why phase 2: at 6400 disks (seed 1) the plain steps reach the floor in
    three steps with the walls ~5e-15 (0.17 ulp of L = 156) from balance;
    each step asks the walls to move by that, the move rounds to nothing,
    and the disks next to the walls move as if it had happened, so each
    wall's 62 contacts keep a coherent error ``n_wall * kn * |w|`` = 1.5e-10
    of the mean force (the disks are at 3.7e-11) for every later step.  One
    wall-consistent step brings the walls to 3.1e-11 and 1.5e-12.
    Phase 1 is the former polish unchanged, so every packing it polished
    (all seeded test cases) keeps its bytes.

    Raises
    ------
    SolverError
        If phase 2 also ends above the target, or the stiffness of the
        closed contacts is singular.
    """
    x, bx, rattler, rel, ok = _polish_steps(positions, box, radii, opts, tol, max_iter, False, progress)
    if not ok:
        x, bx, rattler, rel, ok = _polish_steps(x, bx, radii, opts, tol, max_iter, True, progress)
    if not ok:
        raise SolverError(f"prepare: the Newton polish did not reach the residual target in "
                          f"{max_iter} plain and {max_iter} wall-consistent steps (residual "
                          f"{rel:.3g} of the mean force, target Tolerances.prepare_residual = "
                          f"{tol.prepare_residual:g}): the closed contacts have no well-"
                          f"conditioned equilibrium near the minimised state; try another seed "
                          f"(and report the disk count and seed)")
    return x, bx, rattler, rel


def free_rattlers(positions: np.ndarray, radii: np.ndarray, box: Box, rattler: np.ndarray,
                  max_sweeps: int = 20) -> np.ndarray:
    """Move rattlers off every overlap they have (they must carry no load)."""
    x = positions.copy()
    for _ in range(max_sweeps):
        i, j = _closed_set(x, radii, box, 0.0)
        involved = touching(rattler, i, j)
        if not involved.any():
            return x
        normals, dn = contact_geometry(x, radii, box, i[involved], j[involved])
        for a, b, nrm, d in zip(i[involved], j[involved], normals, dn):
            push = -d * (1.0 + RATTLER_CLEARANCE) + RATTLER_GAP * radii.mean()
            if rattler[a]:
                x[a] += push * nrm
            else:  # only the rattler j moves, away from i
                x[b] -= push * nrm
    raise SolverError(f"could not move the rattlers off their overlaps in {max_sweeps} sweeps "
                      f"(rattlers pressed together); pwl prepare: try another seed")


def _initial_state(opts: PrepareOptions):
    rng = np.random.default_rng(opts.seed)
    p, r = opts.polydispersity, opts.radius
    radii = rng.uniform((1 - p) * r, (1 + p) * r, size=opts.n_disks)
    side = np.sqrt(np.pi * np.dot(radii, radii) / opts.phi0)
    pos = rng.uniform(0.0, 1.0, size=(opts.n_disks, 2)) * (side - 2 * radii[:, None]) + radii[:, None]
    return radii, pos, np.array([side, side])


def prepare(n_disks: int = 400, seed: int = 1, *, options: PrepareOptions | None = None,
            tolerances: Tolerances = DEFAULT, progress: Callable[[str, int], object] | None = None,
            **kwargs: Any) -> Packing:
    """Prepare a packing in exact static equilibrium at pressure P0.

    Parameters
    ----------
    n_disks : int
        Number of disks N.
    seed : int
        Seed of the random initial configuration and radii.
    options : PrepareOptions, optional
        All parameters; keyword arguments (``pressure=``, ``mu=`` ...)
        override its fields.
    tolerances : Tolerances
        The tolerances (``prepare_residual`` is the bound of the polish).
    progress : callable, optional
        Called as ``progress(stage, value)`` once the options and the size
        are accepted (``"start"``, 0), after every enthalpy evaluation of the
        minimisation (``"minimise"``, evaluations so far), before every
        Newton step (``"newton"``, steps so far), before the rattlers are
        freed (``"rattlers"``, 0) and before the potential contacts are
        listed (``"contacts"``, 0).
    **kwargs
        Fields of :class:`PrepareOptions` (``pressure``, ``kn``, ``kt``,
        ``mu``, ``mu_wall``, ``polydispersity``, ``radius``, ``gap_cutoff``, ...).

    Returns
    -------
    Packing
        Left and bottom walls at 0; ``meta`` holds the seed, options,
        the final relative residual and the L-BFGS evaluation count (no
        timings, so the same seed gives the same file bytes, for the same
        number of BLAS threads: OpenBLAS splits sums between its threads).
        From N = 5000 disks (``2 N + 2 > SERIAL_BLAS_ABOVE``) BLAS runs on
        one thread during the preparation, so those bytes do not depend on
        the core count (see the module docstring for why the rule starts
        there).

    Raises
    ------
    PwlInputError
        An invalid option, or a size whose estimated peak memory
        (:func:`peak_memory`) exceeds the machine's (:func:`check_memory`).
    SolverError
        The Newton polish does not reach ``tolerances.prepare_residual``,
        or the rattlers cannot be freed.
    """
    base = options or PrepareOptions()
    fields = {**base.__dict__, "n_disks": int(n_disks), "seed": int(seed), **kwargs}
    opts = PrepareOptions(**fields)
    opts.validate()
    check_memory(opts.n_disks)
    if progress:
        progress("start", 0)
    serial = 2 * opts.n_disks + 2 > SERIAL_BLAS_ABOVE
    with threadpool_limits(1, user_api="blas") if serial else nullcontext():
        radii, pos, box_len = _initial_state(opts)
        cb = (lambda k: progress("minimise", k)) if progress else None
        pos, lx, ly, n_eval = _lbfgs(radii, pos, box_len, opts, cb)
        box = Box(0.0, float(lx), 0.0, float(ly))
        steps = (lambda k: progress("newton", k)) if progress else None
        pos, box, rattler, rel = _newton_polish(pos, radii, box, opts, tolerances, progress=steps)
        if progress:
            progress("rattlers", 0)
        pos = free_rattlers(pos, radii, box, rattler)
    if progress:
        progress("contacts", 0)
    cut = opts.gap_cutoff * float(radii.mean())
    i, j = potential_contacts(pos, radii, box, cut)
    _, dn = contact_geometry(pos, radii, box, i, j)
    meta = {"generator": "pwl.prepare", "seed": opts.seed, "options": dict(fields),
            "residual": float(rel), "lbfgs_evaluations": int(n_eval)}
    return Packing(positions=pos, radii=radii, rattler=rattler, box=box,
                   material=Material(opts.kn, opts.kt, opts.mu, opts.mu_wall),
                   pressure=opts.pressure, contacts_i=i, contacts_j=j, dn=dn,
                   dt=np.zeros(i.size), meta=meta)
