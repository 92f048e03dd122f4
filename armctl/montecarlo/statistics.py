"""Per-patient metrics and population statistics of a Monte Carlo run.

Every reduction here runs along the time axis of one patient (``max``,
``argmax``, comparisons, one division), never across patients, so a
patient's metrics are the same numbers whatever chunk it was simulated in.
The population statistics (:func:`describe`) are computed once, over the
final values of every patient, so percentiles are exact whatever n is.
"""

from __future__ import annotations

import numpy as np

__all__ = ["channels", "settling_times", "overshoots", "error_metrics", "describe",
           "STATISTICS"]


def channels(model) -> tuple[str, ...]:
    """Channels of the per-patient metric tables: ``model``'s DOFs and the torque error."""
    return tuple(model.dofs) + ("torque_error",)


#: Keys of :func:`describe`.
STATISTICS: tuple[str, ...] = ("mean", "std", "min", "max", "p1", "p99")


def _settling_from_deviation(dev, t, threshold):
    """Settling times from ``dev = |x − x_final|`` (modifies nothing)."""
    peak = np.max(dev, axis=-1, keepdims=True)
    outside = dev > threshold * peak
    outside[..., -1] = False
    any_out = outside.any(axis=-1)
    last = t.size - 1 - np.argmax(outside[..., ::-1], axis=-1)  # last index outside
    idx = np.minimum(last + 1, t.size - 1)
    return np.where(any_out, t[idx], t[0])


def _overshoot_in_place(d):
    """Overshoots [%] from ``d = x − x_final``; ``d`` is overwritten (no full-size copy)."""
    k = np.argmax(np.abs(d), axis=-1)
    dk = np.take_along_axis(d, k[..., None], axis=-1)
    d *= -np.sign(dk)                                   # crossings past the final value > 0
    d[np.arange(d.shape[-1]) < k[..., None]] = 0.0      # only after the largest excursion
    cross = d.max(axis=-1)
    mag = np.abs(dk[..., 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        out = 100.0 * np.maximum(cross, 0.0) / mag
    return np.where(mag > 0, out, 0.0)


def settling_times(signal, timepts, threshold=0.02) -> np.ndarray:
    """Time after which ``|x − x(t_final)|`` stays within ``threshold``·peak.

    Parameters
    ----------
    signal : array_like, shape (..., nt)
        Signals on ``timepts`` (e.g. errors [m, rad] or torque errors [N·m]).
    timepts : array_like, shape (nt,)
        Times [s].
    threshold : float, default 0.02
        Settling threshold as a fraction of each signal's peak deviation from
        its final value (MATLAB ``stepinfo``'s ``SettlingTimeThreshold``).

    Returns
    -------
    numpy.ndarray, shape signal.shape[:-1]
        Settling time [s]: the sample after the last one outside the band
        (``timepts[0]`` when none is outside).
    """
    signal = np.asarray(signal, dtype=float)
    return _settling_from_deviation(np.abs(signal - signal[..., -1:]),
                                    np.asarray(timepts, dtype=float), threshold)


def overshoots(signal) -> np.ndarray:
    """Crossing past the final value after the largest excursion [%] of that excursion.

    With ``d = x − x[-1]`` and ``k`` the index of ``max |d|``: ``100 · max(0,
    max_{j ≥ k} −sign(d_k) d_j) / |d_k|``; 0 for a monotone return.

    Parameters
    ----------
    signal : array_like, shape (..., nt)

    Returns
    -------
    numpy.ndarray, shape signal.shape[:-1]
        Overshoot [%].
    """
    signal = np.asarray(signal, dtype=float)
    return _overshoot_in_place(signal - signal[..., -1:])


def _metrics(x, t, threshold):
    d = x - x[..., -1:]
    settle = _settling_from_deviation(np.abs(d), t, threshold)
    return settle, _overshoot_in_place(d)


def error_metrics(errors, torque_error, timepts, settling_threshold=0.02, ok=None):
    """Settling times and overshoots of each patient's error channels (nq DOFs, torque).

    Parameters
    ----------
    errors : array_like, shape (n, nq, nt)
        ``simulated − reference`` [m, rad].
    torque_error : array_like, shape (n, nt)
        Needed minus applied torque [N·m].
    timepts : array_like, shape (nt,)
        Times [s].
    settling_threshold : float, default 0.02
        See :func:`settling_times`.
    ok : array_like of bool, shape (n,), optional
        Patients to evaluate (the others get NaN, e.g. diverged ones).

    Returns
    -------
    settling_time : numpy.ndarray, shape (n, nq + 1)
        [s], channels :func:`channels`.
    overshoot : numpy.ndarray, shape (n, nq + 1)
        [%].

    Notes
    -----
    One temporary of the size of ``errors`` at a time (the deviation from
    the final value, reused for the overshoot).
    """
    errors = np.asarray(errors)
    torque_error = np.asarray(torque_error)
    t = np.asarray(timepts, dtype=float)
    n, nq = errors.shape[:2]
    ok = np.ones(n, dtype=bool) if ok is None else np.asarray(ok, dtype=bool)
    settle = np.full((n, nq + 1), np.nan)
    over = np.full((n, nq + 1), np.nan)
    if ok.any():
        every = bool(ok.all())
        e = errors if every else errors[ok]
        te = torque_error if every else torque_error[ok]
        settle[ok, :nq], over[ok, :nq] = _metrics(e, t, settling_threshold)
        del e
        settle[ok, nq], over[ok, nq] = _metrics(te, t, settling_threshold)
    return settle, over


def describe(x) -> dict:
    """Mean, std, min, max, 1st and 99th percentiles of the finite values of ``x``.

    Percentiles are numpy's linear interpolation over all values (exact, no
    sketch); NaN for an empty selection.

    >>> describe([1.0, 2.0, 3.0, float("nan")])["max"]
    3.0
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {k: float("nan") for k in STATISTICS}
    p1, p99 = np.percentile(x, [1, 99])
    return {"mean": float(np.mean(x)), "std": float(np.std(x)), "min": float(np.min(x)),
            "max": float(np.max(x)), "p1": float(p1), "p99": float(p99)}
