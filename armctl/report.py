"""The armctl report: one self-contained HTML page, its figures and a JSON file.

:func:`build_report` runs every analysis of the package on one parameter set
-- parameters (Table 5.2), modes, the Table 5.3 step metrics beside the
thesis's, transmissibility Bode plots, reference trajectories and feedforward
torque, tracking, linear versus nonlinear, and the Monte Carlo -- and writes

* ``DIR/report.html`` -- self-contained (figures embedded as base64 PNG), opens
  offline; rendered with Jinja2 from ``armctl/templates/report.html.j2``;
* ``DIR/figures/*.png`` -- the same figures as files;
* ``DIR/results.json`` -- every number shown, with units and provenance.

Every number in an HTML table is taken from the results dictionary written to
``results.json`` (the cell carries its JSON path in ``data-key`` and the exact
value in ``data-value``). The directory is assembled in a temporary sibling
folder and moved into place at the end, so a reader never sees a half-written
report.
"""

from __future__ import annotations

import base64
import datetime as _dt
import hashlib
import io
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, thesis
from ._io import atomic_dir, check_output_path
from .model import DOF_UNITS, DOFS
from .params import DESIGN_PARAMETERS, PARAMETER_UNITS, ArmParameters

__all__ = ["THESIS_TABLE_5_3", "SECTIONS", "Report", "build_report", "report_context"]

#: Table 5.3 of the thesis: ``{z0 [m]: {dof: (settling time [s], overshoot [%])}}``
#: (MATLAB ``stepinfo``, definitions up to R2021a).
THESIS_TABLE_5_3: dict[float, dict[str, tuple[float, float]]] = thesis.TABLE_5_3

#: Report sections, in page order.
SECTIONS: tuple[str, ...] = ("summary", "parameters", "modal", "step_table", "frequency",
                             "feedforward", "tracking", "comparison", "montecarlo", "provenance")

_DOF_LABELS = {"z1": "hand z1", "z2": "forearm z2", "z3": "elbow z3",
               "y1": "vertical elbow y1", "theta": "elbow angle θ"}
_REPORT_FORMAT = 1


@dataclass
class Report:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    out : pathlib.Path
        The report directory.
    html, json : pathlib.Path
        ``report.html`` and ``results.json``.
    figures : dict of str to pathlib.Path
        PNG files by figure name.
    results : dict
        The content of ``results.json``.
    elapsed : float
        Wall-clock time of the build [s].
    """

    out: Path
    html: Path
    json: Path
    figures: dict = field(default_factory=dict)
    results: dict = field(default_factory=dict, repr=False)
    elapsed: float = float("nan")

    def __str__(self):
        missing = self.unavailable()
        lines = [f"armctl report in {self.out} ({self.elapsed:.1f} s): {self.html.name}, "
                 f"{self.json.name}, {len(self.figures)} figures"]
        if missing:
            lines.append("not available: " + ", ".join(missing))
        return "\n".join(lines)

    def unavailable(self) -> list[str]:
        """Sections whose computation failed (their reason is in results.json);
        sections left out with ``sections=`` are not listed."""
        return [s for s in SECTIONS
                if isinstance(self.results.get(s), dict)
                and self.results[s].get("available") is False
                and self.results[s].get("computed", True)]


# ---------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------

def _clean(x):
    """JSON-ready copy: numpy scalars/arrays to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def _lookup(results, key):
    node = results
    for part in key.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def _fmt(value, digits=4):
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value == 0.0:
            return "0"
        if 1e-3 <= abs(value) < 1e6:
            return f"{value:.{digits}g}"
        return f"{value:.{digits - 1}e}"
    return str(value)


class _Tables:
    """Builds table cells whose numbers are looked up in the results dict."""

    def __init__(self, results):
        self.results = results

    def num(self, key, digits=4):
        value = _lookup(self.results, key)
        cell = {"text": _fmt(value, digits), "key": key, "numeric": True}
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            cell["value"] = repr(value)
        return cell

    @staticmethod
    def text(s):
        return {"text": str(s), "numeric": False}


def _png(fig, dpi) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _versions() -> dict:
    import control
    import matplotlib
    import scipy

    out = {"armctl": __version__, "python-control": control.__version__,
           "numpy": np.__version__, "scipy": scipy.__version__,
           "matplotlib": matplotlib.__version__, "python": platform.python_version()}
    try:
        import jinja2

        out["jinja2"] = jinja2.__version__
    except ImportError:  # pragma: no cover - the template engine is required to render
        pass
    return out


# ---------------------------------------------------------------------------
# sections: each returns (results dict, {figure name: matplotlib figure})
# ---------------------------------------------------------------------------

def _section_parameters(p, ctx):
    from .params import PARAMETER_DESCRIPTIONS as descriptions

    thesis = ArmParameters.thesis().to_dict()
    values = {}
    for name, value in p.to_dict().items():
        values[name] = {"value": value, "unit": PARAMETER_UNITS[name],
                        "description": descriptions.get(name, ""),
                        "design": name in DESIGN_PARAMETERS, "table_5_2": thesis[name]}
    return {"source": ctx["parameter_source"], "values": values,
            "differs_from_table_5_2": [n for n in values if values[n]["value"] != thesis[n]]}, {}


def _section_modal(p, ctx):
    from .frequency import modal_table

    modes = modal_table(p)
    ax = modes.plot()
    return {"model": "thesis linear model, eq. (3.50)", "modes": modes.to_dict()}, \
        {"modal_participation": ax.figure}


def _section_step_table(p, ctx):
    from .steps import step_table

    out, figs = {"definition": "matlab-r2021a",
                 "definition_text": ("MATLAB stepinfo(y, t) as documented up to R2021a: "
                                     "yinit = 0, yfinal = last sample; settling when "
                                     "|y − yfinal| stays below 2 % of its peak; overshoot "
                                     "relative to |yfinal| (the thesis's convention, "
                                     "docs/reproduction.md)"),
                 "z0": list(ctx["z0"])}, {}
    for model in ("linear", "nonlinear"):
        tab = step_table(p, z0=ctx["z0"], model=model, definition="matlab-r2021a")
        rows = []
        for row in tab.rows:
            d = row.to_dict()
            th = THESIS_TABLE_5_3.get(round(row.z0, 6), {}).get(row.dof)
            d["thesis_settling_time"] = th[0] if th else None
            d["thesis_overshoot"] = th[1] if th else None
            for k, t in (("settling_time", "thesis_settling_time"),
                         ("overshoot", "thesis_overshoot")):
                ours, ref = d.get(k), d[t]
                d[f"{k}_rel_dev"] = (ours - ref) / ref if ours is not None and ref else None
            rows.append(d)
        out[model] = {"rows": rows}
        if model == "linear":
            axes = tab.plot()
            figs["step_responses"] = np.asarray(axes).ravel()[0].figure
    return out, figs


def _section_frequency(p, ctx):
    from .frequency import transmissibility

    tr = transmissibility(p)
    figs = {}
    cplt = tr.plot("z0", omega_num=400)
    cplt.figure.set_size_inches(7.5, 6)
    figs["bode_transmissibility"] = cplt.figure
    cplt = tr.plot("T", dofs=["theta"], omega_num=400)
    cplt.figure.set_size_inches(7.5, 5)
    figs["bode_torque_theta"] = cplt.figure
    return tr.to_dict(), figs


def _section_feedforward(p, ctx):
    import matplotlib.pyplot as plt

    from .feedforward import feedforward_torque
    from .trajectory import reference_trajectories

    t = np.linspace(0.0, 1.0, 1001)
    rows = []
    fig, axes = plt.subplots(3, 2, figsize=(8.5, 8), sharex=True)
    axes = axes.ravel()
    for z0 in ctx["z0"]:
        refs = reference_trajectories(p, z0=z0)
        ff = feedforward_torque(p, refs, t)
        rows.append({"z0": z0, "peak_torque": ff.peak, "peak_time": ff.peak_time,
                     "initial_torque": float(ff.torque[0]), "final_torque": float(ff.torque[-1]),
                     "limit": ff.limit, "within_limit": bool(ff.within_limit),
                     "initial": dict(zip(DOFS, refs.initial.tolist(), strict=True)),
                     "final": dict(zip(DOFS, refs.final.tolist(), strict=True))})
        q = refs.position(t)
        for i, d in enumerate(DOFS):
            k = 180 / math.pi if d == "theta" else 100.0
            axes[i].plot(t, k * q[i], label=f"z0 = {100 * z0:g} cm")
        axes[5].plot(t, ff.torque, label=f"z0 = {100 * z0:g} cm")
    for i, d in enumerate(DOFS):
        axes[i].set_ylabel(f"{d} ref [{'deg' if d == 'theta' else 'cm'}]")
        axes[i].grid(True, alpha=0.3)
    axes[5].set_ylabel("T [N·m]")
    axes[5].grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    for ax in axes[4:]:
        ax.set_xlabel("time [s]")
    fig.suptitle("Reference trajectories (eqs. 4.3–4.7) and feedforward torque (eq. 4.19), "
                 "linear design")
    fig.tight_layout()
    return {"design": "linear (eqs. 4.18/4.19)", "knots_s": [0.0, 0.35, 0.65, 1.0],
            "rows": rows}, {"references_torque": fig}


def _section_tracking(p, ctx):
    from .tracking import track

    z0 = 0.15
    configs = (("linear", "linear"), ("linear", "nonlinear"), ("nonlinear", "nonlinear"))
    runs, figs = [], {}
    for design, model in configs:
        res = track(p, z0=z0, model=model, design=design)
        e035, e1 = res.error_at(0.35), res.error_at(1.0)
        emax = res.max_error(0.35)
        runs.append({"design": design, "model": model, "z0": z0,
                     "peak_torque": float(res.feedforward.peak),
                     "within_limit": bool(res.feedforward.within_limit),
                     "errors": {d: {"at_0_35s": float(e035[i]), "at_1s": float(e1[i]),
                                    "max_after_0_35s": float(emax[i])}
                                for i, d in enumerate(DOFS)}})
        if (design, model) == ("linear", "nonlinear"):
            figs["tracking_linear_design_nonlinear_arm"] = res.plot()
    return {"z0": z0, "runs": runs}, figs


def _section_comparison(p, ctx):
    from .compare import compare_models

    cmp = compare_models(p, z0=0.15, t_final=1.0)
    fig = cmp.plot(t_max=0.3)
    return cmp.to_dict(), {"linear_vs_nonlinear": fig}


def _section_montecarlo(p, ctx):
    from .montecarlo import monte_carlo

    t0 = time.perf_counter()
    res = monte_carlo(p, n=ctx["patients"], seed=ctx["seed"], quiet=True)
    run_time = time.perf_counter() - t0
    summ = res.summary().to_dict()
    out = {"n": res.n, "seed": ctx["seed"], "run_time_s": run_time,
           "reported_elapsed_s": float(res.elapsed), "summary": summ}
    figs = {"montecarlo_final": res.plot("final")}
    if res.simulated is not None:
        figs["montecarlo_errors"] = res.plot("errors")
    return out, figs


_SECTION_FUNCS = {
    "parameters": (_section_parameters, "parameters (Table 5.2)"),
    "modal": (_section_modal, "modal table"),
    "step_table": (_section_step_table, "step metrics (Table 5.3)"),
    "frequency": (_section_frequency, "transmissibility and Bode plots"),
    "feedforward": (_section_feedforward, "references and feedforward torque"),
    "tracking": (_section_tracking, "tracking"),
    "comparison": (_section_comparison, "linear versus nonlinear"),
    "montecarlo": (_section_montecarlo, "Monte Carlo"),
}


#: Sections run (one after the other) in a background process when ``parallel``:
#: the nonlinear tracking runs, about half of the CPU time of a default build.
_BACKGROUND: tuple[str, ...] = ("tracking",)
#: Failures that mark a section "not available" instead of stopping the build.
_UNAVAILABLE = (ImportError, AttributeError, NotImplementedError)


def _run_section(name, p, ctx, dpi, worker=False):
    """Compute one section: (JSON-ready data, {figure: PNG bytes}, elapsed [s])."""
    t0 = time.perf_counter()
    if worker:  # a background process draws off-screen
        import matplotlib

        matplotlib.use("Agg")
    func = _SECTION_FUNCS[name][0]
    data, figs = func(p, ctx)
    pngs = {fname: _png(fig, dpi) for fname, fig in figs.items()}
    return _clean(data), pngs, time.perf_counter() - t0


# ---------------------------------------------------------------------------
# HTML view model
# ---------------------------------------------------------------------------

def _table(tid, caption, header, rows):
    return {"id": tid, "caption": caption, "header": header, "rows": rows}


def _ok(section):
    return isinstance(section, dict) and section.get("available", True) is not False


def _summary(results) -> dict:
    """Headline numbers derived from the sections (None where a section is missing)."""
    out = {}
    st = results.get("step_table")
    if _ok(st):
        rows = st["linear"]["rows"]

        def worst(key, dofs):
            vals = [abs(r[key]) for r in rows if r["dof"] in dofs and r[key] is not None]
            return max(vals) if vals else None

        main = ("z1", "z2", "z3", "theta")
        out["table_5_3_max_rel_dev_settling"] = worst("settling_time_rel_dev", main)
        out["table_5_3_max_rel_dev_overshoot"] = worst("overshoot_rel_dev", main)
        out["table_5_3_y1_max_rel_dev_settling"] = worst("settling_time_rel_dev", ("y1",))
        out["table_5_3_y1_max_rel_dev_overshoot"] = worst("overshoot_rel_dev", ("y1",))
    fr = results.get("modal")
    if _ok(fr):
        osc = [m for m in fr["modes"] if m["oscillatory"]]
        out["lowest_oscillatory_mode_hz"] = min(m["natural_frequency_hz"] for m in osc) \
            if osc else None
    ff = results.get("feedforward")
    if _ok(ff):
        out["feedforward_peak_torque"] = max(r["peak_torque"] for r in ff["rows"])
        out["feedforward_within_limit"] = all(r["within_limit"] for r in ff["rows"])
    cmp = results.get("comparison")
    if _ok(cmp):
        dev = cmp["deviations"]
        out["theta_max_dev_thesis_linear"] = dev["linear"]["theta"]["max_abs"]
        out["theta_max_dev_jacobian"] = dev["jacobian"]["theta"]["max_abs"]
    mc = results.get("montecarlo")
    if _ok(mc):
        fe = mc["summary"]["final_errors"]["theta"]
        vals = [abs(v) for v in (fe["min"], fe["max"]) if v is not None]
        out["montecarlo_patients"] = mc["n"]
        out["montecarlo_run_time_s"] = mc["run_time_s"]
        out["montecarlo_max_final_theta_error"] = max(vals) if vals else None
        out["montecarlo_peak_torque"] = mc["summary"]["peak_torque"]["max"]
        out["montecarlo_diverged"] = mc["summary"]["counts"].get("diverged", 0)
    return out


_SUMMARY_ROWS = (
    ("table_5_3_max_rel_dev_settling", "Table 5.3 (linear, z1, z2, z3, θ): largest |relative "
     "deviation| of the settling time from the thesis", "-"),
    ("table_5_3_max_rel_dev_overshoot", "… of the overshoot", "-"),
    ("table_5_3_y1_max_rel_dev_settling", "Table 5.3, y1 (does not reproduce): largest |relative "
     "deviation| of the settling time", "-"),
    ("table_5_3_y1_max_rel_dev_overshoot", "… of the y1 overshoot", "-"),
    ("lowest_oscillatory_mode_hz", "lowest oscillatory mode", "Hz"),
    ("feedforward_peak_torque", "largest feedforward peak torque, z0 = 5–25 cm", "N·m"),
    ("feedforward_within_limit", "within the 60 N·m limit", ""),
    ("theta_max_dev_thesis_linear", "elbow angle: max deviation of the thesis's linear model "
     "from the nonlinear one (z0 = 15 cm)", "rad"),
    ("theta_max_dev_jacobian", "… of the Jacobian linearization at the true equilibrium", "rad"),
    ("montecarlo_patients", "Monte Carlo patients", ""),
    ("montecarlo_run_time_s", "Monte Carlo run time", "s"),
    ("montecarlo_max_final_theta_error", "largest final elbow-angle error", "rad"),
    ("montecarlo_peak_torque", "largest applied peak torque", "N·m"),
    ("montecarlo_diverged", "diverged patients", ""),
    ("elapsed_s", "report computation time", "s"),
)


def _view_summary(R, T):
    rows = []
    for key, label, unit in _SUMMARY_ROWS:
        if key == "elapsed_s":
            rows.append([T.text(label), T.num("elapsed_s", 3), T.text(unit)])
        elif key in R["summary"]:
            rows.append([T.text(label), T.num(f"summary.{key}", 3), T.text(unit)])
    return [_table("table-summary", "Headline numbers", ["quantity", "value", "unit"], rows)]


def _view_parameters(R, T):
    rows = []
    for name, v in R["parameters"]["values"].items():
        k = f"parameters.values.{name}"
        rows.append([T.text(name), T.num(f"{k}.value", 10), T.text(v["unit"]),
                     T.num(f"{k}.table_5_2", 10), T.text(v["description"])])
    return [_table("table-parameters", "Parameters (Table 5.2 and the list of symbols)",
                   ["name", "value", "unit", "Table 5.2", "description"], rows)]


def _view_modal(R, T):
    rows = []
    for i, m in enumerate(R["modal"]["modes"]):
        k = f"modal.modes.{i}"
        rows.append([T.text(i + 1), T.num(f"{k}.natural_frequency_hz"),
                     T.num(f"{k}.damping_ratio"), T.num(f"{k}.damped_frequency_hz"),
                     T.text("pair" if m["oscillatory"] else "real"),
                     T.text(m["dominant_dof"]),
                     T.num(f"{k}.participation.{m['dominant_dof']}", 3)])
    return [_table("table-modal", "Modes of the linear model (control.damp)",
                   ["mode", "f_n [Hz]", "ζ [-]", "f_d [Hz]", "pole", "dominant DOF",
                    "energy share [-]"], rows)]


def _view_step_table(R, T):
    out = []
    for model in ("linear", "nonlinear"):
        rows = []
        for i, r in enumerate(R["step_table"][model]["rows"]):
            k = f"step_table.{model}.rows.{i}"
            rows.append([T.num(f"{k}.z0"), T.text(_DOF_LABELS[r["dof"]]),
                         T.num(f"{k}.settling_time"), T.num(f"{k}.thesis_settling_time"),
                         T.num(f"{k}.settling_time_rel_dev", 3),
                         T.num(f"{k}.overshoot"), T.num(f"{k}.thesis_overshoot"),
                         T.num(f"{k}.overshoot_rel_dev", 3)])
        out.append(_table(f"table-step-{model}",
                          f"Table 5.3, {model} model, definition "
                          f"'{R['step_table']['definition']}', beside the thesis",
                          ["z0 [m]", "DOF", "settling [s]", "thesis [s]", "rel. dev. [-]",
                           "overshoot [%]", "thesis [%]", "rel. dev. [-]"], rows))
    return out


def _view_frequency(R, T):
    out = []
    for src, label in (("from_z0", "z0"), ("from_T", "T")):
        rows = []
        for d in DOFS:
            k = f"frequency.{src}.{d}"
            res = R["frequency"][src][d]["resonant"]
            rows.append([T.text(d), T.num(f"{k}.dc_gain"),
                         T.num(f"{k}.peak_gain") if res else T.text("= DC (no resonance)"),
                         T.num(f"{k}.peak_frequency_hz") if res else T.text("–"),
                         T.num(f"{k}.relative_degree"),
                         T.text(R["frequency"][src][d]["unit"])])
        cap = ("Transmissibility z0 → DOF (ż0 = s·z0 folded in)" if label == "z0"
               else "Response to the elbow torque T → DOF")
        out.append(_table(f"table-frequency-{label}", cap,
                          ["DOF", "DC gain", "peak gain", "peak at [Hz]", "relative degree",
                           "unit"], rows))
    return out


def _view_feedforward(R, T):
    rows = []
    for i, _ in enumerate(R["feedforward"]["rows"]):
        k = f"feedforward.rows.{i}"
        rows.append([T.num(f"{k}.z0"), T.num(f"{k}.peak_torque"), T.num(f"{k}.peak_time"),
                     T.num(f"{k}.initial_torque"), T.num(f"{k}.final_torque"),
                     T.num(f"{k}.limit"), T.num(f"{k}.within_limit")])
    return [_table("table-feedforward", "Feedforward elbow torque, linear design (eq. 4.19)",
                   ["z0 [m]", "peak |T| [N·m]", "at [s]", "T(0) [N·m]", "T(1 s) [N·m]",
                    "limit [N·m]", "within limit"], rows)]


def _view_tracking(R, T):
    rows = []
    for i, run in enumerate(R["tracking"]["runs"]):
        for d in DOFS:
            k = f"tracking.runs.{i}.errors.{d}"
            rows.append([T.text(run["design"]), T.text(run["model"]), T.text(d),
                         T.num(f"{k}.at_0_35s"), T.num(f"{k}.at_1s"),
                         T.num(f"{k}.max_after_0_35s"), T.text(DOF_UNITS[d])])
    return [_table("table-tracking",
                   f"Tracking errors (simulated − reference), z0 = {R['tracking']['z0']} m",
                   ["design", "arm", "DOF", "at 0.35 s", "at 1 s", "max after 0.35 s",
                    "unit"], rows)]


def _view_comparison(R, T):
    rows = []
    for d in DOFS:
        a, b = f"comparison.deviations.linear.{d}", f"comparison.deviations.jacobian.{d}"
        rows.append([T.text(d), T.num(f"{a}.amplitude"), T.num(f"{a}.max_abs"),
                     T.num(f"{a}.rms"), T.num(f"{a}.max_rel"), T.num(f"{b}.max_abs"),
                     T.num(f"{b}.rms"), T.num(f"{b}.max_rel"), T.text(DOF_UNITS[d])])
    eq_rows = []
    for model in R["comparison"]["models"]:
        for which in ("initial", "final"):
            eq_rows.append([T.text(model), T.text(which)]
                           + [T.num(f"comparison.{which}.{model}.{d}", 6) for d in DOFS])
    return [_table("table-comparison",
                   f"Deviation from the nonlinear model, z0 = {R['comparison']['z0']} m: "
                   "(a) thesis linear model, (b) Jacobian at the true equilibrium",
                   ["DOF", "amplitude", "(a) max", "(a) RMS", "(a) max/amp.", "(b) max",
                    "(b) RMS", "(b) max/amp.", "unit"], rows),
            _table("table-comparison-equilibria",
                   "Initial (under z0) and final (unforced) equilibrium of each model "
                   "[m, rad; θ from θ̃]",
                   ["model", "state"] + list(DOFS), eq_rows)]


def _view_montecarlo(R, T):
    s = R["montecarlo"]["summary"]
    rows = []
    for d in DOFS:
        k = f"montecarlo.summary.final_errors.{d}"
        rows.append([T.text(d)] + [T.num(f"{k}.{c}") for c in
                                   ("mean", "std", "min", "max", "p1", "p99")]
                    + [T.text(DOF_UNITS[d])])
    k = "montecarlo.summary.final_torque_error"
    rows.append([T.text("torque error")] + [T.num(f"{k}.{c}") for c in
                                            ("mean", "std", "min", "max", "p1", "p99")]
                + [T.text("N·m")])
    t1 = _table("table-montecarlo-final", "Final errors at t_final over the ok patients",
                ["channel", "mean", "std", "min", "max", "p1", "p99", "unit"], rows)
    rows2 = [[T.text("patients"), T.num("montecarlo.n")],
             [T.text("seed"), T.num("montecarlo.seed")],
             [T.text("run time [s]"), T.num("montecarlo.run_time_s")]]
    for k in ("model", "feedforward", "dispersion", "distribution", "z0_range", "t_final"):
        if k in s.get("settings", {}):
            v = s["settings"][k]
            rows2.append([T.text(k), T.text(v) if not isinstance(v, (int, float))
                          or isinstance(v, bool) else T.num(f"montecarlo.summary.settings.{k}")])
    rows2 += [[T.text(f"status {k}"), T.num(f"montecarlo.summary.counts.{k}")]
              for k in s["counts"]]
    rows2 += [[T.text("peak |T| max [N·m]"), T.num("montecarlo.summary.peak_torque.max")],
              [T.text("peak |T| p99 [N·m]"), T.num("montecarlo.summary.peak_torque.p99")],
              [T.text("patients above the torque limit"),
               T.num("montecarlo.summary.peak_torque.above_limit")]]
    t2 = _table("table-montecarlo-run", "Monte Carlo run", ["quantity", "value"], rows2)
    rows3 = [[T.text(ch), T.num(f"montecarlo.summary.settling_time.{ch}.max"),
              T.num(f"montecarlo.summary.settling_time.{ch}.p99")]
             for ch in s["settling_time"] if ch != "band"]
    t3 = _table("table-montecarlo-settling",
                "Settling time of the errors (band "
                f"{_fmt(s['settling_time'].get('band'))} of the peak deviation)",
                ["channel", "max [s]", "p99 [s]"], rows3)
    return [t1, t2, t3]


def _view_provenance(R, T):
    rows = [[T.text(k), T.text(v)] for k, v in R["provenance"].items()
            if not isinstance(v, dict)]
    rows += [[T.text(f"version of {k}"), T.text(v)]
             for k, v in R["provenance"]["versions"].items()]
    return [_table("table-provenance", "Provenance", ["item", "value"], rows)]


_VIEWS = {"summary": _view_summary, "parameters": _view_parameters, "modal": _view_modal,
          "step_table": _view_step_table, "frequency": _view_frequency,
          "feedforward": _view_feedforward, "tracking": _view_tracking,
          "comparison": _view_comparison, "montecarlo": _view_montecarlo,
          "provenance": _view_provenance}

_TEXT = {
    "parameters": "The fifteen design parameters of Table 5.2 and the constants of the list "
                  "of symbols, SI units (angles in rad).",
    "modal": "Natural frequencies and damping ratios of the thesis's linear model "
             "(eq. 3.50); the dominant DOF carries the largest share of M_ii·|v_i|² of the "
             "mode's eigenvector (armctl.modal_table).",
    "step_table": "The Table 5.3 scenario: the arm rests in its equilibrium under z0 "
                  "(eq. 3.51), the excitation is removed at t = 0 and the arm settles to its "
                  "unforced equilibrium (eq. 3.52); metrics of the absolute displacements. "
                  "Relative deviation = (armctl − thesis) / thesis.",
    "frequency": "Transfer functions of the linear model: base excitation z0 (with ż0 = s·z0) "
                 "and elbow torque T to each DOF. DC gains are the static sensitivities of "
                 "eq. (3.51).",
    "feedforward": "Eight-term exponential references from the z0 equilibrium to the unforced "
                   "one and the analytic feedforward elbow torque (linear design).",
    "tracking": "The feedforward torque applied open loop at z0 = 15 cm: linear design on the "
                "linear arm (the thesis), the same torque on the nonlinear arm, and the "
                "nonlinear design on the nonlinear arm.",
    "comparison": "Section 5.2, Figs. 5.1–5.5: free response at z0 = 15 cm of (a) the "
                  "thesis's linear model, (b) the Jacobian linearization about the nonlinear "
                  "equilibrium, (c) the nonlinear model (docs/linear-vs-nonlinear.md).",
    "montecarlo": "Random patients (section 5.5: parameters ±6 %, z0 from 5 to 25 cm) under "
                  "the feedforward torque designed for the nominal arm, applied open loop "
                  "(armctl.monte_carlo defaults; settings in the table).",
    "provenance": "",
    "summary": "The main results at a glance; each links to its section below.",
}


def report_context(results: dict, figures: dict) -> dict:
    """The template's view of ``results``: sections with tables and figures.

    Parameters
    ----------
    results : dict
        The content of ``results.json``.
    figures : dict of str to (section, bytes)
        PNG data per figure name.

    Returns
    -------
    dict
        ``{"title", "generated", "sections": [...]}`` for
        ``templates/report.html.j2``.
    """
    T = _Tables(results)
    sections = []
    for name in SECTIONS:
        data = results.get(name)
        title = {"summary": "summary", "provenance": "provenance"}.get(name) or \
            _SECTION_FUNCS[name][1]
        sec = {"id": name, "title": title,
               "text": _TEXT[name], "tables": [], "figures": [], "available": True}
        if name == "step_table" and isinstance(data, dict) and "definition_text" in data:
            sec["text"] += f" Step-metric definition '{data['definition']}': " \
                           f"{data['definition_text']}."
        if isinstance(data, dict) and data.get("available") is False:
            sec["available"] = False
            sec["reason"] = data.get("reason", "")
        else:
            sec["tables"] = _VIEWS[name](results, T)
            for fname, (fsec, png) in figures.items():
                if fsec == name:
                    sec["figures"].append({"name": fname, "file": f"figures/{fname}.png",
                                           "data": base64.b64encode(png).decode("ascii")})
        sections.append(sec)
    prov = results["provenance"]
    return {"title": "armctl report", "generated": prov["date"], "sections": sections,
            "params_label": prov["parameter_source"], "version": prov["versions"]["armctl"]}


def _render(context: dict) -> str:
    try:
        import jinja2
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError("armctl report needs Jinja2: pip install 'armctl[report]'") from exc
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("armctl", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    return env.get_template("report.html.j2").render(**context)


# ---------------------------------------------------------------------------
# the build
# ---------------------------------------------------------------------------

def _is_report_dir(path: Path) -> bool:
    if not path.exists():
        return True
    if not path.is_dir():
        return False
    entries = list(path.iterdir())
    if not entries:
        return True
    try:
        data = json.loads((path / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "armctl_report" in data


def build_report(p: ArmParameters | None = None, out="armctl-report", *, patients: int = 1000,
                 seed: int = 0, params_file=None, z0: Sequence[float] = (0.05, 0.15, 0.25),
                 sections: Sequence[str] | None = None, dpi: int = 90, parallel: bool = True,
                 progress: Callable[[str], None] | None = None) -> Report:
    """Run every analysis on ``p`` and write the report to ``out``.

    Parameters
    ----------
    p : ArmParameters, optional
        Arm parameters; default: ``params_file`` if given, else Table 5.2.
    out : path-like, default "armctl-report"
        Report directory. Replaced as a whole (a previous armctl report there
        is overwritten; any other non-empty directory is refused).
    patients : int, default 1000
        Monte Carlo patients (thesis: 1000).
    seed : int, default 0
        Monte Carlo root seed.
    params_file : path-like, optional
        TOML parameter file (:meth:`ArmParameters.load`); its SHA-256 goes
        into the provenance.
    z0 : sequence of float, default (0.05, 0.15, 0.25)
        Excitations of Table 5.3 and of the feedforward section [m].
    sections : sequence of str, optional
        Compute only these of :data:`SECTIONS` (not "summary" and
        "provenance", which are always written; the rest are marked "not
        computed"); all by default.
    dpi : int, default 90
        Resolution of the PNG figures.
    parallel : bool, default True
        Run the nonlinear tracking runs in a second (forked) process while
        the others are computed; one process where fork is unavailable or the
        caller runs other threads. The results do not depend on it.
    progress : callable, optional
        Called with one line of text per step (the CLI prints it on stderr).

    Returns
    -------
    Report

    Raises
    ------
    ValueError
        For ``patients < 1``, a bad seed, an unknown section, or an ``out``
        that exists and is not an armctl report directory.

    Notes
    -----
    A section whose module fails (e.g. missing from an older install) is
    written as ``{"available": false, "reason": ...}`` in results.json and
    "not available" in the page, and the build goes on; the CLI exits
    non-zero in that case.
    """
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)
    if isinstance(patients, bool) or not isinstance(patients, (int, np.integer)) or patients < 1:
        raise ValueError(f"patients must be an integer >= 1, got {patients!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    wanted = list(_SECTION_FUNCS) if sections is None else list(sections)
    for s in wanted:
        if s not in _SECTION_FUNCS:
            raise ValueError(f"unknown section {s!r}; choose from {list(_SECTION_FUNCS)}")
    z0 = tuple(float(z) for z in z0)
    if not z0 or not all(math.isfinite(z) for z in z0):
        raise ValueError(f"z0 must be finite values [m], got {z0!r}")
    try:
        import jinja2  # noqa: F401 - fail before the computations, not after
    except ImportError as exc:
        raise RuntimeError("armctl report needs Jinja2: pip install 'armctl[report]'") from exc
    out = check_output_path(out, "out", directory=True)
    if not _is_report_dir(out):
        raise ValueError(f"out={str(out)!r} exists and is not an armctl report directory; "
                         "choose another --out")

    file_hash = None
    if params_file is not None:
        data = Path(params_file).read_bytes()
        file_hash = _sha256_bytes(data)
        if p is None:
            p = ArmParameters.load(params_file)
        source = f"{params_file}"
    else:
        source = "Table 5.2 (built-in)" if p is None or p == ArmParameters.thesis() \
            else "ArmParameters given to build_report"
    p = ArmParameters.thesis() if p is None else p
    if not isinstance(p, ArmParameters):
        raise TypeError(f"p must be ArmParameters, got {type(p).__name__}")

    ctx = {"z0": z0, "patients": int(patients), "seed": int(seed),
           "parameter_source": source}
    results = {"armctl_report": _REPORT_FORMAT}
    figures: dict[str, tuple[str, bytes]] = {}
    timings = {}
    n_steps = len(_SECTION_FUNCS) + 1
    order = list(_SECTION_FUNCS)
    titles = {name: title for name, (_, title) in _SECTION_FUNCS.items()}

    # The nonlinear tracking runs are the slowest part: start them in a second
    # process (2 cores) while the rest is computed here.
    pool, futures = None, {}
    background = [s for s in _BACKGROUND if s in wanted] if parallel else []
    if background:
        import multiprocessing as mp
        import threading

        # fork, and only from a single-threaded process: a forked child inherits
        # no lock held by another thread, and unlike spawn it does not re-run
        # the caller's unguarded script. Elsewhere everything runs here.
        if "fork" not in mp.get_all_start_methods() or threading.active_count() > 1:
            say("      (one process: fork unavailable or other threads running)")
            background = []
    if background:
        try:
            import concurrent.futures as cf

            pool = cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork"))
            for name in background:
                futures[name] = pool.submit(_run_section, name, p, ctx, dpi, True)
                say(f"[{order.index(name) + 1}/{n_steps}] {titles[name]}: started in a "
                    "background process")
        except (OSError, ImportError, ValueError, NotImplementedError) as exc:
            say(f"      no background process ({exc}); running everything here")
            pool, futures = None, {}

    def record(name, outcome):
        if isinstance(outcome, BaseException):
            results[name] = {"available": False,
                             "reason": f"not available: {type(outcome).__name__}: {outcome}"}
            say(f"      {titles[name]}: NOT AVAILABLE ({type(outcome).__name__}: {outcome})")
            return
        data, pngs, elapsed = outcome
        results[name] = data
        for fname, png in pngs.items():
            figures[fname] = (name, png)
        timings[name] = elapsed
        say(f"      {titles[name]}: done in {elapsed:.1f} s")

    try:
        for i, name in enumerate(order, 1):
            if name not in wanted:
                results[name] = {"available": False, "computed": False,
                                 "reason": "not computed (not among the selected sections)"}
                continue
            if name in futures:
                continue
            say(f"[{i}/{n_steps}] {titles[name]} ...")
            try:
                outcome = _run_section(name, p, ctx, dpi)
            except _UNAVAILABLE as exc:
                outcome = exc
            record(name, outcome)
        for name, fut in futures.items():
            say(f"      waiting for {titles[name]} ...")
            try:
                outcome = fut.result()
            except _UNAVAILABLE as exc:
                outcome = exc
            record(name, outcome)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    results = {k: results[k] for k in ["armctl_report"] + [s for s in order if s in results]}
    results["summary"] = _clean(_summary(results))

    params_canonical = json.dumps(p.to_dict(), sort_keys=True).encode()
    results["provenance"] = {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "parameter_source": source,
        "parameter_file_sha256": file_hash,
        "parameters_sha256": _sha256_bytes(params_canonical),
        "seed": int(seed), "patients": int(patients),
        "platform": platform.platform(), "cpu_count": os.cpu_count(),
        "command": " ".join(sys.argv) if sys.argv else "",
        "versions": _versions(),
    }
    results["units"] = {"dofs": dict(DOF_UNITS), "parameters": dict(PARAMETER_UNITS)}
    results["timings_s"] = timings

    say(f"[{n_steps}/{n_steps}] writing {out} ...")
    results["elapsed_s"] = time.perf_counter() - t_start
    html = _render(report_context(results, figures))
    doc = json.dumps(results, indent=1, allow_nan=False, ensure_ascii=False)

    with atomic_dir(out, "out") as tmp:
        (tmp / "figures").mkdir()
        for fname, (_, png) in figures.items():
            (tmp / "figures" / f"{fname}.png").write_bytes(png)
        (tmp / "results.json").write_text(doc + "\n", encoding="utf-8")
        (tmp / "report.html").write_text(html, encoding="utf-8")
    elapsed = time.perf_counter() - t_start
    say(f"wrote {out / 'report.html'} in {elapsed:.1f} s")
    return Report(out=out, html=out / "report.html", json=out / "results.json",
                  figures={f: out / "figures" / f"{f}.png" for f in figures},
                  results=results, elapsed=elapsed)
