"""Tests of armctl.frequency: transmissibility, relative degree, modal table."""

import json
import math

import control
import numpy as np
import pytest

from armctl import ArmParameters, equilibrium
from armctl.frequency import fold_rate_input, modal_table, transmissibility
from armctl.linear import linear_matrices
from armctl.model import DOFS, damping_matrix, mass_matrix, stiffness_matrix


@pytest.fixture(scope="module")
def p():
    return ArmParameters.thesis()


@pytest.fixture(scope="module")
def tr(p):
    return transmissibility(p)


def _second_order_gain(p, s, column):
    """(M s² + C s + K)⁻¹ f(s), written from the eq. (3.50) matrices directly."""
    M, C, K = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    return np.linalg.solve(M * s**2 + C * s + K, column)


def test_dc_gain_equals_static_sensitivity_eq_3_51(p, tr):
    # ∂q/∂z0 from eq. (3.51): the equilibrium is affine in z0, so a finite
    # difference of equilibrium() is exact up to rounding.
    dq = (equilibrium(p, z0=0.01) - equilibrium(p)) / 0.01
    dc = tr.dc_gain("z0")
    np.testing.assert_allclose([dc[d] for d in DOFS], dq, rtol=1e-9, atol=1e-14)
    dq_T = equilibrium(p, torque=1.0) - equilibrium(p)
    dc_T = tr.dc_gain("T")
    np.testing.assert_allclose([dc_T[d] for d in DOFS], dq_T, rtol=1e-9, atol=1e-16)


@pytest.mark.parametrize("f_hz", [0.5, 7.0, 15.0, 66.9, 300.0, 5000.0])
def test_rate_input_folded_in(p, tr, f_hz):
    # Independent: G(s) = (M s² + C s + K)⁻¹ e1 (k1 + c1 s) at s = j 2π f.
    s = 2j * np.pi * f_hz
    e1 = np.zeros(5, dtype=complex)
    e1[0] = p.k1 + p.c1 * s
    expected = _second_order_gain(p, s, e1)
    got = np.array([complex(tr.base[d](s)) for d in DOFS])
    np.testing.assert_allclose(got, expected, rtol=1e-8)
    # frequency_response() agrees with the python-control evaluation
    fr = tr.frequency_response([f_hz])
    np.testing.assert_allclose([fr[d][0] for d in DOFS], got, rtol=1e-10)
    # and ż0 really matters: dropping the c1·s term changes the hand's gain
    e1_no_rate = np.zeros(5, dtype=complex)
    e1_no_rate[0] = p.k1
    if f_hz > 50:
        assert abs(_second_order_gain(p, s, e1_no_rate)[0] - got[0]) > 0.05 * abs(got[0])


def test_torque_to_theta(p, tr):
    s = 2j * np.pi * 12.0
    e5 = np.zeros(5)
    e5[4] = 1.0
    expected = _second_order_gain(p, s, e5)[4]
    assert complex(tr.torque_to_theta(s)) == pytest.approx(expected, rel=1e-9)


def _minv_col3(p):
    """Column z3 of M⁻¹ in closed form (Schur complement J, see nonlinear.accelerations)."""
    s, c = math.sin(p.theta_nom), math.cos(p.theta_nom)
    return {"z3": 1 / p.m3 + (p.Lg * s) ** 2 / p.J,
            "y1": -p.Lg**2 * s * c / p.J,
            "theta": p.Lg * s / p.J}


def test_relative_degree_and_high_frequency_asymptote(p, tr):
    # Path argument: ż0 reaches the hand's acceleration through c1 (degree 1),
    # the forearm through c2 (2), the elbow block through c3 and the coupled
    # mass matrix (3). Leading coefficients of G(s) ≈ g / s^r:
    m3inv = _minv_col3(p)
    expected_g = {
        "z1": p.c1 / p.m1,
        "z2": p.c1 * p.c2 / (p.m1 * p.m2),
        **{d: p.c1 * p.c2 * p.c3 * m3inv[d] / (p.m1 * p.m2) for d in ("z3", "y1", "theta")},
    }
    assert tr.relative_degree("z0") == {"z1": 1, "z2": 2, "z3": 3, "y1": 3, "theta": 3}
    hf = tr.high_frequency_gain("z0")
    for d in DOFS:
        assert hf[d] == pytest.approx(expected_g[d], rel=1e-6), d
    # and the frequency response really rolls off like that far above the modes
    wmax = np.max(np.abs(np.linalg.eigvals(linear_matrices(p)[0])))
    for d, r in tr.relative_degree("z0").items():
        s = 1j * 1e3 * wmax
        ratio = complex(tr.base[d](s)) * s**r / expected_g[d]
        assert abs(ratio - 1) < 0.02, (d, ratio)
    # torque: θ (and z3, y1) through M⁻¹ (2), z2 (3), z1 (4)
    assert tr.relative_degree("T") == {"z1": 4, "z2": 3, "z3": 2, "y1": 2, "theta": 2}
    assert tr.high_frequency_gain("T")["theta"] == pytest.approx(
        1 / p.J, rel=1e-9)  # (M⁻¹)_55 = 1/J exactly (Schur complement)


def test_fold_rate_input_analytic_and_errors():
    # y = (4 u + du) / (s² + s + 4) with du = s u → (4 + s) / (s² + s + 4)
    sys = control.ss([[0, 1], [-4, -1]], [[0, 0], [4, 1]], [[1, 0]], [[0, 0]],
                     inputs=["u", "du"], outputs=["y"])
    g = fold_rate_input(sys, "u", "du")
    for s in (0.3j, 2j, 1 + 5j):
        assert complex(g(s)) == pytest.approx((4 + s) / (s**2 + s + 4), rel=1e-12)
    with pytest.raises(ValueError, match="rate='dv'"):
        fold_rate_input(sys, "u", "dv")
    bad = control.ss(sys.A, sys.B, sys.C, [[0, 1]], inputs=["u", "du"], outputs=["y"])
    with pytest.raises(ValueError, match="feedthrough"):
        fold_rate_input(bad, "u", "du")
    with pytest.raises(TypeError):
        fold_rate_input(control.tf([1], [1, 1]), "u", "du")


def test_bad_parameters_rejected():
    with pytest.raises(TypeError, match="ArmParameters"):
        transmissibility({"k1": 1.0})
    with pytest.raises(TypeError, match="ArmParameters"):
        modal_table(None)
    with pytest.raises(ValueError, match="source"):
        transmissibility(ArmParameters.thesis()).dc_gain("x")


def test_modal_table_matches_eigenvalues(p):
    modes = modal_table(p)
    lam = np.linalg.eigvals(linear_matrices(p)[0])
    lam = lam[lam.imag >= -1e-9]
    np.testing.assert_allclose(sorted(abs(lam) / (2 * np.pi)),
                               [m.natural_frequency for m in modes], rtol=1e-8)
    for m in modes:
        assert m.damping_ratio == pytest.approx(-m.pole.real / abs(m.pole), rel=1e-9)
        assert m.damped_frequency == pytest.approx(abs(m.pole.imag) / (2 * np.pi), rel=1e-9)
        assert sum(m.participation.values()) == pytest.approx(1.0, rel=1e-12)
        assert m.participation[m.dominant_dof] == max(m.participation.values())
        assert m.shape[m.dominant_dof] == pytest.approx(1.0)
    # complex pairs listed once, real poles once each: 10 states in total
    assert sum(2 if m.oscillatory else 1 for m in modes) == 10
    json.dumps(modes.to_dict())
    assert "f_n [Hz]" in str(modes)


def test_modal_table_decoupled_hand():
    # With the hand-forearm link nearly cut the hand is a single mass-spring-
    # damper: ω = sqrt(k1/m1), ζ = c1 / (2 sqrt(k1 m1)), dominated by z1.
    p = ArmParameters.thesis().replace(k2=1e-6, c2=1e-9, c1=20.0)
    hand = [m for m in modal_table(p) if m.dominant_dof == "z1"]
    assert len(hand) == 1
    m = hand[0]
    assert m.natural_frequency == pytest.approx(math.sqrt(p.k1 / p.m1) / (2 * math.pi), rel=1e-6)
    assert m.damping_ratio == pytest.approx(p.c1 / (2 * math.sqrt(p.k1 * p.m1)), rel=1e-6)
    assert m.participation["z1"] > 1 - 1e-6


def test_summary_and_plots(p, tr):
    d = tr.to_dict()
    json.dumps(d)
    assert d["from_z0"]["theta"]["unit"] == "rad/m"
    assert d["from_T"]["theta"]["unit"] == "rad/(N·m)"
    # the elbow-angle transmissibility has a resonance inside the band
    pk = d["from_z0"]["theta"]
    assert pk["peak_gain"] > pk["dc_gain"] and pk["resonant"]
    # the hand's transmissibility only falls with frequency: no resonance
    assert not d["from_z0"]["z1"]["resonant"]
    assert d["from_z0"]["z1"]["peak_gain"] <= d["from_z0"]["z1"]["dc_gain"] * (1 + 1e-9)
    f = pk["peak_frequency_hz"]
    around = np.abs(tr.frequency_response([f * 0.99, f, f * 1.01])["theta"])
    assert around[1] >= around[0] and around[1] >= around[2]
    text = str(tr)
    assert "T → theta" in text
    # the printed summary says so instead of showing the gain at 0.1 Hz as a "peak"
    assert [ln.split()[0] for ln in text.splitlines() if "no resonance" in ln] == \
        [d for d in DOFS if not d_res(tr, d)]
    cplt = tr.plot("z0", dofs=["z1", "theta"])
    assert len(cplt.lines) > 0
    # θ's DC gain is positive: its phase starts on the principal branch at 0°, not −360°
    phase = cplt.lines[1, 0][1].get_ydata()
    assert d["from_z0"]["theta"]["dc_gain"] > 0 and abs(phase[0]) < 1.0
    assert "θ" in cplt.figure.texts[0].get_text() or "θ" in cplt.figure._suptitle.get_text()
    with pytest.raises(ValueError, match="dof"):
        tr.plot("z0", dofs=["q"])
    ax = modal_table(p).plot()
    assert len(ax.patches) == 5 * len(modal_table(p))


def test_analysis_script_writes_bode_plots(tmp_path):
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "analyses" / "bode_transmissibility.py"
    main = runpy.run_path(str(script), run_name="analysis")["main"]
    tr, modes = main([str(tmp_path)])
    assert sorted(f.name for f in tmp_path.glob("*.png")) == [
        "bode_torque_theta.png", "bode_transmissibility_z0.png", "modal_participation.png"]
    assert len(modes) == len(modal_table(tr.params))


def test_plot_rejects_unknown_keywords_by_name(tr):
    # Issue 10: plot(foo=1) raised matplotlib's "Line2D.set() got an unexpected keyword".
    with pytest.raises(TypeError, match=r"unexpected keyword argument\(s\) \['foo'\]"):
        tr.plot(foo=1)
    import matplotlib.pyplot as plt
    cplt = tr.plot("T", dofs=["theta"], color="k", omega_num=50)   # a line property passes
    plt.close(cplt.figure)


def test_html_tables_have_the_rows_of_str(p, tr):
    html = tr._repr_html_()
    assert html.count("<tr>") == 1 + 5 and "rel. degree" in html
    dc = tr.dc_gain("z0")["z1"]
    assert f"{dc:.4g}" in html
    modes = modal_table(p)
    mh = modes._repr_html_()
    assert mh.count("<tr>") == 1 + len(modes)
    assert f"{modes[0].natural_frequency:.4g}" in mh and "f_n [Hz]" in mh


def test_to_dict_is_strict_json(tr, p):
    json.loads(json.dumps(tr.to_dict(), allow_nan=False))
    json.loads(json.dumps(modal_table(p).to_dict(), allow_nan=False))


def d_res(tr, dof):
    return tr.to_dict()["from_z0"][dof]["resonant"]


def test_arm6_transmissibility_and_modes_against_the_sympy_expansion():
    # arm6's Taylor expansion of tests/arm6_sympy.py (no armctl equations): the DC gains
    # are the static sensitivities −K⁻¹ ∂E0/∂z0 (eq. 3.51), the gain at 10 Hz is
    # (M s² + C s + K)⁻¹ (−∂E0/∂z0 − s ∂E/∂ż0) with ż0 = s·z0, the modes the poles of A
    from tests import arm6_numeric

    p6, _, _, (M0, C0, K0, E0) = arm6_numeric.reference()
    tr6 = transmissibility(p6)
    dE = E0(1.0) - E0(0.0)                   # E0 is affine in z0 (the hand spring k1)
    dc = -np.linalg.solve(K0, dE)
    got = tr6.dc_gain()
    assert list(got) == list(p6.model.dofs)
    np.testing.assert_allclose([got[d] for d in p6.model.dofs], dc, rtol=1e-9)
    s = 2j * np.pi * 10.0
    f = np.zeros(6, dtype=complex)
    f[0] = p6.k1 + p6.c1 * s                 # the base excitation acts on the hand row
    np.testing.assert_allclose(f.real[0], -dE[0], rtol=1e-12)
    expected = np.linalg.solve(M0 * s**2 + C0 * s + K0, f)
    resp = tr6.frequency_response([10.0])
    np.testing.assert_allclose([resp[d][0] for d in p6.model.dofs], expected, rtol=1e-9)
    assert tr6.units("yf") == "m/m" and tr6.units("theta", "T") == "rad/(N·m)"
    A = np.block([[np.zeros((6, 6)), np.eye(6)],
                  [-np.linalg.solve(M0, K0), -np.linalg.solve(M0, C0)]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag >= -1e-9]
    modes = modal_table(p6)
    np.testing.assert_allclose(sorted(abs(lam) / (2 * np.pi)),
                               [m.natural_frequency for m in modes], rtol=1e-8)
    assert set(modes[0].participation) == set(p6.model.dofs)


def test_arm6_transmissibility_plot_names_every_coordinate():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import armctl

    p6 = armctl.arm_model("arm6").defaults()
    tr = armctl.transmissibility(p6)
    tr.plot()
    fig = plt.gcf()
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    labels = [t.get_text() for leg in legends for t in leg.get_texts()]
    assert any("θ" in t for t in labels) and any("yf" in t for t in labels)
    plt.close("all")
