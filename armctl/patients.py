"""Random patients for the Monte Carlo study of section 4.3.

Every patient is the nominal arm with each of its model's scaled parameters —
for the thesis's arm the fifteen design parameters of Table 5.2 and the
constants L, Lg and J (``model.scaled_parameters``) — scaled by its own
random factor, plus a random excitation z0 at the hand (the thesis's "wide range of initial
conditions"). Patient ``i`` draws its numbers from its own child of
``numpy.random.SeedSequence(seed)``, so it is the same patient whatever the
chunking or the number of workers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import _validate, thesis
from .arms import arm_model
from .params import ArmParameters

__all__ = ["DISTRIBUTIONS", "DEFAULT_Z0_RANGE", "PatientSample",
           "sample_patients", "patient_factors", "patient_parameters",
           "stack_parameters", "unstack_parameters"]

#: Range of each patient's base excitation z0 [m]: the span of Table 5.3's
#: excitations (5 to 25 cm), the thesis's "wide range of initial" conditions.
DEFAULT_Z0_RANGE: tuple[float, float] = (min(thesis.TABLE_5_3_Z0), max(thesis.TABLE_5_3_Z0))

#: Names accepted by ``distribution``.
DISTRIBUTIONS: tuple[str, ...] = ("uniform", "normal")

#: A normal factor is redrawn when it falls more than this many standard
#: deviations from 1 (truncated normal).
_NORMAL_TRUNCATION = 3.0


def _check_options(dispersion, z0_range, distribution):
    if distribution not in DISTRIBUTIONS:
        raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")
    try:
        d = float(dispersion)
    except (TypeError, ValueError):
        raise ValueError(f"dispersion must be a number in [0, 1) [-], got {dispersion!r}") from None
    upper = 1.0 if distribution == "uniform" else 1.0 / _NORMAL_TRUNCATION
    if not (math.isfinite(d) and 0.0 <= d < upper):
        raise ValueError(
            f"dispersion must be in [0, {upper:.4g}) for a {distribution} distribution "
            f"(factors must stay positive), got {dispersion!r}")
    try:
        lo, hi = (float(v) for v in z0_range)
    except (TypeError, ValueError):
        raise ValueError(f"z0_range must be a pair (low, high) [m], got {z0_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"z0_range must be finite with low <= high [m], got {z0_range!r}")
    return d, (lo, hi)


def patient_factors(seed: int, indices, dispersion: float = thesis.MONTE_CARLO.dispersion,
                    z0_range=DEFAULT_Z0_RANGE, distribution: str = "uniform", model=None):
    """Scale factors and excitations of the patients with the given indices.

    Parameters
    ----------
    seed : int
        Root seed (>= 0) of ``numpy.random.SeedSequence``.
    indices : array_like of int
        Global patient indices (>= 0).
    dispersion : float, default 0.06
        Relative dispersion d [-] (thesis: ±6 %).
    z0_range : (float, float), default (0.05, 0.25)
        Range of the hand excitation [m].
    distribution : {"uniform", "normal"}, default "uniform"
        Distribution of the factors (see :func:`sample_patients`).
    model : ArmModel, optional
        The arm model whose ``model.scaled_parameters`` get factors (default
        the thesis's).

    Returns
    -------
    factors : numpy.ndarray, shape (n, k)
        Factors of the k ``model.scaled_parameters`` [-].
    z0 : numpy.ndarray, shape (n,)
        Excitations [m].

    Notes
    -----
    Patient ``i`` uses ``numpy.random.default_rng(SeedSequence(seed,
    spawn_key=(i,)))``, which is the ``i``-th child of
    ``SeedSequence(seed).spawn(n)``; it first draws its k factors (in
    ``model.scaled_parameters`` order), then its z0.
    """
    seed = _validate.check_int("seed", seed, 0)
    d, (lo, hi) = _check_options(dispersion, z0_range, distribution)
    idx = np.asarray(indices).reshape(-1)
    if idx.size and (not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0):
        raise ValueError(f"indices must be non-negative integers, got {indices!r}")
    nf = len((arm_model("thesis") if model is None else model).scaled_parameters)
    factors = np.empty((idx.size, nf))
    z0 = np.empty(idx.size)
    for row, i in enumerate(idx.tolist()):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        if distribution == "uniform":
            factors[row] = rng.uniform(1.0 - d, 1.0 + d, nf)
        else:
            x = rng.standard_normal(nf)
            bad = np.abs(x) > _NORMAL_TRUNCATION
            while bad.any():
                x[bad] = rng.standard_normal(int(bad.sum()))
                bad = np.abs(x) > _NORMAL_TRUNCATION
            factors[row] = 1.0 + d * x
        z0[row] = rng.uniform(lo, hi)
    return factors, z0


def patient_parameters(p: ArmParameters, factors) -> dict:
    """Stacked parameters of patients straight from their scale factors.

    Parameters
    ----------
    p : parameter object
        Nominal parameters (of any arm model).
    factors : array_like, shape (n, k)
        Factors of the model's ``model.scaled_parameters`` [-] (from
        :func:`patient_factors`).

    Returns
    -------
    dict
        Every parameter as a float array of shape (n,): ``nominal × factor``
        for the scaled ones, the nominal value for the others (θ̃, g). The
        same numbers as ``p.replace(name=nominal × factor, ...)`` field by
        field, without building n objects.

    Raises
    ------
    ValueError
        For factors of the wrong shape, or a parameter that is not finite
        and positive (naming the parameter and the first patient row).
    """
    _validate.check_params(p, "p")
    scaled = p.model.scaled_parameters
    try:
        f = np.asarray(factors, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"factors must be an (n, {len(scaled)}) array of numbers, "
                         f"got {type(factors).__name__}") from None
    if f.ndim != 2 or f.shape[1] != len(scaled):
        raise ValueError(f"factors must have shape (n, {len(scaled)}), got {f.shape}")
    base = p.to_dict()
    n = f.shape[0]
    params = {k: np.full(n, v) for k, v in base.items()}
    for j, name in enumerate(scaled):
        col = base[name] * f[:, j]
        bad = ~(np.isfinite(col) & (col > 0.0))
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"patient row {i}: {name} = {col[i]!r} must be finite and > 0 "
                             f"(factor {f[i, j]!r})")
        params[name] = col
    return params


def unstack_parameters(params) -> list:
    """One parameter object per patient from stacked parameters.

    Parameters
    ----------
    params : mapping
        ``{name: array (n,) or scalar}`` (the output of
        :func:`patient_parameters` or :func:`stack_parameters`) of one arm
        model (the one whose parameters they are).

    Returns
    -------
    list of parameter objects (:class:`ArmParameters` for the thesis's arm)
    """
    if not isinstance(params, Mapping):
        raise TypeError(f"params must be a mapping of parameter arrays, got "
                        f"{type(params).__name__}")
    arrays = {k: np.asarray(v, dtype=float) for k, v in params.items()}
    n = max((a.size for a in arrays.values() if a.ndim), default=1)
    cols = {k: np.broadcast_to(a, (n,)).tolist() for k, a in arrays.items()}
    from .nonlinear import _model_and_P

    cls = _model_and_P(arrays)[0].parameters_type
    return [cls(**{k: cols[k][i] for k in cols}) for i in range(n)]


@dataclass(frozen=True)
class PatientSample:
    """A batch of random patients.

    Attributes
    ----------
    nominal : parameter object
        The nominal parameters the factors scale (:class:`ArmParameters` for
        the thesis's arm).
    params : dict
        Stacked parameters ``{name: numpy array (n,)}`` (python-control's
        ``params`` mapping; what the batched model functions take).
    z0 : numpy.ndarray, shape (n,)
        Hand excitation of each patient before t = 0 [m].
    factors : numpy.ndarray, shape (n, k)
        Scale factors of the model's ``model.scaled_parameters`` [-].
    indices : numpy.ndarray, shape (n,)
        Global patient indices (the ``spawn_key`` of each patient's seed).
    seed : int
        Root seed.
    """

    nominal: ArmParameters
    params: dict
    z0: np.ndarray
    factors: np.ndarray
    indices: np.ndarray
    seed: int

    def __len__(self) -> int:
        return self.z0.shape[0]

    @property
    def patients(self) -> list:
        """The patients as parameter objects (built on each access)."""
        return unstack_parameters(self.params)


def stack_parameters(patients) -> dict:
    """Stack patients' parameters into ``{name: numpy array (n,)}``.

    Parameters
    ----------
    patients : sequence of parameter objects (of one arm model)

    Returns
    -------
    dict
        Every parameter as an array of shape (n,), the
        ``params`` mapping that :func:`armctl.nonlinear.accelerations`
        broadcasts over a batch (patients on the last axis).
    """
    patients = list(patients)
    if not patients:
        raise ValueError("patients must not be empty")
    for i, q in enumerate(patients):
        _validate.check_params(q, f"patients[{i}]")
    names = list(patients[0].to_dict())
    return {k: np.array([getattr(q, k) for q in patients]) for k in names}


def sample_patients(p: ArmParameters, n: int = thesis.MONTE_CARLO.n_patients,
                    dispersion: float = thesis.MONTE_CARLO.dispersion, seed: int = 0,
                    z0_range=DEFAULT_Z0_RANGE, distribution: str = "uniform",
                    start: int = 0) -> PatientSample:
    """Draw random patients around the nominal parameters (section 4.3).

    Parameters
    ----------
    p : parameter object
        Nominal parameters (Table 5.2 for the thesis's study; any arm model).
    n : int, default 1000
        Number of patients (thesis: 1000).
    dispersion : float, default 0.06
        Relative dispersion d [-]; thesis: ±6 %.
    seed : int, default 0
        Root seed (>= 0).
    z0_range : (float, float), default (0.05, 0.25)
        Range of the hand excitation z0 [m] (thesis, section 5.4: 5 to 25 cm).
    distribution : {"uniform", "normal"}, default "uniform"
        ``"uniform"``: every factor is drawn from U(1 − d, 1 + d) (d < 1).
        ``"normal"``: every factor is ``1 + d·x`` with x a standard normal
        truncated at ±3 (redrawn beyond), so d is the standard deviation and
        factors stay in [1 − 3d, 1 + 3d] (d < 1/3). z0 is uniform on
        ``z0_range`` in both cases.
    start : int, default 0
        Global index of the first patient: ``sample_patients(p, n, start=k)``
        returns patients ``k .. k+n−1`` of the same seeded population.

    Returns
    -------
    PatientSample
        Stacked parameters, excitations, factors and indices (the
        parameter objects are built only on request,
        :attr:`PatientSample.patients`).

    Raises
    ------
    ValueError
        For a negative n, seed or start, an unknown distribution, a
        dispersion that could make a factor non-positive, or a bad z0_range.

    Notes
    -----
    Section 4.3: 1000 patients with "variations in hand, forearm, and
    upper-arm masses, segment lengths, arm stiffness, and damping
    coefficients" of ±6 %. Every parameter of ``model.scaled_parameters`` gets
    an independent factor — for the thesis's arm k1..k5, kt, c1..c5, ct,
    m1..m3 and L, Lg and J (so Lg/L varies too); θ̃ and g are kept.
    Reproducibility: see :func:`patient_factors`.

    Examples
    --------
    >>> p = ArmParameters.thesis()
    >>> s = sample_patients(p, n=4, seed=1)
    >>> t = sample_patients(p, n=2, seed=1, start=2)
    >>> s.patients[2] == t.patients[0]
    True
    >>> bool(np.all(np.abs(s.factors - 1) <= 0.06))
    True
    """
    _validate.check_params(p, "p")
    n = _validate.check_int("n", n, 0)
    start = _validate.check_int("start", start, 0)
    indices = np.arange(start, start + n)
    factors, z0 = patient_factors(seed, indices, dispersion, z0_range, distribution,
                                  model=p.model)
    return PatientSample(nominal=p, params=patient_parameters(p, factors), z0=z0,
                         factors=factors, indices=indices, seed=int(seed))
