"""Design requirements as objects: evaluate them on a design or a result, and the yield.

The requirements of eq. (3.54) (Table 3.1: settling time < 0.1 s and
overshoot < 15 % on every DOF of the Table 5.3 scenario), the 60 N·m torque
limit (section 5.5) and the Monte Carlo claims of the thesis are records of
this module; :func:`check` evaluates a :class:`RequirementSet` on

- a design (:class:`~armctl.ArmParameters`): the step requirements on the
  Table 5.3 simulation (:func:`armctl.step_table`), the tracking ones on
  :func:`armctl.track`, the torque limit on the feedforward torque;
- a step table, a tracking result or a Monte Carlo result;

and returns a :class:`RequirementCheck`: per requirement, DOF and excitation
the value, the bound, the signed margin (``bound − value`` in the bound's
unit, ≥ 0 when met) and pass/fail. :func:`pass_rate` gives the yield of a
Monte Carlo run: the fraction of patients that meet every requirement with its
Clopper–Pearson interval.

A requirement is one small frozen dataclass; a new kind of requirement is one
more class with ``_rows`` (one subject) and ``_patients`` (a Monte Carlo run).
Requirement sets load from and save to TOML (:meth:`RequirementSet.load`,
:meth:`RequirementSet.save`)::

    name = "tight"
    [[requirements]]
    type = "SettlingTime"
    max = 0.05
    [[requirements]]
    type = "Overshoot"
    max = 5.0
    dofs = ["z1", "z2", "z3", "theta"]
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from ._display import format_cell, html_table, text_repr
from ._io import JsonResult, atomic_open, jsonable, read_toml
from ._validate import (
    MODELS,
    check_choice,
    check_names,
    fraction,
    nonnegative_float,
    positive_float,
)
from .metrics import SETTLING_THRESHOLD
from .params import ModelParameters
from .passrate import PassRate, clopper_pearson, pass_rate
from .stepbatch import check_excitations
from .thesis import MONTE_CARLO, REQUIREMENTS, TABLE_5_3_CONVENTION, TABLE_5_3_Z0, TORQUE_LIMIT

__all__ = [
    "Requirement",
    "SettlingTime",
    "Overshoot",
    "PeakTorque",
    "FinalError",
    "RequirementSet",
    "CheckRow",
    "RequirementCheck",
    "PassRate",
    "THESIS_DESIGN_REQUIREMENTS",
    "THESIS_MC_REQUIREMENTS",
    "REQUIREMENT_SETS",
    "SCENARIOS",
    "as_requirement_set",
    "check",
    "clopper_pearson",
    "pass_rate",
]

#: Scenarios a time-response requirement can refer to: ``"step"`` is the Table 5.3 free
#: response (the arm released from its z0 equilibrium, eq. 3.51 → 3.52); ``"tracking"`` is
#: the tracking error under the feedforward torque (sections 4.3, 5.5).
SCENARIOS: tuple[str, ...] = ("step", "tracking")
_STEP_DEFINITIONS = ("matlab-r2021a", "matlab", "python-control")


def _bound(cls, name, value, unit, positive):
    # a string ("15" in a TOML file) is not a number
    return (positive_float if positive else nonnegative_float)(f"{cls}: {name}", value, unit)


def coordinate_units() -> dict[str, str]:
    """Unit of every coordinate of the registered arm models (``armctl.arm_model``)."""
    from .arms import ARM_MODELS, arm_model

    return {d: u for name in ARM_MODELS for d, u in arm_model(name).dof_units.items()}


def _dofs(cls, dofs):
    """Named coordinates (a typo is caught here: each must be one of a registered arm)."""
    if dofs is None:
        return None
    return check_names(f"{cls}: dofs", dofs, coordinate_units(), "DOF")


def _z0s(cls, z0):
    if z0 is None:
        return None
    try:
        return check_excitations(z0)
    except ValueError as exc:
        raise ValueError(f"{cls}: {exc}") from None


@dataclass(frozen=True)
class CheckRow:
    """One line of a :class:`RequirementCheck`.

    Attributes
    ----------
    requirement : str
        Requirement label (e.g. ``"settling time"``).
    dof : str
        Coordinate of the arm model, or ``"T"`` for the actuated torque.
    z0 : float or None
        Excitation [m] of the scenario (None: all patients of a Monte Carlo).
    value : float
        Measured value (``inf`` if unstable or not settled) [unit].
    bound : float
        The requirement's bound [unit].
    unit : str
        Unit of value, bound and margin.
    margin : float
        ``bound − value`` [unit]: ≥ 0 when met, negative by how much it fails.
    passed : bool
        ``value <= bound``.
    note : str
        ``""``, ``"unstable"``, ``"not settled"``, or a count of failing patients.
    """

    requirement: str
    dof: str
    z0: float | None
    value: float
    bound: float
    unit: str
    margin: float
    passed: bool
    note: str = ""

    def cells(self) -> list:
        return [self.requirement, self.dof, self.z0, self.value, self.bound, self.margin,
                self.unit, "pass" if self.passed else "FAIL", self.note]


def _row(label, dof, z0, value, bound, unit, note=""):
    value = float(value)
    if math.isnan(value):
        value = math.inf
    passed = bool(value <= bound)
    return CheckRow(label, dof, None if z0 is None else float(z0), value, float(bound), unit,
                    float(bound - value), passed, note)


_HEADER = ["requirement", "DOF", "z0 [m]", "value", "bound", "margin", "unit", "result", "note"]


def _table_text(rows, title):
    cells = [[format_cell(c) for c in r.cells()] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h)
              for i, h in enumerate(_HEADER)]
    line = "  ".join(h.ljust(w) for h, w in zip(_HEADER, widths, strict=True)).rstrip()
    out = [title, line, "-" * len(line)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
            for r in cells]
    return "\n".join(out)


@dataclass(frozen=True)
class RequirementCheck(JsonResult):
    """Requirements evaluated on one design or result (:func:`check`).

    Attributes
    ----------
    rows : tuple of CheckRow
        One per requirement, DOF and excitation.
    subject : str
        What was checked (``"design"``, ``"step table"``, ...).
    requirements : RequirementSet
        The requirements.
    """

    rows: tuple
    subject: str
    requirements: RequirementSet = field(repr=False)

    @property
    def passed(self) -> bool:
        """Every row met."""
        return all(r.passed for r in self.rows)

    @property
    def failures(self) -> tuple:
        """The rows that are not met."""
        return tuple(r for r in self.rows if not r.passed)

    def __bool__(self) -> bool:
        return self.passed

    __repr__ = text_repr

    def __str__(self) -> str:
        n_fail = len(self.failures)
        verdict = "all met" if not n_fail else f"{n_fail} of {len(self.rows)} rows FAIL"
        return _table_text(self.rows, f"requirements {self.requirements.name!r} on "
                                      f"{self.subject}: {verdict}")

    def failure_text(self) -> str:
        """The failing rows as a table (empty string when everything passes)."""
        if not self.failures:
            return ""
        return _table_text(self.failures, f"{self.subject} fails {len(self.failures)} of "
                                          f"{len(self.rows)} requirement rows "
                                          f"({self.requirements.name!r}):")

    def _repr_html_(self) -> str:
        verdict = "all met" if self.passed else f"{len(self.failures)} rows fail"
        return html_table(_HEADER, [r.cells() for r in self.rows],
                          caption=f"requirements {self.requirements.name!r} on "
                                  f"{self.subject}: {verdict}")

    def to_dict(self) -> dict:
        """JSON-ready: subject, passed, the requirement set and the rows (inf as None)."""
        rows = []
        for r in self.rows:
            d = asdict(r)
            d["value_finite"] = math.isfinite(r.value)
            rows.append(d)
        return jsonable({"subject": self.subject, "passed": self.passed,
                         "requirements": self.requirements.to_dict(), "rows": rows})

    def plot(self, ax=None):
        """Horizontal bars of the relative margin ``margin / bound`` of every row."""
        import matplotlib.pyplot as plt

        labels = [f"{r.requirement} {r.dof}" + ("" if r.z0 is None else f" z0={r.z0:g}")
                  for r in self.rows]
        if ax is None:
            fig, ax = plt.subplots(figsize=(8, 0.2 * len(self.rows) + 1.2))
            # room for the longest label (about 0.06 in per character at 7 pt)
            fig.subplots_adjust(left=(0.06 * max(map(len, labels), default=1) + 0.2) / 8,
                                right=0.97, top=1 - 0.45 / fig.get_figheight(),
                                bottom=0.55 / fig.get_figheight())
        rel = [max(-1.0, r.margin / r.bound) if r.bound > 0 else
               (0.0 if r.passed else -1.0) for r in self.rows]
        colors = ["tab:green" if r.passed else "tab:red" for r in self.rows]
        ax.barh(range(len(rel)), rel, color=colors)
        ax.set_yticks(range(len(rel)), labels, fontsize=7)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("margin / bound [-] (clipped at -1)")
        ax.set_title(f"requirements {self.requirements.name!r} on {self.subject}")
        ax.invert_yaxis()
        return ax


# ----------------------------------------------------------------- requirements


class Requirement:
    """Base of the requirement records (frozen dataclasses).

    A subclass sets ``label``, ``unit`` and ``positive`` (whether ``max``
    must be > 0) and implements ``_rows(source)`` (rows for one design or
    result) and ``_patients(result, steps)`` (per-patient values of a Monte
    Carlo run; ``steps``: its :class:`armctl.passrate.StepScenarios`). The
    fields it declares are checked here, by name.
    """

    label = "requirement"
    positive = True

    def __post_init__(self):
        cls, names = type(self).__name__, {f.name for f in fields(self)}
        if "dof" in names:
            check_choice(f"{cls}: dof", self.dof, tuple(coordinate_units()))
        checked = {"max": _bound(cls, "max", self.max, self.unit, self.positive),
                   "z0": _z0s(cls, self.z0)}
        if "dofs" in names:
            checked["dofs"] = _dofs(cls, self.dofs)
        if "threshold" in names:
            checked["threshold"] = fraction(f"{cls}: threshold", self.threshold)
        for name, value in checked.items():
            object.__setattr__(self, name, value)
        for name, choices in (("definition", _STEP_DEFINITIONS), ("scenario", SCENARIOS),
                              ("model", MODELS)):
            if name in names:
                check_choice(f"{cls}: {name}", getattr(self, name), choices)

    def to_dict(self) -> dict:
        """``{"type": class name, field: value, ...}`` (TOML/JSON-ready; None fields left out)."""
        d = {"type": type(self).__name__}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            d[f.name] = list(v) if isinstance(v, tuple) else v
        return d

    def _z0s(self, source):
        return self.z0 if self.z0 is not None else source.default_z0

    def coordinates(self, dofs) -> tuple[str, ...]:
        """The coordinates this requirement applies to on an arm with coordinates ``dofs``.

        ``dofs=None`` (the default of the step requirements) is every coordinate;
        a named coordinate the arm lacks is a ValueError naming it and the arm's.
        """
        mine = getattr(self, "dofs", None)
        if mine is None:
            return tuple(dofs)
        missing = [d for d in mine if d not in dofs]
        if missing:
            raise ValueError(f"{type(self).__name__}: the arm has no coordinate(s) {missing}; "
                             f"its coordinates are {tuple(dofs)}")
        return mine


@dataclass(frozen=True)
class SettlingTime(Requirement):
    """Settling time ≤ ``max`` [s] on each of ``dofs``.

    Parameters
    ----------
    max : float
        Bound [s] (eq. 3.54 / Table 3.1: 0.1 s).
    dofs : sequence of str, optional
        Coordinates it applies to (default every coordinate of the arm checked).
    definition : {"matlab-r2021a", "matlab", "python-control"}
        Step-metric definition (:func:`armctl.step_metrics`; Table 5.3's by default).
    z0 : float or sequence of float, optional
        Excitations [m] of the scenario (default: the context's, i.e. Table
        5.3's 5, 15, 25 cm for :func:`check`, the optimizer's ``z0``).
    threshold : float, default 0.02
        Settling band (MATLAB ``stepinfo``'s 2 %).
    scenario : {"step", "tracking"}
        ``"step"``: the Table 5.3 free response; ``"tracking"``: the tracking
        errors under the feedforward (the Monte Carlo claim "settled within
        0.25 s").
    model : {"linear", "nonlinear"}
        Simulated arm of the scenario on a design.
    """

    max: float
    dofs: tuple | None = None
    definition: str = TABLE_5_3_CONVENTION
    z0: tuple | None = None
    threshold: float = SETTLING_THRESHOLD
    scenario: str = "step"
    model: str = "linear"

    label = "settling time"
    unit = "s"

    def _rows(self, source):
        if self.scenario == "step":
            return _step_rows(self, source, "settling_time")
        out = []
        for z in self._z0s(source):
            tr = source.tracking(self, z)
            for dof in self.coordinates(source.dofs):
                value, note = _error_settling(tr, source.dofs.index(dof), self)
                out.append(_row(self.label + " (tracking error)", dof, z, value, self.max,
                                "s", note))
        return out

    def _patients(self, mc, steps):
        if self.scenario == "step":
            return steps(self, "settling_time")
        _run_options(self, mc, definition=self.definition != TABLE_5_3_CONVENTION)
        band = float(mc.settings.get("settling_threshold", SETTLING_THRESHOLD))
        if not math.isclose(band, self.threshold):
            raise ValueError(f"SettlingTime: threshold {self.threshold} differs from the "
                             f"Monte Carlo run's settle band {band}")
        dofs = mc.nominal.model.dofs
        return [((self.label + " (tracking error)", dof, None), "s",
                 np.asarray(mc.settling_time[:, dofs.index(dof)], dtype=float))
                for dof in self.coordinates(dofs)]


@dataclass(frozen=True)
class Overshoot(Requirement):
    """Overshoot ≤ ``max`` [%] on each of ``dofs`` (the Table 5.3 step scenario).

    Parameters as :class:`SettlingTime` (``max`` in [%]; eq. 3.54: 15 %).
    """

    max: float
    dofs: tuple | None = None
    definition: str = TABLE_5_3_CONVENTION
    z0: tuple | None = None
    model: str = "linear"

    label = "overshoot"
    unit = "%"
    positive = False
    scenario = "step"

    def _rows(self, source):
        return _step_rows(self, source, "overshoot")

    def _patients(self, mc, steps):
        return steps(self, "overshoot")


@dataclass(frozen=True)
class PeakTorque(Requirement):
    """Peak ``|T|`` of the feedforward elbow torque ≤ ``max`` [N·m] (section 5.5: 60 N·m).

    Parameters
    ----------
    max : float, default 60
        Bound [N·m] (:data:`armctl.thesis.TORQUE_LIMIT`).
    z0 : float or sequence of float, optional
        Excitations [m] of the tracking scenario on a design (default the
        context's: Table 5.3's).
    model : {"linear", "nonlinear"}
        Model the feedforward is designed with (the thesis's: linear).
    """

    max: float = TORQUE_LIMIT
    z0: tuple | None = None
    model: str = "linear"

    label = "peak torque"
    unit = "N·m"

    def _rows(self, source):
        return [_row(self.label, "T", z, source.peak_torque(self, z), self.max, "N·m")
                for z in self._z0s(source)]

    def _patients(self, mc, steps):
        _run_options(self, mc)
        return [((self.label, "T", None), "N·m", np.asarray(mc.peak_torque, dtype=float))]


@dataclass(frozen=True)
class FinalError(Requirement):
    """``|error at t_final|`` of one DOF ≤ ``max`` [m or rad] under the feedforward.

    Parameters
    ----------
    dof : str
        Coordinate of the arm (it must have it).
    max : float
        Bound [m] (z1, z2, z3, y1) or [rad] (θ); the thesis's Monte Carlo
        claim for θ is 4×10⁻³° (``np.deg2rad(4e-3)``).
    z0 : float or sequence of float, optional
        Excitations [m] of the tracking scenario on a design.
    model : {"linear", "nonlinear"}, default "nonlinear"
        Simulated arm on a design (:func:`armctl.track`).
    """

    dof: str
    max: float
    z0: tuple | None = None
    model: str = "nonlinear"

    label = "final error"
    positive = False

    @property
    def unit(self) -> str:
        """The coordinate's unit ("m" or "rad")."""
        return coordinate_units()[self.dof]

    @property
    def dofs(self) -> tuple[str, ...]:
        """``(dof,)``: the one coordinate it applies to."""
        return (self.dof,)

    def _rows(self, source):
        i = source.dofs.index(self.coordinates(source.dofs)[0])
        return [_row(self.label, self.dof, z, abs(float(source.tracking(self, z).errors[i, -1])),
                     self.max, self.unit) for z in self._z0s(source)]

    def _patients(self, mc, steps):
        _run_options(self, mc)
        dofs = mc.nominal.model.dofs
        i = dofs.index(self.coordinates(dofs)[0])
        return [((self.label, self.dof, None), self.unit,
                 np.abs(np.asarray(mc.final_errors[:, i], dtype=float)))]


_TYPES = {cls.__name__: cls for cls in (SettlingTime, Overshoot, PeakTorque, FinalError)}


def _run_options(req, mc, definition=False):
    """ValueError for an option a Monte Carlo run cannot honour (it would be ignored).

    The run's arrays come from its own patients, excitations and metrics: a
    ``z0`` of a tracking or torque requirement, or a step ``definition`` other
    than the run's (MATLAB R2021a's band about the peak error) of a tracking
    settling time, has no meaning there.
    """
    name = type(req).__name__
    if req.z0 is not None:
        raise ValueError(f"{name}(z0={list(req.z0)}): on a Monte Carlo run each patient has "
                         f"its own excitation (the run's z0_range); leave z0 out, or check a "
                         f"design or a tracking result at that z0")
    if definition:
        raise ValueError(f"{name}(definition={req.definition!r}): a Monte Carlo run's "
                         f"tracking settling times use {TABLE_5_3_CONVENTION!r}; leave "
                         f"definition out")


def _step_rows(req, source, what):
    """Rows of a step-scenario requirement (``what``: "settling_time" or "overshoot")."""
    out = []
    for z in req._z0s(source):
        for dof in req.coordinates(source.dofs):
            value, note = source.step_value(req, z, dof, what)
            out.append(_row(req.label, dof, z, value, req.max, req.unit, note))
    return out


def _error_settling(tr, i, req):
    from .metrics import step_metrics

    e = np.asarray(tr.errors[i], dtype=float)
    if not np.all(np.isfinite(e)):
        return math.inf, "not finite"
    m = step_metrics(tr.timepts, e, definition=req.definition,
                     settling_threshold=req.threshold)
    ts = float(m.settling_time)
    return (ts, "") if math.isfinite(ts) else (math.inf, "not settled")


# ----------------------------------------------------------------- sets


def _check_name(name) -> str:
    """A set's name: a non-empty str of printable text (no control character, no lone
    surrogate), so that every name :meth:`RequirementSet.save` writes, ``load`` reads."""
    import unicodedata

    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    bad = [c for c in name if unicodedata.category(c) in ("Cc", "Cs")]
    if bad:
        raise ValueError(f"name must be printable text, got {name!r} (control character or "
                         f"lone surrogate {bad[0]!r})")
    return name


class RequirementSet:
    """An ordered group of requirements (all must be met).

    Parameters
    ----------
    requirements : sequence of Requirement
        At least one.
    name : str, default "requirements"
        Label printed with checks and yields: printable text (a control
        character or a lone surrogate is a ValueError).

    Examples
    --------
    >>> s = RequirementSet([SettlingTime(0.1), Overshoot(15.0)], name="eq. (3.54)")
    >>> len(s), s.name
    (2, 'eq. (3.54)')
    """

    def __init__(self, requirements, name: str = "requirements"):
        if isinstance(requirements, Requirement):
            requirements = [requirements]
        reqs = tuple(requirements)
        if not reqs:
            raise ValueError("requirements: a RequirementSet needs at least one requirement "
                             "(got an empty set)")
        for i, r in enumerate(reqs):
            if not isinstance(r, Requirement):
                raise TypeError(f"requirements[{i}] must be a Requirement (SettlingTime, "
                                f"Overshoot, PeakTorque, FinalError), got {type(r).__name__}")
        self.requirements = reqs
        self.name = _check_name(name)

    def __iter__(self):
        return iter(self.requirements)

    def __len__(self) -> int:
        return len(self.requirements)

    def __getitem__(self, i):
        return self.requirements[i]

    def __eq__(self, other) -> bool:
        return (isinstance(other, RequirementSet) and self.requirements == other.requirements
                and self.name == other.name)

    def __repr__(self) -> str:
        return f"RequirementSet({list(self.requirements)!r}, name={self.name!r})"

    def _repr_html_(self) -> str:
        rows = []
        for r in self.requirements:
            d = r.to_dict()
            kind = d.pop("type")
            rows.append([kind, ", ".join(f"{k} = {v}" for k, v in d.items())])
        return html_table(["requirement", "settings"], rows,
                          caption=f"requirement set {self.name!r} (all must be met)")

    def __str__(self) -> str:
        lines = [f"requirement set {self.name!r}:"]
        for r in self.requirements:
            d = r.to_dict()
            kind = d.pop("type")
            lines.append(f"  {kind}(" + ", ".join(f"{k}={v!r}" for k, v in d.items()) + ")")
        return "\n".join(lines)

    def __add__(self, other) -> RequirementSet:
        other = as_requirement_set(other)
        return RequirementSet(self.requirements + other.requirements,
                              name=f"{self.name} + {other.name}")

    def to_dict(self) -> dict:
        """``{"name", "requirements": [...]}`` (the TOML layout)."""
        return {"name": self.name, "requirements": [r.to_dict() for r in self.requirements]}

    @classmethod
    def from_dict(cls, d, source: str = "requirements") -> RequirementSet:
        """Inverse of :meth:`to_dict`; unknown keys are a ValueError naming ``source``."""
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a table, got {type(d).__name__}")
        unknown = sorted(set(d) - {"name", "requirements"})
        if unknown:
            raise ValueError(f"{source}: unknown top-level key(s) {unknown}; "
                             f"known: ['name', 'requirements']")
        items = d.get("requirements")
        if not isinstance(items, list) or not items:
            raise ValueError(f"{source}: needs at least one [[requirements]] table")
        reqs = []
        for k, item in enumerate(items):
            where = f"{source}: requirements[{k}]"
            if not isinstance(item, dict) or "type" not in item:
                raise ValueError(f"{where}: needs a 'type' key, one of {sorted(_TYPES)}")
            item = dict(item)
            kind = item.pop("type")
            if kind not in _TYPES:
                raise ValueError(f"{where}: unknown type {kind!r}; known: {sorted(_TYPES)}")
            cls_ = _TYPES[kind]
            allowed = {f.name for f in fields(cls_)}
            bad = sorted(set(item) - allowed)
            if bad:
                raise ValueError(f"{where}: unknown key(s) {bad} for {kind}; "
                                 f"known: {sorted(allowed)}")
            try:
                reqs.append(cls_(**item))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{where}: {exc}") from None
        try:
            name = _check_name(d.get("name", "requirements"))
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
        return cls(reqs, name=name)

    def to_toml(self) -> str:
        """The set as TOML text (readable by :meth:`load`)."""
        lines = [f"name = {_toml_value(self.name)}"]
        for r in self.requirements:
            lines += ["", "[[requirements]]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in r.to_dict().items()]
        return "\n".join(lines) + "\n"

    def save(self, path) -> Path:
        """Write the set to a TOML file (atomically)."""
        path = Path(path)
        with atomic_open(path, "w", encoding="utf-8") as fh:
            fh.write(self.to_toml())
        return path

    @classmethod
    def load(cls, path) -> RequirementSet:
        """Read a TOML requirement file; errors name the file."""
        path = Path(path)
        try:
            doc = read_toml(path, f"requirement file {str(path)!r}")
        except OSError as exc:
            raise ValueError(f"cannot read requirement file {str(path)!r}: {exc}") from None
        return cls.from_dict(doc, source=f"requirement file {str(path)!r}")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


#: Eq. (3.54) / Table 3.1 (settling time < 0.1 s and overshoot < 15 % on every DOF of the
#: Table 5.3 scenario) plus the 60 N·m torque limit of section 5.5: the design requirements
#: (``"thesis-design"``).
THESIS_DESIGN_REQUIREMENTS = RequirementSet(
    [SettlingTime(REQUIREMENTS["settling_time"]), Overshoot(REQUIREMENTS["overshoot"]),
     PeakTorque(TORQUE_LIMIT)],
    name="thesis-design: eq. (3.54) + 60 N·m")

#: The thesis's Monte Carlo claims (sections 4.3, 5.5): every tracking error settled within
#: 0.25 s, |final θ error| ≤ 4×10⁻³°, peak torque ≤ 60 N·m (``"thesis-mc"``).
THESIS_MC_REQUIREMENTS = RequirementSet(
    [SettlingTime(MONTE_CARLO.settling_time, scenario="tracking", model="nonlinear"),
     FinalError("theta", math.radians(MONTE_CARLO.max_theta_error_deg)),
     PeakTorque(MONTE_CARLO.peak_torque)],
    name="thesis-mc: the thesis's Monte Carlo claims")

#: The built-in requirement sets by name (the API's ``requirements="..."`` and the CLI's
#: ``--requirements NAME``); any other string is a TOML file.
REQUIREMENT_SETS: dict[str, RequirementSet] = {
    "thesis-design": THESIS_DESIGN_REQUIREMENTS,
    "thesis-mc": THESIS_MC_REQUIREMENTS,
}


def as_requirement_set(requirements) -> RequirementSet:
    """A :class:`RequirementSet` from a set, one requirement, a sequence, a name of
    :data:`REQUIREMENT_SETS` (``"thesis-design"``, ``"thesis-mc"``) or a TOML file path.

    >>> as_requirement_set("thesis")
    Traceback (most recent call last):
    ...
    ValueError: requirements: 'thesis' is neither a built-in set ('thesis-design': eq. (3.54) \
+ 60 N·m; 'thesis-mc': the thesis's Monte Carlo claims) nor an existing TOML file
    """
    if isinstance(requirements, RequirementSet):
        return requirements
    if isinstance(requirements, Requirement):
        return RequirementSet([requirements])
    if isinstance(requirements, str | Path):
        if isinstance(requirements, str) and requirements in REQUIREMENT_SETS:
            return REQUIREMENT_SETS[requirements]
        if isinstance(requirements, str) and not Path(requirements).suffix \
                and not Path(requirements).exists():
            known = "; ".join(f"{k!r}: {v.name.split(': ', 1)[1]}"
                              for k, v in REQUIREMENT_SETS.items())
            raise ValueError(f"requirements: {requirements!r} is neither a built-in set "
                             f"({known}) nor an existing TOML file")
        return RequirementSet.load(requirements)
    if requirements is None:
        raise ValueError("requirements must be given (a RequirementSet, a name of "
                         f"{sorted(REQUIREMENT_SETS)} or a TOML file)")
    try:
        items = list(requirements)
    except TypeError:
        raise TypeError(f"requirements must be a RequirementSet, a Requirement or a "
                        f"sequence of them, got {type(requirements).__name__}") from None
    return RequirementSet(items)


# ----------------------------------------------------------------- sources


class _Source:
    """What :func:`check` evaluates requirements on; a subclass answers what it can."""

    kind = "result"

    def step_value(self, req, z, dof, what):
        raise ValueError(f"{type(req).__name__} of the step scenario needs a design or a step "
                         f"table, not a {self.kind}")

    def tracking(self, req, z):
        raise ValueError(f"{type(req).__name__} needs a tracking result or a design, not a "
                         f"{self.kind}")

    def peak_torque(self, req, z):
        raise ValueError(f"PeakTorque needs a tracking result, a Monte Carlo result or a "
                         f"design, not a {self.kind}")


class _DesignSource(_Source):
    """A design: simulations computed on demand and cached."""

    def __init__(self, p, z0):
        self.p = p
        self.dofs = p.model.dofs
        self.default_z0 = TABLE_5_3_Z0 if z0 is None else _z0s("check", z0)
        self._tables = {}
        self._tracks = {}
        self._unstable = None
        self.subject = "design"

    def unstable(self):
        if self._unstable is None:
            from .linear import linear_matrices

            A = linear_matrices(self.p)[0]
            self._unstable = bool(np.max(np.linalg.eigvals(A).real) >= 0.0)
        return self._unstable

    def step_value(self, req, z, dof, what):
        if req.model == "linear" and self.unstable():
            return math.inf, "unstable"
        key = (req.definition, req.model)
        if key not in self._tables:
            from .response import step_table

            z0s = sorted({zz for r in self._pending for zz in
                          (r.z0 if r.z0 is not None else self.default_z0)
                          if getattr(r, "scenario", "") == "step" and
                          (r.definition, r.model) == key})
            self._tables[key] = step_table(self.p, z0=z0s, definition=req.definition,
                                           model=req.model)
        return _metric_value(self._tables[key].get(z, dof), what)

    def tracking(self, req, z):
        key = (req.model, z)
        if key not in self._tracks:
            from .tracking import track

            self._tracks[key] = track(self.p, z0=z, model=req.model)
        return self._tracks[key]

    def peak_torque(self, req, z):
        from .feedforward import feedforward_torque
        from .trajectory import reference_trajectories

        refs = reference_trajectories(self.p, z0=z, model=req.model)
        t = np.linspace(0.0, 1.0, 2001)
        ff = feedforward_torque(self.p, refs, t, model=req.model)   # on_limit="flag"
        return float(ff.peak)


def _metric_value(m, what):
    """Value and note of one metric of a :class:`~armctl.StepMetrics` (its ``status`` flag)."""
    v = float(getattr(m, what))
    status = getattr(m, "status", "settled")
    if status == "unstable":
        return math.inf, "unstable"
    if what == "settling_time" and (status != "settled" or not math.isfinite(v)):
        return math.inf, "not settled"
    return (v, "") if math.isfinite(v) else (math.inf, status)


class _StepTableSource(_Source):
    kind = "step table"

    def __init__(self, tab, z0):
        self.tab = tab
        self.dofs = tab.dofs
        self.default_z0 = tuple(sorted({r.z0 for r in tab.rows})) if z0 is None else \
            _z0s("check", z0)
        self.subject = f"step table ({tab.model} model)"

    def step_value(self, req, z, dof, what):
        if req.model != self.tab.model:
            raise ValueError(f"{type(req).__name__} asks for the {req.model} model; the step "
                             f"table is of the {self.tab.model} model")
        tab = self.tab if req.definition == self.tab.definition else \
            self.tab.with_definition(req.definition)
        try:
            m = tab.get(z, dof)
        except KeyError:
            raise ValueError(f"{type(req).__name__}: the step table has no row for z0 = {z} m "
                             f"(it has {self.default_z0})") from None
        return _metric_value(m, what)


class _TrackingSource(_Source):
    kind = "tracking result"

    def __init__(self, tr):
        self.tr = tr
        self.dofs = tuple(tr.response.output_labels)[:tr.errors.shape[0]]
        self.default_z0 = (float(tr.z0),)
        self.subject = f"tracking result ({tr.model} arm, z0 = {tr.z0:g} m)"

    def _z(self, z):
        if not math.isclose(z, self.tr.z0):
            raise ValueError(f"the tracking result is at z0 = {self.tr.z0} m, the "
                             f"requirement asks for z0 = {z} m")

    def tracking(self, req, z):
        self._z(z)
        return self.tr

    def peak_torque(self, req, z):
        self._z(z)
        return float(np.max(np.abs(self.tr.torque)))


def _source(obj, z0):
    from .response import StepTable
    from .tracking import TrackingResult

    if isinstance(obj, ModelParameters):
        return _DesignSource(obj, z0)
    if isinstance(obj, StepTable):
        return _StepTableSource(obj, z0)
    if isinstance(obj, TrackingResult):
        return _TrackingSource(obj)
    params = getattr(obj, "params", None)
    if isinstance(params, ModelParameters) and hasattr(obj, "history"):  # OptimizationResult
        return _DesignSource(params, z0)
    raise TypeError(f"check: cannot evaluate requirements on {type(obj).__name__}; expected "
                    f"ArmParameters, StepTable, TrackingResult, MonteCarloResult or "
                    f"OptimizationResult")


def _is_monte_carlo(obj) -> bool:
    return all(hasattr(obj, a) for a in ("patients", "status", "final_errors", "peak_torque"))


def check(obj, requirements=None, z0=None, engine=None) -> RequirementCheck:
    """Evaluate requirements on a design or a result.

    Parameters
    ----------
    obj : ArmParameters, StepTable, TrackingResult, MonteCarloResult or OptimizationResult
        What to check. A design is simulated as each requirement asks (the
        Table 5.3 step scenario, :func:`armctl.track`, the feedforward torque).
    requirements : RequirementSet, sequence of requirements, a set name or a TOML path
        A name is one of :data:`REQUIREMENT_SETS` ("thesis-design", "thesis-mc").
        Default :data:`THESIS_DESIGN_REQUIREMENTS` (:data:`THESIS_MC_REQUIREMENTS`
        for a Monte Carlo result).
    z0 : float or sequence of float, optional
        Excitations [m] for requirements that do not name their own
        (default: Table 5.3's 5, 15, 25 cm for a design; the table's for a
        step table; the run's for a tracking result).
    engine : armctl.Engine, optional
        Where a Monte Carlo result's per-patient step scenarios run
        (:func:`pass_rate`).

    Returns
    -------
    RequirementCheck
        For a Monte Carlo result, each row holds the worst value over the
        patients and the number that fail (diverged ones fail every row);
        :func:`pass_rate` gives the yield.

    Examples
    --------
    >>> from armctl import ArmParameters
    >>> c = check(ArmParameters.thesis(), [Overshoot(15.0, dofs="y1", z0=0.15)])
    >>> c.passed, round(c.rows[0].value, 1), round(c.rows[0].margin, 1)
    (False, 142.9, -127.9)
    """
    if _is_monte_carlo(obj):
        reqs = as_requirement_set(THESIS_MC_REQUIREMENTS if requirements is None
                                  else requirements)
        return pass_rate(obj, reqs, engine=engine).check()
    reqs = as_requirement_set(THESIS_DESIGN_REQUIREMENTS if requirements is None else requirements)
    source = _source(obj, z0)
    source._pending = reqs
    rows = []
    for r in reqs:
        rows.extend(r._rows(source))
    return RequirementCheck(tuple(rows), source.subject, reqs)
