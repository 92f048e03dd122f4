"""The arm descriptions, the derived and generated equations, the registry and arm6.

The generated equations are checked against independent hand-written sympy
derivations (tests/sympy_arm.py for the thesis's arm, tests/arm6_sympy.py for
arm6) at random states, inputs and parameters.
"""

import numpy as np
import pytest
import sympy as sp

from armctl import derive
from armctl.arms import ARM_MODELS, arm_model
from armctl.params import ArmParameters
from tests import arm6_sympy, sympy_arm

REFERENCES = {"thesis": sympy_arm, "arm6": arm6_sympy}


def _lambdified(name):
    mod = REFERENCES[name]
    d = mod.derive()
    args = ([d["P"][n] for n in mod.NAMES] + list(d["q"]) + list(d["qd"])
            + [d["z0"], d["dz0"], d["T"]])
    return (mod.NAMES, sp.lambdify(args, d["M"], "numpy"),
            sp.lambdify(args, d["rest"], "numpy"), d)


@pytest.fixture(scope="module", params=ARM_MODELS)
def case(request):
    return arm_model(request.param), _lambdified(request.param)


def _random(model, rng):
    """Parameters ×U[0.5, 1.5] about the defaults, a state, inputs."""
    base = model.defaults()
    p = type(base).from_design_vector(base.design_vector() * rng.uniform(0.5, 1.5,
                                                                        len(base.DESIGN)),
                                      base=base)
    n = len(model.dofs)
    scale_q = np.array([0.5 if model.units[d] == "rad" else 0.05 for d in model.dofs])
    q = rng.normal(0.0, scale_q)
    qd = rng.normal(0.0, 10 * scale_q)
    z0, dz0, T = rng.normal(0, [0.1, 0.5, 20.0])
    assert q.shape == (n,)
    return p, q, qd, z0, dz0, T


def _reference(lam, p, q, qd, z0, dz0, T):
    names, Mf, restf, _ = lam
    args = [p.to_dict()[k] for k in names] + list(q) + list(qd) + [z0, dz0, T]
    M = np.array(Mf(*args), dtype=float)
    rest = np.array(restf(*args), dtype=float).reshape(-1)
    return M, rest


def test_generated_equations_equal_the_independent_sympy_derivation(case):
    """M(q), Q, q̈, the inverse dynamics and J_a q̈_a = Φ + T against sympy (rtol 1e-9)."""
    model, lam = case
    g = model.equations
    n = len(model.dofs)
    a = model.actuated_index
    rng = np.random.default_rng(7)
    for _ in range(10):
        p, q, qd, z0, dz0, T = _random(model, rng)
        Mref, rest = _reference(lam, p, q, qd, z0, dz0, T)
        x, P = np.concatenate([q, qd]), model.pack(p)
        M = np.empty((n, n))
        g.mass_matrix(x, P, M)
        np.testing.assert_allclose(M, Mref, rtol=1e-12, atol=1e-14)
        # rest = −Q − T e_a (eq. 3.32 with everything but M q̈ on the left)
        Q = np.empty(n)
        g.forces(x, z0, dz0, P, Q)
        expected_Q = -rest
        expected_Q[a] -= T
        np.testing.assert_allclose(Q, expected_Q, rtol=1e-9, atol=1e-9 * np.abs(rest).max())
        acc = np.empty(n)
        g.accelerations(x, T, z0, dz0, P, acc)
        expected = np.linalg.solve(Mref, -rest)
        np.testing.assert_allclose(acc, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
        assert g.actuated_torque(x, expected, z0, dz0, P) == pytest.approx(T, abs=1e-7)
        Ja = g.actuated_inertia(x, P)
        assert Ja == pytest.approx(1.0 / np.linalg.inv(Mref)[a, a], rel=1e-12)
        assert Ja * expected[a] == pytest.approx(g.actuated_bias(x, z0, dz0, P) + T,
                                                 rel=1e-9, abs=1e-9 * abs(Ja * expected[a]))


def test_generated_jacobians_equal_sympy_derivatives(case):
    """∂q̈/∂x and ∂q̈/∂[T, z0, ż0] against the derivatives of sympy's solved q̈."""
    model, lam = case
    names, _, _, d = lam
    n = len(model.dofs)
    qdd = d["M"].LUsolve(-d["rest"])
    states = list(d["q"]) + list(d["qd"])
    rng = np.random.default_rng(3)
    p, q, qd, z0, dz0, T = _random(model, rng)
    values = {d["P"][k]: p.to_dict()[k] for k in names}
    values.update(dict(zip(states, np.concatenate([q, qd]), strict=True)))
    values.update({d["z0"]: z0, d["dz0"]: dz0, d["T"]: T})
    jx = np.array(qdd.jacobian(states).subs(values).evalf(30), dtype=float)
    ju = np.array(qdd.jacobian([d["T"], d["z0"], d["dz0"]]).subs(values).evalf(30), dtype=float)
    x, P = np.concatenate([q, qd]), model.pack(p)
    got_x, got_u = np.empty((n, 2 * n)), np.empty((n, 3))
    model.equations.state_jacobian(x, T, z0, dz0, P, got_x)
    model.equations.input_jacobian(x, T, z0, dz0, P, got_u)
    np.testing.assert_allclose(got_x, jx, rtol=1e-9, atol=1e-9 * np.abs(jx).max())
    np.testing.assert_allclose(got_u, ju, rtol=1e-9, atol=1e-12 * np.abs(ju).max())


def test_generated_parameter_jacobian_equals_sympy_derivatives(case):
    """∂q̈/∂P (every parameter, PARAMETERS order) against sympy's solved q̈, rtol 1e-9."""
    model, lam = case
    names, _, _, d = lam
    n = len(model.dofs)
    qdd = d["M"].LUsolve(-d["rest"])
    symbols = [d["P"][k] for k in model.parameter_names]
    jac = qdd.jacobian(symbols)
    states = list(d["q"]) + list(d["qd"])
    rng = np.random.default_rng(13)
    for _ in range(2):
        p, q, qd, z0, dz0, T = _random(model, rng)
        values = {d["P"][k]: p.to_dict()[k] for k in names}
        values.update(dict(zip(states, np.concatenate([q, qd]), strict=True)))
        values.update({d["z0"]: z0, d["dz0"]: dz0, d["T"]: T})
        expected = np.array(jac.subs(values).evalf(30), dtype=float)
        got = np.empty((n, len(symbols)))
        model.equations.parameter_jacobian(np.concatenate([q, qd]), T, z0, dz0, model.pack(p),
                                           got)
        # per column: a parameter's derivatives carry its own unit
        scale = np.abs(expected).max(axis=0)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * scale.max())
        np.testing.assert_allclose(got / scale, expected / scale, rtol=0, atol=1e-9)


def test_generated_linear_model_is_the_taylor_expansion_at_zero(case):
    """Eq. (3.50): M(0), −∂Q/∂q̇, −∂Q/∂q, Q(0) and the input matrix from sympy."""
    model, lam = case
    names, _, _, d = lam
    n = len(model.dofs)
    p = model.defaults()
    values = {d["P"][k]: v for k, v in p.to_dict().items()}
    zero = {s: 0 for s in list(d["q"]) + list(d["qd"]) + list(d["qdd"])}
    zero.update({d["z0"]: 0, d["dz0"]: 0, d["T"]: 0})
    E = d["E"]             # M q̈ + rest: = M0 q̈ + C0 q̇ + K0 q − F − B u to first order

    def at0(m):
        return np.array(m.subs(zero).subs(values).evalf(30), dtype=float)

    M, C, K = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    F, B = np.empty(n), np.empty((n, 3))
    model.equations.linear_model(model.pack(p), M, C, K, F, B)
    np.testing.assert_allclose(M, at0(E.jacobian(d["qdd"])), rtol=1e-13)
    np.testing.assert_allclose(C, at0(E.jacobian(d["qd"])), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(K, at0(E.jacobian(d["q"])), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(F, -at0(E).reshape(n), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B, -at0(E.jacobian([d["T"], d["z0"], d["dz0"]])), rtol=1e-13)


@pytest.mark.parametrize("name", ARM_MODELS)
def test_generated_modules_are_up_to_date(name):
    """Regenerating from the description gives the checked-in module byte for byte."""
    path = derive.generated_path(name)
    assert derive.generate(arm_model(name).description) == path.read_text(encoding="utf-8"), (
        f"{path} is stale: run python -m armctl.derive")


def test_numpy_and_numba_run_the_same_source():
    """The batched numpy call and the compiled one-patient call agree (1e-12)."""
    pytest.importorskip("numba")
    model = arm_model("arm6")
    n = len(model.dofs)
    rng = np.random.default_rng(5)
    npat = 6
    x = rng.normal(0.0, 0.05, size=(2 * n, npat))
    base = model.pack(model.defaults())
    P = base[:, None] * rng.uniform(0.9, 1.1, size=(base.size, npat))
    acc = np.empty((n, npat))
    model.equations.accelerations(x, 5.0, 0.1, 0.0, P, acc)
    torque = model.equations.actuated_torque(x, acc, 0.1, 0.0, P)
    compiled = model.compiled("accelerations")
    inverse = model.compiled("actuated_torque")
    for i in range(npat):
        out = np.empty(n)
        xi, Pi = np.ascontiguousarray(x[:, i]), np.ascontiguousarray(P[:, i])
        compiled(xi, 5.0, 0.1, 0.0, Pi, out)
        np.testing.assert_allclose(out, acc[:, i], rtol=1e-12, atol=1e-12)
        assert inverse(xi, out, 0.1, 0.0, Pi) == pytest.approx(torque[i], rel=1e-12)
        assert torque[i] == pytest.approx(5.0, rel=1e-9)


def test_registry_and_arm6_parameters(tmp_path):
    thesis, arm6 = arm_model("thesis"), arm_model("arm6")
    assert thesis.defaults() == ArmParameters.thesis()
    assert thesis.defaults().model is thesis
    assert arm6.dofs == thesis.dofs + ("yf",)
    assert arm6.states[-1] == "yf_dot" and arm6.units["yf"] == "m"
    assert arm6.actuated == "theta" and arm6.inputs == ("T", "z0", "dz0")
    p6 = arm6.defaults()
    # Table 5.2's k5 and c5 (armctl.thesis.TABLE_5_2).
    assert p6.k6 == pytest.approx(23469.70462, rel=1e-10)
    assert p6.c6 == pytest.approx(663.039914, rel=1e-9)
    assert p6.model is arm6 and type(p6).__name__ == "Arm6Parameters"
    assert list(arm6.pack(p6)) == [getattr(p6, k) for k in arm6.parameter_names]
    assert arm6.parameter("k6").bounds(p6.k6) == pytest.approx((p6.k6 / 10, p6.k6 * 10))
    assert arm6.parameter("m2").bounds(p6.m2) == thesis.parameter("m2").bounds(p6.m2)
    # The description's bounds rules give the optimiser's default bounds of Table 5.2.
    from armctl.optimize import DEFAULT_DESIGN_BOUNDS
    bounds = thesis.design_bounds()
    assert set(bounds) == set(DEFAULT_DESIGN_BOUNDS)
    for name, (lo, hi) in DEFAULT_DESIGN_BOUNDS.items():
        assert bounds[name] == pytest.approx((lo, hi), rel=1e-15), name
    assert set(arm6.design_bounds()) == set(arm6.design)
    with pytest.raises(ValueError, match=r"k6 must be finite and > 0 \[N/m\], got -1.0"):
        p6.replace(k6=-1.0)
    with pytest.raises(ValueError, match="arm model must be one of"):
        arm_model("arm7")
    # TOML records the model; loading picks the class.
    path = tmp_path / "p6.toml"
    p6.replace(c6=700.0).save(path)
    assert 'model = "arm6"' in path.read_text(encoding="utf-8") or \
        "model = 'arm6'" in path.read_text(encoding="utf-8")
    loaded = ArmParameters.load(path)
    assert type(loaded) is type(p6) and loaded.c6 == 700.0
    assert set(p6.DESIGN) == set(ArmParameters.DESIGN) | {"k6", "c6"}


def test_arm6_analyses_against_its_independent_derivation():
    """The engine on arm6: nonlinear_system's dynamics, the nonlinear equilibrium and the
    linear model's poles from tests/arm6_sympy.py (not from armctl)."""
    import armctl

    model = arm_model("arm6")
    names, Mf, restf, d = _lambdified("arm6")
    p = model.defaults()
    n = len(model.dofs)
    rng = np.random.default_rng(11)
    _, q, qd, z0, dz0, T = _random(model, rng)
    sys = armctl.nonlinear_system(p)
    assert sys.state_labels == list(model.states)
    M, rest = _reference((names, Mf, restf, d), p, q, qd, z0, dz0, T)
    got = sys.dynamics(0.0, np.concatenate([q, qd]), np.array([T, z0, dz0]))
    np.testing.assert_allclose(got[:n], qd)
    expected = np.linalg.solve(M, -rest)
    np.testing.assert_allclose(got[n:], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # Static equilibrium: the independent equations' residual vanishes there.
    qe = armctl.nonlinear_equilibrium(p, z0=0.15)
    _, rest_e = _reference((names, Mf, restf, d), p, qe, np.zeros(n), 0.15, 0.0, 0.0)
    assert np.max(np.abs(rest_e)) < 1e-6                     # [N, N·m]
    # Poles of linear_system = eigenvalues of the sympy Taylor expansion at q = q̇ = 0.
    values = {d["P"][k]: v for k, v in p.to_dict().items()}
    zero = {s: 0 for s in list(d["q"]) + list(d["qd"]) + list(d["qdd"])}
    zero.update({d["z0"]: 0, d["dz0"]: 0, d["T"]: 0})
    E = d["E"]
    M0, C0, K0 = (np.array(E.jacobian(v).subs(zero).subs(values).evalf(30), dtype=float)
                  for v in (d["qdd"], d["qd"], d["q"]))
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M0, K0), -np.linalg.solve(M0, C0)]])
    expected_poles = np.sort_complex(np.linalg.eigvals(A))
    poles = np.sort_complex(np.linalg.eigvals(armctl.linear_system(p).A))
    np.testing.assert_allclose(poles, expected_poles, rtol=1e-9)
    modes = armctl.modal_table(p)
    assert {m.dominant_dof for m in modes} >= {"yf", "theta"}
    # A mapping of arm6's parameters selects arm6.
    from armctl.nonlinear import accelerations
    acc = accelerations(q, qd, p.to_dict(), z0, dz0, T)
    np.testing.assert_allclose(acc, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
