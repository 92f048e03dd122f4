"""Tests of armctl.response: the Table 5.3 scenario, its reproduction and its flags."""

import json

import control as ct
import numpy as np
import pytest
import scipy.integrate

from armctl import ArmParameters, equilibrium, linear_system, thesis
from armctl.linear import linear_matrices, modal_free_response
from armctl.metrics import NotSettledWarning, step_metrics
from armctl.model import DOFS
from armctl.nonlinear import nonlinear_equilibrium
from armctl.response import free_response, step_table
from armctl.tracking import UnstableSystemWarning
from tests import arm6_numeric

Z0 = thesis.TABLE_5_3_Z0


@pytest.fixture(scope="module")
def thesis_table_5_3():
    """Table 5.3 of the thesis, from its one home ``armctl.thesis.TABLE_5_3``.

    ``{dof: [(settling time [s], overshoot [%]) at z0 = 5, 15, 25 cm]}``.
    Source: "Optimal Design and Control of an Upper-Limb Exoskeleton", Table 5.3
    (Table 5.2's parameters, MATLAB stepinfo up to R2021a on the absolute
    displacements). Tolerance 4.1 % relative: the thesis's settling times vary
    with z0 by up to 5 % although for the linear model they are exactly
    z0-independent, i.e. its numbers carry the sampling error of its own ODE
    output grid (largest deviation: z1 at 25 cm, -4.04 %). The vertical elbow
    displacement y1 does not reproduce (see test_y1_does_not_reproduce and
    docs/reproduction.md).
    """
    return {dof: [thesis.TABLE_5_3[z][dof] for z in thesis.TABLE_5_3_Z0] for dof in DOFS}


@pytest.fixture(scope="module")
def linear_table():
    return step_table(ArmParameters.thesis(), z0=Z0)


@pytest.mark.parametrize("dof", ["z1", "z2", "z3", "theta"])
def test_table_5_3_reproduces(thesis_table_5_3, linear_table, dof):
    for z0, (ts, os_) in zip(Z0, thesis_table_5_3[dof], strict=True):
        m = linear_table.get(z0, dof)
        assert m.settling_time == pytest.approx(ts, rel=0.041), (dof, z0)
        assert m.overshoot == pytest.approx(os_, rel=0.041), (dof, z0)
        assert m.settled


def test_y1_does_not_reproduce(thesis_table_5_3, linear_table):
    # REGRESSION VALUES (armctl's own output, not the thesis): y1 settles in
    # 0.0887 s at every z0 and overshoots its tiny unforced equilibrium
    # (1.31 mm) by 47.6 / 142.9 / 238.2 %; the thesis reports 0.056-0.058 s and
    # 3.5 / 9.5 / 14.5 %.
    regression = [(0.08866, 47.639), (0.08866, 142.917), (0.08866, 238.196)]
    for z0, (ts, os_), (ts_thesis, os_thesis) in zip(
            Z0, regression, thesis_table_5_3["y1"], strict=True):
        m = linear_table.get(z0, "y1")
        assert m.settling_time == pytest.approx(ts, rel=1e-3)
        assert m.overshoot == pytest.approx(os_, rel=1e-3)
        assert abs(m.overshoot - os_thesis) > 0.5 * os_thesis
        assert abs(m.settling_time - ts_thesis) > 0.2 * ts_thesis


def test_linear_settling_independent_of_z0_overshoot_proportional(linear_table):
    # Exact property of the linear model under the R2021a definition: the
    # deviation scales with z0 and the band is relative to its peak.
    for dof in DOFS:
        ms = [linear_table.get(z, dof) for z in Z0]
        assert ms[1].settling_time == pytest.approx(ms[0].settling_time, rel=1e-9)
        assert ms[2].settling_time == pytest.approx(ms[0].settling_time, rel=1e-9)
        assert ms[1].overshoot == pytest.approx(3 * ms[0].overshoot, rel=1e-6)
        assert ms[2].overshoot == pytest.approx(5 * ms[0].overshoot, rel=1e-6)


def test_linear_response_matches_python_control():
    # independent: python-control's own (matrix-exponential) initial response
    p = ArmParameters.thesis()
    t = np.linspace(0, 0.5, 2001)
    r = free_response(p, z0=0.15, timepts=t)
    x0 = np.concatenate([equilibrium(p, z0=0.15) - equilibrium(p), np.zeros(5)])
    ref = ct.initial_response(linear_system(p), t, x0)
    expected = ref.outputs + equilibrium(p)[:, None]
    np.testing.assert_allclose(r.outputs, expected, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.outputs[:, 0], equilibrium(p, z0=0.15), atol=1e-14)
    assert r.outputs.shape == (5, t.size) and r.states.shape == (10, t.size)


def test_modal_paths_agree_and_batch():
    p = ArmParameters.thesis()
    A, _ = linear_matrices(p)
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(3, 10))
    t_uniform = np.linspace(0, 0.2, 1001)           # factored exponentials
    t_irregular = np.sort(rng.uniform(0, 0.2, 50))  # direct exponentials
    batch = modal_free_response(np.stack([A] * 3), x0, t_uniform, outputs=10)
    for b in range(3):
        one = modal_free_response(A, x0[b], t_uniform, outputs=10)
        np.testing.assert_allclose(batch[b], one, atol=1e-12)
        irr = modal_free_response(A, x0[b], t_irregular, outputs=10)
        direct = np.array([scipy.linalg.expm(A * tk) @ x0[b] for tk in t_irregular]).T
        np.testing.assert_allclose(irr, direct, rtol=1e-8, atol=1e-10)


def test_defective_matrix_falls_back_to_expm():
    A = np.array([[-1.0, 1.0], [0.0, -1.0]])  # Jordan block: no eigenvector basis
    t = np.linspace(0, 3, 7)
    y = modal_free_response(A, np.array([1.0, 2.0]), t, outputs=2)
    np.testing.assert_allclose(y[0], np.exp(-t) * (1 + 2 * t), rtol=1e-12)
    np.testing.assert_allclose(y[1], 2 * np.exp(-t), rtol=1e-12)


@pytest.mark.parametrize("definition", ["matlab", "python-control"])
def test_other_definitions_use_the_same_data(definition, linear_table):
    tab = step_table(ArmParameters.thesis(), z0=0.15, definition=definition)
    resp = linear_table.responses[0.15]
    ms = step_metrics(resp.time, resp.outputs, definition=definition)
    for dof, m in zip(DOFS, ms, strict=True):
        assert tab.get(0.15, dof) == m
    if definition == "python-control":
        info = ct.step_info(resp.outputs[0], resp.time)
        assert tab.get(0.15, "z1").as_dict() == info


def test_nonlinear_scenario():
    p = ArmParameters.thesis()
    t = np.linspace(0, 0.4, 2001)
    tab = step_table(p, z0=0.15, model="nonlinear", timepts=t)
    r = tab.responses[0.15]
    np.testing.assert_allclose(r.states[:5, 0], nonlinear_equilibrium(p, z0=0.15), atol=1e-12)
    np.testing.assert_allclose(r.outputs[:, -1], nonlinear_equilibrium(p), atol=1e-7)
    # independent tight solve of the same ODE with scipy
    from armctl.nonlinear import accelerations

    prm = p.to_dict()

    def rhs(_t, x):
        return np.concatenate([x[5:], accelerations(x[:5], x[5:], prm)])

    sol = scipy.integrate.solve_ivp(rhs, (0, 0.4), r.states[:, 0], method="DOP853",
                                    t_eval=t[::100], rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(r.outputs[:, ::100], sol.y[:5], atol=1e-8)
    # hand, forearm and elbow behave like the linear model (within 3 %)
    lin = step_table(p, z0=0.15)
    for dof in ("z1", "z2", "z3"):
        assert tab.get(0.15, dof).settling_time == pytest.approx(
            lin.get(0.15, dof).settling_time, rel=0.03)
        assert tab.get(0.15, dof).overshoot == pytest.approx(
            lin.get(0.15, dof).overshoot, rel=0.03)


def test_json_document(linear_table):
    doc = json.loads(linear_table.to_json())
    assert doc["definition"] == "matlab-r2021a" and doc["model"] == "linear"
    assert len(doc["rows"]) == 15
    row = doc["rows"][0]
    assert row["z0"] == 0.05 and row["dof"] == "z1" and row["unit"] == "m"
    assert row["settling_time"] == linear_table.get(0.05, "z1").settling_time
    assert {"overshoot", "rise_time", "peak", "steady_state_value"} <= set(row)
    text = str(linear_table)
    assert "hand z1" in text and "15 cm" in text


def test_plot_returns_axes(linear_table):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = linear_table.plot()
    assert len(axes) == 5 and len(axes[0].lines) == 3
    np.testing.assert_array_equal(axes[4].lines[1].get_ydata(),
                                  linear_table.responses[0.15].outputs[4])
    one = linear_table.plot(dofs=["theta"], t_max=0.1, marks=True)
    assert len(one) == 1 and one[0].get_ylabel() == "elbow angle θ [rad]"
    assert one[0].lines[0].get_xdata().max() <= 0.1
    # marks: steady-state line, peak dot and settling line per z0
    m = linear_table.get(0.05, "theta")
    xs = [ln.get_xdata()[0] for ln in one[0].lines if len(ln.get_xdata()) == 1]
    assert m.peak_time in xs
    with pytest.raises(ValueError, match="dofs"):
        linear_table.plot(dofs=["elbow"])
    plt.close("all")


def test_bad_arguments():
    # (the full table of bad inputs is tests/bad_inputs/steps.py)
    p = ArmParameters.thesis()
    with pytest.raises(ValueError, match="model"):
        step_table(p, model="hybrid")
    with pytest.raises(TypeError, match="unexpected keyword"):
        free_response(p, method="RK45")
    with pytest.raises(TypeError, match="ArmParameters"):
        free_response({"k1": 1.0})


UNSTABLE = {"k4": 50000.0, "kt": 100.0}   # issue 10: largest pole +48 s⁻¹


def test_unstable_design_is_flagged_not_settled():
    # Issue 10 item 1: this design was reported as settled in 0.9996 s with
    # 0 % overshoot while theta reached 1.7e19 rad.
    p = ArmParameters.thesis().replace(**UNSTABLE)
    A, _ = linear_matrices(p)
    poles = np.linalg.eigvals(A)            # independent of the table's own check
    assert poles.real.max() == pytest.approx(48.05, abs=0.01)
    with pytest.warns(UnstableSystemWarning, match="UNSTABLE"):
        tab = step_table(p, z0=0.15)
    assert tab.status == "unstable" and not tab.settled
    assert tab.max_pole_real_part == pytest.approx(poles.real.max())
    for row in tab.rows:
        assert row.status == "unstable" and not row.settled
        assert row.metrics.settling_time == np.inf and row.metrics.overshoot == np.inf
    assert abs(tab.responses[0.15].outputs[4, -1]) > 1e18     # it really diverges
    doc = json.loads(tab.to_json())
    assert doc["status"] == "unstable" and doc["rows"][0]["settling_time"] is None
    assert "UNSTABLE" in str(tab) and "inf" in str(tab)
    assert "unstable" in tab._repr_html_()
    # another definition keeps the flag
    with pytest.warns(UnstableSystemWarning):
        assert tab.with_definition("matlab").status == "unstable"


def test_nonlinear_unstable_design_flagged():
    # the nonlinear arm falls to another rest position (theta ~ 1.25 rad), not
    # its unforced equilibrium; its Jacobian there has a right-half-plane pole
    p = ArmParameters.thesis().replace(**UNSTABLE)
    t = np.linspace(0, 1, 2001)
    with pytest.warns(UnstableSystemWarning, match="UNSTABLE: the nonlinear model"):
        tab = step_table(p, z0=0.15, model="nonlinear", timepts=t)
    theta_end = tab.responses[0.15].outputs[4, -1]
    assert abs(theta_end - nonlinear_equilibrium(p)[4]) > 1.0
    assert tab.get(0.15, "theta").status == "unstable"
    assert tab.get(0.15, "theta").settling_time == np.inf
    # the end-of-window check alone also catches it
    with pytest.warns(NotSettledWarning):
        m = step_metrics(t, tab.responses[0.15].outputs[4],
                         steady_state=nonlinear_equilibrium(p)[4])
    assert m.status == "not settled"


def test_too_short_horizon_not_settled():
    # Table 5.2 is stable (largest pole real part < 0), but theta settles in
    # 0.09 s: 50 ms of simulation is not enough, 1 s is
    p = ArmParameters.thesis()
    with pytest.warns(NotSettledWarning, match="NOT SETTLED by t = 0.05 s"):
        short = step_table(p, z0=0.15, t_final=0.05)
    assert short.max_pole_real_part < 0 and short.status == "not settled"
    assert not short.get(0.15, "theta").settled
    unsettled = {r.dof for r in short.unsettled()}
    assert "theta" in unsettled
    assert step_table(p, z0=0.15).settled


def test_html_and_metrics_html(linear_table):
    html = linear_table._repr_html_()
    assert html.startswith("<table>") and "ts [s]" in html and "hand z1" in html
    assert html.count("<tr>") == 1 + len(linear_table.rows)
    assert "<table>" in linear_table.get(0.15, "z1")._repr_html_()
    row = linear_table.rows[0]
    assert "hand z1 at z0 = 5 cm" in str(row) and "[s]" in str(row)
    assert row._repr_html_().count("<tr>") == 2


def test_with_definition_reuses_responses(linear_table):
    other = linear_table.with_definition("matlab")
    direct = step_table(ArmParameters.thesis(), z0=Z0, definition="matlab")
    assert other.rows == direct.rows and other.definition == "matlab"
    with pytest.raises(ValueError, match="definition"):
        linear_table.with_definition("octave")


@pytest.mark.slow
def test_table_5_3_analysis_script(tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "analyses" / "table_5_3.py"
    spec = importlib.util.spec_from_file_location("table_5_3", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    results = mod.main([str(tmp_path), "--json"])
    assert len(results) == 6
    doc = json.loads((tmp_path / "table_5_3.json").read_text())
    assert len(doc["armctl"]) == 6 and doc["thesis"]["z1"][1] == list(thesis.TABLE_5_3[0.15]["z1"])
    out = capsys.readouterr().out
    # 0.0342: Table 5.3 (armctl.thesis); 0.0338: REGRESSION VALUE, armctl's own
    # settling time of z1 (independently tested above against the thesis within 4.1 %)
    assert f"| z1 | 15 | {thesis.TABLE_5_3[0.15]['z1'][0]:.4f} | 0.0338 |" in out


# -- arm6: the six-DOF arm against its independent sympy derivation (tests/arm6_sympy.py) ------

@pytest.fixture(scope="module")
def arm6_reference():
    return arm6_numeric.reference()


def test_arm6_linear_step_table_against_an_independent_step_response(arm6_reference):
    # The linear free response of the sympy Taylor expansion by matrix exponentials
    # (x_{k+1} = e^{AΔt} x_k), measured by step_metrics: the same numbers as step_table's
    # modal solution to 1e-9 (both exact; rounding of the two solution methods).
    import scipy.linalg

    p, _, _, (M0, C0, K0, E0) = arm6_reference
    n = 6
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M0, K0), -np.linalg.solve(M0, C0)]])
    t = np.linspace(0.0, 1.0, 10001)
    step = scipy.linalg.expm(A * (t[1] - t[0]))
    qf = -np.linalg.solve(K0, E0(0.0))                     # eq. (3.52)
    tab = step_table(p, z0=(0.05, 0.15))
    assert tab.dofs == ("z1", "z2", "z3", "y1", "theta", "yf")
    assert tab.settled and tab.max_pole_real_part < 0
    for z0 in (0.05, 0.15):
        x = np.concatenate([-np.linalg.solve(K0, E0(z0)) - qf, np.zeros(n)])   # eq. (3.51)
        X = np.empty((t.size, 2 * n))
        for k in range(t.size):
            X[k] = x
            x = step @ x
        y = qf[:, None] + X[:, :n].T
        expected = step_metrics(t, y, steady_state=qf)
        for dof, m in zip(tab.dofs, expected, strict=True):
            got = tab.get(z0, dof)
            assert got.settling_time == pytest.approx(m.settling_time, rel=1e-9), dof
            assert got.overshoot == pytest.approx(m.overshoot, rel=1e-9), dof
            assert got.peak == pytest.approx(m.peak, rel=1e-9), dof
    assert tab.to_dict()["rows"][5]["unit"] == "m" and tab.rows[4].unit == "rad"
    assert "yf" in str(tab)


def test_arm6_nonlinear_step_table_against_a_tight_solve_ivp(arm6_reference):
    # Eq. (3.43) of arm6 from the sympy derivation, its equilibria by fsolve on the
    # sympy residual and a Radau solve at rtol 1e-10 over 0.3 s (yf, the slowest, settles
    # by 0.11 s): step_table(model="nonlinear") with tight tolerances gives the same
    # metrics to 1e-6 relative (solver error of the two integrations).
    import scipy.optimize

    p, M, rest, (M0, C0, K0, E0) = arm6_reference
    n = 6
    zero = np.zeros(n)

    def equilibrium(z0):
        guess = -np.linalg.solve(K0, E0(z0))
        return scipy.optimize.fsolve(lambda q: rest(q, zero, z0), guess, xtol=1e-13)

    qi, qf = equilibrium(0.15), equilibrium(0.0)
    np.testing.assert_allclose(qf, nonlinear_equilibrium(p), rtol=1e-9, atol=1e-12)

    def rhs(_, x):
        return np.concatenate([x[n:], np.linalg.solve(M(x[:n]), -rest(x[:n], x[n:], 0.0))])

    t = np.linspace(0.0, 0.3, 3001)
    sol = scipy.integrate.solve_ivp(rhs, (0.0, 0.3), np.concatenate([qi, zero]), "Radau",
                                    t_eval=t, rtol=1e-10, atol=1e-12)
    assert sol.success
    expected = step_metrics(t, sol.y[:n], steady_state=qf)
    tab = step_table(p, z0=0.15, model="nonlinear", timepts=t, solve_ivp_method="Radau",
                     rtol=1e-10, atol=1e-12)
    assert tab.settled
    for dof, m in zip(tab.dofs, expected, strict=True):
        got = tab.get(0.15, dof)
        assert got.settling_time == pytest.approx(m.settling_time, rel=1e-6), (dof, got, m)
        assert got.overshoot == pytest.approx(m.overshoot, rel=1e-6, abs=1e-9), (dof, got, m)
