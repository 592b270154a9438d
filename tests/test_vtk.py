"""pwl.io.vtk: legacy VTK and CSV export, read back with a tiny parser."""
import argparse
import csv

import numpy as np
import pytest

from pwl.cli.interop import add_export
from pwl.errors import PwlInputError
from pwl.io import save_packing
from pwl.io.vtk import write_contacts_csv, write_packing_vtk
from pwl.system.contacts import WALL_NAMES
from pwl.system.model import build_model

from _packings import prepared


def read_vtk(path):
    """Minimal legacy ASCII POLYDATA reader: points, vertices/lines, point and cell scalars."""
    tokens = []
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# vtk DataFile Version")
    assert lines[2] == "ASCII" and lines[3] == "DATASET POLYDATA"
    for line in lines[4:]:
        tokens += line.split()
    out = {"point_data": {}, "cell_data": {}}
    k, where = 0, None
    while k < len(tokens):
        t = tokens[k]
        if t == "POINTS":
            n = int(tokens[k + 1])
            vals = np.array(tokens[k + 3:k + 3 + 3 * n], float)
            assert vals.size == 3 * n
            out["points"] = vals.reshape(n, 3)
            k += 3 + 3 * n
        elif t in ("VERTICES", "LINES"):
            n, size = int(tokens[k + 1]), int(tokens[k + 2])
            raw = [int(v) for v in tokens[k + 3:k + 3 + size]]
            cells, m = [], 0
            while m < size:
                cells.append(raw[m + 1:m + 1 + raw[m]])
                m += 1 + raw[m]
            assert len(cells) == n
            out[t.lower()] = cells
            k += 3 + size
        elif t in ("POINT_DATA", "CELL_DATA"):
            where = (t.lower(), int(tokens[k + 1]))
            k += 2
        elif t == "SCALARS":
            name, kind = tokens[k + 1], tokens[k + 2]
            assert tokens[k + 4:k + 6] == ["LOOKUP_TABLE", "default"]
            n = where[1]
            vals = tokens[k + 6:k + 6 + n]
            out[where[0]][name] = np.array(vals, float if kind == "double" else int)
            k += 6 + n
        else:
            raise AssertionError(f"unexpected token {t!r}")
    return out


def _check(packing, disks, contacts, pos, box, fn, ft, status):
    n, m = packing.n_disks, packing.n_contacts
    assert disks["points"].shape == (n, 3)
    assert np.array_equal(disks["points"][:, :2], pos) and np.all(disks["points"][:, 2] == 0)
    assert disks["vertices"] == [[k] for k in range(n)]
    assert np.array_equal(disks["point_data"]["radius"], packing.radii)
    assert np.array_equal(disks["point_data"]["rattler"], packing.rattler.astype(int))
    lines = contacts["lines"]
    pts = contacts["points"][:, :2]
    assert len(lines) == m and np.array_equal(pts[:n], pos)
    for a, (p0, p1) in enumerate(lines):
        i, j = packing.contacts_i[a], packing.contacts_j[a]
        assert p0 == i
        if j >= 0:
            assert p1 == j
        else:
            foot = {-1: (box[0], pos[i, 1]), -2: (box[1], pos[i, 1]),
                    -3: (pos[i, 0], box[2]), -4: (pos[i, 0], box[3])}[int(j)]
            assert tuple(pts[p1]) == foot
    cd = contacts["cell_data"]
    assert np.array_equal(cd["Fn"], fn) and np.array_equal(cd["Ft"], ft)
    assert np.array_equal(cd["status"], status)
    assert np.array_equal(cd["contact"], np.arange(m))


def test_packing_vtk(packing30, tmp_path):
    d, c = write_packing_vtk(packing30, tmp_path / "p.vtk")
    assert d.name == "p-disks.vtk" and c.name == "p-contacts.vtk"
    p = packing30
    b = p.box
    closed = p.dn < 0
    _check(p, read_vtk(d), read_vtk(c), p.positions, [b.x_left, b.x_right, b.y_bottom, b.y_top],
           np.where(closed, -p.material.kn * p.dn, 0.0), np.zeros(p.n_contacts), closed.astype(int))
    assert np.array_equal(read_vtk(c)["cell_data"]["Dn"], p.dn)


@pytest.fixture(scope="module")
def run_result(packing30, tmp_path_factory):
    from pwl.path.runner import run
    from pwl.system.protocol import sine
    outdir = tmp_path_factory.mktemp("vtkrun") / "run"
    return run(packing30, sine(0.3 * packing30.pressure, cycles=0.25), outdir=outdir), outdir


def test_state_vtk_and_csv(packing30, run_result, tmp_path):
    res, _ = run_result
    s = res.state
    model = build_model(packing30)
    dn = model.dn0 + model.cnT @ s.u
    closed = s.status != 0
    fn = np.where(closed, -model.kn * dn, 0.0)
    ft = np.where(closed, -model.kt * s.dt, 0.0)
    assert np.any(ft != 0)
    live = model.dofs.disk_dof >= 0
    pos = packing30.positions.copy()
    pos[live, 0] += s.u[model.dofs.disk_dof[live]]
    pos[live, 1] += s.u[model.dofs.disk_dof[live] + 1]
    b = packing30.box
    box = [b.x_left, b.x_right + s.u[model.dofs.right], b.y_bottom, b.y_top + s.u[model.dofs.top]]
    d, c = write_packing_vtk(packing30, tmp_path / "s", state=s)
    _check(packing30, read_vtk(d), read_vtk(c), pos, box, fn, ft, s.status.astype(int))
    path = write_contacts_csv(packing30, tmp_path / "s.csv", state={"u": s.u, "dt": s.dt,
                                                                   "status": s.status})
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["contact", "i", "j", "status", "fn", "ft", "dn", "dt"]
    assert len(rows) == packing30.n_contacts
    for a, r in enumerate(rows):
        j = int(packing30.contacts_j[a])
        assert int(r["i"]) == packing30.contacts_i[a]
        assert r["j"] == (WALL_NAMES[j] if j < 0 else str(j))
        assert int(r["status"]) == s.status[a]
        assert float(r["fn"]) == fn[a] and float(r["ft"]) == ft[a]
        assert float(r["dn"]) == dn[a] and float(r["dt"]) == s.dt[a]


def test_export_cli(packing30, run_result, tmp_path, capsys):
    res, rundir = run_result
    parser = argparse.ArgumentParser()
    add_export(parser.add_subparsers())
    args = parser.parse_args(["export", str(rundir), "-o", str(tmp_path / "out")])
    assert args.func(args) == 0
    names = sorted(f.name for f in (tmp_path / "out").iterdir())
    assert names == ["final-contacts.csv", "final-contacts.vtk", "final-disks.vtk"]
    cd = read_vtk(tmp_path / "out" / "final-contacts.vtk")["cell_data"]
    assert np.array_equal(cd["status"], res.state.status.astype(int))
    src = tmp_path / "p.json"
    save_packing(packing30, src)
    args = parser.parse_args(["export", str(src), "-o", str(tmp_path / "out2"), "--name", "x"])
    assert args.func(args) == 0
    assert (tmp_path / "out2" / "x-disks.vtk").exists()
    args = parser.parse_args(["export", str(tmp_path), "-o", str(tmp_path / "out3")])
    with pytest.raises(PwlInputError, match="not a pwl run"):
        args.func(args)
    with pytest.raises(PwlInputError, match="shapes"):
        write_packing_vtk(packing30, tmp_path / "bad", state={"u": np.zeros(3), "dt": np.zeros(1),
                                                              "status": np.zeros(1)})


def test_export_of_any_event_is_the_state_of_that_event(tmp_path):
    """pwl export --event N replays the run: its statuses are those logged at event N."""
    import csv as _csv

    from pwl.cli.main import main
    from pwl.path.runner import run, state_at_event
    from pwl.system.protocol import sine

    p = prepared(30, seed=3)
    states = []
    result = run(p, sine(0.2 * p.pressure, 1), outdir=tmp_path / "run", progress=states.append)
    row = next(r for r in result.events if r["kind"] == "stick_to_slip")
    n = row["event"]
    st = state_at_event(tmp_path / "run", n)
    assert np.array_equal(st.u, states[n].u) and np.array_equal(st.status, states[n].status)
    assert main(["export", str(tmp_path / "run"), "-o", str(tmp_path / "ex"), "--event", str(n)]) == 0
    with open(tmp_path / "ex" / f"event{n}-contacts.csv", newline="") as fh:
        rows = list(_csv.DictReader(fh))
    assert rows[row["contact"]]["status"] == "2"  # 0 open, 1 stick, 2 slip (docs/interop.md)
