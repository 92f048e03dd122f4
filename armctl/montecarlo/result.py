"""Results of a Monte Carlo run: per-patient arrays, statistics, figures and files."""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _validate, thesis
from .._display import html_table, text_repr
from .._io import JsonResult, atomic_open, jsonable
from ..arms import arm_model
from ..params import ArmParameters
from ..patients import patient_parameters, unstack_parameters
from .pipeline import STATUSES
from .statistics import STATISTICS, channels, describe

__all__ = ["HistorySample", "MonteCarloResult", "MonteCarloSummary"]

_FORMAT_VERSION = 1
_HISTORY_NAMES = ("reference", "simulated", "torque", "torque_error")


def _wrap(text, width=52):
    import textwrap

    return textwrap.wrap(text, width)
#: Thesis figure of each error history (section 5.5).
_FIGURES = {"z1": ("Fig. 5.25", "hand displacement error"),
            "z2": ("Fig. 5.26", "forearm displacement error"),
            "z3": ("Fig. 5.27", "horizontal elbow displacement error"),
            "y1": ("Fig. 5.28", "vertical elbow displacement error"),
            "theta": ("Fig. 5.29", "elbow angle error")}
#: Display scale and unit of an error by the coordinate's unit.
_SCALE = {"m": (1e3, "mm"), "rad": (180 / math.pi, "deg")}
#: Thesis figure of each final-error histogram (section 5.5).
_FINAL_FIGURES = {"z1": ("Fig. 5.31", "hand z1"), "z2": ("Fig. 5.32", "forearm z2"),
                  "z3": ("Fig. 5.33", "horizontal elbow z3"),
                  "y1": ("Fig. 5.34", "vertical elbow y1"),
                  "theta": ("Fig. 5.35", "elbow angle θ"), "torque": ("Fig. 5.36", "elbow torque")}


@dataclass
class HistorySample:
    """Full histories of a seeded sample of the patients (runs with ``histories=False``).

    Attributes
    ----------
    indices : numpy.ndarray of int, shape (k,)
        Patient indices of the sample (sorted).
    reference, simulated : numpy.ndarray, shape (k, nq, nt)
        Reference and simulated displacements [m, rad].
    torque, torque_error : numpy.ndarray, shape (k, nt)
        Applied torque and torque error [N·m].
    """

    indices: np.ndarray
    reference: np.ndarray
    simulated: np.ndarray
    torque: np.ndarray
    torque_error: np.ndarray

    @property
    def errors(self) -> np.ndarray:
        """``simulated − reference``, shape (k, nq, nt) [m, rad]."""
        return self.simulated - self.reference


@dataclass
class MonteCarloSummary(JsonResult):
    """Statistics of a Monte Carlo run (see :meth:`MonteCarloResult.summary`).

    Attributes
    ----------
    final_errors : dict
        Per DOF: mean, std, min, max, 1st and 99th percentiles of the error
        at ``t_final`` [m or rad] over the "ok" patients.
    final_torque_error : dict
        The same statistics of the torque error at ``t_final`` [N·m].
    peak_torque : dict
        Statistics of the "ok" patients' peak ``|T|`` [N·m]; ``above_limit``
        counts **every** patient whose applied torque exceeds ``limit``
        [N·m] (the torque is applied whatever the patient does), of which
        ``above_limit_diverged`` diverged; ``no_torque`` patients had no
        equilibrium, hence no torque.
    settling_time : dict
        Per channel (DOFs and torque_error): max and 99th percentile over
        the "ok" patients of the settling time [s], and under ``band`` the
        settling threshold used (a fraction of the peak deviation).
    overshoot : dict
        Per channel: max and 99th percentile of the error overshoot [%].
    counts : dict
        Patients per status (:data:`armctl.montecarlo.STATUSES`).
    settings : dict
        The run's settings (seed, model, dispersion, ...).
    problems : dict
        Per non-ok status, the patient indices (all of them) and, for
        "no-equilibrium", the cause of the first ones.
    """

    final_errors: dict
    final_torque_error: dict
    peak_torque: dict
    settling_time: dict
    overshoot: dict
    counts: dict
    settings: dict = field(default_factory=dict)
    problems: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain, JSON-serialisable dictionary (non-finite numbers as None)."""
        return jsonable({"final_errors": self.final_errors,
                         "final_torque_error": self.final_torque_error,
                         "peak_torque": self.peak_torque, "settling_time": self.settling_time,
                         "overshoot": self.overshoot, "counts": self.counts,
                         "settings": self.settings, "problems": self.problems})

    # -- tables: the same rows for text and HTML ---------------------------------
    @property
    def _model(self):
        return arm_model(self.settings.get("arm", "thesis"))

    def _final_rows(self):
        model = self._model
        units = model.dof_units
        rows = [[f"{d} [{units[d]}]"] + [self.final_errors[d][k] for k in STATISTICS]
                for d in model.dofs]
        a = model.actuated
        if units[a] == "rad":
            rows.append([f"{a} [deg]"] + [self.final_errors[a][k] * 180.0 / math.pi
                                          for k in STATISTICS])
        rows.append(["T error [N·m]"] + [self.final_torque_error[k] for k in STATISTICS])
        return rows

    def _settling_rows(self):
        return [[ch, self.settling_time[ch]["max"], self.settling_time[ch]["p99"],
                 self.overshoot[ch]["max"], self.overshoot[ch]["p99"]]
                for ch in channels(self._model)]

    def _headline(self):
        s = self.settings
        return (f"Monte Carlo: {sum(self.counts.values())} patients, model={s.get('model')}, "
                f"feedforward={s.get('feedforward')}, dispersion=±{s.get('dispersion')} "
                f"({s.get('distribution')}), seed={s.get('seed')}")

    def _status_line(self):
        return "status: " + ", ".join(
            f"{k} {v}" + _patients_text(self.problems.get(k, {}).get("patients", []), 10)
            for k, v in self.counts.items())

    def _torque_line(self):
        pk = self.peak_torque
        line = (f"Peak |T| [N·m] (ok patients): max {pk['max']:.4g}, p99 {pk['p99']:.4g}, "
                f"mean {pk['mean']:.4g}; {pk['above_limit']} patient(s) above "
                f"{pk['limit']:g} N·m ({pk['above_limit_diverged']} of them diverged)")
        if pk.get("no_torque"):
            line += f"; {pk['no_torque']} without torque (no equilibrium)"
        return line

    __repr__ = text_repr

    def __str__(self) -> str:
        s = self.settings
        lines = [self._headline(), self._status_line()]
        for cause in self.problems.get("no-equilibrium", {}).get("causes", [])[:5]:
            lines.append(f"  {cause}")
        lines += ["", f"Final errors at t = {s.get('t_final')} s (simulated − reference), "
                  "over the ok patients:",
                  f"{'channel':<14}" + "".join(f"{k:>12}" for k in STATISTICS)]
        for row in self._final_rows():
            lines.append(f"{row[0]:<14}" + "".join(f"{x:>12.3e}" for x in row[1:]))
        lines += ["", self._torque_line(), "",
                  f"Settling time [s] (error within {self.settling_time['band'] * 100:g} "
                  "% of its peak deviation from the final value):",
                  f"{'':<14}{'settling [s]':>20}{'overshoot [%]':>20}",
                  f"{'channel':<14}{'max':>10}{'p99':>10}{'max':>10}{'p99':>10}"]
        for ch, a, b, c, d in self._settling_rows():
            lines.append(f"{ch:<14}{a:>10.4f}{b:>10.4f}{c:>10.3g}{d:>10.3g}")
        lines.append("(overshoot: how far an error crosses its final value after its largest "
                     "excursion, in % of that excursion)")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        s = self.settings
        head = ["channel"] + list(STATISTICS)
        return (html_table(head, self._final_rows(),
                           caption=f"{self._headline()}; {self._status_line()}; final errors "
                                   f"at t = {s.get('t_final')} s over the ok patients")
                + html_table(["channel", "settling max [s]", "settling p99 [s]",
                              "overshoot max [%]", "overshoot p99 [%]"], self._settling_rows(),
                             caption=self._torque_line()))


def _patients_text(idx, k) -> str:
    """`` (patients 3, 7, …)``: the first ``k`` of the patient indices ``idx``; "" if none."""
    if not idx:
        return ""
    shown = ", ".join(str(i) for i in idx[:k]) + (", …" if len(idx) > k else "")
    return f" (patient{'s' if len(idx) > 1 else ''} {shown})"


def _check_settings(settings: dict) -> None:
    """The run's settings as :func:`armctl.monte_carlo` validates them (a loaded file)."""
    from ..patients import DISTRIBUTIONS, _check_options

    if "seed" in settings:
        _validate.check_int("seed", settings["seed"], 0)
    for k, unit in (("t_final", "s"), ("dt", "s"), ("torque_limit", "N·m")):
        if k in settings:
            _validate.positive_float(k, settings[k], unit)
    if "settling_threshold" in settings:
        _validate.fraction("settling_threshold", settings["settling_threshold"])
    if "dispersion" in settings:
        _check_options(settings["dispersion"], settings.get("z0_range", (0.05, 0.25)),
                       settings.get("distribution", DISTRIBUTIONS[0]))


@dataclass
class MonteCarloResult:
    """Outcome of :func:`armctl.monte_carlo`.

    Attributes
    ----------
    nominal : ArmParameters
        Nominal parameters the feedforward was designed from.
    z0 : numpy.ndarray, shape (n,)
        Excitation of each patient before t = 0 [m].
    factors : numpy.ndarray, shape (n, k)
        Scale factors of the k ``model.scaled_parameters`` (the
        patients are ``nominal × factor``, see :attr:`params`).
    timepts : numpy.ndarray, shape (nt,)
        Output times [s].
    reference, simulated : numpy.ndarray, shape (n, nq, nt) or None
        Absolute reference and simulated displacements [m, rad] (None when
        run with ``histories=False``; see :attr:`history_sample`).
    torque : numpy.ndarray, shape (n, nt) or None
        Applied (nominal feedforward) elbow torque [N·m].
    torque_error : numpy.ndarray, shape (n, nt) or None
        Torque the patient's own model needs along the reference minus the
        applied torque [N·m].
    status : numpy.ndarray of str, shape (n,)
        ``"ok"``, ``"diverged"`` or ``"no-equilibrium"``.
    diverged_at : numpy.ndarray, shape (n,)
        First time out of bounds [s] (NaN otherwise).
    final_errors : numpy.ndarray, shape (n, nq)
        Errors at ``t_final`` [m, rad] (NaN without equilibrium).
    final_torque_error : numpy.ndarray, shape (n,)
        Torque error at ``t_final`` [N·m].
    peak_torque : numpy.ndarray, shape (n,)
        Peak ``|torque|`` of each patient [N·m].
    settling_time : numpy.ndarray, shape (n, nq + 1)
        Settling time of each error (the DOFs, then the torque error) [s].
    overshoot : numpy.ndarray, shape (n, nq + 1)
        Overshoot of each error past its final value after its largest
        excursion, in % of that excursion [%].
    settings : dict
        Seed, model, feedforward model, dispersion, distribution, z0 range,
        t_final, dt, torque limit, settling threshold, chunk size, method.
    version : str
        armctl version that produced the run.
    elapsed : float
        Wall-clock time of the run [s].
    history_sample : HistorySample or None
        With ``histories=False``: full histories of a seeded sample of
        patients (for the figures).
    causes : dict
        Patient index → why it has no equilibrium.
    """

    nominal: ArmParameters
    z0: np.ndarray
    factors: np.ndarray
    timepts: np.ndarray
    reference: np.ndarray | None
    simulated: np.ndarray | None
    torque: np.ndarray | None
    torque_error: np.ndarray | None
    status: np.ndarray
    diverged_at: np.ndarray
    final_errors: np.ndarray
    final_torque_error: np.ndarray
    peak_torque: np.ndarray
    settling_time: np.ndarray
    overshoot: np.ndarray
    settings: dict
    version: str
    elapsed: float = float("nan")
    history_sample: HistorySample | None = None
    causes: dict = field(default_factory=dict)
    _patients: list | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def n(self) -> int:
        """Number of patients."""
        return int(self.status.shape[0])

    @property
    def params(self) -> dict:
        """Stacked patient parameters ``{name: array (n,)}`` (from :attr:`factors`)."""
        return patient_parameters(self.nominal, self.factors)

    @property
    def patients(self) -> list:
        """The patients as parameter objects, built on first access."""
        if self._patients is None:
            self._patients = unstack_parameters(self.params)
        return self._patients

    @property
    def errors(self) -> np.ndarray | None:
        """``simulated − reference``, shape (n, nq, nt) [m, rad]."""
        if self.simulated is None:
            return None
        return self.simulated - self.reference

    @property
    def seed(self) -> int:
        """Root seed of the patients."""
        return int(self.settings["seed"])

    def pass_rate(self, requirements=None, confidence: float = 0.95):
        """Yield: the fraction of patients meeting every requirement (:func:`armctl.pass_rate`).

        Parameters
        ----------
        requirements : RequirementSet, "thesis-design", "thesis-mc" or a TOML path, optional
            Default :data:`armctl.THESIS_MC_REQUIREMENTS` (the thesis's Monte
            Carlo claims); eq. (3.54)'s step requirements evaluate on each
            patient's own Table 5.3 scenario.
        confidence : float, default 0.95
            Level of the Clopper–Pearson interval.

        Returns
        -------
        armctl.requirements.PassRate
            Yield, interval, failing patients per requirement, the failing and
            the diverged (or equilibrium-less) patients' indices.
        """
        from ..requirements import pass_rate

        return pass_rate(self, requirements, confidence=confidence)

    def summary(self) -> MonteCarloSummary:
        """Per-DOF final-error statistics, peak torque, settling times, status counts.

        Statistics are over the "ok" patients; the others are counted, listed
        in ``problems``, and the torque-limit count includes them.
        """
        ok = self.status == "ok"
        diverged = self.status == "diverged"
        model = self.nominal.model
        fe = {d: describe(self.final_errors[ok, i]) for i, d in enumerate(model.dofs)}
        pk = describe(self.peak_torque[ok])
        limit = float(self.settings.get("torque_limit", thesis.TORQUE_LIMIT))
        with np.errstate(invalid="ignore"):
            above = self.peak_torque > limit
        pk["above_limit"] = int(np.sum(above))
        pk["above_limit_ok"] = int(np.sum(above & ok))
        pk["above_limit_diverged"] = int(np.sum(above & diverged))
        pk["no_torque"] = int(np.sum(~np.isfinite(self.peak_torque)))
        pk["limit"] = limit
        # "band": the settling threshold (the report reads it)
        st = {"band": float(self.settings.get("settling_threshold", 0.02))}
        ov = {}
        for i, ch in enumerate(channels(model)):
            for dest, arr in ((st, self.settling_time), (ov, self.overshoot)):
                x = arr[ok, i]
                dest[ch] = {"max": float(np.max(x)) if x.size else float("nan"),
                            "p99": float(np.percentile(x, 99)) if x.size else float("nan")}
        counts = {s: int(np.sum(self.status == s)) for s in STATUSES}
        problems = {}
        for s in STATUSES[1:]:
            idx = np.flatnonzero(self.status == s).tolist()
            if idx:
                problems[s] = {"patients": idx}
        if "no-equilibrium" in problems:
            problems["no-equilibrium"]["causes"] = [
                f"patient {i} (z0 = {self.z0[i]:.4g} m): {self.causes.get(i, 'unknown cause')}"
                for i in problems["no-equilibrium"]["patients"][:20]]
        if "diverged" in problems:
            problems["diverged"]["at"] = [float(self.diverged_at[i])
                                          for i in problems["diverged"]["patients"][:20]]
        settings = {k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in self.settings.items()}
        return MonteCarloSummary(final_errors=fe, final_torque_error=describe(
            self.final_torque_error[ok]), peak_torque=pk, settling_time=st, overshoot=ov,
            counts=counts, settings=settings, problems=problems)

    __repr__ = text_repr

    def __str__(self) -> str:
        return str(self.summary())

    def _repr_html_(self) -> str:
        return self.summary()._repr_html_()

    def to_dict(self) -> dict:
        """The summary as a plain dictionary (the per-patient arrays stay in :meth:`save`)."""
        return self.summary().to_dict()

    # -- figures ----------------------------------------------------------------
    def _histories(self):
        """(label, errors, torque, torque_error) of the ok patients whose histories were kept."""
        if self.simulated is not None:
            ok = self.status == "ok"
            return "", self.errors[ok], self.torque[ok], self.torque_error[ok]
        h = self.history_sample
        if h is None or h.indices.size == 0:
            raise ValueError("this run kept no histories (histories=False, history_sample=0); "
                             "use kind='final'")
        ok = self.status[h.indices] == "ok"
        return (f" (sample of {int(ok.sum())})", h.errors[ok], h.torque[ok],
                h.torque_error[ok])

    def plot(self, kind: str = "errors"):
        """Figure of the run: ``"errors"`` histories or ``"final"`` histograms.

        Parameters
        ----------
        kind : {"errors", "final"}, default "errors"
            ``"errors"``: the error history per DOF [mm, deg], the applied
            torque with the limit [N·m] and the torque error (Figs.
            5.25–5.30): the band from the smallest to the largest value over
            every ok patient at each instant, and the histories of a seeded
            sample of 50 (:func:`armctl.montecarlo.history_sample_indices`;
            a run with ``histories=False`` has only its sample); ``"final"``:
            histograms of the final errors and torque error (Figs. 5.31–5.36).
            The thesis's figure numbers and, dashed, its quoted extremes
            (:data:`armctl.thesis.MONTE_CARLO`) are drawn for the thesis model
            only.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if kind not in ("errors", "final"):
            raise ValueError(f"kind must be 'errors' or 'final', got {kind!r}")
        tag = (f"{self.settings['model']} patients, {self.settings['feedforward']} "
               "feedforward")
        if kind == "errors":
            return self._plot_errors(plt, tag)
        return self._plot_final(plt, tag)

    def _status_sentence(self) -> str:
        """The status counts as one sentence ("All 1000 patients ok.")."""
        ok = self._n_ok()
        if ok == self.n:
            return f"All {self.n} patients ok."
        summ = self.summary()
        parts = [f"{v} {k}" + _patients_text(summ.problems.get(k, {}).get("patients", []), 6)
                 for k, v in summ.counts.items() if k != "ok" and v]
        return f"{ok} of {self.n} patients ok; " + "; ".join(parts) + "."

    def _n_ok(self) -> int:
        """Number of patients with status "ok"."""
        return int(np.sum(self.status == "ok"))

    def _sample(self, k=50):
        """(errors, torque, torque error) of the sampled ok patients, and their count."""
        if self.simulated is not None:
            from .run import history_sample_indices

            i = history_sample_indices(self.n, k, self.seed)
            i = i[self.status[i] == "ok"]
            return self.errors[i], self.torque[i], self.torque_error[i]
        _, E, torque, terr = self._histories()
        return E, torque, terr

    def _plot_errors(self, plt, tag):
        t = self.timepts
        E_s, T_s, dT_s = self._sample()
        full = self.simulated is not None
        if full:
            ok = self.status == "ok"
            E_all, T_all, dT_all = self.errors[ok], self.torque[ok], self.torque_error[ok]
        else:
            self._histories()  # raises when the run kept no histories at all
        model = self.nominal.model
        nq = len(model.dofs)
        rows = -(-(nq + 3) // 2)
        fig, axes = plt.subplots(rows, 2, figsize=(9, 2.5 * rows), sharex=True)
        fig.subplots_adjust(left=0.09, right=0.98, top=0.92, bottom=0.06, hspace=0.42,
                            wspace=0.25)
        axes = axes.ravel()
        scale = [_SCALE[model.dof_units[d]][0] for d in model.dofs]
        figures = _FIGURES if model.name == "thesis" else {}

        def draw(ax, sample, everyone, color, k):
            if everyone is not None and everyone.shape[0]:
                ax.fill_between(t, k * np.nanmin(everyone, axis=0),
                                k * np.nanmax(everyone, axis=0), color=color, alpha=0.2,
                                lw=0)
            if sample.shape[0]:
                # one Line2D per axis: the histories joined by NaN breaks
                gap = np.full((sample.shape[0], 1), np.nan)
                ax.plot(np.hstack([np.broadcast_to(t, sample.shape), gap]).ravel(),
                        k * np.hstack([sample, gap]).ravel(), lw=0.5, color=color, alpha=0.6)
            ax.set_xlim(t[0], t[-1])
            ax.grid(True, alpha=0.3)

        for k, dof in enumerate(model.dofs):
            num, what = figures.get(dof, (None, f"{dof} error"))
            draw(axes[k], E_s[:, k], E_all[:, k] if full else None, "C0", scale[k])
            axes[k].set_title(f"{num}: {what}" if num else what, fontsize=10)
            axes[k].set_ylabel(f"error [{_SCALE[model.dof_units[dof]][1]}]")
        draw(axes[nq], T_s, T_all if full else None, "C1", 1.0)
        limit = float(self.settings.get("torque_limit", thesis.TORQUE_LIMIT))
        peak = float(np.nanmax(np.abs(self.peak_torque[self.status == "ok"]))) \
            if self._n_ok() else float("nan")
        if peak > 0.5 * limit:
            axes[nq].axhline(limit, color="k", ls="--", lw=1)
        axes[nq].set_title(("Fig. 5.30: " if figures else "") + f"applied torque, peak "
                           f"{peak:.3g} N·m (limit {limit:g})", fontsize=10)
        axes[nq].set_ylabel("T [N·m]")
        draw(axes[nq + 1], dT_s, dT_all if full else None, "C3", 1.0)
        axes[nq + 1].set_title("torque error (the patient's need − applied)", fontsize=10)
        axes[nq + 1].set_ylabel("ΔT [N·m]")
        for ax in axes[nq:nq + 2]:
            ax.xaxis.set_tick_params(labelbottom=True)
            ax.set_xlabel("t [s]")
        for ax in axes[nq + 3:]:
            ax.axis("off")
        note = axes[nq + 2]
        note.axis("off")
        s = self.settings
        band = (f"Band: smallest to largest value over the {self._n_ok()} ok patients; "
                f"lines: {E_s.shape[0]} seeded patients." if full else
                f"Lines: the {E_s.shape[0]} ok patients of the run's history sample.")
        note.text(0.0, 1.0, "\n".join([
            self._status_sentence(), f"{tag.capitalize()}.",
            f"Parameters ±{100 * s['dispersion']:g} % ({s['distribution']}), seed "
            f"{self.seed};", f"z0 from {100 * s['z0_range'][0]:g} to "
            f"{100 * s['z0_range'][1]:g} cm.", "Error = simulated − reference.", *_wrap(band)]),
            va="top", fontsize=9, transform=note.transAxes)
        fig.suptitle(f"Monte Carlo errors, {self._n_ok()} of {self.n} patients ok"
                     + ("" if full else f" (histories: sample of {E_s.shape[0]})"))
        return fig

    def _plot_final(self, plt, tag):
        from matplotlib.ticker import MaxNLocator

        ok = self.status == "ok"
        model = self.nominal.model
        thesis_arm = model.name == "thesis"
        mc = thesis.MONTE_CARLO
        claims = {"y1": ("smallest", 1e3 * mc.min_y1_error),
                  "theta": ("largest", mc.max_theta_error_deg),
                  "torque": ("smallest", mc.min_torque_error)} if thesis_arm else {}
        scale = [_SCALE[model.dof_units[d]][0] for d in model.dofs]
        units = [_SCALE[model.dof_units[d]][1] for d in model.dofs] + ["N·m"]
        finals = [self.final_errors[ok, k] * scale[k] for k in range(len(model.dofs))] \
            + [self.final_torque_error[ok]]
        rows = -(-len(finals) // 2)
        fig, axes = plt.subplots(rows, 2, figsize=(9, 2.85 * rows))
        fig.subplots_adjust(left=0.08, right=0.98, top=1.0 - 1.0 / (2.85 * rows), bottom=0.07,
                            hspace=0.65, wspace=0.22)
        names = tuple(model.dofs) + ("torque",)
        figures = _FINAL_FIGURES if thesis_arm else {}
        for ax in axes.ravel()[len(finals):]:
            ax.axis("off")
        for k, (ax, x, name) in enumerate(zip(axes.ravel()[:len(finals)], finals, names,
                                              strict=True)):
            num, what = figures.get(name, (None, name))
            ax.hist(x, bins=40, color="C0", alpha=0.8)
            if x.size:
                ax.axvline(x.min(), color="C2", ls=":", lw=1.2)
                ax.axvline(x.max(), color="C3", ls=":", lw=1.2)
            title = f"{num}: final {what} error" if num else f"final {what} error"
            if x.size:
                title += f"\nmin {x.min():.3g}, max {x.max():.3g} {units[k]}"
            if name in claims:
                which, value = claims[name]
                ax.axvline(value, color="k", ls="--", lw=1)
                title += f"\nthesis's {which}: {value:g} (dashed)"
            ax.set_title(title, fontsize=9)
            ax.xaxis.set_major_locator(MaxNLocator(5))
            ax.set_xlabel(f"error at t = {self.settings['t_final']:g} s [{units[k]}]")
            ax.set_ylabel("patients")
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"Final errors, {int(ok.sum())} of {self.n} patients ok ({tag});\n"
                     "dotted lines: smallest and largest", fontsize=11)
        return fig

    # -- persistence ------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the run to a ``.npz`` file, atomically.

        The file holds every array plus a JSON header with the seed, the
        settings, the armctl version and the nominal parameters. It is
        written to a temporary file in the same directory and renamed, so a
        reader never sees a partial file. npz, not NetCDF: it needs nothing
        beyond numpy and round-trips every array bit for bit.

        Parameters
        ----------
        path : str or path-like
            Destination (conventionally ``*.npz``).

        Returns
        -------
        pathlib.Path
        """
        path = Path(path)
        names = list(self.nominal.to_dict())
        header = {"format": _FORMAT_VERSION, "armctl_version": self.version,
                  "seed": self.seed, "settings": jsonable(self.settings),
                  "nominal": self.nominal.to_dict(), "elapsed": jsonable(self.elapsed),
                  "parameter_names": names,
                  "causes": {str(k): v for k, v in self.causes.items()}}
        params = self.params
        arrays = {
            "header": np.array(json.dumps(header)),
            "patients": np.stack([params[k] for k in names], axis=1),
            "z0": self.z0, "factors": self.factors, "timepts": self.timepts,
            "status": self.status.astype("U14"), "diverged_at": self.diverged_at,
            "final_errors": self.final_errors, "final_torque_error": self.final_torque_error,
            "peak_torque": self.peak_torque, "settling_time": self.settling_time,
            "overshoot": self.overshoot,
        }
        for name in _HISTORY_NAMES:
            value = getattr(self, name)
            if value is not None:
                arrays[name] = value
        if self.history_sample is not None:
            arrays["sample_indices"] = self.history_sample.indices
            for name in _HISTORY_NAMES:
                arrays[f"sample_{name}"] = getattr(self.history_sample, name)
        with atomic_open(path, "wb") as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path) -> MonteCarloResult:
        """Read a run written by :meth:`save`, checking every field.

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist.
        ValueError
            Naming the file (and the field): not an ``.npz`` file (empty,
            truncated, corrupted, text, a bare ``.npy`` array), not an armctl
            Monte Carlo file, an unsupported format, a missing field, or
            fields whose shapes or values are inconsistent.
        """
        path = Path(path)
        try:
            data = np.load(path, allow_pickle=False)
        except (FileNotFoundError, IsADirectoryError, PermissionError):
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path}: not an armctl Monte Carlo file (cannot be read as .npz: "
                             f"{type(exc).__name__}: {exc})") from None
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError(f"{path}: not an armctl Monte Carlo file (a bare .npy array, not "
                             "an .npz archive)")
        try:
            with data:
                return cls._from_npz(path, data)
        except (OSError, EOFError, zipfile.BadZipFile, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: corrupted Monte Carlo file ({type(exc).__name__}: "
                             f"{exc})") from None

    @classmethod
    def _from_npz(cls, path, data):
        def bad(field_name, why):
            return _field_error(path, field_name, why)

        header = _read_header(path, data)
        required = ("z0", "factors", "timepts", "status", "diverged_at", "final_errors",
                    "final_torque_error", "peak_torque", "settling_time", "overshoot")
        missing = [k for k in required if k not in data]
        if missing:
            raise ValueError(f"{path}: missing field(s) {missing}")
        arr = {k: data[k] for k in required}
        status = arr["status"]
        if status.ndim != 1 or status.dtype.kind != "U":
            raise bad("status", f"must be a 1-D array of strings, got {status.dtype} shape "
                      f"{status.shape}")
        n = status.shape[0]
        unknown = sorted(set(status.tolist()) - set(STATUSES))
        if unknown:
            raise bad("status", f"holds unknown statuses {unknown}; expected {STATUSES}")
        try:
            t = _validate.uniform_grid(arr["timepts"], start=0.0)[0]
        except ValueError as exc:
            raise bad("timepts", f"is not a run's time grid ({exc})") from None
        try:
            model = arm_model((header.get("settings") or {}).get("arm", "thesis"))
        except (TypeError, ValueError, AttributeError) as exc:
            raise bad("header.settings.arm", f"is not an arm model ({exc})") from None
        nq = len(model.dofs)
        shapes = {"z0": (n,), "factors": (n, len(model.scaled_parameters)), "diverged_at": (n,),
                  "final_errors": (n, nq), "final_torque_error": (n,), "peak_torque": (n,),
                  "settling_time": (n, nq + 1), "overshoot": (n, nq + 1)}
        for k, shape in shapes.items():
            a = arr[k]
            if a.shape != shape or a.dtype.kind != "f":
                raise bad(k, f"must be a float array of shape {shape} for {n} patients, got "
                          f"{a.dtype} shape {a.shape}")
        if not (np.all(np.isfinite(arr["z0"])) and np.all(np.isfinite(arr["factors"]))):
            raise bad("z0/factors", "must be finite")
        if np.any(arr["factors"] <= 0.0):
            raise bad("factors", "must be positive (a parameter factor scales a mass, spring or "
                      "damper)")
        hist = {k: _history(path, data, k, _history_shape(k, n, nq, t.size))
                for k in _HISTORY_NAMES}
        sample = _read_sample(path, data, n, nq, t.size)
        try:
            nominal = model.parameters_type.from_dict(header["nominal"])
        except (TypeError, ValueError, AttributeError) as exc:
            raise bad("header.nominal", f"is not a valid parameter set ({exc})") from None
        settings = header["settings"]
        if not isinstance(settings, dict):
            raise bad("header.settings", "is not a JSON object")
        try:
            _check_settings(settings)
        except (TypeError, ValueError) as exc:
            raise bad("header.settings", f"is not valid: {exc}") from None
        for k in ("z0_range", "bounds"):
            if k in settings and isinstance(settings[k], list):
                settings[k] = tuple(settings[k])
        if "patients" in data:
            P = data["patients"]
            names = header.get("parameter_names", list(nominal.to_dict()))
            if P.shape != (n, len(names)):
                raise bad("patients", f"must have shape ({n}, {len(names)}), got {P.shape}")
        elapsed = header.get("elapsed")
        causes = {int(k): str(v) for k, v in (header.get("causes") or {}).items()}
        return cls(nominal=nominal, z0=arr["z0"], factors=arr["factors"], timepts=t,
                   status=status, diverged_at=arr["diverged_at"],
                   final_errors=arr["final_errors"],
                   final_torque_error=arr["final_torque_error"],
                   peak_torque=arr["peak_torque"], settling_time=arr["settling_time"],
                   overshoot=arr["overshoot"], settings=settings,
                   version=str(header["armctl_version"]),
                   elapsed=float("nan") if elapsed is None else float(elapsed),
                   history_sample=sample, causes=causes, **hist)


def _field_error(path, name, why) -> ValueError:
    return ValueError(f"{path}: field {name!r} {why}")


def _read_header(path, data) -> dict:
    """The JSON header of a Monte Carlo file, checked (format, settings, nominal, version)."""
    if "header" not in data:
        raise ValueError(f"{path}: not an armctl Monte Carlo file (no header)")
    try:
        header = json.loads(str(data["header"]))
    except (json.JSONDecodeError, ValueError) as exc:
        raise _field_error(path, "header", f"is not valid JSON ({exc})") from None
    if not isinstance(header, dict):
        raise _field_error(path, "header", "is not a JSON object")
    if header.get("format") != _FORMAT_VERSION:
        raise ValueError(f"{path}: unsupported Monte Carlo file format "
                         f"{header.get('format')!r}")
    for key in ("settings", "nominal", "armctl_version"):
        if key not in header:
            raise _field_error(path, "header", f"lacks {key!r}")
    return header


def _history(path, data, key, shape):
    """``data[key]`` if present (else None), checked to have ``shape``."""
    if key not in data:
        return None
    if data[key].shape != shape:
        raise _field_error(path, key, f"must have shape {shape}, got {data[key].shape}")
    return data[key]


def _history_shape(name, k, nq, nt):
    """Shape of ``k`` patients' history ``name``: (k, nq, nt) displacements, (k, nt) torques."""
    return (k, nq, nt) if name in ("reference", "simulated") else (k, nt)


def _read_sample(path, data, n, nq, nt):
    """The :class:`HistorySample` of a ``histories=False`` run, checked (None if absent)."""
    if "sample_indices" not in data:
        return None
    idx = data["sample_indices"]
    if idx.ndim != 1 or idx.dtype.kind not in "iu" or (idx.size and (
            idx.min() < 0 or idx.max() >= n)):
        raise _field_error(path, "sample_indices", f"must be patient indices in [0, {n})")
    parts = {name: _history(path, data, f"sample_{name}", _history_shape(name, idx.size, nq, nt))
             for name in _HISTORY_NAMES}
    missing = [f"sample_{name}" for name, part in parts.items() if part is None]
    if missing:
        raise _field_error(path, missing[0], "is missing (the file has sample_indices)")
    return HistorySample(indices=idx, **parts)
