"""The shared validators of armctl._validate: what they accept and how they name errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl import ArmParameters
from armctl import _validate as v


def test_check_params():
    p = ArmParameters.thesis()
    assert v.check_params(p) is p
    with pytest.raises(TypeError, match="^patient must be ArmParameters, got dict$"):
        v.check_params({}, "patient")


@pytest.mark.parametrize("value", ["1", None, [1.0], np.array([1.0, 2.0]), True, 1j])
def test_real_float_rejects_non_reals(value):
    with pytest.raises(ValueError, match=r"^x must be a real number \[m\], got "):
        v.real_float("x", value, "m")


def test_float_checks_accept_numpy_and_ints():
    assert v.finite_float("x", np.float32(1.5)) == 1.5
    assert v.positive_float("x", np.int64(3)) == 3.0
    assert v.finite_float("x", np.array(2.0)) == 2.0
    assert v.nonnegative_float("x", 0) == 0.0
    for bad in (0.0, -1.0, math.inf, math.nan, "2"):
        with pytest.raises(ValueError, match=r"^dt must be a positive finite number \[s\]"):
            v.positive_float("dt", bad, "s")
    with pytest.raises(ValueError, match=r"x must be a finite number >= 0"):
        v.nonnegative_float("x", -1e-300)
    with pytest.raises(ValueError, match=r"z0 must be a finite number \[m\], got inf"):
        v.finite_float("z0", math.inf, "m")


def test_check_int():
    assert v.check_int("n", np.int32(4), 1) == 4
    for bad in (0, 1.0, True, "3"):
        with pytest.raises(ValueError, match="n must be an integer >= 1"):
            v.check_int("n", bad, 1)


def test_model_method_tolerances_choice():
    assert v.MODELS == ("linear", "nonlinear")
    assert v.check_model("nonlinear") == "nonlinear"
    for bad in ("Linear", None, ["linear"], 1):
        with pytest.raises(ValueError, match="model must be one of"):
            v.check_model(bad)
    with pytest.raises(ValueError, match="design must be one of"):
        v.check_model("x", "design")
    from scipy.integrate import Radau
    assert v.check_solve_ivp_method(Radau) is Radau
    assert v.check_solve_ivp_method("LSODA") == "LSODA"
    with pytest.raises(ValueError, match="solve_ivp_method must be one of .*got 'rk45'"):
        v.check_solve_ivp_method("rk45")
    with pytest.raises(ValueError, match="solve_ivp_method .* got <class 'int'>"):
        v.check_solve_ivp_method(int)
    assert v.check_tolerances(1e-9, 1e-12) == (1e-9, 1e-12)
    with pytest.raises(ValueError, match="atol must be a positive finite number"):
        v.check_tolerances(1e-9, -1.0)
    with pytest.raises(ValueError, match=r"source must be one of \('z0', 'T'\), got \[1\]"):
        v.check_choice("source", [1], ("z0", "T"))


def test_check_z0_and_vector():
    assert v.check_z0(np.float64(0.1)) == 0.1
    for bad in ([0.1, 0.2], "0.1", None, math.nan):
        with pytest.raises(ValueError, match=r"^z0 must be a single finite number \[m\]"):
            v.check_z0(bad)
    assert v.check_vector("x", [1, 2], 2).tolist() == [1.0, 2.0]
    with pytest.raises(ValueError, match=r"x must have shape \(3,\).*got shape \(2,\)"):
        v.check_vector("x", [1, 2], 3)
    with pytest.raises(ValueError, match="x must be an array of finite numbers"):
        v.check_vector("x", ["a"])
    with pytest.raises(ValueError, match="x must be finite"):
        v.check_vector("x", [1.0, math.nan])


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 20001), t_end=st.floats(1e-4, 1e4), t0=st.floats(-10.0, 10.0))
def test_linspace_and_arange_grids_are_uniform(n, t_end, t0):
    # Whatever numpy's rounding, a linspace or dt·arange grid counts as uniform ...
    assert v.uniform_step(np.linspace(t0, t0 + t_end, n)) == pytest.approx(t_end / (n - 1))
    dt = t_end / (n - 1)
    assert v.uniform_step(t0 + dt * np.arange(n)) is not None
    # ... and moving one interior point by 1e-6 of a step is caught.
    if n >= 3 and dt > 1e-6 * max(abs(t0), abs(t0 + t_end)):
        t = np.linspace(t0, t0 + t_end, n)
        t[n // 2] += 1e-3 * dt
        assert v.uniform_step(t) is None


def test_uniform_grid_messages():
    t, dt = v.uniform_grid(np.linspace(0, 1, 11), start=0.0)
    assert dt == pytest.approx(0.1)
    with pytest.raises(ValueError, match="timepts must be strictly increasing"):
        v.uniform_grid([0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="timepts must start at 0 s"):
        v.uniform_grid([1.0, 2.0], start=0.0)
    with pytest.raises(ValueError, match="timepts must be uniformly spaced"):
        v.uniform_grid([0.0, 0.1, 0.3])
    with pytest.raises(ValueError, match="grid must be a finite 1-D array"):
        v.uniform_grid([0.0], name="grid")
    with pytest.raises(ValueError, match="timepts must be an array of times"):
        v.uniform_grid(["a", "b"])


def test_samples_per_interval_and_unknown_keywords():
    assert v.samples_per_interval(0.2, 1e-4) == 2000
    with pytest.raises(ValueError, match="t_final / dt must be a positive integer"):
        v.samples_per_interval(1.0, 0.3)
    with pytest.raises(TypeError, match=r"plot\(\) got unexpected keyword argument\(s\) \['foo'\]"):
        v.reject_unknown("plot", {"foo": 1})
    v.reject_unknown("plot", {})
