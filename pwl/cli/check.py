"""``pwl check-reference RUNDIR [--steps N]``: the command of :mod:`pwl.validation.branch`."""
from __future__ import annotations

import argparse

from pwl.cli.args import positive_int
from pwl.validation import MAX_DISKS

__all__ = ["add_check_reference"]


def _cmd_check_reference(args: argparse.Namespace) -> int:
    from pwl.cli.args import as_option
    from pwl.errors import PwlInputError
    from pwl.validation.branch import check_reference
    try:
        result = check_reference(args.rundir, steps=args.steps)
    except PwlInputError as exc:
        raise as_option(exc, {"steps": "--steps"}) from None
    print(result.text())
    return 0 if result.passed else 1


def add_check_reference(sub: argparse._SubParsersAction) -> None:
    """Register ``check-reference`` on an argparse subparsers object."""
    p = sub.add_parser("check-reference",
                       help="rerun a finished small run with the small-step reference and print the "
                            "largest deviation",
                       description="Rerun a finished stress-controlled run (at most "
                                   f"{MAX_DISKS} disks) with the small-step incremental reference "
                                   "(pwl.validation.reference, N fixed steps per segment, no event detection) and "
                                   "print the largest gamma deviation at the reference's grid loads "
                                   "and the grid loads where the sliding count differs away from "
                                   "events. Where the event path leaves a disk in the structure "
                                   "with no load (a branch point: the quasi-static path is not unique "
                                   "beyond it) only the grid loads before it are judged. Exit 0 when "
                                   "the judged deviation is within the kink bound "
                                   "(s_max - s_min) h / 4 + 1e-9 max|gamma| and no judged count "
                                   "differs, 1 otherwise.")
    p.add_argument("rundir", help="run directory written by pwl run -o")
    p.add_argument("--steps", type=positive_int, default=100, metavar="N",
                   help="reference steps per protocol segment (default 100)")
    p.set_defaults(func=_cmd_check_reference)
