"""The nonlinear arm (eq. 3.43 for the thesis's) as a python-control ``NonlinearIOSystem``.

The equations are the model's generated ones (:mod:`armctl.derive`). Every
function here broadcasts: positions ``q`` and rates ``qd`` carry the degrees
of freedom of the model on axis 0 (shape ``(n, ...)``) and the parameter
mapping ``params`` may hold arrays that broadcast against ``q[0]``, so one call
evaluates a whole batch of patients. The model is the parameter object's
(``p.model``), or, for a mapping, the registered model with exactly its keys.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import control as ct
import numpy as np
import scipy.optimize

from ._validate import check_params, check_z0, finite_float, positive_float
from .arms import ARM_MODELS, arm_model
from .model import check_mass_matrix, equilibrium
from .params import ArmParameters, ModelParameters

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


def _model_and_P(params):
    """The arm model of ``params`` and its packed parameter vector (``model.pack``)."""
    if isinstance(params, ModelParameters):
        return params.model, params.model.pack(params)
    if not isinstance(params, Mapping):
        raise TypeError(f"params must be a mapping or ArmParameters, "
                        f"got {type(params).__name__}")
    keys = set(params)
    models = [arm_model(name) for name in ARM_MODELS]
    fits = [m for m in models if keys >= set(m.parameter_names)]
    if not fits:
        raise ValueError(f"params: no arm model's parameters are all in {sorted(keys)} "
                         f"(models: {ARM_MODELS})")
    model = max(fits, key=lambda m: len(m.parameter_names))
    return model, model.pack(params)


def _states(q, qd):
    """The rows of x = [q, q̇] as one sequence, and their broadcast batch shape."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    return tuple(q) + tuple(qd), np.broadcast_shapes(q.shape[1:], qd.shape[1:])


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
    """Right-hand side of the equations of motion without the inertial terms and without T.

    ``M(q) q̈ = Q(q, q̇, z0, ż0) + T e_a`` (e_a: the actuated coordinate).

    Parameters
    ----------
    q : array_like, shape (n, ...)
        Positions (thesis: ``[z1, z2, z3, y1, theta]`` [m, rad], θ from θ̃).
    qd : array_like, shape (n, ...)
        Rates [m/s, rad/s].
    params : mapping or ArmParameters
        Parameter values by field name (arrays broadcast against ``q[0]``).
    z0, dz0 : float or array_like
        Base excitation [m] and its rate [m/s].

    Returns
    -------
    numpy.ndarray, shape (n, ...)
        Generalized forces [N, N·m]: spring, damper, gravity and
        centripetal terms.

    Notes
    -----
    Eq. (3.43), rows (1)–(5) for the thesis's arm, every term except those
    multiplying an acceleration moved to the right-hand side: the centripetal
    terms ``m3 Lg θ̇² cos(θ+θ̃)`` (row 3) and ``m3 Lg θ̇² sin(θ+θ̃)`` (row 4)
    follow from the kinetic energy (3.8); row 5 has none (they cancel).
    """
    model, P = _model_and_P(params)
    x, shape = _states(q, qd)
    out = np.empty((len(model.dofs),) + np.broadcast_shapes(shape, P.shape[1:], np.shape(z0),
                                                           np.shape(dz0)))
    model.equations.forces(x, z0, dz0, P, out)
    return out


def mass_matrix_nl(q, params):
    """Configuration-dependent mass matrix M(q) of the equations of motion.

    Parameters
    ----------
    q : array_like, shape (n, ...)
        Positions [m, rad].
    params : mapping or ArmParameters
        Parameter values.

    Returns
    -------
    numpy.ndarray, shape (n, n, ...)
        Thesis: ``M[2, 4] = −m3 Lg sin(θ+θ̃)``, ``M[3, 4] = m3 Lg cos(θ+θ̃)``,
        diagonal ``m1, m2, m3, m3, J + m3 Lg²``.
    """
    model, P = _model_and_P(params)
    x, shape = _states(q, np.zeros_like(np.asarray(q, dtype=float)))
    n = len(model.dofs)
    out = np.empty((n, n) + np.broadcast_shapes(shape, P.shape[1:]))
    model.equations.mass_matrix(x, P, out)
    return out


def accelerations(q, qd, params, z0=0.0, dz0=0.0, torque=0.0):
    """Accelerations q̈ of the nonlinear arm: eq. (3.43) solved for q̈.

    Parameters
    ----------
    q, qd : array_like, shape (n, ...)
        Positions [m, rad] and rates [m/s, rad/s].
    params : mapping or ArmParameters
        Parameter values (arrays broadcast against ``q[0]``).
    z0, dz0 : float or array_like
        Base excitation [m] and rate [m/s].
    torque : float or array_like
        Torque T on the actuated coordinate [N·m] (chapter 4).

    Returns
    -------
    numpy.ndarray, shape (n, ...)
        [m/s², rad/s²].

    Notes
    -----
    The generated solve of the sparse M(q) (:mod:`armctl.derive`): for the
    thesis's arm the Schur complement of the (z3, y1) block is ``J``, so
    ``θ̈ = (Q5 + T + Lg sin(θ+θ̃) Q3 − Lg cos(θ+θ̃) Q4) / J``, then
    ``z̈3 = (Q3 + m3 Lg sin(θ+θ̃) θ̈)/m3`` and ``ÿ1 = (Q4 − m3 Lg cos(θ+θ̃) θ̈)/m3``.
    """
    model, P = _model_and_P(params)
    x, shape = _states(q, qd)
    out = np.empty((len(model.dofs),) + np.broadcast_shapes(
        shape, P.shape[1:], np.shape(z0), np.shape(dz0), np.shape(torque)))
    model.equations.accelerations(x, torque, z0, dz0, P, out)
    return out


def row5_torque(q, qd, qdd, params, z0=0.0, dz0=0.0):
    """Torque that makes the actuated row hold (inverse dynamics; row 5 of eq. 3.43).

    Parameters
    ----------
    q, qd, qdd : array_like, shape (n, ...)
        Positions [m, rad], rates [m/s, rad/s], accelerations [m/s², rad/s²].
    params : mapping or ArmParameters
        Parameter values.
    z0, dz0 : float or array_like
        Base excitation [m] and rate [m/s].

    Returns
    -------
    numpy.ndarray, shape (...)
        T [N·m] = ``(M(q) q̈)[a] − Q[a]`` (a: the actuated coordinate).
    """
    model, P = _model_and_P(params)
    x, shape = _states(q, qd)
    qdd = tuple(np.asarray(qdd, dtype=float))
    T = model.equations.actuated_torque(x, qdd, z0, dz0, P)
    return np.broadcast_to(T, np.broadcast_shapes(shape, np.shape(qdd[0]), P.shape[1:],
                                                  np.shape(T))).copy()


def _system_functions(model):
    """``updfcn``, ``outfcn`` of python-control for one arm of ``model`` (plain floats).

    The solvers call ``updfcn`` thousands of times per simulation: it reads
    the parameters by name into a list of floats and calls the generated
    accelerations once, on plain floats (:meth:`~armctl.description.ArmModel.scalar`).
    """
    names = model.parameter_names
    n = len(model.dofs)
    acc = model.scalar("accelerations")

    def updfcn(t, x, u, params):
        xs = [float(v) for v in x]
        P = [float(params[k]) for k in names]
        out = [0.0] * n
        acc(xs, float(u[0]), float(u[1]), float(u[2]), P, out)
        return np.array(xs[n:] + out)

    def outfcn(t, x, u, params):
        return x[:n]

    return updfcn, outfcn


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
        States ``p.model.states`` (thesis: ``z1, ..., theta, z1_dot, ...,
        theta_dot``) in **absolute** coordinates [m, rad, m/s, rad/s]; inputs
        ``T`` [N·m], ``z0`` [m], ``dz0`` [m/s]; outputs ``p.model.dofs``.

    Notes
    -----
    Eq. (3.43) with T on the right of the actuated row (row 5, eq. 4.1); the
    configuration-dependent mass matrix is solved in closed form at every
    evaluation (:func:`accelerations`). Simulate another patient without rebuilding:
    ``control.input_output_response(sys, T, U, X0, params=q.to_dict())``.

    Examples
    --------
    >>> p = ArmParameters.thesis()
    >>> sys = nonlinear_system(p)
    >>> x0 = np.concatenate([nonlinear_equilibrium(p), np.zeros(5)])
    >>> bool(np.allclose(sys.dynamics(0.0, x0, np.zeros(3)), 0.0, atol=1e-9))
    True
    >>> from armctl import arm_model
    >>> sys6 = nonlinear_system(arm_model("arm6").defaults())
    >>> sys6.nstates, sys6.output_labels[-1]
    (12, 'yf')
    """
    model = check_params(p, "p").model
    check_mass_matrix(p)
    updfcn, outfcn = _system_functions(model)
    return ct.nlsys(updfcn, outfcn, name=name, states=list(model.states),
                    inputs=list(model.inputs), outputs=list(model.dofs), params=p.to_dict())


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
    numpy.ndarray, shape (n,)
        The coordinates ``p.model.dofs`` (thesis: ``[z1, z2, z3, y1, theta]``) [m, rad].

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
    (one column per coordinate, cheap, accurate to about 1e-9 relative).

    The solution is accepted (whatever the root finder's own verdict, which
    can be "not making good progress" at rounding level for very stiff arms)
    when the largest residual force is at most
    ``max(1e-6, 1e-12·(max(k1..k5) + kt))`` [N, N·m]: 1e-6 N is far below
    any force of the problem (gravity on m3 is ~18 N), the relative term
    keeps the test meaningful for much stiffer patients.
    """
    model = check_params(p, "p").model
    z0 = check_z0(z0)
    torque = finite_float("torque", torque, "N·m")
    xtol = positive_float("xtol", xtol)
    P = p.to_dict()
    zeros = np.zeros(len(model.dofs))
    a = model.actuated_index

    def residual(q):
        Q = generalized_forces(q, zeros, P, z0=z0)
        Q[a] += torque
        return Q

    def jac(q):
        return numerical_jacobian(residual, q)

    q0 = equilibrium(p, z0=z0, torque=torque)
    with np.errstate(all="ignore"):
        sol = scipy.optimize.root(residual, q0, jac=jac, method="hybr",
                                  options={"xtol": xtol})
        res = np.max(np.abs(residual(sol.x)))
    springs = [getattr(p, q.name) for q in model.parameters if q.unit == "N/m"]
    torsion = sum(getattr(p, q.name) for q in model.parameters if q.unit == "N·m/rad")
    scale = max(springs) * 1e-12 + torsion * 1e-12
    # Accept on the residual: hybr may report "not making good progress" once it has
    # reached rounding level (stiff patients), which is a converged solution.
    if not np.all(np.isfinite(sol.x)) or not res <= max(1e-6, scale):
        raise EquilibriumError(
            f"nonlinear equilibrium did not converge for z0={z0!r} m, torque={torque!r} N·m: "
            f"{sol.message} (max residual {res:.3g})")
    return sol.x
