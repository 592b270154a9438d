"""Write the current Yade scene as a pwl packing: run inside Yade.

Usage (the scene must be loaded or built first, e.g. from a saved .yade file)::

    yade -n -x yade_to_pwl.py scene.yade.gz packing.json

or, in a Yade session, ``exec(open("yade_to_pwl.py").read())`` then
``export_pwl("packing.json")``.

What it assumes and converts (see docs/interop.md):

* disks are ``Sphere`` bodies constrained to the x-y plane (their z and
  rotations about x and y are ignored); ``r`` is the sphere radius;
* the four walls are ``Wall`` bodies (``axis`` 0 or 1): the two with
  ``axis == 0`` are left/right, the two with ``axis == 1`` bottom/top; their
  positions become the pwl box;
* ``Kn``, ``Kt`` come from the ``FrictPhys`` of the sphere-sphere
  interactions (``kn``, ``ks``; their mean over the real interactions),
  ``mu`` from ``tangensOfFrictionAngle`` (sphere-sphere), ``mu_wall`` from
  the sphere-wall interactions (0 if there are none);
* the pressure ``P0`` is given (``export_pwl(path, pressure=P0)``, the
  servo's target) or else the mean of the contact force per unit length on
  the right and top walls (the normal and shear forces of their
  interactions, normal component divided by the box side; a force applied
  to the wall by a servo is not counted), a 2D force per length as pwl uses;
* overlap sign: Yade's ``penetrationDepth > 0`` is pwl's ``dn < 0``
  (``dn = -penetrationDepth``); the normal points from j to i as in pwl;
  every pair with a gap below 0.1 mean radii is written (open ones with
  their gap); the file's ``meta`` counts Yade's closed interactions and
  those that the overlap listing misses (0 in a consistent scene).  The
  shear history (``shearForce``) is *not* imported: the
  file has ``dt = 0`` and must go through ``pwl equilibrate`` (which makes
  it frictionless-exact, like ``pwl prepare``) before ``pwl run``.

The file is plain JSON in the pwl.packing format (docs/formats.md); this
script imports nothing from pwl, since Yade's Python may not have it.
"""
import json
import math
import sys


def _walls(O, Wall):
    walls = [b for b in O.bodies if b is not None and isinstance(b.shape, Wall)]
    xs = sorted((b.state.pos[0], b) for b in walls if b.shape.axis == 0)
    ys = sorted((b.state.pos[1], b) for b in walls if b.shape.axis == 1)
    if len(xs) != 2 or len(ys) != 2:
        raise SystemExit("yade_to_pwl: need exactly two Wall bodies with axis 0 and two with axis 1")
    return {"left": xs[0][1], "right": xs[1][1], "bottom": ys[0][1], "top": ys[1][1]}


def _material(O, Sphere, walls):
    wall_ids = {b.id for b in walls.values()}
    kn, ks, mu, mu_wall = [], [], [], []
    for i in O.interactions:
        if not i.isReal:
            continue
        to_wall = i.id1 in wall_ids or i.id2 in wall_ids
        (mu_wall if to_wall else mu).append(i.phys.tangensOfFrictionAngle)
        if not to_wall:
            kn.append(i.phys.kn)
            ks.append(i.phys.ks)
    if not kn:
        raise SystemExit("yade_to_pwl: no sphere-sphere interaction: run the compaction first")
    def mean(v):
        return sum(v) / len(v)
    return {"kn": mean(kn), "kt": mean(ks), "mu": mean(mu), "mu_wall": mean(mu_wall) if mu_wall else 0.0}


def _contacts(disks, box, cutoff):
    out = []
    for a, d in enumerate(disks):
        for b in range(a + 1, len(disks)):
            e = disks[b]
            gap = math.hypot(d["x"] - e["x"], d["y"] - e["y"]) - d["r"] - e["r"]
            if gap < cutoff:
                out.append({"i": a, "j": b, "dn": gap, "dt": 0.0})
        for name, gap in (("left", d["x"] - box["x_left"] - d["r"]), ("right", box["x_right"] - d["x"] - d["r"]),
                          ("bottom", d["y"] - box["y_bottom"] - d["r"]), ("top", box["y_top"] - d["y"] - d["r"])):
            if gap < cutoff:
                out.append({"i": a, "j": name, "dn": gap, "dt": 0.0})
    return out


def _wall_pressure(O, walls, lx, ly):
    """Mean of the contact force per wall length on the right and top walls."""
    def push(wall, axis):
        total = 0.0
        for i in O.interactions.withBody(wall.id):
            if i.isReal:  # Yade's laws put -F on id1 and +F on id2
                f = i.phys.normalForce + i.phys.shearForce
                total += (-1.0 if i.id1 == wall.id else 1.0) * f[axis]
        return total
    return 0.5 * (push(walls["right"], 0) / ly + push(walls["top"], 1) / lx)


def _real_pairs(O, index, wall_of):
    """The closed contacts of the scene as pwl (i, j) pairs, j a disk index or a wall name."""
    out = set()
    for i in O.interactions:
        if not i.isReal or i.phys.normalForce.norm() <= 0.0:
            continue
        a, b = i.id1, i.id2
        if a in wall_of:
            a, b = b, a
        if a in wall_of:
            continue
        out.add((index[a], wall_of[b]) if b in wall_of else tuple(sorted((index[a], index[b]))))
    return out


def export_pwl(path, O=None, pressure=None, cutoff=0.1):
    """Write the scene ``O`` (default: Yade's global ``O``) to ``path``.

    ``pressure`` is the packing's ``P0`` (F/L); by default the mean of the
    contact force per wall length on the right and top walls.  ``cutoff`` is
    the potential-contact gap in mean radii.  Returns the document written.
    """
    from yade import Omega, Sphere, Wall  # noqa: F401  (only inside Yade)
    O = O or Omega()
    walls = _walls(O, Wall)
    box = {"x_left": walls["left"].state.pos[0], "x_right": walls["right"].state.pos[0],
           "y_bottom": walls["bottom"].state.pos[1], "y_top": walls["top"].state.pos[1]}
    spheres = [b for b in O.bodies if b is not None and isinstance(b.shape, Sphere)]
    disks = [{"x": b.state.pos[0], "y": b.state.pos[1], "r": b.shape.radius, "rattler": False} for b in spheres]
    lx, ly = box["x_right"] - box["x_left"], box["y_top"] - box["y_bottom"]
    if pressure is None:
        pressure = _wall_pressure(O, walls, lx, ly)
    rmean = sum(d["r"] for d in disks) / len(disks)
    contacts = _contacts(disks, box, cutoff * rmean)
    index = {b.id: k for k, b in enumerate(spheres)}
    wall_of = {b.id: name for name, b in walls.items()}
    closed = {(c["i"], c["j"]) for c in contacts if c["dn"] < 0}
    real = _real_pairs(O, index, wall_of)
    doc = {"format": "pwl.packing", "version": 1, "pressure": pressure, "box": box,
           "material": _material(O, Sphere, walls), "disks": disks, "contacts": contacts,
           "meta": {"generator": "pwl yade_to_pwl.py", "note": "dt not imported; run pwl equilibrate",
                    "yade_ids": [b.id for b in spheres], "yade_closed": len(real),
                    "yade_closed_not_overlapping": len(real - closed),
                    "overlapping_not_yade_closed": len(closed - real)}}
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=1)
    print(f"yade_to_pwl: wrote {path}: {len(disks)} disks, {len(contacts)} potential contacts "
          f"({len(closed)} closed, Yade: {len(real)}), P0 = {pressure:.6g}")
    return doc


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.endswith(".py")]
    if len(args) == 2:
        from yade import O as _O
        _O.load(args[0])
        export_pwl(args[1], _O)
    elif len(args) == 1:
        export_pwl(args[0])
    else:
        raise SystemExit("usage: yade -n -x yade_to_pwl.py [scene.yade.gz] packing.json")
