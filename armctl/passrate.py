"""The yield of a Monte Carlo run: the fraction of patients that meet every requirement.

:func:`pass_rate` evaluates a :class:`~armctl.requirements.RequirementSet` on
every patient of a Monte Carlo run (or of a bare patient sample) and gives the
fraction that meet all of it with its Clopper–Pearson interval. The tracking
and torque requirements read the run's arrays; the step requirements (eq. 3.54)
simulate each patient's own Table 5.3 scenario, batched and cut into the
chunks of an :class:`armctl.Engine` (its executor, if any, runs them).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ._display import format_cell, html_table, text_repr
from ._io import JsonResult, jsonable
from ._validate import fraction
from .metrics import SETTLING_THRESHOLD

if TYPE_CHECKING:
    from .requirements import RequirementCheck, RequirementSet

__all__ = ["PassRate", "clopper_pearson", "pass_rate"]

#: Sample interval of the per-patient step scenario in :func:`pass_rate` [s].
_STEP_DT = 5e-4
#: The step scenario's window in :func:`pass_rate` [s]: every patient is evaluated on
#: [0, 0.3] s; only responses not settled by then are evaluated again on the longer
#: window a settling bound needs (three times the bound).
_STEP_WINDOW = 0.3
#: Bytes of response samples per block of the long window (the arrays of
#: :func:`armctl.stepbatch.batch_step_metrics` are about (block, n_z0, 2n, nt) floats).
_STEP_BLOCK_BYTES = 2**28


def _step_grid(t_end):
    return np.linspace(0.0, t_end, int(round(t_end / _STEP_DT)) + 1)


class StepScenarios:
    """Each patient's own Table 5.3 step metrics (eq. 3.54), simulated once per scenario.

    A scenario (model, definition, settling band, excitations) is shared by the
    settling and overshoot requirements that name it; it runs in the chunks of
    ``engine`` (:func:`_linear_chunk`, :func:`_nonlinear_chunk`).
    """

    def __init__(self, mc, engine=None):
        from .engine import as_engine

        self.engine = as_engine(engine)
        self.dofs = mc.nominal.model.dofs
        self.ok = np.asarray(mc.status) == "ok"
        self.patients = list(mc.patients)
        self._runs = {}

    def __call__(self, req, what):
        """``[((label, dof, z0), unit, values (n,))]``: ``what`` of ``req`` on every patient."""
        from .thesis import TABLE_5_3_Z0

        if req.model == "linear" and req.definition == "python-control":
            raise ValueError(f"{type(req).__name__}: the batched Monte Carlo evaluation needs "
                             f"definition 'matlab-r2021a' or 'matlab', got 'python-control'")
        z0s = tuple(req.z0 if req.z0 is not None else TABLE_5_3_Z0)
        key = (req.model, req.definition, getattr(req, "threshold", SETTLING_THRESHOLD), z0s)
        ts, os_, late = self._run(key, _STEP_WINDOW)
        t_end = 3.0 * req.max if what == "settling_time" else _STEP_WINDOW
        if req.model == "linear" and t_end > _STEP_WINDOW and late.any():
            ts, os_ = ts.copy(), os_.copy()
            ts[late], os_[late] = self._run(key, t_end, np.flatnonzero(late),
                                            type(req).__name__)[:2]
        arr = ts if what == "settling_time" else os_
        return [((req.label, dof, z), req.unit, arr[:, k, self.dofs.index(dof)])
                for k, z in enumerate(z0s) for dof in req.coordinates(self.dofs)]

    def _run(self, key, t_end, rows=None, name=""):
        """``(settling times, overshoots, late)`` of the patients ``rows`` (all) on [0, t_end]."""
        if (key, t_end) not in self._runs:
            model, definition, threshold, z0s = key
            rows = np.arange(len(self.patients)) if rows is None else rows
            spec = {"z0": z0s, "definition": definition, "threshold": threshold,
                    "t_end": t_end, "name": name}
            if t_end > _STEP_WINDOW:
                spec["chunk_size"] = _long_window_block(spec, len(self.dofs))
            fn = _linear_chunk if model == "linear" else _nonlinear_chunk
            tasks = [([self.patients[i] for i in rows[sl]], self.ok[rows[sl]], spec)
                     for sl in self.engine.chunks(rows.size)]
            parts = [p for p in self.engine.map(fn, tasks, desc="step scenarios")
                     if p[0].size]
            self._runs[key, t_end] = tuple(np.concatenate(a) for a in zip(*parts, strict=True))
        return self._runs[key, t_end]


def _long_window_block(spec, ndofs):
    """Patients per block of :data:`_STEP_BLOCK_BYTES` on a long window (ValueError: > 4 blocks)."""
    t = _step_grid(spec["t_end"])
    per_patient = 8 * len(spec["z0"]) * 2 * ndofs * t.size
    if per_patient > 4 * _STEP_BLOCK_BYTES:
        most = 4 * _STEP_BLOCK_BYTES / (per_patient / t.size) * _STEP_DT / 3.0
        raise ValueError(f"{spec['name']}: max = {spec['t_end'] / 3.0:g} s needs a "
                         f"{spec['t_end']:g} s window of {t.size} samples per response "
                         f"({per_patient / 2**30:.3g} GiB per patient); give a bound of "
                         f"at most {most:.4g} s")
    return max(1, _STEP_BLOCK_BYTES // per_patient)


def _linear_chunk(task):
    """(m, n_z0, n_dofs) settling times [s] and overshoots [%] of eq. (3.50), batched, and
    the (m,) stable patients not settled on the window (a loose settling bound evaluates
    them again on ``[0, 3·max]``, :class:`StepScenarios`)."""
    from .stepbatch import batch_step_metrics

    patients, _, spec = task
    if not patients:
        return np.empty((0, 0, 0)), np.empty((0, 0, 0)), np.empty(0, dtype=bool)
    b = batch_step_metrics(patients, z0=spec["z0"], timepts=_step_grid(spec["t_end"]),
                           definition=spec["definition"], settling_threshold=spec["threshold"],
                           **({"chunk_size": spec["chunk_size"]} if "chunk_size" in spec else {}))
    return b.settling_time, b.overshoot, ~b.settled.all(axis=(1, 2)) & ~b.unstable


def _nonlinear_chunk(task):
    """(m, n_z0, n_dofs) settling times [s] and overshoots [%] of each patient's eq. (3.43) step.

    The Table 5.3 scenario of :func:`armctl.step_table` with ``model="nonlinear"``
    (released at rest from the z0 equilibrium, no torque, 1 s), batched: the
    Monte Carlo's integrator (:func:`armctl.montecarlo.simulate_patients`,
    ETDRK4) on a 0.5 ms grid, metrics by :func:`armctl.metrics.settling_overshoot`
    about each patient's unforced equilibrium. A patient that is not "ok", has
    no equilibrium or diverges is left at inf (it fails).
    """
    from .metrics import settling_overshoot
    from .montecarlo.pipeline import patient_equilibria, simulate_patients
    from .patients import stack_parameters

    patients, ok, spec = task
    if not patients:
        return np.empty((0, 0, 0)), np.empty((0, 0, 0)), np.empty(0, dtype=bool)
    nd = len(patients[0].model.dofs)
    ts = np.full((len(patients), len(spec["z0"]), nd), np.inf)
    os_ = np.full_like(ts, np.inf)
    late = np.zeros(len(patients), dtype=bool)
    rows = np.flatnonzero(ok)
    if not rows.size:
        return ts, os_, late
    params = stack_parameters([patients[i] for i in rows])
    qf, found_f, _ = patient_equilibria(params, np.zeros(rows.size), "nonlinear")
    t = _step_grid(1.0)
    for k, z in enumerate(spec["z0"]):
        q0, found, _ = patient_equilibria(params, np.full(rows.size, z), "nonlinear")
        use = np.flatnonzero(found & found_f)
        if not use.size:
            continue
        sub = {name: v[use] for name, v in params.items()}
        res = simulate_patients(sub, q0[use], t, np.zeros((use.size, t.size)))
        good = res.status == "ok"
        err = (res.states - qf[use][:, :, None])[good].reshape(-1, t.size)
        step = qf[use][good].reshape(-1)   # yfinal − 0: stepinfo's yinit = 0, as step_table
        s, o = settling_overshoot(t, err, step, spec["threshold"], spec["definition"])
        target = rows[use[good]]
        ts[target, k] = s.reshape(-1, nd)
        os_[target, k] = o.reshape(-1, nd)
    return ts, os_, late


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper–Pearson) confidence interval of a binomial proportion ``k / n``.

    Examples
    --------
    >>> lo, hi = clopper_pearson(990, 1000)
    >>> round(lo, 4), round(hi, 4)
    (0.9817, 0.9952)
    """
    from scipy.stats import beta

    if not (0 <= k <= n and n > 0):
        raise ValueError(f"clopper_pearson needs 0 <= k <= n and n > 0, got k={k}, n={n}")
    fraction("confidence", confidence)
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


@dataclass(frozen=True)
class PassRate(JsonResult):
    """Yield of a Monte Carlo run: the fraction of patients meeting every requirement.

    Attributes
    ----------
    n : int
        Patients.
    n_pass : int
        Patients that meet every requirement (diverged ones never do).
    rate : float
        ``n_pass / n`` [-].
    interval : (float, float)
        Clopper–Pearson interval of ``rate`` at ``confidence`` [-].
    confidence : float
        Confidence level (0.95).
    rows : tuple of (CheckRow, int)
        Per requirement, DOF and z0: the row over all patients (worst value
        among the non-diverged) and its number of failing patients.
    failing : numpy.ndarray of int
        Indices of the failing patients (diverged included).
    diverged : numpy.ndarray of int
        Indices of the patients whose simulation did not finish ("diverged"
        or another non-"ok" status), counted as failures.
    requirements : RequirementSet
        The requirements.
    """

    n: int
    n_pass: int
    rate: float
    interval: tuple
    confidence: float
    rows: tuple
    failing: np.ndarray
    diverged: np.ndarray
    requirements: RequirementSet = field(repr=False)

    @property
    def counts(self) -> dict:
        """``{"requirement dof [z0]": failing patients}``."""
        return {_label(r): k for r, k in self.rows}

    def check(self) -> RequirementCheck:
        """The rows as a :class:`RequirementCheck` (a row passes only if every patient does)."""
        from .requirements import RequirementCheck

        return RequirementCheck(tuple(r for r, _ in self.rows),
                                f"Monte Carlo ({self.n} patients)", self.requirements)

    def _head(self):
        lo, hi = self.interval
        return (f"yield {100 * self.rate:.2f} % ({self.n_pass} of {self.n} patients meet "
                f"{self.requirements.name!r}), {100 * self.confidence:g} % Clopper-Pearson "
                f"interval [{100 * lo:.2f}, {100 * hi:.2f}] %; {len(self.diverged)} diverged")

    __repr__ = text_repr

    def __str__(self) -> str:
        w = max([len("requirement")] + [len(_label(r)) for r, _ in self.rows]) + 2
        lines = [self._head(), f"{'requirement':<{w}}{'failing':>9}  {'worst':>10}  "
                               f"{'bound':>10}  unit"]
        for r, k in self.rows:
            lines.append(f"{_label(r):<{w}}{k:>9d}  {format_cell(r.value):>10}  "
                         f"{format_cell(r.bound):>10}  {r.unit}")
        if len(self.failing):
            shown = ", ".join(str(i) for i in self.failing[:20])
            more = " ..." if len(self.failing) > 20 else ""
            lines.append(f"failing patients: {shown}{more}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        return html_table(["requirement", "failing patients", "worst", "bound", "unit"],
                          [[_label(r), k, r.value, r.bound, r.unit] for r, k in self.rows],
                          caption=self._head())

    def to_dict(self) -> dict:
        """JSON-ready summary (strict JSON: non-finite values as None)."""
        return jsonable({
            "n": self.n, "n_pass": self.n_pass, "rate": self.rate,
            "interval": list(self.interval), "confidence": self.confidence,
            "counts": self.counts, "failing": self.failing, "diverged": self.diverged,
            "rows": [dict(asdict(r), failing=k) for r, k in self.rows],
            "requirements": self.requirements.to_dict()})

    def plot(self, ax=None):
        """Bar chart of the failing patients per requirement row."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 0.25 * len(self.rows) + 1.5))
        ax.barh(range(len(self.rows)), [k for _, k in self.rows], color="tab:red")
        ax.set_yticks(range(len(self.rows)), [_label(r) for r, _ in self.rows], fontsize=7)
        ax.set_xlabel("failing patients")
        ax.set_title(self._head(), fontsize=8)
        ax.invert_yaxis()
        return ax


class _SampleOnly:
    """A :class:`~armctl.patients.PatientSample` seen as a run in which nothing diverged.

    Only the step requirements (evaluated on each patient's own Table 5.3
    scenario) apply; the tracking ones need a Monte Carlo result.
    """

    def __init__(self, sample):
        self.patients = sample.patients
        self.nominal = sample.nominal
        self.status = np.full(len(sample.patients), "ok")
        self.settings = {}

    def __getattr__(self, name):
        if name in ("final_errors", "peak_torque", "settling_time"):
            raise ValueError("this requirement needs a Monte Carlo result (tracking under the "
                             "feedforward), not a PatientSample; only the step requirements "
                             "evaluate on patients alone")
        raise AttributeError(name)


def _label(r):
    z = "" if r.z0 is None else f" z0={r.z0:g}"
    return f"{r.requirement} {r.dof}{z}"


def pass_rate(result, requirements=None, confidence: float = 0.95, engine=None) -> PassRate:
    """Yield of a Monte Carlo run (``MonteCarloResult.pass_rate`` delegates here).

    Parameters
    ----------
    result : MonteCarloResult
        The run.
    requirements : RequirementSet, "thesis-design", "thesis-mc" or a TOML path
        Default :data:`THESIS_MC_REQUIREMENTS` (the thesis's Monte Carlo
        claims, evaluated on the run's arrays). Step requirements (eq. 3.54)
        are evaluated on each patient's own Table 5.3 scenario with the
        requirement's ``model``: the linear one batched (exact solution,
        :func:`armctl.stepbatch.batch_step_metrics`), the nonlinear one batched
        with the Monte Carlo's integrator (the scenario of
        :func:`armctl.step_table`, which :func:`check` uses).
    confidence : float, default 0.95
        Level of the Clopper–Pearson interval.
    engine : armctl.Engine, optional
        Where the patients' step scenarios run (chunks of
        :attr:`armctl.Engine.chunk_size` patients; its executor if any);
        the numbers do not depend on it.

    Returns
    -------
    PassRate
    """
    from .patients import PatientSample
    from .requirements import (
        THESIS_MC_REQUIREMENTS,
        CheckRow,
        _is_monte_carlo,
        _row,
        as_requirement_set,
    )

    if isinstance(result, PatientSample):
        result = _SampleOnly(result)
    elif not _is_monte_carlo(result):
        raise TypeError(f"pass_rate needs a MonteCarloResult or a PatientSample, got "
                        f"{type(result).__name__}")
    reqs = as_requirement_set(THESIS_MC_REQUIREMENTS if requirements is None else requirements)
    n = len(result.patients)
    if n == 0:
        raise ValueError("pass_rate: the Monte Carlo result has no patients")
    ok = np.asarray(result.status) == "ok"
    passed_all = ok.copy()
    rows = []
    steps = StepScenarios(result, engine)
    for r in reqs:
        for (label, dof, z), unit, values in r._patients(result, steps):
            values = np.asarray(values, dtype=float)
            good = ok & np.isfinite(values) & (values <= r.max)
            passed_all &= good
            n_fail = int(np.sum(~good))
            worst = float(np.max(np.where(np.isfinite(values[ok]), values[ok], np.inf))) \
                if ok.any() else math.inf
            note = f"{n_fail} of {n} patients fail" if n_fail else ""
            row = _row(label, dof, z, worst, r.max, unit, note)
            if n_fail and row.passed:   # only diverged patients fail it
                row = CheckRow(row.requirement, row.dof, row.z0, row.value, row.bound,
                               row.unit, row.margin, False, note + " (diverged)")
            rows.append((row, n_fail))
    k = int(passed_all.sum())
    return PassRate(n=n, n_pass=k, rate=k / n, interval=clopper_pearson(k, n, confidence),
                    confidence=float(confidence), rows=tuple(rows),
                    failing=np.nonzero(~passed_all)[0], diverged=np.nonzero(~ok)[0],
                    requirements=reqs)
