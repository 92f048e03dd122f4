"""Tests of armctl.optimize: the fifteen-parameter constrained design optimisation."""

import json

import numpy as np
import pytest

from armctl import THESIS_DESIGN_REQUIREMENTS, ArmParameters
from armctl.cli import main
from armctl.model import damping_matrix, load_vector, mass_matrix, stiffness_matrix
from armctl.optimize import (
    DEFAULT_DESIGN_BOUNDS,
    UNSTABLE_OVERSHOOT,
    UNSTABLE_SETTLING_TIME,
    DesignProblem,
    batch_step_metrics,
    design_bounds,
    evaluate_design,
    optimize_parameters,
    random_start,
)
from armctl.params import DESIGN_PARAMETERS
from armctl.requirements import Overshoot, RequirementSet, SettlingTime
from armctl.response import step_table
from armctl.thesis import TABLE_5_3_Z0

Z0 = TABLE_5_3_Z0


def meets_requirements(p, ts_max=0.1, os_max=15.0):
    """Table 3.1 checked on the full Table 5.3 simulation (1 s, 0.1 ms grid)."""
    tab = step_table(p, z0=Z0)
    return all(r.metrics.settling_time < ts_max and r.metrics.overshoot < os_max
               for r in tab.rows), tab


def test_affine_assembly_matches_model():
    # the optimizer's batched matrices against armctl.model at random designs
    prob = DesignProblem(ArmParameters.thesis(), THESIS_DESIGN_REQUIREMENTS)
    rng = np.random.default_rng(1)
    X = ArmParameters.thesis().design_vector() * rng.uniform(0.1, 10, size=(4, 15))
    M, C, K, F0, bz = prob.matrices(X)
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
    reqs = [SettlingTime(0.1, definition="matlab"), Overshoot(15.0, definition="matlab")]
    prob = DesignProblem(ArmParameters.thesis(), reqs, z0=(0.1, 0.2))
    rng = np.random.default_rng(2)
    X = ArmParameters.thesis().design_vector() * rng.uniform(0.7, 1.3, size=(5, 15))
    ts, os_, _ = prob.metrics(X)
    for b in range(5):
        ts1, os1, _ = prob.metrics(X[b])
        np.testing.assert_allclose(ts[b], ts1[0], rtol=1e-10)
        np.testing.assert_allclose(os_[b], os1[0], rtol=1e-10)
    # the public batched evaluation of arbitrary arms gives the same numbers
    arms = [ArmParameters.from_design_vector(x) for x in X]
    b = batch_step_metrics(arms, z0=(0.1, 0.2), definition="matlab")
    np.testing.assert_allclose(b.settling_time, ts[:, 0], rtol=1e-10)
    np.testing.assert_allclose(b.overshoot, os_[:, 0], rtol=1e-10)


def test_batch_step_metrics_against_step_table_with_other_lengths():
    # arms with their own L, Lg, J (Monte Carlo patients, sensitivity samples):
    # the batched exact solution against the full Table 5.3 simulation (1 s,
    # 0.1 ms grid, yfinal = last sample) within the 0.2 % grid difference
    base = ArmParameters.thesis()
    arms = [base.replace(L=0.29 * f, Lg=0.1276 * g, J=0.0149 * h)
            for f, g, h in ((1.05, 0.95, 1.04), (0.95, 1.05, 0.96))]
    b = batch_step_metrics(arms, z0=(0.05, 0.25))
    for a, arm in enumerate(arms):
        tab = step_table(arm, z0=(0.05, 0.25))
        for k, z in enumerate((0.05, 0.25)):
            for i, dof in enumerate(("z1", "z2", "z3", "y1", "theta")):
                m = tab.get(z, dof)
                assert b.settling_time[a, k, i] == pytest.approx(m.settling_time, rel=2e-3)
                assert b.overshoot[a, k, i] == pytest.approx(m.overshoot, rel=2e-3)
    assert not b.unstable.any() and b.settled.all()


def test_unstable_design_is_infeasible_and_flagged():
    # issue 10 item 1: largest pole +48 1/s; never reported as settled
    u = ArmParameters.thesis().replace(k4=50000.0, kt=100.0)
    e = evaluate_design(u)
    assert e["unstable"] and not e["feasible"]
    assert np.all(e["settling_time"] == UNSTABLE_SETTLING_TIME)
    assert np.all(e["overshoot"] == UNSTABLE_OVERSHOOT)
    b = batch_step_metrics([u, ArmParameters.thesis()])
    assert b.unstable.tolist() == [True, False]
    assert np.all(np.isinf(b.settling_time[0])) and np.all(np.isfinite(b.settling_time[1]))


def test_default_start_optimises_and_is_recorded():
    res = optimize_parameters()
    assert res.feasible and res.success
    assert res.objective < res.history.objective[0]
    h = res.history
    assert len(h) == h.params.shape[0] == h.settling_time.shape[0] == res.nit + 1
    np.testing.assert_allclose(h.params[0], ArmParameters.thesis().design_vector())
    # the result is an iterate: the last one, or the best feasible one it passed
    x = res.params.design_vector()
    rows = [k for k, row in enumerate(h.params) if np.array_equal(row, x)]
    assert rows and (rows[-1] == len(h) - 1 or "best feasible" in res.message)
    assert h.max_violation[0] > 0 and h.max_violation[rows[-1]] == 0
    lo = np.array([DEFAULT_DESIGN_BOUNDS[n][0] for n in DESIGN_PARAMETERS])
    hi = np.array([DEFAULT_DESIGN_BOUNDS[n][1] for n in DESIGN_PARAMETERS])
    assert np.all(x >= lo * (1 - 1e-9)) and np.all(x <= hi * (1 + 1e-9))
    assert res.nfev >= 16 * res.nit and res.wall_time > 0
    if res.multipliers is not None:   # None when the best feasible earlier iterate is returned
        assert res.multipliers["settling_time"].shape == (1, 5)
        assert np.all(res.multipliers["overshoot"] >= 0)
    json.dumps(res.to_dict())
    text = str(res)
    assert "[s]" in text and "[%]" in text and "[kg]" in text
    ok, _ = meets_requirements(res.params)
    assert ok
    # the result re-checks itself on the full Table 5.3 simulation
    assert res.check is not None and res.check.passed
    assert len(res.check.rows) == 2 * 5 * 3
    html = res._repr_html_()
    assert html.startswith("<table>") and "settling time [s]" in html and "k1" in html



def test_history_rows_are_the_iterates_slsqp_stops_at():
    # row k of the history is the design SLSQP returns when it may take k iterations
    # (not the first trial point of iteration k's line search, which SciPy's SLSQP
    # passes to its callback)
    # (SLSQP counts a subproblem solved again after a quasi-Newton reset as an iteration,
    # so k of its iterations can end at an earlier row)
    full = optimize_parameters(restoration=False, recheck=False)
    for k in (1, 2, 3, 4, 5):
        short = optimize_parameters(maxiter=k, restoration=False, recheck=False)
        assert 1 <= short.nit <= k and len(short.history) == short.nit + 1
        np.testing.assert_array_equal(short.history.params, full.history.params[:short.nit + 1])


_ONE_RUN = """
import armctl
r = armctl.optimize_parameters(armctl.ArmParameters.thesis())
print(r.nit, r.nfev, r.objective.hex(), *(v.hex() for v in r.params.design_vector()))
"""


def test_same_design_for_any_thread_count():
    # OpenBLAS (numpy's and scipy's) and numba with 1 and with 2 threads: the same
    # iterations, designs and objective to the last bit
    import os
    import subprocess
    import sys
    from pathlib import Path

    out = []
    for n in ("1", "2"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": n, "OMP_NUM_THREADS": n,
               "NUMBA_NUM_THREADS": n}
        run = subprocess.run([sys.executable, "-c", _ONE_RUN], env=env, capture_output=True,
                             text=True, timeout=300, cwd=Path(__file__).resolve().parents[1])
        assert run.returncode == 0, run.stderr
        out.append(run.stdout.split())
    assert out[0] == out[1]


@pytest.mark.slow
def test_robust_from_random_starts():
    # 10 seeded starts, each Table 5.2 parameter times U[0.7, 1.3]: all 10 end
    # meeting every requirement (as README.md and docs/optimization.md say), and
    # every design still meets them re-simulated on the full Table 5.3 scenario
    # at z0 = 5, 15, 25 cm.
    for seed in range(10):
        res = optimize_parameters(random_start(seed), recheck=False)
        assert res.feasible, (seed, res.message)
        ok, tab = meets_requirements(res.params)
        assert ok, (seed, str(tab))


def test_requirements_argument_equals_the_two_float_shortcut():
    a = optimize_parameters(maxiter=8, settling_max=0.1, overshoot_max=15.0)
    b = optimize_parameters(maxiter=8, requirements=RequirementSet(
        [SettlingTime(0.1), Overshoot(15.0)]))
    np.testing.assert_array_equal(a.params.design_vector(), b.params.design_vector())
    assert a.nit == b.nit and a.objective == b.objective


def test_requirements_per_dof_and_z0():
    # a requirement on one DOF only constrains that DOF; z0 from the requirement
    reqs = [SettlingTime(0.1, z0=(0.05, 0.25)), Overshoot(5.0, dofs=("y1",), z0=0.25)]
    prob = DesignProblem(ArmParameters.thesis(), reqs, z0=0.15)
    assert prob.z0s == (0.05, 0.25)
    e = evaluate_design(ArmParameters.thesis(), requirements=reqs)
    # 10 settling constraints plus one overshoot constraint (y1 at 25 cm)
    assert e["g"].shape == (11,)
    os_y1 = e["overshoot"][1, 3]
    assert e["g"][-1] == pytest.approx(1.0 - np.log2(1.0 + os_y1 / 5.0), rel=1e-12)
    with pytest.raises(ValueError, match="at least one SettlingTime or Overshoot"):
        optimize_parameters(requirements=[armctl_peak()])


def armctl_peak():
    from armctl.requirements import PeakTorque
    return PeakTorque(60.0)


def test_thesis_requirements_optimum_passes_every_requirement():
    # eq. (3.54) + 60 N·m: the peak torque is not imposed but checked on the result
    res = optimize_parameters(requirements=THESIS_DESIGN_REQUIREMENTS)
    assert res.feasible and res.check.passed
    assert {r.requirement for r in res.check.rows} == {"settling time", "overshoot",
                                                       "peak torque"}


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
    ({"callback": 5}, TypeError, "callback"),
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


def test_cli_progress_silent_without_tty(capsys):
    # the shared progress bar (armctl._progress) stays silent when stderr is not a tty
    assert main(["optimize", "--maxiter", "3"]) in (0, 3)
    err = capsys.readouterr().err
    assert "optimize:" not in err.split("armctl optimize")[0] and "it/s" not in err


def test_callback_is_called_per_iteration():
    calls = []
    res = optimize_parameters(maxiter=4, callback=lambda *a: calls.append(a))
    assert len(calls) == len(res.history)
    assert calls[0][0] == 0 and calls[0][1] == res.history.objective[0]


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


def test_robust_scenarios_are_the_seeded_patients_of_the_design():
    # scenario k of a robust problem = the design times patient k's factors (all 18)
    from armctl.patients import patient_factors

    p = ArmParameters.thesis()
    SCALED_PARAMETERS = p.model.scaled_parameters
    prob = DesignProblem(p, THESIS_DESIGN_REQUIREMENTS, robust={"n": 3, "seed": 4})
    assert prob.n_scenarios == 4
    x = p.design_vector() * 1.05
    ts, os_, _ = prob.metrics(x)
    f, _ = patient_factors(4, np.arange(3), 0.06)
    design = ArmParameters.from_design_vector(x, base=p).to_dict()
    arms = [ArmParameters.from_dict({**design, **{n: design[n] * row[j]
                                                  for j, n in enumerate(SCALED_PARAMETERS)}})
            for row in f]
    b = batch_step_metrics(arms, z0=0.15)
    np.testing.assert_allclose(ts[0, 1:], b.settling_time, rtol=1e-9)
    np.testing.assert_allclose(os_[0, 1:], b.overshoot, rtol=1e-9)


def test_a_robust_design_meets_its_requirements_on_every_scenario_patient():
    # The constraints of a robust design hold on the nominal arm and on each of its seeded
    # patients, re-simulated here apart from the optimiser. (Whether that raises the yield
    # on fresh patients depends on the optimum SLSQP reaches, which last-bit differences
    # move: docs/requirements.md quotes one run, this test does not.)
    from armctl.patients import patient_factors

    SCALED_PARAMETERS = ArmParameters.thesis().model.scaled_parameters
    reqs = RequirementSet([SettlingTime(0.02, z0=0.15), Overshoot(15.0, z0=0.15)])
    robust = optimize_parameters(requirements=reqs, recheck=False,
                                 robust={"n": 2, "seed": 0})
    assert robust.feasible and robust.robust["n"] == 2
    f, _ = patient_factors(0, np.arange(2), 0.06)
    design = robust.params.to_dict()
    arms = [robust.params] + [
        ArmParameters.from_dict({**design, **{n: design[n] * row[j]
                                              for j, n in enumerate(SCALED_PARAMETERS)}})
        for row in f]
    b = batch_step_metrics(arms, z0=0.15)
    assert np.nanmax(b.settling_time) <= 0.02 * (1 + 1e-4), b.settling_time
    assert np.nanmax(b.overshoot) <= 15.0 * (1 + 1e-4), b.overshoot


def test_cli_optimize_exit_codes_and_a_failed_save_keeps_the_result(tmp_path, capsys,
                                                                     monkeypatch):
    # 3 (EXIT_NOT_MET) when the optimum fails a requirement, distinct from 1 (error)
    from armctl.cli import EXIT_ERROR, EXIT_NOT_MET

    assert main(["optimize", "--maxiter", "2"]) == EXIT_NOT_MET
    captured = capsys.readouterr()
    assert "FAIL" in captured.out and "exit 3" in captured.err
    # a save that fails after optimising: the result is printed first, then exit 1
    def refuse(self, path):
        raise PermissionError(f"cannot write {path}")

    monkeypatch.setattr(ArmParameters, "save", refuse)
    out = tmp_path / "o.toml"
    assert main(["optimize", "--maxiter", "2", "--out", str(out)]) == EXIT_ERROR
    captured = capsys.readouterr()
    assert "optimize_parameters (SLSQP)" in captured.out and "k1 =" in captured.out
    assert "not saved" in captured.err and "o.toml" in captured.err


def test_arm6_optimises_all_seventeen_design_parameters_within_the_description_bounds():
    from armctl import arm_model

    model = arm_model("arm6")
    start = model.defaults()
    assert len(model.design) == 17 and {"k6", "c6"} <= set(model.design)
    # the optimizer's affine matrices are eq. (3.50)'s for arm6 too (k6, c6, m2 in M, C, K, F)
    prob = DesignProblem(start, THESIS_DESIGN_REQUIREMENTS)
    X = start.design_vector() * np.random.default_rng(3).uniform(0.5, 2.0, size=(2, 17))
    M, C, K, F0, _ = prob.matrices(X)
    for b in range(2):
        p = type(start).from_design_vector(X[b], base=start)
        np.testing.assert_allclose(M[b], mass_matrix(p), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(C[b], damping_matrix(p), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(K[b], stiffness_matrix(p), rtol=1e-12, atol=1e-7)
        np.testing.assert_allclose(F0[b], load_vector(p), rtol=1e-12, atol=1e-9)
    res = optimize_parameters(start, maxiter=2, recheck=False)
    x0, x = start.design_vector(), res.params.design_vector()
    assert type(res.params) is type(start) and res.history.params.shape[1] == 17
    assert np.all(x != x0)                                  # every design parameter moved
    bounds = model.design_bounds()
    assert res.bounds == bounds and bounds["k6"] == (start.k6 / 10, start.k6 * 10)
    for name, v in zip(model.design, x, strict=True):
        assert bounds[name][0] <= v <= bounds[name][1], name
    assert res.constraints["settling_time"].shape == (1, 6)
    assert "yf" in str(res) and "c6" in str(res)
    e = evaluate_design(res.params)
    np.testing.assert_allclose(e["settling_time"], res.constraints["settling_time"])
    r = random_start(1, base=start)
    assert type(r) is type(start)
    assert np.all(np.abs(r.design_vector() / x0 - 1.0) <= 0.3) and r.L == start.L


def test_robust_design_on_arm6_scales_every_scaled_parameter_of_its_model():
    # arm6's scenario patients: the design times factors on all 20 of arm6's scaled
    # parameters (k6, c6 included), each patient's from its own SeedSequence child
    # stream, U[1 - d, 1 + d]; their step metrics re-simulated apart from the optimiser
    from armctl import arm_model

    model = arm_model("arm6")
    start = model.defaults()
    scaled = model.scaled_parameters
    assert len(scaled) == 20 and {"k6", "c6", "L", "Lg", "J"} <= set(scaled)
    d = 0.1
    prob = DesignProblem(start, THESIS_DESIGN_REQUIREMENTS,
                         robust={"n": 3, "seed": 5, "dispersion": d})
    assert prob.n_scenarios == 4
    x = start.design_vector() * 1.05
    design = type(start).from_design_vector(x, base=start).to_dict()
    drawn = np.array([np.random.default_rng(np.random.SeedSequence(5, spawn_key=(i,)))
                      .uniform(1 - d, 1 + d, len(scaled)) for i in range(3)])
    for (arm, dfac), row in zip(prob._arms[1:], drawn, strict=True):
        ratio = {**{n: getattr(arm.base, n) / getattr(start, n) for n in start.to_dict()},
                 **dict(zip(model.design, dfac, strict=True))}
        assert all(1 - d <= ratio[n] <= 1 + d and ratio[n] != 1.0 for n in scaled)
        assert all(ratio[n] == 1.0 for n in ratio if n not in scaled)
        np.testing.assert_allclose([ratio[n] for n in scaled], row, rtol=1e-15)
    arms = [type(start).from_dict({**design, **{n: design[n] * f
                                               for n, f in zip(scaled, row, strict=True)}})
            for row in drawn]
    ts, os_, _ = prob.metrics(x)
    b = batch_step_metrics(arms, z0=0.15)
    np.testing.assert_allclose(ts[0, 1:], b.settling_time, rtol=1e-9)
    np.testing.assert_allclose(os_[0, 1:], b.overshoot, rtol=1e-9)
    res = optimize_parameters(start, maxiter=2, robust={"n": 2, "seed": 5}, recheck=False)
    assert type(res.params) is type(start) and res.robust["n"] == 2
    assert res.constraints["settling_time"].shape[1] == 6


def test_robust_design_does_not_depend_on_the_engine():
    # the evaluations' arms cut into blocks of 17 on a thread pool: the same numbers,
    # so the same SLSQP path and optimum, bit for bit
    from concurrent.futures import ThreadPoolExecutor

    import armctl

    one = optimize_parameters(maxiter=4, robust=3, recheck=False)
    with ThreadPoolExecutor(2) as pool:
        split = optimize_parameters(maxiter=4, robust=3, recheck=False,
                                    engine=armctl.Engine(chunk_size=17, executor=pool))
    np.testing.assert_array_equal(split.history.params, one.history.params)
    np.testing.assert_array_equal(split.constraints["g"], one.constraints["g"])
    assert split.nfev == one.nfev
