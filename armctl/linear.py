"""The linearized arm (eq. 3.50) as a python-control state-space system."""

from __future__ import annotations

import control as ct
import numpy as np

from .model import (
    DOFS,
    INPUTS,
    STATES,
    check_mass_matrix,
    damping_matrix,
    input_matrix,
    stiffness_matrix,
)
from .params import ArmParameters

__all__ = ["STATES", "POLE_RTOL", "linear_matrices", "linear_system", "is_unstable"]

#: A pole counts as unstable when its real part exceeds ``POLE_RTOL`` times
#: the largest pole magnitude. The eigenvalue solver's rounding is about 1e-16
#: relative to that magnitude, so a marginal pole at 0 (e.g. an infinite mass)
#: can come out as +1e-15; 1e-10 leaves margin above it.
POLE_RTOL: float = 1e-10


def is_unstable(poles) -> bool:
    """True if a pole [1/s] has a real part above ``POLE_RTOL·max|pole|``.

    >>> is_unstable([-1.0, 48.0]), is_unstable([-6597.0, 1.3e-15])
    (True, False)
    """
    poles = np.asarray(poles, dtype=complex)
    return bool(np.max(poles.real) > POLE_RTOL * np.max(np.abs(poles)))



def linear_matrices(p: ArmParameters) -> tuple[np.ndarray, np.ndarray]:
    """State matrices (A, B) of the linear arm in deviation coordinates.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.

    Returns
    -------
    A : numpy.ndarray, shape (10, 10)
        ``[[0, I], [−M⁻¹K, −M⁻¹C]]``.
    B : numpy.ndarray, shape (10, 3)
        ``[[0], [M⁻¹ B_F]]`` for the inputs ``[T, z0, dz0]`` (see
        :func:`armctl.model.input_matrix`).

    Raises
    ------
    ValueError
        If the mass matrix cannot be inverted accurately
        (:func:`armctl.model.check_mass_matrix`).

    Notes
    -----
    Eq. (3.50) written as ten first-order equations (section 3.3).
    """
    M = check_mass_matrix(p)
    Minv_K = np.linalg.solve(M, stiffness_matrix(p))
    Minv_C = np.linalg.solve(M, damping_matrix(p))
    Minv_B = np.linalg.solve(M, input_matrix(p))
    A = np.block([[np.zeros((5, 5)), np.eye(5)], [-Minv_K, -Minv_C]])
    B = np.vstack([np.zeros((5, 3)), Minv_B])
    return A, B


def linear_system(p: ArmParameters, name: str = "arm_linear") -> ct.StateSpace:
    """The thesis's linear arm model as a ``control.StateSpace``.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    name : str, default "arm_linear"
        System name.

    Returns
    -------
    control.StateSpace
        Ten states ``z1, z2, z3, y1, theta, z1_dot, ..., theta_dot``;
        inputs ``T`` [N·m], ``z0`` [m], ``dz0`` [m/s]; outputs ``z1, z2,
        z3, y1`` [m] and ``theta`` [rad].

    Notes
    -----
    Eq. (3.50), ``M q̈ + C q̇ + K q = F(z0, ż0, T)``, in **deviation
    coordinates** about the unforced equilibrium ``q_e = K⁻¹F(0)``
    (eq. 3.52, :func:`armctl.equilibrium`): the state is
    ``x = [q − q_e, q̇]``, so ``x = 0`` is rest with ``z0 = T = 0`` and the
    absolute displacement is ``equilibrium(p) + y``. The inputs enter as
    deviations from zero, ``M ÿ + C ẏ + K y = B_F [T, z0, ż0]``.

    ``z0`` and ``dz0`` are separate inputs, as in the thesis; when they are
    the same signal, ``dz0`` must be its derivative
    (:func:`armctl.transmissibility` folds them together).

    Examples
    --------
    >>> sys = linear_system(ArmParameters.thesis())
    >>> sys.nstates, sys.input_labels
    (10, ['T', 'z0', 'dz0'])
    """
    A, B = linear_matrices(p)
    C = np.hstack([np.eye(5), np.zeros((5, 5))])
    D = np.zeros((5, 3))
    return ct.ss(A, B, C, D, name=name, states=list(STATES), inputs=list(INPUTS),
                 outputs=list(DOFS))
