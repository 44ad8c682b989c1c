"""The README stays a short guide: under 200 lines, no project history (issue numbers, commit ids), the
Quickstart the docs show, and every figure it quotes equal to what the command that measured it
recorded in ``docs/_numbers.json``. And the Quickstart's editable install works from the folder that
holds a clone named ``exo_gym``."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from tests.test_docs import FIGURE, numbers_source, prose

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
MAX_LINES = 200
#: A figure the README quotes: its value (a number, or a name in backticks), then ``<!-- number: KEY -->``
#: naming its key in docs/_numbers.json or the reference results' findings (the pattern `readme` rewrites).
MARKED = numbers_source().MARKED


def quickstart(text: str) -> list[str]:
    """The lines of the first ``bash`` block after the Quickstart heading (what .ci/run runs)."""
    match = re.search(r"^#+ (?:Quickstart|Install)\s*$.*?^```bash\n(.*?)^```", text, re.MULTILINE | re.DOTALL)
    assert match, "no bash block after a Quickstart / Install heading"
    return match.group(1).splitlines()


def test_readme_is_short():
    n = len(README.splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines; keep it under {MAX_LINES} and move detail into docs/"


def test_readme_has_no_history():
    issues = re.findall(r"\b(?:issues?|PR|pull request)\s*#?\d+|(?<![\w&])#\d+\b", README, re.IGNORECASE)
    assert not issues, f"issue numbers in README.md (history goes to CHANGELOG.md): {issues}"
    commits = [w for w in re.findall(r"\b[0-9a-f]{7,40}\b", README) if re.search(r"\d", w) and re.search(r"[a-f]", w)]
    assert not commits, f"commit ids in README.md: {commits}"
    assert not re.search(r"\bbefore (?:issue|commit|the release)\b", README, re.IGNORECASE)


def test_history_checks_catch_history():
    assert re.findall(r"\b(?:issues?|PR|pull request)\s*#?\d+|(?<![\w&])#\d+\b", "see issue 16 and #5", re.IGNORECASE)


def test_quickstart_is_the_docs_install():
    lines = quickstart(README)
    assert len(lines) == 2, lines  # .ci/run runs exactly two lines
    assert quickstart((ROOT / "docs" / "getting-started.md").read_text(encoding="utf-8")) == lines


def test_marker_takes_the_figure_before_it():
    assert MARKED.findall("(2026-12-21<!-- number: date -->, took 1038<!-- number: t --> s, `cbo`<!-- number: m -->)") == [
        ("2026-12-21", "date"), ("1038", "t"), ("`cbo`", "m")]
    assert MARKED.findall("A is *indistinguishable from*<!-- number: v --> B") == [("*indistinguishable from*", "v")]


def test_quoted_figures_match_their_source():
    measured = numbers_source().quoted()  # .ci/run's records and the shipped reference results' findings
    marked = MARKED.findall(README)
    assert marked, "README.md quotes no measured figure (<!-- number: KEY -->)"
    for value, key in marked:
        assert key in measured, (f"README.md quotes {key!r}, which no command has recorded in docs/_numbers.json "
                                 "and no shipped reference file gives")
        assert value.strip("`*") == str(measured[key]), (
            f"README.md says {value} for {key}, its source says {measured[key]}: run "
            "`python docs/numbers_source.py readme`")
    unmarked = FIGURE.findall(prose(MARKED.sub("", README)))
    assert not unmarked, f"figures in README.md without their source (<!-- number: KEY -->): {unmarked}"


def test_the_quoted_winners_curse_is_what_its_interval_shows():
    """The README says the hil track's chosen settings measure better than they truly are: true only while the
    interval it quotes lies above zero."""
    marked = {key: value for value, key in MARKED.findall(README)}
    if "hil_paper_curse_low" not in marked:
        pytest.skip("the README quotes no winner's curse")
    assert float(marked["hil_paper_curse_low"]) > 0, "the quoted interval includes 0: the README's claim is not shown"


def test_quoted_output_is_the_recorded_output():
    match = re.search(r"In the last CI run it printed:\n\n```text\n(.*?)```", README, re.DOTALL)
    assert match, "README.md shows no benchmark output"
    assert match.group(1) == numbers_source().measured().get("quick_report"), (
        "the README's benchmark output is not what .ci/run recorded (docs/_numbers.json quick_report)")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs git and a git checkout")
def test_editable_install_from_the_clones_parent_folder(tmp_path):
    """A clone named exo_gym, installed as the Quickstart says, imports as the package (not as an empty
    namespace package) from the folder that holds it."""
    clone = tmp_path / "exo_gym"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True, timeout=120)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # the dependencies (and pip, setuptools) come from this interpreter's site-packages, as a plain path
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n", encoding="utf-8")
    install = shlex.split(quickstart(README)[1].split("&&")[0])
    assert install[:3] == ["pip", "install", "-e"], install
    args = [str(clone) if a.startswith(".[") else a for a in install[3:]]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run([python, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "-e", *args],
                   check=True, timeout=300, env=env, cwd=tmp_path)
    check = ("import exo_gym, gymnasium as gym; print(exo_gym.__file__); "
             "gym.spec('exo_gym/EnergyShaping-v0')")
    out = subprocess.run([python, "-c", check], check=False, cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).resolve() == (clone / "exo_gym" / "__init__.py").resolve(), out.stdout
