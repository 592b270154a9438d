"""``pwl sweep``: a grid of small runs in one table (see :mod:`pwl.analysis.sweep`).

Contract: :func:`add_sweep(sub)` registers ``sweep`` on an argparse subparsers
object; its handler returns 0 when every run is ok, 1 when some run failed
(the table lists them), and raises :class:`~pwl.errors.PwlInputError` for a
bad option value (a list that does not parse, an unknown plot column).
:func:`parse_list` parses ``"1-5,8"`` style lists.
"""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from pwl.errors import PwlInputError

__all__ = ["add_sweep", "parse_list"]


def parse_list(text: str, option: str, kind: Callable[[str], float] = float) -> list[float]:
    """Comma-separated values and inclusive integer ranges ``a-b`` (``kind=int`` only)."""
    out: list[float] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            raise PwlInputError(option, f"empty item in {text!r}", "e.g. 1-5,8")
        try:
            if kind is int and "-" in part[1:]:
                cut = part.index("-", 1)
                a, b = int(part[:cut]), int(part[cut + 1:])
                if b < a:
                    raise PwlInputError(option, f"range {part!r} runs backwards", "write a-b with a <= b")
                out.extend(range(a, b + 1))
            else:
                v = kind(part)
                if kind is float and not math.isfinite(v):
                    raise ValueError
                out.append(v)
        except ValueError:
            what = "whole numbers or ranges a-b" if kind is int else "numbers"
            raise PwlInputError(option, f"cannot read {part!r} in {text!r}",
                                f"give comma-separated {what}") from None
    dup = sorted({v for v in out if out.count(v) > 1})
    if dup:
        raise PwlInputError(option, f"repeated value(s) {dup}", "list each value once")
    return out


def _cmd_sweep(args) -> int:
    from pwl.analysis.sweep import plot_columns, plot_shakedown_map, read_table, sweep

    grid = {"seed": parse_list(args.seeds, "--seeds", int),
            "n_disks": parse_list(args.disks, "--disks", int),
            "mu": parse_list(args.mu, "--mu"),
            "kt_ratio": parse_list(args.kt_ratio, "--kt-ratio"),
            "amplitude": parse_list(args.amplitude, "--amplitude"),
            "cycles": parse_list(args.cycles, "--cycles")}
    plot = None
    if args.until is None and args.hold is not None:
        raise PwlInputError("--hold", f"{args.hold} is only used with --until settled",
                            "add --until settled, or drop --hold")
    until = None
    if args.until is not None:
        from pwl.path.limit import HOLD
        until = args.hold if args.hold is not None else HOLD
        if until < 1:
            raise PwlInputError("--hold", f"must be at least 1, got {until}", "e.g. --hold 5")
    if args.plot and args.plot != MAP:
        plot = [c.strip() for c in args.plot.split(",")]
        if len(plot) != 2 or not all(plot):
            raise PwlInputError("--plot", f"expected two column names x,y, got {args.plot!r}",
                                "e.g. --plot mu,soften_frac_exact")
    if args.workers < 1:
        raise PwlInputError("--workers", f"must be at least 1, got {args.workers}", "e.g. --workers 2")
    from pwl.cli.args import as_option
    try:
        table = sweep(grid, args.output, scheduler=args.scheduler, n_workers=args.workers,
                      progress=not args.quiet, until_settled=until)
    except PwlInputError as exc:
        raise as_option(exc, {"scheduler": "--scheduler", "n_workers": "--workers"}) from None
    rows = read_table(table)
    errors = [r for r in rows if r.get("status") != "ok"]
    print(f"wrote {table}: {len(rows)} runs, {len(rows) - len(errors)} ok, {len(errors)} failed")
    for r in errors[:10]:
        print(f"  {r['key']}: {r['error']}")
    if plot:
        stem = f"{plot[1]}_vs_{plot[0]}".replace("/", "_")
        try:
            path = plot_columns(table, plot[0], plot[1], table.parent / f"{stem}.png")
        except PwlInputError as exc:
            raise as_option(exc, {"x": "--plot x", "y": "--plot y"}) from None
        print(f"plot: {path}")
    elif args.plot == MAP:
        print(f"plot: {plot_shakedown_map(table, table.parent / 'shakedown_map.png')}")
    return 1 if errors else 0


#: ``--plot`` without columns: the shakedown map.
MAP = "map"


def add_sweep(sub: argparse._SubParsersAction) -> None:
    """Register ``sweep`` on an argparse subparsers object."""
    from pwl.path.limit import HOLD
    p = sub.add_parser("sweep", help="run a grid of small studies (seeds, N, mu, Kt/Kn, amplitude) "
                                     "with dask and write one table",
                       description="Run one packing per point of the grid (cartesian product of the "
                                   "lists), distributed with dask.distributed (pip install pwl[sweep]), "
                                   "and write DIR/table.csv with the report's numbers per run. Each "
                                   "run lives in DIR/runs/<key>/; rerunning skips runs already "
                                   "finished; a failed run is a row with status error. Lists take "
                                   "comma-separated values; --seeds and --disks also ranges a-b. "
                                   "Exit 0 when every run is ok, 1 otherwise.")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="sweep directory")
    p.add_argument("--seeds", default="1", help="seeds, e.g. 1-20 (default 1)")
    p.add_argument("--disks", default="100", help="numbers of disks N (default 100)")
    p.add_argument("--mu", default="0.5", help="disk-disk friction values (default 0.5)")
    p.add_argument("--kt-ratio", default="0.5", help="Kt/Kn values (default 0.5)")
    p.add_argument("--amplitude", default="0.2", help="amplitudes dsig_max/P0 (default 0.2)")
    p.add_argument("--cycles", default="1", help="cycles per run (default 1); with --until settled the most "
                                                 "cycles a run may take")
    p.add_argument("--until", choices=("settled",), default=None,
                   help="settled: stop each run once its cycles repeat themselves for --hold cycles "
                        "(pwl run --until settled)")
    p.add_argument("--hold", type=int, default=None,
                   help=f"with --until settled: cycles the verdict must hold (default {HOLD})")
    p.add_argument("--workers", type=int, default=2,
                   help="LocalCluster worker processes (default 2; ignored with --scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="address of an existing dask scheduler (e.g. tcp://host:8786)")
    p.add_argument("--plot", default=None, metavar="X,Y", nargs="?", const=MAP,
                   help="also write DIR/Y_vs_X.png, a scatter plot of two table columns; without X,Y, "
                        "DIR/shakedown_map.png: each run's verdict (elastic shakedown, alternating plasticity, "
                        "ratcheting, not settled, failed) over amplitude against mu")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_sweep)
