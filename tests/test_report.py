"""Tests of armctl.report and ``armctl report``: files, HTML, images, tables, numbers."""

import base64
import hashlib
import io
import json
import math
from decimal import Decimal
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from armctl import ArmParameters, equilibrium, nonlinear_equilibrium, thesis
from armctl.cli import EXIT_OK, EXIT_UNSTABLE, main
from armctl.frequency import modal_table, transmissibility
from armctl.model import DOFS, damping_matrix, mass_matrix, stiffness_matrix
from armctl.report import REGISTRY, SECTIONS, Headline, Section, build_report
from armctl.report import sections as report_sections

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
N_PATIENTS = 12


class _Page(HTMLParser):
    """Collects tables (rows of cells), images and numeric cells of the page."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.cells, self.sections = {}, [], [], []
        self._table = self._row = self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.sections.append(a.get("id"))
        elif tag == "table":
            self._table = a["id"]
            self.tables[self._table] = []
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag == "td" and self._row is not None:
            self._cell = {"attrs": a, "text": ""}
        elif tag == "img":
            self.images.append(a)

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self._row.append(self._cell)
            if "data-key" in self._cell["attrs"]:
                self.cells.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            if self._row:  # header rows hold <th> only
                self.tables[self._table].append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None


@pytest.fixture(scope="module")
def p():
    return ArmParameters.thesis()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "report"
    messages = []
    rep = build_report(out=out, patients=N_PATIENTS, seed=3, progress=messages.append)
    html = (out / "report.html").read_text(encoding="utf-8")
    page = _Page()
    page.feed(html)
    page.close()
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    return {"rep": rep, "out": out, "html": html, "page": page, "results": results,
            "messages": messages}


def _lookup(results, key):
    node = results
    for part in key.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_files_and_sections(built):
    out, rep = built["out"], built["rep"]
    assert (out / "report.html").is_file() and (out / "results.json").is_file()
    assert rep.unavailable() == []
    # Table 5.2 is a stable design: nothing is flagged (no false alarm)
    assert rep.flags() == [] and rep.status == "ok" and 'class="banner"' not in built["html"]
    assert built["page"].sections == list(SECTIONS)
    # no temporary or backup directories are left next to the report
    assert sorted(x.name for x in out.parent.iterdir()) == ["report"]
    assert any("Monte Carlo" in m for m in built["messages"])
    assert str(out) in str(rep) and "figures" in str(rep)


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_every_image_is_embedded_png_equal_to_its_file(built):
    images = built["page"].images
    files = sorted((built["out"] / "figures").glob("*.png"))
    assert len(images) == len(files) >= 8
    for img in images:
        src = img["src"]
        assert src.startswith("data:image/png;base64,"), src[:40]
        data = base64.b64decode(src.split(",", 1)[1], validate=True)
        assert data.startswith(PNG_SIGNATURE)
        pixels = plt.imread(io.BytesIO(data), format="png")  # decodes
        assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.shape[1] > 100
        assert (built["out"] / "figures" / f"{img['data-figure']}.png").read_bytes() == data
        # the caption (also the alt text) is a sentence, not the file stem
        assert img["alt"] != img["data-figure"] and img["alt"].endswith(".")
    # the page references nothing outside itself (opens offline)
    assert "http://" not in built["html"] and "https://" not in built["html"]
    assert "<script" not in built["html"] and "<link" not in built["html"]


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_tables_have_the_expected_rows(built, p):
    t = built["page"].tables
    expected = {
        # one row per headline of the registry, two stability rows, the build time
        "table-summary": sum(len(sec.headlines) for sec in REGISTRY) + 3,
        "table-parameters": len(p.to_dict()),            # 15 design + 5 constants
        "table-modal": len(modal_table(p)),
        "table-step-linear": 15, "table-step-nonlinear": 15,   # 3 z0 × 5 DOFs
        "table-frequency-z0": 5, "table-frequency-T": 5,
        "table-feedforward": 3,
        "table-tracking": 15,                             # 3 configurations × 5 DOFs
        "table-comparison": 5,
        "table-comparison-equilibria": 6,                 # 3 models × initial, final
        "table-montecarlo-final": 6,                      # 5 DOFs + torque error
        "table-montecarlo-settling": 6,
    }
    for tid, n in expected.items():
        assert len(t[tid]) == n, tid
    assert len(t["table-montecarlo-run"]) >= 6
    assert len(t["table-provenance"]) >= 10
    first_cols = [row[0]["text"] for row in t["table-parameters"]]
    assert first_cols[:3] == ["m1", "m2", "m3"]


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_numbers_in_html_equal_results_json(built):
    cells = built["page"].cells
    assert len(cells) > 300
    for c in cells:
        value = _lookup(built["results"], c["attrs"]["data-key"])
        if value is None:
            assert "data-value" not in c["attrs"] and c["text"] == "–"
            continue
        if isinstance(value, bool):
            assert c["text"] == ("yes" if value else "no")
            continue
        assert float(c["attrs"]["data-value"]) == value, c["attrs"]["data-key"]
        # the text is the value (in the unit of the column: data-scale, e.g. rad to deg)
        # correctly rounded to its last shown digit
        value *= float(c["attrs"].get("data-scale", 1.0))
        shown = Decimal(c["text"])
        half_ulp = 0.5 * 10.0 ** shown.as_tuple().exponent
        assert abs(float(shown) - value) <= half_ulp * (1 + 1e-9) + 1e-300, (
            c["attrs"]["data-key"], c["text"], value)


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_results_equal_the_api(built, p):
    R = built["results"]
    # parameters
    for name, v in p.to_dict().items():
        assert R["parameters"]["values"][name]["value"] == v
    # modal table
    assert R["modal"]["modes"] == modal_table(p).to_dict()
    # transmissibility DC gains: eq. (3.51) sensitivities
    dc = transmissibility(p).dc_gain("z0")
    for d in DOFS:
        assert R["frequency"]["from_z0"][d]["dc_gain"] == pytest.approx(dc[d], rel=1e-12)
    # Table 5.3 beside the thesis
    from armctl.response import step_table

    api_rows = step_table(p, z0=(0.05, 0.15, 0.25)).to_dict()["rows"]
    for ours, api in zip(R["step_table"]["linear"]["rows"], api_rows, strict=True):
        assert ours["dof"] == api["dof"] and ours["z0"] == api["z0"]
        assert ours["settling_time"] == pytest.approx(api["settling_time"], rel=1e-12)
        assert ours["overshoot"] == pytest.approx(api["overshoot"], rel=1e-12)
        # the thesis column is armctl.thesis's Table 5.3 (its one home)
        th = thesis.TABLE_5_3[ours["z0"]][ours["dof"]]
        assert ours["thesis_settling_time"] == th[0] and ours["thesis_overshoot"] == th[1]
        assert ours["settling_time_rel_dev"] == pytest.approx(
            (ours["settling_time"] - th[0]) / th[0], rel=1e-12)
    # linear versus nonlinear: the equilibria and the final offsets
    cmp = R["comparison"]
    np.testing.assert_allclose([cmp["final"]["linear"][d] for d in DOFS], equilibrium(p),
                               rtol=1e-12)
    np.testing.assert_allclose([cmp["initial"]["nonlinear"][d] for d in DOFS],
                               nonlinear_equilibrium(p, z0=0.15), rtol=1e-10)
    offset = equilibrium(p) - nonlinear_equilibrium(p)
    for i, d in enumerate(DOFS):
        assert cmp["deviations"]["linear"][d]["final"] == pytest.approx(offset[i], abs=1e-9)
    # feedforward peak torque
    from armctl.feedforward import feedforward_torque
    from armctl.trajectory import reference_trajectories

    t = np.linspace(0.0, 1.0, 1001)
    ff = feedforward_torque(p, reference_trajectories(p, z0=0.15), t)
    assert R["feedforward"]["rows"][1]["peak_torque"] == pytest.approx(ff.peak, rel=1e-12)
    # tracking, the thesis's configuration (linear design on the linear arm)
    from armctl.tracking import track

    res = track(p, z0=0.15)
    run = R["tracking"]["runs"][0]
    assert (run["design"], run["model"]) == ("linear", "linear")
    e = res.error_at(0.35)
    for i, d in enumerate(DOFS):
        assert run["errors"][d]["at_0_35s"] == pytest.approx(e[i], rel=1e-9, abs=1e-15)
    # Monte Carlo summary (same seed, same n)
    from armctl.montecarlo import monte_carlo

    mc = monte_carlo(p, n=N_PATIENTS, seed=3).summary().to_dict()
    assert R["montecarlo"]["n"] == N_PATIENTS and R["montecarlo"]["seed"] == 3
    for d in DOFS:
        for k in ("mean", "max", "p99"):
            assert R["montecarlo"]["summary"]["final_errors"][d][k] == pytest.approx(
                mc["final_errors"][d][k], rel=1e-9, abs=1e-15)
    assert R["montecarlo"]["run_time_s"] > 0


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_summary_is_derived_from_the_sections(built):
    R = built["results"]
    S = R["summary"]
    main_rows = [r for r in R["step_table"]["linear"]["rows"] if r["dof"] != "y1"]
    assert S["table_5_3_max_rel_dev_settling"] == max(
        abs(r["settling_time_rel_dev"]) for r in main_rows)
    fe = R["montecarlo"]["summary"]["final_errors"]["theta"]
    assert S["montecarlo_max_final_theta_error"] == max(abs(fe["min"]), abs(fe["max"]))
    assert S["feedforward_peak_torque"] == max(r["peak_torque"] for r in R["feedforward"]["rows"])
    assert S["theta_max_dev_jacobian"] < S["theta_max_dev_thesis_linear"]


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_provenance(built):
    prov = built["results"]["provenance"]
    for k in ("armctl", "python-control", "numpy", "scipy"):
        assert prov["versions"][k]
    assert prov["seed"] == 3 and prov["patients"] == N_PATIENTS
    assert prov["parameter_file_sha256"] is None
    assert len(prov["parameters_sha256"]) == 64
    assert prov["date"].endswith("+00:00")
    assert built["results"]["units"]["dofs"]["theta"] == "rad"
    # the time of every computed section is in the page's provenance table
    rows = {r[0]["text"]: r[1] for r in built["page"].tables["table-provenance"]}
    for name, t in built["results"]["timings_s"].items():
        assert float(rows[f"time of section {name} [s]"]["attrs"]["data-value"]) == t


@pytest.mark.slow  # shares one full report build (~15 s on 2 idle cores)
def test_failed_requirements_are_highlighted(built):
    # Table 5.2 fails eq. (3.54) on y1's overshoot (docs/requirements.md): those rows,
    # and the summary's line, carry the "fail" class; passing rows do not.
    R = built["results"]
    assert R["requirements"]["passed"] is False
    rows = built["page"].tables["table-requirements"]
    for row, data in zip(rows, R["requirements"]["check"]["rows"], strict=True):
        failed = "fail" in (row[7]["attrs"].get("class") or "")
        assert failed == (not data["passed"]) and (row[7]["text"] == "FAIL") == failed
    summary = {r[0]["text"]: r[1] for r in built["page"].tables["table-summary"]}
    assert "fail" in summary["design meets eq. (3.54) + 60 N·m — FAILED"]["attrs"]["class"]
    assert 'tr class="fail"' in built["html"]
    # ... and flagged in the summary (and by the CLI), without calling the arm unstable
    not_met = {n["key"]: n for n in built["rep"].not_met()}
    assert not_met["requirements_met"]["value"] is False
    assert R["summary"]["requirements_yield_design"] < 1 and "requirements_yield_design" in \
        not_met
    summary_html = built["html"].split('<section id="summary">')[1].split("</section>")[0]
    assert ('<p class="flag"><strong>not met</strong>: design meets eq. (3.54) + 60 N·m: no'
            in summary_html)
    assert "NOT MET requirements: design meets eq. (3.54) + 60 N·m: no" in str(built["rep"])
    assert built["rep"].status == "ok" and 'class="banner"' not in built["html"]


def test_sections_share_one_monte_carlo(tmp_path, monkeypatch):
    # The Monte Carlo, requirements and controllers sections read one open-loop run.
    import armctl.montecarlo.run as run

    calls = []
    real = run.monte_carlo

    def counted(p, *args, **kwargs):
        calls.append(kwargs.get("controller"))
        return real(p, *args, **kwargs)

    monkeypatch.setattr(run, "monte_carlo", counted)
    monkeypatch.setattr("armctl.montecarlo.monte_carlo", counted)
    build_report(out=tmp_path / "r", patients=4, seed=1, parallel=False,
                 sections=["montecarlo", "requirements", "controllers"])
    assert calls.count(None) == 1


def test_cli_with_parameter_file_and_overwrite(tmp_path, capsys):
    prm = tmp_path / "arm.toml"
    ArmParameters.thesis().replace(k1=30000.0).save(prm)
    out = tmp_path / "rep"
    argv = ["report", "--params", str(prm), "--out", str(out), "--patients", "3",
            "--sections", "parameters", "modal", "frequency"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out / "report.html")
    assert f"[1/{len(SECTIONS) - 1}] parameters" in captured.err   # progress goes to stderr
    R = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert R["provenance"]["parameter_file_sha256"] == hashlib.sha256(
        prm.read_bytes()).hexdigest()
    assert R["parameters"]["values"]["k1"]["value"] == 30000.0
    assert R["parameters"]["differs_from_table_5_2"] == ["k1"]
    assert R["step_table"]["computed"] is False
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "not among the selected sections" in html
    # a second run replaces the first report as a whole
    assert main(argv[:-3] + ["parameters"]) == 0
    R2 = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert R2["modal"]["computed"] is False
    assert sorted(x.name for x in tmp_path.iterdir()) == ["arm.toml", "rep"]


def test_refuses_a_foreign_directory(tmp_path):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("keep me")
    with pytest.raises(ValueError, match=r"holds files armctl did not write \(thesis\.tex\)"):
        build_report(out=foreign, sections=["parameters"])
    assert (foreign / "thesis.tex").read_text() == "keep me"
    assert main(["report", "--out", str(foreign), "--sections", "parameters"]) == 1


def test_rebuilding_a_report_never_deletes_files_armctl_did_not_write(tmp_path):
    """Issue case: ``armctl report --out R``, add ``R/notes.txt`` and
    ``R/mydata/keep.csv``, run it again: both were deleted, exit 0. Now the rebuild is
    refused naming them, and they are intact; without them the rebuild replaces the
    report (armctl's own files, ``figures/`` included, listed in results.json)."""
    out = tmp_path / "R"
    assert main(["report", "--out", str(out), "--sections", "parameters", "--quiet"]) == 0
    listed = json.loads((out / "results.json").read_text())["files"]
    assert sorted(str(f.relative_to(out)) for f in out.rglob("*") if f.is_file()) == \
        sorted(listed)
    (out / "notes.txt").write_text("mine")
    (out / "mydata").mkdir()
    (out / "mydata" / "keep.csv").write_text("1,2\n")
    (out / "figures" / "sketch.png").write_bytes(b"not armctl's")
    with pytest.raises(ValueError, match=r"figures/sketch\.png, mydata/, notes\.txt"):
        build_report(out=out, sections=["parameters"])
    assert main(["report", "--out", str(out), "--sections", "parameters", "--quiet"]) == 1
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "mydata" / "keep.csv").read_text() == "1,2\n"
    assert (out / "figures" / "sketch.png").read_bytes() == b"not armctl's"
    for extra in ("notes.txt", "mydata/keep.csv", "figures/sketch.png"):
        (out / extra).unlink()
    (out / "mydata").rmdir()
    assert main(["report", "--out", str(out), "--sections", "parameters", "--quiet"]) == 0


def test_missing_module_is_reported_not_available(tmp_path, monkeypatch):
    import armctl.montecarlo

    def broken(*args, **kwargs):
        raise ImportError("No module named 'armctl.montecarlo'")

    monkeypatch.setattr(armctl.montecarlo, "monte_carlo", broken)
    rep = build_report(out=tmp_path / "r", sections=["parameters", "montecarlo"],
                       parallel=False)
    assert rep.unavailable() == ["montecarlo"] and rep.status == "incomplete"
    R = json.loads(rep.json.read_text(encoding="utf-8"))
    assert R["montecarlo"]["available"] is False
    assert "armctl.montecarlo" in R["montecarlo"]["reason"]
    page = _Page()
    page.feed(rep.html.read_text(encoding="utf-8"))
    assert "table-montecarlo-final" not in page.tables
    assert "This section is not available" in rep.html.read_text(encoding="utf-8")


def test_a_failing_computation_is_flagged_and_the_build_goes_on(tmp_path, monkeypatch):
    import armctl.frequency
    from armctl.nonlinear import EquilibriumError

    def no_equilibrium(p):
        raise EquilibriumError("no equilibrium for these parameters")

    monkeypatch.setattr(armctl.frequency, "transmissibility", no_equilibrium)
    rep = build_report(out=tmp_path / "r", sections=["parameters", "frequency"],
                       parallel=False)
    assert rep.unavailable() == ["frequency"]
    assert rep.flags() == [("frequency", {"status": "failed", "message":
                                          "EquilibriumError: no equilibrium for these "
                                          "parameters"})]
    assert "no equilibrium for these parameters" in rep.html.read_text(encoding="utf-8")


@pytest.mark.parametrize("kw, match", [
    ({"patients": 0}, "patients"),
    ({"seed": -1}, "seed"),
    ({"sections": ["bode"]}, "section"),
    ({"z0": [math.nan]}, "z0"),
])
def test_bad_arguments(tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        build_report(out=tmp_path / "x", **kw)
    assert not (tmp_path / "x").exists()


def test_non_finite_numbers_become_null_and_a_dash(tmp_path, monkeypatch):
    # results.json is strict JSON although a section produced a NaN and an inf
    import armctl.frequency

    real = armctl.frequency.modal_table

    class WithNaN:
        def __init__(self, p):
            self.table = real(p)

        def plot(self):
            return self.table.plot()

        def to_dict(self):
            modes = self.table.to_dict()
            modes[0]["damping_ratio"] = math.nan
            modes[0]["natural_frequency_hz"] = np.float64(np.inf)
            return modes

    monkeypatch.setattr(armctl.frequency, "modal_table", WithNaN)
    rep = build_report(out=tmp_path / "r", sections=["modal"], parallel=False)
    text = rep.json.read_text(encoding="utf-8")
    R = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON {c}"))
    assert R["modal"]["modes"][0]["damping_ratio"] is None
    assert R["modal"]["modes"][0]["natural_frequency_hz"] is None
    assert R["modal"]["modes"][1]["damping_ratio"] == real(ArmParameters.thesis()).to_dict()[
        1]["damping_ratio"]
    page = _Page()
    page.feed(rep.html.read_text(encoding="utf-8"))
    cell = next(c for c in page.cells if c["attrs"]["data-key"] == "modal.modes.0.damping_ratio")
    assert cell["text"] == "–" and "data-value" not in cell["attrs"]


def _poles(p):
    """Eigenvalues of [[0, I], [−M⁻¹K, −M⁻¹C]] written out here (eq. 3.50)."""
    M, C, K = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    return np.linalg.eigvals(A)


UNSTABLE = {"k4": 50000.0, "kt": 100.0}   # issue 10 item 1: largest pole +48 1/s


def test_an_unstable_design_is_flagged_in_the_page_and_the_exit_status(tmp_path, capsys):
    p = ArmParameters.thesis().replace(**UNSTABLE)
    worst = float(np.max(_poles(p).real))
    assert worst == pytest.approx(48.05, abs=0.01)      # the "+48 1/s"
    prm = tmp_path / "u.toml"
    p.save(prm)
    out = tmp_path / "rep"
    code = main(["report", "--params", str(prm), "--out", str(out), "--quiet",
                 "--sections", "parameters", "frequency"])
    assert code == EXIT_UNSTABLE == 4
    err = capsys.readouterr().err
    assert "FLAG summary: unstable" in err and "FLAG frequency: unstable" in err
    R = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert R["summary"]["stability"]["max_real_pole"] == pytest.approx(worst, rel=1e-9)
    assert R["summary"]["status"] == "unstable"
    assert set(R["summary"]["flags"]) == {"summary", "frequency"}   # parameters: no flag
    html = (out / "report.html").read_text(encoding="utf-8")
    assert 'class="banner" role="alert"' in html and "WARNING" in html
    assert html.count('<p class="flag">') >= 2     # the summary and the frequency section
    # the same command on Table 5.2 (stable) writes no banner and exits 0
    assert main(["report", "--out", str(out), "--quiet", "--sections", "parameters",
                 "frequency"]) == EXIT_OK
    html = (out / "report.html").read_text(encoding="utf-8")
    assert 'class="banner"' not in html and '<p class="flag">' not in html
    R = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert R["summary"]["stability"]["max_real_pole"] == pytest.approx(
        float(np.max(_poles(ArmParameters.thesis()).real)), rel=1e-9)
    assert R["summary"]["stability"]["max_real_pole"] < 0 and R["summary"]["flags"] == {}


def test_a_section_that_cannot_be_computed_for_an_unstable_design_fails_alone(tmp_path, capsys):
    # The global sensitivity refuses an arm whose sampled variants are unstable
    # (ValueError inside the section): the report is still written, the section
    # is marked failed with the reason, and the exit status says "unstable".
    prm = tmp_path / "u.toml"
    ArmParameters.thesis().replace(**UNSTABLE).save(prm)
    out = tmp_path / "rep"
    code = main(["report", "--params", str(prm), "--out", str(out), "--quiet",
                 "--sections", "parameters", "sensitivity"])
    assert code == EXIT_UNSTABLE
    assert "FLAG sensitivity: failed" in capsys.readouterr().err
    R = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert R["summary"]["status"] == "unstable"
    assert "sensitivity" in R["summary"]["flags"]
    assert (out / "report.html").is_file()


def test_adding_a_section_is_one_record(tmp_path, monkeypatch):
    def compute(p, ctx):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, p.k1])
        return {"k1_twice": 2 * p.k1, "z0": ctx.z0_nominal}, {"extra_figure": fig}

    def view(R, T):
        return [report_sections.table("table-extra", "Extra", ["quantity", "value"],
                                      [[T.text("2 k1"), T.num("extra.k1_twice")]])]

    record = Section("extra", "an extra section", "Added by a test.", compute, view,
                     headlines=(Headline("extra_k1", "twice k1", "N/m",
                                         lambda d: d["k1_twice"]),))
    registry = REGISTRY[:-1] + (record, REGISTRY[-1])   # before "provenance"
    monkeypatch.setattr(report_sections, "REGISTRY", registry)
    rep = build_report(out=tmp_path / "r", sections=["extra"], z0_nominal=0.1, parallel=False)
    k1 = ArmParameters.thesis().k1
    assert rep.results["extra"] == {"k1_twice": 2 * k1, "z0": 0.1}
    assert rep.results["summary"]["extra_k1"] == 2 * k1
    page = _Page()
    page.feed(rep.html.read_text(encoding="utf-8"))
    assert page.sections[-2:] == ["extra", "provenance"]
    assert page.tables["table-extra"][0][1]["attrs"]["data-value"] == repr(2 * k1)
    assert (rep.out / "figures" / "extra_figure.png").read_bytes().startswith(PNG_SIGNATURE)


def test_sections_take_the_excitation_from_the_context(tmp_path):
    rep = build_report(out=tmp_path / "r", sections=["comparison"], z0_nominal=0.1,
                       parallel=False)
    cmp = rep.results["comparison"]
    assert cmp["z0"] == 0.1
    p = ArmParameters.thesis()
    np.testing.assert_allclose([cmp["initial"]["nonlinear"][d] for d in DOFS],
                               nonlinear_equilibrium(p, z0=0.1), rtol=1e-10)


def test_report_renders_in_a_notebook_and_prints_its_status(tmp_path):
    rep = build_report(out=tmp_path / "r", sections=["parameters"], parallel=False)
    html = rep._repr_html_()
    assert html.startswith("<table>") and "<td>parameters</td><td>ok</td>" in html
    assert "<td>modal</td><td>not computed</td>" in html
    assert "status ok" in str(rep) and rep.status == "ok"


def test_api_reference_is_up_to_date():
    # docs/api.md is generated from armctl.__all__ and the docstrings; after
    # changing either, run `python docs/gen_api.py`.
    import runpy

    gen = runpy.run_path(str(Path(__file__).resolve().parents[1] / "docs" / "gen_api.py"),
                         run_name="gen_api")
    expected = gen["generate"]()
    current = (Path(__file__).resolve().parents[1] / "docs" / "api.md").read_text(
        encoding="utf-8")
    assert current == expected, "docs/api.md is out of date: run python docs/gen_api.py"
    import armctl

    for name in armctl.__all__:
        if not name.startswith("__"):
            assert f"`armctl.{name}" in current, name


def test_result_objects_draw_the_report_figures(p):
    # the report and analyses/fig_5_14 draw with these methods: the lines hold the data
    from armctl.feedforward import feedforward_torque
    from armctl.trajectory import reference_trajectories

    t = np.linspace(0.0, 1.0, 201)
    refs = reference_trajectories(p, z0=0.15)
    axes = refs.plot(t, label="15 cm")
    assert len(axes) == 5
    q = refs.position(t)
    for i, (ax, d) in enumerate(zip(axes, DOFS, strict=True)):
        x, y = ax.lines[0].get_data()
        scale = 180.0 / math.pi if d == "theta" else 100.0     # [deg] and [cm] at the edge
        np.testing.assert_allclose(x, t)
        np.testing.assert_allclose(y, scale * q[i], rtol=1e-12)
        assert ax.get_ylabel() == f"{d} ref [{'deg' if d == 'theta' else 'cm'}]"
    ff = feedforward_torque(p, refs, t)
    ax = ff.plot(label="T")
    ff.plot(ax=ax)                                   # a second torque: one limit pair only
    torque_lines = [ln for ln in ax.lines if ln.get_gid() != "torque-limit"]
    limits = sorted(ln.get_ydata()[0] for ln in ax.lines if ln.get_gid() == "torque-limit")
    assert len(torque_lines) == 2 and limits == [-thesis.TORQUE_LIMIT, thesis.TORQUE_LIMIT]
    np.testing.assert_array_equal(torque_lines[0].get_ydata(), ff.torque)
    plt.close("all")
    with pytest.raises(TypeError, match="unknown keyword"):
        ff.plot(colour="r")


def test_fig_5_14_script_writes_its_figures(tmp_path, capsys):
    import runpy

    script = Path(__file__).resolve().parents[1] / "analyses" / "fig_5_14_references.py"
    runpy.run_path(str(script), run_name="fig_5_14")["main"]([str(tmp_path)])
    names = sorted(x.name for x in tmp_path.iterdir())
    assert names == sorted([f"fig_5_{n}_reference_{d}.png" for n, d in
                            zip((14, 15, 16, 17, 18), DOFS, strict=True)]
                           + ["fig_5_19_torque.png"])
    for name in names:
        assert (tmp_path / name).read_bytes().startswith(PNG_SIGNATURE)
    # regression value: the 15 cm peak torque quoted in docs/feedforward.md
    assert "15.495" in capsys.readouterr().out


def test_sensitivity_section_shows_only_resolved_indices_as_numbers(tmp_path):
    # The nonlinear arm's equilibrium (the report's model) at N = 2048: every index within
    # the tolerance. The step metrics at N = 256: those wider than the tolerance appear as
    # "not resolved" with their interval, never as a number.
    rep = build_report(out=tmp_path / "r", sections=["sensitivity"], parallel=False)
    page = _Page()
    page.feed((tmp_path / "r" / "report.html").read_text(encoding="utf-8"))
    R = rep.results["sensitivity"]
    eq, st = R["equilibrium"], R["step"]
    assert eq["model"] == "nonlinear" and eq["converged"] and eq["unresolved"] == []
    assert eq["top"]["nonlinear equilibrium theta"] == ["L", "kt", "m3"]
    assert st["converged"] is False and st["unresolved"]
    assert "NOT converged" in st["verdict"]
    for group in ("equilibrium", "step"):
        S, rows = R[group], page.tables[f"table-sensitivity-{group}"]
        assert len(rows) == 3 * len(S["top"])
        for row in rows:
            o, name = row[0]["text"], row[1]["text"]
            j = S["parameters"].index(name)
            for col, key in ((2, "S1"), (4, "ST")):
                value, conf = row[col], row[col + 1]
                if f"{o} / {name} / {key}" in S["unresolved"]:
                    assert "data-key" not in value["attrs"] and conf["text"] == ""
                    lo, hi = S["indices"][o][f"{key}_interval"][j]
                    assert value["text"] == f"not resolved [{lo:.2g}, {hi:.2g}]"
                else:
                    assert value["attrs"]["data-key"].endswith(f".{key}.{j}")
                    assert float(conf["attrs"]["data-value"]) <= S["tolerance"]


def test_sections_sharing_a_result_are_one_group_taken_first():
    # The second process takes groups from the front, this one from the back: the
    # Monte Carlo group (one shared run) is computed whole by one process, first.
    from armctl.report.build import _groups

    computable = [s for s in REGISTRY if s.compute is not None]
    groups = _groups(computable, [s.name for s in computable])
    assert groups[0] == ("montecarlo", "requirements", "controllers")
    assert sorted(n for g in groups for n in g) == sorted(s.name for s in computable)
    assert all(len(g) == 1 for g in groups[1:])


def test_results_do_not_depend_on_the_second_process(tmp_path):
    kw = {"patients": 4, "seed": 2, "sections": ["modal", "frequency", "montecarlo"]}
    one = build_report(out=tmp_path / "one", parallel=False, **kw).results
    two = build_report(out=tmp_path / "two", parallel=True, **kw).results
    for name in kw["sections"]:
        a, b = dict(one[name]), dict(two[name])
        if name == "montecarlo":   # wall-clock times of the run
            for d in (a, b):
                d.pop("run_time_s"), d.pop("reported_elapsed_s")
                d["summary"].pop("elapsed_s", None)
        assert a == b, name
    assert sorted(one["timings_s"]) == sorted(two["timings_s"]) == sorted(kw["sections"])


# --- another arm model (issue 19 item 4) --------------------------------------------

@pytest.fixture(scope="module")
def arm6_sections(tmp_path_factory):
    """The sections that work on arm6 today, computed and laid out as the page does."""
    import armctl
    from armctl.report.build import _validate
    from armctl.report.html import Cells

    p6 = armctl.arm_model("arm6").defaults()
    _, _, ctx, _, _ = _validate(p6, tmp_path_factory.mktemp("a6") / "r", 4, 0, None,
                                thesis.TABLE_5_3_Z0, thesis.NOMINAL_Z0, thesis.THESIS_KNOTS,
                                None)
    R = {"units": {"dofs": dict(p6.model.dof_units)}}
    for name in ("parameters", "modal", "frequency"):
        R[name] = report_sections.section(name).compute(p6, ctx)[0]
    plt.close("all")
    T = Cells(R)
    return p6, R, {name: report_sections.section(name).view(R, T)
                   for name in ("parameters", "modal", "frequency")}


def test_arm6_parameters_beside_table_5_2(arm6_sections):
    # k6 and c6 are not in Table 5.2: their column is empty, not a thesis value.
    p6, R, views = arm6_sections
    values = R["parameters"]["values"]
    assert R["parameters"]["arm"] == "arm6" and len(values) == len(p6.to_dict())
    assert values["k6"]["value"] == pytest.approx(23469.70462, rel=1e-9)
    assert values["k6"]["table_5_2"] is None
    assert values["c6"]["unit"] == "N·s/m" and values["c6"]["design"]
    assert values["k5"]["table_5_2"] == ArmParameters.thesis().k5
    assert R["parameters"]["differs_from_table_5_2"] == ["k6", "c6"]
    rows = {r[0]["text"]: r for r in views["parameters"][0]["rows"]}
    assert rows["k6"][3]["text"] == "–"


def test_arm6_modal_table(arm6_sections):
    # Six DOFs, twelve states: the poles are the eigenvalues of [[0, I], [−M⁻¹K, −M⁻¹C]]
    # written out here (eq. 3.50 with the arm6 matrices).
    p6, R, views = arm6_sections
    poles = _poles(p6)
    assert poles.size == 12
    wn = np.sort(np.abs(poles[poles.imag > 0])) / (2 * np.pi)
    ours = np.sort([m["natural_frequency_hz"] for m in R["modal"]["modes"]
                    if m["oscillatory"]])
    np.testing.assert_allclose(ours, wn, rtol=1e-9)
    assert len(views["modal"][0]["rows"]) == len(R["modal"]["modes"])


def test_arm6_frequency_tables_name_every_dof(arm6_sections):
    p6, _, views = arm6_sections
    for table in views["frequency"]:
        assert [r[0]["text"] for r in table["rows"]] == list(p6.model.dofs)


def test_arm6_report_says_thesis_model_only_for_the_thesis_comparisons(tmp_path):
    import armctl

    rep = build_report(armctl.arm_model("arm6").defaults(), tmp_path / "r", patients=8)
    assert rep.unavailable() == [] and rep.results["arm"] == "arm6"
    R = rep.results
    assert R["step_table"]["thesis"] == "Table 5.3: thesis model only"
    assert all(r["thesis_settling_time"] is None for r in R["step_table"]["linear"]["rows"])
    assert R["requirements"]["yield"]["claims"] == {"rate": None, "note": "thesis model only"}
    assert R["summary"]["requirements_yield_claims"] is None
    assert {r["dof"] for r in R["step_table"]["linear"]["rows"]} == set(armctl.arm_model(
        "arm6").dofs)
    assert rep.html.read_text(encoding="utf-8").count("thesis model only") >= 2
