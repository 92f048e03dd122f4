"""The thesis's arm: five degrees of freedom (chapter 3), Table 5.2's parameters.

Coordinates ``q = [z1, z2, z3, y1, theta]``: hand, forearm and elbow
horizontal displacement, elbow vertical displacement [m] and the elbow angle
measured from the nominal upper-arm angle θ̃ [rad]. The defaults are Table
5.2's design parameters and the list of symbols' constants, read from
:mod:`armctl.thesis` (the one home of the thesis's data).
"""

from __future__ import annotations

from ..description import (
    ArmDescription,
    Coordinate,
    DecadeBounds,
    MassFractionBounds,
    Parameter,
)
from ..thesis import SYMBOL_CONSTANTS, TABLE_5_2, THESIS_RATES

__all__ = ["COORDINATES", "PARAMETERS", "DESCRIPTION", "kinetic", "potential", "dissipation"]

#: q of eq. (3.1), each with the decay rate of its reference (eqs. 4.3–4.7).
COORDINATES: tuple[Coordinate, ...] = tuple(
    Coordinate(name, unit, text, rate) for (name, unit, text), rate in zip((
        ("z1", "m", "hand horizontal displacement"),
        ("z2", "m", "forearm horizontal displacement"),
        ("z3", "m", "elbow horizontal displacement"),
        ("y1", "m", "elbow vertical displacement"),
        ("theta", "rad", "elbow angle from the nominal angle θ̃")), THESIS_RATES, strict=True))

_DECADE = DecadeBounds()


def _design(name, unit, description, bounds=_DECADE):
    return Parameter(name, unit, TABLE_5_2[name], description, design=True, bounds=bounds)


def _constant(name, unit, description, angle=False, patient=False):
    return Parameter(name, unit, SYMBOL_CONSTANTS[name], description, angle=angle,
                     patient=patient)


#: The parameters in the order of the parameter vector: masses, springs,
#: dampers (Table 5.2), then the list of symbols' constants.
PARAMETERS: tuple[Parameter, ...] = (
    _design("m1", "kg", "hand mass", MassFractionBounds(0.006)),
    _design("m2", "kg", "forearm mass", MassFractionBounds(0.016)),
    _design("m3", "kg", "upper-arm (elbow) mass", MassFractionBounds(0.028)),
    _design("k1", "N/m", "hand spring"),
    _design("k2", "N/m", "hand-forearm spring"),
    _design("k3", "N/m", "forearm-elbow spring"),
    _design("k4", "N/m", "horizontal shoulder spring"),
    _design("k5", "N/m", "vertical shoulder spring"),
    _design("kt", "N·m/rad", "torsional elbow spring"),
    _design("c1", "N·s/m", "hand damper"),
    _design("c2", "N·s/m", "hand-forearm damper"),
    _design("c3", "N·s/m", "forearm-elbow damper"),
    _design("c4", "N·s/m", "horizontal shoulder damper"),
    _design("c5", "N·s/m", "vertical shoulder damper"),
    _design("ct", "N·m·s/rad", "torsional elbow damper"),
    _constant("L", "m", "upper-arm length", patient=True),
    _constant("Lg", "m", "elbow to upper-arm centre of gravity", patient=True),
    _constant("J", "kg·m²", "rotational inertia of the elbow joint system", patient=True),
    _constant("theta_nom", "rad", "nominal upper-arm angle", angle=True),
    _constant("g", "m/s²", "gravitational acceleration"),
)


def _shoulder(q, qd, p):
    """Shoulder-spring ends z4, y2 (eqs. 3.14, 3.17) and their rates (eqs. 3.26, 3.29)."""
    import sympy as sp

    phi = q["theta"] + p["theta_nom"]
    z4 = q["z3"] + p["L"] * sp.cos(phi)
    y2 = q["y1"] + p["L"] * sp.sin(phi)
    z4d = qd["z3"] - p["L"] * qd["theta"] * sp.sin(phi)
    y2d = qd["y1"] + p["L"] * qd["theta"] * sp.cos(phi)
    return z4, y2, z4d, y2d


def kinetic(q, qd, p, u):
    """Kinetic energy, eq. (3.8) [J].

    The upper-arm centre of gravity moves with
    ``[ż3 − Lg θ̇ sin(θ+θ̃)] i + [ẏ1 + Lg θ̇ cos(θ+θ̃)] k`` (eq. 3.4, erratum 5).
    """
    import sympy as sp

    phi = q["theta"] + p["theta_nom"]
    vz = qd["z3"] - p["Lg"] * qd["theta"] * sp.sin(phi)
    vy = qd["y1"] + p["Lg"] * qd["theta"] * sp.cos(phi)
    return (p["m1"] * qd["z1"] ** 2 + p["m2"] * qd["z2"] ** 2
            + p["m3"] * (vz ** 2 + vy ** 2) + p["J"] * qd["theta"] ** 2) / 2


def potential(q, qd, p, u):
    """Potential energy, eq. (3.20) [J]: six springs and gravity on the upper arm."""
    import sympy as sp

    z4, y2, _, _ = _shoulder(q, qd, p)
    phi = q["theta"] + p["theta_nom"]
    return ((p["k1"] * (q["z1"] - u["z0"]) ** 2 + p["k2"] * (q["z2"] - q["z1"]) ** 2
             + p["k3"] * (q["z3"] - q["z2"]) ** 2 + p["kt"] * phi ** 2
             + p["k4"] * z4 ** 2 + p["k5"] * y2 ** 2) / 2
            + p["m3"] * p["g"] * (q["y1"] + p["Lg"] * sp.sin(phi)))


def dissipation(q, qd, p, u):
    """Rayleigh dissipation function, eq. (3.31) [W]: six dampers."""
    _, _, z4d, y2d = _shoulder(q, qd, p)
    return (p["c1"] * (qd["z1"] - u["dz0"]) ** 2 + p["c2"] * (qd["z2"] - qd["z1"]) ** 2
            + p["c3"] * (qd["z3"] - qd["z2"]) ** 2 + p["ct"] * qd["theta"] ** 2
            + p["c4"] * z4d ** 2 + p["c5"] * y2d ** 2) / 2


#: The thesis's arm (chapter 3; eq. 3.43 once derived).
DESCRIPTION = ArmDescription(
    name="thesis",
    title="the thesis's five-DOF arm (chapter 3, Table 5.2)",
    coordinates=COORDINATES,
    parameters=PARAMETERS,
    actuated="theta",
    kinetic=kinetic,
    potential=potential,
    dissipation=dissipation,
    design_order=tuple(TABLE_5_2),
)
