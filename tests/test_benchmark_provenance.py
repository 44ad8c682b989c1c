"""Provenance of a bench invocation: the package version always, the git commit where there is a checkout."""

from __future__ import annotations

import subprocess
from pathlib import Path

import exo_gym
from agents.benchmark import provenance
from agents.benchmark.provenance import NOT_A_CHECKOUT, git_commit, package_versions

ROOT = Path(__file__).resolve().parents[1]


def test_commit_outside_a_checkout_says_unknown(tmp_path):
    assert git_commit(tmp_path) == NOT_A_CHECKOUT


def test_commit_of_a_checkout(tmp_path):
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    (tmp_path / "f").write_text("1")
    git = ["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "add", "f"], check=True)
    subprocess.run([*git, "commit", "-qm", "one"], check=True)
    head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert git_commit(tmp_path) == head
    (tmp_path / "f").write_text("2")
    assert git_commit(tmp_path) == head + "+dirty"


def test_versions_always_name_the_package():
    assert package_versions()["exo_gym"] == exo_gym.__version__


def _checkout_of_exo_gym(root: Path) -> str:
    subprocess.run(["git", "init", "-q", str(root)], check=True)
    (root / "exo_gym").mkdir()
    (root / "exo_gym" / "__init__.py").write_text("")
    (root / "pyproject.toml").write_text("[project]\nname = 'exo_gym'\n")
    git = ["git", "-C", str(root), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "add", "."], check=True)
    subprocess.run([*git, "commit", "-qm", "one"], check=True)
    return subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()


def test_an_installed_package_run_from_inside_a_checkout_finds_its_commit(tmp_path, monkeypatch):
    """A non-editable install runs from site-packages: the working folder's checkout names the commit."""
    head = _checkout_of_exo_gym(tmp_path / "clone")
    (tmp_path / "clone" / "results").mkdir()
    monkeypatch.setattr(provenance, "__file__", str(tmp_path / "site-packages" / "agents" / "benchmark" / "x.py"))
    monkeypatch.chdir(tmp_path / "clone" / "results")
    assert git_commit() == head
    monkeypatch.chdir(tmp_path)  # outside any checkout
    assert git_commit() == NOT_A_CHECKOUT


def test_a_checkout_of_another_project_is_not_exo_gyms(tmp_path, monkeypatch):
    subprocess.run(["git", "init", "-q", str(tmp_path / "other")], check=True)
    monkeypatch.setattr(provenance, "__file__", str(tmp_path / "site-packages" / "agents" / "benchmark" / "x.py"))
    monkeypatch.chdir(tmp_path / "other")
    assert git_commit() == NOT_A_CHECKOUT
