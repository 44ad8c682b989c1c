"""Every command, every flag, every class of bad value: one line on stderr naming the problem, exit status 2,
no traceback, nothing run. The classes: wrong type, NaN/infinity, negative, zero, huge, empty, an unknown
name, a file that is missing, a folder, unreadable or of the wrong format."""

from __future__ import annotations

import argparse
import os
import signal
from pathlib import Path

import pytest

import agents.cli
from agents.cli import build_parser, main

from .conftest import SHARED


def _commands(parser: argparse.ArgumentParser, *path: str) -> dict[str, argparse.ArgumentParser]:
    """The sub-commands of the command at ``path`` (empty if it has none)."""
    for name in (*path, None):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if name is None:
            return dict(subs[0].choices) if subs else {}
        parser = subs[0].choices[name]
    return {}


FUKUCHI_FILE = SHARED / "data" / "fukuchi2018" / "WBDS01walkT05ang.txt"
HUGE = "99999999999"
#: ``exo-gym bench`` and its optimisers track, if bench has tracks as sub-commands.
BENCH = ["bench", "optimisers"] if "optimisers" in _commands(build_parser(), "bench") else ["bench"]
NORMATIVE = ["normative", "--format", "fukuchi", "--path", str(FUKUCHI_FILE), "--stride-time", "1.1"]


def _cases() -> list[tuple[list[str], str]]:
    """(argv, a word the message must hold); ``{tmp}`` stands for an empty folder, ``{file}`` for a text file."""
    cases: list[tuple[list[str], str]] = []

    def each(prefix: list[str], flag: str, values: list[str], word: str | None = None) -> None:
        cases.extend(([*prefix, flag, v], word or flag) for v in values)

    ints = ["abc", "1.5", "-1", "0", HUGE, "", " ", "1e3", "nan", "1000001", "\u00b2"]
    floats = ["abc", "nan", "inf", "-inf", "", "1,2"]
    bench = [*BENCH, "--out", "{tmp}/o"]
    # bench (its values through agents.cli.args)
    each(bench, "--seeds", ["-1", "0", HUGE, "0-9999999999", "0-99999", "3-1", "0-1,x", "", ",", "1,,2", "1,1", "a"])
    each(bench, "--strategies", ["junk", "2-9999999999", "1", "0", "9", "-2", "", "2,,3", "3,3", "2-x", HUGE])
    each(bench, "--agents", ["randm", "", ",", "random,", "cmaes,,bo", "cmaes,cmaes"])
    each(bench, "--budget", [v for v in ints if v != "1000001"])  # the track sets its own upper bound
    each(bench, "--workers", ints)
    each(bench, "--env-kwargs", ["{", "[1]", "1", "NaN", '{"a": NaN}', "", '{"a": 1e999}', "[" * 100_000])
    each(bench, "--agent-kwargs", ["{", "[1]", '"x"', ""])
    each(BENCH, "--out", ["", " ", "{file}"])
    each([*BENCH, "--out", "{tmp}/o"], "--preset", ["huge"], "invalid choice")
    cases.append((["report", "{tmp}/missing"], "report"))
    cases.append((["report", "{file}"], "report"))
    each(["report", "{tmp}"], "--targets", ["0.05,abc", "5", "0", "-0.1", "nan", "", "0.1,,0.2"])
    # gait
    each(["gait"], "--steps", ints)
    each(["gait"], "--slope", floats)
    cases += [(["gait", "--slope", v], "slope") for v in ("10", "-5", "0.5")]
    # speed
    each(["speed"], "--repeat", ints)
    each(["speed"], "--rtol", [*floats, "0", "-1e-6"])
    # strategies
    each(["strategies"], "--budget", ints)
    each(["strategies"], "--seed", ["abc", "-1", "1.5", HUGE, ""])
    # tasks and tasks build
    cases += [(["tasks", "--suite", v], "suite") for v in ("hills", "", ",", "paper,,slopes", "paper,paper")]
    cases.append((["tasks", "--spread", "--suite", "hills"], "suite"))
    cases.append((["tasks", "bild"], "invalid choice"))
    each(["tasks", "build"], "--jobs", ints)
    each(["tasks", "build"], "--only", ["hills", ""], "invalid choice")
    each(["tasks", "build"], "--out", ["", "{tmp}", "{file}/x.json", "/proc/version/x.json"])
    # de-leva takes nothing
    cases.append((["de-leva", "extra"], "unrecognized arguments"))
    # normative
    each(NORMATIVE, "--stride-time", ["-1", "0", "nan", "inf", "abc", "", "1e6"])
    each(
        NORMATIVE,
        "--mass",
        [
            "0",
            "-70",
            "nan",
            "inf",
            "abc",
            "",
            "1e9",
            "WBDS01=",
            "WBDS01=-1",
            "=70",
            "WBDS01=70,WBDS01=71",
            "WBDS01=70,,",
        ],
    )
    each(NORMATIVE, "--leg-length", ["0", "-1", "nan", "inf", "abc", "1e9"])
    each(NORMATIVE, "--strategy", ["99", "0", "-1", "abc", "", HUGE], "strategy")
    cases += [
        ([*NORMATIVE, "--params", v], "--params")
        for v in ("table4", "", "{tmp}", "{file}", "{json_list}", "{json_bad}", "{tmp}/missing.json", "x" * 5000)
    ]
    cases += [([*NORMATIVE, "--out", "x" * 5000], "too long"), ([*NORMATIVE[:4], "x" * 5000], "too long")]
    cases += [([*NORMATIVE, "--strategy", "3"], "--params")]  # Table III's points are strategy 6's
    cases += [([*NORMATIVE, "--out", v], "--out") for v in ("", "{file}", "{file}/sub", "/proc/version", "/proc/x")]
    cases += [
        (["normative", "--format", "fukuchi", "--path", v, "--stride-time", "1"], "--path")
        for v in ("{tmp}/missing", "")
    ]
    cases += [(["normative", "--format", "fukuchi", "--path", "{tmp}", "--stride-time", "1"], "no *ang.txt")]
    cases += [
        (["normative", "--format", "fukuchi", "--path", v, "--stride-time", "1"], "not a Fukuchi")
        for v in ("{file}", "{binary_ang}", str(FUKUCHI_FILE).replace("ang.txt", "knt.txt"))
    ]
    cases += [(["normative", "--format", "embry", "--path", v], "HDF5") for v in (str(FUKUCHI_FILE), "{file}")]
    cases += [(["normative", "--format", "embry", "--path", str(FUKUCHI_FILE), "{file}"], "one")]
    cases += [(["normative", "--format", "csv", "--path", str(FUKUCHI_FILE)], "invalid choice")]
    cases += [(["normative", "--format", "fukuchi", "--path", str(FUKUCHI_FILE)], "--stride-time")]
    cases += [(["normative", "--path", str(FUKUCHI_FILE)], "--format")]
    # scaling
    each(["scaling"], "--budget", ints)
    each(["scaling"], "--scaling-budget", ints)
    each(["scaling"], "--strategies", ["junk", "2-9999999999", "1", "", "3,3"])
    # skopt-compare
    each(["skopt-compare"], "--variants", ["hot", "", "default,,fast", "fast,fast"])
    each(["skopt-compare"], "--seeds", ["0-9999999999", HUGE, "-1", ""])
    each(["skopt-compare"], "--strategies", ["junk", "2-9999999999"])
    each(["skopt-compare"], "--budget", ints)
    each(["skopt-compare"], "--json", ["", "{tmp}"])
    # the top level
    cases += [([], "required"), (["frobnicate"], "invalid choice"), (["--verbose=x", "gait"], "verbose")]
    return cases


CASES = _cases()


@pytest.fixture()
def accepted_values_stop():
    """A bad value that was accepted would start the command's whole computation: stop it (after a bound
    no refusal comes near, loaded machine or not) rather than let it run on."""

    def stop(signum, frame):
        raise AssertionError("the value was accepted: the command ran")

    previous = signal.signal(signal.SIGALRM, stop)
    signal.alarm(120)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def one_parser():
    """main() parses every case with one parser built here: building the whole command tree takes longer
    than a refusal (argparse keeps nothing of a parse in the parser)."""
    parser = build_parser()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(agents.cli, "build_parser", lambda: parser)
        yield


@pytest.fixture(scope="module")
def where(tmp_path_factory):
    """The files and folders the cases name, made once: a refused value writes nothing into them."""
    tmp_path = tmp_path_factory.mktemp("where")
    (tmp_path / "plain.txt").write_text("hello\n")
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "bad.json").write_text("{")
    (tmp_path / "WBDS99binaryang.txt").write_bytes(bytes(range(256)))
    (tmp_path / "empty").mkdir()
    return {
        "{tmp}": str(tmp_path / "empty"),
        "{file}": str(tmp_path / "plain.txt"),
        "{json_list}": str(tmp_path / "list.json"),
        "{json_bad}": str(tmp_path / "bad.json"),
        "{binary_ang}": str(tmp_path / "WBDS99binaryang.txt"),
    }


def _fill(arg: str, where: dict[str, str]) -> str:
    for key, value in where.items():
        arg = arg.replace(key, value)
    return arg


@pytest.mark.parametrize(("argv", "word"), CASES, ids=[" ".join(a)[:100] or "(none)" for a, _ in CASES])
def test_a_bad_value_is_one_line_and_status_2(argv, word, where, one_parser, capsys, accepted_values_stop):
    if not FUKUCHI_FILE.is_file() and any("fukuchi" in a for a in argv):
        pytest.skip(f"Fukuchi subset not found at {FUKUCHI_FILE}")
    argv = [_fill(a, where) for a in argv]
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err
    assert err.count("\n") == 1 and err.endswith("\n"), err  # one line
    assert err.startswith("exo-gym") and ": error: " in err, err
    assert word in err, err
    assert "Traceback" not in err and "invalid literal" not in err and "Errno" not in err
    assert captured.out == ""  # nothing ran
    assert not any(Path(where["{tmp}"]).iterdir())  # nothing written


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a file whatever its mode")
def test_an_unreadable_file_is_one_line(tmp_path, capsys):
    path = tmp_path / "WBDS01walkT05ang.txt"
    path.write_text("x")
    path.chmod(0)
    assert main(["normative", "--format", "fukuchi", "--path", str(path), "--stride-time", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--path" in err
