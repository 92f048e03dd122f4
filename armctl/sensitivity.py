"""Global sensitivity analysis: which of the eighteen parameters matter (Sobol, Morris).

:func:`sensitivity` varies the fifteen design parameters and L, Lg, J by the
same ±dispersion factors as the Monte Carlo (U[1 − d, 1 + d] on every one,
section 4.3) and attributes the variance of each output to them:

``"equilibrium"``
    The unforced static equilibrium of every DOF (eq. 3.52) [m, rad].
``"step"``
    Settling time [s] and overshoot [%] of every DOF in the Table 5.3
    scenario at ``z0`` (linear model, exact modal solution, batched:
    :func:`armctl.stepbatch.batch_step_metrics`).
``"montecarlo"``
    The Monte Carlo's final tracking errors of every DOF [m, rad] and the
    peak torque [N·m] (nonlinear model under the nominal feedforward,
    batched, through :mod:`armctl.montecarlo.pipeline`).

Methods: ``"sobol"`` (Saltelli sampling, first-order S1 and total ST indices
with bootstrap confidence intervals) and ``"morris"`` (elementary effects,
μ* with its interval and σ). The sampling and the estimators come from SALib
(optional extra ``armctl[sensitivity]``); without it ``"sobol"`` runs on the
same estimators written in numpy over SciPy's scrambled Sobol sequence
(``backend="numpy"``), ``"morris"`` needs SALib.

A Sobol analysis is run at N and checked against its first N/2 base samples
(the convergence check, :attr:`SensitivityResult.converged`).
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field

import numpy as np

from ._display import html_table
from ._io import atomic_open, jsonable
from ._validate import check_choice, check_int, check_params
from .engine import as_engine
from .model import DOF_UNITS, DOFS
from .params import ArmParameters
from .patients import SCALED_PARAMETERS
from .thesis import NOMINAL_Z0

__all__ = ["OUTPUTS", "METHODS", "MIN_N", "SensitivityResult", "sensitivity", "ishigami",
           "ishigami_indices"]

#: Output groups :func:`sensitivity` can compute.
OUTPUTS: tuple[str, ...] = ("equilibrium", "step", "montecarlo")
#: Methods.
METHODS: tuple[str, ...] = ("sobol", "morris")
#: Smallest base sample for each method: Sobol needs N ≥ 16 base points (a
#: bootstrap of fewer is meaningless, and N/2 ≥ 8 for the convergence check);
#: Morris needs ≥ 4 trajectories.
MIN_N: dict[str, int] = {"sobol": 16, "morris": 4}
_DEFAULT_N = {"sobol": 512, "morris": 50}


def ishigami(X, a: float = 7.0, b: float = 0.1):
    """The Ishigami test function ``sin x1 + a sin² x2 + b x3⁴ sin x1`` on [−π, π]³.

    Its Sobol indices are known in closed form (:func:`ishigami_indices`); the
    tests run it through the same estimation path as the arm.
    """
    X = np.asarray(X, dtype=float)
    return np.sin(X[:, 0]) + a * np.sin(X[:, 1]) ** 2 + b * X[:, 2] ** 4 * np.sin(X[:, 0])


def ishigami_indices(a: float = 7.0, b: float = 0.1):
    """Analytic first-order and total Sobol indices of :func:`ishigami` (S1, ST)."""
    v1 = 0.5 * (1 + b * np.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * np.pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / v, np.array([v1 + v13, v2, v13]) / v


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
    """S1, S1_conf, ST, ST_conf from a Saltelli sample's outputs (Saltelli 2010, Jansen)."""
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
    G = Y.reshape(n, d + 2)
    A, AB, B = G[:, 0], G[:, 1:-1], G[:, -1]

    def est(idx):
        a, ab, b = A[idx], AB[idx], B[idx]
        var = np.var(np.r_[a, b])
        s1 = np.mean(b[:, None] * (ab - a[:, None]), axis=0) / var
        st = 0.5 * np.mean((a[:, None] - ab) ** 2, axis=0) / var
        return s1, st

    s1, st = est(np.arange(n))
    rng = np.random.default_rng(seed)
    boot = [est(rng.integers(n, size=n)) for _ in range(n_resamples)]
    z = norm.ppf(0.5 + conf_level / 2)
    s1c = z * np.std([b[0] for b in boot], axis=0, ddof=1)
    stc = z * np.std([b[1] for b in boot], axis=0, ddof=1)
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


def _patients(p, factors, names):
    base = p.to_dict()
    out = []
    for row in factors:
        d = dict(base)
        for name, f in zip(names, row, strict=True):
            d[name] = base[name] * f
        out.append(ArmParameters.from_dict(d))
    return out


def _equilibrium_outputs(patients, z0):
    from .model import equilibrium

    q = np.array([equilibrium(a) for a in patients])
    return {f"equilibrium {dof}": (q[:, i], DOF_UNITS[dof]) for i, dof in enumerate(DOFS)}


def _step_outputs(patients, z0):
    from .stepbatch import batch_step_metrics

    b = batch_step_metrics(patients, z0=z0)
    out = {}
    for i, dof in enumerate(DOFS):
        out[f"settling time {dof}"] = (b.settling_time[:, 0, i], "s")
    for i, dof in enumerate(DOFS):
        out[f"overshoot {dof}"] = (b.overshoot[:, 0, i], "%")
    if b.unstable.any():
        raise ValueError(f"sensitivity: {int(b.unstable.sum())} sampled arms are unstable; "
                         f"reduce the dispersion")
    return out


def _montecarlo_outputs(patients, z0, nominal, t_final=1.0, dt=1e-3, backend="auto"):
    from .feedforward import feedforward_torque
    from .montecarlo.pipeline import nominal_target, patient_equilibria, simulate_patients
    from .patients import stack_parameters
    from .trajectory import reference_batch

    params = stack_parameters(patients)
    n = len(patients)
    t = np.linspace(0.0, t_final, int(round(t_final / dt)) + 1)
    q0, found, causes = patient_equilibria(params, np.full(n, float(z0)), "nonlinear")
    if not np.all(found):
        raise ValueError(f"sensitivity: {int(np.sum(~found))} sampled arms have no static "
                         f"equilibrium; reduce the dispersion")
    refs = reference_batch(q0, nominal_target(nominal, "nonlinear"))
    states = refs.sample(t, precision="double")
    applied = feedforward_torque(nominal, states, model="nonlinear").torque
    res = simulate_patients(params, q0, t, applied, model="nonlinear", backend=backend)
    if not np.all(res.status == "ok"):
        raise ValueError(f"sensitivity: {int(np.sum(res.status != 'ok'))} sampled arms "
                         f"diverged; reduce the dispersion")
    fe = res.states[:, :, -1] - states.position[:, :, -1]
    out = {f"final error {dof}": (fe[:, i], DOF_UNITS[dof]) for i, dof in enumerate(DOFS)}
    out["peak torque"] = (np.max(np.abs(applied), axis=1), "N·m")
    return out


_OUTPUT_FUNCS = {"equilibrium": _equilibrium_outputs, "step": _step_outputs,
                 "montecarlo": _montecarlo_outputs}


def _arm_outputs(p, outputs, dispersion, z0, backend, U):
    """The output groups of the arms of the unit-cube rows ``U``: ``{name: (values, unit)}``."""
    patients = _patients(p, 1.0 - dispersion + 2.0 * dispersion * U, SCALED_PARAMETERS)
    out = {}
    for group in outputs:
        fn = _OUTPUT_FUNCS[group]
        out.update(fn(patients, z0, p, backend=backend) if group == "montecarlo"
                   else fn(patients, z0))
    return out


# ----------------------------------------------------------------- result


@dataclass(frozen=True)
class SensitivityResult:
    """Result of :func:`sensitivity`.

    Attributes
    ----------
    method : str
        ``"sobol"`` or ``"morris"``.
    parameters : tuple of str
        The varied parameters (:data:`armctl.patients.SCALED_PARAMETERS`).
    outputs : tuple of str
        Output names (e.g. ``"settling time z1"``).
    units : dict
        Unit of each output.
    indices : dict
        ``{output: {"S1", "S1_conf", "ST", "ST_conf"}}`` arrays (n_parameters,)
        for Sobol (confidence half-widths at ``conf_level``), ``{"mu_star",
        "mu_star_conf", "sigma"}`` [output unit] for Morris.
    constant : tuple of str
        Outputs with no variance over the sample (no indices).
    n : int
        Base sample size N; ``evaluations`` model runs in total.
    evaluations : int
        Model evaluations.
    converged : bool or None
        Sobol: indices at N and at N/2 agree within the sum of their
        intervals for every parameter and output (None for Morris).
    disagreements : tuple of str
        ``"output / parameter / index"`` entries that did not agree.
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
    settings: dict = field(default_factory=dict)

    @property
    def _key(self):
        return ("ST", "ST_conf") if self.method == "sobol" else ("mu_star", "mu_star_conf")

    def ranked(self, output, k=None):
        """``[(parameter, index, conf)]`` of ``output`` by decreasing ST (Sobol) or μ* (Morris)."""
        if output not in self.indices:
            raise ValueError(f"output must be one of {tuple(self.indices)}, got {output!r}")
        key, conf = self._key
        v, c = self.indices[output][key], self.indices[output][conf]
        order = np.argsort(-v)
        rows = [(self.parameters[j], float(v[j]), float(c[j])) for j in order]
        return rows if k is None else rows[:k]

    def top(self, k: int = 3) -> dict:
        """``{output: [parameter, ...]}``: the ``k`` most influential parameters of each."""
        return {o: [r[0] for r in self.ranked(o, k)] for o in self.indices}

    def _rows(self, k=5):
        rows = []
        for o in self.indices:
            d = self.indices[o]
            for name, *_ in self.ranked(o, k):
                j = self.parameters.index(name)
                if self.method == "sobol":
                    rows.append([o, name, d["S1"][j], d["S1_conf"][j], d["ST"][j],
                                 d["ST_conf"][j]])
                else:
                    rows.append([o, name, d["mu_star"][j], d["mu_star_conf"][j],
                                 d["sigma"][j]])
        return rows

    def _header(self):
        if self.method == "sobol":
            return ["output", "parameter", "S1", "± S1", "ST", "± ST"]
        return ["output", "parameter", "μ* [unit]", "± μ*", "σ [unit]"]

    def _title(self):
        conv = ("" if self.converged is None else
                "; indices at N and N/2 agree within their intervals" if self.converged else
                f"; NOT converged: {len(self.disagreements)} index pairs at N and N/2 "
                f"disagree beyond their intervals")
        return (f"{self.method} sensitivity, ±{100 * self.settings['dispersion']:g} % on "
                f"{len(self.parameters)} parameters, N = {self.n} "
                f"({self.evaluations} model evaluations){conv}")

    def __str__(self) -> str:
        head = self._header()
        lines = [self._title(), "top 5 parameters per output (ranked by "
                 f"{'ST' if self.method == 'sobol' else 'μ*'}):",
                 "  ".join(f"{h:>18}" if i == 0 else f"{h:>9}" for i, h in enumerate(head))]
        for r in self._rows():
            lines.append(f"{r[0]:>18}  " + "  ".join(
                f"{c:>9}" if isinstance(c, str) else f"{c:>9.3g}" for c in r[1:]))
        if self.constant:
            lines.append(f"constant outputs (no variance): {', '.join(self.constant)}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        return html_table(self._header(), self._rows(), caption=self._title())

    def to_dict(self) -> dict:
        """JSON-ready (strict: non-finite values as None)."""
        return jsonable({"method": self.method, "parameters": list(self.parameters),
                         "outputs": list(self.outputs), "units": self.units,
                         "indices": self.indices, "constant": list(self.constant),
                         "n": self.n, "evaluations": self.evaluations,
                         "converged": self.converged, "disagreements": list(self.disagreements),
                         "settings": self.settings})

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`to_dict` as strict JSON."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def save(self, path):
        """Write :meth:`to_json` to ``path`` (atomically)."""
        with atomic_open(path, "w", encoding="utf-8") as fh:
            fh.write(self.to_json())
        return path

    def plot(self, outputs=None, k: int = 8, axes=None):
        """Ranked bar chart per output: ST (and S1) with their intervals, or μ* for Morris.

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
            ax.barh(y, [r[1] for r in rows], xerr=[r[2] for r in rows], color="tab:blue",
                    label="ST" if self.method == "sobol" else "μ*")
            if self.method == "sobol":
                d = self.indices[o]
                s1 = [d["S1"][self.parameters.index(r[0])] for r in rows]
                ax.barh(y, s1, height=0.4, color="tab:orange", label="S1")
            ax.set_yticks(y, [r[0] for r in rows])
            ax.invert_yaxis()
            ax.set_title(o, fontsize=9)
            ax.grid(True, axis="x", alpha=0.3)
        for ax in axes[len(outputs):]:
            ax.set_visible(False)
        axes[0].legend(fontsize=7)
        return axes


# ----------------------------------------------------------------- driver


def _check_outputs(outputs):
    if isinstance(outputs, str):
        outputs = (outputs,)
    try:
        outputs = tuple(outputs)
    except TypeError:
        raise ValueError(f"outputs must be a sequence of {OUTPUTS}, got {outputs!r}") from None
    if not outputs:
        raise ValueError(f"outputs must name at least one of {OUTPUTS}")
    bad = [o for o in outputs if o not in OUTPUTS]
    if bad:
        raise ValueError(f"outputs: unknown output(s) {bad}; known: {OUTPUTS}")
    return tuple(dict.fromkeys(outputs))


def sensitivity(p: ArmParameters | None = None, outputs=("equilibrium", "step"),
                method: str = "sobol", n: int | None = None, dispersion: float = 0.06,
                seed: int = 0, z0: float = NOMINAL_Z0, conf_level: float = 0.95,
                backend: str = "auto", function=None, engine=None) -> SensitivityResult:
    """Global sensitivity of the arm's outputs to its eighteen parameters.

    Parameters
    ----------
    p : ArmParameters, optional
        Nominal arm (default Table 5.2).
    outputs : sequence of {"equilibrium", "step", "montecarlo"}
        Output groups (module docstring).
    method : {"sobol", "morris"}
        Variance-based indices or elementary effects.
    n : int, optional
        Base sample N (Sobol: N·(18 + 2) model evaluations, N a power of 2
        ≥ 16; Morris: N·(18 + 1)). Default 512 (10,240 evaluations) for
        Sobol, 50 trajectories for Morris.
    dispersion : float, default 0.06
        Every parameter times U[1 − d, 1 + d] (the Monte Carlo's ±6 %).
    seed : int, default 0
        Seed of the sample and the bootstrap.
    z0 : float, default 0.15
        Excitation [m] of the step and Monte Carlo scenarios.
    conf_level : float, default 0.95
        Level of the confidence intervals.
    backend : {"auto", "salib", "numpy"}
        Sampling and estimators: SALib (optional extra) or numpy (Sobol only).
    function : callable, optional
        Instead of the arm: ``function(X) -> {name: (values, unit)}`` on the
        unit-cube sample ``X`` (n_eval, d) mapped by the caller (the tests pass
        the Ishigami function through the same estimation path); ``p`` and
        ``outputs`` are then ignored and ``d`` is ``function.dimension``.
        Picklable (a module-level function) to run on an executor.
    engine : armctl.Engine, optional
        Where the model evaluations run: the sample's rows in chunks of
        ``engine.chunk_size`` (default 1000), in this process or on its
        executor (:class:`armctl.Engine`); the indices do not depend on it.

    Returns
    -------
    SensitivityResult

    Examples
    --------
    >>> r = sensitivity(outputs="equilibrium", n=64, backend="numpy")
    >>> r.top(2)["equilibrium theta"]   # the upper-arm length and the elbow spring k4
    ['L', 'k4']
    """
    method = check_choice("method", method, METHODS)
    engine = as_engine(engine)
    backend = check_choice("backend", backend, ("auto", "salib", "numpy"))
    if backend == "auto":
        backend = "salib" if _have_salib() else "numpy"
    if backend == "salib" and not _have_salib():
        raise ImportError("backend='salib' needs SALib: pip install 'armctl[sensitivity]'")
    if method == "morris" and backend != "salib":
        raise ImportError("method='morris' needs SALib: pip install 'armctl[sensitivity]'")
    n = _DEFAULT_N[method] if n is None else n
    n = check_int("n", n, None)
    if n < MIN_N[method]:
        raise ValueError(f"n must be >= {MIN_N[method]} for method {method!r} "
                         f"(base samples), got {n}")
    if method == "sobol" and n & (n - 1):
        raise ValueError(f"n must be a power of 2 for method 'sobol' (Sobol sequence "
                         f"balance), got {n}")
    if not (isinstance(dispersion, int | float) and 0.0 < dispersion < 1.0):
        raise ValueError(f"dispersion must be in (0, 1), got {dispersion!r}")
    seed = check_int("seed", seed, 0)
    if not (0.0 < conf_level < 1.0):
        raise ValueError(f"conf_level must be in (0, 1), got {conf_level!r}")
    if function is None:
        p = ArmParameters.thesis() if p is None else check_params(p, "p")
        outputs = _check_outputs(outputs)
        names = SCALED_PARAMETERS
        d = len(names)
        evaluate = functools.partial(_arm_outputs, p, outputs, dispersion, z0,
                                     engine.resolved_backend())
    else:
        d = int(function.dimension)
        names = tuple(getattr(function, "names", [f"x{i + 1}" for i in range(d)]))
        evaluate = function
    if method == "sobol":
        U = _sobol_sample(d, n, seed, backend)
    else:
        problem, U = _morris(d, n, seed)
    parts = engine.map(evaluate, [U[c] for c in engine.chunks(len(U))], desc="sensitivity")
    values = {k: (np.concatenate([np.asarray(part[k][0], dtype=float) for part in parts]), unit)
              for k, (_, unit) in parts[0].items()}
    indices, constant, disagreements, units = {}, [], [], {}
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
    return SensitivityResult(
        method=method, parameters=tuple(names), outputs=tuple(values), units=units,
        indices=indices, constant=tuple(constant), n=n, evaluations=int(U.shape[0]),
        converged=None if method == "morris" else not disagreements,
        disagreements=tuple(disagreements),
        settings={"dispersion": float(dispersion), "seed": seed, "z0": float(z0),
                  "conf_level": float(conf_level), "backend": backend})
