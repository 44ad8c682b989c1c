"""de Leva anthropometry: tables, the mapping onto the biped, the population and the Fukuchi subjects."""

from __future__ import annotations

import re

import numpy as np
import pytest

from exo_gym.anthropometry import (
    ANKLE_HEIGHT,
    DE_LEVA,
    FUKUCHI_SUBJECTS,
    PROPORTION_KEYS,
    PROPORTION_LIMITS,
    SEXES,
    Subject,
    population,
    subject_params,
)
from exo_gym.model import BipedParams

from .conftest import SHARED


@pytest.mark.parametrize("sex", SEXES)
def test_mass_fractions_sum_to_one(sex: str) -> None:
    t = DE_LEVA[sex]
    sides = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")
    total = t["head"].mass + t["trunk"].mass + 2 * sum(t[k].mass for k in sides)
    assert total == pytest.approx(1.0, abs=2e-4)


@pytest.mark.parametrize("sex", SEXES)
def test_masses_add_up_and_upper_body_is_head_trunk_arms(sex: str) -> None:
    t = DE_LEVA[sex]
    p = subject_params(1.70, 65.0, sex)
    assert p.total_mass == pytest.approx(65.0, rel=1e-12)
    upper = t["head"].mass + t["trunk"].mass + 2 * (t["upper_arm"].mass + t["forearm"].mass + t["hand"].mass)
    assert p.hip_mass == pytest.approx(65.0 * upper, rel=1e-3)
    assert p.thigh_mass == pytest.approx(65.0 * t["thigh"].mass)


@pytest.mark.parametrize("sex", SEXES)
def test_inertia_is_the_parallel_axis_value_about_the_model_com(sex: str) -> None:
    """The segment's second moment about the model's COM point equals the real segment's about that point.

    Checked independently: integrate a two-point-mass dumbbell with de Leva's COM and radius of gyration
    about the segment middle (the model's COM).
    """
    t = DE_LEVA[sex]
    h, m_body = 1.80, 80.0
    p = subject_params(h, m_body, sex)
    segments = (("thigh", p.lt, p.thigh_mass, p.thigh_inertia), ("shank", p.ls, p.shank_mass, p.shank_inertia))
    for name, length, mass, inertia in segments:
        row = t[name]
        com = row.com * length  # from the proximal end
        r = row.gyration * length
        pts = np.array([com - r, com + r])  # a dumbbell with that COM and radius of gyration
        about_middle = np.sum(mass / 2 * (pts - length / 2) ** 2)
        assert inertia == pytest.approx(about_middle, rel=1e-12)
        assert inertia > mass * r**2  # strictly more than about the real COM: the COM moved
    # the foot: real COM row.com * L_foot ahead of the heel, the model's point above the heel
    foot = t["foot"]
    L = foot.length * h
    assert p.foot_inertia == pytest.approx(p.foot_mass * ((foot.gyration * L) ** 2 + (foot.com * L) ** 2))


def test_lengths_scale_with_height_and_model_height_reproduces_leg_length() -> None:
    male = DE_LEVA["male"]
    model = BipedParams()
    h = model.leg_length / (male["thigh"].length + male["shank"].length)
    p = subject_params(h, model.total_mass)
    assert p.leg_length == pytest.approx(model.leg_length, rel=1e-12)
    assert p.lf == pytest.approx(model.lf, rel=2e-3)  # TOE_PIVOT was chosen so
    assert p.la == pytest.approx(ANKLE_HEIGHT * h)
    q = subject_params(h * 1.1, model.total_mass)
    for k in ("la", "lf", "ls", "lt"):
        assert getattr(q, k) == pytest.approx(getattr(p, k) * 1.1)


def test_female_and_male_tables_give_different_bodies() -> None:
    m, f = subject_params(1.70, 65.0, "male"), subject_params(1.70, 65.0, "female")
    assert f.lt < m.lt and f.thigh_mass > m.thigh_mass


def test_proportions_change_the_segment_and_keep_total_mass() -> None:
    base = subject_params(1.75, 70.0)
    p = subject_params(1.75, 70.0, proportions={"thigh_length": 1.1, "shank_mass": 0.9})
    assert p.lt == pytest.approx(1.1 * base.lt) and p.ls == base.ls
    assert p.shank_mass == pytest.approx(0.9 * base.shank_mass)
    assert p.total_mass == pytest.approx(70.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"height": -1.7, "mass": 70.0}, "height"),
        ({"height": 1.7, "mass": -70.0}, "mass"),
        ({"height": 1.7, "mass": float("nan")}, "mass"),
        ({"height": 1.7, "mass": 70.0, "sex": "x"}, "sex"),
        ({"height": 1.7, "mass": 70.0, "proportions": {"arm_length": 1.0}}, "unknown"),
        ({"height": 1.7, "mass": 70.0, "proportions": {"thigh_mass": 3.0}}, "thigh_mass"),
    ],
)
def test_bad_input_names_the_argument(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        subject_params(**kwargs)


def test_population_reproducible_and_in_range() -> None:
    a, b, c = population(40, seed=1), population(40, seed=1), population(40, seed=2)
    assert a == b and a != c
    assert len({s.name for s in a}) == 40
    assert {s.sex for s in a} == set(SEXES)
    lo, hi = PROPORTION_LIMITS
    for s in a:
        assert (1.60 <= s.height <= 1.95) if s.sex == "male" else (1.50 <= s.height <= 1.80)  # clipped per sex
        assert 18.5 - 0.05 <= s.bmi <= 30.0 + 0.05  # mass rounded to 10 g
        assert set(s.proportions) == set(PROPORTION_KEYS)
        assert all(lo <= v <= hi for v in s.proportions.values())
        assert s.params().total_mass == pytest.approx(s.mass)
    assert len({s.height for s in a}) > 30  # drawn, not the clip's bounds
    heights = {sex: np.mean([s.height for s in a if s.sex == sex]) for sex in SEXES}
    assert heights["male"] > heights["female"]
    with pytest.raises(ValueError, match="n must"):
        population(-1, 0)


def test_subject_validates() -> None:
    with pytest.raises(ValueError, match="mass"):
        Subject("X", "male", 1.7, -3.0)


def test_fukuchi_subjects_match_the_shared_data() -> None:
    readme = SHARED / "data" / "fukuchi2018" / "README.md"
    if not readme.exists():
        pytest.skip(f"Fukuchi subset not found at {readme}")
    text = readme.read_text()
    for s in FUKUCHI_SUBJECTS:
        row = re.search(rf"^\|\s*{s.name}\s*\|\s*([\d.]+)\s*\|\s*([\d.]+)\s*\|\s*([^|]*)\|", text, re.M)
        assert row, s.name
        assert s.mass == float(row.group(1))
        details = row.group(3)
        if "height" in s.estimated:
            assert "not found" in details
            # estimated from leg length with the other subjects' ratio
            assert float(row.group(2)) / s.height == pytest.approx(0.5175, abs=5e-4)
        else:
            sex, height = re.match(r"\s*(male|female),\s*([\d.]+) cm", details).groups()
            assert s.sex == sex and s.height == pytest.approx(float(height) / 100)
