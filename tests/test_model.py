import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl import (
    ArmParameters,
    damping_matrix,
    equilibrium,
    input_matrix,
    load_vector,
    mass_matrix,
    stiffness_matrix,
)

factors = st.lists(st.floats(0.2, 5.0), min_size=15, max_size=15)
angles = st.floats(-1.4, 1.4)


def make(f, theta):
    return ArmParameters.from_design_vector(
        ArmParameters.thesis().design_vector() * np.array(f)).replace(theta_nom=theta)


@settings(max_examples=60, deadline=None)
@given(factors, angles)
def test_matrices_symmetric_and_mass_positive_definite(f, theta):
    p = make(f, theta)
    M, C, K = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    for A in (M, C, K):
        np.testing.assert_array_equal(A, A.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    # The Schur complement of the upper-arm block is J (closed-form inverse).
    assert np.linalg.det(M) == pytest.approx(p.m1 * p.m2 * p.m3**2 * p.J, rel=1e-9)
    # The dampers are a positive semidefinite dissipation form (eq. 3.31 is a sum of squares).
    assert np.all(np.linalg.eigvalsh(C) > -1e-9 * np.abs(C).max())


def test_entries_written_out(p_thesis):
    p = p_thesis
    s, c = np.sin(p.theta_nom), np.cos(p.theta_nom)
    K = stiffness_matrix(p)
    assert K[4, 4] == pytest.approx(p.kt - p.k4 * p.L**2 * (c**2 - s**2)
                                    + p.k5 * p.L**2 * (c**2 - s**2) - p.m3 * p.g * p.Lg * s)
    assert K[2, 4] == pytest.approx(-p.k4 * p.L * s)
    assert damping_matrix(p)[4, 4] == pytest.approx(p.ct + p.c4 * p.L**2 * s**2
                                                    + p.c5 * p.L**2 * c**2)
    F = load_vector(p, z0=0.1, dz0=0.2, torque=3.0)
    assert F[0] == pytest.approx(p.c1 * 0.2 + p.k1 * 0.1)
    assert F[2] == pytest.approx(-p.k4 * p.L * c)  # erratum 1: cos, not sin
    assert F[4] == pytest.approx(-p.kt * p.theta_nom + (p.k4 - p.k5) * p.L**2 * s * c
                                 - p.m3 * p.g * p.Lg * c + 3.0)
    np.testing.assert_allclose(F - load_vector(p), input_matrix(p) @ [3.0, 0.1, 0.2])


def test_equilibrium_solves_statics(p_thesis):
    for z0 in (0.0, 0.05, 0.15, 0.25):
        q = equilibrium(p_thesis, z0=z0)
        assert q.shape == (5,)
        np.testing.assert_allclose(stiffness_matrix(p_thesis) @ q, load_vector(p_thesis, z0=z0),
                                   rtol=1e-12, atol=1e-9)
    # Superposition: the z0 shift is linear in z0.
    d1 = equilibrium(p_thesis, 0.05) - equilibrium(p_thesis)
    d3 = equilibrium(p_thesis, 0.15) - equilibrium(p_thesis)
    np.testing.assert_allclose(d3, 3 * d1, rtol=1e-9, atol=1e-15)


def test_equilibrium_chain_statics_by_hand(p_thesis):
    """Rows 1-2 of eq. (3.51): springs in series, independent of the elbow."""
    p = p_thesis
    z1, z2, z3, _, _ = equilibrium(p, z0=0.1)
    assert p.k1 * (0.1 - z1) == pytest.approx(p.k2 * (z1 - z2), rel=1e-10)
    assert p.k2 * (z1 - z2) == pytest.approx(p.k3 * (z2 - z3), rel=1e-10)


def test_torsional_spring_dominates(p_thesis):
    # thesis-notes: the unforced equilibrium sits near θ ≈ −θ̃ (about −10.5°).
    assert np.degrees(equilibrium(p_thesis)[4]) == pytest.approx(-10.5, abs=0.1)


def test_bad_inputs(p_thesis):
    with pytest.raises(ValueError, match="finite"):
        load_vector(p_thesis, z0=np.inf)
    with pytest.raises(TypeError, match="ArmParameters"):
        mass_matrix({"m1": 1})


def test_states_beside_dofs():
    from armctl import STATES
    from armctl.linear import STATES as LINEAR_STATES
    from armctl.model import DOFS
    assert STATES[:5] == DOFS and STATES[5:] == tuple(d + "_dot" for d in DOFS)
    assert LINEAR_STATES is STATES


@pytest.mark.parametrize("kw, match", [
    ({"z0": [0.1, 0.2]}, r"z0 must be a single finite number \[m\]"),
    ({"z0": None}, r"z0 must be a single finite number"),
    ({"torque": "x"}, r"torque must be a finite number \[N·m\], got 'x'"),
    ({"torque": float("inf")}, r"torque must be a finite number"),
])
def test_equilibrium_bad_inputs_name_the_argument(kw, match):
    from armctl import ArmParameters, equilibrium
    with pytest.raises(ValueError, match=match):
        equilibrium(ArmParameters.thesis(), **kw)


def test_mass_matrix_conditioning_check():
    from armctl import ArmParameters
    from armctl.model import check_mass_matrix, mass_matrix
    p = ArmParameters.thesis()
    np.testing.assert_array_equal(check_mass_matrix(p), mass_matrix(p))
    check_mass_matrix(p.replace(m1=1e300))          # huge but harmless for a solve
    with pytest.raises(ValueError, match=r"J=1e-300 kg·m² next to m3·Lg²=0\.02943"):
        check_mass_matrix(p.replace(J=1e-300))
