"""Robustness benchmark: how runs of many packings end, and whether the BLAS thread count changes it.

Usage::

    python -m benchmarks.robustness [--disks 400] [--seeds 1-10] [--amplitudes 0.2 0.5 0.8]
                                    [--cycles 10] [--threads 1 2] [--workdir DIR] [-o robustness.json]

For each seed the packing ``pwl prepare --disks N --seed S`` is prepared
once (with one BLAS thread) into ``WORKDIR/packings/``; for each amplitude
and thread count, ``pwl run PACKING --amplitude A --cycles C`` runs in a
fresh process with ``OPENBLAS_NUM_THREADS`` set, into
``WORKDIR/runs/<seed>_<A>_t<threads>/``.  Each row records the exit code
and its meaning (``pwl --help``), the CLI's last ``pwl: ...`` message,
``summary.json``'s ``failure_kind`` and ``failure``, the events, the
instabilities (and of them the unproved ones, whose ``method`` is ``none``:
no certificate that the status problem has no solution) and the smallest energy one released relative to the initial
elastic energy, the tangent stiffness ``k_before / Kn`` of a ``failure``
row, the event of the first branch point (``summary.json``'s
``first_branch_point``), the events per completed cycle, and the load ``t``
the run reached.  For each (seed, amplitude) the table says whether the
thread counts agree up to the first reported branch point (:func:`_agree`),
and the first row where their events.csv name another status change (``-``
if none; loads differ in their last bits between thread counts).

What the numbers are for: a run should complete its cycles or end at the
sample's strength (exit 3 with a tangent stiffness at or below zero); an
exit 3 at a clearly positive stiffness, an exit 4, or thread counts that
disagree point at a status problem the solver did not solve.  The JSON
(``-o``) holds every row.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

EXITS = {0: "completed", 1: "check failed", 2: "user error", 3: "sample failed", 4: "solver stopped",
         -9: "killed", 124: "timeout"}


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def _prepare(disks: int, seed: int, workdir: Path) -> Path:
    path = workdir / "packings" / f"{disks}_seed{seed}.json"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        subprocess.run([sys.executable, "-m", "pwl", "prepare", "--disks", str(disks), "--seed", str(seed),
                        "-o", str(path), "-q"], check=True, env=env)
    return path


def _events_per_cycle(rundir: Path) -> list[int]:
    """Events (status-change rows, turning points excluded) in each completed cycle, from events.csv and pieces.csv."""
    with open(rundir / "pieces.csv", newline="") as fh:
        t_end = max((float(r["t1"]) for r in csv.DictReader(fh)), default=0.0)
    counts = [0] * int(t_end)
    with open(rundir / "events.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            k = int(float(r["t"])) if r["t"] not in ("", "nan") else -1
            if 0 <= k < len(counts) and r["kind"] != "reversal":
                counts[k] += 1
    return counts


def _row(packing: Path, seed: int, amplitude: float, cycles: float, threads: int, workdir: Path,
         timeout: float) -> dict:
    out = workdir / "runs" / f"{seed}_{amplitude:g}_t{threads}"
    if out.exists():
        import shutil
        shutil.rmtree(out)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    message = ""
    try:
        proc = subprocess.run([sys.executable, "-m", "pwl", "run", str(packing), "--amplitude", str(amplitude),
                               "--cycles", str(cycles), "-o", str(out), "-q"], env=env, timeout=timeout,
                              capture_output=True, text=True)
        code = proc.returncode
        # the CLI's one-line message of a run that did not complete (its warnings come before it)
        message = next((ln for ln in reversed(proc.stderr.splitlines()) if ln.startswith("pwl:")), "")
    except subprocess.TimeoutExpired:
        code = 124
    row: dict = {"seed": seed, "amplitude": amplitude, "threads": threads, "exit": code,
                 "outcome": EXITS.get(code, f"exit {code}"), "message": message,
                 "seconds": round(time.perf_counter() - t0, 2)}
    if (out / "summary.json").exists():
        s = json.loads((out / "summary.json").read_text())
        branch = s.get("first_branch_point")
        row.update(events=s["events"], instabilities=s["instabilities"], failure_kind=s.get("failure_kind", ""),
                   failure=s.get("failure", ""), branch_event=None if branch is None else branch["event"])
    if (out / "events.csv").exists():
        with open(out / "events.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        kn = json.loads((out / "run.json").read_text())["packing"]["material"]["kn"]
        fails = [r for r in rows if r["kind"] == "failure"]
        row["k_failure_over_kn"] = float(fails[-1]["k_before"]) / kn if fails else None
        released = [float(r["released"]) for r in rows if r["kind"] == "instability"]
        row["unproved_instabilities"] = sum(r["kind"] == "instability" and r["method"] == "none" for r in rows)
        e0 = None
        with open(out / "pieces.csv", newline="") as fh:
            first = next(csv.DictReader(fh), None)
            if first is not None:
                e0 = float(first["elastic_energy0"])
        row["min_released_over_e0"] = min(released) / e0 if released and e0 else None
        row["t_reached"] = max((float(r["t"]) for r in rows if r["t"] not in ("", "nan")), default=0.0)
        row["events_per_cycle"] = _events_per_cycle(out)
    return row


def _first_difference(a: Path, b: Path) -> tuple[int, int] | None:
    """The first row where two events.csv name another event (its kind, contact or status), with that
    row's event number (the smaller of the two), None if none does.

    Loads and forces differ in their last bits between thread counts (BLAS
    sums in another order); the sequence of status changes is what must agree.
    """
    try:
        with open(a, newline="") as fa, open(b, newline="") as fb:
            for k, (x, y) in enumerate(zip(csv.DictReader(fa), csv.DictReader(fb))):
                if (x["kind"], x["contact"], x["status"]) != (y["kind"], y["contact"], y["status"]):
                    return k, min(int(x["event"]), int(y["event"]))
    except OSError:
        return None
    return None


def _agree(group: list[dict], diff: tuple[int, int] | None) -> bool:
    """Whether the thread counts agree up to the first reported branch point.

    Before it, the same status changes in the same order and the same first
    branch point; where no run reports one, also the same outcome and the
    same events per cycle.  Past a branch point the quasi-static path is not
    unique (docs/limitations.md), and the runs may part there.
    """
    branches = {g.get("branch_event") for g in group}
    if branches == {None}:
        return diff is None and all((g["outcome"], g.get("events_per_cycle"))
                                    == (group[0]["outcome"], group[0].get("events_per_cycle")) for g in group)
    if len(branches) > 1:
        return False
    branch = branches.pop()
    return diff is None or diff[1] > branch


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.robustness", description=__doc__.split("\n\n")[0])
    ap.add_argument("--disks", type=int, default=400)
    ap.add_argument("--seeds", type=_seeds, default=_seeds("1-10"), help="e.g. 1-10 or 1,3,5")
    ap.add_argument("--amplitudes", type=float, nargs="+", default=[0.2, 0.5, 0.8], help="units of P0")
    ap.add_argument("--cycles", type=float, default=10.0)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds allowed per run")
    ap.add_argument("--workdir", type=Path, default=Path("benchmarks/.robustness"))
    ap.add_argument("-o", "--output", type=Path, default=None, help="write the rows as JSON here")
    args = ap.parse_args(argv)
    rows = []
    print("seed     A  " + "  ".join(f"t{t}: outcome (events, instabilities/unproved, k/Kn at failure, "
                                      "first branch event)" for t in args.threads)
          + "  agree  first diff", flush=True)
    for seed in args.seeds:
        packing = _prepare(args.disks, seed, args.workdir)
        for amplitude in args.amplitudes:
            group = [_row(packing, seed, amplitude, args.cycles, t, args.workdir, args.timeout) for t in args.threads]
            dirs = [args.workdir / "runs" / f"{seed}_{amplitude:g}_t{t}" for t in args.threads]
            diff = _first_difference(dirs[0] / "events.csv", dirs[-1] / "events.csv") if len(dirs) > 1 else None
            agree = _agree(group, diff)
            for g in group:
                g.update(threads_agree=agree, first_difference=None if diff is None else diff[0])
            rows += group
            cells = []
            for g in group:
                k = g.get("k_failure_over_kn")
                b = g.get("branch_event")
                cells.append(f"{g['outcome']} ({g.get('events', '-')}, {g.get('instabilities', '-')}/"
                             f"{g.get('unproved_instabilities', '-')}, {'-' if k is None else f'{k:.3g}'}, "
                             f"{'-' if b is None else b})")
            print(f"{seed:4d} {amplitude:5.2f}  " + "  ".join(cells)
                  + f"  {'yes' if agree else 'NO'}  {'-' if diff is None else f'{diff[0]} (event {diff[1]})'}",
                  flush=True)
            if args.output:
                args.output.write_text(json.dumps({"disks": args.disks, "cycles": args.cycles, "rows": rows},
                                                  indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
