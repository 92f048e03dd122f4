"""Tests of armctl.optimize: the fifteen-parameter constrained design optimisation."""

import json
import timeit

import numpy as np
import pytest

from armctl import ArmParameters
from armctl.cli import main
from armctl.model import damping_matrix, load_vector, mass_matrix, stiffness_matrix
from armctl.optimize import (
    DEFAULT_BOUNDS,
    _AffineArm,
    _Problem,
    design_bounds,
    evaluate_design,
    optimize_parameters,
    random_start,
)
from armctl.params import DESIGN_PARAMETERS
from armctl.steps import step_table

Z0 = (0.05, 0.15, 0.25)


def meets_requirements(p, ts_max=0.1, os_max=15.0):
    """Table 3.1 checked on the full Table 5.3 simulation (1 s, 0.1 ms grid)."""
    tab = step_table(p, z0=Z0)
    return all(r.metrics.settling_time < ts_max and r.metrics.overshoot < os_max
               for r in tab.rows), tab


def test_affine_assembly_matches_model():
    # the optimizer's batched matrices against armctl.model at random designs
    arm = _AffineArm(ArmParameters.thesis())
    rng = np.random.default_rng(1)
    X = ArmParameters.thesis().design_vector() * rng.uniform(0.1, 10, size=(4, 15))
    M, C, K, F0, bz = arm.assemble(X)
    for b in range(4):
        p = ArmParameters.from_design_vector(X[b])
        np.testing.assert_allclose(M[b], mass_matrix(p), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(C[b], damping_matrix(p), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(K[b], stiffness_matrix(p), rtol=1e-12, atol=1e-7)
        np.testing.assert_allclose(F0[b], load_vector(p), rtol=1e-12, atol=1e-9)
        assert bz[b][0] == pytest.approx(p.k1, rel=1e-12)


def test_evaluation_matches_step_table():
    # optimizer grid (0.5 ms on [0, 0.3] s, exact yfinal) versus Table 5.3's
    # simulation (0.1 ms on [0, 1] s, yfinal = last sample)
    p = ArmParameters.thesis()
    e = evaluate_design(p, z0=Z0)
    tab = step_table(p, z0=Z0)
    for k, z0 in enumerate(Z0):
        for i, dof in enumerate(("z1", "z2", "z3", "y1", "theta")):
            m = tab.get(z0, dof)
            assert e["settling_time"][k, i] == pytest.approx(m.settling_time, rel=2e-3)
            assert e["overshoot"][k, i] == pytest.approx(m.overshoot, rel=2e-3)
    # Table 5.2 violates the overshoot requirement for y1 in this model
    assert not e["feasible"]


def test_objective_and_constraints_formula():
    p = ArmParameters.thesis()
    targets = {"settling_time": 0.02, "overshoot": 1.0}
    e = evaluate_design(p, targets=targets)
    ts, os_ = e["settling_time"], e["overshoot"]
    expected = (np.sum(((ts - 0.02) / 0.1) ** 2) + np.sum(((os_ - 1.0) / 15.0) ** 2)) / 5
    assert e["objective"] == pytest.approx(expected, rel=1e-12)
    g_ts, g_os = e["g"][:5], e["g"][5:]
    np.testing.assert_allclose(g_ts, 1 - ts.ravel() / 0.1)
    # the overshoot constraint is a monotone transform of OS < 15 %: same sign
    assert np.all(np.sign(g_os) == np.sign(15.0 - os_.ravel()))


def test_batch_equals_single_evaluation():
    prob = _Problem(ArmParameters.thesis(), (0.1, 0.2), 0.1, 15.0, None, "matlab", None)
    rng = np.random.default_rng(2)
    X = ArmParameters.thesis().design_vector() * rng.uniform(0.7, 1.3, size=(5, 15))
    ts, os_ = prob.evaluator(X)
    for b in range(5):
        ts1, os1 = prob.evaluator(X[b])
        np.testing.assert_allclose(ts[b], ts1[0], rtol=1e-10)
        np.testing.assert_allclose(os_[b], os1[0], rtol=1e-10)


def test_objective_evaluation_is_fast():
    # Smoke guard only (the machine is shared); benchmarks/bench_optimize.py
    # reports the numbers. One design, five DOFs: well under 1 ms unloaded.
    prob = _Problem(ArmParameters.thesis(), 0.15, 0.1, 15.0, None, "matlab-r2021a", None)
    x = ArmParameters.thesis().design_vector()[None, :]
    per_call = min(timeit.repeat(lambda: prob.evaluator(x), number=20, repeat=5)) / 20
    assert per_call < 3e-3


def test_default_start_optimises_and_is_recorded():
    res = optimize_parameters()
    assert res.feasible and res.success
    assert res.objective < res.history.objective[0]
    h = res.history
    assert len(h) == h.params.shape[0] == h.settling_time.shape[0] >= res.nit
    np.testing.assert_allclose(h.params[0], ArmParameters.thesis().design_vector())
    np.testing.assert_allclose(h.params[-1], res.params.design_vector())
    assert h.max_violation[0] > 0 and h.max_violation[-1] == 0
    x = res.params.design_vector()
    lo = np.array([DEFAULT_BOUNDS[n][0] for n in DESIGN_PARAMETERS])
    hi = np.array([DEFAULT_BOUNDS[n][1] for n in DESIGN_PARAMETERS])
    assert np.all(x >= lo * (1 - 1e-9)) and np.all(x <= hi * (1 + 1e-9))
    assert res.nfev >= 16 * res.nit and res.wall_time > 0
    assert res.multipliers["settling_time"].shape == (1, 5)
    assert np.all(res.multipliers["overshoot"] >= 0)
    json.dumps(res.to_dict())
    text = str(res)
    assert "[s]" in text and "[%]" in text and "[kg]" in text
    ok, _ = meets_requirements(res.params)
    assert ok


@pytest.mark.slow
def test_robust_from_random_starts():
    # 10 seeded starts, each Table 5.2 parameter times U[0.7, 1.3]: at least 8
    # must end meeting every requirement, and every such design must still meet
    # them when re-simulated (full Table 5.3 scenario) at z0 = 5, 15, 25 cm.
    feasible = 0
    for seed in range(10):
        start = random_start(seed)
        res = optimize_parameters(start)
        if not res.feasible:
            continue
        feasible += 1
        ok, tab = meets_requirements(res.params)
        assert ok, (seed, str(tab))
    assert feasible >= 8


def test_trust_constr_reaches_a_feasible_design():
    res = optimize_parameters(method="trust-constr", maxiter=300)
    assert res.feasible and res.method == "trust-constr"
    assert res.multipliers is not None
    assert meets_requirements(res.params)[0]


def test_random_start_and_bounds():
    base = ArmParameters.thesis()
    a, b = random_start(7), random_start(7)
    assert a == b and a != random_start(8)
    f = a.design_vector() / base.design_vector()
    assert np.all((f >= 0.7) & (f <= 1.3))
    bounds = design_bounds()
    # Winter's mass fractions for 40-110 kg adults
    assert bounds["m2"] == pytest.approx((0.64, 1.76))
    assert bounds["k1"] == pytest.approx((base.k1 / 10, base.k1 * 10))
    for seed in range(20):
        x = random_start(seed).design_vector()
        for name, v in zip(DESIGN_PARAMETERS, x, strict=True):
            assert bounds[name][0] <= v <= bounds[name][1]


def test_history_plot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = optimize_parameters(maxiter=5)
    axes = res.plot()
    assert len(axes) == 16 and len(axes[0].lines) == 1
    plt.close("all")


@pytest.mark.parametrize("kwargs, error, match", [
    ({"method": "nelder-mead"}, ValueError, "method"),
    ({"definition": "python-control"}, ValueError, "definition"),
    ({"z0": 0.0}, ValueError, "z0"),
    ({"settling_max": -1.0}, ValueError, "settling_max"),
    ({"targets": {"rise_time": 0.1}}, ValueError, "targets"),
    ({"bounds": {"k1": (2.0, 1.0)}}, ValueError, "k1"),
    ({"bounds": {"m1": (0.5, 0.6)}}, ValueError, "outside the bounds"),
    ({"bounds": {"mass": (0.5, 0.6)}}, ValueError, "unknown"),
    ({"maxiter": -1}, ValueError, "maxiter"),
    ({"start": {"k1": 1.0}}, TypeError, "ArmParameters"),
])
def test_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        optimize_parameters(**kwargs)


def test_cli_optimize_writes_loadable_toml(tmp_path, capsys):
    out = tmp_path / "opt.toml"
    assert main(["optimize", "--seed", "3", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["feasible"] is True
    p = ArmParameters.load(out)
    assert p.to_dict() == pytest.approx(doc["params"])
    assert main(["step", "--params", str(out), "--json", "--z0", "0.25"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert all(r["settling_time"] < 0.1 and r["overshoot"] < 15 for r in table["rows"])


def test_cli_step_text_and_json(capsys):
    assert main(["step"]) == 0
    text = capsys.readouterr().out
    assert "hand z1" in text and "matlab-r2021a" in text
    assert main(["step", "--json", "--definition", "matlab", "--z0", "0.05"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["definition"] == "matlab" and doc["model"] == "linear"
    assert [r["dof"] for r in doc["rows"]] == ["z1", "z2", "z3", "y1", "theta"]


def test_cli_progress_silent_without_tty(monkeypatch):
    from armctl.cli import optimize as cli_optimize

    class NotATty:
        def isatty(self):
            return False

    monkeypatch.setattr(cli_optimize.sys, "stderr", NotATty())
    assert cli_optimize._progress(10) is None


def test_cli_optimize_rejects_bad_start(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\nk1 = -1.0\n")
    assert main(["optimize", "--start", str(bad)]) == 1
    assert "error" in capsys.readouterr().err


@pytest.mark.slow
def test_figure_scripts_run_headless(tmp_path):
    import runpy
    from pathlib import Path

    import matplotlib.pyplot as plt

    root = Path(__file__).resolve().parents[1] / "analyses"
    main6 = runpy.run_path(str(root / "fig_5_6_optimization_history.py"), run_name="a")["main"]
    res = main6([str(tmp_path), "--seed", "8"])
    assert res.feasible
    assert (tmp_path / "fig_5_6_optimization_history.png").stat().st_size > 10_000
    assert ArmParameters.load(tmp_path / "optimal_parameters.toml") == res.params
    # Figs. 5.9-5.13 from that design (no second optimisation)
    main9 = runpy.run_path(str(root / "fig_5_9_step_responses.py"), run_name="a")["main"]
    tables = main9([str(tmp_path), "--params", str(tmp_path / "optimal_parameters.toml"),
                    "--t-max", "0.05"])
    names = sorted(f.name for f in tmp_path.glob("fig_5_*_*.png"))
    assert names == ["fig_5_10_forearm.png", "fig_5_11_elbow.png", "fig_5_12_vertical_elbow.png",
                     "fig_5_13_elbow_angle.png", "fig_5_6_optimization_history.png",
                     "fig_5_9_hand.png"]
    assert all(r.metrics.settling_time < 0.1 for r in tables["optimised"].rows)
    plt.close("all")
