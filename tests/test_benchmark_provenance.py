"""Provenance of a bench run: the package version always, the git commit where there is a checkout."""

from __future__ import annotations

import subprocess
from pathlib import Path

import exo_gym
from agents.benchmark.runner import UNKNOWN_COMMIT, git_commit, package_versions

ROOT = Path(__file__).resolve().parents[1]


def test_commit_outside_a_checkout_says_unknown(tmp_path):
    assert git_commit(tmp_path) == UNKNOWN_COMMIT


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
