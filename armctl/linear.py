"""The linearized arm (eq. 3.50) as a python-control state-space system."""

from __future__ import annotations

import control as ct
import numpy as np

from .model import (
    DOFS,
    INPUTS,
    damping_matrix,
    input_matrix,
    mass_matrix,
    stiffness_matrix,
)
from .params import ArmParameters

__all__ = ["STATES", "linear_matrices", "linear_system"]

#: State names: positions then rates.
STATES: tuple[str, ...] = DOFS + tuple(f"{d}_dot" for d in DOFS)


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

    Notes
    -----
    Eq. (3.50) written as ten first-order equations (section 3.3).
    """
    M = mass_matrix(p)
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
