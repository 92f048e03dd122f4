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
exactly. With numba (``engine=Engine(backend="numba")``, the default when it
is installed) the same steps and law run compiled, on lanes of
patients side by side (:mod:`armctl._sampled_numba`).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, replace

import numpy as np

from .._display import html_table, text_repr
from .._validate import check_int, positive_float
from ..engine import as_engine
from .controller import SampledController, check_controller
from .hardware import measurement_noise
from .plant import patient_linearizations

__all__ = ["SampledBatch", "simulate_sampled_batch", "simulate_runs"]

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

    __repr__ = text_repr

    def _repr_html_(self) -> str:
        s = self.summary()
        return html_table(["quantity", "value"], [[k, v] for k, v in s.items()],
                          caption=f"{self.controller}, sampled-data loop")


def simulate_sampled_batch(controller: SampledController, patients, *, duration: float = 1.0,
                           seed: int = 0, ideal_sensors: bool = False, substeps: int = 1,
                           engine=None) -> SampledBatch:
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
    engine : armctl.Engine, optional
        Backend (the compiled loop of :mod:`armctl._sampled_numba` or numpy's
        batched steps: the same numbers to rounding), threads, chunks and
        executor. A patient's result does not depend on its chunk.

    Returns
    -------
    SampledBatch
    """
    return simulate_runs([(controller, ideal_sensors)], patients, duration=duration, seed=seed,
                         substeps=substeps, engine=engine)[0]


def simulate_runs(runs, patients, *, duration: float = 1.0, seed: int = 0, substeps: int = 1,
                  engine=None) -> list[SampledBatch]:
    """:func:`simulate_sampled_batch` of several ``(controller, ideal_sensors)`` on the same
    patients, sharing what they share: the equilibria, the ETDRK4 coefficients of each
    sample time and actuator, the sensor noise of each sensor set.

    Returns
    -------
    list of SampledBatch
        In the order of ``runs``.
    """
    runs = [(c, bool(ideal)) for c, ideal in runs]
    for c, _ in runs:
        check_controller(c, patients)
    duration = positive_float("duration", duration, "s")
    substeps = check_int("substeps", substeps, 1)
    seed = check_int("seed", seed, 0)
    engine = as_engine(engine)
    backend = engine.resolved_backend()
    tasks = [(runs, _subset(patients, s), duration, seed, substeps, backend)
             for s in engine.chunks(len(patients))]
    parts = engine.map(_simulate_chunk, tasks, desc="sampled-data loops")
    out = []
    for j, (c, _) in enumerate(runs):
        rec = {k: np.concatenate([r[j][k] for r in parts]) for k in parts[0][j]}
        K = rec["theta_error"].shape[1] - 1
        out.append(SampledBatch(time=c.sample_time * np.arange(K),
                                final_theta_error=rec["theta_error"][:, K],
                                status=np.where(rec["when"] <= K, "diverged", "ok"),
                                controller=c.name, torque_limit=c.torque_limit,
                                **{k: rec[k][:, :K] for k in ("theta_error", "torque",
                                                               "command")}))
    return out


def _samples(controller, duration: float) -> int:
    """Whole samples in ``duration`` [s] (at least one)."""
    return max(1, round(duration / controller.sample_time))


def _subset(patients, s: slice):
    """The patients ``s`` of a :class:`armctl.PatientSample` (their global indices kept)."""
    return replace(patients, params={k: np.asarray(v)[s] for k, v in patients.params.items()},
                   z0=patients.z0[s], factors=patients.factors[s], indices=patients.indices[s])


def _simulate_chunk(task) -> list:
    """Per run of one chunk: ``theta_error``, ``torque``, ``command`` (n, K + 1) and
    ``when`` (n,), the first sample out of bounds (K + 1 if none; the rows are NaN from
    it on)."""
    from ..integrators import batch_equilibrium

    runs, patients, duration, seed, substeps, backend = task
    P = {k: np.asarray(v, dtype=float) for k, v in patients.params.items()}
    n, nd = len(patients), len(runs[0][0].plant.model.dofs)
    X0 = np.concatenate([batch_equilibrium(P, z0=patients.z0).T, np.zeros((nd + 1, n))])
    coefficients, noises, out = {}, {}, []
    run = _run_numba if backend == "numba" else _run_numpy
    for controller, ideal in runs:
        plant, K = controller.plant, _samples(controller, duration)
        key = (plant.sample_time, plant.actuator.time_constant)
        if key not in coefficients:
            coefficients[key] = _exponential_parts(controller, P, X0,
                                                   plant.sample_time / substeps, backend)
        noise = None
        if not ideal:
            if (plant.sensors, K) not in noises:
                noises[plant.sensors, K] = measurement_noise(plant.sensors, patients.indices,
                                                             K, seed)
            noise = noises[plant.sensors, K]
        out.append(run(controller, P, X0.copy(), coefficients[key], noise, K, substeps))
    return out


def _exponential_parts(controller, P, X, h, backend):
    """ETDRK4's ``(eX2, p1h, Gend)`` and the remainder's linear rows ``Alow``, patients first.

    The linear part of each patient is ``[[A, B], [0, −1/τ]]`` at its initial
    state X (arm and actuator, patients on the last axis); the remainder acts
    on the rows after the kinematic ones (the accelerations and the actuator's).
    """
    from ..etd import etdrk4_coefficients

    A, B, _ = patient_linearizations(P, X[:-1])
    n, N = B.shape
    Ab = np.zeros((n, N + 1, N + 1))
    Ab[:, :N, :N] = A
    Ab[:, :N, N] = B
    Ab[:, N, N] = -1.0 / controller.plant.actuator.time_constant
    eX2, p1h, Gend, _ = etdrk4_coefficients(Ab, h, nout=N // 2, backend=backend)
    return eX2, p1h, Gend, np.ascontiguousarray(Ab[:, N + 1 - p1h.shape[2]:])


def _run_numba(controller, P, X, coefficients, noise, K, substeps) -> dict:
    """The chunk on the compiled loop (:mod:`armctl._sampled_numba`)."""
    from .. import kernels

    plant, act = controller.plant, controller.plant.actuator
    model = plant.model
    n = X.shape[1]
    ia = model.states.index(model.actuated)
    c = controller
    sw, nc, mi = c.Cs is not None, len(c.states), c.Dk.size
    law = tuple(np.ascontiguousarray(a, dtype=float) for a in (
        c.Ak.reshape(nc, nc), c.Bk.reshape(nc, mi), c.Ck.ravel(), c.Dk.ravel(), c.Bu, c.Baw,
        c.Cs.ravel() if sw else np.zeros(nc), c.Ds.ravel() if sw else np.zeros(mi),
        [c.switching_torque if sw else 0.0, c.boundary if sw and c.boundary else 0.0,
         act.torque_limit]))
    hw = (np.asarray(plant.measured_index, dtype=np.int64), np.asarray(plant.setpoint, float),
          ia, float(plant.equilibrium[ia]), plant.sensors.encoder_step, int(plant.delay),
          np.array([act.time_constant, math.inf if act.rate_limit is None
                    else act.rate_limit]))
    lanes = importlib.import_module("armctl._sampled_numba").LANES
    nb = -(-n // lanes)                 # blocks of lanes, each block's matrices contiguous;

    def full(M, axis=0):                # the last block padded with the last patient
        return np.concatenate([M, np.repeat(M.take([-1], axis), nb * lanes - n, axis)], axis)
    blocked = tuple(np.ascontiguousarray(full(M).reshape(nb, lanes, *M.shape[1:])
                                         .transpose(0, 3, 2, 1)) for M in coefficients)
    z = (np.empty((0, 0, 0)) if noise is None
         else np.ascontiguousarray(full(noise.transpose(1, 2, 0))))
    rec = {k: np.empty((nb * lanes, K + 1)) for k in ("theta_error", "torque", "command")}
    rec["when"] = np.full(nb * lanes, K + 1, dtype=np.int64)
    kernels.patient_blocks(kernels.compiled_kernel("sampled", module="_sampled_numba"), nb,
                           kernels.model_functions(model),
                           full(kernels.pack_parameters(P, n)), full(X, axis=1), blocked,
                           law, hw, z, substeps,
                           (rec["theta_error"], rec["torque"], rec["command"], rec["when"]))
    return {k: v[:n] for k, v in rec.items()}


def _run_numpy(controller, P, X, coefficients, noise, K, substeps) -> dict:
    """The chunk on numpy's batched steps (:func:`armctl.integrators.etdrk4_steps`)."""
    from ..integrators import etdrk4_steps

    plant, sensors, actuator = controller.plant, controller.plant.sensors, controller.plant.actuator
    model = plant.model
    n, nd = X.shape[1], len(model.dofs)
    eX2, p1h, Gend, Alow = (np.ascontiguousarray(np.moveaxis(M, 0, -1)) for M in coefficients)
    first = X.shape[0] - p1h.shape[1]
    idx, ia = plant.measured_index, model.states.index(model.actuated)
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
    coefficients = (eX2, p1h, Gend, np.zeros((1, 0, Gend.shape[1], n)))
    with np.errstate(over="ignore", invalid="ignore"):
        etdrk4_steps(N, X, coefficients, K * substeps, K, 1, substeps, output)
    late = np.arange(K + 1)[None] >= when[:, None]
    for v in rec.values():
        v[late] = np.nan
    rec["when"] = when
    return rec
