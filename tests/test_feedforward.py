"""Tests of armctl.feedforward: the analytic elbow torque of eqs. (4.18)/(4.19)."""

import numpy as np
import pytest

from armctl import (
    ArmParameters,
    TorqueLimitError,
    damping_matrix,
    equilibrium,
    feedforward_torque,
    load_vector,
    mass_matrix,
    nonlinear_equilibrium,
    reference_batch,
    reference_trajectories,
    stiffness_matrix,
)

P = ArmParameters.thesis()
T = np.linspace(0.0, 1.0, 2001)


def eq_4_19(p, refs, t):
    """Eq. (4.19) written out term by term from the coefficients C, D, E.

    Errata applied: the θ sums use exp(−0.5nt) with factors −0.5 and 0.25 (erratum 2),
    the first two lines carry the second derivatives of z3 and y1 (erratum 3).
    """
    C, D, E = refs.coefficients_extended[2], refs.coefficients_extended[3], \
        refs.coefficients_extended[4]
    n = np.arange(1, 9).astype(np.longdouble)
    tt = np.asarray(t).astype(np.longdouble)
    e15 = np.exp(-1.5 * np.outer(tt, n))
    e05 = np.exp(-0.5 * np.outer(tt, n))
    s, c = np.sin(p.theta_nom), np.cos(p.theta_nom)
    L, Lg, m3, J, g, th = p.L, p.Lg, p.m3, p.J, p.g, p.theta_nom
    out = (
        -2.25 * (e15 @ (n**2 * C)) * Lg * m3 * s
        + 2.25 * (e15 @ (n**2 * D)) * Lg * m3 * c
        + 0.25 * (J + Lg**2 * m3) * (e05 @ (n**2 * E))
        + 1.5 * p.c4 * L * s * (e15 @ (n * C))
        - 1.5 * p.c5 * L * c * (e15 @ (n * D))
        - 0.5 * (p.ct + p.c4 * L**2 * s**2 + p.c5 * L**2 * c**2) * (e05 @ (n * E))
        - p.k4 * L * s * (e15 @ C)
        + p.k5 * L * c * (e15 @ D)
        + (p.kt - p.k4 * L**2 * (c**2 - s**2) + p.k5 * L**2 * (c**2 - s**2)
           - m3 * g * Lg * s) * (e05 @ E)
        + p.kt * th - p.k4 * L**2 * s * c + p.k5 * L**2 * s * c + m3 * g * Lg * c
    )
    return out.astype(float)


def refs_with_thesis_rates(p, z0):
    return reference_trajectories(p, z0=z0, rates=(1.5, 1.5, 1.5, 1.5, 0.5))


@pytest.mark.parametrize("z0", [0.05, 0.15, 0.25])
def test_matches_eq_4_19_term_by_term(z0):
    refs = refs_with_thesis_rates(P, z0)
    ff = feedforward_torque(P, refs, T)
    want = eq_4_19(P, refs, T)
    assert np.allclose(ff.torque, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))


def test_matches_matrix_equation_with_numerical_derivatives():
    # Row 5 of M q̈ + C q̇ + K q − F (eq. 3.50), the derivatives by central differences.
    refs = reference_trajectories(P, z0=0.15)
    t = np.linspace(0.02, 0.98, 49)
    h = 1e-4
    q = refs.position(t)
    qd = (refs.position(t + h) - refs.position(t - h)) / (2 * h)
    qdd = (refs.position(t + h) - 2 * q + refs.position(t - h)) / h**2
    M, C, K, F = mass_matrix(P), damping_matrix(P), stiffness_matrix(P), load_vector(P)
    want = (M @ qdd + C @ qd + K @ q - F[:, None])[4]
    ff = feedforward_torque(P, refs, t)
    assert np.allclose(ff.torque, want, rtol=0, atol=1e-5 * np.max(np.abs(want)))


def test_holding_torque_at_an_equilibrium():
    # At rest in the equilibrium held by T0 (beyond the last knot), the torque is T0.
    for T0 in (0.0, 2.5, -7.0):
        q = equilibrium(P, z0=0.1, torque=T0)
        refs = reference_trajectories(P, initial=q, final=q)
        ff = feedforward_torque(P, refs, np.array([1.5, 3.0]))
        assert np.allclose(ff.torque, T0, rtol=0, atol=1e-9)
        qn = nonlinear_equilibrium(P, z0=0.1, torque=T0)
        refs = reference_trajectories(P, initial=qn, final=qn, model="nonlinear")
        ffn = feedforward_torque(P, refs, np.array([1.5, 3.0]), model="nonlinear")
        assert np.allclose(ffn.torque, T0, rtol=0, atol=1e-6)


def test_zero_torque_at_the_unforced_equilibrium():
    for model in ("linear", "nonlinear"):
        refs = reference_trajectories(P, z0=0.15, model=model)
        ff = feedforward_torque(P, refs, np.array([1.0 + 1e-9, 2.0]), model=model)
        assert np.allclose(ff.torque, 0.0, atol=1e-7)


def eq_3_43_row5(p, q, qd, qdd):
    """Row (5) of eq. (3.43) as printed (left-hand side), with the dots of erratum 5."""
    z1, z2, z3, y1, th = q
    v1, v2, v3, w1, om = qd
    a1, a2, a3, b1, al = qdd
    ph = th + p.theta_nom
    s, c = np.sin(ph), np.cos(ph)
    L = p.L
    return ((p.J + p.m3 * p.Lg**2) * al + p.m3 * p.Lg * (-a3 * s + b1 * c) + p.ct * om
            - p.c4 * L * s * (v3 - L * om * s) + p.c5 * L * c * (w1 + L * om * c)
            + p.kt * ph - p.k4 * L * s * (z3 + L * c) + p.k5 * L * c * (y1 + L * s)
            + p.m3 * p.g * p.Lg * c)


@pytest.mark.parametrize("design", ["linear", "nonlinear"])
def test_nonlinear_torque_is_row_5_of_eq_3_43(design):
    # T_ref = left-hand side of eq. (3.43)(5) along the references (= T_ref, eq. 4.1).
    refs = reference_trajectories(P, z0=0.15, model=design)
    t = np.linspace(0.0, 1.2, 61)
    ff = feedforward_torque(P, refs, t, model="nonlinear")
    want = eq_3_43_row5(P, *refs.states(t))
    assert np.allclose(ff.torque, want, rtol=0, atol=1e-10 * np.max(np.abs(want)) + 1e-12)


def test_nonlinear_reduces_to_linear_for_small_motion_about_zero():
    # Eq. (3.50) is the Taylor expansion of eq. (3.43) about q = 0: for motions of size ε
    # about q = 0 the two torques differ by O(ε²).
    diffs = []
    for eps in (1e-3, 1e-4):
        q0 = eps * np.array([1.0, -0.5, 0.8, 0.3, 1.0])
        refs = reference_trajectories(P, initial=q0, final=-q0)
        tl = feedforward_torque(P, refs, T).torque
        tn = feedforward_torque(P, refs, T, model="nonlinear").torque
        diffs.append(np.max(np.abs(tn - tl)))
    assert diffs[1] < diffs[0] / 50          # quadratic: ratio 100 expected


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
@pytest.mark.parametrize("z0", [0.05, 0.15, 0.25])
def test_table_5_2_stays_under_60_Nm(z0, model):
    # Section 5.5 / Fig. 5.30: the torque must stay below 60 N·m on [0, 1] s.
    refs = reference_trajectories(P, z0=z0, model=model)
    ff = feedforward_torque(P, refs, T, model=model)
    assert ff.limit == 60.0
    assert ff.within_limit and ff.peak < 60.0
    assert ff.peak == pytest.approx(np.max(np.abs(ff.torque)))


def test_peak_grows_with_z0_linear():
    peaks = [feedforward_torque(P, reference_trajectories(P, z0=z), T).peak
             for z in (0.05, 0.15, 0.25)]
    assert peaks[0] < peaks[1] < peaks[2]


def test_limit_flag_and_raise():
    refs = reference_trajectories(P, z0=0.25)
    ff = feedforward_torque(P, refs, T, torque_limit=10.0)
    assert not ff.within_limit and ff.peak > 10.0 and ff.limit == 10.0
    assert "EXCEEDS" in str(ff)
    with pytest.raises(TorqueLimitError, match="limit"):
        feedforward_torque(P, refs, T, torque_limit=10.0, on_limit="raise")
    assert feedforward_torque(P, refs, T, on_limit="raise").within_limit


def test_stacked_patient_parameters_give_each_patients_own_torque():
    # One call with stacked parameters equals one call per patient (ArmParameters),
    # in both models, for a batch of references.
    from armctl.patients import patient_parameters
    rng = np.random.default_rng(3)
    factors = rng.uniform(0.94, 1.06, (3, 18))
    params = patient_parameters(P, factors)
    q0 = equilibrium(P, z0=0.15) + 1e-3 * rng.standard_normal((3, 5))
    batch = reference_batch(q0, equilibrium(P))
    for model in ("linear", "nonlinear"):
        stacked = feedforward_torque(params, batch, T, model=model)
        for i in range(3):
            q = P.replace(**{k: v[i] for k, v in params.items()})
            single = feedforward_torque(q, batch[i], T, model=model)
            assert np.allclose(stacked.torque[i], single.torque, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="describe 2 arms but refs hold 3"):
        feedforward_torque({k: v[:2] for k, v in params.items()}, batch, T)
    with pytest.raises(TypeError, match="ReferenceBatch"):
        feedforward_torque(params, batch[0], T)


def test_repr_html_lists_the_peaks():
    ff = feedforward_torque(P, reference_trajectories(P, z0=0.15), T)
    html = ff._repr_html_()
    assert html.startswith("<table>") and "peak |T| [N·m]" in html
    assert f"{ff.peak:.4g}" in html


@pytest.mark.parametrize("kw, exc, match", [
    ({"model": "quadratic"}, ValueError, "model"),
    ({"torque_limit": -1.0}, ValueError, "torque_limit"),
    ({"torque_limit": "a lot"}, ValueError, "torque_limit"),
    ({"on_limit": "ignore"}, ValueError, "on_limit"),
    ({"timepts": np.array([0.0, np.nan])}, ValueError, "finite"),
    ({"timepts": np.zeros((2, 2))}, ValueError, "1-D"),
])
def test_bad_input(kw, exc, match):
    args = {"p": P, "refs": reference_trajectories(P), "timepts": T} | kw
    with pytest.raises(exc, match=match):
        feedforward_torque(**args)


def test_bad_types():
    with pytest.raises(TypeError):
        feedforward_torque(P.to_dict(), reference_trajectories(P), T)
    with pytest.raises(TypeError):
        feedforward_torque(P, np.zeros((5, 8)), T)


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_batch_matches_single(model):
    rng = np.random.default_rng(7)
    q0 = equilibrium(P, z0=0.15) + 1e-3 * rng.standard_normal((4, 5))
    qf = equilibrium(P)
    batch = reference_batch(q0, qf)
    ffb = feedforward_torque(P, batch, T, model=model)
    assert ffb.torque.shape == (4, T.size) and ffb.peak.shape == (4,)
    for i in range(4):
        refs = reference_trajectories(P, initial=q0[i], final=qf)
        ff = feedforward_torque(P, refs, T, model=model)
        assert np.allclose(ffb.torque[i], ff.torque, rtol=0, atol=1e-9)
        assert ffb.within_limit[i] == ff.within_limit


def test_to_dict_is_plain():
    import json
    ff = feedforward_torque(P, reference_trajectories(P), np.linspace(0, 1, 5))
    d = json.loads(json.dumps(ff.to_dict()))
    assert d["limit"] == 60.0 and len(d["torque"]) == 5


# -- arm6: the references and the torque against tests/arm6_sympy.py ----------------------------

def _coefficient_states(refs, t):
    """q, q̇, q̈ (6, nt) of the references written out from their coefficients (eqs. 4.3–4.17)."""
    a = refs.coefficients_extended                     # (6, 8)
    r = (refs.rates[:, None] * np.arange(1, 9)).astype(np.longdouble)
    e = a[:, :, None] * np.exp(-r[:, :, None] * np.asarray(t, dtype=np.longdouble))
    return tuple(((-r[:, :, None]) ** k * e).sum(axis=1).astype(float) for k in (0, 1, 2))


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_arm6_references_and_torque_against_its_independent_derivation(model):
    from armctl import arm_model
    from tests import arm6_sympy

    num = arm6_sympy.numeric()
    p6 = arm_model("arm6").defaults()
    P6 = p6.to_dict()
    refs = reference_trajectories(p6, z0=0.15, model=model)
    assert refs.dofs == arm6_sympy.DOFS
    # yf's reference decays at y1's rate (the others at the thesis's)
    np.testing.assert_array_equal(refs.rates, [1.5, 1.5, 1.5, 1.5, 0.5, 1.5])
    M0, C0, K0, F0, _ = num["linear"](P6)
    if model == "linear":
        # endpoints: K0 q = F0 + (∂F/∂z0) z0 of the independent Taylor expansion (eqs. 3.51/3.52)
        np.testing.assert_allclose(refs.final, np.linalg.solve(K0, F0), rtol=1e-10)
    else:
        # endpoints: the independent equations' static residual vanishes there [N, N·m]
        zeros = np.zeros(6)
        assert np.max(np.abs(num["rest"](P6, refs.final, zeros, 0.0, 0.0, 0.0))) < 1e-8
        assert np.max(np.abs(num["rest"](P6, refs.initial, zeros, 0.15, 0.0, 0.0))) < 1e-8
    t = np.linspace(0.0, 1.0, 201)
    ff = feedforward_torque(p6, refs, t, model=model)
    q, qd, qdd = _coefficient_states(refs, t)
    a = arm6_sympy.DOFS.index("theta")
    if model == "linear":   # eq. (4.18): the theta row of M0 q̈ + C0 q̇ + K0 q − F0
        expected = M0[a] @ qdd + C0[a] @ qd + K0[a] @ q - F0[a]
    else:                   # eq. (4.19): the theta row of eq. (3.32) with T = 0
        expected = np.array([num["equations"](P6, q[:, k], qd[:, k], qdd[:, k], 0.0, 0.0, 0.0)[a]
                             for k in range(t.size)])
    np.testing.assert_allclose(ff.torque, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
