"""The sensors and the actuator a sampled-data elbow controller is made for.

An exoskeleton's controller sees the arm through its sensors only, at the
sample instants, and acts on it through a motor that is neither instant nor
unlimited. :class:`Sensors` states what is measured and how well;
:class:`Actuator` how the commanded torque reaches the elbow. Each default is
a modelling choice, given with its reason in the attribute's description.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import check_int, positive_float
from ..thesis import TORQUE_LIMIT

__all__ = ["Sensors", "Actuator", "measurement_noise"]

# spawn_key suffix of the sampled sensors' noise streams (the patients' own factors
# use (i,), the continuous loops' sensor noise (i, 1)).
_NOISE_STREAM = 2


@dataclass(frozen=True)
class Sensors:
    """An encoder on the actuated joint and, optionally, one displacement sensor.

    Attributes
    ----------
    encoder_bits : int, default 17
        Resolution of the absolute encoder on the actuated coordinate: it
        reads the angle rounded to the step ``2π / 2**encoder_bits`` [rad]
        (17 bits: 4.79e-5 rad, 0.0027°), the resolution of the absolute
        encoders sold for robot joints and exoskeletons.
    encoder_noise : float, default 0.5
        Standard deviation of the encoder's reading noise before the rounding
        [counts]. Half a count makes a resting encoder toggle between two
        neighbouring counts, as real ones do, and makes the rounding error
        nearly white (variance ``step²/12 + (noise·step)²``).
    displacement : str or None, default "y1"
        The coordinate the displacement sensor measures (None: no such
        sensor). ``y1``, the shoulder's vertical displacement, is the one
        passive coordinate an exoskeleton's upper-arm cuff can measure
        against its own frame; the hand, the forearm and the rates are not
        measured (a design that needs them estimates them).
    displacement_noise : float, default 1e-4
        Standard deviation of the displacement sensor's white noise [m]
        (0.1 mm: a linear potentiometer or an LVDT on a cuff that moves on
        soft tissue; the cuff, not the transducer, sets the figure).
    """

    encoder_bits: int = 17
    encoder_noise: float = 0.5
    displacement: str | None = "y1"
    displacement_noise: float = 1e-4

    def __post_init__(self):
        bits = check_int("encoder_bits", self.encoder_bits, 1)
        if bits > 32:
            raise ValueError(f"encoder_bits must be at most 32, got {bits!r}")
        if not (math.isfinite(self.encoder_noise) and self.encoder_noise >= 0):
            raise ValueError(f"encoder_noise must be a finite number >= 0 [counts], got "
                             f"{self.encoder_noise!r}")
        if self.displacement is not None:
            if not isinstance(self.displacement, str):
                raise TypeError(f"displacement must be a coordinate name or None, got "
                                f"{self.displacement!r}")
            positive_float("displacement_noise", self.displacement_noise, "m")

    @property
    def encoder_step(self) -> float:
        """The encoder's quantisation step ``2π / 2**encoder_bits`` [rad]."""
        return 2.0 * math.pi / 2.0 ** self.encoder_bits

    def measured(self, model) -> tuple[str, ...]:
        """The measured coordinates of ``model``: its actuated one, then the displacement."""
        if self.displacement is None:
            return (model.actuated,)
        if self.displacement not in model.dofs or self.displacement == model.actuated:
            raise ValueError(f"displacement must be an unactuated coordinate of the "
                             f"{model.name!r} arm {model.dofs}, got {self.displacement!r}")
        return (model.actuated, self.displacement)

    def noise_std(self) -> np.ndarray:
        """Standard deviation of each measurement's error [rad, m].

        The encoder's is that of the rounding error with the noise before it,
        ``step·√(1/12 + encoder_noise²)`` (the Kalman filter's measurement
        noise); the displacement sensor's is ``displacement_noise``.
        """
        enc = self.encoder_step * math.sqrt(1.0 / 12.0 + self.encoder_noise ** 2)
        return np.array([enc] if self.displacement is None else [enc, self.displacement_noise])

    def read(self, y, noise) -> np.ndarray:
        """The sensors' readings of the true measured coordinates.

        Parameters
        ----------
        y : numpy.ndarray, shape (m, ...)
            True values of :meth:`measured` [rad, m] (absolute coordinates).
        noise : numpy.ndarray, shape (m, ...)
            The reading noise (:func:`measurement_noise`) [rad, m].

        Returns
        -------
        numpy.ndarray, shape (m, ...)
            The encoder's reading ``step·round((θ + noise)/step)``, then the
            displacement plus its noise.
        """
        out = np.asarray(y, dtype=float) + noise
        q = self.encoder_step
        out[0] = q * np.round(out[0] / q)
        return out

    def to_dict(self) -> dict:
        """The attributes (JSON-ready)."""
        return {"encoder_bits": int(self.encoder_bits),
                "encoder_noise": float(self.encoder_noise),
                "displacement": self.displacement,
                "displacement_noise": float(self.displacement_noise)}

    def __str__(self) -> str:
        enc = (f"{self.encoder_bits}-bit encoder (step {self.encoder_step:.3g} rad, "
               f"noise {self.encoder_noise:g} count)")
        if self.displacement is None:
            return enc
        return f"{enc}; {self.displacement} sensor (noise {self.displacement_noise:.3g} m)"


def measurement_noise(sensors: Sensors, indices, n_samples: int, seed: int = 0) -> np.ndarray:
    """Seeded reading noise of the sensors, per patient and sample.

    Parameters
    ----------
    sensors : Sensors
    indices : array_like of int
        Global patient indices; patient ``i`` draws from
        ``numpy.random.SeedSequence(seed, spawn_key=(i, 2))``, so its noise
        does not depend on the batch it is simulated in.
    n_samples : int
        Number of samples.
    seed : int, default 0
        Root seed.

    Returns
    -------
    numpy.ndarray, shape (m, n, n_samples)
        Encoder noise ``encoder_noise·step`` [rad] before the rounding, then
        the displacement sensor's [m].
    """
    idx = np.asarray(indices).reshape(-1)
    n_samples = check_int("n_samples", n_samples, 0)
    seed = check_int("seed", seed, 0)
    scale = np.array([sensors.encoder_noise * sensors.encoder_step]
                     + ([] if sensors.displacement is None else [sensors.displacement_noise]))
    out = np.empty((scale.size, idx.size, n_samples))
    for col, i in enumerate(idx.tolist()):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, _NOISE_STREAM)))
        out[:, col] = rng.standard_normal((scale.size, n_samples))
    return out * scale[:, None, None]


@dataclass(frozen=True)
class Actuator:
    """The elbow motor: a first-order lag, an optional rate limit, the saturation.

    ``Ṫ = clip((u − T)/time_constant, −rate_limit, rate_limit)`` with the
    command ``u`` held between samples and clipped to ±``torque_limit``.

    Attributes
    ----------
    time_constant : float, default 0.002
        Time constant of the torque response [s]: 2 ms is the closed current
        (torque) loop of a brushless joint drive, an 80 Hz torque bandwidth.
    rate_limit : float or None, default None
        Largest torque rate [N·m/s] (None: no limit). Off by default: the
        motor's voltage limit is not known for the thesis's arm.
    torque_limit : float, default :data:`armctl.thesis.TORQUE_LIMIT`
        Saturation of the command [N·m]: the thesis's 60 N·m (section 5.5).
    """

    time_constant: float = 2e-3
    rate_limit: float | None = None
    torque_limit: float = TORQUE_LIMIT

    def __post_init__(self):
        positive_float("time_constant", self.time_constant, "s")
        positive_float("torque_limit", self.torque_limit, "N·m")
        if self.rate_limit is not None:
            positive_float("rate_limit", self.rate_limit, "N·m/s")

    def rate(self, command, torque):
        """The torque rate ``Ṫ`` [N·m/s] for the held command and the present torque [N·m]."""
        r = (command - torque) / self.time_constant
        return r if self.rate_limit is None else np.clip(r, -self.rate_limit, self.rate_limit)

    def to_dict(self) -> dict:
        """The attributes (JSON-ready)."""
        return {"time_constant": float(self.time_constant),
                "rate_limit": None if self.rate_limit is None else float(self.rate_limit),
                "torque_limit": float(self.torque_limit)}

    def __str__(self) -> str:
        rate = "" if self.rate_limit is None else f", rate limit {self.rate_limit:g} N·m/s"
        return (f"actuator: lag {1e3 * self.time_constant:g} ms{rate}, "
                f"limit ±{self.torque_limit:g} N·m")
