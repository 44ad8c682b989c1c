"""Sphinx configuration of the exo_gym documentation.

Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html`` (warnings are errors in CI).
Every figure quoted in the pages is a MyST substitution from :mod:`numbers_source` (``docs/numbers_source.py``):
constants read from the code at build time, and measured figures from ``docs/_numbers.json``, which
``.ci/run`` writes. The results page's tables come from the shipped reference files (:mod:`results_source`).
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS))

import numbers_source
import results_source

import exo_gym

project = "exo_gym"
author = "exo_gym developers"
copyright = "exo_gym developers, MIT licence"
release = exo_gym.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinxarg.ext",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_generated", "_build", "Thumbs.db", ".DS_Store", "sg_execution_times.rst", "auto_examples/*.ipynb"]
templates_path = ["_templates"]

# MyST: substitutions carry every number; headings get anchors for [text](page.md#anchor) links.
myst_enable_extensions = ["substitution", "colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3
myst_substitutions = numbers_source.substitutions()
numbers_source.write_generated(DOCS / "_generated")
results_source.write_results(DOCS / "_generated")  # the results page's tables, from the shipped reference files

# Internal links: every cross-reference must resolve, except into third-party packages (no intersphinx
# offline: their names are left as text).
nitpicky = True  # unresolved references are errors, on the pages and in the docstrings
nitpick_ignore_regex = [
    (r"py:.*", (r"(numpy|np|gymnasium|gym|pandas|pd|scipy|cma|skopt|optuna|torch|botorch|stable_baselines3|"
                r"sklearn|distributed|dask|matplotlib|h5py|numba|argparse|pathlib|collections|typing|"
                r"typing_extensions|concurrent|sqlite3|logging|threading|multiprocessing|os|io|enum|abc|"
                r"dataclasses|types|datetime|importlib|tqdm)(\..*)?")),
    (r"py:.*", (r"(optional|callable|array-like|array_like|ndarray|NDArray|Self|Any|Callable|Iterable|"
                r"Iterator|Sequence|Mapping|Generator|Path|Literal|TypeVar|ParamSpec|Protocol|Union|T)")),
    (r"py:class", r"(int|float|str|string|bool|bytes|dict|list|tuple|set|object|None|type|function|ModuleType)"),
    (r"py:.*", r".*\._\w+"),  # private names (a public class's private base) have no page
    (r"py:.*", r"(.*\.)?[A-Z]"),  # type variables (T, V)
]

# API reference: generated from the docstrings by autosummary (recursive), so a renamed module follows.
autosummary_generate = True
autosummary_ignore_module_all = True  # every submodule and member, not only __all__
# a package page documents what the package defines, not what it re-exports (no duplicate objects)
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True,
                           "member-order": "bysource", "ignore-module-all": True}
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
autodoc_warningiserror = True

# The gallery: examples/plot_*.py run at every build (their figures are made then); the agent_*.py
# examples are shown, not run (each runs an optimiser for its whole budget).
sphinx_gallery_conf = {
    "examples_dirs": [str(ROOT / "examples")],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"(^|/)_[^/]*\.py$",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "reset_argv": lambda gallery_conf, script_vars: [],
    "abort_on_example_error": True,
    "show_memory": False,
}

html_theme = "furo"
html_title = f"exo_gym {release}"

suppress_warnings = ["config.cache"]  # the gallery's callables in the config are not picklable


def _escape_bars(app, what, name, obj, options, lines: list[str]) -> None:
    """The docstrings write |x| for a magnitude; reST would read it as a substitution. Lines that start
    with "|" or "+" (tables, line blocks) are left alone."""
    for i, line in enumerate(lines):
        if not line.lstrip().startswith(("|", "+")):
            lines[i] = line.replace("|", "\\|")


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _escape_bars)
