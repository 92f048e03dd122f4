"""Batched simulation of many patients at once (the Monte Carlo engine).

The patient axis is a batch dimension: one vectorised right-hand side,
:func:`armctl.nonlinear.accelerations` with parameter arrays of shape (n,),
advances a whole chunk of patients together. There is no Python loop over
patients anywhere in a time step.

Nonlinear model — exponential Runge–Kutta (ETDRK4)
    The arm is stiff: at Table 5.2's parameters the fastest eigenvalue of the
    linearisation is real, about −6600 1/s (the elbow-rate mode, damping
    ``ct + c5 L² cos²θ̃ + …`` over the small Schur inertia J), and the
    oscillatory modes reach ~100 Hz. An explicit Runge–Kutta method is held
    by stability to h ≲ 5·10⁻⁴ s. Instead each patient's equations are split
    as ``ẋ = A_i x + N_i(x, t)`` with ``A_i`` the Jacobian of that patient's
    nonlinear model at its initial state; the stiff linear part is
    integrated exactly through matrix exponentials (computed once per chunk,
    batched), the small remainder ``N_i = f_i − A_i x`` (which carries the
    nonlinearity and the torque) by the fourth-order exponential Runge–Kutta
    method of Cox & Matthews [1]_. The torque is a callable evaluated at the
    exact stage times, not interpolated. The step is fixed and lands on the
    output grid (``h = dt / substeps``); its accuracy is verified against
    tight-tolerance solves in ``tests/test_integrators.py``.

Backends
    ``backend="numpy"`` runs the steps as batched numpy expressions (patients
    on the last axis); ``backend="numba"`` runs the same method, patient by
    patient and in parallel threads, in the compiled kernel of
    :mod:`armctl.kernels` (optional extra ``armctl[fast]``), which evaluates
    the accelerations inline. ``"auto"`` (the default) is numba when it is
    importable. The coefficients (Jacobians, φ-functions) are the same numpy
    code for both, and the two agree to 1e-12 (``tests/test_kernels.py``).

Linear model — exact discretization
    ``x_{k+1} = Φ x_k + Γ₁ u_k + Γ₂ (u_{k+1} − u_k)/h`` (first-order hold),
    exact for a torque that is linear between samples, the same convention
    as :func:`control.forced_response`.

References
----------
.. [1] S. M. Cox and P. C. Matthews, "Exponential time differencing for
   stiff systems", J. Comput. Phys. 176 (2002) 430–455.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import kernels
from ._validate import check_choice, uniform_grid
from .etd import _expm_taylor, etd_phi_functions, etdrk4_coefficients
from .nonlinear import (
    EquilibriumError,
    _model_and_P,
    accelerations,
    generalized_forces,
    numerical_jacobian,
)

__all__ = [
    "BatchResult",
    "divergence_limits",
    "batch_equilibrium",
    "batch_jacobian",
    "etd_phi_functions",
    "etdrk4_coefficients",
    "etdrk4_steps",
    "simulate_nonlinear_batch",
    "simulate_linear_batch",
]

#: Divergence limit of an absolute displacement by its unit: a patient whose
#: state leaves them (or becomes NaN) is flagged ``"diverged"``. One metre is
#: more than three arm lengths; an angle must stay within ±π/2 of its nominal.
_LIMIT_BY_UNIT = {"m": 1.0, "rad": math.pi / 2}


def divergence_limits(model) -> tuple[float, ...]:
    """Divergence limits of ``model``'s coordinates [m or rad], in :attr:`~ArmModel.dofs` order."""
    return tuple(_LIMIT_BY_UNIT[model.dof_units[d]] for d in model.dofs)


@dataclass
class BatchResult:
    """States of a batch of patients on the output grid.

    Attributes
    ----------
    time : numpy.ndarray, shape (nt,)
        Output times [s].
    states : numpy.ndarray, shape (n, 2·nq or nq, nt)
        Absolute states in the model's state order (positions, then rates)
        [m, rad, m/s, rad/s]; NaN after a patient diverged.
    status : numpy.ndarray of str, shape (n,)
        ``"ok"`` or ``"diverged"``.
    diverged_at : numpy.ndarray, shape (n,)
        Time of the first output sample out of bounds [s] (NaN if ok).
    method : str
        Integration method.
    step : float
        Internal step [s].
    dofs : int
        Number of coordinates nq.
    """

    time: np.ndarray
    states: np.ndarray
    status: np.ndarray
    diverged_at: np.ndarray
    method: str
    step: float
    dofs: int

    @property
    def positions(self) -> np.ndarray:
        """Displacements ``(n, nq, nt)`` [m, rad]."""
        return self.states[:, :self.dofs]


# -- helpers -------------------------------------------------------------------
def _as_params(params) -> dict:
    if hasattr(params, "to_dict") and not isinstance(params, Mapping):
        params = params.to_dict()
    if not isinstance(params, Mapping):
        raise TypeError(f"params must be a mapping of parameter arrays, got "
                        f"{type(params).__name__}")
    return {k: np.asarray(v, dtype=float) for k, v in params.items()}


def _batch_size(params, *arrays) -> int:
    shapes = [np.shape(v) for v in params.values()] + [np.shape(a) for a in arrays]
    try:
        shape = np.broadcast_shapes(*shapes)
    except ValueError:
        raise ValueError(f"parameter and input shapes do not broadcast: {shapes}") from None
    if len(shape) > 1:
        raise ValueError(f"batch arrays must be 0-d or 1-d (n,), got shape {shape}")
    return shape[0] if shape else 1


def _matvec(M, v):
    """Batched ``M_n @ v_n`` with patients on the last axis: (i, j, n), (j, n) -> (i, n)."""
    return np.einsum("ijn,jn->in", M, v)


def etdrk4_step(x, k, N, eX2, p1h, Gend):
    """One ETDRK4 step (Cox & Matthews 2002) of ``ẋ = A_i x + N_i(x, t)`` for a batch.

    The one step of both batched integrators (open loop here, closed loop in
    :mod:`armctl.closedloop`).

    Parameters
    ----------
    x : numpy.ndarray, shape (d, n)
        States at the start of the step, patients on the last axis.
    k : int
        Index of the step's start among the half-step stage times (``2·step``).
    N : callable
        ``N(x, k)``: the nonlinear remainder at stage time index ``k``, shape (d, n).
    eX2, p1h, Gend : numpy.ndarray
        Half-step propagator, half-step φ1 weight and the end-of-step weights
        from :func:`etdrk4_coefficients`.

    Returns
    -------
    x_next : numpy.ndarray, shape (d, n)
        States at the end of the step.
    v : numpy.ndarray, shape (4·d, n)
        The stacked stage vector ``[x, N_u, N_a + N_b, N_c]`` that the dense
        output weights multiply.
    """
    Nu = N(x, k)
    Eu = _matvec(eX2, x)
    a = Eu + _matvec(p1h, Nu)
    Na = N(a, k + 1)
    bb = Eu + _matvec(p1h, Na)
    Nb = N(bb, k + 1)
    c = _matvec(eX2, a) + _matvec(p1h, 2.0 * Nb - Nu)
    Nc = N(c, k + 2)
    v = np.concatenate([x, Nu, Na + Nb, Nc])
    return _matvec(Gend, v), v


def etdrk4_steps(N, x, coefficients, nsteps, nint, stride, substeps, output):
    """The ETDRK4 stepping loop of both batched integrators (numpy backend).

    Parameters
    ----------
    N : callable
        ``N(x, k)``, as in :func:`etdrk4_step`.
    x : numpy.ndarray, shape (d, n)
        Initial states, patients on the last axis.
    coefficients : tuple of numpy.ndarray
        ``(eX2, p1h, Gend, Gd)`` of :func:`etdrk4_coefficients`, patients on the
        last axis (Gd: (stride, rows, ncol, n)).
    nsteps, nint, stride, substeps : int
        Steps, output intervals, output intervals per step, steps per output.
    output : callable
        ``output(j, m, dense, x)`` after every step that reaches the grid: it
        covers the outputs ``j + 1 .. j + m``; ``dense`` (rows, n, k) holds the
        dense outputs of the first k of them (k = m − 1 when the step ends on
        the grid: the last one is the end state ``x``, else k = m). It stores
        what its integrator keeps and may set diverged patients' columns of
        ``x`` to zero (in place) to keep the arithmetic finite.
    """
    eX2, p1h, Gend, Gd = coefficients
    j = 0
    for step in range(nsteps):
        x, v = etdrk4_step(x, 2 * step, N, eX2, p1h, Gend)
        if (step + 1) % substeps:
            continue
        m = min(stride, nint - j)
        k = m - 1 if m == stride else m
        output(j, m, np.einsum("sijn,jn->ins", Gd[:k], v), x)
        j += m


# -- statics and linearisation --------------------------------------------------
def batch_equilibrium(params, z0=0.0, torque=0.0, *, tol: float = 1e-12,
                      maxiter: int = 30) -> np.ndarray:
    """Static equilibria of the nonlinear model for a batch of patients.

    Parameters
    ----------
    params : mapping
        Parameters ``{name: array (n,) or scalar}``.
    z0 : float or array_like (n,), default 0
        Constant hand excitation [m].
    torque : float or array_like (n,), default 0
        Constant elbow torque [N·m].
    tol : float, default 1e-12
        Convergence tolerance on the Newton step [m, rad].
    maxiter : int, default 30
        Maximum Newton iterations.

    Returns
    -------
    numpy.ndarray, shape (n, nq)
        The coordinates [m, rad] solving eq. (3.43) with q̇ = q̈ = 0.

    Raises
    ------
    RuntimeError
        If Newton's method does not converge for every patient.

    Notes
    -----
    Batched Newton iteration from q = 0 with the central-difference Jacobian
    (:func:`armctl.nonlinear.numerical_jacobian`) of
    :func:`armctl.nonlinear.generalized_forces` (the residual is linear in
    z1..y1, so it converges in a few steps). Each patient stops at its own
    first step below ``tol``, so its equilibrium is the same number whatever
    batch it is solved in. Agrees with :func:`armctl.nonlinear_equilibrium`
    (tested).
    """
    P = _as_params(params)
    model = _model_and_P(P)[0]
    nq, ia = len(model.dofs), model.actuated_index
    z0 = np.asarray(z0, dtype=float)
    torque = np.asarray(torque, dtype=float)
    if not (np.all(np.isfinite(z0)) and np.all(np.isfinite(torque))):
        raise ValueError("z0 and torque must be finite")
    n = _batch_size(P, z0, torque)
    zeros = np.zeros((nq, n))

    def residual(q):
        Q = generalized_forces(q, zeros, P, z0=z0)
        Q[ia] = Q[ia] + torque
        return Q

    q = np.zeros((nq, n))
    active = np.ones(n, dtype=bool)
    for _ in range(maxiter):
        R = residual(q)
        J = np.moveaxis(numerical_jacobian(residual, q), 2, 0)   # (n, nq, nq)
        step = np.linalg.solve(J, -R.T[:, :, None])[:, :, 0].T
        step[:, ~active] = 0.0
        q = q + step
        size = np.max(np.abs(step), axis=0)
        active &= ~(size < tol)            # NaN steps stay active (and fail below)
        if not active.any():
            break
    else:
        raise EquilibriumError(f"batched equilibrium did not converge in {maxiter} iterations "
                               f"(last step {np.max(size[active]):.3g})")
    return q.T


def batch_jacobian(params, x, torque=0.0, z0=0.0) -> np.ndarray:
    """Jacobian of the nonlinear state equations for a batch of patients.

    Parameters
    ----------
    params : mapping
        Parameters ``{name: array (n,)}`` of one arm model.
    x : array_like, shape (2·nq, n)
        States [m, rad, m/s, rad/s] (patients on the last axis).
    torque, z0 : float or array_like (n,)
        Torque on the actuated coordinate [N·m] and hand excitation [m]
        held fixed (ż0 = 0).

    Returns
    -------
    numpy.ndarray, shape (2·nq, 2·nq, n)
        ``∂ẋ/∂x``: the upper half ``[0, I]``, the lower the model's generated
        analytic ``state_jacobian`` (∂q̈/∂x of eq. 3.43).
    """
    P = _as_params(params)
    model, Pv = _model_and_P(P)
    nq = len(model.dofs)
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[0] != 2 * nq:
        raise ValueError(f"x must have shape ({2 * nq}, n) (states, patients), got {x.shape}")
    n = x.shape[1]
    m = _batch_size(P, torque, z0)
    if m not in (1, n):
        raise ValueError(f"params, torque and z0 are for {m} patients, x for {n}")
    A = np.zeros((2 * nq, 2 * nq, n))
    A[np.arange(nq), np.arange(nq, 2 * nq)] = 1.0
    model.equations.state_jacobian(tuple(x), np.asarray(torque, dtype=float),
                                   np.asarray(z0, dtype=float), 0.0, Pv, A[nq:])
    return A


def _check_initial(x0, n, d):
    x0 = np.asarray(x0, dtype=float)
    if x0.shape == (d,):
        x0 = np.broadcast_to(x0, (n, d))
    if x0.shape != (n, d):
        raise ValueError(f"initial_state must have shape ({n}, {d}) or ({d},), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise ValueError("initial_state must be finite")
    return np.array(x0.T)


def check_bounds(bounds, model):
    """Divergence bounds as an (nq, 1) array (None: :func:`divergence_limits`); else ValueError."""
    units = ", ".join(model.dof_units[d] for d in model.dofs)
    return _bounds_column(divergence_limits(model) if bounds is None else bounds,
                          len(model.dofs), units)


def _bounds_column(bounds, nq, units="m, rad"):
    """``bounds`` as an (nq, 1) array of positive numbers (None, inf: no bound); else ValueError."""
    if bounds is None:
        return np.full((nq, 1), np.inf)
    try:
        b = np.asarray(bounds, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        b = np.zeros(0)
    if b.size != nq or not np.all(b > 0):        # (NaN fails; inf: no bound)
        raise ValueError(f"bounds must be {nq} positive numbers [{units}], got {bounds!r}")
    return b[:, None]


class _Watch:
    """Tracks which patients left the physical bounds."""

    def check_block(self, qblock, x, times):
        """Check stored samples ``qblock`` (n, >=nq, m) at ``times`` and end state x."""
        q = qblock[:, :self.bounds.shape[0]]
        with np.errstate(invalid="ignore"):
            off = self.offset.T[:, :, None] if np.ndim(self.offset) else 0.0
            dev = np.abs(q + off) if np.ndim(off) else np.abs(q)
            if (dev <= self.bounds[None]).all() and np.isfinite(x).all():
                return np.zeros(self.bad.shape, dtype=bool)   # (NaN fails <=): all inside
            badk = (~np.isfinite(q) | (dev > self.bounds[None])).any(axis=1)
        badk[:, -1] |= ~np.all(np.isfinite(x), axis=0)
        new = badk.any(axis=1) & ~self.bad
        if new.any():
            first = np.argmax(badk[new], axis=1)
            self.when[new] = np.asarray(times)[first]
            self.bad |= new
        return new

    def __init__(self, n, bounds, offset):
        self.bounds = bounds
        self.offset = 0.0 if offset is None else np.asarray(offset, dtype=float).T
        self.bad = np.zeros(n, dtype=bool)
        self.when = np.full(n, np.nan)

    def check(self, x, t):
        q = x[:self.bounds.shape[0]]
        new = ~np.all(np.isfinite(x), axis=0)
        with np.errstate(invalid="ignore"):
            new |= np.any(np.abs(q + self.offset) > self.bounds, axis=0)
        new &= ~self.bad
        if new.any():
            self.bad |= new
            self.when[new] = t
            x[:, new] = 0.0  # freeze: keep the arithmetic finite for the others
        return self.bad


def simulate_nonlinear_batch(params, initial_state, timepts, torque=0.0, *, z0=0.0,
                             stride: int = 4, substeps: int = 1, bounds=None,
                             method: str = "auto", velocities: bool = True,
                             backend: str = "auto") -> BatchResult:
    """Simulate the nonlinear arm, eq. (3.43), for a batch of patients at once.

    Parameters
    ----------
    params : mapping
        Parameters ``{name: array (n,) or scalar}`` (see
        :func:`armctl.patients.stack_parameters`).
    initial_state : array_like, shape (n, 2·nq) or (2·nq,)
        Absolute initial states [m, rad, m/s, rad/s] at ``timepts[0]`` (the
        model's state order).
    timepts : array_like, shape (nt,)
        Uniformly spaced output times [s].
    torque : float, array_like (n,) or callable, default 0
        Torque on the actuated coordinate [N·m]: a constant, or ``torque(t)`` taking an array of
        times (m,) and returning (n, m) (or (m,) shared by all patients). It
        is evaluated once, at all the exact stage times of the integrator
        (which may run up to one step past ``timepts[-1]``).
    z0 : float or array_like (n,), default 0
        Constant hand excitation for t >= timepts[0] [m] (ż0 = 0).
    stride : int, default 4
        Output intervals per integrator step; the points in between come
        from the method's exact-in-A continuous extension (h = stride·dt).
    substeps : int, default 1
        Integrator steps per output interval (h = dt / substeps); only one of
        ``stride`` and ``substeps`` may exceed 1.
    bounds : sequence of nq floats, optional
        Limits of the absolute coordinates [m, rad] (default
        :func:`divergence_limits`); a patient outside them, or with a
        non-finite state, is flagged ``"diverged"``, and its states are NaN
        from then on.
    method : {"auto", "eig", "expm"}, default "auto"
        How the matrix φ-functions are computed (see
        :func:`etd_phi_functions`; "auto" is eig with expm for patients whose
        eigenvectors are ill-conditioned).
    velocities : bool, default True
        Store the rates too; with False ``states`` holds the
        displacements only (half the memory and dense-output work).
    backend : {"auto", "numpy", "numba"}, default "auto"
        Batched numpy steps, or the compiled kernel of :mod:`armctl.kernels`
        (optional extra ``armctl[fast]``); "auto" is numba when it is
        importable.

    Returns
    -------
    BatchResult

    Raises
    ------
    ValueError
        For a non-uniform grid, bad shapes, a non-finite torque or state, or
        an unknown ``method``/``backend``.
    ImportError
        For ``backend="numba"`` without numba.

    Notes
    -----
    ETDRK4 (Cox & Matthews) on ``ẋ = A_i x + N_i(x, t)`` (see the module
    docstring): four evaluations of eq. (3.43)'s accelerations per step.

    Examples
    --------
    A patient at rest in its equilibrium stays there:

    >>> from armctl import ArmParameters
    >>> P = ArmParameters.thesis().to_dict()
    >>> q = batch_equilibrium(P)
    >>> x0 = np.concatenate([q[0], np.zeros(q.shape[1])])
    >>> r = simulate_nonlinear_batch(P, x0, np.linspace(0, 0.1, 101))
    >>> float(np.max(np.abs(r.positions[0] - q[0][:, None]))) < 1e-12
    True
    """
    P = _as_params(params)
    model = _model_and_P(P)[0]
    nq = len(model.dofs)
    t, dt = uniform_grid(timepts)
    stride, substeps, h, nsteps = _step_plan(dt, t.size - 1, stride, substeps)
    check_choice("method", method, ("auto", "eig", "expm"))
    backend = kernels.resolve_backend(backend)
    z0 = np.asarray(z0, dtype=float)
    x = _check_initial(initial_state, _batch_size(P, z0), 2 * nq)
    n = x.shape[1]
    b = check_bounds(bounds, model)
    T_all = _stage_torques(torque, n, t[0] + 0.5 * h * np.arange(2 * nsteps + 1))
    Ab = np.ascontiguousarray(np.moveaxis(batch_jacobian(P, x, T_all[:, 0], z0), 2, 0))
    nout = 2 * nq if velocities else nq
    # The compiled loop reads every row of the last output when the grid ends inside a step.
    rows = nout if backend == "numpy" or (t.size - 1) % stride == 0 else 2 * nq
    coefficients = etdrk4_coefficients(Ab, h, stride=stride, nout=rows, method=method,
                                       backend=backend)
    steps = _steps_numba if backend == "numba" else _steps_numpy
    out, bad, when = steps(model, P, z0, x, t, T_all, Ab, coefficients, b, stride, substeps,
                           nsteps, nout)
    return BatchResult(time=t, states=out, status=np.where(bad, "diverged", "ok"),
                       diverged_at=when, method=f"ETDRK4, fixed step {h:.3g} s", step=h,
                       dofs=nq)


def _step_plan(dt, nint, stride, substeps):
    """``(stride, substeps, h, nsteps)``: the fixed step [s] and the steps over ``nint`` intervals.

    ``stride`` and ``substeps`` must be >= 1 and not both > 1 (ValueError); the
    last step may run past the grid's end.
    """
    stride, substeps = int(stride), int(substeps)
    if stride < 1 or substeps < 1 or (stride > 1 and substeps > 1):
        raise ValueError(f"stride and substeps must be >= 1 and not both > 1, got "
                         f"stride={stride!r}, substeps={substeps!r}")
    return stride, substeps, dt * stride / substeps, -(-nint * substeps // stride)


def _stage_torques(torque, n, times):
    """``torque`` [N·m] at the stage ``times``, (n, m), writable and C-ordered (one compile).

    ``torque`` is a constant (scalar or (n,)) or ``torque(times)`` of shape (n, m) or (m,).
    """
    if callable(torque):
        T = np.asarray(torque(times), dtype=float)
        try:
            T = np.broadcast_to(T, (n, times.size))
        except ValueError:
            raise ValueError(f"torque(t) must return shape ({n}, {times.size}) or "
                             f"({times.size},), got {T.shape}") from None
    else:
        T = np.asarray(torque, dtype=float)
        if T.ndim > 1 or (T.ndim == 1 and T.size not in (1, n)):
            raise ValueError(f"a constant torque must be a scalar or shape ({n},) [N·m], got "
                             f"shape {T.shape}; pass a callable for a time-varying torque")
        if not np.all(np.isfinite(T)):
            raise ValueError(f"torque must be finite, got {torque!r}")
        T = np.broadcast_to(np.broadcast_to(T.reshape(-1) if T.ndim else T, (n,))[:, None],
                            (n, times.size))
    T = np.array(T, dtype=float, order="C")
    if not np.all(np.isfinite(T)):
        raise ValueError("torque(t) returned non-finite values")
    return T


def _steps_numba(model, P, z0, x, t, T_all, Ab, coefficients, b, stride, substeps, nsteps,
                 nout):
    """``(states, diverged, diverged_at)`` of the open loop by the compiled kernel."""
    n, nq = x.shape[1], x.shape[0] // 2
    return kernels.etdrk4_kernel(
        kernels.model_functions(model), kernels.pack_parameters(P, n),
        np.array(np.broadcast_to(z0, (n,)), dtype=float), np.ascontiguousarray(x.T), T_all,
        *coefficients, np.ascontiguousarray(Ab[:, nq:]), np.ascontiguousarray(b[:, 0]), t,
        stride, substeps, nsteps, nout)


def _steps_numpy(model, P, z0, x, t, T_all, Ab, coefficients, b, stride, substeps, nsteps,
                 nout):
    """``(states, diverged, diverged_at)`` of the open loop by :func:`etdrk4_steps`."""
    def last(M):
        return np.ascontiguousarray(np.moveaxis(M, 0, -1))

    n, nq = x.shape[1], x.shape[0] // 2
    coefficients = tuple(map(last, coefficients))
    Alow = last(Ab[:, nq:])
    out = np.empty((n, nout, t.size))
    out[:, :, 0] = x[:nout].T
    watch = _Watch(n, b, None)
    out[watch.check(x, t[0]), :, 0] = np.nan

    def N(xs, k):
        acc = accelerations(xs[:nq], xs[nq:], P, z0=z0, torque=T_all[:, k])
        return acc - _matvec(Alow, xs)

    def output(j, m, dense, x):
        sl = slice(j + 1, j + m + 1)
        k = dense.shape[2]
        out[:, :, j + 1:j + 1 + k] = np.transpose(dense, (1, 0, 2))
        if k < m:
            out[:, :, j + m] = x[:nout].T
        watch.check_block(out[:, :, sl], x, t[sl])
        if watch.bad.any():
            out[watch.bad, :, sl] = np.where(t[sl] >= watch.when[watch.bad, None, None],
                                             np.nan, out[watch.bad, :, sl])
            x[:, watch.bad] = 0.0

    with np.errstate(over="ignore", invalid="ignore"):
        etdrk4_steps(N, x, coefficients, nsteps, t.size - 1, stride, substeps, output)
    return out, watch.bad, watch.when


def simulate_linear_batch(A, B, initial_state, timepts, torque, *, offset=None,
                          bounds=None) -> BatchResult:
    """Simulate linear patients ``ẋ = A_i x + B_i T`` exactly (first-order hold).

    Parameters
    ----------
    A : array_like, shape (n, 2·nq, 2·nq)
        State matrices [1/s, 1/s²].
    B : array_like, shape (n, 2·nq)
        Torque input columns.
    initial_state : array_like, shape (n, 2·nq)
        Initial states (in the coordinates of A, e.g. deviations).
    timepts : array_like, shape (nt,)
        Uniformly spaced times [s].
    torque : array_like, shape (n, nt) or (nt,)
        Torque samples [N·m], linear between samples.
    offset : array_like, shape (n, nq), optional
        Added to the positions for the bounds check and the output (e.g. the
        equilibrium about which A was formed), so ``states`` are absolute.
    bounds : sequence of nq floats, optional
        Limits of the absolute coordinates (``offset`` added) [m, rad], e.g.
        :func:`divergence_limits` of the arm model; a patient outside them,
        or with a non-finite state, is flagged ``"diverged"``. Default: no
        limits, only non-finite states are flagged (A and B carry no model).

    Returns
    -------
    BatchResult

    Notes
    -----
    ``x_{k+1} = Φ x_k + Γ₁ u_k + Γ₂ (u_{k+1} − u_k)/h`` with
    ``expm(h [[A, B, 0], [0, 0, 1], [0, 0, 0]]) = [[Φ, Γ₁, Γ₂], …]``: exact
    for the piecewise-linear torque (as :func:`control.forced_response`).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 3 or A.shape[1] != A.shape[2] or A.shape[1] % 2:
        raise ValueError(f"A must have shape (n, 2·nq, 2·nq), got {A.shape}")
    n, d = A.shape[:2]
    nq = d // 2
    if B.shape != (n, d):
        raise ValueError(f"B must have shape ({n}, {d}), got {B.shape}")
    t, h = uniform_grid(timepts)
    x = _check_initial(initial_state, n, d)
    try:
        U = np.asarray(torque, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"torque must be an array of torques [N·m] with shape ({n}, {t.size}) "
                         f"or ({t.size},), got {type(torque).__name__}") from None
    if U.shape not in ((n, t.size), (t.size,)):
        raise ValueError(f"torque must have shape ({n}, {t.size}) or ({t.size},) [N·m] "
                         f"(patients × timepts), got shape {U.shape}")
    U = np.broadcast_to(U, (n, t.size))
    if not np.all(np.isfinite(U)):
        raise ValueError("torque must be finite [N·m]")
    off = None
    if offset is not None:
        off = np.asarray(offset, dtype=float)
        if off.shape != (n, nq):
            raise ValueError(f"offset must have shape ({n}, {nq}), got {off.shape}")
    W = np.zeros((n, d + 2, d + 2))
    W[:, :d, :d] = A * h
    W[:, :d, d] = B * h
    W[:, d, d + 1] = h
    E = _expm_taylor(W)
    Phi = np.ascontiguousarray(np.moveaxis(E[:, :d, :d], 0, 2))
    G1 = E[:, :d, d].T.copy()
    G2 = E[:, :d, d + 1].T.copy()
    out = np.empty((n, d, t.size))
    out[:, :, 0] = x.T
    watch = _Watch(n, _bounds_column(bounds, nq), off)
    out[watch.check(x, t[0]), :, 0] = np.nan
    dU = np.diff(U, axis=1) / h
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(t.size - 1):
            x = _matvec(Phi, x) + G1 * U[:, k] + G2 * dU[:, k]
            bad = watch.check(x, t[k + 1])
            out[:, :, k + 1] = x.T
            if bad.any():
                out[bad, :, k + 1] = np.nan
    states = out
    if off is not None:
        states[:, :nq] += off[:, :, None]
    status = np.where(watch.bad, "diverged", "ok")
    return BatchResult(time=t, states=states, status=status, diverged_at=watch.when,
                       method="exact discretization (first-order hold)", step=h, dofs=nq)
