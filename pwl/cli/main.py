"""Command-line interface: ``pwl <subcommand> ...``.

Contract
--------
Every subcommand validates its arguments, does its work through the public
Python API, prints a short summary on stdout and returns 0.  A user mistake
(:class:`pwl.errors.PwlInputError`: bad file, bad option) prints one line
``pwl: error: <field>: <problem> (<fix>)`` on stderr and returns 2; no
traceback.  Every input is checked before the work it feeds: the field is
the option as typed (``--points``, ``--kt-ratio``; a library error that
names an argument is raised again under its option) and the problem shows
the value in the user's units.  Progress goes to stderr; so does one line
``pwl: note: ...`` where ``pwl report`` or ``pwl plot`` finds no full cycle
in a run (they still write their files and return 0).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from typing import NoReturn

from pwl.cli.args import as_option as _as_option
from pwl.cli.args import check_writable as _check_writable
from pwl.cli.args import finite_float as _finite_float
from pwl.cli.args import positive_int as _positive_int
from pwl.errors import PwlInputError, SolverError
from pwl.tolerances import DEFAULT as DEFAULT_TOLERANCES

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_CHECK_FAILED", "EXIT_USER_ERROR", "EXIT_SAMPLE_FAILED",
           "EXIT_SOLVER", "EXIT_CODES", "RUN_DEFAULTS"]

EXIT_OK = 0
#: ``pwl verify`` found a broken invariant; ``pwl check-reference`` a deviation beyond its bound.
EXIT_CHECK_FAILED = 1
#: A user mistake (bad option, bad or damaged file): one line on stderr, no traceback.
EXIT_USER_ERROR = 2
#: The run ended at the strength of the sample (a logged ``failure``): a result, not an error.
EXIT_SAMPLE_FAILED = 3
#: The solver could not go on (its limits, or a status problem it cannot pass): not a property of the sample.
EXIT_SOLVER = 4
EXIT_OF_FAILURE = {"sample": EXIT_SAMPLE_FAILED, "solver": EXIT_SOLVER}
EXIT_CODES = f"""exit codes:
  {EXIT_OK}    success
  {EXIT_CHECK_FAILED}    pwl verify / check-reference: a check failed
  {EXIT_USER_ERROR}    user error (bad option or file), one line on stderr
  {EXIT_SAMPLE_FAILED}    pwl run: the run ended at the sample's failure (summary.json failure_kind "sample")
  {EXIT_SOLVER}    the solver could not go on (summary.json failure_kind "solver", or it stopped with an error)
  130  interrupted (Ctrl-C); 143 terminated (SIGTERM); a killed run resumes with pwl run --resume"""


#: ``pwl prepare``'s options for the arguments of :func:`pwl.build.prepare.prepare` that they set as given.
_PREPARE_OPTIONS = {"n_disks": "--disks", "seed": "--seed", "pressure": "--pressure", "kn": "--kn",
                    "mu": "--mu", "mu_wall": "--mu-wall", "polydispersity": "--polydispersity",
                    "radius": "--radius", "gap_cutoff": "--gap-cutoff"}


def _cmd_prepare(args) -> int:
    from pwl.build.prepare import format_bytes, peak_memory, prepare
    from pwl.io import save_packing
    from pwl.progress import Progress

    _check_writable(args.output, "--output")
    if os.path.exists(args.output) and not args.force:
        raise PwlInputError("--output", f"{args.output!r} exists", "choose another file, or pass --force to "
                            "replace it")
    if not args.kt_ratio >= 0:  # kt = kt_ratio * kn: checked here, in the user's units
        raise PwlInputError("--kt-ratio", f"must be >= 0, got {args.kt_ratio!r}", "Kt/Kn, e.g. --kt-ratio 0.5")
    bar = Progress("prepare", enabled=not args.quiet)
    n = args.disks
    stages = {"start": f"{n} disks, estimated peak memory {format_bytes(peak_memory(n))}: placing them at random",
              "minimise": f"{n} disks: minimising the enthalpy ({{}} evaluations)",
              "newton": f"{n} disks: Newton polish of the equilibrium (step {{}})",
              "rattlers": f"{n} disks: moving the rattlers off their contacts",
              "contacts": f"{n} disks: listing the potential contacts"}

    def progress(stage, value):
        # the bar shows its first line at once and then one at its rate; a Newton step can take
        # minutes at large N, so the polish's start shows at once too
        text = stages.get(stage, stage)
        bar.update(text.format(value + 1 if stage == "newton" else value), force=stage == "newton" and value == 0)

    t0 = time.perf_counter()
    try:
        packing = prepare(args.disks, args.seed, pressure=args.pressure, kn=args.kn,
                          kt=args.kt_ratio * args.kn, mu=args.mu, mu_wall=args.mu_wall,
                          polydispersity=args.polydispersity, radius=args.radius,
                          gap_cutoff=args.gap_cutoff, progress=progress)
    except PwlInputError as exc:  # raised before any work: the options and the size are checked first
        raise _as_option(exc, _PREPARE_OPTIONS) from None
    bar.close()
    save_packing(packing, args.output)
    closed = int((packing.dn < 0).sum())
    print(f"wrote {args.output}: {packing.n_disks} disks ({int(packing.rattler.sum())} rattlers), "
          f"{closed} closed + {packing.n_contacts - closed} open potential contacts, "
          f"residual {packing.meta['residual']:.2e} of the mean contact force, "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def _add_prepare(sub) -> None:
    p = sub.add_parser("prepare", help="compress N random disks to pressure P0 in exact equilibrium",
                       description="Prepare a packing in exact static equilibrium at pressure P0 "
                                   "(frictionless compression, Newton polish) and write it as JSON.")
    p.add_argument("--disks", type=_positive_int, default=400, help="number of disks (default 400)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--pressure", type=_finite_float, default=1e-3, help="P0 in units of kn (default 1e-3)")
    p.add_argument("--kn", type=_finite_float, default=1.0, help="normal stiffness (default 1)")
    p.add_argument("--kt-ratio", type=_finite_float, default=0.5, help="Kt/Kn (default 0.5)")
    p.add_argument("--mu", type=_finite_float, default=0.5, help="disk-disk friction (default 0.5)")
    p.add_argument("--mu-wall", type=_finite_float, default=0.0, help="disk-wall friction (default 0)")
    p.add_argument("--polydispersity", type=_finite_float, default=0.2,
                   help="radii uniform in [1-p, 1+p] x radius (default 0.2)")
    p.add_argument("--radius", type=_finite_float, default=1.0, help="mean radius (default 1)")
    p.add_argument("--gap-cutoff", type=_finite_float, default=0.1,
                   help="list open pairs with gap below this many mean radii (default 0.1)")
    p.add_argument("-o", "--output", default="packing.json", help="output file (default packing.json)")
    p.add_argument("--force", action="store_true", help="replace the output file if it exists")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_prepare)


def _cmd_info(args) -> int:
    import numpy as np

    from pwl.io import load_packing
    from pwl.path.runner import initial_residual
    from pwl.system.geometry import contact_geometry
    from pwl.system.model import build_model

    packing = load_packing(args.packing)
    rattler = np.asarray(packing.rattler, dtype=bool)
    i, j = packing.contacts_i, packing.contacts_j
    closed = packing.closed
    n_closed = int(closed.sum())
    # coordination: closed contacts (disk-disk counted for both disks, disk-wall
    # once) of each non-rattler disk, averaged over the non-rattlers
    touches = np.zeros(packing.n_disks, dtype=np.int64)
    np.add.at(touches, i[closed], 1)
    pair = closed & (j >= 0)
    np.add.at(touches, j[pair], 1)
    n_live = int((~rattler).sum())
    z = float(touches[~rattler].mean()) if n_live else float("nan")
    box = packing.box
    phi = float(np.pi * np.dot(packing.radii, packing.radii) / (box.lx * box.ly))
    print(f"{args.packing}: {packing.n_disks} disks ({int(rattler.sum())} rattlers), "
          f"{n_closed} closed + {packing.n_contacts - n_closed} open potential contacts")
    print(f"box {box.lx:.6g} x {box.ly:.6g}, packing fraction {phi:.4f}, "
          f"mean coordination of non-rattlers {z:.3f}, pressure {packing.pressure:g}")
    # the residual pwl run checks before it starts: the contact forces as stored (dn, dt)
    try:
        model = build_model(packing, "stress")
    except PwlInputError as exc:
        print(f"residual: none, pwl run refuses this packing ({exc})")
        return 0
    residual = initial_residual(model)
    verdict = "pwl run accepts it" if residual <= DEFAULT_TOLERANCES.equilibrium else "pwl run refuses it"
    print(f"residual {residual:.2e} of the mean contact force {model.force_scale:.3e} (the stored contact "
          f"forces against the walls' loads, as pwl run checks them: {verdict}, "
          f"bound {DEFAULT_TOLERANCES.equilibrium:g})")
    # the stored dn against the gaps of the positions: a packing edited by hand can disagree
    _, dn = contact_geometry(packing.positions, packing.radii, box, i, j)
    drift = float(np.abs(dn - packing.dn).max(initial=0.0)) / float(packing.radii.mean())
    print(f"stored dn against the positions' gaps: largest difference {drift:.2e} of the mean radius")
    return 0


def _add_info(sub) -> None:
    p = sub.add_parser("info", help="summarise a packing file and its force residual",
                       description="Load and validate a packing JSON file, print its size, box, "
                                   "packing fraction, coordination, the equilibrium residual of its "
                                   "stored contact forces (the one pwl run checks before it starts) "
                                   "and how far its stored dn are from the gaps of its positions.")
    p.add_argument("packing", metavar="PACKING", help="packing JSON file")
    p.set_defaults(func=_cmd_info)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr, ``pwl: error: ...``, and exit 2.

    Its subcommand parsers are of the same class (argparse makes them with
    ``type(self)``), so a bad option value of any command reads the same as
    the errors of :class:`pwl.errors.PwlInputError`.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"pwl: error: {message} (usage: {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="pwl", description="Exact event-driven quasi-static solver for frictional disk packings.",
        epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    from pwl.version import __version__
    parser.add_argument("--version", action="version", version=f"pwl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


def _run_progress(bar, protocol, pressure):
    points = protocol.points
    total = sum(abs(b - a) for a, b in zip(points, points[1:]))

    def progress(state):
        seg = min(state.segment, protocol.n_segments)
        done = sum(abs(b - a) for a, b in zip(points[:seg], points[1:seg + 1]))
        if seg < protocol.n_segments:
            done += abs(state.dsig - points[seg])
        bar.update(f"{state.n_events} events, dsig/P0 = {state.dsig / pressure:+.4f}", done / total)
    return progress


def _run_note(bar):
    """The run's ``note``: the progress line says what a long event is doing."""
    return lambda text: bar.update(text, force=True)


def _print_run_summary(outdir, summary, to_strain: float | None = None) -> None:
    c = summary["counts"]
    # an event is one load at which statuses change; each contact that changes there is a row of its own
    changes = sum(c.get(k, 0) for k in ("stick_to_slip", "slip_to_stick", "slip_reversal", "open", "close"))
    print(f"wrote {outdir}: {summary['events']} events, {changes} contact status changes "
          f"({c.get('stick_to_slip', 0)} stick->slip, "
          f"{c.get('slip_to_stick', 0)} slip->stick, {c.get('open', 0)} open, {c.get('close', 0)} close, "
          f"{summary['instabilities']} instabilities"
          + (f", {c['rebalance']} rebalance{'s' * (c['rebalance'] != 1)}" if c.get("rebalance") else "")
          + f"), {summary['pieces']} pieces, "
          f"max residual {summary['max_residual']:.1e}, energy balance {summary['energy_balance_error']:.1e}, "
          f"{summary['seconds']:.2f} s")
    if summary.get("failure"):
        print(f"the run ended early: {summary['failure']}")
    limit = summary.get("limit")
    if limit:
        stopped = (f"; the run stopped there, after {limit['cycles']} complete cycles: the verdict has held for "
                   f"{limit['hold']} cycles (--hold)" if summary.get("stopped") == "settled" else "")
        print(f"verdict: {limit['evidence']}{stopped}")
        if to_strain is not None:
            print(_to_strain_line(limit, to_strain))


def _to_strain_line(limit, target: float) -> str:
    """The ``--to-strain`` line of a run's verdict (summary.json's ``limit``)."""
    from pwl.path.limit import Verdict, cycles_to_strain
    v = Verdict(limit["verdict"], limit["since"], limit["held"], limit["cycles"], limit["hold"],
                increment=limit.get("increment") or {})
    gamma = limit.get("gamma")
    n = None if gamma is None else cycles_to_strain(v, float(gamma), target)
    if n is None:
        return (f"--to-strain {target:g}: no extrapolation (the verdict is {v.verdict}"
                + (", its walls do not advance toward that strain)" if v.verdict == "ratcheting" else ")"))
    return (f"--to-strain {target:g}: {n} more cycles at dgamma = {v.increment['dgamma']:.4g} per cycle "
            f"(from gamma = {float(gamma):.6g}; this holds while the increment stays constant)")


#: Defaults of ``pwl run``'s protocol and solver options.  The parser leaves them None, so
#: that ``--resume``, which takes them from the run directory, can tell a given option.
RUN_DEFAULTS = {"amplitude": 0.2, "cycles": 2.0, "control": "stress", "linear_algebra": "woodbury",
                "wall_force": "initial"}


def _run_option(args, name):
    value = getattr(args, name)
    return RUN_DEFAULTS[name] if value is None else value


def _check_resume_alone(args) -> None:
    """Refuse the options a resume would ignore: it continues with the run directory's own."""
    given = [("PACKING", args.packing), ("--output", args.output), ("--amplitude", args.amplitude),
             ("--cycles", args.cycles), ("--control", args.control), ("--points", args.points),
             ("--linear-algebra", args.linear_algebra), ("--wall-force", args.wall_force), ("--until", args.until),
             ("--max-cycles", args.max_cycles), ("--hold", args.hold)]
    shown = [f"{name} {value:g}" if isinstance(value, float) else f"{name} {value!r}"
             for name, value in given if value is not None]
    if shown:
        raise PwlInputError("--resume", f"a resumed run keeps the packing, protocol and options of its "
                            f"run.json, so {', '.join(shown)} would be ignored",
                            f"drop {'it' if len(shown) == 1 else 'them'}: pwl run --resume {args.resume}")


def _cmd_run(args) -> int:
    from pwl.path.runner import check_outdir, resume, run
    from pwl.path.solver import RunOptions
    from pwl.progress import Progress

    if args.resume:
        from pathlib import Path

        from pwl.path.runner import run_setup
        _check_resume_alone(args)
        packing, proto, _ = run_setup(Path(args.resume))
        bar = Progress("run", enabled=not args.quiet)
        result = resume(args.resume, progress=_run_progress(bar, proto, packing.pressure), keep_rows=False,
                        note=_run_note(bar))
        outdir = args.resume
    else:
        if args.packing is None:
            raise PwlInputError("PACKING", "missing", "give a packing file, or --resume RUNDIR")
        if args.output is None:
            raise PwlInputError("--output", "missing", "give a run directory with -o RUNDIR")
        until = _check_until(args)
        check_outdir(args.output, "--output", f"pwl run --resume {args.output}")
        from pwl.io import load_packing
        packing = load_packing(args.packing)
        proto = _protocol(args, packing.pressure)
        options = RunOptions(linear_algebra=_run_option(args, "linear_algebra"),
                             control=_run_option(args, "control"), wall_force=_run_option(args, "wall_force"))
        bar = Progress("run", enabled=not args.quiet)
        result = run(packing, proto, outdir=args.output, options=options,
                     progress=_run_progress(bar, proto, packing.pressure), keep_rows=False,
                     note=_run_note(bar), until_settled=until)
        outdir = args.output
    bar.close()
    _print_run_summary(outdir, result.summary, args.to_strain)
    return EXIT_OF_FAILURE.get(result.summary.get("failure_kind", ""), EXIT_OK)


#: ``pwl run --until settled``'s protocol length when ``--max-cycles`` is not given.
MAX_CYCLES = 200


def _check_until(args) -> int | None:
    """The ``until_settled`` hold of ``--until``/``--max-cycles``/``--hold``; refuse options that do not go together.

    ``--until settled`` runs the sine of ``--amplitude`` for at most
    ``--max-cycles`` cycles (:data:`MAX_CYCLES`), so ``--cycles`` and
    ``--points`` do not go with it, and ``--max-cycles`` and ``--hold`` need it.
    """
    from pwl.path.limit import HOLD
    if args.until is None:
        for name, value in (("--max-cycles", args.max_cycles), ("--hold", args.hold)):
            if value is not None:
                raise PwlInputError(name, f"{value} is only used with --until settled",
                                    f"add --until settled, or drop {name}")
        return None
    for name, value in (("--cycles", args.cycles), ("--points", args.points)):
        if value is not None:
            raise PwlInputError(name, "does not go with --until settled, which runs the sine of --amplitude for at "
                                "most --max-cycles cycles", f"drop {name}; give the limit as --max-cycles N")
    args.cycles = float(args.max_cycles if args.max_cycles is not None else MAX_CYCLES)
    return int(args.hold if args.hold is not None else HOLD)


def _parse_points(text: str, unit_name: str) -> list[float]:
    """The turning points of ``--points`` as typed, checked one by one; the first must be 0.

    Each error names ``--points``, quotes the text as typed and the item at fault.
    """
    from pwl.system.protocol import PACKING_LOAD
    example = "e.g. --points 0,0.2,-0.2,0"
    if not text.strip():
        raise PwlInputError("--points", f"is empty ({text!r})", f"list the turning points, {example}")
    items = [t.strip() for t in text.split(",")]
    values = []
    for k, item in enumerate(items, start=1):
        if not item:
            raise PwlInputError("--points", f"item {k} of {text!r} is empty", f"separate numbers by single commas, "
                                f"{example}")
        try:
            value = float(item)
        except ValueError:
            raise PwlInputError("--points", f"item {k} of {text!r} is not a number: {item!r}", example) from None
        if not math.isfinite(value):
            raise PwlInputError("--points", f"item {k} of {text!r} is not finite: {item!r}", example)
        values.append(value)
    if len(values) < 2:
        raise PwlInputError("--points", f"needs at least two turning points, got {text!r}", example)
    if values[0] != PACKING_LOAD:
        raise PwlInputError("--points", f"starts at {items[0]!r}, not at 0: the packing is in equilibrium at "
                            f"its prepared load ({unit_name} = 0), where every run starts",
                            f"start the points at 0, e.g. --points 0,{','.join(items)}")
    for k in range(1, len(values)):
        if values[k] == values[k - 1]:
            raise PwlInputError("--points", f"items {k} and {k + 1} of {text!r} are equal ({items[k]!r}): "
                                "each segment must move the load", "list distinct consecutive points")
    return values


def _protocol(args, pressure):
    """The sine of --amplitude/--cycles, or the turning points of --points, checked in the user's units.

    Stress control: loads in units of P0.  Strain control: absolute strains
    ``eps = -dLy/Ly0``.
    """
    from pwl.system.protocol import sine, turning_points
    stress = _run_option(args, "control") == "stress"
    unit = pressure if stress else 1.0
    if args.points is not None:
        points = _parse_points(args.points, "dsig/P0" if stress else "strain")
        return turning_points([x * unit for x in points])
    amplitude = _run_option(args, "amplitude")
    if not amplitude > 0:
        raise PwlInputError("--amplitude", f"must be a positive number, got {amplitude:g}",
                            "e.g. --amplitude 0.2, dsig_max / P0" + ("" if stress else " (a strain here)"))
    try:
        return sine(amplitude * unit, _run_option(args, "cycles"))
    except PwlInputError as exc:
        raise _as_option(exc, {"cycles": "--cycles"}) from None


def _add_run(sub) -> None:
    from pwl.path.limit import HOLD  # no numerical library: pwl --help stays light
    d = RUN_DEFAULTS
    p = sub.add_parser("run", help="follow the exact quasi-static path under a stress- or strain-controlled protocol",
                       description="Follow the exact quasi-static path of a packing under the paper's "
                                   "protocol dsig = A P0 sin(2 pi t) (or the turning points of --points) and "
                                   "write run.json, events.csv, pieces.csv, cycles.csv, summary.json and a "
                                   "checkpoint into a new run directory.")
    p.add_argument("packing", nargs="?", help="packing JSON file (from pwl prepare)")
    p.add_argument("--amplitude", type=_finite_float, default=None,
                   help=f"A = dsig_max / P0 (default {d['amplitude']:g}); under --control strain the strain amplitude")
    p.add_argument("--cycles", type=_finite_float, default=None,
                   help=f"number of cycles, a multiple of 0.25 (default {d['cycles']:g})")
    p.add_argument("--control", choices=("stress", "strain"), default=None,
                   help="stress: loads in units of P0 (the paper, default); strain: the top wall's axial "
                        "strain -dLy/Ly0 is prescribed, so a run can pass a stress peak")
    p.add_argument("--points", help="turning points instead of the sine, comma separated, starting at 0 "
                                    "(units of P0, or strains under --control strain)")
    p.add_argument("--linear-algebra", choices=("woodbury", "refactor"), default=None,
                   help="low-rank updates (default) or refactor at every change (reference)")
    p.add_argument("--wall-force", choices=("initial", "current"), default=None,
                   help="initial: the walls' loads P0 Ly0, Lx0 (P0 + dsig) on the prepared box (the paper's "
                        "linearised Eq. 1, default); current: P0 on the current box to first order, a load "
                        "stiffness P0 between the wall dofs (docs/theory.md; stress control only)")
    p.add_argument("--until", choices=("settled",), default=None,
                   help="settled: stop once the cycles have repeated themselves (elastic shakedown, alternating "
                        "plasticity or ratcheting, docs/cycles.md) for --hold cycles, or at --max-cycles")
    p.add_argument("--max-cycles", type=_positive_int, default=None,
                   help=f"with --until settled: the most cycles to run (default {MAX_CYCLES})")
    p.add_argument("--hold", type=_positive_int, default=None,
                   help="with --until settled: how many cycles in a row must repeat the one before them "
                        f"(default {HOLD})")
    p.add_argument("--to-strain", type=_finite_float, default=None, metavar="GAMMA",
                   help="for a ratcheting run, print how many more cycles its increment per cycle takes to "
                        "reach the strain GAMMA")
    p.add_argument("-o", "--output", help="run directory to create (new or empty)")
    p.add_argument("--resume", metavar="RUNDIR",
                   help="continue a killed run from its checkpoint (with its own packing, protocol and options)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_run)


def _cmd_verify(args) -> int:
    from pwl.analysis.verify import verify_run
    report = verify_run(args.rundir, recompute=not args.quick)
    for name, ok, detail in report.checks:
        print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}")
    if not report.ok:
        print(f"pwl verify: first failure: {report.first_failure}", file=sys.stderr)
        return 1
    print("all invariants hold")
    return 0


def _add_verify(sub) -> None:
    p = sub.add_parser("verify", help="recompute a run's invariants from its checkpoint and logs",
                       description="Check the logs' SHA-256 records, equilibrium, Fn >= 0 and Fs >= 0, "
                                   "Vs >= 0, monotone dissipation, energy balance, Eq. 30, the logs' "
                                   "structure and cycles.csv in a run directory, and rerun the path to "
                                   "compare every logged value with its recomputation.")
    p.add_argument("rundir", help="run directory written by pwl run")
    p.add_argument("--quick", action="store_true",
                   help="skip the rerun (the `recomputed` check), which costs the run's time again")
    p.set_defaults(func=_cmd_verify)


def _cmd_demo(args) -> int:
    import os

    from pwl.build.prepare import prepare
    from pwl.io import save_packing
    from pwl.path.runner import check_outdir, run
    from pwl.progress import Progress
    from pwl.system.protocol import sine

    out = args.output
    if os.path.exists(os.path.join(out, "run", "run.json")):
        raise PwlInputError(out, "already holds a demo run", "choose a new directory with -o")
    check_outdir(os.path.join(out, "run"), "--output", f"pwl run --resume {os.path.join(out, 'run')}")
    try:
        sine(1.0, args.cycles)  # a bad --cycles is a usage error before the preparation
    except PwlInputError as exc:
        raise _as_option(exc, {"cycles": "--cycles"}) from None
    os.makedirs(out, exist_ok=True)
    bar = Progress("demo", enabled=not args.quiet)
    packing = prepare(400, 1, progress=lambda stage, v: bar.update(f"prepare: {stage}"))
    save_packing(packing, os.path.join(out, "packing.json"))
    proto = sine(0.2 * packing.pressure, args.cycles)
    result = run(packing, proto, outdir=os.path.join(out, "run"),
                 progress=_run_progress(bar, proto, packing.pressure), note=_run_note(bar))
    bar.close()
    print(f"prepared {os.path.join(out, 'packing.json')}: 400 disks at P0 = 1e-3 Kn "
          f"(residual {packing.meta['residual']:.1e})")
    _print_run_summary(os.path.join(out, "run"), result.summary)
    from pwl.analysis.verify import verify_run
    report = verify_run(os.path.join(out, "run"))
    print("pwl verify:", "all invariants hold" if report.ok else f"FAILED: {report.first_failure}")
    from pwl.analysis.plots import plot_run
    files = plot_run(os.path.join(out, "run"))
    print(f"figures: {os.path.dirname(str(files[0]))}/ ({len(files)} files)")
    from pwl.analysis.report import write_report
    print(f"report: {write_report(os.path.join(out, 'run'))}")
    if not report.ok:
        return EXIT_CHECK_FAILED
    code = EXIT_OF_FAILURE.get(result.summary.get("failure_kind", ""), EXIT_OK)
    if code != EXIT_OK:
        print(f"pwl demo: the run ended early (exit {code}, see pwl --help)")
    return code


def _add_demo(sub) -> None:
    p = sub.add_parser("demo", help="the paper's study on built-in defaults: prepare, cycle, verify, plot, report",
                       description="Prepare the default 400-disk packing, run dsig = 0.2 P0 sin(2 pi t), "
                                   "verify the run's invariants and draw the paper's figures.")
    p.add_argument("-o", "--output", default="pwl-demo", help="output directory (default pwl-demo)")
    p.add_argument("--cycles", type=_finite_float, default=2.0, help="cycles (default 2)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_demo)


def _cmd_proofs(args) -> int:
    if args.tie:
        from pwl.system.protocol import sine
        try:
            sine(1.0, args.cycles)  # a bad --cycles is a usage error before the long work
        except PwlInputError as exc:
            raise _as_option(exc, {"cycles": "--cycles"}) from None
    try:
        import proofs.__main__ as proofs_main
    except ImportError as exc:
        print(f"pwl proofs: the proofs package is not importable ({exc})", file=sys.stderr)
        return 1
    failed = proofs_main.main([]) != 0
    if args.tie:
        from proofs import tie
        results = tie.check(disks=args.disks, seed=args.seed, cycles=args.cycles,
                            min_events=args.min_events)
        bad = sum(not ok for _, ok, _ in results)
        for label, ok, text in results:
            print(f"{'PASS' if ok else 'FAIL'}  {'tie':8s} {label}: {text}")
        print(f"tie: {len(results) - bad}/{len(results)} passed" + (f", {bad} FAILED" if bad else ""))
        failed = failed or bad > 0
    return 1 if failed else 0


def _add_proofs(sub) -> None:
    p = sub.add_parser("proofs", help="run the symbolic derivations of proofs/ (one verdict per equation)",
                       description="Run every sympy derivation of proofs/ in-process (as python -m "
                                   "proofs) and print one PASS/FAIL line per equation; with --tie "
                                   "also tie the proved Eq. 30 and exact stiffness change to the "
                                   "logged values of a fresh run. Exit 0 iff everything passes.")
    p.add_argument("--tie", action="store_true",
                   help="also run proofs.tie on a prepared packing (about 5-15 s at 100 disks)")
    p.add_argument("--disks", type=_positive_int, default=100, help="--tie: number of disks (default 100)")
    p.add_argument("--seed", type=int, default=1, help="--tie: packing seed (default 1)")
    p.add_argument("--cycles", type=_finite_float, default=1.0, help="--tie: cycles (default 1)")
    p.add_argument("--min-events", type=int, default=10,
                   help="--tie: fewest single-change stick->slip events to compare (default 10)")
    p.set_defaults(func=_cmd_proofs)


def _note_cycle(rundir) -> None:
    """One ``pwl: note:`` line on stderr when the run has no full cycle (its loop figures use every piece)."""
    from pwl.analysis.plots import cycle_note
    from pwl.analysis.rundir import load_run
    note = cycle_note(load_run(rundir))
    if note:
        print(f"pwl: note: {note}", file=sys.stderr)


def _cmd_plot(args) -> int:
    from pathlib import Path

    from pwl.analysis.plots import figure_cycles, plot_run
    try:
        files = plot_run(args.rundir, args.output, events=args.event, extrema=args.extrema)
    except PwlInputError as exc:
        raise _as_option(exc, {"event": "--event"}) from None
    outdir = Path(args.output) if args.output is not None else Path(args.rundir) / "figures"
    for path in files + figure_cycles(args.rundir, outdir / "cycles"):
        print(path)
    _note_cycle(args.rundir)
    return 0


def _add_plot(sub) -> None:
    p = sub.add_parser("plot", help="draw a run's figures (Figures 1-3, stiffness, packing, cycles) as PNG and SVG",
                       description="Read a run directory and write the paper's Figures 1-3, the "
                                   "stiffness plots, a picture of the packing's force network and the "
                                   "cycles (drift, dissipation and state distance per cycle, the limit "
                                   "marked) (PNG and SVG) into RUNDIR/figures, or the directory of -o.")
    p.add_argument("rundir", metavar="RUNDIR", help="run directory written by pwl run")
    p.add_argument("-o", "--output", metavar="DIR", help="output directory (default RUNDIR/figures)")
    p.add_argument("--event", type=int, action="append", default=[], metavar="N",
                   help="also draw the packing right after event N (repeatable; replays the run)")
    p.add_argument("--extrema", action="store_true",
                   help="also draw the packing at every reversal (the extrema of dsig)")
    p.set_defaults(func=_cmd_plot)


def _cmd_report(args) -> int:
    from pwl.analysis.report import write_report
    path = write_report(args.rundir, args.eps, args.to_strain)
    print(path)
    print(path.with_name("report.json"))
    _note_cycle(args.rundir)
    return 0


def _add_report(sub) -> None:
    p = sub.add_parser("report", help="measure the paper's quantitative claims on a run (report.md, report.json)",
                       description="Measure the loop symmetry, parabola fits, stiffness, Ms at reversals, "
                                   "softening/hardening fractions, energy per cycle, a DEM-style Ms and the "
                                   "cycles (the verdict: shakedown, alternating plasticity, ratcheting, and "
                                   "the first and limit loops side by side) on a run directory; write "
                                   "RUNDIR/report.md and RUNDIR/report.json.")
    p.add_argument("rundir", metavar="RUNDIR", help="run directory written by pwl run")
    p.add_argument("--eps", type=_finite_float, default=None,
                   help="DEM threshold: count a contact as sliding if Fs < eps x mean contact force")
    p.add_argument("--to-strain", type=_finite_float, default=None, metavar="GAMMA",
                   help="for a ratcheting run, how many more cycles its increment per cycle takes to reach the "
                        "strain GAMMA (section Cycles)")
    p.set_defaults(func=_cmd_report)


def _add_interop(sub) -> None:
    from pwl.cli.check import add_check_reference
    from pwl.cli.compare import add_compare
    from pwl.cli.interop import add_equilibrate, add_export, add_import
    from pwl.cli.sweep import add_sweep
    for add in (add_sweep, add_equilibrate, add_import, add_export, add_check_reference, add_compare):
        add(sub)


_SUBCOMMANDS = [_add_demo, _add_prepare, _add_info, _add_run, _add_verify, _add_proofs, _add_plot,
                _add_report, _add_interop]


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except PwlInputError as exc:
        print(f"pwl: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"pwl: the solver stopped: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except KeyboardInterrupt:
        print("pwl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
