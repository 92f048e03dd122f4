"""Feedback controllers for the elbow torque (the thesis's future work, section 6.2 item 2).

Every controller here is a **two-degree-of-freedom** law: the analytic
feedforward torque along the exponential references (eqs. 4.18/4.19, or row 5
of eq. 3.43) plus feedback on the deviation of the measured signals from the
references, saturated at the torque limit::

    e   = y_meas − y_ref(t)                  (measured signals minus references)
    T_u = T_ff(t) + u_fb(e, ξ)                (unsaturated torque) [N·m]
    T   = clip(T_u, −T_max, +T_max)           (applied torque) [N·m]
    ξ̇   = Ac ξ + Bc e + Baw (T − T_u)          (controller states, anti-windup)

The linear laws (LQR, LQI, LQG, PID) are one record each: the matrices
``Ac, Bc, Cc, Dc`` with ``u_fb = −(Cc ξ + Dc e)`` and the anti-windup column
``Baw`` (back-calculation: the unsaturated torque relaxes towards the applied
one with the tracking time ``Tt``, so an integrator cannot wind up while the
torque is at the limit). The sliding-mode law is a computed-torque law on row
5 of eq. (3.43) with a boundary layer (:class:`SlidingModeController`).

Linearization
    All designs use the Jacobian linearization of the nonlinear arm,
    eq. (3.43), at its unforced static equilibrium
    :func:`armctl.nonlinear_equilibrium` (not the thesis's eq. 3.50, which is
    a Taylor expansion about q = 0, not an equilibrium), states in the order
    of :func:`armctl.linear_system` (``z1 … theta, z1_dot … theta_dot``),
    deviations from that equilibrium; input T [N·m].

Underactuation
    One elbow torque cannot hold five degrees of freedom at five references:
    at rest, the hand, forearm and elbow positions are set by the patient's
    springs once θ is fixed. The designs weight θ tightly and the other
    degrees of freedom loosely (``docs/control.md`` has the measured
    consequences).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ._validate import (
    CONTROLLERS,
    check_bool,
    check_choice,
    check_params,
    nonnegative_float,
    positive_float,
)
from .arms import arm_model
from .nonlinear import accelerations, nonlinear_equilibrium, numerical_jacobian
from .params import ArmParameters
from .thesis import TORQUE_LIMIT

__all__ = [
    "CONTROLLERS",
    "DEFAULT_ALLOWED_DEVIATIONS",
    "DEFAULT_SENSOR_NOISE",
    "Controller",
    "SlidingModeController",
    "arm_linearization",
    "bryson_weights",
    "check_noise_std",
    "lqr_controller",
    "lqg_controller",
    "pid_controller",
    "sliding_mode_controller",
    "make_controller",
]

#: Allowed deviations for Bryson's rule (``Q = diag(1/x_max²)``, ``R = 1/T_max²``):
#: the elbow angle is the controlled output (0.01° = 1.75e-4 rad, the size of the
#: open-loop Monte Carlo's worst final error); the passive DOFs get 1 cm
#: (z1–z3) and 1 mm (y1), the size of their open-loop errors, so the torque is
#: not spent on errors it cannot remove; rates 0.1 m/s and 0.1 rad/s; the
#: θ-error integral 1e-5 rad·s; the feedback torque 5 N·m [m, rad, m/s, rad/s,
#: rad·s, N·m].
DEFAULT_ALLOWED_DEVIATIONS: dict[str, float] = {
    "z1": 1e-2, "z2": 1e-2, "z3": 1e-2, "y1": 1e-3, "theta": math.radians(0.01),
    "z1_dot": 0.1, "z2_dot": 0.1, "z3_dot": 0.1, "y1_dot": 0.1, "theta_dot": 0.1,
    "theta_integral": 1e-5, "T": 5.0,
}

#: Standard deviation of each sensor's noise [m, rad, m/s, rad/s]: a 17-bit
#: absolute encoder on the elbow (quantization step 2π/2¹⁷ = 4.8e-5 rad, σ ≈ 1.4e-5
#: rad, rounded to 1e-5 rad), 10 µm on the displacements, and 1e-3 on the rates
#: (differentiated positions). Used for the LQG's Kalman filter and the noise
#: study of :func:`armctl.compare_controllers`.
DEFAULT_SENSOR_NOISE: dict[str, float] = {
    "z1": 1e-5, "z2": 1e-5, "z3": 1e-5, "y1": 1e-5, "theta": 1e-5,
    "z1_dot": 1e-3, "z2_dot": 1e-3, "z3_dot": 1e-3, "y1_dot": 1e-3, "theta_dot": 1e-3,
}

# Sample time the sensor noise densities refer to [s] (SensorNoise's default).
_NOISE_SAMPLE_TIME = 4e-3

# A state of another arm model that the tables above do not name takes the
# value of the thesis's states of its unit (the displacements' 1 cm, the rates'
# 0.1 m/s; the sensors' 10 µm and 1e-3 m/s).
_ALLOWED_BY_UNIT = {"m": 1e-2, "rad": math.radians(0.01), "m/s": 0.1, "rad/s": 0.1}
_NOISE_BY_UNIT = {"m": 1e-5, "rad": 1e-5, "m/s": 1e-3, "rad/s": 1e-3}


def _integral_name(model) -> str:
    """Name of the integrator state of the actuated coordinate's error ("theta_integral")."""
    return f"{model.actuated}_integral"


def _by_name(table, by_unit, model) -> dict:
    """``table`` for every state of ``model``, by unit where it names none."""
    return {s: table.get(s, by_unit[u]) for s, u in model.units.items()}


# ---------------------------------------------------------------------------
# The controller record
# ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Controller:
    """A two-degree-of-freedom elbow-torque controller (module docstring).

    Attributes
    ----------
    name : str
        Display name ("LQR", "LQI", "LQG", "PID", "SMC").
    kind : str
        One of :data:`CONTROLLERS`.
    params : ArmParameters
        Nominal parameters the controller was designed for.
    measured : tuple of str
        Measured signals (state names of ``params.model``).
    Ac, Bc, Cc, Dc : numpy.ndarray
        Controller state space on the measured deviation ``e``:
        ``ξ̇ = Ac ξ + Bc e + Baw (T − T_u)``, ``u_fb = −(Cc ξ + Dc e)``
        [N·m per unit of e].
    Baw : numpy.ndarray, shape (nc,)
        Anti-windup column (back-calculation).
    states : tuple of str
        Names of the controller states ξ.
    A, B : numpy.ndarray
        The design linearization (2nq × 2nq, 2nq × 1) at ``equilibrium``.
    equilibrium : numpy.ndarray, shape (2·nq,)
        Absolute state of the linearization [m, rad, m/s, rad/s].
    gain : numpy.ndarray or None
        State-feedback gain (1 × 2nq, or 1 × (2nq + 1) with the integrator last)
        for the LQR family; None for PID and SMC.
    torque_limit : float
        Saturation of the applied torque [N·m].
    design : dict
        The weights, tuning rule and margins of the design (JSON-ready).
    """

    name: str
    kind: str
    params: ArmParameters = field(repr=False)
    measured: tuple
    Ac: np.ndarray = field(repr=False)
    Bc: np.ndarray = field(repr=False)
    Cc: np.ndarray = field(repr=False)
    Dc: np.ndarray = field(repr=False)
    Baw: np.ndarray = field(repr=False)
    states: tuple = ()
    A: np.ndarray = field(default=None, repr=False)
    B: np.ndarray = field(default=None, repr=False)
    equilibrium: np.ndarray = field(default=None, repr=False)
    gain: np.ndarray | None = field(default=None, repr=False)
    torque_limit: float = TORQUE_LIMIT
    design: dict = field(default_factory=dict, repr=False)

    @property
    def nstates(self) -> int:
        """Number of controller states."""
        return len(self.states)

    @property
    def measured_index(self) -> np.ndarray:
        """Indices of the measured signals in the arm's state vector."""
        states = self.params.model.states
        return np.array([states.index(s) for s in self.measured])

    def feedback(self, e, xi, y_meas=None, y_ref=None):
        """Feedback torque and controller-state rates, batched.

        Parameters
        ----------
        e : numpy.ndarray, shape (m, ...)
            Measured deviation ``y_meas − y_ref`` [m, rad, m/s, rad/s].
        xi : numpy.ndarray, shape (nc, ...)
            Controller states.
        y_meas, y_ref : numpy.ndarray, shape (m, ...), optional
            Measured signals and references (used by nonlinear laws).

        Returns
        -------
        u_fb : numpy.ndarray, shape (...)
            Feedback torque [N·m] (before saturation).
        xi_dot : numpy.ndarray, shape (nc, ...)
            ``Ac ξ + Bc e`` (the anti-windup term is added by the caller).
        """
        e = np.asarray(e, dtype=float)
        xi = np.asarray(xi, dtype=float)
        tail = e.shape[1:]
        E = e.reshape(e.shape[0], -1)
        u = -(self.Dc[0] @ E)
        if self.nstates:
            Xi = xi.reshape(xi.shape[0], -1)
            u = u - self.Cc[0] @ Xi
            xid = (self.Ac @ Xi + self.Bc @ E).reshape((self.nstates,) + tail)
        else:
            xid = np.zeros((0,) + tail)
        return u.reshape(tail), xid

    def linearized(self) -> tuple:
        """``(Ac, Bc, Cc, Dc)`` of the feedback about zero deviation (unsaturated)."""
        return self.Ac, self.Bc, self.Cc, self.Dc

    def loop_transfer(self) -> ct.StateSpace:
        """Loop transfer function broken at the torque input, ``L(s) = C(s) P(s)``.

        With the plant ``P`` (T → measured signals, the design linearization)
        and the controller ``C`` (measured deviation → −u_fb), the loop gain
        seen at T; ``control.stability_margins(L)`` gives the gain and phase
        margins of the loop broken there.
        """
        Ac, Bc, Cc, Dc = self.linearized()
        idx = self.measured_index
        plant = ct.ss(self.A, self.B, np.eye(self.A.shape[0])[idx], np.zeros((idx.size, 1)))
        if self.nstates:
            ctrl = ct.ss(Ac, Bc, Cc, Dc)
        else:
            ctrl = ct.ss(np.zeros((0, 0)), np.zeros((0, idx.size)), np.zeros((1, 0)), Dc)
        return ct.series(plant, ctrl)

    def closed_loop_matrix(self, A=None, B=None) -> np.ndarray:
        """State matrix of the linear closed loop ``[x; ξ]`` (unsaturated).

        Parameters
        ----------
        A, B : array_like, optional
            A patient's linearization (default: the design's).
        """
        A = self.A if A is None else np.asarray(A, dtype=float)
        ns = A.shape[0]
        B = (self.B if B is None else np.asarray(B, dtype=float)).reshape(ns, 1)
        Ac, Bc, Cc, Dc = self.linearized()
        Cm = np.eye(ns)[self.measured_index]
        top = np.hstack([A - B @ Dc @ Cm, -B @ Cc])
        bot = np.hstack([Bc @ Cm, Ac])
        return np.vstack([top, bot])

    def margins(self) -> dict:
        """Gain margin [-], phase margin [deg] and their crossover frequencies [rad/s].

        ``control.stability_margins`` of :meth:`loop_transfer`, evaluated on
        its frequency response (1601 log-spaced points, 0.01–1e6 rad/s; the
        polynomial form of a tenth-order loop overflows). An infinite margin
        (no crossover) is reported as ``inf``.
        """
        from .frequency import loop_margins

        gm, pm, wpc, wgc = loop_margins(self.loop_transfer(), np.geomspace(1e-2, 1e6, 1601))
        return {"gain_margin": gm, "phase_margin_deg": pm, "phase_crossover_rad_s": wpc,
                "gain_crossover_rad_s": wgc}

    def __str__(self) -> str:
        lines = [f"{self.name} controller ({self.kind}): measures {', '.join(self.measured)}; "
                 f"{self.nstates} state(s); torque limit ±{self.torque_limit:g} N·m"]
        for k, v in self.design.items():
            if isinstance(v, (int, float, str)):
                lines.append(f"  {k}: {v}")
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class SlidingModeController(Controller):
    """Computed-torque sliding-mode law on row 5 of eq. (3.43).

    With ``e = θ − θ_ref``, ``ė = θ̇ − θ̇_ref`` and the sliding variable
    ``s = ė + λ e``, the law asks for the elbow acceleration
    ``θ̈_des = θ̈_ref − λ ė − η tanh(s/φ)`` and inverts the θ̈ row of the
    nominal model, ``J θ̈ = Φ(q, q̇) + T`` with ``Φ = Q5 + Lg sin(θ+θ̃) Q3 −
    Lg cos(θ+θ̃) Q4`` (the closed-form inverse of the mass matrix,
    :func:`armctl.nonlinear.accelerations`). As a two-degree-of-freedom law
    the feedback is the difference from the same law on the references:

    ``u_fb = J (−λ ė − η tanh(s/φ)) − (Φ(x_meas) − Φ(x_ref))``.

    ``tanh(s/φ)`` is the boundary layer (width φ [rad/s]) that keeps the
    torque continuous (no chattering).
    """

    lam: float = 100.0
    eta: float = 4000.0
    phi: float = 0.1

    def _Phi(self, x):
        """Φ(q, q̇) of the nominal model [N·m]: its generated ``actuated_bias``."""
        model = self.params.model
        return model.equations.actuated_bias(tuple(x[:len(model.states)]), 0.0, 0.0,
                                             model.pack(self.params))

    def feedback(self, e, xi, y_meas=None, y_ref=None):
        e = np.asarray(e, dtype=float)
        model = self.params.model
        ia, ir = model.actuated_index, len(model.dofs) + model.actuated_index
        s = e[ir] + self.lam * e[ia]
        J = model.equations.actuated_inertia(tuple(np.asarray(y_meas, dtype=float)),
                                             model.pack(self.params))
        u = J * (-self.lam * e[ir] - self.eta * np.tanh(s / self.phi))
        u = u - (self._Phi(np.asarray(y_meas, dtype=float)) - self._Phi(np.asarray(y_ref)))
        return u, np.zeros((0,) + e.shape[1:])

    def linearized(self) -> tuple:
        # Central differences of the law about the design equilibrium (linear region).
        x0 = self.equilibrium
        Dc = -numerical_jacobian(
            lambda e: np.atleast_1d(self.feedback(e, np.zeros(0), x0 + e, x0)[0]),
            np.zeros(x0.size), h=1e-7)
        return self.Ac, self.Bc, self.Cc, Dc


# ---------------------------------------------------------------------------
# Linearization and weights
# ---------------------------------------------------------------------------
def _check_params(p, name="p"):
    return check_params(p, name)




def arm_linearization(p: ArmParameters, x=None, torque: float = 0.0, h: float = 1e-7):
    """Jacobian linearization of the nonlinear arm, eq. (3.43), for the input T.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    x : array_like, shape (2·nq,), optional
        Absolute state [m, rad, m/s, rad/s]; default the unforced equilibrium
        ``[nonlinear_equilibrium(p), 0]``.
    torque : float, default 0
        Torque on the actuated coordinate held at the linearization point [N·m].
    h : float, default 1e-7
        Central-difference step [m, rad, m/s, rad/s].

    Returns
    -------
    A : numpy.ndarray, shape (2·nq, 2·nq)
        ``∂ẋ/∂x`` [1/s, 1/s²].
    B : numpy.ndarray, shape (2·nq, 1)
        ``∂ẋ/∂T`` (exact: the accelerations are affine in T) [1/(kg·m²)].
    x : numpy.ndarray, shape (2·nq,)
        The linearization point.

    Notes
    -----
    States in the order of :func:`armctl.linear_system`; central differences
    of :func:`armctl.nonlinear.accelerations` (truncation error ~h²·|f'''|,
    about 1e-9 relative here).
    """
    p = _check_params(p)
    P = p.to_dict()
    nq = len(p.model.dofs)
    if x is None:
        x = np.concatenate([nonlinear_equilibrium(p), np.zeros(nq)])
    x = np.asarray(x, dtype=float).reshape(2 * nq)
    A = np.zeros((2 * nq, 2 * nq))
    A[:nq, nq:] = np.eye(nq)
    A[nq:] = numerical_jacobian(lambda xx: accelerations(xx[:nq], xx[nq:], P, torque=torque),
                                x, h=h)
    B = np.zeros((2 * nq, 1))
    B[nq:, 0] = (accelerations(x[:nq], x[nq:], P, torque=torque + 1.0)
                 - accelerations(x[:nq], x[nq:], P, torque=torque))
    return A, B, x


def bryson_weights(allowed=None, integral: bool = False, model=None):
    """State and input weights by Bryson's rule, ``Q = diag(1/x_max²)``, ``R = 1/T_max²``.

    Parameters
    ----------
    allowed : dict, optional
        Allowed deviation per state name (and ``"theta_integral"`` [rad·s],
        the actuated coordinate's error integral, ``"T"`` [N·m]); missing names
        take :data:`DEFAULT_ALLOWED_DEVIATIONS` (a state it does not name: the
        value of the thesis's states of its unit).
    integral : bool, default False
        Append the integrator's weight (Q becomes (2·nq + 1)²).
    model : ArmModel, optional
        The arm model whose states are weighted (default the thesis's).

    Returns
    -------
    Q : numpy.ndarray, shape (2·nq, 2·nq) or (2·nq + 1, 2·nq + 1)
    R : numpy.ndarray, shape (1, 1)
    """
    model = arm_model("thesis") if model is None else model
    known = dict(_by_name(DEFAULT_ALLOWED_DEVIATIONS, _ALLOWED_BY_UNIT, model),
                 T=DEFAULT_ALLOWED_DEVIATIONS["T"])
    known[_integral_name(model)] = DEFAULT_ALLOWED_DEVIATIONS["theta_integral"]
    allowed = dict(known, **(allowed or {}))
    unknown = sorted(set(allowed) - set(known))
    if unknown:
        raise ValueError(f"allowed: unknown names {unknown}; expected {sorted(known)}")
    names = list(model.states) + ([_integral_name(model)] if integral else [])
    xmax = np.array([positive_float(f"allowed[{k!r}]", allowed[k], "state unit") for k in names])
    Q = np.diag(1.0 / xmax**2)
    R = np.array([[1.0 / positive_float("allowed['T']", allowed["T"], "N·m") ** 2]])
    return Q, R


def _check_weight(name, W, n):
    if np.iscomplexobj(W):
        raise ValueError(f"{name} must be a real {n}×{n} matrix, got complex entries")
    try:
        W = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric {n}×{n} matrix, got {W!r}") from None
    if W.ndim == 0 and n == 1:
        W = W.reshape(1, 1)
    if W.shape != (n, n):
        raise ValueError(f"{name} must be a square {n}×{n} matrix, got shape {W.shape}")
    if not np.all(np.isfinite(W)):
        raise ValueError(f"{name} must be finite")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"{name} must be symmetric")
    eig = np.linalg.eigvalsh(W)
    if name == "R" and not eig.min() > 0.0:
        raise ValueError(f"R must be positive definite, got eigenvalues {eig.tolist()}")
    if name != "R" and eig.min() < -1e-12 * max(1.0, eig.max()):
        raise ValueError(f"{name} must be positive semidefinite, got smallest eigenvalue "
                         f"{eig.min():.3g}")
    return W


def _check_stable(name, M, what):
    eig = np.linalg.eigvals(M)
    if not np.all(eig.real < 0.0):
        raise ValueError(f"{name}: the {what} is unstable (largest real part of the closed-loop "
                         f"poles {eig.real.max():.3g} 1/s)")
    return eig


def _tracking_time(name, value):
    return positive_float(name, value, "s")


# ---------------------------------------------------------------------------
# Designs
# ---------------------------------------------------------------------------
def lqr_controller(p: ArmParameters, Q=None, R=None, *, integral: bool = True,
                   allowed=None, tracking_time: float = 0.02,
                   torque_limit: float = TORQUE_LIMIT) -> Controller:
    """LQR (or LQI) state feedback on the Jacobian linearization at the equilibrium.

    Parameters
    ----------
    p : ArmParameters
        Nominal parameters (Table 5.2).
    Q : array_like, shape (2nq, 2nq) or (2nq + 1, 2nq + 1), optional
        State weight on ``[δx]`` (or ``[δx; ∫(θ − θ_ref) dt]`` with
        ``integral=True``); default Bryson's rule (:func:`bryson_weights`).
    R : array_like, shape (1, 1), optional
        Torque weight [1/(N·m)²]; default Bryson's rule.
    integral : bool, default True
        LQI: integrate the elbow-angle error, so a perturbed patient's θ has
        no static error.
    allowed : dict, optional
        Allowed deviations for Bryson's rule (only when Q or R is None).
    tracking_time : float, default 0.02
        Anti-windup tracking time Tt of the integrator [s].
    torque_limit : float, default 60
        Saturation [N·m] (section 5.5).

    Returns
    -------
    Controller
        ``.gain`` is ``control.lqr`` of the linearization (augmented with
        the integrator when ``integral``) with these weights.

    Raises
    ------
    ValueError
        For a weight of the wrong shape, a non-symmetric or indefinite Q, a
        non-positive R, or an unstable closed loop.

    Notes
    -----
    Full-state feedback ``u_fb = −K δx − k_i ξ`` with ``ξ̇ = θ − θ_ref``;
    ``K`` minimises ``∫ δxᵀ Q δx + R δu² dt`` on the linearization (the
    algebraic Riccati equation ``AᵀS + SA − SBR⁻¹BᵀS + Q = 0``).

    Examples
    --------
    >>> c = lqr_controller(ArmParameters.thesis(), integral=False)
    >>> c.gain.shape, c.kind
    ((1, 10), 'lqr')
    """
    p = _check_params(p)
    integral = check_bool("integral", integral)
    torque_limit = positive_float("torque_limit", torque_limit, "N·m")
    A, B, x_e = arm_linearization(p)
    model = p.model
    ns, ia = len(model.states), model.actuated_index
    n = ns + 1 if integral else ns
    Qd, Rd = bryson_weights(allowed, integral=integral, model=model)
    Q = Qd if Q is None else _check_weight("Q", Q, n)
    R = Rd if R is None else _check_weight("R", R, 1)
    if integral:
        Aa = np.zeros((ns + 1, ns + 1))
        Aa[:ns, :ns] = A
        Aa[ns, ia] = 1.0
        Ba = np.vstack([B, [[0.0]]])
    else:
        Aa, Ba = A, B
    try:
        K, S, E = ct.lqr(Aa, Ba, Q, R)
    except Exception as exc:  # noqa: BLE001 - slycot/scipy raise various types
        raise ValueError(f"Q, R: the LQR design failed ({exc})") from None
    K = np.asarray(K, dtype=float)
    _check_stable("Q, R", Aa - Ba @ K, "LQR design")
    if integral:
        ki = float(K[0, ns])
        Tt = _tracking_time("tracking_time", tracking_time)
        Ac, Bc = np.zeros((1, 1)), np.eye(ns)[[ia]]
        Cc, Dc = np.array([[ki]]), K[:, :ns]
        Baw = np.array([-1.0 / (ki * Tt)])
        states, name, kind = (_integral_name(model),), "LQI", "lqi"
    else:
        Ac, Bc = np.zeros((0, 0)), np.zeros((0, ns))
        Cc, Dc, Baw = np.zeros((1, 0)), K, np.zeros(0)
        states, name, kind = (), "LQR", "lqr"
    design = {"rule": "Bryson" if Q is Qd and R is Rd else "user weights",
              "Q_diagonal": np.diag(Q).tolist(), "R": float(R[0, 0]),
              "gain": K[0].tolist(), "closed_loop_poles": _poles(E),
              "tracking_time_s": tracking_time if integral else None}
    return Controller(name=name, kind=kind, params=p, measured=model.states, Ac=Ac, Bc=Bc,
                      Cc=Cc, Dc=Dc, Baw=Baw, states=states, A=A, B=B, equilibrium=x_e,
                      gain=K, torque_limit=torque_limit, design=design)


def _poles(E):
    E = np.sort_complex(np.asarray(E, dtype=complex))
    return [[float(z.real), float(z.imag)] for z in E]


def lqg_controller(p: ArmParameters, Q=None, R=None, *, noise=None,
                   disturbance: float = 1.0, sample_time: float = _NOISE_SAMPLE_TIME,
                   measured=("theta", "y1"), tracking_time: float = 0.02,
                   torque_limit: float = TORQUE_LIMIT) -> Controller:
    """LQG: the LQI gain on a steady-state Kalman estimate from θ and y1 only.

    Parameters
    ----------
    p : ArmParameters
        Nominal parameters.
    Q, R : array_like, optional
        LQI weights ((2nq + 1)² and 1×1), as in :func:`lqr_controller`.
    noise : dict, optional
        Sensor noise standard deviations by signal [m, rad]; default
        :data:`DEFAULT_SENSOR_NOISE`.
    disturbance : float, default 1.0
        Standard deviation of the torque-equivalent process noise [N·m]
        (the Monte Carlo's patients need up to ±0.9 N·m more or less than the
        nominal torque).
    sample_time : float, default 0.004
        Sample time the noise samples refer to [s]; the white-noise densities
        are ``σ²·Ts``.
    measured : tuple of str, default ("theta", "y1")
        Measured signals.
    tracking_time : float, default 0.02
        Anti-windup tracking time [s].
    torque_limit : float, default 60
        Saturation [N·m].

    Returns
    -------
    Controller
        ``design["kalman_gain"]`` holds L; the estimator state is the
        deviation ``x̂ ≈ x − x_ref``.

    Notes
    -----
    Kalman filter ``x̂̇ = A x̂ + B δu + L (e − C x̂)`` with ``δu = T − T_ff``
    the applied feedback torque, ``L`` from ``control.lqe(A, B, C, QN, RN)``
    with ``QN = disturbance²·Ts``, ``RN = diag(σ²·Ts)``: the steady state of
    the Riccati equation that ``control.create_estimator_iosystem`` integrates
    (:func:`armctl.closed_loop` uses that estimator, started at the steady-state
    covariance). The feedback is ``u_fb = −K x̂ − k_i ξ`` with ξ the integral of
    the measured θ error.
    """
    base = lqr_controller(p, Q, R, integral=True, tracking_time=tracking_time,
                          torque_limit=torque_limit)
    model = base.params.model
    states, act = model.states, model.actuated
    ns = len(states)
    measured = _check_measured(measured, model)
    if act not in measured:
        raise ValueError(f"measured must include {act!r} (the integrator needs it), got "
                         f"{measured!r}")
    sigma = _noise_std(noise, measured, model)
    Ts = positive_float("sample_time", sample_time, "s")
    w = positive_float("disturbance", disturbance, "N·m")
    A, B = base.A, base.B
    idx = [states.index(s) for s in measured]
    C = np.eye(ns)[idx]
    L, P, E = _kalman_gain(A, B, C, w, Ts, sigma, measured)
    _check_stable("noise, disturbance", A - L @ C, "Kalman estimator")
    K = base.gain
    Kx, ki = K[:, :ns], float(K[0, ns])
    m = len(idx)
    Ac = np.zeros((ns + 1, ns + 1))
    Ac[:ns, :ns] = A - B @ Kx - L @ C
    Ac[:ns, ns] = -B[:, 0] * ki
    Bc = np.zeros((ns + 1, m))
    Bc[:ns] = L
    Bc[ns, measured.index(act)] = 1.0
    Cc = np.hstack([Kx, [[ki]]])
    Dc = np.zeros((1, m))
    Tt = _tracking_time("tracking_time", tracking_time)
    Baw = np.concatenate([B[:, 0], [-1.0 / (ki * Tt)]])
    states = tuple(f"xhat_{s}" for s in states) + (_integral_name(model),)
    design = dict(base.design, measured=list(measured), sensor_noise_std=sigma.tolist(),
                  disturbance_std_Nm=w, noise_sample_time_s=Ts, kalman_gain=L.tolist(),
                  estimator_poles=_poles(E), kalman_covariance=np.asarray(P).tolist())
    ctrl = Controller(name="LQG", kind="lqg", params=p, measured=measured, Ac=Ac, Bc=Bc,
                      Cc=Cc, Dc=Dc, Baw=Baw, states=states, A=A, B=B,
                      equilibrium=base.equilibrium, gain=K, torque_limit=base.torque_limit,
                      design=design)
    _check_stable("Q, R, noise", ctrl.closed_loop_matrix(), "LQG closed loop")
    return ctrl


def _kalman_gain(A, B, C, w, Ts, sigma, measured):
    """Steady-state Kalman gain ``L``, covariance and estimator poles (``control.lqe``).

    Process noise ``QN = w²·Ts`` through B, sensor noise ``RN = diag(σ²·Ts)``;
    ValueError naming ``noise`` (and ``disturbance``) when the design fails.
    """
    QN = np.array([[w * w * Ts]])
    if np.any(sigma <= 0.0):
        raise ValueError(f"noise: the Kalman filter needs a positive standard deviation for "
                         f"every measured signal {measured}, got {sigma.tolist()}")
    RN = np.diag(sigma**2 * Ts)
    # The process noise enters through B: B·QN·Bᵀ, formed and symmetrised here (the
    # product python-control forms from G = B is not symmetric to the last bit for
    # every B, and it refuses it: "QN must be a symmetric matrix").
    QB = B @ QN @ B.T
    QB = 0.5 * (QB + QB.T)
    try:
        L, P, E = ct.lqe(A, np.eye(A.shape[0]), C, QB, RN)
    except Exception as exc:  # noqa: BLE001 - slycot/scipy raise various types
        given = dict(zip(measured, sigma.tolist(), strict=True))
        raise ValueError(f"noise, disturbance: the Kalman filter design failed for the "
                         f"standard deviations {given} and disturbance {w:g} N·m "
                         f"({exc})") from None
    return np.asarray(L, dtype=float), P, E


def _check_measured(measured, model):
    if isinstance(measured, str):
        measured = (measured,)
    measured = tuple(measured)
    bad = [s for s in measured if s not in model.states]
    if bad or not measured or len(set(measured)) != len(measured):
        raise ValueError(f"measured must be distinct names of {model.states}, "
                         f"got {measured!r}")
    return measured


def check_noise_std(std, model=None) -> dict:
    """Sensor noise standard deviations by signal, checked: ``{name: float}``.

    The one check of a noise dict (:class:`armctl.SensorNoise` and
    :func:`lqg_controller`): keys must be state names of ``model`` (default
    the thesis's, :data:`armctl.linear.STATES`; case matters), values finite
    and ≥ 0 [m, rad, m/s, rad/s].

    >>> check_noise_std({"Theta": 1e-3})
    Traceback (most recent call last):
    ...
    ValueError: noise: unknown signal 'Theta'; expected one of ('z1', 'z2', 'z3', 'y1', \
'theta', 'z1_dot', 'z2_dot', 'z3_dot', 'y1_dot', 'theta_dot')
    """
    if not isinstance(std, dict):
        raise ValueError(f"noise must be a dict of standard deviations by signal, got "
                         f"{std!r}")
    states = (arm_model("thesis") if model is None else model).states
    for k in std:
        if k not in states:
            raise ValueError(f"noise: unknown signal {k!r}; expected one of {states}")
    return {k: nonnegative_float(f"noise[{k!r}]", v) for k, v in std.items()}


def _noise_std(noise, names, model):
    std = dict(_by_name(DEFAULT_SENSOR_NOISE, _NOISE_BY_UNIT, model),
               **check_noise_std({} if noise is None else noise, model))
    return np.array([std.get(s, 0.0) for s in names])


def pid_controller(p: ArmParameters, kp=None, ki=None, kd=None, *, crossover_hz: float = 10.0,
                   filter_ratio: float = 10.0, tracking_time=None,
                   torque_limit: float = TORQUE_LIMIT) -> Controller:
    """PID on the measured elbow angle only, with a derivative filter and anti-windup.

    Parameters
    ----------
    p : ArmParameters
        Nominal parameters.
    kp, ki, kd : float, optional
        Gains [N·m/rad, N·m/(rad·s), N·m·s/rad]; default from the tuning rule.
    crossover_hz : float, default 10
        Gain-crossover frequency fc of the tuning rule [Hz].
    filter_ratio : float, default 10
        Derivative filter ``kd s / (τ s + 1)`` with ``τ = Td / filter_ratio``.
    tracking_time : float, optional
        Anti-windup (back-calculation) tracking time Tt [s]; default
        ``√(Ti·Td)`` (Åström and Hägglund).
    torque_limit : float, default 60
        Saturation [N·m].

    Returns
    -------
    Controller
        ``design`` holds the gains, the rule and the gain and phase margins.

    Notes
    -----
    Tuning rule (interacting-free PID with fixed zeros, gain set at
    crossover): with ``ωc = 2π fc``, ``Ti = 4/ωc`` and ``Td = 1/(4ωc)``, the
    proportional gain makes ``|C(jωc) G(jωc)| = 1``, where ``G`` is the
    T → θ transfer function of the design linearization (the elbow-torque
    transmissibility of :func:`armctl.transmissibility`, here about the
    nonlinear equilibrium). The zeros at ~ωc/4 and ~4ωc give ~60° of phase
    lead around crossover on this well-damped, spring-dominated loop.
    """
    p = _check_params(p)
    torque_limit = positive_float("torque_limit", torque_limit, "N·m")
    A, B, x_e = arm_linearization(p)
    N = positive_float("filter_ratio", filter_ratio, "-")
    G = ct.ss(A, B, np.eye(A.shape[0])[[p.model.actuated_index]], [[0.0]])
    rule = None
    if kp is None or ki is None or kd is None:
        wc = 2 * math.pi * positive_float("crossover_hz", crossover_hz, "Hz")
        Ti, Td = 4.0 / wc, 0.25 / wc
        tau = Td / N
        s = 1j * wc
        shape = 1 + 1 / (Ti * s) + Td * s / (tau * s + 1)
        Gw = complex(G(s)[0, 0]) if np.ndim(G(s)) else complex(G(s))
        k = 1.0 / abs(shape * Gw)
        kp_d, ki_d, kd_d = k, k / Ti, k * Td
        rule = (f"Ti = 4/wc, Td = 1/(4 wc), |C G|(j wc) = 1 at fc = {crossover_hz:g} Hz, "
                f"tau = Td/{N:g}")
        kp = kp_d if kp is None else kp
        ki = ki_d if ki is None else ki
        kd = kd_d if kd is None else kd
    kp = positive_float("kp", kp, "N·m/rad")
    ki = positive_float("ki", ki, "N·m/(rad·s)")
    kd = positive_float("kd", kd, "N·m·s/rad")
    Ti, Td = kp / ki, kd / kp
    tau = Td / N
    Tt = math.sqrt(Ti * Td) if tracking_time is None else _tracking_time("tracking_time",
                                                                          tracking_time)
    Ac = np.array([[0.0, 0.0], [0.0, -1.0 / tau]])
    Bc = np.array([[1.0], [1.0 / tau]])
    Cc = np.array([[ki, -kd / tau]])
    Dc = np.array([[kp + kd / tau]])
    Baw = np.array([-1.0 / (ki * Tt), 0.0])
    ctrl = Controller(name="PID", kind="pid", params=p, measured=(p.model.actuated,), Ac=Ac,
                      Bc=Bc, Cc=Cc, Dc=Dc, Baw=Baw,
                      states=(_integral_name(p.model), "derivative_filter"),
                      A=A, B=B, equilibrium=x_e, torque_limit=torque_limit,
                      design={"rule": rule or "user gains", "kp": kp, "ki": ki, "kd": kd,
                              "Ti_s": Ti, "Td_s": Td, "filter_tau_s": tau,
                              "tracking_time_s": Tt})
    _check_stable("kp, ki, kd", ctrl.closed_loop_matrix(), "PID closed loop")
    ctrl.design.update(ctrl.margins())
    return ctrl


def sliding_mode_controller(p: ArmParameters, *, lam: float = 100.0, eta: float = 4000.0,
                            boundary_layer: float = 0.1,
                            torque_limit: float = TORQUE_LIMIT) -> SlidingModeController:
    """Sliding-mode computed-torque law on row 5 of eq. (3.43), with a boundary layer.

    Parameters
    ----------
    p : ArmParameters
        Nominal parameters (the model inverted by the law).
    lam : float, default 100
        Slope λ of the sliding surface ``s = ė + λ e`` [1/s].
    eta : float, default 4000
        Reaching gain η [rad/s²]: ``J·η`` ≈ 60 N·m of switching authority
        (the torque limit).
    boundary_layer : float, default 0.1
        Width φ of the ``tanh(s/φ)`` boundary layer [rad/s]; inside it the
        law is linear with slope ``η/φ`` (4e4 1/s). A patient's model
        mismatch δT leaves the static error ``δT/(J·λ·η/φ)`` inside the
        layer (the law cancels the arm's own springs, so only the layer's
        slope holds θ): with 0.9 N·m, about 1.5e-5 rad.
    torque_limit : float, default 60
        Saturation [N·m].

    Returns
    -------
    SlidingModeController
        Measures the full state (the computed torque needs q, q̇).

    Notes
    -----
    See :class:`SlidingModeController`. On the sliding surface ``e`` decays
    as ``e^{−λt}``; outside, ``ṡ = −η tanh(s/φ)`` + model mismatch, so the
    boundary layer is reached when ``η`` exceeds the mismatch in θ̈ (a torque
    error of 0.9 N·m is 60 rad/s² over J).
    """
    p = _check_params(p)
    torque_limit = positive_float("torque_limit", torque_limit, "N·m")
    lam = positive_float("lam", lam, "1/s")
    eta = positive_float("eta", eta, "rad/s²")
    phi = positive_float("boundary_layer", boundary_layer, "rad/s")
    A, B, x_e = arm_linearization(p)
    ns = A.shape[0]
    ctrl = SlidingModeController(
        name="SMC", kind="smc", params=p, measured=p.model.states, Ac=np.zeros((0, 0)),
        Bc=np.zeros((0, ns)), Cc=np.zeros((1, 0)), Dc=np.zeros((1, ns)), Baw=np.zeros(0),
        states=(), A=A, B=B, equilibrium=x_e, torque_limit=torque_limit,
        design={"rule": "computed torque on row 5 with a tanh boundary layer",
                "lambda_1_s": lam, "eta_rad_s2": eta, "boundary_layer_rad_s": phi},
        lam=lam, eta=eta, phi=phi)
    _check_stable("lam, eta, boundary_layer", ctrl.closed_loop_matrix(), "SMC closed loop")
    return ctrl


def make_controller(p: ArmParameters, name: str, **kwargs) -> Controller:
    """Controller by name: one of :data:`CONTROLLERS` ("lqi" = ``lqr_controller``'s default).

    Raises
    ------
    ValueError
        For an unknown name.
    """
    name = check_choice("controller", name.lower() if isinstance(name, str) else name,
                        CONTROLLERS)
    if name == "lqr":
        return lqr_controller(p, integral=False, **kwargs)
    if name == "lqi":
        return lqr_controller(p, integral=True, **kwargs)
    return {"lqg": lqg_controller, "pid": pid_controller,
            "smc": sliding_mode_controller}[name](p, **kwargs)
