"""The constrained design optimisation of section 3.4, over every design parameter of the arm.

Eq. (3.53): minimise ``f(x) = Σ_i (OS_i − OS_des)² + (ts_i − ts_des)²`` over the
masses, springs and dampers ``x`` (the arm model's design parameters: Table
5.2's fifteen for the thesis's arm, seventeen for ``arm6``), subject to
the requirements of Table 3.1 on every DOF (settling time < 0.1 s, overshoot
< 15 %) and to physical bounds, by a Lagrange-multiplier method (eq. 3.54):
SciPy's SLSQP (default) or trust-constr.

Scaling (``docs/optimization.md``):

- variables ``u_j = ln(x_j / x_start,j)``: every parameter moves in relative
  terms, a unit step is a factor e whatever its unit, and positivity is
  automatic;
- each term of the objective and each constraint is divided by its
  requirement, so seconds and percent become the same dimensionless
  fraction of their limits: ``f = (1/N) Σ ((OS_i − OS_des)/OS_max)² +
  ((ts_i − ts_des)/ts_max)²`` (N responses: DOFs × excitations) and
  ``g = 1 − ts_i/ts_max ≥ 0``, ``1 − log₂(1 + OS_i/OS_max) ≥ 0`` (the same
  feasible set as ``OS_i ≤ OS_max``; the logarithm keeps the huge overshoots
  of a near-zero final value from swamping the QP).

Each evaluation simulates the linear free response of the Table 5.3
scenario exactly (modal solution on a fixed uniform grid) and measures it with
the interpolated step metrics of :mod:`armctl.metrics`; the gradients are
forward differences computed for the design and its neighbours in one batch.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from ._display import html_table, text_repr
from ._io import jsonable
from ._threads import serial_blas
from ._validate import check_params
from .params import ArmParameters
from .problem import DEFAULT_TARGETS, DesignProblem
from .requirements import Overshoot, RequirementSet, SettlingTime, as_requirement_set
from .stepbatch import (
    DEFAULT_TIMEPTS,
    UNSTABLE_OVERSHOOT,
    UNSTABLE_SETTLING_TIME,
    BatchStepMetrics,
    batch_step_metrics,
    check_definition,
)

__all__ = [
    "DEFAULT_DESIGN_BOUNDS",
    "DEFAULT_TARGETS",
    "DEFAULT_TIMEPTS",
    "UNSTABLE_OVERSHOOT",
    "UNSTABLE_SETTLING_TIME",
    "BatchStepMetrics",
    "DesignProblem",
    "OptimizationHistory",
    "OptimizationResult",
    "batch_step_metrics",
    "design_bounds",
    "evaluate_design",
    "optimize_parameters",
    "random_start",
]




def design_bounds(reference: ArmParameters | None = None) -> dict[str, tuple[float, float]]:
    """Default physical bounds of the design parameters of ``reference``'s arm model.

    Parameters
    ----------
    reference : parameter object, optional
        Centre of the spring and damper ranges (default Table 5.2).

    Returns
    -------
    dict
        ``{name: (lower, upper)}`` in SI units, in design order
        (:meth:`armctl.ArmModel.design_bounds`: each parameter's bounds rule).

    Notes
    -----
    Masses [kg]: Winter's segment mass fractions (hand 0.6 %, forearm 1.6 %,
    upper arm 2.8 % of body mass) for body masses of 40 to 110 kg, i.e.
    ``m1`` 0.24-0.66, ``m2`` 0.64-1.76, ``m3`` 1.12-3.08 kg; they contain
    Table 5.2's 0.42, 1.20, 1.81 kg and the random starts (×0.7-1.3).
    Springs [N/m, N·m/rad] and dampers [N·s/m, N·m·s/rad]: the thesis gives
    no ranges; one decade either side of the reference, a modelling choice
    that keeps every element within an order of magnitude of the thesis's
    arm. Pass your own ``bounds`` to :func:`optimize_parameters` to change them.

    Examples
    --------
    >>> b = design_bounds()
    >>> tuple(round(v, 2) for v in b["m1"])
    (0.24, 0.66)
    """
    ref = ArmParameters.thesis() if reference is None else check_params(reference, "reference")
    return ref.model.design_bounds(ref)


#: :func:`design_bounds` of the thesis's arm at Table 5.2: ``{name: (lower, upper)}`` of its
#: fifteen design parameters [SI units] (not to be confused with the divergence limits of
#: the batched integrators).
DEFAULT_DESIGN_BOUNDS: dict[str, tuple[float, float]] = design_bounds()


def random_start(seed=None, spread=0.3, base: ArmParameters | None = None) -> ArmParameters:
    """A random starting design: each parameter of ``base`` scaled by U[1−spread, 1+spread].

    Parameters
    ----------
    seed : int or numpy.random.Generator, optional
        Random seed or generator.
    spread : float, default 0.3
        Half-width of the uniform factor (0.3: factors in [0.7, 1.3]).
    base : parameter object, optional
        Design to perturb (default Table 5.2; any arm model's).

    Examples
    --------
    >>> p = random_start(1)
    >>> bool(0.7 <= p.k1 / ArmParameters.thesis().k1 <= 1.3)
    True
    """
    if not (isinstance(seed, np.random.Generator) or seed is None
            or (isinstance(seed, int | np.integer) and not isinstance(seed, bool)
                and seed >= 0)):
        raise ValueError(f"seed must be None, a non-negative integer or a "
                         f"numpy.random.Generator, got {seed!r}")
    try:
        spread = float(spread)
    except (TypeError, ValueError):
        raise ValueError(f"spread must be a number in [0, 1), got {spread!r}") from None
    if not (0.0 <= spread < 1.0):
        raise ValueError(f"spread must be in [0, 1), got {spread!r}")
    base = ArmParameters.thesis() if base is None else base
    check_params(base, "base")
    rng = np.random.default_rng(seed)
    x = base.design_vector()
    return type(base).from_design_vector(x * rng.uniform(1.0 - spread, 1.0 + spread, x.size),
                                         base=base)


@dataclass
class OptimizationHistory:
    """Objective, constraint values and parameters at every iteration.

    Attributes
    ----------
    objective : numpy.ndarray, shape (n_iter + 1,)
        Scaled objective at each iterate (row 0 is the start; for SLSQP the
        points where its line search ended, for L-BFGS-B and trust-constr
        those their callbacks report).
    params : numpy.ndarray, shape (n_iter + 1, n_x)
        Design values in :attr:`names` order [SI units].
    settling_time : numpy.ndarray, shape (n_iter + 1, n_z0, n_dofs)
        Settling time of each DOF of the nominal arm [s].
    overshoot : numpy.ndarray, shape (n_iter + 1, n_z0, n_dofs)
        Overshoot of each DOF of the nominal arm [%].
    max_violation : numpy.ndarray, shape (n_iter + 1,)
        Largest scaled constraint violation (0 when feasible).
    names : tuple of str
        The design parameters (``p.model.design``).
    units : dict
        Unit of each design parameter.
    """

    objective: np.ndarray
    params: np.ndarray
    settling_time: np.ndarray
    overshoot: np.ndarray
    max_violation: np.ndarray
    names: tuple = ()
    units: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.objective)

    def to_dict(self) -> dict:
        """JSON-ready lists (non-finite values as None)."""
        return jsonable({"objective": self.objective, "params": self.params,
                         "settling_time": self.settling_time, "overshoot": self.overshoot,
                         "max_violation": self.max_violation, "names": list(self.names)})

    def plot(self, axes=None):
        """Objective and each design parameter against iteration.

        The two-dimensional analog of Figs. 5.6-5.8 (which draw each
        parameter and the objective over the iterations in 3-D). Returns the
        array of axes (four columns; the objective first).
        """
        import matplotlib.pyplot as plt

        if axes is None:
            rows = -(-(len(self.names) + 1) // 4)
            _, axes = plt.subplots(rows, 4, figsize=(13, 2.5 * rows), sharex=True)
        axes = np.asarray(axes).ravel()
        it = np.arange(len(self))
        axes[0].semilogy(it, np.maximum(self.objective, 1e-300), "k.-")
        axes[0].set_title("objective (scaled)")
        for j, name in enumerate(self.names):
            ax = axes[j + 1]
            ax.plot(it, self.params[:, j], ".-")
            ax.set_title(f"{name} [{self.units[name]}]")
        for ax in axes[-4:]:
            ax.set_xlabel("iteration")
        for ax in axes:
            ax.grid(True, alpha=0.3)
        return axes


@dataclass
class OptimizationResult:
    """Result of :func:`optimize_parameters`.

    Attributes
    ----------
    params : ArmParameters
        Optimal design.
    start : ArmParameters
        Starting design.
    history : OptimizationHistory
        Per-iteration record.
    constraints : dict
        Final ``settling_time`` [s] and ``overshoot`` [%] arrays (n_z0, n_dofs) of
        the nominal arm and the scaled constraint values ``g`` (≥ 0 when met).
    multipliers : dict or None
        Lagrange multipliers of the (scaled) constraints at the method's final
        point, ``{"settling_time", "overshoot"}`` arrays (n_z0, n_dofs) (with a
        leading scenario axis for a robust design; NaN where a DOF has no
        constraint), as SciPy reports them (SLSQP's ``multipliers``: ≥ 0,
        zero for inactive constraints; trust-constr's ``v``); None if the
        method gives none or a better feasible earlier iterate is returned
        instead. Multipliers of the bounds are not included.
    nfev : int
        Simulated designs, including those of the finite-difference gradients
        (each with all its robust scenarios).
    nit : int
        Iterations: the designs the method(s) moved to after the start
        (``len(history) - 1``). SciPy's own SLSQP count, which ``maxiter``
        limits, also includes subproblems solved again after a reset of the
        quasi-Newton matrix, so ``nit`` can be smaller than ``maxiter`` at
        the limit.
    wall_time : float
        Elapsed time [s].
    success : bool
        The optimizer's own convergence flag.
    feasible : bool
        Every imposed constraint met by ``params`` on the optimizer's grid
        (and its linear model stable).
    message : str
        The optimizer's message.
    method : str
        ``"SLSQP"`` or ``"trust-constr"``.
    z0 : tuple of float
        Excitations [m] at which the constraints were imposed.
    targets : dict
        ``ts_des`` [s] and ``OS_des`` [%] used.
    bounds : dict
        ``{name: (lower, upper)}`` used.
    objective : float
        Scaled objective of ``params``.
    requirements : RequirementSet
        The requirements (the imposed ones and those only checked).
    check : RequirementCheck or None
        ``params`` checked against ``requirements`` on the full Table 5.3
        simulation (:func:`armctl.check`); None if ``recheck=False``.
    robust : dict or None
        The scenario set of a robust design (``n``, ``dispersion``, ``seed``).
    """

    params: ArmParameters
    start: ArmParameters
    history: OptimizationHistory
    constraints: dict
    multipliers: dict | None
    nfev: int
    nit: int
    wall_time: float
    success: bool
    feasible: bool
    message: str
    method: str
    z0: tuple
    targets: dict
    bounds: dict = field(repr=False)
    objective: float = math.nan
    requirements: RequirementSet | None = field(default=None, repr=False)
    check: object = field(default=None, repr=False)
    robust: dict | None = None

    def plot(self, axes=None):
        """Objective and parameters against iteration (:meth:`OptimizationHistory.plot`)."""
        return self.history.plot(axes=axes)

    def to_dict(self) -> dict:
        """JSON-ready summary (parameters, final constraints, counters, requirement check)."""
        return jsonable({
            "params": self.params.to_dict(), "start": self.start.to_dict(),
            "objective": self.objective, "success": self.success,
            "feasible": self.feasible, "message": self.message, "method": self.method,
            "nfev": self.nfev, "nit": self.nit, "wall_time": self.wall_time,
            "z0": list(self.z0), "targets": dict(self.targets),
            "settling_time": np.asarray(self.constraints["settling_time"]),
            "overshoot": np.asarray(self.constraints["overshoot"]),
            "multipliers": None if self.multipliers is None else
            {k: np.asarray(v) for k, v in self.multipliers.items()},
            "robust": self.robust,
            "requirements": None if self.requirements is None else self.requirements.to_dict(),
            "check": None if self.check is None else self.check.to_dict(),
        })

    def _metric_rows(self):
        return [[z, dof, self.constraints["settling_time"][k, i],
                 self.constraints["overshoot"][k, i]]
                for k, z in enumerate(self.z0) for i, dof in enumerate(self.params.model.dofs)]

    def _parameter_rows(self):
        return [[name, self.params.UNITS[name], getattr(self.params, name),
                 getattr(self.start, name)] for name in self.params.model.design]

    def _summary_line(self):
        return (f"success={self.success} feasible={self.feasible} nit={self.nit} "
                f"nfev={self.nfev} wall_time={self.wall_time:.3f} s "
                f"objective={self.objective:.6g}")

    __repr__ = text_repr

    def __str__(self) -> str:
        lines = [f"optimize_parameters ({self.method}): {self.message}",
                 "  " + self._summary_line()]
        if self.robust is not None:
            lines.append(f"  robust: constraints on the nominal arm and {self.robust['n']} "
                         f"patients at ±{100 * self.robust['dispersion']:g} % "
                         f"(seed {self.robust['seed']})")
        for z, dof, ts, os_ in self._metric_rows():
            if dof == self.params.model.dofs[0]:
                lines.append(f"  z0 = {z:g} m:")
            lines.append(f"    {dof:>5}: settling {ts:.4f} [s]  overshoot {os_:.4f} [%]")
        lines.append("  parameters:")
        for name, unit, v, v0 in self._parameter_rows():
            lines.append(f"    {name:>3} = {v:.6g} [{unit}]  (start {v0:.6g})")
        if self.check is not None:
            lines.append("  requirements on the full Table 5.3 simulation:")
            lines.extend("    " + line for line in str(self.check).splitlines())
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        caption = f"optimize_parameters ({self.method}): {self.message}; {self._summary_line()}"
        parts = [html_table(["z0 [m]", "DOF", "settling time [s]", "overshoot [%]"],
                            self._metric_rows(), caption=caption),
                 html_table(["parameter", "unit", "optimum", "start"], self._parameter_rows(),
                            digits=6)]
        if self.check is not None:
            parts.append(self.check._repr_html_())
        return "".join(parts)


def _check_bounds(bounds, start):
    design = start.model.design
    if bounds is None:
        bounds = {}
    if not isinstance(bounds, dict):
        raise ValueError(f"bounds must be a dict {{name: (lower, upper)}}, got {bounds!r}")
    unknown = sorted(set(bounds) - set(design))
    if unknown:
        raise ValueError(f"bounds: unknown parameter(s) {unknown}; the design parameters of "
                         f"{start.model.name!r} are {design}")
    full = start.model.design_bounds()
    full.update(bounds)
    try:
        lo = np.array([full[n][0] for n in design], dtype=float)
        hi = np.array([full[n][1] for n in design], dtype=float)
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"bounds entries must be (lower, upper) pairs of numbers, "
                         f"got {bounds!r}") from None
    for n, a, b in zip(design, lo, hi, strict=True):
        if not (np.isfinite(a) and np.isfinite(b) and 0 < a < b):
            raise ValueError(f"bounds[{n!r}] must satisfy 0 < lower < upper, got ({a!r}, {b!r})")
    x = start.design_vector()
    outside = [n for n, v, a, b in zip(design, x, lo, hi, strict=True)
               if not (a <= v <= b)]
    if outside:
        raise ValueError(f"start is outside the bounds for {outside}")
    return full, lo, hi


def _requirements(requirements, settling_max, overshoot_max, definition):
    """The requirement set: ``requirements`` or the one the two floats build."""
    if requirements is not None:
        return as_requirement_set(requirements)
    if not (np.isfinite(settling_max) and settling_max > 0):
        raise ValueError(f"settling_max must be finite and > 0 [s], got {settling_max!r}")
    if not (np.isfinite(overshoot_max) and overshoot_max > 0):
        raise ValueError(f"overshoot_max must be finite and > 0 [%], got {overshoot_max!r}")
    check_definition(definition)
    return RequirementSet([SettlingTime(float(settling_max), definition=definition),
                           Overshoot(float(overshoot_max), definition=definition)],
                          name="eq. (3.54)")


def evaluate_design(p: ArmParameters, z0=0.15, settling_max=0.1, overshoot_max=15.0,
                    targets=None, definition="matlab-r2021a", timepts=None,
                    requirements=None):
    """The optimizer's view of one design: metrics, scaled objective and constraints.

    Parameters
    ----------
    p : ArmParameters
        Design to evaluate.
    z0, settling_max, overshoot_max, targets, definition, timepts, requirements
        As in :func:`optimize_parameters`.

    Returns
    -------
    dict
        ``settling_time`` [s] and ``overshoot`` [%] arrays (n_z0, n_dofs),
        ``objective`` (scaled eq. 3.53), ``g`` (scaled constraints, ≥ 0 when
        met), ``unstable`` (the linear model has an eigenvalue with real part
        ≥ 0; its metrics are then :data:`UNSTABLE_SETTLING_TIME` and
        :data:`UNSTABLE_OVERSHOOT`) and ``feasible`` (constraints met and
        stable).

    Examples
    --------
    >>> e = evaluate_design(ArmParameters.thesis())
    >>> round(float(e["settling_time"][0, 0]), 4), e["feasible"]
    (0.0338, False)
    """
    reqs = _requirements(requirements, settling_max, overshoot_max, definition)
    prob = DesignProblem(p, reqs, z0=z0, targets=targets, timepts=timepts)
    ts, os_, unstable = prob.metrics(p.design_vector()[None, :])
    f, g = prob.scores(ts[0], os_[0])
    return {"settling_time": ts[0, 0], "overshoot": os_[0, 0], "objective": float(f), "g": g,
            "unstable": bool(unstable[0].any()),
            "feasible": bool(np.all(g >= 0.0) and not unstable[0].any())}


class _History:
    """The iterates of the optimisation (and the user's callback), one row per design reached."""

    def __init__(self, problem: DesignProblem, callback):
        self.problem = problem
        self.callback = callback
        self.objective, self.params, self.ts, self.os, self.viol = [], [], [], [], []

    def record(self, u):
        """Append the iterate ``u`` (unless it is the last one again)."""
        x = self.problem.x_start * np.exp(u)
        if self.params and np.array_equal(self.params[-1], x):
            return
        f, g, _, _, ts, os_ = self.problem.evaluate(u)
        self.objective.append(f)
        self.params.append(x)
        self.ts.append(ts[0])
        self.os.append(os_[0])
        self.viol.append(float(max(0.0, -np.min(g))))
        if self.callback is not None:
            self.callback(len(self.objective) - 1, f, self.viol[-1])

    def scipy_callback(self, intermediate_result):
        """L-BFGS-B's and trust-constr's callback: called at each iterate."""
        self.record(intermediate_result.x)

    def accepted_gradient(self, u):
        """The objective gradient at ``u``, recording ``u`` as an iterate.

        SLSQP asks for the gradient at its start and at every point its line
        search accepts, i.e. at its iterates; its callback instead sees the
        first trial point of each line search (also when the step is then
        shortened) and is skipped when a reset of the quasi-Newton matrix
        solves an iteration's subproblem again.
        """
        self.record(u)
        return self.problem.objective_gradient(u)

    def best_feasible(self):
        """Index of the feasible iterate with the smallest objective (None if none)."""
        viol, objs = np.array(self.viol), np.array(self.objective)
        feasible = np.nonzero(viol == 0.0)[0]
        if not feasible.size:
            return None
        return int(feasible[np.argmin(objs[feasible])])

    def result(self) -> OptimizationHistory:
        start = self.problem.start
        return OptimizationHistory(
            objective=np.array(self.objective), params=np.array(self.params),
            settling_time=np.array(self.ts), overshoot=np.array(self.os),
            max_violation=np.array(self.viol), names=start.model.design,
            units={n: start.UNITS[n] for n in start.model.design})


def _solve(problem: DesignProblem, u_init, iters, method, tol, ubounds, history):
    """One run of the constrained method from ``u_init``."""
    if method == "SLSQP":
        return scipy.optimize.minimize(
            problem.objective, u_init, jac=history.accepted_gradient, method="SLSQP",
            bounds=ubounds, constraints=[{"type": "ineq", "fun": problem.constraints,
                                          "jac": problem.constraints_jacobian}],
            options={"maxiter": iters, "ftol": tol})
    con = scipy.optimize.NonlinearConstraint(problem.constraints, 0.0, np.inf,
                                             jac=problem.constraints_jacobian)
    return scipy.optimize.minimize(
        problem.objective, u_init, jac=problem.objective_gradient, hess=scipy.optimize.BFGS(),
        method="trust-constr", bounds=ubounds, constraints=[con],
        options={"maxiter": iters, "gtol": tol, "xtol": tol}, callback=history.scipy_callback)


def _restoration(problem: DesignProblem, res, maxiter, method, tol, ubounds, history):
    """Feasibility phase after an infeasible stop; returns ``(res, restored)``.

    L-BFGS-B minimises the summed squared constraint violations within the
    bounds, then the constrained method restarts once from there.
    """
    nit = int(getattr(res, "nit", 0))
    u = np.clip(res.x, ubounds.lb, ubounds.ub)
    if np.min(problem.constraints(u)) >= 0.0 or nit >= maxiter:
        return res, False
    phase1 = scipy.optimize.minimize(
        problem.violation, u, jac=True, method="L-BFGS-B", bounds=ubounds,
        options={"maxiter": maxiter - nit}, callback=history.scipy_callback)
    nit += int(phase1.nit)
    res = _solve(problem, phase1.x, max(maxiter - nit, 1), method, tol, ubounds, history)
    res.nit = nit + int(getattr(res, "nit", 0))
    return res, True


def _multipliers(res, method, problem: DesignProblem, n: int):
    """Lagrange multipliers of the constraints as SciPy reports them (None if it gives none)."""
    raw = getattr(res, "multipliers", None) if method == "SLSQP" else None
    if method == "trust-constr" and getattr(res, "v", None) is not None:
        raw = np.asarray(res.v[0], dtype=float)
    if raw is None:
        return None
    raw = np.asarray(raw, dtype=float).reshape(-1)[:n]
    if raw.size != n:
        return None
    out = problem.unflatten_constraints(raw)
    return {k: v[0] for k, v in out.items()} if problem.n_scenarios == 1 else out


def optimize_parameters(start: ArmParameters | None = None, z0=0.15, settling_max=0.1,
                        overshoot_max=15.0, targets=None, bounds=None, method="SLSQP",
                        definition="matlab-r2021a", maxiter=200, tol=1e-8, fd_step=1e-6,
                        timepts=None, callback=None, restoration=True, *, requirements=None,
                        robust=None, recheck=True, engine=None) -> OptimizationResult:
    """Optimise every design parameter of the arm (eqs. 3.53, 3.54, Table 3.1).

    Parameters
    ----------
    start : parameter object, optional
        Starting design (default Table 5.2; any arm model's, e.g.
        ``armctl.arm_model("arm6").defaults()``); also the reference of the
        log-scaled variables. The design parameters are ``start.model.design``.
    z0 : float or sequence of float, default 0.15
        Excitation(s) [m] of the Table 5.3 scenario at which objective and
        constraints are evaluated (the thesis's nominal 15 cm), for the
        requirements that do not name their own.
    settling_max : float, default 0.1
        Settling-time requirement per DOF [s] (Table 3.1); ignored when
        ``requirements`` is given.
    overshoot_max : float, default 15.0
        Overshoot requirement per DOF [%] (Table 3.1); ignored when
        ``requirements`` is given.
    targets : dict, optional
        ``{"settling_time": ts_des [s], "overshoot": OS_des [%]}`` of eq.
        (3.53); missing keys take :data:`DEFAULT_TARGETS` (both 0).
    bounds : dict, optional
        ``{name: (lower, upper)}`` overriding the model's
        (:meth:`armctl.ArmModel.design_bounds`, :func:`design_bounds`).
    method : {"SLSQP", "trust-constr"}
        SciPy method (both Lagrange-multiplier methods).
    definition : {"matlab-r2021a", "matlab"}
        Step-metric definition of the two-float shortcut (the thesis's by default).
    maxiter : int, default 200
        Iteration limit.
    tol : float, default 1e-8
        Tolerance passed to the method (SLSQP ``ftol``; trust-constr
        ``gtol``/``xtol``).
    fd_step : float, default 1e-6
        Forward-difference step in the log variables.
    timepts : array_like, optional
        Uniform evaluation grid [s] (default ``DEFAULT_TIMEPTS``, 0.5 ms on
        [0, 0.3] s); ``yfinal`` is the exact equilibrium (eq. 3.52).
    callback : callable, optional
        ``callback(iteration, objective, max_violation)`` after each
        iteration (progress display).
    restoration : bool, default True
        If the method stops at an infeasible design, run a feasibility phase
        (L-BFGS-B on the summed squared constraint violations, within the
        bounds) and restart the method once from its end.
    requirements : RequirementSet or sequence of requirements, optional
        The constraints (:mod:`armctl.requirements`): every step-scenario
        ``SettlingTime`` and ``Overshoot`` requirement, per DOF and z0. The
        others (e.g. ``PeakTorque``) are checked on the result. Default: the
        set the two floats build, ``SettlingTime(settling_max)`` and
        ``Overshoot(overshoot_max)`` on every DOF.
    robust : int or dict, optional
        Scenario approach: impose the constraints also on ``n`` seeded
        patients (``{"n": 20, "dispersion": 0.06, "seed": 0}``; an int is
        ``n``), each the design with its design parameters, L, Lg and J
        times U[1 − d, 1 + d] factors drawn once (the design changes, the
        factors do not). The objective stays the nominal arm's.
    recheck : bool, default True
        Check the result against ``requirements`` on the full Table 5.3
        simulation (``result.check``).
    engine : armctl.Engine, optional
        Where each evaluation's arms run (:class:`DesignProblem`; the path does not
        depend on it).

    Returns
    -------
    OptimizationResult

    Notes
    -----
    The scaled variables, objective and constraints are those of the module
    docstring (:meth:`DesignProblem.scores`), on the absolute displacements
    with ``yinit = 0`` like Table 5.3. A response not settled within the grid
    gets an extrapolated settling time; an unstable design gets
    :data:`UNSTABLE_SETTLING_TIME` and :data:`UNSTABLE_OVERSHOOT` (infeasible).

    Examples
    --------
    >>> res = optimize_parameters(maxiter=3)
    >>> res.nit <= 3 and res.nfev > 0
    True
    """
    start = ArmParameters.thesis() if start is None else check_params(start, "start")
    _check_run(method, maxiter, callback)
    reqs = _requirements(requirements, settling_max, overshoot_max, definition)
    full_bounds, lo, hi = _check_bounds(bounds, start)
    x_start = start.design_vector()
    ubounds = scipy.optimize.Bounds(np.log(lo / x_start), np.log(hi / x_start))
    problem = DesignProblem(start, reqs, z0=z0, targets=targets, timepts=timepts,
                            fd_step=fd_step, upper=ubounds.ub, robust=robust, engine=engine)
    # SciPy's methods and the evaluations on one BLAS thread: the same numbers, so the
    # same path, for any thread count
    with serial_blas():
        return _optimize(problem, reqs, method, maxiter, tol, ubounds, restoration, callback,
                         recheck, full_bounds)


def _optimize(problem, reqs, method, maxiter, tol, ubounds, restoration, callback, recheck,
              full_bounds) -> OptimizationResult:
    """Run the method (:func:`_run`), choose the result and check it."""
    start, x_start = problem.start, problem.x_start
    t0 = time.perf_counter()
    res, history, restored = _run(problem, method, maxiter, tol, ubounds, restoration, callback)
    u = np.clip(np.asarray(res.x, dtype=float), ubounds.lb, ubounds.ub)
    f, g, _, _, ts, os_ = problem.evaluate(u)
    history.record(u)
    message = str(res.message) + (" (after a feasibility phase)" if restored else "")
    # the method's last point may be worse than a feasible iterate it passed:
    # return the best feasible iterate (the method's multipliers then do not apply)
    best = history.best_feasible()
    mult = _multipliers(res, method, problem, g.size)
    if best is not None and (np.min(g) < 0.0 or history.objective[best] < f):
        u = np.log(history.params[best] / x_start)
        f, g, _, _, ts, os_ = problem.evaluate(u)
        mult = None
        message += f"; returning the best feasible iterate ({best})"
    wall = time.perf_counter() - t0
    params = type(start).from_design_vector(x_start * np.exp(u), base=start)
    _, _, unstable = problem.metrics(params.design_vector()[None, :])
    problem.count -= 1
    check = None
    if recheck:
        from .requirements import check as _check
        check = _check(params, reqs)
    return OptimizationResult(
        params=params, start=start, history=history.result(),
        constraints={"settling_time": ts[0], "overshoot": os_[0], "g": g},
        multipliers=mult, nfev=problem.count, nit=len(history.objective) - 1,
        wall_time=wall, success=bool(res.success),
        feasible=bool(np.all(g >= 0.0) and not unstable.any()), message=message,
        method=method, z0=problem.z0s, targets=problem.targets,
        bounds=full_bounds, objective=f, requirements=reqs, check=check,
        robust=problem.robust)


def _check_run(method, maxiter, callback):
    if method not in ("SLSQP", "trust-constr"):
        raise ValueError(f"method must be 'SLSQP' or 'trust-constr', got {method!r}")
    if not (isinstance(maxiter, int | np.integer) and not isinstance(maxiter, bool)
            and maxiter >= 0):
        raise ValueError(f"maxiter must be a non-negative integer, got {maxiter!r}")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable (iteration, objective, max_violation), "
                        f"got {callback!r}")


def _run(problem, method, maxiter, tol, ubounds, restoration, callback):
    """The method from the start (and the feasibility phase): ``(res, history, restored)``."""
    history = _History(problem, callback)
    u0 = np.zeros(problem.x_start.size)
    history.record(u0)
    if maxiter == 0:
        res = scipy.optimize.OptimizeResult(x=u0, success=False, message="maxiter = 0", nit=0)
        return res, history, False
    res = _solve(problem, u0, maxiter, method, tol, ubounds, history)
    if restoration:
        res, restored = _restoration(problem, res, maxiter, method, tol, ubounds, history)
        return res, history, restored
    return res, history, False
