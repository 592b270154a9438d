"""Small-sample studies: a grid of runs distributed with dask.distributed (``pwl sweep``).

Contract
--------
* :func:`sweep(grid, outdir, *, scheduler=None, n_workers=2, progress=True)`
  runs one packing per point of the cartesian product of ``grid`` (a dict of
  lists over :data:`PARAMS`: ``seed``, ``n_disks``, ``mu``, ``kt_ratio``,
  ``amplitude`` (dsig_max / P0), ``cycles``; a missing key takes
  :data:`DEFAULTS`) and returns the path of ``OUTDIR/table.csv``.
* Each point runs in ``OUTDIR/runs/<key>/`` (:func:`run_key`, deterministic
  from the parameters) by :func:`run_point`: prepare the packing
  (``pwl.prepare(n_disks, seed, mu=mu, kt=kt_ratio * kn)``, once per
  ``(seed, n_disks, mu, kt_ratio)``: kept in ``OUTDIR/runs/packings/`` for
  the points that share it), run
  ``sine(amplitude * P0, cycles)`` into ``runs/<key>/run/``, measure it
  (:func:`pwl.analysis.report.measure`) and return one flat row (:func:`flatten`):
  the parameters, ``key``, ``status`` ``"ok"``, ``error`` ``""``,
  ``seconds``, ``outcome`` (``"completed"``, ``"sample failed"`` or
  ``"solver stopped"``, as ``pwl run``'s exit code 0 / 3 / 4 tells it) and
  the scalar measures.  Any exception of a run gives a row
  with ``status`` ``"error"`` and ``error`` ``"Type: message"``; it does not
  stop the other runs.  The row is written to ``runs/<key>/row.json`` at the
  end of the run (success or failure).
* Rerunning a sweep over the same ``outdir`` skips every point whose run dir
  holds a ``row.json`` (its row is read back into the table, column
  ``reused`` = True); a point without one (interrupted, or its worker died)
  is run again from scratch.  Delete ``runs/<key>/`` to redo a point.
* Runs are dask futures: by default on a ``LocalCluster(n_workers,
  threads_per_worker=1, processes=True)`` started and closed here;
  ``scheduler=ADDRESS`` connects a ``Client(ADDRESS)`` to an existing cluster
  (its workers must import the same ``pwl`` and see ``outdir``).  Rows are
  written to ``table.csv`` as the futures complete (``as_completed``; the
  file is rewritten atomically after each one, rows in grid order, columns
  the union over rows); floats are written with ``repr`` (round-trip exact),
  ``None`` as an empty cell.  A worker that dies gives an ``error`` row in
  the table but no ``row.json`` (so a rerun retries it).
* ``progress`` prints ``sweep: DONE/TOTAL done (E errors)`` lines on stderr
  (:class:`pwl.progress.Progress`).
* ``until_settled=HOLD`` runs each point with ``run(until_settled=HOLD)``:
  ``cycles`` is then the most cycles a run may take, and the run stops once
  its verdict (:mod:`pwl.path.limit`) has held for ``HOLD`` cycles; such a
  point's directory is ``<key>_until<HOLD>``.
* Every row has the verdict of its run's cycles (summary.json's ``limit``):
  ``verdict``, ``limit_cycle`` (the first cycle of the limit, empty if not
  settled), ``limit_events_from``, ``cycles_run`` (complete cycles),
  ``stopped``, ``limit_dissipated`` (slip plus released energy of the last
  cycle, F·L: the dissipation per cycle at the limit), ``ratchet_dgamma``,
  ``ratchet_dwall``, ``ratchet_du_rot`` and ``ratchet_rot_disks`` (the
  increment per cycle, for a ratcheting run).
* :func:`plot_columns(table_csv, x, y, path)` scatter plot of two numeric
  columns of the table (rows with status ok), one colour per ``mu``;
  :func:`shakedown_map` draws the verdicts over amplitude against ``mu``
  (one marker per run, the seeds of a cell side by side), and
  :func:`plot_shakedown_map` writes it.
* Without dask installed :func:`sweep` raises :class:`PwlInputError`
  ("pip install pwl[sweep]").
"""
from __future__ import annotations

import csv
import itertools
import json
import math
import os
import shutil
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING

from pwl.errors import PwlInputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["sweep", "run_point", "run_key", "grid_points", "flatten", "read_table", "plot_columns",
           "shakedown_map", "plot_shakedown_map", "PARAMS", "DEFAULTS"]

PARAMS = ("seed", "n_disks", "mu", "kt_ratio", "amplitude", "cycles")
DEFAULTS = {"seed": 1, "n_disks": 100, "mu": 0.5, "kt_ratio": 0.5, "amplitude": 0.2, "cycles": 1.0}
_INT_PARAMS = ("seed", "n_disks")
_BASE_COLUMNS = PARAMS + ("key", "status", "error", "seconds", "reused")
#: ``outcome`` of a row by the run's ``failure_kind`` (summary.json).
OUTCOMES = {"": "completed", "sample": "sample failed", "solver": "solver stopped"}


# ---------------------------------------------------------------- grid

def grid_points(grid: dict) -> list[dict]:
    """Cartesian product of ``grid`` (dict of lists) in :data:`PARAMS` order, defaults filled in."""
    unknown = sorted(set(grid) - set(PARAMS))
    if unknown:
        raise PwlInputError("grid", f"unknown parameter(s) {', '.join(unknown)}",
                            f"use {', '.join(PARAMS)}")
    lists = []
    for name in PARAMS:
        values = grid.get(name, [DEFAULTS[name]])
        if not isinstance(values, (list, tuple)):
            values = [values]
        if len(values) == 0:
            raise PwlInputError(f"grid.{name}", "empty list of values", "give at least one value")
        conv = int if name in _INT_PARAMS else float
        try:
            lists.append([conv(v) for v in values])
        except (TypeError, ValueError):
            raise PwlInputError(f"grid.{name}", f"invalid values {values!r}",
                                "use numbers") from None
    points = [dict(zip(PARAMS, combo)) for combo in itertools.product(*lists)]
    keys = [run_key(p) for p in points]
    if len(set(keys)) != len(keys):
        raise PwlInputError("grid", "repeated values give the same run twice", "list each value once")
    return points


def _fmt(v) -> str:
    s = repr(v)
    return s.replace("-", "m") if isinstance(v, (int, float)) else s


def run_key(params: dict) -> str:
    """Deterministic, filesystem-safe directory name of one grid point."""
    p = {**DEFAULTS, **params}
    return (f"seed{_fmt(int(p['seed']))}_n{_fmt(int(p['n_disks']))}_mu{_fmt(float(p['mu']))}"
            f"_kt{_fmt(float(p['kt_ratio']))}_a{_fmt(float(p['amplitude']))}_c{_fmt(float(p['cycles']))}")


# ---------------------------------------------------------------- one run

def _num(x):
    if isinstance(x, bool) or x is None:
        return x
    if isinstance(x, (int, float)):
        return x if not (isinstance(x, float) and not math.isfinite(x)) else None
    return None


def flatten(summary: dict, measures: dict, cycles: float) -> dict:
    """The scalar columns of a run: its summary and the report's measures (module docstring)."""
    row = {}
    for k in ("finished", "events", "pieces", "instabilities", "max_residual", "energy_balance_error",
              "work", "dissipated", "n_contacts"):
        if k in summary:
            row[f"run_{k}" if k in ("work", "dissipated", "finished") else k] = _num(summary[k])
    # how the run ended, as `pwl run`'s exit code tells it (pwl --help): completed, or ended at the
    # sample's failure, or stopped because the solver could not go on
    row["outcome"] = OUTCOMES.get(str(summary.get("failure_kind", "")), "completed")
    for kind, n in sorted((summary.get("counts") or {}).items()):
        row[f"count_{kind}"] = int(n)
    if "dissipated" in summary and cycles:
        row["dissipated_per_cycle"] = _num(summary["dissipated"] / cycles)
    m = measures
    row["full_cycle"] = m.get("full_cycle")
    row["asymmetry"] = _num((m.get("asymmetry") or {}).get("asymmetry"))
    for branch in ("loading", "unloading"):
        f = (m.get("parabola") or {}).get(branch) or {}
        row[f"parabola_{branch}_r2"] = _num(f.get("r2"))
        row[f"parabola_{branch}_c2"] = _num(f.get("c2"))
        s = (m.get("stiffness") or {}).get(branch) or {}
        for k in ("k_first", "k_median", "first_over_median", "first_is_max", "fall_rate", "r2"):
            row[f"stiffness_{branch}_{k}"] = _num(s.get(k))
    rev = m.get("reversals") or []
    ms = [r["ms_after"] for r in rev if r.get("ms_after") is not None]
    row["reversals"] = len(rev)
    row["reversal_ms_max"] = max(ms) if ms else None
    row["reversal_ms_mean"] = sum(ms) / len(ms) if ms else None
    row["reversal_ms_zero_fraction"] = (sum(bool(r.get("exactly_zero")) for r in rev) / len(rev)
                                        if rev else None)
    row["reversal_sliding_max"] = max((int(r.get("n_sliding", 0)) for r in rev), default=None)
    mono = m.get("ms_monotonic") or {}
    row["ms_monotonic"] = mono.get("monotonic")
    row["ms_decreases"] = _num(mono.get("total_decreases"))
    slip = m.get("slip_events") or {}
    row["slip_events"] = _num(slip.get("n"))
    for which in ("eq30", "exact"):
        d = slip.get(which) or {}
        row[f"soften_frac_{which}"] = _num(d.get("frac_soften"))
        row[f"harden_frac_{which}"] = _num(d.get("frac_harden"))
    row["soften_sign_agree_frac"] = _num(slip.get("frac_agree"))
    limit = summary.get("limit") or {}
    inc = limit.get("increment") or {}
    row["verdict"] = limit.get("verdict")
    row["limit_cycle"] = limit.get("since") if limit.get("verdict") != "failed" else None
    row["limit_events_from"] = limit.get("events_from")
    row["cycles_run"] = limit.get("cycles")
    row["stopped"] = summary.get("stopped", "")
    row["limit_dissipated"] = _num(limit.get("dissipated"))
    for k in ("dgamma", "dwall", "du_rot"):
        row[f"ratchet_{k}"] = _num(inc.get(k))
    row["ratchet_rot_disks"] = inc.get("rot_disks")
    en = m.get("energy") or {}
    for k in ("work", "dissipated", "loop_area_over_p0", "ratio_dissipated_to_area", "balance_rel"):
        row[f"cycle_{k}"] = _num(en.get(k))
    dem = m.get("dem_ms") or {}
    row["end_ms_exact"] = _num(dem.get("ms_exact"))
    row["end_min_fs_rel"] = _num(dem.get("min_fs_rel"))
    for r in dem.get("rows") or []:
        if not r.get("user"):
            row[f"end_ms_dem_eps{r['eps']:g}"] = _num(r.get("ms"))
    return row


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, allow_nan=False) + "\n")
    os.replace(tmp, path)


def _prepared(runs: Path, p: dict, make):
    """The packing of a grid point: prepared once per ``(seed, n_disks, mu, kt_ratio)`` and kept in
    ``runs/packings/`` (written atomically; the points of other amplitudes and cycles read it back)."""
    from pwl.io import load_packing, save_packing
    key = (f"seed{_fmt(int(p['seed']))}_n{_fmt(int(p['n_disks']))}_mu{_fmt(float(p['mu']))}"
           f"_kt{_fmt(float(p['kt_ratio']))}")
    path = runs / "packings" / f"{key}.json"
    if path.exists():
        try:
            return load_packing(path)
        except PwlInputError:
            pass  # a damaged copy: prepare it again
    packing = make()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    save_packing(packing, tmp)
    os.replace(tmp, path)
    return packing


def run_point(params: dict, rundir: str | os.PathLike, until_settled: int | None = None) -> dict:
    """Prepare, run and measure one grid point in ``rundir``; always returns a row (never raises).

    The row is also written to ``rundir/row.json``.  ``until_settled``: stop the run once its verdict has
    held for that many cycles (``cycles`` is then the most it may run).
    """
    from pwl.analysis.report import measure
    from pwl.build.prepare import prepare
    from pwl.path.runner import run
    from pwl.system.protocol import sine

    rundir = Path(rundir)
    p = {**DEFAULTS, **params}
    row = {k: p[k] for k in PARAMS}
    row.update(key=run_key(p), status="ok", error="", seconds=None)
    t0 = time.perf_counter()
    try:
        rundir.mkdir(parents=True, exist_ok=True)
        run_dir = rundir / "run"
        if run_dir.exists():  # an interrupted earlier attempt
            shutil.rmtree(run_dir)
        kn = 1.0
        packing = _prepared(rundir.parent, p, lambda: prepare(int(p["n_disks"]), int(p["seed"]), mu=float(p["mu"]),
                                                              kt=float(p["kt_ratio"]) * kn, kn=kn))
        result = run(packing, sine(float(p["amplitude"]) * packing.pressure, float(p["cycles"])),
                     outdir=run_dir, until_settled=until_settled)
        measures = measure(run_dir)
        cycles = float((result.summary.get("limit") or {}).get("cycles") or p["cycles"]) \
            if result.summary.get("stopped") else float(p["cycles"])
        row.update(flatten(result.summary, measures, cycles))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a crash
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}".strip()
        try:
            (rundir / "traceback.txt").write_text(traceback.format_exc())
        except OSError:
            pass
    row["seconds"] = time.perf_counter() - t0
    try:
        _write_json(rundir / "row.json", row)
    except (OSError, ValueError) as exc:
        row["status"], row["error"] = "error", f"cannot write row.json: {exc}"
    return row


# ---------------------------------------------------------------- table

def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _write_table(path: Path, rows: list[dict]) -> None:
    cols = list(_BASE_COLUMNS)
    seen = set(cols)
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])
    os.replace(tmp, path)


def read_table(table_csv: str | os.PathLike) -> list[dict]:
    """Rows of a table.csv as dicts of strings."""
    with open(table_csv, newline="") as fh:
        return list(csv.DictReader(fh))


def _read_row(path: Path):
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and "status" in row else None


# ---------------------------------------------------------------- sweep

def _import_distributed():
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise PwlInputError("sweep", "needs dask.distributed, which is not installed",
                            "pip install pwl[sweep]") from None
    return Client, LocalCluster, as_completed


def sweep(grid: dict, outdir: str | os.PathLike, *, scheduler: str | None = None, n_workers: int = 2,
          progress: bool = True, until_settled: int | None = None) -> Path:
    """Run every grid point (module docstring) and return the path of ``OUTDIR/table.csv``."""
    from pwl.progress import Progress

    Client, LocalCluster, as_completed = _import_distributed()
    points = grid_points(grid)
    if scheduler is None and (not isinstance(n_workers, int) or n_workers < 1):
        raise PwlInputError("n_workers", f"must be a positive whole number, got {n_workers!r}",
                            "e.g. n_workers=2")
    outdir = Path(outdir)
    try:
        (outdir / "runs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PwlInputError(str(outdir), f"cannot create the sweep directory: {exc}",
                            "choose a writable -o") from None
    table = outdir / "table.csv"
    keys = [run_key(p) + (f"_until{int(until_settled)}" if until_settled else "") for p in points]
    rows: dict[str, dict] = {}
    todo = []
    for p, key in zip(points, keys):
        old = _read_row(outdir / "runs" / key / "row.json")
        if old is not None:
            old["reused"] = True
            rows[key] = old
        else:
            todo.append((p, key))
    total = len(points)
    bar = Progress("sweep", enabled=progress, interval=0.0)

    def report(force=False):
        errors = sum(r.get("status") != "ok" for r in rows.values())
        skipped = total - len(todo)
        bar.update(f"{len(rows)}/{total} done ({errors} errors"
                   + (f", {skipped} already finished" if skipped else "") + ")",
                   fraction=len(rows) / total if total else 1.0, force=force)

    def flush():
        _write_table(table, [rows[k] for k in keys if k in rows])

    flush()
    report(force=True)
    if todo:
        if scheduler:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise PwlInputError("scheduler", f"cannot connect to {scheduler!r}: {exc}",
                                    "give the address of a running dask scheduler, "
                                    "e.g. tcp://host:8786") from None
            cluster = None
        else:
            import logging
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            futures = {}
            for p, key in todo:
                fut = client.submit(run_point, p, str((outdir / "runs" / key).resolve()), until_settled,
                                    key=f"pwl-sweep-{key}-{time.time_ns()}", pure=False)
                futures[fut] = (p, key)
            for fut in as_completed(futures):
                p, key = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - worker died / cancelled
                    row = {**{k: p[k] for k in PARAMS}, "key": key, "status": "error",
                           "error": f"{type(exc).__name__}: {exc}".strip(), "seconds": None}
                row["reused"] = False
                rows[key] = row
                flush()
                report()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    bar.close()
    return table


# ---------------------------------------------------------------- plot

def plot_columns(table_csv: str | os.PathLike, x: str, y: str, path: str | os.PathLike) -> Path:
    """Scatter plot of columns ``x`` and ``y`` of a sweep table (ok rows), one colour per ``mu``."""
    from matplotlib.figure import Figure

    rows = read_table(table_csv)
    cols = set(rows[0]) if rows else set()
    for name, arg in ((x, "x"), (y, "y")):
        if name not in cols:
            raise PwlInputError(arg, f"no column {name!r} in {table_csv}",
                                "use a column of table.csv, e.g. mu or soften_frac_exact")

    def val(s):
        if s in ("True", "False"):
            return float(s == "True")
        try:
            return float(s)
        except ValueError:
            return float("nan")

    groups: dict[str, list] = {}
    for r in rows:
        if r.get("status") != "ok":
            continue
        groups.setdefault(r.get("mu", ""), []).append((val(r[x]), val(r[y])))
    fig = Figure(figsize=(5.0, 3.8))
    ax = fig.subplots()
    for mu, pts in sorted(groups.items(), key=lambda kv: val(kv[0])):
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=22, label=f"mu = {mu}")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    n_ok = sum(len(v) for v in groups.values())
    ax.set_title(f"{y} vs {x} ({n_ok} runs)", fontsize=10)
    if len(groups) > 1:
        ax.legend(fontsize=8, frameon=False)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path


# ---------------------------------------------------------------- shakedown map

#: The colour of each verdict on a shakedown map.
VERDICT_COLOURS = {"elastic shakedown": "tab:green", "alternating plasticity": "tab:blue",
                   "ratcheting": "tab:orange", "not settled": "0.6", "failed": "tab:red"}


def shakedown_map(table_csv: str | os.PathLike, ax: "Axes | None" = None) -> "Figure":
    """The verdicts of a sweep over amplitude (y) against ``mu`` (x): one marker per run (status ok), coloured
    by its verdict, the seeds of one ``(mu, amplitude)`` cell side by side; a run with an ``error`` row is a
    black cross.

    Parameters
    ----------
    table_csv : path
        A sweep's table.csv.
    ax : matplotlib Axes, optional
        Draw there; a new figure otherwise.

    Returns
    -------
    matplotlib.figure.Figure
    """

    from pwl.analysis import plots  # noqa: F401 - selects the Agg backend and the package's style
    from pwl.path.limit import VERDICTS

    rows = read_table(table_csv)
    if rows and "verdict" not in rows[0]:
        raise PwlInputError(str(table_csv), "has no verdict column",
                            "run the sweep again into a new directory")
    from pwl.analysis.plots import _fig_ax
    fig, ax = _fig_ax(ax, (5.5, 4.2))
    mus = sorted({float(r["mu"]) for r in rows})
    seeds = sorted({int(float(r["seed"])) for r in rows})
    width = 0.6 * (min(b - a for a, b in zip(mus, mus[1:])) if len(mus) > 1 else 0.2)
    offset = {s: (k - (len(seeds) - 1) / 2) * width / max(len(seeds), 1) for k, s in enumerate(seeds)}
    seen = set()
    for r in rows:
        x = float(r["mu"]) + offset[int(float(r["seed"]))]
        y = float(r["amplitude"])
        verdict = r.get("verdict") or ""
        if r.get("status") != "ok" or verdict not in VERDICT_COLOURS:
            ax.scatter([x], [y], marker="x", color="k", s=25, label=None if "error" in seen else "error")
            seen.add("error")
            continue
        ax.scatter([x], [y], s=40, color=VERDICT_COLOURS[verdict], edgecolors="k", linewidths=0.3,
                   label=None if verdict in seen else verdict)
        seen.add(verdict)
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: (list(VERDICTS) + ["error"]).index(labels[i]))
    if handles:
        ax.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=7, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_xticks(mus)
    ax.set_xlabel("mu (seeds side by side)")
    ax.set_ylabel("amplitude dsig_max / P0")
    ax.set_title(f"Shakedown map ({len(rows)} runs)", fontsize=10)
    return fig  # (laid out by the figure's constrained layout)


def plot_shakedown_map(table_csv: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Write :func:`shakedown_map` of a sweep table to ``path`` (PNG)."""
    fig = shakedown_map(table_csv)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path
