"""Seeded sensor noise of the closed loops (:class:`SensorNoise`).

Patient ``i``'s noise comes from its own ``SeedSequence(seed, spawn_key=(i, 1))``
stream (the patients' own numbers use ``spawn_key=(i,)``), so results do not
depend on chunking or workers. Samples every ``sample_time`` are linearly
interpolated between samples (as ``control.input_output_response`` interpolates
its inputs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._validate import check_int, positive_float
from .arms import arm_model
from .controllers import check_noise_std

__all__ = ["SensorNoise"]

# spawn_key suffix of the noise streams (the patients' factors use (i,)).
_NOISE_STREAM = 1
# Most noise samples per patient and signal (1e7: 80 MB per patient of float64 samples).
_MAX_NOISE_SAMPLES = 1e7


@dataclass(frozen=True)
class SensorNoise:
    """Seeded, band-limited white sensor noise.

    Attributes
    ----------
    std : dict
        Standard deviation per measured signal (state names of ``model``)
        [m, rad, m/s, rad/s]; signals not named are noise-free.
    sample_time : float, default 0.004
        Interval of the independent samples [s]; the noise is linear between
        them (a bandwidth of about ``1/(2·sample_time)``). For the batched
        simulation it must be a multiple of the integrator step.
    seed : int, default 0
        Root seed; patient ``i`` draws from ``SeedSequence(seed,
        spawn_key=(i, 1))``, every state's signal in state order, so a
        signal's noise is the same whichever controller measures it.
    model : str, default "thesis"
        The arm model whose states are measured.
    """

    std: dict = field(default_factory=dict)
    sample_time: float = 4e-3
    seed: int = 0
    model: str = "thesis"

    def __post_init__(self):
        check_noise_std(self.std, arm_model(self.model))
        positive_float("noise sample_time", self.sample_time, "s")
        check_int("noise seed", self.seed, 0)

    def to_dict(self) -> dict:
        """``{"std": ..., "sample_time": ..., "seed": ...}`` (JSON-ready)."""
        d = {"std": {k: float(v) for k, v in self.std.items()},
             "sample_time": float(self.sample_time), "seed": int(self.seed)}
        return d if self.model == "thesis" else dict(d, model=self.model)

    def samples(self, indices, n_samples: int) -> np.ndarray:
        """Noise samples of the patients ``indices``, shape (n, 2·nq, n_samples)."""
        states = arm_model(self.model).states
        sig = np.array([float(self.std.get(s, 0.0)) for s in states])
        idx = np.asarray(indices).reshape(-1)
        out = np.empty((idx.size, len(states), n_samples))
        for row, i in enumerate(idx.tolist()):
            rng = np.random.default_rng(
                np.random.SeedSequence(self.seed, spawn_key=(int(i), _NOISE_STREAM)))
            # Time-major draws: sample k is the same whatever n_samples.
            out[row] = rng.standard_normal((n_samples, len(states))).T
        return out * sig[None, :, None]

    def signal(self, timepts, indices=(0,)) -> np.ndarray:
        """Noise at ``timepts`` (linear between samples), shape (n, 2·nq, nt).

        Parameters
        ----------
        timepts : array_like, shape (nt,)
            Times ≥ 0 [s].
        indices : sequence of int, default (0,)
            Patient indices.
        """
        ns, k, w = self.interpolation(timepts)
        S = self.samples(indices, ns)
        return S[:, :, k] * (1.0 - w) + S[:, :, k + 1] * w

    def interpolation(self, timepts):
        """Samples needed and the linear interpolation between them at ``timepts``.

        Parameters
        ----------
        timepts : array_like, shape (nt,)
            Times ≥ 0 [s].

        Returns
        -------
        n_samples : int
            Samples that cover ``timepts`` (for :meth:`samples`).
        k : numpy.ndarray of int, shape (nt,)
            Sample before each time.
        w : numpy.ndarray, shape (nt,)
            Weight of sample ``k + 1`` (the noise is ``S[k]·(1 − w) + S[k+1]·w``).
        """
        t = np.asarray(timepts, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)) or (t.size and t.min() < 0.0):
            raise ValueError("timepts must be a 1-D array of finite times >= 0 [s]")
        count = t.max() / self.sample_time if t.size else 0.0
        if not count <= _MAX_NOISE_SAMPLES:
            raise ValueError(f"noise sample_time={self.sample_time!r} s is too short for "
                             f"{t.max():g} s of timepts: {count:.3g} samples per patient and "
                             f"signal (at most {_MAX_NOISE_SAMPLES:.0e})")
        ns = int(math.floor(count + 1e-9)) + 2 if t.size else 2
        pos = t / self.sample_time
        k = np.minimum(np.floor(pos + 1e-9).astype(int), ns - 2)
        w = np.clip(pos - k, 0.0, 1.0)
        return ns, k, w
