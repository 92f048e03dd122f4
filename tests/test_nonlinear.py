import control as ct
import numpy as np
import pytest
import sympy as sp

from armctl import (
    ArmParameters,
    EquilibriumError,
    damping_matrix,
    equilibrium,
    linear_matrices,
    load_vector,
    mass_matrix,
    nonlinear_equilibrium,
    nonlinear_system,
    stiffness_matrix,
)
from armctl.nonlinear import accelerations, generalized_forces, mass_matrix_nl, row5_torque
from tests.sympy_arm import NAMES, derive


def random_params(rng):
    base = ArmParameters.thesis()
    return ArmParameters.from_design_vector(base.design_vector() * rng.uniform(0.5, 1.5, 15))


@pytest.fixture(scope="module")
def sym():
    d = derive()
    args = [d["P"][n] for n in NAMES] + list(d["q"]) + list(d["qd"]) + [d["z0"], d["dz0"],
                                                                         d["T"]]
    M = sp.lambdify(args, d["M"], "numpy")
    rest = sp.lambdify(args, d["rest"], "numpy")
    return M, rest


def test_rhs_matches_sympy_euler_lagrange(sym):
    """eq. (3.43) as implemented == Euler-Lagrange of eqs. (3.8), (3.20), (3.31)."""
    Mf, restf = sym
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = random_params(rng)
        q = rng.normal(0, [0.05, 0.05, 0.05, 0.05, 0.5])
        qd = rng.normal(0, [0.5, 0.5, 0.5, 0.5, 5.0])
        z0, dz0, T = rng.normal(0, [0.1, 0.5, 20.0])
        args = [p.to_dict()[n] for n in NAMES] + list(q) + list(qd) + [z0, dz0, T]
        M = np.array(Mf(*args), dtype=float)
        rest = np.array(restf(*args), dtype=float).reshape(5)
        expected = np.linalg.solve(M, -rest)
        got = accelerations(q, qd, p, z0=z0, dz0=dz0, torque=T)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
        np.testing.assert_allclose(mass_matrix_nl(q, p), M, rtol=1e-13, atol=1e-15)
        # Inverse dynamics of row 5 returns the torque that was applied.
        assert row5_torque(q, qd, got, p, z0=z0, dz0=dz0) == pytest.approx(T, abs=1e-8)


def test_sympy_linearization_is_eq_3_50(sym, p_thesis):
    """Taylor expansion of the symbolic forces about q = q̇ = 0 gives M, C, K, F of (3.50)."""
    d = derive()
    sub = {d["P"][n]: v for n, v in p_thesis.to_dict().items()}
    zero = {x: 0 for x in (*d["q"], *d["qd"], d["z0"], d["dz0"], d["T"])}
    rest = d["rest"].subs(sub)
    K = np.array(rest.jacobian(d["q"]).subs(zero), dtype=float)
    C = np.array(rest.jacobian(d["qd"]).subs(zero), dtype=float)
    F = -np.array(rest.subs(zero), dtype=float).reshape(5)
    M = np.array(d["M"].subs(sub).subs(zero), dtype=float)
    np.testing.assert_allclose(K, stiffness_matrix(p_thesis), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(C, damping_matrix(p_thesis), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(M, mass_matrix(p_thesis), rtol=1e-12, atol=1e-15)
    # Erratum 1: the third load entry is -k4 L cos θ̃ (as in eq. 3.50, not 3.51/3.52).
    np.testing.assert_allclose(F, load_vector(p_thesis), rtol=1e-12)
    assert F[2] == pytest.approx(-p_thesis.k4 * p_thesis.L * np.cos(p_thesis.theta_nom))


def numerical_jacobian(f, x0, h):
    return np.array([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(x0.size)]).T


def test_jacobian_at_origin_versus_thesis_linearization():
    rng = np.random.default_rng(7)
    for _ in range(5):
        p = random_params(rng)
        P = p.to_dict()
        A, _ = linear_matrices(p)
        sys = nonlinear_system(p)

        def f(x, sys=sys):
            return sys.dynamics(0.0, x, np.zeros(3))

        x0 = np.zeros(10)
        # The value at the origin is M⁻¹F (the origin is not an equilibrium).
        M = mass_matrix(p)
        np.testing.assert_allclose(f(x0)[5:], np.linalg.solve(M, load_vector(p)), rtol=1e-12)
        Jn = numerical_jacobian(f, x0, 1e-7)
        # Rate columns: exactly -M⁻¹C; position columns z1..y1: exactly -M⁻¹K.
        np.testing.assert_allclose(Jn[:, 5:], A[:, 5:], rtol=1e-6, atol=1e-6 * np.abs(A).max())
        np.testing.assert_allclose(Jn[:, :4], A[:, :4], rtol=1e-6, atol=1e-6 * np.abs(A).max())
        # theta column: -M⁻¹K plus the term the thesis drops, -M⁻¹ (∂M/∂θ) M⁻¹F
        # (q̈ ≠ 0 at the origin, so the configuration dependence of M contributes).
        dM = numerical_jacobian(lambda th, P=P: mass_matrix_nl(
            np.array([0, 0, 0, 0, th[0]]), P).reshape(-1), np.zeros(1), 1e-6).reshape(5, 5)
        qdd0 = np.linalg.solve(M, load_vector(p))
        expected = A[5:, 4] - np.linalg.solve(M, dM @ qdd0)
        np.testing.assert_allclose(Jn[5:, 4], expected, rtol=1e-5)
        # ...and the residual form M(q) q̈ − Q(q, q̇) has Jacobian K at q̈ = 0, as eq. (3.50).
        Kn = -numerical_jacobian(lambda q, P=P: generalized_forces(q, np.zeros(5), P),
                                 np.zeros(5), 1e-7)
        np.testing.assert_allclose(Kn, stiffness_matrix(p), rtol=1e-6,
                                   atol=1e-7 * np.abs(stiffness_matrix(p)).max())


def test_jacobian_with_control_linearize(p_thesis):
    """control.linearize at the nonlinear equilibrium: A is Hurwitz, B's T column is e5/J-like."""
    qe = nonlinear_equilibrium(p_thesis)
    lin = ct.linearize(nonlinear_system(p_thesis), np.concatenate([qe, np.zeros(5)]),
                       np.zeros(3))
    assert np.all(np.linalg.eigvals(lin.A).real < 0)
    # The T input enters through the inverse mass matrix at the equilibrium angle.
    Minv = np.linalg.inv(mass_matrix_nl(qe, p_thesis))
    np.testing.assert_allclose(lin.B[5:, 0], Minv[:, 4], rtol=1e-5)


@pytest.mark.parametrize("z0", [0.0, 0.05, 0.15, 0.25])
def test_nonlinear_equilibrium_is_static_solution(p_thesis, z0):
    q = nonlinear_equilibrium(p_thesis, z0=z0)
    Q = generalized_forces(q, np.zeros(5), p_thesis, z0=z0)
    assert np.max(np.abs(Q)) < 1e-8
    # Close to, but not equal to, the linear equilibrium (within a degree in θ; about
    # half a degree at z0 = 0, where the Table 5.3 free responses end).
    ql = equilibrium(p_thesis, z0=z0)
    assert abs(np.degrees(q[4] - ql[4])) < 1.0
    if z0 == 0.0:
        assert 0.5 < np.degrees(q[4] - ql[4]) < 0.6
    # A held torque shifts it; the static torque balance of row 5 holds.
    qT = nonlinear_equilibrium(p_thesis, z0=z0, torque=5.0)
    assert np.max(np.abs(accelerations(qT, np.zeros(5), p_thesis, z0=z0, torque=5.0))) < 1e-6


def test_nonlinear_equilibrium_errors(p_thesis):
    with pytest.raises(ValueError, match="z0"):
        nonlinear_equilibrium(p_thesis, z0=np.nan)
    # A torque far beyond what the springs can hold has no nearby static solution.
    with pytest.raises(EquilibriumError, match="did not converge"):
        nonlinear_equilibrium(p_thesis.replace(kt=1.0, k4=1.0, k5=1.0), torque=1e7)


def test_params_switch_patient_without_rebuilding(p_thesis):
    """input_output_response(..., params=other.to_dict()) simulates the other patient."""
    other = p_thesis.replace(m3=1.1 * p_thesis.m3, kt=0.9 * p_thesis.kt)
    sys = nonlinear_system(p_thesis)
    x0 = np.concatenate([nonlinear_equilibrium(other), np.zeros(5)])
    t = np.linspace(0, 0.05, 11)
    res = ct.input_output_response(sys, t, np.zeros((3, t.size)), x0, params=other.to_dict(),
                                   solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    # At its own equilibrium the other patient stays put; the nominal one would move.
    np.testing.assert_allclose(res.outputs, x0[:5, None] * np.ones(t.size), atol=1e-9)
    moved = ct.input_output_response(sys, t, np.zeros((3, t.size)), x0,
                                     solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    assert np.max(np.abs(moved.outputs[4] - x0[4])) > 1e-4


def test_batched_evaluation_equals_loop():
    rng = np.random.default_rng(3)
    ps = [random_params(rng) for _ in range(6)]
    P = {k: np.array([p.to_dict()[k] for p in ps]) for k in ps[0].to_dict()}
    q = rng.normal(0, 0.05, (5, 6))
    qd = rng.normal(0, 0.5, (5, 6))
    T = rng.normal(0, 10, 6)
    batch = accelerations(q, qd, P, z0=0.01, torque=T)
    for i, p in enumerate(ps):
        np.testing.assert_allclose(batch[:, i], accelerations(q[:, i], qd[:, i], p, z0=0.01,
                                                              torque=T[i]), rtol=1e-14)


def test_signature_names(p_thesis):
    sys = nonlinear_system(p_thesis)
    assert sys.input_labels == ["T", "z0", "dz0"]
    assert sys.output_labels == ["z1", "z2", "z3", "y1", "theta"]
    assert sys.state_labels[5] == "z1_dot"
    with pytest.raises(TypeError):
        nonlinear_system({"m1": 1.0})


def test_scalar_update_function_equals_broadcasting_version():
    # The system's dynamics (the scalar update function python-control calls) against the
    # broadcasting accelerations(), through the public NonlinearIOSystem.dynamics.
    rng = np.random.default_rng(11)
    for _ in range(20):
        p = random_params(rng)
        x = rng.normal(0, 0.3, 10)
        u = rng.normal(0, [10.0, 0.1, 0.5])
        expected = np.concatenate([x[5:], accelerations(x[:5], x[5:], p, z0=u[1], dz0=u[2],
                                                        torque=u[0])])
        got = nonlinear_system(p).dynamics(0.0, x, u)
        np.testing.assert_allclose(got, expected, rtol=1e-12,
                                   atol=1e-12 * np.abs(expected).max())


def test_numerical_jacobian_against_analytic_derivative():
    from armctl.nonlinear import numerical_jacobian

    # f(x) = [x0² x1, exp(x1)] batched over a trailing axis: J = [[2 x0 x1, x0²], [0, e^x1]].
    x = np.array([[0.3, -1.0], [0.7, 0.2]])
    J = numerical_jacobian(lambda v: np.stack([v[0] ** 2 * v[1], np.exp(v[1])]), x)
    expected = np.array([[2 * x[0] * x[1], x[0] ** 2], [0 * x[0], np.exp(x[1])]])
    np.testing.assert_allclose(J, expected, rtol=1e-8, atol=1e-12)


def test_tiny_inertia_is_a_clear_error_not_a_singular_matrix(p_thesis):
    # Issue 10: J = 1e-300 gave "Singular matrix" (or silently wrong poles).
    with pytest.raises(ValueError, match=r"mass matrix M .*singular.*J=1e-300"):
        nonlinear_system(p_thesis.replace(J=1e-300))
    nonlinear_system(p_thesis.replace(J=1e-6))  # small but well conditioned: accepted


def test_equilibrium_bad_inputs_name_the_argument(p_thesis):
    with pytest.raises(ValueError, match=r"z0 must be a single finite number"):
        nonlinear_equilibrium(p_thesis, z0=[0.1, 0.2])
    with pytest.raises(ValueError, match=r"torque must be a finite number"):
        nonlinear_equilibrium(p_thesis, torque="x")
