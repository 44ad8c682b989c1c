"""One ``exo-gym`` command: every subcommand listed with one line and its own --help, each dispatched to
the module beside what it drives, and the old ``python -m`` entry points as warning aliases."""

from __future__ import annotations

import importlib
import re
import runpy
import subprocess
import sys

import pytest

from agents.benchmark.cli import COMMANDS, main

from .conftest import ROOT

#: Every subcommand the README names (a missing or an extra one fails the listing test).
SUBCOMMANDS = ("bench", "report", "gait", "speed", "strategies", "tasks", "de-leva", "normative", "scaling")


def _help(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--help"])
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def test_top_level_help_lists_every_subcommand_on_one_line(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    out = _help(capsys, [])
    listing = out.split("\ncommands:\n", 1)[1].splitlines()[1:]  # after the COMMAND line
    rows = [re.fullmatch(r" {4}(\S+) {2,}(\S.*)", line) for line in listing if line.strip()]
    assert all(rows), listing  # no name alone on its line, no wrapped help
    helps = {m.group(1): m.group(2) for m in rows}
    assert tuple(helps) == SUBCOMMANDS
    for name, module in COMMANDS:
        assert helps[name] == importlib.import_module(module).HELP


@pytest.mark.parametrize("argv", [[name] for name in SUBCOMMANDS] + [["tasks", "build"]], ids=" ".join)
def test_every_subcommand_has_help(argv, capsys):
    out = _help(capsys, argv)
    assert out.startswith(f"usage: exo-gym {' '.join(argv)} ")
    assert "``" not in out and ":mod:" not in out and ":func:" not in out  # docstring markup stripped
    assert "options:" in out


def test_subcommands_run_their_modules(capsys):
    assert main(["de-leva"]) == 0
    assert "de Leva male biped for the model's leg length" in capsys.readouterr().out
    assert main(["gait", "--steps", "1"]) == 0
    out = capsys.readouterr().out
    assert "stable" in out and "walk         1/1 steps, ok" in out
    assert main(["strategies", "--budget", "1"]) == 0
    out = capsys.readouterr().out
    assert len(re.findall(r"^strategy \d \( ?\d+ parameters", out, flags=re.MULTILINE)) == 8
    assert "strategy 6 beats the passive gait" in out


@pytest.mark.parametrize(("argv", "flag"), [
    (["gait", "--steps", "0"], "--steps"),
    (["gait", "--slope", "nan"], "--slope"),
    (["speed", "--repeat", "0"], "--repeat"),
    (["strategies", "--budget", "-3"], "--budget"),
    (["scaling", "--strategies", "junk"], "--strategies"),
    (["tasks", "build", "--jobs", "0"], "--jobs"),
    (["tasks", "bild"], "invalid choice: 'bild'"),
])
def test_bad_arguments_are_argparse_errors_naming_the_flag(argv, flag, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert flag in capsys.readouterr().err


def test_one_plus_one_rejects_a_bad_budget():
    from exo_gym.strategies import get_strategy
    from exo_gym.strategy_search import one_plus_one

    for budget in (0, 2.5, True):
        with pytest.raises(ValueError, match="budget"):
            one_plus_one(get_strategy(3), budget)


def test_old_bench_module_is_a_warning_shim():
    from exo_gym import bench, speed, strategy_search

    with pytest.warns(DeprecationWarning, match="exo_gym.strategy_search"):
        from exo_gym.bench import one_plus_one
    assert one_plus_one is strategy_search.one_plus_one
    with pytest.warns(DeprecationWarning, match="exo_gym.speed"):
        assert bench.trial is speed.trial
    with pytest.raises(AttributeError):
        bench.no_such_name  # noqa: B018


def _run_alias(module: str, argv: list[str], monkeypatch) -> int:
    monkeypatch.setattr(sys, "argv", [module, *argv])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    return exit_info.value.code


#: (old module, its arguments, the new command the warning names, what the run prints)
ALIASES = [
    ("exo_gym", ["--steps", "1"], "exo-gym gait", "walk         1/1 steps, ok"),
    ("exo_gym.bench", ["strategies", "--budget", "1"], "exo-gym strategies", "strategy 6 beats the passive gait"),
    ("exo_gym.bench", ["--help"], "exo-gym speed", "usage: exo-gym speed"),
    ("exo_gym.tasks", [], "exo-gym tasks", "suite 'all': "),
    ("exo_gym.tasks_build", ["--help"], "exo-gym tasks build", "usage: exo-gym tasks build"),
    ("exo_gym.anthropometry", [], "exo-gym de-leva", "de Leva male biped"),
    ("agents.benchmark.scaling", ["--help"], "exo-gym scaling", "usage: exo-gym scaling"),
]


@pytest.mark.parametrize(("module", "argv", "new", "printed"),
                         [pytest.param(*a, id=" ".join(["python -m", a[0], *a[1]])) for a in ALIASES])
@pytest.mark.filterwarnings("ignore:.*found in sys.modules after import of package:RuntimeWarning")  # runpy, in-process
def test_old_entry_points_warn_and_still_work(module, argv, new, printed, monkeypatch, capsys):
    with pytest.warns(DeprecationWarning, match=f"`python -m {module}.*` is deprecated .*; use `{new}`"):
        assert _run_alias(module, argv, monkeypatch) == 0
    assert printed in capsys.readouterr().out


def test_an_old_entry_point_warns_under_default_warning_filters():
    """What a script calling ``python -m exo_gym.anthropometry`` sees: the warning on stderr, the output."""
    env_python = [sys.executable, "-m", "exo_gym.anthropometry"]
    r = subprocess.run(env_python, cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    assert "DeprecationWarning: `python -m exo_gym.anthropometry` is deprecated" in r.stderr
    assert "use `exo-gym de-leva`" in r.stderr
    assert r.stdout.startswith("de Leva male biped")


def test_exo_gym_never_imports_agents():
    """The one-way flow: the commands that moved into exo_gym import nothing of the optimiser side."""
    import ast

    offenders = []
    for path in sorted((ROOT / "exo_gym").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else []
            offenders += [f"{path.name}: {n}" for n in names if n == "agents" or n.startswith("agents.")]
    assert not offenders
