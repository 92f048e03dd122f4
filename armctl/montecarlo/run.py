"""``monte_carlo``: the run, its chunks and where they execute."""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import threading
import time

import numpy as np

from .. import _validate, kernels, thesis
from .._io import forked_child_signals, signals_deferred
from .._progress import progress
from ..feedforward import TORQUE_LIMIT
from ..integrators import DIVERGENCE_LIMITS
from ..params import ArmParameters
from ..patients import DEFAULT_Z0_RANGE, SCALED_PARAMETERS, sample_patients
from .pipeline import _STATUS_DTYPE, default_stride, run_chunk
from .result import HistorySample, MonteCarloResult
from .statistics import CHANNELS

__all__ = ["MODELS", "monte_carlo"]

#: Models a Monte Carlo can simulate (patients) and design with (feedforward): the
#: package's one list, :data:`armctl._validate.MODELS`.
MODELS: tuple[str, ...] = _validate.MODELS
#: Seconds between two checks, in a worker process, that its parent is alive.
_PARENT_POLL = 0.5


def _version() -> str:
    from .. import __version__
    return __version__


# ---------------------------------------------------------------------------
# Worker processes that never outlive their parent
# ---------------------------------------------------------------------------
_parent_pid = None    # set in each worker by _worker_init


def _exit_if_orphaned():
    """Exit this worker at once if its parent is gone (re-parented, even after SIGKILL)."""
    if _parent_pid is not None and os.getppid() != _parent_pid:
        os._exit(1)


def _watch_parent():
    while True:
        time.sleep(_PARENT_POLL)
        _exit_if_orphaned()


class _QuietOnBrokenPipe:
    """A worker's stderr that drops what is written while a broken result pipe is handled.

    A worker that finishes a chunk just as its parent dies fails to send the
    result (BrokenPipeError), and multiprocessing prints that traceback from
    inside its ``except`` block; nobody is left to read it. Everything else
    passes through unchanged.
    """

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        if isinstance(sys.exc_info()[1], (BrokenPipeError, ConnectionResetError, EOFError)):
            return len(text)
        return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _worker_init(parent_pid):
    """Initializer of every worker process.

    SIGINT is ignored (Ctrl-C reaches the whole process group; the parent
    alone decides and terminates the pool), SIGTERM gets its default action
    (the parent's handler is inherited through fork), and a daemon thread
    exits the worker within :data:`_PARENT_POLL` s once the parent is gone —
    a worker blocked on its task pipe would otherwise wait forever.
    """
    global _parent_pid
    _parent_pid = parent_pid
    sys.stderr = _QuietOnBrokenPipe(sys.stderr)
    forked_child_signals()
    threading.Thread(target=_watch_parent, daemon=True, name="armctl-parent-watch").start()


def _terminate(pool, timeout: float = 5.0) -> None:
    """Stop ``pool`` after an interrupt; never hang.

    ``Pool.terminate`` first drains the task queue under its read lock, which
    an idle worker holds while it waits for a task, so it can wait on the
    pool's own handler threads. Run it with a timeout, and kill (SIGKILL)
    whatever worker is still alive after it.
    """
    workers = multiprocessing.active_children()
    stopper = threading.Thread(target=pool.terminate, daemon=True, name="armctl-pool-stop")
    stopper.start()
    stopper.join(timeout)
    for w in workers:
        if w.is_alive():
            w.kill()
            w.join(1.0)


def _indexed(item):
    i, spec = item
    chunk = run_chunk(spec)
    # A chunk finished after the parent died has nobody to go to: exit quietly
    # instead of failing on the broken result pipe (a BrokenPipeError traceback).
    _exit_if_orphaned()
    return i, chunk


def _import_distributed():
    try:
        import distributed
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("monte_carlo(client=...) needs Dask distributed: "
                          "pip install 'armctl[dask]'") from exc
    return distributed


def _execute(specs, workers, client, quiet, sink):
    """Run every chunk and hand each result to ``sink(i, chunk)`` as it arrives."""
    bar = progress(len(specs), "Monte Carlo", unit="chunk", quiet=quiet)
    try:
        if client is not None:
            distributed = _import_distributed()
            own = isinstance(client, str)
            cl = distributed.Client(client) if own else client
            try:
                futures = cl.map(run_chunk, specs, pure=False)
                index = {f.key: i for i, f in enumerate(futures)}
                for fut in distributed.as_completed(futures):
                    sink(index[fut.key], fut.result())
                    fut.release()
                    bar.update(1)
            finally:
                if own:
                    cl.close()
        elif workers <= 1 or len(specs) == 1:
            for i, spec in enumerate(specs):
                sink(i, run_chunk(spec))
                bar.update(1)
        else:
            with signals_deferred():  # a Ctrl-C during the forks is the parent's
                pool = multiprocessing.get_context().Pool(
                    processes=min(workers, len(specs)), initializer=_worker_init,
                    initargs=(os.getpid(),))
            try:
                for i, chunk in pool.imap_unordered(_indexed, enumerate(specs)):
                    sink(i, chunk)
                    bar.update(1)
            except BaseException:
                _terminate(pool)        # every worker gone, now, without waiting on the pool
                raise
            pool.close()
            pool.join()
    finally:
        bar.close()


class _Collector:
    """Per-patient arrays of the whole run, filled chunk by chunk (no concatenation).

    A run of one chunk keeps that chunk's arrays as they are (no copy).
    """

    def __init__(self, n, nt, histories, sample):
        self.n = n
        self.shapes = {
            "z0": ((n,), float), "factors": ((n, len(SCALED_PARAMETERS)), float),
            "status": ((n,), _STATUS_DTYPE), "diverged_at": ((n,), float),
            "final_errors": ((n, 5), float), "final_torque_error": ((n,), float),
            "peak_torque": ((n,), float), "settling_time": ((n, len(CHANNELS)), float),
            "overshoot": ((n, len(CHANNELS)), float)}
        if histories:
            self.shapes.update(reference=((n, 5, nt), float), simulated=((n, 5, nt), float),
                               torque=((n, nt), float), torque_error=((n, nt), float))
        self.arrays = {}
        self.sample = np.asarray(sample, dtype=int)
        self.sample_parts = {}
        self.causes = {}
        self.method = None
        self.filled = 0

    def __call__(self, i, chunk):
        a, b = chunk["start"], chunk["stop"]
        for k, (shape, dtype) in self.shapes.items():
            part = np.asarray(chunk[k])
            if a == 0 and b == self.n and part.shape == shape and part.dtype == dtype:
                self.arrays[k] = part
                continue
            if k not in self.arrays:
                self.arrays[k] = np.empty(shape, dtype=dtype)
            self.arrays[k][a:b] = part
        if "sample" in chunk:
            self.sample_parts[a] = chunk["sample"]
        self.causes.update(chunk["causes"])
        self.method = self.method or chunk["method"]
        self.filled += b - a

    def history_sample(self, histories):
        if histories:
            return None
        parts = [self.sample_parts[k] for k in sorted(self.sample_parts)]
        if not parts:
            return HistorySample(indices=np.zeros(0, dtype=int),
                                 reference=np.zeros((0, 5, 0)), simulated=np.zeros((0, 5, 0)),
                                 torque=np.zeros((0, 0)), torque_error=np.zeros((0, 0)))
        cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return HistorySample(**cat)


def history_sample_indices(n: int, k: int, seed: int) -> np.ndarray:
    """The k patients (sorted) whose histories a ``histories=False`` run keeps.

    Drawn without replacement from its own generator,
    ``default_rng([seed, 0x4D43])``, independent of the patients' streams
    and of the chunking.
    """
    k = min(int(k), int(n))
    if k <= 0:
        return np.zeros(0, dtype=int)
    rng = np.random.default_rng([int(seed), 0x4D43])
    return np.sort(rng.choice(int(n), size=k, replace=False))


def monte_carlo(p: ArmParameters, n: int = thesis.MONTE_CARLO.n_patients,
                model: str = "nonlinear", dispersion: float = thesis.MONTE_CARLO.dispersion,
                seed: int = 0, t_final: float = 1.0,
                dt: float = 1e-3, *, z0_range=DEFAULT_Z0_RANGE, distribution: str = "uniform",
                feedforward: str | None = None, torque_limit: float = TORQUE_LIMIT,
                settling_threshold: float = 0.02, chunk_size: int | None = None,
                workers: int | None = None, client=None, quiet: bool = False,
                histories: bool = True, history_sample: int = 50, bounds=DIVERGENCE_LIMITS,
                stride: int | None = None, backend: str = "auto",
                controller=None, noise=None) -> MonteCarloResult:
    """Simulate n random patients under the nominal feedforward torque (section 5.5).

    Parameters
    ----------
    p : ArmParameters
        Nominal parameters (Table 5.2 for the thesis).
    n : int, default 1000
        Number of patients (thesis: 1000).
    model : {"nonlinear", "linear"}, default "nonlinear"
        Patient model: eq. (3.43) (batched ETDRK4, :mod:`armctl.integrators`) or
        each patient's eq. (3.50) (exact discretization, batched).
    dispersion : float, default 0.06
        Relative parameter dispersion (thesis: ±6 %), see
        :func:`armctl.sample_patients`.
    seed : int, default 0
        Root seed; the same seed gives the same patients whatever the
        chunking, workers or cluster.
    t_final : float, default 1.0
        Simulated horizon [s] (the references reach the target at 1 s).
    dt : float, default 1e-3
        Output interval [s]; ``t_final / dt`` must be an integer.
    z0_range : (float, float), default (0.05, 0.25)
        Range of the excitations [m] (thesis: 5 to 25 cm).
    distribution : {"uniform", "normal"}, default "uniform"
        Distribution of the parameter factors.
    feedforward : {"linear", "nonlinear"}, optional
        Model the nominal feedforward and the target equilibrium are designed
        with; default: the same as ``model``. ``"linear"`` is eq. (4.18).
    torque_limit : float, default 60
        Permissible torque [N·m] (section 5.5), reported in the summary.
    settling_threshold : float, default 0.02
        Settling band as a fraction of each error's peak deviation.
    chunk_size : int, optional
        Patients per chunk (default ``min(n, 1000)``: one batched integration
        per chunk). Peak memory grows with the chunk, not with n, when
        ``histories=False``.
    workers : int, optional
        Local processes over the chunks (default: the number of CPUs, at
        most the number of chunks); 1, or a single chunk, runs in-process.
        Workers exit by themselves within 0.5 s if this process dies.
    client : dask.distributed.Client or str, optional
        Run the chunks on this Dask cluster (or scheduler address) instead.
        Each worker returns only its chunk's per-patient values (and the
        sampled histories), not its working arrays.
    quiet : bool, default False
        No progress bar (it is also silent when stderr is not a terminal).
    histories : bool, default True
        Keep the full (n, 5, nt) histories; False keeps per-patient final
        values and metrics plus the histories of ``history_sample`` patients
        (for 1e5–1e6 patients).
    history_sample : int, default 50
        Patients whose histories a ``histories=False`` run keeps (a seeded
        choice, :func:`history_sample_indices`).
    bounds : sequence of 5 floats
        Physical bounds for the "diverged" status [m, m, m, m, rad].
    stride : int, optional
        Output intervals per ETDRK4 step (nonlinear model), h = stride·dt.
        Default :func:`armctl.montecarlo.pipeline.default_stride`: 8 (h = 8 ms
        at dt = 1 ms, ~1e-7 m from rtol=1e-10 solves; 4 gives ~6e-9 m at
        1.3–1.5× the cost of the integration, docs/performance.md), fewer
        when sensor noise needs it (its sample time must be a whole number of
        steps: 4 for the default noise sampled every 4 ms).
    backend : {"auto", "numpy", "numba"}, default "auto"
        Batched numpy, or the compiled kernels of :mod:`armctl.kernels`
        (optional extra ``armctl[fast]``) for the ETDRK4 steps, the nominal
        and patient row-5 torques and the error metrics; "auto" is numba
        when it is importable. The results agree to 1e-12; the backend used
        is recorded in ``settings["backend"]``.
    controller : armctl.Controller or str, optional
        Close the loop: the feedforward plus this feedback law
        (:mod:`armctl.controllers`; a name of :data:`armctl.controllers.CONTROLLERS`
        is designed for ``p``), simulated batched by
        :func:`armctl.simulate_closed_loop_batch` (nonlinear patients only).
        ``torque`` is then the applied, saturated torque.
    noise : armctl.SensorNoise or dict, optional
        Sensor noise of the closed loop, seeded per patient (the same noise
        whatever the chunking or workers).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    TypeError
        If ``p`` is not :class:`ArmParameters`.
    ValueError
        For an invalid n, model, dispersion, horizon, step, or chunking.
    ImportError
        For ``client=`` without Dask installed (``pip install 'armctl[dask]'``),
        or ``backend="numba"`` without numba (``pip install 'armctl[fast]'``).

    Notes
    -----
    Section 4.3 and 5.5; eqs. (4.3)–(4.19) for the references and torque.
    Each chunk is :func:`armctl.montecarlo.run_chunk`: sample → equilibria →
    references → feedforward → simulate → metrics. A patient whose
    equilibrium does not exist is kept with status "no-equilibrium" (and the
    cause), a patient that leaves the bounds with "diverged"; statistics are
    over the "ok" patients and count the others.

    Examples
    --------
    >>> r = monte_carlo(ArmParameters.thesis(), n=4, seed=1, quiet=True, workers=1)
    >>> r.simulated.shape, r.status.tolist()
    ((4, 5, 1001), ['ok', 'ok', 'ok', 'ok'])
    """
    _validate.check_params(p, "p")
    n = _validate.check_int("n", n, 1)
    model = _validate.check_model(model, "model", MODELS)
    ff = model if feedforward is None else _validate.check_model(feedforward, "feedforward",
                                                                  MODELS)
    t_final = _validate.positive_float("t_final", t_final, "s")
    dt = _validate.positive_float("dt", dt, "s")
    nint = _validate.samples_per_interval(t_final, dt)
    torque_limit = _validate.positive_float("torque_limit", torque_limit, "N·m")
    settling_threshold = _validate.real_float("settling_threshold", settling_threshold)
    if not 0.0 < settling_threshold < 1.0:
        raise ValueError(f"settling_threshold must be in (0, 1), got {settling_threshold!r}")
    chunk_size = min(n, 1000) if chunk_size is None else _validate.check_int(
        "chunk_size", chunk_size, 1)
    if workers is None:
        workers = min(os.cpu_count() or 1, math.ceil(n / chunk_size))
    workers = _validate.check_int("workers", workers, 1)
    histories = _validate.check_bool("histories", histories)
    history_sample = _validate.check_int("history_sample", history_sample, 0)
    backend = kernels.resolve_backend(backend)
    try:
        bounds = tuple(float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be 5 positive numbers [m, m, m, m, rad], "
                         f"got {bounds!r}") from None
    if len(bounds) != 5 or not all(math.isfinite(b) and b > 0 for b in bounds):
        raise ValueError(f"bounds must be 5 positive numbers [m, m, m, m, rad], got {bounds!r}")
    if controller is not None:
        from ..closedloop import check_closed_loop_options
        controller, noise = check_closed_loop_options(p, controller, noise, model)
    elif noise is not None:
        raise ValueError("noise is sensor noise of a closed loop: pass controller= too")
    stride = default_stride(dt, noise) if stride is None else _validate.check_int(
        "stride", stride, 1)
    # Validate the sampling options once, up front (the chunks redo it).
    sample_patients(p, n=0, dispersion=dispersion, seed=seed, z0_range=z0_range,
                    distribution=distribution)
    timepts = dt * np.arange(nint + 1)
    settings = {"seed": int(seed), "model": model, "feedforward": ff,
                "dispersion": float(dispersion), "distribution": distribution,
                "z0_range": tuple(float(v) for v in z0_range), "t_final": t_final, "dt": dt,
                "torque_limit": torque_limit, "settling_threshold": settling_threshold,
                "chunk_size": int(chunk_size), "bounds": bounds, "stride": int(stride),
                "histories": histories, "backend": backend,
                "scaled_parameters": list(SCALED_PARAMETERS),
                "controller": None if controller is None else controller.name,
                "noise": None if noise is None else noise.to_dict()}
    sample = [] if histories else history_sample_indices(n, history_sample, seed).tolist()
    base = dict(settings, nominal=p.to_dict(), timepts=timepts, controller=controller,
                noise=noise)
    specs = []
    for s in range(0, n, chunk_size):
        e = min(s + chunk_size, n)
        specs.append(dict(base, start=s, stop=e, sample=[i for i in sample if s <= i < e]))
    collect = _Collector(n, timepts.size, histories, sample)
    t0 = time.perf_counter()
    _execute(specs, workers, client, quiet, collect)
    elapsed = time.perf_counter() - t0
    if collect.filled != n:   # pragma: no cover - a lost chunk would be a bug
        raise RuntimeError(f"Monte Carlo collected {collect.filled} of {n} patients")
    settings["method"] = collect.method
    a = collect.arrays
    return MonteCarloResult(
        nominal=p, z0=a["z0"], factors=a["factors"], timepts=timepts,
        reference=a.get("reference"), simulated=a.get("simulated"), torque=a.get("torque"),
        torque_error=a.get("torque_error"), status=a["status"], diverged_at=a["diverged_at"],
        final_errors=a["final_errors"], final_torque_error=a["final_torque_error"],
        peak_torque=a["peak_torque"], settling_time=a["settling_time"],
        overshoot=a["overshoot"], settings=settings, version=_version(), elapsed=elapsed,
        history_sample=collect.history_sample(histories), causes=collect.causes)
