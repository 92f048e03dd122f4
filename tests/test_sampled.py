"""Sampled-data designs: plant, margins, patients' stability, batched simulation.

Independent references: ``control.c2d`` for the discretisation, the closed
loop's eigenvalues for the gain margin, ``control.dlqe``'s predictor gain for
the Kalman filter, and a per-patient simulation written here (the law stepped
by hand, the arm integrated between samples by ``scipy.integrate.solve_ivp``
at rtol 1e-10 on the right-hand side lambdified from tests/sympy_arm.py).
"""

from __future__ import annotations

import dataclasses
import math

import control as ct
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
import sympy as sp

import armctl
from armctl.controllers import arm_linearization
from armctl.kernels import numba_available
from armctl.sampled import (
    Actuator,
    Sensors,
    measurement_noise,
    sampled_lqg,
    sampled_pid,
    sampled_plant,
    sampled_smc,
    simulate_sampled_batch,
)
from tests.sympy_arm import NAMES, derive

BACKENDS = ["numpy"] + (["numba"] if numba_available() else [])


@pytest.fixture(scope="module")
def p():
    return armctl.ArmParameters.thesis()


@pytest.fixture(scope="module")
def population(p):
    # The Monte Carlo's 1000 ±6 % patients (seed 0).
    return armctl.sample_patients(p)


@pytest.fixture(scope="module")
def designs(p):
    return {"LQG": sampled_lqg(p), "PID": sampled_pid(p), "SMC": sampled_smc(p)}


def test_hardware_defaults_and_errors():
    s, a = Sensors(), Actuator()
    assert s.encoder_step == pytest.approx(2 * math.pi / 2**17)
    assert s.noise_std()[0] == pytest.approx(s.encoder_step * math.sqrt(1 / 12 + 0.25))
    assert a.torque_limit == armctl.thesis.TORQUE_LIMIT
    for bad in ({"encoder_bits": 0}, {"encoder_bits": 2.5}, {"encoder_noise": -1.0},
                {"displacement_noise": 0.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            Sensors(**bad)
    with pytest.raises(ValueError, match="time_constant"):
        Actuator(time_constant=0.0)
    with pytest.raises(ValueError, match="displacement"):
        Sensors(displacement="theta").measured(armctl.arm_model("thesis"))
    # Reading: rounding to the step after the noise.
    y = np.array([[3.4 * s.encoder_step], [1e-3]])
    got = s.read(y, np.array([[0.2 * s.encoder_step], [1e-4]]))
    np.testing.assert_allclose(got[:, 0], [4 * s.encoder_step, 1.1e-3], rtol=1e-15)


def test_plant_is_c2d_of_arm_and_actuator(p):
    pl = sampled_plant(p, sample_time=2e-3, delay=2)
    N = pl.A.shape[0]
    tau = pl.actuator.time_constant
    Ac = np.block([[pl.A, pl.B[:, None]], [np.zeros((1, N)), np.full((1, 1), -1 / tau)]])
    Bc = np.concatenate([np.zeros(N), [1 / tau]])[:, None]
    d = ct.c2d(ct.ss(Ac, Bc, np.eye(N + 1), 0), 2e-3, method="zoh")
    scale = np.abs(d.A).max()
    np.testing.assert_allclose(pl.Phi[:N + 1, :N + 1], d.A, atol=1e-13 * scale)
    # The delay line: the oldest command drives the hold, the newest enters the line.
    np.testing.assert_allclose(pl.Phi[:N + 1, N + 1], d.B[:, 0], atol=1e-13 * scale)
    assert pl.Phi[N + 2, N + 1] == 0 and pl.Phi[N + 1, N + 2] == 1
    np.testing.assert_array_equal(pl.Gamma, np.eye(N + 3)[-1])
    assert pl.states[-2:] == ("u[k-2]", "u[k-1]")


def test_kalman_gain_matches_dlqe_predictor(designs):
    # The record's filter: ẑ⁺ = Φ(I − MC)ẑ + ΦM e + Γu; dlqe's predictor gain is L = ΦM.
    c = designs["LQG"]
    pl = c.plant
    Rn = np.diag(pl.sensors.noise_std() ** 2)
    L, _, _ = ct.dlqe(pl.Phi, pl.Gamma_w[:, None], pl.C, [[1.0]], Rn)
    nz = pl.Phi.shape[0]
    # With e alone (ξ = 0, unsaturated), the predicted state is ΦM e + Γ u.
    e = np.eye(pl.C.shape[0])
    u, xi = c.step(np.zeros((nz + 1, e.shape[1])), e)
    pred = xi[:nz] - pl.Gamma[:, None] * u
    np.testing.assert_allclose(pred, L, rtol=1e-8, atol=1e-10 * np.abs(L).max())


@pytest.mark.parametrize("name", ["LQG", "PID", "SMC"])
def test_default_designs_meet_the_margins(designs, name):
    # Issue requirement at 1 kHz, one-sample delay, 2 ms actuator lag: GM ≥ 6 dB, PM ≥ 45°.
    m = designs[name].margins()
    assert m["gain_margin_db"] >= 6.0 and m["phase_margin_deg"] >= 45.0, m
    assert designs[name].spectral_radius() < 1.0


def test_gain_margin_is_where_the_closed_loop_loses_stability(designs):
    # Independent of the frequency response: scale the command by the gain margin.
    c = designs["LQG"]
    gm = 10 ** (c.margins()["gain_margin_db"] / 20)
    pl = c.plant

    def radius(k):
        G = k * pl.Gamma[:, None]
        Ak, Bk, Ck, Dk = c.linearized()
        A = np.block([[pl.Phi + G @ Dk @ pl.C, G @ Ck], [Bk @ pl.C, Ak]])
        return np.abs(np.linalg.eigvals(A)).max()

    assert radius(gm * 0.999) < 1.0 < radius(gm * 1.001)


def test_design_prints_itself(designs):
    text = str(designs["PID"])
    for word in ("Ts = 1 ms", "delay 1 sample", "17-bit encoder", "lag 2 ms", "±60 N·m",
                 "kp [N·m/rad]", "GM", "PM", "disk margin"):
        assert word in text, word


# -- the batched simulation against a per-patient one written here ---------------------
@pytest.fixture(scope="module")
def sympy_rhs():
    d = derive()
    args = [d["P"][n] for n in NAMES] + list(d["q"]) + list(d["qd"]) + [d["z0"], d["dz0"],
                                                                         d["T"]]
    M = sp.lambdify(args, d["M"], "numpy")
    rest = sp.lambdify(args, d["rest"], "numpy")

    def acc(P, q, qd, T):
        a = [P[n] for n in NAMES] + list(q) + list(qd) + [0.0, 0.0, T]
        return np.linalg.solve(np.array(M(*a), float), -np.array(rest(*a), float).ravel())

    def equilibrium(P, z0):
        def res(q):
            a = [P[n] for n in NAMES] + list(q) + [0.0] * 5 + [z0, 0.0, 0.0]
            return np.array(rest(*a), float).ravel()
        return scipy.optimize.fsolve(res, np.zeros(5), xtol=1e-14)

    return acc, equilibrium


def _by_hand(c, P, z0, noise, K, acc, equilibrium):
    """One patient: the law stepped by hand, solve_ivp between samples."""
    pl, s, tau = c.plant, c.plant.sensors, c.plant.actuator.time_constant
    Ts, Tmax = pl.sample_time, pl.actuator.torque_limit
    x = np.concatenate([equilibrium(P, z0), np.zeros(6)])
    xi = np.zeros(len(c.states))
    sent = 0.0                  # the command in the one-sample delay line
    theta, torque, margin = [], [], np.inf
    for k in range(K):
        raw = (x[4] + noise[0, k]) / s.encoder_step
        margin = min(margin, abs(raw - math.floor(raw) - 0.5))
        e = np.array([s.encoder_step * round(raw), x[3] + noise[1, k]]) - pl.setpoint
        u_lin = c.Ck[0] @ xi + c.Dk[0] @ e
        u = u_lin
        if c.Cs is not None:
            sv = c.Cs[0] @ xi + c.Ds[0] @ e
            margin = min(margin, abs(sv) / 1e-2)       # |s| / (0.01 N·m): sign(s) is posed
            u = u_lin - c.switching_torque * np.sign(sv)
        u_sat = min(max(u, -Tmax), Tmax)
        xi = c.Ak @ xi + c.Bk @ e + c.Bu * (u_sat - u_lin) + c.Baw * (u_sat - u)
        u = u_sat
        theta.append(x[4] - pl.equilibrium[4])
        torque.append(x[10])
        held, sent = sent, u

        def rhs(t, X, held=held):
            return np.concatenate([X[5:10], acc(P, X[:5], X[5:10], X[10]),
                                   [(held - X[10]) / tau]])

        x = scipy.integrate.solve_ivp(rhs, (k * Ts, (k + 1) * Ts), x, method="DOP853",
                                      rtol=1e-10, atol=1e-14).y[:, -1]
    return np.array(theta), np.array(torque), margin


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["LQG", "SMC"])
def test_batch_agrees_with_solve_ivp_per_patient(p, designs, sympy_rhs, name, backend):
    c = designs[name]
    K = 100
    patients = armctl.sample_patients(p, 2, seed=3)
    r = simulate_sampled_batch(c, patients, duration=K * c.sample_time, seed=5,
                               engine=armctl.Engine(backend=backend))
    noise = measurement_noise(c.plant.sensors, patients.indices, K, seed=5)
    for i in range(2):
        P = {k: float(v[i]) for k, v in patients.params.items()}
        th, T, margin = _by_hand(c, P, float(patients.z0[i]), noise[:, i], K, *sympy_rhs)
        # The comparison is posed only if no reading sits at a rounding boundary (1e-5
        # counts is 4.8e-10 rad; the two simulations differ by ~3e-11 rad), nor s at 0.
        assert margin > 1e-5, f"a reading is {margin:.2g} counts from a rounding boundary"
        np.testing.assert_allclose(r.theta_error[i], th, rtol=0, atol=1e-7)
        np.testing.assert_allclose(r.torque[i], T, rtol=0, atol=1e-5)
    assert np.ptp(r.torque) > 0.1          # the loop is doing something


@pytest.mark.parametrize("name", ["LQG", "PID", "SMC"])
def test_every_patient_is_stable_on_its_sampled_loop(designs, population, name):
    # The 1000 ±6 % patients of the Monte Carlo (seed 0), each on its own linearization.
    s = armctl.patient_stability(designs[name], population)
    assert s.stable.all(), str(s)
    assert f"{s.stable.size}/{s.stable.size} patients stable" in str(s)


def test_patient_stability_detects_an_unstable_patient(p, designs):
    # The nominal arm as a patient reproduces the design's radius; the same patient
    # behind a command gain 1.2× the gain margin (the law's output scaled, its
    # estimator's model of the command not) is unstable.
    c = designs["LQG"]
    gm = 10 ** (c.margins()["gain_margin_db"] / 20)
    sample = armctl.sample_patients(p, 1, dispersion=0.0)
    s = armctl.patient_stability(c, sample)
    assert s.spectral_radius[0] == pytest.approx(c.spectral_radius(), abs=1e-6)
    louder = dataclasses.replace(c, Ck=1.2 * gm * c.Ck, Dk=1.2 * gm * c.Dk)
    assert not armctl.patient_stability(louder, sample).stable[0]


def test_hardware_sweep_finer_encoder_less_sensor_torque(p):
    # Regression-free physics: 20 bits against 12 at 1 kHz, same patients and noise seed.
    from armctl.sampled import hardware_sweep

    s = hardware_sweep(p, armctl.sample_patients(p, 3), rates=(1000,), bits=(12, 20),
                       duration=0.3)
    assert s.sensor_torque_rms.shape == (1, 2)
    assert s.sensor_torque_rms[0, 1] < 0.25 * s.sensor_torque_rms[0, 0]
    assert s.p99_theta_error[0, 1] < s.p99_theta_error[0, 0]
    assert "| 1000 | 20 |" in s.table()


def test_bad_inputs_are_named(p, designs):
    for kw, word in (({"sample_time": 0.0}, "sample_time"), ({"delay": -1}, "delay"),
                     ({"sensors": "17"}, "sensors"), ({"allowed": {"zz": 1.0}}, "allowed")):
        with pytest.raises((ValueError, TypeError), match=word):
            sampled_lqg(p, **kw)
    with pytest.raises(ValueError, match="crossover_hz"):
        sampled_pid(p, crossover_hz=600.0)
    with pytest.raises(ValueError, match="reaching_rate"):
        sampled_smc(p, reaching_rate=3000.0)
    with pytest.raises(TypeError, match="SampledController"):
        simulate_sampled_batch(armctl.lqr_controller(p), armctl.sample_patients(p, 1))
    with pytest.raises(TypeError, match="patients"):
        armctl.patient_stability(designs["PID"], [p])
    with pytest.raises(ValueError, match="duration"):
        simulate_sampled_batch(designs["LQG"], armctl.sample_patients(p, 1), duration=-1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_open_loop_and_rate_limit(p, backend):
    from armctl.sampled import sampled_open_loop

    engine = armctl.Engine(backend=backend)
    pats = armctl.sample_patients(p, 2)
    r = simulate_sampled_batch(sampled_open_loop(p), pats, duration=0.05, engine=engine)
    assert np.all(r.torque == 0) and np.all(r.command == 0)
    # A 200 N·m/s rate limit bounds the torque's change per sample by 0.2 N·m; without
    # it the LQG's first samples change the torque faster.
    limited = sampled_lqg(p, actuator=Actuator(rate_limit=200.0))
    r = simulate_sampled_batch(limited, pats, duration=0.05, ideal_sensors=True, engine=engine)
    assert np.abs(np.diff(r.torque, axis=1)).max() <= 0.2 + 1e-9
    free = simulate_sampled_batch(sampled_lqg(p), pats, duration=0.05, ideal_sensors=True,
                                  engine=engine)
    assert np.abs(np.diff(free.torque, axis=1)).max() > 0.2


@pytest.mark.parametrize("name", ["LQG", "PID", "SMC"])
def test_backends_and_executors_agree(p, designs, name):
    # The compiled loop sums the law in sequence, numpy by BLAS: the same numbers to
    # rounding. Chunks on a process pool give the in-process run's numbers exactly.
    pats = armctl.sample_patients(p, 6)
    runs = {b: simulate_sampled_batch(designs[name], pats, duration=0.2,
                                      engine=armctl.Engine(backend=b)) for b in BACKENDS}
    for r in runs.values():
        np.testing.assert_allclose(r.theta_error, runs["numpy"].theta_error, rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(r.torque, runs["numpy"].torque, rtol=0, atol=1e-9)
    with armctl.process_pool(2) as pool:
        pooled = simulate_sampled_batch(designs[name], pats, duration=0.2,
                                        engine=armctl.Engine(chunk_size=4, executor=pool))
    alone = simulate_sampled_batch(designs[name], pats, duration=0.2)
    for k in ("theta_error", "torque", "command"):
        np.testing.assert_array_equal(getattr(pooled, k), getattr(alone, k))


def test_other_arm_model():
    # Generic over the model: arm6 (six DOFs) with the same defaults, where the engine's
    # linearization handles it.
    p6 = armctl.arm_model("arm6").defaults()
    try:
        arm_linearization(p6)
    except ValueError as exc:
        pytest.skip(f"arm_linearization does not handle arm6 yet: {exc}")
    c = sampled_lqg(p6)
    assert len(c.plant.states) == len(p6.model.states) + 2
    m = c.margins()
    assert m["gain_margin_db"] >= 6.0 and m["phase_margin_deg"] >= 45.0, m
    pats = armctl.sample_patients(p6, 5)
    assert armctl.patient_stability(c, pats).stable.all()
    r = simulate_sampled_batch(c, pats, duration=0.2)
    assert (r.status == "ok").all() and np.isfinite(r.torque).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_diverging_patient_is_flagged_not_dropped(p, designs, backend):
    # Three times the gain margin at the command: the loop leaves the ±π/2 bound.
    c = designs["LQG"]
    gm = 10 ** (c.margins()["gain_margin_db"] / 20)
    loud = dataclasses.replace(c, Ck=3 * gm * c.Ck, Dk=3 * gm * c.Dk)
    r = simulate_sampled_batch(loud, armctl.sample_patients(p, 1), duration=1.0,
                               engine=armctl.Engine(backend=backend))
    assert r.status.tolist() == ["diverged"]
    assert np.isnan(r.final_theta_error[0]) and np.isnan(r.torque[0, -1])
    assert np.isfinite(r.torque[0, 0])
    assert "1 diverged" in str(r)


def test_results_plot_and_serialise(p, designs):
    import json

    import matplotlib

    matplotlib.use("Agg")
    from armctl.sampled import hardware_sweep

    r = simulate_sampled_batch(designs["PID"], armctl.sample_patients(p, 2), duration=0.02)
    assert len(r.plot()[1].lines) == 2
    s = hardware_sweep(p, armctl.sample_patients(p, 1), rates=(500,), bits=(14,),
                       duration=0.02)
    assert len(s.plot()[0].lines) == 1
    json.dumps([r.to_dict(), s.to_dict(), designs["SMC"].to_dict(),
                armctl.patient_stability(designs["PID"], armctl.sample_patients(p, 2)).to_dict()])


def test_smc_obeys_gaos_reaching_law_on_its_design_model(designs):
    # On the nominal discrete model with exact readings and the estimator started at the
    # true state, s_k+1 = (1 − q Ts) s_k − η sign(s_k) exactly (Gao, Wang, Homaifa 1995).
    c = designs["SMC"]
    pl = c.plant
    rho = 1 - c.design["reaching_rate [1/s]"] * c.sample_time
    rng = np.random.default_rng(0)
    z = rng.normal(0, 1e-5, pl.Phi.shape[0])
    xi = np.concatenate([z, [0.0]])[:, None]
    s = []
    for _ in range(30):
        e = (pl.C @ z)[:, None]
        s.append(float(c.Cs[0] @ xi[:, 0] + c.Ds[0] @ e[:, 0]))
        u, xi = c.step(xi, e)
        z = pl.Phi @ z + pl.Gamma * u[0]
    s = np.array(s)
    expected = rho * s[:-1] - c.switching_torque * np.sign(s[:-1])
    np.testing.assert_allclose(s[1:], expected, rtol=0, atol=1e-9 * c.switching_torque)
    assert np.sign(s).min() < 0 < np.sign(s).max()       # it reached the band and chatters


def test_lqg_gain_is_the_dare_solution_on_the_estimate(p, designs):
    # K from scipy's discrete Riccati equation on [z; ι] built here, Bryson weights of the
    # continuous designs (actuator and delay states unweighted); with a zero innovation
    # the law is u = −K [ẑ; ι].
    from armctl.controllers import DEFAULT_ALLOWED_DEVIATIONS as allowed

    c = designs["LQG"]
    pl = c.plant
    nz = pl.Phi.shape[0]
    A = np.zeros((nz + 1, nz + 1))
    A[:nz, :nz] = pl.Phi
    A[nz, pl.states.index("theta")], A[nz, nz] = pl.sample_time, 1.0
    B = np.append(pl.Gamma, 0.0)[:, None]
    q = [1 / allowed[s] ** 2 for s in pl.model.states] + [0.0, 0.0]
    Q = np.diag(q + [1 / allowed["theta_integral"] ** 2])
    R = np.array([[1 / allowed["T"] ** 2]])
    S = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    rng = np.random.default_rng(1)
    z = rng.normal(0, 1e-4, (nz, 3))
    iota = rng.normal(0, 1e-6, (1, 3))
    u, _ = c.step(np.vstack([z, iota]), pl.C @ z)
    np.testing.assert_allclose(u, -(K @ np.vstack([z, iota]))[0], rtol=1e-6)


def test_pid_crosses_over_at_10_hz_with_its_difference_equations(p, designs):
    # |C(z) P(z)| = 1 at 10 Hz, with C(z) from the documented difference equations and
    # P(z) = z⁻¹ · (ZOH of arm + actuator lag, control.c2d).
    c = designs["PID"]
    pl, d = c.plant, c.design
    Ts, tau_a = pl.sample_time, pl.actuator.time_constant
    N = pl.A.shape[0]
    Ac = np.block([[pl.A, pl.B[:, None]], [np.zeros((1, N)), np.full((1, 1), -1 / tau_a)]])
    Bc = np.concatenate([np.zeros(N), [1 / tau_a]])[:, None]
    G = ct.c2d(ct.ss(Ac, Bc, np.eye(N + 1)[[4]], 0), Ts)
    z = np.exp(1j * 2 * np.pi * 10.0 * Ts)
    a = d["tau [s]"] / (d["tau [s]"] + Ts)
    b = d["kd [N·m·s/rad]"] / (d["tau [s]"] + Ts)
    C = d["kp [N·m/rad]"] + d["ki [N·m/(rad·s)]"] * Ts / (z - 1) + b * (z - 1) / (z - a)
    L = C * complex(np.asarray(G(z)).ravel()[0]) / z
    assert abs(L) == pytest.approx(1.0, rel=1e-9)


def test_compare_sampled_rows(p):
    from armctl.sampled import compare_sampled

    cmp = compare_sampled(p, armctl.sample_patients(p, 2), designs=("pid",), duration=0.05)
    names = [r["controller"] for r in cmp.rows]
    assert names == ["open loop", "PID"]
    assert cmp.rows[0]["peak_torque_Nm"] == 0 and cmp.rows[0]["sensor_torque_rms_Nm"] == 0
    assert cmp.rows[1]["sensor_torque_rms_Nm"] > 0 and cmp.rows[1]["stable"] == "2/2"
    assert "| PID |" in cmp.table() and "Ts = 1 ms" in str(cmp)


def test_results_print_and_show_as_html(p, designs):
    # What a notebook shows: a short text view that says what the object holds (not a dump
    # of its arrays) and an HTML table with the same numbers.
    from armctl.sampled import compare_sampled, hardware_sweep

    pats = armctl.sample_patients(p, 2)
    batch = simulate_sampled_batch(designs["LQG"], pats, duration=0.02)
    cmp = compare_sampled(p, pats, duration=0.02)
    sweep = hardware_sweep(p, pats, rates=(1000,), bits=(17,), duration=0.02)
    stab = armctl.patient_stability(designs["LQG"], pats)
    for obj in (batch, cmp, sweep, stab):
        text, page = repr(obj), obj._repr_html_()
        assert text.startswith(f"<{type(obj).__name__}>") and "array(" not in text
        assert len(text) < 2000 and page.startswith("<table>")
    lqg = next(r for r in cmp.rows if r["controller"] == "LQG")
    assert f"{lqg['gain_margin_db']:.3g}" in cmp._repr_html_()
    assert f"{np.percentile(np.abs(batch.final_theta_error), 99):.4g}" in batch._repr_html_()
    assert "2/2 patients stable" in repr(stab) and "| 1000 | 17 |" in repr(sweep)
