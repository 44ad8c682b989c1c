"""agents.cli.args, the one place that parses command-line values: what each accepts, and the bounded,
one-message refusal of everything else (huge ranges are refused before anything is materialised)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pytest

from agents.cli import args

Bad = argparse.ArgumentTypeError


@pytest.mark.parametrize(("text", "value"), [("1", 1), (" 7 ", 7), ("+3", 3), ("1000000000", 10**9)])
def test_positive_int(text, value):
    assert args.positive_int(text) == value


@pytest.mark.parametrize(
    "text", ["0", "-1", "1.5", "1e3", "abc", "", " ", "nan", "99999999999", "9" * 5000, "0x10", "\u00b2", "1_0"]
)
def test_positive_int_refuses(text):
    start = time.perf_counter()
    with pytest.raises(Bad, match=r"integer|out of range"):
        args.positive_int(text)
    assert time.perf_counter() - start < 1.0  # no int() of a 5000-digit string


def test_bounded_int():
    parse = args.bounded_int(1, 8)
    assert parse("8") == 8
    with pytest.raises(Bad, match=r"\[1, 8\]"):
        parse("9")
    assert args.nonnegative_int("0") == 0


@pytest.mark.parametrize(("text", "value"), [("0-2,5", (0, 1, 2, 5)), ("3", (3,)), ("4-4", (4,)), (" 1 , 2 ", (1, 2))])
def test_int_ranges(text, value):
    assert args.int_ranges(text) == value


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("3-1", "empty range"),
        ("1,1", "repeated"),
        ("0-2,1", "repeated"),
        ("", "list"),
        (",", "list"),
        ("1,,2", "empty item"),
        ("a", "integer"),
        ("1-b", "integer"),
        ("-1", r"must be in \[0, "),
        ("0-9999999999", r"must be in \[0, 1000000000\]"),
        ("0-999999", "more than 10000"),
        ("0-5000,6000-12000", "more than 10000"),
    ],
)
def test_int_ranges_refuses(text, match):
    start = time.perf_counter()
    with pytest.raises(Bad, match=match):
        args.int_ranges(text)
    assert time.perf_counter() - start < 1.0


def test_seeds():
    assert args.seeds("6") == (0, 1, 2, 3, 4, 5)
    assert args.seeds("3,7") == (3, 7) and args.seeds("0-2") == (0, 1, 2)
    for text in ("0", "99999999999", "10001", "-1", "0-9999999999", "1,1", ""):
        with pytest.raises(Bad):
            args.seeds(text)


def test_strategies():
    assert args.strategies("2-4,6") == ("2", "3", "4", "6")
    assert args.strategies("8") == ("8",)
    for text, match in (
        ("1", "no free parameters"),
        ("9", r"strategy numbers must be in \[0, 8\]"),
        ("junk", "unknown strategy 'junk'"),
        ("2-9999999999", r"must be in \[0, 8\]"),
        ("3,3", "repeated"),
        ("", "list"),
    ):
        with pytest.raises(Bad, match=match):
            args.strategies(text)


def test_strategy_name():
    assert args.strategy_name("1") == "1"
    with pytest.raises(Bad, match="unknown strategy '99'"):
        args.strategy_name("99")


def test_names():
    assert args.name_list("a, b") == ("a", "b")
    with pytest.raises(Bad, match="repeated"):
        args.name_list("a,a")
    parse = args.choice_list(("x", "y"), "variant")
    assert parse("y,x") == ("y", "x")
    with pytest.raises(Bad, match=r"unknown variant 'z'; known: x, y"):
        parse("x,z")
    calls = []
    lazy = args.choice_list(lambda: calls.append(1) or ("p",), "agent")
    assert not calls and lazy("p") == ("p",) and calls == [1]  # the registry is read when a value is parsed


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "abc", "", "1,2"])
def test_floats_refuse_non_finite_and_non_numbers(text):
    with pytest.raises(Bad):
        args.finite_float(text)
    with pytest.raises(Bad):
        args.positive_float(text)


def test_floats():
    assert args.finite_float("-0.5") == -0.5 and args.positive_float("1e-6") == 1e-6
    for text in ("0", "-1"):
        with pytest.raises(Bad, match="> 0"):
            args.positive_float(text)
    parse = args.bounded_float(0.1, 10, "s")
    assert parse("10") == 10.0
    with pytest.raises(Bad, match=r"\(0.1, 10\] s"):
        parse("0.1")
    assert args.fraction_list("0.05,1") == (0.05, 1.0)
    for text in ("0", "1.5", "nan", "0.1,,0.2", "5"):
        with pytest.raises(Bad):
            args.fraction_list(text)


def test_float_or_pairs():
    parse = args.float_or_pairs(args.bounded_float(1, 500, "kg"))
    assert parse("70") == 70.0
    assert parse("A=70, B=80.5") == {"A": 70.0, "B": 80.5}
    for text, match in (
        ("A=0", "A: must be"),
        ("=70", "pairs"),
        ("A", "number"),
        ("A=2,A=3,A=4", "twice"),
        ("A=70,,B=1", "empty item"),
        ("A=nan", "finite"),
    ):
        with pytest.raises(Bad, match=match):
            parse(text)


def test_json_object():
    assert args.json_object('{"cmaes": {"popsize": 8}}') == {"cmaes": {"popsize": 8}}
    for text, match in (
        ("{", "not JSON"),
        ("[1]", "JSON object"),
        ('{"a": NaN}', "NaN is not a JSON number"),
        ("Infinity", "not a JSON number"),
        ("", "not JSON"),
    ):
        with pytest.raises(Bad, match=match):
            args.json_object(text)


def test_paths(tmp_path):
    (tmp_path / "f.txt").write_text("x")
    assert args.out_folder(str(tmp_path / "new")) == tmp_path / "new"
    assert args.out_folder(str(tmp_path)) == tmp_path
    assert args.out_file(str(tmp_path / "o.json")) == tmp_path / "o.json"
    assert args.existing_file(str(tmp_path / "f.txt")) == tmp_path / "f.txt"
    assert args.existing_path(str(tmp_path)) == Path(tmp_path)
    for parse, text, match in (
        (args.out_folder, "", "empty"),
        (args.out_folder, str(tmp_path / "f.txt"), "not a folder"),
        (args.out_file, "", "empty"),
        (args.out_file, str(tmp_path), "is a folder"),
        (args.existing_file, str(tmp_path), "not a file"),
        (args.existing_file, str(tmp_path / "no"), "no such file"),
        (args.existing_path, str(tmp_path / "no"), "no such file or folder"),
        (args.existing_path, "", "empty"),
    ):
        with pytest.raises(Bad, match=match):
            parse(text)
