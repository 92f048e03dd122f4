"""numba versions of the kernels of :mod:`armctl.kernels` (imported only when numba is).

Not public: call the wrappers in :mod:`armctl.kernels`. Every function is
compiled with ``cache=True`` and releases the GIL (``nogil``); each outer loop
runs the patients ``lo:hi``, and :func:`armctl.kernels.patient_blocks` runs
blocks of patients on threads, so a patient's numbers do not depend on the
thread count.
"""

import numba
import numpy as np
from numba import types

__all__ = ["KERNELS", "model_functions"]

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
# Small expressions called per sample: inlined at the numba level (no call).
_ijit = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")

_F = types.float64
_V = types.Array(_F, 1, "C")
#: Signatures of the generated functions the kernels call (one patient, C arrays).
_SIGNATURES = {
    "accelerations": types.void(_V, _F, _F, _F, _V, _V),
    "actuated_torque": _F(_V, _V, _F, _F, _V),
    "actuated_inertia": _F(_V, _V),
    "actuated_bias": _F(_V, _F, _F, _V),
}
_FUNCTIONS = {}


def model_functions(model):
    """The generated ``(accelerations, actuated_torque, actuated_inertia, actuated_bias)``
    of ``model`` as compiled C callbacks (``numba.cfunc``, cached).

    The kernels take them as arguments of a first-class function type: one
    compiled kernel serves every arm model (the DOF count comes from the
    arrays' shapes), and each model's equations are compiled once, not
    inlined into every kernel.
    """
    if model.name not in _FUNCTIONS:
        _FUNCTIONS[model.name] = tuple(
            numba.cfunc(sig, cache=True, error_model="numpy")(getattr(model.equations, name))
            for name, sig in _SIGNATURES.items())
    return _FUNCTIONS[model.name]


@_ijit
def _unit_value(final, delta, C, order, r, k):
    """``final[r] · C[order, 0, r, k] + delta[r] · C[order, 1, r, k]``: one reference value.

    The products and sum of ``armctl.trajectory._unit_combination`` for one
    element (``C`` as in :func:`_reference_torques_patient`); the one copy of
    that expression in compiled code.
    """
    return final[r] * C[order, 0, r, k] + delta[r] * C[order, 1, r, k]


@_ijit
def _reference_torques_patient(fns, Pn, P, final, delta, C, position, velocity, applied,
                               needed):
    """References ``final · c + delta · s`` (one arm) and the actuated-row torques along them.

    ``C`` (3, 2, nq, nt): the unit curves of positions, rates and accelerations
    (:meth:`armctl.ReferenceBatch.unit_curves`); the same products and sum as
    ``armctl.trajectory._unit_combination``. Fills ``position`` (nq, nt),
    ``velocity`` (nq, nt; skipped when empty), ``applied`` (nt,) with the nominal
    parameters ``Pn`` and ``needed`` (nt,; skipped when empty) with the
    patient's ``P`` (eq. 4.19).
    """
    nt = C.shape[3]
    nq = C.shape[2]
    rates = velocity.shape[0] > 0
    own = needed.shape[0] > 0
    torque = fns[1]
    xs = np.zeros(2 * nq)
    a = np.zeros(nq)
    for k in range(nt):
        for d in range(nq):
            position[d, k] = _unit_value(final, delta, C, 0, d, k)
            xs[d] = position[d, k]
            xs[nq + d] = _unit_value(final, delta, C, 1, d, k)
            if rates:
                velocity[d, k] = xs[nq + d]
            a[d] = _unit_value(final, delta, C, 2, d, k)
        applied[k] = torque(xs, a, 0.0, 0.0, Pn)
        if own:
            needed[k] = torque(xs, a, 0.0, 0.0, P)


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


@_ijit
def _stats_patient(sim, ref, terr, t, band, final, settle, over, peak_err):
    nq, nt = sim.shape
    e = np.empty(nt)
    for r in range(nq):
        for k in range(nt):
            e[k] = sim[r, k] - ref[r, k]
        final[r] = e[nt - 1]
        settle[r], over[r], peak_err[r] = _settle_over(e, t, band)
    final[nq] = terr[nt - 1]
    settle[nq], over[nq], peak_err[nq] = _settle_over(terr, t, band)


@_jit
def _reftorque_all(lo, hi, fns, Pn, P, final, delta, C, position, velocity, applied, needed):
    """:func:`_reference_torques_patient` of the patients ``lo:hi`` (``velocity``,
    ``needed`` empty: not formed)."""
    none2, none1 = np.empty((0, 0)), np.empty(0)
    for i in range(lo, hi):
        vi = velocity[i] if velocity.shape[0] > 0 else none2
        ni = needed[i] if needed.shape[0] > 0 else none1
        _reference_torques_patient(fns, Pn, P[i], final[i], delta[i], C, position[i], vi,
                                   applied[i], ni)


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
    :func:`armctl.etd._real_eigenbasis` (``X`` in the (columns,
    patients, d) layout of ``armctl.etd._coefficients_eig``): the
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
    "reftorque": _reftorque_all,
    "stats": _stats_all,
}
