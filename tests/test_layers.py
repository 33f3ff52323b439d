"""The layer rules of docs/ARCHITECTURE.md that import-linter cannot state.

import-linter (the contracts in pyproject.toml, run by .ci/run) checks the layers, circles
and private *modules*; a private *name* (`from ..synthesis.solver import _helper`) is invisible
to it. Here: a name starting with one underscore, defined in module M, is imported only by
modules inside M's parent package (as import-linter's private_modules rule for modules).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "tsfm_jax"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _absolute(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = importer.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _is_module(name: str) -> bool:
    p = PKG.parent.joinpath(*name.split("."))
    return p.with_suffix(".py").exists() or (p / "__init__.py").exists()


def _is_package(name: str) -> bool:
    return (PKG.parent.joinpath(*name.split(".")) / "__init__.py").exists()


def _outside(importer: str, dotted: str) -> bool:
    """`dotted` (a module, or a name in a module) has a private component the importer
    may not reach: a private module is reachable from its parent package, a private name
    from the package that holds its module."""
    parts = dotted.split(".")
    for i in range(1, len(parts)):
        if not _is_private(parts[i]):
            continue
        holder = ".".join(parts[:i])
        if not _is_module(dotted if i == len(parts) - 1 else ".".join(parts[: i + 1])):
            holder = holder if _is_package(holder) else holder.rsplit(".", 1)[0]  # a name in `holder`
        if not (importer == holder or importer.startswith(holder + ".")):
            return True
    return False


def private_imports(source: str, importer: str, is_package: bool) -> list[str]:
    """'importer -> module.name' for each private module or name that `source` imports from
    outside its reach (see `_outside` and the module docstring)."""
    bad = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            target = _absolute(importer, is_package, node)
            bad += [f"{importer} -> {target}.{a.name}" for a in node.names if _outside(importer, f"{target}.{a.name}")]
        elif isinstance(node, ast.Import):
            bad += [f"{importer} -> {a.name}" for a in node.names if _outside(importer, a.name)]
    return bad


def test_no_private_name_is_imported_across_packages():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        bad += private_imports(path.read_text(), _module_name(path), path.name == "__init__.py")
    assert not bad, "private names imported from outside their package:\n" + "\n".join(bad)


@pytest.mark.parametrize("source, importer, expected", [
    ("from ..plants._base import Cases", "tsfm_jax.refinement.cases", ["tsfm_jax.refinement.cases -> tsfm_jax.plants._base.Cases"]),
    ("from ..synthesis.solver import _run", "tsfm_jax.refinement.api", ["tsfm_jax.refinement.api -> tsfm_jax.synthesis.solver._run"]),
    ("from ..synthesis import _ipm", "tsfm_jax.sim.fixed", ["tsfm_jax.sim.fixed -> tsfm_jax.synthesis._ipm"]),
    ("import tsfm_jax.plants._base", "tsfm_jax.sim.fixed", ["tsfm_jax.sim.fixed -> tsfm_jax.plants._base"]),
    ("from ._base import Cases", "tsfm_jax.plants.road", []),         # inside its own package
    ("from .solver import _run", "tsfm_jax.synthesis.h2", []),
    ("from .._io import write_json", "tsfm_jax.sim.sweep", []),       # the package-wide private modules
    ("from ..plants import Cases", "tsfm_jax.refinement.cases", []),
])
def test_the_private_name_rule_itself(source, importer, expected):
    """The checker flags the imports the rule forbids (and only those)."""
    assert private_imports(source, importer, False) == expected


def test_import_contracts_hold():
    """`lint-imports` (the layers, baselines, private-module and acyclic contracts of
    pyproject.toml) passes; .ci/run runs it too."""
    pytest.importorskip("importlinter")
    r = subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command;"
                        "sys.argv = ['lint-imports', '--no-cache']; lint_imports_command()"],
                       cwd=PKG.parent, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "0 broken" in r.stdout
