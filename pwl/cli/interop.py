"""Subcommands ``pwl equilibrate``, ``pwl import``, ``pwl export`` (interoperability).

Contract
--------
Each ``add_*`` function takes the argparse subparsers object of
:func:`pwl.cli.main.build_parser`, adds its subparser and sets ``func`` to a
function of ``args`` returning an exit code (0).  User mistakes raise
:class:`pwl.errors.PwlInputError` (the CLI prints one line, exit code 2).
See docs/interop.md.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from pwl.cli.args import as_option, check_writable
from pwl.cli.args import finite_float as _float
from pwl.errors import PwlInputError

__all__ = ["add_equilibrate", "add_import", "add_export"]


# ----------------------------------------------------------------------------
# pwl equilibrate
# ----------------------------------------------------------------------------

def _cmd_equilibrate(args) -> int:
    from pwl.build.equilibrate import equilibrate
    from pwl.io import load_packing, save_packing

    check_writable(args.output, "--output")
    packing = load_packing(args.packing)
    out, info = equilibrate(packing, max_displacement=args.max_displacement)
    save_packing(out, args.output)
    print(f"residual before {info['residual_before']:.2e}, after {info['residual_after']:.2e} "
          f"of the mean contact force")
    print(f"largest displacement {info['max_displacement']:.3e} mean radii "
          f"(bound {args.max_displacement:g}), {info['iterations']} Newton step(s), "
          f"{info['opened']} contact(s) opened, {info['closed']} closed, "
          f"rattlers {info['rattlers_before']} -> {info['rattlers_after']}")
    if info["dt_reset"]:
        print(f"note: the equilibrium is frictionless (as pwl prepare's): the tangential "
              f"elongation dt of {info['dt_reset']} contact(s) was reset to 0")
    print(f"wrote {args.output}")
    return 0


def add_equilibrate(sub: argparse._SubParsersAction) -> None:
    """Register ``pwl equilibrate IN.json -o OUT.json [--max-displacement X]``."""
    p = sub.add_parser("equilibrate", help="bring a near-equilibrium packing (e.g. from DEM) to exact equilibrium",
                       description="Newton steps on the contact set of a near-equilibrium packing "
                                   "(frictionless normal springs, same walls and pressure, dt reset "
                                   "to 0); prints the residual before and after and the largest "
                                   "displacement, refuses when it exceeds the bound.")
    p.add_argument("packing", metavar="IN.json", help="packing JSON file")
    p.add_argument("-o", "--output", required=True, metavar="OUT.json", help="equilibrated packing")
    p.add_argument("--max-displacement", type=_float, default=0.05, metavar="X",
                   help="largest displacement allowed, in mean radii (default 0.05)")
    p.set_defaults(func=_cmd_equilibrate)


# ----------------------------------------------------------------------------
# pwl import
# ----------------------------------------------------------------------------

def _detect(path: str) -> str:
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            first = fh.readline()
    except OSError as exc:
        raise PwlInputError(path, f"cannot read the file: {exc.strerror or exc}",
                            "check the path") from None
    return "dump" if first.startswith("ITEM:") else "data"


#: The readers' material arguments and the ``pwl import`` options that set them.
_IMPORT_OPTIONS = {"kn": "--kn", "kt": "--kt", "mu": "--mu", "mu_wall": "--mu-wall", "pressure": "--pressure",
                   "gap_cutoff": "--gap-cutoff"}


def _cmd_import(args) -> int:
    from pwl.io import save_packing
    from pwl.io.lammps import read_lammps_data, read_lammps_dump

    check_writable(args.output, "--output")
    kind = args.format if args.format != "auto" else _detect(args.input)
    reader = read_lammps_dump if kind == "dump" else read_lammps_data
    try:
        packing = reader(args.input, kn=args.kn, kt=args.kt, mu=args.mu, mu_wall=args.mu_wall,
                         pressure=args.pressure, gap_cutoff=args.gap_cutoff)
    except PwlInputError as exc:  # the readers name their arguments; the options set them as given
        raise as_option(exc, _IMPORT_OPTIONS) from None
    save_packing(packing, args.output)
    closed = int((packing.dn < 0).sum())
    print(f"read LAMMPS {kind} {args.input}: {packing.n_disks} disks "
          f"({int(packing.rattler.sum())} rattlers), {closed} closed + "
          f"{packing.n_contacts - closed} open potential contacts, dt = 0")
    print(f"wrote {args.output}; next: pwl equilibrate {args.output} -o EQ.json")
    return 0


def add_import(sub: argparse._SubParsersAction) -> None:
    """Register ``pwl import FILE -o OUT.json --kn .. --kt .. --mu .. --pressure ..``."""
    p = sub.add_parser("import", help="read a LAMMPS data file or dump as a pwl packing",
                       description="Read a 2D LAMMPS packing (data file of atom_style sphere, or a "
                                   "text dump with id x y radius) as a pwl packing: box faces are "
                                   "the four walls, dt = 0, contacts and rattlers computed. "
                                   "See docs/interop.md.")
    p.add_argument("input", metavar="FILE", help="LAMMPS data file or dump")
    p.add_argument("-o", "--output", required=True, metavar="OUT.json")
    p.add_argument("--format", choices=("auto", "data", "dump"), default="auto",
                   help="file kind (default: a dump starts with 'ITEM:')")
    p.add_argument("--kn", type=_float, required=True, help="normal spring constant")
    p.add_argument("--kt", type=_float, required=True, help="tangential spring constant")
    p.add_argument("--mu", type=_float, required=True, help="disk-disk friction coefficient")
    p.add_argument("--mu-wall", type=_float, default=0.0, help="disk-wall friction (default 0)")
    p.add_argument("--pressure", type=_float, required=True, help="confining pressure P0 (force/length)")
    p.add_argument("--gap-cutoff", type=_float, default=0.1,
                   help="potential-contact cutoff on the gap, in mean radii (default 0.1)")
    p.set_defaults(func=_cmd_import)


# ----------------------------------------------------------------------------
# pwl export
# ----------------------------------------------------------------------------

def _load_source(src: str):
    """(packing, state or None, label) of a packing file or a run directory."""
    path = Path(src)
    if path.is_dir():
        from pwl.io import packing_from_dict
        from pwl.io.runlog import load_checkpoint, read_json
        if not (path / "run.json").exists() or not (path / "checkpoint.json").exists():
            raise PwlInputError(src, "is a directory but not a pwl run (no run.json/checkpoint.json)",
                                "give a packing JSON file or a directory written by pwl run -o")
        meta = read_json(path / "run.json")
        try:
            packing = packing_from_dict(meta["packing"])
            arrays, _ = load_checkpoint(path)
        except (KeyError, TypeError, OSError, ValueError) as exc:
            if isinstance(exc, PwlInputError):
                raise
            raise PwlInputError(src, f"run directory is damaged ({type(exc).__name__}: {exc})",
                                "start a new run") from None
        return packing, arrays, "final"
    from pwl.io import load_packing
    return load_packing(path), None, "packing"


def _cmd_export(args) -> int:
    from pwl.io.vtk import write_contacts_csv, write_packing_vtk

    packing, state, label = _load_source(args.source)
    if args.event is not None:
        if state is None:
            raise PwlInputError("--event", "needs a run directory, not a packing file",
                                "give the directory written by pwl run -o")
        from pwl.path.runner import state_at_event
        try:
            st = state_at_event(args.source, args.event)
        except PwlInputError as exc:
            raise as_option(exc, {"event": "--event"}) from None
        state, label = {"u": st.u, "dt": st.dt, "status": st.status, "sgn": st.sgn}, f"event{args.event}"
    outdir = Path(args.output)
    if outdir.exists() and not outdir.is_dir():
        raise PwlInputError("--output", f"{outdir} exists and is not a directory", "choose a directory")
    outdir.mkdir(parents=True, exist_ok=True)
    stem = outdir / (args.name or label)
    d, c = write_packing_vtk(packing, stem, state)
    csv_path = write_contacts_csv(packing, stem.with_name(stem.name + "-contacts.csv"), state)
    print(f"wrote {d}, {c} (legacy VTK, open in ParaView) and {csv_path}")
    return 0


def add_export(sub: argparse._SubParsersAction) -> None:
    """Register ``pwl export RUNDIR-or-PACKING -o DIR [--name NAME]``."""
    p = sub.add_parser("export", help="write VTK files (ParaView) and a contact CSV of a packing or a run",
                       description="Write NAME-disks.vtk, NAME-contacts.vtk (legacy ASCII VTK) and "
                                   "NAME-contacts.csv for a packing file, or for the final "
                                   "checkpoint of a run directory.")
    p.add_argument("source", metavar="RUNDIR-or-PACKING", help="run directory or packing JSON file")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    p.add_argument("--name", default=None,
                   help="file name stem (default 'packing', 'final' for a run's last checkpoint, "
                        "'eventN' with --event)")
    p.add_argument("--event", type=int, default=None, metavar="N",
                   help="export the state right after event N of the run (replays the run up to it)")
    p.set_defaults(func=_cmd_export)
