"""Open-loop tracking: the feedforward elbow torque applied to the linear or nonlinear arm.

The arm rests in its equilibrium under the excitation z0; at t = 0 the
excitation is removed (``z0 = ż0 = 0`` for t ≥ 0) and the feedforward torque
of :func:`armctl.feedforward_torque` drives the elbow. Only row 5 is actuated,
so the hand, forearm and elbow displacements follow their references only as
far as the passive dynamics let them; :func:`track` reports what the arm
actually does (thesis section 5.4, Figs. 5.20–5.24).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from ._io import atomic_open
from .feedforward import TORQUE_LIMIT, FeedforwardTorque, feedforward_torque
from .model import DOF_UNITS, DOFS, equilibrium
from .params import ArmParameters
from .trajectory import THESIS_KNOTS, ReferenceTrajectories, reference_trajectories

__all__ = ["TrackingResult", "track", "SimulationError"]

# Finest spacing [s] of the grid the simulation runs on (the torque is
# sampled on it and interpolated linearly between samples).
_MAX_DT = 5e-4


class SimulationError(RuntimeError):
    """The ODE solver failed."""


@dataclass(frozen=True, eq=False)
class TrackingResult:
    """Reference and simulated displacements of one tracking run.

    Attributes
    ----------
    timepts : numpy.ndarray, shape (nt,)
        Times [s].
    reference : numpy.ndarray, shape (5, nt)
        Reference displacements ``z1, z2, z3, y1`` [m] and ``θ`` [rad]
        (absolute, θ from θ̃).
    simulated : numpy.ndarray, shape (5, nt)
        Simulated absolute displacements [m, rad].
    torque : numpy.ndarray, shape (nt,)
        Applied elbow torque T [N·m].
    model : str
        Simulated arm: "linear" (eq. 3.50) or "nonlinear" (eq. 3.43).
    design : str
        Model the references and torque were designed with.
    z0 : float
        Excitation removed at t = 0 [m].
    feedforward : FeedforwardTorque
        The torque design (peak, limit, within_limit).
    references : ReferenceTrajectories
        The reference trajectories.
    response : control.TimeResponseData
        The raw python-control response (outputs in the simulator's
        coordinates: deviations from ``equilibrium(patient)`` for the linear
        arm, absolute for the nonlinear arm) on the simulation grid.
    """

    timepts: np.ndarray
    reference: np.ndarray
    simulated: np.ndarray
    torque: np.ndarray
    model: str
    design: str
    z0: float
    feedforward: FeedforwardTorque = field(repr=False)
    references: ReferenceTrajectories = field(repr=False)
    response: object = field(repr=False, default=None)

    @property
    def errors(self) -> np.ndarray:
        """``simulated − reference``, shape (5, nt) [m, rad]."""
        return self.simulated - self.reference

    def error_at(self, t) -> np.ndarray:
        """Tracking errors at time(s) ``t`` [s] (linear interpolation), shape (5,) + shape(t)."""
        t = np.asarray(t, dtype=float)
        if np.any(t < self.timepts[0]) or np.any(t > self.timepts[-1]):
            raise ValueError(f"t must lie in [{self.timepts[0]:g}, {self.timepts[-1]:g}] s, "
                             f"got {t.tolist()}")
        e = self.errors
        return np.stack([np.interp(t, self.timepts, e[i]) for i in range(5)])

    def max_error(self, t_from=0.0) -> np.ndarray:
        """``max |error|`` per DOF over ``t ≥ t_from`` [m, rad], shape (5,)."""
        sel = self.timepts >= t_from
        if not np.any(sel):
            raise ValueError(f"no time points at or after t_from={t_from!r} s")
        return np.max(np.abs(self.errors[:, sel]), axis=1)

    def to_dict(self) -> dict:
        """Plain-Python dictionary (JSON-serialisable): settings, summary and signals."""
        out = {
            "model": self.model, "design": self.design, "z0": self.z0,
            "peak_torque": self.feedforward.peak, "torque_limit": self.feedforward.limit,
            "within_limit": self.feedforward.within_limit,
            "timepts": self.timepts.tolist(), "torque": self.torque.tolist(),
            "reference": {d: self.reference[i].tolist() for i, d in enumerate(DOFS)},
            "simulated": {d: self.simulated[i].tolist() for i, d in enumerate(DOFS)},
        }
        marks = [t for t in (0.35, 1.0) if self.timepts[0] <= t <= self.timepts[-1]]
        out["errors_at"] = {f"{t:g}": dict(zip(DOFS, self.error_at(t).tolist(), strict=True))
                            for t in marks}
        return out

    def _columns(self):
        names = (["t"] + [f"{d}_ref" for d in DOFS] + [f"{d}_sim" for d in DOFS] + ["T"])
        data = np.column_stack([self.timepts, self.reference.T, self.simulated.T, self.torque])
        return names, data

    def save(self, path) -> Path:
        """Write the signals to ``path``: CSV (``.csv``) or NumPy archive (``.npz``).

        The file is written to a temporary name in the same directory and
        renamed, so a reader never sees a partial file. CSV columns: ``t`` [s],
        ``<dof>_ref``, ``<dof>_sim`` [m, rad], ``T`` [N·m].
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".csv", ".npz"):
            raise ValueError(f"path must end in .csv or .npz, got {str(path)!r}")
        names, data = self._columns()
        with atomic_open(path, "wb") as fh:
            if suffix == ".csv":
                header = (f"armctl track: model={self.model}, design={self.design}, "
                          f"z0={self.z0:g} m; units s, m, rad, N·m\n" + ",".join(names))
                np.savetxt(fh, data, delimiter=",", header=header, fmt="%.12g",
                           encoding="utf-8")
            else:
                np.savez(fh, timepts=self.timepts, reference=self.reference,
                         simulated=self.simulated, torque=self.torque,
                         model=self.model, design=self.design, z0=self.z0,
                         dofs=np.array(DOFS))
        return path

    def plot(self, fig=None):
        """Reference (dashed) against simulated (solid) for the five DOFs, plus the torque.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt
        if fig is None:
            fig = plt.figure(figsize=(9, 9), layout="constrained")
        axes = fig.subplots(3, 2, sharex=True).ravel()
        scale = {"m": (100.0, "cm"), "rad": (np.degrees(1.0), "deg")}
        for i, d in enumerate(DOFS):
            k, unit = scale[DOF_UNITS[d]]
            ax = axes[i]
            ax.plot(self.timepts, k * self.reference[i], "--", label="reference")
            ax.plot(self.timepts, k * self.simulated[i], "-", label=f"simulated ({self.model})")
            ax.set_ylabel(f"{d} [{unit}]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize="small")
        axes[5].plot(self.timepts, self.torque, color="k")
        axes[5].set_ylabel("T [N·m]")
        axes[5].grid(True, alpha=0.3)
        for ax in axes[4:]:
            ax.set_xlabel("t [s]")
        fig.suptitle(f"Feedforward tracking, z0 = {100 * self.z0:g} cm "
                     f"({self.design} design on the {self.model} arm)")
        return fig

    def __str__(self):
        lines = [f"Tracking: {self.design} design on the {self.model} arm, z0 = {self.z0:g} m, "
                 f"t = [{self.timepts[0]:g}, {self.timepts[-1]:g}] s",
                 f"  {self.feedforward}"]
        marks = [t for t in (0.35, 1.0) if self.timepts[0] <= t <= self.timepts[-1]]
        for t in marks:
            e = self.error_at(t)
            parts = [f"{d} {1e3 * v:+.3g} mm" if DOF_UNITS[d] == "m"
                     else f"{d} {np.degrees(v):+.3g} deg" for d, v in zip(DOFS, e, strict=True)]
            lines.append(f"  error at {t:g} s: " + ", ".join(parts))
        return "\n".join(lines)


def _check_model(name, value):
    if value not in ("linear", "nonlinear"):
        raise ValueError(f"{name} must be 'linear' or 'nonlinear', got {value!r}")
    return value


def _timegrid(timepts, t_final):
    if timepts is None:
        try:
            tf = float(t_final)
        except (TypeError, ValueError):
            raise ValueError(f"t_final must be a positive time [s], got {t_final!r}") from None
        if not np.isfinite(tf) or tf <= 0.0:
            raise ValueError(f"t_final must be a positive finite time [s], got {t_final!r}")
        timepts = np.linspace(0.0, tf, int(round(1000 * tf)) + 1)
    t = np.asarray(timepts, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
        raise ValueError(f"timepts must be a finite 1-D array of at least 2 times [s], "
                         f"got shape {t.shape}")
    if t[0] != 0.0 or np.any(np.diff(t) <= 0.0):
        raise ValueError("timepts must be strictly increasing and start at 0 s")
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-9, atol=0.0):
        raise ValueError("timepts must be equally spaced (control.forced_response requires "
                         "it); pick a uniform grid and interpolate afterwards")
    # Simulation grid: the requested points refined by an integer factor to <= _MAX_DT.
    k = max(1, int(np.ceil(dt[0] / _MAX_DT - 1e-9)))
    grid = np.linspace(0.0, t[-1], (t.size - 1) * k + 1)
    return t, grid, np.arange(t.size) * k


def track(p, z0=0.15, model="linear", t_final=1.0, patient=None, *, design=None, timepts=None,
          initial=None, rates=None, knots=THESIS_KNOTS, n_terms=8, limit=TORQUE_LIMIT,
          on_limit="flag", rtol=1e-8, atol=1e-10, method="RK45") -> TrackingResult:
    """Apply the feedforward torque designed for ``p`` to the (patient's) arm.

    Parameters
    ----------
    p : ArmParameters
        Nominal arm the references and the torque are designed for.
    z0 : float, default 0.15
        Excitation [m] the arm rests under before t = 0; removed at t = 0.
    model : {"linear", "nonlinear"}
        Simulated arm: eq. (3.50) through ``control.forced_response`` on
        :func:`armctl.linear.linear_system`, or eq. (3.43) through
        ``control.input_output_response`` on
        :func:`armctl.nonlinear.nonlinear_system`.
    t_final : float, default 1.0
        Simulated horizon [s] (ignored when ``timepts`` is given).
    patient : ArmParameters, optional
        The simulated arm, if it differs from ``p`` (Monte Carlo).
    design : {"linear", "nonlinear"}, optional
        Model of the reference endpoints and the torque (default: ``model``);
        ``design="linear", model="nonlinear"`` is the thesis's controller on
        the nonlinear arm.
    timepts : array_like, optional
        Output times [s], equally spaced from 0 (default 1 ms spacing on
        ``[0, t_final]``). The simulation itself runs on a uniform grid no
        coarser than 0.5 ms that contains them.
    initial : array_like, shape (5,), or "patient", optional
        Start of the references [m, rad]: default the z0 equilibrium of ``p``
        (design model); "patient" uses the simulated arm's own z0
        equilibrium (its measured initial displacements).
    rates, knots, n_terms :
        Passed to :func:`armctl.reference_trajectories`.
    limit : float, default 60
        Torque limit [N·m]; ``on_limit`` "flag" or "raise" as in
        :func:`armctl.feedforward_torque`.
    rtol, atol : float, default 1e-8, 1e-10
        Tolerances of the nonlinear ODE solve (against Radau at the same
        tolerances the outputs agree to about 1e-10 m / rad; the 0.5 ms
        linear interpolation of the sampled torque contributes about 3e-8 rad
        for the linear design).
    method : str, default "RK45"
        ``scipy.integrate.solve_ivp`` method for the nonlinear arm. The arm
        is mildly stiff (fastest linear mode about −6600 s⁻¹), but the torque
        is piecewise linear in time, and in practice RK45 is faster than
        LSODA, BDF or Radau here.

    Returns
    -------
    TrackingResult

    Notes
    -----
    The simulated arm starts at rest in its equilibrium under z0: eq. (3.51)
    for the linear arm (deviation state ``equilibrium(patient, z0) −
    equilibrium(patient)``, since the linear system is in deviation
    coordinates and absolute = ``equilibrium(patient) + y``), the static
    solution of eq. (3.43) for the nonlinear arm. For t ≥ 0 the inputs are
    ``T = T_ref(t)``, ``z0 = ż0 = 0``.

    Examples
    --------
    >>> res = track(ArmParameters.thesis(), z0=0.15)
    >>> res.simulated.shape, res.errors.shape
    ((5, 1001), (5, 1001))
    """
    if not isinstance(p, ArmParameters):
        raise TypeError(f"p must be ArmParameters, got {type(p).__name__}")
    patient = p if patient is None else patient
    if not isinstance(patient, ArmParameters):
        raise TypeError(f"patient must be ArmParameters, got {type(patient).__name__}")
    model = _check_model("model", model)
    design = _check_model("design", model if design is None else design)
    try:
        z0 = float(z0)
    except (TypeError, ValueError):
        raise ValueError(f"z0 must be a number [m], got {z0!r}") from None
    if not np.isfinite(z0):
        raise ValueError(f"z0 must be finite [m], got {z0!r}")
    t, grid, idx = _timegrid(timepts, t_final)

    # Initial state of the simulated arm: its own equilibrium under z0.
    if model == "linear":
        q_start = equilibrium(patient, z0=z0)
    else:
        from .nonlinear import nonlinear_equilibrium
        q_start = nonlinear_equilibrium(patient, z0=z0)

    if isinstance(initial, str):
        if initial != "patient":
            raise ValueError(f"initial must be an array of shape (5,) or 'patient', "
                             f"got {initial!r}")
        initial = q_start
    refs = reference_trajectories(p, z0=z0, model=design, initial=initial, rates=rates,
                                  knots=knots, n_terms=n_terms)
    ff = feedforward_torque(p, refs, grid, model=design, limit=limit, on_limit=on_limit)
    U = np.vstack([ff.torque, np.zeros_like(grid), np.zeros_like(grid)])

    if model == "linear":
        from .linear import linear_system
        q_eq = equilibrium(patient)
        x0 = np.concatenate([q_start - q_eq, np.zeros(5)])
        resp = ct.forced_response(linear_system(patient), grid, U, x0)
        sim = np.asarray(resp.outputs) + q_eq[:, None]
    else:
        from .nonlinear import nonlinear_system
        x0 = np.concatenate([q_start, np.zeros(5)])
        resp = ct.input_output_response(
            nonlinear_system(patient), grid, U, x0, solve_ivp_method=method,
            solve_ivp_kwargs={"rtol": rtol, "atol": atol})
        if not getattr(resp, "success", True):
            raise SimulationError(f"nonlinear simulation failed: {resp.message}")
        sim = np.asarray(resp.outputs)
    if not np.all(np.isfinite(sim)):
        raise SimulationError("simulated displacements are not finite")

    ff_out = FeedforwardTorque(timepts=t, torque=ff.torque[idx], peak=ff.peak, limit=ff.limit,
                               within_limit=ff.within_limit, model=ff.model)
    return TrackingResult(timepts=t, reference=refs.position(t), simulated=sim[:, idx],
                          torque=ff.torque[idx], model=model, design=design, z0=z0,
                          feedforward=ff_out, references=refs, response=resp)
