import numpy as np
import pytest

from exo_gym.model import BipedParams, HumanGains


def test_default_parameters_match_model_card():
    p = BipedParams()
    assert p.total_mass == pytest.approx(60.75)
    assert p.leg_length == pytest.approx(0.856)
    assert p.mgl == pytest.approx(60.75 * 9.81 * 0.856)


def test_chain_constants_reproduce_body_sums():
    p = BipedParams()
    b, D = p.chain()
    assert np.allclose(D, D.T)
    assert np.all(np.linalg.eigvalsh(D) > 0)
    # b_0 = (every body beyond the foot's COM) * la + foot * la/2
    m = p.total_mass
    assert b[0] == pytest.approx((m - p.foot_mass) * p.la + p.foot_mass * p.la / 2)


@pytest.mark.parametrize(
    "field,value",
    [("shank_mass", -1.0), ("lt", 0.0), ("la", float("nan")), ("slope", 0.7), ("g", float("inf")), ("hip_mass", -3)],
)
def test_bad_parameters_raise_value_error_naming_them(field, value):
    with pytest.raises(ValueError, match=field.split("_")[0]):
        BipedParams(**{field: value})


def test_scaled_parameters():
    p = BipedParams().scaled(mass=1.2, length=1.1)
    assert p.total_mass == pytest.approx(1.2 * 60.75)
    assert p.leg_length == pytest.approx(1.1 * 0.856)
    assert p.thigh_inertia == pytest.approx(0.1995 * 1.2 * 1.1**2)


def test_gains_shapes_and_validation():
    g = HumanGains()
    assert g.pack().shape == (3, 15)
    assert not g.is_per_phase
    assert HumanGains.per_phase().is_per_phase
    with pytest.raises(ValueError, match="kp"):
        HumanGains(kp=np.ones(4))
    with pytest.raises(ValueError, match="kd"):
        HumanGains(kd=-np.ones(5))
    with pytest.raises(ValueError, match="setpoint"):
        HumanGains(setpoint=np.full(5, np.nan))
