"""An arm model written once, as data: coordinates, parameters, inputs and energies.

An :class:`ArmDescription` holds what chapter 3 of the thesis writes down for
the arm: the generalized coordinates (eq. 3.1), the parameters with their
units and defaults, the actuated coordinate, and the energies — kinetic
(eq. 3.8), potential (eq. 3.20), dissipation (eq. 3.31) — and any further
generalized forces, as functions that build sympy expressions from sympy
symbols. :mod:`armctl.derive` turns a description into the equations of motion
(Euler–Lagrange, eq. 3.32) and generates their numeric code into
``armctl/_generated/<name>.py``; :class:`ArmModel` joins a description, its
generated module and its parameter class, and is what the analyses read
(``p.model``). The registry of models is :func:`armctl.arm_model`.

The energy functions take four mappings of sympy symbols: ``q`` and ``qd``
(coordinate name → position, rate), ``p`` (parameter name → value) and ``u``
(``"z0"``, ``"dz0"``: the base excitation and its rate), and return one sympy
expression; ``forces`` returns ``{coordinate: generalized force}``. The
torque ``T`` enters the actuated coordinate's row by itself. sympy is
imported only by the functions that build expressions (at generation time),
never by ``import armctl``.
"""

from __future__ import annotations

import importlib
import math
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Coordinate",
    "Parameter",
    "DecadeBounds",
    "MassFractionBounds",
    "ArmDescription",
    "ArmModel",
    "INPUTS",
    "INPUT_UNITS",
]

#: Inputs of every arm: torque on the actuated coordinate [N·m], base
#: excitation at the hand [m] and its rate [m/s].
INPUTS: tuple[str, ...] = ("T", "z0", "dz0")
#: Unit of each input.
INPUT_UNITS: dict[str, str] = {"T": "N·m", "z0": "m", "dz0": "m/s"}

_RATE_UNITS = {"m": "m/s", "rad": "rad/s"}
# The ufuncs the generated code calls, as math functions (ArmModel.scalar).
_MATH_UFUNCS = types.SimpleNamespace(sin=math.sin, cos=math.cos)


@dataclass(frozen=True)
class Coordinate:
    """One generalized coordinate.

    Attributes
    ----------
    name : str
        Identifier (state name; its rate is ``<name>_dot``).
    unit : str
        "m" or "rad".
    description : str
        One line: what it measures.
    reference_rate : float
        Decay rate r [1/s] of the coordinate's exponential reference
        ``Σ a_n exp(−r n t)`` (eqs. 4.3–4.7; :func:`armctl.reference_trajectories`).
    """

    name: str
    unit: str
    description: str
    reference_rate: float

    @property
    def rate_unit(self) -> str:
        """Unit of the rate ("m/s", "rad/s")."""
        return _RATE_UNITS.get(self.unit, f"{self.unit}/s")


@dataclass(frozen=True)
class DecadeBounds:
    """Optimiser bounds ``(v / factor, v · factor)`` about the reference value v.

    The rule of the springs and dampers (:func:`armctl.optimize.design_bounds`:
    the thesis gives no ranges; one decade either side of Table 5.2).
    """

    factor: float = 10.0

    def __call__(self, value: float) -> tuple[float, float]:
        return (value / self.factor, value * self.factor)


@dataclass(frozen=True)
class MassFractionBounds:
    """Optimiser bounds ``fraction · (40, 110) kg``: a segment of a 40–110 kg adult.

    Winter's (2009) segment mass fractions (hand 0.006, forearm 0.016, upper
    arm 0.028 of body mass).
    """

    fraction: float
    body_mass: tuple[float, float] = (40.0, 110.0)

    def __call__(self, value: float) -> tuple[float, float]:
        return (self.fraction * self.body_mass[0], self.fraction * self.body_mass[1])


@dataclass(frozen=True)
class Parameter:
    """One model parameter.

    Attributes
    ----------
    name : str
        Identifier (field of the parameter object, symbol of the equations).
    unit : str
        SI unit ("kg", "N/m", "N·s/m", "rad", ...).
    default : float
        Default value (where it comes from: see the arm's module).
    description : str
        One line.
    design : bool
        True for a design parameter (optimised, required by the parameter
        object's constructor); False for a constant (a field with a default).
    bounds : callable or None
        ``bounds(reference_value) -> (lower, upper)``: the optimiser's default
        range of a design parameter (:class:`DecadeBounds`,
        :class:`MassFractionBounds`).
    angle : bool
        True for an angle in (−π/2, π/2) [rad]; otherwise the value must be
        finite and positive.
    patient : bool
        True for a constant that differs between patients (L, Lg, J): scaled,
        with the design parameters, in the Monte Carlo and the sensitivity
        analysis (:attr:`ArmModel.scaled_parameters`).
    """

    name: str
    unit: str
    default: float
    description: str
    design: bool = False
    bounds: Callable[[float], tuple[float, float]] | None = None
    angle: bool = False
    patient: bool = False

    def check(self, value: float) -> float:
        """``value`` if valid for this parameter, else a ValueError naming it and its unit."""
        if self.angle:
            if not (math.isfinite(value) and -math.pi / 2 < value < math.pi / 2):
                raise ValueError(f"{self.name} must be finite and in (-pi/2, pi/2) "
                                 f"[{self.unit}], got {value!r}")
        elif not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{self.name} must be finite and > 0 [{self.unit}], got {value!r}")
        return value


@dataclass(frozen=True)
class ArmDescription:
    """An arm model as data (see the module docstring for the energy functions).

    Attributes
    ----------
    name : str
        Registry name ("thesis", "arm6"); also the generated module's name.
    title : str
        One line for tables and reports.
    coordinates : tuple of Coordinate
        Generalized coordinates q, in state order.
    parameters : tuple of Parameter
        Parameters, in the order of the parameter vector (:meth:`ArmModel.pack`).
    actuated : str
        Name of the coordinate the torque T acts on.
    kinetic, potential, dissipation : callable
        ``f(q, qd, p, u) -> sympy expression``: eqs. (3.8), (3.20), (3.31).
    forces : callable or None
        ``f(q, qd, p, u) -> {coordinate: expression}``: generalized forces
        other than T (none for the thesis's arm).
    design_order : tuple of str or None
        Order of the design vector (:meth:`ArmModel.design`; the thesis's:
        Table 5.2's); None for the design parameters in description order.
    """

    name: str
    title: str
    coordinates: tuple[Coordinate, ...]
    parameters: tuple[Parameter, ...]
    actuated: str
    kinetic: Callable
    potential: Callable
    dissipation: Callable
    forces: Callable | None = None
    design_order: tuple[str, ...] | None = None

    def __post_init__(self):
        design = sorted(p.name for p in self.parameters if p.design)
        if self.design_order is not None and sorted(self.design_order) != design:
            raise ValueError(f"design_order of {self.name!r} must order the design "
                             f"parameters {design}, got {self.design_order}")
        names = [c.name for c in self.coordinates]
        if self.actuated not in names:
            raise ValueError(f"actuated must be one of the coordinates {names}, "
                             f"got {self.actuated!r}")
        every = names + [p.name for p in self.parameters] + list(INPUTS)
        doubled = sorted({n for n in every if every.count(n) > 1})
        if doubled:
            raise ValueError(f"names used twice in the description {self.name!r}: {doubled}")


@dataclass(frozen=True, eq=False)
class ArmModel:
    """A described arm with its generated equations and its parameter class.

    Get one with :func:`armctl.arm_model`; every parameter object carries its
    own (``p.model``).

    Attributes
    ----------
    description : ArmDescription
        The model as data.
    parameter_class : str
        ``"module:Class"`` of its parameter class (imported on first use).
    """

    description: ArmDescription
    parameter_class: str
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # -- names ------------------------------------------------------------
    @property
    def name(self) -> str:
        """Registry name ("thesis", "arm6")."""
        return self.description.name

    @property
    def dofs(self) -> tuple[str, ...]:
        """Names of the generalized coordinates, in state order."""
        return tuple(c.name for c in self.description.coordinates)

    @property
    def states(self) -> tuple[str, ...]:
        """State names of the first-order system: positions, then ``<name>_dot`` rates."""
        return self.dofs + tuple(f"{d}_dot" for d in self.dofs)

    @property
    def units(self) -> dict[str, str]:
        """Unit of every state ("m", "rad", "m/s", "rad/s")."""
        coords = self.description.coordinates
        return {**{c.name: c.unit for c in coords},
                **{f"{c.name}_dot": c.rate_unit for c in coords}}

    @property
    def dof_units(self) -> dict[str, str]:
        """Unit of every coordinate."""
        return {c.name: c.unit for c in self.description.coordinates}

    @property
    def actuated(self) -> str:
        """Name of the actuated coordinate (the one T acts on)."""
        return self.description.actuated

    @property
    def actuated_index(self) -> int:
        """Position of the actuated coordinate in :attr:`dofs`."""
        return self.dofs.index(self.actuated)

    @property
    def inputs(self) -> tuple[str, ...]:
        """Input names ``("T", "z0", "dz0")``."""
        return INPUTS

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """The parameters, in parameter-vector order."""
        return self.description.parameters

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of :attr:`parameters`."""
        return tuple(p.name for p in self.description.parameters)

    @property
    def design(self) -> tuple[str, ...]:
        """Names of the design parameters, in design-vector order."""
        d = self.description
        return d.design_order or tuple(p.name for p in d.parameters if p.design)

    @property
    def scaled_parameters(self) -> tuple[str, ...]:
        """Parameters that differ between patients: :attr:`design`, then ``patient`` constants."""
        return self.design + tuple(p.name for p in self.description.parameters
                                   if p.patient and not p.design)

    @property
    def reference_rates(self) -> tuple[float, ...]:
        """Decay rate r [1/s] of each coordinate's reference, in :attr:`dofs` order."""
        return tuple(c.reference_rate for c in self.description.coordinates)

    def parameter(self, name: str) -> Parameter:
        """The :class:`Parameter` called ``name`` (ValueError naming the known ones)."""
        for p in self.description.parameters:
            if p.name == name:
                return p
        raise ValueError(f"model {self.name!r} has no parameter {name!r}; "
                         f"known: {list(self.parameter_names)}")

    def design_bounds(self, reference=None) -> dict[str, tuple[float, float]]:
        """The optimiser's default ``{name: (lower, upper)}`` of every design parameter.

        Each parameter's bounds rule applied to its value in ``reference``
        (a parameter object; default :meth:`defaults`), in :attr:`design` order.
        """
        ref = self.defaults() if reference is None else reference
        return {n: self.parameter(n).bounds(getattr(ref, n)) for n in self.design}

    # -- parameters ---------------------------------------------------------
    @property
    def parameters_type(self) -> type:
        """The model's frozen parameter class (``ArmParameters`` for "thesis")."""
        if "type" not in self._cache:
            module, _, cls = self.parameter_class.partition(":")
            self._cache["type"] = getattr(importlib.import_module(module), cls)
        return self._cache["type"]

    def defaults(self):
        """The parameter object with every parameter at its default."""
        return self.parameters_type(**{p.name: p.default for p in self.description.parameters})

    def pack(self, params) -> np.ndarray:
        """Parameter vector ``P`` in :attr:`parameter_names` order.

        Parameters
        ----------
        params : parameter object or mapping
            Values by name; mapping values may be arrays (a batch of arms),
            which are broadcast against each other.

        Returns
        -------
        numpy.ndarray, shape (n_parameters,) + batch shape
            ``P[k]`` is parameter k (a float, or an array over the batch).
        """
        if not isinstance(params, Mapping):
            params = params.to_dict()
        try:
            values = [np.asarray(params[n], dtype=float) for n in self.parameter_names]
        except KeyError as exc:
            raise ValueError(f"parameters of model {self.name!r} miss {exc.args[0]!r}") from None
        shape = np.broadcast_shapes(*(v.shape for v in values))
        out = np.empty((len(values),) + shape)
        for k, v in enumerate(values):
            out[k] = v
        return out

    # -- equations ----------------------------------------------------------
    @property
    def equations(self):
        """The generated module ``armctl._generated.<name>`` (numpy ufuncs; batched)."""
        if "equations" not in self._cache:
            self._cache["equations"] = importlib.import_module(
                f"armctl._generated.{self.name}")
        return self._cache["equations"]

    def compiled(self, function: str):
        """The generated ``function`` compiled by ``numba.njit`` (one patient), or None.

        One source: the numpy function of :attr:`equations`, compiled
        (``cache=True``, ``inline="always"``) when numba is importable. None
        without numba (callers then use the numpy function).
        """
        key = ("numba", function)
        if key not in self._cache:
            try:
                import numba
            except ImportError:
                self._cache[key] = None
            else:
                self._cache[key] = numba.njit(cache=True, error_model="numpy", nogil=True,
                                              inline="always")(
                    getattr(self.equations, function))
        return self._cache[key]

    def scalar(self, function: str):
        """The generated ``function`` for one patient in plain Python floats.

        The same code object as :attr:`equations`' function, run with
        ``math.sin``/``math.cos`` in place of numpy's ufuncs: on Python floats it
        never creates numpy scalars (about three times faster for one arm).
        """
        key = ("scalar", function)
        if key not in self._cache:
            fn = getattr(self.equations, function)
            scope = {**fn.__globals__, "np": _MATH_UFUNCS}
            self._cache[key] = types.FunctionType(fn.__code__, scope, fn.__name__)
        return self._cache[key]

    def __repr__(self):
        return (f"ArmModel({self.name!r}: {self.description.title}; dofs {self.dofs}, "
                f"{len(self.parameters)} parameters, actuated {self.actuated!r})")
