"""The documentation site: ``sphinx-build -W`` on docs/ (MyST pages, the numpydoc API reference, the demo's figures).

The build is a slow test (about 20 s: it runs the demo's protocol for the
figures), so .ci/run runs it apart: ``python -m pytest -m slow
tests/test_docs.py``. It needs the ``docs`` extra (``pip install
'.[docs]'``, as .ci/run installs it); without it the test is skipped and
says so. Warnings are errors: a broken
cross-reference, a malformed docstring, or a public function whose docstring
lacks a parameter or its Returns section (docs/conf.py's numpydoc checks)
fails the build.
"""
from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MISSING = [m for m in ("sphinx", "myst_parser", "numpydoc") if importlib.util.find_spec(m) is None]


@pytest.mark.slow
@pytest.mark.skipif(bool(MISSING), reason=f"the docs extra is not installed (no {', '.join(MISSING)}): "
                                          "pip install '.[docs]'")
def test_site_builds_without_warnings(tmp_path):
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                           str(ROOT / "docs"), str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    api = (out / "api.html").read_text(encoding="utf-8")
    for name in ("pwl.run", "pwl.load_run", "pwl.sine", "pwl.Run", "figure_loop"):
        assert f'id="{name}' in api or f'id="pwl.analysis.plots.{name}' in api, name
    figures = (out / "figures.html").read_text(encoding="utf-8")
    assert len(re.findall(r'<img [^>]*src="_images/', figures)) == 5
    for page in ("theory", "algorithm", "cli", "formats", "interop", "validation", "performance", "limitations"):
        assert (out / f"{page}.html").is_file(), page


def test_docs_name_no_file_the_repository_does_not_ship():
    """The pages, the README and the code point at no file outside the repository."""
    for path in [ROOT / "README.md", *ROOT.glob("docs/*.md"), *ROOT.glob("pwl/**/*.py"), *ROOT.glob("proofs/*.py")]:
        text = path.read_text(encoding="utf-8")
        assert "DESIGN.md" not in text and "shared/seeds" not in text, path


def test_readme_is_a_page_for_users():
    """README.md stays short (about 200 lines): the details are in docs/."""
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 210, f"README.md has {len(lines)} lines; move details to docs/"


def test_no_history_in_the_docs_and_the_code():
    """Docs and comments state what is, not how it came to be: no session numbers, issue numbers or
    commit hashes.  Kernel names may stay in performance.md, whose table they describe."""
    pattern = re.compile(r"session|issue [0-9]|[0-9a-f]{7,} \(|haswell|skylake", re.IGNORECASE)
    paths = [ROOT / "README.md", *ROOT.glob("docs/*.md"), *ROOT.glob("pwl/**/*.py"), *ROOT.glob("proofs/*.py")]
    found = []
    for path in paths:
        for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            hit = pattern.search(line.replace("Yade session", "Yade shell"))  # Yade's own word for its shell
            if hit and not (path.name == "performance.md" and hit.group().lower() in ("haswell", "skylake")):
                found.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()}")
    assert not found, "\n".join(found)
