"""Tests of armctl.montecarlo against independent per-patient computations."""

import dataclasses
import io
import json
import sys

import control as ct
import numpy as np
import pytest
import scipy.integrate

import armctl
from armctl import (
    ArmParameters,
    Engine,
    MonteCarloResult,
    equilibrium,
    feedforward_torque,
    linear_system,
    monte_carlo,
    nonlinear_equilibrium,
    process_pool,
    reference_batch,
    reference_trajectories,
)
from armctl.cli import main
from armctl.nonlinear import accelerations, row5_torque

P = ArmParameters.thesis()


@pytest.fixture(scope="module")
def run():
    return monte_carlo(P, n=8, seed=5)


@pytest.fixture(scope="module")
def run_linear():
    return monte_carlo(P, n=4, seed=5, model="linear")


def exact_torque(coef, rates, prm):
    """Row-5 nonlinear torque of the nominal arm on the exponential references.

    Re-implements eqs. (4.3)-(4.17) directly from the coefficients (t <= 1 s).
    """
    rn = np.multiply.outer(rates, np.arange(1, coef.shape[-1] + 1))      # (5, N)
    c0, c1, c2 = coef, -coef * rn, coef * rn**2

    def T(t):
        e = np.exp(-rn * t)
        q, qd, qdd = ((c * e).sum(axis=-1).T for c in (c0, c1, c2))       # (5, k) each
        return row5_torque(q, qd, qdd, prm)
    return T


@pytest.mark.slow
def test_nonlinear_monte_carlo_matches_tight_solves(run):
    # The accuracy requirement of issue 5: every displacement within 1e-6 m
    # (theta within 1e-6 rad) of an rtol=1e-10 solve of the same patient.
    idx = [0, 4, 7]
    pats = [run.patients[i] for i in idx]
    q0 = np.stack([nonlinear_equilibrium(q, z0=run.z0[i]) for q, i in zip(pats, idx,
                                                                           strict=True)])
    assert np.allclose(run.reference[idx, :, 0], q0, rtol=0, atol=1e-12)
    refs = reference_batch(q0, nonlinear_equilibrium(P))
    T = exact_torque(refs.coefficients, refs.rates, P.to_dict())
    t = run.timepts
    assert np.allclose(np.stack([T(tt) for tt in t[::50]], axis=1), run.torque[idx, ::50],
                       rtol=0, atol=1e-9)
    prm = {k: np.array([getattr(q, k) for q in pats]) for k in P.to_dict()}

    def rhs(tt, x):
        X = x.reshape(10, 3)
        return np.concatenate([X[5:], accelerations(X[:5], X[5:], prm,
                                                    torque=T(tt))]).ravel()
    x0 = np.hstack([q0, np.zeros((3, 5))]).T.ravel()
    sol = scipy.integrate.solve_ivp(rhs, (0.0, t[-1]), x0, method="LSODA", rtol=1e-10,
                                    atol=1e-12, t_eval=t)
    assert sol.success
    y = sol.y.reshape(10, 3, -1).transpose(1, 0, 2)[:, :5]
    assert np.abs(run.simulated[idx] - y).max() < 1e-6


def test_linear_monte_carlo_matches_forced_response(run_linear):
    r = run_linear
    for i in (0, 3):
        q = r.patients[i]
        qe = equilibrium(q)
        y0 = np.concatenate([equilibrium(q, z0=r.z0[i]) - qe, np.zeros(5)])
        U = np.vstack([r.torque[i], np.zeros((2, r.timepts.size))])
        resp = ct.forced_response(linear_system(q), r.timepts, U, X0=y0)
        assert np.allclose(r.simulated[i], resp.outputs + qe[:, None], rtol=0, atol=1e-10)


def test_linear_torque_and_torque_error_definitions(run_linear):
    r = run_linear
    for i in (1, 2):
        q = r.patients[i]
        refs = reference_trajectories(P, model="linear", initial=equilibrium(q, z0=r.z0[i]),
                                      final=equilibrium(P))
        applied = feedforward_torque(P, refs, r.timepts, model="linear").torque
        needed = feedforward_torque(q, refs, r.timepts, model="linear").torque
        assert np.allclose(r.torque[i], applied, rtol=0, atol=1e-7)
        assert np.allclose(r.torque_error[i], needed - applied, rtol=0, atol=1e-7)
        assert np.allclose(r.reference[i], refs.position(r.timepts), rtol=0, atol=1e-10)


def test_nominal_patient_needs_no_torque_correction():
    r = monte_carlo(P, n=2, dispersion=0.0)
    assert np.max(np.abs(r.torque_error)) < 1e-9
    assert all(q == P for q in r.patients)


def test_double_precision_reference_batch_matches_the_extended_evaluation():
    q0 = np.stack([nonlinear_equilibrium(P, z0=z) for z in (0.05, 0.15, 0.25)])
    lib = reference_batch(q0, nonlinear_equilibrium(P))
    t = np.linspace(-0.1, 1.2, 1301)   # includes the held ends
    # The double evaluation combines two unit curves per reference (no cancellation):
    # within a few ulps of the extended sums (positions to 0.25 m, rates to 1.5 m/s,
    # accelerations to 69 m/s²).
    assert lib.linear.all()
    for a, b, tol in zip(lib.states(t), lib.states(t, precision="double"),
                         (1e-15, 1e-14, 1e-12), strict=True):
        assert np.max(np.abs(a - b)) < tol
    sampled = lib.sample(t)
    assert np.array_equal(sampled.acceleration, lib.acceleration(t, precision="double"))
    # An arm refitted on its own (linear False) is summed from its coefficients instead.
    mixed = dataclasses.replace(lib, linear=np.array([True, False, True]))
    fast = lib.states(t, precision="double")
    for a, b, c in zip(lib.states(t), mixed.states(t, precision="double"), fast, strict=True):
        assert np.allclose(a, b, rtol=0, atol=1e-10)
        assert np.array_equal(b[[0, 2]], c[[0, 2]])
    # Each arm's double-precision values do not depend on the batch it is evaluated in.
    one = reference_batch(q0[1:2], nonlinear_equilibrium(P)).states(t, precision="double")
    for a, b in zip(one, lib.states(t, precision="double"), strict=True):
        assert np.array_equal(a[0], b[1])


def test_errors_and_torques_of_the_result(run):
    # The references start at each patient's own equilibrium and the arm starts there at
    # rest, so the error is zero at t = 0 (to the rounding of the exponential sums).
    assert np.allclose(run.simulated[:, :, 0], run.reference[:, :, 0], rtol=0, atol=1e-12)
    assert np.array_equal(run.final_errors, (run.simulated - run.reference)[:, :, -1])
    assert np.array_equal(run.peak_torque, np.max(np.abs(run.torque), axis=1))


def test_same_seed_same_results_across_chunks_and_workers(run):
    with process_pool(2) as pool:
        a = monte_carlo(P, n=8, seed=5, engine=Engine(chunk_size=3, executor=pool))
    assert a.patients == run.patients
    assert np.array_equal(a.z0, run.z0)
    # Other chunk sizes agree within the accuracy bound, not bit for bit: numpy's SIMD
    # sin/cos and reductions may round differently for a different batch length (seen:
    # 1.0e-12 m). 1e-9 is still 1000x inside the 1e-6 accuracy requirement.
    assert np.allclose(a.simulated, run.simulated, rtol=0, atol=1e-9)
    assert np.allclose(a.torque_error, run.torque_error, rtol=0, atol=1e-9)


def test_diverged_patients_are_flagged_kept_and_left_out_of_statistics():
    # The initial hand displacement grows with z0 (about 0.14 m at 25 cm): with
    # a 0.1 m bound on |z1| the strongly excited patients are out of bounds.
    r = monte_carlo(P, n=12, seed=3, bounds=(0.1, 1, 1, 1, np.pi / 2))
    start = np.array([nonlinear_equilibrium(q, z0=z)[0] for q, z in zip(r.patients, r.z0,
                                                                        strict=True)])
    expected = np.where(np.abs(start) > 0.1, "diverged", "ok")
    assert r.status.tolist() == expected.tolist()
    bad, ok = r.status == "diverged", r.status == "ok"
    assert bad.any() and ok.any() and r.n == 12
    assert np.all(np.isnan(r.simulated[bad]))
    assert np.all(r.diverged_at[bad] == 0.0)
    s = r.summary()
    assert s.counts == {"ok": int(ok.sum()), "diverged": int(bad.sum()), "no-equilibrium": 0}
    assert s.problems["diverged"]["patients"] == np.flatnonzero(bad).tolist()
    assert s.final_errors["z1"]["max"] == pytest.approx(np.max(r.errors[ok, 0, -1]))
    assert np.isfinite(s.final_errors["z1"]["mean"])


def test_summary_statistics_and_json(run):
    s = run.summary()
    d = json.loads(s.to_json())
    for k, dof in enumerate(armctl.DOFS):
        x = run.errors[:, k, -1]
        assert d["final_errors"][dof]["max"] == pytest.approx(x.max(), rel=1e-12)
        assert d["final_errors"][dof]["min"] == pytest.approx(x.min(), rel=1e-12)
        assert d["final_errors"][dof]["std"] == pytest.approx(x.std(), rel=1e-12)
        assert d["final_errors"][dof]["p99"] == pytest.approx(np.percentile(x, 99), rel=1e-12)
    assert d["peak_torque"]["max"] == pytest.approx(np.abs(run.torque).max())
    assert d["counts"] == {"ok": 8, "diverged": 0, "no-equilibrium": 0}
    assert d["settings"]["seed"] == 5
    text = str(s)
    assert "theta [deg]" in text and "Settling time" in text


def test_settling_time_by_brute_force(run):
    t = run.timepts
    for i, k in ((0, 0), (3, 4), (5, 2)):
        e = run.errors[i, k]
        dev = np.abs(e - e[-1])
        outside = np.flatnonzero(dev > 0.02 * dev.max())
        expected = t[outside[-1] + 1] if outside.size else 0.0
        assert run.settling_time[i, k] == expected
    e = run.torque_error[2]
    dev = np.abs(e - e[-1])
    assert run.settling_time[2, 5] == t[np.flatnonzero(dev > 0.02 * dev.max())[-1] + 1]


def test_overshoot_by_brute_force(run):
    for i, k in ((0, 0), (2, 3), (6, 4)):
        d = run.errors[i, k] - run.errors[i, k, -1]
        j = int(np.argmax(np.abs(d)))
        past = [-np.sign(d[j]) * x for x in d[j:]]
        expected = 100 * max(0.0, max(past)) / abs(d[j])
        assert run.overshoot[i, k] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    s = run.summary()
    assert s.overshoot["z1"]["max"] == pytest.approx(np.max(run.overshoot[:, 0]))


def test_without_histories_the_statistics_are_the_same(run):
    r = monte_carlo(P, n=8, seed=5, histories=False)
    assert r.simulated is None and r.errors is None
    a, b = r.summary().to_dict(), run.summary().to_dict()
    assert a.pop("settings").pop("histories") is False
    assert b.pop("settings").pop("histories") is True
    assert a == b
    for name in ("final_errors", "settling_time", "overshoot", "peak_torque"):
        assert np.array_equal(getattr(r, name), getattr(run, name))
    # The seeded history sample holds exactly those patients' full histories.
    h = r.history_sample
    assert h.indices.tolist() == sorted(set(h.indices.tolist())) and h.indices.size == 8
    assert np.array_equal(h.simulated, run.simulated[h.indices])
    assert np.array_equal(h.torque_error, run.torque_error[h.indices])


def test_save_load_round_trip(run, tmp_path):
    path = run.save(tmp_path / "mc.npz")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["mc.npz"]  # no temp file left
    back = MonteCarloResult.load(path)
    assert back.patients == run.patients and back.nominal == run.nominal
    assert back.seed == 5 and back.version == armctl.__version__
    assert back.settings == run.settings
    for name in ("z0", "factors", "timepts", "reference", "simulated", "torque",
                 "torque_error", "status", "final_errors", "settling_time", "peak_torque",
                 "overshoot"):
        assert np.array_equal(getattr(back, name), getattr(run, name)), name
    assert back.summary().to_dict() == run.summary().to_dict()


def test_plot(run):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = run.plot("errors")
    assert len(fig.axes) == 8
    # the band spans every ok patient's hand error [mm] at each instant
    ok = run.status == "ok"
    e = 1e3 * (run.simulated - run.reference)[ok, 0]
    band = fig.axes[0].collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() == pytest.approx(e.min()) and band.max() == pytest.approx(e.max())
    assert fig.axes[5].get_title().startswith("Fig. 5.30")
    assert "N·m" in fig.axes[5].get_title() and fig.axes[5].get_xticklabels()[0].get_visible()
    plt.close(fig)
    fig = run.plot("final")
    assert sum(len(ax.patches) for ax in fig.axes) == 6 * 40
    # The thesis's quoted extremes are drawn where it gives one (Figs. 5.34-5.36), in mm.
    assert "thesis's smallest: -0.01 (dashed)" in fig.axes[3].get_title()
    assert fig.axes[3].lines[-1].get_xdata()[0] == pytest.approx(-0.01)
    plt.close(fig)
    with pytest.raises(ValueError, match="kind"):
        run.plot("bode")


def test_plots_of_another_arm_carry_no_thesis_values():
    # arm6's figures: no thesis figure number, no dashed thesis extreme; its sixth
    # coordinate yf [mm] has its own panel and the note its own axes
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from armctl import arm_model

    r = monte_carlo(arm_model("arm6").defaults(), n=4, seed=1)
    fig = r.plot("final")
    titles = [ax.get_title() for ax in fig.axes]
    assert "final yf error" in titles[5] and "[mm]" in fig.axes[5].get_xlabel()
    assert not any("thesis" in t or "Fig." in t for t in titles)
    assert all(line.get_linestyle() == ":" for ax in fig.axes for line in ax.lines)
    plt.close(fig)
    fig = r.plot("errors")
    assert not any("Fig." in ax.get_title() for ax in fig.axes)
    assert fig.axes[8].texts and not fig.axes[7].texts      # the note on its own axes
    plt.close(fig)


def test_load_rejects_foreign_files(tmp_path):
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not an armctl Monte Carlo file"):
        MonteCarloResult.load(tmp_path / "other.npz")


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_only_on_a_terminal(monkeypatch, capsys):
    fake = _Tty()
    monkeypatch.setattr(sys, "stderr", fake)
    monte_carlo(P, n=4, engine=Engine(chunk_size=2))
    assert "Monte Carlo" in fake.getvalue() and "2/2" in fake.getvalue()
    fake2 = _Tty()
    monkeypatch.setattr(sys, "stderr", fake2)
    monte_carlo(P, n=4, engine=Engine(chunk_size=2, quiet=True))
    assert fake2.getvalue() == ""
    monkeypatch.undo()
    monte_carlo(P, n=2)  # stderr captured by pytest: not a terminal
    assert capsys.readouterr().err == ""


def test_cli_json_and_out(tmp_path, capsys):
    out = tmp_path / "run.npz"
    assert main(["montecarlo", "--patients", "3", "--seed", "4", "--workers", "1", "--json",
                 "--quiet", "--out", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["counts"]["ok"] == 3 and d["settings"]["seed"] == 4
    assert MonteCarloResult.load(out).n == 3
    assert main(["montecarlo", "--patients", "2", "--model", "linear", "--workers", "1",
                 "--quiet"]) == 0
    assert "Final errors" in capsys.readouterr().out


@pytest.mark.parametrize("kw, match", [
    (dict(model="hybrid"), "model"),
    (dict(feedforward="pid"), "feedforward"),
    (dict(n=0), "n must be"),
    (dict(t_final=1.0005), "t_final / dt"),
    (dict(dt=-1e-3), "dt"),
    (dict(settling_threshold=1.5), "settling_threshold"),
    (dict(dispersion=2.0), "dispersion"),
    (dict(dispersion="big"), "dispersion"),
])
def test_bad_input(kw, match):
    args = dict(n=2)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        monte_carlo(P, **args)


def test_analysis_scripts_run_headless(tmp_path, run):
    import runpy
    saved = tmp_path / "run.npz"
    run.save(saved)
    for script in ("fig_5_25_monte_carlo.py", "fig_5_31_final_errors.py"):
        mod = runpy.run_path(str(armctl_root() / "analyses" / script))
        r = mod["main"]([str(tmp_path), "--load", str(saved)])
        assert r.n == run.n
    assert (tmp_path / "fig_5_25_monte_carlo_nonlinear.png").stat().st_size > 10_000
    assert (tmp_path / "fig_5_31_final_errors_nonlinear.png").stat().st_size > 10_000


def armctl_root():
    from pathlib import Path
    return Path(__file__).resolve().parents[1]


# -- issue 10 items 2 and 3: a patient without equilibrium, diverged patients above the limit --
@pytest.fixture(scope="module")
def wild():
    # ±95 %: patient 199 (seed 0) has no static equilibrium under its z0, patient 10 diverges.
    return monte_carlo(P, n=200, dispersion=0.95, seed=0,
                       histories=False, torque_limit=20.0)


def test_patient_without_equilibrium_is_kept_counted_and_named(wild):
    from armctl import EquilibriumError
    r = wild
    assert r.n == 200 and r.status[199] == "no-equilibrium"
    # Independently: scipy's root finder finds no equilibrium for that patient either.
    with pytest.raises(EquilibriumError):
        nonlinear_equilibrium(r.patients[199], z0=r.z0[199])
    assert np.all(np.isnan(r.final_errors[199])) and np.isnan(r.peak_torque[199])
    s = r.summary()
    assert s.counts["no-equilibrium"] == int(np.sum(r.status == "no-equilibrium")) >= 1
    assert sum(s.counts.values()) == 200
    assert 199 in s.problems["no-equilibrium"]["patients"]
    text = str(s)
    assert "no-equilibrium" in text and "patient 199" in text and "equilibrium" in text
    ok = r.status == "ok"
    assert s.final_errors["z1"]["max"] == pytest.approx(np.max(r.final_errors[ok, 0]))


def test_torque_limit_count_includes_diverged_patients(wild):
    r = wild
    s = r.summary().peak_torque
    finite = np.isfinite(r.peak_torque)
    above = finite & (np.nan_to_num(r.peak_torque) > 20.0)
    assert s["above_limit"] == int(above.sum())
    assert s["above_limit_diverged"] == int((above & (r.status == "diverged")).sum()) >= 1
    assert s["above_limit_ok"] + s["above_limit_diverged"] == s["above_limit"]
    assert s["no_torque"] == int((~finite).sum())
    assert f"({s['above_limit_diverged']} of them diverged)" in str(r.summary())


def test_cli_goes_on_past_a_patient_without_equilibrium(capsys):
    # Same population as the issue's `armctl montecarlo --patients 200 --dispersion 0.95`,
    # cut to the last 8 patients' chunk: patient 199 is among them.
    assert main(["montecarlo", "--patients", "200", "--dispersion", "0.95", "--workers", "1",
                 "--chunk-size", "200", "--quiet", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["counts"]["no-equilibrium"] >= 1 and sum(d["counts"].values()) == 200
    assert any("patient 199" in c for c in d["problems"]["no-equilibrium"]["causes"])


# -- issue 11 item 3 and issue 10 item 15: bounded memory, determinism ------------------------
def test_memory_of_a_run_without_histories_scales_with_the_chunk_not_n():
    import tracemalloc

    def peak(n):
        tracemalloc.start()
        try:
            monte_carlo(P, n=n, engine=Engine(chunk_size=4), t_final=0.2, seed=1,
                        histories=False, history_sample=0)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    small, large = peak(8), peak(48)
    # One chunk of 4 patients × 201 samples holds ~0.3 MB of working arrays; keeping every
    # chunk's (the view leak of issue 11) would add ~2.5 MB for 48 patients. What grows
    # with n is only the per-patient results (~500 bytes each).
    assert large < small + 48 * 2_000, (small, large)


@pytest.fixture(scope="module")
def seeded_runs():
    kw = dict(n=12, seed=9, t_final=0.5)
    with process_pool(2) as pool:
        two = monte_carlo(P, engine=Engine(chunk_size=4, executor=pool), **kw)
    return {"in-process": monte_carlo(P, engine=Engine(chunk_size=4), **kw),
            "two processes": two,
            "one chunk": monte_carlo(P, engine=Engine(chunk_size=12), **kw),
            "chunks of 1": monte_carlo(P, engine=Engine(chunk_size=1), **kw)}


def test_same_chunks_give_bit_identical_results_in_process_and_on_workers(seeded_runs):
    a, b = seeded_runs["in-process"], seeded_runs["two processes"]
    for name in ("final_errors", "final_torque_error", "peak_torque", "settling_time",
                 "overshoot", "simulated", "torque_error"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_chunk_size_changes_no_result(seeded_runs):
    # docs/monte-carlo.md, "Determinism": every patient's numbers come from its own data only
    # (per-patient Newton stopping, no reduction across patients), so chunk sizes 12, 4 and 1
    # give bit-identical results.
    ref = seeded_runs["one chunk"]
    for other in ("in-process", "chunks of 1"):
        r = seeded_runs[other]
        assert r.patients == ref.patients and np.array_equal(r.z0, ref.z0)
        for name in ("final_errors", "final_torque_error", "peak_torque", "settling_time",
                     "overshoot", "simulated", "reference", "torque", "torque_error"):
            assert np.array_equal(getattr(r, name), getattr(ref, name)), (other, name)


def test_html_table_and_plots_of_a_run_without_histories(run):
    import matplotlib.pyplot as plt
    html = run._repr_html_()
    assert html.count("<table>") == 2 and "theta [deg]" in html and "settling max [s]" in html
    r = monte_carlo(P, n=6, seed=5, t_final=0.2, histories=False,
                    history_sample=3)
    fig = r.plot("errors")        # drawn from the seeded history sample
    assert "sample of 3" in fig.get_suptitle()
    # the three histories, one Line2D joined by NaN breaks (no band without all patients)
    y = fig.axes[0].lines[0].get_ydata()
    assert np.sum(np.isnan(y)) == 3 and not fig.axes[0].collections
    plt.close(fig)
    with pytest.raises(ValueError, match="kept no histories"):
        monte_carlo(P, n=2, t_final=0.2, histories=False,
                    history_sample=0).plot("errors")


def test_patients_are_built_lazily_from_the_factors(run):
    base = P.to_dict()
    q = run.patients[3]
    for j, name in enumerate(P.model.scaled_parameters):
        assert getattr(q, name) == base[name] * run.factors[3, j]
    assert run.params["k1"][3] == q.k1 and run.params["g"][3] == P.g
