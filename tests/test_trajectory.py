"""Tests of armctl.trajectory: eight-term exponential references (eqs. 4.3–4.17)."""

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl import (
    ArmParameters,
    ExponentialReference,
    FitError,
    equilibrium,
    nonlinear_equilibrium,
    reference_batch,
    reference_trajectories,
)
from armctl.trajectory import FIT_RTOL, THESIS_KNOTS, THESIS_RATES

P = ArmParameters.thesis()
KNOTS = np.array(THESIS_KNOTS)


def mp_coefficients(x0, xf, rate, v0=0.0, vf=0.0, knots=THESIS_KNOTS, n=8, dps=50):
    """Independent solve of the same conditions in 50-digit arithmetic (mpmath)."""
    mpmath.mp.dps = dps
    r = mpmath.mpf(rate)
    rows, rhs = [], []
    for i, t in enumerate(knots):
        t = mpmath.mpf(t)
        rows.append([mpmath.exp(-r * k * t) for k in range(1, n + 1)])
        rows.append([-r * k * mpmath.exp(-r * k * t) for k in range(1, n + 1)])
        rhs += [x0 if i == 0 else xf, v0 if i == 0 else vf]
    a = mpmath.lu_solve(mpmath.matrix(rows), mpmath.matrix(rhs))
    return [a[k] for k in range(n)], r


def mp_eval(coef, r, t, order=0):
    return float(sum(c * (-r * k) ** order * mpmath.exp(-r * k * mpmath.mpf(t))
                     for k, c in enumerate(coef, start=1)))


# --- the conditions hold --------------------------------------------------------------------

@pytest.mark.parametrize("rate", [1.5, 0.5])
def test_conditions_hold_thesis_knots(rate):
    x0, xf = 0.0629694, -0.0577418
    ref = ExponentialReference.fit(x0, xf, rate)
    pos = ref.position(KNOTS, hold=False)
    vel = ref.velocity(KNOTS, hold=False)
    scale = max(abs(x0), abs(xf))
    assert abs(pos[0] - x0) <= FIT_RTOL * scale
    assert np.all(np.abs(pos[1:] - xf) <= FIT_RTOL * scale)
    assert np.all(np.abs(vel) / rate <= FIT_RTOL * scale)


@pytest.mark.parametrize("rate", [1.5, 0.5])
def test_matches_50_digit_solution(rate):
    # Elbow angle of Table 5.2 at z0 = 0.15 m (eqs. 3.51/3.52), near-equal endpoints: the hard case.
    x0, xf = -0.17465603, -0.18354944
    ref = ExponentialReference.fit(x0, xf, rate)
    coef, r = mp_coefficients(x0, xf, rate)
    exact = np.array([float(c) for c in coef])
    # Coefficients themselves: relative to their own size (cond ~1e8 allows ~1e-8).
    assert np.allclose(ref.coefficients, exact, rtol=0, atol=1e-7 * np.max(np.abs(exact)))
    t = np.linspace(0.0, 1.0, 23)
    for order in (0, 1, 2):
        want = np.array([mp_eval(coef, r, ti, order) for ti in t])
        got = ref.evaluate(t, order, hold=False)
        # Measured ~1e-13 relative for r = 0.5 (cond 1.6e8), 1e-15 for r = 1.5; allow 1e-11.
        assert np.max(np.abs(got - want)) <= 1e-11 * np.max(np.abs(want))


@settings(max_examples=40, deadline=None)
@given(x0=st.floats(-1.0, 1.0), xf=st.floats(-1.0, 1.0), v0=st.floats(-2.0, 2.0),
       vf=st.floats(-2.0, 2.0), rate=st.sampled_from([0.5, 1.0, 1.5, 3.0]))
def test_conditions_hold_random(x0, xf, v0, vf, rate):
    ref = ExponentialReference.fit(x0, xf, rate, v0=v0, vf=vf)
    scale = max(abs(x0), abs(xf), abs(v0) / rate, abs(vf) / rate, 1e-300)
    tol = FIT_RTOL * scale
    pos = ref.position(KNOTS, hold=False)
    vel = ref.velocity(KNOTS, hold=False)
    assert abs(pos[0] - x0) <= tol and abs(vel[0] - v0) / rate <= tol
    assert np.all(np.abs(pos[1:] - xf) <= tol)
    assert np.all(np.abs(vel[1:] - vf) / rate <= tol)


def test_derivatives_follow_eqs_4_8_to_4_17():
    # Eq. (4.16)/(4.17) with erratum 2: θ uses its own rate 0.5 in the derivatives.
    # Written out in extended precision: with |E_n| ~ 1e4 a double-precision sum of
    # the rounded coefficients is only good to ~1e-11.
    ref = ExponentialReference.fit(-0.17, -0.18, 0.5)
    E = ref.coefficients_extended
    n = np.arange(1, 9).astype(np.longdouble)
    t = np.linspace(0.0, 1.0, 11)
    e = np.exp(np.longdouble(-0.5) * np.outer(t.astype(np.longdouble), n))
    assert np.allclose(ref.position(t), (e @ E).astype(float), rtol=0, atol=1e-14)
    assert np.allclose(ref.velocity(t), (-0.5 * e @ (n * E)).astype(float), rtol=0, atol=1e-14)
    assert np.allclose(ref.acceleration(t), (0.25 * e @ (n**2 * E)).astype(float),
                       rtol=0, atol=1e-13)
    # The double-precision coefficients agree to what their rounding allows.
    e64 = np.exp(-0.5 * np.outer(t, np.arange(1, 9)))
    assert np.allclose(ref.position(t), e64 @ ref.coefficients, rtol=0, atol=1e-10)


def test_derivatives_match_finite_differences():
    ref = ExponentialReference.fit(0.06, -0.057, 1.5)
    t = np.linspace(0.05, 0.95, 19)
    h = 1e-5
    fd_v = (ref.position(t + h) - ref.position(t - h)) / (2 * h)
    fd_a = (ref.velocity(t + h) - ref.velocity(t - h)) / (2 * h)
    assert np.allclose(ref.velocity(t), fd_v, rtol=1e-6, atol=1e-9)
    assert np.allclose(ref.acceleration(t), fd_a, rtol=1e-6, atol=1e-7)


def test_confluent_vandermonde_in_u():
    # With u = exp(−r t) the reference is the polynomial Σ a_n uⁿ (no constant term).
    ref = ExponentialReference.fit(0.3, -0.1, 1.5)
    t = np.array([0.1, 0.5, 0.9])
    u = np.exp(-1.5 * t)
    poly = np.polynomial.Polynomial(np.concatenate([[0.0], ref.coefficients]))
    assert np.allclose(ref.position(t), poly(u), rtol=1e-12)


# --- outside the knots ------------------------------------------------------------------------

def test_hold_beyond_last_knot_and_before_first():
    ref = ExponentialReference.fit(0.2, 0.05, 1.5)
    t = np.array([1.0 + 1e-9, 1.5, 10.0])
    assert np.allclose(ref.position(t), 0.05, rtol=0, atol=1e-12)
    assert np.all(ref.velocity(t) == 0.0) and np.all(ref.acceleration(t) == 0.0)
    assert float(ref.position(-0.5)) == pytest.approx(0.2, abs=1e-12)
    assert float(ref.velocity(-0.5)) == 0.0
    # The bare exponential sum drifts back towards 0 (why the reference is held).
    assert abs(float(ref.position(10.0, hold=False))) < 0.05 * 1e-3


def test_scalar_and_array_shapes():
    ref = ExponentialReference.fit(1.0, 0.0, 1.5)
    assert np.ndim(ref.position(0.3)) == 0
    assert ref.position(np.zeros((2, 3))).shape == (2, 3)


# --- bad input ----------------------------------------------------------------------------------

@pytest.mark.parametrize("knots, match", [
    ((0.0, 0.35, 0.35, 1.0), "duplicate knots"),
    ((0.0, 0.65, 0.35, 1.0), "increasing"),
    ((-0.1, 0.35, 0.65, 1.0), r"\[0, t_final\]"),
    ((0.0, 0.35, 1.0), "exactly 8"),
    ((0.0, 0.2, 0.35, 0.65, 1.0), "exactly 8"),
    ((0.0, np.nan, 0.65, 1.0), "finite"),
])
def test_bad_knots(knots, match):
    with pytest.raises(ValueError, match=match):
        ExponentialReference.fit(0.1, 0.0, 1.5, knots=knots)


def test_knots_beyond_t_final():
    with pytest.raises(ValueError, match=r"t_final"):
        ExponentialReference.fit(0.1, 0.0, 1.5, t_final=0.9)


@pytest.mark.parametrize("kw, match", [
    ({"rate": 0.0}, "rate"), ({"rate": -1.0}, "rate"), ({"rate": np.inf}, "rate"),
    ({"x0": np.nan}, "finite"), ({"n_terms": 0}, "n_terms"), ({"n_terms": 8.0}, "n_terms"),
])
def test_bad_values(kw, match):
    args = {"x0": 0.1, "xf": 0.0, "rate": 1.5} | kw
    with pytest.raises(ValueError, match=match):
        ExponentialReference.fit(**args)


def test_numerically_singular_raises():
    # Knots 1e-7 s apart make position rows nearly identical: refuse, don't return a bad fit.
    with pytest.raises(FitError, match="singular|conditions"):
        ExponentialReference.fit(0.1, 0.0, 1.5, knots=(0.0, 1e-7, 0.65, 1.0))
    # Many terms at a slow rate: condition number far beyond double precision.
    knots = tuple(np.linspace(0.0, 1.0, 10))
    with pytest.raises(FitError):
        ExponentialReference.fit(0.1, 0.0, 0.5, knots=knots, n_terms=20)


# --- the five references of the arm -------------------------------------------------------------

@pytest.mark.parametrize("z0", [0.05, 0.15, 0.25])
def test_reference_trajectories_linear_endpoints(z0):
    refs = reference_trajectories(P, z0=z0)
    q0, qf = equilibrium(P, z0=z0), equilibrium(P)          # eqs. (3.51), (3.52)
    assert np.allclose(refs.position(0.0), q0, rtol=0, atol=1e-12)
    for t in (0.35, 0.65, 1.0, 3.0):
        assert np.allclose(refs.position(t), qf, rtol=0, atol=1e-10)
        assert np.allclose(refs.velocity(t), 0.0, atol=1e-9)
    assert np.allclose(refs.rates, THESIS_RATES)
    assert refs.coefficients.shape == (5, 8)


def test_reference_trajectories_nonlinear_endpoints():
    refs = reference_trajectories(P, z0=0.15, model="nonlinear")
    assert np.allclose(refs.position(0.0), nonlinear_equilibrium(P, z0=0.15), atol=1e-12)
    assert np.allclose(refs.position(1.0), nonlinear_equilibrium(P), atol=1e-10)


def test_reference_trajectories_overrides_and_shapes():
    q0 = equilibrium(P, z0=0.15) + 1e-3
    refs = reference_trajectories(P, initial=q0, final=np.zeros(5), rates=2.0)
    assert np.allclose(refs.position(0.0), q0, atol=1e-12)
    assert np.allclose(refs.position(2.0), 0.0)
    assert np.allclose(refs.rates, 2.0)
    t = np.linspace(0, 1, 7)
    q, qd, qdd = refs.states(t)
    assert q.shape == qd.shape == qdd.shape == (5, 7)
    assert refs["theta"] is refs[4]
    with pytest.raises(ValueError, match="initial"):
        reference_trajectories(P, initial=np.zeros(4))
    with pytest.raises(ValueError, match="model"):
        reference_trajectories(P, model="quadratic")
    with pytest.raises(ValueError, match="rates"):
        reference_trajectories(P, rates=(1.5, 0.5))
    with pytest.raises(ValueError, match="rate"):
        reference_trajectories(P, rates=(1.5, 1.5, 1.5, 1.5, -0.5))
    with pytest.raises(KeyError):
        refs["elbow"]


def test_reference_batch_matches_single():
    rng = np.random.default_rng(1)
    q0 = equilibrium(P, z0=0.15) + 1e-2 * rng.standard_normal((6, 5))
    qf = equilibrium(P)
    batch = reference_batch(q0, qf)
    t = np.linspace(-0.1, 1.2, 40)
    q, qd, qdd = batch.states(t)
    assert q.shape == (6, 5, 40)
    for i in range(6):
        refs = reference_trajectories(P, initial=q0[i], final=qf)
        assert np.allclose(q[i], refs.position(t), rtol=0, atol=1e-12)
        assert np.allclose(qd[i], refs.velocity(t), rtol=0, atol=1e-10)
        assert np.allclose(qdd[i], refs.acceleration(t), rtol=0, atol=1e-9)
        assert np.allclose(batch[i].position(t), refs.position(t), atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        reference_batch(np.zeros((3, 4)), np.zeros(4))


def test_reference_trajectories_to_dict_and_html_hold_the_equilibria():
    # The endpoints are the linear equilibria under z0 and unforced (eqs. 3.51, 3.52),
    # computed here directly from K and F, not read back from the references.
    import json

    from armctl import ArmParameters, reference_trajectories
    from armctl.model import load_vector, stiffness_matrix

    p = ArmParameters.thesis()
    refs = reference_trajectories(p, z0=0.15, model="linear")
    d = refs.to_dict()
    K = stiffness_matrix(p)
    q0 = np.linalg.solve(K, load_vector(p, z0=0.15))
    qf = np.linalg.solve(K, load_vector(p))
    for i, dof in enumerate(("z1", "z2", "z3", "y1", "theta")):
        assert d["references"][dof]["initial"] == pytest.approx(q0[i], rel=1e-12, abs=1e-15)
        assert d["references"][dof]["final"] == pytest.approx(qf[i], rel=1e-12, abs=1e-15)
    json.dumps(d, allow_nan=False)
    html = refs._repr_html_()
    assert html.startswith("<table>") and "theta" in html and "rate r [1/s]" in html
