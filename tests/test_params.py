import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl import DESIGN_PARAMETERS, ArmParameters, equilibrium, linear_system
from armctl.thesis import SYMBOL_CONSTANTS, TABLE_5_2


def test_thesis_values(p_thesis):
    # Table 5.2 (armctl.thesis, itself checked against the thesis text in test_thesis.py)
    # and the list of symbols, written out here once more as printed.
    assert {k: getattr(p_thesis, k) for k in TABLE_5_2} == TABLE_5_2
    assert {k: getattr(p_thesis, k) for k in SYMBOL_CONSTANTS} == SYMBOL_CONSTANTS
    assert p_thesis.k1 == 27516.8906775296
    assert p_thesis.m3 == 1.80742406776379
    assert p_thesis.L == 0.29
    assert p_thesis.Lg == pytest.approx(0.44 * 0.29, rel=1e-15)
    assert p_thesis.J == 0.0149
    assert p_thesis.theta_nom == pytest.approx(math.pi / 18, rel=1e-15)
    assert p_thesis.g == 9.81


def test_design_order_is_table_5_2():
    # The order of Table 5.2's rows (No. 1..15), written out as printed.
    assert DESIGN_PARAMETERS == ("k1", "k2", "k3", "k4", "k5", "kt", "c1", "c2", "c3", "c4",
                                 "c5", "ct", "m1", "m2", "m3")
    assert tuple(TABLE_5_2) == DESIGN_PARAMETERS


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


def test_load_rejects_keys_outside_the_table_naming_them_and_the_file(tmp_path, p_thesis):
    # Issue 10 item 6: "k1 = -5" above a valid [parameters] table used to load Table 5.2.
    path = tmp_path / "above.toml"
    p_thesis.save(path)
    path.write_text("k1 = -5\nnote = 'x'\n" + path.read_text())
    with pytest.raises(ValueError, match=r"above\.toml: unknown top-level key\(s\) "
                                         r"\['k1', 'note'\] outside \[parameters\]"):
        ArmParameters.load(path)
    # Top-level pairs without a table still load (the documented second form).
    flat = tmp_path / "flat.toml"
    flat.write_text("".join(f"{k} = {v!r}\n" for k, v in p_thesis.to_dict().items()))
    assert ArmParameters.load(flat) == p_thesis


@pytest.mark.parametrize("data, name", [(bytes(range(256)), "binary"),
                                        ("k1 = 1.0\n".encode("utf-16"), "utf16")])
def test_load_non_utf8_names_the_file(tmp_path, data, name):
    path = tmp_path / f"{name}.toml"
    path.write_bytes(data)
    with pytest.raises(ValueError, match=rf"{name}\.toml: not a UTF-8 text file"):
        ArmParameters.load(path)


def test_constructors_reject_wrong_types_by_name(p_thesis):
    with pytest.raises(TypeError, match="mapping.*NoneType"):
        ArmParameters.from_dict(None)
    with pytest.raises(TypeError, match="mapping.*str"):
        ArmParameters.from_dict("m1")
    with pytest.raises(ValueError, match="x must be 15 real numbers"):
        ArmParameters.from_design_vector(["a"] * 15)
    with pytest.raises(TypeError, match="base must be ArmParameters"):
        ArmParameters.from_design_vector(p_thesis.design_vector(), base="x")
    with pytest.raises(ValueError, match="parameter file path is empty"):
        ArmParameters.load("")


# -- fuzzing (issue 10): only the documented exceptions, never a silent NaN ----------------

_ANY_VALUE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(1e-30, 1e30),
    st.integers(-10, 10**6),
    st.text(max_size=3),
    st.none(),
    st.booleans(),
    st.lists(st.floats(0.1, 2.0), max_size=2),
)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.sampled_from(sorted(ArmParameters.thesis().to_dict()) + ["k9"]),
                       _ANY_VALUE, max_size=6))
def test_fuzz_parameters(changes):
    p = ArmParameters.thesis()
    try:
        q = ArmParameters.from_dict({**p.to_dict(), **changes})
    except ValueError as exc:
        # The message names one of the offending keys.
        assert any(k in str(exc) for k in changes), str(exc)
        return
    # A valid parameter set is finite and positive; the linear model either builds
    # with finite matrices or says why (ValueError), and its equilibrium is finite.
    assert all(math.isfinite(v) for v in q.to_dict().values())
    try:
        sys = linear_system(q)
        q_e = equilibrium(q)
    except ValueError as exc:
        assert "mass matrix" in str(exc) or "stiffness matrix" in str(exc), str(exc)
        return
    assert np.all(np.isfinite(sys.A)) and np.all(np.isfinite(q_e))


_TOML_LINES = st.one_of(
    st.sampled_from(["[parameters]", "[other]", "parameters = 3", "k1 = -5", "k1 = 'x'",
                     "k1 = 1e400", "k1 = nan", "k1 = inf", "m1 = 0", "J = 1e-300", "x = [1, 2]",
                     "theta_nom = 3.0", "= 1", "k1 = = 2", "k2 = true"]),
    st.builds(lambda k, v: f"{k} = {v!r}",
              st.sampled_from(sorted(ArmParameters.thesis().to_dict())),
              st.floats(-1e6, 1e6)),
    st.text(max_size=12),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(_TOML_LINES, max_size=6), st.booleans(), st.booleans())
def test_fuzz_toml_loader(tmp_path_factory, lines, table_first, valid_tail):
    # Random lines before (or instead of) a valid file: the loader returns parameters or
    # raises ValueError naming the file; nothing else, never a NaN parameter.
    p = ArmParameters.thesis()
    valid = ["[parameters]"] + [f"{k} = {v!r}" for k, v in p.to_dict().items()]
    text = "\n".join((valid + lines) if table_first else (lines + valid if valid_tail
                                                            else lines)) + "\n"
    path = tmp_path_factory.mktemp("fuzz") / "f.toml"
    path.write_text(text, encoding="utf-8")
    try:
        q = ArmParameters.load(path)
    except ValueError as exc:
        assert str(exc).startswith(str(path)), str(exc)
        return
    assert all(math.isfinite(v) for v in q.to_dict().values())


def test_html_has_the_rows_of_describe(p_thesis):
    html = p_thesis._repr_html_()
    assert html.count("<tr>") == 1 + len(p_thesis.to_dict())
    assert "27516.89068" in html and "27516.89068" in p_thesis.describe()
