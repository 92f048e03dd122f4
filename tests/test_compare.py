"""Tests of armctl.compare: linear, Jacobian and nonlinear free responses (Figs. 5.1-5.5)."""

import json
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from armctl import ArmParameters, equilibrium, nonlinear_equilibrium
from armctl.compare import COMPARED_MODELS, compare_models
from armctl.linear import linear_matrices
from armctl.model import DOFS
from armctl.nonlinear import accelerations


@pytest.fixture(scope="module")
def p():
    return ArmParameters.thesis()


@pytest.fixture(scope="module")
def cmp15(p):
    """The section 5.2 scenario at the nominal z0 = 15 cm, over [0, 1] s."""
    return compare_models(p, z0=0.15, t_final=1.0, dt=1e-3)


def test_linear_response_is_the_matrix_exponential(p, cmp15):
    # Independent: x(t) = expm(A t) x(0) in deviation coordinates (eq. 3.50).
    A, _ = linear_matrices(p)
    qf, qi = equilibrium(p), equilibrium(p, z0=0.15)
    x0 = np.concatenate([qi - qf, np.zeros(5)])
    for k in (0, 7, 35, 120, 1000):
        t = cmp15.timepts[k]
        expected = qf + (scipy.linalg.expm(A * t) @ x0)[:5]
        np.testing.assert_allclose(cmp15.responses["linear"][:, k], expected, rtol=0,
                                   atol=1e-12)


def test_nonlinear_response_matches_tight_reference_solve(p):
    # Independent of python-control: DOP853 at rtol 1e-12 on the closed-form
    # accelerations of eq. (3.43).
    cmp = compare_models(p, z0=0.15, t_final=0.15, dt=1e-3)
    prm = p.to_dict()
    x0 = np.concatenate([nonlinear_equilibrium(p, z0=0.15), np.zeros(5)])

    def rhs(t, x):
        return np.concatenate([x[5:], accelerations(x[:5], x[5:], prm)])

    ref = solve_ivp(rhs, (0, 0.15), x0, method="DOP853", t_eval=cmp.timepts, rtol=1e-12,
                    atol=1e-14)
    np.testing.assert_allclose(cmp.responses["nonlinear"], ref.y[:5], rtol=0, atol=1e-9)


def test_each_model_goes_from_its_z0_equilibrium_to_its_unforced_one(p, cmp15):
    q_lin_i, q_lin_f = equilibrium(p, z0=0.15), equilibrium(p)
    q_nl_i, q_nl_f = nonlinear_equilibrium(p, z0=0.15), nonlinear_equilibrium(p)
    for model, (qi, qf) in {"linear": (q_lin_i, q_lin_f), "jacobian": (q_nl_i, q_nl_f),
                            "nonlinear": (q_nl_i, q_nl_f)}.items():
        np.testing.assert_allclose(cmp15.responses[model][:, 0], qi, atol=1e-12)
        np.testing.assert_allclose(cmp15.responses[model][:, -1], qf, atol=1e-9)
        np.testing.assert_allclose(cmp15.initial[model], qi)
        np.testing.assert_allclose(cmp15.final[model], qf)


def test_deviation_statistics(cmp15):
    yc = cmp15.responses["nonlinear"]
    for model in ("linear", "jacobian"):
        for i, d in enumerate(DOFS):
            err = cmp15.responses[model][i] - yc[i]
            dev = cmp15.deviations[model][d]
            assert dev["max_abs"] == pytest.approx(np.abs(err).max(), rel=1e-12)
            assert dev["rms"] == pytest.approx(math.sqrt(np.mean(err**2)), rel=1e-12)
            amp = yc[i].max() - yc[i].min()
            assert dev["amplitude"] == pytest.approx(amp, rel=1e-12)
            assert dev["max_rel"] == pytest.approx(dev["max_abs"] / amp, rel=1e-12)
            assert dev["rms_rel"] == pytest.approx(dev["rms"] / amp, rel=1e-12)


def test_thesis_linearization_leaves_the_equilibrium_offset(p, cmp15):
    # The thesis's model is expanded about θ = 0, not about the equilibrium
    # near −θ̃, so it settles to K⁻¹F, which differs from the nonlinear rest
    # position by about half a degree in the elbow angle.
    offset = equilibrium(p) - nonlinear_equilibrium(p)
    assert math.degrees(abs(offset[4])) == pytest.approx(0.55, abs=0.05)
    for i, d in enumerate(DOFS):
        assert cmp15.deviations["linear"][d]["final"] == pytest.approx(offset[i], abs=1e-9)
    # and the Jacobian linearization about the true equilibrium tracks far better
    assert cmp15.better_model() == {d: "jacobian" for d in DOFS}
    for d in DOFS:
        assert (cmp15.deviations["jacobian"][d]["rms"]
                < 1e-2 * cmp15.deviations["linear"][d]["rms"])


def test_jacobian_error_is_second_order_in_the_excitation(p):
    # A first-order (Jacobian) approximation errs by O(z0²): doubling z0
    # quadruples the elbow-angle deviation. The thesis's model does not
    # improve at small z0 (its error is dominated by the equilibrium offset).
    small = compare_models(p, z0=0.01, t_final=0.3, dt=1e-3)
    double = compare_models(p, z0=0.02, t_final=0.3, dt=1e-3)
    for d in ("y1", "theta"):
        ratio = double.deviations["jacobian"][d]["max_abs"] / small.deviations["jacobian"][d][
            "max_abs"]
        assert 3.6 < ratio < 4.4, (d, ratio)
        lin_ratio = double.deviations["linear"][d]["max_abs"] / small.deviations["linear"][d][
            "max_abs"]
        assert 0.9 < lin_ratio < 1.2, (d, lin_ratio)


def test_to_dict_and_str(cmp15):
    d = cmp15.to_dict()
    json.dumps(d)
    assert set(d["deviations"]) == {"linear", "jacobian"}
    assert set(d["models"]) == set(COMPARED_MODELS)
    assert "timepts" not in d
    full = cmp15.to_dict(timeseries=True)
    assert len(full["responses"]["nonlinear"][4]) == cmp15.timepts.size
    text = str(cmp15)
    assert "theta" in text and "(a)" in text


def test_plot(cmp15):
    fig = cmp15.plot()
    assert len(fig.axes) == 5
    assert all(len(ax.lines) == 3 for ax in fig.axes)
    fig1 = cmp15.plot("theta", t_max=0.3)
    assert len(fig1.axes) == 1
    with pytest.raises(ValueError, match="dof"):
        cmp15.plot("q")


@pytest.mark.parametrize("kw, match", [
    ({"z0": float("nan")}, "z0"),
    ({"t_final": 0.0}, "t_final"),
    ({"dt": -1e-3}, "dt"),
    ({"dt": 2.0, "t_final": 1.0}, "dt"),
])
def test_bad_arguments(p, kw, match):
    with pytest.raises(ValueError, match=match):
        compare_models(p, **kw)
    with pytest.raises(TypeError, match="ArmParameters"):
        compare_models(p.to_dict())


def test_analysis_script_writes_figs_5_1_to_5_5(tmp_path):
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "analyses" / "fig_5_1_linear_vs_nonlinear.py"
    main = runpy.run_path(str(script), run_name="analysis")["main"]
    cmp = main([str(tmp_path)])
    names = sorted(f.name for f in tmp_path.glob("*.png"))
    assert names == ["fig_5_1_hand.png", "fig_5_2_forearm.png", "fig_5_3_elbow.png",
                     "fig_5_4_vertical_elbow.png", "fig_5_5_elbow_angle.png"]
    assert cmp.z0 == 0.15


def test_dt_that_does_not_divide_t_final_is_rejected(p):
    # Issue 10 item 7: dt=0.3 used to sample silently at 1/3 s.
    with pytest.raises(ValueError, match=r"t_final / dt must be a positive integer, got "
                                         r"t_final=1\.0 s, dt=0\.3 s"):
        compare_models(p, dt=0.3)
    assert compare_models(p, z0=0.05, t_final=0.2, dt=0.05).timepts.tolist() == pytest.approx(
        [0.0, 0.05, 0.1, 0.15, 0.2])


def test_unstable_arm_is_flagged(p):
    from armctl import UnstableSystemWarning

    q = p.replace(k4=50000.0, kt=100.0)
    with pytest.warns(UnstableSystemWarning, match="unstable"):
        res = compare_models(q, z0=0.05, t_final=0.2, dt=1e-3)
    assert res.status == "unstable" and not res.ok
    # (a) about q = 0: +48.05 1/s (eq. 3.50); (b) about the true equilibrium: +11.70 1/s.
    assert res.max_pole_real["linear"] == pytest.approx(48.05, abs=0.01)
    assert res.max_pole_real["jacobian"] == pytest.approx(11.70, abs=0.01)
    assert "UNSTABLE" in str(res) and "UNSTABLE" in res._repr_html_()
    assert json.loads(json.dumps(res.to_dict(), allow_nan=False))["status"] == "unstable"


def test_html_table_has_the_rows_of_str(cmp15):
    html = cmp15._repr_html_()
    assert html.count("<tr>") == 1 + 5                     # header + five DOFs
    a = cmp15.deviations["linear"]["theta"]["max_abs"]
    assert f"{a:.4g}" in html and "(b) rms" in html
    assert cmp15.status == "ok" and max(cmp15.max_pole_real.values()) < 0
