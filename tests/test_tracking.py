"""Tests of armctl.tracking: the feedforward torque applied to the linear and nonlinear arm."""

import json

import matplotlib
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from armctl import (
    ArmParameters,
    damping_matrix,
    equilibrium,
    feedforward_torque,
    load_vector,
    mass_matrix,
    nonlinear_equilibrium,
    nonlinear_system,
    reference_trajectories,
    stiffness_matrix,
    track,
)
from armctl.cli import main
from armctl.nonlinear import accelerations
from armctl.tracking import UnstableSystemError, UnstableSystemWarning, arm_poles

matplotlib.use("Agg")

P = ArmParameters.thesis()


def ref_states(refs):
    """q, q̇, q̈ of the references at a scalar t in [0, 1], from their coefficients."""
    a = refs.coefficients                       # (5, 8), double precision
    r = refs.rates[:, None] * np.arange(1, 9)   # (5, 8): r_d n

    def states(t):
        e = a * np.exp(-r * t)
        return e.sum(axis=1), (-r * e).sum(axis=1), (r**2 * e).sum(axis=1)
    return states


def row5_linear(p):
    m5, c5, k5 = mass_matrix(p)[4], damping_matrix(p)[4], stiffness_matrix(p)[4]
    f5 = load_vector(p)[4]
    return lambda q, qd, qdd: m5 @ qdd + c5 @ qd + k5 @ q - f5


def row5_nonlinear(p):
    """Left-hand side of eq. (3.43)(5), as printed (with the dots of erratum 5)."""
    def T(q, qd, qdd):
        ph = q[4] + p.theta_nom
        s, c, L = np.sin(ph), np.cos(ph), p.L
        return ((p.J + p.m3 * p.Lg**2) * qdd[4] + p.m3 * p.Lg * (-qdd[2] * s + qdd[3] * c)
                + p.ct * qd[4] - p.c4 * L * s * (qd[2] - L * qd[4] * s)
                + p.c5 * L * c * (qd[3] + L * qd[4] * c) + p.kt * ph
                - p.k4 * L * s * (q[2] + L * c) + p.k5 * L * c * (q[3] + L * s)
                + p.m3 * p.g * p.Lg * c)
    return T


def torque_fn(p, refs, model):
    """The feedforward torque as an exact function of time, computed independently."""
    states = ref_states(refs)
    row5 = row5_linear(p) if model == "linear" else row5_nonlinear(p)
    return lambda t: row5(*states(t))


@pytest.fixture(scope="module")
def linear_run():
    return track(P, z0=0.15)


def test_linear_against_analytic_response(linear_run):
    # On [0, 1] s the torque is exactly a constant plus a sum of exponentials e^(λt),
    # λ ∈ {−1.5n} ∪ {−0.5n}, so the response of ẋ = A x + b T(t) (eq. 3.50 about K⁻¹F) is
    # analytic: x(t) = e^(At) (x(0) − x_c − Σ x_λ) + x_c + Σ x_λ e^(λt), with
    # x_c = −A⁻¹ b T_c and x_λ = (λI − A)⁻¹ b w_λ.
    res = linear_run
    refs = res.references
    M, C, K, F = mass_matrix(P), damping_matrix(P), stiffness_matrix(P), load_vector(P)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((5, 5)), np.eye(5)], [-Minv @ K, -Minv @ C]])
    b = np.concatenate([np.zeros(5), Minv[:, 4]])
    T_c = -F[4]
    lams, weights, weights_ld = [], [], []
    for d in range(5):
        for n, a in enumerate(refs.coefficients_extended[d], start=1):
            lam = -refs.rates[d] * n
            lams.append(lam)
            m, c, k = (np.longdouble(X[4, d]) for X in (M, C, K))
            weights_ld.append((m * lam**2 + c * lam + k) * a)
            weights.append(float(weights_ld[-1]))
    x_c = -np.linalg.solve(A, b * T_c)
    x_l = [np.linalg.solve(lam * np.eye(10) - A, b * w)
           for lam, w in zip(lams, weights, strict=True)]
    q_e = equilibrium(P)
    x0 = np.concatenate([equilibrium(P, z0=0.15) - q_e, np.zeros(5)])
    free0 = x0 - x_c - np.sum(x_l, axis=0)
    idx = np.arange(0, 1001, 25)
    for k in idx:
        t = res.timepts[k]
        x = (scipy.linalg.expm(A * t) @ free0 + x_c
             + sum(xl * np.exp(lam * t) for xl, lam in zip(x_l, lams, strict=True)))
        # forced_response holds the torque piecewise linear on a 0.5 ms grid: measured 3.2e-8.
        assert np.allclose(res.simulated[:, k], q_e + x[:5], rtol=0, atol=1e-7), t
    # The analytic torque is the feedforward torque.
    tt = res.timepts[idx].astype(np.longdouble)
    T_an = T_c + sum(w * np.exp(lam * tt) for lam, w in zip(lams, weights_ld, strict=True))
    assert np.allclose(res.torque[idx], T_an.astype(float), rtol=0, atol=1e-9)


def test_linear_result_shapes_and_start(linear_run):
    res = linear_run
    assert res.timepts.shape == (1001,) and res.timepts[-1] == 1.0
    assert res.reference.shape == res.simulated.shape == res.errors.shape == (5, 1001)
    assert res.torque.shape == (1001,)
    # Starts at rest in the z0 equilibrium, where the reference starts too.
    assert np.allclose(res.simulated[:, 0], equilibrium(P, z0=0.15), atol=1e-14)
    assert np.allclose(res.errors[:, 0], 0.0, atol=1e-12)


def test_linear_reaches_the_target_by_0_35_s(linear_run):
    # Thesis section 5.4: "within 0.35 sec". Measured: |error| < 2e-5 m / 2e-4 rad at 0.35 s.
    e = np.abs(linear_run.error_at(0.35))
    assert np.all(e[:4] < 2e-5) and e[4] < 2e-4
    # ... but the unactuated hand does not follow its reference on the way (it drops at once
    # when the excitation is removed): tracking errors of centimetres around t = 0.05 s.
    assert np.max(np.abs(linear_run.errors[0])) > 0.01


def test_linear_settles_to_the_unforced_equilibrium():
    res = track(P, z0=0.15, t_final=3.0)
    assert np.allclose(res.simulated[:, -1], equilibrium(P), rtol=0, atol=1e-9)
    assert np.allclose(res.torque[res.timepts > 1.0], 0.0, atol=1e-9)


def test_patient_differs_from_design():
    patient = P.replace(kt=1.06 * P.kt, m3=0.94 * P.m3)
    res = track(P, z0=0.15, patient=patient)
    # The patient starts in its own equilibrium; the nominal reference does not.
    assert np.allclose(res.simulated[:, 0], equilibrium(patient, z0=0.15), atol=1e-14)
    assert np.allclose(res.errors[:, 0], equilibrium(patient, z0=0.15)
                       - equilibrium(P, z0=0.15), atol=1e-14)
    # initial="patient": references start from the patient's measured displacements.
    res2 = track(P, z0=0.15, patient=patient, initial="patient")
    assert np.allclose(res2.errors[:, 0], 0.0, atol=1e-12)
    # and end at the nominal target: the patient's own equilibrium differs from it.
    assert np.allclose(res2.errors[:, -1], equilibrium(patient) - equilibrium(P), atol=2e-5)


@pytest.mark.slow
def test_nonlinear_against_independent_solve():
    # Nonlinear design on the nonlinear arm, compared with Radau at tight tolerance using
    # eq. (3.43)'s closed-form accelerations and the torque of eq. (3.43)(5) evaluated
    # exactly (input_output_response sees it sampled every 0.5 ms, linearly interpolated).
    res = track(P, z0=0.25, model="nonlinear", t_final=0.2)
    Tf = torque_fn(P, res.references, "nonlinear")
    prm = P.to_dict()

    def rhs(t, x):
        return np.concatenate([x[5:], accelerations(x[:5], x[5:], prm, torque=Tf(t))])

    x0 = np.concatenate([nonlinear_equilibrium(P, z0=0.25), np.zeros(5)])
    t_eval = res.timepts[::20]
    sol = scipy.integrate.solve_ivp(rhs, (0.0, 0.2), x0, method="DOP853", t_eval=t_eval,
                                    rtol=1e-10, atol=1e-13)
    assert sol.success
    got = res.simulated[:, ::20]
    assert np.allclose(got, sol.y[:5], rtol=0, atol=1e-8)    # measured 1e-9 (θ)
    assert np.allclose(res.simulated[:, 0], nonlinear_equilibrium(P, z0=0.25), atol=1e-14)


@pytest.mark.slow
def test_linear_design_leaves_a_steady_state_error_on_the_nonlinear_arm():
    # The linear design drives towards K⁻¹F (eq. 3.52), the nonlinear arm settles at its own
    # equilibrium: the elbow-angle error is the difference of the two, about 0.55°.
    res = track(P, z0=0.15, model="nonlinear", feedforward="linear")
    gap = nonlinear_equilibrium(P) - equilibrium(P)
    assert np.degrees(abs(gap[4])) == pytest.approx(0.55, abs=0.01)
    assert np.allclose(res.error_at(1.0), gap, rtol=0, atol=2e-5)
    assert res.design == "linear" and res.model == "nonlinear"


def test_save_csv_and_npz(linear_run, tmp_path):
    res = linear_run
    csv = res.save(tmp_path / "run.csv")
    data = np.loadtxt(csv, delimiter=",")
    assert data.shape == (1001, 12)
    assert np.allclose(data[:, 0], res.timepts)
    assert np.allclose(data[:, 1:6].T, res.reference, rtol=1e-11, atol=1e-14)
    assert np.allclose(data[:, 6:11].T, res.simulated, rtol=1e-11, atol=1e-14)
    assert np.allclose(data[:, 11], res.torque, rtol=1e-11, atol=1e-12)
    npz = res.save(tmp_path / "run.npz")
    with np.load(npz) as z:
        assert np.array_equal(z["simulated"], res.simulated)
        assert str(z["model"]) == "linear"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.npz"]  # no temp left
    with pytest.raises(ValueError, match=r"\.csv or \.npz"):
        res.save(tmp_path / "run.txt")


def test_to_dict_and_plot(linear_run):
    d = json.loads(json.dumps(linear_run.to_dict()))
    assert set(d["errors_at"]) == {"0.35", "1"}
    assert len(d["reference"]["theta"]) == 1001
    fig = linear_run.plot()
    assert len(fig.axes) == 6
    import matplotlib.pyplot as plt
    plt.close(fig)
    assert "error at 0.35 s" in str(linear_run)


@pytest.mark.parametrize("kw, exc, match", [
    ({"model": "hybrid"}, ValueError, "model"),
    ({"feedforward": "hybrid"}, ValueError, "feedforward"),
    ({"z0": np.nan}, ValueError, "z0"),
    ({"t_final": -1.0}, ValueError, "t_final"),
    ({"timepts": np.array([0.1, 0.5])}, ValueError, "start at 0"),
    ({"timepts": np.array([0.0, 0.5, 0.4])}, ValueError, "increasing"),
    ({"timepts": np.array([0.0, 0.1, 0.3])}, ValueError, "uniformly spaced"),
    ({"initial": "measured"}, ValueError, "initial"),
    ({"patient": {"kt": 1.0}}, TypeError, "patient"),
    ({"tolerance": 1e-3}, TypeError, "tolerance"),
])
def test_bad_input(kw, exc, match):
    with pytest.raises(exc, match=match):
        track(P, **kw)


def test_torque_limit_raise():
    from armctl import TorqueLimitError
    with pytest.raises(TorqueLimitError):
        track(P, z0=0.25, torque_limit=5.0, on_limit="raise")
    assert not track(P, z0=0.25, torque_limit=5.0, t_final=0.5).feedforward.within_limit


def test_custom_timepts_and_refs_consistency():
    t = np.linspace(0.0, 1.2, 13)
    res = track(P, z0=0.05, timepts=t)
    assert np.array_equal(res.timepts, t)
    refs = reference_trajectories(P, z0=0.05)
    assert np.allclose(res.reference, refs.position(t))
    assert np.allclose(res.torque, feedforward_torque(P, refs, t).torque)


def test_cli_track_json(capsys):
    assert main(["track", "--z0", "0.05", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "linear" and out["z0_m"] == 0.05
    assert out["peak_torque_Nm"] == pytest.approx(
        feedforward_torque(P, reference_trajectories(P, z0=0.05),
                           np.linspace(0, 1, 2001)).peak, rel=1e-3)
    assert set(out["errors"]) == {"0.35", "1"}


def test_cli_track_text_plot_save_and_limit(tmp_path, capsys):
    png, csv = tmp_path / "t.png", tmp_path / "t.csv"
    assert main(["track", "--plot", str(png), "--save", str(csv)]) == 0
    assert png.stat().st_size > 1000 and csv.exists()
    assert "Tracking: linear design on the linear arm" in capsys.readouterr().out
    assert main(["track", "--z0", "0.25", "--limit", "5"]) == 3       # over the limit
    assert "EXCEEDS" in capsys.readouterr().out


def _load_script(name):
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "analyses" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_analysis_scripts_run_headless(tmp_path, capsys):
    _load_script("fig_5_14_references").main([str(tmp_path)])
    out = capsys.readouterr().out
    assert "Peak feedforward torque" in out
    _load_script("fig_5_20_tracking").main([str(tmp_path), "--linear-only"])
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(names) == 11          # Figs. 5.14-5.24
    assert names[0] == "fig_5_14_reference_z1.png" and names[-1] == "fig_5_24_tracking_theta.png"


# -- issue 10: an unstable arm is never reported as a normal result -----------------------

UNSTABLE = P.replace(k4=50000.0, kt=100.0)


def _quadratic_eigenvalues(p):
    """Roots of det(M λ² + C λ + K) = 0 from the eq. (3.50) matrices (companion form)."""
    M, C, K = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    Z, I5 = np.zeros((5, 5)), np.eye(5)
    A = np.block([[Z, I5], [-K, -C]])
    B = np.block([[I5, Z], [Z, M]])
    return scipy.linalg.eigvals(A, B)


def test_unstable_design_is_flagged_not_reported_as_settled():
    lam = _quadratic_eigenvalues(UNSTABLE)
    assert np.max(lam.real) == pytest.approx(48.05, abs=0.01)     # the pole of issue 10
    with pytest.warns(UnstableSystemWarning, match=r"pole at \+48\.05 1/s"):
        res = track(UNSTABLE, z0=0.15)
    assert res.status == "unstable" and not res.ok
    assert res.max_pole_real == pytest.approx(np.max(lam.real), rel=1e-9)
    assert "UNSTABLE" in str(res) and "UNSTABLE" in res._repr_html_()
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["status"] == "unstable"
    with pytest.raises(UnstableSystemError, match="unstable"):
        track(UNSTABLE, on_unstable="raise")
    # The nominal arm is stable and says so.
    assert track(P, t_final=0.05).status == "ok"


def test_unstable_nonlinear_arm_is_flagged_too():
    # The arm falls over (θ error +82° at 1 s) but stays finite: the flag is what tells.
    with pytest.warns(UnstableSystemWarning):
        res = track(UNSTABLE, z0=0.15, model="nonlinear", t_final=0.3)
    assert res.status == "unstable"
    # Jacobian linearization about the true equilibrium (a pole at +11.7 1/s, where
    # eq. 3.50 about q = 0 has +48.05), against python-control's own linearize.
    import control
    x_e = np.concatenate([nonlinear_equilibrium(UNSTABLE), np.zeros(5)])
    ref = control.linearize(nonlinear_system(UNSTABLE), x_e, np.zeros(3)).poles()
    assert res.max_pole_real == pytest.approx(np.max(ref.real), rel=1e-5)
    assert np.max(arm_poles(UNSTABLE, "nonlinear").real) == pytest.approx(11.70, abs=0.01)


def test_cli_track_unstable_exits_4(tmp_path, capsys):
    path = tmp_path / "u.toml"
    UNSTABLE.save(path)
    assert main(["track", "--params", str(path), "--json"]) == 4
    out, err = capsys.readouterr()
    assert json.loads(out)["status"] == "unstable"
    assert "unstable (pole at +48.05 1/s)" in err


def test_short_horizon_works():
    # Issue 10: --t-final 0.0001 complained about timepts the user never passed.
    res = track(P, t_final=1e-4)
    assert res.timepts.tolist() == [0.0, 1e-4]
    assert main(["track", "--t-final", "0.0001", "--json"]) == 0


def test_html_has_the_rows_of_str(linear_run):
    html = linear_run._repr_html_()
    assert html.startswith("<table>") and "0.35 s" in html and "theta [deg]" in html
    e = linear_run.error_at(0.35)
    assert f"{1e3 * e[0]:.4g}" in html


# -- arm6: track against solve_ivp on the independent derivation (tests/arm6_sympy.py) ----------

def _arm6_torque(num, P6, refs, model):
    """The feedforward torque as an exact function of t from the independent equations."""
    from tests.test_feedforward import _coefficient_states
    M0, C0, K0, F0, _ = num["linear"](P6)
    a = refs.dofs.index("theta")

    def T(t):
        if t > refs.t_end:      # held references: the holding torque of the final state
            q, qd, qdd = refs.final, np.zeros(6), np.zeros(6)
        else:
            q, qd, qdd = (x[:, 0] for x in _coefficient_states(refs, [t]))
        if model == "linear":
            return M0[a] @ qdd + C0[a] @ qd + K0[a] @ q - F0[a]
        return num["equations"](P6, q, qd, qdd, 0.0, 0.0, 0.0)[a]
    return T


def test_arm6_linear_track_against_an_independent_solve():
    from armctl import arm_model
    from tests import arm6_sympy

    num = arm6_sympy.numeric()
    p6 = arm_model("arm6").defaults()
    P6 = p6.to_dict()
    res = track(p6, z0=0.15, t_final=0.2)
    assert res.dofs == arm6_sympy.DOFS and res.simulated.shape == (6, 201)
    M0, C0, K0, F0, B0 = num["linear"](P6)
    q0 = np.linalg.solve(K0, F0 + B0[:, 1] * 0.15)      # at rest under z0 (eq. 3.51)
    np.testing.assert_allclose(res.simulated[:, 0], q0, rtol=1e-10, atol=1e-14)
    Tf = _arm6_torque(num, P6, res.references, "linear")
    Minv = np.linalg.inv(M0)

    def rhs(t, x):
        return np.concatenate([x[6:], Minv @ (F0 + B0[:, 0] * Tf(t) - K0 @ x[:6] - C0 @ x[6:])])

    sol = scipy.integrate.solve_ivp(rhs, (0.0, 0.2), np.concatenate([q0, np.zeros(6)]),
                                    method="Radau", t_eval=res.timepts[::10], rtol=1e-10,
                                    atol=1e-13)
    assert sol.success
    # forced_response holds the sampled torque piecewise linear on 0.5 ms: a few 1e-8
    np.testing.assert_allclose(res.simulated[:, ::10], sol.y[:6], rtol=0, atol=2e-7)
    assert list(res.to_dict()["simulated"]) == list(arm6_sympy.DOFS)


def test_arm6_nonlinear_track_against_an_independent_solve():
    from armctl import arm_model
    from tests import arm6_sympy

    num = arm6_sympy.numeric()
    p6 = arm_model("arm6").defaults()
    P6 = p6.to_dict()
    res = track(p6, z0=0.15, model="nonlinear", t_final=0.1)
    Tf = _arm6_torque(num, P6, res.references, "nonlinear")

    def rhs(t, x):
        q, qd = x[:6], x[6:]
        return np.concatenate([qd, np.linalg.solve(num["mass"](P6, q),
                                                   -num["rest"](P6, q, qd, 0.0, 0.0, Tf(t)))])

    x0 = np.concatenate([res.simulated[:, 0], np.zeros(6)])
    assert np.max(np.abs(num["rest"](P6, x0[:6], np.zeros(6), 0.15, 0.0, 0.0))) < 1e-8
    sol = scipy.integrate.solve_ivp(rhs, (0.0, 0.1), x0, method="Radau",
                                    t_eval=res.timepts[::10], rtol=1e-10, atol=1e-13)
    assert sol.success
    np.testing.assert_allclose(res.simulated[:, ::10], sol.y[:6], rtol=0, atol=1e-8)
