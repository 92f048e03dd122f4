"""Batched settling time and overshoot of the Table 5.3 scenario (linear model, exact solution).

The optimizer's evaluation, for any batch of arms: eq. (3.50)'s matrices
assembled per arm (or as affine maps of the design vector for a fixed
L, Lg, J), the free response from the z0 equilibrium (eq. 3.51) to the
unforced one (eq. 3.52) solved exactly by the modal decomposition
(:func:`armctl.linear.modal_free_response`) on a uniform grid, and the
interpolated MATLAB step metrics of :mod:`armctl.metrics`. Used by
:mod:`armctl.optimize`, the Monte Carlo yield of :mod:`armctl.requirements`
and :mod:`armctl.sensitivity`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ._threads import serial_blas
from ._validate import check_params, check_z0, fraction, uniform_grid, uniform_step
from .arms import arm_model
from .linear import modal_free_response
from .metrics import settling_overshoot
from .model import _linear_models

__all__ = ["DEFAULT_TIMEPTS", "UNSTABLE_OVERSHOOT", "UNSTABLE_SETTLING_TIME", "BatchStepMetrics",
           "batch_step_metrics", "check_excitations", "check_definition"]


class _AffineArm:
    """M, C, K, F(0) and the z0 column of F as affine functions of the design vector.

    Every entry of eq. (3.50)'s matrices is affine in each design parameter
    (for fixed L, Lg, J, θ̃, g: masses, springs and dampers enter linearly),
    so probing the generated ``linear_model`` at the base and at one changed
    parameter at a time recovers the maps exactly (to rounding); the generated
    equations stay the single source of the formulas.
    """

    def __init__(self, base):
        self.base = base
        model = base.model
        self.n = len(model.dofs)
        x0 = base.design_vector()
        # column 0 the base, column j + 1 the base with design parameter j doubled
        P = np.repeat(model.pack(base)[:, None], x0.size + 1, axis=1)
        for j, name in enumerate(model.design):
            P[model.parameter_names.index(name), j + 1] *= 2.0
        flat = _flat_matrices(P, model)
        self.slope = (flat[1:] - flat[0]) / x0[:, None]
        self.const = flat[0] - x0 @ self.slope

    def __call__(self, X):
        """``(M, −[K C], −[F(0) b_z0])`` of shapes (nb, n, n), (nb, n, 2n), (nb, n, 2)."""
        return _unflatten(self.const + X @ self.slope, self.n)


def _stacked(params, arm):
    """The arm model and parameter vectors (n_parameters, nb) of stacked parameters.

    Each value is checked by its :class:`~armctl.description.Parameter` (the
    smallest and the largest of each array decide for all).
    """
    model = arm_model(arm)
    unknown = sorted(str(k) for k in set(params) - set(model.parameter_names))
    if unknown:
        raise ValueError(f"params: unknown parameter(s) {unknown} of arm model "
                         f"{model.name!r}; known: {list(model.parameter_names)}")
    P = model.pack(params)
    P = P[:, None] if P.ndim == 1 else P
    if P.ndim != 2 or P.shape[1] == 0:
        raise ValueError(f"params must map each parameter to a scalar or an array of shape "
                         f"(n,) with n >= 1, got batch shape {P.shape[1:]}")
    for name, row in zip(model.parameter_names, P, strict=True):
        for value in (float(np.min(row)), float(np.max(row))):
            model.parameter(name).check(value)
    return model, P


def _sequence(params, arm):
    """:func:`_stacked` of a sequence of parameter objects of one arm model."""
    for i, p in enumerate(params):
        check_params(p, f"params[{i}]")
    if not params:
        raise ValueError("params must hold at least one arm")
    model = params[0].model if arm is None else arm_model(arm)
    other = [i for i, p in enumerate(params) if p.model.name != model.name]
    if other:
        raise ValueError(f"params must all be of one arm model: the arm model is "
                         f"{model.name!r}, params[{other[0]}] is "
                         f"{params[other[0]].model.name!r}")
    return _stacked({k: [getattr(p, k) for p in params] for k in model.parameter_names}, model)


def _flat_matrices(P, model, first=0):
    """:func:`_linear_models` flattened: M (n×n), −[K C] (n×2n), −[F(0) b_z0] (n×2) per row.

    ``first`` is the index of the first arm (for the error message).
    """
    M, C, K, F, B = _linear_models(P, model)
    nb = M.shape[0]
    flat = np.concatenate([M.reshape(nb, -1), -np.concatenate([K, C], axis=2).reshape(nb, -1),
                           -np.stack([F, B[:, :, model.inputs.index("z0")]], axis=2)
                           .reshape(nb, -1)], axis=1)
    if not np.all(np.isfinite(flat)):
        i = int(np.argmax(~np.all(np.isfinite(flat), axis=1)))
        raise ValueError(f"params: the linear model (eq. 3.50) of arm {first + i} is not finite "
                         f"(overflow; check the parameters' magnitudes)")
    return flat


def _unflatten(flat, n):
    lead = flat.shape[:-1]
    a, b = n * n, 3 * n * n
    return (flat[..., :a].reshape(lead + (n, n)), flat[..., a:b].reshape(lead + (n, 2 * n)),
            flat[..., b:b + 2 * n].reshape(lead + (n, 2)))


#: Settling time [s] given to a design whose linear response diverges or does
#: not decay (largest eigenvalue real part ≥ 0): a finite stand-in for "never
#: settles", 1000 times the 0.1 s requirement, so that the optimizer sees a
#: large, finite constraint violation. :func:`batch_step_metrics` flags such
#: designs as unstable.
UNSTABLE_SETTLING_TIME = 100.0
#: Overshoot [%] given to a diverging design (and to non-finite overshoots):
#: the finite stand-in for an unbounded overshoot, about 67 times the 15 %
#: requirement (the scaled, log₂-transformed overshoot constraint is then
#: 1 − log₂(1 + 1000/15) ≈ −5.1, a violation the QP can act on without the
#: overflow an infinite value would cause).
UNSTABLE_OVERSHOOT = 1e3

#: Default optimizer time grid: uniform 0.5 ms steps on [0, 0.3] s.
DEFAULT_TIMEPTS = np.linspace(0.0, 0.3, 601)


class _LinearSteps:
    """Settling times and overshoots of the Table 5.3 free response for batches of matrices.

    ``__call__(M, NKC, NFB)`` (the layout of :class:`_AffineArm`, n DOFs)
    returns ``ts, os, unstable, settled``: (nb, n_z0, n) [s], (nb, n_z0, n)
    [%], (nb,) and (nb, n_z0, n) booleans.
    """

    def __init__(self, z0s, timepts, definition, settling_threshold):
        self.z0s = np.asarray(z0s, dtype=float)
        self.t = np.asarray(timepts, dtype=float)
        self.definition = definition
        self.st = float(settling_threshold)
        self.dt = uniform_step(self.t)

    def __call__(self, M, NKC, NFB):
        # one BLAS thread: the eigendecompositions and modal products give the same last
        # bits for any thread count
        with serial_blas():
            return self._metrics(M, NKC, NFB)

    def _metrics(self, M, NKC, NFB):
        nb, n = M.shape[:2]
        A = np.zeros((nb, 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :] = np.linalg.solve(M, NKC)                   # [−M⁻¹K, −M⁻¹C]
        # eq. (3.52) equilibrium and the eq. (3.51) offset per metre of z0
        Q = np.linalg.solve(NKC[..., :n], NFB)
        qf, dq = Q[..., 0], Q[..., 1]
        x0 = np.zeros((nb, 2 * n))
        x0[:, :n] = dq
        with np.errstate(all="ignore"):
            G, w = modal_free_response(A, x0, self.t, return_eigenvalues=True, dt=self.dt)
        unstable = ~(np.max(w.real, axis=-1) < 0.0)
        nz = self.z0s.size
        # error about the exact final value (eq. 3.52): y − yfinal = z0 · G
        if nz == 1:
            R = self.z0s[0] * G
        else:
            R = self.z0s[None, :, None, None] * G[:, None, :, :]
        R = R.reshape(nb * nz * n, self.t.size)
        yf = np.repeat(qf[:, None, :], nz, axis=1).reshape(-1) if nz > 1 else qf.reshape(-1)
        bad = ~np.isfinite(R).all(axis=1) | np.repeat(unstable, nz * n)
        if bad.any():
            R[bad] = 0.0
        ts, os_ = settling_overshoot(self.t, R, yf, self.st, self.definition)
        late = np.isinf(ts) & ~bad
        if late.any():
            # not settled within the window: extrapolate with the slowest mode's
            # decay rate sigma, ts = t_end + ln(|e(t_end)| / tol) / sigma, which is
            # continuous with the in-window value and keeps a gradient
            sigma = np.repeat(-np.max(w.real, axis=-1), nz * n)[late]
            r = R[late]
            if self.definition == "matlab-r2021a":
                tol = self.st * np.abs(r).max(axis=1)
            else:
                tol = self.st * np.abs(yf[late])
            with np.errstate(all="ignore"):
                extra = np.log(np.abs(r[:, -1]) / tol) / sigma
            ts[late] = np.where((sigma > 0) & np.isfinite(extra),
                                self.t[-1] + np.maximum(extra, 0.0), UNSTABLE_SETTLING_TIME)
        ts = np.where(bad, UNSTABLE_SETTLING_TIME, ts)
        os_ = np.where(np.isfinite(os_) & ~bad, os_, UNSTABLE_OVERSHOOT)
        settled = ~(late | bad)
        return (ts.reshape(nb, nz, n), os_.reshape(nb, nz, n), unstable,
                settled.reshape(nb, nz, n))


@dataclass(frozen=True)
class BatchStepMetrics:
    """Settling time and overshoot of the Table 5.3 scenario for a batch of arms.

    Attributes
    ----------
    settling_time : numpy.ndarray, shape (n, n_z0, n_dofs)
        Settling time of each DOF (``dofs`` order) [s]; ``inf`` for an
        unstable arm; past the grid's end, the extrapolation described in
        :func:`batch_step_metrics`.
    overshoot : numpy.ndarray, shape (n, n_z0, n_dofs)
        Overshoot of each DOF [%] (``inf`` for an unstable arm).
    unstable : numpy.ndarray of bool, shape (n,)
        The linear model has an eigenvalue with real part ≥ 0.
    settled : numpy.ndarray of bool, shape (n, n_z0, n_dofs)
        The response settled within the grid.
    z0 : tuple of float
        Excitations [m].
    dofs : tuple of str
        The arm model's coordinates (the last axis).
    """

    settling_time: np.ndarray
    overshoot: np.ndarray
    unstable: np.ndarray
    settled: np.ndarray
    z0: tuple
    dofs: tuple = ()


def check_excitations(z0, name: str = "z0") -> tuple[float, ...]:
    """The excitations of the Table 5.3 scenario: distinct, finite, non-zero numbers [m].

    ``z0`` is one number or a non-empty 1-D sequence; a string, a nested
    sequence, NaN, 0 (no step) or a repeated value is a ValueError naming ``name``.
    """
    if isinstance(z0, (str, bytes)):
        raise ValueError(f"{name} must be a number or a 1-D sequence of numbers [m], "
                         f"got {z0!r}")
    try:
        arr = np.asarray(z0, dtype=object)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim > 1 or arr.size == 0:
        raise ValueError(f"{name} must be a number or a non-empty 1-D sequence of numbers "
                         f"[m], got {z0!r}")
    values = tuple(check_z0(v, name) for v in np.atleast_1d(arr))
    if 0.0 in values:
        raise ValueError(f"{name} must be non-zero [m] (the excitation removed at t = 0), "
                         f"got {z0!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"{name} must not repeat a value [m], got {z0!r}")
    return values


def _check_timepts(timepts, after=0.0):
    t = DEFAULT_TIMEPTS if timepts is None else uniform_grid(timepts, start=0.0)[0]
    if t[-1] <= after:
        raise ValueError(f"timepts must extend beyond the settling-time requirement "
                         f"{after} s, got a grid ending at {t[-1]} s")
    return t


def check_definition(definition):
    """``definition`` if the batched metrics support it ("matlab-r2021a", "matlab")."""
    if definition not in ("matlab-r2021a", "matlab"):
        raise ValueError("definition must be 'matlab-r2021a' or 'matlab' (the "
                         "python-control definition takes crossings at samples and is "
                         f"not continuous), got {definition!r}")
    return definition


def batch_step_metrics(params, z0=0.15, timepts=None, definition="matlab-r2021a",
                       settling_threshold=0.02, chunk_size=256, arm=None) -> BatchStepMetrics:
    """Settling time and overshoot of every DOF for many arms at once (linear model).

    The optimizer's evaluation (exact modal solution of eq. 3.50's free
    response, the Table 5.3 scenario) for any sequence of arms, e.g. Monte
    Carlo patients or the samples of a sensitivity analysis.

    Parameters
    ----------
    params : sequence of parameter objects, or mapping
        The arms (any L, Lg, J): parameter objects all of one arm model
        (``p.model``), or stacked parameters ``{name: array (n,) or scalar}``
        of the model ``arm`` (the output of
        :func:`armctl.patients.patient_parameters`), every parameter given.
    z0 : float or sequence of float, default 0.15
        Excitation(s) removed at t = 0 [m].
    timepts : array_like, optional
        Uniform grid [s] starting at 0 (default :data:`DEFAULT_TIMEPTS`,
        0.5 ms on [0, 0.3] s); ``yfinal`` is the exact equilibrium (eq. 3.52).
    definition : {"matlab-r2021a", "matlab"}
        Step-metric definition (:func:`armctl.step_metrics`).
    settling_threshold : float, default 0.02
        Settling band (fraction, MATLAB ``stepinfo``'s default 2 %).
    chunk_size : int, default 256
        Arms per vectorised block (256 keeps a block in cache; memory ~
        chunk_size · n_z0 · n_dofs · n_t).
    arm : str or ArmModel, optional
        The arm model of stacked ``params`` (default "thesis"); for a
        sequence, if given, the model its arms must be of.

    Returns
    -------
    BatchStepMetrics

    Notes
    -----
    A response still outside the band at the end of the grid gets the
    extrapolation ``ts = t_end + ln(|e(t_end)| / band) / σ`` (σ the decay
    rate of the slowest mode) and ``settled = False``; an unstable arm gets
    ``inf`` for both metrics and ``unstable = True``. Within the grid the
    numbers agree with :func:`armctl.step_table` (1 s, 0.1 ms, yfinal = last
    sample) to about 0.2 %.

    Examples
    --------
    >>> from armctl import ArmParameters
    >>> b = batch_step_metrics([ArmParameters.thesis()], z0=0.15)
    >>> round(float(b.settling_time[0, 0, 0]), 4), bool(b.unstable[0])
    (0.0338, False)
    """
    if isinstance(params, Mapping):
        model, P = _stacked(params, "thesis" if arm is None else arm)
    else:
        model, P = _sequence(list(params), arm)
    z0s = check_excitations(z0)
    t = _check_timepts(timepts)
    check_definition(definition)
    steps = _LinearSteps(z0s, t, definition, fraction("settling_threshold", settling_threshold))
    n, shape = P.shape[1], (P.shape[1], len(z0s), len(model.dofs))
    ts, os_ = np.empty(shape), np.empty(shape)
    unstable, settled = np.zeros(n, dtype=bool), np.zeros(shape, dtype=bool)
    for a in range(0, n, int(chunk_size)):
        sl = slice(a, a + int(chunk_size))
        flat = _flat_matrices(P[:, sl], model, a)
        ts[sl], os_[sl], unstable[sl], settled[sl] = steps(*_unflatten(flat, len(model.dofs)))
    ts[unstable] = np.inf
    os_[unstable] = np.inf
    return BatchStepMetrics(ts, os_, unstable, settled, z0s, model.dofs)
