"""The docs cannot rot: every ``python`` code block of README.md and docs/**/*.md is run by sybil, in
order, one namespace per page, unless a ``<!-- skip: next "reason" -->`` marker before it says why not;
every substitution a page uses has a source, and no page types a measured figure by hand.

The Sphinx build itself (warnings as errors, the gallery, the links) runs in ``.ci/run``.
"""

from __future__ import annotations

import importlib.util
import re
import unittest
from pathlib import Path

import pytest
from sybil import Sybil
from sybil.parsers.myst import PythonCodeBlockParser, SkipParser

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted([ROOT / "README.md", *DOCS.glob("**/*.md")])
PAGES = [p for p in PAGES if not any(part.startswith("_") or part == "auto_examples" for part in p.relative_to(ROOT).parts)]


def numbers_source():
    """``docs/numbers_source.py``, the one source of the figures the docs quote."""
    spec = importlib.util.spec_from_file_location("numbers_source", DOCS / "numbers_source.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _page_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


def _has_python(path: Path) -> bool:
    return re.search(r"^```python\s*$", path.read_text(encoding="utf-8"), re.MULTILINE) is not None


#: Pages whose blocks take more than a few seconds, with why: in the slow set only.
SLOW_PAGES = {"docs/tutorials/rl-baseline.md": "imports torch and stable-baselines3 and trains PPO"}


@pytest.mark.parametrize("page", [pytest.param(p, marks=pytest.mark.slow) if _page_id(p) in SLOW_PAGES else p
                                  for p in PAGES if _has_python(p)], ids=_page_id)
def test_code_blocks_run(page, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # a block that writes files writes them here
    document = Sybil(parsers=[PythonCodeBlockParser(), SkipParser()]).parse(page)
    ran, skipped = 0, []
    for example in document:
        try:
            example.evaluate()
        except unittest.SkipTest as reason:
            skipped.append(f"line {example.line}: {reason}")
            continue
        ran += isinstance(example.parsed, str)
    assert ran + len(skipped) > 0, f"{_page_id(page)}: sybil found none of its python blocks"


SKIP = re.compile(r"<!--\s*skip:\s*(\w+)(.*?)-->")


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_skip_says_why(page):
    for action, reason in SKIP.findall(page.read_text(encoding="utf-8")):
        assert action == "next", f"{_page_id(page)}: use 'skip: next \"reason\"' before each block, not {action!r}"
        assert re.fullmatch(r'\s*"[^"]{10,}"\s*', reason), f"{_page_id(page)}: a skip needs a quoted reason: {reason!r}"


def test_every_substitution_has_a_source():
    known = set(numbers_source().substitutions())
    for page in PAGES:
        used = set(re.findall(r"\{\{\s*(\w+)\s*\}\}", page.read_text(encoding="utf-8")))
        assert used <= known, f"{_page_id(page)}: no source for {sorted(used - known)}"


#: A figure with a unit of time, share, torque, mass or length: measured or model figures, which a page
#: must take from docs/numbers_source.py (a substitution), not type.
FIGURE = re.compile(r"(?<![\w.{])\d+(?:\.\d+)?\s?(?:s|ms|min|h|%|N·m|N m|kg|m|m/s|rad|µs)(?![\w/·])")


def prose(text: str) -> str:
    """``text`` without fenced code blocks, inline code, HTML comments, links' targets and substitutions."""
    text = re.sub(r"^(```|~~~).*?^\1\s*$", "", text, flags=re.MULTILINE | re.DOTALL)
    text = re.sub(r"`[^`\n]*`", "", text)
    text = re.sub(r"<!--.*?-->", "", text, flags=re.DOTALL)
    text = re.sub(r"\]\([^)]*\)", "]", text)
    return re.sub(r"\{\{[^}]*\}\}", "", text)


@pytest.mark.parametrize("page", [p for p in PAGES if p.name != "README.md"], ids=_page_id)
def test_no_hand_typed_figures(page):
    found = FIGURE.findall(prose(page.read_text(encoding="utf-8")))
    assert not found, f"{_page_id(page)}: figures typed by hand (use a substitution from docs/numbers_source.py): {found}"


def test_prose_filter_finds_a_figure():
    assert FIGURE.findall(prose("took 113 s, `not 5 s`, {{ x }} s\n```\n7 s\n```\n")) == ["113 s"]
