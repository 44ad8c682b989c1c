"""The results page quotes the shipped reference files and nothing else: its generated tables hold, for every
row of every file, the numbers recomputed here from the file's runs; each table names the preset, command,
version, commit and seeds it rests on; the page itself types no figure and includes the generated tables."""

from __future__ import annotations

import importlib.util
import re

import numpy as np
import pytest

from agents.benchmark.reference import load_reference, shipped
from agents.benchmark.statistics import bootstrap_ci

from .conftest import ROOT

DOCS = ROOT / "docs"


def _results_source():
    spec = importlib.util.spec_from_file_location("results_source", DOCS / "results_source.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def page() -> str:
    return _results_source().results_markdown()


def _interval(values, statistic: str = "mean") -> str:
    ci = bootstrap_ci(values, statistic)
    return f"{100 * ci.estimate:.1f} [{100 * ci.low:.1f}, {100 * ci.high:.1f}]"


def _rows(page: str, name: str) -> list[str]:
    """The table rows of the page's section of the file ``name``."""
    section = page.split(f"Reference `{name}`", 1)[1].split("\n## ", 1)[0]
    return [line for line in section.splitlines() if line.startswith("| ") and "---" not in line][1:]


@pytest.mark.parametrize("path", shipped(), ids=lambda p: p.name)
def test_every_table_says_what_it_rests_on(page, path):
    ref = load_reference(path)
    head = page.split(f"Reference `{path.name}`", 1)[1].split("\n", 1)[0]
    for fact in (f"preset {ref['preset']}", f"`{ref['commands'][-1]}`", f"exo_gym {ref['exo_gym']}",
                 f"commit `{ref['git_commit']}`", "seeds " + ", ".join(map(str, ref["config"]["seeds"]))):
        assert fact in head, (fact, head)


@pytest.mark.parametrize("path", shipped(), ids=lambda p: p.name)
def test_every_number_on_the_page_is_the_files(page, path):
    ref = load_reference(path)
    expected = []
    if ref["track"] == "optimisers":
        for (s, agent) in sorted({(r["strategy"], r["agent"]) for r in ref["runs"]}):
            runs = [r for r in ref["runs"] if (r["strategy"], r["agent"]) == (s, agent)]
            expected.append(f"| {s} | {agent} | reference | {', '.join(str(r['seed']) for r in runs)} | "
                            f"{_interval({(s, r['seed']): r['final'] for r in runs})} | "
                            f"{_interval([r['feasible_share'] for r in runs])} |")
    elif ref["track"] == "hil":
        k = ref["minutes"].index(float(ref["config"]["minutes"]))
        for (s, agent) in sorted({(r["strategy"], r["agent"]) for r in ref["runs"]}):
            runs = [r for r in ref["runs"] if (r["strategy"], r["agent"]) == (s, agent)]
            expected.append(f"| {s} | {agent} | reference | {', '.join(str(r['seed']) for r in runs)} | "
                            f"{_interval({(s, r['seed']): r['true'][k] for r in runs})} | "
                            f"{_interval([r['measured'][k] for r in runs])} |")
        assert all(f"strategy {s} {100 * v:.1f} %" in page for s, v in ref["optimum"].items())
    else:
        for (s, method) in sorted({(z["strategy"], z["method"]) for z in ref["zero_shot"]}):
            rows = [z for z in ref["zero_shot"] if (z["strategy"], z["method"]) == (s, method)]
            expected.append(f"| {s} | {method} | reference | {len({z['seed'] for z in rows})} x "
                            f"{len({z['task'] for z in rows})} | "
                            f"{_interval({(z['task'], z['seed']): z['regret'] / 100 for z in rows})} | "
                            f"{_interval([float(z['feasible']) for z in rows], 'share')} |")
        for s in ref["config"]["strategies"]:
            oracle = [o["optimum"] for o in ref["oracles"] if o["held_out"] and o["strategy"] == s]
            assert f"strategy {s} {100 * np.mean(oracle):.1f} % (mean of {len(oracle)})" in page
    assert _rows(page, path.name) == expected


def test_the_page_includes_the_generated_tables_and_types_no_figure():
    text = (DOCS / "results.md").read_text(encoding="utf-8")
    assert "```{include} _generated/results.md\n```" in text
    assert not re.search(r"\d+\.\d+ ?%", text)  # a figure would be typed by hand (also tests/test_docs.py)
    assert "results_source.write_results" in (DOCS / "conf.py").read_text(encoding="utf-8")


def test_the_quoted_hil_findings_are_the_shipped_runs_winners_curse():
    """``numbers_source.reference_numbers`` (what the README quotes) recomputed from each hil file's runs: the mean
    of measured − true reduction of each run's final choice, and its interval around that mean."""
    from tests.test_docs import numbers_source

    numbers = numbers_source().reference_numbers()
    hil = [ref for ref in map(load_reference, shipped()) if ref["track"] == "hil"]
    if not hil:
        pytest.skip("no human-in-the-loop reference file ships")
    for ref in hil:
        key = f"hil_{ref['preset']}".replace("-", "_")
        gap = np.array([r["measured"][-1] - r["true"][-1] for r in ref["runs"]])
        assert numbers[f"{key}_curse"] == f"{100 * gap.mean():+.1f}"
        assert float(numbers[f"{key}_curse_low"]) <= float(numbers[f"{key}_curse"]) <= float(numbers[f"{key}_curse_high"])
        assert numbers[f"{key}_runs"] == str(len(ref["runs"]))
        assert numbers[f"{key}_seeds"] == str(len({r["seed"] for r in ref["runs"]}))
