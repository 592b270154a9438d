"""The Yade export script: compiled everywhere, run only where Yade is installed."""
import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "pwl" / "io" / "scripts" / "yade_to_pwl.py"


def test_script_is_valid_python_and_documents_the_conventions():
    source = SCRIPT.read_text()
    compile(source, str(SCRIPT), "exec")
    for phrase in ("dn = -penetrationDepth", "dt = 0", "pwl equilibrate"):
        assert phrase in source


def test_contacts_helper_lists_pairs_and_walls_below_the_cutoff():
    namespace = {}
    exec(compile(SCRIPT.read_text(), str(SCRIPT), "exec"), namespace)
    disks = [{"x": 1.0, "y": 1.0, "r": 1.0}, {"x": 2.9, "y": 1.0, "r": 1.0}]
    box = {"x_left": 0.0, "x_right": 4.0, "y_bottom": 0.0, "y_top": 5.0}
    got = {(c["i"], c["j"]): c["dn"] for c in namespace["_contacts"](disks, box, 0.05)}
    assert got[(0, 1)] == pytest.approx(-0.1)          # overlap 0.1: dn < 0
    assert got[(0, "left")] == 0.0 and got[(0, "bottom")] == 0.0
    assert (1, "right") not in got                       # gap 0.1 > cutoff 0.05
    assert (0, "top") not in got                         # gap 3 > cutoff


@pytest.mark.yade
@pytest.mark.skipif(shutil.which("yade") is None, reason="Yade is not installed (apt-get install yade)")
def test_runs_inside_yade(tmp_path):  # pragma: no cover - needs Yade
    # two fixed spheres overlapping by 0.05, sphere 0 on the left and bottom walls and
    # sphere 1 on the bottom and right walls, each by 0.01; nothing touches the top wall
    scene = tmp_path / "scene.py"
    out = tmp_path / "packing.json"
    scene.write_text(
        "from yade import *\n"
        "O.bodies.append([utils.wall(0.01, axis=0), utils.wall(3.94, axis=0),"
        " utils.wall(0.01, axis=1), utils.wall(4, axis=1)])\n"
        "O.bodies.append([utils.sphere((1, 1, 0), 1.0, fixed=True), utils.sphere((2.95, 1, 0), 1.0, fixed=True)])\n"
        "O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),"
        " InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()],"
        " [Law2_ScGeom_FrictPhys_CundallStrack()]), NewtonIntegrator()]\n"
        "O.step()\n"
        f"exec(open({str(SCRIPT)!r}).read())\n"
        f"export_pwl({str(out)!r})\n")
    subprocess.run(["yade", "-n", "-x", str(scene)], check=True, timeout=120)
    import json

    import pwl
    packing = pwl.load_packing(out)
    assert packing.n_disks == 2
    doc = json.loads(out.read_text())
    closed = {(c["i"], c["j"]): c["dn"] for c in doc["contacts"] if c["dn"] < 0}
    assert closed == pytest.approx({(0, 1): -0.05, (0, "left"): -0.01, (0, "bottom"): -0.01,
                                    (1, "bottom"): -0.01, (1, "right"): -0.01})
    assert doc["meta"]["yade_closed"] == 5
    assert doc["meta"]["yade_closed_not_overlapping"] == doc["meta"]["overlapping_not_yade_closed"] == 0
    # P0: half the right wall's contact force per unit height (the top wall carries none)
    assert doc["pressure"] == pytest.approx(0.5 * doc["material"]["kn"] * 0.01 / (4 - 0.01), rel=1e-6)
