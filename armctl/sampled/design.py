"""Sampled-data elbow-torque designs, made in discrete time on the sampled plant.

Each design is made on :func:`armctl.sampled.plant.sampled_plant` — the ZOH
discretisation of the arm's linearization with the actuator lag and the
computation delay — and returned as a :class:`SampledController`:

- :func:`sampled_lqg` (the default output-feedback design): ``control.dlqr``
  on the plant with an integrator on the measured elbow-angle error, on the
  estimate of a steady-state discrete Kalman filter (``control.dlqe``) fed
  by the encoder and the displacement sensor only.
- :func:`sampled_pid`: a discrete PID on the encoder alone, with a filtered
  derivative and back-calculation anti-windup.
- :func:`sampled_smc`: a discrete sliding-mode law with Gao's reaching law
  ``s⁺ = (1 − q Ts) s − η sign(s)`` on the same Kalman estimate.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from .._validate import check_choice, positive_float
from .controller import SampledController
from .plant import sampled_plant

__all__ = ["sampled_lqg", "sampled_pid", "sampled_smc", "sampled_open_loop", "SAMPLED_DESIGNS",
           "sampled_design"]

# Allowed deviation of a coordinate the continuous designs' table does not name (another
# arm's): 1 cm for a position, 0.1 for a rate [m, m/s].
_OTHER_POSITION, _OTHER_RATE = 1e-2, 0.1


def _bryson(plant, allowed):
    """Bryson's weights on ``[z; ∫e_a]`` and the command (1/allowed²; actuator, delay free)."""
    from ..controllers import DEFAULT_ALLOWED_DEVIATIONS

    model = plant.model
    nd = len(model.dofs)
    integral = f"{model.actuated}_integral"
    table = dict(DEFAULT_ALLOWED_DEVIATIONS)
    names = list(model.states) + [integral, "T"]
    unknown = sorted(set(allowed or {}) - set(names))
    if unknown:
        raise ValueError(f"allowed: unknown names {unknown}; expected some of {names}")
    table.update(allowed or {})
    xmax = [positive_float(f"allowed[{s!r}]", table.get(
        s, _OTHER_POSITION if i < nd else _OTHER_RATE), "state unit")
        for i, s in enumerate(names[:-1])]
    q = np.zeros(len(plant.states) + 1)
    q[:2 * nd] = 1.0 / np.square(xmax[:-1])
    q[-1] = 1.0 / xmax[-1] ** 2
    R = 1.0 / positive_float("allowed['T']", table["T"], "N·m") ** 2
    return np.diag(q), np.array([[R]])


def _integrator_model(plant):
    """``[z; ι]`` with ``ι⁺ = ι + Ts·e_a`` (e_a: the actuated coordinate's error)."""
    nz = plant.Phi.shape[0]
    ia = plant.states.index(plant.model.actuated)
    AI = np.zeros((nz + 1, nz + 1))
    AI[:nz, :nz] = plant.Phi
    AI[nz, ia] = plant.sample_time
    AI[nz, nz] = 1.0
    return AI, np.append(plant.Gamma, 0.0)[:, None]


def _kalman_gain(plant, disturbance):
    """Steady-state filter gain M of ``ẑ = ẑ⁻ + M (e − C ẑ⁻)`` (``control.dlqe``'s covariance)."""
    Rn = np.diag(plant.sensors.noise_std() ** 2)
    _, P, _ = ct.dlqe(plant.Phi, plant.Gamma_w[:, None], plant.C, np.array([[disturbance ** 2]]),
                      Rn)
    C = plant.C
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)


def _estimator_law(plant, K, M, tracking_time):
    """``u = −K [ẑ; ι]`` on the filtered estimate, as the record's matrices."""
    nz = plant.Phi.shape[0]
    Phi, G, C = plant.Phi, plant.Gamma[:, None], plant.C
    Kz, ki = K[:, :nz], float(K[0, nz])
    F = np.eye(nz) - M @ C
    Ck = np.hstack([-Kz @ F, [[-ki]]])
    Dk = -Kz @ M
    Ak = np.zeros((nz + 1, nz + 1))
    Ak[:nz] = np.hstack([Phi @ F, np.zeros((nz, 1))]) + G @ Ck
    Ak[nz, nz] = 1.0
    Bk = np.vstack([Phi @ M + G @ Dk, plant.sample_time * np.eye(C.shape[0])[:1]])
    # Back-calculation on the integrator (tracking time Tt): ι relaxes so that −ki ι
    # follows the saturated command.
    Baw = np.zeros(nz + 1)
    Baw[nz] = -plant.sample_time / (ki * tracking_time)
    states = tuple(f"{s}_hat" for s in plant.states) + (f"{plant.model.actuated}_integral",)
    return dict(Ak=Ak, Bk=Bk, Ck=Ck, Dk=Dk, Bu=np.append(plant.Gamma, 0.0), Baw=Baw,
                states=states)


def _plant(p, sample_time, delay, sensors, actuator):
    return sampled_plant(p, sample_time=sample_time, delay=delay, sensors=sensors,
                         actuator=actuator)


def _check_stable(ctrl, what):
    rho = ctrl.spectral_radius()
    if not rho < 1.0:
        raise ValueError(f"{what}: the nominal sampled-data closed loop is unstable "
                         f"(largest |eigenvalue| {rho:.6g})")
    ctrl.design["spectral_radius"] = rho
    return ctrl


def sampled_lqg(p, *, sample_time: float = 1e-3, delay: int = 1, sensors=None, actuator=None,
                allowed=None, disturbance: float = 1.0,
                tracking_time: float = 0.02) -> SampledController:
    """Discrete LQG with integral action on the encoder and the displacement sensor.

    Parameters
    ----------
    p : ArmParameters
        Nominal arm.
    sample_time : float, default 1e-3
        [s].
    delay : int, default 1
        Computation delay [samples].
    sensors : Sensors, optional
    actuator : Actuator, optional
    allowed : dict, optional
        Allowed deviations for Bryson's rule by state name, ``"<actuated>_integral"``
        [rad·s] and ``"T"`` [N·m]; default those of the continuous designs
        (:data:`armctl.controllers.DEFAULT_ALLOWED_DEVIATIONS`; another arm's
        extra coordinates 1 cm and 0.1 m/s). The actuator and delay states
        are not weighted.
    disturbance : float, default 1
        Standard deviation of the torque disturbance, held over a sample,
        that the Kalman filter assumes [N·m] (the patients need up to
        ±0.9 N·m more or less than the nominal arm).
    tracking_time : float, default 0.02
        Anti-windup tracking time of the integrator [s].

    Returns
    -------
    SampledController

    Notes
    -----
    ``K = control.dlqr(A_I, B_I, Q, R)`` on ``[z; ι]`` (:mod:`armctl.sampled.plant`,
    ``ι⁺ = ι + Ts (θ_meas − θ_set)``); the command computed at ``t_k`` is
    ``u_k = −K [ẑ_k|k; ι_k]`` with the filtered estimate
    ``ẑ_k|k = ẑ_k|k−1 + M (e_k − C ẑ_k|k−1)``, ``M = P Cᵀ (C P Cᵀ + R_n)⁻¹``
    from ``control.dlqe``'s a-priori covariance P, and the prediction
    ``ẑ_k+1|k = Φ ẑ_k|k + Γ u_sat``. ``R_n`` is :meth:`Sensors.noise_std`
    squared (the encoder's rounding and noise, the displacement sensor's noise).

    Examples
    --------
    >>> import armctl
    >>> c = sampled_lqg(armctl.ArmParameters.thesis())
    >>> c.sample_time, c.delay, c.plant.measured
    (0.001, 1, ('theta', 'y1'))
    >>> m = c.margins()
    >>> m["gain_margin_db"] >= 6 and m["phase_margin_deg"] >= 45
    True
    """
    plant = _plant(p, sample_time, delay, sensors, actuator)
    Q, R = _bryson(plant, allowed)
    AI, BI = _integrator_model(plant)
    K, _, E = ct.dlqr(AI, BI, Q, R)
    M = _kalman_gain(plant, positive_float("disturbance", disturbance, "N·m"))
    law = _estimator_law(plant, np.asarray(K), M, positive_float("tracking_time",
                                                                  tracking_time, "s"))
    ia = plant.states.index(plant.model.actuated)
    design = {"rule": "dlqr, Bryson weights; steady-state Kalman filter",
              f"K_{plant.model.actuated} [N·m/rad]": float(K[0, ia]),
              f"K_{plant.model.actuated}_dot [N·m·s/rad]": float(K[0, ia + len(plant.model.dofs)]),
              "k_i [N·m/(rad·s)]": float(K[0, -1]), "disturbance [N·m]": disturbance,
              "tracking_time [s]": tracking_time}
    return _check_stable(SampledController(name="LQG", plant=plant, design=design, **law),
                         "sampled_lqg")


def sampled_pid(p, *, sample_time: float = 1e-3, delay: int = 1, sensors=None, actuator=None,
                crossover_hz: float = 10.0, filter_ratio: float = 10.0,
                tracking_time=None) -> SampledController:
    """Discrete PID on the encoder, with a filtered derivative and anti-windup.

    Parameters
    ----------
    p : ArmParameters
    sample_time, delay, sensors, actuator
        As :func:`sampled_lqg`.
    crossover_hz : float, default 10
        Gain-crossover frequency of the discrete loop [Hz] (the continuous
        design's, :func:`armctl.pid_controller`).
    filter_ratio : float, default 10
        Derivative filter time constant ``τ = Td / filter_ratio``.
    tracking_time : float, optional
        Back-calculation tracking time [s]; default ``√(Ti·Td)``.

    Returns
    -------
    SampledController

    Notes
    -----
    With ``e`` the encoder's error (θ_meas − θ_set)::

        D_k = a D_k−1 + b (e_k − e_k−1),   a = τ/(τ + Ts), b = kd/(τ + Ts)
        u_k = −(kp e_k + I_k + D_k)
        I_k+1 = I_k + ki Ts e_k − (Ts/Tt)(u_sat − u_k)

    (backward-Euler derivative filter ``kd s/(τs + 1)``, forward-Euler
    integral). The rule of the continuous design, ``Ti = 4/ωc``,
    ``Td = 1/(4ωc)``, with kp set so that the discrete loop (hold, actuator,
    delay) crosses over at ``ωc = 2π·crossover_hz``.
    """
    plant = _plant(p, sample_time, delay, sensors, actuator)
    Ts = plant.sample_time
    wc = 2.0 * math.pi * positive_float("crossover_hz", crossover_hz, "Hz")
    if not wc * Ts < math.pi:
        raise ValueError(f"crossover_hz must be below the Nyquist frequency "
                         f"{0.5 / Ts:g} Hz, got {crossover_hz!r}")
    Ti, Td = 4.0 / wc, 0.25 / wc
    tau = Td / positive_float("filter_ratio", filter_ratio, "-")
    Tt = math.sqrt(Ti * Td) if tracking_time is None else positive_float(
        "tracking_time", tracking_time, "s")

    def law(kp):
        a, b, m = tau / (tau + Ts), kp * Td / (tau + Ts), plant.C.shape[0]
        Dk = np.zeros((1, m))
        Dk[0, 0] = -(kp + b)
        Bk = np.zeros((3, m))
        Bk[:, 0] = [kp / Ti * Ts, b, 1.0]
        return dict(Ak=np.array([[1.0, 0, 0], [0, a, -b], [0, 0, 0]]), Bk=Bk,
                    Ck=np.array([[-1.0, -a, b]]), Dk=Dk, Bu=np.zeros(3),
                    Baw=np.array([-Ts / Tt, 0.0, 0.0]),
                    states=("integral", "derivative", "previous_error"))

    unit = SampledController(name="PID", plant=plant, **law(1.0))
    kp = 1.0 / abs(complex(np.asarray(unit.loop_transfer()(np.exp(1j * wc * Ts))).ravel()[0]))
    design = {"rule": f"Ti = 4/wc, Td = 1/(4 wc), |L| = 1 at {crossover_hz:g} Hz, "
                      f"tau = Td/{filter_ratio:g}",
              "kp [N·m/rad]": kp, "ki [N·m/(rad·s)]": kp / Ti, "kd [N·m·s/rad]": kp * Td,
              "tau [s]": tau, "tracking_time [s]": Tt}
    return _check_stable(SampledController(name="PID", plant=plant, design=design, **law(kp)),
                         "sampled_pid")


def sampled_smc(p, *, sample_time: float = 1e-3, delay: int = 1, sensors=None, actuator=None,
                allowed=None, disturbance: float = 1.0, reaching_rate: float = 400.0,
                switching_torque: float = 0.05, boundary=None,
                tracking_time: float = 0.02) -> SampledController:
    """Discrete sliding-mode law with Gao's reaching law on the Kalman estimate.

    Parameters
    ----------
    p : ArmParameters
    sample_time, delay, sensors, actuator, allowed, disturbance, tracking_time
        As :func:`sampled_lqg` (the surface and the estimator are built on its design).
    reaching_rate : float, default 400
        q [1/s] of the reaching law, ``s⁺ = (1 − q Ts) s − η sign(s)``
        (``q Ts`` must lie in (0, 2)): a reaching time constant of 2.5 ms, a
        little faster than the actuator; on the thesis's arm at 1 kHz the LQ
        design has a real mode close to it (``design["replaced_eigenvalue"]``),
        so the sliding surface changes the LQ law little.
    switching_torque : float, default 0.05
        η [N·m]: the size of the switching term, so also of the chattering it
        causes (a twentieth of the ±0.9 N·m spread of the patients' torque: the
        integrator removes the static mismatch, the switching term the rest).
    boundary : float, optional
        Boundary layer φ [N·m]: ``sign(s)`` becomes ``s/φ`` clipped to ±1
        (default None: the pure sign, which chatters).
    Returns
    -------
    SampledController

    Notes
    -----
    The surface is one closed-loop mode of the LQ design: with ``K`` from
    ``control.dlqr`` (as :func:`sampled_lqg`) and ``w`` the left eigenvector
    of ``A_I − B_I K`` of its real eigenvalue λ nearest ρ (the mode whose
    move to ρ changes the LQ law least), scaled to ``w B_I = 1``, the law
    ``u = −K' x − η sign(s)``, ``s = w x`` [N·m], with
    ``K' = K + (λ − ρ) w``, ``ρ = 1 − q Ts``, gives exactly Gao's reaching law
    ``s⁺ = ρ s − η sign(s)`` on the design model; the other closed-loop
    eigenvalues (the sliding motion) are the LQ design's. Its quasi-sliding
    band is ``|s| ≤ η/(1 + ρ)``. ``x = [ẑ_k|k; ι]`` is the Kalman estimate of
    :func:`sampled_lqg`. The margins are those of the law without the
    switching term (its equivalent control), or with its slope ``η/φ`` in a
    boundary layer.
    """
    plant = _plant(p, sample_time, delay, sensors, actuator)
    Ts = plant.sample_time
    rho = 1.0 - positive_float("reaching_rate", reaching_rate, "1/s") * Ts
    if not -1.0 < rho < 1.0:
        raise ValueError(f"reaching_rate·sample_time must be in (0, 2), got "
                         f"{reaching_rate!r}·{Ts:g}")
    eta = positive_float("switching_torque", switching_torque, "N·m")
    if boundary is not None:
        boundary = positive_float("boundary", boundary, "N·m")
    Q, R = _bryson(plant, allowed)
    AI, BI = _integrator_model(plant)
    K = np.asarray(ct.dlqr(AI, BI, Q, R)[0])
    lam, W = np.linalg.eig((AI - BI @ K).T)
    real = np.flatnonzero(np.abs(lam.imag) <= 1e-12 * np.abs(lam).max())
    j = real[np.argmin(np.abs(lam[real].real - rho))]
    w = W[:, j].real / (W[:, j].real @ BI[:, 0])
    K2 = K + (lam[j].real - rho) * w[None]
    M = _kalman_gain(plant, positive_float("disturbance", disturbance, "N·m"))
    law = _estimator_law(plant, K2, M, positive_float("tracking_time", tracking_time, "s"))
    nz = plant.Phi.shape[0]
    F = np.eye(nz) - M @ plant.C
    Cs = np.hstack([w[:nz] @ F, w[nz:]])[None]
    Ds = (w[:nz] @ M)[None]
    design = {"rule": "Gao reaching law on a dlqr mode, steady-state Kalman filter",
              "reaching_rate [1/s]": reaching_rate, "rho": rho,
              "replaced_eigenvalue": float(lam[j].real), "switching_torque [N·m]": eta,
              "boundary [N·m]": boundary if boundary is not None else "none (sign)",
              "quasi_sliding_band [N·m]": eta / (1.0 + rho)}
    ctrl = SampledController(name="SMC", plant=plant, Cs=Cs, Ds=Ds, switching_torque=eta,
                             boundary=boundary, design=design, **law)
    return _check_stable(ctrl, "sampled_smc")


def sampled_open_loop(p, *, sample_time: float = 1e-3, delay: int = 1, sensors=None,
                      actuator=None) -> SampledController:
    """The null law (no feedback, zero command) on the same sampled plant: the open loop.

    Parameters as :func:`sampled_lqg`. Its loop gain is zero, so it has no
    crossover and its margins are infinite.
    """
    plant = _plant(p, sample_time, delay, sensors, actuator)
    m = plant.C.shape[0]
    return SampledController(name="open loop", plant=plant, Ak=np.zeros((0, 0)),
                             Bk=np.zeros((0, m)), Ck=np.zeros((1, 0)), Dk=np.zeros((1, m)),
                             Bu=np.zeros(0), Baw=np.zeros(0), design={"rule": "no feedback"})


#: The sampled-data designs by name (the first is the default output-feedback design).
SAMPLED_DESIGNS = {"lqg": sampled_lqg, "pid": sampled_pid, "smc": sampled_smc}


def sampled_design(p, name: str = "lqg", **kwargs) -> SampledController:
    """The sampled-data design ``name`` (a key of :data:`SAMPLED_DESIGNS`) for ``p``."""
    return SAMPLED_DESIGNS[check_choice("name", name, tuple(SAMPLED_DESIGNS))](p, **kwargs)
