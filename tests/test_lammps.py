"""pwl.io.lammps: LAMMPS data file and dump readers on files written by the tests."""
import argparse

import numpy as np
import pytest

from pwl.cli.interop import add_import
from pwl.errors import PwlInputError
from pwl.io import load_packing
from pwl.io.lammps import read_lammps_data, read_lammps_dump, write_lammps_data
from pwl.system.contacts import find_rattlers
from pwl.system.geometry import contact_geometry

MAT = dict(kn=1.0, kt=0.5, mu=0.5, mu_wall=0.0, pressure=1e-3)


def test_data_round_trip(packing30, tmp_path):
    path = tmp_path / "in.data"
    write_lammps_data(packing30, path)
    p = read_lammps_data(path, **MAT)
    assert np.array_equal(p.positions, packing30.positions)
    assert np.array_equal(p.radii, packing30.radii)
    assert p.box == packing30.box
    # same potential contacts as pwl prepare (same cutoff), dn from geometry, dt = 0
    assert np.array_equal(p.contacts_i, packing30.contacts_i)
    assert np.array_equal(p.contacts_j, packing30.contacts_j)
    assert np.array_equal(p.dn, packing30.dn)
    assert np.all(p.dt == 0)
    assert np.array_equal(p.rattler, packing30.rattler)
    assert p.meta["lammps_ids"] == list(range(1, packing30.n_disks + 1))


def _dump_text(p, cols=("id", "type", "x", "y", "radius"), order=None, step=100):
    order = np.arange(p.n_disks) if order is None else order
    b = p.box
    out = ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(p.n_disks),
           "ITEM: BOX BOUNDS ff ff pp", f"{float(b.x_left)!r} {float(b.x_right)!r}",
           f"{float(b.y_bottom)!r} {float(b.y_top)!r}",
           "-0.5 0.5", "ITEM: ATOMS " + " ".join(cols)]
    for k in order:
        val = {"id": str(k + 1), "type": "1", "x": repr(float(p.positions[k, 0])),
               "y": repr(float(p.positions[k, 1])), "radius": repr(float(p.radii[k])),
               "diameter": repr(2 * float(p.radii[k])), "z": "0.0", "vx": "0.0"}
        out.append(" ".join(val[c] for c in cols))
    return "\n".join(out) + "\n"


def test_dump_last_snapshot_any_order(packing30, tmp_path):
    rng = np.random.default_rng(0)
    shuffled = rng.permutation(packing30.n_disks)
    first = _dump_text(packing30, step=0).replace("ITEM: ATOMS", "ITEM: ATOMS")
    # an earlier snapshot with garbage radii, then the real one, columns reordered
    bad = first.replace(repr(float(packing30.radii[0])), "0.123", 1)
    path = tmp_path / "out.dump"
    path.write_text(bad + _dump_text(packing30, cols=("radius", "vx", "y", "id", "x", "type"),
                                     order=shuffled, step=1000))
    p = read_lammps_dump(path, **MAT)
    assert np.array_equal(p.positions, packing30.positions)
    assert np.array_equal(p.radii, packing30.radii)
    assert np.array_equal(p.contacts_i, packing30.contacts_i)
    _, dn = contact_geometry(p.positions, p.radii, p.box, p.contacts_i, p.contacts_j)
    assert np.array_equal(p.dn, dn)
    assert np.array_equal(p.rattler, find_rattlers(p.n_disks, p.contacts_i, p.contacts_j, dn < 0))


def test_dump_diameter_column(packing30, tmp_path):
    path = tmp_path / "d.dump"
    path.write_text(_dump_text(packing30, cols=("id", "x", "y", "diameter")))
    p = read_lammps_dump(path, **MAT)
    assert np.array_equal(p.radii, packing30.radii)


def _data_lines(p, tmp_path):
    path = tmp_path / "x.data"
    write_lammps_data(p, path)
    return path, path.read_text().splitlines()


@pytest.mark.parametrize("edit, line, match", [
    (lambda L: L.__setitem__(12, L[12].replace(" 1.0 ", " abc ", 1)), 13, "density"),
    (lambda L: L.__setitem__(12, " ".join(L[12].split()[:5])), 13, "7 columns"),
    (lambda L: L.__setitem__(9, "Atoms # atomic"), 10, "sphere"),
    (lambda L: L.__setitem__(12, L[12].replace(L[12].split()[4], "1e9")), 13, "outside the box"),
    (lambda L: L.__setitem__(12, L[12].replace(L[12].split()[2], "-1.0", 1)), 13, "radius"),
    (lambda L: L.__setitem__(5, "zero 3.0 xlo xhi"), 6, "xlo"),
])
def test_malformed_data_names_the_line(packing30, tmp_path, edit, line, match):
    path, lines = _data_lines(packing30, tmp_path)
    assert lines[9].startswith("Atoms") and lines[5].endswith("xlo xhi")
    edit(lines)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(PwlInputError, match=match) as exc:
        read_lammps_data(path, **MAT)
    assert exc.value.field == f"{path}:{line}"


def test_malformed_data_counts(packing30, tmp_path):
    path, lines = _data_lines(packing30, tmp_path)
    path.write_text("\n".join(lines[:-3]) + "\n")
    with pytest.raises(PwlInputError, match="header says 30 atoms"):
        read_lammps_data(path, **MAT)
    path.write_text("\n".join(l for l in lines if "atoms" not in l) + "\n")
    with pytest.raises(PwlInputError, match="N atoms"):
        read_lammps_data(path, **MAT)


def test_malformed_dump(packing30, tmp_path):
    path = tmp_path / "bad.dump"
    text = _dump_text(packing30).splitlines()
    text[11] = text[11].replace(text[11].split()[2], "nan?")
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(PwlInputError, match="x: expected a number") as exc:
        read_lammps_dump(path, **MAT)
    assert exc.value.field == f"{path}:12"
    path.write_text("\n".join(_dump_text(packing30).splitlines()[:-2]) + "\n")
    with pytest.raises(PwlInputError, match="truncated"):
        read_lammps_dump(path, **MAT)
    path.write_text(_dump_text(packing30, cols=("id", "x", "y")))
    with pytest.raises(PwlInputError, match="radius"):
        read_lammps_dump(path, **MAT)
    path.write_text("hello\n")
    with pytest.raises(PwlInputError, match="TIMESTEP"):
        read_lammps_dump(path, **MAT)


def test_bad_material(packing30, tmp_path):
    path, _ = _data_lines(packing30, tmp_path)
    with pytest.raises(PwlInputError, match="pressure"):
        read_lammps_data(path, **{**MAT, "pressure": 0.0})


def test_import_cli_then_equilibrate(packing30, tmp_path, capsys):
    from pwl.build.equilibrate import equilibrate
    src = tmp_path / "in.dump"
    src.write_text(_dump_text(packing30))
    parser = argparse.ArgumentParser()
    add_import(parser.add_subparsers())
    out = tmp_path / "p.json"
    args = parser.parse_args(["import", str(src), "-o", str(out), "--kn", "1", "--kt", "0.5",
                              "--mu", "0.5", "--pressure", "1e-3"])
    assert args.func(args) == 0
    assert "read LAMMPS dump" in capsys.readouterr().out
    p = load_packing(out)
    assert np.array_equal(p.positions, packing30.positions)
    q, info = equilibrate(p)
    assert info["residual_after"] <= 1e-10 and info["max_displacement"] < 1e-6


def test_dem_state_imported_equilibrated_runs_and_verifies(packing30, tmp_path):
    """Issue 8's path: a DEM-like state (positions off equilibrium by 1e-6) from a
    LAMMPS data file -> equilibrate -> pwl run -> pwl verify."""
    from dataclasses import replace

    from pwl.analysis.verify import verify_run
    from pwl.build.equilibrate import equilibrate
    from pwl.path.runner import run
    from pwl.system.protocol import sine

    rng = np.random.default_rng(4)
    jitter = 1 + 1e-6 * rng.standard_normal(packing30.positions.shape)
    noisy = replace(packing30, positions=packing30.positions * jitter)
    path = tmp_path / "dem.data"
    write_lammps_data(noisy, path)
    m = packing30.material
    imported = read_lammps_data(path, kn=m.kn, kt=m.kt, mu=m.mu, mu_wall=m.mu_wall,
                                pressure=packing30.pressure)
    with pytest.raises(PwlInputError, match="pwl equilibrate"):
        run(imported, sine(0.2 * imported.pressure, 1))
    fixed, info = equilibrate(imported)
    out = tmp_path / "run"
    result = run(fixed, sine(0.2 * fixed.pressure, 1), outdir=out)
    assert result.summary["finished"] and not result.summary["failure"]
    report = verify_run(out)
    assert report.ok, report.first_failure
