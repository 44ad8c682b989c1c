"""The repository's Python sources, read and parsed once per test session.

The tests that check the code itself (declared imports, layering, raised exceptions) walk the same files;
each file is read, parsed and walked here once, and every such test reads the cached nodes.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@functools.cache
def python_files(folder: str) -> tuple[Path, ...]:
    """Every ``*.py`` file under ``ROOT / folder``, sorted."""
    return tuple(sorted((ROOT / folder).rglob("*.py")))


@functools.cache
def source(path: Path) -> str:
    """The text of ``path``."""
    return path.read_text()


@functools.cache
def nodes(path: Path) -> tuple[ast.AST, ...]:
    """Every node of ``path``'s syntax tree, in :func:`ast.walk` order."""
    return tuple(ast.walk(ast.parse(source(path), filename=str(path))))


@functools.cache
def absolute_imports(path: Path) -> tuple[str, ...]:
    """The modules ``path`` imports by absolute name (``import a.b`` and ``from a.b import c`` give ``a.b``)."""
    names: list[str] = []
    for node in nodes(path):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.append(node.module or "")
    return tuple(names)
