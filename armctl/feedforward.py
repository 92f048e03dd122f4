"""Analytic feedforward elbow torque along the reference trajectories (eqs. 4.18, 4.19).

The torque is the inverse dynamics of the arm's actuated row (``p.model.actuated``,
row 5 of the thesis's arm, index a) evaluated on the references: for the linear model
(eq. 3.50 in absolute coordinates)

``T = M[a] · q̈ + C[a] · q̇ + K[a] · q − F[a]``,

which is eq. (4.18) with the mass-matrix row multiplying the accelerations
(erratum 3) and the θ reference's derivatives taken with its own rate
0.5 s⁻¹ (erratum 2). At an equilibrium it gives that equilibrium's holding
torque (zero at the unforced one). For the nonlinear model it is the actuated row
of eq. (3.43), :func:`armctl.nonlinear.row5_torque`; both rows are the model's
generated equations (:mod:`armctl.derive`). Everything is vectorised:
no ODE is solved here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import _validate, thesis
from ._display import html_table, text_repr
from .nonlinear import _model_and_P, row5_torque
from .params import ModelParameters
from .trajectory import ReferenceBatch, ReferenceStates, ReferenceTrajectories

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
        "linear" (eq. 4.18) or "nonlinear" (the actuated row of eq. 3.43).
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

    def _rows(self):
        peaks = np.atleast_1d(self.peak)
        within = np.atleast_1d(self.within_limit)
        times = np.atleast_1d(self.peak_time)
        return [[i, float(pk), float(tt), "yes" if w else "NO"]
                for i, (pk, tt, w) in enumerate(zip(peaks, times, within, strict=True))]

    def _repr_html_(self) -> str:
        rows = self._rows()
        header = ["arm", "peak |T| [N·m]", "at t [s]", f"within ±{self.limit:g} N·m"]
        if np.ndim(self.peak) == 0:     # one arm: no arm column
            header, rows = header[1:], [r[1:] for r in rows]
        elif len(rows) > 20:
            rows = rows[:10] + [["…", None, None, None]] + rows[-10:]
        return html_table(header, rows, caption=str(self).splitlines()[0])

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

    __repr__ = text_repr

    def __str__(self):
        if np.ndim(self.peak) == 0:
            ok = "within" if self.within_limit else "EXCEEDS"
            return (f"Feedforward torque ({self.model}): peak |T| = {self.peak:.4g} N·m at "
                    f"t = {self.peak_time:.4g} s, {ok} the {self.limit:g} N·m limit")
        n_bad = int(np.sum(~np.asarray(self.within_limit)))
        return (f"Feedforward torque ({self.model}) for {len(self.peak)} arms: peak |T| up to "
                f"{np.max(self.peak):.4g} N·m, {n_bad} above the {self.limit:g} N·m limit")


def _linear_row(design, model):
    """The actuated rows of M, C, K, F of eq. (3.50) (row 5 of the thesis's arm).

    Each (n,) or (arms, n), F's entry a scalar or (arms,), from the generated
    ``linear_model`` (:func:`armctl.model._linear_models`).
    """
    from .model import _linear_models

    P = model.pack(design)
    M, C, K, F, _ = _linear_models(P.reshape(P.shape[0], -1), model)
    a = model.actuated_index
    rows = (M[:, a], C[:, a], K[:, a], F[:, a])
    return rows if P.ndim > 1 else tuple(x[0] for x in rows)


def _as_design(p):
    """(ArmParameters, None), or a validated mapping of stacked parameter arrays and n."""
    if isinstance(p, ModelParameters):
        return p, None
    if not isinstance(p, Mapping):
        raise TypeError("p must be ArmParameters or a mapping of stacked parameter arrays "
                        f"(armctl.patients.patient_parameters), got {type(p).__name__}")
    names = set(_model_of(p).parameter_names)
    unknown = sorted(set(p) - names)
    missing = sorted(names - set(p))
    if unknown or missing:
        raise ValueError(f"stacked parameters p: unknown {unknown}, missing {missing}")
    arrays = {}
    for k, v in p.items():
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"stacked parameter {k} must be numbers, got {v!r}") from None
        if a.ndim > 1 or not np.all(np.isfinite(a)):
            raise ValueError(f"stacked parameter {k} must be a finite scalar or 1-D array, "
                             f"got shape {a.shape}")
        arrays[k] = a
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError:
        raise ValueError("stacked parameters p have different lengths: "
                         f"{sorted({a.size for a in arrays.values()})}") from None
    return arrays, (shape[0] if shape else 1)


def _model_of(p):
    return p.model if isinstance(p, ModelParameters) else _model_and_P(p)[0]


def _check_arguments(p, refs, timepts, model, torque_limit, on_limit):
    """``(design, n_design, arm, timepts, torque_limit)`` of :func:`feedforward_torque`, checked."""
    design, n_design = _as_design(p)
    arm = _model_of(design)
    if not isinstance(refs, (ReferenceTrajectories, ReferenceBatch, ReferenceStates)):
        raise TypeError("refs must be ReferenceTrajectories, ReferenceBatch or ReferenceStates, "
                        f"got {type(refs).__name__}")
    _validate.check_model(model)
    _validate.check_choice("on_limit", on_limit, ("flag", "raise"))
    try:
        torque_limit = float(torque_limit)
    except (TypeError, ValueError):
        raise ValueError(f"torque_limit must be a positive number [N·m], "
                         f"got {torque_limit!r}") from None
    if not torque_limit > 0.0:   # inf: no limit
        raise ValueError(f"torque_limit must be a positive number [N·m], got {torque_limit!r}")
    if timepts is None:
        if not isinstance(refs, ReferenceStates):
            raise ValueError("timepts [s] is required unless refs is ReferenceStates")
        timepts = refs.timepts
    t = _validate.check_times(timepts, min_size=1)
    if n_design is not None:
        if isinstance(refs, ReferenceTrajectories):
            raise TypeError("stacked parameters p go with a ReferenceBatch or ReferenceStates "
                            "(one arm per row); pass ArmParameters for ReferenceTrajectories")
        if n_design not in (1, len(refs)):
            raise ValueError(f"stacked parameters p describe {n_design} arms but refs hold "
                             f"{len(refs)}")
    return design, n_design, arm, t, torque_limit


def feedforward_torque(p, refs, timepts=None, model="linear", torque_limit=TORQUE_LIMIT,
                       on_limit="flag", *, precision="extended") -> FeedforwardTorque:
    """Elbow torque that makes the actuated row of the arm's equations hold along ``refs``.

    Parameters
    ----------
    p : parameter object or mapping
        The arm the torque is designed for (any model: ``p.model``'s actuated
        row), or stacked parameters ``{name: array (n,)}`` of n arms, one per
        reference of a :class:`ReferenceBatch` (e.g. Monte Carlo patients).
    refs : ReferenceTrajectories, ReferenceBatch or ReferenceStates
        References from :func:`armctl.reference_trajectories`, many arms
        from :func:`armctl.reference_batch`, or a batch already sampled on
        its times (:meth:`ReferenceBatch.sample`).
    timepts : array_like, shape (nt,)
        Times [s] (beyond the last knot the references are held, so the
        linear torque there is the holding torque of the final state).
        Optional for :class:`ReferenceStates` (their own times).
    model : {"linear", "nonlinear"}
        "linear": eq. (4.18), the actuated row of ``M q̈ + C q̇ + K q − F``
        (eq. 3.50, absolute coordinates); "nonlinear": that row of eq. (3.43).
    torque_limit : float, default 60
        Permissible peak torque [N·m] (section 5.5).
    on_limit : {"flag", "raise"}
        Flag an excess in ``within_limit`` or raise :class:`TorqueLimitError`.
    precision : {"extended", "double"}, default "extended"
        Summation precision of a :class:`ReferenceBatch` (see there).

    Returns
    -------
    FeedforwardTorque

    Notes
    -----
    Eqs. (4.18)/(4.19) with errata 2 (θ's derivatives use its own rate) and 3
    (``z̈3``, ``ÿ1`` multiply the mass-matrix row). The excitation is removed
    at t = 0, so ``z0 = ż0 = 0`` (it does not enter row 5 anyway). Each arm's
    torque is computed elementwise (no reduction across arms), so it does not
    depend on how many arms are evaluated together.

    Examples
    --------
    15.5 N·m is a regression value (z0 = 15 cm, Table 5.2; Fig. 5.19 shows the
    curve without a number), checked in tests/test_feedforward.py against
    eq. (4.19) written out term by term:

    >>> from armctl import ArmParameters
    >>> from armctl.trajectory import reference_trajectories
    >>> p = ArmParameters.thesis()
    >>> refs = reference_trajectories(p, z0=0.15)
    >>> ff = feedforward_torque(p, refs, np.linspace(0.0, 1.0, 1001))
    >>> bool(ff.within_limit), round(ff.peak, 1)   # regression value
    (True, 15.5)
    """
    design, n_design, arm, t, torque_limit = _check_arguments(p, refs, timepts, model,
                                                              torque_limit, on_limit)
    if isinstance(refs, ReferenceBatch):
        q, qd, qdd = refs.states(t, precision=precision)     # (n, d, nt)
    else:
        q, qd, qdd = refs.states(t)                          # (d, nt) or (n, d, nt)
    if q.shape[-2] != len(arm.dofs):
        raise ValueError(f"refs hold {q.shape[-2]} coordinates, but p is an arm of model "
                         f"{arm.name!r} with {len(arm.dofs)} {arm.dofs}")
    shape = q.shape[:-2] + t.shape
    if model == "linear":
        m5, c5, k5, f5 = _linear_row(design, arm)
        ext = (Ellipsis, None)   # coefficient (…, n) against signal (…, n, nt)
        m5, c5, k5 = (np.asarray(x)[ext] for x in (m5, c5, k5))
        f5 = np.asarray(f5)[..., None]
        torque = -f5
        for j in range(len(arm.dofs)):
            torque = (torque + m5[..., j, :] * qdd[..., j, :] + c5[..., j, :] * qd[..., j, :]
                      + k5[..., j, :] * q[..., j, :])
    else:
        params = design.to_dict() if n_design is None else design
        if q.ndim == 3:   # DOF on axis 0 for the nonlinear functions, arms against (n, 1)
            q, qd, qdd = (np.moveaxis(x, 1, 0) for x in (q, qd, qdd))
            if n_design is not None:
                params = {k: (v[:, None] if v.ndim else v) for k, v in params.items()}
        torque = row5_torque(q, qd, qdd, params, z0=0.0, dz0=0.0)
    torque = np.array(np.broadcast_to(torque, shape), dtype=float)
    if not np.all(np.isfinite(torque)):
        raise ValueError("feedforward torque is not finite; check the references")
    peak = np.max(np.abs(torque), axis=-1)
    within = peak <= torque_limit
    if torque.ndim == 1:
        peak, within = float(peak), bool(within)
    result = FeedforwardTorque(timepts=t, torque=torque, peak=peak, limit=torque_limit,
                               within_limit=within, model=model)
    if on_limit == "raise" and not np.all(within):
        raise TorqueLimitError(f"{result}; peak {np.max(peak):.4g} N·m > torque_limit "
                               f"{torque_limit:g} N·m")
    return result
