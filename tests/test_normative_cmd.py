"""``exo-gym normative`` (agents.cli.normative over exo_gym.normative_torques): Fig. 4 and its CSV from
normative gait data; a bad value is one line on stderr and exit status 2."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from agents.cli import main
from exo_gym.normative_torques import CSV_COLUMNS

from .conftest import SHARED

FUKUCHI = SHARED / "data" / "fukuchi2018"


def _run(argv):
    return main(["normative", *argv])


def _refused(argv, capsys, match: str) -> None:
    """``argv`` exits with status 2 and one line on stderr that holds ``match``."""
    capsys.readouterr()
    assert _run(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("exo-gym normative: error: ") and match in err, err


@pytest.fixture()
def two_trials():
    if not FUKUCHI.is_dir():
        pytest.skip(f"Fukuchi subset not found at {FUKUCHI} (set EXO_GYM_SHARED to the shared folder)")
    return [str(FUKUCHI / "WBDS01walkT05ang.txt"), str(FUKUCHI / "WBDS02walkT05ang.txt")]


def test_fukuchi_figure_and_csv(tmp_path, two_trials, capsys):
    out = tmp_path / "fig"
    assert _run(["--format", "fukuchi", "--path", *two_trials, "--stride-time", "1.1",
                 "--mass", "WBDS01=74.3,WBDS02=68.0", "--out", str(out)]) == 0
    assert (out / "fig4.png").stat().st_size > 10_000
    lines = (out / "normative.csv").read_text().splitlines()
    assert lines[0].split(",") == list(CSV_COLUMNS)
    rows = [line.split(",") for line in lines[1:]]
    assert len(rows) == 100 and {r[0] for r in rows} == {"walkT05"} and {r[2] for r in rows} == {"2"}
    human_ankle = np.array([float(r[3]) for r in rows])
    exo_ankle = np.array([float(r[5]) for r in rows])
    assert human_ankle.min() < -50  # push-off: a large plantarflexion moment (negative = plantarflexion)
    assert np.all(np.isfinite(exo_ankle)) and 0 < np.abs(exo_ankle).max() < 50
    assert "walkT05 (2 strides)" in capsys.readouterr().out


def test_params_from_a_json_file(tmp_path, two_trials, capsys):
    from exo_gym.strategies import TABLE_III, get_strategy

    params = tmp_path / "p.json"
    params.write_text(json.dumps(get_strategy(6).named(TABLE_III["bo"])))
    assert _run(["--format", "fukuchi", "--path", two_trials[0], "--stride-time", "1.1", "--params", str(params),
                 "--out", str(tmp_path / "o")]) == 0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"k3_heel": 1.0}))
    _refused(["--format", "fukuchi", "--path", two_trials[0], "--stride-time", "1.1", "--params", str(bad)], capsys,
             "missing parameters")


def test_clear_errors(tmp_path, capsys):
    _refused(["--format", "fukuchi", "--path", str(tmp_path)], capsys, "--stride-time")
    _refused(["--format", "fukuchi", "--path", str(tmp_path / "nope"), "--stride-time", "1"], capsys, "no such file")
    _refused(["--format", "fukuchi", "--path", str(tmp_path), "--stride-time", "1", "--params", "table4"], capsys,
             "neither")
    (tmp_path / "x.mat").write_text("not hdf5")
    _refused(["--format", "embry", "--path", str(tmp_path / "x.mat")], capsys, "HDF5")


def test_embry_file_figure_and_csv(tmp_path, gait, capsys):
    from .test_normative import _embry_file, _synthetic

    mat = _embry_file(tmp_path / "InclineExperiment.mat", _synthetic(gait.state), strides=3, trial="s1i10")
    out = tmp_path / "embry"
    assert _run(["--format", "embry", "--path", str(mat), "--out", str(out)]) == 0
    rows = [line.split(",") for line in (out / "normative.csv").read_text().splitlines()[1:]]
    assert {r[0] for r in rows} == {"s1i10"} and {r[2] for r in rows} == {"3"}  # 3 strides of one trial
    assert (out / "fig4.png").is_file()
    assert "s1i10 (3 strides)" in capsys.readouterr().out
    _refused(["--format", "embry", "--path", str(mat), "--subject", "AB99", "--out", str(out)], capsys,
             "--subject 'AB99' not in")



def test_csv_quotes_a_condition_with_a_comma_and_a_quote(tmp_path, two_trials):
    """A condition named from a file name with a comma and a quote is one quoted CSV field."""
    src = Path(two_trials[0])
    (tmp_path / 'WBDS01walk, "T05"ang.txt').write_bytes(src.read_bytes())  # a renamed copy in tmp_path
    (tmp_path / 'WBDS01walk, "T05"knt.txt').write_bytes(src.with_name(src.name.replace("ang", "knt")).read_bytes())
    out = tmp_path / "fig"
    assert _run(["--format", "fukuchi", "--path", str(tmp_path), "--stride-time", "1.1", "--mass", "74.3",
                 "--out", str(out)]) == 0
    text = (out / "normative.csv").read_text(encoding="utf-8")
    assert '\n"walk, ""T05""",' in text  # RFC 4180: the field quoted, its quotes doubled
    with open(out / "normative.csv", newline="", encoding="utf-8") as fh:
        header, *rows = list(csv.reader(fh))
    assert header == list(CSV_COLUMNS) and len(rows) == 100
    assert all(len(r) == len(CSV_COLUMNS) and r[0] == 'walk, "T05"' and r[2] == "1" for r in rows)
    assert min(float(r[3]) for r in rows) < -50  # the human ankle moment of push-off, in its column


def test_verbose_logs_what_it_read(tmp_path, two_trials, capsys):
    assert main(["normative", "-v", "--format", "fukuchi", "--path", two_trials[0], "--stride-time", "1.1",
                 "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "exo_gym.normative_torques: WBDS01walkT05ang.txt: subject WBDS01, condition walkT05, 1 strides" in err
    assert main(["normative", "--format", "fukuchi", "--path", two_trials[0], "--stride-time", "1.1",
                 "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().err == ""  # quiet without -v
