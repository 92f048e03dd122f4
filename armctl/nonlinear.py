"""The nonlinear arm of eq. (3.43) as a python-control ``NonlinearIOSystem``.

Every function here broadcasts: positions ``q`` and rates ``qd`` carry the
five degrees of freedom on axis 0 (shape ``(5, ...)``) and the parameter
mapping ``params`` may hold arrays that broadcast against ``q[0]``, so one call
evaluates a whole batch of patients.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import control as ct
import numpy as np
import scipy.optimize

from ._validate import check_params, check_z0, finite_float, positive_float
from .model import DOFS, INPUTS, STATES, check_mass_matrix, equilibrium
from .params import ArmParameters

__all__ = [
    "generalized_forces",
    "mass_matrix_nl",
    "accelerations",
    "row5_torque",
    "nonlinear_system",
    "nonlinear_equilibrium",
    "numerical_jacobian",
    "check_explicit_stiffness",
    "EXPLICIT_METHODS",
    "MAX_EXPLICIT_STEPS",
    "MAX_EXPLICIT_RATE",
    "EquilibriumError",
]

#: The explicit ``solve_ivp`` methods: their step is bounded by stability,
#: about 3/|λ|max for the fastest pole λ of the arm.
EXPLICIT_METHODS: tuple[str, ...] = ("RK45", "RK23", "DOP853")
#: Most explicit steps a nonlinear simulation may need before armctl refuses
#: it (minutes of solver time in Python; an implicit method is then faster by
#: orders of magnitude).
MAX_EXPLICIT_STEPS: float = 1e6
#: Fastest pole [1/s] an explicit method is accepted for, whatever the
#: horizon: 15 times the fastest pole of Table 5.2's arm (6597 1/s). Beyond it
#: an explicit solve needs over 3e4 steps per simulated second (about half a
#: minute each through python-control); such patients take an implicit method.
MAX_EXPLICIT_RATE: float = 1e5


def check_explicit_stiffness(poles, t_final: float, solve_ivp_method) -> None:
    """Refuse at once a nonlinear simulation that would run for minutes.

    Parameters
    ----------
    poles : array_like of complex
        Poles of the arm's linearization [1/s].
    t_final : float
        Simulated horizon [s].
    solve_ivp_method : str or OdeSolver subclass
        The method that will be used.

    Raises
    ------
    ValueError
        For an explicit method (:data:`EXPLICIT_METHODS`), when the fastest
        pole exceeds :data:`MAX_EXPLICIT_RATE` or ``|λ|max·t_final/3``
        exceeds :data:`MAX_EXPLICIT_STEPS`; for any method, when the fastest
        *oscillation* ``max |Im λ|`` exceeds them (every method must resolve
        it, implicit ones included). The message gives the pole and, where
        it helps, suggests an implicit method.

    Examples
    --------
    >>> check_explicit_stiffness([-6597.0], 1.0, "RK45")      # Table 5.2's arm: fine
    >>> check_explicit_stiffness([-2e6], 1.0, "Radau")        # stiff but damped: fine
    >>> check_explicit_stiffness([-1.0 + 1.5e6j], 0.2, "LSODA")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: the nonlinear arm oscillates too fast to simulate: ...
    """
    poles = np.asarray(poles, dtype=complex)
    fastest = float(np.max(np.abs(poles)))
    osc = float(np.max(np.abs(poles.imag)))
    t_final = float(t_final)
    if osc > MAX_EXPLICIT_RATE or osc * t_final / 3.0 > MAX_EXPLICIT_STEPS:
        raise ValueError(
            f"the nonlinear arm oscillates too fast to simulate: a mode at "
            f"{osc / (2 * math.pi):.3g} Hz (pole {fastest:.3g} 1/s; Table 5.2's arm's fastest "
            f"is 6597 1/s, real) needs about {osc * t_final / 3.0:.2g} solver steps over "
            f"{t_final:g} s with any method; check the parameters")
    if solve_ivp_method not in EXPLICIT_METHODS:
        return
    steps = fastest * t_final / 3.0
    if not (steps <= MAX_EXPLICIT_STEPS and fastest <= MAX_EXPLICIT_RATE):
        raise ValueError(
            f"the nonlinear arm is too stiff for solve_ivp_method={solve_ivp_method!r}: "
            f"fastest pole {fastest:.3g} 1/s needs about {steps:.2g} explicit steps over "
            f"{t_final:g} s; use solve_ivp_method='Radau', 'BDF' or 'LSODA' (or check the "
            "parameters)")


class EquilibriumError(RuntimeError):
    """The static equations could not be solved."""


def _prm(params):
    """The parameter mapping of ``params`` (a mapping or ArmParameters)."""
    if isinstance(params, ArmParameters):
        return params.to_dict()
    if not isinstance(params, Mapping):
        raise TypeError(f"params must be a mapping or ArmParameters, "
                        f"got {type(params).__name__}")
    return params


def numerical_jacobian(fun, x, h: float = 1e-7) -> np.ndarray:
    """Central-difference Jacobian ``∂fun/∂x`` of a smooth, broadcasting function.

    The one finite-difference Jacobian of armctl (the nonlinear equilibrium
    and the batched linearization both use it).

    Parameters
    ----------
    fun : callable
        ``fun(x)`` for ``x`` of shape ``(m, ...)`` returns shape ``(k, ...)``
        (trailing axes are a batch, e.g. patients).
    x : array_like, shape (m, ...)
        Point of the derivative.
    h : float, default 1e-7
        Step of every coordinate [units of x]. For the arm's states
        (~0.1 m or rad) 1e-7 balances the O(h²) truncation error against
        the O(ε/h) rounding error: about 1e-9 relative.

    Returns
    -------
    numpy.ndarray, shape (k, m, ...)
        ``J[i, j] = (fun(x + h e_j)[i] − fun(x − h e_j)[i]) / 2h``.

    Examples
    --------
    >>> J = numerical_jacobian(lambda x: np.stack([x[0] * x[1], np.sin(x[0])]), [1.0, 2.0])
    >>> np.round(J, 6).tolist()
    [[2.0, 1.0], [0.540302, 0.0]]
    """
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.shape[0]):
        dx = np.zeros_like(x)
        dx[j] = h
        cols.append((np.asarray(fun(x + dx)) - np.asarray(fun(x - dx))) / (2.0 * h))
    return np.stack(cols, axis=1)


def generalized_forces(q, qd, params, z0=0.0, dz0=0.0):
    """Right-hand side of eq. (3.43) without the inertial terms and without T.

    ``M(q) q̈ = Q(q, q̇, z0, ż0) + T e5``.

    Parameters
    ----------
    q : array_like, shape (5, ...)
        Positions ``[z1, z2, z3, y1, theta]`` [m, rad] (θ from θ̃).
    qd : array_like, shape (5, ...)
        Rates [m/s, rad/s].
    params : mapping or ArmParameters
        Parameter values by field name (arrays broadcast against ``q[0]``).
    z0, dz0 : float or array_like
        Base excitation [m] and its rate [m/s].

    Returns
    -------
    numpy.ndarray, shape (5, ...)
        Generalized forces [N, N, N, N, N·m]: spring, damper, gravity and
        centripetal terms.

    Notes
    -----
    Eq. (3.43), rows (1)–(5), every term except those multiplying an
    acceleration moved to the right-hand side. The centripetal terms
    ``m3 Lg θ̇² cos(θ+θ̃)`` (row 3) and ``m3 Lg θ̇² sin(θ+θ̃)`` (row 4) follow
    from the kinetic energy (3.8); row 5 has none (they cancel).
    """
    return _forces(q, qd, _prm(params), z0, dz0)[0]


def _forces(q, qd, P, z0, dz0):
    """:func:`generalized_forces` and the sin, cos of θ+θ̃ they used."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    z1, z2, z3, y1, th = q
    v1, v2, v3, w1, om = qd
    m3, Lg = P["m3"], P["Lg"]
    s, c, z4, y2, z4d, y2d = _elbow_kinematics(z3, y1, th, v3, w1, om, P)
    f12 = P["c2"] * (v2 - v1) + P["k2"] * (z2 - z1)     # hand-forearm link force
    f23 = P["c3"] * (v3 - v2) + P["k3"] * (z3 - z2)     # forearm-elbow link force
    mLom2 = m3 * Lg * om * om
    rows = (f12 - P["c1"] * (v1 - dz0) - P["k1"] * (z1 - z0),
            f23 - f12,
            mLom2 * c - f23 - P["c4"] * z4d - P["k4"] * z4,
            mLom2 * s - P["c5"] * y2d - P["k5"] * y2 - m3 * P["g"],
            _row5_force(th, om, s, c, z4, y2, z4d, y2d, P))
    Q = np.empty((5,) + np.broadcast_shapes(q.shape[1:], qd.shape[1:],
                                            *(np.shape(r) for r in rows)))
    for k, r in enumerate(rows):
        Q[k] = r
    return Q, s, c


def _elbow_kinematics(z3, y1, th, v3, w1, om, P, sc=None):
    """sin, cos of θ+θ̃; shoulder-spring ends z4, y2 (eqs. 3.14, 3.17) and rates (3.26, 3.29).

    ``sc``: the sin and cos of θ+θ̃ if the caller already has them.
    """
    if sc is None:
        phi = th + P["theta_nom"]
        sc = np.sin(phi), np.cos(phi)
    s, c = sc
    L = P["L"]
    return s, c, z3 + L * c, y1 + L * s, v3 - L * om * s, w1 + L * om * c


def _row5_force(th, om, s, c, z4, y2, z4d, y2d, P):
    """Row 5 of the generalized forces (torques about the elbow) [N·m]."""
    L = P["L"]
    return -(P["ct"] * om - L * s * (P["c4"] * z4d + P["k4"] * z4)
             + L * c * (P["c5"] * y2d + P["k5"] * y2)
             + P["kt"] * (th + P["theta_nom"]) + P["m3"] * P["g"] * P["Lg"] * c)


def mass_matrix_nl(q, params):
    """Configuration-dependent mass matrix M(q) of eq. (3.43).

    Parameters
    ----------
    q : array_like, shape (5, ...)
        Positions [m, rad].
    params : mapping or ArmParameters
        Parameter values.

    Returns
    -------
    numpy.ndarray, shape (5, 5, ...)
        ``M[2, 4] = −m3 Lg sin(θ+θ̃)``, ``M[3, 4] = m3 Lg cos(θ+θ̃)``, diagonal
        ``m1, m2, m3, m3, J + m3 Lg²``.
    """
    P = _prm(params)
    th = np.asarray(q, dtype=float)[4]
    phi = th + P["theta_nom"]
    shape = np.broadcast(th, P["m1"], P["m3"], P["J"], P["Lg"]).shape
    M = np.zeros((5, 5) + shape)
    a = P["m3"] * P["Lg"]
    M[0, 0] = P["m1"]
    M[1, 1] = P["m2"]
    M[2, 2] = P["m3"]
    M[3, 3] = P["m3"]
    M[4, 4] = P["J"] + P["m3"] * P["Lg"] ** 2
    M[2, 4] = M[4, 2] = -a * np.sin(phi)
    M[3, 4] = M[4, 3] = a * np.cos(phi)
    return M


def accelerations(q, qd, params, z0=0.0, dz0=0.0, torque=0.0):
    """Accelerations q̈ of the nonlinear arm, eq. (3.43) solved for q̈.

    Parameters
    ----------
    q, qd : array_like, shape (5, ...)
        Positions [m, rad] and rates [m/s, rad/s].
    params : mapping or ArmParameters
        Parameter values (arrays broadcast against ``q[0]``).
    z0, dz0 : float or array_like
        Base excitation [m] and rate [m/s].
    torque : float or array_like
        Elbow torque T [N·m] (right-hand side of row 5, chapter 4).

    Returns
    -------
    numpy.ndarray, shape (5, ...)
        [m/s², rad/s²].

    Notes
    -----
    The mass matrix has a closed-form inverse: with ``a = m3 Lg`` the Schur
    complement of the (z3, y1) block is ``J + m3 Lg² − a²/m3 = J``, so
    ``θ̈ = (Q5 + T + Lg sin(θ+θ̃) Q3 − Lg cos(θ+θ̃) Q4) / J``, then
    ``z̈3 = Q3/m3 + Lg sin(θ+θ̃) θ̈`` and ``ÿ1 = Q4/m3 − Lg cos(θ+θ̃) θ̈``.
    """
    P = _prm(params)
    Q, s, c = _forces(q, qd, P, z0, dz0)
    Lgs, Lgc = P["Lg"] * s, P["Lg"] * c
    thdd = (Q[4] + torque + Lgs * Q[2] - Lgc * Q[3]) / P["J"]
    shape = np.broadcast_shapes(Q.shape[1:], np.shape(thdd))
    acc = np.empty((5,) + shape)
    acc[0] = Q[0] / P["m1"]
    acc[1] = Q[1] / P["m2"]
    acc[2] = Q[2] / P["m3"] + Lgs * thdd
    acc[3] = Q[3] / P["m3"] - Lgc * thdd
    acc[4] = thdd
    return acc


def row5_torque(q, qd, qdd, params, z0=0.0, dz0=0.0):
    """Elbow torque that makes row 5 of eq. (3.43) hold (inverse dynamics).

    Parameters
    ----------
    q, qd, qdd : array_like, shape (5, ...)
        Positions [m, rad], rates [m/s, rad/s], accelerations [m/s², rad/s²].
    params : mapping or ArmParameters
        Parameter values.
    z0, dz0 : float or array_like
        Base excitation [m] and rate [m/s].

    Returns
    -------
    numpy.ndarray, shape (...)
        T [N·m] = ``(M(q) q̈)[4] − Q[4]``.
    """
    P = _prm(params)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    qdd = np.asarray(qdd, dtype=float)
    return _row5_torque(q, qd, qdd, P)


def _row5_torque(q, qd, qdd, P, sc=None):
    """:func:`row5_torque` on arrays; ``sc``: sin and cos of θ+θ̃ if already known."""
    s, c, z4, y2, z4d, y2d = _elbow_kinematics(q[2], q[3], q[4], qd[2], qd[3], qd[4], P, sc)
    a = P["m3"] * P["Lg"]
    inertial = a * (c * qdd[3] - s * qdd[2]) + (P["J"] + a * P["Lg"]) * qdd[4]
    return inertial - _row5_force(q[4], qd[4], s, c, z4, y2, z4d, y2d, P)


def _updfcn(t, x, u, params):
    """State derivative for one arm: :func:`accelerations` unrolled in scalar math.

    The solvers call this thousands of times per simulation; plain floats are
    about ten times faster than the broadcasting version for a single arm
    (``tests/test_nonlinear.py`` checks that both agree).
    """
    P = params
    z1, z2, z3, y1, th, v1, v2, v3, w1, om = (float(v) for v in x)
    T, z0, dz0 = float(u[0]), float(u[1]), float(u[2])
    m3, L, Lg = P["m3"], P["L"], P["Lg"]
    c2, c3, c4, c5, k2, k3, k4, k5 = (P["c2"], P["c3"], P["c4"], P["c5"], P["k2"], P["k3"],
                                      P["k4"], P["k5"])
    phi = th + P["theta_nom"]
    s, c = math.sin(phi), math.cos(phi)
    z4, y2 = z3 + L * c, y1 + L * s
    z4d, y2d = v3 - L * om * s, w1 + L * om * c
    f12 = c2 * (v2 - v1) + k2 * (z2 - z1)
    f23 = c3 * (v3 - v2) + k3 * (z3 - z2)
    Q1 = f12 - P["c1"] * (v1 - dz0) - P["k1"] * (z1 - z0)
    Q2 = f23 - f12
    Q3 = -f23 - c4 * z4d - k4 * z4 + m3 * Lg * c * om * om
    Q4 = -(c5 * y2d + k5 * y2 + m3 * P["g"]) + m3 * Lg * s * om * om
    Q5 = -(P["ct"] * om - c4 * L * s * z4d + c5 * L * c * y2d + P["kt"] * phi
           - k4 * L * s * z4 + k5 * L * c * y2 + m3 * P["g"] * Lg * c)
    thdd = (Q5 + T + Lg * s * Q3 - Lg * c * Q4) / P["J"]
    return np.array([v1, v2, v3, w1, om, Q1 / P["m1"], Q2 / P["m2"],
                     Q3 / m3 + Lg * s * thdd, Q4 / m3 - Lg * c * thdd, thdd])


def _outfcn(t, x, u, params):
    return x[:5]


def nonlinear_system(p: ArmParameters, name: str = "arm_nonlinear") -> ct.NonlinearIOSystem:
    """The nonlinear arm of eq. (3.43) as a ``control.NonlinearIOSystem``.

    Parameters
    ----------
    p : ArmParameters
        Parameters stored as the system's default ``params``.
    name : str, default "arm_nonlinear"
        System name.

    Raises
    ------
    TypeError
        If ``p`` is not ArmParameters.
    ValueError
        If the mass matrix cannot be inverted accurately
        (:func:`armctl.model.check_mass_matrix`, e.g. a negligible J).

    Returns
    -------
    control.NonlinearIOSystem
        States ``z1, ..., theta, z1_dot, ..., theta_dot`` in **absolute**
        coordinates [m, rad, m/s, rad/s]; inputs ``T`` [N·m], ``z0`` [m],
        ``dz0`` [m/s]; outputs ``z1, z2, z3, y1, theta``.

    Notes
    -----
    Eq. (3.43) with T on the right of row 5 (eq. 4.1); the configuration-
    dependent mass matrix is inverted in closed form at every evaluation
    (:func:`accelerations`). Simulate another patient without rebuilding:
    ``control.input_output_response(sys, T, U, X0, params=q.to_dict())``.

    Examples
    --------
    >>> p = ArmParameters.thesis()
    >>> sys = nonlinear_system(p)
    >>> x0 = np.concatenate([nonlinear_equilibrium(p), np.zeros(5)])
    >>> bool(np.allclose(sys.dynamics(0.0, x0, np.zeros(3)), 0.0, atol=1e-9))
    True
    """
    check_params(p, "p")
    check_mass_matrix(p)
    return ct.nlsys(_updfcn, _outfcn, name=name, states=list(STATES), inputs=list(INPUTS),
                    outputs=list(DOFS), params=p.to_dict())


def nonlinear_equilibrium(p: ArmParameters, z0=0.0, torque=0.0, xtol=1e-13) -> np.ndarray:
    """Static equilibrium of the nonlinear arm, eq. (3.43) with q̇ = q̈ = 0.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    z0 : float, default 0
        Constant base excitation [m].
    torque : float, default 0
        Constant elbow torque [N·m].
    xtol : float, default 1e-13
        Relative tolerance of the root finder.

    Returns
    -------
    numpy.ndarray, shape (5,)
        ``[z1, z2, z3, y1, theta]`` [m, rad].

    Raises
    ------
    TypeError
        If ``p`` is not ArmParameters.
    ValueError
        If ``z0``, ``torque`` or ``xtol`` is not a (positive) finite number,
        or the linear starting point does not exist (singular K).
    EquilibriumError
        If the root finder does not converge or the residual is not small
        (the message gives z0, the torque and the largest residual).

    Notes
    -----
    Powell's hybrid method (``scipy.optimize.root(method="hybr")``) on the
    static forces of eq. (3.43) with q̇ = q̈ = 0, started from the linear
    equilibrium of eq. (3.51)/(3.52). The Jacobian is not analytic: it is
    the central-difference :func:`numerical_jacobian` of the static forces
    (five columns, cheap, accurate to about 1e-9 relative).

    The solution is accepted (whatever the root finder's own verdict, which
    can be "not making good progress" at rounding level for very stiff arms)
    when the largest residual force is at most
    ``max(1e-6, 1e-12·(max(k1..k5) + kt))`` [N, N·m]: 1e-6 N is far below
    any force of the problem (gravity on m3 is ~18 N), the relative term
    keeps the test meaningful for much stiffer patients.
    """
    check_params(p, "p")
    z0 = check_z0(z0)
    torque = finite_float("torque", torque, "N·m")
    xtol = positive_float("xtol", xtol)
    P = p.to_dict()
    zeros = np.zeros(5)

    def residual(q):
        Q = generalized_forces(q, zeros, P, z0=z0)
        Q[4] += torque
        return Q

    def jac(q):
        return numerical_jacobian(residual, q)

    q0 = equilibrium(p, z0=z0, torque=torque)
    with np.errstate(all="ignore"):
        sol = scipy.optimize.root(residual, q0, jac=jac, method="hybr",
                                  options={"xtol": xtol})
        res = np.max(np.abs(residual(sol.x)))
    scale = max(p.k1, p.k2, p.k3, p.k4, p.k5) * 1e-12 + p.kt * 1e-12
    # Accept on the residual: hybr may report "not making good progress" once it has
    # reached rounding level (stiff patients), which is a converged solution.
    if not np.all(np.isfinite(sol.x)) or not res <= max(1e-6, scale):
        raise EquilibriumError(
            f"nonlinear equilibrium did not converge for z0={z0!r} m, torque={torque!r} N·m: "
            f"{sol.message} (max residual {res:.3g})")
    return sol.x
