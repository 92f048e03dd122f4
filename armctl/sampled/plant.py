"""The arm as a sampled-data controller sees it: a discrete plant from command to readings.

Between two samples the command ``u`` is held (zero-order hold) and reaches
the arm through the actuator's lag; the command computed from the readings
at ``t_k`` is sent at ``t_{k+delay}`` (the computation delay). The design
model is the exact discretisation of that chain on the Jacobian
linearization of eq. (3.43) at the arm's unforced equilibrium
(:func:`armctl.controllers.arm_linearization`)::

    x_a = [x; T]                  arm state (deviation) and actuator torque
    ẋ_a = [[A, B], [0, −1/τ]] x_a + [0; 1/τ] u + [B; 0] w      (w: torque disturbance)
    z_k = [x_a,k; u_{k−delay}, …, u_{k−1}]
    z_{k+1} = Φ z_k + Γ u_k + Γ_w w_k,     readings y_k = C z_k

(``Φ``, ``Γ``, ``Γ_w`` from one matrix exponential of the augmented matrix
over the sample time, as ``control.c2d(..., "zoh")`` computes it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .._validate import check_int, check_params, positive_float
from .hardware import Actuator, Sensors

__all__ = ["SampledPlant", "sampled_plant", "discretize", "patient_linearizations"]


def discretize(A, B, time_constant: float, sample_time: float, delay: int):
    """ZOH discretisation of arm, actuator lag and computation delay, batched.

    Parameters
    ----------
    A : array_like, shape (..., N, N)
        Continuous state matrices of the arm [1/s, 1/s²].
    B : array_like, shape (..., N)
        Its torque column [1/(kg·m²), 1/(kg·m)].
    time_constant : float
        Actuator time constant τ [s].
    sample_time : float
        Sample time [s].
    delay : int
        Computation delay [samples].

    Returns
    -------
    Phi : numpy.ndarray, shape (..., nz, nz)
        ``nz = N + 1 + delay``.
    Gamma : numpy.ndarray, shape (nz,)
        The command's column (it enters the delay line; without a delay,
        the actuator through the ZOH).
    Gamma_w : numpy.ndarray, shape (..., nz)
        A torque disturbance's column, held over the sample (ZOH).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    N = A.shape[-1]
    na = N + 1
    M = np.zeros(A.shape[:-2] + (na + 2, na + 2))
    M[..., :N, :N] = A
    M[..., :N, N] = B
    M[..., N, N] = -1.0 / time_constant
    M[..., N, na] = 1.0 / time_constant
    M[..., :N, na + 1] = B
    E = scipy.linalg.expm(M * sample_time)
    nz = na + delay
    Phi = np.zeros(A.shape[:-2] + (nz, nz))
    Phi[..., :na, :na] = E[..., :na, :na]
    Gamma_w = np.zeros(A.shape[:-2] + (nz,))
    Gamma_w[..., :na] = E[..., :na, na + 1]
    if delay == 0:
        return Phi, E[..., :na, na], Gamma_w
    Phi[..., :na, na] = E[..., :na, na]          # the oldest command in the line acts now
    Phi[..., na:nz - 1, na + 1:] = np.eye(delay - 1)
    Gamma = np.zeros(nz)
    Gamma[-1] = 1.0
    return Phi, Gamma, Gamma_w


def patient_linearizations(params, x=None):
    """Each patient's linearization, by default at its own unforced equilibrium.

    Parameters
    ----------
    params : mapping
        Stacked parameters ``{name: array (n,)}`` (:class:`armctl.PatientSample`).
    x : array_like, shape (N, n), optional
        The states to linearize at [m, rad, m/s, rad/s] (patients on the last
        axis); default the unforced equilibria, rates zero.

    Returns
    -------
    A : numpy.ndarray, shape (n, N, N)
        ``∂ẋ/∂x`` [1/s, 1/s²].
    B : numpy.ndarray, shape (n, N)
        ``∂ẋ/∂T`` (exact: the accelerations are affine in T).
    x : numpy.ndarray, shape (N, n)
        The linearization points.
    """
    from ..integrators import batch_equilibrium, batch_jacobian
    from ..nonlinear import accelerations

    if x is None:
        q = batch_equilibrium(params).T
        x = np.concatenate([q, np.zeros_like(q)])
    x = np.asarray(x, dtype=float)
    nd = x.shape[0] // 2
    A = np.moveaxis(batch_jacobian(params, x), 2, 0)
    B = np.zeros(x.shape[::-1])
    B[:, nd:] = (accelerations(x[:nd], x[nd:], params, torque=1.0)
                 - accelerations(x[:nd], x[nd:], params, torque=0.0)).T
    return A, B, x


@dataclass(frozen=True, eq=False)
class SampledPlant:
    """The discrete design plant of :func:`sampled_plant` (module docstring).

    Attributes
    ----------
    params : ArmParameters
        The nominal arm.
    sample_time : float
        [s].
    delay : int
        Computation delay [samples].
    sensors : Sensors
    actuator : Actuator
    A, B : numpy.ndarray
        The continuous linearization (N×N, N) at ``equilibrium``.
    equilibrium : numpy.ndarray, shape (N,)
        Absolute state of the linearization [m, rad, m/s, rad/s].
    Phi, Gamma, Gamma_w : numpy.ndarray
        The discrete model (:func:`discretize`).
    C : numpy.ndarray, shape (m, nz)
        Readings of :meth:`Sensors.measured` from z.
    states : tuple of str
        Names of z: the arm's states, ``"T"``, ``"u[k-delay]" … "u[k-1]"``.
    """

    params: object = field(repr=False)
    sample_time: float
    delay: int
    sensors: Sensors
    actuator: Actuator
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    equilibrium: np.ndarray = field(repr=False)
    Phi: np.ndarray = field(repr=False)
    Gamma: np.ndarray = field(repr=False)
    Gamma_w: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    states: tuple = field(repr=False)

    @property
    def model(self):
        """The arm model (:class:`armctl.ArmModel`)."""
        return self.params.model

    @property
    def measured(self) -> tuple[str, ...]:
        """Names of the readings."""
        return self.sensors.measured(self.model)

    @property
    def measured_index(self) -> np.ndarray:
        """Indices of the measured coordinates in the arm's state."""
        return np.array([self.model.states.index(s) for s in self.measured])

    @property
    def setpoint(self) -> np.ndarray:
        """Absolute values of the measured coordinates at the design equilibrium [rad, m]."""
        return self.equilibrium[self.measured_index]


def sampled_plant(p, sample_time: float = 1e-3, delay: int = 1, sensors=None,
                  actuator=None) -> SampledPlant:
    """The discrete design plant of the nominal arm (module docstring).

    Parameters
    ----------
    p : ArmParameters
        Nominal arm (any model of :func:`armctl.arm_model`).
    sample_time : float, default 1e-3
        Sample time [s] (1 kHz: the rate of an exoskeleton's joint controller).
    delay : int, default 1
        Computation delay [samples]: the command computed from the readings
        at ``t_k`` is sent at ``t_{k+1}`` (the computation takes a sample).
    sensors : Sensors, optional
        Default :class:`Sensors()`.
    actuator : Actuator, optional
        Default :class:`Actuator()`.

    Returns
    -------
    SampledPlant
    """
    from ..controllers import arm_linearization

    p = check_params(p, "p")
    Ts = positive_float("sample_time", sample_time, "s")
    delay = check_int("delay", delay, 0)
    sensors = Sensors() if sensors is None else sensors
    actuator = Actuator() if actuator is None else actuator
    if not isinstance(sensors, Sensors):
        raise TypeError(f"sensors must be a Sensors, got {type(sensors).__name__}")
    if not isinstance(actuator, Actuator):
        raise TypeError(f"actuator must be an Actuator, got {type(actuator).__name__}")
    A, B, x = arm_linearization(p)
    B = np.asarray(B, dtype=float).reshape(-1)
    Phi, Gamma, Gamma_w = discretize(A, B, actuator.time_constant, Ts, delay)
    model = p.model
    states = tuple(model.states) + ("T",) + tuple(f"u[k-{delay - i}]" for i in range(delay))
    C = np.eye(len(states))[[states.index(s) for s in sensors.measured(model)]]
    return SampledPlant(params=p, sample_time=Ts, delay=delay, sensors=sensors,
                        actuator=actuator, A=np.asarray(A, dtype=float), B=B,
                        equilibrium=np.asarray(x, dtype=float), Phi=Phi, Gamma=Gamma,
                        Gamma_w=Gamma_w, C=C, states=states)
