"""Closed loops: python-control interconnection vs an independent solve, batched vs single."""

from __future__ import annotations

import dataclasses
import warnings

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from armctl import (
    ArmParameters,
    Engine,
    feedforward_torque,
    monte_carlo,
    nonlinear_equilibrium,
    process_pool,
    reference_trajectories,
    sample_patients,
)
from armctl.closedloop import SensorNoise, closed_loop, simulate_closed_loop_batch
from armctl.controllers import (
    Controller,
    lqg_controller,
    lqr_controller,
    pid_controller,
    sliding_mode_controller,
)
from armctl.integrators import batch_equilibrium
from armctl.kernels import numba_available
from armctl.nonlinear import accelerations


@pytest.fixture(scope="module")
def p():
    return ArmParameters.thesis()


@pytest.fixture(scope="module")
def patients(p):
    s = sample_patients(p, n=6, seed=3)
    return s


def _backends():
    """The backends to check: numpy, and numba when it is installed (CI installs it)."""
    return ["numpy"] + (["numba"] if numba_available() else [])


def _iosim(sys, t, U):
    return ct.input_output_response(sys, t, U, sys.initial_state, solve_ivp_method="DOP853",
                                    solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})


@pytest.mark.parametrize("make", [lqr_controller, lqg_controller, pid_controller,
                                  sliding_mode_controller])
def test_interconnection_connects_every_signal(p, make):
    """No unused output or input: the arm outputs its coordinates and what the law measures."""
    c = make(p)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sys = closed_loop(p, c)
    arm = sys.syslist[0]
    assert arm.output_labels == [s for s in p.model.states
                                 if s in p.model.dofs or s in c.measured]


def test_interconnection_signals(p):
    sys = closed_loop(p, pid_controller(p))
    assert isinstance(sys, ct.InterconnectedSystem)
    assert sys.input_labels == ["z0", "dz0", "n_theta"]
    assert sys.output_labels == ["z1", "z2", "z3", "y1", "theta", "T"]


def test_closed_loop_matches_an_independent_solve(p, patients):
    """LQI on a ±6 % patient: closed_loop + input_output_response against the law
    written out here and solved by DOP853 at rtol 1e-10."""
    pat, z0 = patients.patients[1], float(patients.z0[1])
    c = lqr_controller(p)
    t = np.linspace(0.0, 0.05, 51)
    sys = closed_loop(p, c, patient=pat, z0=z0)
    res = _iosim(sys, t, np.zeros((sys.ninputs, t.size)))

    q0 = nonlinear_equilibrium(pat, z0=z0)
    refs = reference_trajectories(p, model="nonlinear", initial=q0,
                                  final=nonlinear_equilibrium(p))
    K, ki = c.gain[0, :10], c.gain[0, 10]
    Tt = 0.02
    P = pat.to_dict()

    def torque(tt, x):
        q, qd, qdd = refs.states(np.array([tt]))
        tff = feedforward_torque(p, refs, np.array([tt]), model="nonlinear").torque[0]
        xr = np.concatenate([q[:, 0], qd[:, 0]])
        tu = tff - K @ (x[:10] - xr) - ki * x[10]
        return min(max(tu, -60.0), 60.0), tu, x[4] - xr[4]

    def rhs(tt, x):
        T, tu, e = torque(tt, x)
        acc = accelerations(x[:5], x[5:10], P, torque=T)
        return np.concatenate([x[5:10], acc, [e - (T - tu) / (ki * Tt)]])

    x0 = np.concatenate([q0, np.zeros(6)])
    sol = solve_ivp(rhs, (0.0, t[-1]), x0, method="DOP853", t_eval=t, rtol=1e-10, atol=1e-12)
    assert sol.success
    assert np.max(np.abs(res.outputs[:5] - sol.y[:5])) < 1e-9
    T_ref = np.array([torque(tt, x)[0] for tt, x in zip(t, sol.y.T, strict=True)])
    assert np.max(np.abs(res.outputs[5] - T_ref)) < 1e-5


@pytest.mark.parametrize("make", [pid_controller, lqg_controller], ids=["pid", "lqg"])
def test_batch_equals_single_closed_loop(p, patients, make):
    """The batched closed-loop integrator against closed_loop + input_output_response,
    with sensor noise, for one patient each (PID measures θ; the LQG θ and y1 through
    control.create_estimator_iosystem)."""
    c = make(p)
    noise = SensorNoise({"theta": 1e-5, "y1": 1e-5}, seed=4)
    t = np.linspace(0.0, 0.05, 51)
    sel = [4]
    pats = [patients.patients[i] for i in sel]
    q0 = batch_equilibrium({k: np.array([getattr(q, k) for q in pats])
                            for k in pats[0].to_dict()}, z0=patients.z0[sel])
    batches = [simulate_closed_loop_batch(p, c, pats, q0, t, noise=noise, indices=sel,
                                          backend=b) for b in _backends()]
    for row, i in enumerate(sel):
        sys = closed_loop(p, c, patient=pats[row], z0=float(patients.z0[i]))
        nz = noise.signal(t, [i])[0][c.measured_index]
        res = _iosim(sys, t, np.vstack([np.zeros((2, t.size)), nz]))
        for batch in batches:
            assert np.max(np.abs(res.outputs[:5] - batch.positions[row])) < 1e-6
            # Torque: the state difference (~1e-9) times the feedback gains.
            assert np.max(np.abs(res.outputs[5] - batch.torque[row])) < 1e-3


@pytest.mark.parametrize("make", [lqg_controller, pid_controller], ids=["lqg", "pid"])
def test_batch_over_a_second_is_within_5e_8_of_a_tight_solve(p, patients, make):
    """Over the whole second (h = 8 ms, the Monte Carlo's step): the linear part of the
    batched loop is the chain-rule Jacobian at t = 0 (the arm's plus the feedback's exact
    torque coupling, −[Dc S, Cc]), so ETDRK4's error is the remainder's alone: 1.1e-8 m
    (LQG) and 8.3e-9 m (PID) on this patient against LSODA at rtol 1e-10. Without the
    coupling in the Jacobian (the stiff feedback, gains up to 5e5, left to the explicit
    stages) it was 6.4e-7 (LQG) and 1.3e-6 (PID)."""
    c = make(p)
    t = np.linspace(0.0, 1.0, 1001)
    pat, z0 = patients.patients[0], float(patients.z0[0])
    q0 = nonlinear_equilibrium(pat, z0=z0)[None]
    sys = closed_loop(p, c, patient=pat, z0=z0)
    ref = ct.input_output_response(sys, t, np.zeros((sys.ninputs, t.size)), sys.initial_state,
                                   solve_ivp_method="LSODA",
                                   solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    for backend in _backends():
        b = simulate_closed_loop_batch(p, c, [pat], q0, t, stride=8, backend=backend)
        err = np.max(np.abs(np.asarray(ref.outputs)[:5] - b.positions[0]))
        assert err < 5e-8, err


def test_chunking_does_not_change_noise_or_results(p, patients):
    c = lqr_controller(p)
    noise = SensorNoise({"theta": 1e-5, "theta_dot": 1e-3}, seed=7)
    t = np.linspace(0.0, 0.2, 201)
    pats = patients.patients
    q0 = batch_equilibrium({k: np.array([getattr(q, k) for q in pats])
                            for k in pats[0].to_dict()}, z0=patients.z0)
    whole = simulate_closed_loop_batch(p, c, pats, q0, t, noise=noise)
    parts = [simulate_closed_loop_batch(p, c, pats[a:b], q0[a:b], t, noise=noise,
                                        indices=np.arange(a, b)) for a, b in ((0, 2), (2, 6))]
    pos = np.concatenate([r.positions for r in parts])
    tq = np.concatenate([r.torque for r in parts])
    np.testing.assert_allclose(pos, whole.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tq, whole.torque, rtol=0, atol=1e-8)
    # The noise of patient i is its own stream, whatever the chunk.
    np.testing.assert_array_equal(noise.signal(t, [3]), noise.signal(t, [0, 1, 2, 3])[3:])
    assert not np.allclose(noise.signal(t, [3]), noise.signal(t, [2]))


def test_step_refinement_converges(p, patients):
    """Stride 4 (h = 4 ms) against stride 1 (h = 1 ms): the fixed step is converged."""
    c = lqr_controller(p)
    t = np.linspace(0.0, 1.0, 1001)
    pats = patients.patients[:3]
    q0 = batch_equilibrium({k: np.array([getattr(q, k) for q in pats])
                            for k in pats[0].to_dict()}, z0=patients.z0[:3])
    for backend in _backends():
        a = simulate_closed_loop_batch(p, c, pats, q0, t, stride=4, backend=backend)
        b = simulate_closed_loop_batch(p, c, pats, q0, t, stride=1, backend=backend)
        assert np.max(np.abs(a.positions - b.positions)) < 1e-8


def test_pid_anti_windup_keeps_the_integrator_bounded(p, patients):
    """A 0.02 N·m limit saturates the torque (the feedforward alone needs ~0.5 N·m):
    with back-calculation the integrator stays near its equilibrium value; without it
    it winds up by orders of magnitude."""
    lim = 0.02
    c = pid_controller(p, torque_limit=lim)
    off = dataclasses.replace(c, Baw=np.zeros(2))
    t = np.linspace(0.0, 0.6, 601)
    pats = patients.patients[:2]
    q0 = batch_equilibrium({k: np.array([getattr(q, k) for q in pats])
                            for k in pats[0].to_dict()}, z0=patients.z0[:2])
    on = simulate_closed_loop_batch(p, c, pats, q0, t)
    wind = simulate_closed_loop_batch(p, off, pats, q0, t)
    assert np.max(np.abs(on.torque)) <= lim + 1e-12
    assert np.mean(np.abs(on.torque) > lim - 1e-9) > 0.3      # saturated much of the time
    ki = c.design["ki"]
    # Back-calculation bound: |ki ξ| cannot exceed what saturates the torque plus
    # ki·Tt·|e| (ξ's equilibrium in saturation); e stays below 0.02 rad here.
    integ_on = ki * np.abs(on.final_state[:, 10])
    integ_off = ki * np.abs(wind.final_state[:, 10])
    e_max = np.nanmax(np.abs(on.errors[:, 4]))
    bound = lim + np.max(np.abs(on.feedforward_torque)) + (c.design["kp"] + ki * c.design[
        "tracking_time_s"] + c.design["kd"] / c.design["filter_tau_s"]) * e_max
    assert np.all(integ_on <= bound)
    assert np.max(integ_off) > 10 * np.max(integ_on)


def test_lqi_monte_carlo_meets_the_done_criterion(p):
    """200 patients of the default study (same seed as the open loop): all stable,
    p99 |final θ error| at least 10x below open loop, torque within 60 N·m."""
    n = 200
    ol = monte_carlo(p, n=n, seed=0, histories=False)
    s = sample_patients(p, n=n, seed=0)
    prm = s.params
    q0 = batch_equilibrium(prm, z0=s.z0)
    c = lqr_controller(p)
    t = np.linspace(0.0, 1.0, 1001)
    cl = simulate_closed_loop_batch(p, c, prm, q0, t)
    assert np.all(cl.status == "ok")
    p99_ol = np.percentile(np.abs(ol.final_errors[:, 4]), 99)
    p99_cl = np.percentile(np.abs(cl.errors[:, 4, -1]), 99)
    assert p99_cl * 10 <= p99_ol
    assert np.max(np.abs(cl.torque)) <= 60.0


def test_track_with_a_controller_is_the_closed_loop(p, patients):
    """armctl.track(controller=...) against the batched closed loop of the same patient."""
    from armctl import track
    pat, z0 = patients.patients[2], float(patients.z0[2])
    t = np.linspace(0.0, 0.1, 101)
    res = track(p, z0=z0, model="nonlinear", patient=pat, timepts=t, controller="lqi",
                solve_ivp_method="LSODA", rtol=1e-10, atol=1e-12)
    assert res.controller == "LQI" and res.ok and "LQI feedback" in str(res)
    for backend in _backends():
        b = simulate_closed_loop_batch(p, lqr_controller(p), [pat],
                                       nonlinear_equilibrium(pat, z0=z0)[None], t,
                                       backend=backend)
        assert np.max(np.abs(res.simulated - b.positions[0])) < 1e-6
        assert np.max(np.abs(res.reference - b.reference[0])) < 1e-9
        assert np.max(np.abs(res.torque - b.torque[0])) < 1e-2


def test_monte_carlo_controller_same_results_whatever_the_chunks_and_workers(p):
    """monte_carlo(controller=, noise=): the noise is seeded per patient, so chunks of 2
    in-process and one chunk on two worker processes give the same final errors."""
    noise = SensorNoise({"theta": 1e-5, "y1": 1e-5}, seed=3)
    a = monte_carlo(p, n=6, seed=1, engine=Engine(chunk_size=2), controller="pid",
                    noise=noise, histories=False)
    with process_pool(2) as pool:
        b = monte_carlo(p, n=6, seed=1, engine=Engine(chunk_size=3, executor=pool),
                        controller="pid", noise=noise, histories=False)
    np.testing.assert_allclose(a.final_errors, b.final_errors, rtol=0, atol=1e-12)
    assert a.settings["controller"] == "PID" and a.settings["noise"]["seed"] == 3
    # Noise-free, the same patients as the open loop: same initial states and references.
    c = monte_carlo(p, n=6, seed=1, controller="lqi", histories=True)
    o = monte_carlo(p, n=6, seed=1, histories=True)
    np.testing.assert_allclose(c.reference, o.reference, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------
# The compiled backend (armctl._closedloop_numba) against the numpy steps
# ---------------------------------------------------------------------------
_KINDS = {
    "lqr": dict(make=lambda p: lqr_controller(p, integral=False)),
    "lqi": dict(make=lqr_controller),
    # θ and y1 measured with noise (the interpolated noise samples inline)
    "lqg-noise": dict(make=lqg_controller,
                      noise=SensorNoise({"theta": 1e-5, "y1": 1e-5}, seed=5)),
    # a 0.1 N·m limit: saturated much of the time, the anti-windup term active
    "pid-saturated": dict(make=lambda p: pid_controller(p, torque_limit=0.1)),
    # full-state noise through the computed-torque law (tanh, row 5 of eq. 3.43)
    "smc": dict(make=sliding_mode_controller,
                noise=SensorNoise({"theta": 1e-5, "theta_dot": 1e-3}, seed=6)),
    # the other feedforward designs (the linear one: sampled references in the kernel)
    "lqi-linear-feedforward": dict(make=lqr_controller, feedforward="linear"),
    "pid-no-feedforward": dict(make=pid_controller, feedforward="none"),
}


@pytest.fixture(scope="module")
def small_batch(p):
    s = sample_patients(p, n=5, seed=11)
    return s.params, batch_equilibrium(s.params, z0=s.z0)


def _agree(a, b):
    """numba against numpy: states to 1e-12 [m, rad, m/s, rad/s] (bit-identical but for
    the LQG: its numpy law sums ``Ac ξ`` by BLAS, in another order than the kernel's
    sequential sums, and its Kalman gains reach 3e7 1/s: ~1e-14 in the estimator states).

    The torque between the steps is ``−Dc e − Cc ξ`` with ``Cc ξ`` from one combined row
    of the dense-output weights in the kernel, from the dense ξ in numpy: the same value
    to rounding, but the gains are large (the PID's derivative path kd/τ ≈ 1.1e5
    N·m/rad, the LQG's integral gain 5e5), so that rounding reaches ~2e-11 N·m on a
    torque of ~0.5 N·m; 1e-10 N·m bounds it."""
    assert a.status.tolist() == b.status.tolist()
    np.testing.assert_array_equal(np.isnan(a.positions), np.isnan(b.positions))
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.torque, a.torque, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(b.reference, a.reference)
    np.testing.assert_array_equal(b.feedforward_torque, a.feedforward_torque)
    np.testing.assert_array_equal(b.diverged_at, a.diverged_at)


@pytest.mark.parametrize("kind", list(_KINDS))
def test_numba_and_numpy_backends_agree(p, small_batch, kind):
    pytest.importorskip("numba")
    spec = dict(_KINDS[kind])
    c = spec.pop("make")(p)
    params, q0 = small_batch
    t = np.linspace(0.0, 0.4, 401)
    a = simulate_closed_loop_batch(p, c, params, q0, t, backend="numpy", **spec)
    b = simulate_closed_loop_batch(p, c, params, q0, t, backend="numba", **spec)
    _agree(a, b)
    assert np.all(a.status == "ok")
    if kind == "pid-saturated":
        assert np.mean(np.abs(a.torque) >= 0.1 - 1e-12) > 0.3


@pytest.mark.parametrize("kw", [dict(stride=3), dict(stride=4, t_final=0.401)],
                         ids=["odd-stride", "partial-last-step"])
def test_backends_agree_off_the_output_grid(p, small_batch, kw):
    """Stage times that are not output times (their references, feedforward and noise
    are sampled separately) and a last step that overruns the grid."""
    pytest.importorskip("numba")
    kw = dict(kw)
    t_final = kw.pop("t_final", 0.3)
    t = np.linspace(0.0, t_final, 1 + round(t_final / 1e-3))
    c = lqg_controller(p)
    noise = SensorNoise({"theta": 1e-5, "y1": 1e-5}, seed=2, sample_time=0.012)
    params, q0 = small_batch
    a, b = (simulate_closed_loop_batch(p, c, params, q0, t, noise=noise, backend=bk, **kw)
            for bk in ("numpy", "numba"))
    _agree(a, b)


def test_backends_flag_the_same_divergence(p, small_batch):
    """Bounds below the patients' swing: both backends flag the same patients at the
    same time (the first output of the step that left the bounds), NaN from there on."""
    pytest.importorskip("numba")
    params, q0 = small_batch
    t = np.linspace(0.0, 0.3, 301)
    c = pid_controller(p)
    free = simulate_closed_loop_batch(p, c, params, q0, t, backend="numpy")
    swing = np.sort(np.max(np.abs(free.positions[:, 4]), axis=1))
    # halfway between two patients' swings: none sits on the bound (where the backends'
    # rounding-level differences would decide)
    bounds = (1.0, 1.0, 1.0, 1.0, float(0.5 * (swing[2] + swing[3])))
    a, b = (simulate_closed_loop_batch(p, c, params, q0, t, bounds=bounds, backend=bk)
            for bk in ("numpy", "numba"))
    assert 0 < np.sum(a.status == "diverged") < len(a.status)
    _agree(a, b)
    bad = a.status == "diverged"
    assert np.all(np.isnan(a.final_state[bad])) and np.all(np.isfinite(a.final_state[~bad]))


def test_backend_argument(p, small_batch):
    params, q0 = small_batch
    t = np.linspace(0.0, 0.02, 21)
    with pytest.raises(ValueError, match="backend"):
        simulate_closed_loop_batch(p, pid_controller(p), params, q0, t, backend="fortran")

    class Custom(Controller):
        def feedback(self, e, xi, y_meas=None, y_ref=None):
            return super().feedback(e, xi, y_meas, y_ref)

    c = pid_controller(p)
    custom = Custom(**{f.name: getattr(c, f.name) for f in dataclasses.fields(c)})
    # a law with no compiled twin: "auto" runs numpy, "numba" refuses. The same law, but
    # its linear part A is central differences of the whole loop (a custom law need not be
    # linear), the record's the analytic arm Jacobian and the exact [Bc S, Ac]: A differs
    # by the differences' ~1e-9 relative, the trajectories by ~3e-12 over 20 ms.
    a = simulate_closed_loop_batch(p, custom, params, q0, t, backend="auto")
    b = simulate_closed_loop_batch(p, c, params, q0, t, backend="numpy")
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-10)
    assert not np.array_equal(a.positions[:, :, 1:], q0[:, :, None])
    if numba_available():
        with pytest.raises(ValueError, match="backend='numba'"):
            simulate_closed_loop_batch(p, custom, params, q0, t, backend="numba")


def test_linear_feedforward_with_stage_times_off_the_output_grid(p, small_batch):
    """feedforward="linear" and an odd stride: the references and eq. (4.18)'s torque are
    sampled at the output and the stage times side by side; on the output grid they are
    those of the references sampled there alone."""
    from armctl import feedforward_torque
    from armctl.closedloop import closed_loop_references

    params, q0 = small_batch
    t = np.linspace(0.0, 0.3, 301)
    states = closed_loop_references(p, q0, "linear").sample(t)
    expect = feedforward_torque(p, states, model="linear").torque
    assert np.ptp(expect) > 0.5                                   # a real torque [N·m]
    for bk in _backends():
        res = simulate_closed_loop_batch(p, lqr_controller(p), params, q0, t,
                                         feedforward="linear", stride=3, backend=bk)
        assert np.all(res.status == "ok")
        np.testing.assert_array_equal(res.reference, states.position)
        np.testing.assert_allclose(res.feedforward_torque, expect, rtol=0, atol=1e-12)


@pytest.mark.parametrize("feedforward", ["nonlinear", "none"])
def test_needed_torque_is_each_patients_own_row5_torque(p, small_batch, feedforward):
    """patient_torque=True: row 5 of eq. (3.43) with each patient's parameters along its
    reference, against nonlinear.row5_torque per patient on the extended-precision
    references; both backends (on numba, the compiled reference kernel forms it)."""
    from armctl.closedloop import closed_loop_references
    from armctl.nonlinear import row5_torque

    params, q0 = small_batch
    t = np.linspace(0.0, 0.3, 301)
    c = lqr_controller(p)
    q, qd, qdd = closed_loop_references(p, q0, feedforward).states(t)  # extended precision
    expect = np.array([row5_torque(q[i], qd[i], qdd[i], {k: float(v[i])
                                                         for k, v in params.items()})
                       for i in range(len(q0))])
    assert np.ptp(expect) > 0.5                                   # a real torque [N·m]
    for bk in _backends():
        res = simulate_closed_loop_batch(p, c, params, q0, t, feedforward=feedforward,
                                         backend=bk, patient_torque=True)
        assert res.needed_torque.shape == (len(q0), t.size)
        np.testing.assert_allclose(res.needed_torque, expect, rtol=0, atol=1e-9)
        assert simulate_closed_loop_batch(p, c, params, q0, t[:5],
                                          backend=bk).needed_torque is None


def test_lqg_remainder_in_its_basis_gives_the_full_remainder_results(p, small_batch):
    """The LQG's controller rows of the remainder are ``Bc (noise − y_ref) + Baw (T −
    T_u)`` where its Jacobian has the exact rows (unsaturated at t = 0): a batch whose
    every patient has them steps the 3 coordinates of those rows (8 columns of weights
    instead of 16); a batch with a patient saturated at t = 0 keeps all 16. With a
    0.15 N·m limit patients 1 and 4 start saturated and the others saturate later (the
    anti-windup term active): the others alone (reduced) against the whole batch (full),
    both backends, with noise."""
    c = lqg_controller(p, torque_limit=0.15)
    params, q0 = small_batch
    t = np.linspace(0.0, 0.4, 401)
    noise = SensorNoise({"theta": 1e-5, "y1": 1e-5}, seed=5)
    sub = np.array([0, 2, 3])
    for bk in _backends():
        whole = simulate_closed_loop_batch(p, c, params, q0, t, noise=noise, backend=bk)
        part = simulate_closed_loop_batch(p, c, {k: v[sub] for k, v in params.items()},
                                          q0[sub], t, noise=noise, indices=sub,
                                          backend=bk)
        assert np.all(np.abs(whole.torque[[1, 4], 0]) == 0.15)
        assert np.all(np.abs(whole.torque[sub, 0]) < 0.15)
        assert np.all(np.abs(part.torque).max(axis=1) == 0.15)      # saturated later
        np.testing.assert_allclose(part.positions, whole.positions[sub], rtol=0, atol=1e-12)
        np.testing.assert_allclose(part.final_state, whole.final_state[sub], rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(part.torque, whole.torque[sub], rtol=0, atol=1e-10)


@pytest.mark.parametrize("make", [pid_controller, lqg_controller, lqr_controller],
                         ids=["pid", "lqg", "lqi"])
def test_dense_rows_only_give_the_full_rows_results(p, small_batch, make):
    """On a grid that the steps end on, the linear law's dense output forms only the
    displacements and its torque's one combination [Dc S, Cc] X (etdrk4_coefficients
    combine=); a grid one sample longer ends inside a step and takes every row. The
    common samples agree (both backends)."""
    c = make(p)
    params, q0 = small_batch
    t = np.linspace(0.0, 0.4, 401)              # 50 steps of 8 samples
    t_long = np.linspace(0.0, 0.401, 402)       # ends one sample into a step
    for bk in _backends():
        a = simulate_closed_loop_batch(p, c, params, q0, t, stride=8, backend=bk)
        b = simulate_closed_loop_batch(p, c, params, q0, t_long, stride=8, backend=bk)
        np.testing.assert_allclose(a.positions, b.positions[:, :, :401], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.torque, b.torque[:, :401], rtol=0, atol=1e-9)
        assert np.ptp(a.torque) > 0.1
