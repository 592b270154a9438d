"""Sphinx configuration of pwl's documentation site.

Build it with ``python -m sphinx -W -b html docs docs/_build/html`` after
``pip install '.[docs]'``.  The Markdown pages are read by MyST, the API
reference comes from the numpydoc docstrings of the public API (api.rst),
and the figures of the demo run are drawn at build time into
``docs/_generated/`` (:func:`demo_figures`), so they are always those of the
code being documented.
"""
from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import pwl  # noqa: E402

project = "pwl"
author = "the pwl authors"
copyright = "the pwl authors, MIT license"
release = version = pwl.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_generated/run", "Thumbs.db", ".DS_Store"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc sections give the types
numpydoc_show_class_members = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_title = f"pwl {release}"
html_static_path: list[str] = []

#: The demo's run: the 400-disk packing that ``pwl demo`` prepares (stored in
#: tests/packings/, so that the figures do not depend on the machine's BLAS),
#: cycled twice at dsig = 0.2 P0 sin(2 pi t).
DEMO_PACKING = ROOT / "tests" / "packings" / "400_seed1.json"
FIGURES = HERE / "_generated"


def demo_figures(app: object) -> None:
    """Run the demo's protocol and draw its figures into ``docs/_generated/`` (PNG)."""
    from pwl.analysis import plots

    FIGURES.mkdir(exist_ok=True)
    run = pwl.run(pwl.load_packing(DEMO_PACKING), amplitude=0.2, cycles=2)
    for name, func in plots.FIGURES:
        fig = func(run)
        fig.savefig(FIGURES / f"{name}.png", dpi=110)
    (FIGURES / "summary.txt").write_text(
        f"{run.summary['events']} events, {len(run.pieces)} pieces, energy balance error "
        f"{run.summary['energy_balance_error']:.1e}\n", encoding="utf-8")


def setup(app: object) -> None:
    app.connect("builder-inited", demo_figures)  # type: ignore[attr-defined]

#: numpydoc's checks of every documented object, warnings (so errors under -W):
#: a docstring exists (GL08), documents every parameter (PR01) and no other
#: (PR02), gives each a type (PR04) and has a Returns section where the code
#: returns a value (RT01).
numpydoc_validation_checks = {"GL08", "PR01", "PR02", "PR04", "RT01"}
#: The two classes the user never constructs (pwl.run and pwl.load_run make them).
numpydoc_validation_exclude = {r"^pwl\.Run$", r"^pwl\.Table$"}
