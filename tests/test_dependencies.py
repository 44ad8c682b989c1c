"""Every third-party module the code imports (``import``, ``from ... import`` and the agents'
``require("module", ...)``) comes from a distribution that pyproject.toml declares."""

from __future__ import annotations

import ast
import functools
import re
import sys
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

from .source_tree import ROOT, absolute_imports, nodes, python_files

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

OWN = {"exo_gym", "agents", "tests"}


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared() -> dict[str, set[str]]:
    """Where each declared distribution is listed: "dependencies" or the extras' names."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    out: dict[str, set[str]] = {}
    groups = {"dependencies": project["dependencies"], **project.get("optional-dependencies", {})}
    for group, requirements in groups.items():
        for requirement in requirements:
            name = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", requirement).group(0)
            out.setdefault(_normal(name), set()).add(group)
    return out


@functools.cache
def _imports(folder: str) -> dict[str, str]:
    """Top-level module -> first file importing it, for the third-party modules under ``folder`` (and
    the modules the package code's ``require`` calls name; the tests call it with a missing one)."""
    found: dict[str, str] = {}
    for path in python_files(folder):
        for name in absolute_imports(path):
            _note(found, name, path)
        if folder == "tests":
            continue
        for node in nodes(path):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "require"
                    and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
                _note(found, node.args[0].value, path)
    return found


def _note(found: dict[str, str], name: str, path: Path) -> None:
    top = name.partition(".")[0]
    if top and top not in sys.stdlib_module_names and top not in OWN:
        found.setdefault(top, str(path.relative_to(ROOT)))


@functools.cache
def _distributions() -> dict[str, list[str]]:
    """Top-level module -> the installed distributions providing it (read once: it scans every one)."""
    return packages_distributions()


#: exo_gym modules that may import an extra (lazily, with a fallback when it is missing): the
#: speed benchmark's MuJoCo reference.
OPTIONAL = {"exo_gym/speed.py": {"speed"}}


@pytest.mark.slow
@pytest.mark.parametrize("folder, allowed", [("exo_gym", {"dependencies"}), ("agents", None), ("tests", None)])
def test_every_import_is_declared(folder, allowed):
    """exo_gym needs only the dependencies (but :data:`OPTIONAL`); agents and tests may use the extras
    (imported lazily)."""
    declared, dists = _declared(), _distributions()
    missing = []
    for module, where in _imports(folder).items():
        names = {_normal(d) for d in dists.get(module, [module])}
        groups = set().union(*(declared.get(n, set()) for n in names))
        ok = None if allowed is None else allowed | OPTIONAL.get(where, set())
        if not groups or (ok is not None and not groups & ok):
            missing.append(f"{module} ({where}; distribution {sorted(names)}, declared in {sorted(groups) or 'none'})")
    assert not missing, "imported but not declared in pyproject.toml: " + "; ".join(missing)


def test_the_check_sees_imports():
    assert {"numpy", "numba", "gymnasium", "scipy"} <= set(_imports("exo_gym"))
    assert {"cma", "skopt", "optuna", "stable_baselines3", "threadpoolctl", "distributed"} <= set(_imports("agents"))
