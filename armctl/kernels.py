"""Compiled kernels of the batched integrator (optional extra ``armctl[fast]``, numba).

One algorithm, two backends (the pattern of pvlib's ``spa_python(how=...)``):
every kernel here has a pure-numpy twin in :mod:`armctl.integrators` or in
this module, gives the same numbers to rounding (``tests/test_kernels.py``
asserts 1e-12), and is only used when numba is importable and the caller
asks for it (``backend="numba"``, or ``"auto"``).

What is compiled
    * :func:`etdrk4_kernel` — the open loop of
      :func:`armctl.integrators.simulate_nonlinear_batch` through the one
      compiled ETDRK4 loop of every batched simulation (the closed loop's,
      :mod:`armctl._closedloop_numba`, with the null law): one patient at a
      time with the accelerations of eq. (3.43) computed inline (the numpy
      path pays ~40 µs of fixed overhead per batched ``accelerations`` call,
      four per step), the dense output and the divergence check fused into
      the same loop.
    * :func:`reference_torques` — the references from their unit curves
      and the same two row-5 torques along them, so the Monte Carlo never
      stores the reference rates and accelerations.
    * :func:`error_statistics` — errors ``simulated − reference`` and the
      torque error reduced to final values, peaks, settling times and
      overshoots in one pass per patient, without full-size temporaries.

Compilation
    ``cache=True``: the first call in a fresh environment compiles (a few
    seconds, stated in docs/performance.md); later processes load the cached
    machine code from ``__pycache__`` (~0.1–0.3 s, once per process).

Threads and processes
    Every kernel is one loop over a block of patients that releases the GIL
    (``nogil``); :func:`patient_blocks` runs the blocks on threads of the
    main process (:func:`armctl._threads.map_blocks`: an engine's ``threads``,
    default all cores; one block after the other in an :class:`armctl.Engine`'s
    worker processes). numba's own threading layer is not used, so nothing has
    to be compiled twice and a forked worker is safe. Results do not depend on
    the thread count.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
import warnings

import numpy as np

from ._threads import map_blocks

__all__ = [
    "BACKENDS",
    "numba_available",
    "resolve_backend",
    "pack_parameters",
    "model_functions",
    "compiled_kernel",
    "patient_blocks",
    "etdrk4_kernel",
    "reference_blocks",
    "row5_torques",
    "reference_torques",
    "error_statistics",
    "error_statistics_numpy",
]

#: Backend names accepted by ``backend=``.
BACKENDS: tuple[str, ...] = ("auto", "numpy", "numba")

#: Patients per block of the numpy twins that work on (n, 5, nt) arrays: ~1.3 MB
#: per temporary at 1001 samples, so a block's temporaries stay in cache.
NUMPY_BLOCK = 32

_NUMBA = None          # the numba module once imported, False if it is not installed


def numba_available() -> bool:
    """Whether numba can be imported (the optional extra ``armctl[fast]``)."""
    global _NUMBA
    if _NUMBA is None:
        try:
            import numba
        except ImportError:
            _NUMBA = False
        else:
            _NUMBA = numba
    return _NUMBA is not False


def resolve_backend(backend: str) -> str:
    """``"numpy"`` or ``"numba"`` for a ``backend=`` argument.

    Parameters
    ----------
    backend : {"auto", "numpy", "numba"}
        ``"auto"`` is numba when it is importable, else numpy.

    Raises
    ------
    ValueError
        For another value.
    ImportError
        For ``"numba"`` without numba installed.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    if numba_available():
        return "numba"
    if backend == "numba":
        raise ImportError("backend='numba' needs numba: pip install 'armctl[fast]'")
    return "numpy"


def pack_parameters(params, n: int) -> np.ndarray:
    """Parameters as a C-contiguous ``(n, n_parameters)`` array, the model's vector order.

    Parameters
    ----------
    params : mapping or parameter object
        ``{name: array (n,) or scalar}`` (SI units, radians) of one arm model
        (:meth:`armctl.description.ArmModel.pack`).
    n : int
        Batch size.
    """
    from .nonlinear import _model_and_P
    P = _model_and_P(params)[1]
    P = P.reshape(P.shape[0], -1)
    return np.array(np.broadcast_to(P, (P.shape[0], n)).T, dtype=float, order="C")


def model_functions(params):
    """The compiled generated functions of the arm model of ``params`` (kernel arguments).

    ``(accelerations, actuated_torque, actuated_inertia, actuated_bias)`` as
    ``numba.cfunc`` callbacks (:func:`armctl._kernels_numba.model_functions`).
    """
    from .nonlinear import _model_and_P
    model = params if hasattr(params, "equations") else _model_and_P(params)[0]
    return importlib.import_module("armctl._kernels_numba").model_functions(model)


def compiled_kernel(name: str, module: str = "_kernels_numba"):
    """The compiled kernel ``name`` (a numba dispatcher).

    Parameters
    ----------
    name : str
        Key of the kernel in the module's ``KERNELS`` registry.
    module : str, default "_kernels_numba"
        The private numba module of :mod:`armctl` that holds it (the open
        loop's kernels here, the closed loop's in its own module).

    Notes
    -----
    The first call in a fresh environment compiles the kernel; while it does,
    one line on stderr says so (see :func:`patient_blocks`).
    """
    if not numba_available():
        raise ImportError("the compiled kernels need numba: pip install 'armctl[fast]'")
    return importlib.import_module(f"armctl.{module}").KERNELS[name]


def patient_blocks(kernel, n: int, *args) -> None:
    """Run ``kernel(lo, hi, *args)`` over the patients ``0:n`` in blocks, on threads.

    The kernels release the GIL, so the blocks of
    :func:`armctl._threads.map_blocks` run on every core of the main process
    (one after the other in a worker process); each patient's numbers come
    from the same per-patient code whatever its block, so the results do not
    depend on the thread count. Before a kernel's first compilation in this
    environment (no entry in numba's cache yet) one line on stderr says so,
    unless :data:`QUIET`.
    """
    if not kernel.signatures:
        _compiling_notice(kernel)
    with warnings.catch_warnings():
        # The model's equations are first-class function arguments (model_functions),
        # which numba calls experimental on every compilation.
        warnings.filterwarnings("ignore", "First-class function type")
        map_blocks(lambda s: kernel(s.start, s.stop, *args), n)


#: Set True to silence the one line on stderr before the kernels compile.
QUIET = False
_NOTICED = False


@contextlib.contextmanager
def compile_notice(enabled: bool):
    """Within the block, the line before a first compilation only if ``enabled`` (``--quiet``)."""
    global QUIET
    old, QUIET = QUIET, QUIET or not enabled
    try:
        yield
    finally:
        QUIET = old


def _compiling_notice(kernel) -> None:
    """One line on stderr, once per process, when ``kernel`` is not in numba's cache."""
    global _NOTICED
    if QUIET or _NOTICED:
        return
    try:
        cached = os.path.exists(kernel._cache._cache_file._index_path)
    except AttributeError:        # numba without the cache layout this reads
        cached = False
    if not cached:
        _NOTICED = True
        print("armctl: compiling the numba kernels (first run only; cached afterwards)...",
              file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------
# Public entry points
# ---------------------------------------------------------------------------
def etdrk4_kernel(fns, P, z0, x0, T, eX2, p1h, Gend, Gd, Alow, bounds, t, stride, substeps,
                  nsteps, nout):
    """Run the compiled ETDRK4 stepping loop of the open loop (see ``simulate_nonlinear_batch``).

    The closed loop's stepping loop (:mod:`armctl._closedloop_numba`) with the
    null law, compiled as its own specialisation: no controller states, no
    measured signal, no torque limit; the torque is ``T`` at the stage times.

    Parameters
    ----------
    fns : tuple
        The model's compiled functions (:func:`model_functions`).
    P : numpy.ndarray, shape (n, n_parameters)
        Packed parameters (:func:`pack_parameters`).
    z0 : numpy.ndarray, shape (n,)
        Hand excitation [m].
    x0 : numpy.ndarray, shape (n, d)
        Initial states [m, rad, m/s, rad/s].
    T : numpy.ndarray, shape (n, 2·nsteps + 1)
        Torque at the stage times ``t0 + k·h/2`` [N·m].
    eX2, p1h, Gend, Gd, Alow : numpy.ndarray
        ETDRK4 coefficients, patient-first: ``e^{hA/2}`` (n, d, d),
        ``(h/2) φ1(hA/2) B`` (n, d, nq), the step matrix (n, d, 5·nq), the
        dense-output matrices (n, stride, nout or d, 5·nq; all d = 2·nq rows when
        the grid ends inside a step) and the lower rows of A (n, nq, d).
    bounds : numpy.ndarray, shape (nq,)
        Divergence limits [m, m, m, m, rad].
    t : numpy.ndarray, shape (nt,)
        Output times [s].
    stride, substeps, nsteps, nout : int
        Output intervals per step, steps per output interval, number of
        steps, stored rows (nq or d).

    Returns
    -------
    out : numpy.ndarray, shape (n, nout, nt)
        States on the grid, NaN from the first sample out of bounds.
    diverged : numpy.ndarray of bool, shape (n,)
    when : numpy.ndarray, shape (n,)
        Time of the first sample out of bounds [s], NaN if none.
    """
    n = x0.shape[0]
    out = np.empty((n, nout, t.size))
    when = np.full(n, np.nan)
    bad = np.zeros(n, dtype=np.bool_)
    # The null law: empty signals and law records of the closed loop's types, Cc None.
    e1, e2, e3, ei = np.empty(0), np.empty((0, 0)), np.empty((0, 0, 0)), np.empty(0, np.int64)
    signals = (e3, e3, T, ei, False, e3, ei, e1, ei)
    law = (e2, e2, e1, e1, np.empty(0, dtype=np.bool_), e1, np.inf, False, 0)
    patient_blocks(compiled_kernel("open_loop", module="_closedloop_numba"), n, fns, P, z0, x0,
                   (eX2, p1h, Gend, Gd, Alow), signals, None, law, None, bounds, t,
                   (int(stride), int(substeps), int(nsteps)), (out, e2, e2, when), bad)
    return out, bad, when


def reference_torques(nominal, params, refs, timepts, *, backend: str = "auto"):
    """Reference positions and the nominal and patient row-5 torques along them, in one pass.

    The Monte Carlo's references and torques: ``refs.sample(timepts,
    precision="double")`` followed by :func:`row5_torques`, without storing the
    rates and accelerations on the compiled path.

    Parameters
    ----------
    nominal : mapping
        Nominal parameters (scalars) [SI].
    params : mapping
        Patient parameters ``{name: array (n,) or scalar}`` [SI].
    refs : armctl.ReferenceBatch
        The n patients' references (:func:`armctl.reference_batch`).
    timepts : numpy.ndarray, shape (nt,)
        Times [s].
    backend : {"auto", "numpy", "numba"}, default "auto"

    Returns
    -------
    position : numpy.ndarray, shape (n, 5, nt)
        Held reference displacements [m, rad].
    applied, needed : numpy.ndarray, shape (n, nt)
        Row-5 torques [N·m] with the nominal and each patient's parameters.

    Notes
    -----
    The compiled path evaluates each reference as ``xf · c(t) + (x0 − xf) ·
    s(t)`` from the unit curves (:meth:`armctl.ReferenceBatch.unit_curves`)
    with the same products and sum as the double-precision evaluation of
    :class:`armctl.ReferenceBatch`, so both paths give the same numbers; it
    falls back to the numpy path for a batch with an individually refitted
    arm.
    """
    t = np.ascontiguousarray(timepts, dtype=float)
    if refs.linear is None or not refs.linear.all():
        states = refs.sample(t, precision="double")
        applied, needed = row5_torques(nominal, params, states.position, states.velocity,
                                       states.acceleration)
        return states.position, applied, needed
    n, nt = len(refs), t.size
    C = np.ascontiguousarray(np.stack([refs.unit_curves(t, k) for k in range(3)]))
    position = np.empty((n, refs.final.shape[1], nt))
    applied = np.empty((n, nt))
    needed = np.empty((n, nt))
    final = np.ascontiguousarray(refs.final, dtype=float)
    delta = np.ascontiguousarray(refs.initial - refs.final, dtype=float)
    reference_blocks(final, delta, C, nominal, params, position, applied, needed,
                     backend=backend)
    return position, applied, needed


def reference_blocks(final, delta, C, nominal, params, position, applied, needed=None,
                     velocity=None, *, backend: str = "auto"):
    """The references and the actuated-row torques along them, into the given arrays.

    The references ``final · c + delta · s`` from the unit curves ``C``
    (3, 2, nq, nt) (:meth:`armctl.ReferenceBatch.unit_curves` of orders 0–2) and
    the row-5 torques along them (eq. 4.19): ``position`` (n, nq, nt) [m, rad],
    ``applied`` (n, nt) with the ``nominal`` parameters and, when ``needed`` is
    given, with each patient's ``params`` [N·m]; ``velocity`` (n, nq, nt), when
    given, gets the reference rates [m/s, rad/s] (:func:`reference_torques`
    and the closed loop of :mod:`armctl.closedloop`). The compiled kernel runs
    one patient at a time, numpy :data:`NUMPY_BLOCK` patients at a time
    (cache-sized temporaries); both in blocks on threads.
    """
    from .trajectory import _unit_combination

    if resolve_backend(backend) == "numba":
        n = position.shape[0]
        patient_blocks(compiled_kernel("reftorque"), n, model_functions(nominal),
                       pack_parameters(nominal, 1)[0],
                       np.zeros((n, 0)) if needed is None else pack_parameters(params, n),
                       final, delta, C, position,
                       np.empty((0, 0, 0)) if velocity is None else velocity, applied,
                       np.empty((0, 0)) if needed is None else needed)
        return

    def block(b):
        q = _unit_combination(final[b], delta[b], C[0])
        qd = _unit_combination(final[b], delta[b], C[1])
        if velocity is not None:
            velocity[b] = qd
        qdd = _unit_combination(final[b], delta[b], C[2])
        position[b] = q
        pb = None if needed is None else {k: (v[b] if np.ndim(v) else v)
                                          for k, v in params.items()}
        torques = row5_torques(nominal, pb, q, qd, qdd)
        applied[b] = torques[0]
        if needed is not None:
            needed[b] = torques[1]
    map_blocks(block, position.shape[0], NUMPY_BLOCK)


def row5_torques(nominal, params, q, qd, qdd):
    """Nominal and patient actuated-row torques (eq. 4.19) along the same states [N·m].

    ``q, qd, qdd`` (n, nq, nt) [m, rad, /s, /s²]; returns ``applied, needed``
    (n, nt): :func:`~armctl.nonlinear.row5_torque` with the ``nominal`` and
    with each patient's ``params`` (with ``params`` None only the nominal torque
    is formed, the second is None).
    """
    from .nonlinear import row5_torque
    qs, qds, qdds = (np.moveaxis(np.asarray(a, dtype=float), 1, 0) for a in (q, qd, qdd))
    applied = row5_torque(qs, qds, qdds, dict(nominal))
    if params is None:
        return applied, None
    col = {k: (np.asarray(v, dtype=float)[:, None] if np.ndim(v) else v)
           for k, v in params.items()}
    return applied, row5_torque(qs, qds, qdds, col)


def error_statistics(simulated, reference, torque_error, timepts, band, ok=None, *,
                     backend: str = "auto"):
    """Final values, peaks, settling times and overshoots of the errors, in one pass.

    Parameters
    ----------
    simulated, reference : numpy.ndarray, shape (n, 5, nt)
        Simulated and reference displacements [m, rad].
    torque_error : numpy.ndarray, shape (n, nt)
        Needed minus applied torque [N·m].
    timepts : numpy.ndarray, shape (nt,)
        Times [s].
    band : float
        Settling band as a fraction of each signal's peak deviation from its
        final value [-].
    ok : numpy.ndarray of bool, shape (n,), optional
        Patients to evaluate (the others get NaN); default all.
    backend : {"auto", "numpy", "numba"}, default "auto"

    Returns
    -------
    dict
        ``final`` (n, 6): errors of the five DOFs and the torque error at
        ``timepts[-1]`` [m, rad, N·m]; ``peak`` (n, 6): max ``|e|``;
        ``settling_time`` (n, 6) [s]; ``overshoot`` (n, 6) [%].

    Notes
    -----
    Per signal ``e``: with ``d = e − e[-1]``, the settling time is the time
    after which ``|d|`` stays within ``band · max|d|`` (MATLAB ``stepinfo``'s
    definition applied to the error); the overshoot is
    ``100 · max(0, max_{j ≥ k} −sign(d_k) d_j) / |d_k|`` with ``k`` the index
    of ``max |d|`` (0 for a monotone return).
    """
    simulated = np.ascontiguousarray(simulated, dtype=float)
    reference = np.ascontiguousarray(reference, dtype=float)
    torque_error = np.ascontiguousarray(torque_error, dtype=float)
    t = np.ascontiguousarray(timepts, dtype=float)
    n = simulated.shape[0]
    ok = np.ones(n, dtype=bool) if ok is None else np.asarray(ok, dtype=bool)
    if resolve_backend(backend) == "numpy":
        return error_statistics_numpy(simulated, reference, torque_error, t, band, ok)
    nq = simulated.shape[1]
    out = {k: np.full((n, nq + 1), np.nan)
           for k in ("final", "peak", "settling_time", "overshoot")}
    patient_blocks(compiled_kernel("stats"), n, simulated, reference, torque_error, t,
                   float(band), ok, out["final"], out["settling_time"], out["overshoot"],
                   out["peak"])
    return out


def error_statistics_numpy(simulated, reference, torque_error, timepts, band, ok=None):
    """Numpy twin of :func:`error_statistics`: :func:`armctl.montecarlo.error_metrics`.

    Forms the errors block by block (:data:`NUMPY_BLOCK` patients at a time,
    so the temporaries stay in cache; the blocks run on threads,
    :func:`armctl._threads.map_blocks`) and applies the Monte Carlo's own
    settling-time and overshoot functions to each block; every reduction
    runs along one patient's time axis, so blocking changes no number.
    """
    from .montecarlo.statistics import error_metrics

    n, nq = simulated.shape[:2]
    ok = np.ones(n, dtype=bool) if ok is None else np.asarray(ok, dtype=bool)
    out = {k: np.full((n, nq + 1), np.nan)
           for k in ("final", "peak", "settling_time", "overshoot")}

    def block(b):
        errors = np.subtract(simulated[b], reference[b])
        okb = ok[b]
        out["settling_time"][b], out["overshoot"][b] = error_metrics(
            errors, torque_error[b], timepts, band, okb)
        if okb.any():
            rows = np.arange(n)[b][okb]
            out["final"][rows, :nq] = errors[okb, :, -1]
            out["final"][rows, nq] = torque_error[rows, -1]
            out["peak"][rows, :nq] = np.max(np.abs(errors[okb]), axis=-1)
            out["peak"][rows, nq] = np.max(np.abs(torque_error[rows]), axis=-1)
    map_blocks(block, n, NUMPY_BLOCK)
    return out
