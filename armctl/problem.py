"""The design problem of eqs. (3.53)/(3.54): scaled objective and constraints of a design.

:class:`DesignProblem` is the optimizer's view of a design (:mod:`armctl.optimize`):
the step requirements become per-DOF, per-excitation bounds of settling time and
overshoot, each design is evaluated with its forward-difference neighbours (and any
robust scenario patients) in one batch of exact linear responses
(:mod:`armctl.stepbatch`), and the results are scaled as the module docstring of
:mod:`armctl.optimize` writes: variables ``u = ln(x / x_start)``, each term divided
by its requirement.
"""

from __future__ import annotations

import numpy as np

from ._threads import serial_blas
from ._validate import check_int, check_params, fraction, positive_float
from .requirements import Overshoot, RequirementSet, SettlingTime, as_requirement_set
from .stepbatch import (
    _AffineArm,
    _check_timepts,
    _LinearSteps,
    _unflatten,
    check_definition,
    check_excitations,
)

__all__ = ["DEFAULT_TARGETS", "DesignProblem"]

#: Default targets of eq. (3.53): ``{"settling_time": ts_des [s], "overshoot": OS_des [%]}``.
#: The thesis does not state them; its aim is "a short settling time and minimal
#: overshoot", so both are zero: the objective rewards every reduction, and the
#: constraints and bounds keep the problem well posed.
DEFAULT_TARGETS: dict[str, float] = {"settling_time": 0.0, "overshoot": 0.0}


def _robust_spec(robust):
    """``robust`` as ``{"n", "dispersion", "seed"}`` (None stays None)."""
    if robust is None or robust is False:
        return None
    spec = {"n": 20, "dispersion": 0.06, "seed": 0}
    if isinstance(robust, dict):
        unknown = sorted(set(robust) - set(spec))
        if unknown:
            raise ValueError(f"robust: unknown key(s) {unknown}; known: {sorted(spec)}")
        spec.update(robust)
    elif isinstance(robust, int | np.integer) and not isinstance(robust, bool):
        spec["n"] = int(robust)
    else:
        raise ValueError(f"robust must be None, a number of patients or a dict "
                         f"{{'n', 'dispersion', 'seed'}}, got {robust!r}")
    return {"n": check_int("robust['n']", spec["n"], 1),
            "dispersion": fraction("robust['dispersion']", spec["dispersion"]),
            "seed": check_int("robust['seed']", spec["seed"], 0)}


def _step_constraints(reqs: RequirementSet, z0, dofs):
    """Bounds (n_z0, n_dofs) of settling time [s] and overshoot [%] from the step requirements.

    Returns ``z0s, ts_max, os_max, definition, threshold, others``; an entry
    without a requirement is ``inf``; ``others`` are the requirements the
    optimizer does not impose (checked on the result).
    """
    steps = [r for r in reqs if isinstance(r, SettlingTime | Overshoot)
             and getattr(r, "scenario", "step") == "step"]
    others = tuple(r for r in reqs if r not in steps)
    if not steps:
        raise ValueError("requirements: the optimizer needs at least one SettlingTime or "
                         "Overshoot requirement of the step scenario")
    definitions = {r.definition for r in steps}
    if len(definitions) > 1:
        raise ValueError(f"requirements: the step requirements use different definitions "
                         f"{sorted(definitions)}; the optimizer needs one")
    definition = check_definition(definitions.pop())
    thresholds = {r.threshold for r in steps if isinstance(r, SettlingTime)}
    if len(thresholds) > 1:
        raise ValueError(f"requirements: settling thresholds differ {sorted(thresholds)}")
    threshold = thresholds.pop() if thresholds else 0.02
    default_z0 = check_excitations(z0)
    z0s = sorted({z for r in steps for z in (r.z0 if r.z0 is not None else default_z0)})
    ts_max = np.full((len(z0s), len(dofs)), np.inf)
    os_max = np.full((len(z0s), len(dofs)), np.inf)
    for r in steps:
        target = ts_max if isinstance(r, SettlingTime) else os_max
        for z in (r.z0 if r.z0 is not None else default_z0):
            k = z0s.index(z)
            for dof in r.coordinates(dofs):
                i = dofs.index(dof)
                target[k, i] = min(target[k, i], r.max)
    return tuple(z0s), ts_max, os_max, definition, threshold, others


def _steps_block(task):
    """``(ts, OS, unstable)`` of one block of arms (:meth:`DesignProblem.metrics`)."""
    steps, flat, n = task
    with serial_blas():
        return steps(*_unflatten(flat, n))[:3]


def _robust_arms(start, robust):
    """The robust scenarios: ``[(_AffineArm(base), design factors)]``, one per seeded patient.

    Patient i's factors (:func:`armctl.patients.patient_factors`, one per
    ``model.scaled_parameters``) multiply the design parameters (applied to
    each design the optimizer tries) and the other scaled parameters (L, Lg,
    J: applied once, to the scenario's base).
    """
    from .patients import patient_factors

    design, scaled = start.model.design, start.model.scaled_parameters
    missing = [n for n in design if n not in scaled]
    if missing:
        raise ValueError(f"robust: the patients' factors cover {scaled}, not the design "
                         f"parameter(s) {missing} of the arm model {start.model.name!r}")
    f, _ = patient_factors(robust["seed"], np.arange(robust["n"]), robust["dispersion"],
                           model=start.model)
    cols = [scaled.index(n) for n in design]
    rest = [(j, n) for j, n in enumerate(scaled) if n not in design]
    return [(_AffineArm(start.replace(**{n: getattr(start, n) * row[j] for j, n in rest})),
             row[cols]) for row in f]


class DesignProblem:
    """Objective and constraints of eqs. (3.53)/(3.54) in log-scaled design variables.

    The optimizer's view of the design problem, one object: the batched
    evaluation of a design and its forward-difference neighbours, the scaled
    objective and constraints with their gradients (cached per point, so
    SciPy's separate calls for value, gradient, constraints and their
    Jacobian cost one batched evaluation), and the squared violation of the
    feasibility phase.

    Parameters
    ----------
    start : parameter object
        Starting design (any arm model's) and reference of the variables
        ``u = ln(x / x_start)``.
    requirements : RequirementSet
        Step-scenario :class:`~armctl.requirements.SettlingTime` and
        :class:`~armctl.requirements.Overshoot` requirements become the
        constraints; the others are checked on the result only.
    z0 : float or sequence of float, default 0.15
        Excitation(s) [m] of requirements that do not name their own.
    targets : dict, optional
        ``ts_des`` [s] and ``OS_des`` [%] of eq. (3.53).
    timepts : array_like, optional
        Evaluation grid (default :data:`DEFAULT_TIMEPTS`).
    fd_step : float, default 1e-6
        Forward-difference step in ``u``.
    upper : array_like, optional
        Upper bounds of ``u`` (a step that would cross one goes backwards).
    robust : dict, optional
        ``{"n", "dispersion", "seed"}``: also impose the constraints on ``n``
        seeded patients whose parameters (the model's ``scaled_parameters``:
        the design parameters, L, Lg and J) are the design's times
        U[1 − d, 1 + d] factors (:func:`armctl.patients.patient_factors`).
    engine : armctl.Engine, optional
        Where the arms of an evaluation (the design, its neighbours, every
        scenario) are simulated: in blocks of its ``chunk_size`` arms on its
        executor. Default: one block in this process. The numbers do not
        depend on it.

    Examples
    --------
    >>> from armctl import ArmParameters
    >>> from armctl.requirements import THESIS_DESIGN_REQUIREMENTS
    >>> prob = DesignProblem(ArmParameters.thesis(), THESIS_DESIGN_REQUIREMENTS)
    >>> f, g = prob.scores(*prob.metrics(prob.x_start[None, :])[:2])
    >>> bool(g.min() < 0)   # Table 5.2 violates y1's overshoot requirement
    True
    """

    def __init__(self, start, requirements, z0=0.15, targets=None, timepts=None,
                 fd_step=1e-6, upper=None, robust=None, engine=None):
        check_params(start, "start")
        if engine is not None:
            from dataclasses import replace

            from .engine import as_engine
            engine = replace(as_engine(engine), quiet=True)   # no bar per evaluation
        self.engine = engine
        reqs = as_requirement_set(requirements)
        self.dofs = start.model.dofs
        (self.z0s, self.ts_max, self.os_max, self.definition, self.threshold,
         self.unconstrained) = _step_constraints(reqs, z0, self.dofs)
        self.requirements = reqs
        tg = dict(DEFAULT_TARGETS)
        if targets is not None:
            unknown = sorted(set(targets) - set(tg))
            if unknown:
                raise ValueError(f"targets: unknown key(s) {unknown}; known: {sorted(tg)}")
            tg.update({k: float(v) for k, v in targets.items()})
        self.targets = tg
        finite_ts = self.ts_max[np.isfinite(self.ts_max)]
        self.t = _check_timepts(timepts, after=float(finite_ts.max()) if finite_ts.size else 0.0)
        self.fd_step = positive_float("fd_step", fd_step)
        self.start = start
        self.x_start = start.design_vector()
        self.upper = np.full(self.x_start.size, np.inf) if upper is None else np.asarray(upper)
        # objective scales: each term divided by its requirement (the default one where a
        # DOF has none), so seconds and percent become fractions of their limits
        self._ts_scale = np.where(np.isfinite(self.ts_max), self.ts_max,
                                  finite_ts.max() if finite_ts.size else 0.1)
        finite_os = self.os_max[np.isfinite(self.os_max)]
        self._os_scale = np.where(np.isfinite(self.os_max), self.os_max,
                                  finite_os.max() if finite_os.size else 15.0)
        self._ts_on = np.isfinite(self.ts_max)
        self._os_on = np.isfinite(self.os_max)
        self.n_terms = len(self.z0s) * len(self.dofs)
        self.steps = _LinearSteps(self.z0s, self.t, self.definition, self.threshold)
        self.robust = _robust_spec(robust)
        self._arms = [(_AffineArm(start), np.ones(self.x_start.size))] + \
            ([] if self.robust is None else _robust_arms(start, self.robust))
        self.count = 0
        self._cache: dict = {}

    @property
    def n_scenarios(self) -> int:
        """Arms the constraints are imposed on: the nominal one plus the robust patients."""
        return len(self._arms)

    def matrices(self, X):
        """``(M, C, K, F0, b_z0)`` of eq. (3.50) for design vectors ``X`` (nb, n_x), nominal arm.

        Shapes (nb, n, n) ×3, (nb, n), (nb, n): mass, damping, stiffness
        matrices, the load at z0 = 0 and the z0 column of the input matrix.
        """
        M, NKC, NFB = self._arms[0][0](np.atleast_2d(X))
        n = len(self.dofs)
        return M, -NKC[..., n:], -NKC[..., :n], -NFB[..., 0], -NFB[..., 1]

    def metrics(self, X):
        """``(ts, OS, unstable)`` for design vectors ``X`` (nb, n_x).

        ``ts`` [s] and ``OS`` [%] have shape (nb, n_scenarios, n_z0, n_dofs)
        (scenario 0 is the nominal arm), ``unstable`` (nb, n_scenarios).
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        nb = X.shape[0]
        self.count += nb
        flat = np.concatenate([arm.const + (X * f) @ arm.slope for arm, f in self._arms])
        if self.engine is None:
            ts, os_, unstable, _ = self.steps(*_unflatten(flat, len(self.dofs)))
        else:
            tasks = [(self.steps, flat[sl], len(self.dofs))
                     for sl in self.engine.chunks(len(flat))]
            ts, os_, unstable = (np.concatenate(a) for a in
                                 zip(*self.engine.map(_steps_block, tasks), strict=True))
        S = self.n_scenarios
        shape = (S, nb) + ts.shape[1:]
        return (np.swapaxes(ts.reshape(shape), 0, 1), np.swapaxes(os_.reshape(shape), 0, 1),
                unstable.reshape(S, nb).T)

    def scores(self, ts, os_):
        """Scaled objective and constraints from metric arrays (..., n_scenarios, n_z0, n_dofs).

        Objective ``f = (1/N) Σ ((OS_i − OS_des)/OS_max)² + ((ts_i − ts_des)/ts_max)²``
        on the nominal arm; constraints ``1 − ts_i/ts_max ≥ 0`` and
        ``1 − log₂(1 + OS_i/OS_max) ≥ 0`` on every arm, settling entries first.
        """
        ets = (ts[..., 0, :, :] - self.targets["settling_time"]) / self._ts_scale
        eos = (os_[..., 0, :, :] - self.targets["overshoot"]) / self._os_scale
        axes = (-2, -1)
        f = (np.sum(ets**2, axis=axes) + np.sum(eos**2, axis=axes)) / self.n_terms
        # overshoot: a monotone transform with the same feasible set that keeps
        # the huge overshoots of a near-zero yfinal (y1) from swamping the QP
        g_ts = (1.0 - ts / self.ts_max)[..., self._ts_on]
        g_os = (1.0 - np.log2(1.0 + np.maximum(os_, 0.0) / self.os_max))[..., self._os_on]
        lead = ts.shape[:-3]
        g = np.concatenate([g_ts.reshape(lead + (-1,)), g_os.reshape(lead + (-1,))], axis=-1)
        return f, g

    def evaluate(self, u):
        """``(f, g, ∇f, ∂g/∂u, ts, OS)`` at ``u`` (one batched evaluation, cached)."""
        u = np.asarray(u, dtype=float)
        key = u.tobytes()
        if key in self._cache:
            return self._cache[key]
        h = self.fd_step
        # forward differences, stepping backwards at an upper bound
        sign = np.where(u + h > self.upper, -1.0, 1.0)
        U = np.vstack([u, u + h * np.diag(sign)])
        ts, os_, _ = self.metrics(self.x_start * np.exp(U))
        f, g = self.scores(ts, os_)
        df = (f[1:] - f[0]) / (h * sign)
        dg = ((g[1:] - g[0]) / (h * sign)[:, None]).T
        out = (float(f[0]), g[0], df, dg, ts[0], os_[0])
        if len(self._cache) > 64:
            self._cache.clear()
        self._cache[key] = out
        return out

    def objective(self, u):
        """Scaled objective at ``u``."""
        return self.evaluate(u)[0]

    def objective_gradient(self, u):
        """Forward-difference gradient of the objective."""
        return self.evaluate(u)[2]

    def constraints(self, u):
        """Scaled constraints (≥ 0 when met)."""
        return self.evaluate(u)[1]

    def constraints_jacobian(self, u):
        """Forward-difference Jacobian of the constraints."""
        return self.evaluate(u)[3]

    def violation(self, u):
        """Summed squared constraint violation and its gradient (the feasibility phase)."""
        _, g, _, dg, _, _ = self.evaluate(u)
        v = np.minimum(g, 0.0)
        return float(v @ v), 2.0 * (v @ dg)

    def unflatten_constraints(self, values):
        """``{"settling_time", "overshoot"}`` arrays (n_scenarios, n_z0, n_dofs) from a flat vector.

        Entries without a constraint are NaN.
        """
        values = np.asarray(values, dtype=float).reshape(-1)
        S = self.n_scenarios
        n_ts = S * int(self._ts_on.sum())
        out = {}
        for name, on, part in (("settling_time", self._ts_on, values[:n_ts]),
                               ("overshoot", self._os_on, values[n_ts:])):
            a = np.full((S,) + on.shape, np.nan)
            a[:, on] = part.reshape(S, -1)
            out[name] = a
        return out
