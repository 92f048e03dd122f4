"""The fifteen-parameter constrained design optimisation of section 3.4.

Eq. (3.53): minimise ``f(x) = Σ_i (OS_i − OS_des)² + (ts_i − ts_des)²`` over the
masses, springs and dampers ``x`` (Table 5.2's fifteen parameters), subject to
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
  ((ts_i − ts_des)/ts_max)²`` and ``g = 1 − ts_i/ts_max ≥ 0``,
  ``1 − OS_i/OS_max ≥ 0``.

Each evaluation simulates the linear free response of the Table 5.3
scenario exactly (modal solution on a fixed uniform grid) and measures it with
the interpolated step metrics of :mod:`armctl.metrics`; the gradients are
forward differences computed for the sixteen parameter sets in one batch.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from .metrics import _settling_overshoot_error
from .model import (
    DOFS,
    damping_matrix,
    input_matrix,
    load_vector,
    mass_matrix,
    stiffness_matrix,
)
from .params import DESIGN_PARAMETERS, PARAMETER_UNITS, ArmParameters
from .steps import modal_free_response

__all__ = [
    "DEFAULT_BOUNDS",
    "DEFAULT_TARGETS",
    "OptimizationHistory",
    "OptimizationResult",
    "design_bounds",
    "evaluate_design",
    "optimize_parameters",
    "random_start",
]

#: Default targets of eq. (3.53): ``{"settling_time": ts_des [s], "overshoot": OS_des [%]}``.
#: The thesis does not state them; its aim is "a short settling time and minimal
#: overshoot", so both are zero: the objective rewards every reduction, and the
#: constraints and bounds keep the problem well posed.
DEFAULT_TARGETS: dict[str, float] = {"settling_time": 0.0, "overshoot": 0.0}

# Anthropometric segment masses: Winter's (2009) mass fractions of body mass
# (hand 0.006, forearm 0.016, upper arm 0.028) for adults of 40-110 kg.
_BODY_MASS_RANGE = (40.0, 110.0)
_MASS_FRACTIONS = {"m1": 0.006, "m2": 0.016, "m3": 0.028}
#: Factor either side of Table 5.2 allowed for springs and dampers.
SPRING_DAMPER_RANGE = 10.0


def design_bounds(reference: ArmParameters | None = None) -> dict[str, tuple[float, float]]:
    """Default physical bounds of the fifteen design parameters.

    Parameters
    ----------
    reference : ArmParameters, optional
        Centre of the spring and damper ranges (default Table 5.2).

    Returns
    -------
    dict
        ``{name: (lower, upper)}`` in SI units (``PARAMETER_UNITS``).

    Notes
    -----
    Masses [kg]: Winter's segment mass fractions (hand 0.6 %, forearm 1.6 %,
    upper arm 2.8 % of body mass) for body masses of 40 to 110 kg, i.e.
    ``m1`` 0.24-0.66, ``m2`` 0.64-1.76, ``m3`` 1.12-3.08 kg; they contain
    Table 5.2's 0.42, 1.20, 1.81 kg and the random starts (×0.7-1.3).
    Springs [N/m, N·m/rad] and dampers [N·s/m, N·m·s/rad]: the thesis gives
    no ranges; one decade either side of Table 5.2 (``SPRING_DAMPER_RANGE``),
    a modelling choice that keeps every element within an order of magnitude
    of the thesis's arm. Pass your own ``bounds`` to
    :func:`optimize_parameters` to change them.

    Examples
    --------
    >>> b = design_bounds()
    >>> tuple(round(v, 2) for v in b["m1"])
    (0.24, 0.66)
    """
    ref = ArmParameters.thesis() if reference is None else reference
    out = {}
    for name in DESIGN_PARAMETERS:
        if name in _MASS_FRACTIONS:
            f = _MASS_FRACTIONS[name]
            out[name] = (f * _BODY_MASS_RANGE[0], f * _BODY_MASS_RANGE[1])
        else:
            v = getattr(ref, name)
            out[name] = (v / SPRING_DAMPER_RANGE, v * SPRING_DAMPER_RANGE)
    return out


#: :func:`design_bounds` of Table 5.2.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = design_bounds()


def random_start(seed=None, spread=0.3, base: ArmParameters | None = None) -> ArmParameters:
    """A random starting design: each parameter of ``base`` scaled by U[1−spread, 1+spread].

    Parameters
    ----------
    seed : int or numpy.random.Generator, optional
        Random seed or generator.
    spread : float, default 0.3
        Half-width of the uniform factor (0.3: factors in [0.7, 1.3]).
    base : ArmParameters, optional
        Design to perturb (default Table 5.2).

    Examples
    --------
    >>> p = random_start(1)
    >>> bool(0.7 <= p.k1 / ArmParameters.thesis().k1 <= 1.3)
    True
    """
    if not (0.0 <= spread < 1.0):
        raise ValueError(f"spread must be in [0, 1), got {spread!r}")
    base = ArmParameters.thesis() if base is None else base
    rng = np.random.default_rng(seed)
    factors = rng.uniform(1.0 - spread, 1.0 + spread, size=len(DESIGN_PARAMETERS))
    return ArmParameters.from_design_vector(base.design_vector() * factors, base=base)


class _AffineArm:
    """M, C, K, F(0) and the z0 column of F as affine functions of the design vector.

    Every entry of eq. (3.50)'s matrices is affine in the fifteen design
    parameters (for fixed L, Lg, J, θ̃, g), so probing :mod:`armctl.model` at
    the base and at one changed parameter at a time recovers the maps exactly
    (to rounding); the model module stays the single source of the formulas.
    """

    def __init__(self, base: ArmParameters):
        self.base = base
        x0 = base.design_vector()

        def flat(p):
            # layout: M (5x5), -[K C] (5x10), -[F(0) b_z0] (5x2), all row-major
            KC = np.hstack([stiffness_matrix(p), damping_matrix(p)])
            FB = np.column_stack([load_vector(p), input_matrix(p)[:, 1]])
            return np.concatenate([mass_matrix(p).ravel(), -KC.ravel(), -FB.ravel()])

        ref = flat(base)
        slope = np.empty((x0.size, ref.size))
        for j in range(x0.size):
            x = x0.copy()
            x[j] *= 2.0
            slope[j] = (flat(ArmParameters.from_design_vector(x, base=base)) - ref) / x0[j]
        self.slope = slope
        self.const = ref - x0 @ slope

    def assemble_fast(self, X):
        """``(M, −[K C], −[F(0) b_z0])`` of shapes (nb, 5, 5), (nb, 5, 10), (nb, 5, 2)."""
        flat = self.const + X @ self.slope
        lead = X.shape[:-1]
        return (flat[..., 0:25].reshape(lead + (5, 5)), flat[..., 25:75].reshape(lead + (5, 10)),
                flat[..., 75:85].reshape(lead + (5, 2)))

    def assemble(self, X):
        """(M, C, K, F0, bz) for a batch of design vectors ``X`` (nb, 15)."""
        M, NKC, NFB = self.assemble_fast(X)
        return [M, -NKC[..., 5:], -NKC[..., :5], -NFB[..., 0], -NFB[..., 1]]


_TOP = np.hstack([np.zeros((5, 5)), np.eye(5)])

#: Settling time [s] assigned to diverging or undamped designs.
_UNSTABLE_TS = 100.0


class _Evaluator:
    """Settling times and overshoots of a batch of designs (linear model)."""

    def __init__(self, base, z0s, timepts, definition, settling_threshold):
        self.arm = _AffineArm(base)
        self.z0s = np.asarray(z0s, dtype=float)
        self.t = np.asarray(timepts, dtype=float)
        self.definition = definition
        self.st = settling_threshold
        self.count = 0
        d = np.diff(self.t)
        self.dt = d[0] if np.allclose(d, d[0], rtol=1e-9, atol=0) else None

    def __call__(self, X):
        """``(ts, OS)`` arrays of shape (nb, n_z0, 5) [s], [%] for designs ``X`` (nb, 15)."""
        X = np.atleast_2d(X)
        nb = X.shape[0]
        self.count += nb
        M, NKC, NFB = self.arm.assemble_fast(X)
        A = np.empty((nb, 10, 10))
        A[:, :5, :] = _TOP
        A[:, 5:, :] = np.linalg.solve(M, NKC)                   # [−M⁻¹K, −M⁻¹C]
        # eq. (3.52) equilibrium and the eq. (3.51) offset per metre of z0
        Q = np.linalg.solve(NKC[..., :5], NFB)
        qf, dq = Q[..., 0], Q[..., 1]
        x0 = np.zeros((nb, 10))
        x0[:, :5] = dq
        with np.errstate(all="ignore"):
            G, w = modal_free_response(A, x0, self.t, return_eigenvalues=True, dt=self.dt)
        nz = self.z0s.size
        # error about the exact final value (eq. 3.52): y − yfinal = z0 · G
        if nz == 1:
            R = self.z0s[0] * G
        else:
            R = self.z0s[None, :, None, None] * G[:, None, :, :]
        R = R.reshape(nb * nz * 5, self.t.size)
        yf = np.repeat(qf[:, None, :], nz, axis=1).reshape(-1) if nz > 1 else qf.reshape(-1)
        bad = ~np.isfinite(R).all(axis=1)
        if bad.any():
            R[bad] = 0.0
        ts, os_ = _settling_overshoot_error(self.t, R, yf, self.st, self.definition)
        late = np.isnan(ts)
        if late.any():
            # not settled within the window: extrapolate with the slowest mode's
            # decay rate sigma, ts = t_end + ln(|e(t_end)| / tol) / sigma, which is
            # continuous with the in-window value and keeps a gradient
            sigma = np.repeat(-np.max(w.real, axis=-1), nz * 5)[late]
            r = R[late]
            if self.definition == "matlab-r2021a":
                tol = self.st * np.abs(r).max(axis=1)
            else:
                tol = self.st * np.abs(yf[late])
            with np.errstate(all="ignore"):
                extra = np.log(np.abs(r[:, -1]) / tol) / sigma
            ts[late] = np.where((sigma > 0) & np.isfinite(extra),
                                self.t[-1] + np.maximum(extra, 0.0), _UNSTABLE_TS)
        ts = np.where(bad, _UNSTABLE_TS, ts)
        os_ = np.where(np.isfinite(os_) & ~bad, os_, 1e3)
        return ts.reshape(nb, nz, 5), os_.reshape(nb, nz, 5)


@dataclass
class OptimizationHistory:
    """Objective, constraint values and parameters at every iteration.

    Attributes
    ----------
    objective : numpy.ndarray, shape (n_iter + 1,)
        Scaled objective (iteration 0 is the start).
    params : numpy.ndarray, shape (n_iter + 1, 15)
        Design values in ``ArmParameters.DESIGN`` order [SI units].
    settling_time : numpy.ndarray, shape (n_iter + 1, n_z0, 5)
        Settling time of each DOF [s].
    overshoot : numpy.ndarray, shape (n_iter + 1, n_z0, 5)
        Overshoot of each DOF [%].
    max_violation : numpy.ndarray, shape (n_iter + 1,)
        Largest scaled constraint violation (0 when feasible).
    """

    objective: np.ndarray
    params: np.ndarray
    settling_time: np.ndarray
    overshoot: np.ndarray
    max_violation: np.ndarray
    names: tuple = DESIGN_PARAMETERS

    def __len__(self) -> int:
        return len(self.objective)

    def to_dict(self) -> dict:
        """JSON-ready lists."""
        return {"objective": self.objective.tolist(), "params": self.params.tolist(),
                "settling_time": self.settling_time.tolist(),
                "overshoot": self.overshoot.tolist(),
                "max_violation": self.max_violation.tolist(), "names": list(self.names)}

    def plot(self, axes=None):
        """Objective and each of the fifteen parameters against iteration.

        The two-dimensional analog of Figs. 5.6-5.8 (which draw each
        parameter and the objective over the iterations in 3-D). Returns the
        array of 16 axes.
        """
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(4, 4, figsize=(13, 10), sharex=True)
        axes = np.asarray(axes).ravel()
        it = np.arange(len(self))
        axes[0].semilogy(it, np.maximum(self.objective, 1e-300), "k.-")
        axes[0].set_title("objective (scaled)")
        for j, name in enumerate(self.names):
            ax = axes[j + 1]
            ax.plot(it, self.params[:, j], ".-")
            ax.set_title(f"{name} [{PARAMETER_UNITS[name]}]")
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
        Final ``settling_time`` [s] and ``overshoot`` [%] arrays (n_z0, 5) and
        the scaled constraint values ``g`` (≥ 0 when met).
    multipliers : dict or None
        Lagrange multipliers of the (scaled) constraints at the method's final
        point, ``{"settling_time", "overshoot"}`` arrays (n_z0, 5), as SciPy
        reports them (SLSQP's
        ``multipliers``: ≥ 0, zero for inactive constraints; trust-constr's
        ``v``); None if the method gives none or a better feasible earlier
        iterate is returned instead. Multipliers of the bounds are not
        included.
    nfev : int
        Objective evaluations: simulated designs, including those of the
        finite-difference gradients.
    nit : int
        Iterations.
    wall_time : float
        Elapsed time [s].
    success : bool
        The optimizer's own convergence flag.
    feasible : bool
        Every constraint met by ``params``.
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

    def plot(self, axes=None):
        """Objective and parameters against iteration (:meth:`OptimizationHistory.plot`)."""
        return self.history.plot(axes=axes)

    def to_dict(self) -> dict:
        """JSON-ready summary (parameters, final constraints, counters)."""
        return {
            "params": self.params.to_dict(), "start": self.start.to_dict(),
            "objective": self.objective, "success": self.success,
            "feasible": self.feasible, "message": self.message, "method": self.method,
            "nfev": self.nfev, "nit": self.nit, "wall_time": self.wall_time,
            "z0": list(self.z0), "targets": dict(self.targets),
            "settling_time": np.asarray(self.constraints["settling_time"]).tolist(),
            "overshoot": np.asarray(self.constraints["overshoot"]).tolist(),
            "multipliers": None if self.multipliers is None else
            {k: np.asarray(v).tolist() for k, v in self.multipliers.items()},
        }

    def __str__(self) -> str:
        lines = [f"optimize_parameters ({self.method}): {self.message}",
                 f"  success={self.success} feasible={self.feasible} nit={self.nit} "
                 f"nfev={self.nfev} wall_time={self.wall_time:.3f} s "
                 f"objective={self.objective:.6g}"]
        for k, z in enumerate(self.z0):
            lines.append(f"  z0 = {z:g} m:")
            for i, dof in enumerate(DOFS):
                lines.append(f"    {dof:>5}: settling {self.constraints['settling_time'][k, i]:.4f}"
                             f" [s]  overshoot {self.constraints['overshoot'][k, i]:.4f} [%]")
        lines.append("  parameters:")
        for name in DESIGN_PARAMETERS:
            lines.append(f"    {name:>3} = {getattr(self.params, name):.6g} "
                         f"[{PARAMETER_UNITS[name]}]  (start {getattr(self.start, name):.6g})")
        return "\n".join(lines)


def _check_bounds(bounds, start):
    if bounds is None:
        bounds = design_bounds()
    unknown = sorted(set(bounds) - set(DESIGN_PARAMETERS))
    if unknown:
        raise ValueError(f"bounds: unknown parameter(s) {unknown}")
    full = dict(design_bounds())
    full.update(bounds)
    lo = np.array([full[n][0] for n in DESIGN_PARAMETERS], dtype=float)
    hi = np.array([full[n][1] for n in DESIGN_PARAMETERS], dtype=float)
    for n, a, b in zip(DESIGN_PARAMETERS, lo, hi, strict=True):
        if not (np.isfinite(a) and np.isfinite(b) and 0 < a < b):
            raise ValueError(f"bounds[{n!r}] must satisfy 0 < lower < upper, got ({a!r}, {b!r})")
    x = start.design_vector()
    outside = [n for n, v, a, b in zip(DESIGN_PARAMETERS, x, lo, hi, strict=True)
               if not (a <= v <= b)]
    if outside:
        raise ValueError(f"start is outside the bounds for {outside}")
    return full, lo, hi


def evaluate_design(p: ArmParameters, z0=0.15, settling_max=0.1, overshoot_max=15.0,
                    targets=None, definition="matlab-r2021a", timepts=None):
    """The optimizer's view of one design: metrics, scaled objective and constraints.

    Parameters
    ----------
    p : ArmParameters
        Design to evaluate.
    z0, settling_max, overshoot_max, targets, definition, timepts
        As in :func:`optimize_parameters`.

    Returns
    -------
    dict
        ``settling_time`` [s] and ``overshoot`` [%] arrays (n_z0, 5),
        ``objective`` (scaled eq. 3.53), ``g`` (scaled constraints, ≥ 0 when
        met) and ``feasible``.

    Examples
    --------
    >>> e = evaluate_design(ArmParameters.thesis())
    >>> round(float(e["settling_time"][0, 0]), 4)
    0.0338
    """
    prob = _Problem(p, z0, settling_max, overshoot_max, targets, definition, timepts)
    ts, os_ = prob.evaluator(p.design_vector()[None, :])
    f, g = prob.scores(ts[0], os_[0])
    return {"settling_time": ts[0], "overshoot": os_[0], "objective": float(f), "g": g,
            "feasible": bool(np.all(g >= 0.0))}


#: Default optimizer time grid: uniform 0.5 ms steps on [0, 0.3] s.
DEFAULT_TIMEPTS = np.linspace(0.0, 0.3, 601)


class _Problem:
    def __init__(self, start, z0, settling_max, overshoot_max, targets, definition, timepts):
        if not isinstance(start, ArmParameters):
            raise TypeError(f"start must be ArmParameters, got {type(start).__name__}")
        z0s = tuple(float(z) for z in np.atleast_1d(np.asarray(z0, dtype=float)))
        if not z0s or not all(np.isfinite(z) and z != 0.0 for z in z0s):
            raise ValueError(f"z0 must be finite and non-zero [m], got {z0!r}")
        if not (np.isfinite(settling_max) and settling_max > 0):
            raise ValueError(f"settling_max must be finite and > 0 [s], got {settling_max!r}")
        if not (np.isfinite(overshoot_max) and overshoot_max > 0):
            raise ValueError(f"overshoot_max must be finite and > 0 [%], got {overshoot_max!r}")
        if definition not in ("matlab-r2021a", "matlab"):
            raise ValueError("definition must be 'matlab-r2021a' or 'matlab' (the "
                             "python-control definition takes crossings at samples and is "
                             f"not continuous), got {definition!r}")
        tg = dict(DEFAULT_TARGETS)
        if targets is not None:
            unknown = sorted(set(targets) - set(tg))
            if unknown:
                raise ValueError(f"targets: unknown key(s) {unknown}; known: {sorted(tg)}")
            tg.update({k: float(v) for k, v in targets.items()})
        t = DEFAULT_TIMEPTS if timepts is None else np.asarray(timepts, dtype=float)
        if t.ndim != 1 or t.size < 3 or t[0] != 0.0 or not np.all(np.diff(t) > 0):
            raise ValueError("timepts must be an increasing 1-D grid starting at 0 [s]")
        if t[-1] <= settling_max:
            raise ValueError(f"timepts must extend beyond settling_max={settling_max} s")
        self.start = start
        self.z0s = z0s
        self.ts_max = float(settling_max)
        self.os_max = float(overshoot_max)
        self.targets = tg
        self.definition = definition
        self.evaluator = _Evaluator(start, z0s, t, definition, 0.02)
        self.n_terms = len(z0s) * len(DOFS)

    def scores(self, ts, os_):
        """Scaled objective and constraints from (n_z0, 5) metric arrays (any leading axes)."""
        ets = (ts - self.targets["settling_time"]) / self.ts_max
        eos = (os_ - self.targets["overshoot"]) / self.os_max
        axes = (-2, -1)
        f = (np.sum(ets**2, axis=axes) + np.sum(eos**2, axis=axes)) / self.n_terms
        # overshoot: a monotone transform with the same feasible set that keeps
        # the huge overshoots of a near-zero yfinal (y1) from swamping the QP
        g_os = 1.0 - np.log2(1.0 + np.maximum(os_, 0.0) / self.os_max)
        g = np.concatenate([(1.0 - ts / self.ts_max).reshape(ts.shape[:-2] + (-1,)),
                            g_os.reshape(os_.shape[:-2] + (-1,))], axis=-1)
        return f, g


def optimize_parameters(start: ArmParameters | None = None, z0=0.15, settling_max=0.1,
                        overshoot_max=15.0, targets=None, bounds=None, method="SLSQP",
                        definition="matlab-r2021a", maxiter=200, tol=1e-8, fd_step=1e-6,
                        timepts=None, callback=None, restoration=True) -> OptimizationResult:
    """Optimise the fifteen design parameters (eqs. 3.53, 3.54, Table 3.1).

    Parameters
    ----------
    start : ArmParameters, optional
        Starting design (default Table 5.2); also the reference of the
        log-scaled variables.
    z0 : float or sequence of float, default 0.15
        Excitation(s) [m] of the Table 5.3 scenario at which objective and
        constraints are evaluated (the thesis's nominal 15 cm).
    settling_max : float, default 0.1
        Settling-time requirement per DOF [s] (Table 3.1).
    overshoot_max : float, default 15.0
        Overshoot requirement per DOF [%] (Table 3.1).
    targets : dict, optional
        ``{"settling_time": ts_des [s], "overshoot": OS_des [%]}`` of eq.
        (3.53); missing keys take :data:`DEFAULT_TARGETS` (both 0).
    bounds : dict, optional
        ``{name: (lower, upper)}`` overriding :func:`design_bounds`.
    method : {"SLSQP", "trust-constr"}
        SciPy method (both Lagrange-multiplier methods).
    definition : {"matlab-r2021a", "matlab"}
        Step-metric definition (the thesis's by default).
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

    Returns
    -------
    OptimizationResult

    Notes
    -----
    Variables ``u = ln(x / x_start)`` bounded by the logarithms of the
    bounds. Objective ``f = (1/N) Σ ((OS_i − OS_des)/OS_max)² + ((ts_i −
    ts_des)/ts_max)²`` over the N = 5·n_z0 responses; constraints ``1 −
    ts_i/ts_max ≥ 0`` and ``1 − OS_i/OS_max ≥ 0``. Both metrics are those of
    the absolute displacements, ``yinit = 0``, like Table 5.3. A response not
    settled within the grid counts as settling at its end.

    Examples
    --------
    >>> res = optimize_parameters(maxiter=3)
    >>> res.nit <= 3 and res.nfev > 0
    True
    """
    start = ArmParameters.thesis() if start is None else start
    if method not in ("SLSQP", "trust-constr"):
        raise ValueError(f"method must be 'SLSQP' or 'trust-constr', got {method!r}")
    if not (isinstance(maxiter, int | np.integer) and maxiter >= 0):
        raise ValueError(f"maxiter must be a non-negative integer, got {maxiter!r}")
    if not (np.isfinite(fd_step) and fd_step > 0):
        raise ValueError(f"fd_step must be finite and > 0, got {fd_step!r}")
    prob = _Problem(start, z0, settling_max, overshoot_max, targets, definition, timepts)
    full_bounds, lo, hi = _check_bounds(bounds, start)
    x_start = start.design_vector()
    ulo, uhi = np.log(lo / x_start), np.log(hi / x_start)
    n = x_start.size
    t0 = time.perf_counter()

    cache = {}

    def evaluate(u):
        key = u.tobytes()
        if key in cache:
            return cache[key]
        # forward differences, stepping backwards at an upper bound
        sign = np.where(u + fd_step > uhi, -1.0, 1.0)
        U = np.vstack([u, u + fd_step * np.diag(sign)])
        ts, os_ = prob.evaluator(x_start * np.exp(U))
        f, g = prob.scores(ts, os_)
        df = (f[1:] - f[0]) / (fd_step * sign)
        dg = ((g[1:] - g[0]) / (fd_step * sign)[:, None]).T
        out = (float(f[0]), g[0], df, dg, ts[0], os_[0])
        if len(cache) > 64:
            cache.clear()
        cache[key] = out
        return out

    hist = {"objective": [], "params": [], "ts": [], "os": [], "viol": []}

    def record(u):
        f, g, _, _, ts, os_ = evaluate(u)
        hist["objective"].append(f)
        hist["params"].append(x_start * np.exp(u))
        hist["ts"].append(ts)
        hist["os"].append(os_)
        hist["viol"].append(float(max(0.0, -np.min(g))))
        if callback is not None:
            callback(len(hist["objective"]) - 1, f, hist["viol"][-1])

    u0 = np.zeros(n)
    record(u0)

    def fun(u):
        return evaluate(u)[0]

    def jac(u):
        return evaluate(u)[2]

    def gfun(u):
        return evaluate(u)[1]

    def gjac(u):
        return evaluate(u)[3]

    ubounds = scipy.optimize.Bounds(ulo, uhi)

    def record_cb(intermediate_result):
        record(intermediate_result.x)

    def solve(u_init, iters):
        if method == "SLSQP":
            return scipy.optimize.minimize(
                fun, u_init, jac=jac, method="SLSQP", bounds=ubounds,
                constraints=[{"type": "ineq", "fun": gfun, "jac": gjac}],
                options={"maxiter": iters, "ftol": tol}, callback=record_cb)
        con = scipy.optimize.NonlinearConstraint(gfun, 0.0, np.inf, jac=gjac)
        return scipy.optimize.minimize(
            fun, u_init, jac=jac, hess=scipy.optimize.BFGS(), method="trust-constr",
            bounds=ubounds, constraints=[con],
            options={"maxiter": iters, "gtol": tol, "xtol": tol}, callback=record_cb)

    def violation(u):
        _, g, _, dg, _, _ = evaluate(u)
        v = np.minimum(g, 0.0)
        return float(v @ v), 2.0 * (v @ dg)

    restored = False
    if maxiter == 0:
        res = scipy.optimize.OptimizeResult(x=u0, success=False, message="maxiter = 0", nit=0)
    else:
        res = solve(u0, maxiter)
        nit = int(getattr(res, "nit", 0))
        if restoration and np.min(evaluate(np.clip(res.x, ulo, uhi))[1]) < 0.0 \
                and nit < maxiter:
            # feasibility phase: minimise the summed squared violations within the
            # bounds, then restart the constrained method once from there
            phase1 = scipy.optimize.minimize(
                violation, np.clip(res.x, ulo, uhi), jac=True, method="L-BFGS-B",
                bounds=ubounds, options={"maxiter": maxiter - nit}, callback=record_cb)
            nit += int(phase1.nit)
            res = solve(phase1.x, max(maxiter - nit, 1))
            res.nit = nit + int(getattr(res, "nit", 0))
            restored = True
    wall = time.perf_counter() - t0
    u = np.clip(np.asarray(res.x, dtype=float), ulo, uhi)
    f, g, _, _, ts, os_ = evaluate(u)
    if not np.array_equal(hist["params"][-1], x_start * np.exp(u)):
        record(u)
    message = str(res.message) + (" (after a feasibility phase)" if restored else "")
    # the method's last point may be worse than a feasible iterate it passed:
    # return the best feasible iterate (the method's multipliers then do not apply)
    viol, objs = np.array(hist["viol"]), np.array(hist["objective"])
    feasible_its = np.nonzero(viol == 0.0)[0]
    chosen_final = True
    if feasible_its.size and (np.min(g) < 0.0 or objs[feasible_its].min() < f):
        best = feasible_its[np.argmin(objs[feasible_its])]
        u = np.log(hist["params"][best] / x_start)
        f, g, _, _, ts, os_ = evaluate(u)
        chosen_final = False
        message += f"; returning the best feasible iterate ({best})"
    nz = len(prob.z0s)
    mult = None
    raw = getattr(res, "multipliers", None) if method == "SLSQP" else None
    if method == "trust-constr" and getattr(res, "v", None) is not None:
        raw = np.asarray(res.v[0], dtype=float)  # as SciPy reports them
    if raw is not None and chosen_final:
        raw = np.asarray(raw, dtype=float).reshape(-1)[: 2 * nz * 5]
        if raw.size == 2 * nz * 5:
            mult = {"settling_time": raw[: nz * 5].reshape(nz, 5),
                    "overshoot": raw[nz * 5:].reshape(nz, 5)}
    history = OptimizationHistory(
        objective=np.array(hist["objective"]), params=np.array(hist["params"]),
        settling_time=np.array(hist["ts"]), overshoot=np.array(hist["os"]),
        max_violation=np.array(hist["viol"]))
    params = ArmParameters.from_design_vector(x_start * np.exp(u), base=start)
    return OptimizationResult(
        params=params, start=start, history=history,
        constraints={"settling_time": ts, "overshoot": os_, "g": g},
        multipliers=mult, nfev=prob.evaluator.count, nit=int(getattr(res, "nit", 0)),
        wall_time=wall, success=bool(res.success), feasible=bool(np.all(g >= 0.0)),
        message=message,
        method=method, z0=prob.z0s, targets=prob.targets,
        bounds=full_bounds, objective=f)
