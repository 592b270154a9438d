"""The Python API as a notebook uses it: the README's example, pwl.run/resume/load_run, the figures.

Every test here runs with a non-Agg matplotlib backend selected beforehand
(the ``svg`` backend, as a notebook would have its inline one), and checks
that it is still selected afterwards: nothing in pwl may switch a user's
backend, at import or when drawing.
"""
from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

import pwl
from pwl.errors import PwlInputError

from _packings import path_of

README = Path(__file__).resolve().parent.parent / "README.md"
BACKEND = "svg"


@pytest.fixture(autouse=True)
def notebook_backend():
    before = matplotlib.get_backend()
    matplotlib.use(BACKEND)
    yield
    after = matplotlib.get_backend()
    matplotlib.use(before)
    assert after == BACKEND, f"pwl switched the matplotlib backend from {BACKEND!r} to {after!r}"


@pytest.fixture(scope="module")
def packing():
    return pwl.load_packing(path_of(40, 2))


@pytest.fixture(scope="module")
def memory_run(packing):
    return pwl.run(packing, amplitude=0.2, cycles=2)


def readme_python_example() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("## From Python", 1)[1]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "README.md has no ```python block under 'From Python'"
    return blocks[0]


def test_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    """The README's example, as a user pastes it into a notebook cell, prints its table and draws.

    ``pwl.prepare`` gives the stored packing of the same size and seed (the
    tests load their packings, tests/_packings.py), so the example costs its
    run only."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(pwl, "prepare", lambda n_disks, seed=1, **kwargs: pwl.load_packing(path_of(n_disks, seed)))
    namespace: dict = {}
    exec(compile(readme_python_example(), "README.md", "exec"), namespace)
    out = capsys.readouterr().out
    assert "dsig/P0" in out and len(out.splitlines()) >= 4  # the header, the counts and a row per turning point
    figures = [v for v in namespace.values() if isinstance(v, Figure)]
    assert figures, "the README example ends without a figure"
    assert (tmp_path / "run100" / "events.csv").is_file()


def test_import_selects_no_backend():
    import pwl.analysis.plots  # noqa: F401
    import pwl.analysis.report  # noqa: F401
    assert matplotlib.get_backend() == BACKEND


def test_memory_and_directory_runs_agree(packing, memory_run, tmp_path):
    """A run kept in memory and the same run written to a directory give equal tables."""
    on_disk = pwl.run(packing, pwl.sine(0.2, 2), outdir=tmp_path / "run")
    assert memory_run.rundir is None and on_disk.rundir == tmp_path / "run"
    for name in ("events", "pieces", "cycles"):
        a, b = getattr(memory_run, name), getattr(on_disk, name)
        assert isinstance(a, pwl.Table) and a.dtype == b.dtype and len(a) == len(b) > 0, name
        for col in a.columns:
            if a.dtype[col].kind == "f":
                np.testing.assert_array_equal(a[col], b[col], err_msg=f"{name}.{col}")
            else:
                assert list(a[col]) == list(b[col]), f"{name}.{col}"
    assert memory_run.summary["counts"] == on_disk.summary["counts"]
    loaded = pwl.load_run(tmp_path / "run")
    assert loaded.summary == on_disk.summary and loaded.packing.n_disks == packing.n_disks
    assert len(pwl.resume(tmp_path / "run").events) == len(on_disk.events)  # a finished run is returned as it is


def test_tables_have_one_type_per_column(memory_run):
    ev = memory_run.events
    assert ev.dtype["j"].kind == "U" and ev.dtype["kind"].kind == "U"  # text columns are str, never mixed
    assert ev.dtype["dsig"] == np.float64 and ev.dtype["contact"] == np.float64
    assert set(ev["kind"]) >= {"reversal", "stick_to_slip"}
    assert type(ev["dsig"]) is np.ndarray and isinstance(ev[:3], pwl.Table)  # a column is a plain array
    assert (ev["contact"][ev["kind"] == "reversal"] == -1).all()  # formats.md: no contact on a reversal row


def test_units_are_multiples_of_p0(packing, memory_run):
    """pwl.sine and amplitude= take dsig_max / P0, as pwl run --amplitude does."""
    assert memory_run.protocol.points[1] == pytest.approx(0.2 * packing.pressure)
    assert np.nanmax(memory_run.pieces["dsig1"]) == pytest.approx(0.2 * packing.pressure)
    proto = pwl.points([0, 0.1, -0.1, 0])
    assert proto.relative and proto.absolute(packing.pressure).points[1] == pytest.approx(0.1 * packing.pressure)


def test_to_pandas(memory_run):
    pd = pytest.importorskip("pandas", reason="pandas is the optional extra pwl[pandas]")
    frame = memory_run.pieces.to_pandas()
    assert isinstance(frame, pd.DataFrame) and list(frame.columns) == list(memory_run.pieces.columns)
    assert len(frame) == len(memory_run.pieces)


def test_state_at_event_is_the_logged_state(memory_run):
    """state_at(n) replays the run: the statuses after event n are those its rows logged."""
    ev = memory_run.events
    rows = ev[(ev["kind"] == "stick_to_slip")]
    n = int(rows["event"][0])
    state = memory_run.state_at(n)
    assert state.n_events == n + 1
    assert state.dsig == pytest.approx(float(rows["dsig"][0]), rel=1e-12)
    assert state.status[int(rows["contact"][0])] == 2  # sliding
    with pytest.raises(PwlInputError, match="^event: "):
        memory_run.state_at(10 ** 6)


def test_figures_return_a_figure_and_accept_ax(memory_run, tmp_path):
    from pwl.analysis import plots
    for func in (plots.figure_loop, plots.figure_ms, plots.figure_packing):
        fig = func(memory_run)
        assert isinstance(fig, Figure) and fig.axes
        mine = Figure()
        ax = mine.subplots()
        assert func(memory_run, ax=ax) is mine and ax.has_data()
    for func in (plots.figure_slip_events, plots.figure_stiffness):
        mine = Figure()
        axes = mine.subplots(1, 2)
        assert func(memory_run, ax=axes) is mine
        with pytest.raises(TypeError, match="2 Axes"):
            func(memory_run, ax=axes[0])
    fig = plots.figure_loop(memory_run, tmp_path / "loop")
    assert isinstance(fig, Figure)
    assert (tmp_path / "loop.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "loop.svg").is_file()


def test_errors_speak_of_arguments(packing, tmp_path):
    cases = [dict(amplitude=-0.2), dict(amplitude=0.2, cycles=0.3), dict(points=[0.1, 0.2]),
             dict(cycles=2), dict(), dict(amplitude=0.2, points=[0, 0.1]), dict(amplitude=0.2, control="shear")]
    fields = ["amplitude", "cycles", "protocol", "cycles", "protocol", "points", "control"]
    for kwargs, field in zip(cases, fields):
        with pytest.raises(PwlInputError) as info:
            pwl.run(packing, **kwargs)
        assert info.value.field == field, kwargs
        assert "--" not in str(info.value), str(info.value)
    pwl.run(packing, points=[0, 0.05], outdir=tmp_path / "run")
    with pytest.raises(PwlInputError, match=r"pwl\.resume\(outdir\)") as info:  # the notebook cell run twice
        pwl.run(packing, points=[0, 0.05], outdir=tmp_path / "run")
    assert info.value.field == "outdir" and "--" not in str(info.value)
