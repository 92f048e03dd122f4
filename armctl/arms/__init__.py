"""The registry of arm models: :func:`arm_model` by name.

Each model is one module of this package holding its
:class:`~armctl.description.ArmDescription`: ``thesis`` (the thesis's five
DOFs, the default everywhere) and ``arm6`` (plus the forearm's vertical
displacement). Its equations are generated into ``armctl/_generated/<name>.py``
(``python -m armctl.derive``).
"""

from __future__ import annotations

import importlib

from ..description import ArmModel

__all__ = ["ARM_MODELS", "arm_model", "coordinate"]

# name -> (module holding DESCRIPTION, "module:Class" of its parameter class)
_REGISTRY: dict[str, tuple[str, str]] = {
    "thesis": ("armctl.arms.thesis", "armctl.params:ArmParameters"),
    "arm6": ("armctl.arms.arm6", "armctl.arms.arm6:Arm6Parameters"),
}

#: Names of the registered arm models.
ARM_MODELS: tuple[str, ...] = tuple(_REGISTRY)

_MODELS: dict[str, ArmModel] = {}


def arm_model(name: str = "thesis") -> ArmModel:
    """The arm model called ``name``.

    Parameters
    ----------
    name : {"thesis", "arm6"}, default "thesis"
        Registry name (:data:`ARM_MODELS`).

    Returns
    -------
    ArmModel
        ``.dofs``, ``.states``, ``.units``, ``.actuated``, ``.parameters``,
        ``.defaults()``, ``.pack(params)``, ``.equations``.

    Raises
    ------
    ValueError
        For an unknown name (listing the known ones).

    Examples
    --------
    >>> arm_model("arm6").dofs
    ('z1', 'z2', 'z3', 'y1', 'theta', 'yf')
    >>> arm_model().defaults().model.name
    'thesis'
    """
    if isinstance(name, ArmModel):
        return name
    if name not in _REGISTRY:
        raise ValueError(f"arm model must be one of {ARM_MODELS}, got {name!r}")
    if name not in _MODELS:
        module, parameters = _REGISTRY[name]
        description = importlib.import_module(module).DESCRIPTION
        _MODELS[name] = ArmModel(description, parameters)
    return _MODELS[name]


def coordinate(name: str):
    """The :class:`~armctl.description.Coordinate` called ``name`` in the registered arms.

    Coordinates of the same name are the same quantity in every arm (arm6 adds
    ``yf`` to the thesis's five); an unknown name gives a plain coordinate whose
    symbol and label are the name.

    >>> coordinate("theta").label
    'elbow angle θ'
    """
    from ..description import Coordinate

    for arm in ARM_MODELS:
        for c in arm_model(arm).description.coordinates:
            if c.name == name:
                return c
    return Coordinate(name, "", name, 0.0)
