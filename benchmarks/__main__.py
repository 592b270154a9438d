"""Solver benchmark: one cycle of the exact path after the first loading quarter.

Usage::

    python -m benchmarks [--sizes 100 400] [--modes woodbury refactor naive]
                         [--repeat 3] [--timeout 1800] [--cache DIR] [-o bench.json]

What is measured (issue 7)
--------------------------
For each size ``N`` the packing ``pwl.prepare(N, seed=1)`` is read from
``--cache`` (prepared and written there on first use; preparation is never
timed).  Each (size, mode) runs in a fresh subprocess, so that its peak
memory is its own:

* the protocol is ``dsig = 0.2 P0 sin(2 pi t)`` for ``t`` in ``[0, 1.25]``;
  the clock starts at the last event before the first extremum
  (``t = 0.25``) and stops at the end, so the time and the event count are
  those of one cycle, the reversal at its start included (best of
  ``--repeat`` runs);
* ``seconds_per_event`` is that time over the cycle's events;
* ``solve_floor_seconds`` is one pair of sparse triangular solves (the
  forward and back substitution of the solver's own factor of the base
  matrix, :func:`pwl.linalg.backends.factorize` with the backend the run
  uses, named by ``factor``) with the all-stick stiffness of the prepared
  packing, the cost floor of an event; ``per_event_over_floor`` is their
  ratio;
* ``cpu_seconds`` is the process time of the same window (best of the
  runs; the table's ``cpu s`` is Woodbury's): on a shared machine whose
  wall-clock speed swings (this project's varies 2x from minute to
  minute) it is the steadier number to compare versions by, and
  ``refactor_over_woodbury_cpu`` is the ratio of those;
* ``median_event_seconds`` and ``p90_event_seconds`` are the median and
  90th percentile of the window's event times (each from one progress
  call of the solver to the next), and ``median_event_over_floor`` (the
  table's ``median``) the median over the floor: the overhead of an
  ordinary event, which the mean hides where a few instabilities (their
  failed consistency searches and relaxations) take most of the time;
* ``peak_rss_mib`` is the subprocess's peak resident memory (packing,
  model, factor and run together);
* ``refactor_over_woodbury`` is the refactor time over the Woodbury time
  (how many times faster the low-rank updates are);
* ``naive_seconds_per_event`` (the table's ``naive ms``) is the time per
  event of the same window by the naive reference (mode ``naive``,
  benchmarks/naive.py: pwl's loop with a full sparse refactor of ``H_e``
  and a fresh solve of everything at every event, and every status LCP
  solved by dense Lemke), and ``naive_over_pwl`` (``naive/pwl``) its ratio
  to ``seconds_per_event``: how many times faster per event pwl is than a
  solver without its economies, measured in the same run.  Per event,
  since the two routes may part where a status LCP has several solutions
  (the table then says how many events the naive window had);
* ``relaxations`` and ``relaxation_seconds``: the jumps after
  instabilities inside the Woodbury window (:mod:`pwl.path.relax`; one
  instability can take several) and the seconds they took, and
  ``per_event_over_floor_without_relaxations`` the floor ratio of the rest;
  ``failure`` is the run's failure message (empty if none: a failed run's
  window is not a whole cycle, and the table says so).

``import pwl`` is timed once per call, before the sizes: the fastest of
:data:`IMPORT_REPEAT` fresh processes of ``python -c "import pwl"``
(:func:`benchmarks.startup.import_seconds`; ``python -m benchmarks.startup``
times the short commands too), printed under the table.

The JSON (``-o``, written again after each size) holds ``rows`` (one per
size, the table's columns by name, and per mode ``<mode>_events`` and
``<mode>_failure``), ``import_pwl_seconds``, ``amplitude``, ``cycles_run``, ``python``, ``pwl`` and
``blas``: each BLAS library of the process (API, kernel architecture,
thread count, version), since the times and the round-off depend on them
(set ``OPENBLAS_NUM_THREADS`` for the subprocesses; the README's numbers say
which they used).  The modes round differently, so near an instability
their paths can part: the table says so when the refactor run failed or
its window had other events than Woodbury's (R/W then compares unequal
windows).

A run that exceeds ``--timeout`` seconds is recorded as ``"timeout"`` with
the time limit, not waited for, and with what its window held when it was
stopped: ``partial_seconds`` and ``partial_events`` (the window's time and
events up to an event at most :data:`PROGRESS_EVERY` seconds before the stop,
written by the child to a progress file during its first run), so that a
cycle too long for the limit still gives its time per event so far.  Benchmarks are not tests: the test suite
runs this module once at a tiny size (tests/test_benchmarks.py) to check its
output, never its speed.
"""
from __future__ import annotations

import argparse
import json
import platform
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import pwl
import pwl.path.solver as solver_mod
from benchmarks.naive import NAIVE_OPTIONS, naive_status_problem
from benchmarks.startup import import_seconds
from pwl.io.packing_json import load_packing, save_packing
from pwl.linalg.backends import factorize
from pwl.path.runner import run
from pwl.path.solver import RunOptions
from pwl.system.model import build_model
from pwl.system.protocol import sine
from pwl.tolerances import LU_SINGULAR_RTOL

MODES = ("woodbury", "refactor", "naive")
AMPLITUDE = 0.2
CYCLES = 1.25  # the first loading quarter, then one timed cycle
IMPORT_REPEAT = 5  # fresh processes of ``import pwl``; the fastest is reported
PROGRESS_EVERY = 1.0  # seconds between two writes of a run's progress file (--timeout's partial window)


def cached_packing(n: int, cache: Path):
    """``pwl.prepare(n, seed=1)``, kept as JSON in ``cache`` after the first call."""
    path = cache / f"packing_{n}_seed1.json"
    if path.exists():
        return load_packing(path)
    cache.mkdir(parents=True, exist_ok=True)
    packing = pwl.prepare(n, seed=1)
    save_packing(packing, path)
    return packing


def time_cycle(packing, mode: str, progress_path: Path | None = None) -> tuple[float, int, dict]:
    """Seconds and events of one cycle after the first quarter, one run.

    The clock starts at the last event before the first extremum, so the
    window holds the reversal there and the whole cycle up to ``t = 1.25``
    (whose end closes the protocol and is no event).  The third item holds
    the window's instabilities and the seconds spent relaxing them (the
    solver's ``relax`` is wrapped by a timer here), the run's ``failure``
    (a failed run's window is not a whole cycle), and the median and 90th
    percentile of the window's event times (from one progress call to the
    next: the step, the piece, the consistency step and its relaxations,
    the logging).  With ``progress_path``, the window's seconds and events so
    far are written there (one JSON object, replaced) at the window's events,
    at most once per :data:`PROGRESS_EVERY` seconds.
    """
    proto = sine(AMPLITUDE * packing.pressure, CYCLES)
    mark = {"t": time.perf_counter(), "cpu": time.process_time(), "events": 0, "relax": 0.0, "jumps": 0}
    spent = {"relax": 0.0, "jumps": 0}
    # the last progress call and its event count; the window's event times; the last progress write
    last, each, written = [mark["t"], 0], [], [mark["t"]]
    real_relax = solver_mod.relax

    def timed_relax(*args):
        t = time.perf_counter()
        try:
            return real_relax(*args)
        finally:
            spent["relax"] += time.perf_counter() - t
            spent["jumps"] += 1

    def clock(state):
        now = time.perf_counter()
        if state.segment == 0:
            mark.update(t=now, cpu=time.process_time(), events=state.n_events,
                        relax=spent["relax"], jumps=spent["jumps"])
        elif state.n_events > last[1]:  # (not the call at the protocol's end, which is no event)
            each.append(now - last[0])
            if progress_path is not None and now - written[0] >= PROGRESS_EVERY:
                written[0] = now
                progress_path.write_text(json.dumps({"partial_seconds": now - mark["t"],
                                                     "partial_events": state.n_events - mark["events"]}))
        last[:] = [now, state.n_events]

    solver_mod.relax = timed_relax
    try:
        if mode == "naive":  # benchmarks/naive.py: a full refactor and dense Lemke at every event
            with naive_status_problem():
                result = run(packing, proto, options=NAIVE_OPTIONS, progress=clock)
        else:
            result = run(packing, proto, options=RunOptions(linear_algebra=mode), progress=clock)
    finally:
        solver_mod.relax = real_relax
    seconds = time.perf_counter() - mark["t"]
    facts = {"relaxations": spent["jumps"] - mark["jumps"], "relaxation_seconds": spent["relax"] - mark["relax"],
             "failure": result.summary["failure"], "cpu_seconds": time.process_time() - mark["cpu"],
             "window_events_timed": len(each),
             "median_event_seconds": float(np.median(each)) if each else None,
             "p90_event_seconds": float(np.percentile(each, 90)) if each else None}
    return seconds, result.summary["events"] - mark["events"], facts


def solve_floor(packing, repeat: int) -> tuple[float, str]:
    """Seconds of one forward/back substitution with the solver's factor of the all-stick stiffness,
    and that factor's backend."""
    model = build_model(packing)
    lu = factorize(model.elastic_stiffness(packing.dn < 0).tocsc(), LU_SINGULAR_RTOL)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(20):
            lu.solve(model.gdot)
        best = min(best, (time.perf_counter() - t0) / 20)
    return best, lu.kind


def measure_one(n: int, mode: str, repeat: int, cache: Path, progress_path: Path | None = None) -> dict:
    """The row of one (size, mode), measured in this process (the first run's progress to ``progress_path``)."""
    packing = cached_packing(n, cache)
    runs = [time_cycle(packing, mode, progress_path if k == 0 else None) for k in range(repeat)]
    best = min(runs, key=lambda r: r[0])
    facts = {**best[2], "cpu_seconds": min(r[2]["cpu_seconds"] for r in runs)}
    floor, kind = solve_floor(packing, repeat)
    return {"n_disks": n, "mode": mode, "seconds": best[0], "events": best[1], **facts,
            "solve_floor_seconds": floor, "factor": kind,
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def _subprocess_row(n: int, mode: str, repeat: int, cache: Path, timeout: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        progress = Path(tmp) / "progress.json"
        cmd = [sys.executable, "-m", "benchmarks", "--one", str(n), mode, "--repeat", str(repeat),
               "--cache", str(cache.resolve()), "--progress", str(progress)]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=True,
                                 cwd=Path(__file__).resolve().parents[1])
        except subprocess.TimeoutExpired:
            row = {"n_disks": n, "mode": mode, "timeout": timeout}
            if progress.exists():
                row.update(json.loads(progress.read_text()))
            return row
        except subprocess.CalledProcessError as exc:
            raise SystemExit(f"benchmark N={n} {mode} failed:\n{exc.stderr}") from None
    return json.loads(out.stdout.strip().splitlines()[-1])


def combine(rows: list[dict]) -> dict:
    """One table row per size from its per-mode rows."""
    by = {r["mode"]: r for r in rows}
    w = by.get("woodbury", {})
    out = {"n_disks": rows[0]["n_disks"]}
    for mode, r in by.items():
        out[f"{mode}_seconds"] = r.get("seconds", None)
        out[f"{mode}_cpu_seconds"] = r.get("cpu_seconds", None)
        out[f"{mode}_timeout"] = r.get("timeout", None)
        out[f"{mode}_partial_seconds"] = r.get("partial_seconds", None)
        out[f"{mode}_partial_events"] = r.get("partial_events", None)
        out[f"{mode}_peak_rss_mib"] = r.get("peak_rss_mib", None)
        out[f"{mode}_events"] = r.get("events", None)
        out[f"{mode}_failure"] = r.get("failure", None)
    if "seconds" in w:
        out.update(events=w["events"], seconds_per_event=w["seconds"] / max(w["events"], 1),
                   solve_floor_seconds=w["solve_floor_seconds"], factor=w.get("factor"), relaxations=w["relaxations"],
                   relaxation_seconds=w["relaxation_seconds"], failure=w["failure"],
                   median_event_seconds=w["median_event_seconds"], p90_event_seconds=w["p90_event_seconds"])
        out["per_event_over_floor"] = out["seconds_per_event"] / w["solve_floor_seconds"]
        if w["median_event_seconds"] is not None:
            out["median_event_over_floor"] = w["median_event_seconds"] / w["solve_floor_seconds"]
        out["per_event_over_floor_without_relaxations"] = (
            (w["seconds"] - w["relaxation_seconds"]) / max(w["events"], 1) / w["solve_floor_seconds"])
        if by.get("refactor", {}).get("seconds"):
            out["refactor_over_woodbury"] = by["refactor"]["seconds"] / w["seconds"]
            out["refactor_over_woodbury_cpu"] = by["refactor"]["cpu_seconds"] / w["cpu_seconds"]
        naive = by.get("naive", {})
        if naive.get("seconds"):
            out["naive_seconds_per_event"] = naive["seconds"] / max(naive["events"], 1)
            out["naive_over_pwl"] = out["naive_seconds_per_event"] / out["seconds_per_event"]
    return out


def _cell(value, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def table(rows: list[dict]) -> str:
    head = (f"{'N':>6} {'events':>7} {'woodbury s':>11} {'cpu s':>8} {'refactor s':>11} {'ms/event':>9} "
            f"{'floor ms':>9} {'/floor':>7} {'median':>7} {'R/W':>5} {'naive ms':>9} {'naive/pwl':>9} {'MiB':>7}")
    lines = [head]
    for r in rows:
        spe, naive = r.get("seconds_per_event"), r.get("naive_seconds_per_event")
        lines.append(
            f"{r['n_disks']:>6} {_cell(r.get('events'), 'd'):>7} "
            f"{_cell(r.get('woodbury_seconds'), '.3f'):>11} {_cell(r.get('woodbury_cpu_seconds'), '.3f'):>8} "
            f"{_cell(r.get('refactor_seconds'), '.3f'):>11} "
            f"{_cell(None if spe is None else 1e3 * spe, '.2f'):>9} "
            f"{_cell(None if spe is None else 1e3 * r['solve_floor_seconds'], '.3f'):>9} "
            f"{_cell(r.get('per_event_over_floor'), '.0f'):>7} {_cell(r.get('median_event_over_floor'), '.1f'):>7} "
            f"{_cell(r.get('refactor_over_woodbury'), '.2f'):>5} "
            f"{_cell(None if naive is None else 1e3 * naive, '.2f'):>9} "
            f"{_cell(r.get('naive_over_pwl'), '.1f'):>9} "
            f"{_cell(r.get('woodbury_peak_rss_mib'), '.0f'):>7}")
        if r.get("relaxations"):
            lines.append(f"{'':>6} {r['relaxations']} relaxations (instabilities) took "
                         f"{r['relaxation_seconds']:.1f} s of the Woodbury cycle; without them "
                         f"{r['per_event_over_floor_without_relaxations']:.0f}x the floor per event")
        if r.get("failure"):
            lines.append(f"{'':>6} the run failed, so the window is not a whole cycle: {r['failure']}")
        if r.get("refactor_failure"):
            lines.append(f"{'':>6} the refactor run failed, so R/W compares unequal windows: "
                         f"{r['refactor_failure']}")
        elif None not in (r.get("refactor_events"), r.get("events")) and r["refactor_events"] != r["events"]:
            lines.append(f"{'':>6} the refactor run's window had {r['refactor_events']} events "
                         f"(its round-off took another path), so R/W compares unequal windows")
        if r.get("naive_failure"):
            lines.append(f"{'':>6} the naive run failed, so naive/pwl compares unequal windows: {r['naive_failure']}")
        elif None not in (r.get("naive_events"), r.get("events")) and r["naive_events"] != r["events"]:
            lines.append(f"{'':>6} the naive run's window had {r['naive_events']} events (another solution of a "
                         f"status LCP, or round-off, took another path): naive/pwl compares times per event")
        for mode in MODES:
            if r.get(f"{mode}_timeout"):
                done = ""
                if r.get(f"{mode}_partial_events"):
                    ps, pe = r[f"{mode}_partial_seconds"], r[f"{mode}_partial_events"]
                    done = f": {pe} events of its window in {ps:.1f} s ({1e3 * ps / pe:.2f} ms/event)"
                lines.append(f"{'':>6} {mode} stopped after its {r[f'{mode}_timeout']:.0f} s time limit{done}")
    return "\n".join(lines)


def blas_info() -> list:
    """The BLAS libraries of this process: API, kernels and thread count
    (the subprocesses inherit ``OPENBLAS_NUM_THREADS``; results and round-off
    depend on both, see the README's Speed section)."""
    from threadpoolctl import threadpool_info
    return [{k: lib.get(k) for k in ("internal_api", "architecture", "num_threads", "version")}
            for lib in threadpool_info() if lib.get("user_api") == "blas"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 400])
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--repeat", type=int, default=3, help="runs per (size, mode); the best is kept")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds allowed per (size, mode)")
    ap.add_argument("--cache", type=Path, default=Path("benchmarks/.packings"),
                    help="directory of prepared packings (created; reused across calls)")
    ap.add_argument("-o", "--output", default=None, help="write the rows as JSON here")
    ap.add_argument("--one", nargs=2, metavar=("N", "MODE"), help=argparse.SUPPRESS)
    ap.add_argument("--progress", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(measure_one(int(args.one[0]), args.one[1], args.repeat, args.cache, args.progress)))
        return 0
    # a SIGTERM (a killed job) ends the wait on a subprocess with an exception,
    # so that subprocess.run kills the measuring child instead of leaving it running
    before = signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    try:
        startup = import_seconds(IMPORT_REPEAT)  # before the sizes: the JSON of each size holds it
        rows = _measure(args, startup)
    finally:
        signal.signal(signal.SIGTERM, before)
    print(table(rows))
    print(f"import pwl: {startup:.3f} s (the fastest of {IMPORT_REPEAT} fresh processes)")
    print("factor: " + ", ".join(sorted({str(r.get("factor")) for r in rows})))
    print("BLAS: " + ", ".join(f"{b['internal_api']} {b['architecture']} x{b['num_threads']}" for b in blas_info()))
    return 0


def _measure(args, startup: float) -> list[dict]:
    """The table's rows, each (size, mode) in its own subprocess; with ``-o``
    the JSON is written after each size, so an hour-long size is not lost to
    a later one that fails or is killed."""
    rows = []
    for n in args.sizes:
        cached_packing(n, args.cache)  # prepare outside the timed subprocesses
        per_mode = []
        for mode in args.modes:
            print(f"N={n} {mode} ...", file=sys.stderr, flush=True)
            per_mode.append(_subprocess_row(n, mode, args.repeat, args.cache, args.timeout))
        rows.append(combine(per_mode))
        if args.output:
            _write(args.output, rows, startup)
    return rows


def _write(path, rows: list[dict], startup: float) -> None:
    """The JSON of ``-o``: the rows so far, the import time and what they were measured with."""
    with open(path, "w") as fh:
        json.dump({"rows": rows, "import_pwl_seconds": startup, "amplitude": AMPLITUDE, "cycles_run": CYCLES,
                   "python": platform.python_version(), "pwl": pwl.__version__,
                   "blas": blas_info()}, fh, indent=1)


if __name__ == "__main__":
    raise SystemExit(main())
