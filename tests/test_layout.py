"""The package's layering (pwl/__init__.py and each subpackage's docstring), read from the source with ast.

Layers, lowest first; a module may import its own layer and the layers below it:

0. the top-level modules ``pwl.errors``, ``pwl.tolerances``, ``pwl.version``, ``pwl.progress``;
1. ``pwl.linalg``;
2. ``pwl.system``;
3. ``pwl.io`` and ``pwl.build``;
4. ``pwl.path``;
5. ``pwl.analysis``;
6. ``pwl.validation``;
7. ``pwl.cli``, which nothing else imports (but the ``python -m pwl`` entry point).

On top of the order, ``pwl.linalg`` imports nothing of pwl but ``errors`` and
``tolerances``, and ``pwl.io`` and ``pwl.build`` do not import each other.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "pwl"

RANK = {"pwl.errors": 0, "pwl.tolerances": 0, "pwl.version": 0, "pwl.progress": 0, "pwl.linalg": 1,
        "pwl.system": 2, "pwl.io": 3, "pwl.build": 3, "pwl.path": 4, "pwl.analysis": 5, "pwl.validation": 6,
        "pwl.cli": 7}
#: Modules that are not part of a layer: the public API, which gathers from
#: every layer, and the ``python -m pwl`` entry point.
ENTRY_POINTS = {"pwl", "pwl.__main__"}
LINALG_MAY_IMPORT = {"pwl.errors", "pwl.tolerances"}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(module: str) -> str | None:
    """The layer key of a pwl module (``"pwl.path"`` for ``pwl.path.solver``), None outside pwl."""
    parts = module.split(".")
    if parts[0] != "pwl":
        return None
    if len(parts) == 1:
        return "pwl"
    return ".".join(parts[:2])


def imports_of(source: str, module: str, is_package: bool) -> list[tuple[int, str]]:
    """``(line, imported module)`` of every import statement, relative ones resolved, anywhere in the file."""
    out = []
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target))
            # ``from pwl import analysis`` imports the subpackage pwl.analysis
            if target == "pwl":
                out += [(node.lineno, f"pwl.{a.name}") for a in node.names if f"pwl.{a.name}" in RANK]
    return out


def violations(module: str, imported: list[tuple[int, str]]) -> list[str]:
    """The imports of ``module`` that break the layering (module docstring)."""
    src = layer(module)
    if module in ENTRY_POINTS or src is None:
        return [f"{module}:{line}: imports pwl.cli" for line, target in imported
                if module != "pwl.__main__" and layer(target) == "pwl.cli"]
    bad = []
    for line, target in imported:
        dst = layer(target)
        if dst is None or dst == src:
            continue
        where = f"{module}:{line}: imports {target}"
        if dst == "pwl":
            bad.append(f"{where} (the public API; import the module that defines the name)")
        elif dst not in RANK:
            bad.append(f"{where} (a module outside every layer)")
        elif RANK[dst] > RANK[src]:
            bad.append(f"{where} (layer {dst} is above {src})")
        elif src == "pwl.linalg" and dst not in LINALG_MAY_IMPORT:
            bad.append(f"{where} (pwl.linalg imports only {sorted(LINALG_MAY_IMPORT)})")
        elif {src, dst} == {"pwl.io", "pwl.build"}:
            bad.append(f"{where} (pwl.io and pwl.build are side by side)")
    return bad


def package_imports() -> dict[str, list[tuple[int, str]]]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        name = module_name(path)
        out[name] = imports_of(path.read_text(encoding="utf-8"), name, path.name == "__init__.py")
    return out


def test_every_import_points_down():
    found = [v for name, imported in package_imports().items() for v in violations(name, imported)]
    assert not found, "\n".join(found)


def test_every_module_is_in_a_layer():
    strays = [name for name in package_imports() if name not in ENTRY_POINTS and layer(name) not in RANK]
    assert not strays, f"modules outside every layer: {strays}"


def test_each_subpackage_states_what_it_may_import():
    for sub in (p for p in ROOT.iterdir() if (p / "__init__.py").is_file()):
        doc = ast.get_docstring(ast.parse((sub / "__init__.py").read_text(encoding="utf-8"))) or ""
        assert "May import" in doc, f"pwl/{sub.name}/__init__.py does not say what the layer may import"


@pytest.mark.parametrize("module, source, expected", [
    ("pwl.system.model", "from pwl.path.solver import State", "layer pwl.path is above pwl.system"),
    ("pwl.linalg.factor", "from ..system import model", "layer pwl.system is above pwl.linalg"),
    ("pwl.linalg.lcp", "def f():\n    from pwl.analysis import verify", "layer pwl.analysis is above"),
    ("pwl.system.contacts", "import pwl.cli.main", "layer pwl.cli is above"),
    ("pwl.analysis.verify", "from pwl.cli.args import positive_int", "layer pwl.cli is above"),
    ("pwl.build.prepare", "from pwl.io import save_packing", "side by side"),
    ("pwl.path.runner", "from pwl import prepare", "the public API"),
    ("pwl", "from pwl.cli import main", "imports pwl.cli"),
])
def test_the_checker_sees_each_kind_of_violation(module, source, expected):
    """The rules can fail: each synthetic import breaks one of them."""
    imported = imports_of(source, module, is_package=module == "pwl")
    assert any(expected in v for v in violations(module, imported)), violations(module, imported)


def test_the_checker_allows_imports_down_and_sideways():
    allowed = [("pwl.path.solver", "from pwl.system.model import Model\nfrom .rates import carry"),
               ("pwl.cli.main", "from pwl.analysis.verify import verify_run"),
               ("pwl.linalg.lcp", "from pwl.tolerances import LCP_TOL"),
               ("pwl.__main__", "from pwl.cli.main import main")]
    for module, source in allowed:
        assert violations(module, imports_of(source, module, is_package=False)) == []


def unannotated(source: str, module: str, everything: bool) -> list[str]:
    """Functions of a module without a complete annotation (every parameter but self/cls, and the return).

    ``everything``: every function, nested ones too; else the public ones only: module-level
    functions and methods of module-level classes whose names (and class names) have no leading
    underscore.
    """
    tree = ast.parse(source)
    out = []

    def check(fn: ast.FunctionDef | ast.AsyncFunctionDef, where: str) -> None:
        args = fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs
        if args and args[0].arg in ("self", "cls"):
            args = args[1:]
        args += [a for a in (fn.args.vararg, fn.args.kwarg) if a is not None]
        missing = [a.arg for a in args if a.annotation is None]
        if fn.returns is None and fn.name != "__init__":
            missing.append("return")
        if missing:
            out.append(f"{module}.{where}{fn.name}:{fn.lineno}: {', '.join(missing)}")

    if everything:
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                check(node, "")
        return out
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
            check(node, "")
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and (
                        not item.name.startswith("_") or item.name == "__init__"):
                    check(item, f"{node.name}.")
    return out


def test_public_functions_and_the_numerical_core_are_annotated():
    """Type hints on every public function of pwl, and on every function of pwl.linalg and pwl.path
    (mypy checks them in .ci/run)."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        name = module_name(path)
        if "scripts" in path.parts:  # run inside Yade, by Yade's Python
            continue
        everything = layer(name) in ("pwl.linalg", "pwl.path")
        found += unannotated(path.read_text(encoding="utf-8"), name, everything)
    assert not found, f"{len(found)} functions lack annotations:\n" + "\n".join(found)


def test_the_annotation_check_can_fail():
    src = "def f(a, b: int) -> int:\n    return 1\n\nclass C:\n    def m(self, x: int):\n        pass\n"
    assert unannotated(src, "m", everything=False) == ["m.f:1: a", "m.C.m:5: return"]
    nested = "def _f() -> None:\n    def g(x):\n        pass\n"
    assert unannotated(nested, "m", everything=False) == []
    assert unannotated(nested, "m", everything=True) == ["m.g:2: x, return"]


def test_import_pwl_and_the_help_load_no_numerical_library():
    """``import pwl`` and ``pwl --help`` start without numpy, scipy, networkx or matplotlib
    (the public names are imported on first use): the command line starts at once."""
    import subprocess
    import sys
    heavy = ("numpy", "scipy", "networkx", "matplotlib", "sympy")
    probe = ("import sys\n"
             "{body}\n"
             "print('HEAVY:' + ','.join(m for m in {heavy!r} if m in sys.modules))")
    for body in ("import pwl", "import pwl.cli.main as m\ntry:\n    m.main(['--help'])\nexcept SystemExit:\n    pass"):
        out = subprocess.run([sys.executable, "-c", probe.format(body=body, heavy=heavy)], capture_output=True,
                             text=True, check=True).stdout
        loaded = [line for line in out.splitlines() if line.startswith("HEAVY:")]
        assert loaded == ["HEAVY:"], f"{body!r} imported {loaded}"
    import pwl
    assert pwl.prepare.__module__ == "pwl.build.prepare" and pwl.DEFAULT_TOLERANCES.critical > 0
