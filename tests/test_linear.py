import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from armctl import (
    damping_matrix,
    equilibrium,
    linear_system,
    load_vector,
    mass_matrix,
    stiffness_matrix,
)


def test_signals_named(p_thesis):
    sys = linear_system(p_thesis)
    assert isinstance(sys, ct.StateSpace)
    assert sys.state_labels == ["z1", "z2", "z3", "y1", "theta", "z1_dot", "z2_dot",
                                "z3_dot", "y1_dot", "theta_dot"]
    assert sys.input_labels == ["T", "z0", "dz0"]
    assert sys.output_labels == ["z1", "z2", "z3", "y1", "theta"]


def test_dc_gain_is_equilibrium_shift(p_thesis):
    """Deviation coordinates: a constant z0 moves the output by K⁻¹ B z0 (eq. 3.51 − 3.52)."""
    sys = linear_system(p_thesis)
    G = sys.dcgain()
    np.testing.assert_allclose(G[:, 1] * 0.15, equilibrium(p_thesis, 0.15) - equilibrium(p_thesis),
                               rtol=1e-9)
    np.testing.assert_allclose(G[:, 0] * 2.0,
                               equilibrium(p_thesis, torque=2.0) - equilibrium(p_thesis),
                               rtol=1e-9)


def test_forced_response_matches_direct_second_order_solve(p_thesis):
    """x = 0 is rest; the absolute response equals a direct solve of M q̈ + C q̇ + K q = F."""
    p = p_thesis
    sys = linear_system(p)
    t = np.linspace(0, 0.2, 401)
    T = 10 * np.sin(40 * t)
    res = ct.forced_response(sys, t, np.vstack([T, np.zeros((2, t.size))]))
    M, C, K = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    qe = equilibrium(p)

    def f(tt, x):
        F = load_vector(p, torque=10 * np.sin(40 * tt))
        return np.concatenate([x[5:], np.linalg.solve(M, F - C @ x[5:] - K @ x[:5])])

    ref = solve_ivp(f, (0, 0.2), np.concatenate([qe, np.zeros(5)]), t_eval=t, rtol=1e-11,
                    atol=1e-13, method="Radau")
    # forced_response holds the input piecewise linear between samples: the tolerance is
    # the interpolation error of the 40 rad/s input on a 0.5 ms grid.
    np.testing.assert_allclose(res.outputs + qe[:, None], ref.y[:5], atol=2e-7)
    assert np.max(np.abs(res.outputs[4])) > 1e-3  # it really moved


def test_stable(p_thesis):
    assert np.all(np.linalg.eigvals(linear_system(p_thesis).A).real < 0)


@pytest.mark.parametrize("name", ["z1", "theta"])
def test_outputs_by_name(p_thesis, name):
    sys = linear_system(p_thesis)
    sub = sys[name, "T"]
    assert sub.noutputs == 1 and sub.ninputs == 1
