"""Batched sampled-data simulation: the nonlinear arm between samples, the law at them.

Scenario (the Monte Carlo's, thesis section 5.5): each patient rests in its
equilibrium under its hand excitation z0, which is removed at t = 0; the law
holds the readings at the setpoint, the nominal arm's unforced equilibrium
(regulation, no feedforward). At every sample ``t_k = k·Ts`` the sensors
read the arm (encoder rounding and noise, displacement noise), the law
computes the command, and the command sent ``delay`` samples later is held
over the sample and drives the actuator's lag, whose torque drives the arm.

Between samples the arm and the actuator, ``ẋ = f(x, T)``,
``Ṫ = (u − T)/τ`` (rate-limited if the actuator says so), are integrated by
the package's one ETDRK4 loop (:func:`armctl.integrators.etdrk4_steps`),
with each patient's Jacobian at its initial state, the actuator lag and the
torque column as the exactly integrated linear part; the held command is a
constant forcing over the sample, which the exponential integrator takes
exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import check_int, positive_float
from .controller import SampledController, check_controller
from .hardware import measurement_noise
from .plant import patient_linearizations

__all__ = ["SampledBatch", "simulate_sampled_batch"]

@dataclass(frozen=True)
class SampledBatch:
    """Sampled-data responses of a batch of patients, at the sample instants.

    Attributes
    ----------
    time : numpy.ndarray, shape (K,)
        Sample instants ``k·Ts`` [s].
    theta_error : numpy.ndarray, shape (n, K)
        True actuated-coordinate error θ − θ_set [rad] at the samples.
    torque : numpy.ndarray, shape (n, K)
        Actuator torque on the arm at the samples [N·m].
    command : numpy.ndarray, shape (n, K)
        Saturated command computed at each sample [N·m].
    final_theta_error : numpy.ndarray, shape (n,)
        θ − θ_set at the end, ``K·Ts`` [rad].
    status : numpy.ndarray of str, shape (n,)
        "ok" or "diverged" (non-finite, or |θ − θ_set| > π/2; NaN from then on).
    controller : str
        The design's name.
    torque_limit : float
        The actuator's saturation [N·m].
    """

    time: np.ndarray
    theta_error: np.ndarray
    torque: np.ndarray
    command: np.ndarray
    final_theta_error: np.ndarray
    status: np.ndarray
    controller: str

    torque_limit: float

    @property
    def chattering(self) -> np.ndarray:
        """Mean |ΔT| per sample of each patient's command [N·m]."""
        return np.mean(np.abs(np.diff(self.command, axis=1)), axis=1)

    @property
    def time_at_limit(self) -> np.ndarray:
        """Fraction of each patient's samples with the command at the limit [-]."""
        return np.mean(np.abs(self.command) >= self.torque_limit, axis=1)

    def torque_rms_from(self, other: SampledBatch) -> float:
        """RMS over patients and samples of ``torque − other.torque`` [N·m].

        With ``other`` the same run with exact readings (``ideal_sensors=True``):
        the torque the sensors cause.
        """
        return float(np.sqrt(np.mean((self.torque - other.torque) ** 2)))

    def summary(self) -> dict:
        """p99 and max |final θ error| [rad], peak |T| [N·m], time at the limit [%],
        mean chattering [N·m]."""
        e = np.abs(self.final_theta_error)
        return {"controller": self.controller, "patients": int(e.size),
                "diverged": int(np.sum(self.status != "ok")),
                "p99_final_theta_error_rad": float(np.percentile(e, 99)),
                "max_final_theta_error_rad": float(np.max(e)),
                "peak_torque_Nm": float(np.max(np.abs(self.torque))),
                "time_at_limit_percent": float(100 * np.mean(self.time_at_limit)),
                "chattering_Nm": float(np.mean(self.chattering))}

    def to_dict(self) -> dict:
        """:meth:`summary` (JSON-ready)."""
        return self.summary()

    def plot(self, axes=None):
        """θ error [deg] and actuator torque [N·m] of every patient against time."""
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5), layout="constrained")
        axes[0].plot(self.time, np.degrees(self.theta_error.T), lw=0.5)
        axes[1].plot(self.time, self.torque.T, lw=0.5)
        axes[0].set(ylabel="θ − θ_set [deg]", title=f"{self.controller}, sampled-data loop")
        axes[1].set(xlabel="time [s]", ylabel="T [N·m]")
        return axes

    def __str__(self) -> str:
        s = self.summary()
        return (f"{s['controller']}: {s['patients']} patients ({s['diverged']} diverged), "
                f"|final θ error| p99 {s['p99_final_theta_error_rad']:.3g} rad, max "
                f"{s['max_final_theta_error_rad']:.3g} rad; peak |T| "
                f"{s['peak_torque_Nm']:.3g} N·m, {s['time_at_limit_percent']:.3g} % at the "
                f"limit; chattering {s['chattering_Nm']:.3g} N·m/sample")


def _exponential_parts(controller, P, X, h):
    """ETDRK4's coefficients (patients last), the remainder's first row and its linear rows.

    The linear part of each patient is ``[[A, B], [0, −1/τ]]`` at its initial
    state X (arm and actuator, patients on the last axis).
    """
    from ..integrators import etdrk4_coefficients

    A, B, _ = patient_linearizations(P, X[:-1])
    n, N = B.shape
    Ab = np.zeros((n, N + 1, N + 1))
    Ab[:, :N, :N] = A
    Ab[:, :N, N] = B
    Ab[:, N, N] = -1.0 / controller.plant.actuator.time_constant
    coefficients = etdrk4_coefficients(Ab, h, nout=N // 2, backend="numpy")
    # The remainder's rows as the coefficients take them (p1h: (n, d, m)): the last m of
    # the state, after the kinematic rows (the accelerations and the actuator's row).
    first = N + 1 - coefficients[1].shape[2]
    last = tuple(np.ascontiguousarray(np.moveaxis(M, 0, -1)) for M in coefficients)
    return last, first, np.ascontiguousarray(np.moveaxis(Ab[:, first:], 0, -1))


def simulate_sampled_batch(controller: SampledController, patients, *, duration: float = 1.0,
                           seed: int = 0, ideal_sensors: bool = False,
                           substeps: int = 1) -> SampledBatch:
    """Simulate the sampled-data loop for a batch of patients at once (module docstring).

    Parameters
    ----------
    controller : SampledController
        The law (its plant gives the sample time, delay, sensors and actuator).
    patients : PatientSample
        The patients (:func:`armctl.sample_patients`): parameters, z0, indices.
    duration : float, default 1
        Simulated time [s] (rounded to whole samples).
    seed : int, default 0
        Root seed of the sensor noise (:func:`armctl.sampled.hardware.measurement_noise`).
    ideal_sensors : bool, default False
        Read the exact coordinates (no rounding, no noise).
    substeps : int, default 1
        ETDRK4 steps per sample.

    Returns
    -------
    SampledBatch
    """
    from ..integrators import batch_equilibrium, etdrk4_steps

    check_controller(controller, patients)
    plant = controller.plant
    Ts, sensors, actuator = plant.sample_time, plant.sensors, plant.actuator
    K = max(1, round(positive_float("duration", duration, "s") / Ts))
    substeps = check_int("substeps", substeps, 1)
    P = {k: np.asarray(v, dtype=float) for k, v in patients.params.items()}
    n, nd = len(patients), len(plant.model.dofs)
    X = np.concatenate([batch_equilibrium(P, z0=patients.z0).T, np.zeros((nd + 1, n))])
    coefficients, first, Alow = _exponential_parts(controller, P, X, Ts / substeps)
    idx, ia = plant.measured_index, plant.model.states.index(plant.model.actuated)
    noise = None if ideal_sensors else measurement_noise(sensors, patients.indices, K, seed)
    state = {"xi": np.zeros((len(controller.states), n)), "held": np.zeros(n)}
    line = [np.zeros(n) for _ in range(plant.delay)]
    rec = {k: np.empty((n, K + 1)) for k in ("theta_error", "torque", "command")}
    when = np.full(n, K + 1)          # first sample out of bounds

    def sample(k, X):
        y = X[idx]
        e = (y if noise is None else sensors.read(y, noise[:, :, k])) - plant.setpoint[:, None]
        u, state["xi"] = controller.step(state["xi"], e)
        rec["theta_error"][:, k] = X[ia] - plant.equilibrium[ia]
        rec["torque"][:, k] = X[2 * nd]
        rec["command"][:, k] = u
        line.append(u)
        state["held"] = line.pop(0)

    model = plant.model
    Pv = model.pack(P)                # packed once: N runs four times a step
    f = np.empty((2 * nd + 1, n))

    def N(Xs, k):
        f[:nd] = Xs[nd:2 * nd]
        model.equations.accelerations(tuple(Xs[:2 * nd]), Xs[2 * nd], 0.0, 0.0, Pv,
                                      f[nd:2 * nd])
        f[2 * nd] = actuator.rate(state["held"], Xs[2 * nd])
        return f[first:] - np.einsum("ijn,jn->in", Alow, Xs)

    def output(j, m, dense, X):
        with np.errstate(invalid="ignore"):
            out = ~np.isfinite(X).all(axis=0) | (np.abs(X[ia] - plant.equilibrium[ia])
                                                 > math.pi / 2)
        when[out & (when > K)] = j + 1
        X[:, when <= K] = 0.0           # keep the arithmetic finite for the others
        if j + 1 < K:
            sample(j + 1, X)
        else:
            rec["theta_error"][:, K] = X[ia] - plant.equilibrium[ia]

    sample(0, X)
    with np.errstate(over="ignore", invalid="ignore"):
        etdrk4_steps(N, X, coefficients, K * substeps, K, 1, substeps, output)
    late = np.arange(K + 1)[None] >= when[:, None]
    for v in rec.values():
        v[late] = np.nan
    return SampledBatch(time=Ts * np.arange(K), final_theta_error=rec["theta_error"][:, K],
                        status=np.where(when <= K, "diverged", "ok"),
                        controller=controller.name, torque_limit=controller.torque_limit,
                        **{k: v[:, :K] for k, v in rec.items()})
