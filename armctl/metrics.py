"""Step-response metrics: settling time, overshoot, rise time, peak.

Three definitions of "settling time" and "overshoot" are in use and give
different numbers on the same data; :func:`step_metrics` computes any of them:

``"matlab-r2021a"``
    MATLAB's ``stepinfo(y, t)`` as documented up to release R2021a, the
    convention behind Table 5.3 of the thesis. ``yinit = 0`` and ``yfinal``
    = the last sample unless given. The response has settled once the error
    ``|y − yfinal|`` stays below ``settling_threshold`` times *the peak of that
    error*; overshoot, undershoot and the rise-time levels are relative to
    ``|yfinal − yinit|``.
``"matlab"``
    MATLAB's current definition (R2021b and later), which takes the initial
    value into account: the settling band is ``settling_threshold ·
    |yfinal − yinit|`` (the old definition survives there as
    ``TransientTime``). Defaults as above (``yinit = 0``, ``yfinal`` = last
    sample).
``"python-control"``
    Exactly what :func:`control.step_info` returns on the same data (it is
    called): the response is assumed to start at 0, the settling band is
    ``settling_threshold · |yfinal|``, crossings are taken at samples (and,
    as in python-control 0.10, a ``yfinal`` of exactly 0 is ignored in favour
    of the last sample).

**Continuous-time data** (the default). In the two MATLAB definitions
computed here, threshold crossings (rise-time levels, the edge of the settling
band) are interpolated linearly between samples, so the metrics vary
continuously with the data (and with the parameters of a simulated system:
the optimizer of :mod:`armctl.optimize` relies on this) and their grid error
is second order in the sample spacing. Overshoot, undershoot and the peak
refine the extreme sample by the parabola through it and its two neighbours
(grid error third order instead of second), but only where the five samples
around it are strictly concave, i.e. look like a smooth maximum: a plateau
or a corner (a step, a ramp that stops) is not "refined" into an overshoot
the data do not show. The peak and the overshoot come from the same
refinement, so ``overshoot = 100·(peak − |yfinal|)/|yfinal|`` whenever the
peak is the overshoot (``yinit = 0``).

**Discrete-time data** (``dt`` given, or :func:`system_step_metrics` of a
discrete-time system). As MATLAB's ``stepinfo`` does for sampled systems,
every crossing, the settling time and the peak are taken at sample
instants, nothing is interpolated or refined, and the overshoot is that of
the reported peak sample.

**Formulas.** With ``d = yfinal − yinit`` and ``s = sign(d)``, the MATLAB definitions
compute

- rise time: between the first times ``s·(y − yinit − a·d) ≥ 0`` for
  ``a`` = each rise limit (linearly interpolated crossings);
- overshoot ``= 100·max(0, max s·(y − yfinal)) / |d|`` [%];
- undershoot ``= 100·max(0, max −s·(y − yinit)) / |d|`` [%];
  (both maxima refined by the parabola through the extreme sample and its
  neighbours where the samples are concave);
- settling time: the last exit from the band ``|y − yfinal| ≤ tol``,
  interpolated on the signed error; ``tol = threshold·max|y − yfinal|``
  for ``"matlab-r2021a"`` and ``threshold·|d|`` for ``"matlab"``;
  ``inf`` if the last sample is outside the band (or outside the band
  around ``steady_state``).

If ``d = 0`` the percentages are undefined and reported as 0 (``s = 0``
in the formulas above); the rise time is then 0. NaN appears only where
the rise limit is never reached (rise time, settling min/max;
:attr:`StepMetrics.risen` is then False), as in MATLAB and python-control.

**Settling flag.** Every :class:`StepMetrics` carries a ``status``:
``"settled"``, ``"not settled"`` (still outside the band at the last sample,
or, when the true ``steady_state`` is given, the last sample is outside the
band around it) or ``"unstable"`` (set by callers that know the poles, e.g.
:func:`armctl.step_table`). A response that has not settled gets
``settling_time = inf``, and :func:`step_metrics` warns with
:class:`NotSettledWarning`. With the default ``yfinal`` (the last sample)
the data alone cannot show a response that is still moving (the last sample
is then in the band by construction); pass ``steady_state`` when the final
value is known, as :func:`armctl.step_table` does.
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass, fields

import numpy as np

from ._display import html_table
from ._io import jsonable
from ._validate import UNIFORM_RTOL, _describe, check_choice, check_times, fraction, uniform_step

__all__ = ["DEFINITIONS", "STATUSES", "SETTLING_THRESHOLD", "RISE_LIMITS",
           "NotSettledWarning", "StepMetrics", "step_metrics", "system_step_metrics",
           "settling_overshoot"]

#: The supported metric definitions (see the module docstring).
DEFINITIONS: tuple[str, ...] = ("matlab-r2021a", "matlab", "python-control")

#: The values of :attr:`StepMetrics.status`.
STATUSES: tuple[str, ...] = ("settled", "not settled", "unstable")

#: Default width of the settling band, as a fraction: 2 %, the default
#: ``SettlingTimeThreshold`` of MATLAB's ``stepinfo`` and of
#: :func:`control.step_info`, and the band of Table 5.3 (the thesis calls
#: ``stepinfo`` with its defaults).
SETTLING_THRESHOLD: float = 0.02

#: Default rise-time levels (10 % → 90 % of ``yfinal − yinit``), MATLAB's
#: and python-control's default ``RiseTimeLimits``.
RISE_LIMITS: tuple[float, float] = (0.1, 0.9)

# python-control's step_info keys, in its order, and our field names.
_KEYS = {
    "rise_time": "RiseTime",
    "settling_time": "SettlingTime",
    "settling_min": "SettlingMin",
    "settling_max": "SettlingMax",
    "overshoot": "Overshoot",
    "undershoot": "Undershoot",
    "peak": "Peak",
    "peak_time": "PeakTime",
    "steady_state_value": "SteadyStateValue",
}

_UNITS = {"rise_time": "s", "settling_time": "s", "overshoot": "%", "undershoot": "%",
          "peak_time": "s"}
_LABELS = {"rise_time": "rise time", "settling_time": "settling time",
           "settling_min": "settling min", "settling_max": "settling max",
           "overshoot": "overshoot", "undershoot": "undershoot", "peak": "peak",
           "peak_time": "peak time", "steady_state_value": "steady-state value"}


class NotSettledWarning(UserWarning):
    """A response has not settled by the end of its data, or is unstable."""


@dataclass(frozen=True)
class StepMetrics:
    """Characteristics of one step (or free) response.

    Attributes
    ----------
    rise_time : float
        Time from the first crossing of the lower to the first crossing of the
        upper rise limit [s]; NaN if the upper limit is never reached
        (:attr:`risen` is False).
    settling_time : float
        Time after which the response stays in the settling band [s], on the
        time axis of ``timepts`` (``timepts[0]`` if it never leaves it);
        ``inf`` if it has not settled (:attr:`status` says why).
    settling_min, settling_max : float
        Smallest and largest value once the response has risen (signal
        units); NaN if it never rises.
    overshoot : float
        Largest excursion past ``yfinal``, relative to the reference of the
        chosen definition [%]; ``inf`` for an unstable response.
    undershoot : float
        Largest excursion past ``yinit`` away from ``yfinal`` [%].
    peak : float
        Largest absolute value of the response (signal units).
    peak_time : float
        Time of the peak [s].
    steady_state_value : float
        ``yfinal`` used (signal units).
    definition : str
        The definition that produced the numbers.
    status : str
        ``"settled"``, ``"not settled"`` or ``"unstable"``
        (:data:`STATUSES`).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 10001)
    >>> m = step_metrics(t, 1.0 - np.exp(-t), yfinal=1.0)
    >>> round(m.rise_time, 4), round(m.overshoot, 4), m.settled  # ln 9 = 2.1972
    (2.1972, 0.0, True)
    >>> sorted(m.as_dict())[:3]
    ['Overshoot', 'Peak', 'PeakTime']
    """

    rise_time: float
    settling_time: float
    settling_min: float
    settling_max: float
    overshoot: float
    undershoot: float
    peak: float
    peak_time: float
    steady_state_value: float
    definition: str = "matlab-r2021a"
    status: str = "settled"

    @property
    def settled(self) -> bool:
        """True if the response has settled (``status == "settled"``)."""
        return self.status == "settled"

    @property
    def risen(self) -> bool:
        """True if the response reached the upper rise limit (the rise time exists)."""
        return bool(np.isfinite(self.rise_time))

    def with_status(self, status: str) -> StepMetrics:
        """A copy flagged ``status``; ``settling_time`` becomes inf unless settled.

        ``"unstable"`` also sets the overshoot to inf (unbounded): the caller
        knows from the poles that the response diverges, whatever the window
        of data shows.
        """
        check_choice("status", status, STATUSES)
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["status"] = status
        if status != "settled":
            values["settling_time"] = np.inf
        if status == "unstable":
            values["overshoot"] = np.inf
        return StepMetrics(**values)

    def as_dict(self) -> dict[str, float]:
        """The metrics under python-control's ``step_info`` keys (floats, as ``step_info``)."""
        return {key: float(getattr(self, name)) for name, key in _KEYS.items()}

    def to_dict(self) -> dict:
        """The metrics under their snake_case names, strict-JSON-ready.

        Non-finite values become None; ``status``, ``settled`` and ``risen``
        say why (``settling_time`` None: not settled; ``rise_time`` None:
        never risen).
        """
        d = {name: jsonable(float(getattr(self, name))) for name in _KEYS}
        d.update(definition=self.definition, status=self.status, settled=self.settled,
                 risen=self.risen)
        return d

    def plot(self, ax=None, color="0.3"):
        """Mark the metrics on a response plot; returns the axes.

        Draws the steady-state value (dashed), the peak (a dot at
        ``(peak_time, ±peak)``) and the settling time (a vertical line; the
        status in red instead if not settled) on ``ax`` (default: the
        current axes), over the response the caller has drawn.
        """
        import matplotlib.pyplot as plt

        ax = plt.gca() if ax is None else ax
        ax.axhline(self.steady_state_value, color=color, ls="--", lw=0.8,
                   label=f"steady state {self.steady_state_value:.4g}")
        sign = 1.0 if self.steady_state_value >= 0 else -1.0
        if np.isfinite(self.peak):
            ax.plot([self.peak_time], [sign * self.peak], "o", color=color, ms=4,
                    label=f"peak {self.peak:.4g} (OS {self.overshoot:.3g} %)")
        if self.settled:
            ax.axvline(self.settling_time, color=color, ls=":", lw=0.8,
                       label=f"settled at {self.settling_time:.4g} s")
        else:
            ax.text(0.98, 0.02, self.status, transform=ax.transAxes, ha="right",
                    va="bottom", color="red")
        return ax

    def _rows(self):
        return [(_LABELS[n], getattr(self, n), _UNITS.get(n, "")) for n in _KEYS]

    def __str__(self) -> str:
        lines = [f"step metrics ({self.definition}): {self.status}"]
        for label, value, unit in self._rows():
            shown = f"{value:.6g}" + (f" [{unit}]" if unit else "")
            lines.append(f"  {label:>18}: {shown}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        rows = [(label + (f" [{unit}]" if unit else ""), value)
                for label, value, unit in self._rows()]
        return html_table(["metric", "value"], rows,
                          caption=f"step metrics ({self.definition}): {self.status}")


def _signals(timepts, y):
    """``(t, Y, shape)``: the time axis, the signals as rows, their original leading shape."""
    if y is None and hasattr(timepts, "time") and hasattr(timepts, "outputs"):
        timepts, y = timepts.time, timepts.outputs      # a control.TimeResponseData
    elif y is None:
        raise TypeError("step_metrics() needs y (or a control.TimeResponseData as timepts)")
    t = check_times(timepts)
    try:
        Y = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"y must be an array of real numbers, got {_describe(y)}") from None
    if Y.ndim == 0 or Y.shape[-1] != t.size:
        raise ValueError(f"y must have shape ({t.size},) or (..., {t.size}) to match "
                         f"timepts, got {Y.shape}")
    if not np.all(np.isfinite(Y)):
        raise ValueError("y must be finite (no NaN or inf samples)")
    shape = Y.shape[:-1]
    return t, Y.reshape(-1, t.size), shape


def _per_signal(value, name, n, default, shape=()):
    if value is None:
        return default
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or one number per signal, "
                         f"got {_describe(value)}") from None
    if v.ndim > 1 and v.shape == tuple(shape):
        v = v.reshape(-1)
    if v.ndim > 1 or (v.ndim == 1 and v.size != n):
        raise ValueError(f"{name} must be a scalar or have one value per signal ({n}), "
                         f"got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {_describe(value)}")
    return np.array(np.broadcast_to(v, (n,)), dtype=float)


def _check_options(definition, settling_threshold, rise_limits, dt, t):
    check_choice("definition", definition, DEFINITIONS)
    st = fraction("settling_threshold", settling_threshold)
    try:
        lo, hi = (float(v) for v in rise_limits)
    except (TypeError, ValueError):
        raise ValueError(f"rise_limits must be a pair (low, high), got "
                         f"{_describe(rise_limits)}") from None
    if not (0.0 <= lo < hi <= 1.0):
        raise ValueError(f"rise_limits must satisfy 0 <= low < high <= 1, got {rise_limits!r}")
    discrete = _check_dt(dt, t)
    return st, (lo, hi), discrete


def _check_dt(dt, t) -> bool:
    """True for discrete-time data (python-control's ``dt`` convention)."""
    if dt is None or (dt is False) or (isinstance(dt, numbers.Real) and not
                                        isinstance(dt, bool) and dt == 0):
        return False
    if dt is True:
        return True
    if not isinstance(dt, numbers.Real) or not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be None/0 (continuous), True or a positive sampling "
                         f"period [s], got {_describe(dt)}")
    # the data of a system sampled every dt: samples at multiples of dt (to the
    # tolerance of the package's one uniform-grid test)
    k = np.round((t - t[0]) / dt)
    if uniform_step(t) is None or not np.allclose(
            k * dt, t - t[0], rtol=0.0, atol=UNIFORM_RTOL * max(abs(t[-1]), dt)):
        raise ValueError(f"dt={dt!r} s does not match timepts (samples must lie on "
                         "multiples of dt)")
    return True


def _first_crossing(t, Y, level, s, discrete):
    """First time ``s·(y − level) ≥ 0`` (interpolated unless ``discrete``); index of that sample.

    Returns times (NaN where never reached) and the sample indices (``n``
    where never reached).
    """
    above = (s[:, None] * (Y - level[:, None])) >= 0.0
    reached = above.any(axis=1)
    k = np.where(reached, above.argmax(axis=1), t.size)
    if discrete:
        return np.where(reached, t[np.minimum(k, t.size - 1)], np.nan), k
    kk = np.clip(k, 1, t.size - 1)
    rows = np.arange(Y.shape[0])
    y_a, y_b = Y[rows, kk - 1], Y[rows, kk]
    dy = y_b - y_a
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(dy != 0.0, (level - y_a) / dy, 1.0)
    frac = np.clip(frac, 0.0, 1.0)
    tc = t[kk - 1] + frac * (t[kk] - t[kk - 1])
    tc = np.where(k == 0, t[0], tc)
    tc = np.where(reached, tc, np.nan)
    return tc, k


def _settling(t, r, tol, discrete=False):
    """Time after which the error ``|r| ≤ tol`` for good; ``inf`` if outside at the end.

    ``r = y − yfinal`` (m, n), ``tol`` (m,). Continuous data: the exit from
    the band interpolated on the signed error; discrete data: the first
    sample from which the error stays in the band (MATLAB's ``stepinfo`` for
    sampled systems).
    """
    n = t.size
    outside = np.abs(r) > tol[:, None]
    last = (n - 1) - outside[:, ::-1].argmax(axis=1)  # last sample outside the band
    rows = np.arange(r.shape[0])
    any_out = outside[rows, last]
    k = np.minimum(last, n - 2)
    if discrete:
        ts = t[k + 1]
    else:
        r_a = r[rows, k]
        dr = r_a - r[rows, k + 1]
        # |r_a| > tol >= |r_b| makes 0 < frac <= 1; other rows are overwritten below
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = (r_a - np.copysign(tol, r_a)) / np.where(dr == 0.0, 1.0, dr)
        ts = t[k] + frac * (t[k + 1] - t[k])
    ts = np.where(any_out, ts, t[0])
    return np.where(any_out & (last == n - 1), np.inf, ts)


def _second_differences(t, Z, j):
    """Second divided differences of the rows of ``Z`` at sample indices ``j`` (1 ≤ j ≤ n−2)."""
    rows = np.arange(Z.shape[0])
    ta, tb, tc = t[j - 1], t[j], t[j + 1]
    za, zb, zc = Z[rows, j - 1], Z[rows, j], Z[rows, j + 1]
    return ((zc - zb) / (tc - tb) - (zb - za) / (tb - ta)) / (tc - ta)


def _refined_max(t, Z, discrete=False):
    """Row maxima of ``Z`` and their times, refined by a parabola where the data are smooth.

    The top sample is refined by the parabola through it and its two
    neighbours only if the second differences at the top sample and at both
    neighbours (where they exist) are all negative: a strictly concave run of
    five samples, what a sampled smooth maximum looks like. A plateau, a
    corner or a maximum at either end keeps the sampled value (so a step
    that stops at its final value has no invented overshoot). Discrete data
    are never refined.
    """
    n = t.size
    rows = np.arange(Z.shape[0])
    k = Z.argmax(axis=1)
    zmax, tmax = Z[rows, k], t[k]
    if discrete or n < 3:
        return zmax, tmax
    kb = np.clip(k, 1, n - 2)
    concave = (k == kb) & (_second_differences(t, Z, kb) < 0.0)
    for shift in (-1, 1):
        j = kb + shift
        ok = (j >= 1) & (j <= n - 2)
        d2 = _second_differences(t, Z, np.clip(j, 1, n - 2))
        concave &= ~ok | (d2 < 0.0)
    ta, tb, tc = t[kb - 1], t[kb], t[kb + 1]
    za, zb = Z[rows, kb - 1], Z[rows, kb]
    fab = (zb - za) / (tb - ta)
    fabc = _second_differences(t, Z, kb)
    # vertex of the parabola (within [ta, tc] for a concave top sample)
    tv = 0.5 * (ta + tb) - fab / (2.0 * np.where(concave, fabc, -1.0))
    tv = np.minimum(np.maximum(tv, ta), tc)
    peak = za + fab * (tv - ta) + fabc * (tv - ta) * (tv - tb)
    better = concave & (peak > zb)
    return np.where(better, peak, zmax), np.where(better, tv, tmax)


def _band(r, d, st, definition):
    """Half-width of the settling band of every row (same units as ``r``)."""
    if definition == "matlab-r2021a":
        return st * np.abs(r).max(axis=1)
    return st * np.abs(d)


def settling_overshoot(timepts, error, step, settling_threshold=SETTLING_THRESHOLD,
                       definition="matlab-r2021a", discrete=False):
    """Settling times and overshoots of many responses at once, from their errors (fast path).

    The two metrics of :func:`step_metrics` that the design optimizer needs,
    for continuous-time data, without input checks (the caller guarantees
    the shapes and finite values).

    Parameters
    ----------
    timepts : numpy.ndarray, shape (n,)
        Strictly increasing times [s].
    error : numpy.ndarray, shape (m, n)
        ``y − yfinal`` of each response (signal units).
    step : numpy.ndarray, shape (m,)
        ``yfinal − yinit`` of each response (signal units).
    settling_threshold : float, default 0.02
        Width of the settling band (fraction).
    definition : {"matlab-r2021a", "matlab"}
        As :func:`step_metrics`.
    discrete : bool, default False
        Discrete-time data: crossings and maxima at sample instants.

    Returns
    -------
    settling_time : numpy.ndarray, shape (m,)
        [s]; ``inf`` where the error is still outside the band at the last
        sample (not settled).
    overshoot : numpy.ndarray, shape (m,)
        [%].

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 1001)
    >>> ts, os_ = settling_overshoot(t, -np.exp(-t / 0.1)[None, :], np.ones(1))
    >>> round(float(ts[0]), 4), float(os_[0])   # 0.1·ln 50 = 0.3912
    (0.3912, 0.0)
    """
    band = _band(error, step, settling_threshold, definition)
    settling = _settling(timepts, error, band, discrete)
    over, _ = _refined_max(timepts, np.sign(step)[:, None] * error, discrete)
    # (a step tiny against the excursion overflows to an unbounded inf %)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        os_pct = np.where(over > 0.0, 100.0 * over / np.abs(step), 0.0)
    return settling, os_pct


def _matlab_arrays(t, Y, yf, y0, st, limits, definition, discrete):
    """Vectorised MATLAB-style metrics; dict of (n_signals,) arrays."""
    d = yf - y0
    s = np.sign(d)
    ad = np.abs(d)
    lo, hi = limits
    t_lo, _ = _first_crossing(t, Y, y0 + lo * d, s, discrete)
    t_hi, k_hi = _first_crossing(t, Y, y0 + hi * d, s, discrete)
    rise = t_hi - t_lo

    settling, os_pct = settling_overshoot(t, Y - yf[:, None], d, st, definition, discrete)
    under, _ = _refined_max(t, -s[:, None] * (Y - y0[:, None]), discrete)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        us_pct = np.where(under > 0.0, 100.0 * under / ad, 0.0)

    # values once the response has risen (samples from the upper crossing on)
    idx = np.arange(t.size)[None, :]
    risen = idx >= k_hi[:, None]
    has = risen.any(axis=1)
    smin = np.where(has, np.where(risen, Y, np.inf).min(axis=1), np.nan)
    smax = np.where(has, np.where(risen, Y, -np.inf).max(axis=1), np.nan)

    peak, peak_time = _refined_max(t, np.abs(Y), discrete)
    return {
        "rise_time": rise,
        "settling_time": settling,
        "settling_min": smin,
        "settling_max": smax,
        "overshoot": os_pct,
        "undershoot": us_pct,
        "peak": peak,
        "peak_time": peak_time,
        "steady_state_value": yf,
    }


def _python_control_arrays(t, Y, yf, yfinal_given, st, limits):
    import control

    out = {name: np.empty(Y.shape[0]) for name in _KEYS}
    for i in range(Y.shape[0]):
        used = yf[i] if (yfinal_given and yf[i] != 0.0) else Y[i, -1]
        if used == 0.0:
            raise ValueError(f"definition 'python-control' needs a non-zero final value "
                             f"(control.step_info divides by it); signal {i} ends at 0 "
                             "and yfinal is not given or 0")
        kw = {"yfinal": float(yf[i])} if yfinal_given else {}
        try:
            info = control.step_info(Y[i], t, SettlingTimeThreshold=st,
                                     RiseTimeLimits=tuple(limits), **kw)
        except IndexError:
            raise ValueError(f"definition 'python-control': signal {i} never reaches the "
                             f"rise limits {tuple(limits)} of yfinal={used!r} "
                             "(control.step_info fails on it); use a MATLAB definition") \
                from None
        for name, key in _KEYS.items():
            out[name][i] = info[key]
    out["settling_time"] = np.where(np.isnan(out["settling_time"]), np.inf,
                                    out["settling_time"])
    return out


def step_metrics(timepts, y=None, yfinal=None, yinit=None, definition="matlab-r2021a",
                 settling_threshold=SETTLING_THRESHOLD, rise_limits=RISE_LIMITS, dt=None,
                 steady_state=None):
    """Step-response characteristics of sampled response data.

    Parameters
    ----------
    timepts : array_like, shape (n,), or control.TimeResponseData
        Strictly increasing sample times [s]; or a response whose ``time``
        and ``outputs`` are used (then ``y`` is omitted).
    y : array_like, shape (n,) or (..., n)
        Response samples (any unit; the metrics carry it); every row along
        the leading axes is one signal.
    yfinal : float or array_like, optional
        Steady-state value(s) the metrics refer to; default the last sample
        of each signal.
    yinit : float or array_like, optional
        Value before the step; default 0 (MATLAB's default for response
        data). Not accepted (unless 0) by ``"python-control"``.
    definition : {"matlab-r2021a", "matlab", "python-control"}
        Which convention to apply (module docstring). Default
        ``"matlab-r2021a"``, the thesis's (Table 5.3).
    settling_threshold : float, default :data:`SETTLING_THRESHOLD` (0.02)
        Width of the settling band as a fraction (2 %) of the peak error
        (``"matlab-r2021a"``), of ``|yfinal − yinit|`` (``"matlab"``) or of
        ``|yfinal|`` (``"python-control"``).
    rise_limits : (float, float), default :data:`RISE_LIMITS` (0.1, 0.9)
        Rise-time levels as fractions of ``yfinal − yinit``.
    dt : None, True or float, optional
        Sampling period [s] of discrete-time data (python-control's ``dt``:
        None or 0 = continuous, True = discrete with unspecified period).
        Discrete data are measured at sample instants as MATLAB does for
        sampled systems (module docstring). :func:`system_step_metrics` sets
        it from the system (a ``TimeResponseData`` does not record it).
    steady_state : float or array_like, optional
        The value the response is known to approach (e.g. the equilibrium a
        simulation should reach). If given, a signal whose last sample lies
        outside the settling band around it is ``"not settled"``.

    Returns
    -------
    StepMetrics or tuple of StepMetrics
        One per signal (a tuple when ``y`` is 2-D, nested tuples for more
        leading axes, e.g. ``[output][input]`` of a MIMO step response).

    Raises
    ------
    ValueError
        On an unknown definition, mismatched shapes, non-numeric, non-finite
        or non-increasing data, out-of-range thresholds, a ``dt`` that does
        not match ``timepts``, or (``"python-control"``) a zero final value
        or a response that never reaches the rise limits.

    Warns
    -----
    NotSettledWarning
        If any signal has not settled (its ``settling_time`` is ``inf``).

    Notes
    -----
    The formulas of the MATLAB definitions are in the module docstring
    (:mod:`armctl.metrics`, "Formulas").

    Examples
    --------
    A second-order step response with damping ratio 0.5 overshoots by
    ``100·exp(−πζ/√(1−ζ²)) = 16.30 %``:

    >>> import numpy as np
    >>> import control as ct
    >>> t = np.linspace(0.0, 20.0, 4001)
    >>> _, y = ct.step_response(ct.tf([1.0], [1.0, 1.0, 1.0]), t)
    >>> round(step_metrics(t, y).overshoot, 2)
    16.3

    A step that stops at its final value has no overshoot:

    >>> t = np.linspace(0.0, 1.0, 101)
    >>> step_metrics(t, np.r_[np.zeros(5), np.ones(96)]).overshoot
    0.0
    """
    t, Y, shape = _signals(timepts, y)
    st, limits, discrete = _check_options(definition, settling_threshold, rise_limits, dt, t)
    n = Y.shape[0]
    yf = _per_signal(yfinal, "yfinal", n, Y[:, -1].copy(), shape)
    y0 = _per_signal(yinit, "yinit", n, np.zeros(n), shape)
    ss = _per_signal(steady_state, "steady_state", n, None, shape)
    if definition == "python-control" and (np.any(y0 != 0.0) or discrete):
        raise ValueError("definition 'python-control' assumes yinit = 0 (control.step_info "
                         f"has no yinit; got yinit={yinit!r}) and takes crossings at samples "
                         "already (dt applies to the MATLAB definitions)")
    # data near the float range may overflow to inf in differences (flagged below)
    with np.errstate(over="ignore"):
        arrays = (_python_control_arrays(t, Y, yf, yfinal is not None, st, limits)
                  if definition == "python-control" else
                  _matlab_arrays(t, Y, yf, y0, st, limits, definition, discrete))
    return _nest(_flagged(t, Y, yf, y0, ss, arrays, st, definition), shape)


def _flagged(t, Y, yf, y0, ss, arrays, st, definition):
    """The :class:`StepMetrics` of every row, "not settled" (ts = inf) where so; warns."""
    n = Y.shape[0]
    settled = np.isfinite(arrays["settling_time"])
    if ss is not None:
        r = Y - yf[:, None]
        if definition == "python-control":
            tol = st * np.abs(np.where(yf != 0.0, yf, Y[:, -1]))
        else:
            tol = _band(r, yf - y0, st, definition)
        settled &= np.abs(Y[:, -1] - ss) <= tol
    arrays["settling_time"] = np.where(settled, arrays["settling_time"], np.inf)
    out = [StepMetrics(**{name: float(arrays[name][i]) for name in _KEYS},
                       definition=definition,
                       status="settled" if settled[i] else "not settled")
           for i in range(n)]
    if not settled.all():
        bad = np.flatnonzero(~settled)
        warnings.warn(f"{bad.size} of {n} signal(s) not settled by the last sample "
                      f"(t = {t[-1]:g} s; signal index {bad.tolist()[:10]}): settling time "
                      "set to inf", NotSettledWarning, stacklevel=3)
    return out


def _nest(items, shape):
    if shape == ():
        return items[0]
    if len(shape) == 1:
        return tuple(items)
    size = int(np.prod(shape[1:]))
    return tuple(_nest(items[i * size:(i + 1) * size], shape[1:]) for i in range(shape[0]))


def system_step_metrics(sys, timepts=None, definition="matlab-r2021a", **kwargs):
    """Step metrics of an LTI system's step response (MATLAB's ``stepinfo(sys)``).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        The system; a discrete-time system (``sys.dt`` not 0/None) is measured
        at its sample instants.
    timepts : float or array_like, optional
        Final time or time vector [s] of :func:`control.step_response`.
    definition : str
        As :func:`step_metrics`.
    **kwargs
        ``yfinal`` (default the DC gain, as ``stepinfo(sys)``),
        ``settling_threshold``, ``rise_limits``, ``yinit`` of
        :func:`step_metrics`.

    Returns
    -------
    StepMetrics, or tuple (outputs) of tuples (inputs) of StepMetrics
        ``[i][j]``: output i after a unit step on input j (MIMO).

    Examples
    --------
    >>> import control as ct
    >>> m = system_step_metrics(ct.tf([0.5], [1.0, -0.5], 0.1))  # y = 0, .5, .75, .875, .9375
    >>> round(m.rise_time, 12), round(m.steady_state_value, 12)  # 10 % at 0.1 s, 90 % at 0.4 s
    (0.3, 1.0)
    """
    import control

    if not isinstance(sys, control.LTI):
        raise TypeError(f"sys must be a control.StateSpace or TransferFunction, "
                        f"got {type(sys).__name__}")
    unknown = set(kwargs) - {"yfinal", "yinit", "settling_threshold", "rise_limits"}
    if unknown:
        raise TypeError(f"system_step_metrics() got unexpected keyword argument(s) "
                        f"{sorted(unknown)}")
    resp = control.step_response(sys, timepts, squeeze=False)
    if "yfinal" not in kwargs:
        kwargs["yfinal"] = np.asarray(sys.dcgain(), dtype=float).reshape(-1)
    else:
        kwargs["yfinal"] = np.broadcast_to(np.asarray(kwargs["yfinal"], dtype=float),
                                           resp.outputs.shape[:2]).reshape(-1)
    dt = sys.dt if control.isdtime(sys, strict=True) else None
    Y = resp.outputs.reshape(-1, resp.time.size)
    ms = step_metrics(resp.time, Y, definition=definition, dt=dt, **kwargs)
    nested = _nest(list(ms), resp.outputs.shape[:2])
    return nested[0][0] if sys.issiso() else nested

