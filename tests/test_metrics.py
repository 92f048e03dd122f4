"""Tests of armctl.metrics against analytic responses and MATLAB's documented values."""

import math

import control as ct
import numpy as np
import pytest
import scipy.optimize

from armctl.metrics import DEFINITIONS, StepMetrics, step_metrics

MATLAB_DEFS = ("matlab-r2021a", "matlab")


def second_order(t, zeta, wn=1.0):
    """Analytic unit-step response of wn²/(s² + 2ζwn s + wn²), ζ < 1."""
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


def last_exit(f, band, t_hi, n=2_000_001):
    """Last time |f(t)| > band, located by brentq on a dense bracket (independent)."""
    t = np.linspace(0, t_hi, n)
    out = np.nonzero(np.abs(f(t)) > band)[0]
    k = out[-1]
    return scipy.optimize.brentq(lambda s: abs(f(s)) - band, t[k], t[k + 1], xtol=1e-14)


@pytest.mark.parametrize("definition", MATLAB_DEFS)
def test_first_order_analytic(definition):
    tau = 0.5
    t = np.linspace(0, 10 * tau, 201)  # coarse: 40 samples per time constant
    m = step_metrics(t, 1 - np.exp(-t / tau), yfinal=1.0, definition=definition)
    # rise 10 % -> 90 %: tau ln 9; 2 % band: tau ln 50; no overshoot
    assert m.rise_time == pytest.approx(tau * math.log(9), rel=2e-4)
    assert m.settling_time == pytest.approx(tau * math.log(50), rel=2e-4)
    assert m.overshoot == 0.0 and m.undershoot == 0.0
    assert m.steady_state_value == 1.0


@pytest.mark.parametrize("definition", MATLAB_DEFS)
@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_analytic(definition, zeta):
    t = np.linspace(0, 30, 3001)
    y = second_order(t, zeta)
    m = step_metrics(t, y, yfinal=1.0, definition=definition)
    os_exact = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert m.overshoot == pytest.approx(os_exact, rel=1e-5)
    if zeta == 0.5:
        assert round(m.overshoot, 2) == 16.30
    tp = math.pi / math.sqrt(1 - zeta**2)
    assert m.peak_time == pytest.approx(tp, abs=t[1])
    t10 = scipy.optimize.brentq(lambda s: second_order(s, zeta) - 0.1, 0, tp)
    t90 = scipy.optimize.brentq(lambda s: second_order(s, zeta) - 0.9, 0, tp)
    assert m.rise_time == pytest.approx(t90 - t10, rel=1e-4)
    # the peak error is |y(0) - 1| = 1, so both definitions use a band of 0.02
    ts = last_exit(lambda s: second_order(s, zeta) - 1, 0.02, 30)
    assert m.settling_time == pytest.approx(ts, rel=1e-4)


def test_matlab_documented_example():
    # MATLAB's stepinfo reference page: sys = tf([1 5 5],[1 1.65 5 6.5 2]),
    # S = stepinfo(sys); the values python-control's timeresp_test.py quotes.
    # MATLAB samples its own simulation coarsely: on a 1 ms grid the response
    # peaks at 2.6878 (overshoot 7.513 %) at t = 8.084 s, where MATLAB reports
    # 2.6873 / 7.4915 % / 8.053 s. Tolerances as python-control's test: times
    # to MATLAB's sample spacing (0.04 s here), values to 5e-3 relative.
    matlab = {"RiseTime": 3.8456, "SettlingTime": 27.9762, "SettlingMin": 2.0689,
              "SettlingMax": 2.6873, "Overshoot": 7.4915, "Undershoot": 0.0,
              "Peak": 2.6873, "PeakTime": 8.0530, "SteadyStateValue": 2.5}
    sys = ct.tf([1, 5, 5], [1, 1.65, 5, 6.5, 2])
    t = np.linspace(0, 60, 60001)
    _, y = ct.step_response(sys, t)
    for definition in MATLAB_DEFS:
        got = step_metrics(t, y, yfinal=2.5, definition=definition).as_dict()
        for key, value in matlab.items():
            if key.endswith("Time"):
                assert got[key] == pytest.approx(value, abs=0.04), (definition, key)
            else:
                assert got[key] == pytest.approx(value, rel=5e-3, abs=1e-12), (definition, key)


def test_initial_offset_and_yinit():
    # response from 2 to 5: y = 2 + 3 (1 - e^-t)
    t = np.linspace(0, 12, 1201)
    y = 2 + 3 * (1 - np.exp(-t))
    with_init = step_metrics(t, y, yfinal=5.0, yinit=2.0, definition="matlab")
    assert with_init.rise_time == pytest.approx(math.log(9), rel=1e-4)
    assert with_init.settling_time == pytest.approx(math.log(50), rel=1e-4)
    # yinit = 0 (MATLAB's default): rise levels 0.5 and 4.5, band 2 % of 5
    no_init = step_metrics(t, y, yfinal=5.0, definition="matlab")
    assert no_init.rise_time == pytest.approx(math.log(6), rel=1e-4)
    assert no_init.settling_time == pytest.approx(math.log(30), rel=1e-4)
    # R2021a: band 2 % of the peak error |2 - 5| = 3, independent of yinit
    old = step_metrics(t, y, yfinal=5.0, definition="matlab-r2021a")
    assert old.settling_time == pytest.approx(math.log(50), rel=1e-4)
    # undershoot: a response dipping below yinit first
    y2 = 1 - np.exp(-t) - 0.5 * t * np.exp(-2 * t) * 4
    m2 = step_metrics(t, y2, yfinal=1.0)
    dip = -np.min(1 - np.exp(-t) - 2 * t * np.exp(-2 * t))
    assert m2.undershoot == pytest.approx(100 * dip, rel=1e-3)


@pytest.mark.parametrize("definition", DEFINITIONS)
def test_negative_final_value_mirrors(definition):
    t = np.linspace(0, 30, 3001)
    y = second_order(t, 0.5)
    pos = step_metrics(t, y, definition=definition)
    neg = step_metrics(t, -y, definition=definition)
    assert neg.overshoot == pytest.approx(pos.overshoot, rel=1e-12)
    assert neg.settling_time == pytest.approx(pos.settling_time, rel=1e-12)
    assert neg.rise_time == pytest.approx(pos.rise_time, rel=1e-12)
    assert neg.settling_min == pytest.approx(-pos.settling_max, rel=1e-12)
    assert neg.steady_state_value == pytest.approx(-pos.steady_state_value)
    assert neg.overshoot == pytest.approx(16.30, abs=0.01)


# (control.step_info itself divides by a zero final value: not our definition)
@pytest.mark.parametrize("definition, value", [
    (d, v) for d in DEFINITIONS for v in (3.0, -1.5, 0.0)
    if not (d == "python-control" and v == 0.0)])
def test_flat_signal_no_nan(definition, value):
    t = np.linspace(0, 1, 11)
    m = step_metrics(t, np.full(11, value), definition=definition)
    for name, v in m.to_dict().items():
        if name != "definition":
            assert np.isfinite(v), name
    assert m.overshoot == 0.0 and m.settling_time == 0.0


def test_python_control_is_step_info():
    t = np.linspace(0, 60, 6001)
    _, y = ct.step_response(ct.tf([1, 5, 5], [1, 1.65, 5, 6.5, 2]), t)
    ours = step_metrics(t, y, definition="python-control").as_dict()
    theirs = ct.step_info(y, t)
    assert ours == theirs
    ours = step_metrics(t, y, yfinal=2.5, definition="python-control").as_dict()
    assert ours == ct.step_info(y, t, yfinal=2.5)


def test_two_dimensional_input_matches_rows():
    t = np.linspace(0, 20, 2001)
    Y = np.vstack([second_order(t, 0.3), -2 * second_order(t, 0.6), 1 - np.exp(-t)])
    both = step_metrics(t, Y)
    assert isinstance(both, tuple) and len(both) == 3
    for row, m in zip(Y, both, strict=True):
        assert m == step_metrics(t, row)


def test_interpolation_removes_first_order_grid_error():
    # settling time on a coarse and a fine grid: interpolated crossings agree to
    # second order, python-control's sample-based ones only to the spacing.
    f = lambda s: second_order(s, 0.4)  # noqa: E731
    coarse, fine = np.linspace(0, 30, 301), np.linspace(0, 30, 300001)
    ours = [step_metrics(t, f(t), yfinal=1.0).settling_time for t in (coarse, fine)]
    theirs = [step_metrics(t, f(t), yfinal=1.0, definition="python-control").settling_time
              for t in (coarse, fine)]
    dt = coarse[1]
    assert abs(ours[0] - ours[1]) < 0.02 * dt
    assert abs(theirs[0] - theirs[1]) > 0.1 * dt


def test_metrics_continuous_in_a_parameter():
    # a small change of the damping ratio moves the metrics a little (no grid steps)
    t = np.linspace(0, 30, 601)
    a = step_metrics(t, second_order(t, 0.5), yfinal=1.0)
    b = step_metrics(t, second_order(t, 0.5 + 1e-6), yfinal=1.0)
    assert abs(a.settling_time - b.settling_time) < 1e-4
    assert abs(a.overshoot - b.overshoot) < 1e-3
    assert a.settling_time != b.settling_time


def test_str_and_dicts():
    t = np.linspace(0, 20, 2001)
    m = step_metrics(t, second_order(t, 0.5))
    text = str(m)
    assert "[s]" in text and "[%]" in text and "matlab-r2021a" in text
    d = m.as_dict()
    assert list(d) == ["RiseTime", "SettlingTime", "SettlingMin", "SettlingMax", "Overshoot",
                       "Undershoot", "Peak", "PeakTime", "SteadyStateValue"]
    assert d["Overshoot"] == m.overshoot
    assert isinstance(m, StepMetrics) and m.to_dict()["definition"] == "matlab-r2021a"


def test_not_settled_is_nan_not_silent():
    t = np.linspace(0, 1, 101)
    m = step_metrics(t, np.sin(20 * t) + 2, yfinal=2.0)
    assert math.isnan(m.settling_time)


@pytest.mark.parametrize("kwargs, match", [
    ({"definition": "octave"}, "definition"),
    ({"settling_threshold": 0.0}, "settling_threshold"),
    ({"settling_threshold": 1.5}, "settling_threshold"),
    ({"rise_limits": (0.9, 0.1)}, "rise_limits"),
    ({"rise_limits": 0.5}, "rise_limits"),
    ({"yfinal": [1.0, 2.0]}, "yfinal"),
    ({"yinit": np.nan}, "yinit"),
    ({"yinit": 1.0, "definition": "python-control"}, "yinit"),
])
def test_bad_arguments(kwargs, match):
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match=match):
        step_metrics(t, t, **kwargs)


def test_bad_data():
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="y must"):
        step_metrics(t, t[:5])
    with pytest.raises(ValueError, match="increasing"):
        step_metrics(t[::-1], t)
    y = t.copy()
    y[3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        step_metrics(t, y)
