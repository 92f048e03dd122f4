"""The linearized arm (eq. 3.50) as a python-control state-space system."""

from __future__ import annotations

import control as ct
import numpy as np

from .model import (
    STATES,
    check_mass_matrix,
    damping_matrix,
    input_matrix,
    stiffness_matrix,
)
from .params import ArmParameters

__all__ = ["STATES", "POLE_RTOL", "MODAL_CONDITION_LIMIT", "linear_matrices", "linear_system",
           "jacobian_matrix", "is_unstable", "modal_free_response"]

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
    A : numpy.ndarray, shape (2n, 2n)
        ``[[0, I], [−M⁻¹K, −M⁻¹C]]`` (n = ``len(p.model.dofs)``).
    B : numpy.ndarray, shape (2n, 3)
        ``[[0], [M⁻¹ B_F]]`` for the inputs ``[T, z0, dz0]`` (see
        :func:`armctl.model.input_matrix`).

    Raises
    ------
    ValueError
        If the mass matrix cannot be inverted accurately
        (:func:`armctl.model.check_mass_matrix`).

    Notes
    -----
    Eq. (3.50) written as 2n first-order equations (section 3.3).
    """
    M = check_mass_matrix(p)
    n = M.shape[0]
    Minv_K = np.linalg.solve(M, stiffness_matrix(p))
    Minv_C = np.linalg.solve(M, damping_matrix(p))
    Minv_B = np.linalg.solve(M, input_matrix(p))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv_K, -Minv_C]])
    B = np.vstack([np.zeros_like(Minv_B), Minv_B])
    return A, B


def jacobian_matrix(p: ArmParameters) -> np.ndarray:
    """State matrix of the nonlinear arm linearized at its unforced equilibrium.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (any model's parameter object).

    Returns
    -------
    numpy.ndarray, shape (2n, 2n)
        ``[[0, I], [∂q̈/∂q, ∂q̈/∂q̇]]`` at ``q = nonlinear_equilibrium(p)``,
        ``q̇ = 0``, T = z0 = ż0 = 0 [1/s², 1/s].

    Notes
    -----
    The exact Jacobian of eq. (3.43) solved for q̈ (the model's generated
    ``state_jacobian``), about the true equilibrium, unlike eq. (3.50)'s
    expansion about ``q = 0`` (erratum 7).
    """
    from .nonlinear import nonlinear_equilibrium

    arm = p.model
    n = len(arm.dofs)
    x = np.concatenate([nonlinear_equilibrium(p), np.zeros(n)])
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    J = np.empty((n, 2 * n))
    arm.equations.state_jacobian(x, 0.0, 0.0, 0.0, arm.pack(p), J)
    A[n:] = J
    return A


def linear_system(p: ArmParameters, name: str = "arm_linear") -> ct.StateSpace:
    """The linear arm model (eq. 3.50) as a ``control.StateSpace``.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    name : str, default "arm_linear"
        System name.

    Returns
    -------
    control.StateSpace
        States ``p.model.states`` (positions, then ``<name>_dot`` rates;
        for the thesis's arm ``z1, z2, z3, y1, theta, z1_dot, ..., theta_dot``);
        inputs ``T`` [N·m], ``z0`` [m], ``dz0`` [m/s]; outputs the
        coordinates ``p.model.dofs`` [m or rad].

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
    model = p.model
    n = len(model.dofs)
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    D = np.zeros((n, B.shape[1]))
    return ct.ss(A, B, C, D, name=name, states=list(model.states), inputs=list(model.inputs),
                 outputs=list(model.dofs))


#: Largest ``N²·max|V⁻¹|`` (a cheap upper bound of cond₁ of the eigenvector
#: matrix ``V``, whose columns have unit 2-norm) for which the modal solution
#: is used. Beyond it ``A`` is close to defective, the modal coefficients
#: ``V⁻¹x0`` lose about log10(cond) of the 16 digits, and the response falls
#: back to matrix exponentials. 1e10 keeps at least ~6 correct digits on the
#: modal path (relative error ≲ cond·1e-16); for Table 5.2's arm the bound
#: is 2.0e5 (cond₁(V) = 8.6e3).
MODAL_CONDITION_LIMIT: float = 1e10

#: Shortest grid on which the exponentials are factored (below it the direct
#: ``exp(λ·t)`` for every sample is as cheap).
_FACTOR_MIN_SAMPLES = 64


def modal_free_response(A, x0, timepts, outputs=None, return_eigenvalues=False, dt=None):
    """Exact free response ``x(t) = e^{A t} x0`` of one or a batch of systems.

    Parameters
    ----------
    A : array_like, shape (..., N, N)
        State matrices (a batch along the leading axes) [1/s].
    x0 : array_like, shape (..., N)
        Initial states at ``t = 0``.
    timepts : array_like, shape (n,)
        Times [s] at which to evaluate, ``t ≥ 0``.
    outputs : int, optional
        Return the first ``outputs`` states (default ``N // 2``: the positions).
    return_eigenvalues : bool, default False
        Also return the eigenvalues of ``A`` [1/s], shape (..., N).
    dt : float, optional
        Step [s] of ``timepts`` if the caller knows it is uniform (skips the
        check; the optimizer's repeated evaluations use this).

    Returns
    -------
    numpy.ndarray, shape (..., outputs, n)
        (and the eigenvalues if requested)

    Notes
    -----
    Modal solution ``x(t) = V e^{Λt} V⁻¹ x0`` from ``A = V Λ V⁻¹`` (the
    solution of eq. (3.50) with zero inputs). On a uniform grid
    ``t_k = t_0 + k·Δt`` the exponentials are factored as
    ``e^{λ(t_0 + (i + n₁j)Δt)} = e^{λ(t_0 + n₁jΔt)}·e^{λiΔt}`` (about 2√n
    exponentials instead of n per mode) and the sum over modes is a matrix
    product. If the eigenvector matrix is ill conditioned (near-defective
    ``A``, :data:`MODAL_CONDITION_LIMIT`) the response falls back to matrix
    exponentials (:func:`scipy.linalg.expm`).

    Examples
    --------
    >>> import numpy as np
    >>> y = modal_free_response(np.array([[-2.0]]), np.array([1.0]), [0.0, 0.5], outputs=1)
    >>> bool(np.allclose(y, [[1.0, np.exp(-1.0)]]))
    True
    """
    from ._validate import uniform_step

    A = np.asarray(A, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    t = np.asarray(timepts, dtype=float)
    outputs = A.shape[-1] // 2 if outputs is None else outputs
    w, V = np.linalg.eig(A)
    with np.errstate(all="ignore"):
        try:
            Vinv = np.linalg.inv(V)
        except np.linalg.LinAlgError:
            Vinv = None
    # conditioning of the eigenvector matrix, cheaply: LAPACK's eigenvectors have
    # unit 2-norm, so cond₁(V) ≤ N²·max|V⁻¹|
    if Vinv is None or not np.all(np.abs(Vinv) * (A.shape[-1] ** 2) < MODAL_CONDITION_LIMIT):
        out = _expm_free_response(A, x0, t, outputs)
        return (out, w) if return_eigenvalues else out
    c = (Vinv @ x0[..., None])[..., 0]
    W = V[..., :outputs, :] * c[..., None, :]                 # (..., k, N)
    if dt is None:
        dt = uniform_step(t) if t.size >= 3 else None
    n = t.size
    if dt is None or n < _FACTOR_MIN_SAMPLES:
        E = np.exp(w[..., :, None] * t)                        # (..., N, n)
        out = (W @ E).real
        return (out, w) if return_eigenvalues else out
    n1 = int(np.ceil(np.sqrt(n)))
    n2 = int(np.ceil(n / n1))
    P1 = np.exp(w[..., :, None] * (dt * np.arange(n1)))       # (..., N, n1)
    P2 = np.exp(w[..., :, None] * (t[0] + dt * n1 * np.arange(n2)))  # (..., N, n2)
    H = W[..., :, None, :] * np.swapaxes(P2, -1, -2)[..., None, :, :]  # (..., k, n2, N)
    lead = H.shape[:-3]
    # one (k·n2, N) @ (N, n1) product per system (a plain BLAS call, no broadcasting)
    Y = (H.reshape(lead + (outputs * n2, H.shape[-1])) @ P1).real   # (..., k·n2, n1)
    out = Y.reshape(lead + (outputs, n2 * n1))[..., :n]
    return (out, w) if return_eigenvalues else out


def _expm_free_response(A, x0, t, outputs):
    import scipy.linalg

    batch = A.shape[:-2]
    A2 = A.reshape((-1,) + A.shape[-2:])
    x2 = x0.reshape((-1, A.shape[-1]))
    out = np.empty((A2.shape[0], outputs, t.size))
    for b in range(A2.shape[0]):
        for k, tk in enumerate(t):
            out[b, :, k] = (scipy.linalg.expm(A2[b] * tk) @ x2[b])[:outputs]
    return out.reshape(batch + (outputs, t.size))
