"""Read 2D LAMMPS packings (data file, dump) as a :class:`~pwl.system.packing.Packing`.

Contract
--------
* :func:`read_lammps_data` reads a LAMMPS *data file* written with
  ``atom_style sphere`` (``write_data``): the header's ``xlo xhi``, ``ylo yhi``
  (and ``zlo zhi``, ignored) and the ``Atoms`` section with the columns
  ``atom-ID atom-type diameter density x y z`` (optionally followed by the
  three image flags).  Other sections (``Masses``, ``Velocities``, ...) are
  skipped.  A triclinic box (``xy xz yz``) is refused.
* :func:`read_lammps_dump` reads the **last** snapshot of a text dump whose
  ``ITEM: ATOMS`` line names ``id``, ``x`` and ``y`` (or the scaled ``xs``,
  ``ys``, or the unwrapped ``xu``, ``yu``) and ``radius`` (or ``diameter``),
  in any order and among other columns, e.g.
  ``dump 1 all custom 1000 out.dump id type x y radius``.
* :func:`write_lammps_data` writes a packing as such a data file (``z = 0``,
  ``density 1``, floats with ``repr``), so that reading it back gives the
  same positions and radii bit for bit.

Mapping and conventions
-----------------------
* **Box -> walls.** The four walls of pwl are the faces of the LAMMPS box:
  left ``x = xlo``, right ``x = xhi``, bottom ``y = ylo``, top ``y = yhi``
  (in a DEM run, walls such as ``fix wall/gran ... xplane xlo xhi`` at the box
  bounds; if the walls stand elsewhere, pass ``box=Box(...)``).  The right and
  top walls are the moving ones in pwl.  Periodic boundaries have no pwl
  equivalent: the box is always read as four walls.
* **Disks.** Atoms are sorted by ID; disk ``k`` is the k-th smallest ID
  (``meta["lammps_ids"]`` keeps the IDs).  ``radius = diameter / 2``; ``z`` is
  ignored (a 2D run has ``z = 0``); density, type and mass are ignored.
* **Normal and overlap sign.** LAMMPS's granular pair styles use the overlap
  ``delta = r_i + r_j - |x_i - x_j| > 0`` with the force on atom i along
  ``x_i - x_j``.  pwl uses ``dn = -delta`` (``dn < 0`` is overlap) and the
  normal from j to i, i.e. the same direction: ``dn`` is recomputed from the
  positions by :func:`pwl.system.geometry.contact_geometry` and ``Fn = -kn dn``.
* **Tangential spring.** Neither file holds the shear history (it lives in
  LAMMPS restart files only), so no tangential elongation is imported:
  ``dt = 0`` on every contact.  The material (``kn``, ``kt``, ``mu``,
  ``mu_wall``) and the confining pressure (force per unit length in 2D) are
  not in the files either and are given by the caller (for ``pair_style
  gran/hooke/history`` ``kn`` is LAMMPS's ``Kn`` and ``kt`` its ``Kt``).
* **Contacts.** Potential contacts are every pair (and disk-wall pair) with
  a gap below ``gap_cutoff`` mean radii (default 0.1, as ``pwl prepare``),
  from :func:`pwl.system.geometry.potential_contacts`; rattlers are flagged by
  :func:`pwl.system.contacts.find_rattlers` on the closed ones.  A DEM state is not
  in exact equilibrium and its rattlers may still touch: run
  :func:`pwl.build.equilibrate.equilibrate` (``pwl equilibrate``) before ``pwl run``.

Errors (bad numbers, missing sections, a centre outside the box, a bad
count) raise :class:`~pwl.errors.PwlInputError` whose field is
``"<path>:<line>"``.
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pwl.errors import PwlInputError
from pwl.system.contacts import find_rattlers
from pwl.system.geometry import contact_geometry, potential_contacts
from pwl.system.packing import Box, Material, Packing

__all__ = ["read_lammps_data", "read_lammps_dump", "write_lammps_data", "packing_from_arrays"]

_SECTIONS = ("Atoms", "Velocities", "Masses", "Ellipsoids", "Lines", "Triangles", "Bodies",
             "Bonds", "Angles", "Dihedrals", "Impropers", "Pair Coeffs", "PairIJ Coeffs",
             "Bond Coeffs", "Angle Coeffs", "Dihedral Coeffs", "Improper Coeffs")


def _read_lines(path: str | os.PathLike) -> list[str]:
    try:
        return Path(path).read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise PwlInputError(str(path), "not a UTF-8 text file",
                            "pass a text LAMMPS data file or dump (not a binary dump)") from None
    except OSError as exc:
        raise PwlInputError(str(path), f"cannot read the file: {exc.strerror or exc}",
                            "check the path and permissions") from None


def _num(text: str, where: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise PwlInputError(where, f"{what}: expected a number, got {text!r}",
                            "correct the line") from None
    if not math.isfinite(x):
        raise PwlInputError(where, f"{what}: must be finite, got {text!r}", "correct the line")
    return x


def _plain(x: object) -> str:
    """A number as the user would write it: ``repr`` of the Python float (``-1.0``, not ``np.float64(-1.0)``)."""
    try:
        return repr(float(x))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return repr(x)


def _int(text: str, where: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise PwlInputError(where, f"{what}: expected an integer, got {text!r}",
                            "correct the line") from None


def packing_from_arrays(ids: npt.ArrayLike, positions: npt.ArrayLike, radii: npt.ArrayLike, box: Box, *,
                        kn: float, kt: float, mu: float, mu_wall: float, pressure: float,
                        gap_cutoff: float = 0.1, source: str = "", lines: Sequence[str] | None = None) -> Packing:
    """Build a Packing from imported disks (contacts, dn, rattlers computed, dt = 0).

    ``lines`` (optional, one per disk) are ``"<path>:<line>"`` labels for errors.
    """
    path = source or "input"
    # the fixes name no argument: ``pwl import`` raises them again under its option names
    for name, value, ok, fix in (("kn", kn, kn > 0, "a positive stiffness"), ("kt", kt, kt >= 0, "a stiffness >= 0"),
                                 ("mu", mu, mu >= 0, "a friction coefficient >= 0"),
                                 ("mu_wall", mu_wall, mu_wall >= 0, "a friction coefficient >= 0"),
                                 ("pressure", pressure, pressure > 0, "a positive pressure"),
                                 ("gap_cutoff", gap_cutoff, gap_cutoff > 0, "a positive cutoff, e.g. 0.1")):
        if not (ok and math.isfinite(value)):
            raise PwlInputError(name, f"invalid value {_plain(value)}", f"use {fix}")
    ids = np.asarray(ids, dtype=np.int64)
    order = np.argsort(ids, kind="stable")
    ids, positions, radii = ids[order], np.asarray(positions, float)[order], np.asarray(radii, float)[order]
    lines = [lines[k] for k in order] if lines is not None else [path] * ids.size
    if ids.size == 0:
        raise PwlInputError(path, "no atoms", "the file must list at least one atom")
    dup = np.flatnonzero(np.diff(ids) == 0)
    if dup.size:
        raise PwlInputError(lines[dup[0] + 1], f"atom ID {int(ids[dup[0]])} appears twice",
                            "each atom ID must be unique")
    if not (box.x_right > box.x_left and box.y_top > box.y_bottom):
        raise PwlInputError(path, f"empty or inverted box [{_plain(box.x_left)}, {_plain(box.x_right)}] x "
                            f"[{_plain(box.y_bottom)}, {_plain(box.y_top)}]", "check xlo xhi / ylo yhi")
    for k in range(ids.size):
        if radii[k] <= 0:
            raise PwlInputError(lines[k], f"atom {int(ids[k])}: radius must be > 0, got {_plain(radii[k])}",
                                "give every atom a positive diameter/radius")
        x, y = positions[k]
        if not (box.x_left <= x <= box.x_right and box.y_bottom <= y <= box.y_top):
            raise PwlInputError(lines[k], f"atom {int(ids[k])}: centre ({_plain(x)}, {_plain(y)}) outside the box "
                                f"[{_plain(box.x_left)}, {_plain(box.x_right)}] x "
                                f"[{_plain(box.y_bottom)}, {_plain(box.y_top)}]",
                                "wrap periodic images into the box, or pass box=")
    cut = gap_cutoff * float(radii.mean())
    i, j = potential_contacts(positions, radii, box, cut)
    _, dn = contact_geometry(positions, radii, box, i, j)
    rattler = find_rattlers(radii.size, i, j, dn < 0)
    meta = {"generator": "pwl.io.lammps", "source": str(source), "lammps_ids": ids.tolist(),
            "gap_cutoff": float(gap_cutoff)}
    return Packing(positions=positions, radii=radii, rattler=rattler, box=box,
                   material=Material(float(kn), float(kt), float(mu), float(mu_wall)),
                   pressure=float(pressure), contacts_i=i, contacts_j=j, dn=dn,
                   dt=np.zeros(i.size), meta=meta)


def _strip(line: str) -> str:
    return line.split("#", 1)[0].strip()


def read_lammps_data(path: str | os.PathLike, *, kn: float, kt: float, mu: float, mu_wall: float, pressure: float,
                     gap_cutoff: float = 0.1, box: Box | None = None) -> Packing:
    """Read a 2D ``atom_style sphere`` LAMMPS data file (see the module docstring).

    Parameters
    ----------
    path : path
    kn, kt, mu, mu_wall : float
        Material of the contacts (not in the file).
    pressure : float
        Confining pressure P0 (not in the file).
    gap_cutoff : float
        Potential-contact cutoff on the gap, in mean radii.
    box : Box, optional
        Wall positions, if not the faces of the LAMMPS box.

    Raises
    ------
    PwlInputError
        Field ``"<path>:<line>"`` of the first bad line.
    """
    lines = _read_lines(path)
    where = lambda n: f"{path}:{n + 1}"  # noqa: E731
    n_atoms, bounds, atoms_at = None, {}, None
    k = 1  # line 0 is the title
    while k < len(lines):
        text = _strip(lines[k])
        if not text:
            k += 1
            continue
        if text.split()[0][0].isalpha() and any(text.startswith(s) for s in _SECTIONS):
            break
        words = text.split()
        if words[-1] == "atoms" and len(words) == 2:
            n_atoms = _int(words[0], where(k), "number of atoms")
        elif len(words) == 4 and words[2:] in (["xlo", "xhi"], ["ylo", "yhi"], ["zlo", "zhi"]):
            bounds[words[2][0]] = (_num(words[0], where(k), words[2]), _num(words[1], where(k), words[3]))
        elif words[-3:] == ["xy", "xz", "yz"]:
            xy, xz, yz = (_num(w, where(k), "tilt") for w in words[:3])
            if xy or xz or yz:
                raise PwlInputError(where(k), "triclinic box (non-zero tilt factors)",
                                    "pwl needs a rectangular box of four walls")
        k += 1
    if n_atoms is None:
        raise PwlInputError(str(path), "no 'N atoms' line in the header",
                            "is this a LAMMPS data file (write_data)?")
    for ax in "xy":
        if ax not in bounds:
            raise PwlInputError(str(path), f"no '{ax}lo {ax}hi' line in the header",
                                "add the box bounds")
    # find the Atoms section
    while k < len(lines):
        if _strip(lines[k]).startswith("Atoms"):
            atoms_at = k
            break
        k += 1
    if atoms_at is None:
        raise PwlInputError(str(path), "no Atoms section", "write the file with write_data")
    style = lines[atoms_at].split("#", 1)[1].strip() if "#" in lines[atoms_at] else ""
    if style and style != "sphere":
        raise PwlInputError(where(atoms_at), f"atom style {style!r}, expected 'sphere'",
                            "use atom_style sphere (columns id type diameter density x y z)")
    ids: list[int] = []
    pos: list[tuple[float, float]] = []
    radii: list[float] = []
    labels: list[str] = []
    k = atoms_at + 1
    while k < len(lines) and len(ids) < n_atoms:
        text = _strip(lines[k])
        if not text:
            k += 1
            continue
        if text[0].isalpha():
            break
        w = text.split()
        if len(w) not in (7, 10):
            raise PwlInputError(where(k), f"expected 7 columns (id type diameter density x y z"
                                f" [ix iy iz]), got {len(w)}", "use atom_style sphere")
        ids.append(_int(w[0], where(k), "atom ID"))
        _int(w[1], where(k), "atom type")
        d = _num(w[2], where(k), "diameter")
        _num(w[3], where(k), "density")
        pos.append((_num(w[4], where(k), "x"), _num(w[5], where(k), "y")))
        _num(w[6], where(k), "z")
        radii.append(d / 2.0)
        labels.append(where(k))
        k += 1
    if len(ids) != n_atoms:
        raise PwlInputError(where(min(k, len(lines) - 1)), f"Atoms section has {len(ids)} lines, "
                            f"the header says {n_atoms} atoms", "correct the count or the section")
    if box is None:
        box = Box(bounds["x"][0], bounds["x"][1], bounds["y"][0], bounds["y"][1])
    return packing_from_arrays(ids, np.array(pos).reshape(-1, 2), np.array(radii), box, kn=kn,
                               kt=kt, mu=mu, mu_wall=mu_wall, pressure=pressure,
                               gap_cutoff=gap_cutoff, source=str(path), lines=labels)


def read_lammps_dump(path: str | os.PathLike, *, kn: float, kt: float, mu: float, mu_wall: float, pressure: float,
                     gap_cutoff: float = 0.1, box: Box | None = None) -> Packing:
    """Read the last snapshot of a LAMMPS text dump with ``id x y radius`` columns.

    Same parameters and errors as :func:`read_lammps_data`.
    """
    lines = _read_lines(path)
    where = lambda n: f"{path}:{n + 1}"  # noqa: E731
    starts = [k for k, line in enumerate(lines) if line.startswith("ITEM: TIMESTEP")]
    if not starts:
        raise PwlInputError(f"{path}:1", "no 'ITEM: TIMESTEP' line",
                            "is this a LAMMPS text dump (dump custom)?")
    k = starts[-1]
    n_atoms = bounds = cols = None
    body = k
    while k < len(lines):
        line = lines[k].strip()
        if line.startswith("ITEM: NUMBER OF ATOMS"):
            if k + 1 >= len(lines):
                raise PwlInputError(where(k), "truncated file", "the snapshot is incomplete")
            n_atoms = _int(lines[k + 1].strip(), where(k + 1), "number of atoms")
            k += 2
        elif line.startswith("ITEM: BOX BOUNDS"):
            if "xy" in line.split():
                raise PwlInputError(where(k), "triclinic box", "pwl needs a rectangular box")
            bounds = []
            for m in range(3):
                if k + 1 + m >= len(lines):
                    raise PwlInputError(where(k), "truncated BOX BOUNDS", "give three lines lo hi")
                w = lines[k + 1 + m].split()
                if len(w) < 2:
                    raise PwlInputError(where(k + 1 + m), "expected 'lo hi'", "give the box bounds")
                bounds.append((_num(w[0], where(k + 1 + m), "lo"), _num(w[1], where(k + 1 + m), "hi")))
            k += 4
        elif line.startswith("ITEM: ATOMS"):
            cols = line.split()[2:]
            body = k + 1
            break
        else:
            k += 1
    if n_atoms is None or bounds is None or cols is None:
        missing = [n for n, v in (("NUMBER OF ATOMS", n_atoms), ("BOX BOUNDS", bounds), ("ATOMS", cols))
                   if v is None]
        raise PwlInputError(where(starts[-1]), f"snapshot has no 'ITEM: {missing[0]}'",
                            "write the dump with dump custom ... id type x y radius")

    def col(*names: str) -> tuple[int, str]:
        for n in names:
            if n in cols:
                return cols.index(n), n
        raise PwlInputError(where(body - 1), f"no column {' or '.join(names)} in ITEM: ATOMS",
                            "dump id, x, y and radius (dump custom ... id type x y radius)")

    ci, _ = col("id")
    cx, nx_ = col("x", "xu", "xs")
    cy, ny_ = col("y", "yu", "ys")
    cr, nr = col("radius", "diameter")
    (xlo, xhi), (ylo, yhi) = bounds[0], bounds[1]
    ids: list[int] = []
    pos: list[tuple[float, float]] = []
    radii: list[float] = []
    labels: list[str] = []
    for m in range(n_atoms):
        k = body + m
        if k >= len(lines) or lines[k].startswith("ITEM:"):
            raise PwlInputError(where(min(k, len(lines) - 1)), f"snapshot has {m} atom lines, "
                                f"NUMBER OF ATOMS says {n_atoms}", "the dump is truncated")
        w = lines[k].split()
        if len(w) != len(cols):
            raise PwlInputError(where(k), f"expected {len(cols)} columns ({' '.join(cols)}), got {len(w)}",
                                "correct the line")
        x = _num(w[cx], where(k), nx_)
        y = _num(w[cy], where(k), ny_)
        if nx_ == "xs":
            x = xlo + x * (xhi - xlo)
        if ny_ == "ys":
            y = ylo + y * (yhi - ylo)
        r = _num(w[cr], where(k), nr)
        ids.append(_int(w[ci], where(k), "id"))
        pos.append((x, y))
        radii.append(r / 2.0 if nr == "diameter" else r)
        labels.append(where(k))
    if box is None:
        box = Box(xlo, xhi, ylo, yhi)
    return packing_from_arrays(ids, np.array(pos).reshape(-1, 2), np.array(radii), box, kn=kn,
                               kt=kt, mu=mu, mu_wall=mu_wall, pressure=pressure,
                               gap_cutoff=gap_cutoff, source=str(path), lines=labels)


def write_lammps_data(packing: Packing, path: str | os.PathLike) -> None:
    """Write a packing as a 2D ``atom_style sphere`` LAMMPS data file.

    IDs are ``1..N`` in disk order, type 1, density 1, ``z = 0``; the box is
    the packing's four walls, ``zlo zhi = -0.5 0.5`` (``dimension 2``).  The
    title line records the material and pressure (LAMMPS ignores it).
    """
    p = packing
    b, m = p.box, p.material
    out = [f"LAMMPS data file written by pwl: kn={_plain(m.kn)} kt={_plain(m.kt)} mu={_plain(m.mu)} "
           f"mu_wall={_plain(m.mu_wall)} pressure={_plain(p.pressure)}", "",
           f"{p.n_disks} atoms", "1 atom types", "",
           f"{float(b.x_left)!r} {float(b.x_right)!r} xlo xhi",
           f"{float(b.y_bottom)!r} {float(b.y_top)!r} ylo yhi",
           "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]
    for k in range(p.n_disks):
        x, y = (float(v) for v in p.positions[k])
        out.append(f"{k + 1} 1 {2.0 * float(p.radii[k])!r} 1.0 {x!r} {y!r} 0.0")
    Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")
