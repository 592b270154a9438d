"""The tests' prepared packings, stored as files so that every machine tests the same ones.

Why
---
:func:`pwl.build.prepare` minimises by L-BFGS, whose path is chaotic in the last
bits of its dot products; those come from OpenBLAS, whose kernels differ
between CPUs (Haswell and SkylakeX kernels give different packings of 25
disks already).  The solver itself is not sensitive: on one packing the two
kernels give the same events, with loads within 1e-13 P0.  But many tests
check what happens on a given seed (a reversal that keeps a slider, the
branch point of seed 13, the instabilities of 25 disks, seed 7), so the suite
loads its packings from ``tests/packings/`` instead of preparing them.
Tests of :func:`pwl.build.prepare` itself, and property tests over drawn seeds,
still prepare.

Files
-----
One packing JSON file (docs/formats.md) per call, named after its arguments:
``{n}_seed{seed}.json``, with ``_{name}{value}`` per keyword argument in
sorted order (``12_seed5_polydispersity0.1_radius2.0.json``).  They were
written with OpenBLAS's Haswell kernels, on which the seeded expectations
were first established.  A test that asks for a packing that is not stored
fails, unless ``PWL_WRITE_TEST_PACKINGS=1`` is set: then it is prepared and
stored (run with ``OPENBLAS_CORETYPE=Haswell`` too, on x86-64, so that it is
the packing the other stored ones sit beside).

    OPENBLAS_CORETYPE=Haswell python tests/_packings.py [--write]

prepares every stored packing again, says which ones this machine prepares
differently, and with ``--write`` stores those.
"""
from __future__ import annotations

import ast
import os
import sys
from pathlib import Path

import pwl
from pwl.io import packing_to_dict
from pwl.io.packing_json import load_packing, save_packing

STORE = Path(__file__).parent / "packings"

WRITE = "PWL_WRITE_TEST_PACKINGS"  # set to 1: a packing not stored is prepared and stored


def path_of(n: int, seed: int = 1, **kwargs) -> Path:
    """The file of ``pwl.prepare(n, seed=seed, **kwargs)``."""
    extra = "".join(f"_{k}{kwargs[k]!r}" for k in sorted(kwargs))
    return STORE / f"{n}_seed{seed}{extra}.json"


def arguments_of(path: Path) -> tuple[int, int, dict]:
    """``(n, seed, kwargs)`` of a stored file's name (the inverse of :func:`path_of`)."""
    head, *extra = path.stem.split("_")
    n, seed = int(head), int(extra.pop(0).removeprefix("seed"))
    kwargs = {}
    for item in extra:
        name = item.rstrip("0123456789.e-+")
        kwargs[name] = ast.literal_eval(item[len(name):])
    return n, seed, kwargs


def prepared(n: int, seed: int = 1, **kwargs):
    """``pwl.prepare(n, seed=seed, **kwargs)`` as stored in ``tests/packings/``."""
    path = path_of(n, seed, **kwargs)
    if not path.exists():
        if os.environ.get(WRITE) != "1":
            raise FileNotFoundError(
                f"{path.name} is not among the stored test packings: run the test once with "
                f"{WRITE}=1 OPENBLAS_CORETYPE=Haswell to prepare and store it")
        STORE.mkdir(exist_ok=True)
        save_packing(pwl.prepare(n, seed=seed, **kwargs), path)
    return load_packing(path)


def main() -> int:
    """Prepare every stored packing again and say which ones changed."""
    for path in sorted(STORE.glob("*.json")):
        n, seed, kwargs = arguments_of(path)
        fresh = pwl.prepare(n, seed=seed, **kwargs)
        same = packing_to_dict(fresh) == packing_to_dict(load_packing(path))
        print(f"{path.name}: {'same' if same else 'DIFFERENT'}", flush=True)
        if not same and "--write" in sys.argv[1:]:
            save_packing(fresh, path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def spread_sliders(model, status):
    """Frictional closed contacts to make slide, at most one per disk, and
    only between disks (or a disk and a wall) with three or more closed
    frictional contacts each, so that sliding them opens no mechanism (a
    free rotation, a disk on two contacts): shape (k,) contact indices."""
    import numpy as np

    p, used, out = model.packing, set(), []
    rough = np.flatnonzero(model.frictional & (status != 0))
    ends = np.concatenate([p.contacts_i[rough], p.contacts_j[rough][p.contacts_j[rough] >= 0]])
    count = np.bincount(ends, minlength=p.n_disks)
    for a in rough:
        disks = [int(b) for b in (p.contacts_i[a], p.contacts_j[a]) if b >= 0]  # walls are negative
        if not used & set(disks) and min(count[disks]) >= 3:
            out.append(a)
            used |= set(disks)
    return np.array(out, dtype=int)
