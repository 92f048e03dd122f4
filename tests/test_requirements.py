"""Tests of armctl.requirements and armctl.testing: requirement objects, checks, yield."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.stats

import armctl
from armctl import (
    THESIS_DESIGN_REQUIREMENTS,
    THESIS_MC_REQUIREMENTS,
    ArmParameters,
    FinalError,
    Overshoot,
    PeakTorque,
    RequirementSet,
    SettlingTime,
    check,
    free_response,
    monte_carlo,
    pass_rate,
    step_metrics,
    step_table,
    track,
)
from armctl.model import DOFS
from armctl.requirements import clopper_pearson
from armctl.testing import assert_meets, assert_yield
from armctl.thesis import MONTE_CARLO, REQUIREMENTS, TABLE_5_3_Z0, TORQUE_LIMIT


@pytest.fixture(scope="module")
def mc():
    # a small linear Monte Carlo: 48 patients at ±6 %, seeded
    return monte_carlo(ArmParameters.thesis(), n=48, model="linear", seed=3)


def test_thesis_sets_come_from_the_thesis_module():
    st, os_, pk = THESIS_DESIGN_REQUIREMENTS
    assert st.max == REQUIREMENTS["settling_time"] and os_.max == REQUIREMENTS["overshoot"]
    assert st.dofs is os_.dofs is None and pk.max == TORQUE_LIMIT == 60.0   # every DOF
    assert st.coordinates(DOFS) == os_.coordinates(DOFS) == DOFS
    mst, mfe, mpk = THESIS_MC_REQUIREMENTS
    assert mst.max == MONTE_CARLO.settling_time == 0.25 and mst.scenario == "tracking"
    assert mfe.dof == "theta" and mfe.max == pytest.approx(math.radians(4e-3))
    assert mpk.max == 60.0


def test_check_on_a_design_against_step_metrics_of_a_simulated_response():
    # independent: simulate the Table 5.3 free response and measure it with step_metrics
    p = ArmParameters.thesis()
    c = check(p, [SettlingTime(0.1), Overshoot(15.0)])
    assert len(c.rows) == 2 * 3 * 5
    for z in TABLE_5_3_Z0:
        resp = free_response(p, z0=z)
        ms = step_metrics(resp.time, resp.outputs, definition="matlab-r2021a")
        for dof, m in zip(DOFS, ms, strict=True):
            ts_row = next(r for r in c.rows if r.requirement == "settling time"
                          and r.dof == dof and r.z0 == z)
            os_row = next(r for r in c.rows if r.requirement == "overshoot"
                          and r.dof == dof and r.z0 == z)
            assert ts_row.value == pytest.approx(m.settling_time, rel=1e-12)
            assert os_row.value == pytest.approx(m.overshoot, rel=1e-12)
            assert ts_row.margin == pytest.approx(0.1 - m.settling_time, rel=1e-12)
            assert os_row.margin == pytest.approx(15.0 - m.overshoot, rel=1e-12)
            assert ts_row.passed == (m.settling_time <= 0.1)
            assert os_row.passed == (m.overshoot <= 15.0)
    # Table 5.2 fails on y1's overshoot (142.9 % at 15 cm) and on nothing else
    assert {(r.requirement, r.dof) for r in c.failures} == {("overshoot", "y1")}
    assert not c.passed and not bool(c)


def test_check_on_step_table_and_definition():
    p = ArmParameters.thesis()
    tab = step_table(p, z0=0.15, definition="matlab")
    reqs = [Overshoot(15.0, definition="matlab-r2021a"), SettlingTime(0.1, definition="matlab")]
    c = check(tab, reqs)
    ref = step_table(p, z0=0.15, definition="matlab-r2021a")
    assert [r.value for r in c.rows[:5]] == [ref.get(0.15, d).overshoot for d in DOFS]
    assert [r.value for r in c.rows[5:]] == [tab.get(0.15, d).settling_time for d in DOFS]
    with pytest.raises(ValueError, match="no row for z0 = 0.25"):
        check(tab, [Overshoot(15.0, z0=0.25)])
    with pytest.raises(ValueError, match="PeakTorque"):
        check(tab, [PeakTorque()])


def test_check_on_a_tracking_result():
    p = ArmParameters.thesis()
    tr = track(p, z0=0.15, model="linear")
    reqs = [PeakTorque(60.0), FinalError("theta", 1e-3), FinalError("y1", 1e-9),
            SettlingTime(0.25, scenario="tracking", dofs=("z1", "theta"))]
    c = check(tr, reqs)
    rows = {(r.requirement, r.dof): r for r in c.rows}
    assert rows["peak torque", "T"].value == pytest.approx(np.max(np.abs(tr.torque)))
    assert rows["final error", "theta"].value == pytest.approx(abs(tr.errors[4, -1]))
    assert rows["final error", "y1"].value == pytest.approx(abs(tr.errors[3, -1]))
    for i, dof in ((0, "z1"), (4, "theta")):
        m = step_metrics(tr.timepts, tr.errors[i])
        assert rows["settling time (tracking error)", dof].value == \
            pytest.approx(m.settling_time)
    with pytest.raises(ValueError, match="step scenario needs a design"):
        check(tr, [Overshoot(15.0)])


def test_peak_torque_of_a_design_equals_the_tracking_torque():
    p = ArmParameters.thesis()
    c = check(p, [PeakTorque(60.0, z0=0.15)])
    tr = track(p, z0=0.15, model="linear")
    # same feedforward; the design check samples it at 0.5 ms, track at its grid
    assert c.rows[0].value == pytest.approx(tr.feedforward.peak, rel=1e-3)
    assert c.passed


def test_unstable_design_is_never_reported_as_settled():
    u = ArmParameters.thesis().replace(k4=50000.0, kt=100.0)
    c = check(u, [SettlingTime(0.1, z0=0.15)])
    assert not c.passed
    assert all(r.value == math.inf and r.note == "unstable" for r in c.rows)
    doc = json.loads(c.to_json())
    assert doc["rows"][0]["value"] is None and doc["rows"][0]["value_finite"] is False


def test_yield_counted_by_hand(mc):
    # THESIS_MC_REQUIREMENTS from the run's own arrays, counted here
    y = pass_rate(mc)
    ok = mc.status == "ok"
    good = ok & np.all(mc.settling_time[:, :5] <= 0.25, axis=1) \
        & (np.abs(mc.final_errors[:, 4]) <= math.radians(4e-3)) & (mc.peak_torque <= 60.0)
    assert y.n == 48 and y.n_pass == int(good.sum())
    assert y.rate == good.mean()
    np.testing.assert_array_equal(y.failing, np.nonzero(~good)[0])
    # per-requirement counts
    counts = y.counts
    for i, dof in enumerate(DOFS):
        assert counts[f"settling time (tracking error) {dof}"] == \
            int(np.sum(~(ok & (mc.settling_time[:, i] <= 0.25))))
    # a looser set the run meets: the counts go to zero and the yield to 1
    loose = RequirementSet([SettlingTime(1.0, scenario="tracking"), PeakTorque(60.0),
                            FinalError("theta", 1.0)], name="loose")
    y2 = pass_rate(mc, loose)
    assert y2.n_pass == 48 and y2.failing.size == 0 and y2.interval[1] == 1.0


def test_yield_of_step_requirements_against_step_table_per_patient(mc):
    # eq. (3.54) on each patient's own Table 5.3 scenario (batched) against
    # step_table of the patient (full simulation), for a few patients
    reqs = RequirementSet([SettlingTime(0.1, z0=0.15), Overshoot(3.5, dofs="theta", z0=0.15)])
    y = pass_rate(mc, reqs)
    by_hand = []
    for q in mc.patients:
        tab = step_table(q, z0=0.15)
        by_hand.append(all(tab.get(0.15, d).settling_time <= 0.1 for d in DOFS)
                       and tab.get(0.15, "theta").overshoot <= 3.5)
    by_hand = np.array(by_hand)
    # the batched grid (0.5 ms) and the step table (0.1 ms) agree to 0.2 %: only a
    # patient within that of a bound could differ, none does here
    assert 0 < y.n_pass < 48
    np.testing.assert_array_equal(y.failing, np.nonzero(~by_hand)[0])


def test_diverged_patients_fail_and_are_listed(mc):
    import dataclasses

    status = mc.status.copy()
    status[[2, 7]] = "diverged"
    broken = dataclasses.replace(mc, status=status)
    loose = RequirementSet([PeakTorque(60.0)])
    y = pass_rate(broken, loose)
    assert y.diverged.tolist() == [2, 7] and y.failing.tolist() == [2, 7]
    assert y.n_pass == 46
    row, n_fail = y.rows[0]
    assert n_fail == 2 and not row.passed and "diverged" in row.note


@pytest.mark.parametrize("k, n", [(0, 20), (7, 20), (20, 20), (990, 1000), (9012, 10000)])
def test_clopper_pearson_against_scipy_binomtest(k, n):
    lo, hi = clopper_pearson(k, n)
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)


def test_toml_round_trip_and_unknown_keys(tmp_path):
    s = RequirementSet([SettlingTime(0.05, dofs=("z1", "theta"), z0=(0.1, 0.2)),
                        Overshoot(5.0, definition="matlab"), PeakTorque(40.0),
                        FinalError("y1", 1e-5)], name="tight")
    path = s.save(tmp_path / "req.toml")
    assert RequirementSet.load(path) == s
    saved = THESIS_DESIGN_REQUIREMENTS.save(tmp_path / "t.toml")
    assert THESIS_DESIGN_REQUIREMENTS == RequirementSet.load(saved)
    bad = tmp_path / "bad.toml"
    bad.write_text('[[requirements]]\ntype = "Overshoot"\nmax = 5.0\nmaximum = 3\n')
    with pytest.raises(ValueError, match=r"bad\.toml.*maximum"):
        RequirementSet.load(bad)
    bad.write_text('limit = 3\n[[requirements]]\ntype = "Overshoot"\nmax = 5.0\n')
    with pytest.raises(ValueError, match=r"bad\.toml.*limit"):
        RequirementSet.load(bad)


def test_display_and_json():
    c = check(ArmParameters.thesis(), THESIS_DESIGN_REQUIREMENTS)
    text = str(c)
    assert "3 of 33 rows FAIL" in text and "N·m" in text and "margin" in text
    html = c._repr_html_()
    assert html.startswith("<table>") and html.count("<tr>") == 34
    doc = json.loads(c.to_json())
    assert doc["passed"] is False and len(doc["rows"]) == 33
    assert doc["requirements"]["requirements"][2] == {"type": "PeakTorque", "max": 60.0,
                                                      "model": "linear"}


def test_assert_meets_names_the_failing_dof_and_requirement():
    with pytest.raises(AssertionError) as info:
        assert_meets(ArmParameters.thesis(), THESIS_DESIGN_REQUIREMENTS)
    msg = str(info.value)
    lines = [ln for ln in msg.splitlines() if "FAIL" in ln]
    assert len(lines) == 3 and all(ln.split()[:2] == ["overshoot", "y1"] for ln in lines)
    assert "142.9" in msg and "-127.9" in msg and "z1" not in msg


def test_assert_meets_passes_on_an_optimised_design():
    res = armctl.optimize_parameters(requirements=THESIS_DESIGN_REQUIREMENTS)
    c = assert_meets(res.params, THESIS_DESIGN_REQUIREMENTS)
    assert c.passed and len(c.rows) == 33


def test_assert_yield(mc):
    loose = RequirementSet([PeakTorque(60.0)])
    y = assert_yield(mc, loose, at_least=0.9)
    assert y.n_pass == 48
    # 48 of 48 do not prove 99 %: the lower bound is 92.6 %
    with pytest.raises(AssertionError, match="yield below 99 %"):
        assert_yield(mc, loose, at_least=0.99)
    with pytest.raises(AssertionError, match="final error theta: 48 patients fail"):
        assert_yield(mc, [FinalError("theta", 1e-12)], at_least=0.5)


def test_monte_carlo_result_pass_rate_and_cli(mc, capsys, tmp_path):
    y = mc.pass_rate(THESIS_DESIGN_REQUIREMENTS)
    ref = pass_rate(mc, THESIS_DESIGN_REQUIREMENTS)
    assert y.n_pass == ref.n_pass and y.failing.tolist() == ref.failing.tolist()
    from armctl.cli import main

    # The thesis's claims hold for none of these patients (settling just over 0.25 s):
    # the yield is printed, and the status says a requirement is not met.
    assert main(["montecarlo", "--patients", "16", "--model", "linear", "--workers", "1",
                 "--quiet", "--requirements", "thesis-mc"]) == 3
    out = capsys.readouterr().out
    assert "yield 0.00 % (0 of 16 patients" in out
    assert "Clopper-Pearson interval" in out and "thesis-mc: the thesis's Monte Carlo claims" in out
    tight = RequirementSet([PeakTorque(60.0)], name="torque only")
    path = tight.save(tmp_path / "t.toml")
    assert main(["montecarlo", "--patients", "16", "--model", "linear", "--workers", "1",
                 "--quiet", "--json", "--requirements", str(path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["pass_rate"]["n"] == 16 and doc["pass_rate"]["rate"] == 1.0
    assert doc["pass_rate"]["interval"][0] == pytest.approx(clopper_pearson(16, 16)[0])


def test_montecarlo_cli_exit_status_follows_the_yield(capsys, tmp_path):
    from armctl.cli import EXIT_ERROR, EXIT_NOT_MET, main

    strict = RequirementSet([FinalError("theta", 1e-12)], name="θ to 1e-12 rad")
    path = strict.save(tmp_path / "strict.toml")
    argv = ["montecarlo", "--patients", "8", "--model", "linear", "--workers", "1", "--quiet",
            "--requirements", str(path)]
    assert main(argv) == EXIT_NOT_MET == 3              # no patient holds θ to 1e-12 rad
    err = capsys.readouterr().err
    assert "yield 0 % < --min-yield 100 %" in err
    assert main(argv + ["--min-yield", "0"]) == 0
    capsys.readouterr()
    assert main(argv + ["--min-yield", "1.5"]) == EXIT_ERROR
    assert "--min-yield must be in [0, 1], got 1.5" in capsys.readouterr().err


def test_pass_rate_honours_the_nonlinear_model_of_step_requirements():
    """Issue case: ``Overshoot(15, dofs="y1", z0=0.15, model=m)`` gave 228.7 % for both
    models on a 30-patient run. Each patient's value must be its own step of the model
    asked for; the reference is a tight LSODA solve of that patient's nonlinear step
    (``step_table``, rtol 1e-10): the batched ETDRK4 integration agrees to ~6e-5
    percentage points (overshoot) and ~2.5e-5 s (settling time) on four arms."""
    p = ArmParameters.thesis()
    run = monte_carlo(p, n=30, seed=0, histories=False)
    worst = {}
    for m in ("linear", "nonlinear"):
        rate = run.pass_rate([Overshoot(15.0, dofs="y1", z0=0.15, model=m)])
        worst[m] = rate.rows[0][0].value
    assert worst["linear"] > 100.0 and worst["nonlinear"] < 15.0   # not the same number
    # patient 0 alone (patients are seeded one by one: the same arm in a 1-patient run)
    one = monte_carlo(p, n=1, seed=0, histories=False)
    rate = one.pass_rate([Overshoot(15.0, dofs="y1", z0=0.15, model="nonlinear"),
                          SettlingTime(0.1, dofs="theta", z0=0.15, model="nonlinear")])
    ref = step_table(one.patients[0], z0=[0.15], model="nonlinear", solve_ivp_method="LSODA",
                     rtol=1e-10, atol=1e-12)
    assert rate.rows[0][0].value == pytest.approx(ref.get(0.15, "y1").overshoot, abs=1e-4)
    assert rate.rows[1][0].value == pytest.approx(ref.get(0.15, "theta").settling_time,
                                                  abs=5e-5)


def test_a_loose_settling_bound_does_not_exhaust_memory_and_agrees_with_check():
    """Issue case: ``SettlingTime(100.0, dofs="z1", z0=0.15)`` on 200 patients asked for
    8.95 GiB (a 300 s window for every patient). Every patient settles within 0.3 s, so
    the long window is never needed; the nominal patient's value equals check's."""
    import tracemalloc

    p = ArmParameters.thesis()
    run = monte_carlo(p, n=200, seed=0, histories=False)
    req = SettlingTime(100.0, dofs="z1", z0=0.15)
    tracemalloc.start()
    try:
        rate = run.pass_rate([req])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 200 * 2**20, f"peak {peak / 2**20:.0f} MiB"
    assert rate.n_pass == 200
    one = pass_rate(armctl.sample_patients(p, n=1, dispersion=0.0), [req])
    assert one.rows[0][0].value == pytest.approx(check(p, [req]).rows[0].value, abs=2e-3)


def test_every_name_save_writes_load_reads_and_a_bom_is_accepted(tmp_path):
    """Issue case: ``name="a\\x7fb"`` was saved and then rejected by load. Names are
    checked once (RequirementSet refuses control characters and lone surrogates); every
    accepted name round-trips, quotes, backslashes and non-ASCII included. A UTF-8
    byte-order mark (Windows editors) is not a TOML error."""
    for name in ("tight", 'q"uote\\back', "≤ 5 % — Überschwingen", "tab-free ✓"):
        s = RequirementSet([Overshoot(15.0)], name=name)
        assert RequirementSet.load(s.save(tmp_path / "r.toml")) == s
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + THESIS_DESIGN_REQUIREMENTS.to_toml().encode("utf-8"))
    assert RequirementSet.load(path) == THESIS_DESIGN_REQUIREMENTS
    p = ArmParameters.thesis()
    p.save(tmp_path / "p.toml")
    (tmp_path / "pb.toml").write_bytes(b"\xef\xbb\xbf" + (tmp_path / "p.toml").read_bytes())
    assert ArmParameters.load(tmp_path / "pb.toml") == p


def test_arm6_design_check_covers_its_six_coordinates_and_names_a_missing_one():
    # the thesis's design set on arm6: the step requirements on every one of its
    # coordinates (yf included), the values those of arm6's own step table
    p6 = armctl.arm_model("arm6").defaults()
    reqs = RequirementSet([SettlingTime(0.1, z0=0.15), Overshoot(15.0, z0=0.15)])
    c = check(p6, reqs)
    assert [r.dof for r in c.rows[:6]] == list(p6.model.dofs)
    tab = step_table(p6, z0=0.15)
    for r in c.rows:
        m = tab.get(0.15, r.dof)
        expected = m.settling_time if r.requirement == "settling time" else m.overshoot
        assert r.value == pytest.approx(expected, rel=1e-12), (r.requirement, r.dof)
    assert {r.dof for r in c.failures} == {"y1", "yf"}       # the linear model's overshoots
    with pytest.raises(ValueError, match=r"no coordinate\(s\) \['yf'\].*'theta'\)"):
        check(ArmParameters.thesis(), [Overshoot(15.0, dofs="yf", z0=0.15)])
    with pytest.raises(ValueError, match=r"unknown DOF\(s\) \['yg'\]"):
        Overshoot(15.0, dofs="yg")


def test_step_yield_does_not_depend_on_the_engine_chunks(mc):
    # the patients' step scenarios cut into chunks of 7 (and run on a thread pool)
    # give the numbers of one block
    from concurrent.futures import ThreadPoolExecutor

    reqs = RequirementSet([SettlingTime(0.1, z0=0.15), Overshoot(3.5, dofs="theta", z0=0.15)])
    one = pass_rate(mc, reqs)
    with ThreadPoolExecutor(2) as pool:
        chunked = pass_rate(mc, reqs, engine=armctl.Engine(chunk_size=7, executor=pool,
                                                           quiet=True))
    assert [r.value for r, _ in chunked.rows] == [r.value for r, _ in one.rows]
    np.testing.assert_array_equal(chunked.failing, one.failing)
