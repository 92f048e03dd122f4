"""The linearized arm: matrices M, C, K and load F of eq. (3.50), for any arm model.

Coordinates ``q`` are those of ``p.model`` (for the thesis's arm
``[z1, z2, z3, y1, theta]``: hand, forearm and elbow horizontal displacement
[m], elbow vertical displacement [m] and elbow angle measured from the
nominal angle θ̃ [rad]). The linear model is the Taylor expansion of the
equations of motion (eq. 3.43 for the thesis's arm) about ``q = 0``,
``q̇ = 0`` (not an equilibrium), so it is affine:
``M q̈ + C q̇ + K q = F(z0, ż0, T)``. The matrices come from the model's
generated ``linear_model`` (:mod:`armctl.derive`).
"""

from __future__ import annotations

import numpy as np

from ._validate import check_params, check_z0, finite_float
from .arms import arm_model
from .params import ArmParameters

__all__ = [
    "DOFS",
    "STATES",
    "DOF_UNITS",
    "INPUTS",
    "mass_matrix",
    "damping_matrix",
    "stiffness_matrix",
    "load_vector",
    "input_matrix",
    "check_mass_matrix",
    "MASS_MATRIX_COND_MAX",
    "equilibrium",
]

_THESIS = arm_model("thesis")
#: Names of the thesis arm's five degrees of freedom, in state order (``p.model.dofs``).
DOFS: tuple[str, ...] = _THESIS.dofs
#: State names of the thesis arm's first-order systems: positions then rates.
STATES: tuple[str, ...] = _THESIS.states
#: Unit of each degree of freedom of the thesis's arm.
DOF_UNITS: dict[str, str] = _THESIS.dof_units
#: Names of the inputs: elbow torque [N·m], base excitation [m] and its rate [m/s].
INPUTS: tuple[str, ...] = _THESIS.inputs


def _check(p):
    return check_params(p, "p")


def _finite(matrix: np.ndarray, what: str, p: ArmParameters) -> np.ndarray:
    """``matrix``, or a ValueError naming the matrix and the lengths when it overflowed."""
    if not np.all(np.isfinite(matrix)):
        raise ValueError(f"the {what} of eq. (3.50) is not finite for these parameters "
                         f"(overflow: L={p.L!r} m, Lg={p.Lg!r} m, J={p.J!r} kg·m²; "
                         "check the parameters' magnitudes)")
    return matrix


def _linear_models(P, model):
    """Eq. (3.50)'s M, C, K, F(0), B of a batch of arms: one generated ``linear_model`` call.

    ``P`` is (n_parameters, nb) (:meth:`ArmModel.pack` of stacked
    parameters); returns arrays (nb, n, n) ×3, (nb, n), (nb, n, 3).
    """
    n, nb = len(model.dofs), P.shape[1]
    M, C, K = np.empty((n, n, nb)), np.empty((n, n, nb)), np.empty((n, n, nb))
    F, B = np.empty((n, nb)), np.empty((n, len(model.inputs), nb))
    with np.errstate(over="ignore", invalid="ignore"):
        model.equations.linear_model(P, M, C, K, F, B)
    return tuple(np.moveaxis(a, -1, 0) for a in (M, C, K, F, B))


def _linear_model(p) -> tuple[np.ndarray, ...]:
    """M0, C0, K0, F0 and the input matrix of eq. (3.50) of one arm: :func:`_linear_models`."""
    model = _check(p).model
    return tuple(a[0] for a in _linear_models(model.pack(p)[:, None], model))


def mass_matrix(p: ArmParameters) -> np.ndarray:
    """Mass matrix M of the linear model [kg, kg·m, kg·m²].

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (any model's parameter object).

    Returns
    -------
    numpy.ndarray, shape (n, n)
        Symmetric positive definite mass matrix (n = ``len(p.model.dofs)``).

    Notes
    -----
    Eq. (3.50): the configuration-dependent mass matrix of eq. (3.43)
    evaluated at q = 0 (upper arm at θ̃).
    """
    return _finite(_linear_model(p)[0], "mass matrix M", p)


def damping_matrix(p: ArmParameters) -> np.ndarray:
    """Damping matrix C of the linear model [N·s/m, N·s, N·m·s/rad].

    Notes
    -----
    Eq. (3.50): ``C = −∂Q/∂q̇`` at q = 0, q̇ = 0 (Q the generalized forces).
    """
    return _finite(_linear_model(p)[1], "damping matrix C", p)


def stiffness_matrix(p: ArmParameters) -> np.ndarray:
    """Stiffness matrix K of the linear model [N/m, N, N·m/rad].

    Notes
    -----
    Eq. (3.50): ``K = −∂Q/∂q`` at q = 0, q̇ = 0. For the thesis's arm the
    (5, 5) entry is
    ``kt − k4 L² (cos²θ̃ − sin²θ̃) + k5 L² (cos²θ̃ − sin²θ̃) − m3 g Lg sin θ̃``.
    """
    return _finite(_linear_model(p)[2], "stiffness matrix K", p)


#: Largest condition number of the diagonally scaled mass matrix
#: ``D^-1/2 M D^-1/2`` (D = diag M) accepted: beyond it the inverse (and every
#: acceleration) loses all but a few significant digits. The scaling makes the
#: test blind to masses of very different sizes (harmless for a solve) and
#: sensitive to the one real near-singularity, a J negligible next to m3·Lg².
#: At Table 5.2 it is about 10.
MASS_MATRIX_COND_MAX: float = 1e10


def check_mass_matrix(p: ArmParameters) -> np.ndarray:
    """The mass matrix M of eq. (3.50), after checking it can be inverted accurately.

    Raises
    ------
    ValueError
        If the condition number of the diagonally scaled M exceeds
        :data:`MASS_MATRIX_COND_MAX` (1e10). The Schur complement of the
        (z3, y1) block of M is ``J``, so a J negligible next to ``m3·Lg²``
        makes M numerically singular; the message names J, m3·Lg² and the
        masses.

    Examples
    --------
    >>> check_mass_matrix(ArmParameters.thesis().replace(J=1e-300))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: the mass matrix M of eq. (3.50) is numerically singular (...): J=1e-300 kg·m² ...
    """
    M = mass_matrix(p)
    d = 1.0 / np.sqrt(np.diag(M))
    cond = np.linalg.cond(M * d[:, None] * d[None, :])
    if not cond <= MASS_MATRIX_COND_MAX:
        raise ValueError(
            f"the mass matrix M of eq. (3.50) is numerically singular (scaled condition number "
            f"{cond:.2g} > {MASS_MATRIX_COND_MAX:g}): J={p.J:.4g} kg·m² next to "
            f"m3·Lg²={p.m3 * p.Lg * p.Lg:.4g} kg·m², masses m1={p.m1:.4g}, m2={p.m2:.4g}, "
            f"m3={p.m3:.4g} kg")
    return M


def input_matrix(p: ArmParameters) -> np.ndarray:
    """Matrix mapping the inputs ``[T, z0, dz0]`` into the load vector [-, N/m, N·s/m].

    ``load_vector(p, z0, dz0, T) = load_vector(p) + input_matrix(p) @ [T, z0, dz0]``.

    Notes
    -----
    Eq. (3.50), first row ``c1 ż0 + k1 z0``; eq. (4.2), ``+ T`` in the
    actuated row (row 5 of the thesis's arm).
    """
    return _linear_model(p)[4]


def load_vector(p: ArmParameters, z0=0.0, dz0=0.0, torque=0.0) -> np.ndarray:
    """Load vector F of the linear model [N, N, N, N, N·m].

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    z0 : float, default 0
        Base excitation at the hand [m].
    dz0 : float, default 0
        Rate of the base excitation [m/s].
    torque : float, default 0
        Elbow torque T [N·m], added to row 5 as in eq. (4.2).

    Returns
    -------
    numpy.ndarray, shape (n,)

    Notes
    -----
    Eq. (3.50): ``F = Q(0, 0, 0, 0) + B [T, z0, ż0]``. The third entry is
    ``−k4 L cos θ̃`` (the constant term of the expansion of eq. 3.43(3));
    eqs. (3.51), (3.52) and (4.2) print ``−k4 L sin θ̃``, an erratum
    (``docs/model.md``).
    """
    u = np.array([finite_float("torque", torque, "N·m"), check_z0(z0),
                  finite_float("dz0", dz0, "m/s")])
    _, _, _, F, B = _linear_model(p)
    return F + B @ u


def equilibrium(p: ArmParameters, z0=0.0, torque=0.0) -> np.ndarray:
    """Static equilibrium of the linear model, ``q = K⁻¹ F``.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    z0 : float, default 0
        Constant base excitation [m] (ż0 = 0).
    torque : float, default 0
        Constant elbow torque [N·m].

    Returns
    -------
    numpy.ndarray, shape (n,)
        The coordinates ``p.model.dofs`` (thesis: ``[z1, z2, z3, y1, theta]``)
        in [m] and [rad] (θ measured from θ̃).

    Raises
    ------
    ValueError
        If ``z0`` or ``torque`` is not one finite number (naming it).

    Notes
    -----
    Eq. (3.51) for ``z0 ≠ 0`` (initial state), eq. (3.52) for ``z0 = 0``
    (final state), with the ``cos θ̃`` load entry of eq. (3.50).

    Examples
    --------
    >>> q = equilibrium(ArmParameters.thesis())
    >>> round(float(np.degrees(q[4])), 2)  # elbow angle near -θ̃
    -10.52
    """
    F = load_vector(p, z0=z0, dz0=0.0, torque=torque)
    K = stiffness_matrix(p)
    try:
        q = np.linalg.solve(K, F)
    except np.linalg.LinAlgError:
        q = np.full(F.shape, np.nan)
    if not np.all(np.isfinite(q)):
        raise ValueError(f"the stiffness matrix K of eq. (3.50) is singular for these "
                         f"parameters (kt={p.kt!r} N·m/rad, k4={p.k4!r}, k5={p.k5!r} N/m): "
                         "the linear model has no equilibrium")
    return q
