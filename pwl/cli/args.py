"""Argument types and checks shared by the CLI modules (cli, interop_cli, check_cli).

Contract: the ``positive_int`` and ``finite_float`` types raise
``argparse.ArgumentTypeError`` (argparse turns it into exit code 2 with a
one-line message); ``check_writable`` raises :class:`~pwl.errors.PwlInputError`
naming the option before any long work starts; ``as_option`` gives a library
error (which names an argument) the name of the option that set it.
"""
from __future__ import annotations

import argparse
import math
import os
from collections.abc import Mapping

from pwl.errors import PwlInputError

__all__ = ["positive_int", "finite_float", "check_writable", "as_option"]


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
    """Fail early when an output file is a directory, or its directory is missing or not writable.

    Parameters
    ----------
    path : str
        The output file, as the user gave it.
    option : str
        The option that gave it (``"--output"``), which the error names.

    Raises
    ------
    PwlInputError
        Before any work, so that a long computation cannot end on an unwritable path.
    """
    if os.path.isdir(path):
        raise PwlInputError(option, f"{path!r} is a directory", "give a file name, e.g. "
                            f"{os.path.join(path, 'packing.json')}")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise PwlInputError(option, f"directory {parent!r} does not exist", "create it first")
    if not os.access(parent, os.W_OK):
        raise PwlInputError(option, f"directory {parent!r} is not writable", "choose another path")


def as_option(exc: PwlInputError, options: Mapping[str, str]) -> PwlInputError:
    """The error ``exc`` of a library argument, named after the CLI option that set it.

    Parameters
    ----------
    exc : PwlInputError
        A library error whose ``field`` is an argument name (``"seed"``).
    options : mapping of str to str
        Argument name to option name (``{"seed": "--seed"}``), for the
        arguments whose value is the option's, in the same units.

    Returns
    -------
    PwlInputError
        ``exc`` with the option as its field; ``exc`` itself when its field
        is not in ``options`` (a file's field, say).
    """
    if exc.field not in options:
        return exc
    return PwlInputError(options[exc.field], exc.problem, exc.fix)
