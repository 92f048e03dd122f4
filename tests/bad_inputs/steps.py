"""Bad inputs of the step metrics, the free response, step tables and ``armctl step``."""

from __future__ import annotations

import numpy as np

from armctl import ArmParameters, free_response, step_metrics, step_table, system_step_metrics
from armctl.cli import EXIT_UNSTABLE

from . import Bad, BadCli

_T = np.linspace(0.0, 1.0, 11)
_P = ArmParameters.thesis()


def _unstable_params(tmp):
    path = tmp / "unstable.toml"
    ArmParameters.thesis().replace(k4=50000.0, kt=100.0).save(path)
    return ["step", "--params", str(path), "--z0", "0.15"]


def _unstable_params_json(tmp):
    return _unstable_params(tmp) + ["--json"]


CASES = [
    # -- step_metrics -------------------------------------------------------------------
    Bad("step_metrics-y-strings", lambda: step_metrics(_T, ["a"] * 11), ValueError,
        r"^y must be an array of real numbers"),
    Bad("step_metrics-y-short", lambda: step_metrics(_T, _T[:5]), ValueError,
        r"y must have shape \(11,\)"),
    Bad("step_metrics-y-nan", lambda: step_metrics(_T, np.r_[_T[:3], np.nan, _T[4:]]),
        ValueError, r"y must be finite"),
    Bad("step_metrics-timepts-decreasing", lambda: step_metrics(_T[::-1], _T), ValueError,
        r"timepts must be strictly increasing"),
    Bad("step_metrics-timepts-strings", lambda: step_metrics(["x", "y"], [0, 1]), ValueError,
        r"timepts must be an array of times"),
    Bad("step_metrics-timepts-one", lambda: step_metrics([0.0], [1.0]), ValueError,
        r"timepts must be a finite 1-D array of at least 2"),
    Bad("step_metrics-no-y", lambda: step_metrics(_T), TypeError, r"needs y"),
    Bad("step_metrics-definition", lambda: step_metrics(_T, _T, definition="octave"),
        ValueError, r"definition must be one of .*'octave'"),
    Bad("step_metrics-threshold-string",
        lambda: step_metrics(_T, _T, settling_threshold="2%"), ValueError,
        r"settling_threshold must be a real number, got '2%'"),
    Bad("step_metrics-threshold-one", lambda: step_metrics(_T, _T, settling_threshold=1.0),
        ValueError, r"settling_threshold must be in \(0, 1\)"),
    Bad("step_metrics-rise-limits", lambda: step_metrics(_T, _T, rise_limits=(0.9, 0.1)),
        ValueError, r"rise_limits must satisfy"),
    Bad("step_metrics-yfinal-string", lambda: step_metrics(_T, _T, yfinal="one"), ValueError,
        r"yfinal must be a number"),
    Bad("step_metrics-steady-state-shape",
        lambda: step_metrics(_T, np.vstack([_T, _T]), steady_state=[1.0, 2.0, 3.0]),
        ValueError, r"steady_state must be a scalar or have one value per signal \(2\)"),
    Bad("step_metrics-dt-mismatch", lambda: step_metrics(_T, _T, dt=0.3), ValueError,
        r"dt=0.3 s does not match timepts"),
    Bad("step_metrics-dt-negative", lambda: step_metrics(_T, _T, dt=-0.1), ValueError,
        r"dt must be None/0 \(continuous\), True or a positive"),
    Bad("step_metrics-pc-zero-final",
        lambda: step_metrics(_T, np.zeros(11), definition="python-control"), ValueError,
        r"python-control' needs a non-zero final value"),
    Bad("step_metrics-pc-yinit", lambda: step_metrics(_T, _T, yinit=1.0,
                                                      definition="python-control"),
        ValueError, r"yinit"),
    Bad("system_step_metrics-not-a-system", lambda: system_step_metrics([1, 2, 3]), TypeError,
        r"sys must be a control.StateSpace or TransferFunction, got list"),
    # -- free_response -------------------------------------------------------------------
    Bad("free_response-t_final-string", lambda: free_response(_P, t_final="1"), ValueError,
        r"t_final must be a positive finite number \[s\], got '1'"),
    Bad("free_response-t_final-negative", lambda: free_response(_P, t_final=-1.0), ValueError,
        r"t_final must be a positive finite number"),
    Bad("free_response-z0-none", lambda: free_response(_P, z0=None), ValueError,
        r"z0 must be a single finite number \[m\], got None"),
    Bad("free_response-z0-list", lambda: free_response(_P, z0=[0.1, 0.2]), ValueError,
        r"z0 must be a single finite number \[m\], got \[0.1, 0.2\]"),
    Bad("free_response-z0-nan", lambda: free_response(_P, z0=float("nan")), ValueError,
        r"z0 must be a single finite number"),
    Bad("free_response-timepts-unsorted", lambda: free_response(_P, timepts=[0.0, 0.2, 0.1]),
        ValueError, r"timepts must be strictly increasing"),
    Bad("free_response-timepts-negative", lambda: free_response(_P, timepts=[-0.1, 0.0, 0.1]),
        ValueError, r"timepts must start at t >= 0 \[s\], got -0\.1"),
    Bad("free_response-timepts-strings", lambda: free_response(_P, timepts=["a", "b"]),
        ValueError, r"timepts must be an array of times"),
    Bad("free_response-solve_ivp_method",
        lambda: free_response(_P, model="nonlinear", solve_ivp_method="bogus"), ValueError,
        r"solve_ivp_method must be one of .*'bogus'"),
    Bad("free_response-rtol", lambda: free_response(_P, model="nonlinear", rtol="tight"),
        ValueError, r"rtol must be a positive finite number, got 'tight'"),
    Bad("free_response-model", lambda: free_response(_P, model="hybrid"), ValueError,
        r"model must be one of \('linear', 'nonlinear'\), got 'hybrid'"),
    Bad("free_response-params", lambda: free_response({"k1": 1.0}), TypeError,
        r"p must be ArmParameters, got dict"),
    Bad("free_response-unknown-keyword", lambda: free_response(_P, method="RK45"), TypeError,
        r"free_response\(\) got unexpected keyword argument\(s\) \['method'\]"),
    # -- step_table ----------------------------------------------------------------------
    Bad("step_table-z0-nested", lambda: step_table(_P, z0=[[0.1, 0.2]]), ValueError,
        r"z0 must be a number or a non-empty 1-D sequence of numbers \[m\], "
        r"got \[\[0.1, 0.2\]\]"),
    Bad("step_table-z0-string", lambda: step_table(_P, z0="0.1"), ValueError,
        r"z0 must be a number or a 1-D sequence of numbers \[m\], got '0.1'"),
    Bad("step_table-z0-empty", lambda: step_table(_P, z0=[]), ValueError,
        r"z0 must be a number or a non-empty 1-D sequence"),
    Bad("step_table-z0-nan", lambda: step_table(_P, z0=[0.1, np.nan]), ValueError,
        r"z0 must be a single finite number \[m\], got nan"),
    Bad("step_table-z0-repeated", lambda: step_table(_P, z0=[0.1, 0.1]), ValueError,
        r"z0 must not repeat a value"),
    Bad("step_table-definition", lambda: step_table(_P, definition="octave"), ValueError,
        r"definition must be one of .*'octave'"),
    Bad("step_table-settling_threshold", lambda: step_table(_P, settling_threshold=2.0),
        ValueError, r"settling_threshold must be in \(0, 1\), got 2.0"),
    Bad("step_table-solve_ivp_method",
        lambda: step_table(_P, z0=0.15, model="nonlinear", solve_ivp_method="bogus"),
        ValueError, r"solve_ivp_method must be one of"),
    # -- armctl step ---------------------------------------------------------------------
    BadCli("cli-step-unstable", _unstable_params, EXIT_UNSTABLE,
           r"armctl step: warning: unstable: UNSTABLE: .*\+48.05 1/s"),
    BadCli("cli-step-unstable-json", _unstable_params_json, EXIT_UNSTABLE,
           r"armctl step: warning: unstable", stdout_json=True),
    BadCli("cli-step-too-short", ["step", "--z0", "0.15", "--t-final", "0.05"], EXIT_UNSTABLE,
           r"not settled: NOT SETTLED by t = 0.05 s .*theta at 15 cm"),
    BadCli("cli-step-t-final-negative", ["step", "--t-final", "-1"], 1,
           r"armctl step: error: t_final must be a positive finite number \[s\], got -1.0"),
    BadCli("cli-step-threshold", ["step", "--settling-threshold", "0"], 1,
           r"settling_threshold must be in \(0, 1\), got 0.0"),
    BadCli("cli-step-z0-repeated", ["step", "--z0", "0.1", "0.1"], 1,
           r"z0 must not repeat a value"),
]
