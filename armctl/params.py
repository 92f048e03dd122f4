"""Parameter objects of the arm models: frozen dataclasses built from the descriptions.

:class:`ArmParameters` holds the thesis's arm (the fifteen design parameters
of Table 5.2 and the list of symbols' constants L, Lg, J, θ̃, g); another
model's class (``armctl.arms.arm6.Arm6Parameters``) is built the same way by
:func:`parameter_class` from its :class:`~armctl.description.ArmDescription`:
fields, units, descriptions, defaults and validation all come from the
description. Every parameter object has ``.model`` (its
:class:`~armctl.description.ArmModel`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import field, fields
from pathlib import Path
from typing import ClassVar

import numpy as np

from ._io import atomic_open, read_toml
from ._validate import real_float
from .arms import arm_model
from .arms.thesis import DESCRIPTION as _THESIS

__all__ = ["ArmParameters", "ModelParameters", "parameter_class", "load_parameters",
           "DESIGN_PARAMETERS", "PARAMETER_UNITS", "PARAMETER_DESCRIPTIONS"]

#: The thesis's fifteen design parameters, in the order of Table 5.2.
DESIGN_PARAMETERS: tuple[str, ...] = _THESIS.design_order

#: Unit of every field of :class:`ArmParameters` (SI; angles in radians).
PARAMETER_UNITS: dict[str, str] = {p.name: p.unit for p in _THESIS.parameters}

#: One-line description of every field of :class:`ArmParameters`.
PARAMETER_DESCRIPTIONS: dict[str, str] = {p.name: p.description for p in _THESIS.parameters}


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class ModelParameters:
    """Methods shared by the parameter classes of every arm model.

    A subclass is a frozen dataclass made by :func:`parameter_class`; its
    class attributes ``MODEL`` (the registry name), ``DESIGN`` (design names
    in design-vector order) and ``UNITS`` come from the description.
    """

    MODEL: ClassVar[str]
    DESIGN: ClassVar[tuple[str, ...]]
    UNITS: ClassVar[dict[str, str]]

    def __post_init__(self):
        model = self.model
        for f in fields(self):
            value = real_float(f.name, getattr(self, f.name), self.UNITS[f.name])
            object.__setattr__(self, f.name, model.parameter(f.name).check(value))

    @property
    def model(self):
        """The :class:`~armctl.description.ArmModel` these parameters belong to."""
        return arm_model(self.MODEL)

    # -- constructors -----------------------------------------------------
    @classmethod
    def thesis(cls):
        """Table 5.2's optimal parameters with the list-of-symbols constants (the defaults)."""
        return arm_model(cls.MODEL).defaults()

    @classmethod
    def from_dict(cls, d: Mapping[str, float]):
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
        missing = [name for name in cls.DESIGN if name not in d]
        if missing:
            raise ValueError(f"missing design parameter(s) {missing}")
        return cls(**{k: d[k] for k in d})

    @classmethod
    def from_design_vector(cls, x, base=None):
        """Build from the design values in :attr:`DESIGN` order.

        The constants (L, Lg, J, θ̃, g) come from ``base`` (the model's
        defaults, Table 5.2's for the thesis, when ``base`` is None).

        Raises
        ------
        TypeError
            If ``base`` is not None or of this class.
        ValueError
            If ``x`` is not one real number per design parameter, or a value
            is not finite and positive (naming the parameter).
        """
        if base is not None and not isinstance(base, cls):
            raise TypeError(f"base must be {cls.__name__} or None, got {type(base).__name__}")
        n = len(cls.DESIGN)
        try:
            x = np.asarray(x, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"x must be {n} real numbers in the order "
                             f"{cls.DESIGN}, got {_short(x)}") from None
        if x.size != n:
            raise ValueError(f"x: expected {n} design values, got {x.size}")
        base = cls.thesis() if base is None else base
        return base.replace(**dict(zip(cls.DESIGN, x.tolist(), strict=True)))

    @classmethod
    def load(cls, path):
        """Read parameters from a TOML file written by :meth:`save`.

        The file holds ``name = value`` pairs in SI units (radians), either at
        the top level or under a ``[parameters]`` table (then only
        ``model = "<name>"`` may stand beside it, choosing the parameter class:
        the result is that model's class whichever class ``load`` is called
        on; without it, this class).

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
            extra = sorted(k for k in data if k not in ("parameters", "model"))
            if extra:
                raise ValueError(f"{path}: unknown top-level key(s) {extra} outside "
                                 "[parameters]; put parameters inside the table")
            if "model" in data:
                try:
                    cls = arm_model(data["model"]).parameters_type
                except ValueError as exc:
                    raise ValueError(f"{path}: model: {exc}") from None
            data = data["parameters"]
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from None

    # -- views ------------------------------------------------------------
    def replace(self, **changes):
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
        """The design values in :attr:`DESIGN` order (the thesis's: Table 5.2's)."""
        return np.array([getattr(self, name) for name in self.DESIGN])

    def save(self, path) -> None:
        """Write the parameters as TOML (exact round trip with :meth:`load`).

        Floats are written with ``repr``, which round-trips exactly.
        """
        path = Path(path)
        lines = ["# armctl arm parameters, SI units (angles in rad)",
                 f"model = {self.MODEL!r}", "[parameters]"]
        for f in fields(self):
            value = getattr(self, f.name)
            lines.append(f"{f.name} = {value!r}  # [{self.UNITS[f.name]}] "
                         f"{self.model.parameter(f.name).description}")
        with atomic_open(path, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")

    def _rows(self):
        rows = []
        for f in fields(self):
            value = getattr(self, f.name)
            shown = f"{value:.10g}"
            if f.name == "theta_nom":
                shown += f" ({math.degrees(value):.4g}°)"
            rows.append([f.name, shown, self.UNITS[f.name],
                         self.model.parameter(f.name).description])
        return rows

    def describe(self) -> str:
        """A table of the parameters with units and descriptions."""
        return "\n".join(f"{name:>9} = {shown:<22} {'[' + unit + ']':<12} {text}"
                         for name, shown, unit, text in self._rows())

    def _repr_html_(self) -> str:
        """The :meth:`describe` table as HTML (Jupyter)."""
        from ._display import html_table

        rows = [[f.name, getattr(self, f.name), self.UNITS[f.name],
                 self.model.parameter(f.name).description] for f in fields(self)]
        return html_table(("parameter", "value", "unit", "description"), rows,
                          caption=f"Arm parameters, model {self.MODEL!r} (SI units, angles in rad)",
                          digits=10)


def _docstring(description, summary: str, examples: str) -> str:
    lines = [summary, "", "Parameters", "----------"]
    for p in description.parameters:
        default = "" if p.design else f", default {p.default!r}"
        lines += [f"{p.name} : float{default}", f"    {p.description} [{p.unit}]."]
    lines += ["", "Raises", "------", "ValueError",
              "    If a value is not finite and positive (an angle: outside (−π/2, π/2));",
              "    the message names the parameter, its unit and the value.", "",
              "Notes", "-----",
              "Immutable; derive variants with :meth:`replace`. :meth:`to_dict` gives",
              "the ``params`` mapping of python-control's update functions.",
              f"Fields, units and defaults come from the description of model "
              f"``{description.name!r}``."]
    return "\n".join(lines) + ("\n\n" + examples if examples else "") + "\n"


def parameter_class(description, name: str, module: str, summary: str | None = None,
                    examples: str = "") -> type:
    """A frozen dataclass of the parameters of ``description``.

    Design parameters are required fields, constants have their defaults;
    values are validated by the description's :class:`~armctl.description.Parameter`.

    Parameters
    ----------
    description : ArmDescription
        The model.
    name : str
        Class name.
    module : str
        Module the class is reachable from by ``name`` (pickling).
    summary, examples : str, optional
        First line and Examples section of the docstring.
    """
    required = [(p.name, float) for p in description.parameters if p.design]
    optional = [(p.name, float, field(default=p.default))
                for p in description.parameters if not p.design]
    cls = dataclasses.make_dataclass(
        name, required + optional, bases=(ModelParameters,), frozen=True,
        namespace={"MODEL": description.name,
                   "DESIGN": description.design_order
                   or tuple(p.name for p in description.parameters if p.design),
                   "UNITS": {p.name: p.unit for p in description.parameters}})
    cls.__module__ = module
    cls.__qualname__ = name
    cls.__doc__ = _docstring(description, summary or f"Parameters of the arm model "
                             f"{description.name!r} (SI units, radians).", examples)
    return cls


#: Parameters of the thesis's arm (Table 5.2 and the list of symbols).
ArmParameters = parameter_class(_THESIS, "ArmParameters", __name__,
                                "Physical parameters of the thesis's arm (SI units, radians).",
                                """Examples
--------
>>> p = ArmParameters.thesis()
>>> round(p.k1, 2), round(p.Lg, 4)
(27516.89, 0.1276)
>>> p.replace(m1=-1.0)
Traceback (most recent call last):
...
ValueError: m1 must be finite and > 0 [kg], got -1.0""")


def load_parameters(path):
    """Parameters from a TOML file written by ``save``, of the class its ``model`` names."""
    return ArmParameters.load(path)
