"""compare_controllers: the table, its units, JSON, plot; the CLI."""

from __future__ import annotations

import json

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import control as ct  # noqa: E402

from armctl import (  # noqa: E402
    ArmParameters,
    monte_carlo,
    nonlinear_equilibrium,
    nonlinear_system,
)
from armctl.cli import main  # noqa: E402
from armctl.comparison import OPEN_LOOP, compare_controllers  # noqa: E402
from armctl.frequency import fold_rate_input, transmissibility  # noqa: E402


@pytest.fixture(scope="module")
def p():
    return ArmParameters.thesis()


@pytest.fixture(scope="module")
def cmp(p):
    return compare_controllers(p, ["lqi", "pid"], n=12, seed=2, history_sample=3)


def test_rows_and_monte_carlo_match_the_open_loop_run(p, cmp):
    assert [r.name for r in cmp.rows] == [OPEN_LOOP, "LQI", "PID"]
    # The open-loop row is armctl.monte_carlo's own run (same patients, same seed).
    mc = monte_carlo(p, n=12, seed=2, histories=False)
    ol = cmp[OPEN_LOOP]
    e = mc.final_errors[:, 4]
    assert ol.final_errors["theta"]["p99"] == pytest.approx(np.percentile(np.abs(e), 99))
    assert ol.final_errors["theta"]["mean"] == pytest.approx(np.mean(e))
    assert ol.stable == 12 and cmp["LQI"].stable == 12
    # LQI removes the elbow-angle error; the passive z errors stay (one torque).
    assert cmp["LQI"].final_errors["theta"]["max"] * 10 < ol.final_errors["theta"]["max"]
    assert cmp["LQI"].final_errors["z3"]["max"] == pytest.approx(
        ol.final_errors["z3"]["max"], rel=1e-3)
    assert cmp["LQI"].peak_torque <= 60.0 and cmp["LQI"].at_limit == 0.0


def test_open_loop_transmissibility_peak(p, cmp):
    """Against python-control's own linearization at the nonlinear equilibrium, the
    rate input folded by armctl.frequency.fold_rate_input, gain by control.frequency_response.
    (The thesis's eq. 3.50 about q = 0 gives a peak ~300x larger: at the true equilibrium
    θ + θ̃ ≈ 0, so the k4·L·sin(θ+θ̃) coupling of z3 into θ almost vanishes.)"""
    xe = np.concatenate([nonlinear_equilibrium(p), np.zeros(5)])
    lin = ct.linearize(nonlinear_system(p), xe, np.zeros(3))
    sys = ct.ss(lin.A, lin.B, np.eye(10)[[4]], np.zeros((1, 3)), inputs=["T", "z0", "dz0"])
    folded = fold_rate_input(sys, "z0", "dz0")
    f = np.geomspace(0.1, 1000.0, 4000)
    g = np.abs(np.squeeze(ct.frequency_response(folded[0, 0], 2 * np.pi * f).complex))
    ol = cmp[OPEN_LOOP]
    assert ol.transmissibility_peak == pytest.approx(g.max(), rel=1e-3)
    assert ol.transmissibility_peak_hz == pytest.approx(f[np.argmax(g)], rel=1e-2)
    assert transmissibility(p).peaks("z0")["theta"]["gain"] > 100 * ol.transmissibility_peak
    # Feedback on theta lowers the elbow's response to the hand excitation further.
    assert cmp["LQI"].transmissibility_peak < ol.transmissibility_peak


def test_str_html_json_plot(cmp, tmp_path):
    text = str(cmp)
    assert "ts theta [s]" in text and "peak |T| [N·m]" in text and "deg" in text
    assert text.index("Sampled-data laws") < text.index("Ideal")
    html = cmp._repr_html_()
    assert html.count("<table>") == 4                     # the sampled laws, three ideal
    data = json.loads(cmp.to_json())
    assert data["rows"][1]["name"] == "LQI" and data["settings"]["n"] == 12
    assert data["rows"][0]["gain_margin"] is None          # NaN (no loop) -> null
    assert data["rows"][0]["gain_margin_infinite"] is False
    assert data["rows"][1]["gain_margin_infinite"] is True   # LQI: no phase crossover
    path = cmp.save(tmp_path / "cmp.json")
    assert json.loads(path.read_text())["rows"][2]["name"] == "PID"
    fig = cmp.plot()
    assert len(fig.axes) == 6


def test_cli_controllers_json(capsys):
    code = main(["controllers", "--patients", "3", "--controllers", "lqi", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(out)
    assert [r["name"] for r in data["rows"]] == [OPEN_LOOP, "LQI"]


def test_report_section(p, tmp_path):
    from armctl import build_report
    rep = build_report(p, tmp_path / "rep", patients=3, seed=0, sections=["controllers"])
    data = json.loads((tmp_path / "rep" / "results.json").read_text())
    rows = data["controllers"]["rows"]
    assert list(rows)[:2] == ["open_loop", "lqr"] and rows["lqi"]["stable"] == 3
    assert "table-controllers-final" in (tmp_path / "rep" / "report.html").read_text()
    del rep


def test_a_shared_open_loop_run_gives_the_same_comparison():
    # compare_controllers(open_loop=) reuses a Monte Carlo of the same patients (the report
    # shares its Monte Carlo section's): the same rows as simulating them again.
    p = ArmParameters.thesis()
    mc = monte_carlo(p, n=6, seed=2)
    a = compare_controllers(p, ["lqi"], n=6, seed=2, history_sample=3)
    b = compare_controllers(p, ["lqi"], n=6, seed=2, history_sample=3, open_loop=mc)
    assert a.to_json() == b.to_json()
    np.testing.assert_array_equal(a.rows[0].errors_sample, b.rows[0].errors_sample)
    with pytest.raises(ValueError, match="seed 2 \\(expected 3\\)"):
        compare_controllers(p, ["lqi"], n=6, seed=3, open_loop=mc)


def test_sampled_rows_run_on_the_monte_carlo_patients(p, cmp):
    # The sampled-data laws of armctl.sampled on the same patients: the open loop (null law,
    # no torque) ends each patient at its own static equilibrium, which is what the ideal
    # open loop's final θ error measures too (its references end at the nominal arm's) —
    # so the two independent simulations agree on the patients' θ mismatch.
    s = cmp.sampled
    assert [r["controller"] for r in s.rows] == ["open loop", "LQG", "PID", "SMC"]
    assert s.patients == 12
    ideal = cmp[OPEN_LOOP].final_errors["theta"]["p99"]
    assert s.rows[0]["p99_final_theta_error_rad"] == pytest.approx(ideal, rel=0.05)
    assert s.rows[0]["gain_margin_db"] is None            # no loop: no margin
    assert json.loads(cmp.to_json())["sampled"]["rows"][1]["controller"] == "LQG"
    assert compare_controllers(p, ["lqi"], n=2, sample_time=None).sampled is None
    with pytest.raises(ValueError, match="sample_time"):
        compare_controllers(p, ["lqi"], n=2, sample_time=-1.0)
