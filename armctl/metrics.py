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

In the two MATLAB definitions computed here, threshold crossings (rise-time
levels, the edge of the settling band) are interpolated linearly between
samples, so the metrics vary continuously with the data (and with the
parameters of a simulated system: the optimizer of :mod:`armctl.optimize`
relies on this) and their grid error is second order in the sample spacing.
Overshoot and undershoot refine the extreme sample by the parabola through it
and its two neighbours (grid error third order instead of second); peak and
peak time are the extreme sample, as MATLAB reports them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["DEFINITIONS", "StepMetrics", "step_metrics"]

#: The supported metric definitions (see the module docstring).
DEFINITIONS: tuple[str, ...] = ("matlab-r2021a", "matlab", "python-control")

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


@dataclass(frozen=True)
class StepMetrics:
    """Characteristics of one step (or free) response.

    Attributes
    ----------
    rise_time : float
        Time from the first crossing of the lower to the first crossing of the
        upper rise limit [s]; NaN if the upper limit is never reached.
    settling_time : float
        Time after which the response stays in the settling band [s], on the
        time axis of ``timepts`` (``timepts[0]`` if it never leaves it); NaN
        if it has not settled by the last sample.
    settling_min, settling_max : float
        Smallest and largest value once the response has risen (signal
        units).
    overshoot : float
        Largest excursion past ``yfinal``, relative to the reference of the
        chosen definition [%].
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

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 10001)
    >>> m = step_metrics(t, 1.0 - np.exp(-t), yfinal=1.0)
    >>> round(m.rise_time, 4), round(m.overshoot, 4)  # ln 9 = 2.1972
    (2.1972, 0.0)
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

    def as_dict(self) -> dict[str, float]:
        """The metrics under python-control's ``step_info`` keys."""
        d = asdict(self)
        return {key: float(d[name]) for name, key in _KEYS.items()}

    def to_dict(self) -> dict[str, float | str]:
        """The metrics under their snake_case names (JSON-ready)."""
        return asdict(self)

    def __str__(self) -> str:
        rows = [
            ("rise time", self.rise_time, "s"),
            ("settling time", self.settling_time, "s"),
            ("settling min", self.settling_min, ""),
            ("settling max", self.settling_max, ""),
            ("overshoot", self.overshoot, "%"),
            ("undershoot", self.undershoot, "%"),
            ("peak", self.peak, ""),
            ("peak time", self.peak_time, "s"),
            ("steady-state value", self.steady_state_value, ""),
        ]
        lines = [f"step metrics ({self.definition})"]
        for label, value, unit in rows:
            shown = f"{value:.6g}" + (f" [{unit}]" if unit else "")
            lines.append(f"  {label:>18}: {shown}")
        return "\n".join(lines)


def _check_inputs(timepts, y, yfinal, yinit, definition, settling_threshold, rise_limits):
    if definition not in DEFINITIONS:
        raise ValueError(f"definition must be one of {DEFINITIONS}, got {definition!r}")
    t = np.asarray(timepts, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"timepts must be a 1-D array of at least 2 times [s], "
                         f"got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("timepts must be finite [s]")
    if not np.all(np.diff(t) > 0):
        raise ValueError("timepts must be strictly increasing [s]")
    Y = np.asarray(y, dtype=float)
    squeeze = Y.ndim == 1
    Y = np.atleast_2d(Y)
    if Y.ndim != 2 or Y.shape[1] != t.size:
        raise ValueError(f"y must have shape ({t.size},) or (n_signals, {t.size}) to match "
                         f"timepts, got {np.shape(y)}")
    if not np.all(np.isfinite(Y)):
        raise ValueError("y must be finite (no NaN or inf samples)")
    n = Y.shape[0]

    def per_signal(value, name, default):
        if value is None:
            return default
        v = np.asarray(value, dtype=float)
        if v.ndim > 1 or (v.ndim == 1 and v.size != n):
            raise ValueError(f"{name} must be a scalar or have one value per signal ({n}), "
                             f"got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite, got {value!r}")
        return np.array(np.broadcast_to(v, (n,)), dtype=float)

    yf = per_signal(yfinal, "yfinal", Y[:, -1].copy())
    y0 = per_signal(yinit, "yinit", np.zeros(n))
    st = float(settling_threshold)
    if not (0.0 < st < 1.0):
        raise ValueError(f"settling_threshold must be in (0, 1), got {settling_threshold!r}")
    try:
        lo, hi = (float(v) for v in rise_limits)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"rise_limits must be a pair (low, high), got {rise_limits!r}") from exc
    if not (0.0 <= lo < hi <= 1.0):
        raise ValueError(f"rise_limits must satisfy 0 <= low < high <= 1, got {rise_limits!r}")
    return t, Y, yf, y0, st, (lo, hi), squeeze


def _first_crossing(t, Y, level, s):
    """Interpolated first time ``s·(y − level) ≥ 0``; index of that sample.

    Returns times (NaN where never reached) and the sample indices (``n``
    where never reached).
    """
    above = (s[:, None] * (Y - level[:, None])) >= 0.0
    reached = above.any(axis=1)
    k = np.where(reached, above.argmax(axis=1), t.size)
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


def _settling(t, r, tol):
    """Interpolated time after which the error ``|r| ≤ tol`` for good (NaN if never).

    ``r = y − yfinal`` (m, n), ``tol`` (m,).
    """
    n = t.size
    outside = np.abs(r) > tol[:, None]
    last = (n - 1) - outside[:, ::-1].argmax(axis=1)  # last sample outside the band
    rows = np.arange(r.shape[0])
    any_out = outside[rows, last]
    k = np.minimum(last, n - 2)
    r_a = r[rows, k]
    dr = r_a - r[rows, k + 1]
    # |r_a| > tol >= |r_b| makes 0 < frac <= 1; other rows are overwritten below
    frac = (r_a - np.copysign(tol, r_a)) / np.where(dr == 0.0, 1.0, dr)
    ts = t[k] + frac * (t[k + 1] - t[k])
    ts = np.where(any_out, ts, t[0])
    return np.where(any_out & (last == n - 1), np.nan, ts)


def _refined_max(t, Z):
    """Row maxima of ``Z`` refined by the parabola through the top sample and its neighbours.

    Returns the refined maxima (the sampled maximum where the top sample is
    at either end or the three points are not concave).
    """
    n = t.size
    rows = np.arange(Z.shape[0])
    k = Z.argmax(axis=1)
    kb = np.minimum(np.maximum(k, 1), n - 2)
    ta, tb, tc = t[kb - 1], t[kb], t[kb + 1]
    za, zb, zc = Z[rows, kb - 1], Z[rows, kb], Z[rows, kb + 1]
    fab = (zb - za) / (tb - ta)
    fabc = ((zc - zb) / (tc - tb) - fab) / (tc - ta)
    interior = (k == kb) & (fabc < 0.0)
    # vertex of the parabola (within [ta, tc] for a concave top sample)
    tv = 0.5 * (ta + tb) - fab / (2.0 * np.where(interior, fabc, -1.0))
    tv = np.minimum(np.maximum(tv, ta), tc)
    peak = za + fab * (tv - ta) + fabc * (tv - ta) * (tv - tb)
    return np.where(interior, np.maximum(peak, zb), Z[rows, k])


def _settling_overshoot(t, Y, yf, y0, st, definition):
    """Settling time [s] and overshoot [%] of every row (the optimizer's pair).

    Same definitions as :func:`step_metrics` (``"matlab-r2021a"`` or
    ``"matlab"``), without input checks; ``Y`` (m, n), ``yf``/``y0`` (m,).
    """
    return _settling_overshoot_error(t, Y - yf[:, None], yf - y0, st, definition)


def _settling_overshoot_error(t, r, d, st, definition):
    """:func:`_settling_overshoot` from the error ``r = y − yfinal`` and ``d = yfinal − yinit``."""
    ad = np.abs(d)
    if definition == "matlab-r2021a":
        tol = st * np.abs(r).max(axis=1)
    else:
        tol = st * ad
    settling = _settling(t, r, tol)
    over = _refined_max(t, np.sign(d)[:, None] * r)
    with np.errstate(divide="ignore", invalid="ignore"):
        os_pct = np.where(over > 0.0, 100.0 * over / ad, 0.0)
    return settling, os_pct


def _matlab_arrays(t, Y, yf, y0, st, limits, definition):
    """Vectorised MATLAB-style metrics; dict of (n_signals,) arrays."""
    d = yf - y0
    s = np.sign(d)
    ad = np.abs(d)
    lo, hi = limits
    t_lo, _ = _first_crossing(t, Y, y0 + lo * d, s)
    t_hi, k_hi = _first_crossing(t, Y, y0 + hi * d, s)
    rise = t_hi - t_lo

    settling, os_pct = _settling_overshoot(t, Y, yf, y0, st, definition)

    # values once the response has risen (samples from the upper crossing on)
    idx = np.arange(t.size)[None, :]
    risen = idx >= k_hi[:, None]
    has = risen.any(axis=1)
    smin = np.where(has, np.where(risen, Y, np.inf).min(axis=1), np.nan)
    smax = np.where(has, np.where(risen, Y, -np.inf).max(axis=1), np.nan)

    under = _refined_max(t, -s[:, None] * (Y - y0[:, None]))
    with np.errstate(divide="ignore", invalid="ignore"):
        us_pct = np.where(under > 0.0, 100.0 * under / ad, 0.0)

    ipk = np.abs(Y).argmax(axis=1)
    rows = np.arange(Y.shape[0])
    return {
        "rise_time": rise,
        "settling_time": settling,
        "settling_min": smin,
        "settling_max": smax,
        "overshoot": os_pct,
        "undershoot": us_pct,
        "peak": np.abs(Y[rows, ipk]),
        "peak_time": t[ipk],
        "steady_state_value": yf,
    }


def _python_control_arrays(t, Y, yf, yfinal_given, st, limits):
    import control

    out = {name: np.empty(Y.shape[0]) for name in _KEYS}
    for i in range(Y.shape[0]):
        kw = {"yfinal": float(yf[i])} if yfinal_given else {}
        info = control.step_info(Y[i], t, SettlingTimeThreshold=st,
                                 RiseTimeLimits=tuple(limits), **kw)
        for name, key in _KEYS.items():
            out[name][i] = info[key]
    return out


def _metrics_arrays(t, Y, yf, y0, definition, st, limits, yfinal_given=True):
    """Metrics of every row of ``Y`` as a dict of (n_signals,) arrays.

    The fast path behind :func:`step_metrics` (no input checks): ``t`` (n,),
    ``Y`` (m, n), ``yf`` and ``y0`` (m,) float arrays.
    """
    if definition == "python-control":
        return _python_control_arrays(t, Y, yf, yfinal_given, st, limits)
    return _matlab_arrays(t, Y, yf, y0, st, limits, definition)


def step_metrics(timepts, y, yfinal=None, yinit=None, definition="matlab-r2021a",
                 settling_threshold=0.02, rise_limits=(0.1, 0.9)):
    """Step-response characteristics of sampled response data.

    Parameters
    ----------
    timepts : array_like, shape (n,)
        Strictly increasing sample times [s].
    y : array_like, shape (n,) or (n_signals, n)
        Response samples (any unit; the metrics carry it).
    yfinal : float or array_like, optional
        Steady-state value(s); default the last sample of each signal.
    yinit : float or array_like, optional
        Value before the step; default 0 (MATLAB's default for response
        data). Not accepted (unless 0) by ``"python-control"``.
    definition : {"matlab-r2021a", "matlab", "python-control"}
        Which convention to apply (module docstring). Default
        ``"matlab-r2021a"``, the thesis's (Table 5.3).
    settling_threshold : float, default 0.02
        Width of the settling band as a fraction (2 %) of the peak error
        (``"matlab-r2021a"``), of ``|yfinal − yinit|`` (``"matlab"``) or of
        ``|yfinal|`` (``"python-control"``).
    rise_limits : (float, float), default (0.1, 0.9)
        Rise-time levels as fractions of ``yfinal − yinit``.

    Returns
    -------
    StepMetrics or tuple of StepMetrics
        One per signal (a tuple when ``y`` is 2-D).

    Raises
    ------
    ValueError
        On an unknown definition, mismatched shapes, non-increasing times,
        non-finite samples or out-of-range thresholds.

    Notes
    -----
    With ``d = yfinal − yinit`` and ``s = sign(d)``, the MATLAB definitions
    compute

    - rise time: between the first times ``s·(y − yinit − a·d) ≥ 0`` for
      ``a`` = each rise limit (linearly interpolated crossings);
    - overshoot ``= 100·max(0, max s·(y − yfinal)) / |d|`` [%];
    - undershoot ``= 100·max(0, max −s·(y − yinit)) / |d|`` [%];
      (both maxima refined by the parabola through the extreme sample and its
      neighbours);
    - settling time: the last exit from the band ``|y − yfinal| ≤ tol``,
      interpolated on the signed error; ``tol = threshold·max|y − yfinal|``
      for ``"matlab-r2021a"`` and ``threshold·|d|`` for ``"matlab"``.

    If ``d = 0`` the percentages are undefined and reported as 0 (``s = 0``
    in the formulas above); the rise time is then 0. NaN appears only
    where the quantity does not exist in the data (never risen, not settled
    by the last sample), as in MATLAB and python-control.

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
    """
    t, Y, yf, y0, st, limits, squeeze = _check_inputs(
        timepts, y, yfinal, yinit, definition, settling_threshold, rise_limits)
    if definition == "python-control" and np.any(y0 != 0.0):
        raise ValueError("definition 'python-control' assumes yinit = 0 "
                         f"(control.step_info has no yinit), got yinit={yinit!r}")
    arrays = _metrics_arrays(t, Y, yf, y0, definition, st, limits,
                             yfinal_given=yfinal is not None)
    out = tuple(
        StepMetrics(**{name: float(arrays[name][i]) for name in _KEYS}, definition=definition)
        for i in range(Y.shape[0]))
    return out[0] if squeeze else out

