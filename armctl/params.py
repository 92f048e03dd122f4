"""Parameters of the five-degree-of-freedom arm model.

The fifteen design parameters (masses, springs, dampers) are those optimised in
the thesis (Table 5.2); the constants L, Lg, J, the nominal upper-arm angle and
gravity come from its list of symbols.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import ClassVar

import numpy as np

from ._io import atomic_open, read_toml
from ._validate import real_float
from .thesis import SYMBOL_CONSTANTS, TABLE_5_2

__all__ = ["ArmParameters", "DESIGN_PARAMETERS", "PARAMETER_UNITS", "PARAMETER_DESCRIPTIONS"]

#: The fifteen design parameters, in the order of Table 5.2.
DESIGN_PARAMETERS: tuple[str, ...] = (
    "k1", "k2", "k3", "k4", "k5", "kt",
    "c1", "c2", "c3", "c4", "c5", "ct",
    "m1", "m2", "m3",
)

#: Unit of every field of :class:`ArmParameters` (SI; angles in radians).
PARAMETER_UNITS: dict[str, str] = {
    "m1": "kg", "m2": "kg", "m3": "kg",
    "k1": "N/m", "k2": "N/m", "k3": "N/m", "k4": "N/m", "k5": "N/m",
    "kt": "N·m/rad",
    "c1": "N·s/m", "c2": "N·s/m", "c3": "N·s/m", "c4": "N·s/m", "c5": "N·s/m",
    "ct": "N·m·s/rad",
    "L": "m", "Lg": "m", "J": "kg·m²", "theta_nom": "rad", "g": "m/s²",
}

#: One-line description of every field of :class:`ArmParameters`.
PARAMETER_DESCRIPTIONS: dict[str, str] = {
    "m1": "hand mass", "m2": "forearm mass", "m3": "upper-arm (elbow) mass",
    "k1": "hand spring", "k2": "hand-forearm spring", "k3": "forearm-elbow spring",
    "k4": "horizontal shoulder spring", "k5": "vertical shoulder spring",
    "kt": "torsional elbow spring",
    "c1": "hand damper", "c2": "hand-forearm damper", "c3": "forearm-elbow damper",
    "c4": "horizontal shoulder damper", "c5": "vertical shoulder damper",
    "ct": "torsional elbow damper",
    "L": "upper-arm length", "Lg": "elbow to upper-arm centre of gravity",
    "J": "rotational inertia of the elbow joint system",
    "theta_nom": "nominal upper-arm angle", "g": "gravitational acceleration",
}

# Table 5.2 of the thesis: optimal parameter values (armctl.thesis.TABLE_5_2).
_TABLE_5_2: dict[str, float] = dict(TABLE_5_2)

_L_THESIS = SYMBOL_CONSTANTS["L"]


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of the arm model (SI units, radians).

    Parameters
    ----------
    m1, m2, m3 : float
        Hand, forearm and upper-arm masses [kg].
    k1, k2, k3, k4, k5 : float
        Translational spring stiffnesses [N/m].
    kt : float
        Torsional elbow stiffness [N·m/rad].
    c1, c2, c3, c4, c5 : float
        Translational damping coefficients [N·s/m].
    ct : float
        Torsional elbow damping [N·m·s/rad].
    L : float, default 0.29
        Upper-arm length [m] (list of symbols).
    Lg : float, default 0.44·0.29
        Distance from the elbow to the upper-arm centre of gravity [m]
        (list of symbols: 0.44 L).
    J : float, default 0.0149
        Rotational inertia of the elbow joint system [kg·m²] (list of symbols).
    theta_nom : float, default 10°
        Nominal upper-arm angle θ̃, the linearization point [rad].
    g : float, default 9.81
        Gravitational acceleration [m/s²].

    Raises
    ------
    ValueError
        If a mass, stiffness, damping, length, J or g is not finite and
        positive, or ``theta_nom`` is outside (−π/2, π/2). The message names
        the parameter and its value.

    Notes
    -----
    The instance is immutable; derive variants with :meth:`replace`.
    :meth:`to_dict` gives the ``params`` mapping that python-control passes
    to the update function of :func:`armctl.nonlinear_system`.

    Examples
    --------
    >>> p = ArmParameters.thesis()
    >>> round(p.k1, 2), round(p.Lg, 4)
    (27516.89, 0.1276)
    >>> p.replace(m1=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: m1 must be finite and > 0 [kg], got -1.0
    """

    m1: float
    m2: float
    m3: float
    k1: float
    k2: float
    k3: float
    k4: float
    k5: float
    kt: float
    c1: float
    c2: float
    c3: float
    c4: float
    c5: float
    ct: float
    L: float = _L_THESIS
    Lg: float = SYMBOL_CONSTANTS["Lg"]
    J: float = SYMBOL_CONSTANTS["J"]
    theta_nom: float = field(default=SYMBOL_CONSTANTS["theta_nom"])
    g: float = SYMBOL_CONSTANTS["g"]

    #: Names of the fifteen design parameters in Table 5.2's order.
    DESIGN: ClassVar[tuple[str, ...]] = DESIGN_PARAMETERS
    #: Units of every field.
    UNITS: ClassVar[dict[str, str]] = PARAMETER_UNITS

    def __post_init__(self):
        for f in fields(self):
            value = real_float(f.name, getattr(self, f.name), PARAMETER_UNITS[f.name])
            object.__setattr__(self, f.name, value)
            if f.name == "theta_nom":
                if not (math.isfinite(value) and -math.pi / 2 < value < math.pi / 2):
                    raise ValueError(
                        f"theta_nom must be finite and in (-pi/2, pi/2) [rad], got {value!r}")
            elif not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f"{f.name} must be finite and > 0 [{PARAMETER_UNITS[f.name]}], "
                    f"got {value!r}")

    # -- constructors -----------------------------------------------------
    @classmethod
    def thesis(cls) -> ArmParameters:
        """Table 5.2's optimal parameters with the list-of-symbols constants."""
        return cls(**_TABLE_5_2)

    @classmethod
    def from_dict(cls, d: Mapping[str, float]) -> ArmParameters:
        """Build from a mapping of field names to values.

        Missing constants take their defaults.

        Raises
        ------
        TypeError
            If ``d`` is not a mapping (naming its type).
        ValueError
            Naming the key: an unknown key, a missing design parameter, a
            value that is not a finite positive number.
        """
        if not isinstance(d, Mapping):
            raise TypeError(f"parameters must be a mapping of names to values, "
                            f"got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(str(k) for k in set(d) - known)
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; known: {sorted(known)}")
        missing = [name for name in DESIGN_PARAMETERS if name not in d]
        if missing:
            raise ValueError(f"missing design parameter(s) {missing}")
        return cls(**{k: d[k] for k in d})

    @classmethod
    def from_design_vector(cls, x, base: ArmParameters | None = None) -> ArmParameters:
        """Build from the 15 design values in :attr:`DESIGN` order.

        The constants (L, Lg, J, θ̃, g) come from ``base`` (Table 5.2's
        defaults when ``base`` is None).

        Raises
        ------
        TypeError
            If ``base`` is not None or ArmParameters.
        ValueError
            If ``x`` is not 15 real numbers, or a value is not finite and
            positive (naming the parameter).
        """
        if base is not None and not isinstance(base, ArmParameters):
            raise TypeError(f"base must be ArmParameters or None, got {type(base).__name__}")
        try:
            x = np.asarray(x, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"x must be {len(DESIGN_PARAMETERS)} real numbers in the order "
                             f"{DESIGN_PARAMETERS}, got {_short(x)}") from None
        if x.size != len(DESIGN_PARAMETERS):
            raise ValueError(f"x: expected {len(DESIGN_PARAMETERS)} design values, "
                             f"got {x.size}")
        base = cls.thesis() if base is None else base
        return base.replace(**dict(zip(DESIGN_PARAMETERS, x.tolist(), strict=True)))

    @classmethod
    def load(cls, path) -> ArmParameters:
        """Read parameters from a TOML file written by :meth:`save`.

        The file holds ``name = value`` pairs in SI units (radians), either at
        the top level or under a ``[parameters]`` table (then nothing else may
        stand at the top level).

        Raises
        ------
        ValueError
            Naming the file: an empty path, a file that is not UTF-8 TOML,
            keys outside ``[parameters]`` or unknown ones, a missing design
            parameter, a bad value.
        OSError
            If the file cannot be read (the message names it).
        """
        if isinstance(path, str) and not path.strip():
            raise ValueError("parameter file path is empty")
        path = Path(path)
        data = read_toml(path, str(path))
        if "parameters" in data:
            if not isinstance(data["parameters"], dict):
                raise ValueError(f"{path}: 'parameters' must be a table [parameters], "
                                 f"got {type(data['parameters']).__name__}")
            extra = sorted(k for k in data if k != "parameters")
            if extra:
                raise ValueError(f"{path}: unknown top-level key(s) {extra} outside "
                                 "[parameters]; put parameters inside the table")
            data = data["parameters"]
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from None

    # -- views ------------------------------------------------------------
    def replace(self, **changes) -> ArmParameters:
        """Return a copy with some fields changed (validated again)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise TypeError(f"unknown parameter(s) {unknown}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """All fields as a ``{name: value}`` dict (SI units, radians)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def design_vector(self) -> np.ndarray:
        """The 15 design values in :attr:`DESIGN` (Table 5.2) order."""
        return np.array([getattr(self, name) for name in DESIGN_PARAMETERS])

    def save(self, path) -> None:
        """Write the parameters as TOML (exact round trip with :meth:`load`).

        Floats are written with ``repr``, which round-trips exactly.
        """
        path = Path(path)
        lines = ["# armctl arm parameters, SI units (angles in rad)", "[parameters]"]
        for f in fields(self):
            value = getattr(self, f.name)
            lines.append(f"{f.name} = {value!r}  # [{PARAMETER_UNITS[f.name]}] "
                         f"{PARAMETER_DESCRIPTIONS[f.name]}")
        with atomic_open(path, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")

    def _rows(self):
        rows = []
        for f in fields(self):
            value = getattr(self, f.name)
            shown = f"{value:.10g}"
            if f.name == "theta_nom":
                shown += f" ({math.degrees(value):.4g}°)"
            rows.append([f.name, shown, PARAMETER_UNITS[f.name], PARAMETER_DESCRIPTIONS[f.name]])
        return rows

    def describe(self) -> str:
        """A table of the parameters with units and descriptions."""
        return "\n".join(f"{name:>9} = {shown:<22} {'[' + unit + ']':<12} {text}"
                         for name, shown, unit, text in self._rows())

    def _repr_html_(self) -> str:
        """The :meth:`describe` table as HTML (Jupyter)."""
        from ._display import html_table

        rows = [[f.name, getattr(self, f.name), PARAMETER_UNITS[f.name],
                 PARAMETER_DESCRIPTIONS[f.name]] for f in fields(self)]
        return html_table(("parameter", "value", "unit", "description"), rows,
                          caption="Arm parameters (SI units, angles in rad)", digits=10)
