"""Bad inputs of the core modules: parameters, TOML files, model, equilibria, systems,
tracking, comparison, frequency response, ``armctl info`` and ``armctl track``."""

from __future__ import annotations

import numpy as np

from armctl import (
    ArmParameters,
    compare_models,
    equilibrium,
    linear_system,
    load_vector,
    mass_matrix,
    modal_table,
    nonlinear_equilibrium,
    nonlinear_system,
    track,
    transmissibility,
)
from armctl.nonlinear import accelerations
from armctl.tracking import UnstableSystemError
from tests.bad_inputs import Bad, BadCli

P = ArmParameters.thesis()
UNSTABLE = P.replace(k4=50000.0, kt=100.0)  # largest pole +48 1/s (issue 10, item 1)


def _write(name, data: bytes):
    def make(tmp):
        path = tmp / name
        path.write_bytes(data)
        return path
    return make


def _toml(text: str, name: str = "p.toml"):
    return _write(name, text.encode("utf-8"))


def _saved(params, name="p.toml"):
    def make(tmp):
        path = tmp / name
        params.save(path)
        return path
    return make


def _load(make):
    return lambda tmp: ArmParameters.load(make(tmp))


_VALID = "".join(f"{k} = {v!r}\n" for k, v in P.to_dict().items())

CASES = [
    # -- ArmParameters -----------------------------------------------------------------
    Bad("params-negative-mass", lambda: P.replace(m1=-1.0), ValueError, r"m1 .*\[kg\].*-1\.0"),
    Bad("params-nan-spring", lambda: P.replace(k3=float("nan")), ValueError, r"k3 .*nan"),
    Bad("params-string-value", lambda: P.replace(c2="5"), ValueError, r"c2 must be a real"),
    Bad("params-bool-value", lambda: P.replace(J=True), ValueError, r"J must be a real"),
    Bad("params-theta-nom-range", lambda: P.replace(theta_nom=2.0), ValueError, r"theta_nom"),
    Bad("params-replace-unknown", lambda: P.replace(k6=1.0), TypeError, r"k6"),
    Bad("params-from-dict-none", lambda: ArmParameters.from_dict(None), TypeError,
        r"parameters must be a mapping.*NoneType"),
    Bad("params-from-dict-str", lambda: ArmParameters.from_dict("m1"), TypeError,
        r"parameters must be a mapping.*str"),
    Bad("params-from-dict-missing", lambda: ArmParameters.from_dict({"m1": 1.0}), ValueError,
        r"missing design parameter.*'k1'"),
    Bad("params-from-dict-unknown", lambda: ArmParameters.from_dict({**P.to_dict(), "k7": 1}),
        ValueError, r"unknown parameter.*'k7'"),
    Bad("params-design-vector-strings", lambda: ArmParameters.from_design_vector(["a"] * 15),
        ValueError, r"x must be 15 real numbers"),
    Bad("params-design-vector-length", lambda: ArmParameters.from_design_vector([1.0] * 3),
        ValueError, r"x: expected 15 design values, got 3"),
    Bad("params-design-vector-base", lambda: ArmParameters.from_design_vector(
        P.design_vector(), base="x"), TypeError, r"base must be ArmParameters.*str"),
    Bad("params-design-vector-negative", lambda: ArmParameters.from_design_vector(
        -P.design_vector()), ValueError, r"m1 must be finite and > 0 \[kg\], got -0\.42"),
    # -- TOML files --------------------------------------------------------------------
    Bad("toml-key-above-table", _load(_toml("k1 = -5\n[parameters]\n" + _VALID)), ValueError,
        r"p\.toml: unknown top-level key\(s\) \['k1'\] outside \[parameters\]", needs_tmp=True),
    Bad("toml-parameters-not-table", _load(_toml("parameters = 5\n")), ValueError,
        r"p\.toml: 'parameters' must be a table", needs_tmp=True),
    Bad("toml-binary-file", _load(_write("b.toml", bytes(range(256)))), ValueError,
        r"b\.toml: not a UTF-8 text file", needs_tmp=True),
    Bad("toml-utf16-file", _load(_write("u.toml", _VALID.encode("utf-16"))), ValueError,
        r"u\.toml: not a UTF-8 text file", needs_tmp=True),
    Bad("toml-syntax", _load(_toml("k1 = = 3\n")), ValueError, r"p\.toml: not valid TOML",
        needs_tmp=True),
    Bad("toml-string-value", _load(_toml(_VALID.replace("k2 = ", "k2 = 'x' #"))), ValueError,
        r"p\.toml: k2 must be a real number", needs_tmp=True),
    Bad("toml-negative-in-table", _load(_toml("[parameters]\n" + _VALID.replace(
        "kt = ", "kt = -1.0 #"))), ValueError, r"p\.toml: kt must be finite and > 0",
        needs_tmp=True),
    Bad("toml-missing-file", lambda tmp: ArmParameters.load(tmp / "none.toml"), OSError,
        r"none\.toml", needs_tmp=True),
    Bad("toml-directory", lambda tmp: ArmParameters.load(tmp), ValueError,
        r"is a directory", needs_tmp=True),
    Bad("toml-empty-path", lambda: ArmParameters.load(""), ValueError,
        r"parameter file path is empty"),
    # -- model and equilibria ------------------------------------------------------------
    Bad("model-not-params", lambda: mass_matrix({"m1": 1.0}), TypeError,
        r"p must be ArmParameters, got dict"),
    Bad("equilibrium-z0-list", lambda: equilibrium(P, z0=[0.1, 0.2]), ValueError,
        r"z0 must be a single finite number \[m\], got \[0\.1, 0\.2\]"),
    Bad("equilibrium-torque-str", lambda: equilibrium(P, torque="x"), ValueError,
        r"torque must be a finite number \[N·m\], got 'x'"),
    Bad("load-vector-dz0-inf", lambda: load_vector(P, dz0=np.inf), ValueError, r"dz0"),
    Bad("nl-equilibrium-z0-list", lambda: nonlinear_equilibrium(P, z0=[0.1, 0.2]), ValueError,
        r"z0 must be a single finite number"),
    Bad("nl-equilibrium-torque-str", lambda: nonlinear_equilibrium(P, torque="x"), ValueError,
        r"torque must be a finite number"),
    Bad("nl-equilibrium-xtol", lambda: nonlinear_equilibrium(P, xtol=0.0), ValueError,
        r"xtol must be a positive"),
    Bad("linear-system-tiny-J", lambda: linear_system(P.replace(J=1e-300)), ValueError,
        r"mass matrix M .*singular.*J=1e-300"),
    Bad("nonlinear-system-tiny-J", lambda: nonlinear_system(P.replace(J=1e-300)), ValueError,
        r"mass matrix M .*singular.*J=1e-300"),
    Bad("nonlinear-system-dict", lambda: nonlinear_system(P.to_dict()), TypeError,
        r"p must be ArmParameters"),
    Bad("accelerations-params-type", lambda: accelerations(np.zeros(5), np.zeros(5), 5),
        TypeError, r"params must be a mapping or ArmParameters, got int"),
    # -- tracking --------------------------------------------------------------------------
    Bad("track-unstable-raise", lambda: track(UNSTABLE, on_unstable="raise"),
        UnstableSystemError, r"unstable: pole at \+48\.05 1/s"),
    Bad("track-on-unstable-value", lambda: track(P, on_unstable="ignore"), ValueError,
        r"on_unstable must be one of \('flag', 'raise'\)"),
    Bad("track-solve-ivp-method", lambda: track(P, model="nonlinear", solve_ivp_method="bogus"),
        ValueError, r"solve_ivp_method must be one of .*'bogus'"),
    Bad("track-rtol-str", lambda: track(P, model="nonlinear", rtol="tight"), ValueError,
        r"rtol must be a positive finite number, got 'tight'"),
    Bad("track-atol-negative", lambda: track(P, atol=-1.0), ValueError, r"atol must be"),
    Bad("track-t-final-zero", lambda: track(P, t_final=0.0), ValueError,
        r"t_final must be a positive finite number \[s\], got 0\.0"),
    Bad("track-t-final-str", lambda: track(P, t_final="1"), ValueError, r"t_final .*'1'"),
    Bad("track-z0-array", lambda: track(P, z0=np.array([0.1, 0.2])), ValueError,
        r"z0 must be a single finite number"),
    Bad("track-model", lambda: track(P, model="hybrid"), ValueError,
        r"model must be one of \('linear', 'nonlinear'\), got 'hybrid'"),
    Bad("track-feedforward", lambda: track(P, feedforward="jacobian"), ValueError,
        r"feedforward must be one of"),
    Bad("track-patient-type", lambda: track(P, patient="x"), TypeError,
        r"patient must be ArmParameters, got str"),
    Bad("track-timepts-nonuniform", lambda: track(P, timepts=[0.0, 0.1, 0.3]), ValueError,
        r"timepts must be uniformly spaced"),
    Bad("track-too-stiff-explicit", lambda: track(P.replace(ct=1e6), model="nonlinear",
                                                  controller="lqr"),
        ValueError, r"too stiff for solve_ivp_method='RK45'.*Radau"),
    # -- linear versus nonlinear -----------------------------------------------------------
    Bad("compare-dt-not-divisor", lambda: compare_models(P, dt=0.3), ValueError,
        r"t_final / dt must be a positive integer, got t_final=1\.0 s, dt=0\.3 s"),
    Bad("compare-dt-negative", lambda: compare_models(P, dt=-1e-3), ValueError,
        r"dt must be a positive finite number \[s\]"),
    Bad("compare-z0-str", lambda: compare_models(P, z0="big"), ValueError, r"z0 .*'big'"),
    Bad("compare-method", lambda: compare_models(P, solve_ivp_method="euler"), ValueError,
        r"solve_ivp_method must be one of"),
    Bad("compare-rtol", lambda: compare_models(P, rtol=0.0), ValueError, r"rtol must be"),
    Bad("compare-too-stiff-explicit", lambda: compare_models(P.replace(ct=1e6)), ValueError,
        r"too stiff for solve_ivp_method='RK45'"),
    Bad("track-fast-oscillation-any-method", lambda: track(
        P.replace(k1=1e12), model="nonlinear", t_final=0.2, solve_ivp_method="LSODA"),
        ValueError, r"oscillates too fast to simulate: a mode at 2.45e\+05 Hz"),
    BadCli("cli-track-too-stiff", lambda tmp: [
        "track", "--model", "nonlinear", "--controller", "lqr", "--solve-ivp-method", "RK45",
        "--params", str(_saved(P.replace(ct=1e6))(tmp))], 1,
        r"too stiff for solve_ivp_method='RK45'"),
    BadCli("cli-track-bad-method", ["track", "--solve-ivp-method", "bogus"], 1,
           r"solve_ivp_method must be one of .*'bogus'"),
    Bad("compare-not-params", lambda: compare_models(None), TypeError,
        r"p must be ArmParameters, got NoneType"),
    # -- frequency response ---------------------------------------------------------------
    Bad("transmissibility-plot-kwarg", lambda: transmissibility(P).plot(foo=1), TypeError,
        r"unexpected keyword argument\(s\) \['foo'\]"),
    Bad("transmissibility-source", lambda: transmissibility(P).dc_gain("x"), ValueError,
        r"source must be one of \('z0', 'T'\), got 'x'"),
    Bad("transmissibility-band", lambda: transmissibility(P).peaks(band_hz=(10.0, 1.0)),
        ValueError, r"band_hz must satisfy 0 < low < high"),
    Bad("transmissibility-plot-dof", lambda: transmissibility(P).plot(dofs=["z9"]), ValueError,
        r"unknown dof 'z9'"),
    Bad("modal-table-not-params", lambda: modal_table("thesis"), TypeError,
        r"p must be ArmParameters, got str"),
    # -- armctl info / track ------------------------------------------------------------
    BadCli("cli-info-binary-params", lambda tmp: ["info", "--params", str(_write(
        "bin.toml", bytes(range(256)))(tmp))], 1, r"bin\.toml: not a UTF-8 text file"),
    BadCli("cli-info-utf16-params", lambda tmp: ["info", "--params", str(_write(
        "u16.toml", _VALID.encode("utf-16"))(tmp))], 1, r"u16\.toml: not a UTF-8"),
    BadCli("cli-info-empty-params", ["info", "--params", ""], 1, r"--params: empty path"),
    BadCli("cli-info-key-above-table", lambda tmp: ["info", "--params", str(_toml(
        "k1 = -5\n[parameters]\n" + _VALID)(tmp))], 1, r"p\.toml: unknown top-level key"),
    BadCli("cli-info-tiny-J", lambda tmp: ["info", "--params", str(_saved(
        P.replace(J=1e-300))(tmp)), "--json"], 1, r"mass matrix M .*J=1e-300",
           stdout_json=True),
    BadCli("cli-track-unstable", lambda tmp: ["track", "--params", str(_saved(UNSTABLE)(tmp))],
           4, r"unstable \(pole at \+48\.05 1/s\)"),
    BadCli("cli-track-unstable-json", lambda tmp: ["track", "--json", "--params",
                                                   str(_saved(UNSTABLE)(tmp))],
           4, r"unstable", stdout_json=True),
    BadCli("cli-track-bad-t-final", ["track", "--t-final", "-1"], 1,
           r"t_final must be a positive finite number"),
    BadCli("cli-track-bad-model", ["track", "--model", "hybrid"], 2, r"--model"),
    BadCli("cli-track-save-suffix", lambda tmp: ["track", "--t-final", "0.01", "--save",
                                                 str(tmp / "x.txt")], 1, r"\.csv or \.npz"),
]
