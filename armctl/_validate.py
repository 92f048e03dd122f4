"""Argument checks shared by the whole package: one validator per check.

Every public function validates its arguments with these helpers, so the same
mistake gets the same message everywhere. Each check names the argument (and
its unit where it has one) and the offending value, and raises the exception
the numpydoc ``Raises`` sections promise: ``TypeError`` for a wrong type of
object (an ``ArmParameters`` expected), ``ValueError`` for a wrong value.

Examples
--------
>>> positive_float("t_final", "1", "s")
Traceback (most recent call last):
...
ValueError: t_final must be a positive finite number [s], got '1'
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = [
    "CONTROLLERS",
    "MODELS",
    "SOLVE_IVP_METHODS",
    "UNIFORM_RTOL",
    "check_params",
    "real_float",
    "finite_float",
    "positive_float",
    "nonnegative_float",
    "check_int",
    "check_bool",
    "check_choice",
    "check_model",
    "check_solve_ivp_method",
    "check_tolerances",
    "check_z0",
    "check_vector",
    "check_times",
    "uniform_step",
    "uniform_grid",
    "samples_per_interval",
    "reject_unknown",
    "available_memory",
    "check_memory",
]

#: The arm models a simulation can use: the linear model of eq. (3.50) and
#: the nonlinear model of eq. (3.43).
MODELS: tuple[str, ...] = ("linear", "nonlinear")

#: Controller names accepted by :func:`armctl.make_controller` and the CLI.
CONTROLLERS: tuple[str, ...] = ("lqr", "lqi", "lqg", "pid", "smc")

#: ``scipy.integrate.solve_ivp`` methods accepted by name (a subclass of
#: ``scipy.integrate.OdeSolver`` is accepted too).
SOLVE_IVP_METHODS: tuple[str, ...] = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")

#: Tolerance of the uniform-grid test: a grid is uniform when every step
#: differs from the mean step by at most ``UNIFORM_RTOL·max(|t_0|, |t_end|)``.
#: Relative to the largest time (not to the step), because that is the size
#: of the rounding error of ``numpy.linspace`` and of ``dt·arange(n)``
#: (about 1e-16·|t_end| per step); 1e-9 leaves seven orders of margin above
#: it and still rejects any grid built with a different step by mistake.
UNIFORM_RTOL: float = 1e-9


def _describe(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def check_params(value, name: str = "params"):
    """``value`` if it is an :class:`armctl.ArmParameters`, else ``TypeError`` naming ``name``.

    >>> check_params({"m1": 1.0}, "patient")
    Traceback (most recent call last):
    ...
    TypeError: patient must be ArmParameters, got dict
    """
    from .params import ModelParameters

    if not isinstance(value, ModelParameters):
        raise TypeError(f"{name} must be ArmParameters, got {type(value).__name__}")
    return value


def _unit(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def real_float(name: str, value, unit: str = "") -> float:
    """``value`` as a Python float; ``ValueError`` for a non-real (str, None, array, bool)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real,
                                                                       np.floating,
                                                                       np.integer)):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
            return float(value)
        raise ValueError(f"{name} must be a real number{_unit(unit)}, got {_describe(value)}")
    return float(value)


def _bounded(name, value, unit, test, what) -> float:
    """``value`` as a float passing ``test``, else ``ValueError`` "``name`` must be ``what``"."""
    try:
        v = real_float(name, value, unit)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and test(v)):
        raise ValueError(f"{name} must be {what}{_unit(unit)}, got {_describe(value)}")
    return v


def finite_float(name: str, value, unit: str = "") -> float:
    """``value`` as a finite float, else ``ValueError`` naming ``name``.

    >>> finite_float("z0", float("nan"), "m")
    Traceback (most recent call last):
    ...
    ValueError: z0 must be a finite number [m], got nan
    """
    return _bounded(name, value, unit, lambda v: True, "a finite number")


def positive_float(name: str, value, unit: str = "") -> float:
    """``value`` as a finite float > 0, else ``ValueError`` naming ``name``."""
    return _bounded(name, value, unit, lambda v: v > 0.0, "a positive finite number")


def nonnegative_float(name: str, value, unit: str = "") -> float:
    """``value`` as a finite float ≥ 0, else ``ValueError`` naming ``name``."""
    return _bounded(name, value, unit, lambda v: v >= 0.0, "a finite number >= 0")


def fraction(name: str, value) -> float:
    """``value`` as a float in the open interval (0, 1), else ``ValueError`` naming ``name``.

    >>> fraction("dispersion", 1.5)
    Traceback (most recent call last):
    ...
    ValueError: dispersion must be in (0, 1), got 1.5
    """
    v = real_float(name, value)
    if not 0.0 < v < 1.0:
        raise ValueError(f"{name} must be in (0, 1), got {_describe(value)}")
    return v


def check_names(name: str, value, known, what: str = "name") -> tuple:
    """Distinct names out of ``known`` (a str is one name), in the given order.

    >>> check_names("outputs", ["step", "torque"], ("step", "equilibrium"), "output")
    Traceback (most recent call last):
    ...
    ValueError: outputs: unknown output(s) ['torque']; known: ('step', 'equilibrium')
    """
    known = tuple(known)
    names = (value,) if isinstance(value, str) else value
    try:
        names = tuple(names)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of {known}, got {_describe(value)}") \
            from None
    if not names:
        raise ValueError(f"{name} must name at least one of {known}")
    unknown = [v for v in names if v not in known]
    if unknown:
        raise ValueError(f"{name}: unknown {what}(s) {unknown}; known: {known}")
    return tuple(dict.fromkeys(names))


def check_int(name: str, value, minimum: int | None = None) -> int:
    """``value`` as an int (bools and floats rejected), ``>= minimum`` if given.

    >>> check_int("n_terms", 2.0, 1)
    Traceback (most recent call last):
    ...
    ValueError: n_terms must be an integer >= 1, got 2.0
    """
    bound = "" if minimum is None else f" >= {minimum}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral,
                                                                       np.integer)):
        raise ValueError(f"{name} must be an integer{bound}, got {_describe(value)}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be an integer{bound}, got {_describe(value)}")
    return int(value)


def check_bool(name: str, value) -> bool:
    """``value`` if it is a bool (numpy bools too), else ``ValueError`` naming ``name``."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {_describe(value)}")
    return bool(value)


def check_choice(name: str, value, choices) -> object:
    """``value`` if it is one of ``choices``, else ``ValueError`` listing them."""
    choices = tuple(choices)
    try:
        ok = value in choices
    except TypeError:  # unhashable or incomparable
        ok = False
    if not ok:
        raise ValueError(f"{name} must be one of {choices}, got {_describe(value)}")
    return value


def check_model(value, name: str = "model", choices=MODELS) -> str:
    """The model name (``"linear"`` or ``"nonlinear"`` by default), checked.

    >>> check_model("jacobian")
    Traceback (most recent call last):
    ...
    ValueError: model must be one of ('linear', 'nonlinear'), got 'jacobian'
    """
    if not isinstance(value, str):
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {_describe(value)}")
    return check_choice(name, value, choices)


def check_solve_ivp_method(value, name: str = "solve_ivp_method"):
    """A ``solve_ivp`` method name of :data:`SOLVE_IVP_METHODS` or an ``OdeSolver`` subclass.

    >>> check_solve_ivp_method("bogus")
    Traceback (most recent call last):
    ...
    ValueError: solve_ivp_method must be one of ('RK45', 'RK23', 'DOP853', 'Radau', 'BDF', \
'LSODA') or a scipy.integrate.OdeSolver subclass, got 'bogus'
    """
    if isinstance(value, str) and value in SOLVE_IVP_METHODS:
        return value
    if isinstance(value, type):
        from scipy.integrate import OdeSolver

        if issubclass(value, OdeSolver):
            return value
    raise ValueError(f"{name} must be one of {SOLVE_IVP_METHODS} or a "
                     f"scipy.integrate.OdeSolver subclass, got {_describe(value)}")


def check_tolerances(rtol, atol, unit: str = "") -> tuple[float, float]:
    """``(rtol, atol)`` of an ODE solve as positive finite floats, each checked by name.

    >>> check_tolerances("tight", 1e-10)
    Traceback (most recent call last):
    ...
    ValueError: rtol must be a positive finite number, got 'tight'
    """
    return positive_float("rtol", rtol), positive_float("atol", atol, unit)


def check_z0(value, name: str = "z0") -> float:
    """A base excitation: one finite number [m] (an array or a string is rejected).

    >>> check_z0([0.1, 0.2])
    Traceback (most recent call last):
    ...
    ValueError: z0 must be a single finite number [m], got [0.1, 0.2]
    """
    return _bounded(name, value, "m", lambda v: True, "a single finite number")


def check_vector(name: str, value, size: int | None = None, unit: str = "") -> np.ndarray:
    """A finite 1-D float array (of length ``size`` if given), else ``ValueError`` naming it."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of finite numbers{_unit(unit)}, "
                         f"got {_describe(value)}") from None
    if arr.ndim != 1 or (size is not None and arr.size != size):
        want = f"shape ({size},)" if size is not None else "a 1-D array"
        raise ValueError(f"{name} must have {want}{_unit(unit)}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite{_unit(unit)}, got {_describe(value)}")
    return arr


def uniform_step(t) -> float | None:
    """The step of the grid ``t`` if it is uniform (see :data:`UNIFORM_RTOL`), else None.

    ``t`` must be an increasing 1-D float array of at least two points.

    >>> uniform_step(np.linspace(0.0, 1.0, 11)), uniform_step(np.array([0.0, 0.1, 0.3]))
    (0.1, None)
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        return None
    dt = (t[-1] - t[0]) / (t.size - 1)
    if not dt > 0.0:
        return None
    tol = UNIFORM_RTOL * max(abs(t[0]), abs(t[-1]))
    return float(dt) if np.max(np.abs(np.diff(t) - dt)) <= tol else None


def check_times(timepts, name: str = "timepts", min_size: int = 2, grid: bool = True
                ) -> np.ndarray:
    """``timepts`` as a float array of finite times [s].

    With ``grid`` (default) a strictly increasing 1-D array of ≥ ``min_size``
    times (a time grid); without it, times of any shape and order (the points a
    function of time is evaluated at; ``min_size`` is not used).

    >>> check_times([0.0, 0.5, 0.2])
    Traceback (most recent call last):
    ...
    ValueError: timepts must be strictly increasing [s]
    """
    try:
        t = np.asarray(timepts, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of times [s], got {_describe(timepts)}") \
            from None
    if grid and (t.ndim != 1 or t.size < min_size):
        raise ValueError(f"{name} must be a finite 1-D array of at least {min_size} "
                         f"time{'s' if min_size > 1 else ''} [s], got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be finite [s], got {_describe(timepts)}")
    if grid and np.any(np.diff(t) <= 0.0):
        raise ValueError(f"{name} must be strictly increasing [s]")
    return t


def uniform_grid(timepts, name: str = "timepts", start: float | None = None
                 ) -> tuple[np.ndarray, float]:
    """``(t, dt)`` of a finite, increasing, uniformly spaced time grid [s].

    Parameters
    ----------
    timepts : array_like
        Times [s], at least two.
    name : str
        Argument name for the messages.
    start : float, optional
        Required first time [s] (e.g. 0).

    Raises
    ------
    ValueError
        Naming ``name``: not times (:func:`check_times`), not starting at
        ``start``, or not uniform to :data:`UNIFORM_RTOL`.
    """
    t = check_times(timepts, name)
    if start is not None and t[0] != start:
        raise ValueError(f"{name} must start at {start:g} s, got {t[0]:g} s")
    dt = uniform_step(t)
    if dt is None:
        raise ValueError(f"{name} must be uniformly spaced [s] (steps equal to "
                         f"{UNIFORM_RTOL:g}·max|t|); pick a uniform grid and interpolate "
                         "afterwards")
    return t, dt


def samples_per_interval(t_final: float, dt: float, names=("t_final", "dt")) -> int:
    """The integer ``t_final / dt``; ``ValueError`` naming both when it is not one.

    Both must already be positive floats [s]. The ratio counts as an integer
    when ``|n·dt − t_final| ≤ UNIFORM_RTOL·t_final``.

    >>> samples_per_interval(1.0, 1e-3)
    1000
    >>> samples_per_interval(1.0, 0.3)
    Traceback (most recent call last):
    ...
    ValueError: t_final / dt must be a positive integer, got t_final=1.0 s, dt=0.3 s
    """
    n = round(t_final / dt)
    if n < 1 or abs(n * dt - t_final) > UNIFORM_RTOL * t_final:
        raise ValueError(f"{names[0]} / {names[1]} must be a positive integer, got "
                         f"{names[0]}={t_final!r} s, {names[1]}={dt!r} s")
    return int(n)


def available_memory() -> int | None:
    """Bytes of memory this process can still allocate, or None where unknown.

    Linux: ``MemAvailable`` of ``/proc/meminfo`` plus free swap, capped by the
    cgroup's ``memory.max`` less its ``memory.current`` (a container's limit).
    """
    import contextlib

    avail = None
    with contextlib.suppress(OSError, ValueError, IndexError):
        info = {}
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                key, value = line.split(":", 1)
                info[key] = int(value.split()[0]) * 1024
        avail = info["MemAvailable"] + info.get("SwapFree", 0)
    with contextlib.suppress(OSError, ValueError):
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as fh:
            limit = fh.read().strip()
        if limit != "max":
            with open("/sys/fs/cgroup/memory.current", encoding="ascii") as fh:
                left = int(limit) - int(fh.read().strip())
            avail = left if avail is None else min(avail, left)
    return avail


def check_memory(what: str, nbytes: float) -> None:
    """``ValueError`` naming ``what`` if ``nbytes`` exceed :func:`available_memory`.

    Called before a large allocation, so that a too-large request is refused
    at once instead of ending in a ``MemoryError`` (or the kernel's OOM killer)
    part-way through.

    >>> check_memory("n=300000000 patients", 1e15)
    Traceback (most recent call last):
    ...
    ValueError: n=300000000 patients: needs 931323 GiB of memory, ... GiB available
    """
    avail = available_memory()
    if avail is not None and nbytes > avail:
        raise ValueError(f"{what}: needs {nbytes / 2**30:.6g} GiB of memory, "
                         f"{avail / 2**30:.3g} GiB available")


def reject_unknown(function: str, kwargs: dict) -> None:
    """``TypeError`` naming the unexpected keyword arguments of ``function``, if any.

    >>> reject_unknown("plot", {"foo": 1})
    Traceback (most recent call last):
    ...
    TypeError: plot() got unexpected keyword argument(s) ['foo']
    """
    if kwargs:
        raise TypeError(f"{function}() got unexpected keyword argument(s) {sorted(kwargs)}")
