"""Export a packing or a solver state for ParaView (legacy VTK) and pandas (CSV).

Contract
--------
* :func:`contact_table` computes, for every potential contact, the status,
  ``Fn``, ``Ft``, ``Dn``, ``Dt`` and the positions of both ends:

  - with ``state=None`` from the packing itself: ``Dn = dn``, ``Dt = dt``,
    status 1 (stick) where ``dn < 0`` and 0 (open) elsewhere, the disks at
    ``positions``;
  - with a solver state (``u``, ``dt``, ``status`` as in a checkpoint, given
    as a :class:`pwl.path.solver.State`, a dict or an ``.npz`` mapping):
    ``Dn = dn0 + cn^T u`` from :func:`pwl.system.model.build_model`, the state's
    ``dt`` and ``status``, the disks displaced by ``u`` (small strain; the
    rotation is not drawn), the right and top walls moved by their dofs.

  ``Fn = -Kn Dn`` and ``Ft = -Kt Dt`` on non-open contacts, 0 on open ones
  (``Kt = 0`` on frictionless contacts).  Signs as in docs/theory.md: normal from
  j to i, ``t = (n_y, -n_x)``.
* :func:`write_packing_vtk` writes two legacy ASCII VTK ``POLYDATA`` files
  (``<stem>-disks.vtk``: one vertex per disk with point data ``radius``,
  ``rattler``, ``disk``; ``<stem>-contacts.vtk``: one line per potential
  contact, from the centre of i to the centre of j, or to the foot point of
  the centre on the wall, with cell data ``Fn``, ``Ft``, ``Dn``, ``Dt``,
  ``status``, ``contact``).  In ParaView: a *Glyph* filter (2D disk or
  sphere, scale by ``radius``, factor 2) on the disks, a *Threshold* on
  ``status >= 1`` and a *Tube* scaled by ``Fn`` on the contacts.
* :func:`write_contacts_csv` writes one row per potential contact with the
  header ``contact,i,j,status,fn,ft,dn,dt`` (``j`` a disk index or a wall
  name), floats with ``repr``.
"""
from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from pwl.system.contacts import WALL_NAMES, Status, Wall
from pwl.system.packing import Packing

if TYPE_CHECKING:
    from collections.abc import Mapping
    from typing import Protocol

    import numpy.typing as npt

    class _StateAttributes(Protocol):
        """A solver state with array attributes (:class:`pwl.path.solver.State`, a layer above)."""

        @property
        def u(self) -> np.ndarray: ...

        @property
        def dt(self) -> np.ndarray: ...

        @property
        def status(self) -> np.ndarray: ...

    #: A state as :func:`state_arrays` takes it: an object with ``u``, ``dt``, ``status``, or a
    #: mapping of them (a dict, a checkpoint's ``.npz``).
    StateLike = _StateAttributes | Mapping[str, npt.ArrayLike]

__all__ = ["contact_table", "write_packing_vtk", "write_contacts_csv", "state_arrays"]


def state_arrays(state: StateLike) -> dict[str, np.ndarray]:
    """``u``, ``dt``, ``status`` of a state given as an object with attributes or a mapping."""
    out = {}
    for key in ("u", "dt", "status"):
        value = cast("Mapping[str, npt.ArrayLike]", state)[key] if hasattr(state, "keys") else getattr(state, key)
        out[key] = np.asarray(value)
    return out


def contact_table(packing: Packing, state: StateLike | None = None) -> dict[str, Any]:
    """Per-contact data and the drawn geometry (see the module docstring).

    Returns
    -------
    dict with ``positions`` (N, 2), ``box`` (x_left, x_right, y_bottom, y_top),
    ``i``, ``j``, ``status`` (int), ``fn``, ``ft``, ``dn``, ``dt`` (M,).
    """
    p = packing
    i, j = np.asarray(p.contacts_i), np.asarray(p.contacts_j)
    pos = np.array(p.positions, dtype=float)
    box = [p.box.x_left, p.box.x_right, p.box.y_bottom, p.box.y_top]
    if state is None:
        dn, dt = np.asarray(p.dn, float), np.asarray(p.dt, float)
        status = np.where(dn < 0, int(Status.STICK), int(Status.OPEN))
        kt = np.where(p.mu_per_contact() > 0, p.material.kt, 0.0)
        kn = np.full(i.size, p.material.kn)
    else:
        from pwl.system.model import build_model
        s = state_arrays(state)
        model = build_model(p)
        if s["u"].shape != (model.dofs.n_dof,) or s["dt"].shape != (i.size,) \
                or s["status"].shape != (i.size,):
            from pwl.errors import PwlInputError
            raise PwlInputError("state", f"shapes u {s['u'].shape}, dt {s['dt'].shape}, status "
                                f"{s['status'].shape} do not match the packing ({model.dofs.n_dof} "
                                f"dofs, {i.size} contacts)", "pass the state of a run of this packing")
        u = s["u"].astype(float)
        dn = model.dn0 + model.cnT @ u
        dt = s["dt"].astype(float)
        status = s["status"].astype(int)
        kn, kt = model.kn, model.kt
        live = model.dofs.disk_dof >= 0
        d = model.dofs.disk_dof[live]
        pos[live, 0] += u[d]
        pos[live, 1] += u[d + 1]
        box[1] += u[model.dofs.right]
        box[3] += u[model.dofs.top]
    closed = status != int(Status.OPEN)
    fn = np.where(closed, -kn * dn, 0.0)
    ft = np.where(closed, -kt * dt, 0.0)
    return {"positions": pos, "box": box, "i": i, "j": j, "status": status,
            "fn": fn, "ft": ft, "dn": dn, "dt": dt}


def _foot(pos: np.ndarray, code: int, box: Sequence[float]) -> tuple[float, float]:
    x, y = pos
    return {int(Wall.LEFT): (box[0], y), int(Wall.RIGHT): (box[1], y),
            int(Wall.BOTTOM): (x, box[2]), int(Wall.TOP): (x, box[3])}[int(code)]


def _scalars(name: str, kind: str, values: Iterable[float]) -> list[str]:
    fmt = (lambda v: repr(float(v))) if kind == "double" else (lambda v: str(int(v)))
    return [f"SCALARS {name} {kind} 1", "LOOKUP_TABLE default"] + [fmt(v) for v in values]


def _write(path: Path, lines: list[str]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="ascii")
    os.replace(tmp, path)


def write_packing_vtk(packing: Packing, path: str | os.PathLike, state: StateLike | None = None) -> tuple[Path, Path]:
    """Write ``<stem>-disks.vtk`` and ``<stem>-contacts.vtk`` (legacy ASCII POLYDATA).

    ``path`` is the stem (a trailing ``.vtk`` is dropped).  Returns the two paths.
    """
    path = Path(path)
    stem = path.with_suffix("") if path.suffix == ".vtk" else path
    disks_path = stem.with_name(stem.name + "-disks.vtk")
    contacts_path = stem.with_name(stem.name + "-contacts.vtk")
    tab = contact_table(packing, state)
    pos = tab["positions"]
    n = pos.shape[0]
    head = ["# vtk DataFile Version 3.0", "", "ASCII", "DATASET POLYDATA"]
    lines = list(head)
    lines[1] = "pwl disks" + (" (state)" if state is not None else "")
    lines.append(f"POINTS {n} double")
    lines += [f"{x!r} {y!r} 0.0" for x, y in pos.tolist()]
    lines.append(f"VERTICES {n} {2 * n}")
    lines += [f"1 {k}" for k in range(n)]
    lines.append(f"POINT_DATA {n}")
    lines += _scalars("radius", "double", packing.radii)
    lines += _scalars("rattler", "int", np.asarray(packing.rattler, int))
    lines += _scalars("disk", "int", np.arange(n))
    _write(disks_path, lines)

    i, j = tab["i"], tab["j"]
    m = i.size
    pts = [tuple(v) for v in pos.tolist()]
    conn = []
    for a in range(m):
        if j[a] >= 0:
            conn.append((int(i[a]), int(j[a])))
        else:
            pts.append(_foot(pos[i[a]], j[a], tab["box"]))
            conn.append((int(i[a]), len(pts) - 1))
    lines = list(head)
    lines[1] = "pwl contacts" + (" (state)" if state is not None else "")
    lines.append(f"POINTS {len(pts)} double")
    lines += [f"{float(x)!r} {float(y)!r} 0.0" for x, y in pts]
    lines.append(f"LINES {m} {3 * m}")
    lines += [f"2 {a} {b}" for a, b in conn]
    lines.append(f"CELL_DATA {m}")
    for name in ("fn", "ft", "dn", "dt"):
        lines += _scalars(name[0].upper() + name[1:], "double", tab[name])
    lines += _scalars("status", "int", tab["status"])
    lines += _scalars("contact", "int", np.arange(m))
    _write(contacts_path, lines)
    return disks_path, contacts_path


def write_contacts_csv(packing: Packing, path: str | os.PathLike, state: StateLike | None = None) -> Path:
    """One row per potential contact: ``contact,i,j,status,fn,ft,dn,dt``."""
    tab = contact_table(packing, state)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["contact", "i", "j", "status", "fn", "ft", "dn", "dt"])
        for a in range(tab["i"].size):
            j = int(tab["j"][a])
            w.writerow([a, int(tab["i"][a]), WALL_NAMES[j] if j < 0 else j, int(tab["status"][a]),
                        repr(float(tab["fn"][a])), repr(float(tab["ft"][a])),
                        repr(float(tab["dn"][a])), repr(float(tab["dt"][a]))])
    os.replace(tmp, path)
    return path
