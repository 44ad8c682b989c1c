"""One ``exo-gym`` command line (:mod:`agents.cli`): every command one module listed on one line with its
own --help (defaults shown, no issue numbers), --version, -v logging, the mapping of errors to exit
statuses, broken pipes handled as Unix tools do, and the layering (nothing imports the CLI)."""

from __future__ import annotations

import argparse
import ast
import importlib
import json
import logging
import re
import subprocess
import sys

import pytest

import agents.cli
import agents.cli.de_leva
import agents.cli.tasks_build
from agents.cli import COMMANDS, build_parser, main
from exo_gym._version import __version__
from exo_gym.errors import ArgumentError

from .source_tree import ROOT, absolute_imports, nodes, python_files, source

#: Every command the README names (a missing or an extra one fails the listing test).
NAMES = ("bench", "report", "reference", "store", "gait", "speed", "strategies", "tasks", "de-leva", "normative", "scaling",
         "skopt-compare")
#: ``exo-gym`` run in a fresh interpreter on this tree (the installed console script may be older).
EXO_GYM = [sys.executable, "-c", "import sys; from agents.cli import main; sys.exit(main())"]


def _help(capsys, argv: list[str]) -> str:
    assert main([*argv, "--help"]) == 0
    return capsys.readouterr().out


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def _all_parsers() -> list[argparse.ArgumentParser]:
    out, todo = [], [build_parser()]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += [sub for a in p._actions if isinstance(a, argparse._SubParsersAction) for sub in a.choices.values()]
    return out


def test_top_level_help_lists_every_command_on_one_line(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    out = _help(capsys, [])
    listing = out.split("\ncommands:\n", 1)[1].splitlines()[1:]  # after the COMMAND line
    rows = [re.fullmatch(r" {4}(\S+) {2,}(\S.*)", line) for line in listing if line.strip()]
    assert all(rows), listing  # no name alone on its line, no wrapped help
    helps = {m.group(1): m.group(2) for m in rows}
    assert tuple(helps) == NAMES
    for module_name in COMMANDS:
        module = importlib.import_module(f"agents.cli.{module_name}")
        assert helps[module.NAME] == module.HELP
        assert module_name == module.NAME.replace("-", "_")  # one name per concept: the module is the command


@pytest.mark.parametrize("argv", [[name] for name in NAMES] + [["tasks", "build"], ["reference", "list"], ["reference", "build"]], ids=" ".join)
def test_every_command_has_help_without_markup_or_issue_numbers(argv, capsys):
    out = _help(capsys, argv)
    assert out.startswith(f"usage: exo-gym {' '.join(argv)} ")
    assert "``" not in out and ":mod:" not in out and ":func:" not in out  # docstring markup stripped
    assert "options:" in out and "--verbose" in out
    assert not re.search(r"\bissues? #?\d+|#\d+", out, flags=re.IGNORECASE), out


def test_every_default_is_shown_in_the_help():
    """An option with a default other than None/False (argparse's "not given") shows it in its help line."""
    checked = 0
    for parser in _all_parsers():
        formatter = parser._get_formatter()
        for action in parser._actions:
            if not action.option_strings or action.default is None or action.default is False or \
                    isinstance(action, (argparse._HelpAction, argparse._VersionAction, argparse._CountAction)):
                continue
            text = formatter._expand_help(action) if action.help else ""
            assert text.count("(default") == 1, (parser.prog, action.dest, text)  # shown once
            if "(default" not in (action.help or ""):  # else the help says it in its own words
                shown = ",".join(map(str, action.default)) if isinstance(action.default, (tuple, list)) else \
                    action.default
                assert f"(default: {shown})" in text, (parser.prog, action.dest, text)
            checked += 1
    assert checked > 15


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"exo-gym {__version__}\n"


def test_commands_run_their_library_calls(capsys):
    assert main(["de-leva"]) == 0
    assert capsys.readouterr().out.startswith("de Leva male biped for the model's leg length")
    assert main(["gait", "--steps", "1"]) == 0
    out = capsys.readouterr().out
    assert "stable" in out and "walk         1/1 steps, ok" in out
    assert main(["strategies", "--budget", "1"]) == 0
    out = capsys.readouterr().out
    assert len(re.findall(r"^strategy \d \( ?\d+ parameters", out, flags=re.MULTILINE)) == 8
    assert "strategy 6 beats the passive gait" in out


def test_tasks_suite_prints_that_suite_only(capsys):
    assert main(["tasks", "--suite", "paper"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("suite 'paper': ")
    assert re.findall(r"^suite '(\w+)'", out, flags=re.MULTILINE) == ["paper"]
    assert main(["tasks", "--suite", "paper,slopes"]) == 0
    assert re.findall(r"^suite '(\w+)'", capsys.readouterr().out, flags=re.MULTILINE) == ["paper", "slopes"]
    assert main(["tasks", "--suite", "hills"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("exo-gym tasks: error: unknown suite 'hills'; known: ") and err.count("\n") == 1
    assert main(["tasks", "--spread", "--suite", "paper,slopes"]) == 2
    assert "--spread takes one suite" in capsys.readouterr().err


def _raising(exc: BaseException):
    def run(args: argparse.Namespace) -> int:
        raise exc

    return run


def test_errors_map_to_exit_statuses(monkeypatch, capsys):
    monkeypatch.setattr(agents.cli.de_leva, "run", _raising(ArgumentError("no such thing")))
    assert main(["de-leva"]) == 2
    assert capsys.readouterr().err == "exo-gym de-leva: error: no such thing\n"
    monkeypatch.setattr(agents.cli.tasks_build, "run", _raising(ArgumentError("two\nlines")))
    assert main(["tasks", "build"]) == 2
    assert capsys.readouterr().err == "exo-gym tasks build: error: two lines\n"  # the sub-command named, one line
    monkeypatch.setattr(agents.cli.de_leva, "run", _raising(KeyboardInterrupt()))
    assert main(["de-leva"]) == 130
    assert capsys.readouterr().err == "exo-gym de-leva: interrupted\n"
    monkeypatch.setattr(agents.cli.de_leva, "run", _raising(ZeroDivisionError("a bug")))
    with pytest.raises(ZeroDivisionError):  # anything else is a bug: its traceback is kept
        main(["de-leva"])


class _ClosedPipe:
    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_broken_pipe_is_a_quiet_exit(monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["de-leva"]) == agents.cli.EXIT_BROKEN_PIPE == 141
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_tasks_into_a_closed_pipe_exits_quietly():
    """``exo-gym tasks | head -1``: the reader is gone before the table is written; no traceback."""
    proc = subprocess.Popen([*EXO_GYM, "tasks"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader exits at once: every write of the table hits a closed pipe
    _, err = proc.communicate(timeout=300)
    assert err == b"" and proc.returncode == 141


@pytest.mark.slow
def test_tasks_piped_into_head(tmp_path):
    r = subprocess.run(f"{subprocess.list2cmdline(EXO_GYM)} tasks | head -1", shell=True, cwd=ROOT,
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.stdout.startswith("suite 'paper': ") and r.stdout.count("\n") == 1
    assert r.stderr == "" and r.returncode == 0


@pytest.mark.parametrize(("flags", "level"), [([], None), (["-v"], logging.INFO), (["-vv"], logging.DEBUG)])
def test_verbose_sets_the_package_loggers(flags, level, monkeypatch):
    for name in ("exo_gym", "agents"):
        monkeypatch.setattr(logging.getLogger(name), "level", logging.NOTSET)
    assert main([*flags, "de-leva"]) == 0
    assert main(["de-leva", *flags]) == 0  # after the command too
    for name in ("exo_gym", "agents"):
        assert logging.getLogger(name).level == (level or logging.NOTSET)
    main(["de-leva"])  # no handler left behind


def test_one_plus_one_rejects_a_bad_budget():
    from exo_gym.strategies import get_strategy
    from exo_gym.strategy_search import one_plus_one

    for budget in (0, 2.5, True):
        with pytest.raises(ArgumentError, match="budget"):
            one_plus_one(get_strategy(3), budget)


@pytest.mark.slow
def test_layers_exo_gym_never_imports_agents_and_nothing_imports_the_cli():
    offenders = []
    for path in python_files("exo_gym"):
        offenders += [f"{path.name}: {n}" for n in absolute_imports(path) if n == "agents" or n.startswith("agents.")]
        offenders += [f"{path.name}: argparse" for n in absolute_imports(path) if n == "argparse"]  # the CLI's
    for path in python_files("agents"):
        if "cli" not in path.relative_to(ROOT / "agents").parts[:1]:
            offenders += [f"{path.name}: {n}" for n in absolute_imports(path)
                          if n == "agents.cli" or n.startswith("agents.cli.")]
    assert not offenders


def test_no_old_entry_points():
    """One way in: the old ``python -m`` aliases are gone, the console script is agents.cli:main."""
    for name in ("__main__", "bench", "command_line", "gait_cli", "normative_cli"):
        assert not (ROOT / "exo_gym" / f"{name}.py").exists(), name
    for path in [*python_files("exo_gym"), *python_files("agents")]:
        assert 'if __name__ == "__main__"' not in source(path), path
    assert 'exo-gym = "agents.cli:main"' in (ROOT / "pyproject.toml").read_text()


#: Built-in exceptions the package must not raise directly (it raises exo_gym.errors classes).
BUILTIN = {"ValueError", "TypeError", "RuntimeError", "SystemExit", "KeyError", "ImportError", "Exception"}


def test_every_raise_uses_the_package_exceptions():
    offenders = []
    for path in [*python_files("exo_gym"), *python_files("agents")]:
        for node in nodes(path):
            if isinstance(node, ast.Raise) and node.exc is not None:
                target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(target, ast.Name) and target.id in BUILTIN:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}: {target.id}")
    assert not offenders


def test_scaling_and_skopt_compare_adapters_print_what_the_library_returns(monkeypatch, capsys, tmp_path):
    """The two benchmark-speed commands over stand-ins of their (minutes-long) library calls."""
    from agents.benchmark import scaling, skopt_compare

    seen = {}

    def fake_scaling(cells):
        seen["cells"] = cells
        return {"wall_1": 10.0, "wall_2": 5.5, "speedup": 10.0 / 5.5}

    def fake_compare(*arguments):
        seen["compare"] = arguments
        return rows

    monkeypatch.setattr(scaling, "scaling", fake_scaling)
    assert main(["scaling", "--skip-extrapolation", "--scaling-budget", "3"]) == 0
    out = capsys.readouterr().out
    assert "1 worker 10.0 s, 2 workers 5.5 s, speed-up 1.82x" in out
    assert seen["cells"].budget == 3 and len(seen["cells"].cells()) == 8
    rows = [{"strategy": "3", "seed": 0, "variant": "fast"}]
    monkeypatch.setattr(skopt_compare, "compare", fake_compare)
    monkeypatch.setattr(skopt_compare, "summary", lambda r: ["summary line"])
    assert main(["skopt-compare", "--strategies", "3", "--seeds", "2", "--budget", "5", "--variants", "fast",
                 "--json", str(tmp_path / "rows.json")]) == 0
    assert seen["compare"] == (("3",), (0, 1), 5, ("fast",))
    assert "summary line" in capsys.readouterr().out
    assert json.loads((tmp_path / "rows.json").read_text()) == rows
