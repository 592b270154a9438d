"""What ``import pwl``, ``pwl --help`` and ``pwl verify --quick`` load (never how long they take).

The contract of the start-up (the timings are measured by
``python -m benchmarks.startup``, never here):

* ``import pwl`` and ``pwl --help`` load no third-party module at all: the
  public names are imported on first use and the argument parser is built
  without the subcommands' implementation modules;
* ``pwl verify --quick`` loads numpy and scipy.sparse (the run's model) and
  none of the solver (``pwl.path`` but ``pwl.path.limit``), scipy's
  optimisers, dense or sparse linear algebra, k-d trees, networkx,
  matplotlib or sympy;
* the solver (:mod:`pwl.path.runner`, what ``pwl run`` imports) loads
  neither scipy's optimisers, k-d trees or graph routines, nor networkx,
  matplotlib or sympy: each is imported where a rare branch needs it;
* a public name still works: looking it up imports its module.

Each check runs in a fresh interpreter, so that what this test session has
already imported does not hide an import.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: Third-party packages (top-level names) that ``import pwl`` and ``pwl --help`` must not load.
THIRD_PARTY = {"numpy", "scipy", "networkx", "matplotlib", "sympy", "mpmath", "pandas", "threadpoolctl", "dask"}
#: Modules ``pwl verify --quick`` must not load (each with its submodules).
NOT_FOR_VERIFY = ("scipy.optimize", "scipy.linalg", "scipy.sparse.linalg", "scipy.sparse.csgraph", "scipy.spatial",
                  "networkx", "matplotlib", "sympy", "mpmath", "pandas")

_LOADED = """
import json, sys
{body}
print(json.dumps(sorted(sys.modules)))
"""


def loaded_after(body: str) -> set[str]:
    """``sys.modules`` of a fresh interpreter after it ran ``body`` (stdout of the body is not read)."""
    code = _LOADED.format(body=body)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def _cli(argv: list[str]) -> str:
    """A body that runs ``pwl ARGV`` in-process, its output sent to a buffer, its exit code kept."""
    return ("import contextlib, io\nfrom pwl.cli.main import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    try:\n        code = main({argv!r})\n    except SystemExit as exc:\n        code = exc.code\n"
            "assert code == 0, code")


def third_party(modules: set[str]) -> set[str]:
    return {m for m in modules if m.split(".")[0] in THIRD_PARTY}


def under(modules: set[str], package: str) -> set[str]:
    return {m for m in modules if m == package or m.startswith(package + ".")}


def test_the_probe_sees_an_import():
    """The probe itself: a module imported by the body is reported (else the tests below pass vacuously)."""
    mods = loaded_after("import numpy")
    assert "numpy" in third_party(mods)
    assert not third_party(loaded_after("pass"))


def test_import_pwl_loads_no_third_party_module():
    assert third_party(loaded_after("import pwl")) == set()


def test_help_loads_no_third_party_module():
    mods = loaded_after(_cli(["--help"]))
    assert "pwl.cli.main" in mods
    assert third_party(mods) == set()


@pytest.mark.parametrize("command", ["run", "prepare", "verify", "sweep", "plot", "check-reference"])
def test_subcommand_help_loads_no_third_party_module(command):
    assert third_party(loaded_after(_cli([command, "--help"]))) == set()


def test_public_names_import_their_module_on_use():
    mods = loaded_after("import pwl\nassert callable(pwl.prepare) and callable(pwl.run)\n"
                        "assert pwl.Packing.__module__ == 'pwl.system.packing'")
    assert {"pwl.build.prepare", "pwl.analysis.runs", "pwl.system.packing", "numpy"} <= mods


def test_verify_quick_loads_the_model_only(tmp_path, packing50):
    import pwl
    rundir = tmp_path / "run"
    pwl.run(packing50, amplitude=0.2, cycles=0.5, outdir=rundir)
    mods = loaded_after(_cli(["verify", "--quick", str(rundir)]))
    assert {"pwl.analysis.verify", "pwl.system.model", "numpy", "scipy.sparse"} <= mods
    assert not [m for p in NOT_FOR_VERIFY for m in under(mods, p)]
    assert under(mods, "pwl.path") <= {"pwl.path", "pwl.path.limit"}


def test_the_solver_loads_no_optimiser_graph_or_plotting_module():
    mods = loaded_after("import pwl.path.runner, pwl.io")
    assert {"pwl.path.solver", "pwl.path.rates", "scipy.sparse.linalg"} <= mods
    heavy = ("scipy.optimize", "scipy.spatial", "scipy.sparse.csgraph", "networkx", "matplotlib", "sympy", "mpmath")
    assert not [m for p in heavy for m in under(mods, p)]


def test_verify_quick_still_reads_and_checks_the_protocol(tmp_path, packing50):
    """verify --quick reads the protocol without the solver (RunDir.protocol): a damaged one is still a user error."""
    import pwl
    from pwl.analysis.verify import verify_run
    from pwl.errors import PwlInputError

    rundir = tmp_path / "run"
    pwl.run(packing50, amplitude=0.2, cycles=0.5, outdir=rundir)
    assert verify_run(rundir, recompute=False).ok
    meta = json.loads((rundir / "run.json").read_text())
    del meta["protocol"]["points"]
    (rundir / "run.json").write_text(json.dumps(meta))
    with pytest.raises(PwlInputError, match="run.json.*protocol"):
        verify_run(rundir, recompute=False)
