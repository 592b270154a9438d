"""The DEM round trip in a real Yade: sample, export, equilibrate, run, compare.

Marked ``yade`` (run with ``-m yade``; deselected by default) and skipped
where the ``yade`` executable is absent.  One 60-disk sample is made and
loaded for one cycle (Tcyc = 1e4) by ``pwl/io/scripts/yade_biaxial.py``; the
checks use Yade's own numbers (its interactions' penetration depths, its
wall forces) against what pwl reads and computes.
"""
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import pwl
from pwl.cli.main import main

pytestmark = [pytest.mark.yade,
              pytest.mark.skipif(shutil.which("yade") is None, reason="Yade is not installed (apt-get install yade)")]

SCRIPTS = Path(__file__).resolve().parents[1] / "pwl" / "io" / "scripts"
N, TCYC, AMP = 60, 1e4, 0.2

DUMP = """
import json, sys
from yade import O, Sphere, Wall
O.load(sys.argv[1])
O.engines = [e for e in O.engines if type(e).__name__ != "PyRunner"]  # the script's servo is not here
O.dt = 1e-12  # one step recomputes the contact geometry (a saved scene keeps no penetration depth)
O.step()
spheres = [b.id for b in O.bodies if isinstance(b.shape, Sphere)]
index = {b: k for k, b in enumerate(spheres)}
walls = {}
for b in O.bodies:
    if isinstance(b.shape, Wall):
        walls.setdefault(b.shape.axis, []).append(b)
names = {}
for axis, (lo, hi) in ((0, ("left", "right")), (1, ("bottom", "top"))):
    ws = sorted(walls[axis], key=lambda b: b.state.pos[axis])
    names[ws[0].id], names[ws[1].id] = lo, hi
out = []
for i in O.interactions:
    if i.isReal:
        a, b = i.id1, i.id2
        if a in names:
            a, b = b, a
        j = names[b] if b in names else index[b]
        ii = index[a]
        if not isinstance(j, str) and j < ii:
            ii, j = j, ii
        out.append([ii, j, i.geom.penetrationDepth])
json.dump(out, open(sys.argv[2], "w"))
"""


def _yade(*args, timeout=600):
    done = subprocess.run(["yade", "-n", "-x", *map(str, args)], timeout=timeout, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


@pytest.fixture(scope="module")
def trip(tmp_path_factory):
    d = tmp_path_factory.mktemp("yade")
    _yade(SCRIPTS / "yade_biaxial.py", "--disks", N, "--seed", 2, "--tcyc", TCYC, "--cycles", 1, "--samples", 100,
          "--amplitude", AMP, "--packing", d / "packing.json", "--csv", d / "dem.csv", "--save", d / "scene.yade.gz")
    (d / "dump.py").write_text(DUMP)
    _yade(d / "dump.py", d / "scene.yade.gz", d / "yade-contacts.json")
    assert main(["equilibrate", str(d / "packing.json"), "-o", str(d / "eq.json")]) == 0
    assert main(["run", str(d / "eq.json"), "--amplitude", str(AMP), "--cycles", "1", "-o", str(d / "run"),
                 "-q"]) == 0
    assert main(["compare", str(d / "run"), str(d / "dem.csv")]) == 0
    return d


def test_export_lists_every_yade_contact_with_its_overlap(trip):
    packing = pwl.load_packing(trip / "packing.json")
    assert packing.n_disks == N
    yade = {(i, j): pen for i, j, pen in json.loads((trip / "yade-contacts.json").read_text())}
    doc = json.loads((trip / "packing.json").read_text())
    ours = {(c["i"], c["j"]): c["dn"] for c in doc["contacts"]}
    closed = {k: v for k, v in ours.items() if v < 0}
    assert set(closed) == {k for k, pen in yade.items() if pen > 0}
    for k, pen in yade.items():
        if pen > 0:
            assert ours[k] == pytest.approx(-pen, rel=1e-8, abs=1e-15)
    # open pairs within 0.1 mean radii are listed too, and nothing farther
    assert len(ours) > len(closed)
    assert max(v for v in ours.values()) < 0.1 * float(np.mean(packing.radii))
    m = doc["material"]
    assert (m["kn"], m["kt"], m["mu"], m["mu_wall"]) == pytest.approx((1.0, 0.5, 0.5, 0.0))
    assert doc["pressure"] == pytest.approx(1e-3)


def test_the_dem_walls_carry_eq_1(trip):
    rows = np.genfromtxt(trip / "dem.csv", delimiter=",", names=True)
    meta = json.loads((trip / "dem.json").read_text())
    p0 = meta["pressure"]
    assert rows["t"][-1] == pytest.approx(1.0, abs=1e-3)
    assert np.allclose(rows["dsig"], AMP * p0 * np.sin(2 * np.pi * rows["t"]), atol=1e-12)
    gamma = (rows["lx"] - meta["lx0"]) / meta["lx0"] - (rows["ly"] - meta["ly0"]) / meta["ly0"]
    assert np.allclose(rows["gamma"], gamma, rtol=0, atol=1e-15)
    # quasi-static: the wall contacts balance the applied stresses to a few % of the amplitude
    assert np.abs(rows["sxx"] - p0).max() < 0.05 * AMP * p0
    assert np.abs(rows["syy"] - p0 - rows["dsig"]).max() < 0.05 * AMP * p0
    assert rows["ms"].max() > 0


def test_pwl_follows_the_dem_within_a_few_percent(trip):
    res = json.loads((trip / "run" / "compare" / "compare.json").read_text())
    assert res["samples"]["compared"] == 101
    err = res["error"]
    assert err["max_abs"] < 0.03         # of the peak-to-peak gamma
    assert abs(err["in_phase"]) < 0.02
    assert abs(err["lag"]) < 0.01
    assert len(res["reversals"]) == 2
    for r in res["reversals"]:
        assert abs(r["k_rel_diff"]) < 0.15
        assert abs(r["ms_dem_before"] - r["ms_exact_before"]) < 0.05
    (cycle,) = res["cycles"]
    assert abs(cycle["area_rel_diff"]) < 0.3
    assert (trip / "run" / "compare" / "compare.png").stat().st_size > 1000
