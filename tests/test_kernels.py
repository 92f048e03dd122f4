"""Tests of armctl.kernels: the compiled backend agrees with the numpy one, and both are right.

The numba halves skip cleanly without numba (``pytest.importorskip``); CI installs the
``test`` extra, which includes numba, so they run there.
"""

import math

import numpy as np
import pytest

from armctl import ArmParameters, _threads, kernels, sample_patients
from armctl.closedloop import simulate_closed_loop_batch
from armctl.controllers import lqr_controller
from armctl.integrators import batch_equilibrium, simulate_nonlinear_batch
from armctl.kernels import (
    error_statistics,
    error_statistics_numpy,
    reference_torques,
    resolve_backend,
    row5_torques,
)
from armctl.nonlinear import nonlinear_equilibrium, row5_torque
from armctl.trajectory import reference_batch

T_GRID = np.linspace(0.0, 0.6, 601)


@pytest.fixture(scope="module")
def sample():
    return sample_patients(ArmParameters.thesis(), n=7, seed=3)


def torque_fn(n):
    amp = np.linspace(-6.0, 9.0, n)

    def f(t):
        t = np.asarray(t)
        return amp[:, None] * np.sin(25 * t) * np.exp(-2 * t) + 2.0 * (1 - np.exp(-8 * t))
    return f


def initial_states(sample):
    q0 = batch_equilibrium(sample.params, z0=sample.z0)
    return np.hstack([q0, np.zeros((len(sample), 5))])


def test_backend_names():
    assert resolve_backend("numpy") == "numpy"
    with pytest.raises(ValueError, match="backend must be one of"):
        resolve_backend("cuda")
    try:
        import numba  # noqa: F401
    except ImportError:
        assert resolve_backend("auto") == "numpy"
        with pytest.raises(ImportError, match=r"armctl\[fast\]"):
            resolve_backend("numba")
    else:
        assert resolve_backend("auto") == "numba"


@pytest.mark.parametrize("kw", [dict(), dict(velocities=False), dict(stride=3),
                                dict(stride=1, substeps=2), dict(stride=1),
                                dict(method="expm", stride=2)])
def test_numba_and_numpy_steps_agree(sample, kw):
    pytest.importorskip("numba")
    x0 = initial_states(sample)
    # Patient 2 starts 0.1 rad off its equilibrium: a large, nonlinear swing.
    x0[2, 4] += 0.1
    n = len(sample)
    a = simulate_nonlinear_batch(sample.params, x0, T_GRID, torque_fn(n), backend="numpy", **kw)
    b = simulate_nonlinear_batch(sample.params, x0, T_GRID, torque_fn(n), backend="numba", **kw)
    assert b.states.shape == a.states.shape
    assert np.max(np.abs(a.states - b.states)) <= 1e-12
    assert a.status.tolist() == b.status.tolist() == ["ok"] * n
    assert a.step == b.step and a.method == b.method


@pytest.mark.parametrize("kw", [dict(), dict(stride=3), dict(stride=1, substeps=2)])
def test_numba_and_numpy_flag_the_same_divergence(sample, kw):
    pytest.importorskip("numba")
    x0 = initial_states(sample)
    # 1e4 N·m drives θ towards ~1.9 rad (beyond ±π/2) on patient 1; patient 4 starts
    # outside the limits; patient 5 gets a non-finite-free but huge negative torque.
    x0[4, 0] = 2.0
    T = np.zeros(len(sample))
    T[1], T[5] = 1e4, -3e4
    a = simulate_nonlinear_batch(sample.params, x0, T_GRID[:301], T, backend="numpy", **kw)
    b = simulate_nonlinear_batch(sample.params, x0, T_GRID[:301], T, backend="numba", **kw)
    assert a.status.tolist() == b.status.tolist()
    assert [a.status[i] for i in (1, 4, 5)] == ["diverged"] * 3
    np.testing.assert_array_equal(a.diverged_at, b.diverged_at)
    assert b.diverged_at[4] == 0.0
    np.testing.assert_array_equal(np.isnan(a.states), np.isnan(b.states))
    assert np.nanmax(np.abs(a.states - b.states)) <= 1e-12


def test_compiled_loops_do_not_depend_on_the_thread_count(sample, monkeypatch):
    """One compiled loop over a block of patients, the blocks on threads: the same
    numbers to the last bit on 1 thread and on 3 (blocks of 3, 2 and 2 patients)."""
    pytest.importorskip("numba")
    x0 = initial_states(sample)
    p = ArmParameters.thesis()
    c = lqr_controller(p)
    runs = []
    for threads in (1, 3):
        monkeypatch.setattr(_threads, "thread_count", lambda threads=threads: threads)
        ol = simulate_nonlinear_batch(sample.params, x0, T_GRID[:201], torque_fn(len(sample)),
                                      backend="numba")
        cl = simulate_closed_loop_batch(p, c, sample.params, x0[:, :5], T_GRID[:201],
                                        backend="numba")
        runs.append((ol.states, cl.positions, cl.torque, cl.final_state))
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_one_line_on_stderr_before_the_first_compilation(monkeypatch, capsys, tmp_path):
    """A kernel with no signature and no entry in numba's cache: one line, once per
    process; none when QUIET or when the cache has the kernel."""
    class Cache:
        class _cache_file:
            _index_path = str(tmp_path / "kernel.nbi")

    class Kernel:
        signatures = []
        _cache = Cache()

        def __call__(self, lo, hi, out):
            out[lo:hi] = 1.0

    monkeypatch.setattr(kernels, "_NOTICED", False)
    out = np.zeros(4)
    kernels.patient_blocks(Kernel(), 4, out)
    kernels.patient_blocks(Kernel(), 4, out)
    err = capsys.readouterr().err
    assert err.count("compiling the numba kernels") == 1 and out.tolist() == [1.0] * 4
    monkeypatch.setattr(kernels, "_NOTICED", False)
    (tmp_path / "kernel.nbi").write_text("")
    kernels.patient_blocks(Kernel(), 4, out)
    (tmp_path / "kernel.nbi").unlink()
    # Engine(quiet=True), as the CLI's --quiet: silent inside, the flag restored after
    from armctl import Engine

    Engine(quiet=True).map(lambda n: kernels.patient_blocks(Kernel(), n, out), [4])
    assert capsys.readouterr().err == "" and kernels.QUIET is False
    monkeypatch.setattr(kernels, "QUIET", True)
    kernels.patient_blocks(Kernel(), 4, out)
    assert capsys.readouterr().err == ""


def reference_states(n, nt=301):
    """Smooth (q, q̇, q̈) histories (n, 5, nt) with exact derivatives."""
    t = np.linspace(0, 1, nt)
    w = np.linspace(1.0, 3.0, 5)[None, :, None] * np.linspace(1.0, 2.0, n)[:, None, None]
    amp = np.array([0.01, 0.02, 0.03, 0.02, 0.2])[None, :, None]
    q = amp * np.sin(w * t)
    return t, q, amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)


def test_row5_torques_is_row5_torque(sample):
    n = len(sample)
    _, q, qd, qdd = reference_states(n)
    nominal = ArmParameters.thesis().to_dict()
    applied, needed = row5_torques(nominal, sample.params, q, qd, qdd)
    for i in (0, 6):
        pat = sample.patients[i]
        assert np.allclose(needed[i], row5_torque(q[i], qd[i], qdd[i], pat), rtol=0,
                           atol=1e-12)
        assert np.allclose(applied[i], row5_torque(q[i], qd[i], qdd[i], nominal), rtol=0,
                           atol=1e-12)
    # Different parameters, different torques: the test would see a mix-up.
    assert np.max(np.abs(applied - needed)) > 1e-3


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_reference_torques_are_the_sampled_references_and_row5(sample, backend):
    if backend == "numba":
        pytest.importorskip("numba")
    p = ArmParameters.thesis()
    q0 = batch_equilibrium(sample.params, z0=sample.z0)
    refs = reference_batch(q0, nonlinear_equilibrium(p))
    t = np.linspace(-0.05, 1.1, 461)                 # includes the held ends
    position, applied, needed = reference_torques(p.to_dict(), sample.params, refs, t,
                                                  backend=backend)
    # Independent: the extended-precision sums and the model's row 5 per patient.
    q, qd, qdd = refs.states(t, precision="extended")
    assert np.max(np.abs(position - q)) < 1e-12
    for i in range(len(sample)):
        want = row5_torque(q[i], qd[i], qdd[i], sample.patients[i])
        assert np.max(np.abs(needed[i] - want)) < 1e-9 * np.max(np.abs(want))
        want = row5_torque(q[i], qd[i], qdd[i], p)
        assert np.max(np.abs(applied[i] - want)) < 1e-9 * np.max(np.abs(want))
    assert np.max(np.abs(applied - needed)) > 1e-3


def test_reference_torques_backends_agree(sample):
    pytest.importorskip("numba")
    p = ArmParameters.thesis()
    refs = reference_batch(batch_equilibrium(sample.params, z0=sample.z0),
                           nonlinear_equilibrium(p))
    a = reference_torques(p.to_dict(), sample.params, refs, T_GRID, backend="numpy")
    b = reference_torques(p.to_dict(), sample.params, refs, T_GRID, backend="numba")
    for x, y in zip(a, b, strict=True):
        assert np.max(np.abs(x - y)) <= 1e-12 * max(1.0, np.max(np.abs(x)))


def test_error_statistics_on_analytic_signals():
    t = np.linspace(0, 2, 2001)
    n = 2
    sim = np.zeros((n, 5, t.size))
    ref = np.zeros((n, 5, t.size))
    decay = np.exp(-5 * t)
    sim[:, 0] = decay
    # A step that overshoots by 20 % of its travel and then stays at the final value.
    step = np.where(t < 0.5, 0.0, np.where(t < 1.0, 1.2, 1.0))
    sim[:, 1] = step
    terr = np.tile(np.where(t < 0.3, -2.0, 0.5), (n, 1))
    for backend in ("numpy",) + (("numba",) if _has_numba() else ()):
        out = error_statistics(sim, ref, terr, t, 0.02, backend=backend)
        # Monotone decay: |e − e_f| ≤ 2 % of its peak 1 − e^{-10} from
        # t* = −ln(0.02 (1 − e^{-10}) + e^{-10}) / 5; settled at the first sample after.
        ts = -math.log(0.02 * (1 - math.exp(-10)) + math.exp(-10)) / 5
        assert out["settling_time"][0, 0] == pytest.approx(np.ceil(ts * 1000) / 1000, abs=1e-12)
        assert out["overshoot"][0, 0] == 0.0
        assert out["final"][0, 0] == pytest.approx(math.exp(-10), rel=1e-12)
        assert out["peak"][0, 0] == 1.0
        # The step: largest deviation is the start (−1); the crossing past the final
        # value is +0.2, so 20 %; settled when it reaches 1.0 at t = 1.0.
        assert out["overshoot"][1, 1] == pytest.approx(20.0, rel=1e-12)
        assert out["settling_time"][1, 1] == pytest.approx(1.0)
        # Channels that are identically zero: settled at t0, no overshoot.
        assert out["settling_time"][0, 2] == 0.0 and out["overshoot"][0, 2] == 0.0
        # Torque error: −2 then 0.5; peak deviation 2.5, settled at 0.3 s.
        assert out["settling_time"][0, 5] == pytest.approx(0.3)
        assert out["peak"][0, 5] == 2.0
        assert out["final"][0, 5] == 0.5


def _has_numba():
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def test_error_statistics_backends_agree_on_a_simulation(sample):
    pytest.importorskip("numba")
    x0 = initial_states(sample)
    n = len(sample)
    r = simulate_nonlinear_batch(sample.params, x0, T_GRID, torque_fn(n), velocities=False)
    ref = x0[:, :5, None] + 0.01 * np.sin(7 * T_GRID)
    terr = torque_fn(n)(T_GRID) - 2.0
    ok = np.ones(n, dtype=bool)
    ok[3] = False
    a = error_statistics_numpy(r.states, ref, terr, T_GRID, 0.02, ok)
    b = error_statistics(r.states, ref, terr, T_GRID, 0.02, ok, backend="numba")
    for key in a:
        np.testing.assert_array_equal(np.isnan(a[key]), np.isnan(b[key]))
        assert np.all(np.isnan(a[key][3]))
        assert np.nanmax(np.abs(a[key] - b[key])) <= 1e-12 * max(1.0, np.nanmax(np.abs(a[key])))


def test_monte_carlo_backends_agree():
    pytest.importorskip("numba")
    from armctl import Engine, monte_carlo

    p = ArmParameters.thesis()
    kw = dict(n=10, seed=5, dispersion=0.2)
    a = monte_carlo(p, engine=Engine(backend="numpy"), **kw)
    b = monte_carlo(p, engine=Engine(backend="numba"), **kw)
    assert a.settings["backend"] == "numpy" and b.settings["backend"] == "numba"
    assert a.status.tolist() == b.status.tolist()
    for key in ("simulated", "reference", "torque", "torque_error", "final_errors",
                "final_torque_error", "peak_torque", "settling_time", "overshoot"):
        x, y = getattr(a, key), getattr(b, key)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
        scale = max(1.0, float(np.nanmax(np.abs(x))))
        assert np.nanmax(np.abs(x - y)) <= 1e-12 * scale, key
