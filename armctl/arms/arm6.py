"""``arm6``: the thesis's arm plus the forearm's vertical displacement yf.

The forearm mass m2 also moves vertically (yf [m]), joined to the elbow's
vertical displacement y1 by a spring k6 and a damper c6, under gravity (the
thesis's section 6.2, future work item 1). Added to the thesis's energies:

* kinetic (eq. 3.8) ``+ m2 ẏf² / 2``;
* potential (eq. 3.20) ``+ k6 (yf − y1)² / 2 + m2 g yf``;
* dissipation (eq. 3.31) ``+ c6 (ẏf − ẏ1)² / 2``.

k6 and c6 default to Table 5.2's k5 and c5 (the vertical shoulder spring and
damper); the optimiser's bounds follow the springs' and dampers' decade rule.
"""

from __future__ import annotations

from ..description import ArmDescription, Coordinate, DecadeBounds, Parameter
from ..params import parameter_class
from ..thesis import TABLE_5_2
from . import thesis

__all__ = ["DESCRIPTION", "Arm6Parameters"]

_PARAMETERS = list(thesis.PARAMETERS)
_at = [p.name for p in _PARAMETERS]
_PARAMETERS.insert(_at.index("kt") + 1, Parameter(
    "k6", "N/m", TABLE_5_2["k5"], "forearm-elbow vertical spring", design=True,
    bounds=DecadeBounds()))
_at = [p.name for p in _PARAMETERS]
_PARAMETERS.insert(_at.index("ct") + 1, Parameter(
    "c6", "N·s/m", TABLE_5_2["c5"], "forearm-elbow vertical damper", design=True,
    bounds=DecadeBounds()))


_Y1 = next(c for c in thesis.COORDINATES if c.name == "y1")

# Table 5.2's order with k6 after the springs, c6 after the dampers.
_DESIGN_ORDER = list(TABLE_5_2)
_DESIGN_ORDER.insert(_DESIGN_ORDER.index("kt") + 1, "k6")
_DESIGN_ORDER.insert(_DESIGN_ORDER.index("ct") + 1, "c6")


def kinetic(q, qd, p, u):
    """The thesis's kinetic energy + ``m2 ẏf² / 2`` [J]."""
    return thesis.kinetic(q, qd, p, u) + p["m2"] * qd["yf"] ** 2 / 2


def potential(q, qd, p, u):
    """The thesis's potential energy + ``k6 (yf − y1)² / 2 + m2 g yf`` [J]."""
    return (thesis.potential(q, qd, p, u) + p["k6"] * (q["yf"] - q["y1"]) ** 2 / 2
            + p["m2"] * p["g"] * q["yf"])


def dissipation(q, qd, p, u):
    """The thesis's dissipation + ``c6 (ẏf − ẏ1)² / 2`` [W]."""
    return thesis.dissipation(q, qd, p, u) + p["c6"] * (qd["yf"] - qd["y1"]) ** 2 / 2


#: The six-DOF arm.
DESCRIPTION = ArmDescription(
    name="arm6",
    title="the thesis's arm with the forearm's vertical displacement yf (six DOFs)",
    coordinates=thesis.COORDINATES + (   # yf's reference decays at y1's rate
        Coordinate("yf", "m", "forearm vertical displacement", _Y1.reference_rate),),
    parameters=tuple(_PARAMETERS),
    actuated="theta",
    kinetic=kinetic,
    potential=potential,
    dissipation=dissipation,
    design_order=tuple(_DESIGN_ORDER),
)

#: Parameters of ``arm6``: the thesis's and k6 [N/m], c6 [N·s/m].
Arm6Parameters = parameter_class(DESCRIPTION, "Arm6Parameters", __name__)
