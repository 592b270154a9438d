"""Argument types and checks shared by the CLI modules (cli, interop_cli, check_cli).

Contract: the ``positive_int`` and ``finite_float`` types raise
``argparse.ArgumentTypeError`` (argparse turns it into exit code 2 with a
one-line message); ``check_writable`` raises :class:`~pwl.errors.PwlInputError`
naming the option before any long work starts.
"""
from __future__ import annotations

import argparse
import math
import os

from pwl.errors import PwlInputError

__all__ = ["positive_int", "finite_float", "check_writable"]


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {value}")
    return value


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def check_writable(path: str, option: str) -> None:
    """Fail early when an output file's directory is missing or not writable."""
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise PwlInputError(option, f"directory {parent!r} does not exist", "create it first")
    if not os.access(parent, os.W_OK):
        raise PwlInputError(option, f"directory {parent!r} is not writable", "choose another path")
