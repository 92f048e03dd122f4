"""Controller designs: LQR = control.lqr on an independent linearization, Riccati, margins."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from armctl import ArmParameters, nonlinear_equilibrium, nonlinear_system
from armctl.controllers import (
    CONTROLLERS,
    arm_linearization,
    bryson_weights,
    lqg_controller,
    lqr_controller,
    make_controller,
    pid_controller,
    sliding_mode_controller,
)


@pytest.fixture(scope="module")
def p():
    return ArmParameters.thesis()


@pytest.fixture(scope="module")
def lin(p):
    """Central differences of nonlinear_system's scalar update function (not the
    broadcasting ``accelerations`` that armctl's linearization differentiates)."""
    sys = nonlinear_system(p)
    xe = np.concatenate([nonlinear_equilibrium(p), np.zeros(5)])
    h = 1e-6
    A = np.empty((10, 10))
    for j in range(10):
        d = np.zeros(10)
        d[j] = h
        A[:, j] = (sys.dynamics(0, xe + d, np.zeros(3))
                   - sys.dynamics(0, xe - d, np.zeros(3))) / (2 * h)
    B = (sys.dynamics(0, xe, [1.0, 0, 0]) - sys.dynamics(0, xe, np.zeros(3)))[:, None]
    return A, B


def test_linearization_is_the_jacobian(p, lin):
    A, B, _ = arm_linearization(p)
    np.testing.assert_allclose(A, lin[0], rtol=1e-6, atol=1e-9 * np.abs(A).max())
    np.testing.assert_allclose(B, lin[1], rtol=1e-12)
    # python-control's own (one-sided, eps 1e-6) linearization agrees to ~1e-4.
    xe = np.concatenate([nonlinear_equilibrium(p), np.zeros(5)])
    sys = ct.linearize(nonlinear_system(p), xe, np.zeros(3))
    assert np.allclose(A, sys.A, rtol=1e-3, atol=1e-5 * np.abs(A).max())


def test_lqr_gain_is_control_lqr(p, lin):
    rng = np.random.default_rng(1)
    Q = np.diag(10.0 ** rng.uniform(-2, 6, 10))
    R = np.array([[0.04]])
    c = lqr_controller(p, Q, R, integral=False)
    K, S, E = ct.lqr(lin[0], lin[1], Q, R)
    assert c.gain.shape == (1, 10)
    # The two Jacobians differ by ~1e-9 relative (difference truncation); the
    # Riccati solution amplifies that to ~1e-5 in the weakly controllable z gains.
    np.testing.assert_allclose(c.gain, K, rtol=5e-5, atol=1e-7 * np.abs(K).max())
    # Exactly control.lqr of armctl's own linearization.
    A, B, _ = arm_linearization(p)
    np.testing.assert_allclose(c.gain, ct.lqr(A, B, Q, R)[0], rtol=1e-12)


def test_riccati_residual_is_zero(p):
    c = lqr_controller(p, integral=False)
    Q, R = bryson_weights(integral=False)
    A, B = c.A, c.B
    S = np.asarray(ct.care(A, B, Q, R)[0])
    res = A.T @ S + S @ A - S @ B @ np.linalg.solve(R, B.T) @ S + Q
    assert np.max(np.abs(res)) < 1e-8 * np.max(np.abs(Q))
    np.testing.assert_allclose(c.gain, np.linalg.solve(R, B.T @ S), rtol=1e-8)


def test_lqi_closed_loop_poles_in_left_half_plane(p):
    c = lqr_controller(p)              # integral=True by default
    assert c.gain.shape == (1, 11) and c.kind == "lqi"
    poles = np.linalg.eigvals(c.closed_loop_matrix())
    assert poles.size == 11 and np.all(poles.real < 0)
    # The same poles as the augmented design of control.lqr.
    A, B = c.A, c.B
    Aa = np.block([[A, np.zeros((10, 1))], [np.eye(10)[[4]], np.zeros((1, 1))]])
    Ba = np.vstack([B, [[0.0]]])
    Q, R = bryson_weights(integral=True)
    _, _, E = ct.lqr(Aa, Ba, Q, R)
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(E), rtol=1e-7)


def test_bryson_rule(p):
    Q, R = bryson_weights({"theta": 2e-4, "T": 4.0})
    assert Q[4, 4] == pytest.approx(1 / 2e-4**2) and R[0, 0] == pytest.approx(1 / 16)
    assert Q[0, 0] == pytest.approx(1 / 1e-2**2)


def test_lqg_estimator_is_kalman(p):
    c = lqg_controller(p)
    assert c.measured == ("theta", "y1")
    L = np.asarray(c.design["kalman_gain"])
    d = c.design
    Ts = d["noise_sample_time_s"]
    C = np.eye(10)[[4, 3]]
    L2, _, _ = ct.lqe(c.A, c.B, C, [[d["disturbance_std_Nm"] ** 2 * Ts]],
                      np.diag(np.asarray(d["sensor_noise_std"]) ** 2 * Ts))
    # The filter's Riccati solution has a condition number of about 6e19 (a nearly
    # unobservable mode), so last-bit differences of the BLAS (its thread count, its
    # kernel) move the gain by up to ~3e-7 relative: 1e-6, not 1e-9.
    np.testing.assert_allclose(L, L2, rtol=1e-6)
    assert np.all(np.linalg.eigvals(c.closed_loop_matrix()).real < 0)


def test_pid_tuning_rule_and_margins(p):
    c = pid_controller(p, crossover_hz=10.0)
    d = c.design
    wc = 2 * math.pi * 10.0
    assert d["Ti_s"] == pytest.approx(4 / wc) and d["Td_s"] == pytest.approx(0.25 / wc)
    # |C(j wc) G(j wc)| = 1 with G = T -> theta of the design linearization.
    s = ct.tf("s")
    C = d["kp"] + d["ki"] / s + d["kd"] * s / (d["filter_tau_s"] * s + 1)
    G = ct.ss(c.A, c.B, np.eye(10)[[4]], [[0.0]])
    Lw = complex(np.squeeze((C * ct.tf(G))(1j * wc)))
    assert abs(Lw) == pytest.approx(1.0, rel=1e-9)
    # The phase margin is read at that crossover.
    assert d["gain_crossover_rad_s"] == pytest.approx(wc, rel=1e-3)
    assert d["phase_margin_deg"] == pytest.approx(180 + math.degrees(np.angle(Lw)), abs=0.05)


def test_lqg_gain_margin_is_where_the_closed_loop_loses_stability(p):
    # Independent of the frequency response: scale the plant's torque input by the margin.
    c = make_controller(p, "lqg")
    gm = c.margins()["gain_margin"]

    def abscissa(k):
        return np.linalg.eigvals(c.closed_loop_matrix(B=k * c.B)).real.max()

    assert abscissa(gm * 0.999) < 0.0 < abscissa(gm * 1.001)


def test_every_named_controller_is_stable(p):
    for name in CONTROLLERS:
        c = make_controller(p, name)
        assert np.all(np.linalg.eigvals(c.closed_loop_matrix()).real < 0), name
        assert c.torque_limit == 60.0


def test_smc_linearization_is_the_boundary_layer_law(p):
    c = sliding_mode_controller(p)
    _, _, _, Dc = c.linearized()
    # d u_fb / d theta_dot inside the layer: -J (lam + eta/phi) - dPhi/dtheta_dot.
    J = p.J
    # Phi's rate derivative at rest: from the nominal model (independent finite difference).
    from armctl.nonlinear import generalized_forces
    x = c.equilibrium
    h = 1e-6

    def Phi(xx):
        Q = generalized_forces(xx[:5], xx[5:], p.to_dict())
        ph = xx[4] + p.theta_nom
        return Q[4] + p.Lg * math.sin(ph) * Q[2] - p.Lg * math.cos(ph) * Q[3]

    d = np.zeros(10)
    d[9] = h
    dPhi = (Phi(x + d) - Phi(x - d)) / (2 * h)
    assert -Dc[0, 9] == pytest.approx(-J * (c.lam + c.eta / c.phi) - dPhi, rel=1e-6)


def test_the_controllers_own_torque_limit_is_applied_and_recorded(p):
    """One home for the saturation: the Controller's ``torque_limit``. Issue case: a
    0.5 N·m LQR in a 20-patient Monte Carlo applied 0.785 N·m and recorded 60; a 0.1 N·m
    LQR in ``track`` applied 0.388 N·m. The feedforward alone needs ~0.4-0.8 N·m, so
    both limits are reached and the peak must equal the limit."""
    from armctl import monte_carlo, track

    c = lqr_controller(p, torque_limit=0.5)
    mc = monte_carlo(p, n=20, controller=c)
    assert mc.settings["torque_limit"] == 0.5
    assert np.nanmax(mc.peak_torque) == pytest.approx(0.5, abs=1e-12)
    tr = track(p, model="nonlinear", controller=lqr_controller(p, torque_limit=0.1),
               t_final=0.3)
    assert np.max(np.abs(tr.torque)) == pytest.approx(0.1, abs=1e-12)
    assert tr.feedforward.limit == 0.1
    # a name is designed with the given limit; a conflicting limit is refused
    named = monte_carlo(p, n=2, controller="lqr", torque_limit=0.3)
    assert named.settings["torque_limit"] == 0.3
    with pytest.raises(ValueError, match=r"torque_limit=30 N·m differs from the "
                                         r"controller's own limit ±0.5 N·m"):
        monte_carlo(p, n=2, controller=c, torque_limit=30.0)


def test_lqg_rejects_a_misspelt_noise_signal_as_sensor_noise_does(p):
    from armctl.closedloop import SensorNoise

    typo = {"Theta": 1e-3, "y_1": 5.0}
    with pytest.raises(ValueError, match=r"noise: unknown signal 'Theta'") as a:
        lqg_controller(p, noise=typo)
    with pytest.raises(ValueError, match=r"noise: unknown signal 'Theta'") as b:
        SensorNoise(std=typo)
    assert str(a.value) == str(b.value)
    # the correct spelling changes the design (the defaults are 1e-5 rad and 1e-5 m)
    c = lqg_controller(p, noise={"theta": 1e-3, "y1": 5e-3})
    assert c.design["sensor_noise_std"] == [1e-3, 5e-3]


@pytest.mark.parametrize("changes", [dict(k4=50000.0, kt=2.0), dict(kt=1e-9),
                                     dict(k4=1e-9, kt=1e-9)], ids=["k4-kt", "kt", "k4-kt-0"])
def test_lqg_of_an_unstable_or_marginal_design_solves_the_filter_riccati_equation(p, changes):
    """Designs the report meets (an unstable or nearly marginal arm) made ``control.lqe``
    refuse ``B·QN·Bᵀ`` as "QN must be a symmetric matrix" (the product is not symmetric
    to the last bit for every B). The gain must solve the filter's algebraic Riccati
    equation ``A P + P Aᵀ − P Cᵀ RN⁻¹ C P + B QN Bᵀ = 0``, written out here. The
    equation is ill-conditioned (RN = σ²·Ts ≈ 4e-13 against QN = 4e-3): its residual is
    ~6e-8 of its largest term for these designs (and for Table 5.2), hence 1e-6."""
    c = lqg_controller(p.replace(**changes))
    d = c.design
    A, B = c.A, c.B
    C = np.eye(10)[[4, 3]]                               # theta, y1
    Ts = d["noise_sample_time_s"]
    QN = d["disturbance_std_Nm"] ** 2 * Ts
    RN = np.diag(np.asarray(d["sensor_noise_std"]) ** 2 * Ts)
    P = np.asarray(d["kalman_covariance"])
    L = np.asarray(d["kalman_gain"])
    residual = A @ P + P @ A.T - P @ C.T @ np.linalg.solve(RN, C @ P) + QN * (B @ B.T)
    scale = np.max(np.abs(P @ C.T @ np.linalg.solve(RN, C @ P)))
    assert np.max(np.abs(residual)) <= 1e-6 * scale
    np.testing.assert_allclose(L, P @ C.T @ np.linalg.inv(RN), rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(L)))
    assert np.all(np.linalg.eigvals(A - L @ C).real < 0)
