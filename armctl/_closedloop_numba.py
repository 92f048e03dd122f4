"""numba kernel of the batched closed loop of :mod:`armctl.closedloop` (imported with numba).

Not public: :func:`armctl.closedloop.simulate_closed_loop_batch` calls it
(``backend="numba"``) through :func:`armctl.kernels.compiled_kernel`. The
pattern is that of :mod:`armctl._kernels_numba`: every function compiled with
``cache=True``, the outer loop twice (serial, and parallel over patients with
``prange``) around the same per-patient code, so the two give bit-identical
results, and the module-level :data:`KERNELS` registry.

One patient at a time, the kernel runs the same ETDRK4 steps (Cox & Matthews)
on ``Ẋ = A_i X + N_i(X, t)``, ``X = [x; ξ]`` (arm and controller states), as
the numpy steps of :func:`~armctl.closedloop.simulate_closed_loop_batch`, in
the same floating-point order (sequential sums, as ``numpy.einsum`` forms
them), with

* the feedback law inline: the linear controller record of
  :mod:`armctl.controllers` (``u_fb = −(Cc ξ + Dc e)``,
  ``ξ̇ = Ac ξ + Bc e + Baw (T − T_u)``, back-calculation anti-windup) or the
  sliding-mode computed-torque law on row 5 of eq. (3.43)
  (:class:`~armctl.controllers.SlidingModeController`), the torque saturated
  at ±``torque_limit``;
* the accelerations of eq. (3.43) from :mod:`armctl._kernels_numba`;
* the sensor noise interpolated inline between its samples;
* the dense output, the applied torque at the output samples and the
  divergence check fused into the same loop.
"""

import math

import numba
import numpy as np

from ._kernels_numba import _acc_minus_linear

__all__ = ["KERNELS"]

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
_pjit = numba.njit(cache=True, error_model="numpy", nogil=True, parallel=True)
# The law and the remainder run ~12 times per step with ~25 array arguments:
# inlined at the numba level, they cost no call and no reference counting.
_ijit = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")

@_ijit
def _measure(X, col, rq, rv, has_noise, S, nk, nw, idx, y, yr, e):
    """Measured signals ``y``, their references ``yr`` and ``e = y − yr`` at time column col.

    ``y = X[idx] + noise`` with the noise linear between its samples
    (:meth:`armctl.closedloop.SensorNoise.signal`); the references of the
    states ``idx`` are rows of the sampled positions ``rq`` or rates ``rv``.
    """
    for j in range(idx.size):
        s = idx[j]
        xj = X[s]
        if has_noise:
            k = nk[col]
            w = nw[col]
            xj = xj + (S[j, k] * (1.0 - w) + S[j, k + 1] * w)
        r = rq[s, col] if s < 5 else rv[s - 5, col]
        y[j] = xj
        yr[j] = r
        e[j] = xj - r


@_ijit
def _smc_phi(x, Pn, Z, acc):
    """``Φ(q, q̇) = Q5 + Lg sin(θ+θ̃) Q3 − Lg cos(θ+θ̃) Q4`` of the nominal arm [N·m].

    The θ̈ row of eq. (3.43) without the torque, ``J θ̈ = Φ + T``: from the
    accelerations at T = 0 (``Z`` is a zero 5×10 matrix, so nothing is
    subtracted), ``Φ = J θ̈``.
    """
    _acc_minus_linear(x, Pn, 0.0, 0.0, Z, acc)
    return acc[4] * Pn[17]


@_ijit
def _law(X, col, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, Pn, smc,
         lim, y, yr, e, xid, Z, acc):
    """Applied torque T [N·m] of the state X at time column col; ``xid`` = controller rates.

    The law of :meth:`armctl.controllers.Controller.feedback` (``smc`` is
    None: the numba type selects the law at compile time, so the linear law
    pays nothing for the other) or the sliding-mode law
    (``smc = [λ, η, φ]``, nominal parameters ``Pn``), the feedforward
    ``ff[col]`` added, saturated at ±lim, and the anti-windup term added to
    ``xid``.
    """
    _measure(X, col, rq, rv, has_noise, S, nk, nw, idx, y, yr, e)
    mi = idx.size
    nc = Baw.size
    if smc is None:
        s1 = 0.0
        for j in range(mi):
            s1 += Dc[j] * e[j]
        u = -s1
        s2 = 0.0
        for q in range(nc):
            s2 += Cc[q] * X[10 + q]
        if nc > 0:
            u = u - s2
    else:
        lam, eta, phi, J = smc[0], smc[1], smc[2], Pn[17]
        sv = e[9] + lam * e[4]
        u = J * (-lam * e[9] - eta * math.tanh(sv / phi))
        u = u - (_smc_phi(y, Pn, Z, acc) - _smc_phi(yr, Pn, Z, acc))
    tu = ff[col] + u
    tt = tu
    if tt > lim:
        tt = lim
    elif tt < -lim:
        tt = -lim
    # ξ̇ = (Ac ξ + Bc e) + Baw (T − T_u), in one loop (splitting it costs LLVM ~5x here)
    for r in range(nc):
        a1 = 0.0
        for q in range(nc):
            a1 += Ac[r, q] * X[10 + q]
        a2 = 0.0
        for j in range(mi):
            a2 += Bc[r, j] * e[j]
        xid[r] = a1 + a2 + Baw[r] * (tt - tu)
    return tt


@_ijit
def _matvec(MT, x, out):
    """``out = M x`` from ``MT = Mᵀ``: each row summed over the columns in order.

    The order of ``numpy.einsum("ijn,jn->in")`` (``0 + M[r,0] x[0] + M[r,1] x[1]
    + …``); the loop over rows is innermost and contiguous, so it runs in SIMD
    lanes without reordering any sum.
    """
    nr = out.size
    for r in range(nr):
        out[r] = 0.0
    for q in range(x.size):
        xq = x[q]
        for r in range(nr):
            out[r] += MT[q, r] * xq


@_ijit
def _remainder(X, col, Pi, AlowT, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc, Cc, Dc,
               Baw, Pn, smc, lim, y, yr, e, xid, Z, acc, lin, out):
    """``out = F(X) − Alow X`` (rows 5: of the closed loop; the kinematic rows are exact in A)."""
    tt = _law(X, col, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, Pn,
              smc, lim, y, yr, e, xid, Z, acc)
    _acc_minus_linear(X, Pi, 0.0, tt, Z, out)      # the accelerations (nothing subtracted)
    for r in range(5, out.size):
        out[r] = xid[r - 5]
    _matvec(AlowT, X, lin)
    for r in range(out.size):
        out[r] = out[r] - lin[r]


@_jit
def _patient(i, P, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ko, ks, has_noise,
             noise, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, Pn, smc, lim, bounds, t, stride, nsteps,
             pos, torque, final, when):
    """Integrate patient i; write ``pos[i]``, ``torque[i]``, ``final[i]``, ``when[i]``.

    Returns True if the patient diverged. The time columns of the sampled
    references, feedforward and noise weights are ``ko[j]`` for output j and
    ``ks[k]`` for stage time ``k·h/2``. The steps are those of
    :func:`armctl.integrators.etdrk4_step` and the dense output and check of
    the numpy steps, in the same order.
    """
    d = x0.shape[1]
    m = d - 5
    nc = Baw.size
    nt = t.size
    nint = nt - 1
    ncol = Gend.shape[2]
    mi = idx.size
    # This patient's coefficients, transposed for _matvec.
    ET = np.ascontiguousarray(eX2[i].T)
    PhT = np.ascontiguousarray(p1h[i].T)
    GT = np.ascontiguousarray(Gend[i].T)
    AlowT = np.ascontiguousarray(Alow[i].T)
    GdT = np.empty((stride, ncol, d))
    for s in range(stride):
        GdT[s] = Gd[i, s].T
    x = np.empty(d)
    for r in range(d):
        x[r] = x0[i, r]
    Nu = np.empty(m)
    Na = np.empty(m)
    Nb = np.empty(m)
    Nc = np.empty(m)
    w = np.empty(m)
    lin = np.empty(m)
    Eu = np.empty(d)
    s1 = np.empty(d)
    s2 = np.empty(d)
    a = np.empty(d)
    b = np.empty(d)
    cc = np.empty(d)
    v = np.empty(ncol)
    xn = np.empty(d)
    xs = np.empty(d)
    y = np.empty(mi)
    yr = np.empty(mi)
    e = np.empty(mi)
    xid = np.empty(max(nc, 1))
    Z = np.zeros((5, 10))
    acc = np.empty(5)
    Pi = P[i]
    rq = ref_q[i]
    rv = ref_v[i]
    ff = tff[i]
    S = noise[i]
    for r in range(5):
        pos[i, r, 0] = x[r]
    torque[i, 0] = _law(x, ko[0], rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc, Cc, Dc,
                        Baw, Pn, smc, lim, y, yr, e, xid, Z, acc)
    for r in range(d):
        final[i, r] = x[r]
    first = -1
    j = 0
    step = 0
    while first < 0 and step < nsteps:
        k = 2 * step
        _remainder(x, ks[k], Pi, AlowT, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc, Cc,
                   Dc, Baw, Pn, smc, lim, y, yr, e, xid, Z, acc, lin, Nu)
        _matvec(ET, x, Eu)
        _matvec(PhT, Nu, s2)
        for r in range(d):
            a[r] = Eu[r] + s2[r]
        _remainder(a, ks[k + 1], Pi, AlowT, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc,
                   Cc, Dc, Baw, Pn, smc, lim, y, yr, e, xid, Z, acc, lin, Na)
        _matvec(PhT, Na, s2)
        for r in range(d):
            b[r] = Eu[r] + s2[r]
        _remainder(b, ks[k + 1], Pi, AlowT, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc,
                   Cc, Dc, Baw, Pn, smc, lim, y, yr, e, xid, Z, acc, lin, Nb)
        for q in range(m):
            w[q] = 2.0 * Nb[q] - Nu[q]
        _matvec(ET, a, s1)
        _matvec(PhT, w, s2)
        for r in range(d):
            cc[r] = s1[r] + s2[r]
        _remainder(cc, ks[k + 2], Pi, AlowT, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc,
                   Cc, Dc, Baw, Pn, smc, lim, y, yr, e, xid, Z, acc, lin, Nc)
        for r in range(d):
            v[r] = x[r]
        for r in range(m):
            v[d + r] = Nu[r]
            v[d + m + r] = Na[r] + Nb[r]
            v[d + 2 * m + r] = Nc[r]
        _matvec(GT, v, xn)
        bad = False
        for r in range(d):
            if not math.isfinite(xn[r]):
                bad = True
        # Dense output on the grid, the torque there and the divergence check
        # (the block of the step: the first output of a bad block is the divergence time).
        mm = min(stride, nint - j)
        for sidx in range(mm):
            jj = j + 1 + sidx
            if sidx == stride - 1:
                for r in range(d):
                    xs[r] = xn[r]
            else:
                _matvec(GdT[sidx], v, xs)
            for r in range(d):
                if not math.isfinite(xs[r]):
                    bad = True
            for r in range(5):
                if abs(xs[r]) > bounds[r]:
                    bad = True
                pos[i, r, jj] = xs[r]
            torque[i, jj] = _law(xs, ko[jj], rq, rv, ff, has_noise, S, nk, nw, idx, Ac,
                                 Bc, Cc, Dc, Baw, Pn, smc, lim, y, yr, e, xid, Z, acc)
        if bad:
            first = j + 1
        else:
            for r in range(d):
                final[i, r] = xs[r]
        j += mm
        for r in range(d):
            x[r] = xn[r]
        step += 1
    if first >= 0:
        when[i] = t[first]
        for jj in range(first, nt):
            for r in range(5):
                pos[i, r, jj] = np.nan
            torque[i, jj] = np.nan
        for r in range(d):
            final[i, r] = np.nan
        return True
    return False


@_jit
def _closed_loop_all_serial(P, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ko, ks,
                            has_noise, noise, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, Pn, smc, lim,
                            bounds, t, stride, nsteps, pos, torque, final, when, bad):
    n = x0.shape[0]
    for i in range(n):
        bad[i] = _patient(i, P, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ko, ks,
                          has_noise, noise, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, Pn, smc, lim,
                          bounds, t, stride, nsteps, pos, torque, final, when)


@_pjit
def _closed_loop_all_parallel(P, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ko, ks,
                              has_noise, noise, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, Pn, smc, lim,
                              bounds, t, stride, nsteps, pos, torque, final, when, bad):
    n = x0.shape[0]
    for i in numba.prange(n):
        bad[i] = _patient(i, P, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ko, ks,
                          has_noise, noise, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, Pn, smc, lim,
                          bounds, t, stride, nsteps, pos, torque, final, when)


#: ``{(name, parallel): dispatcher}``
KERNELS = {
    ("closed_loop", False): _closed_loop_all_serial,
    ("closed_loop", True): _closed_loop_all_parallel,
}
