"""The one-way dependency rule of ARCHITECTURE.md, read off the source: no module imports a
higher stage, and no function imports anything but matplotlib, optax or the optional
python-control (so `import espijax` stays light)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "espijax"

#: stage of each top-level unit of the package (ARCHITECTURE.md); a module may import its own stage or lower
STAGES = {
    "_errors": 0,
    "_aot": 0,
    "_artefact": 0,
    "_json": 0,
    "_version": 0,
    "_plot": 0,
    "_config": 0,
    "_random": 0,
    "_read": 0,
    "_limits": 0,
    "model": 1,
    "response": 2,
    "tuning": 3,
    "proof": 3,
    "design": 3,
    "_robust": 4,
    "_sweep": 4,
    "_sweep_model": 4,
    "_sweep_config": 4,
    "_design_sweep": 4,
    "testbed": 4,
    "identification": 4,
    "studies": 5,
    "cli": 5,
    "__init__": 6,
    "__main__": 6,
}


def _unit(path: Path) -> str:
    rel = path.relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imported_units(path: Path, root: Path = PACKAGE) -> set[str]:
    """The package units a module imports (relative imports resolved against its location under ``root``)."""
    tree = ast.parse(path.read_text())
    rel = path.relative_to(root)
    depth = len(rel.parts) - 1  # 0 for espijax/x.py, 1 for espijax/sub/x.py
    units = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            if node.level - 1 < depth:  # within the same subpackage
                continue
            target = (node.module or "").split(".")[0]
            names = [a.name for a in node.names] if not target else [target]
            units.update(n for n in names if n in STAGES)
        elif isinstance(node, ast.ImportFrom | ast.Import):
            mods = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            units.update(m.split(".")[1] for m in mods if m and m.startswith("espijax.") and m.count(".") >= 1)
    return units


MODULES = sorted(PACKAGE.rglob("*.py"))
#: what a function may import: matplotlib (only where a plot is drawn), optax (only where an optimiser
#: is made) and python-control (never a dependency)
OPTIONAL_LOCAL = ("matplotlib", "optax", "control")


@pytest.mark.parametrize("path", MODULES, ids=[str(p.relative_to(PACKAGE)) for p in MODULES])
def test_no_module_imports_a_higher_stage(path):
    unit = _unit(path)
    for other in _imported_units(path):
        assert STAGES[other] <= STAGES[unit], f"{path.relative_to(PACKAGE)} (stage {STAGES[unit]}) imports {other}"


@pytest.mark.parametrize("path", MODULES, ids=[str(p.relative_to(PACKAGE)) for p in MODULES])
def test_no_function_local_imports_but_matplotlib_and_optional_packages(path):
    tree = ast.parse(path.read_text())
    for fn in (n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)):
        for node in ast.walk(fn):
            if isinstance(node, ast.Import | ast.ImportFrom):
                mods = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
                allowed = all(m.startswith(OPTIONAL_LOCAL) for m in mods)
                assert allowed, f"{path.name}:{node.lineno} imports {mods}"


def test_the_rule_catches_an_upward_import(tmp_path):
    # the checker itself: a model module importing tuning (relatively and absolutely) is found
    root = tmp_path / "espijax"
    fake = root / "model" / "_bad.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from ..tuning import optimize\nfrom ._siso import closed_loop\nimport espijax.cli\n")
    assert _imported_units(fake, root) == {"tuning", "cli"}


def test_import_espijax_loads_neither_matplotlib_nor_scipy_nor_optax():
    code = "import sys, espijax; print(sorted(m for m in ('matplotlib', 'scipy', 'optax') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


#: what the proof stage may import: the standard library and espijax's base modules, nothing of JAX
PROOF_ALLOWED = {
    "__future__",
    "dataclasses",
    "decimal",
    "fractions",
    "functools",
    "hashlib",
    "json",
    "math",
    "pathlib",
    "typing",
}


#: the base modules the proof stage may import; each imports the standard library and `_errors` only
PROOF_BASE = {"_errors", "_limits", "_read"}
STDLIB_ALLOWED = PROOF_ALLOWED | {"csv", "io", "os", "stat", "tomllib", "typing"}


@pytest.mark.parametrize("name", sorted(PROOF_BASE))
def test_the_base_modules_the_proof_stage_reads_import_the_standard_library_only(name):
    tree = ast.parse((PACKAGE / f"{name}.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            assert node.module == "_errors", f"{name}.py:{node.lineno} imports .{node.module}"
        elif isinstance(node, ast.Import | ast.ImportFrom):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
            assert all(m.split(".")[0] in STDLIB_ALLOWED for m in mods), f"{name}.py:{node.lineno} imports {mods}"


@pytest.mark.parametrize("path", sorted((PACKAGE / "proof").glob("*.py")), ids=lambda p: p.name)
def test_the_proof_stage_is_independent_of_jax_and_the_float_pipeline(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 1:  # within the proof package
                continue
            if node.level == 2:  # espijax's base: errors and the safe reader only
                assert node.module in PROOF_BASE, f"{path.name}:{node.lineno} imports ..{node.module}"
                continue
            mods = [node.module]
        else:
            continue
        for m in mods:
            assert m.split(".")[0] in PROOF_ALLOWED, f"{path.name}:{node.lineno} imports {m}"
