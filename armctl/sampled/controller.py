"""The sampled-data controller record: a discrete law, its loop and its margins.

Every sampled-data design of :mod:`armctl.sampled.design` is one record: a
discrete state-space law on the readings' deviations ``e_k = y_k − y_set``
(the setpoint is the design equilibrium), with an optional switching term
(the sliding-mode law) and the saturation::

    u_lin = Ck ξ + Dk e                       linear part [N·m]
    u     = u_lin − η·sw(s),  s = Cs ξ + Ds e sw = sign, or s/φ clipped to ±1
    u_sat = clip(u, −T_max, T_max)            the command sent (after the delay)
    ξ⁺    = Ak ξ + Bk e + Bu (u_sat − u_lin) + Baw (u_sat − u)
                                              (estimator input; anti-windup)

The loop that runs is broken at the command: ``L(z) = −K(z) P(z)`` with
``P`` the discrete plant of :mod:`armctl.sampled.plant` (hold, actuator lag
and delay included) and ``K`` the law without saturation
(:meth:`SampledController.linearized`: the sliding-mode law without its
switching term, or with its slope inside a boundary layer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import control as ct
import numpy as np

from ..frequency import loop_margins
from .plant import SampledPlant

__all__ = ["MARGIN_KEYS", "SampledController", "check_controller"]

# Frequency grid of the margins: 4000 log-spaced points from 1e-2 rad/s to just
# below the Nyquist frequency π/Ts.
_OMEGA_POINTS = 4000


#: Keys of :meth:`SampledController.margins`.
MARGIN_KEYS = ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s",
               "phase_crossover_rad_s", "disk_margin", "disk_gain_margin_db",
               "disk_phase_margin_deg")


@dataclass(frozen=True, eq=False)
class SampledController:
    """A discrete elbow-torque law for the sampled plant (module docstring).

    Attributes
    ----------
    name : str
        "LQG", "PID" or "SMC".
    plant : SampledPlant
        The design plant (sample time, delay, sensors, actuator, linearization).
    Ak, Bk, Ck, Dk, Bu, Baw : numpy.ndarray
        The linear law, the column of ``u_sat − u_lin`` (what the estimator
        is told beyond its linear law: the switching term and the saturation)
        and the anti-windup column of ``u_sat − u`` (the saturation alone).
    states : tuple of str
        Names of ξ.
    Cs, Ds : numpy.ndarray or None
        The sliding variable ``s = Cs ξ + Ds e`` [N·m] (None: no switching).
    switching_torque : float
        η [N·m].
    boundary : float or None
        Boundary layer φ [N·m] of the switching term (None: ``sign(s)``).
    design : dict
        Gains, weights and rules (JSON-ready), shown by ``print``.
    """

    name: str
    plant: SampledPlant = field(repr=False)
    Ak: np.ndarray = field(repr=False)
    Bk: np.ndarray = field(repr=False)
    Ck: np.ndarray = field(repr=False)
    Dk: np.ndarray = field(repr=False)
    Bu: np.ndarray = field(repr=False)
    Baw: np.ndarray = field(repr=False)
    states: tuple = ()
    Cs: np.ndarray | None = field(default=None, repr=False)
    Ds: np.ndarray | None = field(default=None, repr=False)
    switching_torque: float = 0.0
    boundary: float | None = None
    design: dict = field(default_factory=dict, repr=False)

    @property
    def sample_time(self) -> float:
        """[s]."""
        return self.plant.sample_time

    @property
    def delay(self) -> int:
        """Computation delay [samples]."""
        return self.plant.delay

    @property
    def torque_limit(self) -> float:
        """Saturation of the command [N·m]."""
        return self.plant.actuator.torque_limit

    def step(self, xi, e):
        """One sample of the law, batched over patients.

        Parameters
        ----------
        xi : numpy.ndarray, shape (nc, n)
            Controller states.
        e : numpy.ndarray, shape (m, n)
            Readings minus setpoint [rad, m].

        Returns
        -------
        u : numpy.ndarray, shape (n,)
            The saturated command [N·m].
        xi_next : numpy.ndarray, shape (nc, n)
        """
        u_lin = (self.Ck @ xi + self.Dk @ e)[0]
        u = u_lin
        if self.Cs is not None:
            s = (self.Cs @ xi + self.Ds @ e)[0]
            sw = np.sign(s) if self.boundary is None else np.clip(s / self.boundary, -1, 1)
            u = u_lin - self.switching_torque * sw
        u_sat = np.clip(u, -self.torque_limit, self.torque_limit)
        return u_sat, (self.Ak @ xi + self.Bk @ e + self.Bu[:, None] * (u_sat - u_lin)
                       + self.Baw[:, None] * (u_sat - u))

    def linearized(self) -> tuple:
        """``(Ak, Bk, Ck, Dk)`` of the unsaturated law, the input ``u_sat`` folded in.

        The switching term is left out with ``sign(s)`` (the equivalent
        control, whose loop the margins describe) and taken with its slope
        ``η/φ`` inside a boundary layer.
        """
        Ak, Bk, Ck, Dk = self.Ak, self.Bk, self.Ck, self.Dk
        if self.Cs is not None and self.boundary is not None:
            g = self.switching_torque / self.boundary
            Ck, Dk = Ck - g * self.Cs, Dk - g * self.Ds
            Ak = Ak - g * self.Bu[:, None] * self.Cs
            Bk = Bk - g * self.Bu[:, None] * self.Ds
        return Ak, Bk, Ck, Dk

    def closed_loop_matrix(self, Phi=None) -> np.ndarray:
        """State matrix of the discrete closed loop ``[z; ξ]`` (unsaturated).

        Parameters
        ----------
        Phi : array_like, shape (..., nz, nz), optional
            A patient's (or a batch of patients') discrete plant
            (:func:`armctl.sampled.plant.discretize`); default the design's.
        """
        Phi = self.plant.Phi if Phi is None else np.asarray(Phi, dtype=float)
        G, C = self.plant.Gamma[:, None], self.plant.C
        Ak, Bk, Ck, Dk = self.linearized()
        top = np.concatenate([Phi + G @ Dk @ C, np.broadcast_to(G @ Ck, Phi.shape[:-1]
                                                                 + (Ck.shape[1],))], axis=-1)
        bot = np.broadcast_to(np.hstack([Bk @ C, Ak]), Phi.shape[:-2] + (Ak.shape[0],
                                                                         top.shape[-1]))
        return np.concatenate([top, bot], axis=-2)

    def loop_transfer(self) -> ct.StateSpace:
        """``L(z) = −K(z) P(z)``, the loop broken at the command (discrete, dt = Ts)."""
        pl = self.plant
        Ts = pl.sample_time
        P = ct.ss(pl.Phi, pl.Gamma[:, None], pl.C, np.zeros((pl.C.shape[0], 1)), Ts)
        K = ct.ss(*self.linearized(), Ts)
        return -(K * P)

    def margins(self) -> dict:
        """Gain [dB], phase [deg] and disk margins of the loop broken at the command.

        Computed once per controller (:attr:`_margins`); a copy is returned.

        ``control.stability_margins`` and ``control.disk_margins`` of
        :meth:`loop_transfer` on its frequency response (4000 log-spaced
        points from 0.01 rad/s to the Nyquist frequency π/Ts; the
        polynomial form of a loop of this order overflows).

        Returns
        -------
        dict
            ``gain_margin_db``, ``phase_margin_deg``, ``gain_crossover_rad_s``,
            ``phase_crossover_rad_s``, ``disk_margin`` [-],
            ``disk_gain_margin_db``, ``disk_phase_margin_deg``.
        """
        return dict(self._margins)

    @cached_property
    def _margins(self) -> dict:
        Ts = self.sample_time
        omega = np.geomspace(1e-2, math.pi / Ts * (1 - 1e-9), _OMEGA_POINTS)
        L = self.loop_transfer()
        gm, pm, wpc, wgc = loop_margins(L, omega)
        dm, dgm, dpm = ct.disk_margins(L, omega)
        with np.errstate(divide="ignore"):
            gm_db = 20 * math.log10(gm) if gm > 0 else -math.inf
        return dict(zip(MARGIN_KEYS, (float(gm_db), float(pm), float(wgc), float(wpc),
                                      float(np.min(dm)), float(np.min(dgm)),
                                      float(np.min(dpm))), strict=True))

    def spectral_radius(self) -> float:
        """Largest |eigenvalue| of the nominal discrete closed loop [-] (< 1: stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop_matrix()))))

    def to_dict(self) -> dict:
        """Name, timing, hardware, design and margins (JSON-ready)."""
        pl = self.plant
        return {"name": self.name, "sample_time_s": pl.sample_time, "delay_samples": pl.delay,
                "measured": list(pl.measured), "sensors": pl.sensors.to_dict(),
                "actuator": pl.actuator.to_dict(), "design": dict(self.design),
                "margins": self.margins()}

    def __str__(self) -> str:
        pl = self.plant
        m = self.margins()
        lines = [f"{self.name} sampled-data controller: Ts = {1e3 * pl.sample_time:g} ms "
                 f"({1 / pl.sample_time:g} Hz), delay {pl.delay} sample(s), "
                 f"{len(self.states)} state(s)",
                 f"  measures {', '.join(pl.measured)}: {pl.sensors}",
                 f"  {pl.actuator}"]
        lines += [f"  {k}: {_fmt(v)}" for k, v in self.design.items()]
        lines.append(f"  margins at the command: GM {m['gain_margin_db']:.3g} dB, "
                     f"PM {m['phase_margin_deg']:.3g} deg (crossover "
                     f"{m['gain_crossover_rad_s']:.3g} rad/s), disk margin "
                     f"{m['disk_margin']:.3g} (±{m['disk_gain_margin_db']:.3g} dB, "
                     f"±{m['disk_phase_margin_deg']:.3g} deg)")
        return "\n".join(lines)


def check_controller(controller, patients) -> None:
    """``TypeError`` unless ``controller`` is a :class:`SampledController` and
    ``patients`` an :class:`armctl.PatientSample`, naming the argument."""
    from ..patients import PatientSample

    if not isinstance(controller, SampledController):
        raise TypeError(f"controller must be a SampledController, got "
                        f"{type(controller).__name__}")
    if not isinstance(patients, PatientSample):
        raise TypeError(f"patients must be a PatientSample (armctl.sample_patients), got "
                        f"{type(patients).__name__}")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)
