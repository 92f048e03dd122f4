"""numba kernel of the batched closed loop of :mod:`armctl.closedloop` (imported with numba).

Not public: :func:`armctl.closedloop.simulate_closed_loop_batch` calls it
(``backend="numba"``) through :func:`armctl.kernels.compiled_kernel`. The
pattern is that of :mod:`armctl._kernels_numba`: every function compiled with
``cache=True`` and ``nogil``, one outer loop over the patients ``lo:hi`` (run
in blocks on threads by :func:`armctl.kernels.patient_blocks`), and the
module-level :data:`KERNELS` registry.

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
  at ±``torque_limit``; ``smc`` (None, or ``[λ, η, φ]``) selects the law
  by its type, and ``Cc`` None is the open loop's null law (no controller):
  three compiled specialisations of the one loop, each with the others'
  code folded away;
* the accelerations of eq. (3.43) from :mod:`armctl._kernels_numba`;
* the sensor noise interpolated inline between its samples;
* the dense output, the applied torque at the output samples and the
  divergence check fused into the same loop.

Between the steps only what is stored or read is formed: the displacements
and, for the linear law, the one combination ``[Dc S, Cc] X`` that its torque
reads (a combined row of the dense-output weights, formed by
``etdrk4_coefficients(combine=)``; where the grid ends inside a step, every
row of the weights is passed and the kernel forms the measured states and
``Cc ξ`` from them). The states are those of the numpy
steps to rounding (~1e-15: the numpy law sums ``Dc e`` and ``Cc ξ`` by BLAS,
the kernel in sequence), the torque to ~3e-11 N·m.
"""

import math

import numba
import numpy as np

from ._kernels_numba import (
    _ARM,
    _TORQUE_QDD,
    _TORQUE_X,
    _accelerations,
    _row5_one,
    _row5_two,
    _unit_value,
)

__all__ = ["KERNELS"]

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
# The law and the remainder run ~12 times per step with ~25 array arguments:
# inlined at the numba level, they cost no call.
_ijit = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")


@_ijit
def _measure(X, col, rq, rv, has_noise, S, nk, nw, idx, y, yr, e, dz):
    """Measured signals ``y``, their references ``yr``, ``e = y − yr`` at time column col.

    ``y = X[idx] + noise`` with the noise linear between its samples
    (:meth:`armctl.closedloop.SensorNoise.signal`); the references of the
    states ``idx`` are rows of the sampled positions ``rq`` or rates ``rv``;
    ``dz = noise − yr`` (so that ``e = X[idx] + dz``).
    """
    for j in range(idx.size):
        s = idx[j]
        xj = X[s]
        nz = 0.0
        if has_noise:
            k = nk[col]
            w = nw[col]
            nz = S[j, k] * (1.0 - w) + S[j, k + 1] * w
            xj = xj + nz
        r = rq[s, col] if s < 5 else rv[s - 5, col]
        y[j] = xj
        yr[j] = r
        e[j] = xj - r
        dz[j] = nz - r


_generated_bias = _ARM.compiled("actuated_bias")
_generated_inertia = _ARM.compiled("actuated_inertia")


@_ijit
def _smc_phi(x, Pn):
    """``Φ(q, q̇)`` of the nominal arm [N·m], ``J θ̈ = Φ + T`` (the θ̈ row of eq. 3.43).

    The generated ``actuated_bias``, as ``SlidingModeController._Phi``.
    """
    return _generated_bias(x, 0.0, 0.0, Pn)


@_ijit
def _saturate(tu, lim):
    """``clip(tu, −lim, lim)`` (NaN stays NaN, as in numpy)."""
    tt = tu
    if tt > lim:
        tt = lim
    elif tt < -lim:
        tt = -lim
    return tt


@_ijit
def _unsaturated(X, col, rq, rv, ff, has_noise, S, nk, nw, idx, Cc, Dc, Pn, smc, phr, y, yr,
                 e, dz):
    """``T_u = T_ff + u_fb`` [N·m] at the state X and time column col (fills y, yr, e, dz).

    The law of :meth:`armctl.controllers.Controller.feedback` (``smc`` None)
    or of :class:`~armctl.controllers.SlidingModeController` (``smc = [λ, η,
    φ]``, nominal parameters ``Pn``, ``phr[col] = Φ(x_ref)``), or, with
    ``Cc`` None (no controller: the null law of the open loop), ``T_ff``.
    """
    if Cc is None:
        return ff[col]
    _measure(X, col, rq, rv, has_noise, S, nk, nw, idx, y, yr, e, dz)
    if smc is None:
        s1 = 0.0
        for j in range(idx.size):
            s1 += Dc[j] * e[j]
        u = -s1
        s2 = 0.0
        for q in range(Cc.size):
            s2 += Cc[q] * X[10 + q]
        if Cc.size > 0:
            u = u - s2
    else:
        lam, eta, phi, J = smc[0], smc[1], smc[2], _generated_inertia(y, Pn)
        sv = e[9] + lam * e[4]
        u = J * (-lam * e[9] - eta * math.tanh(sv / phi))
        u = u - (_smc_phi(y, Pn) - phr[col])
    return ff[col] + u


@_ijit
def _remainder(X, col, Pi, zi, Alow, rq, rv, ff, has_noise, S, nk, nw, idx, Ac, Bc, Cc,
               Dc, Baw, Pn, smc, phr, lim, y, yr, e, dz, exact, out):
    """``out = F(X) − Alow X`` (rows 5: of the closed loop; the kinematic rows are exact in A).

    ``zi``: the patient's constant hand excitation [m] (0 in the closed loop);
    ``Cc`` None: the null law (the open loop: 10 states, the torque ``ff[col]``).

    ``exact``: the controller rows of A are the law's own ``[Bc S, Ac]``
    (closedloop._exact_controller_rows), so those rows of the remainder are
    ``Bc (noise − y_ref) + Baw (T − T_u)`` exactly (``dz = noise − y_ref``,
    filled by :func:`_measure`); with fewer rows in ``out`` than the states
    (closedloop._remainder_basis) only their coordinates ``[dz; T − T_u]``.
    Every product sums in column order, as ``numpy.einsum``.
    """
    ol = Cc is None
    tu = _unsaturated(X, col, rq, rv, ff, has_noise, S, nk, nw, idx, Cc, Dc, Pn, smc, phr, y,
                      yr, e, dz)
    tt = tu if ol else _saturate(tu, lim)
    _accelerations(X, Pi, zi, tt, out)
    mi = idx.size
    d = 10 if ol else X.size
    if d == 10 or exact:
        for r in range(5):
            a1 = 0.0
            for q in range(d):
                a1 += Alow[r, q] * X[q]
            out[r] = out[r] - a1
        if d == 10:        # no controller states (the null law: the open loop)
            return
        if out.size < 5 + Baw.size:
            for j in range(mi):
                out[5 + j] = dz[j]
            out[5 + mi] = tt - tu
            return
        for r in range(Baw.size):
            a2 = 0.0
            for j in range(mi):
                a2 += Bc[r, j] * dz[j]
            out[5 + r] = a2 + Baw[r] * (tt - tu)
        return
    # ξ̇ = (Ac ξ + Bc e) + Baw (T − T_u)
    for r in range(Baw.size):
        a1 = 0.0
        for q in range(Baw.size):
            a1 += Ac[r, q] * X[10 + q]
        a2 = 0.0
        for j in range(mi):
            a2 += Bc[r, j] * e[j]
        out[5 + r] = a1 + a2 + Baw[r] * (tt - tu)
    for r in range(out.size):
        a1 = 0.0
        for q in range(X.size):
            a1 += Alow[r, q] * X[q]
        out[r] = out[r] - a1


@_ijit
def _matvec(MT, x, out):
    """``out = M x`` (rows ``:out.size``) from ``MT = Mᵀ``, each row summed in column order.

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
def _linear_output(X, cxi, col, rq, rv, ff, has_noise, S, nk, nw, idx, Dc, nc, y, yr, e, dz):
    """``T_u`` of the linear law given ``cxi = Cc ξ`` (the dense output's combined row).

    As :func:`_unsaturated` for ``smc`` None, with ``Cc ξ`` summed from the
    dense-output weights instead of from the controller states.
    """
    _measure(X, col, rq, rv, has_noise, S, nk, nw, idx, y, yr, e, dz)
    s1 = 0.0
    for j in range(idx.size):
        s1 += Dc[j] * e[j]
    u = -s1
    if nc > 0:
        u = u - cxi
    return ff[col] + u


@_ijit
def _combined_output(kx, col, rq, rv, ff, has_noise, S, nk, nw, idx, Dc):
    """``T_u`` of the linear law from ``kx = [Dc S, Cc] X``, its one combined dense row.

    ``T_ff − (Dc e + Cc ξ)`` with ``e = S X + noise − y_ref``:
    ``T_ff − (kx + Dc (noise − y_ref))``.
    """
    s1 = 0.0
    for j in range(idx.size):
        s = idx[j]
        r = rq[s, col] if s < 5 else rv[s - 5, col]
        nz = 0.0
        if has_noise:
            k = nk[col]
            w = nw[col]
            nz = S[j, k] * (1.0 - w) + S[j, k + 1] * w
        s1 += Dc[j] * (nz - r)
    return ff[col] - (kx + s1)


@_jit
def _references(i, curves, final, delta, nonlinear, Pff, Pi, nt, ref_out, ff_out, need_out):
    """Patient i's references ``final · c + delta · s`` and feedforward at every time column.

    ``curves`` (3, 2, 5, ncol): the unit curves of positions, rates and
    accelerations (:meth:`armctl.ReferenceBatch.unit_curves`); the products
    and sums of ``armctl.trajectory._unit_combination``, and the nominal
    row-5 torque of eq. (3.43) (``Pff``) as in
    :func:`armctl.kernels.reference_torques` (or zero). The first ``nt``
    columns are also written to ``ref_out[i]`` and ``ff_out[i]``, and, when
    ``need_out`` is not empty, the row-5 torque with the patient's own
    parameters ``Pi`` to ``need_out[i]`` (the same sin and cos).
    """
    ncols = curves.shape[3]
    rq = np.empty((5, ncols))
    rv = np.empty((5, ncols))
    ff = np.empty(ncols)
    fi = final[i]
    de = delta[i]
    need = need_out.shape[0] > 0
    xs = np.zeros(10)
    acc = np.zeros(5)
    for k in range(ncols):
        for r in range(5):
            rq[r, k] = _unit_value(fi, de, curves, 0, r, k)
            rv[r, k] = _unit_value(fi, de, curves, 1, r, k)
        ap = 0.0
        if nonlinear or (need and k < nt):
            for r in _TORQUE_X:
                xs[r] = rq[r, k] if r < 5 else rv[r - 5, k]
            for r in _TORQUE_QDD:
                acc[r] = _unit_value(fi, de, curves, 2, r, k)
            if need and k < nt:
                ap, need_out[i, k] = _row5_two(Pff, Pi, xs, acc)
            else:
                ap = _row5_one(Pff, xs, acc)
        ff[k] = ap if nonlinear else 0.0
    for k in range(nt):
        for r in range(5):
            ref_out[i, r, k] = rq[r, k]
        ff_out[i, k] = ff[k]
    return rq, rv, ff


@_jit
def _patient(i, P, z0, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ks, has_noise, noise,
             nk, nw, idx, Ac, Bc, Cc, Dc, Baw, exact, Pn, smc, lim, combined, bounds, t, stride,
             substeps, nsteps, curves, final_ref, delta_ref, nonlinear, Pff, pos, torque, final,
             when, ref_out, ff_out, need_out):
    """Integrate patient i; write ``pos[i]``, ``torque[i]``, ``final[i]``, ``when[i]``.

    Returns True if the patient diverged. Output j reads the references,
    feedforward and noise weights at time column j, the stage time ``k·h/2``
    at column ``ks[k]``: sampled (``ref_q``, ``ref_v``, ``tff``), or formed
    here from the unit curves when ``curves`` is not empty (:func:`_references`,
    also written to ``ref_out``, ``ff_out``). The steps are those of
    :func:`armctl.integrators.etdrk4_step`, the dense output and the check
    those of the numpy steps: a step whose outputs leave the bounds or are not
    finite (or whose end state is not finite) diverges at its first output, or,
    in the open loop, at the first such output itself (the initial state
    checked too).

    The law is chosen by the arguments' types, so that numba compiles each
    case as a specialisation of its own with the other cases' code folded
    away: ``Cc`` None is the open loop, the null law (10 states, 5 remainder
    rows, 25 weight columns, no measured signal, no limit, the torque ``tff``
    at the stage times, nothing in ``torque`` or ``final``; ``z0[i]`` the hand
    excitation [m], ``substeps`` steps per output with ``stride`` 1); else
    ``smc`` None is the linear record, an array the sliding-mode law. ``pos``
    (n, 5 or 10, nt): the stored rows.
    ``combined``: the dense weights ``Gd`` hold rows :5 and the linear law's
    one combined row ``[Dc S, Cc] X`` (closedloop._dense_rows), else rows
    ``:pos.shape[1]`` at least (every row where the grid ends inside a step).
    """
    ol = Cc is None
    per_sample = ol
    d = 10 if ol else x0.shape[1]
    nout = pos.shape[1]
    store = not ol and torque.shape[0] > 0
    zi = z0[i] if ol else 0.0   # no hand excitation in the closed loop
    m = 5 if ol else p1h.shape[2]  # d − 5, or the columns of closedloop._remainder_basis
    nt = t.size
    nint = nt - 1
    ncol = 25 if ol else Gend.shape[2]
    mi = 0 if ol else idx.size
    linear = smc is None
    # This patient's coefficients, transposed for _matvec.
    ET = np.ascontiguousarray(eX2[i].T)
    PhT = np.ascontiguousarray(p1h[i].T)
    Ai = Alow[i]
    if not ol and curves.shape[0] > 0:
        rq, rv, ff = _references(i, curves, final_ref, delta_ref, nonlinear, Pff, P[i], nt,
                                 ref_out, ff_out, need_out)
    else:
        rq = ref_q[i]
        rv = ref_v[i]
        ff = tff[i]
    S = noise[i]
    Pi = P[i]
    y = np.empty(mi)
    yr = np.empty(mi)
    e = np.empty(mi)
    # Rows of the dense output the law reads: the displacements and the
    # measured states (rows :r1; all rows for the SMC) and, for a linear law
    # with states, their one combination Cc ξ (the row Gxi of the dense weights).
    # Stored dense rows :5 and the one combined row [Dc S, Cc] X of the linear law
    # (etdrk4_coefficients combine=, closedloop._dense_rows), or every row.
    reduced = combined and not ol
    r1 = nout
    for j in range(mi):
        r1 = max(r1, idx[j] + 1)
    if not linear or r1 > 10:
        r1 = 10
    if reduced:
        r1 = 5
    nc = 0
    if Cc is not None:
        nc = Cc.size
    Gxi = np.zeros((stride, ncol))
    if reduced:
        for s in range(stride):
            for k in range(ncol):
                Gxi[s, k] = Gd[i, s, 5, k]
    elif linear:
        if Cc is not None:
            for s in range(stride):
                for q in range(nc):
                    cq = Cc[q]
                    for k in range(ncol):
                        Gxi[s, k] += cq * Gd[i, s, 10 + q, k]
    # The end-of-step weights (d rows) and, for each interior fraction, the rows
    # the law reads (rr, plus Cc ξ for a linear law with states) as the columns
    # of one matrix GI: a step's end state and interior outputs in one pass
    # whose inner loop runs over nall independent sums (SIMD lanes), each in the
    # order of _matvec. The fraction of an output that ends the grid inside a
    # step needs every row (its state is the final one): summed from Gd there.
    rr = r1 if linear else d
    cx = 1 if reduced or (linear and nc > 0) else 0
    wi = rr + cx
    nin = (stride - 1) * wi
    nall = nin + d
    GI = np.empty((ncol, nall))
    for s in range(stride - 1):
        for r in range(rr):
            for k in range(ncol):
                GI[k, s * wi + r] = Gd[i, s, r, k]
        if cx:
            for k in range(ncol):
                GI[k, s * wi + rr] = Gxi[s, k]
    for r in range(d):
        for k in range(ncol):
            GI[k, nin + r] = Gend[i, r, k]
    dall = np.empty(nall)
    if linear:
        phr = np.empty(0)
    else:
        # Φ of the references, once per time column.
        phr = np.empty(rq.shape[1])
        xr = np.empty(10)
        for col in range(phr.size):
            for r in range(5):
                xr[r] = rq[r, col]
                xr[5 + r] = rv[r, col]
            phr[col] = _smc_phi(xr, Pn)
    # The four stage states [x, a, b, c] and their remainders [Nu, Na, Nb, Nc] as
    # rows: one call site of the (inlined) remainder in the loop over the stages.
    XS = np.empty((4, d))
    NS = np.empty((4, m))
    x, a, b, cc = XS[0], XS[1], XS[2], XS[3]
    Nu, Na, Nb, Nc = NS[0], NS[1], NS[2], NS[3]
    for r in range(d):
        x[r] = x0[i, r]
    w = np.empty(m)
    dz = np.empty(mi)
    ex = False if ol else exact[i]
    Eu = np.empty(d)
    s1 = np.empty(d)
    s2 = np.empty(d)
    v = np.empty(ncol)
    xn = np.empty(d)
    xs = np.empty(d)
    for r in range(nout):
        pos[i, r, 0] = x[r]
    if store:
        torque[i, 0] = _saturate(_unsaturated(x, 0, rq, rv, ff, has_noise, S, nk, nw, idx, Cc,
                                              Dc, Pn, smc, phr, y, yr, e, dz), lim)
    keep = not ol             # final (n, d): the closed loop's end states
    if keep:
        for r in range(d):
            final[i, r] = x[r]
    first = -1
    if per_sample:
        for r in range(5):
            if not math.isfinite(x[r]) or abs(x[r]) > bounds[r]:
                first = 0
    j = 0
    step = 0
    while first < 0 and step < nsteps:
        k = 2 * step
        for st in range(4):         # stage times k, k + 1, k + 1, k + 2 (half steps)
            col = k + (st + 1) // 2 if ol else ks[k + (st + 1) // 2]
            _remainder(XS[st], col, Pi, zi, Ai, rq, rv, ff, has_noise, S, nk, nw, idx, Ac,
                       Bc, Cc, Dc, Baw, Pn, smc, phr, lim, y, yr, e, dz, ex, NS[st])
            if st == 0:
                _matvec(ET, x, Eu)
                _matvec(PhT, Nu, s2)
                for r in range(d):
                    a[r] = Eu[r] + s2[r]
            elif st == 1:
                _matvec(PhT, Na, s2)
                for r in range(d):
                    b[r] = Eu[r] + s2[r]
            elif st == 2:
                for q in range(m):
                    w[q] = 2.0 * Nb[q] - Nu[q]
                _matvec(ET, a, s1)
                _matvec(PhT, w, s2)
                for r in range(d):
                    cc[r] = s1[r] + s2[r]
        for r in range(d):
            v[r] = x[r]
        for r in range(m):
            v[d + r] = Nu[r]
            v[d + m + r] = Na[r] + Nb[r]
            v[d + 2 * m + r] = Nc[r]
        for kk in range(nall):
            dall[kk] = 0.0
        for k in range(ncol):
            vk = v[k]
            if vk != 0.0:       # (the LQG's T − T_u while unsaturated): adds ±0 only
                for kk in range(nall):
                    dall[kk] += GI[k, kk] * vk
        for r in range(d):
            xn[r] = dall[nin + r]
        endbad = False
        for r in range(d):
            if not math.isfinite(xn[r]):
                endbad = True
        bad = endbad and not per_sample
        mm = min(stride, nint - j) if (step + 1) % substeps == 0 else 0
        for sidx in range(mm):
            jj = j + 1 + sidx
            full = sidx == stride - 1 or jj == nint or not linear
            if sidx == stride - 1:
                for r in range(d):
                    xs[r] = xn[r]
            elif jj == nint:                              # all rows: the final state
                for r in range(d):
                    acc_r = 0.0
                    for k in range(ncol):
                        acc_r += Gd[i, sidx, r, k] * v[k]
                    xs[r] = acc_r
            else:
                for r in range(rr):
                    xs[r] = dall[sidx * wi + r]
            for r in range(d if full else r1):
                if not math.isfinite(xs[r]):
                    bad = True
            for r in range(5):
                if abs(xs[r]) > bounds[r]:
                    bad = True
            for r in range(nout):
                pos[i, r, jj] = xs[r]
            if per_sample and (bad or (sidx == mm - 1 and endbad)):
                first = jj
                break
            if not store:
                continue
            if full:
                tu = _unsaturated(xs, jj, rq, rv, ff, has_noise, S, nk, nw, idx, Cc, Dc, Pn,
                                  smc, phr, y, yr, e, dz)
            else:
                cxi = dall[sidx * wi + rr] if cx else 0.0
                if not math.isfinite(cxi):
                    bad = True
                if reduced:
                    tu = _combined_output(cxi, jj, rq, rv, ff, has_noise, S, nk, nw, idx, Dc)
                else:
                    tu = _linear_output(xs, cxi, jj, rq, rv, ff, has_noise, S, nk, nw, idx,
                                        Dc, nc, y, yr, e, dz)
            torque[i, jj] = _saturate(tu, lim)
        if first >= 0:
            break
        if bad:
            first = j + 1
        elif mm > 0 and keep:
            for r in range(d):
                final[i, r] = xs[r]
        j += mm
        for r in range(d):
            x[r] = xn[r]
        step += 1
    if first >= 0:
        when[i] = t[first]
        for jj in range(first, nt):
            for r in range(nout):
                pos[i, r, jj] = np.nan
            if store:
                torque[i, jj] = np.nan
        if keep:
            for r in range(d):
                final[i, r] = np.nan
        return True
    return False


# The open loop: _patient with the null law (Cc None: its own specialisation).
@_jit
def _open_loop_all(lo, hi, P, z0, x0, eX2, p1h, Gend, Gd, Alow, tff, bounds, t, stride,
                   substeps, nsteps, pos, when, bad):
    e1 = np.empty(0)
    e2 = np.empty((0, 0))
    e3 = np.empty((0, 0, 0))
    ei = np.empty(0, dtype=np.int64)
    eb = np.empty(0, dtype=np.bool_)
    for i in range(lo, hi):
        bad[i] = _patient(i, P, z0, x0, eX2, p1h, Gend, Gd, Alow, e3, e3, tff, ei, False, e3,
                          ei, e1, ei, e2, e2, None, e1, e1, eb, e1, None, np.inf, False, bounds,
                          t, stride, substeps, nsteps, np.empty((0, 2, 5, 0)), e2, e2, False, e1,
                          pos, e2, e2, when, e3, e2, e2)


@_jit
def _closed_loop_all(lo, hi, P, z0, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ks,
                     has_noise, noise, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, exact, Pn, smc, lim,
                     combined, bounds, t, stride, substeps, nsteps, curves, final_ref,
                     delta_ref, nonlinear, Pff, pos, torque, final, when, bad, ref_out, ff_out,
                     need_out):
    for i in range(lo, hi):
        bad[i] = _patient(i, P, z0, x0, eX2, p1h, Gend, Gd, Alow, ref_q, ref_v, tff, ks,
                          has_noise, noise, nk, nw, idx, Ac, Bc, Cc, Dc, Baw, exact, Pn, smc,
                          lim, combined, bounds, t, stride, substeps, nsteps, curves, final_ref,
                          delta_ref, nonlinear, Pff, pos, torque, final, when, ref_out, ff_out,
                          need_out)


#: ``{name: dispatcher}`` (patients ``lo:hi`` first, as in :mod:`armctl._kernels_numba`)
KERNELS = {"open_loop": _open_loop_all, "closed_loop": _closed_loop_all}
