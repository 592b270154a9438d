"""Subcommand ``pwl compare RUNDIR DEM.csv``: a DEM run against the exact path.

Contract
--------
:func:`add_compare` registers the subcommand on the subparsers of
:func:`pwl.cli.main.build_parser`; the work is
:func:`pwl.analysis.compare.compare_run`.  It prints the measures and the
files written; a user mistake (a missing column, a bad mapping) is one line
naming the option or the file, exit code 2.  See docs/interop.md.
"""
from __future__ import annotations

import argparse
import math

from pwl.cli.args import finite_float as _float

__all__ = ["add_compare"]


def _pct(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:+.3f} %"


def _num(x: float | None, spec: str = ".4g") -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, spec)


def _cmd_compare(args) -> int:
    from pwl.analysis.compare import compare_run, parse_columns

    columns = parse_columns(args.columns)
    if args.gamma_sign not in (1.0, -1.0):
        from pwl.errors import PwlInputError
        raise PwlInputError("--gamma-sign", f"must be 1 or -1, got {args.gamma_sign:g}",
                            "-1 for a DEM strain with the paper's Eq. 2 sign")
    doc, paths = compare_run(args.rundir, args.dem, args.output, columns, args.period, args.dsig_scale,
                             args.gamma_sign)
    e, s = doc["error"], doc["samples"]
    print(f"{s['compared']} DEM samples compared ({s['outside']} outside the run's times); "
          f"exact peak-to-peak gamma {doc['range']:.6g}")
    print(f"gamma error (DEM - exact) / peak-to-peak: max {_pct(e['max_abs'])}, rms {_pct(e['rms'])}; "
          f"in phase with the load {_pct(e['in_phase'])}, lag {_pct(e['lag'])} "
          f"(delay {_num(e['delay_cycles'], '+.2e')} cycles), offset {_pct(e['offset'])}, "
          f"rest rms {_pct(e['rest_rms'])}")
    p0 = doc["pressure"]
    print(f"at each extremum (the secant stiffness over {100 * doc['window']:g} % of the peak-to-peak load after "
          f"it, in P0 units; Ms that far before and after it):")
    print("   t      dsig/P0   k exact   k DEM   DEM/exact-1   Ms before (exact, DEM)   Ms after (exact, DEM)")
    for r in doc["reversals"]:
        print(f"  {r['t']:5.3f}  {r['dsig'] / p0:+7.3f}  {_num(r['k_exact'] / p0, '9.4g')} "
              f"{_num((r['k_dem'] or math.nan) / p0, '9.4g')}  {_pct(r['k_rel_diff']):>11}   "
              f"{r['ms_exact_before']:.3f}, {_num(r.get('ms_dem_before'), '.3f')}"
              f"              {r['ms_exact_after']:.3f}, {_num(r.get('ms_dem_after'), '.3f')}")
    for c in doc["cycles"]:
        exact = f", exact (cycles.csv) {c['area_exact']:.6g}" if "area_exact" in c else ""
        print(f"cycle {c['cycle']}: loop area DEM {c['area_dem']:.6g}, exact at the DEM's samples "
              f"{c['area_exact_at_samples']:.6g} ({_pct(c['area_rel_diff'])}){exact}")
    for path in paths:
        print(path)
    return 0


def add_compare(sub: argparse._SubParsersAction) -> None:
    """Register ``pwl compare RUNDIR DEM.csv [-o DIR] [--columns MAP] [--period T] ...``."""
    p = sub.add_parser("compare", help="measure a DEM run's departure from the exact quasi-static path",
                       description="Align a DEM time series (t in load cycles, dsig, gamma, optionally Ms) "
                                   "with the run's exact path by load; report the gamma error against t "
                                   "(in units of the exact peak-to-peak gamma, split into the parts in "
                                   "phase with the load and lagging it), the stiffness and Ms after each "
                                   "extremum and the loop area per cycle; write compare.json and the "
                                   "overlay figure (PNG, SVG).")
    p.add_argument("rundir", metavar="RUNDIR", help="run directory written by pwl run")
    p.add_argument("dem", metavar="DEM.csv", help="DEM time series (default columns t, dsig, gamma, ms: "
                                                  "those of pwl/io/scripts/yade_biaxial.py)")
    p.add_argument("-o", "--output", metavar="DIR", help="output directory (default RUNDIR/compare)")
    p.add_argument("--columns", metavar="MAP", default=None,
                   help="the CSV's column names, e.g. t=time,dsig=q,gamma=strain,ms=Ms")
    p.add_argument("--period", type=_float, default=1.0, metavar="T",
                   help="the CSV's time of one load cycle: t = column / T (default 1: t in cycles)")
    p.add_argument("--dsig-scale", type=_float, default=1.0, metavar="S",
                   help="dsig = column x S, e.g. P0 when the CSV holds dsig/P0 (default 1)")
    p.add_argument("--gamma-sign", type=_float, default=1.0, metavar="{1,-1}",
                   help="-1 when the CSV's strain has the paper's Eq. 2 sign (default 1: pwl's)")
    p.set_defaults(func=_cmd_compare)
