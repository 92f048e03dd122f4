"""Tests of armctl.integrators: the batched integrators against independent solves."""

import re

import control as ct
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from armctl import ArmParameters, linear_system, nonlinear_equilibrium, sample_patients
from armctl.integrators import (
    batch_equilibrium,
    batch_jacobian,
    etd_phi_functions,
    etdrk4_coefficients,
    simulate_linear_batch,
    simulate_nonlinear_batch,
)
from armctl.kernels import numba_available
from armctl.linear import linear_matrices
from armctl.model import equilibrium
from armctl.nonlinear import accelerations

T_GRID = np.linspace(0.0, 1.0, 1001)


@pytest.fixture(scope="module")
def sample():
    return sample_patients(ArmParameters.thesis(), n=6, seed=11)


def amplitude(n):
    return np.linspace(2.0, 8.0, n)


def torque_fn(n):
    amp = amplitude(n)

    def f(t):
        t = np.asarray(t)
        return amp[:, None] * np.sin(20 * t) * np.exp(-3 * t) + 1.5 * (1 - np.exp(-5 * t))
    return f


def tight_solve(prm, x0, amp, t=T_GRID):
    """Reference: one scipy LSODA solve at rtol 1e-10 of several patients stacked.

    ``prm`` values and ``amp`` have shape (k,), ``x0`` shape (k, 10). (LSODA
    at this tolerance agrees with Radau to ~1e-11 m here, and is 4x faster.)
    """
    k = len(amp)

    def rhs(tt, x):
        X = x.reshape(10, k)
        T = amp * np.sin(20 * tt) * np.exp(-3 * tt) + 1.5 * (1 - np.exp(-5 * tt))
        return np.concatenate([X[5:], accelerations(X[:5], X[5:], prm, torque=T)]).ravel()
    sol = scipy.integrate.solve_ivp(rhs, (t[0], t[-1]), np.asarray(x0).T.ravel(),
                                    method="LSODA", rtol=1e-10, atol=1e-12, t_eval=t)
    assert sol.success
    return sol.y.reshape(10, k, -1).transpose(1, 0, 2)


TIGHT = (0, 3, 5)


@pytest.fixture(scope="module")
def tight(sample):
    idx = list(TIGHT)
    y = tight_solve({k: v[idx] for k, v in sample.params.items()}, initial_states(sample)[idx],
                    amplitude(len(sample))[idx])
    return dict(zip(TIGHT, y, strict=True))


def initial_states(sample):
    q0 = batch_equilibrium(sample.params, z0=sample.z0)
    return np.hstack([q0, np.zeros((len(sample), 5))])


def test_batch_equilibrium_matches_nonlinear_equilibrium(sample):
    q = batch_equilibrium(sample.params, z0=sample.z0, torque=2.0)
    for i, pat in enumerate(sample.patients):
        ref = nonlinear_equilibrium(pat, z0=sample.z0[i], torque=2.0)
        assert np.allclose(q[i], ref, rtol=0, atol=1e-12)


def test_rest_stays_at_rest(sample):
    x0 = initial_states(sample)
    r = simulate_nonlinear_batch(sample.params, x0, T_GRID[:201], 0.0, z0=sample.z0)
    assert np.max(np.abs(r.states - x0[:, :, None])) < 1e-11
    assert r.status.tolist() == ["ok"] * len(sample)


BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba not installed (optional extra armctl[fast])"))]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kw", [dict(), dict(stride=3), dict(stride=1, substeps=2)])
def test_accuracy_against_tight_lsoda_solve(sample, tight, kw, backend):
    # The excitation is removed at t = 0: the arm leaves its z0 equilibrium.
    x0 = initial_states(sample)
    n = len(sample)
    r = simulate_nonlinear_batch(sample.params, x0, T_GRID, torque_fn(n), backend=backend, **kw)
    for i, y in tight.items():
        err = np.abs(r.states[i] - y)
        assert err[:5].max() < 1e-6          # displacements [m, rad]
        assert err[5:].max() < 1e-4          # rates [m/s, rad/s]


def test_default_step_is_well_inside_the_bound(sample, tight):
    # Margin: the default stride-4 ETDRK4 is ~1e-8 accurate here (bound 1e-6).
    x0 = initial_states(sample)
    n = len(sample)
    r = simulate_nonlinear_batch(sample.params, x0, T_GRID, torque_fn(n), velocities=False)
    assert np.abs(r.states[3] - tight[3][:5]).max() < 1e-7
    assert r.states.shape == (n, 5, T_GRID.size)


def test_patients_are_independent_of_the_batch(sample):
    x0 = initial_states(sample)
    n = len(sample)
    r = simulate_nonlinear_batch(sample.params, x0, T_GRID[:301], torque_fn(n))
    sub = {k: v[2:4] for k, v in sample.params.items()}
    amp = amplitude(n)[2:4]
    r2 = simulate_nonlinear_batch(
        sub, x0[2:4], T_GRID[:301],
        lambda t: amp[:, None] * np.sin(20 * t) * np.exp(-3 * t) + 1.5 * (1 - np.exp(-5 * t)))
    assert np.allclose(r.states[2:4], r2.states, rtol=0, atol=1e-13)


def test_eig_and_expm_phi_functions_agree_with_definition(sample):
    x0 = initial_states(sample)
    A = batch_jacobian(sample.params, x0.T)
    Ab = np.moveaxis(A, 2, 0)
    h = 4e-3
    eig = etd_phi_functions(Ab, h, method="eig")
    exp = etd_phi_functions(Ab, h, method="expm")
    # Independent: e^X from scipy, φ1(X)B = X⁻¹(e^X − I)B, φ2 = X⁻¹(φ1 − I), φ3 = X⁻¹(φ2 − I/2).
    B = np.vstack([np.zeros((5, 5)), np.eye(5)])
    for i in range(len(sample)):
        X = h * Ab[i]
        E = scipy.linalg.expm(X)
        p1 = np.linalg.solve(X, (E - np.eye(10)) @ B)
        p2 = np.linalg.solve(X, p1 - B)
        p3 = np.linalg.solve(X, p2 - B / 2)
        for got in (eig, exp):
            assert np.allclose(got[0][i], E, rtol=1e-9, atol=1e-12)
            for k, ref in enumerate((p1, p2, p3), start=1):
                assert np.allclose(got[k][i], ref, rtol=1e-6, atol=1e-12 * np.abs(ref).max())


def test_batch_jacobian_is_the_derivative(sample):
    """The analytic Jacobian (the generated ``state_jacobian``) is ∂ẋ/∂x: against a
    Richardson-extrapolated central difference written out here (steps 1e-3 and 5e-4,
    error O(h⁴) ~1e-13) at states off equilibrium, with a torque and the excitation."""
    from armctl.nonlinear import accelerations

    rng = np.random.default_rng(4)
    n = len(sample)
    x = initial_states(sample).T + np.vstack([0.01 * rng.standard_normal((5, n)),
                                              0.1 * rng.standard_normal((5, n))])
    T = rng.uniform(-2.0, 2.0, n)
    a = batch_jacobian(sample.params, x, torque=T, z0=sample.z0)

    def f(xx):
        return accelerations(xx[:5], xx[5:], sample.params, z0=sample.z0, torque=T)

    def central(h):
        return np.stack([(f(x + h * e[:, None]) - f(x - h * e[:, None])) / (2 * h)
                         for e in np.eye(10)], axis=1)
    ref = (4 * central(5e-4) - central(1e-3)) / 3
    scale = np.abs(ref).max(axis=(0, 1))
    assert np.all(np.abs(a[5:] - ref) <= 1e-10 * scale)
    np.testing.assert_array_equal(a[:5], np.broadcast_to(np.hstack([np.zeros((5, 5)),
                                                                     np.eye(5)])[:, :, None],
                                                          (5, 10, n)))
    with pytest.raises(ValueError, match=r"x must have shape \(10, n\)"):
        batch_jacobian(sample.params, x[:5])
    with pytest.raises(ValueError, match=f"are for {n} patients, x for {n + 1}"):
        batch_jacobian(sample.params, np.zeros((10, n + 1)))
    with pytest.raises(ValueError, match="do not broadcast"):
        batch_jacobian(sample.params, x, torque=np.ones(n - 1))


@pytest.mark.parametrize("method", ["eig", "expm"])
@pytest.mark.parametrize("nout, k", [(5, 2), (3, 1)], ids=["7-rows", "4-rows"])
def test_combined_dense_rows_are_the_combination_of_the_full_rows(sample, method, nout, k):
    """``combine=``: the stored rows, then ``W @ G(θ)``, against the full-row weights
    (4 rows of 10: the eig path scales W's columns instead of V⁻¹'s rows)."""
    A = np.moveaxis(batch_jacobian(sample.params, initial_states(sample).T), 2, 0)
    W = np.random.default_rng(1).standard_normal((k, 10))
    full = etdrk4_coefficients(A, 8e-3, stride=8, nout=None, method=method)
    part = etdrk4_coefficients(A, 8e-3, stride=8, nout=nout, method=method, combine=W)
    for a, b in zip(full[:3], part[:3], strict=True):
        np.testing.assert_array_equal(a, b)
    assert part[3].shape == (len(sample), 8, nout + k, 25)
    scale = np.abs(full[3]).max(axis=(2, 3), keepdims=True)
    assert np.all(np.abs(part[3][:, :, :nout] - full[3][:, :, :nout]) <= 1e-14 * scale)
    combined = np.einsum("kd,nsdc->nskc", W, full[3])
    assert np.all(np.abs(part[3][:, :, nout:] - combined) <= 1e-12 * scale)


@pytest.mark.parametrize("method", ["eig", "expm"])
def test_basis_weights_are_the_full_weights_times_the_basis(sample, method):
    """``basis=Q``: a remainder ``N = Q r`` has the weights ``φk(Y) B Q`` of r: the
    stage and end-of-step and dense-output weights of r are those of N (basis None)
    times Q, the propagators unchanged (Q: 5 × 3, so r has 3 components)."""
    A = np.moveaxis(batch_jacobian(sample.params, initial_states(sample).T), 2, 0)
    Q = np.random.default_rng(2).standard_normal((5, 3))
    full = etdrk4_coefficients(A, 8e-3, stride=8, nout=5, method=method)
    part = etdrk4_coefficients(A, 8e-3, stride=8, nout=5, method=method, basis=Q)
    np.testing.assert_array_equal(part[0], full[0])
    assert part[1].shape == (len(sample), 10, 3) and part[2].shape == (len(sample), 10, 19)
    assert part[3].shape == (len(sample), 8, 5, 19)

    def on_basis(G):
        # [u | N_u | N_a + N_b | N_c] columns: the three remainder blocks times Q.
        return np.concatenate([G[..., :10]] + [G[..., 10 + 5 * k:15 + 5 * k] @ Q
                                               for k in range(3)], axis=-1)
    for got, ref in ((part[1], full[1] @ Q), (part[2], on_basis(full[2])),
                     (part[3], on_basis(full[3]))):
        scale = np.abs(ref).max(axis=(-2, -1), keepdims=True)
        assert np.all(np.abs(got - ref) <= 1e-12 * scale)
    with pytest.raises(ValueError, match=r"basis must be finite with shape \(5, k\)"):
        etdrk4_coefficients(A, 8e-3, basis=np.ones((4, 2)))


@pytest.mark.skipif(not numba_available(), reason="numba not installed (armctl[fast])")
@pytest.mark.parametrize("nout, k, basis", [(5, 0, False), (None, 0, False), (3, 1, True)],
                         ids=["5-rows", "all-rows", "4-rows-combined-basis"])
def test_coefficient_backends_are_bit_identical(sample, nout, k, basis):
    """The compiled eigenvalue scalings (backend="numba") give numpy's coefficients to
    the last bit: on V_r⁻¹'s rows (5 and 10 stored rows) and on W's columns (4 rows,
    one of them a combination, with a remainder basis), so the open loop's two
    backends stay bit-identical."""
    A = np.moveaxis(batch_jacobian(sample.params, initial_states(sample).T), 2, 0)
    rng = np.random.default_rng(3)
    kw = dict(stride=8, nout=nout, method="auto",
              combine=rng.standard_normal((k, 10)) if k else None,
              basis=rng.standard_normal((5, 3)) if basis else None)
    ref = etdrk4_coefficients(A, 8e-3, backend="numpy", **kw)
    got = etdrk4_coefficients(A, 8e-3, backend="numba", **kw)
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_array_equal(b, a)


def test_expm_path_gives_the_same_trajectories(sample):
    x0 = initial_states(sample)
    n = len(sample)
    a = simulate_nonlinear_batch(sample.params, x0, T_GRID[:401], torque_fn(n), method="eig")
    b = simulate_nonlinear_batch(sample.params, x0, T_GRID[:401], torque_fn(n), method="expm")
    assert np.abs(a.positions - b.positions).max() < 1e-10


def test_divergent_patient_is_flagged_and_others_unaffected(sample):
    x0 = initial_states(sample)[:3]
    prm = {k: v[:3] for k, v in sample.params.items()}
    # 1e4 N·m on patient 1: θ heads for 1e4 / kt ≈ 1.9 rad, beyond the ±π/2 bound.
    T = np.array([0.0, 1e4, 0.0])
    r = simulate_nonlinear_batch(prm, x0, T_GRID[:301], T, z0=sample.z0[:3])
    assert r.status.tolist() == ["ok", "diverged", "ok"]
    k = np.searchsorted(r.time, r.diverged_at[1])
    assert 0 < k < r.time.size
    assert np.all(np.isnan(r.states[1, :, k:]))
    assert np.all(np.isfinite(r.states[1, :, :k]))
    assert np.all(np.abs(r.states[1, 4, :k]) <= np.pi / 2)
    # The others stay at rest in their equilibria.
    assert np.max(np.abs(r.states[[0, 2]] - x0[[0, 2], :, None])) < 1e-11
    assert np.isnan(r.diverged_at[0]) and np.isnan(r.diverged_at[2])


def test_linear_batch_matches_forced_response(sample):
    n = len(sample)
    pats = sample.patients
    A = np.stack([linear_matrices(q)[0] for q in pats])
    B = np.stack([linear_matrices(q)[1][:, 0] for q in pats])
    off = np.stack([equilibrium(q) for q in pats])
    q0 = np.stack([equilibrium(q, z0=z) for q, z in zip(pats, sample.z0, strict=True)])
    y0 = np.hstack([q0 - off, np.zeros((n, 5))])
    U = torque_fn(n)(T_GRID)
    r = simulate_linear_batch(A, B, y0, T_GRID, U, offset=off)
    for i in (0, 4):
        resp = ct.forced_response(linear_system(pats[i]), T_GRID,
                                  np.vstack([U[i], np.zeros((2, T_GRID.size))]), X0=y0[i])
        assert np.allclose(r.positions[i], resp.outputs + off[i][:, None], rtol=0, atol=1e-10)


def test_linear_batch_bounds_are_the_callers():
    """Six double integrators (no arm model): the default flags only non-finite states,
    explicit bounds flag the first sample out of them. Analytic: q = T t²/2 under a
    constant torque T on the first rate."""
    nq, torque = 6, 10.0
    A = np.zeros((1, 2 * nq, 2 * nq))
    A[0, :nq, nq:] = np.eye(nq)
    B = np.zeros((1, 2 * nq))
    B[0, nq] = 1.0
    U = np.full(T_GRID.size, torque)
    free = simulate_linear_batch(A, B, np.zeros(2 * nq), T_GRID, U)
    assert free.status[0] == "ok" and np.isnan(free.diverged_at[0])
    np.testing.assert_allclose(free.states[0, 0], torque * T_GRID ** 2 / 2, rtol=0, atol=1e-12)
    bounded = simulate_linear_batch(A, B, np.zeros(2 * nq), T_GRID, U, bounds=(1.0,) * nq)
    # 10 t²/2 = 1 m at t = 0.4472 s: the first sample beyond is 0.448 s
    assert bounded.status[0] == "diverged" and bounded.diverged_at[0] == T_GRID[448]
    with pytest.raises(ValueError, match=re.escape("bounds must be 6 positive numbers [m, rad], "
                                                   "got (1.0, 1.0)")):
        simulate_linear_batch(A, B, np.zeros(2 * nq), T_GRID, U, bounds=(1.0, 1.0))


@pytest.mark.parametrize("kw, match", [
    (dict(timepts=[0.0, 0.1, 0.3]), "uniformly"),
    (dict(stride=2, substeps=2), "stride"),
    (dict(initial_state=np.zeros((3, 10))), "initial_state"),
    (dict(torque=lambda t: np.full(t.shape, np.nan)), "non-finite"),
    (dict(torque=np.ones((2, 2))), "torque"),
    (dict(method="rk4"), "method"),
    (dict(backend="fortran"), "backend"),
    (dict(bounds=(1, 1, 1)), "bounds"),
])
def test_bad_input(sample, kw, match):
    args = dict(params=sample.params, initial_state=initial_states(sample), timepts=T_GRID[:11],
                torque=0.0)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        simulate_nonlinear_batch(**args)


@pytest.mark.parametrize("shape", [(1000,), (5, 11), (11, 6), (6, 1)])
def test_linear_batch_rejects_a_torque_of_the_wrong_length(sample, shape):
    # Issue 10: the message names the argument and both shapes.
    n = len(sample)
    A = np.stack([linear_matrices(q)[0] for q in sample.patients])
    B = np.stack([linear_matrices(q)[1][:, 0] for q in sample.patients])
    with pytest.raises(ValueError, match=r"torque must have shape \(6, 11\) or \(11,\).*got "
                       + re.escape(f"shape {shape}")):
        simulate_linear_batch(A, B, np.zeros((n, 10)), T_GRID[:11], np.zeros(shape))


def test_phi_functions_across_the_series_cut_off():
    # φk(z) for real and complex z on both sides of the series/closed-form split,
    # against 40-digit mpmath sums of the defining series φk(z) = Σ z^j / (j + k)!.
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 40
    zs = np.array([1e-6, -0.05, 0.3 - 0.2j, -0.999, -1.001, 0.7 + 0.72j, -3.0 + 4.0j, -30.0,
                   2.5, -0.999j])
    # Diagonal test matrices: A = diag(λ) with hλ = z gives φk(hA)B = diag(φk(z)) on the
    # lower rows, so the public function returns the scalar φ-values. Complex pairs use
    # the real 2x2 block [[a, b], [-b, a]], whose φ-functions are known from φk(a ± ib).
    h = 1.0
    for z in zs:
        A = np.zeros((10, 10))
        A[5:, 5:] = np.diag([z.real] * 5)
        if z.imag != 0:
            A[5, 6], A[6, 5] = z.imag, -z.imag
        _, *phis = etd_phi_functions(A[None], h)
        for k, got in enumerate(phis, start=1):
            zm = mpmath.mpc(z.real, z.imag)
            ref = complex(mpmath.nsum(lambda j, k=k, zm=zm: zm**j / mpmath.factorial(j + k),
                                      [0, mpmath.inf]))
            # Real part on the diagonal; for the 2x2 block [[a, b], [-b, a]] the
            # off-diagonal entry is Im φk(a + ib).
            assert abs(got[0][5, 0] - ref.real) <= 2e-15 * abs(ref), (z, k)
            if z.imag != 0:
                assert abs(got[0][5, 1] - ref.imag) <= 2e-15 * abs(ref), (z, k)


def test_eig_path_with_real_and_complex_eigenvalues_in_one_batch(sample):
    """The eig path forms its products from one eigenvalue of each conjugate pair (weight 2);
    a patient with real eigenvalues (overdamped: c² > 4k) keeps more of them, padded
    batch-wise. Against the expm path (scaling and squaring, no eigenvectors)."""
    A = np.moveaxis(batch_jacobian(sample.params, initial_states(sample).T), 2, 0).copy()
    over = np.zeros((10, 10))
    over[:5, 5:] = np.eye(5)
    over[5:, :5] = -np.diag([100.0, 200.0, 300.0, 400.0, 500.0])
    over[5:, 5:] = -np.diag([60.0, 70.0, 80.0, 90.0, 100.0])        # real eigenvalues only
    A[1] = over
    lam = np.linalg.eigvals(A)
    # patient 1: ten real eigenvalues; the arm: complex pairs and real ones (fewer kept)
    assert np.all(lam[1].imag == 0) and np.sum(lam[0].imag > 0) >= 2
    eig = etdrk4_coefficients(A, 8e-3, stride=4, nout=5, method="eig")
    exp = etdrk4_coefficients(A, 8e-3, stride=4, nout=5, method="expm")
    for a, b in zip(eig, exp, strict=True):
        scale = np.abs(b).max(axis=tuple(range(1, b.ndim)), keepdims=True)
        assert np.all(np.abs(a - b) <= 1e-10 * scale)
