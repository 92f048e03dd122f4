"""Eight-term exponential reference trajectories (thesis eqs. 4.3–4.17).

Each displacement follows ``x(t) = Σ_{n=1..N} a_n exp(−r n t)`` between an
initial state and a final state, with the N coefficients fitted to N
displacement and velocity conditions at a few knots (the thesis uses
N = 8 and the knots 0, 0.35, 0.65 and 1 s). :func:`reference_trajectories`
builds one reference per coordinate of the arm model (``p.model.dofs``, each
at its coordinate's rate), from the equilibrium under the excitation z0
(eq. 3.51) to the unforced equilibrium (eq. 3.52).

With ``u = exp(−r t)`` the sum is a polynomial in u without constant term and
the conditions a confluent (Hermite) Vandermonde system, ill-conditioned
(1e7 for r = 1.5 s⁻¹, 1e8–1e9 for r = 0.5 s⁻¹ at the thesis's knots): it is
equilibrated, solved by LU in double precision and refined with residuals in
extended precision (``numpy.longdouble``); the conditions must then hold to
:data:`FIT_RTOL` relative, else :class:`FitError`.

A sum of decaying exponentials drifts back to 0 after the last knot, so the
references are **held**: the final position with zero rate and acceleration
after the last knot, the initial position before the first (the arm rests in
its initial equilibrium); ``hold=False`` gives the bare exponential sum.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from . import _validate, thesis
from ._display import html_table, text_repr
from ._io import jsonable
from .arms import arm_model
from .model import equilibrium
from .params import ArmParameters, ModelParameters  # noqa: F401 (the doctests use it)

__all__ = [
    "ExponentialReference",
    "ReferenceTrajectories",
    "ReferenceBatch",
    "ReferenceStates",
    "PRECISIONS",
    "FitError",
    "reference_trajectories",
    "reference_batch",
    "THESIS_KNOTS",
    "THESIS_RATES",
    "FIT_RTOL",
]

#: Knot times of the thesis's references [s] (section 4.2).
THESIS_KNOTS: tuple[float, ...] = thesis.THESIS_KNOTS
#: Decay rates r [1/s] of the thesis arm's references of z1, z2, z3, y1 and θ
#: (eqs. 4.3–4.7); every arm reads its own from ``model.reference_rates``.
THESIS_RATES: tuple[float, ...] = thesis.THESIS_RATES
#: Relative tolerance the fitted conditions must meet after the solve.
FIT_RTOL: float = 1e-9
#: Evaluation precisions of :class:`ReferenceBatch` (see its ``precision`` argument).
PRECISIONS: tuple[str, ...] = ("extended", "double")

# Largest condition number (after row/column equilibration) accepted as non-singular.
# The thesis's knots give ~1e6 (r = 1.5 s⁻¹) and ~1e8 (r = 0.5 s⁻¹): a plain double solve
# would lose cond·ε ≈ 1e-8 relative, hence the extended-precision refinement of
# _solve_refined. Each refinement sweep contracts the error by about cond·ε_double; at
# 1e13 that is ~1e-3 per sweep, so four sweeps still reach the extended-precision floor;
# towards 1/ε_double ≈ 1e16 they stop converging, so such systems raise FitError.
_COND_MAX = 1e13


class FitError(ValueError):
    """The conditions of an exponential reference cannot be met reliably."""


# ---------------------------------------------------------------------------
# Basis functions and the linear system
# ---------------------------------------------------------------------------

def _basis(rate, t, n_terms, order, dtype=float):
    """``d^order/dt^order exp(−r n t)`` for n = 1..N, shape ``t.shape + (N,)``."""
    n = np.arange(1, n_terms + 1).astype(dtype)
    r = np.asarray(rate, dtype=dtype)
    t = np.asarray(t, dtype=float).astype(dtype)
    return (-r * n) ** order * np.exp(-r * np.multiply.outer(t, n))


def _check_times(t, order=0, precision="extended"):
    """The times as a float array, the derivative order and the precision, checked."""
    if isinstance(order, bool) or order not in (0, 1, 2):
        raise ValueError(f"order must be 0, 1 or 2, got {order!r}")
    _validate.check_choice("precision", precision, PRECISIONS)
    return _validate.check_times(t, "t", grid=False), int(order)


def _exp_sum(coef, rates, t, order, precision="extended"):
    """``Σ_n a_n (−r n)^order exp(−r n t)``, shape ``(m, d) + t.shape``: the one evaluation.

    ``coef`` (m, d, N) longdouble: m arms' d references; ``rates`` (d,) [1/s];
    ``t`` finite times [s]. "extended" sums in ``numpy.longdouble``; "double"
    rounds the coefficients and sums by one BLAS product per arm and rate
    (~``1e-16 · max|a_n|``, ≤ 1e-9 of the travel at the thesis's knots), each
    arm by a product of its own, so its values do not depend on the batch.
    """
    m, d, N = coef.shape
    rates = np.asarray(rates, dtype=float)
    tf = t.reshape(-1)
    out = np.empty((m, d, tf.size))
    for r in np.unique(rates):
        idx = np.flatnonzero(rates == r)
        if precision == "extended":
            basis = _basis(r, tf, N, order, np.longdouble)            # (T, N)
            out[:, idx] = np.einsum("tn,idn->idt", basis, coef[:, idx])
        else:
            basis = np.ascontiguousarray(_basis(r, tf, N, order, float).T)   # (N, T)
            out[:, idx] = np.matmul(coef[:, idx].astype(float), basis)
    return out.reshape((m, d) + t.shape)


def _held(values, t, order, t_start, t_end, x_start, x_end):
    """Hold the ends outside ``[t_start, t_end]`` (the one hold rule of this module).

    ``values`` has shape ``lead + t.shape``; ``x_start``/``x_end`` have shape
    ``lead``. Before ``t_start`` the position is ``x_start``, after ``t_end``
    it is ``x_end``; rates and accelerations are zero outside.
    """
    before, after = t < t_start, t > t_end
    if not (np.any(before) or np.any(after)):
        return values
    if order == 0:
        ext = (Ellipsis,) + (None,) * t.ndim
        x0 = np.asarray(x_start, dtype=float)[ext]
        xf = np.asarray(x_end, dtype=float)[ext]
        return np.where(before, x0, np.where(after, xf, values))
    return np.where(before | after, 0.0, values)


def _unit_combination(final, delta, curves):
    """``final · c + delta · s`` per arm: the references from their unit curves.

    ``final`` and ``delta`` have shape (m, d), ``curves`` ``(2, d) + t.shape``
    (:meth:`ReferenceBatch.unit_curves`); the result ``(m, d) + t.shape``.
    Evaluated as two products and one sum per element, the order the
    compiled twin (:func:`armctl.kernels.reference_torques`) follows.
    """
    ext = (Ellipsis,) + (None,) * (curves.ndim - 2)
    out = np.multiply(np.asarray(final, dtype=float)[ext], curves[0])
    out += np.asarray(delta, dtype=float)[ext] * curves[1]
    return out


def _check_rate(rate):
    return _validate.positive_float("rate", rate, "1/s")


def _check_n_terms(n_terms):
    return _validate.check_int("n_terms", n_terms, 1)


def _design_matrix(rate, times, orders, n_terms, dtype=np.longdouble):
    A = np.empty((len(times), n_terms), dtype=dtype)
    for i, (t, k) in enumerate(zip(times, orders, strict=True)):
        A[i] = _basis(rate, t, n_terms, k, dtype)
    return A


def _solve_refined(A, B, what):
    """Solve ``A X = B`` (B may be 2-D) by equilibrated LU + extended-precision refinement.

    ``A`` is given in extended precision (``numpy.longdouble``): the LU
    factors are computed in double, the residuals of the refinement with the
    extended-precision matrix, so that the solution is that of the exact
    exponentials, not of their double roundings (a 1e-16 perturbation of A
    would move the coefficients by cond·1e-16 ≈ 1e-8 relative). Returns X as
    ``numpy.longdouble`` and the condition number of the equilibrated matrix.
    """
    A_ld = np.asarray(A, dtype=np.longdouble)
    row_max = np.max(np.abs(A_ld.astype(float)), axis=1)
    if not np.all(np.isfinite(row_max)) or np.any(row_max == 0.0):
        raise FitError(f"{what}: exp(−r n t) underflows to 0 (or overflows) in double "
                       "precision at some condition times, so the conditions cannot be "
                       "imposed; lower the rate or move the knots closer to 0")
    # Row scaling (each condition to unit max-norm), then column scaling (powers of 2: exact).
    rs = 2.0 ** -np.round(np.log2(np.max(np.abs(A_ld.astype(float)), axis=1)))
    A_ld = A_ld * rs[:, None].astype(np.longdouble)
    cs = 2.0 ** -np.round(np.log2(np.max(np.abs(A_ld.astype(float)), axis=0)))
    A_ld = A_ld * cs[None, :].astype(np.longdouble)
    As = A_ld.astype(float)
    cond = np.linalg.cond(As)
    if not np.isfinite(cond) or cond > _COND_MAX:
        raise FitError(f"{what}: the exponential system is numerically singular "
                       f"(condition number {cond:.3g} after equilibration); move the knots "
                       "apart, raise the rate or use fewer terms")
    Bs = np.asarray(B, dtype=float) * (rs[:, None] if np.ndim(B) == 2 else rs)
    B_ld = Bs.astype(np.longdouble)
    X = np.linalg.solve(As, Bs).astype(np.longdouble)
    for _ in range(4):
        R = B_ld - A_ld @ X
        dX = np.linalg.solve(As, R.astype(float))
        X = X + dX.astype(np.longdouble)
        if np.max(np.abs(dX)) <= 1e-18 * max(float(np.max(np.abs(X))), 1e-300):
            break
    X = X * (cs[:, None] if np.ndim(B) == 2 else cs).astype(np.longdouble)
    return X, cond


@functools.lru_cache(maxsize=64)
def _unit_gain(rate, knots, n_terms):
    """Unit solutions, shape (N, 4), extended precision.

    Columns: the "constant" fit (x = 1 at every knot, zero rates), the
    "step" (x0 = 1, xf = 0), unit v0 and unit vf, so that
    ``a = xf g_c + (x0 − xf) g_s + v0 g_v0 + vf g_vf``. Splitting off the
    constant keeps the large step coefficients multiplied by the (often
    small) difference ``x0 − xf``.
    """
    times, orders = _knot_conditions(knots)
    A = _design_matrix(rate, times, orders, n_terms)
    E = np.zeros((len(times), 4))
    E[0::2, 0] = 1.0
    E[0, 1] = 1.0
    E[1, 2] = 1.0
    E[3::2, 3] = 1.0
    G, cond = _solve_refined(A, E, f"rate={rate:g} 1/s, knots={list(knots)}")
    G.setflags(write=False)
    return G, cond


def _knot_conditions(knots):
    times = np.repeat(np.asarray(knots, dtype=float), 2)
    orders = np.tile([0, 1], len(knots))
    return times, orders


def _check_knots(knots, n_terms, t_final):
    try:
        k = np.asarray(knots, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"knots must be a sequence of times [s], got {knots!r}") from None
    if k.ndim != 1 or k.size < 2:
        raise ValueError(f"knots must be a 1-D sequence of at least two times [s], got {knots!r}")
    if not np.all(np.isfinite(k)):
        raise ValueError(f"knots must be finite [s], got {k.tolist()}")
    if 2 * k.size != n_terms:
        raise ValueError(f"{k.size} knots give {2 * k.size} conditions (position and rate at "
                         f"each); an {n_terms}-term exponential needs exactly {n_terms}")
    if np.any(np.diff(k) == 0.0):
        raise ValueError(f"duplicate knots: {k.tolist()}")
    if np.any(np.diff(k) < 0.0):
        raise ValueError(f"knots must be increasing, got {k.tolist()}")
    tf = float(k[-1]) if t_final is None else float(t_final)
    if not np.isfinite(tf) or k[0] < 0.0 or k[-1] > tf:
        raise ValueError(f"knots must lie in [0, t_final] = [0, {tf:g}] s, got {k.tolist()}")
    return tuple(k.tolist())


def _fit_tolerance(values, orders, rate):
    """Scale of the conditions in position units, for the relative residual check."""
    scale = np.abs(values) / rate ** orders
    return FIT_RTOL * max(float(np.max(scale)), 1e-300)


# ---------------------------------------------------------------------------
# One reference
# ---------------------------------------------------------------------------

class _Evaluation:
    """``position``, ``velocity``, ``acceleration``, ``states`` from ``evaluate(t, order, ...)``."""

    def position(self, t, *args, **kw) -> np.ndarray:
        """Reference displacements, shape ``lead + shape(t)`` [m, rad] (eqs. 4.3–4.7)."""
        return self.evaluate(t, 0, *args, **kw)

    def velocity(self, t, *args, **kw) -> np.ndarray:
        """Reference rates [m/s, rad/s] (eqs. 4.8–4.16, even numbers)."""
        return self.evaluate(t, 1, *args, **kw)

    def acceleration(self, t, *args, **kw) -> np.ndarray:
        """Reference accelerations [m/s², rad/s²] (eqs. 4.9–4.17, odd numbers)."""
        return self.evaluate(t, 2, *args, **kw)

    def states(self, t, *args, **kw):
        """``(q, q̇, q̈)``, each of shape ``lead + shape(t)``."""
        return tuple(self.evaluate(t, k, *args, **kw) for k in (0, 1, 2))


class ExponentialReference(_Evaluation):
    """A reference ``x(t) = Σ_{n=1..N} a_n exp(−r n t)``, held outside its knots.

    Build it with :meth:`fit` (the thesis's position/rate conditions at
    knots); the constructor takes coefficients directly.

    Parameters
    ----------
    coefficients : array_like, shape (N,)
        ``a_1 … a_N`` [unit of x].
    rate : float
        Decay rate r [1/s].
    t_start, t_end : float
        Interval [s] on which the exponential sum is used; outside it the
        position is held at ``x(t_start)`` / ``x(t_end)`` with zero rate and
        acceleration.

    Notes
    -----
    Eqs. (4.3)–(4.7) for the positions and (4.8)–(4.17) for the derivatives,
    ``ẋ = −r Σ n a_n e^(−rnt)``, ``ẍ = r² Σ n² a_n e^(−rnt)`` (with
    r = 0.5 s⁻¹ for θ, erratum 2 of eqs. 4.16/4.17).

    Examples
    --------
    >>> ref = ExponentialReference.fit(x0=0.1, xf=0.0, rate=1.5)
    >>> bool(abs(ref.position(0.0) - 0.1) < 1e-12), bool(abs(ref.position(0.35)) < 1e-12)
    (True, True)
    >>> float(ref.velocity(2.0))  # held beyond the last knot
    0.0
    """

    __slots__ = ("_a", "_rate", "_t_start", "_t_end", "_x_start", "_x_end", "cond")

    def __init__(self, coefficients, rate, t_start=0.0, t_end=1.0):
        a = np.asarray(coefficients)
        a = a.astype(np.longdouble if a.dtype == np.longdouble else float)
        if a.ndim != 1 or a.size < 1:
            raise ValueError(f"coefficients must be a non-empty 1-D array, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"coefficients must be finite, got {a.tolist()}")
        self._rate = _check_rate(rate)
        t_start, t_end = float(t_start), float(t_end)
        if not (np.isfinite(t_start) and np.isfinite(t_end)) or not 0.0 <= t_start < t_end:
            raise ValueError(f"need 0 <= t_start < t_end [s], got t_start={t_start!r}, "
                             f"t_end={t_end!r}")
        self._a = a.astype(np.longdouble)
        self._a.setflags(write=False)
        self._t_start, self._t_end = t_start, t_end
        self._x_start = float(self._sum(t_start, 0))
        self._x_end = float(self._sum(t_end, 0))
        #: Condition number of the equilibrated system (None if not fitted).
        self.cond = None

    # -- construction -------------------------------------------------------
    @classmethod
    def fit(cls, x0, xf, rate, v0=0.0, vf=0.0, knots=THESIS_KNOTS, n_terms=8, t_final=None):
        """Fit to ``x(t0) = x0, ẋ(t0) = v0`` and ``x = xf, ẋ = vf`` at the other knots.

        Parameters
        ----------
        x0, xf : float
            Initial and final position [unit of x, e.g. m or rad].
        rate : float
            Decay rate r [1/s] (thesis: 1.5 for z1, z2, z3, y1 and 0.5 for θ).
        v0, vf : float, default 0
            Initial and final rate [unit/s].
        knots : sequence of float, default (0, 0.35, 0.65, 1)
            Increasing knot times [s] (section 4.2); the first carries the
            initial state, the others the final one; ``2 len(knots) == n_terms``.
        n_terms : int, default 8
            Number of exponential terms N.
        t_final : float, optional
            Horizon [s] the knots must lie in (default: the last knot).

        Returns
        -------
        ExponentialReference

        Raises
        ------
        ValueError
            Bad knots (duplicate, unsorted, negative, non-finite, beyond
            ``t_final``, not ``n_terms / 2`` of them) or non-finite data.
        FitError
            The system is numerically singular or the conditions do not hold
            to :data:`FIT_RTOL` after the solve.
        """
        n_terms = _check_n_terms(n_terms)
        r = _check_rate(rate)
        knots = _check_knots(knots, n_terms, t_final)
        data = np.array([x0, xf, v0, vf], dtype=float)
        if not np.all(np.isfinite(data)):
            raise ValueError(f"x0, xf, v0, vf must be finite, got x0={x0!r}, xf={xf!r}, "
                             f"v0={v0!r}, vf={vf!r}")
        times, orders = _knot_conditions(knots)
        values = np.where(orders == 0, data[1], data[3])
        values[0], values[1] = data[0], data[2]
        A = _design_matrix(r, times, orders, n_terms)
        a, cond = _solve_refined(A, values, f"ExponentialReference.fit(rate={r!r} 1/s)")
        ref = cls(a, r, t_start=knots[0], t_end=knots[-1])
        ref.cond = cond
        ref._verify(times, orders, values)
        return ref

    def _verify(self, times, orders, values):
        got = np.array([self.evaluate(t, k, hold=False) for t, k in
                        zip(times, orders, strict=True)])
        err = np.abs(got - values) / self._rate ** orders
        if not np.max(err) <= _fit_tolerance(values, orders, self._rate):
            raise FitError(
                "exponential reference does not meet its conditions to "
                f"{FIT_RTOL:g} relative after the solve (rate={self._rate:g} 1/s, "
                f"condition number {self.cond:.3g}); residuals {(got - values).tolist()}")

    # -- properties ---------------------------------------------------------
    @property
    def coefficients(self) -> np.ndarray:
        """Coefficients ``a_1 … a_N`` [unit of x] rounded to double (reproduce the conditions
        only to ~1e-9 relative; the evaluation uses :attr:`coefficients_extended`)."""
        return self._a.astype(float)

    @property
    def coefficients_extended(self) -> np.ndarray:
        """Coefficients in ``numpy.longdouble`` (what the evaluation uses)."""
        return self._a.copy()

    @property
    def rate(self) -> float:
        """Decay rate r [1/s]."""
        return self._rate

    @property
    def n_terms(self) -> int:
        """Number of terms N."""
        return self._a.size

    @property
    def interval(self) -> tuple[float, float]:
        """``(t_start, t_end)`` [s]: where the exponential sum is used."""
        return (self._t_start, self._t_end)

    @property
    def initial(self) -> float:
        """Position at ``t_start``."""
        return self._x_start

    @property
    def final(self) -> float:
        """Position at ``t_end``, held afterwards."""
        return self._x_end

    # -- evaluation ---------------------------------------------------------
    def _sum(self, t, order):
        t = np.asarray(t, dtype=float)
        return _exp_sum(self._a[None, None], [self._rate], t, order)[0, 0]

    def evaluate(self, t, order=0, hold=True):
        """Position (order 0), rate (1) or acceleration (2) at times ``t``.

        Parameters
        ----------
        t : float or array_like
            Times [s].
        order : {0, 1, 2}
            Derivative order.
        hold : bool, default True
            Hold the end values outside ``[t_start, t_end]`` (zero
            derivatives there); False returns the bare exponential sum.

        Returns
        -------
        float or numpy.ndarray
            Same shape as ``t``.
        """
        t, order = _check_times(t, order)
        out = self._sum(t, order)
        if hold:
            out = _held(out, t, order, self._t_start, self._t_end, self._x_start, self._x_end)
        out = np.asarray(out)
        return out[()] if out.ndim == 0 else out

    __call__ = _Evaluation.position

    def __repr__(self):
        return (f"ExponentialReference(rate={self._rate:g} 1/s, n_terms={self.n_terms}, "
                f"interval=[{self._t_start:g}, {self._t_end:g}] s, "
                f"x: {self._x_start:.6g} -> {self._x_end:.6g})")


# ---------------------------------------------------------------------------
# The references of an arm: one per coordinate of its model
# ---------------------------------------------------------------------------

def _arm_of(arm):
    """The :class:`~armctl.description.ArmModel` of a parameter object, a model or a name."""
    return arm.model if isinstance(arm, ModelParameters) else arm_model(arm)


def _as_state(name, value, arm):
    v = np.asarray(value, dtype=float)
    if v.shape != (len(arm.dofs),):
        units = ", ".join(arm.dof_units.values())
        raise ValueError(f"{name} must have shape ({len(arm.dofs)},) [{units}] for the "
                         f"{arm.name!r} arm {arm.dofs}, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v.tolist()}")
    return v


def _as_rates(rates, arm):
    """Decay rates [1/s], one per coordinate: ``arm.reference_rates`` by default."""
    if rates is None:
        return arm.reference_rates
    n = len(arm.dofs)
    try:
        r = np.broadcast_to(np.asarray(rates, dtype=float), (n,))
    except (TypeError, ValueError):
        raise ValueError(f"rates must be a number or {n} numbers [1/s] (one per coordinate "
                         f"of {arm.dofs}), got {rates!r}") from None
    return tuple(_check_rate(x) for x in r)


def _endpoints(p, z0, model, initial, final):
    _validate.check_model(model)
    z0 = _validate.check_z0(z0)
    _validate.check_params(p, "p")
    if model == "linear":
        eq = equilibrium
    else:
        from .nonlinear import nonlinear_equilibrium as eq
    q0 = eq(p, z0=z0) if initial is None else _as_state("initial", initial, p.model)
    qf = eq(p) if final is None else _as_state("final", final, p.model)
    return q0, qf


@dataclass(frozen=True, eq=False)
class ReferenceTrajectories(_Evaluation):
    """The references of one arm, one per coordinate of its model (``arm.dofs``).

    Attributes
    ----------
    references : tuple of ExponentialReference
        One per coordinate, in ``arm.dofs`` order.
    initial, final : numpy.ndarray, shape (n_dofs,)
        Start and target displacements [m, rad] (absolute, θ from θ̃).
    z0 : float
        Excitation [m] that defined the initial equilibrium (informative
        when ``initial`` was given explicitly).
    model : str
        "linear" (eqs. 3.51/3.52) or "nonlinear" (equilibria of eq. 3.43).
    knots : tuple of float
        Knot times [s].
    arm : armctl.description.ArmModel
        The arm model whose coordinates these are.
    """

    references: tuple
    initial: np.ndarray
    final: np.ndarray
    z0: float
    model: str
    knots: tuple
    arm: object

    @property
    def dofs(self) -> tuple[str, ...]:
        """Coordinate names, in the order of the rows."""
        return self.arm.dofs

    @property
    def rates(self) -> np.ndarray:
        """Decay rates r [1/s], shape (n_dofs,)."""
        return np.array([r.rate for r in self.references])

    @property
    def coefficients(self) -> np.ndarray:
        """Coefficients, shape (n_dofs, N) (rows A, B, C, D, E of eqs. 4.3–4.7)."""
        return np.stack([r.coefficients for r in self.references])

    @property
    def coefficients_extended(self) -> np.ndarray:
        """Coefficients in ``numpy.longdouble``, shape (n_dofs, N) (what the evaluation uses)."""
        return np.stack([r.coefficients_extended for r in self.references])

    @property
    def t_end(self) -> float:
        """Last knot [s]; the references are held afterwards."""
        return float(self.knots[-1])

    def evaluate(self, t, order=0, hold=True) -> np.ndarray:
        """Positions (order 0), rates (1) or accelerations (2), shape ``(n_dofs,) + shape(t)``."""
        return np.stack([r.evaluate(t, order, hold) for r in self.references])

    def plot(self, timepts=None, *, axes=None, dofs=None, label=None, **line_kw):
        """Draw the reference displacements, one axes per DOF ([cm] and [deg]).

        ``timepts`` [s] default 1001 points on ``[0, t_end]``; ``axes`` one per
        DOF of ``dofs`` (default all :attr:`dofs`, a new figure) to overlay
        several references; ``label`` the legend label; ``**line_kw`` go to
        ``Axes.plot`` (an unknown one is a TypeError). Returns the axes.
        """
        import matplotlib.pyplot as plt

        dofs = list(self.dofs) if dofs is None else list(dofs)
        for d in dofs:
            if d not in self.dofs:
                raise ValueError(f"dofs: unknown degree of freedom {d!r}; expected {self.dofs}")
        t = np.linspace(0.0, self.t_end, 1001) if timepts is None else np.asarray(timepts,
                                                                                  float)
        if axes is None:
            _, axes = plt.subplots(len(dofs), 1, figsize=(6.4, 1.8 * len(dofs)), sharex=True,
                                   layout="constrained", squeeze=False)
        axes = np.asarray(axes, dtype=object).ravel()
        if axes.size != len(dofs):
            raise ValueError(f"axes: {axes.size} axes for {len(dofs)} dofs {dofs}")
        q = self.position(t)
        for ax, d in zip(axes, dofs, strict=True):
            k, unit = (np.degrees(1.0), "deg") if self.arm.dof_units[d] == "rad" else (100.0, "cm")
            try:
                ax.plot(t, k * q[self.dofs.index(d)], label=label, **line_kw)
            except AttributeError as exc:
                raise TypeError("ReferenceTrajectories.plot() got an unknown keyword: "
                                f"{exc}") from None
            ax.set_ylabel(f"{d} ref [{unit}]")
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        return axes

    def __getitem__(self, name) -> ExponentialReference:
        """Reference of one degree of freedom by name ("z1" … "theta") or index."""
        if isinstance(name, str):
            if name not in self.dofs:
                raise KeyError(f"unknown degree of freedom {name!r}; expected one of "
                               f"{self.dofs}")
            name = self.dofs.index(name)
        return self.references[name]

    def __len__(self):
        return len(self.references)

    def _rows(self):
        return [[d, a, b, self.arm.dof_units[d], r.rate] for d, r, a, b in
                zip(self.dofs, self.references, self.initial, self.final, strict=True)]

    def _title(self):
        return (f"Reference trajectories ({self.model} equilibria, z0 = {self.z0:g} m, "
                f"knots {list(self.knots)} s)")

    __repr__ = text_repr

    def __str__(self):
        rows = [f"  {d:>5}: {a:+.6f} -> {b:+.6f} [{u}], r = {r:g} 1/s"
                for d, a, b, u, r in self._rows()]
        return "\n".join([self._title()] + rows)

    def to_dict(self) -> dict:
        """Plain-data summary: endpoints, rates and coefficients per DOF (JSON-ready).

        >>> d = reference_trajectories(ArmParameters.thesis(), z0=0.15).to_dict()
        >>> sorted(d)
        ['knots', 'model', 'references', 'z0']
        >>> sorted(d["references"]["theta"])
        ['coefficients', 'final', 'initial', 'rate', 'unit']
        """
        refs = {d: {"initial": float(a), "final": float(b), "rate": float(r), "unit": u,
                    "coefficients": [float(c) for c in ref.coefficients]}
                for (d, a, b, u, r), ref in zip(self._rows(), self.references, strict=True)}
        return jsonable({"model": self.model, "z0": self.z0, "knots": list(self.knots),
                         "references": refs})

    def _repr_html_(self) -> str:
        return html_table(["dof", "initial", "final", "unit", "rate r [1/s]"], self._rows(),
                          caption=self._title(), digits=6)


def reference_trajectories(p, z0=0.15, model="linear", initial=None, final=None, rates=None,
                           knots=THESIS_KNOTS, n_terms=8) -> ReferenceTrajectories:
    """The exponential references of every coordinate, from the z0 equilibrium to the unforced one.

    Parameters
    ----------
    p : parameter object
        Arm parameters (:class:`ArmParameters` for the thesis's arm); the
        coordinates are ``p.model.dofs`` and the endpoints its equilibria
        (unless given explicitly).
    z0 : float, default 0.15
        Excitation [m] under which the arm rests before t = 0.
    model : {"linear", "nonlinear"}
        Which equilibria: ``K⁻¹F`` of the linear model (eqs. 3.51, 3.52) or
        the static solutions of the nonlinear eq. (3.43).
    initial, final : array_like, shape (n_dofs,), optional
        Override the start / target displacements [m, rad] (absolute, θ from
        θ̃), e.g. a patient's measured initial state.
    rates : float or array_like, shape (n_dofs,), optional
        Decay rates r [1/s]; default ``p.model.reference_rates`` (the
        thesis's arm: 1.5 for z1, z2, z3, y1 and 0.5 for θ, eqs. 4.3–4.7).
    knots : sequence of float, default (0, 0.35, 0.65, 1)
        Knot times [s] (section 4.2).
    n_terms : int, default 8
        Terms per exponential.

    Returns
    -------
    ReferenceTrajectories

    Notes
    -----
    Section 4.2: zero initial and final rates, the final displacement imposed
    at 0.35, 0.65 and 1 s.

    Examples
    --------
    >>> refs = reference_trajectories(ArmParameters.thesis(), z0=0.15)
    >>> q = refs.position([0.0, 0.35, 2.0])
    >>> q.shape
    (5, 3)
    >>> bool(np.allclose(q[:, 1], refs.final, atol=1e-9))
    True
    """
    q0, qf = _endpoints(p, z0, model, initial, final)
    rates = _as_rates(rates, p.model)
    refs = tuple(ExponentialReference.fit(a, b, r, knots=knots, n_terms=n_terms)
                 for a, b, r in zip(q0, qf, rates, strict=True))
    return ReferenceTrajectories(references=refs, initial=q0, final=qf, z0=float(z0),
                                 model=model, knots=tuple(float(k) for k in knots),
                                 arm=p.model)


# ---------------------------------------------------------------------------
# Many references at once (Monte Carlo)
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ReferenceStates:
    """References sampled on a time grid: positions, rates and accelerations.

    Returned by :meth:`ReferenceBatch.sample`; :func:`armctl.feedforward_torque`
    accepts them in place of the references (a Monte Carlo chunk evaluates its
    references once).

    Attributes
    ----------
    timepts : numpy.ndarray, shape (nt,)
        Times [s].
    position : numpy.ndarray, shape (n, n_dofs, nt)
        Reference displacements q [m, rad].
    velocity : numpy.ndarray, shape (n, n_dofs, nt)
        Rates q̇ [m/s, rad/s].
    acceleration : numpy.ndarray, shape (n, n_dofs, nt)
        Accelerations q̈ [m/s², rad/s²].
    """

    timepts: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __len__(self):
        return self.position.shape[0]

    def states(self, t=None, hold=True):
        """``(q, q̇, q̈)`` on :attr:`timepts` (``t``, if given, must be those times)."""
        if t is not None:
            t = np.asarray(t, dtype=float)
            if t.shape != self.timepts.shape or not np.array_equal(t, self.timepts):
                raise ValueError("ReferenceStates hold the references on their own timepts "
                                 f"only ({self.timepts.size} times from {self.timepts[0]:g} s);"
                                 " evaluate the ReferenceBatch for other times")
        if not hold:
            raise ValueError("ReferenceStates are sampled with the ends held (hold=True)")
        return self.position, self.velocity, self.acceleration


@dataclass(frozen=True, eq=False)
class ReferenceBatch(_Evaluation):
    """References of many arms at once: coefficients shape (n, d, N), d = ``len(arm.dofs)``.

    Built by :func:`reference_batch`. Evaluation returns arrays of shape
    ``(n, d) + shape(t)``; the references are held beyond the last knot and
    before the first, like :class:`ExponentialReference`.

    Attributes
    ----------
    coefficients_extended : numpy.ndarray of longdouble, shape (n, d, N)
        Coefficients used by the evaluation.
    rates : numpy.ndarray, shape (d,)
        Decay rates r [1/s].
    initial, final : numpy.ndarray, shape (n, d)
        Start and target displacements [m, rad].
    knots : tuple of float
        Knot times [s].
    arm : armctl.description.ArmModel
        The arm model whose coordinates these are.
    unit : numpy.ndarray of longdouble, shape (d, N, 2), or None
        The two unit solutions per reference (:func:`reference_batch`): the
        "constant" (x = 1 at every knot) and the "step" (x0 = 1, xf = 0), so
        that an arm's coefficients are ``xf g_c + (x0 − xf) g_s``.
    linear : numpy.ndarray of bool, shape (n,), or None
        Arms whose coefficients are that combination (all but the rare arms
        that :func:`reference_batch` refits one by one).

    Notes
    -----
    Evaluation takes ``precision``: ``"extended"`` (default) sums in
    ``numpy.longdouble``; ``"double"``, the fast path of large batches, is
    ``xf · c(t) + (x0 − xf) · s(t)`` for the arms of :attr:`linear`, with the
    unit curves ``c, s`` (:meth:`unit_curves`) summed once per call in
    extended precision: a few ulps of ``|xf| + |x0 − xf|`` (tested to 1e-12 m
    against the extended sum); the other arms by one BLAS product per arm and
    rate (~``1e-16 · max|a_n|``). An arm's values do not depend on the batch
    size; :func:`armctl.kernels.reference_torques` computes the same expression.
    """

    coefficients_extended: np.ndarray
    rates: np.ndarray
    initial: np.ndarray
    final: np.ndarray
    knots: tuple
    arm: object
    unit: np.ndarray | None = None
    linear: np.ndarray | None = None

    @property
    def coefficients(self) -> np.ndarray:
        """Coefficients rounded to double precision, shape (n, d, N)."""
        return self.coefficients_extended.astype(float)

    def __len__(self):
        return self.coefficients_extended.shape[0]

    def evaluate(self, t, order=0, hold=True, precision="extended") -> np.ndarray:
        """Positions (order 0), rates (1) or accelerations (2), shape ``(n, d) + shape(t)``.

        ``t`` [s]; ``hold`` the ends outside the knots (module docstring);
        ``precision`` "extended" or "double" (class Notes).
        """
        t, order = _check_times(t, order, precision)
        fast = precision == "double" and self.linear is not None and self.linear.any()
        if fast and self.linear.all():
            return _unit_combination(self.final, self.initial - self.final,
                                     self.unit_curves(t, order, hold))
        out = _exp_sum(self.coefficients_extended, self.rates, t, order, precision)
        if hold:
            out = _held(out, t, order, self.knots[0], self.knots[-1], self.initial,
                        self.final)
        if fast:
            rows = self.linear
            out[rows] = _unit_combination(self.final[rows],
                                          self.initial[rows] - self.final[rows],
                                          self.unit_curves(t, order, hold))
        return out

    def unit_curves(self, t, order=0, hold=True) -> np.ndarray:
        """The unit curves ``c(t)``, ``s(t)`` of the class Notes, shape ``(2, d) + shape(t)``.

        Summed in extended precision and rounded [-, 1/s, 1/s²]; with ``hold``
        held like references from 1 to 1 (``c``) and from 1 to 0 (``s``), so
        that ``xf · c + (x0 − xf) · s`` is the held reference.
        """
        if self.unit is None:
            raise ValueError("this ReferenceBatch has no unit solutions (it was not built by "
                             "reference_batch)")
        t, order = _check_times(t, order)
        unit = np.moveaxis(self.unit, 2, 0)                       # (2, d, N)
        out = _exp_sum(unit, self.rates, t, order, "extended")
        if hold:
            d = unit.shape[1]
            out = _held(out, t, order, self.knots[0], self.knots[-1], np.ones((2, d)),
                        np.array([np.ones(d), np.zeros(d)]))
        return out

    def sample(self, timepts, precision="double") -> ReferenceStates:
        """The held references on the time grid ``timepts`` (1-D, increasing) [s], evaluated
        once (the Monte Carlo's ``precision="double"``): :class:`ReferenceStates`."""
        t = _validate.check_times(timepts, min_size=1)
        q, qd, qdd = self.states(t, True, precision)
        return ReferenceStates(timepts=t, position=q, velocity=qd, acceleration=qdd)

    def __getitem__(self, i) -> ReferenceTrajectories:
        """The references of arm ``i`` as :class:`ReferenceTrajectories`."""
        refs = tuple(ExponentialReference(a, r, t_start=self.knots[0], t_end=self.knots[-1])
                     for a, r in zip(self.coefficients_extended[i], self.rates, strict=True))
        return ReferenceTrajectories(references=refs, initial=self.initial[i].copy(),
                                     final=self.final[i].copy(), z0=float("nan"),
                                     model="batch", knots=self.knots, arm=self.arm)


def reference_batch(initial, final, rates=None, knots=THESIS_KNOTS, n_terms=8, *,
                    arm="thesis") -> ReferenceBatch:
    """Fit the references of many arms in one vectorised step.

    Parameters
    ----------
    initial, final : array_like, shape (n, d) or (d,)
        Start and target displacements [m, rad] of each arm, one column per
        coordinate of ``arm`` (a single row broadcasts against the other).
    rates : float or array_like, shape (d,), optional
        Decay rates r [1/s]; default ``arm.reference_rates`` (the thesis's
        arm: (1.5, 1.5, 1.5, 1.5, 0.5)).
    knots : sequence of float, default (0, 0.35, 0.65, 1)
        Knot times [s].
    n_terms : int, default 8
        Terms per exponential.
    arm : str, ArmModel or parameter object, default "thesis"
        The arm model (``p.model``) whose coordinates the columns are.

    Returns
    -------
    ReferenceBatch

    Notes
    -----
    The fit is linear in the data: with zero end rates the coefficients are
    ``xf g_c + (x0 − xf) g_s`` with two unit solutions per rate (constant and
    step), solved once (and cached) in extended precision with the same
    refined solver as :meth:`ExponentialReference.fit`; every fit's
    conditions are then checked to :data:`FIT_RTOL`.

    Examples
    --------
    >>> from armctl.model import equilibrium
    >>> p = ArmParameters.thesis()
    >>> q0 = np.stack([equilibrium(p, z0=z) for z in (0.05, 0.15, 0.25)])
    >>> batch = reference_batch(q0, equilibrium(p))
    >>> batch.position(np.linspace(0, 1, 11)).shape
    (3, 5, 11)
    """
    arm = _arm_of(arm)
    n_terms = _check_n_terms(n_terms)
    knots = _check_knots(knots, n_terms, None)
    rates = np.array(_as_rates(rates, arm))
    d_arm = len(arm.dofs)
    q0 = np.atleast_2d(np.asarray(initial, dtype=float))
    qf = np.atleast_2d(np.asarray(final, dtype=float))
    try:
        q0, qf = np.broadcast_arrays(q0, qf)
    except ValueError:
        raise ValueError(f"initial and final must broadcast to (n, {d_arm}), got shapes "
                         f"{q0.shape} and {qf.shape}") from None
    if q0.ndim != 2 or q0.shape[1] != d_arm:
        raise ValueError(f"initial and final must have shape (n, {d_arm}), got {q0.shape} "
                         f"(the {arm.name!r} arm's coordinates {arm.dofs})")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(qf))):
        raise ValueError("initial and final must be finite")
    coef = np.empty(q0.shape + (n_terms,), dtype=np.longdouble)
    unit = np.empty((d_arm, n_terms, 2), dtype=np.longdouble)
    linear = np.ones(q0.shape[0], dtype=bool)
    times, orders = _knot_conditions(knots)
    for d in range(d_arm):
        r = float(rates[d])
        G, _ = _unit_gain(r, knots, n_terms)
        unit[d] = G[:, :2]
        x0 = q0[:, d, None].astype(np.longdouble)
        xf = qf[:, d, None].astype(np.longdouble)
        coef[:, d] = xf * G[:, 0] + (x0 - xf) * G[:, 1]
        # Verify every fit at the knots (positions and rates).
        A = np.stack([_basis(r, t, n_terms, k, np.longdouble)
                      for t, k in zip(times, orders, strict=True)])
        got = (coef[:, d] @ A.T).astype(float)                    # (n, 2K)
        want = np.where(orders == 0, qf[:, d, None], 0.0)
        want[:, 0] = q0[:, d]
        err = np.abs(got - want) / r ** orders
        tol = FIT_RTOL * np.maximum(np.max(np.abs(want), axis=1), 1e-300)
        for i in np.flatnonzero(np.max(err, axis=1) > tol):
            # Rare: refit individually (raises FitError if impossible).
            coef[i, d] = ExponentialReference.fit(q0[i, d], qf[i, d], r, knots=knots,
                                                  n_terms=n_terms).coefficients_extended
            linear[i] = False
    unit.setflags(write=False)
    return ReferenceBatch(coefficients_extended=coef, rates=rates, initial=q0.copy(),
                          final=qf.copy(), knots=knots, arm=arm, unit=unit, linear=linear)
