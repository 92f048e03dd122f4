"""``monte_carlo``: the run, its chunks and where they execute."""

from __future__ import annotations

import time

import numpy as np

from .. import _validate, thesis
from ..engine import Engine, as_engine
from ..feedforward import TORQUE_LIMIT
from ..integrators import check_bounds
from ..params import ArmParameters
from ..patients import DEFAULT_Z0_RANGE, sample_patients
from .pipeline import _STATUS_DTYPE, default_stride, run_chunk
from .result import HistorySample, MonteCarloResult

__all__ = ["MODELS", "monte_carlo"]

#: Models a Monte Carlo can simulate (patients) and design with (feedforward): the
#: package's one list, :data:`armctl._validate.MODELS`.
MODELS: tuple[str, ...] = _validate.MODELS


def _version() -> str:
    from .. import __version__
    return __version__


class _Collector:
    """Per-patient arrays of the whole run, filled chunk by chunk (no concatenation).

    A run of one chunk keeps that chunk's arrays as they are (no copy).
    """

    def __init__(self, n, nt, histories, sample, model):
        self.n = n
        nq = self.nq = len(model.dofs)
        self.shapes = {
            "z0": ((n,), float), "factors": ((n, len(model.scaled_parameters)), float),
            "status": ((n,), _STATUS_DTYPE), "diverged_at": ((n,), float),
            "final_errors": ((n, nq), float), "final_torque_error": ((n,), float),
            "peak_torque": ((n,), float), "settling_time": ((n, nq + 1), float),
            "overshoot": ((n, nq + 1), float)}
        if histories:
            self.shapes.update(reference=((n, nq, nt), float), simulated=((n, nq, nt), float),
                               torque=((n, nt), float), torque_error=((n, nt), float))
        self.arrays = {}
        self.sample = np.asarray(sample, dtype=int)
        self.sample_parts = {}
        self.causes = {}
        self.method = None
        self.filled = 0

    @property
    def nbytes(self) -> int:
        """Bytes of the run's per-patient arrays."""
        return sum(int(np.prod(shape)) * np.dtype(dtype).itemsize
                   for shape, dtype in self.shapes.values())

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
                                 reference=np.zeros((0, self.nq, 0)),
                                 simulated=np.zeros((0, self.nq, 0)),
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
                seed: int = 0, t_final: float = 1.0, dt: float = 1e-3, *,
                z0_range=DEFAULT_Z0_RANGE, distribution: str = "uniform",
                feedforward: str | None = None, torque_limit: float | None = None,
                settling_threshold: float = 0.02, histories: bool = True,
                history_sample: int = 50, bounds=None, stride: int | None = None,
                controller=None, noise=None, engine: Engine | None = None) -> MonteCarloResult:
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
        Relative dispersion of the scaled parameters (thesis: ±6 %, :func:`armctl.sample_patients`).
    seed : int, default 0
        Root seed; the same seed gives the same patients whatever the
        chunking or executor (each patient has its own stream).
    t_final : float, default 1.0
        Simulated horizon [s] (the references reach the target at 1 s).
    dt : float, default 1e-3
        Output interval [s]; ``t_final / dt`` must be an integer.
    z0_range : (float, float), default (0.05, 0.25)
        Range of the excitations [m] (thesis: 5 to 25 cm).
    distribution : {"uniform", "normal"}, default "uniform"
        Distribution of the parameter factors.
    feedforward : {"linear", "nonlinear"}, optional
        Design model of the nominal feedforward (eq. 4.18 or 4.19) and target; default ``model``.
    torque_limit : float, optional
        Permissible torque [N·m] (section 5.5) of the summary: default 60 N·m
        in open loop; with ``controller=`` the controller's saturation (a
        Controller whose limit differs from ``torque_limit`` is a ValueError).
    settling_threshold : float, default 0.02
        Settling band as a fraction of each error's peak deviation.
    histories : bool, default True
        Keep the full (n, nq, nt) histories; False keeps per-patient final
        values and metrics plus the histories of ``history_sample`` patients.
    history_sample : int, default 50
        Patients whose histories a ``histories=False`` run keeps (a seeded
        choice, :func:`history_sample_indices`).
    bounds : sequence of nq floats, optional
        Bounds of the "diverged" status [m, rad] (:func:`armctl.integrators.divergence_limits`).
    stride : int, optional
        Output intervals per ETDRK4 step (nonlinear model), h = stride·dt;
        default :func:`armctl.montecarlo.pipeline.default_stride` (8, fewer
        when sensor noise needs it).
    controller : armctl.Controller or str, optional
        Close the loop with this feedback law beside the feedforward (a name of
        :data:`armctl.controllers.CONTROLLERS` is designed for ``p``; nonlinear patients
        only, :func:`armctl.simulate_closed_loop_batch`); ``torque`` is then the applied one.
    noise : armctl.SensorNoise or dict, optional
        Sensor noise of the closed loop, seeded per patient.
    engine : armctl.Engine, optional
        Execution: backend, threads, patients per chunk and the executor the
        chunks run on; default ``Engine()``.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    TypeError
        If ``p`` is not :class:`ArmParameters` or ``engine`` not an :class:`armctl.Engine`.
    ValueError
        For an invalid n, model, dispersion, horizon or step.
    ImportError
        For ``Engine(backend="numba")`` without numba (``pip install 'armctl[fast]'``).

    Notes
    -----
    Section 4.3 and 5.5; eqs. (4.3)–(4.19) for the references and torque.
    Each chunk is :func:`armctl.montecarlo.run_chunk`. A patient without an
    equilibrium is kept with status "no-equilibrium" (and the cause), one
    that leaves the bounds with "diverged"; statistics are over the "ok" ones.

    Examples
    --------
    >>> r = monte_carlo(ArmParameters.thesis(), n=4, seed=1)
    >>> r.simulated.shape, r.status.tolist()
    ((4, 5, 1001), ['ok', 'ok', 'ok', 'ok'])
    """
    _validate.check_params(p, "p")
    n = _validate.check_int("n", n, 1)
    engine = as_engine(engine)
    settings, timepts, controller, noise = _settings(
        p, n, engine, model=model, feedforward=feedforward, dispersion=dispersion, seed=seed,
        t_final=t_final, dt=dt, z0_range=z0_range, distribution=distribution,
        torque_limit=torque_limit, settling_threshold=settling_threshold, histories=histories,
        bounds=bounds, stride=stride, controller=controller, noise=noise)
    history_sample = _validate.check_int("history_sample", history_sample, 0)
    sample = [] if settings["histories"] else history_sample_indices(
        n, history_sample, seed).tolist()
    return _run(p, n, timepts, settings, sample, controller, noise, engine)


def _settings(p, n, engine, *, model, feedforward, dispersion, seed, t_final, dt, z0_range,
              distribution, torque_limit, settling_threshold, histories, bounds, stride,
              controller, noise):
    """``(settings, timepts, controller, noise)`` of :func:`monte_carlo`'s options, checked."""
    model = _validate.check_model(model, "model", MODELS)
    ff = model if feedforward is None else _validate.check_model(feedforward, "feedforward",
                                                                  MODELS)
    t_final = _validate.positive_float("t_final", t_final, "s")
    dt = _validate.positive_float("dt", dt, "s")
    nint = _validate.samples_per_interval(t_final, dt)
    settling_threshold = _validate.fraction("settling_threshold", settling_threshold)
    histories = _validate.check_bool("histories", histories)
    bounds = tuple(float(v) for v in check_bounds(bounds, p.model)[:, 0])
    if not all(np.isfinite(bounds)):
        raise ValueError(f"bounds must be finite [m, rad], got {bounds!r}")
    controller, noise, torque_limit = _feedback(p, controller, noise, model, torque_limit)
    stride = default_stride(dt, noise) if stride is None else _validate.check_int(
        "stride", stride, 1)
    if stride > nint:
        raise ValueError(f"stride={stride} output intervals per step is longer than the "
                         f"horizon ({nint} intervals of dt={dt:g} s in t_final={t_final:g} s)")
    # Validate the sampling options once, up front (the chunks redo it).
    sample_patients(p, n=0, dispersion=dispersion, seed=seed, z0_range=z0_range,
                    distribution=distribution)
    settings = {"seed": int(seed), "model": model, "feedforward": ff,
                "dispersion": float(dispersion), "distribution": distribution,
                "z0_range": tuple(float(v) for v in z0_range), "t_final": t_final, "dt": dt,
                "torque_limit": torque_limit, "settling_threshold": settling_threshold,
                "chunk_size": engine.chunks(n)[0].stop, "bounds": bounds, "stride": int(stride),
                "histories": histories, "backend": engine.resolved_backend(),
                "scaled_parameters": list(p.model.scaled_parameters),
                "controller": None if controller is None else controller.name,
                "noise": None if noise is None else noise.to_dict()}
    if p.model.name != "thesis":
        settings["arm"] = p.model.name
    return settings, dt * np.arange(nint + 1), controller, noise


def _feedback(p, controller, noise, model, torque_limit):
    """``(controller, noise, torque_limit)`` of a run, checked (see :func:`monte_carlo`)."""
    if controller is not None:
        from ..closedloop import check_closed_loop_options
        controller, noise = check_closed_loop_options(p, controller, noise, model,
                                                      torque_limit)
        return controller, noise, controller.torque_limit
    if noise is not None:
        raise ValueError("noise is sensor noise of a closed loop: pass controller= too")
    return None, None, _validate.positive_float(
        "torque_limit", TORQUE_LIMIT if torque_limit is None else torque_limit, "N·m")


def _run(p, n, timepts, settings, sample, controller, noise, engine) -> MonteCarloResult:
    """Run the checked ``settings``' chunks on ``engine`` and collect them into the result."""
    base = dict(settings, arm=p.model.name, nominal=p.to_dict(), timepts=timepts,
                controller=controller, noise=noise)
    specs = [dict(base, start=c.start, stop=c.stop,
                  sample=[i for i in sample if c.start <= i < c.stop]) for c in engine.chunks(n)]
    histories = settings["histories"]
    collect = _Collector(n, timepts.size, histories, sample, p.model)
    _validate.check_memory(f"n={n} patients with histories={histories} and "
                           f"{timepts.size} samples", collect.nbytes)
    t0 = time.perf_counter()
    engine.map(run_chunk, specs, desc="Monte Carlo", unit="chunk", sink=collect)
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
