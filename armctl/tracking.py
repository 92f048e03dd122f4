"""Open-loop tracking: the feedforward elbow torque applied to the linear or nonlinear arm.

The arm rests in its equilibrium under the excitation z0; at t = 0 the
excitation is removed (``z0 = ż0 = 0`` for t ≥ 0) and the feedforward torque
of :func:`armctl.feedforward_torque` drives the actuated coordinate (the
elbow). Only that row is actuated, so the other coordinates follow their
references only as far as the passive dynamics let them; :func:`track`
reports what the arm actually does (thesis section 5.4, Figs. 5.20–5.24).
Every size and name comes from the arm's model (``p.model``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from . import thesis
from ._display import html_table, text_repr
from ._io import atomic_open, jsonable
from ._validate import (
    check_choice,
    check_model,
    check_params,
    check_solve_ivp_method,
    check_tolerances,
    check_z0,
    positive_float,
    uniform_grid,
)
from .feedforward import FeedforwardTorque, feedforward_torque
from .model import equilibrium
from .params import ArmParameters
from .trajectory import ReferenceTrajectories, reference_trajectories

__all__ = ["TrackingResult", "track", "SimulationError", "UnstableSystemError",
           "UnstableSystemWarning", "STATUSES", "MAX_DT", "arm_poles"]

#: Finest spacing [s] of the grid the simulation runs on. The linear arm and
#: the closed loop see the feedforward torque sampled on this grid and held
#: piecewise linear between samples (``control.forced_response`` /
#: ``input_output_response`` interpolate linearly); at 0.5 ms that changes
#: the linear design's response by about 3e-8 rad (tests/test_tracking.py,
#: against the closed-form response), far below the tracking errors
#: (>= 1e-6 rad). The open-loop nonlinear arm is stepped with this step by
#: ETDRK4, the torque evaluated at the exact stage times.
MAX_DT: float = 5e-4

#: Status of a tracking run: "ok", or "unstable" when the simulated arm
#: (its linear model, or the Jacobian of eq. 3.43 about its equilibrium for
#: the nonlinear model) has a pole in the right half-plane, so the errors grow
#: without bound and the numbers at t_final mean nothing.
STATUSES: tuple[str, ...] = ("ok", "unstable")



class SimulationError(RuntimeError):
    """The ODE solver failed."""


class UnstableSystemError(SimulationError):
    """The simulated arm is unstable (``track(..., on_unstable="raise")``)."""


class UnstableSystemWarning(UserWarning):
    """The simulated arm is unstable; the result carries ``status="unstable"``."""


def arm_poles(patient: ArmParameters, model: str = "linear") -> np.ndarray:
    """Poles [1/s] of the arm a tracking run simulates, sorted by real part.

    Parameters
    ----------
    patient : ArmParameters
        The simulated arm.
    model : {"linear", "nonlinear"}
        "linear": the eigenvalues of :func:`armctl.linear_system` (eq. 3.50);
        "nonlinear": those of the Jacobian of eq. (3.43) about its unforced
        equilibrium (:func:`armctl.nonlinear_equilibrium`), the model's
        generated ``state_jacobian`` (:mod:`armctl.derive`).

    Returns
    -------
    numpy.ndarray of complex, shape (2 n_dofs,)

    Examples
    --------
    >>> p = ArmParameters.thesis().replace(k4=50000.0, kt=100.0)
    >>> round(float(arm_poles(p)[-1].real), 1)  # one pole in the right half-plane
    48.1
    """
    check_params(patient, "patient")
    model = check_model(model)
    if model == "linear":
        from .linear import linear_matrices
        A = linear_matrices(patient)[0]
    else:
        from .nonlinear import nonlinear_equilibrium
        arm = patient.model
        n = len(arm.dofs)
        x_e = np.concatenate([nonlinear_equilibrium(patient), np.zeros(n)])
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        arm.equations.state_jacobian(x_e, 0.0, 0.0, 0.0, arm.pack(patient), A[n:])
    lam = np.linalg.eigvals(A)
    return lam[np.argsort(lam.real)]


@dataclass(frozen=True, eq=False)
class TrackingResult:
    """Reference and simulated displacements of one tracking run.

    Attributes
    ----------
    timepts : numpy.ndarray, shape (nt,)
        Times [s].
    reference : numpy.ndarray, shape (n_dofs, nt)
        Reference displacements of the arm's coordinates (:attr:`dofs`)
        [m, rad] (absolute, θ from θ̃).
    simulated : numpy.ndarray, shape (n_dofs, nt)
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
        The raw response on the simulation grid (outputs in the simulator's
        coordinates: deviations from ``equilibrium(patient)`` for the linear
        arm, absolute for the nonlinear arm).
    status : str
        "ok", or "unstable" (see :data:`STATUSES`): the errors of an
        unstable arm grow without bound and mean nothing.
    max_pole_real : float
        Largest real part of the simulated arm's poles [1/s]
        (:func:`arm_poles`); > 0 means unstable (the closed loop's with a
        controller).
    controller : str or None
        Name of the feedback controller in the loop (None: open loop);
        ``torque`` is then the applied, saturated torque.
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
    status: str = "ok"
    max_pole_real: float = math.nan
    controller: str | None = None

    @property
    def dofs(self) -> tuple[str, ...]:
        """Coordinate names of the rows of :attr:`reference` and :attr:`simulated`."""
        return self.references.dofs

    @property
    def _units(self):
        return self.references.arm.dof_units

    @property
    def ok(self) -> bool:
        """True when :attr:`status` is "ok"."""
        return self.status == "ok"

    @property
    def errors(self) -> np.ndarray:
        """``simulated − reference``, shape (n_dofs, nt) [m, rad]."""
        return self.simulated - self.reference

    def error_at(self, t) -> np.ndarray:
        """Tracking errors at times ``t`` [s] (linear interpolation), shape (n_dofs,) + shape(t)."""
        t = np.asarray(t, dtype=float)
        if np.any(t < self.timepts[0]) or np.any(t > self.timepts[-1]):
            raise ValueError(f"t must lie in [{self.timepts[0]:g}, {self.timepts[-1]:g}] s, "
                             f"got {t.tolist()}")
        e = self.errors
        return np.stack([np.interp(t, self.timepts, row) for row in e])

    def max_error(self, t_from=0.0) -> np.ndarray:
        """``max |error|`` per DOF over ``t ≥ t_from`` [m, rad], shape (n_dofs,)."""
        sel = self.timepts >= t_from
        if not np.any(sel):
            raise ValueError(f"no time points at or after t_from={t_from!r} s")
        return np.max(np.abs(self.errors[:, sel]), axis=1)

    def to_dict(self) -> dict:
        """Plain-Python dictionary (JSON-serialisable): settings, summary and signals."""
        out = {
            "status": self.status, "max_pole_real": self.max_pole_real,
            "controller": self.controller, "model": self.model, "design": self.design,
            "z0": self.z0,
            "peak_torque": self.feedforward.peak, "torque_limit": self.feedforward.limit,
            "within_limit": self.feedforward.within_limit,
            "timepts": self.timepts.tolist(), "torque": self.torque.tolist(),
            "reference": dict(zip(self.dofs, self.reference.tolist(), strict=True)),
            "simulated": dict(zip(self.dofs, self.simulated.tolist(), strict=True)),
        }
        marks = [t for t in (0.35, 1.0) if self.timepts[0] <= t <= self.timepts[-1]]
        out["errors_at"] = {f"{t:g}": dict(zip(self.dofs, self.error_at(t).tolist(), strict=True))
                            for t in marks}
        return jsonable(out)

    def _columns(self):
        names = (["t"] + [f"{d}_ref" for d in self.dofs] + [f"{d}_sim" for d in self.dofs]
                 + ["T"])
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
                         dofs=np.array(self.dofs))
        return path

    def plot(self, fig=None, *, dofs=None, axes=None, reference=True, simulated=True,
             label=None, reference_label="reference", reference_style=None, **line_kwargs):
        """Reference (dashed) against simulated (solid) displacements [cm, deg], and the torque.

        Default: every DOF and the torque on a two-column grid (into ``fig``).
        ``dofs`` (with ``axes``, one per DOF) draws only those, no torque, so
        that runs overlay (Figs. 5.20–5.24). ``reference``/``simulated`` switch
        the curves; ``label`` (default "simulated (<model>)"),
        ``reference_label`` and ``reference_style`` (default dashed) label and
        style them; ``**line_kwargs`` style the simulated curve (an unknown one
        is a TypeError). Returns the figure.
        """
        import matplotlib.pyplot as plt
        from matplotlib.lines import Line2D

        bad = sorted(k for k in line_kwargs if not hasattr(Line2D, f"set_{k}"))
        if bad:
            raise TypeError(f"TrackingResult.plot() got unexpected keyword argument(s) {bad}")
        scale = {"m": (100.0, "cm"), "rad": (np.degrees(1.0), "deg")}
        ref_style = {"ls": "--"} if reference_style is None else dict(reference_style)
        label = f"simulated ({self.model})" if label is None else label
        n = len(self.dofs)
        if dofs is None and axes is None:
            rows = n // 2 + 1
            if fig is None:
                fig = plt.figure(figsize=(9, 8 * rows / 3))
                fig.subplots_adjust(left=0.1, right=0.98, top=0.9, bottom=0.07, hspace=0.25,
                                    wspace=0.3)
            all_axes = fig.subplots(rows, 2, sharex=True).ravel()
            for ax in all_axes[n + 1:]:
                ax.set_visible(False)
            dofs, axes, torque_ax = list(self.dofs), all_axes[:n], all_axes[n]
        else:
            dofs = (list(self.dofs) if dofs is None else [dofs] if isinstance(dofs, str)
                    else list(dofs))
            for d in dofs:
                if d not in self.dofs:
                    raise ValueError(f"unknown dof {d!r}; choose from {list(self.dofs)}")
            if axes is None:
                fig, axes = plt.subplots(len(dofs), 1, figsize=(7, 2.6 * len(dofs)),
                                         sharex=True, squeeze=False, layout="constrained")
                axes = axes[:, 0]
            axes = list(np.atleast_1d(axes))
            if len(axes) != len(dofs):
                raise ValueError(f"need {len(dofs)} axes for dofs={dofs}, got {len(axes)}")
            fig, torque_ax = axes[0].figure, None
        for ax, d in zip(axes, dofs, strict=True):
            i = self.dofs.index(d)
            k, unit = scale[self._units[d]]
            if reference:
                ax.plot(self.timepts, k * self.reference[i], label=reference_label,
                        **ref_style)
            if simulated:
                ax.plot(self.timepts, k * self.simulated[i], label=label, **line_kwargs)
            ax.set_ylabel(f"{d} [{unit}]")
            ax.grid(True, alpha=0.3)
        if torque_ax is not None:
            axes[0].legend(fontsize="small")
            ff = self.feedforward
            torque_ax.plot(ff.timepts, ff.torque, color="k", ls="--" if self.controller else "-",
                           label=f"feedforward, peak {ff.peak:.3g} N·m at {ff.peak_time:.3g} s")
            if self.controller is not None:
                i = int(np.argmax(np.abs(self.torque)))
                torque_ax.plot(self.timepts, self.torque, color="C3",
                               label=f"applied (+ {self.controller}), peak "
                                     f"{abs(self.torque[i]):.3g} N·m at "
                                     f"{self.timepts[i]:.3g} s")
            torque_ax.legend(fontsize="small")
            torque_ax.set_ylabel("T [N·m]")
            torque_ax.grid(True, alpha=0.3)
            for ax in (axes[-1], torque_ax):
                ax.set_xlabel("t [s]")
            loop = ("open loop" if self.controller is None
                    else f"+ {self.controller} feedback")
            fig.suptitle(f"Tracking, z0 = {100 * self.z0:g} cm: {self.design} design "
                         f"{loop} on the {self.model} arm"
                         + ("" if self.ok else " (UNSTABLE)"))
        else:
            axes[-1].set_xlabel("t [s]")
        return fig

    def _title(self) -> str:
        flag = ("" if self.ok else
                f"  ** UNSTABLE: pole at {self.max_pole_real:+.4g} 1/s, errors grow without "
                "bound **")
        loop = "" if self.controller is None else f" + {self.controller} feedback"
        return (f"Tracking: {self.design} design{loop} on the {self.model} arm, "
                f"z0 = {self.z0:g} m, "
                f"t = [{self.timepts[0]:g}, {self.timepts[-1]:g}] s{flag}")

    def _rows(self):
        header = ["error at"] + [f"{d} [{'mm' if self._units[d] == 'm' else 'deg'}]"
                                 for d in self.dofs]
        rows = []
        for t in (0.35, 1.0):
            if self.timepts[0] <= t <= self.timepts[-1]:
                e = self.error_at(t)
                rows.append([f"{t:g} s"] + [1e3 * v if self._units[d] == "m" else np.degrees(v)
                                            for d, v in zip(self.dofs, e, strict=True)])
        return header, rows

    def _repr_html_(self):
        header, rows = self._rows()
        return html_table(header, rows, caption=f"{self._title()}; {self.feedforward}")

    __repr__ = text_repr

    def __str__(self):
        lines = [self._title(), f"  {self.feedforward}"]
        _, rows = self._rows()
        for row in rows:
            parts = [f"{d} {v:+.3g} {'mm' if self._units[d] == 'm' else 'deg'}"
                     for d, v in zip(self.dofs, row[1:], strict=True)]
            lines.append(f"  error at {row[0]}: " + ", ".join(parts))
        return "\n".join(lines)


def _timegrid(timepts, t_final):
    if timepts is None:
        tf = positive_float("t_final", t_final, "s")
        # 1 ms output spacing; at least one interval, so a short horizon still works.
        timepts = np.linspace(0.0, tf, max(1, int(round(1000 * tf))) + 1)
    t, dt = uniform_grid(timepts, "timepts", start=0.0)
    # Simulation grid: the requested points refined by an integer factor to <= MAX_DT.
    k = max(1, int(np.ceil(dt / MAX_DT - 1e-9)))
    grid = np.linspace(0.0, t[-1], (t.size - 1) * k + 1)
    return t, grid, np.arange(t.size) * k


def track(p, z0=thesis.NOMINAL_Z0, model="linear", t_final=1.0, patient=None, *,
          feedforward=None, timepts=None, initial=None, rates=None, knots=thesis.THESIS_KNOTS,
          n_terms=thesis.N_TERMS, torque_limit=None, on_limit="flag",
          on_unstable="flag", rtol=1e-8, atol=1e-10, solve_ivp_method="RK45",
          controller=None) -> TrackingResult:
    """Apply the feedforward torque designed for ``p`` to the (patient's) arm.

    Parameters
    ----------
    p : parameter object
        Nominal arm the references and the torque are designed for (any arm
        model, ``p.model``).
    z0 : float, default 0.15
        Excitation [m] the arm rests under before t = 0; removed at t = 0.
    model : {"linear", "nonlinear"}
        Simulated arm: eq. (3.50) by ``control.forced_response``, or eq. (3.43)
        by the engine's ETDRK4 (:func:`armctl.integrators.simulate_nonlinear_batch`).
    t_final : float, default 1.0
        Horizon [s] (ignored when ``timepts`` is given).
    patient : parameter object, optional
        The simulated arm if it differs from ``p`` (same arm model).
    feedforward : {"linear", "nonlinear"}, optional
        Model of the reference endpoints and the torque (default ``model``);
        ``"linear"`` on the nonlinear arm is the thesis's controller.
    timepts : array_like, optional
        Output times [s], equally spaced from 0 (default 1 ms on
        ``[0, t_final]``); the simulation grid refines them to ≤ :data:`MAX_DT`.
    initial : array_like, shape (n_dofs,), or "patient", optional
        Start of the references [m, rad]: default the z0 equilibrium of ``p``
        (design model); "patient": the simulated arm's own.
    rates, knots, n_terms :
        Of :func:`armctl.reference_trajectories`.
    torque_limit : float, optional
        Torque limit [N·m] (section 5.5, default 60), ``on_limit`` "flag" or
        "raise" as in :func:`armctl.feedforward_torque`; with ``controller=``
        the controller's own saturation (a name is designed with it; a
        Controller with another limit is a ValueError).
    on_unstable : {"flag", "raise"}, default "flag"
        For an unstable simulated arm (:func:`arm_poles`): "flag" simulates,
        sets ``status="unstable"`` and warns (:class:`UnstableSystemWarning`);
        "raise" raises :class:`UnstableSystemError` before simulating.
    rtol, atol, solve_ivp_method : float, float, str
        Tolerances and ``scipy.integrate.solve_ivp`` method of the closed loop.
    controller : armctl.Controller or str, optional
        Close the loop (nonlinear arm) with a law of :mod:`armctl.controllers`
        (a name is designed for ``p``), by :func:`armctl.closed_loop`; the
        references then start at the patient's equilibrium, ``torque`` is the
        applied one.

    Returns
    -------
    TrackingResult
        Raises TypeError (``p``, ``patient`` not parameter objects), ValueError
        naming a bad argument, :class:`UnstableSystemError` (``on_unstable="raise"``)
        and :class:`SimulationError` (a failed or non-finite response).

    Notes
    -----
    The arm starts at rest in its equilibrium under z0; for t ≥ 0,
    ``T = T_ref(t)``, ``z0 = ż0 = 0``. ETDRK4 with the grid's fixed step agrees
    with DOP853 at rtol 1e-11 to 1e-9 m / rad (linear design on the nonlinear
    arm) and 1e-11 (nonlinear design).

    Examples
    --------
    >>> res = track(ArmParameters.thesis(), z0=0.15)
    >>> res.simulated.shape, res.errors.shape
    ((5, 1001), (5, 1001))
    """
    patient, model, design, z0, solve_ivp_method, rtol, atol = _check_arguments(
        p, patient, model, feedforward, z0, solve_ivp_method, rtol, atol, on_unstable)
    t, grid, idx = _timegrid(timepts, t_final)
    controller, torque_limit, initial = _check_controller(p, controller, model, torque_limit,
                                                          initial)
    status, max_real, poles = _stability(patient, model, controller, on_unstable)
    q_start, initial = _start(patient, model, z0, initial)
    refs = reference_trajectories(p, z0=z0, model=design, initial=initial, rates=rates,
                                  knots=knots, n_terms=n_terms)
    ff = feedforward_torque(p, refs, grid, design, torque_limit, on_limit)
    applied = ff.torque
    if model == "nonlinear":   # ETDRK4 takes stiffness, not an unresolved oscillation
        from .nonlinear import check_explicit_stiffness
        check_explicit_stiffness(poles, t[-1], solve_ivp_method if controller else None)
    if controller is not None:
        sim, applied, resp = _closed_loop(p, patient, controller, z0, design, grid,
                                          solve_ivp_method, rtol, atol)
    elif model == "linear":
        sim, resp = _linear_open_loop(patient, q_start, grid, ff.torque)
    else:
        def torque(times):
            return feedforward_torque(p, refs, times, design, np.inf).torque
        sim, resp = _nonlinear_open_loop(patient, q_start, grid, torque, ff.torque)
    if not np.all(np.isfinite(sim)):
        raise SimulationError(f"simulated displacements are not finite ({status} arm, largest "
                              f"pole real part {max_real:+.4g} 1/s)")
    return TrackingResult(
        timepts=t, reference=refs.position(t), simulated=sim[:, idx], torque=applied[idx],
        model=model, design=design, z0=z0, references=refs, response=resp, status=status,
        feedforward=dataclasses.replace(ff, timepts=t, torque=ff.torque[idx]),
        max_pole_real=max_real, controller=getattr(controller, "name", None))


def _check_arguments(p, patient, model, feedforward, z0, solve_ivp_method, rtol, atol,
                     on_unstable):
    """The arguments of :func:`track`, checked (errors name them)."""
    check_params(p, "p")
    patient = p if patient is None else check_params(patient, "patient")
    if patient.model is not p.model:
        raise ValueError(f"patient is an arm of model {patient.model.name!r}, p of "
                         f"{p.model.name!r}")
    model = check_model(model, "model")
    design = check_model(model if feedforward is None else feedforward, "feedforward")
    z0 = check_z0(z0)
    solve_ivp_method = check_solve_ivp_method(solve_ivp_method)
    rtol, atol = check_tolerances(rtol, atol, "m, rad")
    check_choice("on_unstable", on_unstable, ("flag", "raise"))
    return patient, model, design, z0, solve_ivp_method, rtol, atol


def _check_controller(p, controller, model, torque_limit, initial):
    """``(controller or None, torque_limit, initial)`` of :func:`track`, checked."""
    if isinstance(controller, str) and controller.lower() == "none":
        controller = None
    if controller is not None:
        from .closedloop import check_closed_loop_options
        controller, _ = check_closed_loop_options(p, controller, None, model, torque_limit)
        torque_limit = controller.torque_limit
        if initial is not None and not (isinstance(initial, str) and initial == "patient"):
            raise ValueError("initial: with a controller the references start at the "
                             f"patient's own z0 equilibrium; pass None or 'patient', got "
                             f"{initial!r}")
        initial = "patient"
    return controller, thesis.TORQUE_LIMIT if torque_limit is None else torque_limit, initial


def _stability(patient, model, controller, on_unstable):
    """``(status, largest pole real part, poles)`` of the simulated arm; warn or raise."""
    from .linear import is_unstable

    poles = arm_poles(patient, model)
    if controller is not None:
        from .controllers import arm_linearization
        A_p, B_p, _ = arm_linearization(patient)
        poles = np.linalg.eigvals(controller.closed_loop_matrix(A_p, B_p))
    max_real = float(np.max(poles.real))
    status = "unstable" if is_unstable(poles) else "ok"
    if status == "unstable":
        message = (f"the simulated {model} arm is unstable: pole at {max_real:+.4g} 1/s "
                   f"(time constant {1 / max_real:.3g} s); its tracking errors grow without "
                   "bound")
        if on_unstable == "raise":
            raise UnstableSystemError(message)
        warnings.warn(message, UnstableSystemWarning, stacklevel=3)
    return status, max_real, poles


def _start(patient, model, z0, initial):
    """The simulated arm's rest state under z0 [m, rad] (eq. 3.51 or eq. 3.43's statics)
    and the references' start (``initial``, the rest state for "patient")."""
    if model == "linear":
        q = equilibrium(patient, z0=z0)
    else:
        from .nonlinear import nonlinear_equilibrium
        q = nonlinear_equilibrium(patient, z0=z0)
    if isinstance(initial, str):
        if initial != "patient":
            raise ValueError(f"initial must be an array of shape ({q.size},) or 'patient', "
                             f"got {initial!r}")
        initial = q
    return q, initial


def _linear_open_loop(patient, q_start, grid, torque):
    """Eq. (3.50) under the sampled ``torque`` (``control.forced_response``), absolute."""
    from .linear import linear_system

    q_eq = equilibrium(patient)
    x0 = np.concatenate([q_start - q_eq, np.zeros_like(q_eq)])
    resp = ct.forced_response(linear_system(patient), grid, _inputs(torque), x0)
    return np.asarray(resp.outputs) + q_eq[:, None], resp


def _inputs(torque):
    """The inputs ``[T, z0, ż0]`` on the grid: the torque, no excitation for t ≥ 0."""
    return np.vstack([torque, np.zeros_like(torque), np.zeros_like(torque)])


def _nonlinear_open_loop(patient, q_start, grid, torque, sampled):
    """Eq. (3.43) under ``torque(t)`` from rest at ``q_start``, on the engine's ETDRK4.

    One patient of :func:`armctl.integrators.simulate_nonlinear_batch`, stepped
    on ``grid`` with the torque at the exact stage times (``sampled``: on the
    grid, for the response); no divergence bounds (an unstable arm is flagged
    by :func:`track`, not cut off).
    """
    from .integrators import simulate_nonlinear_batch

    arm = patient.model
    n = len(arm.dofs)
    x0 = np.concatenate([q_start, np.zeros(n)])
    res = simulate_nonlinear_batch(patient.to_dict(), x0, grid, torque, stride=1,
                                   bounds=(np.inf,) * n)
    states = res.states[0]
    resp = ct.TimeResponseData(grid, states[:n], states, _inputs(sampled), issiso=False,
                               output_labels=list(arm.dofs), input_labels=list(arm.inputs),
                               state_labels=list(arm.states), title="nonlinear arm (ETDRK4)")
    return states[:n], resp


def _closed_loop(p, patient, controller, z0, design, grid, solve_ivp_method, rtol, atol):
    """Displacements, applied torque and response of :func:`armctl.closed_loop` on ``grid``."""
    from .closedloop import closed_loop

    n = len(p.model.dofs)
    sys = closed_loop(p, controller, patient=patient, z0=z0, feedforward=design)
    resp = ct.input_output_response(
        sys, grid, np.zeros((sys.ninputs, grid.size)), sys.initial_state,
        solve_ivp_method=solve_ivp_method, solve_ivp_kwargs={"rtol": rtol, "atol": atol})
    if not getattr(resp, "success", True):
        raise SimulationError(f"closed-loop simulation failed: {resp.message}")
    out = np.asarray(resp.outputs)
    if not np.all(np.isfinite(out)):
        raise SimulationError("closed-loop response is not finite")
    return out[:n], out[n], resp
