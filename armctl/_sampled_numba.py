"""numba kernel of the sampled-data loop of :mod:`armctl.sampled.simulate` (imported with numba).

Not public: :func:`armctl.sampled.simulate_sampled_batch` calls it
(``backend="numba"``) through :func:`armctl.kernels.compiled_kernel`, with
the pattern of :mod:`armctl._closedloop_numba`: one outer loop over the
patients ``lo:hi`` (blocks on threads, :func:`armctl.kernels.patient_blocks`),
``cache=True``, ``nogil``, the model's equations as compiled callbacks.

One patient at a time it runs what the numpy path runs on the whole batch:
at each sample the readings (encoder rounding, noise), the discrete law of
:class:`armctl.sampled.SampledController` and the delay line; between the
samples the ETDRK4 steps of :func:`armctl.integrators.etdrk4_step` on the arm
and the actuator ``X = [x; T]`` with the held command. The numbers are the
numpy path's to rounding (its law sums by BLAS, the kernel in sequence).
"""

import math

import numpy as np

from ._closedloop_numba import _jit, _matvec, _saturate

# Called, not inlined (inlining multiplies the compile time, not the speed).
_mv = _jit(_matvec.py_func)

__all__ = ["KERNELS"]


@_jit
def _remainder(fns, X, Pi, held, act, Alow, out):
    """``out = F(X) − Alow X``: the accelerations and the actuator's rate, less their linear part.

    ``act = (τ, rate limit)`` [s, N·m/s] (the limit ``inf`` when there is none).
    """
    nq = (X.size - 1) // 2
    T = X[2 * nq]
    fns[0](X, T, 0.0, 0.0, Pi, out)
    rate = (held - T) / act[0]
    out[nq] = _saturate(rate, act[1])
    for r in range(out.size):
        s = 0.0
        for q in range(X.size):
            s += Alow[r, q] * X[q]
        out[r] = out[r] - s


@_jit
def _step(fns, Pi, held, act, Alow, ET, PhT, GT, XS, NS, v, t1, t2):
    """One ETDRK4 step of ``XS[0]`` (stages in the rows of XS and NS) to ``XS[0]``."""
    x, a, b, c = XS[0], XS[1], XS[2], XS[3]
    Nu, Na, Nb, Nc = NS[0], NS[1], NS[2], NS[3]
    d, m = x.size, Nu.size
    _remainder(fns, x, Pi, held, act, Alow, Nu)
    _mv(ET, x, t1)
    _mv(PhT, Nu, t2)
    for r in range(d):
        a[r] = t1[r] + t2[r]
    _remainder(fns, a, Pi, held, act, Alow, Na)
    _mv(PhT, Na, t2)
    for r in range(d):
        b[r] = t1[r] + t2[r]
    _remainder(fns, b, Pi, held, act, Alow, Nb)
    _mv(ET, a, t1)
    for q in range(m):
        Nc[q] = 2.0 * Nb[q] - Nu[q]
    _mv(PhT, Nc, t2)
    for r in range(d):
        c[r] = t1[r] + t2[r]
    _remainder(fns, c, Pi, held, act, Alow, Nc)
    for r in range(d):
        v[r] = x[r]
    for q in range(m):
        v[d + q] = Nu[q]
        v[d + m + q] = Na[q] + Nb[q]
        v[d + 2 * m + q] = Nc[q]
    _mv(GT, v, x)


@_jit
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
    """Simulate patients ``lo:hi`` over the samples; write their rows of ``outs``.

    ``coef = (eX2, p1h, Gend, Alow)`` patient-first; ``plant = (idx, setpoint,
    ia, theta_eq, step, delay, act)``: measured state indices, their setpoint,
    the actuated coordinate's state index and its setpoint [rad], the encoder
    step [rad] (reading 0 is the encoder's), the delay [samples] and
    ``act`` of :func:`_remainder`; ``noise`` (n, K, m) or (0, 0, 0) for exact
    readings; ``outs = (theta_error, torque, command, when)``, ``when[i]`` the
    first sample out of bounds (K + 1 if none; NaN in the rows from then on).
    """
    eX2, p1h, Gend, Alow = coef
    idx, setpoint, ia, theta_eq, qstep, delay, act = plant
    terr, torque, command, when = outs
    K = command.shape[1] - 1
    d, m, mi = X0.shape[1], p1h.shape[2], idx.size
    nq = (d - 1) // 2
    XS = np.empty((4, d))
    NS = np.empty((4, m))
    v = np.empty(d + 3 * m)
    t1 = np.empty(d)
    t2 = np.empty(d)
    e = np.empty(mi)
    xi = np.empty(law[0].shape[0])
    xn = np.empty(xi.size)
    line = np.empty(max(delay, 1))
    x = XS[0]
    for i in range(lo, hi):
        ET = np.ascontiguousarray(eX2[i].T)
        PhT = np.ascontiguousarray(p1h[i].T)
        GT = np.ascontiguousarray(Gend[i].T)
        for r in range(d):
            x[r] = X0[i, r]
        for q in range(xi.size):
            xi[q] = 0.0
        for q in range(line.size):
            line[q] = 0.0
        for k in range(K + 1):
            terr[i, k] = x[ia] - theta_eq
            if not (math.isfinite(terr[i, k]) and abs(terr[i, k]) <= math.pi / 2):
                when[i] = k
                for kk in range(k, K + 1):
                    terr[i, kk] = np.nan
                    torque[i, kk] = np.nan
                    command[i, kk] = np.nan
                break
            torque[i, k] = x[2 * nq]
            if k == K:
                command[i, k] = np.nan
                break
            for j in range(mi):
                y = x[idx[j]]
                if noise.shape[0] > 0:       # the sensors (else exact readings)
                    y = y + noise[i, k, j]
                    if j == 0:
                        y = qstep * np.rint(y / qstep)
                e[j] = y - setpoint[j]
            u = _law(law, xi, e, xn)
            for q in range(xi.size):
                xi[q] = xn[q]
            command[i, k] = u
            held = u
            if delay > 0:
                held = line[k % delay]
                line[k % delay] = u
            for _ in range(substeps):
                _step(fns, P[i], held, act, Alow[i], ET, PhT, GT, XS, NS, v, t1, t2)
            for r in range(d):
                if not math.isfinite(x[r]):
                    x[ia] = np.nan


#: ``{name: dispatcher}`` (patients ``lo:hi`` first, as in :mod:`armctl._kernels_numba`)
KERNELS = {"sampled": _sampled_all}
