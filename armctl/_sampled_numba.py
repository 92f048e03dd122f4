"""numba kernel of the sampled-data loop of :mod:`armctl.sampled.simulate` (imported with numba).

Not public: :func:`armctl.sampled.simulate_sampled_batch` calls it
(``backend="numba"``) through :func:`armctl.kernels.compiled_kernel`, with
the pattern of :mod:`armctl._closedloop_numba`: one outer loop over the
patients ``lo:hi`` (blocks on threads, :func:`armctl.kernels.patient_blocks`),
``cache=True``, ``nogil``, the model's equations as compiled callbacks.

It runs what the numpy path runs on the whole batch, on lanes of ``LANES``
patients at a time (the innermost loops run over the lanes, contiguous in
memory, so they run in SIMD lanes and a lane's coefficients stay in cache): at
each sample the readings (encoder rounding, noise), the discrete law of
:class:`armctl.sampled.SampledController` and the delay line; between the
samples the ETDRK4 steps of :func:`armctl.integrators.etdrk4_step` on the arm
and the actuator ``X = [x; T]`` with the held command. Every sum runs in the
numpy path's column order; the numbers are the numpy path's to rounding (its
law sums by BLAS, the kernel in sequence).
"""

import math

import numpy as np

from ._closedloop_numba import _jit, _loop, _saturate

#: Patients integrated side by side (a multiple of the SIMD width).
LANES = 32

__all__ = ["KERNELS"]


@_loop
def _lanes_matvec(MT, b, X, out):
    """``out[:, w] = M_i X[:, w]`` for every lane w of block b (patient ``i = b·LANES + w``),
    from ``MT[b, q, r, w] = M_i[r, q]`` (each block's matrices contiguous)."""
    nr, W = out.shape
    for r in range(nr):
        for w in range(W):
            out[r, w] = 0.0
    for q in range(X.shape[0]):
        for r in range(nr):
            for w in range(W):
                out[r, w] += MT[b, q, r, w] * X[q, w]


@_loop
def _remainder(fns, X, P, b, held, act, AlT, xv, fv, out):
    """``out = F(X) − Alow X`` per lane: the accelerations and the actuator's rate, less
    their linear part (``AlT`` as ``MT`` of :func:`_lanes_matvec`; ``act = (τ, rate
    limit)`` [s, N·m/s], the limit ``inf`` when there is none)."""
    d, W = X.shape
    nq = (d - 1) // 2
    for w in range(W):
        for r in range(d):
            xv[r] = X[r, w]
        fns[0](xv, xv[2 * nq], 0.0, 0.0, P[b * LANES + w], fv)
        for r in range(nq):
            out[r, w] = fv[r]
        out[nq, w] = _saturate((held[w] - xv[2 * nq]) / act[0], act[1])
    for q in range(d):
        for r in range(out.shape[0]):
            for w in range(W):
                out[r, w] -= AlT[b, q, r, w] * X[q, w]


@_loop
def _step(fns, P, b, held, act, coef, XS, NS, V, T1, T2, xv, fv):
    """One ETDRK4 step of the lanes ``XS[0]`` (stages in XS and NS; ``V`` the stacked
    stage vector) to ``XS[0]``."""
    ET, PhT, GT, AlT = coef
    x, a, bb, c = XS[0], XS[1], XS[2], XS[3]
    Nu, Na, Nb, Nc = NS[0], NS[1], NS[2], NS[3]
    d, W = x.shape
    m = Nu.shape[0]
    _remainder(fns, x, P, b, held, act, AlT, xv, fv, Nu)
    _lanes_matvec(ET, b, x, T1)
    _lanes_matvec(PhT, b, Nu, T2)
    for r in range(d):
        for w in range(W):
            a[r, w] = T1[r, w] + T2[r, w]
    _remainder(fns, a, P, b, held, act, AlT, xv, fv, Na)
    _lanes_matvec(PhT, b, Na, T2)
    for r in range(d):
        for w in range(W):
            bb[r, w] = T1[r, w] + T2[r, w]
    _remainder(fns, bb, P, b, held, act, AlT, xv, fv, Nb)
    _lanes_matvec(ET, b, a, T1)
    for q in range(m):
        for w in range(W):
            Nc[q, w] = 2.0 * Nb[q, w] - Nu[q, w]
    _lanes_matvec(PhT, b, Nc, T2)
    for r in range(d):
        for w in range(W):
            c[r, w] = T1[r, w] + T2[r, w]
    _remainder(fns, c, P, b, held, act, AlT, xv, fv, Nc)
    for r in range(d):
        for w in range(W):
            V[r, w] = x[r, w]
    for q in range(m):
        for w in range(W):
            V[d + q, w] = Nu[q, w]
            V[d + m + q, w] = Na[q, w] + Nb[q, w]
            V[d + 2 * m + q, w] = Nc[q, w]
    _lanes_matvec(GT, b, V, x)


@_loop
def _law(law, xi, e, xn):
    """The law's saturated command [N·m]; ``xn`` the next controller state (see module doc)."""
    Ak, Bk, Ck, Dk, Bu, Baw, Cs, Ds, sw = law
    eta, phi, lim = sw[0], sw[1], sw[2]
    nc, mi = xi.size, e.size
    ul = 0.0
    for q in range(nc):
        ul += Ck[q] * xi[q]
    for j in range(mi):
        ul += Dk[j] * e[j]
    u = ul
    if eta != 0.0:
        s = 0.0
        for q in range(nc):
            s += Cs[q] * xi[q]
        for j in range(mi):
            s += Ds[j] * e[j]
        if phi > 0.0:
            g = _saturate(s / phi, 1.0)
        else:
            g = np.sign(s)
        u = ul - eta * g
    us = _saturate(u, lim)
    for r in range(nc):
        acc = 0.0
        for q in range(nc):
            acc += Ak[r, q] * xi[q]
        for j in range(mi):
            acc += Bk[r, j] * e[j]
        xn[r] = acc + Bu[r] * (us - ul) + Baw[r] * (us - u)
    return us


@_jit
def _sampled_all(lo, hi, fns, P, X0, coef, law, plant, noise, substeps, outs):
    """Simulate the blocks ``lo:hi`` of ``LANES`` patients over the samples; write their
    patients' rows of ``outs`` (every block full: the caller pads the patients).

    ``coef = (ET, PhT, GT, AlT)``: ``e^{hA/2}``, the half-step φ1 weight, the
    end-of-step weights and the remainder's linear rows, each as ``MT`` of
    :func:`_lanes_matvec`; ``X0`` (d, n); ``plant = (idx, setpoint, ia,
    theta_eq, step, delay, act)``: measured state indices, their setpoint, the
    actuated coordinate's state index and its setpoint [rad], the encoder step
    [rad] (reading 0 is the encoder's), the delay [samples] and ``act`` of
    :func:`_remainder`; ``noise`` (n, K, m) or (0, 0, 0) for exact readings;
    ``outs = (theta_error, torque, command, when)``, ``when[i]`` the first
    sample out of bounds (K + 1 if none; the rows NaN from then on).
    """
    idx, setpoint, ia, theta_eq, qstep, delay, act = plant
    terr, torque, command, when = outs
    K = command.shape[1] - 1
    d, m, mi, nc = X0.shape[0], coef[1].shape[1], idx.size, law[0].shape[0]
    nq = (d - 1) // 2
    xv = np.empty(d)
    fv = np.empty(m)
    e = np.empty(mi)
    xn = np.empty(nc)
    W = LANES
    XS = np.empty((4, d, W))
    NS = np.empty((4, m, W))
    V = np.empty((d + 3 * m, W))
    T1 = np.empty((d, W))
    T2 = np.empty((d, W))
    xi = np.empty((W, nc))
    line = np.empty((W, max(delay, 1)))
    held = np.empty(W)
    x = XS[0]
    for b in range(lo, hi):
        i0 = b * W
        for w in range(W):
            for r in range(d):
                x[r, w] = X0[r, i0 + w]
            for q in range(nc):
                xi[w, q] = 0.0
            for q in range(line.shape[1]):
                line[w, q] = 0.0
        for k in range(K + 1):
            for w in range(W):
                i = i0 + w
                if when[i] <= K:           # diverged: zero, to keep the arithmetic finite
                    for r in range(d):
                        x[r, w] = 0.0
                    held[w] = 0.0
                    continue
                terr[i, k] = x[ia, w] - theta_eq
                bad = not math.isfinite(terr[i, k]) or abs(terr[i, k]) > math.pi / 2
                for r in range(d):
                    bad = bad or not math.isfinite(x[r, w])
                if bad:
                    when[i] = k
                    for kk in range(k, K + 1):
                        terr[i, kk] = np.nan
                        torque[i, kk] = np.nan
                        command[i, kk] = np.nan
                    for r in range(d):
                        x[r, w] = 0.0
                    held[w] = 0.0
                    continue
                torque[i, k] = x[2 * nq, w]
                if k == K:
                    command[i, k] = np.nan
                    continue
                for j in range(mi):
                    y = x[idx[j], w]
                    if noise.shape[0] > 0:       # the sensors (else exact readings)
                        y = y + noise[i, k, j]
                        if j == 0:
                            y = qstep * np.rint(y / qstep)
                    e[j] = y - setpoint[j]
                u = _law(law, xi[w], e, xn)
                for q in range(nc):
                    xi[w, q] = xn[q]
                command[i, k] = u
                held[w] = u
                if delay > 0:
                    held[w] = line[w, k % delay]
                    line[w, k % delay] = u
            if k == K:
                break
            for _ in range(substeps):
                _step(fns, P, b, held, act, coef, XS, NS, V, T1, T2, xv, fv)


#: ``{name: dispatcher}`` (patients ``lo:hi`` first, as in :mod:`armctl._kernels_numba`)
KERNELS = {"sampled": _sampled_all}
