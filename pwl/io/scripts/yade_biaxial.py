"""A small biaxial sample made and loaded cyclically in Yade: run inside Yade.

Usage::

    yade -n -x yade_biaxial.py --disks 80 --seed 1 --tcyc 1e4 --cycles 2 \\
        --packing packing.json --csv dem.csv [--save scene.yade.gz | --load scene.yade.gz]

What it does (docs/interop.md, "Yade round trip"):

1. **Sample** (skipped with ``--load``): ``--disks`` spheres of radii uniform
   in ``[1 - p, 1 + p]`` (``--polydispersity p``, mean radius 1), each
   constrained to the x-y plane (``blockedDOFs = "zXY"``: a 2D disk
   packing in a 3D code), placed at random without overlap at a packing
   fraction of 0.35 in a square box of four ``Wall`` bodies: left ``x = 0``
   and bottom ``y = 0`` fixed, right and top free along their normal
   (mass ``--wall-mass`` times the mean disk mass).  The walls are pushed
   with ``P0 Ly`` and ``P0 Lx`` (``--pressure``, kept in the saved scene),
   the contacts are frictionless (the state ``pwl prepare`` makes), and the scene relaxes
   until Yade's ``unbalancedForce()`` is below ``--settle``.  Then every
   disk-disk contact gets the friction ``--mu`` (walls stay frictionless)
   with no tangential force yet, and the state is written as a pwl packing
   (``--packing``, by ``yade_to_pwl.export_pwl``) and, with ``--save``, as
   a Yade scene.
2. **Cyclic loading**: with the box of the start, ``Lx0``, ``Ly0``, the
   right wall carries ``P0 Ly`` and the top wall ``(P0 + dsig) Lx`` with
   ``dsig = A P0 sin(2 pi t)``, ``t = time / Tcyc`` (``--amplitude A``,
   ``--tcyc``, ``--cycles``): Eq. 1 of the paper.  ``--wall-force current``
   (the default) takes ``Lx``, ``Ly`` of the current box, ``initial`` takes
   ``Lx0``, ``Ly0`` as pwl's linearised model does.
3. **Record**: ``--samples`` rows per cycle into ``--csv`` (columns below)
   and the parameters into the same name with ``.json``.

Contact law: Yade's linear Cundall-Strack law (``Law2_ScGeom_FrictPhys_CundallStrack``)
with constant stiffnesses ``Kn`` (``--kn``) and ``Kt = --kt-ratio * Kn`` on
every contact (``MatchMaker(algo="val")``), as in pwl; Cundall's local damping
``--damping`` (``NewtonIntegrator``); time step ``--dt-factor`` times
``sqrt(m_min / Kn)``.  Units: lengths in mean radii, forces in ``Kn`` times a
length, masses with density 1; a 2D stress is a wall force per wall length
(the sphere's third dimension plays no role).

CSV columns (one row per sample, floats in ``repr`` form):

``t`` cycle time ``time / Tcyc``; ``time``, ``step`` Yade's time and
iteration; ``dsig`` the applied ``A P0 sin(2 pi t)`` (F/L); ``gamma``
``dLx/Lx0 - dLy/Ly0``; ``lx``, ``ly`` the box; ``sxx``, ``syy`` the
contact forces on the right and top walls per wall length (compression
positive, F/L); ``ms`` ``n_sliding / n_frictional``; ``n_sliding`` the closed
frictional contacts with ``mu Fn - |Ft| < eps * force_scale`` (``--eps``,
``force_scale`` the mean normal force at the start of the loading);
``n_frictional`` the closed frictional contacts; ``n_closed`` every closed
contact, walls included; ``unbalanced`` Yade's ``unbalancedForce()``.

This script imports nothing from pwl (Yade's Python need not have it); it
loads ``yade_to_pwl.py`` from its own directory.
"""
import argparse
import json
import math
import os
import random
import sys

from yade import (
    Bo1_Sphere_Aabb,
    Bo1_Wall_Aabb,
    ForceResetter,
    FrictMat,
    Ig2_Sphere_Sphere_ScGeom,
    Ig2_Wall_Sphere_ScGeom,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_FrictMat_FrictMat_FrictPhys,
    Law2_ScGeom_FrictPhys_CundallStrack,
    MatchMaker,
    NewtonIntegrator,
    O,
    Wall,
    utils,
)

HERE = os.path.dirname(os.path.abspath(sys.argv[0]))
COLUMNS = ("t", "time", "step", "dsig", "gamma", "lx", "ly", "sxx", "syy", "ms", "n_sliding", "n_frictional",
           "n_closed", "unbalanced")


def parse(argv):
    ap = argparse.ArgumentParser(prog="yade -n -x yade_biaxial.py")
    ap.add_argument("--disks", type=int, default=80)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--polydispersity", type=float, default=0.2)
    ap.add_argument("--pressure", type=float, default=None,
                    help="P0 (F/L); default 1e-3, or that of the scene given to --load")
    ap.add_argument("--kn", type=float, default=1.0)
    ap.add_argument("--kt-ratio", type=float, default=0.5)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--damping", type=float, default=0.4)
    ap.add_argument("--settle", type=float, default=1e-4, help="unbalancedForce() that ends the compaction")
    ap.add_argument("--max-steps", type=int, default=2000000, help="of the compaction")
    ap.add_argument("--wall-mass", type=float, default=10.0, help="in mean disk masses")
    ap.add_argument("--dt-factor", type=float, default=0.1)
    ap.add_argument("--amplitude", type=float, default=0.2, help="A / P0")
    ap.add_argument("--tcyc", type=float, default=1e4, help="period of one load cycle (Yade time)")
    ap.add_argument("--cycles", type=float, default=2.0)
    ap.add_argument("--samples", type=int, default=200, help="rows per cycle")
    ap.add_argument("--eps", type=float, default=1e-4, help="sliding threshold, relative to the mean Fn")
    ap.add_argument("--wall-force", choices=("current", "initial"), default="current")
    ap.add_argument("--packing", help="write the sample as a pwl packing here")
    ap.add_argument("--csv", help="write the cyclic run here (skipped without)")
    ap.add_argument("--save", help="save the sample as a Yade scene here")
    ap.add_argument("--load", help="start from a Yade scene saved with --save")
    return ap.parse_args(argv)


def walls():
    found = {}
    for b in O.bodies:
        if b is not None and isinstance(b.shape, Wall):
            found.setdefault(b.shape.axis, []).append(b)
    xs = sorted(found[0], key=lambda b: b.state.pos[0])
    ys = sorted(found[1], key=lambda b: b.state.pos[1])
    return {"left": xs[0], "right": xs[1], "bottom": ys[0], "top": ys[1]}


def box_lengths(w):
    return (w["right"].state.pos[0] - w["left"].state.pos[0], w["top"].state.pos[1] - w["bottom"].state.pos[1])


def build_sample(a):
    rng = random.Random(a.seed)
    radii = [1.0 + a.polydispersity * (2 * rng.random() - 1) for _ in range(a.disks)]
    side = math.sqrt(sum(math.pi * r * r for r in radii) / 0.35)
    placed = []
    for r in radii:
        for _ in range(100000):
            x, y = rng.uniform(r, side - r), rng.uniform(r, side - r)
            if all((x - u) ** 2 + (y - v) ** 2 > (r + s) ** 2 for u, v, s in placed):
                break
        else:
            raise SystemExit("yade_biaxial: could not place the disks")
        placed.append((x, y, r))
    O.reset()
    disk_mat = O.materials.append(FrictMat(young=1.0, poisson=0.5, frictionAngle=0.0, density=1.0, label="disks"))
    wall_mat = O.materials.append(FrictMat(young=1.0, poisson=0.5, frictionAngle=0.0, density=1.0, label="walls"))
    ids = O.bodies.append([utils.sphere((x, y, 0.0), r, material=disk_mat) for x, y, r in placed])
    for i in ids:
        O.bodies[i].state.blockedDOFs = "zXY"
    mean_mass = sum(O.bodies[i].state.mass for i in ids) / len(ids)
    for pos, axis, free in ((0.0, 0, False), (side, 0, True), (0.0, 1, False), (side, 1, True)):
        w = utils.wall(pos, axis=axis, material=wall_mat)
        if free:
            w.dynamic = True
            w.state.mass = a.wall_mass * mean_mass
            w.state.blockedDOFs = "yzXYZ" if axis == 0 else "xzXYZ"
        O.bodies.append(w)
    m_min = min(O.bodies[i].state.mass for i in ids)
    O.dt = a.dt_factor * math.sqrt(m_min / a.kn)
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
                        [Ip2_FrictMat_FrictMat_FrictPhys(kn=MatchMaker(algo="val", val=a.kn),
                                                         ks=MatchMaker(algo="val", val=a.kt_ratio * a.kn))],
                        [Law2_ScGeom_FrictPhys_CundallStrack()]),
        NewtonIntegrator(damping=a.damping, gravity=(0, 0, 0), label="newton"),
    ]


class Servo:
    """Adds the wall loads each step (called between the contact forces and the integrator)."""

    def __init__(self, pressure, w, lengths0=None, dsig=None, current=True):
        self.p0, self.w, self.l0, self.dsig, self.current = pressure, w, lengths0, dsig, current

    def __call__(self):
        lx, ly = box_lengths(self.w)
        if not self.current:
            lx, ly = self.l0
        d = self.dsig(O.time) if self.dsig else 0.0
        O.forces.addF(self.w["right"].id, (-self.p0 * ly, 0.0, 0.0))
        O.forces.addF(self.w["top"].id, (0.0, -(self.p0 + d) * lx, 0.0))


_servo = None


def servo():
    _servo()


def install_servo(obj):
    global _servo
    from yade import PyRunner
    _servo = obj
    engines = [e for e in O.engines if not isinstance(e, PyRunner)]
    k = next(n for n, e in enumerate(engines) if isinstance(e, NewtonIntegrator))
    O.engines = engines[:k] + [PyRunner(command="servo()", iterPeriod=1)] + engines[k:]


def compact(a, w):
    install_servo(Servo(a.pressure, w))
    while O.iter < a.max_steps:
        O.run(2000, True)
        if O.iter > 20000 and utils.unbalancedForce() < a.settle:
            break
    else:
        raise SystemExit(f"yade_biaxial: not settled after {a.max_steps} steps "
                         f"(unbalancedForce {utils.unbalancedForce():.3g})")
    mu = a.mu
    for mat in O.materials:
        if mat.label == "disks":
            mat.frictionAngle = math.atan(mu)
    wall_ids = {b.id for b in w.values()}
    for i in O.interactions:
        if i.isReal and i.id1 not in wall_ids and i.id2 not in wall_ids:
            i.phys.tangensOfFrictionAngle = mu
            i.phys.shearForce = (0.0, 0.0, 0.0)
    print(f"yade_biaxial: settled after {O.iter} steps, unbalancedForce {utils.unbalancedForce():.3g}")


def wall_contact_force(wall):
    """The contact forces on a wall body, summed (Yade's law puts ``-F`` on ``id1``, ``+F`` on ``id2``)."""
    total = [0.0, 0.0]
    for i in O.interactions.withBody(wall.id):
        if i.isReal:
            f = i.phys.normalForce + i.phys.shearForce
            s = -1.0 if i.id1 == wall.id else 1.0
            total[0] += s * f[0]
            total[1] += s * f[1]
    return total


def contact_stats(eps_force):
    n_closed = n_fric = n_slide = 0
    for i in O.interactions:
        if not i.isReal:
            continue
        fn = i.phys.normalForce.norm()
        if fn <= 0.0:
            continue
        n_closed += 1
        mu = i.phys.tangensOfFrictionAngle
        if mu <= 0.0:
            continue
        n_fric += 1
        if mu * fn - i.phys.shearForce.norm() < eps_force:
            n_slide += 1
    return n_closed, n_fric, n_slide


def mean_normal_force():
    f = [i.phys.normalForce.norm() for i in O.interactions if i.isReal and i.phys.normalForce.norm() > 0]
    return sum(f) / len(f)


def cyclic(a, w):
    for e in O.engines:
        if isinstance(e, NewtonIntegrator):
            e.damping = a.damping  # (a loaded scene keeps its own)
    lx0, ly0 = box_lengths(w)
    t0 = O.time
    amp = a.amplitude * a.pressure
    tcyc = a.tcyc

    def dsig(time):
        return amp * math.sin(2 * math.pi * (time - t0) / tcyc)

    force_scale = mean_normal_force()
    eps_force = a.eps * force_scale
    rows = []
    servo_obj = Servo(a.pressure, w, (lx0, ly0), dsig, current=a.wall_force == "current")
    install_servo(servo_obj)
    n_rows = int(round(a.cycles * a.samples))

    def record():
        lx, ly = box_lengths(w)
        fx = wall_contact_force(w["right"])[0]
        fy = wall_contact_force(w["top"])[1]
        n_closed, n_fric, n_slide = contact_stats(eps_force)
        rows.append({"t": (O.time - t0) / tcyc, "time": O.time, "step": O.iter, "dsig": dsig(O.time),
                     "gamma": (lx - lx0) / lx0 - (ly - ly0) / ly0, "lx": lx, "ly": ly,
                     "sxx": fx / ly, "syy": fy / lx, "ms": n_slide / n_fric if n_fric else 0.0,
                     "n_sliding": n_slide, "n_frictional": n_fric, "n_closed": n_closed,
                     "unbalanced": utils.unbalancedForce()})

    record()
    for k in range(1, n_rows + 1):
        target = t0 + k * tcyc / a.samples
        steps = max(1, int(round((target - O.time) / O.dt)))
        O.run(steps, True)
        record()
    with open(a.csv, "w") as fh:
        fh.write(",".join(COLUMNS) + "\n")
        for r in rows:
            fh.write(",".join(repr(float(r[c])) if c not in ("step", "n_sliding", "n_frictional", "n_closed")
                              else str(int(r[c])) for c in COLUMNS) + "\n")
    meta = {"format": "pwl.yade_biaxial", "columns": list(COLUMNS), "disks": a.disks, "seed": a.seed,
            "pressure": a.pressure, "kn": a.kn, "kt": a.kt_ratio * a.kn, "mu": a.mu, "damping": a.damping,
            "amplitude_over_p0": a.amplitude, "tcyc": tcyc, "cycles": a.cycles, "samples_per_cycle": a.samples,
            "eps": a.eps, "force_scale": force_scale, "wall_force": a.wall_force, "lx0": lx0, "ly0": ly0,
            "dt": O.dt, "wall_mass": w["top"].state.mass, "steps": O.iter}
    with open(os.path.splitext(a.csv)[0] + ".json", "w") as fh:
        json.dump(meta, fh, indent=1)
    print(f"yade_biaxial: wrote {a.csv}: {len(rows)} rows, {a.cycles:g} cycles of Tcyc = {tcyc:g} "
          f"({O.iter} steps, dt = {O.dt:.4g})")


def main(argv):
    a = parse(argv)
    if a.load:
        O.load(a.load)
        if a.pressure is None and "pwl_pressure" in O.tags.keys():
            a.pressure = float(O.tags["pwl_pressure"])
    if a.pressure is None:
        a.pressure = 1e-3
    if not a.load:
        build_sample(a)
    O.tags["pwl_pressure"] = repr(a.pressure)
    w = walls()
    if not a.load:
        compact(a, w)
    if a.save:
        O.save(a.save)
    if a.packing:
        ns = {}
        exec(compile(open(os.path.join(HERE, "yade_to_pwl.py")).read(), "yade_to_pwl.py", "exec"), ns)
        ns["export_pwl"](a.packing, O, pressure=a.pressure)
    if a.csv:
        cyclic(a, w)


main([x for x in sys.argv[1:]])
