"""Results print themselves: short text reprs and HTML views (what a notebook shows)."""

import numpy as np
import pytest

import armctl


@pytest.fixture(scope="module")
def p():
    return armctl.ArmParameters.thesis()


@pytest.fixture(scope="module")
def mc(p):
    return armctl.monte_carlo(p, n=100, seed=0)


def test_monte_carlo_repr_is_a_summary(mc):
    r = repr(mc)
    assert len(r) <= 2000
    assert r.startswith("<MonteCarloResult>")
    assert "100 patients" in r and "status: ok 100, diverged 0" in r
    # the headline statistic: the largest final hand error over the patients, computed
    # here from the arrays
    worst = np.max(mc.final_errors[mc.status == "ok", 0])
    assert f"{worst:.3e}" in r
    assert "array(" not in r


def test_result_reprs_are_short_text(p, mc):
    refs = armctl.reference_trajectories(p, z0=0.15)
    results = [armctl.transmissibility(p), armctl.modal_table(p), armctl.step_table(p),
               armctl.check(p, armctl.THESIS_DESIGN_REQUIREMENTS), mc.summary(),
               mc.pass_rate(armctl.THESIS_MC_REQUIREMENTS), refs,
               armctl.feedforward_torque(p, refs, np.linspace(0, 1, 101)),
               armctl.track(p, z0=0.15), armctl.compare_models(p, z0=0.15)]
    for res in results:
        r = repr(res)
        assert r.startswith(f"<{type(res).__name__}>"), r[:80]
        assert "array(" not in r and "Mode(" not in r and "ArmParameters(" not in r
        assert len(r.splitlines()) <= 60, type(res).__name__
        assert res._repr_html_().startswith("<table")


def test_modal_table_repr_lists_the_modes(p):
    modes = armctl.modal_table(p)
    lines = repr(modes).splitlines()
    assert len(lines) == len(modes) + 2
    assert f"{modes[0].natural_frequency:10.4f}" in lines[2]


def test_requirement_set_html(p):
    html = armctl.THESIS_DESIGN_REQUIREMENTS._repr_html_()
    assert html.startswith("<table") and ">SettlingTime<" in html and "max = 0.1" in html
    assert html.count("<tr>") == len(armctl.THESIS_DESIGN_REQUIREMENTS.requirements) + 1


def test_feedforward_html_has_no_arm_column_or_python_bool(p):
    refs = armctl.reference_trajectories(p, z0=0.15)
    html = armctl.feedforward_torque(p, refs, np.linspace(0, 1, 101))._repr_html_()
    assert ">arm<" not in html and "True" not in html and "False" not in html
    assert ">yes<" in html


def test_optimization_and_sensitivity_reprs_are_short_text(p):
    results = [armctl.optimize_parameters(p, maxiter=1),
               armctl.sensitivity(p, outputs="equilibrium", n=16)]
    for res in results:
        r = repr(res)
        assert r.startswith(f"<{type(res).__name__}>"), r[:80]
        assert "array(" not in r and "ArmParameters(" not in r
        assert len(r.splitlines()) <= 60, (type(res).__name__, len(r.splitlines()))
