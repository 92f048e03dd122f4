"""The report's sections: one :class:`Section` record each, in :data:`REGISTRY`.

A section is one record: its name (the key in ``results.json`` and the page
anchor), title, explanatory text, a ``compute(p, ctx)`` that runs the analysis
and returns ``(data, {figure name: matplotlib figure})``, a ``view(results, T)``
that lays ``data`` out as tables, and optionally headline numbers for the
summary. Adding a section means adding one record to :data:`REGISTRY` (before
"provenance"); nothing else in the report changes. For example::

    def _compute_controllers(p, ctx):
        res = armctl.some_analysis(p, z0=ctx.z0_nominal)   # excitations from ctx
        return res.to_dict(), {"controllers": res.plot().figure}

    def _view_controllers(R, T):
        rows = [[T.text(name), T.num(f"controllers.gains.{name}")]
                for name in R["controllers"]["gains"]]
        return [table("table-controllers", "Controller gains", ["name", "gain"], rows)]

    Section("controllers", "feedback controllers", "What the section shows.",
            _compute_controllers, _view_controllers,
            captions={"controllers": "What the figure shows, under which definition."},
            headlines=(Headline("controllers_best", "best controller", "",
                                lambda d: d["best"]),),
            needs_stable=True)

Rules for ``compute``:

* take the excitations, knots and horizons from ``ctx`` (:class:`ReportContext`),
  never literals, and draw figures with the result objects' own ``.plot()``;
* return plain data (numpy is cleaned by :func:`armctl._io.jsonable`);
* put a flag list under ``data["flags"]`` (made with :func:`flag`) for anything a
  reader must not miss (an unstable or unsettled response, diverged patients):
  the page shows it beside the section and in the banner at the top, and the
  CLI exits non-zero.

``view`` builds cells with ``T.num("dotted.json.path")`` (the cell then carries
the path and exact value, so the page's numbers are checked against
``results.json``) and ``T.text(...)``, and tables with :func:`table`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .. import thesis
from ..arms import coordinate
from ..params import ArmParameters
from .control import _LIMIT, compute_controllers, compute_sampled, view_controllers, view_sampled

__all__ = ["FLAG_STATUSES", "Headline", "REGISTRY", "ReportContext", "SECTIONS", "Section",
           "flag", "section", "table"]

#: Statuses a section flag can carry. All but "failed" make ``armctl report``
#: exit :data:`armctl.cli.EXIT_UNSTABLE` (4); "failed" (a section whose
#: computation raised) exits :data:`armctl.cli.EXIT_INCOMPLETE` (5).
FLAG_STATUSES: tuple[str, ...] = ("unstable", "not-settled", "diverged", "no-equilibrium",
                                  "failed")

#: What a section shows in place of a comparison with the thesis for another arm model.
THESIS_ONLY = "thesis model only"


def _thesis_arm(p) -> bool:
    """Whether ``p`` is of the thesis's arm model (Tables 5.2, 5.3 and the Monte Carlo
    claims describe it alone)."""
    return p.model.name == "thesis"


@dataclass(frozen=True)
class ReportContext:
    """What every section may read besides the parameters.

    Attributes
    ----------
    z0 : tuple of float
        Excitations of Table 5.3 and of the feedforward section [m]
        (default :data:`armctl.thesis.TABLE_5_3_Z0`).
    z0_nominal : float
        The excitation of the single-scenario sections (tracking, linear versus
        nonlinear) [m] (default :data:`armctl.thesis.NOMINAL_Z0`).
    knots : tuple of float
        Knot times of the references [s] (default
        :data:`armctl.thesis.THESIS_KNOTS`); the last one is the horizon.
    patients : int
        Monte Carlo patients.
    seed : int
        Monte Carlo root seed.
    parameter_source : str
        Where the parameters came from (shown in the page).
    """

    z0: tuple
    z0_nominal: float
    knots: tuple
    patients: int
    seed: int
    parameter_source: str
    _shared: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def t_final(self) -> float:
        """Horizon of the simulations: the last knot [s]."""
        return float(self.knots[-1])

    def shared(self, name: str, p):
        """The result ``name`` of :data:`SHARED` for ``p``, computed once and then reused.

        Returns ``(result, seconds)``: the wall-clock time of the one
        computation [s]. Sections that read a shared result declare it in
        :attr:`Section.shares`; the build runs them in one process.
        """
        key = (name, p)
        if key not in self._shared:
            t0 = time.perf_counter()
            value = SHARED[name](p, self)
            self._shared[key] = (value, time.perf_counter() - t0)
        return self._shared[key]


@dataclass(frozen=True)
class Headline:
    """One number of the summary table, derived from a section's data.

    ``value(data)`` returns the number (None where it does not exist);
    ``failed(value)``, when given, says the number fails a requirement (the
    summary highlights it).
    """

    key: str
    label: str
    unit: str
    value: Callable[[dict], object]
    failed: Callable[[object], bool] | None = None


@dataclass(frozen=True)
class Section:
    """One section of the report (see the module docstring).

    Attributes
    ----------
    name : str
        Key in ``results.json``, page anchor, ``--sections`` name.
    title : str
        Heading (and progress line).
    text : str or callable
        Paragraph under the heading; a callable gets the section's data.
    compute : callable or None
        ``compute(p, ctx) -> (data, figures)``; None for the two sections the
        build writes itself ("summary", "provenance").
    view : callable
        ``view(results, T) -> list of tables``.
    headlines : tuple of Headline
        Numbers this section contributes to the summary.
    needs_stable : bool
        The section's numbers describe a stable arm: when the linear model
        has a pole in the right half-plane, the section is flagged "unstable".
    background : bool
        Slow: its group of sections is computed first, by the second process.
    shares : tuple of str
        Results of :data:`SHARED` the section reads (``ctx.shared(name, p)``);
        sections sharing one run in the same process, so it is computed once.
    captions : dict of str to str or callable
        Caption of each figure: what it shows and under which definition (a
        callable gets the section's data).
    """

    name: str
    title: str
    text: str | Callable[[dict], str]
    compute: Callable | None
    view: Callable
    headlines: tuple = ()
    needs_stable: bool = False
    background: bool = False
    shares: tuple = ()
    captions: dict = field(default_factory=dict)

    def describe(self, data) -> str:
        """The paragraph under the heading."""
        return self.text(data) if callable(self.text) else self.text

    def caption(self, figure: str, data) -> str:
        """The caption of ``figure`` (its name when the record gives none)."""
        c = self.captions.get(figure, figure)
        return c(data) if callable(c) else c


def flag(status: str, message: str) -> dict:
    """A flag for ``data["flags"]``: ``{"status", "message"}``.

    >>> flag("unstable", "largest pole +48 1/s")
    {'status': 'unstable', 'message': 'largest pole +48 1/s'}
    """
    if status not in FLAG_STATUSES:
        raise ValueError(f"status must be one of {FLAG_STATUSES}, got {status!r}")
    return {"status": status, "message": str(message)}


def table(tid, caption, header, rows) -> dict:
    """A table of the view model: id, caption, header and rows of cells."""
    return {"id": tid, "caption": caption, "header": header, "rows": rows}


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


# ---------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------

def _compute_parameters(p, ctx):
    table_5_2 = ArmParameters.thesis().to_dict()
    values = {}
    for name, value in p.to_dict().items():
        values[name] = {"value": value, "unit": p.UNITS[name],
                        "description": p.model.parameter(name).description,
                        "design": name in p.DESIGN, "table_5_2": table_5_2.get(name)}
    return {"arm": p.model.name, "source": ctx.parameter_source, "values": values,
            "differs_from_table_5_2": [n for n, v in values.items()
                                       if v["value"] != v["table_5_2"]]}, {}


def _view_parameters(R, T):
    rows = []
    for name, v in R["parameters"]["values"].items():
        k = f"parameters.values.{name}"
        rows.append([T.text(name), T.num(f"{k}.value", 10), T.text(v["unit"]),
                     T.num(f"{k}.table_5_2", 10), T.text(v["description"])])
    return [table("table-parameters", "Parameters (Table 5.2 and the list of symbols)",
                  ["name", "value", "unit", "Table 5.2", "description"], rows)]


# ---------------------------------------------------------------------------
# modes
# ---------------------------------------------------------------------------

def _compute_modal(p, ctx):
    from ..frequency import modal_table

    modes = modal_table(p)
    ax = modes.plot()
    return {"model": f"{p.model.name} linear model, eq. (3.50)", "modes": modes.to_dict()}, \
        {"modal_participation": ax.figure}


def _view_modal(R, T):
    rows = []
    for i, m in enumerate(R["modal"]["modes"]):
        k = f"modal.modes.{i}"
        rows.append([T.text(i + 1), *T.nums(k, ("natural_frequency_hz", "damping_ratio",
                                                "damped_frequency_hz")),
                     T.text("pair" if m["oscillatory"] else "real"),
                     T.text(m["dominant_dof"]),
                     T.num(f"{k}.participation.{m['dominant_dof']}", 3)])
    return [table("table-modal", "Modes of the linear model (control.damp)",
                  ["mode", "f_n [Hz]", "ζ [-]", "f_d [Hz]", "pole", "dominant DOF",
                   "energy share [-]"], rows)]


def _lowest_oscillatory(d):
    osc = [m["natural_frequency_hz"] for m in d["modes"] if m["oscillatory"]]
    return min(osc) if osc else None


# ---------------------------------------------------------------------------
# Table 5.3
# ---------------------------------------------------------------------------

def _compute_step_table(p, ctx):
    from ..response import step_table

    definition = thesis.TABLE_5_3_CONVENTION
    out = {"definition": definition,
           "definition_text": ("MATLAB stepinfo(y, t) as documented up to R2021a: "
                               "yinit = 0, yfinal = last sample; settling when "
                               "|y − yfinal| stays below 2 % of its peak; overshoot "
                               "relative to |yfinal| (the thesis's convention, "
                               "docs/reproduction.md)"),
           "z0": list(ctx.z0)}
    figs, flags = {}, []
    if not _thesis_arm(p):
        out["thesis"] = f"Table 5.3: {THESIS_ONLY}"
    for model in ("linear", "nonlinear"):
        tab = step_table(p, z0=ctx.z0, model=model, definition=definition)
        rows, bad = [], {}
        for row in tab.rows:
            d = row.to_dict()
            th = thesis.TABLE_5_3.get(row.z0, {}).get(row.dof) if _thesis_arm(p) else None
            d["thesis_settling_time"], d["thesis_overshoot"] = th or (None, None)
            for k in ("settling_time", "overshoot"):
                ours, ref = d.get(k), d[f"thesis_{k}"]
                d[f"{k}_rel_dev"] = (ours - ref) / ref if _finite(ours) and ref else None
            status = d.get("status")
            if status in (None, "ok", "settled") and not _finite(d.get("settling_time")):
                status = "not settled"
            if status not in (None, "ok", "settled"):
                bad.setdefault(str(status), []).append(f"{row.dof} at {row.z0:g} m")
            rows.append(d)
        for status, which in bad.items():  # one flag per model and status
            flags.append(flag("not-settled" if "settl" in status else "unstable",
                              f"{model} model: {len(which)} of {len(rows)} responses "
                              f"{status} ({', '.join(which)})"))
        out[model] = {"rows": rows}
        if model == "linear":
            axes = tab.plot()
            figs["step_responses"] = np.asarray(axes).ravel()[0].figure
    out["flags"] = flags
    return out, figs


def _step_table_text(data):
    text = ("The Table 5.3 scenario: the arm rests in its equilibrium under z0 (eq. 3.51), "
            "the excitation is removed at t = 0 and the arm settles to its unforced "
            "equilibrium (eq. 3.52); metrics of the absolute displacements. Relative "
            "deviation = (armctl − thesis) / thesis; the thesis column is "
            "armctl.thesis.TABLE_5_3.")
    if isinstance(data, dict) and "definition_text" in data:
        text += f" Step-metric definition '{data['definition']}': {data['definition_text']}."
    if isinstance(data, dict) and "thesis" in data:
        text += f" The thesis columns: {data['thesis']}."
    return text


def _view_step_table(R, T):
    out = []
    for model in ("linear", "nonlinear"):
        rows = []
        for i, r in enumerate(R["step_table"][model]["rows"]):
            k = f"step_table.{model}.rows.{i}"
            rows.append([T.num(f"{k}.z0"), T.text(coordinate(r["dof"]).label),
                         *T.nums(k, ("settling_time", "thesis_settling_time")),
                         T.num(f"{k}.settling_time_rel_dev", 3),
                         *T.nums(k, ("overshoot", "thesis_overshoot")),
                         T.num(f"{k}.overshoot_rel_dev", 3)])
        out.append(table(f"table-step-{model}",
                         f"Table 5.3, {model} model, definition "
                         f"'{R['step_table']['definition']}', beside the thesis",
                         ["z0 [m]", "DOF", "settling [s]", "thesis [s]", "rel. dev. [-]",
                          "overshoot [%]", "thesis [%]", "rel. dev. [-]"], rows))
    return out


def _worst(key, dofs):
    def value(d):
        vals = [abs(r[key]) for r in d["linear"]["rows"]
                if r["dof"] in dofs and r.get(key) is not None]
        return max(vals) if vals else None
    return value


_MAIN_DOFS = ("z1", "z2", "z3", "theta")

# ---------------------------------------------------------------------------
# transmissibility
# ---------------------------------------------------------------------------


def _compute_frequency(p, ctx):
    from ..frequency import transmissibility

    tr = transmissibility(p)
    figs = {}
    cplt = tr.plot("z0", omega_num=400)
    cplt.figure.set_size_inches(7.5, 6)
    figs["bode_transmissibility"] = cplt.figure
    cplt = tr.plot("T", dofs=["theta"], omega_num=400)
    cplt.figure.set_size_inches(7.5, 5)
    figs["bode_torque_theta"] = cplt.figure
    return tr.to_dict(), figs


def _view_frequency(R, T):
    out = []
    for src, label in (("from_z0", "z0"), ("from_T", "T")):
        rows = []
        for d, v in R["frequency"][src].items():
            k, res = f"frequency.{src}.{d}", v["resonant"]
            rows.append([T.text(d), T.num(f"{k}.dc_gain"),
                         T.num(f"{k}.peak_gain") if res else T.text("= DC (no resonance)"),
                         T.num(f"{k}.peak_frequency_hz") if res else T.text("–"),
                         T.num(f"{k}.relative_degree"), T.text(v["unit"])])
        cap = ("Transmissibility z0 → DOF (ż0 = s·z0 folded in)" if label == "z0"
               else "Response to the elbow torque T → DOF")
        out.append(table(f"table-frequency-{label}", cap,
                         ["DOF", "DC gain", "peak gain", "peak at [Hz]", "relative degree",
                          "unit"], rows))
    return out


# ---------------------------------------------------------------------------
# references and feedforward torque
# ---------------------------------------------------------------------------

def _compute_feedforward(p, ctx):
    import matplotlib.pyplot as plt

    from ..feedforward import feedforward_torque
    from ..trajectory import reference_trajectories

    t = np.linspace(ctx.knots[0], ctx.t_final, 1001)
    rows, dofs = [], p.model.dofs
    fig, grid = plt.subplots(-(-(len(dofs) + 1) // 2), 2, figsize=(8.5, 8), sharex=True)
    grid = grid.ravel()
    for ax in grid[len(dofs) + 1:]:
        ax.axis("off")
    for j, z0 in enumerate(ctx.z0):
        refs = reference_trajectories(p, z0=z0, knots=ctx.knots)
        ff = feedforward_torque(p, refs, t)
        rows.append({"z0": z0, "peak_torque": ff.peak, "peak_time": ff.peak_time,
                     "initial_torque": float(ff.torque[0]), "final_torque": float(ff.torque[-1]),
                     "limit": ff.limit, "within_limit": bool(ff.within_limit),
                     "initial": dict(zip(dofs, refs.initial.tolist(), strict=True)),
                     "final": dict(zip(dofs, refs.final.tolist(), strict=True))})
        label = f"z0 = {100 * z0:g} cm"
        refs.plot(t, axes=grid[:len(dofs)], label=label, color=f"C{j}")
        ff.plot(ax=grid[len(dofs)], label=label, color=f"C{j}", show_limit=False)
    grid[0].legend(fontsize=7)
    grid[len(dofs) - 1].set_xlabel("t [s]")
    fig.suptitle("Reference trajectories (eqs. 4.3–4.7) and feedforward torque (eq. 4.19), "
                 "linear design")
    fig.tight_layout()
    return {"design": "linear (eqs. 4.18/4.19)", "knots_s": list(ctx.knots),
            "rows": rows}, {"references_torque": fig}


def _view_feedforward(R, T):
    rows = [T.nums(f"feedforward.rows.{i}", ("z0", "peak_torque", "peak_time",
                                             "initial_torque", "final_torque", "limit",
                                             "within_limit"))
            for i, _ in enumerate(R["feedforward"]["rows"])]
    return [table("table-feedforward", "Feedforward elbow torque, linear design (eq. 4.19)",
                  ["z0 [m]", "peak |T| [N·m]", "at [s]", "T(0) [N·m]", "T(t_final) [N·m]",
                   "limit [N·m]", "within limit"], rows)]


# ---------------------------------------------------------------------------
# tracking
# ---------------------------------------------------------------------------

_TRACKING_CONFIGS = (("linear", "linear"), ("linear", "nonlinear"), ("nonlinear", "nonlinear"))


def _compute_tracking(p, ctx):
    from ..tracking import track

    z0, dofs = ctx.z0_nominal, p.model.dofs
    runs, figs, flags = [], {}, []
    for design, model in _TRACKING_CONFIGS:
        res = track(p, z0=z0, model=model, t_final=ctx.t_final, knots=ctx.knots,
                    feedforward=design)
        e_knot, e_end = res.error_at(ctx.knots[1]), res.error_at(ctx.t_final)
        emax = res.max_error(ctx.knots[1])
        status = getattr(res, "status", None)
        runs.append({"design": design, "model": model, "z0": z0, "status": status,
                     "peak_torque": float(res.feedforward.peak),
                     "within_limit": bool(res.feedforward.within_limit),
                     "errors": {d: {"at_0_35s": float(e_knot[i]), "at_1s": float(e_end[i]),
                                    "max_after_0_35s": float(emax[i])}
                                for i, d in enumerate(dofs)}})
        if status not in (None, "ok"):
            flags.append(flag("diverged" if "diverg" in str(status) else "unstable",
                              f"{design} design on the {model} arm: track() status "
                              f"{status!r}"))
        elif not np.all(np.isfinite(res.simulated)):
            flags.append(flag("diverged", f"{design} design on the {model} arm: the "
                                          "simulation is not finite"))
        if (design, model) == ("linear", "nonlinear"):
            figs["tracking_linear_design_nonlinear_arm"] = res.plot()
    return {"z0": z0, "runs": runs, "flags": flags}, figs


def _view_tracking(R, T):
    rows, units = [], R["units"]["dofs"]
    for i, run in enumerate(R["tracking"]["runs"]):
        for d in run["errors"]:
            k = f"tracking.runs.{i}.errors.{d}"
            rows.append([T.text(run["design"]), T.text(run["model"]), T.text(d),
                         *T.nums(k, ("at_0_35s", "at_1s", "max_after_0_35s")),
                         T.text(units[d])])
    return [table("table-tracking",
                  f"Tracking errors (simulated − reference), z0 = {R['tracking']['z0']} m",
                  ["design", "arm", "DOF", "at 0.35 s", "at 1 s", "max after 0.35 s",
                   "unit"], rows)]


# ---------------------------------------------------------------------------
# linear versus nonlinear
# ---------------------------------------------------------------------------

def _compute_comparison(p, ctx):
    from ..compare import compare_models

    cmp = compare_models(p, z0=ctx.z0_nominal, t_final=ctx.t_final)
    fig = cmp.plot(t_max=0.3 * ctx.t_final)
    data = cmp.to_dict()
    flags = []
    status = getattr(cmp, "status", None)
    if isinstance(status, dict):
        flags += [flag("unstable", f"model {m}: compare_models() status {s!r}")
                  for m, s in status.items() if s != "ok"]
    elif status not in (None, "ok"):
        flags.append(flag("unstable", f"compare_models() status {status!r}"))
    data["flags"] = flags
    return data, {"linear_vs_nonlinear": fig}


def _view_comparison(R, T):
    rows, units = [], R["units"]["dofs"]
    for d in units:
        a, b = f"comparison.deviations.linear.{d}", f"comparison.deviations.jacobian.{d}"
        rows.append([T.text(d), *T.nums(a, ("amplitude", "max_abs", "rms", "max_rel")),
                     *T.nums(b, ("max_abs", "rms", "max_rel")), T.text(units[d])])
    eq_rows = []
    for model in R["comparison"]["models"]:
        for which in ("initial", "final"):
            eq_rows.append([T.text(model), T.text(which)]
                           + [T.num(f"comparison.{which}.{model}.{d}", 6) for d in units])
    return [table("table-comparison",
                  f"Deviation from the nonlinear model, z0 = {R['comparison']['z0']} m: "
                  "(a) thesis linear model, (b) Jacobian at the true equilibrium",
                  ["DOF", "amplitude", "(a) max", "(a) RMS", "(a) max/amp.", "(b) max",
                   "(b) RMS", "(b) max/amp.", "unit"], rows),
            table("table-comparison-equilibria",
                  "Initial (under z0) and final (unforced) equilibrium of each model "
                  "[m, rad; θ from θ̃]",
                  ["model", "state"] + list(units), eq_rows)]


# ---------------------------------------------------------------------------
# Monte Carlo
# ---------------------------------------------------------------------------

def _open_loop_monte_carlo(p, ctx):
    from ..engine import Engine
    from ..montecarlo import monte_carlo

    return monte_carlo(p, n=ctx.patients, seed=ctx.seed, engine=Engine(quiet=True))


def _compute_montecarlo(p, ctx):
    res, run_time = ctx.shared("monte_carlo", p)
    summ = res.summary().to_dict()
    out = {"n": res.n, "seed": ctx.seed, "run_time_s": run_time,
           "reported_elapsed_s": float(res.elapsed), "summary": summ}
    flags = []
    for status, count in summ.get("counts", {}).items():
        if status != "ok" and count:
            kind = status if status in FLAG_STATUSES else "diverged"
            flags.append(flag(kind, f"{count} of {res.n} patients: {status}"))
    out["flags"] = flags
    figs = {"montecarlo_final": res.plot("final")}
    if res.simulated is not None:
        figs["montecarlo_errors"] = res.plot("errors")
    return out, figs


_STATS = ("mean", "std", "min", "max", "p1", "p99")


def _view_montecarlo(R, T):
    s = R["montecarlo"]["summary"]
    rows, units = [], R["units"]["dofs"]
    for d in units:
        rows.append([T.text(d), *T.nums(f"montecarlo.summary.final_errors.{d}", _STATS),
                     T.text(units[d])])
    rows.append([T.text("torque error"),
                 *T.nums("montecarlo.summary.final_torque_error", _STATS), T.text("N·m")])
    t1 = table("table-montecarlo-final", "Final errors at t_final over the ok patients",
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
    t2 = table("table-montecarlo-run", "Monte Carlo run", ["quantity", "value"], rows2)
    rows3 = [[T.text(ch), T.num(f"montecarlo.summary.settling_time.{ch}.max"),
              T.num(f"montecarlo.summary.settling_time.{ch}.p99")]
             for ch in s["settling_time"] if ch != "band"]
    band = s["settling_time"].get("band")
    t3 = table("table-montecarlo-settling",
               f"Settling time of the errors (band {T.fmt(band)} of the peak deviation)",
               ["channel", "max [s]", "p99 [s]"], rows3)
    return [t1, t2, t3]


def _mc_max_final_theta(d):
    fe = d["summary"]["final_errors"]["theta"]
    vals = [abs(v) for v in (fe["min"], fe["max"]) if v is not None]
    return max(vals) if vals else None


# ---------------------------------------------------------------------------
# requirements and sensitivity (armctl.requirements, armctl.sensitivity)
# ---------------------------------------------------------------------------

def _compute_requirements(p, ctx):
    from ..requirements import THESIS_DESIGN_REQUIREMENTS, THESIS_MC_REQUIREMENTS, check

    c = check(p, THESIS_DESIGN_REQUIREMENTS, z0=ctx.z0)
    mc = ctx.shared("monte_carlo", p)[0]
    yields = {"design": mc.pass_rate(THESIS_DESIGN_REQUIREMENTS).to_dict(),
              "claims": mc.pass_rate(THESIS_MC_REQUIREMENTS).to_dict() if _thesis_arm(p)
              else {"rate": None, "note": THESIS_ONLY}}
    out = {"check": c.to_dict(), "passed": c.passed, "yield": yields}
    flags = []
    for r in c.rows:
        if r.note in ("unstable", "not settled"):
            flags.append(flag("unstable" if r.note == "unstable" else "not-settled",
                              f"{r.requirement} {r.dof} at z0 = {r.z0} m: {r.note}"))
    out["flags"] = flags
    return out, {"requirements": c.plot().figure}


def _view_requirements(R, T):
    rows = []
    for i, r in enumerate(R["requirements"]["check"]["rows"]):
        k = f"requirements.check.rows.{i}"
        rows.append([T.text(r["requirement"]), T.text(r["dof"]),
                     *T.nums(k, ("z0", "value", "bound", "margin")),
                     T.text(r["unit"]), T.text("pass") if r["passed"] else T.fail("FAIL"),
                     T.text(r["note"])])
    t1 = table("table-requirements", "Requirements on the design (eq. 3.54 on the Table 5.3 "
               f"scenario, {_LIMIT}): margin = bound − value",
               ["requirement", "DOF", "z0 [m]", "value", "bound", "margin", "unit", "result",
                "note"], rows)
    rows2, yields = [], R["requirements"]["yield"]
    for key, label in (("design", f"eq. (3.54) + {_LIMIT} on each patient"),
                       ("claims", "the thesis's Monte Carlo claims")):
        k, y = f"requirements.yield.{key}", yields[key]
        if "note" in y:
            rows2.append([T.text(label), T.text(y["note"])] + [T.text("")] * 5)
            continue
        rows2.append([T.text(label), *T.nums(k, ("n_pass", "n")),
                      T.num(f"{k}.rate", fail=_below_one(y["rate"])),
                      *T.nums(k, ("interval.0", "interval.1")), T.text(len(y["diverged"]))])
    t2 = table("table-requirements-yield", "Monte Carlo yield (95 % Clopper–Pearson interval)",
               ["requirements", "patients passing", "patients", "yield", "lower", "upper",
                "diverged"], rows2)
    rows3 = []
    for key in ("design", "claims"):
        for j, r in enumerate(yields[key].get("rows", [])):
            if r["failing"]:
                k = f"requirements.yield.{key}.rows.{j}"
                z = "" if r["z0"] is None else f" z0={r['z0']:g}"
                rows3.append([T.text(key), T.text(f"{r['requirement']} {r['dof']}{z}"),
                              T.num(f"{k}.failing", fail=True),
                              *T.nums(k, ("value", "bound")), T.text(r["unit"])])
    t3 = table("table-requirements-failing", "Requirement rows with failing patients",
               ["set", "requirement", "failing patients", "worst", "bound", "unit"], rows3)
    return [t1, t2, t3]


#: The report's two Sobol analyses: output group -> base sample N. The nonlinear
#: equilibrium's indices are all within the tolerance at N = 2048; the step metrics'
#: would need N of several thousand (the settling time of z1, a discontinuous output,
#: far more), so they run at N = 256 and the table shows the intervals of those that
#: are not resolved. The step metrics first: an unstable sampled arm fails them at once.
SENSITIVITY_N = {"step": 256, "equilibrium": 2048}


def _compute_sensitivity(p, ctx):
    from ..sensitivity import sensitivity

    data = {}
    for group, n in SENSITIVITY_N.items():
        r = sensitivity(p, outputs=group, n=n, z0=ctx.z0_nominal, seed=ctx.seed)
        data[group] = {**r.to_dict(), "top": r.top(3), "verdict": r.verdict,
                       "unresolved_text": {k: r.index_text(*k.split(" / "))
                                           for k in r.unresolved}}
        if group == "step":
            figure = r.plot(outputs=[f"settling time {d}" for d in p.model.dofs], k=6)[0].figure
            figure.subplots_adjust(hspace=0.55)
            for ax in figure.axes:
                ax.set_xlabel("Sobol index [-]", fontsize=8)
    return data, {"sensitivity": figure}


def _view_sensitivity(R, T):
    tables = []
    for group, what in (("equilibrium", "unforced static equilibrium of the nonlinear arm"),
                        ("step", "Table 5.3 step metrics (linear model)")):
        S = R["sensitivity"][group]
        rows = []
        for o, names in S["top"].items():
            for name in names:
                j = S["parameters"].index(name)
                k = f"sensitivity.{group}.indices.{o}"
                cells = [T.text(o), T.text(name)]
                for index in ("S1", "ST"):
                    text = S["unresolved_text"].get(f"{o} / {name} / {index}")
                    if text is not None:     # wider than the tolerance: its interval
                        cells += [T.text(text), T.text("")]
                    else:
                        cells += [T.num(f"{k}.{index}.{j}", 3), T.num(f"{k}.{index}_conf.{j}", 2)]
                rows.append(cells)
        tables.append(table(f"table-sensitivity-{group}",
                            f"Top three parameters per output, {what} (Sobol, N = {S['n']}, "
                            f"{S['evaluations']} evaluations; {S['verdict']})",
                            ["output", "parameter", "S1", "± S1", "ST", "± ST"], rows))
    return tables


def _yield(key):
    return lambda d: d["yield"][key]["rate"]


def _below_one(rate) -> bool:
    return rate is not None and rate < 1.0


# ---------------------------------------------------------------------------
# summary and provenance (written by the build)
# ---------------------------------------------------------------------------

def _view_summary(R, T):
    rows = []
    stab = R["summary"].get("stability")
    if stab:
        rows.append([T.text("largest real part of the linear model's poles"),
                     T.num("summary.stability.models.linear.max_real_pole", 4), T.text("1/s")])
        rows.append([T.text("… of the nonlinear model's Jacobian at its equilibrium"),
                     T.num("summary.stability.models.nonlinear.max_real_pole", 4),
                     T.text("1/s")])
    for sec in REGISTRY:  # noqa: F821 - defined below, read at call time
        for h in sec.headlines:
            if h.key in R["summary"]:
                bad = h.failed is not None and h.failed(R["summary"][h.key])
                rows.append([T.text(h.label + (" — FAILED" if bad else "")),
                             T.num(f"summary.{h.key}", 3, fail=bad), T.text(h.unit)])
    rows.append([T.text("report computation time"), T.num("elapsed_s", 3), T.text("s")])
    return [table("table-summary", "Headline numbers", ["quantity", "value", "unit"], rows)]


def _view_provenance(R, T):
    rows = [[T.text(k), T.text("– (none)" if v is None else v)]
            for k, v in R["provenance"].items() if not isinstance(v, dict)]
    rows += [[T.text(f"version of {k}"), T.text(v)]
             for k, v in R["provenance"]["versions"].items()]
    rows += [[T.text(f"time of section {k} [s]"), T.num(f"timings_s.{k}", 3)]
             for k in R.get("timings_s", {})]
    return [table("table-provenance", "Provenance", ["item", "value"], rows)]


# ---------------------------------------------------------------------------
# the registry
# ---------------------------------------------------------------------------

#: Results more than one section reads, computed once per report
#: (:meth:`ReportContext.shared`): ``compute(p, ctx) -> result``.
SHARED: dict[str, Callable] = {
    # the open-loop Monte Carlo of ctx.patients patients, seed ctx.seed
    "monte_carlo": _open_loop_monte_carlo,
}

#: Every section of the report, in page order. Add a section here (one record).
REGISTRY: tuple[Section, ...] = (
    Section("summary", "summary",
            "The main results at a glance; each links to its section below.",
            None, _view_summary),
    Section("parameters", "parameters (Table 5.2)",
            "The design parameters (Table 5.2's fifteen for the thesis arm) and the "
            "constants of the list of symbols, SI units (angles in rad).",
            _compute_parameters, _view_parameters),
    Section("modal", "modal table",
            "Natural frequencies and damping ratios of the thesis's linear model "
            "(eq. 3.50); the dominant DOF carries the largest share of M_ii·|v_i|² of the "
            "mode's eigenvector (armctl.modal_table).",
            _compute_modal, _view_modal,
            captions={"modal_participation": "Share of each DOF in the kinetic energy "
                      "M_ii·|v_i|² of each mode of the linear model (eq. 3.50); under each "
                      "bar the mode's natural frequency and damping ratio."},
            headlines=(Headline("lowest_oscillatory_mode_hz", "lowest oscillatory mode", "Hz",
                                _lowest_oscillatory),)),
    Section("step_table", "step metrics (Table 5.3)", _step_table_text,
            _compute_step_table, _view_step_table,
            captions={"step_responses": lambda d: (
                "Free response of the linear model (eq. 3.50) after z0 is removed at t = 0, "
                "absolute displacements, over three times the longest settling time; each "
                "legend gives the settling time (ts) and overshoot (OS) under the "
                f"definition '{d['definition']}' (band 2 % of the peak error).")},
            headlines=(
                Headline("table_5_3_max_rel_dev_settling",
                         "Table 5.3 (linear, z1, z2, z3, θ): largest |relative deviation| of "
                         "the settling time from the thesis", "-",
                         _worst("settling_time_rel_dev", _MAIN_DOFS)),
                Headline("table_5_3_max_rel_dev_overshoot", "… of the overshoot", "-",
                         _worst("overshoot_rel_dev", _MAIN_DOFS)),
                Headline("table_5_3_y1_max_rel_dev_settling",
                         "Table 5.3, y1 (does not reproduce): largest |relative deviation| of "
                         "the settling time", "-", _worst("settling_time_rel_dev", ("y1",))),
                Headline("table_5_3_y1_max_rel_dev_overshoot", "… of the y1 overshoot", "-",
                         _worst("overshoot_rel_dev", ("y1",)))),
            needs_stable=True),
    Section("frequency", "transmissibility and Bode plots",
            "Transfer functions of the linear model: base excitation z0 (with ż0 = s·z0) and "
            "elbow torque T to each DOF. DC gains are the static sensitivities of eq. (3.51).",
            _compute_frequency, _view_frequency, needs_stable=True,
            captions={"bode_transmissibility": "Bode plot of the transmissibility z0 → DOF "
                      "of the linear model with ż0 = s·z0 folded in: gain in dB re 1 m/m "
                      "(θ: 1 rad/m), phase on the principal branch at 0.1 Hz.",
                      "bode_torque_theta": "Bode plot of the elbow-angle response to the "
                      "elbow torque θ/T of the linear model, gain in dB re 1 rad/(N·m)."}),
    Section("feedforward", "references and feedforward torque",
            "Eight-term exponential references from the z0 equilibrium to the unforced one "
            "and the analytic feedforward elbow torque (linear design).",
            _compute_feedforward, _view_feedforward,
            captions={"references_torque": "Reference trajectories (eqs. 4.3–4.7) from the "
                      "z0 equilibrium to the unforced one and the feedforward elbow torque "
                      "(eq. 4.19, linear design), one colour per excitation z0."},
            headlines=(
                Headline("feedforward_peak_torque",
                         "largest feedforward peak torque over the excitations", "N·m",
                         lambda d: max(r["peak_torque"] for r in d["rows"])),
                Headline("feedforward_within_limit", f"within the {_LIMIT} limit", "",
                         lambda d: all(r["within_limit"] for r in d["rows"]),
                         failed=lambda v: v is False))),
    Section("tracking", "tracking",
            "The feedforward torque applied open loop at the nominal excitation: linear "
            "design on the linear arm (the thesis), the same torque on the nonlinear arm, and "
            "the nonlinear design on the nonlinear arm.",
            _compute_tracking, _view_tracking, needs_stable=True,
            captions={"tracking_linear_design_nonlinear_arm": lambda d: (
                f"Reference (dashed) and simulated displacements at z0 = {d['z0']:g} m: the "
                "torque designed on the linear model applied open loop to the nonlinear arm "
                "(eq. 3.43); bottom right, that torque.")}),
    Section("comparison", "linear versus nonlinear",
            "Section 5.2, Figs. 5.1–5.5: free response at the nominal excitation of (a) the "
            "thesis's linear model, (b) the Jacobian linearization about the nonlinear "
            "equilibrium, (c) the nonlinear model (docs/linear-vs-nonlinear.md).",
            _compute_comparison, _view_comparison,
            captions={"linear_vs_nonlinear": lambda d: (
                f"Free response at z0 = {d['z0']:g} m of the thesis's linear model, the "
                "Jacobian linearization at the true equilibrium and the nonlinear model "
                "(Figs. 5.1–5.5), over the first 30 % of the horizon.")},
            headlines=(
                Headline("theta_max_dev_thesis_linear",
                         "elbow angle: max deviation of the thesis's linear model from the "
                         "nonlinear one", "rad",
                         lambda d: d["deviations"]["linear"]["theta"]["max_abs"]),
                Headline("theta_max_dev_jacobian",
                         "… of the Jacobian linearization at the true equilibrium", "rad",
                         lambda d: d["deviations"]["jacobian"]["theta"]["max_abs"])),
            needs_stable=True),
    Section("montecarlo", "Monte Carlo",
            "Random patients (section 5.5: parameters ±6 %, z0 from 5 to 25 cm) under the "
            "feedforward torque designed for the nominal arm, applied open loop "
            "(armctl.monte_carlo defaults; settings in the table).",
            _compute_montecarlo, _view_montecarlo,
            captions={"montecarlo_final": "Histograms of the final errors (simulated − "
                      "reference at the horizon) of the ok patients (Figs. 5.31–5.36); dotted: "
                      "smallest and largest; dashed: the value the thesis quotes.",
                      "montecarlo_errors": "Error histories (Figs. 5.25–5.30): the shaded band "
                      "spans the smallest to the largest value over every ok patient at each "
                      "instant; the lines are 50 seeded patients."},
            headlines=(
                Headline("montecarlo_patients", "Monte Carlo patients", "", lambda d: d["n"]),
                Headline("montecarlo_run_time_s", "Monte Carlo run time", "s",
                         lambda d: d["run_time_s"]),
                Headline("montecarlo_max_final_theta_error", "largest final elbow-angle error",
                         "rad", _mc_max_final_theta),
                Headline("montecarlo_peak_torque", "largest applied peak torque", "N·m",
                         lambda d: d["summary"]["peak_torque"]["max"]),
                Headline("montecarlo_diverged", "diverged patients", "",
                         lambda d: d["summary"]["counts"].get("diverged", 0),
                         failed=lambda v: bool(v))),
            needs_stable=True, shares=("monte_carlo",)),
    Section("requirements", "requirements and yield",
            "The design requirements of eq. (3.54) (settling time < 0.1 s and overshoot < 15 % "
            f"on every DOF of the Table 5.3 scenario) and the {_LIMIT} limit checked on the design "
            "(armctl.check), and the yield of a Monte Carlo run: the fraction of patients "
            f"meeting eq. (3.54) + {_LIMIT} on their own Table 5.3 scenario, and the thesis's "
            "Monte Carlo claims (errors settled within 0.25 s, |final θ error| ≤ 4×10⁻³°, "
            f"peak torque ≤ {_LIMIT}), with 95 % Clopper–Pearson intervals "
            "(docs/requirements.md).",
            _compute_requirements, _view_requirements,
            headlines=(
                Headline("requirements_met", f"design meets eq. (3.54) + {_LIMIT}", "",
                         lambda d: d["passed"], failed=lambda v: v is False),
                Headline("requirements_yield_design",
                         f"yield of eq. (3.54) + {_LIMIT} over the patients", "-",
                         _yield("design"), failed=_below_one),
                Headline("requirements_yield_claims",
                         "yield of the thesis's Monte Carlo claims", "-", _yield("claims"),
                         failed=_below_one)),
            captions={"requirements": "Relative margin (bound − value) / bound of each row of "
                      f"eq. (3.54) on the Table 5.3 scenario and of the {_LIMIT} limit, "
                      "checked on the design; red: failed (clipped at −1)."},
            needs_stable=True, background=True, shares=("monte_carlo",)),
    Section("sensitivity", "global sensitivity",
            "Sobol indices (first-order S1, total ST, 95 % intervals) of the nonlinear "
            "arm's static equilibrium and of the Table 5.3 settling times and overshoots at "
            "the nominal excitation to the fifteen design parameters and L, Lg, J, each "
            "varied ±6 %. An index whose interval is wider than the stated tolerance is "
            "shown as not resolved, with its interval (armctl.sensitivity, "
            "docs/requirements.md).",
            _compute_sensitivity, _view_sensitivity, needs_stable=True,
            captions={"sensitivity": "Sobol indices (first-order S1 and total ST, with 95 % "
                      "intervals) of the largest parameters for the Table 5.3 settling time "
                      "of each DOF; grey bars are not resolved within the tolerance."}),
    Section("sampled", "sampled-data controllers: the loop that runs",
            "The laws an exoskeleton can run (armctl.sampled; docs/sampled.md): discrete LQG "
            "(the default output-feedback design), PID and a sliding mode with a reaching "
            "law at 1 kHz with a one-sample computation delay, reading a 17-bit encoder on θ "
            "and a 0.1 mm displacement sensor on y1, through a 2 ms actuator lag and the "
            f"{_LIMIT} saturation, and the open loop, on the Monte Carlo's patients, each "
            "released from its static equilibrium under its z0. One encoder count and the "
            "delay bound the θ error (the counts column).",
            compute_sampled, view_sampled,
            headlines=(Headline("sampled_lqg_p99_theta",
                                "sampled LQG (1 kHz): p99 |final θ error|", "rad",
                                lambda d: next(r["p99_final_theta_error_rad"]
                                               for r in d["rows"]
                                               if r["controller"] == "LQG")),),
            needs_stable=True),
    Section("controllers", "feedback controllers, ideal (future work, section 6.2)",
            "The open-loop feedforward (the thesis) against feedback on the same Monte Carlo "
            "patients (armctl.compare_controllers; docs/control.md), ideal: continuous-time "
            "LQR, LQI, LQG, PID and sliding-mode designs on ideal measurements, with the "
            "margins of the continuous loop (the sampled-data section above has the loop "
            "that runs). One elbow torque removes the "
            "elbow-angle error, not the hand and elbow displacements set by each patient's "
            "springs.",
            compute_controllers, view_controllers,
            captions={"controllers_errors": "Tracking errors of θ [deg] and y1 [mm] of 20 "
                      "seeded patients under the nominal feedforward alone (open loop) and "
                      "with each controller; the same patients in every column."},
            headlines=(
                Headline("controllers_lqi_p99_theta", "LQI (ideal): p99 |final θ error|", "rad",
                         lambda d: d["rows"]["lqi"]["final_errors"]["theta"]["p99"]
                         if "lqi" in d["rows"] else None),
                Headline("controllers_open_loop_p99_theta", "open loop: p99 |final θ error|",
                         "rad", lambda d: d["rows"]["open_loop"]["final_errors"]["theta"]["p99"])),
            needs_stable=True, background=True, shares=("monte_carlo",)),
    Section("provenance", "provenance", "", None, _view_provenance),
)

#: Section names, in page order (``--sections`` takes those with a compute).
SECTIONS: tuple[str, ...] = tuple(s.name for s in REGISTRY)


def section(name: str) -> Section:
    """The record of section ``name``.

    >>> section("modal").title
    'modal table'
    """
    for s in REGISTRY:
        if s.name == name:
            return s
    raise ValueError(f"unknown section {name!r}; choose from {list(SECTIONS)}")
