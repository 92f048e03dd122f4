"""The Table 5.3 scenario: free response from the excited to the unforced equilibrium.

The arm rests in its static equilibrium under a constant hand excitation z0
(eq. 3.51); at t = 0 the excitation is removed (z0 = ż0 = 0, T = 0) and the arm
settles to its unforced equilibrium (eq. 3.52). :func:`free_response`
simulates this, :func:`step_table` tabulates the step metrics of each absolute
displacement (the thesis's Table 5.3 and Figs. 5.9-5.13).

The linear response is computed exactly from the modal (eigen) decomposition
of the deviation system of :func:`armctl.linear_matrices`, no ODE solver.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from .linear import STATES, linear_matrices
from .metrics import DEFINITIONS, StepMetrics, step_metrics
from .model import DOF_UNITS, DOFS, equilibrium
from .params import ArmParameters

__all__ = ["MODELS", "StepRow", "StepTable", "free_response", "step_table"]

#: Models :func:`free_response` can simulate.
MODELS: tuple[str, ...] = ("linear", "nonlinear")

#: Default number of samples on [0, t_final] for :func:`step_table`.
DEFAULT_SAMPLES = 10001

_DOF_LABELS = {"z1": "hand z1", "z2": "forearm z2", "z3": "elbow z3",
               "y1": "vertical elbow y1", "theta": "elbow angle θ"}


def _uniform_step(t):
    """The step of a uniform grid (None if not uniform to 1e-9 relative)."""
    if t.size < 3:
        return None
    d = np.diff(t)
    dt = (t[-1] - t[0]) / (t.size - 1)
    return dt if np.all(np.abs(d - dt) <= 1e-9 * max(dt, abs(t[-1]))) else None


def modal_free_response(A, x0, timepts, outputs=5, return_eigenvalues=False, dt=None):
    """Exact free response ``x(t) = e^{A t} x0`` of one or a batch of systems.

    Parameters
    ----------
    A : array_like, shape (..., N, N)
        State matrices (a batch along the leading axes).
    x0 : array_like, shape (..., N)
        Initial states at ``t = 0``.
    timepts : array_like, shape (n,)
        Times [s] at which to evaluate, ``t ≥ 0``.
    outputs : int, default 5
        Return the first ``outputs`` states (the positions).
    return_eigenvalues : bool, default False
        Also return the eigenvalues of ``A``, shape (..., N).
    dt : float, optional
        Step [s] of ``timepts`` if the caller knows it is uniform (skips the
        check; the optimizer's repeated evaluations use this).

    Returns
    -------
    numpy.ndarray, shape (..., outputs, n)
        (and the eigenvalues if requested)

    Notes
    -----
    Modal solution ``x(t) = V e^{Λt} V⁻¹ x0`` from ``A = V Λ V⁻¹``. On a
    uniform grid ``t_k = t_0 + k·Δt`` the exponentials are factored as
    ``e^{λ(t_0 + (i + n₁j)Δt)} = e^{λ(t_0 + n₁jΔt)}·e^{λiΔt}`` (about 2√n
    exponentials instead of n per mode) and the sum over modes is a matrix
    product. If the eigenvector matrix is ill conditioned (near-defective
    ``A``) the response falls back to matrix exponentials
    (:func:`scipy.linalg.expm`).
    """
    A = np.asarray(A, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    t = np.asarray(timepts, dtype=float)
    w, V = np.linalg.eig(A)
    with np.errstate(all="ignore"):
        try:
            Vinv = np.linalg.inv(V)
        except np.linalg.LinAlgError:
            Vinv = None
    # conditioning of the eigenvector matrix, cheaply: LAPACK's eigenvectors have
    # unit 2-norm, so cond₁(V) ≤ N²·max|V⁻¹|; fall back beyond about 1e10
    if Vinv is None or not np.all(np.abs(Vinv) * (A.shape[-1] ** 2) < 1e10):
        out = _expm_free_response(A, x0, t, outputs)
        return (out, w) if return_eigenvalues else out
    c = (Vinv @ x0[..., None])[..., 0]
    W = V[..., :outputs, :] * c[..., None, :]                 # (..., k, N)
    if dt is None:
        dt = _uniform_step(t)
    n = t.size
    if dt is None or n < 64:
        E = np.exp(w[..., :, None] * t)                        # (..., N, n)
        out = (W @ E).real
        return (out, w) if return_eigenvalues else out
    n1 = int(np.ceil(np.sqrt(n)))
    n2 = int(np.ceil(n / n1))
    P1 = np.exp(w[..., :, None] * (dt * np.arange(n1)))       # (..., N, n1)
    P2 = np.exp(w[..., :, None] * (t[0] + dt * n1 * np.arange(n2)))  # (..., N, n2)
    H = W[..., :, None, :] * np.swapaxes(P2, -1, -2)[..., None, :, :]  # (..., k, n2, N)
    lead = H.shape[:-3]
    # one (k·n2, N) @ (N, n1) product per system (a plain BLAS call, no broadcasting)
    Y = (H.reshape(lead + (outputs * n2, H.shape[-1])) @ P1).real   # (..., k·n2, n1)
    out = Y.reshape(lead + (outputs, n2 * n1))[..., :n]
    return (out, w) if return_eigenvalues else out


def _expm_free_response(A, x0, t, outputs):
    batch = A.shape[:-2]
    A2 = A.reshape((-1,) + A.shape[-2:])
    x2 = x0.reshape((-1, A.shape[-1]))
    out = np.empty((A2.shape[0], outputs, t.size))
    for b in range(A2.shape[0]):
        for k, tk in enumerate(t):
            out[b, :, k] = (scipy.linalg.expm(A2[b] * tk) @ x2[b])[:outputs]
    return out.reshape(batch + (outputs, t.size))


def _timepts(timepts, t_final):
    if timepts is None:
        if not (np.isfinite(t_final) and t_final > 0):
            raise ValueError(f"t_final must be finite and > 0 [s], got {t_final!r}")
        return np.linspace(0.0, float(t_final), DEFAULT_SAMPLES)
    t = np.asarray(timepts, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or t[0] < 0 \
            or not np.all(np.diff(t) > 0):
        raise ValueError("timepts must be a finite, strictly increasing 1-D array of "
                         "times >= 0 [s]")
    return t


def free_response(p: ArmParameters, z0=0.15, timepts=None, model="linear", t_final=1.0,
                  **kwargs) -> ct.TimeResponseData:
    """Free response of the arm released from its equilibrium under ``z0``.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    z0 : float, default 0.15
        Hand excitation held until ``t = 0`` [m] (Table 5.3: 0.05, 0.15,
        0.25).
    timepts : array_like, optional
        Output times [s]; default ``DEFAULT_SAMPLES`` points on
        ``[0, t_final]``.
    model : {"linear", "nonlinear"}
        ``"linear"``: eq. (3.50), starting at ``equilibrium(p, z0)``
        (eq. 3.51), exact modal solution. ``"nonlinear"``: eq. (3.43) via
        :func:`armctl.nonlinear_system` and
        :func:`control.input_output_response`, starting at
        ``nonlinear_equilibrium(p, z0)``.
    t_final : float, default 1.0
        Final time [s] when ``timepts`` is not given.
    **kwargs
        ``solve_ivp_method`` (default "BDF": the system is stiff) and ``rtol``/``atol``
        (default 1e-8/1e-10) for the nonlinear model; anything else raises
        TypeError.

    Returns
    -------
    control.TimeResponseData
        Outputs ``z1, z2, z3, y1, theta`` as **absolute** displacements [m,
        rad], states ``z1 .. theta_dot`` (absolute), inputs all zero.

    Notes
    -----
    The thesis's scenario for Table 5.3 and Figs. 5.9-5.13: initial state
    eq. (3.51), final state eq. (3.52), inputs zero for t ≥ 0.

    Examples
    --------
    >>> p = ArmParameters.thesis()
    >>> r = free_response(p, z0=0.05)
    >>> bool(np.allclose(r.outputs[:, 0], equilibrium(p, z0=0.05)))
    True
    >>> bool(np.allclose(r.outputs[:, -1], equilibrium(p), atol=1e-12))
    True
    """
    method = kwargs.pop("solve_ivp_method", "BDF")
    rtol = kwargs.pop("rtol", 1e-8)
    atol = kwargs.pop("atol", 1e-10)
    if kwargs:
        raise TypeError(f"unrecognized keyword(s): {sorted(kwargs)}")
    if not isinstance(p, ArmParameters):
        raise TypeError(f"expected ArmParameters, got {type(p).__name__}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if not np.isfinite(z0):
        raise ValueError(f"z0 must be finite [m], got {z0!r}")
    t = _timepts(timepts, t_final)
    if model == "linear":
        A, _ = linear_matrices(p)
        qf = equilibrium(p)
        x0 = np.concatenate([equilibrium(p, z0=z0) - qf, np.zeros(5)])
        dev = modal_free_response(A, x0, t, outputs=10)
        states = dev + np.concatenate([qf, np.zeros(5)])[:, None]
        return ct.TimeResponseData(
            t, states[:5], states, np.zeros((3, t.size)), sysname="arm_linear",
            output_labels=list(DOFS), state_labels=list(STATES),
            input_labels=["T", "z0", "dz0"], title=f"free response, linear, z0={z0} m")
    from .nonlinear import nonlinear_equilibrium, nonlinear_system

    sys = nonlinear_system(p)
    x0 = np.concatenate([nonlinear_equilibrium(p, z0=z0), np.zeros(5)])
    resp = ct.input_output_response(
        sys, t, np.zeros((3, t.size)), x0, solve_ivp_method=method,
        solve_ivp_kwargs={"rtol": rtol, "atol": atol})
    if not np.all(np.isfinite(resp.outputs)):
        raise RuntimeError(f"nonlinear free response diverged for z0={z0!r} m "
                           f"(solve_ivp_method={method!r}, rtol={rtol!r})")
    return resp


@dataclass(frozen=True)
class StepRow:
    """One row of a step table: metrics of one DOF at one excitation.

    Attributes
    ----------
    z0 : float
        Excitation removed at t = 0 [m].
    dof : str
        Degree of freedom (``armctl.DOFS``).
    metrics : StepMetrics
        Its step metrics.
    """

    z0: float
    dof: str
    metrics: StepMetrics

    def to_dict(self) -> dict:
        """``{"z0", "dof", "unit", <metric fields>}`` (JSON-ready)."""
        d = {"z0": self.z0, "dof": self.dof, "unit": DOF_UNITS[self.dof]}
        m = self.metrics.to_dict()
        m.pop("definition")
        d.update({k: (None if not np.isfinite(v) else v) for k, v in m.items()})
        return d


@dataclass(frozen=True)
class StepTable:
    """Result of :func:`step_table`: rows plus the responses they came from.

    Attributes
    ----------
    rows : tuple of StepRow
        One per (z0, dof), z0-major.
    definition : str
        Step-metric definition (:data:`armctl.metrics.DEFINITIONS`).
    model : str
        ``"linear"`` or ``"nonlinear"``.
    responses : dict
        ``{z0: control.TimeResponseData}``.
    """

    rows: tuple
    definition: str
    model: str
    responses: dict = field(repr=False, compare=False)

    def with_definition(self, definition) -> StepTable:
        """The same responses measured with another step-metric definition."""
        if definition not in DEFINITIONS:
            raise ValueError(f"definition must be one of {DEFINITIONS}, got {definition!r}")
        rows = []
        for z, resp in self.responses.items():
            ms = step_metrics(resp.time, resp.outputs, definition=definition)
            rows.extend(StepRow(z, dof, m) for dof, m in zip(DOFS, ms, strict=True))
        return StepTable(tuple(rows), definition, self.model, self.responses)

    def get(self, z0, dof) -> StepMetrics:
        """Metrics of ``dof`` at excitation ``z0`` [m]."""
        for row in self.rows:
            if np.isclose(row.z0, z0) and row.dof == dof:
                return row.metrics
        raise KeyError(f"no row for z0={z0!r}, dof={dof!r}")

    def to_dict(self) -> dict:
        """``{"definition", "model", "rows": [...]}`` (JSON-ready)."""
        return {"definition": self.definition, "model": self.model,
                "rows": [r.to_dict() for r in self.rows]}

    def to_json(self, **kw) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict(), **kw)

    def __str__(self) -> str:
        z0s = sorted({r.z0 for r in self.rows})
        head = f"{'DOF':<20}" + "".join(
            f"| {f'z0 = {100 * z:g} cm':<12}{'ts [s]':>8}  {'OS [%]':>9}  " for z in z0s)
        lines = [f"step metrics, {self.model} model, definition {self.definition!r}",
                 head, "-" * len(head)]
        for dof in DOFS:
            line = f"{_DOF_LABELS[dof]:<20}"
            for z in z0s:
                m = self.get(z, dof)
                line += f"| {'':<12}{m.settling_time:>8.4f}  {m.overshoot:>9.4f}  "
            lines.append(line)
        return "\n".join(lines)

    def plot(self, axes=None):
        """Absolute displacement against time, one panel per DOF, one line per z0.

        The analog of Figs. 5.9-5.13. Returns the array of axes.
        """
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(len(DOFS), 1, figsize=(7, 11), sharex=True)
        axes = np.asarray(axes).ravel()
        for z0, resp in self.responses.items():
            for i in range(len(DOFS)):
                axes[i].plot(resp.time, resp.outputs[i], label=f"z0 = {100 * z0:g} cm")
        for i, dof in enumerate(DOFS):
            axes[i].set_ylabel(f"{_DOF_LABELS[dof]} [{DOF_UNITS[dof]}]")
            axes[i].grid(True, alpha=0.3)
        axes[0].legend(loc="best")
        axes[0].set_title(f"free response, {self.model} model")
        axes[-1].set_xlabel("time [s]")
        return axes


def step_table(p: ArmParameters, z0=(0.05, 0.15, 0.25), model="linear",
               definition="matlab-r2021a", t_final=1.0, timepts=None, **kwargs) -> StepTable:
    """Settling time and overshoot of every DOF, the thesis's Table 5.3.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (Table 5.2: ``ArmParameters.thesis()``).
    z0 : float or sequence of float, default (0.05, 0.15, 0.25)
        Excitations removed at t = 0 [m].
    model : {"linear", "nonlinear"}
        Model to simulate (:func:`free_response`).
    definition : {"matlab-r2021a", "matlab", "python-control"}
        Step-metric definition (:func:`armctl.step_metrics`); the thesis
        uses ``"matlab-r2021a"``.
    t_final : float, default 1.0
        Simulated time [s]; ``yfinal`` is the last sample.
    timepts : array_like, optional
        Sample times [s] (default ``DEFAULT_SAMPLES`` points on
        ``[0, t_final]``).
    **kwargs
        Passed to :func:`free_response` (nonlinear solver options).

    Returns
    -------
    StepTable
        Rows ``(z0, dof, metrics)``, JSON via :meth:`StepTable.to_dict`.

    Notes
    -----
    The metrics are those of the **absolute** displacements (equilibrium
    plus deviation) with ``yinit = 0``, as the thesis's MATLAB ``stepinfo``
    calls; see ``docs/reproduction.md``.

    Examples
    --------
    >>> tab = step_table(ArmParameters.thesis(), z0=0.15)
    >>> round(tab.get(0.15, "z1").settling_time, 4)  # Table 5.3: 0.0342
    0.0338
    """
    if definition not in DEFINITIONS:
        raise ValueError(f"definition must be one of {DEFINITIONS}, got {definition!r}")
    z0s = tuple(float(z) for z in np.atleast_1d(np.asarray(z0, dtype=float)))
    if not z0s or not all(np.isfinite(z0s)):
        raise ValueError(f"z0 must be finite values [m], got {z0!r}")
    rows, responses = [], {}
    for z in z0s:
        resp = free_response(p, z0=z, timepts=timepts, model=model, t_final=t_final, **kwargs)
        responses[z] = resp
        ms = step_metrics(resp.time, resp.outputs, definition=definition)
        rows.extend(StepRow(z, dof, m) for dof, m in zip(DOFS, ms, strict=True))
    return StepTable(tuple(rows), definition, model, responses)
