"""Start-up benchmark: how long ``import pwl`` and the short commands take in a fresh process.

Usage::

    python -m benchmarks.startup [--repeat 5] [--rundir RUNDIR] [-o startup.json]

Each command runs ``--repeat`` times, each in a fresh Python process started
from this checkout's root, and the minimum wall time is kept (the cost of
the command itself; what the load of a shared machine adds only lengthens
the others):

* ``python``: ``python -c pass``, the interpreter's own start, the floor
  every other line includes;
* ``numpy + scipy.sparse``: ``python -c "import numpy, scipy.sparse"``, the
  libraries a command that reads a run's model needs;
* ``import pwl``: ``python -c "import pwl"`` (loads no numerical library,
  tests/test_startup.py);
* ``pwl --help``: ``python -m pwl --help``;
* ``pwl verify --quick``: ``python -m pwl verify --quick RUNDIR`` on a run
  of 50 disks and one cycle (made in a temporary directory unless
  ``--rundir`` names one; making it is not timed).

The JSON (``-o``) holds one row per command: ``name``, ``argv``,
``min_seconds``, ``median_seconds``, ``seconds`` (every run).  Like
``python -m benchmarks``, this measures and never asserts; the contract
(which modules each command loads) is tested in tests/test_startup.py.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def fresh_seconds(argv: list[str], repeat: int = 5) -> list[float]:
    """Wall seconds of ``argv`` run ``repeat`` times, each in a fresh process started in the checkout's root.

    Parameters
    ----------
    argv : list of str
        The command; its output is discarded, a non-zero exit raises.
    repeat : int
        How many fresh processes.

    Returns
    -------
    list of float, length ``repeat``
    """
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(argv, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out.append(time.perf_counter() - t0)
    return out


def import_seconds(repeat: int = 5) -> float:
    """The minimum over ``repeat`` fresh processes of ``python -c "import pwl"``, in seconds."""
    return min(fresh_seconds([sys.executable, "-c", "import pwl"], repeat))


def small_run(directory: Path) -> Path:
    """A run directory of 50 disks (seed 1) and one cycle at A = 0.2 P0, made in ``directory``."""
    import pwl
    out = directory / "run50"
    pwl.run(pwl.prepare(50, seed=1), amplitude=0.2, cycles=1, outdir=out)
    return out


def commands(rundir: Path) -> list[tuple[str, list[str]]]:
    """The ``(name, argv)`` of every timed command (module docstring)."""
    py = sys.executable
    return [("python", [py, "-c", "pass"]),
            ("numpy + scipy.sparse", [py, "-c", "import numpy, scipy.sparse"]),
            ("import pwl", [py, "-c", "import pwl"]),
            ("pwl --help", [py, "-m", "pwl", "--help"]),
            ("pwl verify --quick", [py, "-m", "pwl", "verify", "--quick", str(rundir)])]


def measure(rundir: Path, repeat: int) -> list[dict]:
    """One row per command of :func:`commands`."""
    rows = []
    for name, argv in commands(rundir):
        seconds = fresh_seconds(argv, repeat)
        rows.append({"name": name, "argv": argv, "min_seconds": min(seconds),
                     "median_seconds": statistics.median(seconds), "seconds": seconds})
    return rows


def table(rows: list[dict]) -> str:
    lines = [f"{'command':<22} {'min s':>7} {'median s':>9}"]
    lines += [f"{r['name']:<22} {r['min_seconds']:>7.3f} {r['median_seconds']:>9.3f}" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.startup", description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="fresh processes per command; the minimum is kept")
    ap.add_argument("--rundir", type=Path, default=None, help="the run directory for pwl verify --quick")
    ap.add_argument("-o", "--output", default=None, help="write the rows as JSON here")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rundir = args.rundir.resolve() if args.rundir else small_run(Path(tmp))
        rows = measure(rundir, args.repeat)
    print(table(rows))
    if args.output:
        with open(args.output, "w") as fh:
            json.dump({"rows": rows, "repeat": args.repeat, "python": sys.version.split()[0]}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
