"""Global sensitivity analysis: which of the arm's parameters matter (Sobol, Morris).

:func:`sensitivity` varies the parameters that differ between patients
(``p.model.scaled_parameters``: for the thesis's arm the fifteen design
parameters and L, Lg, J) by the same ±dispersion factors as the Monte Carlo
(U[1 − d, 1 + d] on every one, section 4.3) and attributes the variance of
each output to them; outputs are named by the model's coordinates
(``p.model.dofs``):

``"equilibrium"``
    The unforced static equilibrium of every DOF [m, rad] of the chosen
    model: ``"nonlinear equilibrium <dof>"`` solves eq. (3.43) with
    q̇ = q̈ = 0 (batched, :func:`armctl.integrators.batch_equilibrium`),
    ``"linear equilibrium <dof>"`` is the linear model's K⁻¹F (eq. 3.52,
    the generated ``linear_model`` of every sampled arm at once), which is
    not an equilibrium of the nonlinear arm.
``"step"``
    Settling time [s] and overshoot [%] of every DOF in the Table 5.3
    scenario at ``z0`` (linear model whatever ``model``, exact modal
    solution, batched: :func:`armctl.stepbatch.batch_step_metrics`).
``"montecarlo"``
    The Monte Carlo's final tracking errors of every DOF [m, rad] and the
    peak torque [N·m] (the chosen model under the nominal feedforward,
    batched, through :mod:`armctl.montecarlo.pipeline`).

Methods: ``"sobol"`` (Saltelli sampling, first-order S1 (Saltelli 2010) and
total ST (Jansen) indices with bootstrap confidence intervals) and
``"morris"`` (elementary effects, μ* with its interval and σ). The sampling
and the estimators are SALib's (optional extra ``armctl[sensitivity]``,
``backend="salib"``) or the same estimators written in numpy, vectorised, over
SciPy's scrambled Sobol sequence (``backend="numpy"``, the default for Sobol:
the same sample and, to rounding, the same indices as SALib's); ``"morris"``
needs SALib.

A Sobol result is converged (:attr:`SensitivityResult.converged`) when every
confidence half-width is at most ``tolerance`` and the indices at N agree
with those of the first N/2 base samples within their intervals. An index
wider than the tolerance is "not resolved": the printout, the HTML and the
JSON give its interval instead of a number.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from ._display import html_table, text_repr
from ._io import JsonResult, jsonable
from ._validate import (
    check_choice,
    check_int,
    check_memory,
    check_model,
    check_names,
    check_params,
    fraction,
    positive_float,
)
from .engine import as_engine
from .params import ArmParameters
from .patients import patient_parameters
from .thesis import NOMINAL_Z0

__all__ = ["OUTPUTS", "METHODS", "MIN_N", "TOLERANCE", "SensitivityResult", "sensitivity"]

#: Output groups :func:`sensitivity` can compute.
OUTPUTS: tuple[str, ...] = ("equilibrium", "step", "montecarlo")
#: Methods.
METHODS: tuple[str, ...] = ("sobol", "morris")
#: Smallest base sample for each method: Sobol needs N ≥ 16 base points (a
#: bootstrap of fewer is meaningless, and N/2 ≥ 8 for the convergence check);
#: Morris needs ≥ 4 trajectories.
MIN_N: dict[str, int] = {"sobol": 16, "morris": 4}
_DEFAULT_N = {"sobol": 512, "morris": 50}
#: Default largest confidence half-width of a resolved Sobol index [-].
TOLERANCE: float = 0.05


# ----------------------------------------------------------------- estimators


def _sobol_sample(d, n, seed, backend):
    """Saltelli sample (n·(d+2), d) on [0, 1]^d, rows grouped per base point as SALib's."""
    if backend == "salib":
        from SALib.sample import sobol as salib_sobol

        problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)],
                   "bounds": [[0.0, 1.0]] * d}
        return salib_sobol.sample(problem, n, calc_second_order=False, seed=seed)
    from scipy.stats import qmc

    base = qmc.Sobol(d=2 * d, scramble=True, seed=seed).random(n)
    A, B = base[:, :d], base[:, d:]
    out = np.empty((n, d + 2, d))
    out[:, 0] = A
    for i in range(d):
        out[:, 1 + i] = A
        out[:, 1 + i, i] = B[:, i]
    out[:, -1] = B
    return out.reshape(n * (d + 2), d)


def _sobol_analyze(Y, d, conf_level, seed, backend, n_resamples=100):
    """S1, S1_conf, ST, ST_conf from a Saltelli sample's outputs (Saltelli 2010, Jansen).

    The outputs are first standardised (minus their mean, over their standard
    deviation): the first-order estimator ``mean(B (AB_i − A)) / var`` is not
    invariant to a shift of the output, and on an output with a large mean
    and a small spread (an equilibrium angle, a settling time) the shift
    dominates it at any practical N. The bootstrap resamples the base points
    (``n_resamples`` draws of N rows, the same draws as SALib's with the same
    seed) and gives the half-width ``z · std`` at ``conf_level``.
    """
    if backend == "salib":
        from SALib.analyze import sobol as salib_sobol

        problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)],
                   "bounds": [[0.0, 1.0]] * d}
        # SALib treats seed=0 as "no seed" (``if seed:``): shift it so 0 is reproducible
        S = salib_sobol.analyze(problem, Y, calc_second_order=False, conf_level=conf_level,
                                num_resamples=n_resamples, seed=seed + 1)
        return (np.asarray(S["S1"]), np.asarray(S["S1_conf"]), np.asarray(S["ST"]),
                np.asarray(S["ST_conf"]))
    from scipy.stats import norm

    n = Y.size // (d + 2)
    G = (Y - Y.mean()) / Y.std()
    G = G.reshape(n, d + 2)
    A, AB, B = G[:, 0], G[:, 1:-1], G[:, -1]
    r = np.random.default_rng(seed + 1).integers(n, size=(n, n_resamples))
    Ar, Br = A[r], B[r]                                  # (n, n_resamples)
    var, var_r = np.var(np.r_[A, B]), np.var(np.r_[Ar, Br], axis=0)
    z = norm.ppf(0.5 + conf_level / 2)
    s1, s1c, st, stc = (np.empty(d) for _ in range(4))
    for i in range(d):
        ab, abr = AB[:, i], AB[r, i]
        s1[i] = np.mean(B * (ab - A)) / var
        st[i] = 0.5 * np.mean((A - ab) ** 2) / var
        s1c[i] = z * np.std(np.mean(Br * (abr - Ar), axis=0) / var_r, ddof=1)
        stc[i] = z * np.std(0.5 * np.mean((Ar - abr) ** 2, axis=0) / var_r, ddof=1)
    return s1, s1c, st, stc


def _morris(d, n, seed, levels=4):
    from SALib.sample import morris as salib_morris

    problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}
    return problem, salib_morris.sample(problem, n, num_levels=levels, seed=seed)


def _morris_analyze(problem, X, Y, conf_level, seed, levels=4):
    from SALib.analyze import morris as salib_morris

    S = salib_morris.analyze(problem, X, Y, conf_level=conf_level, num_levels=levels,
                             seed=seed + 1)   # SALib ignores seed=0
    return (np.asarray(S["mu_star"]), np.asarray(S["mu_star_conf"]), np.asarray(S["sigma"]))


def _have_salib() -> bool:
    try:
        import SALib  # noqa: F401
    except ImportError:
        return False
    return True


# ----------------------------------------------------------------- outputs


def _equilibrium_outputs(params, nominal, z0, model):
    from .montecarlo.pipeline import patient_equilibria

    arm = nominal.model
    q, found, causes = patient_equilibria(params, np.zeros(np.asarray(params["L"]).size), model)
    if not np.all(found):
        first = min(causes)
        raise ValueError(f"sensitivity: {int(np.sum(~found))} sampled arms have no static "
                         f"equilibrium of the {model} model (sample {first}: "
                         f"{causes[first]}); reduce the dispersion")
    return {f"{model} equilibrium {dof}": (q[:, i], arm.dof_units[dof])
            for i, dof in enumerate(arm.dofs)}


def _step_outputs(params, nominal, z0, model):
    from .stepbatch import batch_step_metrics

    b = batch_step_metrics(params, z0=z0, arm=nominal.model)
    dofs = nominal.model.dofs
    out = {f"settling time {dof}": (b.settling_time[:, 0, i], "s") for i, dof in enumerate(dofs)}
    out.update({f"overshoot {dof}": (b.overshoot[:, 0, i], "%") for i, dof in enumerate(dofs)})
    if b.unstable.any():
        raise ValueError(f"sensitivity: {int(b.unstable.sum())} sampled arms are unstable; "
                         f"reduce the dispersion")
    return out


def _montecarlo_outputs(params, nominal, z0, model, t_final=1.0, dt=1e-3, backend="auto"):
    from .feedforward import feedforward_torque
    from .montecarlo.pipeline import nominal_target, patient_equilibria, simulate_patients
    from .trajectory import reference_batch

    n = np.asarray(params["L"]).size
    t = np.linspace(0.0, t_final, int(round(t_final / dt)) + 1)
    q0, found, causes = patient_equilibria(params, np.full(n, float(z0)), model)
    if not np.all(found):
        raise ValueError(f"sensitivity: {int(np.sum(~found))} sampled arms have no static "
                         f"equilibrium; reduce the dispersion")
    arm = nominal.model
    refs = reference_batch(q0, nominal_target(nominal, model), arm=arm)
    states = refs.sample(t, precision="double")
    applied = feedforward_torque(nominal, states, model=model).torque
    res = simulate_patients(params, q0, t, applied, model=model, backend=backend)
    if not np.all(res.status == "ok"):
        raise ValueError(f"sensitivity: {int(np.sum(res.status != 'ok'))} sampled arms "
                         f"diverged; reduce the dispersion")
    fe = res.states[:, :, -1] - states.position[:, :, -1]
    out = {f"final error {dof}": (fe[:, i], arm.dof_units[dof])
           for i, dof in enumerate(arm.dofs)}
    out["peak torque"] = (np.max(np.abs(applied), axis=1), "N·m")
    return out


_OUTPUT_FUNCS = {"equilibrium": _equilibrium_outputs, "step": _step_outputs,
                 "montecarlo": _montecarlo_outputs}


# ----------------------------------------------------------------- result


@dataclass(frozen=True)
class SensitivityResult(JsonResult):
    """Result of :func:`sensitivity`.

    Attributes
    ----------
    method : str
        ``"sobol"`` or ``"morris"``.
    parameters : tuple of str
        The varied parameters (``p.model.scaled_parameters``).
    outputs : tuple of str
        Output names (e.g. ``"settling time z1"``).
    units : dict
        Unit of each output.
    indices : dict
        ``{output: {"S1", "S1_conf", "ST", "ST_conf"}}`` arrays (n_parameters,)
        for Sobol: the estimates and their confidence half-widths at
        ``conf_level``, whether resolved or not (see ``unresolved``);
        ``{"mu_star", "mu_star_conf", "sigma"}`` [output unit] for Morris.
    constant : tuple of str
        Outputs with no variance over the sample (no indices).
    n : int
        Base sample size N; ``evaluations`` model runs in total.
    evaluations : int
        Model evaluations.
    converged : bool or None
        Sobol: every index is resolved (half-width at most ``tolerance``)
        and the indices at N and at N/2 agree within the sum of their
        intervals (None for Morris).
    disagreements : tuple of str
        ``"output / parameter / index"`` entries that did not agree.
    unresolved : tuple of str
        ``"output / parameter / index"`` entries whose half-width exceeds
        ``tolerance``: the text, HTML and JSON show their interval, not an
        index.
    tolerance : float or None
        Largest half-width of a resolved Sobol index [-] (None for Morris).
    model : str or None
        Arm model of the equilibrium and Monte Carlo outputs (None for a
        user ``function``).
    settings : dict
        dispersion, seed, z0, conf_level, backend.
    """

    method: str
    parameters: tuple
    outputs: tuple
    units: dict
    indices: dict
    constant: tuple
    n: int
    evaluations: int
    converged: bool | None
    disagreements: tuple
    unresolved: tuple = ()
    tolerance: float | None = None
    model: str | None = None
    settings: dict = field(default_factory=dict)

    @property
    def _key(self):
        return ("ST", "ST_conf") if self.method == "sobol" else ("mu_star", "mu_star_conf")

    def ranked(self, output, k=None):
        """``[(parameter, index, conf)]`` of ``output`` by decreasing ST (Sobol) or μ* (Morris).

        The estimates, resolved or not (:meth:`resolved` says which).
        """
        check_choice("output", output, tuple(self.indices))
        if k is not None:
            k = check_int("k", k, 1)
        key, conf = self._key
        v, c = self.indices[output][key], self.indices[output][conf]
        order = np.argsort(-v)
        rows = [(self.parameters[j], float(v[j]), float(c[j])) for j in order]
        return rows if k is None else rows[:k]

    def top(self, k: int = 3) -> dict:
        """``{output: [parameter, ...]}``: the ``k`` most influential parameters of each."""
        return {o: [r[0] for r in self.ranked(o, k)] for o in self.indices}

    def resolved(self, output, index: str = "ST") -> np.ndarray:
        """Boolean mask (n_parameters,): the ``index`` ("S1", "ST") of ``output`` is resolved.

        An index is resolved when its confidence half-width is at most
        :attr:`tolerance`.
        """
        if self.method != "sobol":
            raise ValueError("resolved() applies to Sobol indices (method='sobol')")
        check_choice("output", output, tuple(self.indices))
        index = check_choice("index", index, ("S1", "ST"))
        return self.indices[output][f"{index}_conf"] <= self.tolerance

    def index_text(self, output, parameter, index: str = "ST") -> str:
        """A Sobol index as text: ``"0.545 ± 0.043"``, or ``"not resolved [lo, hi]"``.

        An index whose half-width exceeds :attr:`tolerance` shows its interval.
        """
        j = self.parameters.index(parameter)
        return self._cell(output, check_choice("index", index, ("S1", "ST")), j)

    def _cell(self, output, index, j):
        v = float(self.indices[output][index][j])
        c = float(self.indices[output][f"{index}_conf"][j])
        if c <= self.tolerance:
            return f"{v:.3f} ± {c:.3f}"
        return f"not resolved [{v - c:.2g}, {v + c:.2g}]"

    def _rows(self, k=5):
        rows = []
        for o in self.indices:
            d = self.indices[o]
            for name, *_ in self.ranked(o, k):
                j = self.parameters.index(name)
                if self.method == "sobol":
                    rows.append([o, name, self._cell(o, "S1", j), self._cell(o, "ST", j)])
                else:
                    rows.append([o, name, d["mu_star"][j], d["mu_star_conf"][j],
                                 d["sigma"][j]])
        return rows

    def _header(self):
        if self.method == "sobol":
            return ["output", "parameter", "S1", "ST"]
        return ["output", "parameter", "μ* [unit]", "± μ*", "σ [unit]"]

    @property
    def verdict(self) -> str:
        """The convergence verdict of a Sobol result, one phrase ("" for Morris)."""
        if self.converged is None:
            return ""
        level = f"{100 * self.settings['conf_level']:g} %"
        if self.converged:
            return (f"converged: every {level} interval within ±{self.tolerance:g} and the "
                    f"indices at N and N/2 agree")
        total = 2 * len(self.parameters) * len(self.indices)
        why = []
        if self.unresolved:
            why.append(f"{len(self.unresolved)} of {total} indices have {level} intervals "
                       f"wider than ±{self.tolerance:g} (not resolved)")
        if self.disagreements:
            why.append(f"{len(self.disagreements)} indices at N and N/2 disagree beyond "
                       f"their intervals")
        return "NOT converged: " + "; ".join(why)

    def _title(self):
        verdict = self.verdict
        return (f"{self.method} sensitivity, ±{100 * self.settings['dispersion']:g} % on "
                f"{len(self.parameters)} parameters, N = {self.n} "
                f"({self.evaluations} model evaluations)" + (f"; {verdict}" if verdict else ""))

    def table(self, k: int = 5) -> str:
        """The printout with the ``k`` most influential parameters per output."""
        k = check_int("k", k, 1)
        head = self._header()
        rows = self._rows(k)
        width = [max([18] + [len(r[0]) for r in rows]), 9]
        width += [28, 28] if self.method == "sobol" else [9, 9, 9]
        lines = [self._title(), f"top {k} parameters per output (ranked by "
                 f"{'ST' if self.method == 'sobol' else 'μ*'}):",
                 "  ".join(f"{h:>{w}}" for h, w in zip(head, width, strict=True))]
        for r in rows:
            lines.append("  ".join(f"{c:>{w}}" if isinstance(c, str) else f"{c:>{w}.3g}"
                                   for c, w in zip(r, width, strict=True)))
        if self.constant:
            lines.append(f"constant outputs (no variance): {', '.join(self.constant)}")
        return "\n".join(lines)

    __repr__ = text_repr

    def __str__(self) -> str:
        return self.table()

    def _repr_html_(self) -> str:
        return html_table(self._header(), self._rows(), caption=self._title())

    def to_dict(self) -> dict:
        """JSON-ready (strict: non-finite values as None).

        A Sobol index that is not resolved is None, with its interval in
        ``"<index>_interval"`` (``[estimate − half-width, estimate + half-width]``
        for every parameter) and its half-width in ``"<index>_conf"``.
        """
        indices = self.indices
        if self.method == "sobol":
            indices = {}
            for o, d in self.indices.items():
                indices[o] = {}
                for key in ("S1", "ST"):
                    v, c = d[key], d[f"{key}_conf"]
                    indices[o][key] = [float(x) if ok else None for x, ok in
                                       zip(v, self.resolved(o, key), strict=True)]
                    indices[o][f"{key}_conf"] = c
                    indices[o][f"{key}_interval"] = np.stack([v - c, v + c], axis=1)
        return jsonable({"method": self.method, "model": self.model,
                         "parameters": list(self.parameters),
                         "outputs": list(self.outputs), "units": self.units,
                         "indices": indices, "constant": list(self.constant),
                         "n": self.n, "evaluations": self.evaluations,
                         "converged": self.converged, "tolerance": self.tolerance,
                         "unresolved": list(self.unresolved),
                         "disagreements": list(self.disagreements),
                         "settings": self.settings})

    def plot(self, outputs=None, k: int = 8, axes=None):
        """Ranked bar chart per output: ST (and S1) with their intervals, or μ* for Morris.

        Sobol indices that are not resolved (interval wider than the tolerance)
        are grey.

        Returns the array of axes (one per output).
        """
        import matplotlib.pyplot as plt

        outputs = list(self.indices) if outputs is None else list(outputs)
        if axes is None:
            ncol = min(3, len(outputs))
            nrow = math.ceil(len(outputs) / ncol)
            _, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.8 * nrow), squeeze=False)
        axes = np.asarray(axes).ravel()
        for ax, o in zip(axes, outputs, strict=False):
            rows = self.ranked(o, k)
            y = np.arange(len(rows))
            color = "tab:blue"
            if self.method == "sobol":   # an index wider than the tolerance: a grey bar
                color = ["tab:blue" if r[2] <= self.tolerance else "lightgrey" for r in rows]
            ax.barh(y, [r[1] for r in rows], xerr=[r[2] for r in rows], color=color,
                    label="ST" if self.method == "sobol" else "μ*")
            if self.method == "sobol":
                d = self.indices[o]
                j = [self.parameters.index(r[0]) for r in rows]
                ax.barh(y, d["S1"][j], height=0.4, label="S1",
                        color=["tab:orange" if c <= self.tolerance else "darkgrey"
                               for c in d["S1_conf"][j]])
            ax.set_yticks(y, [r[0] for r in rows])
            ax.invert_yaxis()
            ax.set_title(o, fontsize=9)
            ax.grid(True, axis="x", alpha=0.3)
        for ax in axes[len(outputs):]:
            ax.set_visible(False)
        axes[0].legend(fontsize=7)
        return axes


# ----------------------------------------------------------------- driver


def _check_method(method, backend):
    """``(method, backend)`` checked, "auto" resolved (numpy for Sobol, SALib for Morris)."""
    method = check_choice("method", method, METHODS)
    backend = check_choice("backend", backend, ("auto", "salib", "numpy"))
    if backend == "auto":
        backend = "numpy" if method == "sobol" else "salib"
    if backend == "salib" and not _have_salib():
        raise ImportError("backend='salib' needs SALib: pip install 'armctl[sensitivity]'")
    if method == "morris" and backend != "salib":
        raise ImportError("method='morris' needs SALib: pip install 'armctl[sensitivity]'")
    return method, backend


def _check_sample(method, n, dispersion, seed, conf_level, tolerance):
    """``(n, dispersion, seed, tolerance)`` checked, with the other sampling options (errors
    name them); ``dispersion`` as a Python float."""
    n = check_int("n", n, None)
    if n < MIN_N[method]:
        raise ValueError(f"n must be >= {MIN_N[method]} for method {method!r} "
                         f"(base samples), got {n}")
    if method == "sobol" and n & (n - 1):
        raise ValueError(f"n must be a power of 2 for method 'sobol' (Sobol sequence "
                         f"balance), got {n}")
    dispersion = fraction("dispersion", dispersion)   # numpy scalars too, not str or bool
    seed = check_int("seed", seed, 0)
    fraction("conf_level", conf_level)
    return n, dispersion, seed, positive_float("tolerance", tolerance)


def _arm_outputs(p, outputs, model, dispersion, z0, backend, U):
    """The output groups of the arms of the unit-cube rows ``U``: ``{name: (values, unit)}``."""
    params = patient_parameters(p, 1.0 - dispersion + 2.0 * dispersion * U)
    out = {}
    for group in outputs:
        fn = _OUTPUT_FUNCS[group]
        out.update(fn(params, p, z0, model, backend=backend) if group == "montecarlo"
                   else fn(params, p, z0, model))
    return out


def _indices(values, method, problem, U, names, n, conf_level, seed, backend, tolerance):
    """Indices of every output, and the constant, disagreeing and unresolved entries."""
    d = len(names)
    indices, constant, disagreements, unresolved, units = {}, [], [], [], {}
    for name, (y, unit) in values.items():
        y = np.asarray(y, dtype=float)
        units[name] = unit
        if not np.all(np.isfinite(y)):
            raise ValueError(f"sensitivity: output {name!r} is not finite for "
                             f"{int(np.sum(~np.isfinite(y)))} samples")
        if np.ptp(y) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
            constant.append(name)
            continue
        if method == "morris":
            mu, mu_c, sigma = _morris_analyze(problem, U, y, conf_level, seed)
            indices[name] = {"mu_star": mu, "mu_star_conf": mu_c, "sigma": sigma}
            continue
        s1, s1c, st, stc = _sobol_analyze(y, d, conf_level, seed, backend)
        indices[name] = {"S1": s1, "S1_conf": s1c, "ST": st, "ST_conf": stc}
        # convergence: the first N/2 base points (a Sobol sample of their own)
        h = (n // 2) * (d + 2)
        a1, a1c, at, atc = _sobol_analyze(y[:h], d, conf_level, seed, backend)
        for key, full, fc, half, hc in (("S1", s1, s1c, a1, a1c), ("ST", st, stc, at, atc)):
            bad = np.abs(full - half) > fc + hc
            disagreements += [f"{name} / {names[j]} / {key}" for j in np.flatnonzero(bad)]
            unresolved += [f"{name} / {names[j]} / {key}" for j in np.flatnonzero(fc > tolerance)]
    return indices, constant, disagreements, unresolved, units


def sensitivity(p: ArmParameters | None = None, outputs=("equilibrium", "step"),
                model: str = "nonlinear", method: str = "sobol", n: int | None = None,
                dispersion: float = 0.06, tolerance: float = TOLERANCE,
                seed: int = 0, z0: float = NOMINAL_Z0, conf_level: float = 0.95,
                backend: str = "auto", function=None, engine=None) -> SensitivityResult:
    """Global sensitivity of the arm's outputs to its parameters.

    Parameters
    ----------
    p : parameter object, optional
        Nominal arm (default Table 5.2's :class:`ArmParameters`); any arm
        model (``p.model``): its ``scaled_parameters`` vary, its ``dofs``
        name the outputs.
    outputs : sequence of {"equilibrium", "step", "montecarlo"}
        Output groups (module docstring).
    model : {"nonlinear", "linear"}, default "nonlinear"
        Arm model of the equilibrium and Monte Carlo outputs: eq. (3.43)
        (outputs ``"nonlinear equilibrium <dof>"``) or eq. (3.50)
        (``"linear equilibrium <dof>"``, the point K⁻¹F of eq. 3.52). The
        step outputs are always the linear model's (Table 5.3).
    method : {"sobol", "morris"}
        Variance-based indices or elementary effects.
    n : int, optional
        Base sample N (Sobol: N·(d + 2) model evaluations for d varied
        parameters, N a power of 2 ≥ 16; Morris: N·(d + 1)). Default 512
        (10,240 evaluations for the thesis's 18) for Sobol, 50 trajectories
        for Morris.
    dispersion : float, default 0.06
        Every varied parameter times U[1 − d, 1 + d] (the Monte Carlo's ±6 %).
    tolerance : float, default 0.05
        Largest confidence half-width [-] of a resolved Sobol index: wider
        ones are reported as not resolved (with their interval) and the
        result is not converged.
    seed : int, default 0
        Seed of the sample and the bootstrap.
    z0, conf_level : float, default 0.15, 0.95
        Excitation [m] of the step and Monte Carlo scenarios; confidence level.
    backend : {"auto", "salib", "numpy"}
        Sampling and estimators: SALib (optional extra) or numpy (Sobol only);
        "auto" is numpy for Sobol (the same numbers, vectorised) and SALib
        for Morris.
    function : callable, optional
        Instead of the arm: ``function(X) -> {name: (values, unit)}`` on the
        unit-cube sample ``X`` (n_eval, d), d = ``function.dimension`` (the
        tests pass the Ishigami function); picklable to run on an executor.
    engine : armctl.Engine, optional
        Where the evaluations run (the sample's rows in chunks of
        ``engine.chunk_size``); the indices do not depend on it.

    Returns
    -------
    SensitivityResult

    Examples
    --------
    >>> r = sensitivity(outputs="equilibrium", n=256, backend="numpy")
    >>> r.top(3)["nonlinear equilibrium theta"]   # the upper-arm length, kt and m3
    ['L', 'kt', 'm3']
    >>> r.converged, "nonlinear equilibrium theta / L / ST" in r.unresolved   # N too small
    (False, True)
    >>> sensitivity(outputs="equilibrium", n=2048, backend="numpy").converged
    True
    """
    method, backend = _check_method(method, backend)
    engine = as_engine(engine)
    n = _DEFAULT_N[method] if n is None else n
    n, dispersion, seed, tolerance = _check_sample(method, n, dispersion, seed, conf_level,
                                                   tolerance)
    if function is None:
        p = ArmParameters.thesis() if p is None else check_params(p, "p")
        model = check_model(model)
        names = p.model.scaled_parameters
        outputs = check_names("outputs", outputs, OUTPUTS, "output")
        evaluate = functools.partial(_arm_outputs, p, outputs, model,
                                     dispersion, z0, engine.resolved_backend())
    else:
        names = tuple(getattr(function, "names",
                              [f"x{i + 1}" for i in range(int(function.dimension))]))
        evaluate, model = function, None
    d = len(names)
    if method == "sobol":
        # the sample and two arrays of its size at least, refused before allocating
        check_memory(f"n={n} (a Saltelli sample of {n * (d + 2)} rows of {d} factors)",
                     3 * 8 * n * (d + 2) * d)
        problem, U = None, _sobol_sample(d, n, seed, backend)
    else:
        problem, U = _morris(d, n, seed)
    parts = engine.map(evaluate, [U[c] for c in engine.chunks(len(U))], desc="sensitivity")
    values = {k: (np.concatenate([np.asarray(part[k][0], dtype=float) for part in parts]), unit)
              for k, (_, unit) in parts[0].items()}
    indices, constant, disagreements, unresolved, units = _indices(
        values, method, problem, U, names, n, conf_level, seed, backend, tolerance)
    return SensitivityResult(
        method=method, parameters=tuple(names), outputs=tuple(values), units=units,
        indices=indices, constant=tuple(constant), n=n, evaluations=int(U.shape[0]),
        converged=None if method == "morris" else not (disagreements or unresolved),
        disagreements=tuple(disagreements), unresolved=tuple(unresolved),
        tolerance=None if method == "morris" else tolerance, model=model,
        settings={"dispersion": float(dispersion), "seed": seed, "z0": float(z0),
                  "conf_level": float(conf_level), "backend": backend})
