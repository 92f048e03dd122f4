"""Tests of armctl.sensitivity: Sobol indices against analytic and finite-difference values."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from armctl import ArmParameters, arm_model, equilibrium
from armctl.cli import main
from armctl.model import DOFS
from armctl.sensitivity import sensitivity

#: The thesis arm's scaled parameters, the factors of its patients.
SCALED_PARAMETERS = arm_model("thesis").scaled_parameters


def ishigami(X, a: float = 7.0, b: float = 0.1):
    """The Ishigami test function ``sin x1 + a sin² x2 + b x3⁴ sin x1`` on [−π, π]³.

    Its Sobol indices are known in closed form (:func:`ishigami_indices`); the
    tests run it through the same estimation path as the arm.
    """
    X = np.asarray(X, dtype=float)
    return np.sin(X[:, 0]) + a * np.sin(X[:, 1]) ** 2 + b * X[:, 2] ** 4 * np.sin(X[:, 0])


def ishigami_indices(a: float = 7.0, b: float = 0.1):
    """Analytic first-order and total Sobol indices of :func:`ishigami` (S1, ST)."""
    v1 = 0.5 * (1 + b * np.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * np.pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / v, np.array([v1 + v13, v2, v13]) / v


BACKENDS = ["numpy"] + (["salib"] if importlib.util.find_spec("SALib") else [])


def _ishigami_on_cube(U):
    return {"ishigami": (ishigami(-np.pi + 2 * np.pi * np.asarray(U)), "-")}


_ishigami_on_cube.dimension = 3


@pytest.mark.parametrize("backend", BACKENDS)
def test_sobol_on_ishigami_against_analytic_indices(backend):
    # Ishigami (a = 7, b = 0.1): S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437)
    r = sensitivity(function=_ishigami_on_cube, n=4096, backend=backend, seed=1)
    s1, st = ishigami_indices()
    d = r.indices["ishigami"]
    np.testing.assert_allclose(s1, [0.3139, 0.4424, 0.0], atol=1e-4)   # the closed form
    np.testing.assert_allclose(d["S1"], s1, atol=0.03)
    np.testing.assert_allclose(d["ST"], st, atol=0.03)
    # and the intervals cover the truth (within twice their half-width)
    assert np.all(np.abs(d["S1"] - s1) <= 2 * d["S1_conf"] + 1e-3)
    assert np.all(np.abs(d["ST"] - st) <= 2 * d["ST_conf"] + 1e-3)
    assert r.converged and r.evaluations == 4096 * 5


def test_numpy_estimators_agree_with_salib_on_the_same_samples():
    # SALib's own sampler and sobol.analyze, called here directly, on the arm's linear
    # equilibrium (outputs with a large mean and a ±6 % spread, where an estimator that does
    # not centre its outputs is off by orders of magnitude) and the Table 5.3 step metrics;
    # armctl's numpy estimators on the same samples must give the same indices.
    pytest.importorskip("SALib")
    from SALib.analyze import sobol as salib_analyze
    from SALib.sample import sobol as salib_sample

    n, d, seed = 128, len(SCALED_PARAMETERS), 0
    r = sensitivity(outputs=("equilibrium", "step"), model="linear", n=n, seed=seed,
                    backend="numpy")
    problem = {"num_vars": d, "names": list(SCALED_PARAMETERS), "bounds": [[0.94, 1.06]] * d}
    X = salib_sample.sample(problem, n, calc_second_order=False, seed=seed)
    base = ArmParameters.thesis().to_dict()
    arms = [ArmParameters.from_dict({**base, **{k: base[k] * f for k, f in
                                                zip(SCALED_PARAMETERS, x, strict=True)}})
            for x in X]
    q = np.array([equilibrium(a) for a in arms])
    from armctl.stepbatch import batch_step_metrics

    b = batch_step_metrics(arms, z0=0.15)
    ys = {f"linear equilibrium {dof}": q[:, i] for i, dof in enumerate(DOFS)}
    ys.update({f"settling time {dof}": b.settling_time[:, 0, i] for i, dof in enumerate(DOFS)})
    for name, y in ys.items():
        S = salib_analyze.analyze(problem, y, calc_second_order=False, seed=seed + 1)
        mine = r.indices[name]
        for key in ("S1", "ST"):
            # same samples, same estimator: equal but for rounding
            np.testing.assert_allclose(mine[key], S[key], atol=1e-9, err_msg=f"{name} {key}")
            # bootstrap half-widths of the same size (the resampling draws may differ)
            np.testing.assert_allclose(mine[f"{key}_conf"], S[f"{key}_conf"], rtol=0.3,
                                       atol=1e-3, err_msg=f"{name} {key}_conf")
        assert np.all(np.asarray(S["S1"]) < 1.0 + S["S1_conf"])


def test_static_equilibrium_indices_are_shares_of_squared_scaled_derivatives():
    # Nearly linear over ±6 %: S1_i ≈ (∂q/∂ln x_i)² / Σ_j (∂q/∂ln x_j)² (every factor has the
    # same variance), derivatives by central differences of armctl.equilibrium here.
    p = ArmParameters.thesis()
    base = p.to_dict()
    h = 1e-4
    grad = np.empty((len(SCALED_PARAMETERS), 5))
    for j, name in enumerate(SCALED_PARAMETERS):
        up = ArmParameters.from_dict({**base, name: base[name] * (1 + h)})
        dn = ArmParameters.from_dict({**base, name: base[name] * (1 - h)})
        grad[j] = (equilibrium(up) - equilibrium(dn)) / (2 * h)
    shares = grad**2 / np.sum(grad**2, axis=0)
    r = sensitivity(p, outputs="equilibrium", model="linear", n=1024, seed=2)
    for i, dof in enumerate(DOFS):
        s1 = r.indices[f"linear equilibrium {dof}"]["S1"]
        np.testing.assert_allclose(s1, shares[:, i], atol=0.05)
        top = int(np.argmax(shares[:, i]))
        assert r.ranked(f"linear equilibrium {dof}")[0][0] == SCALED_PARAMETERS[top]
        # additive model: first-order and total indices nearly equal, S1 sums to ~1
        assert abs(np.sum(s1) - 1.0) < 0.1


def test_step_metrics_result_shape_convergence_and_outputs():
    r = sensitivity(outputs=("step",), n=64, seed=0)
    assert r.evaluations == 64 * 20
    names = [f"settling time {d}" for d in DOFS] + [f"overshoot {d}" for d in DOFS]
    assert list(r.outputs) == names
    assert r.units["overshoot z1"] == "%" and r.units["settling time z1"] == "s"
    for o in r.indices:
        assert r.indices[o]["ST"].shape == (18,)
    # the convergence check is reported either way
    assert isinstance(r.converged, bool)
    assert r.converged == (not r.disagreements and not r.unresolved)
    doc = json.loads(r.to_json())
    assert doc["method"] == "sobol" and len(doc["parameters"]) == 18
    text = str(r)
    assert "ST" in text and "S1" in text and r._repr_html_().startswith("<table>")


def test_morris_ranks_the_equilibrium_like_sobol():
    pytest.importorskip("SALib")
    m = sensitivity(outputs="equilibrium", method="morris", n=20)
    s = sensitivity(outputs="equilibrium", n=256)
    for dof in ("z1", "theta"):
        o = f"nonlinear equilibrium {dof}"
        assert m.ranked(o)[0][0] == s.ranked(o)[0][0]
    assert m.converged is None


def test_plot_is_a_ranked_bar_chart():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = sensitivity(outputs="equilibrium", n=32)
    axes = r.plot(k=4)
    assert len(axes) >= 5
    labels = [t.get_text() for t in axes[4].get_yticklabels()]
    assert labels == [name for name, *_ in r.ranked("nonlinear equilibrium theta", 4)]
    plt.close("all")


def test_cli_sensitivity(capsys, tmp_path):
    assert main(["sensitivity", "--outputs", "equilibrium", "--n", "32",
                 "--out", str(tmp_path / "s.json")]) == 0
    text = capsys.readouterr().out
    assert "nonlinear equilibrium theta" in text and "N = 32" in text
    assert json.loads((tmp_path / "s.json").read_text())["n"] == 32


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_result_including_intervals(backend):
    # SALib ignores seed=0 for its bootstrap; armctl must still be reproducible with it
    a = sensitivity(outputs="equilibrium", n=32, seed=0, backend=backend)
    b = sensitivity(outputs="equilibrium", n=32, seed=0, backend=backend)
    for o in a.indices:
        for k in ("S1", "S1_conf", "ST", "ST_conf"):
            np.testing.assert_array_equal(a.indices[o][k], b.indices[o][k])


def test_indices_at_the_reports_old_n_are_indices_not_noise():
    # At N = 128 an estimator on uncentred outputs gave S1 = 2.01, negative S1 far outside its
    # interval, ± 35 and S1 > ST, all reported as converged. Sound estimates of variance
    # shares: 0 <= S1 <= ST <= 1 within their intervals, and wide intervals are not converged.
    r = sensitivity(outputs=("equilibrium", "step"), n=128, seed=0, backend="numpy")
    for o, d in r.indices.items():
        s1, s1c, st, stc = d["S1"], d["S1_conf"], d["ST"], d["ST_conf"]
        assert np.all(s1 >= -s1c - 1e-3) and np.all(s1 <= 1 + s1c), o
        assert np.all(s1 <= st + s1c + stc + 1e-9), o
        assert np.all(st >= -stc - 1e-3) and np.all(st <= 1 + stc), o
    wide = [(o, k) for o, d in r.indices.items() for k in ("S1", "ST")
            if np.any(d[f"{k}_conf"] > r.tolerance)]
    assert wide and r.converged is False and "NOT converged" in str(r)


def test_an_index_wider_than_the_tolerance_is_never_shown_as_a_number():
    r = sensitivity(outputs="step", n=64, seed=0, backend="numpy")
    assert r.tolerance == 0.05 and r.unresolved and not r.converged
    doc = json.loads(r.to_json())
    assert doc["tolerance"] == 0.05 and doc["unresolved"] == list(r.unresolved)
    text, page = r.table(k=18), r._repr_html_()     # k = 18: every parameter's row
    for entry in r.unresolved:
        o, name, key = entry.split(" / ")
        j = r.parameters.index(name)
        v, c = r.indices[o][key][j], r.indices[o][f"{key}_conf"][j]
        assert c > 0.05 and not r.resolved(o, key)[j]
        # JSON: no number, the interval and the half-width
        assert doc["indices"][o][key][j] is None
        assert doc["indices"][o][f"{key}_interval"][j] == [v - c, v + c]
        assert doc["indices"][o][f"{key}_conf"][j] == c
    # text and HTML: one "not resolved" cell per unresolved index, "±" in all the others
    for out, k in ((text, 18), (page, 5)):     # the HTML shows the top 5 of each output
        rows = {f"{o} / {name}" for o in r.indices for name, *_ in r.ranked(o, k)}
        hidden = [e for e in r.unresolved if e.rsplit(" / ", 1)[0] in rows]
        assert out.count("not resolved [") == len(hidden)
        assert out.count(" ± ") == 2 * len(rows) - len(hidden)
    # every resolved index is shown as a number with its half-width
    for o, d in r.indices.items():
        for key in ("S1", "ST"):
            ok = r.resolved(o, key)
            assert [x is not None for x in doc["indices"][o][key]] == ok.tolist()
            assert np.all(d[f"{key}_conf"][ok] <= 0.05)
    # a looser stated tolerance resolves more, and says so
    loose = sensitivity(outputs="step", n=64, seed=0, backend="numpy", tolerance=1.0)
    assert len(loose.unresolved) < len(r.unresolved)
    with pytest.raises(ValueError, match="tolerance"):
        sensitivity(outputs="equilibrium", n=64, tolerance=0.0)
    with pytest.raises(ValueError, match=r"model must be one of \('linear', 'nonlinear'\)"):
        sensitivity(outputs="equilibrium", n=64, model="jacobian")


@pytest.mark.slow   # ~15 s: 5,120 scipy root solves for the independent run
def test_nonlinear_equilibrium_theta_against_an_independent_salib_run():
    # The elbow angle of the nonlinear arm's static equilibrium, eq. (3.43) with q̇ = q̈ = 0:
    # SALib's sampler and estimators called here directly on armctl.nonlinear_equilibrium
    # (Powell's hybrid root finder, one patient at a time), on an independent sample (another
    # seed), against armctl's batched-Newton analysis. Each pair must agree within the sum of
    # the two 95 % half-widths; both must differ from the linear point K⁻¹F, whose θ hardly
    # depends on m3 and Lg but on k4 (issue 20: L 0.56, k4 0.26, kt 0.14; m3, Lg ≈ 0).
    pytest.importorskip("SALib")
    from SALib.analyze import sobol as salib_analyze
    from SALib.sample import sobol as salib_sample

    from armctl import nonlinear_equilibrium

    n, d = 256, len(SCALED_PARAMETERS)
    problem = {"num_vars": d, "names": list(SCALED_PARAMETERS), "bounds": [[0.94, 1.06]] * d}
    X = salib_sample.sample(problem, n, calc_second_order=False, seed=11)
    p = ArmParameters.thesis()

    def theta_of(x):
        scaled = {k: getattr(p, k) * f for k, f in zip(SCALED_PARAMETERS, x, strict=True)}
        return nonlinear_equilibrium(p.replace(**scaled))[4]

    theta = np.array([theta_of(x) for x in X])
    ref = salib_analyze.analyze(problem, theta, calc_second_order=False, seed=12)
    r = sensitivity(p, outputs="equilibrium", n=n, seed=0)
    mine = r.indices["nonlinear equilibrium theta"]
    for key in ("S1", "ST"):
        diff = np.abs(mine[key] - ref[key])
        assert np.all(diff <= mine[f"{key}_conf"] + ref[f"{key}_conf"] + 1e-3), key
    # the ranking of issue 20's independent N = 4096 run: L 0.579, kt 0.178, m3 0.148,
    # Lg 0.092, k4 0.001 (ST), each within this run's interval
    quoted = {"L": 0.579, "kt": 0.178, "m3": 0.148, "Lg": 0.092, "k4": 0.001}
    for name, value in quoted.items():
        j = SCALED_PARAMETERS.index(name)
        assert abs(mine["ST"][j] - value) <= mine["ST_conf"][j] + 1e-3, name
    assert r.top(4)["nonlinear equilibrium theta"] == ["L", "kt", "m3", "Lg"]
    lin = sensitivity(p, outputs="equilibrium", model="linear", n=n, seed=0)
    st_lin = lin.indices["linear equilibrium theta"]["ST"]
    k4, m3 = SCALED_PARAMETERS.index("k4"), SCALED_PARAMETERS.index("m3")
    assert st_lin[k4] > 0.15 and st_lin[m3] < 0.01            # the other point, told apart
    assert "nonlinear equilibrium theta" not in lin.indices


def test_arm6_linear_equilibrium_ranks_like_its_independent_derivatives():
    # arm6 (tests/arm6_sympy.py's Taylor expansion, eq. 3.52: q = K0⁻¹F0): S1 against the
    # shares of the squared scaled derivatives, by central differences here, as above.
    from armctl import arm_model
    from tests import arm6_sympy

    num = arm6_sympy.numeric()
    model = arm_model("arm6")
    p6 = model.defaults()
    names = model.scaled_parameters
    assert len(names) == 20 and {"k6", "c6"} <= set(names)
    base = p6.to_dict()

    def q_eq(P):
        _, _, K0, F0, _ = num["linear"](P)
        return np.linalg.solve(K0, F0)
    h = 1e-4
    grad = np.array([(q_eq({**base, k: base[k] * (1 + h)}) - q_eq({**base, k: base[k] * (1 - h)}))
                     / (2 * h) for k in names])
    shares = grad**2 / np.sum(grad**2, axis=0)
    r = sensitivity(p6, outputs="equilibrium", model="linear", n=512, seed=2)
    assert r.parameters == names
    assert set(r.outputs) == {f"linear equilibrium {d}" for d in model.dofs}
    for i, dof in enumerate(model.dofs):
        s1 = r.indices[f"linear equilibrium {dof}"]["S1"]
        np.testing.assert_allclose(s1, shares[:, i], atol=0.05)
        assert r.ranked(f"linear equilibrium {dof}")[0][0] == names[int(np.argmax(shares[:, i]))]
