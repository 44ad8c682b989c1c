"""The results page's tables, from the reference files that ship in ``agents/benchmark/reference_data/``.

``docs/conf.py`` calls :func:`write_results` when the docs build: it writes ``_generated/results.md``,
which ``docs/results.md`` includes. Every number on the page comes from a shipped file, through
:func:`agents.benchmark.reference.reference_tables` (the rows ``exo-gym report`` shows as "reference"), and
each table says the preset, command, exo_gym version, commit, seeds (and tasks) it rests on.
``tests/test_results_page.py`` checks the page's numbers against the files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

TITLES = {"optimisers": "Optimisers", "hil": "Human-in-the-loop", "transfer": "Transfer"}


def results_markdown(files: Sequence[Path] | None = None) -> str:
    """The generated part of the results page: per reference file (default: every shipped one; by track, then
    preset), its source and its tables."""
    from agents.benchmark.reference import TRACKS, load_reference, reference_tables, shipped, source_line

    refs = [(path, load_reference(path)) for path in (shipped() if files is None else files)]
    if not refs:
        return "No reference file ships with this release.\n"
    refs.sort(key=lambda pr: (TRACKS.index(pr[1]["track"]), pr[1]["preset"]))
    parts = ["This release ships:\n", *(f"- `{path.name}`: {TITLES[ref['track']].lower()} track, preset {ref['preset']}"
                                        for path, ref in refs), ""]
    for path, ref in refs:
        parts += [f"## {TITLES[ref['track']]}, preset {ref['preset']}\n", source_line(ref, path.name) + "\n",
                  *reference_tables(ref)]
    return "\n".join(parts)


def write_results(folder: Path) -> Path:
    """Write ``folder/results.md`` (unchanged text is not rewritten, so Sphinx keeps its cache)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "results.md"
    text = results_markdown()
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")
    return path
