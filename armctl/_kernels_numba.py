"""numba versions of the kernels of :mod:`armctl.kernels` (imported only when numba is).

Not public: call the wrappers in :mod:`armctl.kernels`. Every function is
compiled with ``cache=True`` and releases the GIL (``nogil``); each outer loop
runs the patients ``lo:hi``, and :func:`armctl.kernels.patient_blocks` runs
blocks of patients on threads, so a patient's numbers do not depend on the
thread count.
"""


import numba
import numpy as np

from .arms import arm_model

__all__ = ["KERNELS"]

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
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
def _jacobian_all(lo, hi, P, z0, x, T, h, A):
    for i in range(lo, hi):
        _jacobian_patient(i, P, z0, x, T, h, A)


@_jit
def _row5_all(lo, hi, Pn, P, q, qd, qdd, applied, needed):
    for i in range(lo, hi):
        _row5_pair(Pn, P[i], q[i], qd[i], qdd[i], applied[i], needed[i])


@_jit
def _reftorque_all(lo, hi, Pn, P, final, delta, C, position, applied, needed):
    for i in range(lo, hi):
        _reference_torques_patient(Pn, P[i], final[i], delta[i], C, position[i], applied[i],
                                   needed[i])


@_jit
def _stats_all(lo, hi, sim, ref, terr, t, band, ok, final, settle, over, peak_err):
    for i in range(lo, hi):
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


#: ``{name: dispatcher}``. The patient loops take the patients ``lo:hi`` first
#: (:func:`armctl.kernels.patient_blocks` runs blocks of them on threads); the
#: ``real_*`` scalings run inside the blocks of ``armctl._threads.map_blocks``.
KERNELS = {
    "real_rows": _real_rows,
    "real_cols": _real_cols,
    "jacobian": _jacobian_all,
    "row5": _row5_all,
    "reftorque": _reftorque_all,
    "stats": _stats_all,
}
