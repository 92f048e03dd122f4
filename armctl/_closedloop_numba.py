"""numba kernel of the batched closed loop of :mod:`armctl.closedloop` (imported with numba).

Not public: :func:`armctl.closedloop.simulate_closed_loop_batch` calls it
(``backend="numba"``) through :func:`armctl.kernels.compiled_kernel`. The
pattern is that of :mod:`armctl._kernels_numba`: every function compiled with
``cache=True`` and ``nogil``, one outer loop over the patients ``lo:hi`` (run
in blocks on threads by :func:`armctl.kernels.patient_blocks`), and the
module-level :data:`KERNELS` registry. The loop allocates each block's work
arrays and each patient's coefficients; one patient's steps
(:func:`_integrate`) allocate nothing and are compiled without numba's
reference counting.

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
  at ±``torque_limit``; ``smc`` (empty, or ``[λ, η, φ]``) selects the law
  at run time, and ``Cc`` None is the open loop's null law (no controller):
  two compiled specialisations of the one loop, the open loop's with the
  laws' code folded away;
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

__all__ = ["KERNELS"]

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)
# The law and the remainder run ~12 times per step with many array arguments:
# inlined at the numba level, they cost no call.
_ijit = numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")
# The stepping loop of one patient and its small leaves allocate nothing: compiled
# without reference counting (no NRT), passing or slicing their arrays costs no
# atomic increments. The loop's pieces with many arguments are inlined into it
# (_ijit); the leaves with few are left to LLVM to inline (each compiled once).
_loop = numba.njit(cache=True, error_model="numpy", nogil=True, _nrt=False)


@_ijit
def _measure(X, col, sig, y, yr, e, dz):
    """Measured signals ``y``, their references ``yr``, ``e = y − yr`` at time column col.

    ``y = X[idx] + noise`` with the noise linear between its samples
    (:meth:`armctl.closedloop.SensorNoise.signal`); the references of the
    states ``idx`` are rows of the sampled positions ``rq`` or rates ``rv``;
    ``dz = noise − yr`` (so that ``e = X[idx] + dz``). ``sig``: the signal
    record ``(ref_q, ref_v, tff, ks, has_noise, S, nk, nw, idx)`` of one patient.
    """
    rq, rv, has_noise, S, nk, nw, idx = sig[0], sig[1], sig[4], sig[5], sig[6], sig[7], sig[8]
    nq = rq.shape[0]
    for j in range(idx.size):
        s = idx[j]
        xj = X[s]
        nz = 0.0
        if has_noise:
            k = nk[col]
            w = nw[col]
            nz = S[j, k] * (1.0 - w) + S[j, k + 1] * w
            xj = xj + nz
        r = rq[s, col] if s < nq else rv[s - nq, col]
        y[j] = xj
        yr[j] = r
        e[j] = xj - r
        dz[j] = nz - r


@_loop
def _saturate(tu, lim):
    """``clip(tu, −lim, lim)`` (NaN stays NaN, as in numpy)."""
    tt = tu
    if tt > lim:
        tt = lim
    elif tt < -lim:
        tt = -lim
    return tt


@_ijit
def _unsaturated(fns, X, col, sig, Cc, law, smc, phr, y, yr, e, dz):
    """``T_u = T_ff + u_fb`` [N·m] at the state X and time column col (fills y, yr, e, dz).

    The law of :meth:`armctl.controllers.Controller.feedback` (``smc`` empty)
    or of :class:`~armctl.controllers.SlidingModeController` (``smc = [λ, η,
    φ]``, nominal parameters ``Pn``, ``phr[col] = Φ(x_ref)``, the actuated
    coordinate ``ia``), or, with ``Cc`` None (no controller: the null law of
    the open loop), ``T_ff``. ``law``: ``(Ac, Bc, Dc, Baw, exact, Pn, lim,
    combined, ia)``.
    """
    ff = sig[2]
    if Cc is None:
        return ff[col]
    _measure(X, col, sig, y, yr, e, dz)
    idx = sig[8]
    Dc, Pn, ia = law[2], law[5], law[8]
    nq = sig[0].shape[0]
    if smc.size == 0:
        s1 = 0.0
        for j in range(idx.size):
            s1 += Dc[j] * e[j]
        u = -s1
        s2 = 0.0
        for q in range(Cc.size):
            s2 += Cc[q] * X[2 * nq + q]
        if Cc.size > 0:
            u = u - s2
    else:
        lam, eta, phi, J = smc[0], smc[1], smc[2], fns[2](y, Pn)
        sv = e[nq + ia] + lam * e[ia]
        u = J * (-lam * e[nq + ia] - eta * math.tanh(sv / phi))
        u = u - (fns[3](y, 0.0, 0.0, Pn) - phr[col])
    return ff[col] + u


@_ijit
def _null_remainder(fns, X, T, zi, Pi, Alow, out):
    """``out = F(X) − Alow X`` of the null law (the open loop: torque T, hand excitation zi)."""
    fns[0](X, T, zi, 0.0, Pi, out)
    for r in range(Alow.shape[0]):
        a1 = 0.0
        for q in range(X.size):
            a1 += Alow[r, q] * X[q]
        out[r] = out[r] - a1


@_ijit
def _remainder(fns, X, col, Pi, Alow, sig, Cc, law, smc, phr, y, yr, e, dz, exact, out):
    """``out = F(X) − Alow X`` (rows nq: of the closed loop; the kinematic rows are exact in A).

    ``exact``: the controller rows of A are the law's own ``[Bc S, Ac]``
    (closedloop._exact_controller_rows), so those rows of the remainder are
    ``Bc (noise − y_ref) + Baw (T − T_u)`` exactly (``dz = noise − y_ref``,
    filled by :func:`_measure`); with fewer rows in ``out`` than the states
    (closedloop._remainder_basis) only their coordinates ``[dz; T − T_u]``.
    Every product sums in column order, as ``numpy.einsum``.
    """
    Ac, Bc, Baw, lim = law[0], law[1], law[3], law[6]
    nq = sig[0].shape[0]
    tu = _unsaturated(fns, X, col, sig, Cc, law, smc, phr, y, yr, e, dz)
    tt = _saturate(tu, lim)
    fns[0](X, tt, 0.0, 0.0, Pi, out)    # no hand excitation in the closed loop
    mi = sig[8].size
    na = 2 * nq
    d = X.size
    if d == na or exact:
        for r in range(nq):
            a1 = 0.0
            for q in range(d):
                a1 += Alow[r, q] * X[q]
            out[r] = out[r] - a1
        if d == na:        # no controller states
            return
        if out.size < nq + Baw.size:
            for j in range(mi):
                out[nq + j] = dz[j]
            out[nq + mi] = tt - tu
            return
        for r in range(Baw.size):
            a2 = 0.0
            for j in range(mi):
                a2 += Bc[r, j] * dz[j]
            out[nq + r] = a2 + Baw[r] * (tt - tu)
        return
    # ξ̇ = (Ac ξ + Bc e) + Baw (T − T_u)
    for r in range(Baw.size):
        a1 = 0.0
        for q in range(Baw.size):
            a1 += Ac[r, q] * X[na + q]
        a2 = 0.0
        for j in range(mi):
            a2 += Bc[r, j] * e[j]
        out[nq + r] = a1 + a2 + Baw[r] * (tt - tu)
    for r in range(out.size):
        a1 = 0.0
        for q in range(X.size):
            a1 += Alow[r, q] * X[q]
        out[r] = out[r] - a1


@_loop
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
def _linear_output(X, cxi, col, sig, Dc, nc, y, yr, e, dz):
    """``T_u`` of the linear law given ``cxi = Cc ξ`` (the dense output's combined row).

    As :func:`_unsaturated` for ``smc`` empty, with ``Cc ξ`` summed from the
    dense-output weights instead of from the controller states.
    """
    _measure(X, col, sig, y, yr, e, dz)
    s1 = 0.0
    for j in range(sig[8].size):
        s1 += Dc[j] * e[j]
    u = -s1
    if nc > 0:
        u = u - cxi
    return sig[2][col] + u


@_ijit
def _combined_output(kx, col, sig, Dc):
    """``T_u`` of the linear law from ``kx = [Dc S, Cc] X``, its one combined dense row.

    ``T_ff − (Dc e + Cc ξ)`` with ``e = S X + noise − y_ref``:
    ``T_ff − (kx + Dc (noise − y_ref))``.
    """
    rq, rv, ff, has_noise, S, nk, nw, idx = (sig[0], sig[1], sig[2], sig[4], sig[5], sig[6],
                                             sig[7], sig[8])
    nq = rq.shape[0]
    s1 = 0.0
    for j in range(idx.size):
        s = idx[j]
        r = rq[s, col] if s < nq else rv[s - nq, col]
        nz = 0.0
        if has_noise:
            k = nk[col]
            w = nw[col]
            nz = S[j, k] * (1.0 - w) + S[j, k + 1] * w
        s1 += Dc[j] * (nz - r)
    return ff[col] - (kx + s1)


@_ijit
def _weights(Gdi, Gendi, Cc, rr, cx, reduced, linear):
    """The step's weights as the columns of one matrix GI (ncol, nall).

    The end-of-step weights (d rows) and, for each interior fraction, the rows
    the law reads (``rr``, plus ``Cc ξ`` or the combined row when ``cx``): a
    step's end state and interior outputs in one pass whose inner loop runs
    over nall independent sums (SIMD lanes), each in the order of _matvec.
    """
    stride, ncol = Gdi.shape[0], Gdi.shape[2]
    d = Gendi.shape[0]
    Gxi = np.zeros((stride, ncol))
    na = Gdi.shape[1] - (0 if Cc is None else Cc.size)
    if reduced:
        for s in range(stride):
            for k in range(ncol):
                Gxi[s, k] = Gdi[s, Gdi.shape[1] - 1, k]
    elif linear and Cc is not None:
        for s in range(stride):
            for q in range(Cc.size):
                cq = Cc[q]
                for k in range(ncol):
                    Gxi[s, k] += cq * Gdi[s, na + q, k]
    wi = rr + cx
    nin = (stride - 1) * wi
    GI = np.empty((ncol, nin + d))
    for s in range(stride - 1):
        for r in range(rr):
            for k in range(ncol):
                GI[k, s * wi + r] = Gdi[s, r, k]
        if cx:
            for k in range(ncol):
                GI[k, s * wi + rr] = Gxi[s, k]
    for r in range(d):
        for k in range(ncol):
            GI[k, nin + r] = Gendi[r, k]
    return GI


@_ijit
def _stage(st, XS, NS, ET, PhT, work):
    """Stage st of :func:`armctl.integrators.etdrk4_step` from its remainder ``NS[st]``.

    The next stage state (rows of XS: ``[x, a, b, c]``, remainders NS: ``[Nu, Na, Nb, Nc]``).
    """
    w, Eu, s1, s2 = work[4], work[5], work[6], work[7]
    x, a, b, cc = XS[0], XS[1], XS[2], XS[3]
    Nu, Na, Nb = NS[0], NS[1], NS[2]
    d, m = x.size, w.size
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


@_loop
def _combine(XS, NS, GI, v, dall):
    """``v = [x, N_u, N_a + N_b, N_c]`` and ``dall = GIᵀ v`` (every stored row of the step)."""
    d, m = XS.shape[1], NS.shape[1]
    for r in range(d):
        v[r] = XS[0, r]
    for r in range(m):
        v[d + r] = NS[0, r]
        v[d + m + r] = NS[1, r] + NS[2, r]
        v[d + 2 * m + r] = NS[3, r]
    for kk in range(dall.size):
        dall[kk] = 0.0
    for k in range(v.size):
        vk = v[k]
        if vk != 0.0:       # (the LQG's T − T_u while unsaturated): adds ±0 only
            for kk in range(dall.size):
                dall[kk] += GI[k, kk] * vk


@_ijit
def _reference_phi(fns, rq, rv, Pn):
    """``Φ(x_ref)`` of the nominal arm at every time column (the sliding-mode law)."""
    nq = rq.shape[0]
    phr = np.empty(rq.shape[1])
    xr = np.empty(2 * nq)
    for col in range(phr.size):
        for r in range(nq):
            xr[r] = rq[r, col]
            xr[nq + r] = rv[r, col]
        phr[col] = fns[3](xr, 0.0, 0.0, Pn)
    return phr


@_ijit
def _output(fns, jj, xs, dall, sidx, full, wi, rr, cx, reduced, sig, Cc, law, smc, phr, work):
    """The applied torque at output jj from the dense state ``xs`` or its combined row.

    Returns the torque [N·m] and whether the combined row was not finite.
    """
    y, yr, e, dz = work[0], work[1], work[2], work[3]
    if full:
        return _saturate(_unsaturated(fns, xs, jj, sig, Cc, law, smc, phr, y, yr, e, dz),
                         law[6]), False
    cxi = dall[sidx * wi + rr] if cx else 0.0
    if reduced:
        tu = _combined_output(cxi, jj, sig, law[2])
    else:
        tu = _linear_output(xs, cxi, jj, sig, law[2], 0 if Cc is None else Cc.size, y, yr,
                            e, dz)
    return _saturate(tu, law[6]), not math.isfinite(cxi)


@_ijit
def _signals(i, signals):
    """Patient i's signal record ``(ref_q, ref_v, tff, ks, has_noise, S, nk, nw, idx)``."""
    return (signals[0][i], signals[1][i], signals[2][i], signals[3], signals[4], signals[5][i],
            signals[6], signals[7], signals[8])


@_ijit
def _dense_layout(nout, idx, nq, d, linear, reduced, Cc):
    """Rows of the dense output the law reads: ``(r1, rr, cx)``.

    The displacements and the measured states (all rows for the sliding-mode
    law), or rows ``:nq`` and the linear law's one combined row ``[Dc S, Cc] X``
    (``reduced``: etdrk4_coefficients combine=, closedloop._dense_rows). ``r1``:
    rows checked between the steps, ``rr``: rows formed, ``cx``: 1 if the
    combined row or ``Cc ξ`` is formed after them.
    """
    r1 = nout
    if Cc is not None:
        for j in range(idx.size):
            r1 = max(r1, idx[j] + 1)
    if not linear or r1 > 2 * nq:
        r1 = 2 * nq
    if reduced:
        r1 = nq
    rr = r1 if linear else d
    cx = 1 if reduced or (linear and Cc is not None and Cc.size > 0) else 0
    return r1, rr, cx


@_ijit
def _dense_state(Gdi, sidx, jj, nint, stride, xn, v, dall, wi, rr, xs):
    """The state at interior output ``sidx`` of the step into ``xs`` (the rows formed).

    The step's end state at its last output; every row (the final state) where
    the grid ends inside the step; else the ``rr`` rows of ``dall``.
    """
    if sidx == stride - 1:
        for r in range(xn.size):
            xs[r] = xn[r]
    elif jj == nint:
        for r in range(xn.size):
            acc_r = 0.0
            for k in range(v.size):
                acc_r += Gdi[sidx, r, k] * v[k]
            xs[r] = acc_r
    else:
        for r in range(rr):
            xs[r] = dall[sidx * wi + r]


@_loop
def _out_of_bounds(xs, rows, bounds):
    """Whether a row ``:rows`` of ``xs`` is not finite or a displacement leaves ``bounds``."""
    bad = False
    for r in range(rows):
        if not math.isfinite(xs[r]):
            bad = True
    for r in range(bounds.size):
        if abs(xs[r]) > bounds[r]:
            bad = True
    return bad


@_ijit
def _mark_diverged(i, first, t, outs, store, ol):
    """Patient i diverged at output ``first``: NaN from there on, ``when[i]`` its time."""
    pos, torque, final, when = outs[0], outs[1], outs[2], outs[3]
    when[i] = t[first]
    for jj in range(first, t.size):
        for r in range(pos.shape[1]):
            pos[i, r, jj] = np.nan
        if store:
            torque[i, jj] = np.nan
    if not ol:
        for r in range(final.shape[1]):
            final[i, r] = np.nan


@_loop
def _integrate(i, fns, Pi, zi, xi, ET, PhT, Gdi, Ai, GI, sig, Cc, law, smc, phr, ex, bounds, t,
               grid, layout, bufs, outs):
    """The steps of patient i from the state ``xi``; the first diverged output, or −1.

    ``layout = (linear, reduced, r1, rr, cx, store)`` (:func:`_dense_layout`),
    ``bufs = (XS, NS, work, v, dall, xn, xs)`` the work arrays of
    :func:`_patients`, the other arrays patient i's rows of its arguments.
    """
    pos, torque, final = outs[0], outs[1], outs[2]
    stride, substeps, nsteps = grid
    linear, reduced, r1, rr, cx, store = layout
    XS, NS, work, v, dall, xn, xs = bufs
    ol = Cc is None
    nq, d, nint = bounds.size, xi.size, t.size - 1
    wi = rr + cx
    nin = (stride - 1) * wi
    x = XS[0]
    for r in range(d):
        x[r] = xi[r]
    for r in range(pos.shape[1]):
        pos[i, r, 0] = x[r]
    if Cc is not None:         # (torque[i, 0], the law at t = 0, is the caller's)
        for r in range(d):     # final (n, d): the closed loop's end states
            final[i, r] = x[r]
    first = 0 if ol and _out_of_bounds(x, nq, bounds) else -1
    j = 0
    step = 0
    while first < 0 and step < nsteps:
        y, yr, e, dz = work[0], work[1], work[2], work[3]
        for st in range(4):         # stage times k, k + 1, k + 1, k + 2 (half steps)
            col = 2 * step + (st + 1) // 2
            if Cc is None:          # (the null law's columns are the stage times)
                _null_remainder(fns, XS[st], sig[2][col], zi, Pi, Ai, NS[st])
            else:
                _remainder(fns, XS[st], sig[3][col], Pi, Ai, sig, Cc, law, smc, phr, y, yr, e,
                           dz, ex, NS[st])
            _stage(st, XS, NS, ET, PhT, work)
        _combine(XS, NS, GI, v, dall)
        endbad = False
        for r in range(d):
            xn[r] = dall[nin + r]
            if not math.isfinite(xn[r]):
                endbad = True
        bad = endbad and not ol
        mm = min(stride, nint - j) if (step + 1) % substeps == 0 else 0
        for sidx in range(mm):
            jj = j + 1 + sidx
            full = sidx == stride - 1 or jj == nint or not linear
            _dense_state(Gdi, sidx, jj, nint, stride, xn, v, dall, wi, rr, xs)
            bad = _out_of_bounds(xs, d if full else r1, bounds) or bad
            for r in range(pos.shape[1]):
                pos[i, r, jj] = xs[r]
            if ol and (bad or (sidx == mm - 1 and endbad)):
                first = jj
                break
            if Cc is not None and store:
                torque[i, jj], nonfinite = _output(fns, jj, xs, dall, sidx, full, wi, rr, cx,
                                                   reduced, sig, Cc, law, smc, phr, work)
                bad = bad or nonfinite
        if first >= 0:
            break
        if bad:
            first = j + 1
        elif mm > 0 and not ol:
            for r in range(d):
                final[i, r] = xs[r]
        j += mm
        for r in range(d):
            x[r] = xn[r]
        step += 1
    return first


@_jit
def _patients(lo, hi, fns, P, z0, x0, coef, signals, Cc, law, smc, bounds, t, grid, outs,
              bad):
    """Integrate the patients ``lo:hi``: ``pos``, ``torque``, ``final``, ``when``, ``bad``.

    ``coef = (eX2, p1h, Gend, Gd, Alow)``; ``signals = (ref_q, ref_v, tff,
    ks, has_noise, noise, nk, nw, idx)``; ``law = (Ac, Bc, Dc, Baw, exact,
    Pn, lim, combined, ia)``; ``smc`` empty for the linear record, else ``[λ,
    η, φ]``; ``grid = (stride, substeps, nsteps)``; ``outs = (pos, torque,
    final, when)``. Output j reads the signals at time column j, the stage time
    ``k·h/2`` at column ``ks[k]``. The steps are those of
    :func:`armctl.integrators.etdrk4_step`, the dense output and the check
    those of the numpy steps: a step whose outputs leave the bounds or are not
    finite (or whose end state is not finite) diverges at its first output,
    or, in the open loop, at the first such output itself (the initial state
    checked too). ``Cc`` None is the open loop, the null law (its own
    specialisation: no controller states, no measured signal, the torque
    ``tff`` at the stage times, nothing in ``torque`` or ``final``; ``z0[i]``
    the hand excitation [m], ``substeps`` steps per output with ``stride`` 1).
    """
    eX2, p1h, Gend, Gd, Alow = coef
    ol = Cc is None
    nq, d, m = bounds.size, x0.shape[1], p1h.shape[2]
    mi = 0 if ol else signals[8].size
    if smc is None:           # the open loop
        linear = True
    else:
        linear = smc.size == 0
    reduced = law[7] and not ol
    r1, rr, cx = _dense_layout(outs[0].shape[1], signals[8], nq, d, linear, reduced, Cc)
    layout = (linear, reduced, r1, rr, cx, not ol and outs[1].shape[0] > 0)
    # The four stage states [x, a, b, c] and their remainders [Nu, Na, Nb, Nc] as rows
    # (m: nq, or the columns of closedloop._remainder_basis), the law's signals, the
    # matrix-vector products, the step's combination, its end state and an output's.
    bufs = (np.empty((4, d)), np.empty((4, m)),
            (np.empty(mi), np.empty(mi), np.empty(mi), np.empty(mi), np.empty(m),
             np.empty(d), np.empty(d), np.empty(d)),
            np.empty(Gend.shape[2]), np.empty((grid[0] - 1) * (rr + cx) + d), np.empty(d),
            np.empty(d))
    for i in range(lo, hi):
        zi = z0[i] if ol else 0.0   # no hand excitation in the closed loop
        ET = np.ascontiguousarray(eX2[i].T)      # this patient's coefficients, for _matvec
        PhT = np.ascontiguousarray(p1h[i].T)
        sig = _signals(i, signals)
        GI = _weights(Gd[i], Gend[i], Cc, rr, cx, reduced, linear)
        phr = np.empty(0)
        if smc is not None and not linear:     # (pruned from the open loop)
            phr = _reference_phi(fns, sig[0], sig[1], law[5])
        ex = False if ol else law[4][i]
        first = _integrate(i, fns, P[i], zi, x0[i], ET, PhT, Gd[i], Alow[i], GI, sig, Cc, law,
                           smc, phr, ex, bounds, t, grid, layout, bufs, outs)
        bad[i] = first >= 0
        if first >= 0:
            _mark_diverged(i, first, t, outs, layout[5], ol)


#: ``{name: dispatcher}`` (patients ``lo:hi`` first, as in :mod:`armctl._kernels_numba`): the
#: open loop is the null law (``Cc`` None, its own specialisation, see
#: :func:`armctl.kernels.etdrk4_kernel`).
KERNELS = {"open_loop": _patients, "closed_loop": _patients}
