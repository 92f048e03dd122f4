import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl import DESIGN_PARAMETERS, ArmParameters


def test_thesis_values(p_thesis):
    # Table 5.2 and the list of symbols.
    assert p_thesis.k1 == 27516.8906775296
    assert p_thesis.m3 == 1.80742406776379
    assert p_thesis.L == 0.29
    assert p_thesis.Lg == pytest.approx(0.44 * 0.29, rel=1e-15)
    assert p_thesis.J == 0.0149
    assert p_thesis.theta_nom == pytest.approx(math.pi / 18, rel=1e-15)
    assert p_thesis.g == 9.81


def test_design_order_is_table_5_2():
    assert ArmParameters.DESIGN == DESIGN_PARAMETERS
    assert DESIGN_PARAMETERS == ("k1", "k2", "k3", "k4", "k5", "kt", "c1", "c2", "c3", "c4",
                                 "c5", "ct", "m1", "m2", "m3")


def test_design_vector_round_trip(p_thesis):
    x = p_thesis.design_vector()
    assert x[0] == p_thesis.k1 and x[-1] == p_thesis.m3
    assert ArmParameters.from_design_vector(x * 1.1, base=p_thesis).k1 == pytest.approx(
        1.1 * p_thesis.k1)
    with pytest.raises(ValueError, match="expected 15"):
        ArmParameters.from_design_vector(x[:3])


POSITIVE = [f for f in ("m1", "m2", "m3", "k1", "k2", "k3", "k4", "k5", "kt", "c1", "c2",
                        "c3", "c4", "c5", "ct", "L", "Lg", "J", "g")]


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_invalid_positive_parameter_names_itself(p_thesis, name, bad):
    with pytest.raises(ValueError) as info:
        p_thesis.replace(**{name: bad})
    msg = str(info.value)
    assert msg.startswith(f"{name} must be")
    assert repr(float(bad)) in msg


@pytest.mark.parametrize("bad", [math.pi / 2, -math.pi / 2, 2.0, math.nan])
def test_invalid_theta_nom(p_thesis, bad):
    with pytest.raises(ValueError, match="theta_nom"):
        p_thesis.replace(theta_nom=bad)


def test_non_numeric_rejected(p_thesis):
    with pytest.raises(ValueError, match="k1 must be a real number"):
        p_thesis.replace(k1="big")
    with pytest.raises(ValueError, match="m1"):
        p_thesis.replace(m1=True)


def test_frozen(p_thesis):
    with pytest.raises(AttributeError):
        p_thesis.k1 = 1.0


def test_dict_round_trip_and_unknown_key(p_thesis):
    d = p_thesis.to_dict()
    assert ArmParameters.from_dict(d) == p_thesis
    with pytest.raises(ValueError, match="'k9'"):
        ArmParameters.from_dict({**d, "k9": 1.0})
    d.pop("c3")
    with pytest.raises(ValueError, match="c3"):
        ArmParameters.from_dict(d)
    with pytest.raises(TypeError, match="k9"):
        p_thesis.replace(k9=1.0)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.5, 2.0), min_size=15, max_size=15),
       st.floats(-1.5, 1.5))
def test_toml_round_trip_is_exact(tmp_path_factory, factors, theta):
    p = ArmParameters.from_design_vector(ArmParameters.thesis().design_vector()
                                         * np.array(factors)).replace(theta_nom=theta)
    path = tmp_path_factory.mktemp("toml") / "p.toml"
    p.save(path)
    assert ArmParameters.load(path) == p


def test_load_errors_name_file_and_key(tmp_path, p_thesis):
    path = tmp_path / "bad.toml"
    path.write_text("[parameters]\nk1 = -3.0\n" + "\n".join(
        f"{k} = {v!r}" for k, v in p_thesis.to_dict().items() if k != "k1"))
    with pytest.raises(ValueError, match=r"bad.toml: k1 must be finite and > 0"):
        ArmParameters.load(path)
    path.write_text("k1 = = 3")
    with pytest.raises(ValueError, match="not valid TOML"):
        ArmParameters.load(path)
