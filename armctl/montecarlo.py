"""Monte Carlo over random patients under the analytic feedforward (sections 4.3, 5.5).

Scenario (thesis section 5.5): every patient rests in its own equilibrium
under its excitation z0 and the excitation is removed at t = 0. The
controller does not know the patient: the reference trajectories run from
the patient's *measured* initial displacements to the *nominal* arm's
unforced equilibrium, and the elbow torque is the feedforward of the
*nominal* parameters along them (eqs. 4.18/4.19, or row 5 of eq. 3.43),
applied open loop. Each patient's own model is simulated under that torque.

Definitions
-----------
errors
    ``simulated − reference`` displacements [m, rad].
torque
    The applied feedforward torque, designed from the nominal parameters
    [N·m].
torque_error
    The torque the *patient's own* model would need to follow the reference
    (row 5 of its equations evaluated on the reference, with the patient's
    parameters) minus the applied torque [N·m]. Zero for the nominal arm.
status
    ``"ok"``, or ``"diverged"`` when a state became NaN or left the physical
    bounds (:data:`armctl.batch.DEFAULT_BOUNDS`); a diverged patient is kept
    and flagged, its histories are NaN from then on, and it is left out of
    the statistics (which report the counts per status).
settling time
    Per patient and channel, the time after which ``|e(t) − e(t_final)|``
    stays within ``settle_band`` (default 2 %) of its peak over the run: the
    settling definition of MATLAB ``stepinfo`` applied to the error.

Execution
---------
Patients are cut into seeded chunks (patient i always gets the same numbers,
see :mod:`armctl.patients`); every chunk is simulated at once by
:mod:`armctl.batch`. Chunks run in this process, on local processes
(``workers``), or on a Dask cluster (``client``, optional extra
``armctl[dask]``). A tqdm progress bar (optional extra ``armctl[progress]``)
shows chunk completion when stderr is a terminal and ``quiet`` is False.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._io import atomic_open
from .batch import (
    DEFAULT_BOUNDS,
    batch_equilibrium,
    simulate_linear_batch,
    simulate_nonlinear_batch,
)
from .feedforward import TORQUE_LIMIT, feedforward_torque
from .linear import linear_matrices
from .model import (
    DOF_UNITS,
    DOFS,
    damping_matrix,
    equilibrium,
    load_vector,
    mass_matrix,
    stiffness_matrix,
)
from .nonlinear import nonlinear_equilibrium, row5_torque
from .params import ArmParameters
from .patients import SCALED_PARAMETERS, sample_patients
from .trajectory import ReferenceBatch, reference_batch

__all__ = ["MODELS", "STATUSES", "MonteCarloResult", "MonteCarloSummary", "monte_carlo"]

#: Models a Monte Carlo can simulate.
MODELS: tuple[str, ...] = ("nonlinear", "linear")
#: Patient status values.
STATUSES: tuple[str, ...] = ("ok", "diverged")
#: Channels of the settling-time table: the five DOFs and the torque error.
_CHANNELS: tuple[str, ...] = DOFS + ("torque_error",)
_FORMAT_VERSION = 1


def _version() -> str:
    from . import __version__
    return __version__


# ---------------------------------------------------------------------------
# One chunk (module level so that processes and Dask workers can pickle it)
# ---------------------------------------------------------------------------
def _settling_times(signal, t, band):
    """Time after which ``|x − x[-1]|`` stays within ``band``·peak, shape signal.shape[:-1]."""
    dev = np.abs(signal - signal[..., -1:])
    peak = np.max(dev, axis=-1, keepdims=True)
    outside = dev > band * peak
    outside[..., -1] = False
    any_out = outside.any(axis=-1)
    last = t.size - 1 - np.argmax(outside[..., ::-1], axis=-1)  # last index outside
    idx = np.minimum(last + 1, t.size - 1)
    return np.where(any_out, t[idx], t[0])


class _DoubleReferenceBatch(ReferenceBatch):
    """:class:`ReferenceBatch` evaluated in double precision by BLAS.

    ``ReferenceBatch`` sums its exponentials in extended precision, which is
    slow for a whole Monte Carlo chunk at thousands of times. Here the same
    coefficients (rounded to double) are summed by one matrix product per
    rate; the cancellation error is about 1e-16 × the largest coefficient
    relative to the travel (≤ 1e-9 relative for the thesis's knots), far
    below the simulation tolerance. The held ends are the parent's.
    """

    def _eval(self, t, order, hold):
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2, got {order!r}")
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            return super()._eval(t, order, hold)
        cache = self.__dict__.setdefault("_cache", {})
        key = (order, bool(hold), t.tobytes())
        if key not in cache:
            if len(cache) > 6:
                cache.clear()
            cache[key] = self._sum(t, order, hold)
            cache[key].setflags(write=False)
        return cache[key]

    def _sum(self, t, order, hold):
        C = self.coefficients
        N = C.shape[-1]
        k = np.arange(1, N + 1, dtype=float)
        out = np.empty((len(self), 5, t.size))
        for r in np.unique(self.rates):
            idx = np.flatnonzero(self.rates == r)
            basis = ((-r * k) ** order)[:, None] * np.exp(-r * np.multiply.outer(k, t))
            out[:, idx] = (C[:, idx].reshape(-1, N) @ basis).reshape(len(self), idx.size, -1)
        if hold:
            before, after = t < self.knots[0], t > self.knots[-1]
            if order == 0:
                if before.any():
                    out[:, :, before] = self.initial[:, :, None]
                if after.any():
                    out[:, :, after] = self.final[:, :, None]
            elif before.any() or after.any():
                out[:, :, before | after] = 0.0
        return out


def _fast_batch(refs: ReferenceBatch) -> _DoubleReferenceBatch:
    import dataclasses
    return _DoubleReferenceBatch(**{f.name: getattr(refs, f.name)
                                    for f in dataclasses.fields(refs)})


def _overshoots(signal):
    """Crossing past the final value after the largest excursion [%] of that excursion.

    With ``d = x − x[-1]`` and ``k`` the index of ``max |d|``: ``100 · max(0,
    max_{j ≥ k} −sign(d_k) d_j) / |d_k|``; 0 for a monotone return.
    """
    d = signal - signal[..., -1:]
    k = np.argmax(np.abs(d), axis=-1)
    dk = np.take_along_axis(d, k[..., None], axis=-1)
    after = np.arange(d.shape[-1]) >= k[..., None]
    cross = np.where(after, -np.sign(dk) * d, 0.0).max(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = 100.0 * np.maximum(cross, 0.0) / np.abs(dk[..., 0])
    return np.where(np.abs(dk[..., 0]) > 0, out, 0.0)


def _patient_row5_linear(patients):
    rows = [(mass_matrix(q)[4], damping_matrix(q)[4], stiffness_matrix(q)[4],
             float(load_vector(q)[4])) for q in patients]
    m5, c5, k5, f5 = (np.array(x) for x in zip(*rows, strict=True))
    return m5, c5, k5, f5


def _run_chunk(spec: dict) -> dict:
    """Simulate patients ``spec['start'] .. spec['stop']−1``; return arrays."""
    p = ArmParameters.from_dict(spec["nominal"])
    start, stop = spec["start"], spec["stop"]
    sample = sample_patients(p, n=stop - start, dispersion=spec["dispersion"],
                             seed=spec["seed"], z0_range=spec["z0_range"],
                             distribution=spec["distribution"], start=start)
    pats = sample.patients
    prm = sample.prm
    model, ff = spec["model"], spec["feedforward"]
    t = np.asarray(spec["timepts"])
    n = len(pats)

    # The patient's measured initial displacements (its own equilibrium under z0).
    if model == "nonlinear":
        q0 = batch_equilibrium(prm, z0=sample.z0)
    else:
        q0 = np.stack([equilibrium(q, z0=z) for q, z in zip(pats, sample.z0, strict=True)])
    # Target: the nominal arm's unforced equilibrium under the design model.
    qf = nonlinear_equilibrium(p) if ff == "nonlinear" else equilibrium(p)
    refs = _fast_batch(reference_batch(q0, qf))

    def feedforward(times):
        return feedforward_torque(p, refs, np.asarray(times), model=ff,
                                  limit=spec["torque_limit"]).torque

    applied = feedforward(t)

    def torque_fn(times):
        # The integrator's stage times are output times (h/2 = 2 ms on a 1 ms grid):
        # reuse the exact values computed there, evaluate any others.
        times = np.asarray(times, dtype=float)
        k = np.rint((times - t[0]) / (t[1] - t[0])).astype(int)
        on = (k >= 0) & (k < t.size)
        on[on] &= np.abs(t[k[on]] - times[on]) <= 1e-9 * (t[1] - t[0])
        if on.all():
            return applied[:, k]
        out = np.empty((n, times.size))
        out[:, on] = applied[:, k[on]]
        out[:, ~on] = feedforward(times[~on])
        return out

    if model == "nonlinear":
        x0 = np.hstack([q0, np.zeros((n, 5))])
        res = simulate_nonlinear_batch(prm, x0, t, torque_fn, z0=0.0, stride=spec["stride"],
                                       velocities=False, bounds=spec["bounds"])
        simulated = res.states
        method = res.method
    else:
        AB = [linear_matrices(q) for q in pats]
        A = np.stack([a for a, _ in AB])
        B = np.stack([b[:, 0] for _, b in AB])
        off = np.stack([equilibrium(q) for q in pats])
        y0 = np.hstack([q0 - off, np.zeros((n, 5))])
        res = simulate_linear_batch(A, B, y0, t, applied, offset=off,
                                    bounds=spec["bounds"])
        simulated = res.states[:, :5]
        method = res.method

    qr, qdr, qddr = refs.states(t)
    reference = qr
    if ff == "linear":
        m5, c5, k5, f5 = _patient_row5_linear(pats)
        needed = (np.einsum("nj,njt->nt", m5, qddr) + np.einsum("nj,njt->nt", c5, qdr)
                  + np.einsum("nj,njt->nt", k5, qr) - f5[:, None])
    else:
        prm_col = {k: (v[:, None] if np.ndim(v) else v) for k, v in prm.items()}
        needed = row5_torque(np.moveaxis(qr, 1, 0), np.moveaxis(qdr, 1, 0),
                             np.moveaxis(qddr, 1, 0), prm_col)
    torque_error = needed - applied
    errors = simulated - reference
    ok = res.status == "ok"
    with np.errstate(invalid="ignore"):
        settle = np.full((n, len(_CHANNELS)), np.nan)
        over = np.full((n, len(_CHANNELS)), np.nan)
        if ok.any():
            settle[ok, :5] = _settling_times(errors[ok], t, spec["settle_band"])
            settle[ok, 5] = _settling_times(torque_error[ok], t, spec["settle_band"])
            over[ok, :5] = _overshoots(errors[ok])
            over[ok, 5] = _overshoots(torque_error[ok])
    out = {
        "start": start, "stop": stop,
        "patients": pats, "z0": sample.z0, "factors": sample.factors,
        "status": res.status.astype("U8"), "diverged_at": res.diverged_at,
        "final_errors": errors[:, :, -1], "final_torque_error": torque_error[:, -1],
        "peak_torque": np.max(np.abs(applied), axis=1),
        "settling_time": settle, "overshoot": over, "method": method,
    }
    if spec["histories"]:
        out.update(reference=reference, simulated=simulated, torque=applied,
                   torque_error=torque_error)
    return out


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------
def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {k: float("nan") for k in ("mean", "std", "min", "max", "p1", "p99")}
    return {"mean": float(np.mean(x)), "std": float(np.std(x)), "min": float(np.min(x)),
            "max": float(np.max(x)), "p1": float(np.percentile(x, 1)),
            "p99": float(np.percentile(x, 99))}


@dataclass
class MonteCarloSummary:
    """Statistics of a Monte Carlo run (see :meth:`MonteCarloResult.summary`).

    Attributes
    ----------
    final_errors : dict
        Per DOF: mean, std, min, max, 1st and 99th percentiles of the error
        at ``t_final`` [m or rad] over the "ok" patients.
    final_torque_error : dict
        The same statistics of the torque error at ``t_final`` [N·m].
    peak_torque : dict
        Statistics of each patient's peak ``|T|`` [N·m], with
        ``above_limit`` (count) and ``limit`` [N·m].
    settling_time : dict
        Per channel (DOFs and torque_error): max and 99th percentile over
        patients of the settling time [s] and the band used.
    overshoot : dict
        Per channel: max and 99th percentile of the error overshoot [%].
    counts : dict
        Patients per status.
    settings : dict
        The run's settings (seed, model, dispersion, ...).
    """

    final_errors: dict
    final_torque_error: dict
    peak_torque: dict
    settling_time: dict
    overshoot: dict
    counts: dict
    settings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain, JSON-serialisable dictionary."""
        return {"final_errors": self.final_errors,
                "final_torque_error": self.final_torque_error,
                "peak_torque": self.peak_torque, "settling_time": self.settling_time,
                "overshoot": self.overshoot, "counts": self.counts, "settings": self.settings}

    def to_json(self, indent: int | None = 2) -> str:
        """The summary as JSON (NaN written as null)."""
        def clean(x):
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            if isinstance(x, float) and not math.isfinite(x):
                return None
            return x
        return json.dumps(clean(self.to_dict()), indent=indent)

    def __str__(self) -> str:
        s = self.settings
        lines = [f"Monte Carlo: {sum(self.counts.values())} patients, model={s.get('model')}, "
                 f"feedforward={s.get('feedforward')}, dispersion=±{s.get('dispersion')} "
                 f"({s.get('distribution')}), seed={s.get('seed')}",
                 "status: " + ", ".join(f"{k} {v}" for k, v in self.counts.items()),
                 "",
                 f"Final errors at t = {s.get('t_final')} s (simulated − reference):",
                 f"{'channel':<14}{'mean':>12}{'std':>12}{'min':>12}{'max':>12}"
                 f"{'p1':>12}{'p99':>12}"]

        def row(name, d, scale=1.0):
            return f"{name:<14}" + "".join(f"{d[k] * scale:>12.3e}"
                                            for k in ("mean", "std", "min", "max", "p1", "p99"))

        for dof in DOFS:
            lines.append(row(f"{dof} [{DOF_UNITS[dof]}]", self.final_errors[dof]))
        lines.append(row("theta [deg]", self.final_errors["theta"], 180.0 / math.pi))
        lines.append(row("T error [N·m]", self.final_torque_error))
        pk = self.peak_torque
        lines += ["", f"Peak |T| [N·m]: max {pk['max']:.4g}, p99 {pk['p99']:.4g}, "
                  f"mean {pk['mean']:.4g}; {pk['above_limit']} patient(s) above "
                  f"{pk['limit']:g} N·m",
                  "",
                  f"Settling time [s] (error within {self.settling_time['band'] * 100:g} % of "
                  "its peak deviation from the final value):",
                  f"{'':<14}{'settling [s]':>20}{'overshoot [%]':>20}",
                  f"{'channel':<14}{'max':>10}{'p99':>10}{'max':>10}{'p99':>10}"]
        for ch in _CHANNELS:
            d, o = self.settling_time[ch], self.overshoot[ch]
            lines.append(f"{ch:<14}{d['max']:>10.4f}{d['p99']:>10.4f}{o['max']:>10.3g}"
                         f"{o['p99']:>10.3g}")
        lines.append("(overshoot: how far an error crosses its final value after its largest "
                     "excursion, in % of that excursion)")
        return "\n".join(lines)


@dataclass
class MonteCarloResult:
    """Outcome of :func:`monte_carlo`.

    Attributes
    ----------
    nominal : ArmParameters
        Nominal parameters the feedforward was designed from.
    patients : list of ArmParameters
        The simulated patients.
    z0 : numpy.ndarray, shape (n,)
        Excitation of each patient before t = 0 [m].
    factors : numpy.ndarray, shape (n, 18)
        Scale factors of :data:`armctl.patients.SCALED_PARAMETERS`.
    timepts : numpy.ndarray, shape (nt,)
        Output times [s].
    reference, simulated : numpy.ndarray, shape (n, 5, nt) or None
        Absolute reference and simulated displacements [m, rad] (None when
        run with ``histories=False``).
    torque : numpy.ndarray, shape (n, nt) or None
        Applied (nominal feedforward) elbow torque [N·m].
    torque_error : numpy.ndarray, shape (n, nt) or None
        Torque the patient's own model needs along the reference minus the
        applied torque [N·m].
    status : numpy.ndarray of str, shape (n,)
        ``"ok"`` or ``"diverged"``.
    diverged_at : numpy.ndarray, shape (n,)
        First time out of bounds [s] (NaN when ok).
    final_errors : numpy.ndarray, shape (n, 5)
        Errors at ``t_final`` [m, rad].
    final_torque_error : numpy.ndarray, shape (n,)
        Torque error at ``t_final`` [N·m].
    peak_torque : numpy.ndarray, shape (n,)
        Peak ``|torque|`` of each patient [N·m].
    settling_time : numpy.ndarray, shape (n, 6)
        Settling time of each error (five DOFs, then torque error) [s].
    overshoot : numpy.ndarray, shape (n, 6)
        Overshoot of each error past its final value after its largest
        excursion, in % of that excursion [%].
    settings : dict
        Seed, model, feedforward model, dispersion, distribution, z0 range,
        t_final, dt, torque limit, settle band, chunk size, method.
    version : str
        armctl version that produced the run.
    elapsed : float
        Wall-clock time of the run [s].
    """

    nominal: ArmParameters
    patients: list
    z0: np.ndarray
    factors: np.ndarray
    timepts: np.ndarray
    reference: np.ndarray | None
    simulated: np.ndarray | None
    torque: np.ndarray | None
    torque_error: np.ndarray | None
    status: np.ndarray
    diverged_at: np.ndarray
    final_errors: np.ndarray
    final_torque_error: np.ndarray
    peak_torque: np.ndarray
    settling_time: np.ndarray
    overshoot: np.ndarray
    settings: dict
    version: str
    elapsed: float = float("nan")

    @property
    def n(self) -> int:
        """Number of patients."""
        return len(self.patients)

    @property
    def errors(self) -> np.ndarray | None:
        """``simulated − reference``, shape (n, 5, nt) [m, rad]."""
        if self.simulated is None:
            return None
        return self.simulated - self.reference

    @property
    def seed(self) -> int:
        """Root seed of the patients."""
        return int(self.settings["seed"])

    def summary(self) -> MonteCarloSummary:
        """Per-DOF final-error statistics, peak torque, settling times, status counts.

        Statistics are over the "ok" patients; diverged ones are counted.
        """
        ok = self.status == "ok"
        fe = {d: _stats(self.final_errors[ok, i]) for i, d in enumerate(DOFS)}
        pk = _stats(self.peak_torque[ok])
        limit = float(self.settings.get("torque_limit", TORQUE_LIMIT))
        pk["above_limit"] = int(np.sum(self.peak_torque[ok] > limit))
        pk["limit"] = limit
        st = {"band": float(self.settings.get("settle_band", 0.02))}
        ov = {}
        for i, ch in enumerate(_CHANNELS):
            for dest, arr in ((st, self.settling_time), (ov, self.overshoot)):
                x = arr[ok, i]
                dest[ch] = {"max": float(np.max(x)) if x.size else float("nan"),
                            "p99": float(np.percentile(x, 99)) if x.size else float("nan")}
        counts = {s: int(np.sum(self.status == s)) for s in STATUSES}
        settings = {k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in self.settings.items()}
        return MonteCarloSummary(final_errors=fe,
                                 final_torque_error=_stats(self.final_torque_error[ok]),
                                 peak_torque=pk, settling_time=st, overshoot=ov,
                                 counts=counts,
                                 settings=settings)

    def __str__(self) -> str:
        return str(self.summary())

    def plot(self, kind: str = "errors"):
        """Figure of the run: ``"errors"`` histories or ``"final"`` histograms.

        Parameters
        ----------
        kind : {"errors", "final"}, default "errors"
            ``"errors"``: every patient's error history per DOF [m, deg] and
            the applied torque [N·m] (Figs. 5.25–5.30); ``"final"``:
            histograms of the final errors and torque error (Figs. 5.31–5.36).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt
        from matplotlib.collections import LineCollection

        if kind not in ("errors", "final"):
            raise ValueError(f"kind must be 'errors' or 'final', got {kind!r}")
        fig, axes = plt.subplots(3, 2, figsize=(10, 9))
        axes = axes.ravel()
        ok = self.status == "ok"
        if kind == "errors":
            if self.simulated is None:
                raise ValueError("this run kept no histories (histories=False); "
                                 "use kind='final'")
            t = self.timepts
            E = self.errors
            series = [E[:, k] * (180 / math.pi if d == "theta" else 1.0)
                      for k, d in enumerate(DOFS)] + [self.torque]
            units = ["m", "m", "m", "m", "deg", "N·m"]
            for ax, Y, name, unit in zip(axes, series, DOFS + ("applied torque",), units,
                                         strict=True):
                segs = np.stack([np.broadcast_to(t, Y.shape), Y], axis=-1)
                ax.add_collection(LineCollection(segs, linewidths=0.3, alpha=0.35))
                ax.set_xlim(t[0], t[-1])
                lo, hi = np.nanmin(Y), np.nanmax(Y)
                pad = 0.05 * (hi - lo or 1.0)
                ax.set_ylim(lo - pad, hi + pad)
                ax.set_title(name if name == "applied torque" else f"{name} error")
                ax.set_ylabel(f"[{unit}]")
                ax.set_xlabel("t [s]")
                ax.grid(True, alpha=0.3)
        else:
            finals = [self.final_errors[ok, k] * (180 / math.pi if d == "theta" else 1.0)
                      for k, d in enumerate(DOFS)] + [self.final_torque_error[ok]]
            units = ["m", "m", "m", "m", "deg", "N·m"]
            for ax, x, name, unit in zip(axes, finals, DOFS + ("torque",), units, strict=True):
                ax.hist(x, bins=40)
                ax.set_title(f"final {name} error")
                ax.set_xlabel(f"[{unit}]")
                ax.set_ylabel("patients")
                ax.grid(True, alpha=0.3)
        fig.suptitle(f"Monte Carlo, {int(ok.sum())} of {self.n} patients ok "
                     f"({self.settings['model']} patients, {self.settings['feedforward']} "
                     "feedforward)")
        fig.tight_layout()
        return fig

    # -- persistence ------------------------------------------------------
    def save(self, path) -> Path:
        """Write the run to a ``.npz`` file, atomically.

        The file holds every array plus a JSON header with the seed, the
        settings, the armctl version and the nominal parameters. It is
        written to a temporary file in the same directory and renamed, so a
        reader never sees a partial file. npz, not NetCDF: it needs nothing
        beyond numpy and round-trips every array bit for bit.

        Parameters
        ----------
        path : str or path-like
            Destination (conventionally ``*.npz``).

        Returns
        -------
        pathlib.Path
        """
        path = Path(path)
        header = {"format": _FORMAT_VERSION, "armctl_version": self.version,
                  "seed": self.seed, "settings": _jsonable(self.settings),
                  "nominal": self.nominal.to_dict(), "elapsed": self.elapsed,
                  "parameter_names": list(self.nominal.to_dict())}
        arrays = {
            "header": np.array(json.dumps(header)),
            "patients": np.array([list(q.to_dict().values()) for q in self.patients]),
            "z0": self.z0, "factors": self.factors, "timepts": self.timepts,
            "status": self.status.astype("U8"), "diverged_at": self.diverged_at,
            "final_errors": self.final_errors, "final_torque_error": self.final_torque_error,
            "peak_torque": self.peak_torque, "settling_time": self.settling_time,
            "overshoot": self.overshoot,
        }
        for name in ("reference", "simulated", "torque", "torque_error"):
            value = getattr(self, name)
            if value is not None:
                arrays[name] = value
        with atomic_open(path, "wb") as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path) -> MonteCarloResult:
        """Read a run written by :meth:`save`.

        Raises
        ------
        ValueError
            If the file is not an armctl Monte Carlo file.
        """
        path = Path(path)
        with np.load(path, allow_pickle=False) as data:
            if "header" not in data:
                raise ValueError(f"{path}: not an armctl Monte Carlo file (no header)")
            header = json.loads(str(data["header"]))
            if header.get("format") != _FORMAT_VERSION:
                raise ValueError(f"{path}: unsupported Monte Carlo file format "
                                 f"{header.get('format')!r}")
            names = header["parameter_names"]
            patients = [ArmParameters.from_dict(dict(zip(names, row.tolist(), strict=True)))
                        for row in data["patients"]]
            get = {k: (data[k] if k in data else None)
                   for k in ("reference", "simulated", "torque", "torque_error")}
            settings = header["settings"]
            for k in ("z0_range", "bounds"):
                if k in settings and isinstance(settings[k], list):
                    settings[k] = tuple(settings[k])
            return cls(nominal=ArmParameters.from_dict(header["nominal"]), patients=patients,
                       z0=data["z0"], factors=data["factors"], timepts=data["timepts"],
                       status=data["status"], diverged_at=data["diverged_at"],
                       final_errors=data["final_errors"],
                       final_torque_error=data["final_torque_error"],
                       peak_torque=data["peak_torque"], settling_time=data["settling_time"],
                       overshoot=data["overshoot"],
                       settings=settings, version=header["armctl_version"],
                       elapsed=float(header.get("elapsed", float("nan"))), **get)


def _jsonable(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


# ---------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------
def _progress(total, quiet):
    """A tqdm bar on a terminal, else a silent stand-in."""
    if quiet or not getattr(sys.stderr, "isatty", lambda: False)():
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # optional extra armctl[progress]
        return None
    return tqdm(total=total, unit="chunk", desc="Monte Carlo", file=sys.stderr)


def _import_distributed():
    try:
        import distributed
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("monte_carlo(client=...) needs Dask distributed: "
                          "pip install 'armctl[dask]'") from exc
    return distributed


def _run_chunks(specs, workers, client, quiet):
    bar = _progress(len(specs), quiet)
    results = [None] * len(specs)
    try:
        if client is not None:
            distributed = _import_distributed()
            own = isinstance(client, str)
            cl = distributed.Client(client) if own else client
            try:
                futures = cl.map(_run_chunk, specs, pure=False)
                index = {f.key: i for i, f in enumerate(futures)}
                for fut in distributed.as_completed(futures):
                    results[index[fut.key]] = fut.result()
                    if bar is not None:
                        bar.update(1)
            finally:
                if own:
                    cl.close()
        elif workers <= 1 or len(specs) == 1:
            for i, spec in enumerate(specs):
                results[i] = _run_chunk(spec)
                if bar is not None:
                    bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=min(workers, len(specs))) as pool:
                futs = {pool.submit(_run_chunk, spec): i for i, spec in enumerate(specs)}
                for fut in as_completed(futs):
                    results[futs[fut]] = fut.result()
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return results


def _check_positive(name, value, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number [{unit}], got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number [{unit}], got {value!r}")
    return v


def monte_carlo(p: ArmParameters, n: int = 1000, model: str = "nonlinear",
                dispersion: float = 0.06, seed: int = 0, t_final: float = 1.0,
                dt: float = 1e-3, *, z0_range=(0.05, 0.25), distribution: str = "uniform",
                feedforward: str | None = None, torque_limit: float = TORQUE_LIMIT,
                settle_band: float = 0.02, chunk_size: int | None = None,
                workers: int | None = None, client=None, quiet: bool = False,
                histories: bool = True, bounds=DEFAULT_BOUNDS,
                stride: int = 4) -> MonteCarloResult:
    """Simulate n random patients under the nominal feedforward torque (section 5.5).

    Parameters
    ----------
    p : ArmParameters
        Nominal parameters (Table 5.2 for the thesis).
    n : int, default 1000
        Number of patients (thesis: 1000).
    model : {"nonlinear", "linear"}, default "nonlinear"
        Patient model: eq. (3.43) (batched ETDRK4, :mod:`armctl.batch`) or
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
    settle_band : float, default 0.02
        Settling band as a fraction of each error's peak deviation.
    chunk_size : int, optional
        Patients per chunk (default ``min(n, 1000)``: one batched integration
        per chunk; larger chunks amortise the per-step overhead better).
    workers : int, optional
        Local processes over the chunks (default: the number of CPUs, at
        most the number of chunks); 1, or a single chunk, runs in-process.
    client : dask.distributed.Client or str, optional
        Run the chunks on this Dask cluster (or scheduler address) instead.
    quiet : bool, default False
        No progress bar (it is also silent when stderr is not a terminal).
    histories : bool, default True
        Keep the full (n, 5, nt) histories; False keeps the per-patient
        statistics only (for 1e5–1e6 patients).
    bounds : sequence of 5 floats
        Physical bounds for the "diverged" status [m, m, m, m, rad].
    stride : int, default 4
        Output intervals per ETDRK4 step (nonlinear model): h = stride·dt =
        4 ms by default, ~1e-8 m from rtol=1e-10 solves (docs/performance.md).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ValueError
        For an invalid n, model, dispersion, horizon, step, or chunking.
    ImportError
        For ``client=`` without Dask installed (``pip install 'armctl[dask]'``).

    Notes
    -----
    Section 4.3 and 5.5; eqs. (4.3)–(4.19) for the references and torque.

    Examples
    --------
    >>> r = monte_carlo(ArmParameters.thesis(), n=4, seed=1, quiet=True, workers=1)
    >>> r.simulated.shape, r.status.tolist()
    ((4, 5, 1001), ['ok', 'ok', 'ok', 'ok'])
    """
    if not isinstance(p, ArmParameters):
        raise TypeError(f"p must be ArmParameters, got {type(p).__name__}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    ff = model if feedforward is None else feedforward
    if ff not in MODELS:
        raise ValueError(f"feedforward must be one of {MODELS} or None, got {feedforward!r}")
    t_final = _check_positive("t_final", t_final, "s")
    dt = _check_positive("dt", dt, "s")
    nint = round(t_final / dt)
    if nint < 1 or abs(nint * dt - t_final) > 1e-9 * t_final:
        raise ValueError(f"t_final / dt must be a positive integer, got t_final={t_final!r} s, "
                         f"dt={dt!r} s")
    torque_limit = _check_positive("torque_limit", torque_limit, "N·m")
    settle_band = float(settle_band)
    if not 0.0 < settle_band < 1.0:
        raise ValueError(f"settle_band must be in (0, 1), got {settle_band!r}")
    if chunk_size is None:
        chunk_size = min(n, 1000)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) \
            or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if workers is None:
        workers = min(os.cpu_count() or 1, math.ceil(n / chunk_size))
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    # Validate the sampling options once, up front (the chunks redo it).
    sample_patients(p, n=0, dispersion=dispersion, seed=seed, z0_range=z0_range,
                    distribution=distribution)
    timepts = dt * np.arange(nint + 1)
    settings = {"seed": int(seed), "model": model, "feedforward": ff,
                "dispersion": float(dispersion), "distribution": distribution,
                "z0_range": tuple(float(v) for v in z0_range), "t_final": t_final, "dt": dt,
                "torque_limit": torque_limit, "settle_band": settle_band,
                "chunk_size": int(chunk_size), "bounds": tuple(float(b) for b in bounds),
                "stride": int(stride), "scaled_parameters": list(SCALED_PARAMETERS)}
    base = dict(settings, nominal=p.to_dict(), timepts=timepts, histories=bool(histories))
    specs = [dict(base, start=s, stop=min(s + chunk_size, n)) for s in range(0, n, chunk_size)]
    t0 = time.perf_counter()
    chunks = _run_chunks(specs, int(workers), client, quiet)
    elapsed = time.perf_counter() - t0
    settings["method"] = chunks[0]["method"]

    def cat(key):
        return np.concatenate([c[key] for c in chunks]) if key in chunks[0] else None

    patients = [q for c in chunks for q in c["patients"]]
    return MonteCarloResult(
        nominal=p, patients=patients, z0=cat("z0"), factors=cat("factors"), timepts=timepts,
        reference=cat("reference"), simulated=cat("simulated"), torque=cat("torque"),
        torque_error=cat("torque_error"), status=cat("status"),
        diverged_at=cat("diverged_at"), final_errors=cat("final_errors"),
        final_torque_error=cat("final_torque_error"), peak_torque=cat("peak_torque"),
        settling_time=cat("settling_time"), overshoot=cat("overshoot"), settings=settings,
        version=_version(),
        elapsed=elapsed)
