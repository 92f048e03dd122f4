"""Exponential time differencing: the φ-functions and the ETDRK4 propagators, batched.

For ``ẋ = A_i x + N_i(x, t)`` with the stiff linear part integrated exactly,
the fourth-order exponential Runge–Kutta method of Cox & Matthews [1]_ needs
``e^{hA}`` and ``φk(hA) B`` (k = 1, 2, 3); :func:`etdrk4_coefficients` forms
them, with the dense output's weights, for a whole batch of patients at once
(the batched integrators of :mod:`armctl.integrators` and
:mod:`armctl.closedloop` call it once per run, before they step).

References
----------
.. [1] S. M. Cox and P. C. Matthews, "Exponential time differencing for
   stiff systems", J. Comput. Phys. 176 (2002) 430–455.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from ._threads import map_blocks

__all__ = ["etd_phi_functions", "etdrk4_coefficients"]


#: φ-functions of |z| below this are summed as a Taylor series, above it by the
#: closed form ``φ1 = (e^z − 1)/z``, ``φ2 = (φ1 − 1)/z``, ``φ3 = (φ2 − ½)/z``.
#: The closed form loses about ``6 ε / |z|²`` relative in φ3 to cancellation
#: (≤ 1.4e-15 for |z| ≥ 1); the series, cut after :data:`_PHI_TERMS` terms, has
#: a truncation error below ``|z|^K / (K + 1)! ≈ 2e-20`` for |z| < 1 (the first
#: omitted term of φ1; those of φ2, φ3 are smaller).
_PHI_SERIES_RADIUS = 1.0
_PHI_TERMS = 20
# 1/(j + 3)!, j = 0 .. _PHI_TERMS − 1: the coefficients of φ3's series.
_PHI3_COEFFICIENTS = tuple(1.0 / math.factorial(j + 3) for j in range(_PHI_TERMS))


def _phi_scalar(z):
    """``φ1, φ2, φ3`` of a complex array, accurate to ~1e-15 relative for every z.

    ``φk(z) = Σ_j z^j / (j + k)!``; see :data:`_PHI_SERIES_RADIUS` for the split
    between the series and the closed form. Inside the radius φ3 is its series
    in Horner form and ``φ2 = ½ + z φ3``, ``φ1 = 1 + z φ2`` (no cancellation
    for |z| < 1: ``|φ3| ≤ e − 5/2 ≈ 0.22 < ½`` and ``|φ2| ≤ e − 2 ≈ 0.72 < 1``).
    ``expm1`` and not ``e^z − 1`` outside it: near ``z = 2πik`` the latter cancels.
    """
    small = np.abs(z) < _PHI_SERIES_RADIUS
    zs = np.where(small, 1.0, z)
    p1 = np.expm1(zs) / zs
    p2 = (p1 - 1.0) / zs
    p3 = (p2 - 0.5) / zs
    if small.any():
        zz = z[small]
        ser = np.full_like(zz, _PHI3_COEFFICIENTS[-1])
        for c in _PHI3_COEFFICIENTS[-2::-1]:
            ser *= zz
            ser += c
        p3[small] = ser
        ser = ser * zz + 0.5
        p2[small] = ser
        p1[small] = ser * zz + 1.0
    return p1, p2, p3


def _expm_taylor(W, theta=0.25, degree=12):
    """Batched matrix exponential by scaling and squaring of a Taylor polynomial.

    Parameters
    ----------
    W : numpy.ndarray, shape (..., m, m)
        Stack of matrices.
    theta : float, default 0.25
        Scaling target: ``W / 2^s`` has ∞-norm ≤ θ (one ``s`` for the whole
        stack, from its largest norm).
    degree : int, default 12
        Degree of the Taylor polynomial (Horner form).

    Returns
    -------
    numpy.ndarray, shape (..., m, m)

    Notes
    -----
    With ``‖X‖ ≤ 0.25`` the Taylor remainder after degree 12 is below
    ``0.25¹³ / 13! ≈ 2.4e-18``, under double-precision rounding; the ``s``
    squarings then amplify rounding by ~2ˢ as in any scaling-and-squaring
    method (Higham 2005). Why not ``scipy.linalg.expm``: its Padé method
    picks a degree and scaling per matrix and works matrix by matrix, while
    here the whole (n, m, m) stack goes through ~12 + s batched ``matmul``
    calls. Timings against ``scipy.linalg.expm`` and the agreement of the two:
    docs/performance.md (``benchmarks/bench_montecarlo.py``).
    """
    norm = float(np.max(np.sum(np.abs(W), axis=-1)))
    s = max(0, math.ceil(math.log2(norm / theta))) if norm > 0 else 0
    X = W / 2.0**s
    eye = np.eye(W.shape[-1])
    R = eye + X / degree
    for k in range(degree - 1, 0, -1):
        R = eye + (X @ R) / k
    for _ in range(s):
        R = R @ R
    return R


def _phi_blocks_expm(Ab, X_scale, dofs):
    """``[e^Y, φ1(Y)B, φ2(Y)B, φ3(Y)B]`` for ``Y = X_scale·A`` by ``expm``.

    First block row of ``expm([[Y, B, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0]])``
    with ``B = [0; I]`` (Saad's augmented-matrix identity); ``A`` is (n, d, d)
    and ``B`` is (d, d − dofs): the arm's 2·nq states (B = [0; I]), or the arm
    plus controller states of :func:`armctl.closedloop.simulate_closed_loop_batch`.
    """
    n, d = Ab.shape[:2]
    m = d - dofs
    W = np.zeros((n, d + 3 * m, d + 3 * m))
    W[:, :d, :d] = X_scale * Ab
    W[:, dofs:d, d:d + m] = np.eye(m)
    W[:, d:d + m, d + m:d + 2 * m] = np.eye(m)
    W[:, d + m:d + 2 * m, d + 2 * m:] = np.eye(m)
    E = _expm_taylor(W)
    return (E[:, :d, :d], E[:, :d, d:d + m], E[:, :d, d + m:d + 2 * m],
            E[:, :d, d + 2 * m:])


def _etd_weights(th, p1, p2, p3, h):
    """ETDRK4 weights at the fraction θ of the step, from φ-values (any shape).

    Exact integral of ``e^{(θh−s)A}`` against the quadratic through N_u (s = 0),
    (N_a + N_b)/2 (s = h/2) and N_c (s = h): Cox & Matthews at θ = 1.
    """
    w1 = h * (th * p1 - 3 * th**2 * p2 + 4 * th**3 * p3)
    w2 = h * (2 * th**2 * p2 - 4 * th**3 * p3)
    w3 = h * (4 * th**3 * p3 - th**2 * p2)
    return w1, w2, w3


def etd_phi_functions(A, h, method: str = "eig"):
    """Matrix exponential and φ-functions of ``hA`` for a batch of matrices.

    Parameters
    ----------
    A : array_like, shape (n, 2·nq, 2·nq)
        State matrices of the arm (:func:`batch_jacobian`, patients first)
        [1/s, 1/s²].
    h : float
        Step [s].
    method : {"eig", "expm"}, default "eig"
        Eigendecomposition of each A, or scaling and squaring of the augmented
        matrix (the two paths of :func:`simulate_nonlinear_batch`).

    Returns
    -------
    tuple of numpy.ndarray
        ``e^{hA}`` (n, 2nq, 2nq) and ``φk(hA) B`` (n, 2nq, nq) for k = 1, 2, 3 with
        ``B = [0; I]`` (the torque and the nonlinear remainder act on the
        acceleration rows only); ``φ1(X) = X⁻¹(e^X − I)``,
        ``φ2(X) = X⁻¹(φ1(X) − I)``, ``φ3(X) = X⁻¹(φ2(X) − I/2)``.
    """
    Ab = np.asarray(A, dtype=float)
    if Ab.ndim != 3 or Ab.shape[1] != Ab.shape[2] or Ab.shape[1] % 2:
        raise ValueError(f"A must have shape (n, 2·nq, 2·nq), got {Ab.shape}")
    nq = Ab.shape[1] // 2
    if method == "expm":
        return _phi_blocks_expm(Ab, h, nq)
    if method != "eig":
        raise ValueError(f"method must be 'eig' or 'expm', got {method!r}")
    lam, V = np.linalg.eig(Ab)
    Vi = np.linalg.inv(V)
    z = h * lam
    e = ((V * np.exp(z)[:, None, :]) @ Vi).real
    return (e,) + tuple(((V * p[:, None, :]) @ Vi[:, :, nq:]).real for p in _phi_scalar(z))


def _coefficients_eig(Ab, h, thetas, check, combine, basis, eX2, p1h, Gend, Gd, real=None):
    """The eig path of :func:`etdrk4_coefficients` for one block of patients.

    Fills the block's rows of the four outputs; returns the patients whose
    eigenvector matrix is too ill-conditioned (``check``) for the expm path.
    Real arithmetic throughout (:func:`_real_eigenbasis`): each function of A
    is ``V_r F V_r⁻¹`` with F of 1 × 1 and 2 × 2 blocks. ``real``: the
    compiled scalings ``(rows, cols)`` of :mod:`armctl._kernels_numba`
    (``_real_rows``, ``_real_cols``: the same numbers in one pass), or None
    for numpy's expressions.
    """
    n, d = Ab.shape[:2]
    m = p1h.shape[2]
    dofs = d - (m if basis is None else basis.shape[0])
    ncol = d + 3 * m
    nk = 0 if combine is None else combine.shape[0]
    nout = Gd.shape[2] - nk
    stride = len(thetas)
    lam, V = np.linalg.eig(Ab)
    Vr, partner = _real_eigenbasis(lam, V)
    Vi = np.linalg.inv(Vr)
    with np.errstate(all="ignore"):
        cond = np.linalg.norm(Vr, axis=(1, 2)) * np.linalg.norm(Vi, axis=(1, 2))
    bad = (~np.isfinite(cond) | (cond > 1e8)) if check else np.zeros(n, bool)
    # The pairs as _real_eigenbasis reads them (LAPACK's layout); were one not
    # so, its patient takes the expm path.
    paired = np.all(np.take_along_axis(lam, partner, axis=1) == lam.conj(), axis=1)
    bad |= ~paired
    ViB = Vi[:, :, dofs:] if basis is None else Vi[:, :, dofs:] @ basis
    # F V_r⁻¹X has rows Re f(λ_j) (V_r⁻¹X)_j + Im f(λ_j) (V_r⁻¹X)_p(j) (p: the
    # partner of j's pair, j itself for a real λ). They are formed in the layout
    # (columns, patients, d), where each scaling is one long contiguous loop, and
    # multiplied through a transposed view (BLAS reads it with lda = n·d).
    Xt = tuple(np.ascontiguousarray(X.transpose(2, 0, 1)) for X in (Vi, ViB))
    if real is None:
        Xpt = tuple(np.take_along_axis(X, partner[None], axis=2) for X in Xt)
    # φ-values of every scale in one call: the stage (θ = ½) and each θ; the
    # ETDRK4 weights of every θ in one call too.
    scales, at = np.unique([0.5] + thetas, return_inverse=True)
    zs = (scales * h)[:, None, None] * lam[None]
    ez = np.exp(zs)
    p1s, p2s, p3s = _phi_scalar(zs)
    # The θ as indices of the scales (all of them for an even stride: no copies).
    th = slice(None) if np.array_equal(at[1:], np.arange(scales.size)) else at[1:]
    weights = _etd_weights(np.asarray(thetas)[:, None, None], p1s[th], p2s[th], p3s[th], h)
    Rt = np.empty((ncol, n, d))
    tmp = np.empty((d, n, d))
    buffers = {}
    # The stored rows of V_r, then the combinations of its rows (the dense output's),
    # and their partners' columns (the W-side products', once for every θ).
    Vout = Vr[:, :nout] if not nk else np.concatenate([Vr[:, :nout], combine @ Vr], axis=1)
    if real is None:
        Vout_p = np.take_along_axis(Vout, partner[:, None, :], axis=2)
    else:
        Vout, Vout_p = np.ascontiguousarray(Vout), None
        WF = np.empty(Vout.shape)

    def product(W, Wp, e, *diags):
        # W @ F [V_r⁻¹, V_r⁻¹BQ, ...] (F: e on the first block, each diagonal on the
        # next); for a few rows of W (the closed loop's dense output) F multiplies W
        # instead: its columns c1_j W_j − c2_j Wp_j (Wp: W's partner columns). The
        # result is a view of a buffer that the next call reuses.
        fs = (e,) + diags
        blocks = [slice(0, d)] + [slice(d + m * k, d + m * (k + 1)) for k in range(len(diags))]
        if 2 * W.shape[1] < d:
            out = np.empty((n, W.shape[1], blocks[-1].stop))
            for k, f in enumerate(fs):
                if real is None:
                    Wk = W * f.real[:, None, :] - Wp * f.imag[:, None, :]
                else:
                    Wk = WF
                    real[1](np.ascontiguousarray(f), W, partner, WF)
                np.matmul(Wk, Vi if k == 0 else ViB, out=out[:, :, blocks[k]])
            return out
        for k, f in enumerate(fs):
            if real is not None:
                real[0](np.ascontiguousarray(f), Xt[min(k, 1)], partner, Rt[blocks[k]])
                continue
            X, Xp = Xt[min(k, 1)], Xpt[min(k, 1)]
            np.multiply(f.real, X, out=Rt[blocks[k]])
            Rt[blocks[k]] += np.multiply(f.imag, Xp, out=tmp[:X.shape[0]])
        cols = blocks[-1].stop
        key = (W.shape[1], cols)
        if key not in buffers:
            buffers[key] = np.empty((n, W.shape[1], cols))
        return np.matmul(W, Rt[:cols].transpose(1, 2, 0), out=buffers[key])

    M = product(Vr, None, ez[at[0]], 0.5 * h * p1s[at[0]])
    eX2[:], p1h[:] = M[:, :, :d], M[:, :, d:]
    for j in range(1, stride + 1):
        w = [x[j - 1] for x in weights]
        if j == stride:
            Gend[:] = product(Vr, None, ez[at[j]], *w)
            Gd[:, j - 1] = _stored_rows(Gend, nout, combine)
        else:
            Gd[:, j - 1] = product(Vout, Vout_p, ez[at[j]], *w)
    return bad


def _real_eigenbasis(lam, V):
    """Real eigenbasis of real matrices and the partner of each column, from ``numpy.linalg.eig``.

    For a conjugate pair ``λ = α ± iβ`` with eigenvector ``a ± ib`` (numpy
    returns them adjacent, exact conjugates, Im λ > 0 first, as LAPACK's
    dgeev), ``A [a b] = [a b] [[α, β], [−β, α]]``, so any function f of A is
    ``V_r F V_r⁻¹`` with ``V_r`` real (columns a, b) and F block diagonal:
    ``[[Re f(λ), Im f(λ)], [−Im f(λ), Re f(λ)]]``, or ``f(λ)`` for a real λ.
    Row j of ``F Y`` is ``Re f(λ_j) Y_j + Im f(λ_j) Y_p(j)`` with p the
    partner (j ± 1 in a pair, j for a real λ), and ``f(λ̄) = conj f(λ)``
    gives the signs. Real products of d columns instead of complex ones.

    Returns ``V_r`` (n, d, d) and ``p`` (n, d) int.
    """
    neg = lam.imag < 0.0
    Vr = np.where(neg[:, None, :], -V.imag, V.real)
    j = np.arange(lam.shape[1])
    partner = np.where(lam.imag > 0.0, j + 1, np.where(neg, j - 1, j))
    # Clipped: a lone complex λ in the last column (not a real matrix's layout) then
    # fails the pairing check of _coefficients_eig instead of indexing past the end.
    return Vr, np.clip(partner, 0, lam.shape[1] - 1)


def _stored_rows(G, nout, combine):
    """Rows ``:nout`` of G (…, d, ncol), then the rows ``combine @ G``."""
    if combine is None:
        return G[..., :nout, :]
    return np.concatenate([G[..., :nout, :], combine @ G], axis=-2)


def etdrk4_coefficients(A, h, stride=1, nout=None, method="auto", combine=None, basis=None,
                        backend="auto", dofs=None):
    """Propagators of ETDRK4 for the step h, batched, patients first.

    Formed once per batched simulation, before it steps (open and closed loop).

    Parameters
    ----------
    A : numpy.ndarray, shape (n, d, d)
        Linear parts A_i [1/s, 1/s²] (:func:`batch_jacobian`, patients first;
        d = 2·nq for the arm, 2·nq + controller states for the closed loop). The
        nonlinear remainder acts on the rows ``dofs:`` only (``B = [0; I]``,
        m = d − dofs columns).
    h : float
        Step [s].
    stride : int
        Dense-output fractions θ = j/stride, j = 1..stride.
    nout : int or None
        Rows of the dense output that are stored (nq: displacements only;
        None: all d).
    method : {"auto", "eig", "expm"}
        ``"eig"`` diagonalises each A (fast); ``"expm"`` uses scaling and
        squaring of the augmented matrix; ``"auto"`` uses eig and falls back
        to expm for patients whose eigenvector matrix has a condition number
        above 1e8 (rounding in ``V⁻¹`` would then exceed ~1e-8).
    combine : array_like, shape (k, d), optional
        Linear combinations of the state stored after the ``nout`` rows of
        the dense output (the closed loop's ``Cc ξ``, the one controller
        output its torque reads between the steps).
    basis : array_like, shape (d − dofs, m), optional
        A basis Q of the subspace the remainder lies in, ``N = Q r`` with r
        of m components (default: all d − dofs rows, Q = I): the weights are
        then those of r, ``φk(Y) B Q`` (m columns instead of d − dofs). The
        closed loop of a linear law with many states
        (:func:`armctl.closedloop.simulate_closed_loop_batch`, the LQG) uses
        it: its controller rows of N are ``[Bc, Baw] [noise − y_ref; T − T_u]``.
    backend : {"auto", "numpy", "numba"}, default "auto"
        numpy's expressions for the eigenvalue scalings of the products, or
        compiled loops (optional extra ``armctl[fast]``; "auto" is numba when
        it is importable). The same products and sums in the same order: the
        two give the same coefficients to the last bit (the matrix products
        are BLAS's on both).
    dofs : int, optional
        The kinematic rows ``:dofs`` that the remainder does not act on (the
        number of coordinates nq; default d // 2, the open loop's).

    Returns
    -------
    eX2 : (n, d, d)
        ``e^{hA/2}``.
    p1h : (n, d, m)
        ``(h/2) φ1(hA/2) B`` (the stages; ``B Q`` with a ``basis``, m its
        columns, else m = d − dofs).
    Gend : (n, d, d + 3m)
        ``u(t + h) = Gend @ [u; N_u; N_a + N_b; N_c]``.
    Gd : (n, stride, nout + k, d + 3m)
        The same for ``u(t + θh)``, θ = j/stride, stored rows (and the
        ``combine`` rows) only.

    Notes
    -----
    Only what the stepping uses is formed: for θ < 1 the ``nout`` stored rows;
    the weights ``w1, w2, w3`` (:func:`_etd_weights`) are combined on the
    eigenvalues first, so each costs one product ``V diag(w) V⁻¹B``; at
    θ = ½ only e and φ1 are needed. The products are real: ``V_r F V_r⁻¹``
    in the real eigenbasis, F of 1 × 1 and 2 × 2 blocks (:func:`_real_eigenbasis`).
    """
    Ab = np.asarray(A, dtype=float)
    n, d = Ab.shape[:2]
    dofs = d // 2 if dofs is None else int(dofs)
    basis = _check_basis(basis, d - dofs, d)
    m = d - dofs if basis is None else basis.shape[1]
    ncol = d + 3 * m
    if nout is None:
        nout = d
    if combine is not None:
        combine = np.asarray(combine, dtype=float).reshape(-1, d)
    nk = 0 if combine is None else combine.shape[0]
    thetas = [j / stride for j in range(1, stride + 1)]
    eX2 = np.empty((n, d, d))
    p1h = np.empty((n, d, m))
    Gend = np.empty((n, d, ncol))
    Gd = np.empty((n, stride, nout + nk, ncol))
    bad = np.ones(n, dtype=bool)
    real = None
    if kernels.resolve_backend(backend) == "numba":
        real = (kernels.compiled_kernel("real_rows"), kernels.compiled_kernel("real_cols"))
    if method != "expm":
        def block(b):
            bad[b] = _coefficients_eig(Ab[b], h, thetas, method == "auto", combine, basis,
                                       eX2[b], p1h[b], Gend[b], Gd[b], real)
        map_blocks(block, n)
    if bad.any():
        eX2[bad], p1h[bad], Gend[bad], Gd[bad] = _coefficients_expm(
            Ab[bad], h, thetas, dofs, basis, nout, combine)
    return eX2, p1h, Gend, Gd


def _check_basis(basis, rows, d):
    """``basis`` of :func:`etdrk4_coefficients` as a finite (rows, k) float array, or None."""
    if basis is None:
        return None
    basis = np.asarray(basis, dtype=float)
    if basis.ndim != 2 or basis.shape[0] != rows or not np.all(np.isfinite(basis)):
        raise ValueError(f"basis must be finite with shape ({rows}, k) for d = {d} states, "
                         f"got shape {basis.shape}")
    return basis


def _coefficients_expm(Ab, h, thetas, dofs, basis, nout, combine):
    """``(eX2, p1h, Gend, Gd)`` of :func:`etdrk4_coefficients` by :func:`_phi_blocks_expm`."""
    def on_basis(W):
        return W if basis is None else W @ basis

    e, p1 = _phi_blocks_expm(Ab, 0.5 * h, dofs)[:2]
    eX2, p1h = e, 0.5 * h * on_basis(p1)
    Gd = []
    for th in thetas:
        e, p1, p2, p3 = _phi_blocks_expm(Ab, th * h, dofs)
        Gend = np.concatenate([e, *map(on_basis, _etd_weights(th, p1, p2, p3, h))], axis=2)
        Gd.append(_stored_rows(Gend, nout, combine))
    return eX2, p1h, Gend, np.stack(Gd, axis=1)
