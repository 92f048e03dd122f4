"""numba versions of the kernels of :mod:`armctl.kernels` (imported only when numba is).

Not public: call the wrappers in :mod:`armctl.kernels`. Every inner function
is compiled with ``cache=True``; each outer loop exists twice, serial and
parallel over patients (``prange``), with the same per-patient code, so the
two give bit-identical results.
"""

import math

import numba
import numpy as np

from .arms import arm_model

__all__ = ["KERNELS"]

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
_pjit = numba.njit(cache=True, error_model="numpy", nogil=True, parallel=True)
# Small expressions called per sample: inlined at the numba level (no call).
_ijit = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")

# The thesis model's generated equations (armctl/_generated/thesis.py), compiled
# with inline="always" by ArmModel.compiled: the one source of the equations here.
_ARM = arm_model("thesis")
_generated_accelerations = _ARM.compiled("accelerations")
_generated_torque = _ARM.compiled("actuated_torque")
# The entries of x (positions, then rates) and of q̈ it reads: only those are formed.
_TORQUE_X = _ARM.equations.ACTUATED_TORQUE_X
_TORQUE_QDD = _ARM.equations.ACTUATED_TORQUE_QDD


@_ijit
def _accelerations(x, P, z0, T, out):
    """``out = q̈`` [m/s², rad/s²] of one patient (ż0 = 0): the generated accelerations."""
    _generated_accelerations(x, T, z0, 0.0, P, out)


@_jit
def _acc_minus_linear(x, P, z0, T, Alow, out):
    """``out = accelerations(x) − Alow @ x`` for one patient (the open loop's remainder).

    Each row of ``Alow @ x`` summed in column order (as ``numpy.einsum``).
    """
    _accelerations(x, P, z0, T, out)
    for r in range(5):
        acc = 0.0
        for j in range(10):
            acc += Alow[r, j] * x[j]
        out[r] -= acc


@_jit
def _patient_etdrk4(i, P, z0, x0, T, eX2, p1h, Gend, Gd, Alow, bounds, t, stride, substeps,
                    nsteps, out, when):
    """Integrate patient i; write ``out[i]`` (nout, nt) and ``when[i]``; True if diverged."""
    nt = out.shape[2]
    nout = out.shape[1]
    nint = nt - 1
    x = np.empty(10)
    for r in range(10):
        x[r] = x0[i, r]
    Nu = np.empty(5)
    Na = np.empty(5)
    Nb = np.empty(5)
    Nc = np.empty(5)
    Eu = np.empty(10)
    a = np.empty(10)
    b = np.empty(10)
    cc = np.empty(10)
    v = np.empty(25)
    xn = np.empty(10)
    Pi = P[i]
    zi = z0[i]
    Ai = Alow[i]
    E = eX2[i]
    Ph = p1h[i]
    # The end-of-step weights and the interior dense-output weights of every
    # fraction as the columns of one matrix: a step's end state and outputs in
    # one pass whose inner loop runs over 10 + nout·(stride − 1) independent
    # sums (SIMD lanes), each summed in the order of a row-by-row product.
    nin = (stride - 1) * nout             # 0 with substeps > 1 (stride is then 1)
    nall = nin + 10
    GI = np.empty((25, nall))
    for sidx in range(stride - 1):
        for r in range(nout):
            for q in range(25):
                GI[q, sidx * nout + r] = Gd[i, sidx, r, q]
    for r in range(10):
        for q in range(25):
            GI[q, nin + r] = Gend[i, r, q]
    dall = np.empty(nall)
    # Initial sample: the same check as every other.
    first = -1
    finite = True
    for r in range(10):
        if not math.isfinite(x[r]):
            finite = False
    if not finite:
        first = 0
    else:
        for r in range(5):
            if abs(x[r]) > bounds[r]:
                first = 0
    if first < 0:
        for r in range(nout):
            out[i, r, 0] = x[r]
    j = 0
    step = 0
    while first < 0 and step < nsteps:
        k = 2 * step
        _acc_minus_linear(x, Pi, zi, T[i, k], Ai, Nu)
        for r in range(10):
            s1 = 0.0
            for q in range(10):
                s1 += E[r, q] * x[q]
            Eu[r] = s1
            s2 = 0.0
            for q in range(5):
                s2 += Ph[r, q] * Nu[q]
            a[r] = s1 + s2
        _acc_minus_linear(a, Pi, zi, T[i, k + 1], Ai, Na)
        for r in range(10):
            s2 = 0.0
            for q in range(5):
                s2 += Ph[r, q] * Na[q]
            b[r] = Eu[r] + s2
        _acc_minus_linear(b, Pi, zi, T[i, k + 1], Ai, Nb)
        for r in range(10):
            s1 = 0.0
            for q in range(10):
                s1 += E[r, q] * a[q]
            s2 = 0.0
            for q in range(5):
                s2 += Ph[r, q] * (2.0 * Nb[q] - Nu[q])
            cc[r] = s1 + s2
        _acc_minus_linear(cc, Pi, zi, T[i, k + 2], Ai, Nc)
        for r in range(10):
            v[r] = x[r]
        for r in range(5):
            v[10 + r] = Nu[r]
            v[15 + r] = Na[r] + Nb[r]
            v[20 + r] = Nc[r]
        for kk in range(nall):
            dall[kk] = 0.0
        for q in range(25):
            vq = v[q]
            for kk in range(nall):
                dall[kk] += GI[q, kk] * vq
        for r in range(10):
            xn[r] = dall[nin + r]
        end_finite = True
        for r in range(10):
            if not math.isfinite(xn[r]):
                end_finite = False
        if substeps > 1:
            if (step + 1) % substeps == 0:
                j += 1
                bad = not end_finite
                if not bad:
                    for r in range(5):
                        if abs(xn[r]) > bounds[r]:
                            bad = True
                if bad:
                    first = j
                else:
                    for r in range(nout):
                        out[i, r, j] = xn[r]
        else:
            m = min(stride, nint - j)
            for sidx in range(m):
                jj = j + 1 + sidx
                if sidx == stride - 1:
                    for r in range(nout):
                        out[i, r, jj] = xn[r]
                else:
                    for r in range(nout):
                        out[i, r, jj] = dall[sidx * nout + r]
                bad = sidx == m - 1 and not end_finite
                for r in range(5):
                    y = out[i, r, jj]
                    if not math.isfinite(y) or abs(y) > bounds[r]:
                        bad = True
                if bad:
                    first = jj
                    break
            j += m
        for r in range(10):
            x[r] = xn[r]
        step += 1
    if first >= 0:
        when[i] = t[first]
        for jj in range(first, nt):
            for r in range(nout):
                out[i, r, jj] = np.nan
        return True
    return False





@_ijit
def _row5_two(Pn, P, xs, a):
    """Actuated-row torques (row 5 of eq. 3.43) [N·m] with the nominal (Pn) and the
    patient (P) parameters at the state ``xs`` (10,) and accelerations ``a`` (5,)."""
    return _generated_torque(xs, a, 0.0, 0.0, Pn), _generated_torque(xs, a, 0.0, 0.0, P)


@_jit
def _row5_pair(Pn, P, q, qd, qdd, applied, needed):
    """Row-5 torques of eq. (3.43) along (q, q̇, q̈) for the nominal and the patient params."""
    nt = q.shape[1]
    nq = q.shape[0]
    xs = np.zeros(2 * nq)
    a = np.zeros(nq)
    for k in range(nt):
        for r in _TORQUE_X:
            xs[r] = q[r, k] if r < nq else qd[r - nq, k]
        for r in _TORQUE_QDD:
            a[r] = qdd[r, k]
        applied[k], needed[k] = _row5_two(Pn, P, xs, a)


@_ijit
def _unit_value(final, delta, C, order, r, k):
    """``final[r] · C[order, 0, r, k] + delta[r] · C[order, 1, r, k]``: one reference value.

    The products and sum of ``armctl.trajectory._unit_combination`` for one
    element (``C`` as in :func:`_reference_torques_patient`); the one copy of
    that expression in compiled code (open and closed loop).
    """
    return final[r] * C[order, 0, r, k] + delta[r] * C[order, 1, r, k]


@_ijit
def _row5_one(R, xs, a):
    """Actuated-row torque (row 5 of eq. 3.43) [N·m] with the parameters R."""
    return _generated_torque(xs, a, 0.0, 0.0, R)


@_jit
def _reference_torques_patient(Pn, P, final, delta, C, position, applied, needed):
    """References ``final · c + delta · s`` (one arm) and its two row-5 torques.

    ``C`` (3, 2, 5, nt): the unit curves of positions, rates and accelerations
    (:meth:`armctl.ReferenceBatch.unit_curves`); the same products and sum as
    ``armctl.trajectory._unit_combination``.
    """
    nt = C.shape[3]
    nq = C.shape[2]
    xs = np.zeros(2 * nq)
    a = np.zeros(nq)
    for k in range(nt):
        for d in range(nq):
            position[d, k] = _unit_value(final, delta, C, 0, d, k)
        for r in _TORQUE_X:
            xs[r] = position[r, k] if r < nq else _unit_value(final, delta, C, 1, r - nq, k)
        for r in _TORQUE_QDD:
            a[r] = _unit_value(final, delta, C, 2, r, k)
        applied[k], needed[k] = _row5_two(Pn, P, xs, a)


@_jit
def _settle_over(e, t, band):
    """Settling time [s], overshoot [%] and peak ``|e|`` of one signal (see error_statistics).

    Two passes: forward for the largest ``|e|`` and the largest deviation
    ``|e − e[-1]|`` (its first index k), backward for the last sample outside
    the band and the largest crossing ``−sign(d_k) d_j`` for j ≥ k.
    """
    nt = e.shape[0]
    ef = e[nt - 1]
    peak = 0.0
    kpk = 0
    dk = 0.0
    mx = 0.0
    for k in range(nt):
        ae = abs(e[k])
        if ae > mx:
            mx = ae
        d = e[k] - ef
        ad = abs(d)
        if ad > peak:
            peak = ad
            kpk = k
            dk = d
    # settling: last index outside band*peak (the final sample never is)
    lim = band * peak
    sg = 1.0 if dk > 0 else -1.0
    last = -1
    cross = 0.0
    for k in range(nt - 1, -1, -1):
        if last < 0 and k < nt - 1 and abs(e[k] - ef) > lim:
            last = k
            if k < kpk:
                break
        if k >= kpk:
            y = -sg * (e[k] - ef)
            if y > cross:
                cross = y
        elif last >= 0:
            break
    if last < 0:
        ts = t[0]
    else:
        ts = t[min(last + 1, nt - 1)]
    ov = 100.0 * cross / peak if peak > 0 else 0.0
    return ts, ov, mx


@_jit
def _stats_patient(sim, ref, terr, t, band, final, settle, over, peak_err):
    nt = sim.shape[1]
    e = np.empty(nt)
    for r in range(5):
        for k in range(nt):
            e[k] = sim[r, k] - ref[r, k]
        final[r] = e[nt - 1]
        settle[r], over[r], peak_err[r] = _settle_over(e, t, band)
    final[5] = terr[nt - 1]
    settle[5], over[5], peak_err[5] = _settle_over(terr, t, band)


@_jit
def _jacobian_patient(i, P, z0, x, T, h, A):
    """Rows 5: of patient i's central-difference Jacobian ``A[i]`` (10, 10).

    The arithmetic of :func:`armctl.nonlinear.numerical_jacobian` on
    :func:`armctl.nonlinear.accelerations` (``x ± h e_j``, the other
    coordinates ``+ 0``, then ``(f₊ − f₋) / 2h``), so the result is the numpy
    Jacobian's to the last bit.
    """
    xp = np.empty(10)
    xm = np.empty(10)
    fp = np.empty(5)
    fm = np.empty(5)
    Pi = P[i]
    for j in range(10):
        for r in range(10):
            xp[r] = x[i, r] + 0.0
            xm[r] = x[i, r] - 0.0
        xp[j] = x[i, j] + h
        xm[j] = x[i, j] - h
        _accelerations(xp, Pi, z0[i], T[i], fp)
        _accelerations(xm, Pi, z0[i], T[i], fm)
        for r in range(5):
            A[i, 5 + r, j] = (fp[r] - fm[r]) / (2.0 * h)


@_jit
def _jacobian_all_serial(P, z0, x, T, h, A):
    for i in range(x.shape[0]):
        _jacobian_patient(i, P, z0, x, T, h, A)


@_pjit
def _jacobian_all_parallel(P, z0, x, T, h, A):
    for i in numba.prange(x.shape[0]):
        _jacobian_patient(i, P, z0, x, T, h, A)


@_jit
def _etdrk4_all_serial(P, z0, x0, T, eX2, p1h, Gend, Gd, Alow, bounds, t, stride,
                       substeps, nsteps, out, when, bad):
    n = x0.shape[0]
    for i in range(n):
        bad[i] = _patient_etdrk4(i, P, z0, x0, T, eX2, p1h, Gend, Gd, Alow, bounds, t, stride,
                                 substeps, nsteps, out, when)


@_pjit
def _etdrk4_all_parallel(P, z0, x0, T, eX2, p1h, Gend, Gd, Alow, bounds, t, stride,
                         substeps, nsteps, out, when, bad):
    n = x0.shape[0]
    for i in numba.prange(n):
        bad[i] = _patient_etdrk4(i, P, z0, x0, T, eX2, p1h, Gend, Gd, Alow, bounds, t, stride,
                                 substeps, nsteps, out, when)


@_jit
def _row5_all_serial(Pn, P, q, qd, qdd, applied, needed):
    n = q.shape[0]
    for i in range(n):
        _row5_pair(Pn, P[i], q[i], qd[i], qdd[i], applied[i], needed[i])


@_pjit
def _row5_all_parallel(Pn, P, q, qd, qdd, applied, needed):
    n = q.shape[0]
    for i in numba.prange(n):
        _row5_pair(Pn, P[i], q[i], qd[i], qdd[i], applied[i], needed[i])


@_jit
def _reftorque_all_serial(Pn, P, final, delta, C, position, applied, needed):
    n = P.shape[0]
    for i in range(n):
        _reference_torques_patient(Pn, P[i], final[i], delta[i], C, position[i], applied[i],
                                   needed[i])


@_pjit
def _reftorque_all_parallel(Pn, P, final, delta, C, position, applied, needed):
    n = P.shape[0]
    for i in numba.prange(n):
        _reference_torques_patient(Pn, P[i], final[i], delta[i], C, position[i], applied[i],
                                   needed[i])


@_jit
def _stats_all_serial(sim, ref, terr, t, band, ok, final, settle, over, peak_err):
    n = sim.shape[0]
    for i in range(n):
        if ok[i]:
            _stats_patient(sim[i], ref[i], terr[i], t, band, final[i], settle[i], over[i],
                           peak_err[i])


@_pjit
def _stats_all_parallel(sim, ref, terr, t, band, ok, final, settle, over, peak_err):
    n = sim.shape[0]
    for i in numba.prange(n):
        if ok[i]:
            _stats_patient(sim[i], ref[i], terr[i], t, band, final[i], settle[i], over[i],
                           peak_err[i])


@_jit
def _real_rows(f, X, partner, out):
    """``out[c, p, j] = Re f[p, j] X[c, p, j] + Im f[p, j] X[c, p, partner[p, j]]``.

    The rows of ``F X`` for the real block-diagonal F of
    :func:`armctl.integrators._real_eigenbasis` (``X`` in the (columns,
    patients, d) layout of ``armctl.integrators._coefficients_eig``): the
    products and the sum of its numpy expression, one rounding each, so the
    same numbers to the last bit, in one pass and without the gathered copy.
    """
    C, n, d = X.shape
    for c in range(C):
        for p in range(n):
            for j in range(d):
                out[c, p, j] = f[p, j].real * X[c, p, j] + f[p, j].imag * X[c, p, partner[p, j]]


@_jit
def _real_cols(f, W, partner, out):
    """``out[p, r, j] = W[p, r, j] Re f[p, j] − W[p, r, partner[p, j]] Im f[p, j]``.

    The columns of ``W F`` (a few rows W of V_r, F as in :func:`_real_rows`),
    the numpy expression's products and difference to the last bit.
    """
    n, R, d = W.shape
    for p in range(n):
        for r in range(R):
            for j in range(d):
                out[p, r, j] = W[p, r, j] * f[p, j].real - W[p, r, partner[p, j]] * f[p, j].imag


#: ``{(name, parallel): dispatcher}``. The ``real_*`` scalings run inside the
#: threads of ``armctl._threads.map_blocks`` (one block of patients each), so
#: both entries are the serial loop.
KERNELS = {
    ("real_rows", False): _real_rows,
    ("real_rows", True): _real_rows,
    ("real_cols", False): _real_cols,
    ("real_cols", True): _real_cols,
    ("jacobian", False): _jacobian_all_serial,
    ("jacobian", True): _jacobian_all_parallel,
    ("etdrk4", False): _etdrk4_all_serial,
    ("etdrk4", True): _etdrk4_all_parallel,
    ("row5", False): _row5_all_serial,
    ("row5", True): _row5_all_parallel,
    ("reftorque", False): _reftorque_all_serial,
    ("reftorque", True): _reftorque_all_parallel,
    ("stats", False): _stats_all_serial,
    ("stats", True): _stats_all_parallel,
}
