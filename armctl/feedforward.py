"""Analytic feedforward elbow torque along the reference trajectories (eqs. 4.18, 4.19).

The torque is the row-5 inverse dynamics of the arm evaluated on the
references: for the linear model (eq. 3.50 in absolute coordinates)

``T = M[4] · q̈ + C[4] · q̇ + K[4] · q − F[4]``,

which is eq. (4.18) with the mass-matrix row multiplying the accelerations
(erratum 3) and the θ reference's derivatives taken with its own rate
0.5 s⁻¹ (erratum 2). At an equilibrium it gives that equilibrium's holding
torque (zero at the unforced one). For the nonlinear model it is row 5 of
eq. (3.43), :func:`armctl.nonlinear.row5_torque`. Everything is vectorised:
no ODE is solved here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import thesis
from .model import damping_matrix, load_vector, mass_matrix, stiffness_matrix
from .params import ArmParameters
from .trajectory import ReferenceBatch, ReferenceTrajectories

__all__ = ["FeedforwardTorque", "TorqueLimitError", "feedforward_torque", "TORQUE_LIMIT"]

#: Maximum permissible elbow torque [N·m] (section 5.5, Fig. 5.30).
TORQUE_LIMIT: float = thesis.TORQUE_LIMIT


class TorqueLimitError(ValueError):
    """The feedforward torque exceeds the permissible limit."""


@dataclass(frozen=True, eq=False)
class FeedforwardTorque:
    """Feedforward elbow torque along a set of references.

    Attributes
    ----------
    timepts : numpy.ndarray, shape (nt,)
        Times [s].
    torque : numpy.ndarray, shape (nt,) or (n, nt)
        Elbow torque T [N·m] (one row per arm for a :class:`ReferenceBatch`).
    peak : float or numpy.ndarray, shape (n,)
        ``max |T|`` over ``timepts`` [N·m].
    limit : float
        Permissible torque [N·m].
    within_limit : bool or numpy.ndarray of bool, shape (n,)
        ``peak <= limit``.
    model : str
        "linear" (eq. 4.18) or "nonlinear" (row 5 of eq. 3.43).
    """

    timepts: np.ndarray
    torque: np.ndarray
    peak: float | np.ndarray
    limit: float
    within_limit: bool | np.ndarray
    model: str

    @property
    def peak_time(self):
        """Time [s] of the peak ``|T|`` (array for a batch)."""
        i = np.argmax(np.abs(self.torque), axis=-1)
        return self.timepts[i] if np.ndim(i) else float(self.timepts[i])

    def to_dict(self) -> dict:
        """Plain-Python summary (lists and floats), JSON-serialisable."""
        def conv(x):
            return x.tolist() if isinstance(x, np.ndarray) else x
        return {"model": self.model, "limit": self.limit, "peak": conv(self.peak),
                "peak_time": conv(self.peak_time), "within_limit": conv(self.within_limit),
                "timepts": self.timepts.tolist(), "torque": self.torque.tolist()}

    def plot(self, ax=None, *, label=None, show_limit=True, **line_kw):
        """Draw the torque T(t) [N·m] (one line per arm of a batch) and the ±limit.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (several torques can share one); default a new figure.
        label : str, optional
            Legend label of the line (of the first line of a batch).
        show_limit : bool, default True
            Draw ``±limit`` as dotted red lines (once per axes).
        **line_kw
            Passed to ``Axes.plot`` (``color``, ``ls``, ``lw``, ...).

        Returns
        -------
        matplotlib.axes.Axes

        Raises
        ------
        TypeError
            For a keyword ``Axes.plot`` does not know.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
        rows = np.atleast_2d(self.torque)
        if rows.shape[0] > 1:
            line_kw.setdefault("lw", 0.6)
            line_kw.setdefault("alpha", 0.5)
        try:
            for i, row in enumerate(rows):
                ax.plot(self.timepts, row, label=label if i == 0 else None, **line_kw)
        except AttributeError as exc:
            raise TypeError(f"FeedforwardTorque.plot() got an unknown keyword: {exc}") from None
        if show_limit and not any(a.get_gid() == "torque-limit" for a in ax.lines):
            for sign in (1.0, -1.0):
                ax.axhline(sign * self.limit, color="r", lw=0.8, ls=":", gid="torque-limit",
                           label=f"±{self.limit:g} N·m limit" if sign > 0 else None)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("T [N·m]")
        ax.grid(True, alpha=0.3)
        return ax

    def __str__(self):
        if np.ndim(self.peak) == 0:
            ok = "within" if self.within_limit else "EXCEEDS"
            return (f"Feedforward torque ({self.model}): peak |T| = {self.peak:.4g} N·m at "
                    f"t = {self.peak_time:.4g} s, {ok} the {self.limit:g} N·m limit")
        n_bad = int(np.sum(~np.asarray(self.within_limit)))
        return (f"Feedforward torque ({self.model}) for {len(self.peak)} arms: peak |T| up to "
                f"{np.max(self.peak):.4g} N·m, {n_bad} above the {self.limit:g} N·m limit")


def _linear_row5(p):
    return (mass_matrix(p)[4], damping_matrix(p)[4], stiffness_matrix(p)[4],
            float(load_vector(p)[4]))


def feedforward_torque(p, refs, timepts, model="linear", limit=TORQUE_LIMIT,
                       on_limit="flag") -> FeedforwardTorque:
    """Elbow torque that makes row 5 of the arm's equations hold along ``refs``.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters the torque is designed for (nominal arm).
    refs : ReferenceTrajectories or ReferenceBatch
        References from :func:`armctl.reference_trajectories` (or many arms
        from :func:`armctl.reference_batch`).
    timepts : array_like, shape (nt,)
        Times [s] (beyond the last knot the references are held, so the
        linear torque there is the holding torque of the final state).
    model : {"linear", "nonlinear"}
        "linear": eq. (4.18), row 5 of ``M q̈ + C q̇ + K q − F`` (eq. 3.50,
        absolute coordinates); "nonlinear": row 5 of eq. (3.43).
    limit : float, default 60
        Permissible peak torque [N·m].
    on_limit : {"flag", "raise"}
        Flag an excess in ``within_limit`` or raise :class:`TorqueLimitError`.

    Returns
    -------
    FeedforwardTorque

    Notes
    -----
    Eqs. (4.18)/(4.19) with errata 2 (θ's derivatives use its own rate) and 3
    (``z̈3``, ``ÿ1`` multiply the mass-matrix row). The excitation is removed
    at t = 0, so ``z0 = ż0 = 0`` (it does not enter row 5 anyway).

    Examples
    --------
    >>> from armctl.trajectory import reference_trajectories
    >>> p = ArmParameters.thesis()
    >>> refs = reference_trajectories(p, z0=0.15)
    >>> ff = feedforward_torque(p, refs, np.linspace(0.0, 1.0, 1001))
    >>> bool(ff.within_limit), round(ff.peak, 1)
    (True, 15.5)
    """
    if not isinstance(p, ArmParameters):
        raise TypeError(f"p must be ArmParameters, got {type(p).__name__}")
    if not isinstance(refs, (ReferenceTrajectories, ReferenceBatch)):
        raise TypeError("refs must be ReferenceTrajectories or ReferenceBatch, got "
                        f"{type(refs).__name__}")
    if model not in ("linear", "nonlinear"):
        raise ValueError(f"model must be 'linear' or 'nonlinear', got {model!r}")
    if on_limit not in ("flag", "raise"):
        raise ValueError(f"on_limit must be 'flag' or 'raise', got {on_limit!r}")
    try:
        limit = float(limit)
    except (TypeError, ValueError):
        raise ValueError(f"limit must be a positive number [N·m], got {limit!r}") from None
    if not limit > 0.0:
        raise ValueError(f"limit must be a positive number [N·m], got {limit!r}")
    t = np.asarray(timepts, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"timepts must be a non-empty 1-D array [s], got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("timepts must be finite [s]")

    q, qd, qdd = refs.states(t)              # (5, nt) or (n, 5, nt)
    if model == "linear":
        m5, c5, k5, f5 = _linear_row5(p)
        torque = (np.einsum("j,...jt->...t", m5, qdd) + np.einsum("j,...jt->...t", c5, qd)
                  + np.einsum("j,...jt->...t", k5, q) - f5)
    else:
        from .nonlinear import row5_torque
        if q.ndim == 3:   # DOF on axis 0 for the nonlinear functions
            q, qd, qdd = (np.moveaxis(x, 1, 0) for x in (q, qd, qdd))
        torque = row5_torque(q, qd, qdd, p.to_dict(), z0=0.0, dz0=0.0)
    torque = np.asarray(torque, dtype=float)
    if not np.all(np.isfinite(torque)):
        raise ValueError("feedforward torque is not finite; check the references")
    peak = np.max(np.abs(torque), axis=-1)
    within = peak <= limit
    if torque.ndim == 1:
        peak, within = float(peak), bool(within)
    result = FeedforwardTorque(timepts=t, torque=torque, peak=peak, limit=limit,
                               within_limit=within, model=model)
    if on_limit == "raise" and not np.all(within):
        raise TorqueLimitError(f"{result}; peak {np.max(peak):.4g} N·m > limit {limit:g} N·m")
    return result
