"""pytest assertions for designs: requirements met, yield high enough.

``assert_meets`` and ``assert_yield`` raise ``AssertionError`` whose message
is the failing rows of the requirement table (requirement, DOF, z0, value,
bound, margin), so a failing test says which requirement on which DOF failed
and by how much. See ``docs/testing.md`` for a user's test file.

Examples
--------
>>> import armctl
>>> from armctl.requirements import Overshoot
>>> _ = assert_meets(armctl.ArmParameters.thesis(), [Overshoot(15.0, dofs="z1")])
>>> assert_meets(armctl.ArmParameters.thesis(), [Overshoot(15.0, dofs="y1", z0=0.15)])
Traceback (most recent call last):
...
AssertionError: design fails 1 of 1 requirement rows ('requirements'):
requirement  DOF  z0 [m]  value  bound  margin  unit  result  note
------------------------------------------------------------------
overshoot    y1   0.15    142.9  15     -127.9  %     FAIL
"""

from __future__ import annotations

from .requirements import RequirementCheck, as_requirement_set, check, pass_rate

__all__ = ["assert_meets", "assert_yield"]

__tracebackhide__ = True


def assert_meets(design_or_result, requirements=None, z0=None) -> RequirementCheck:
    """Assert that a design or result meets every requirement.

    Parameters
    ----------
    design_or_result : ArmParameters, StepTable, TrackingResult, MonteCarloResult,
            OptimizationResult or RequirementCheck
        What to check (:func:`armctl.check`); a ready :class:`RequirementCheck`
        is used as it is.
    requirements : RequirementSet, sequence of requirements, a set name or a TOML path
        Default :data:`armctl.THESIS_DESIGN_REQUIREMENTS`.
    z0 : float or sequence of float, optional
        Excitations [m] for requirements that do not name their own.

    Returns
    -------
    RequirementCheck
        The check, when every row passes.

    Raises
    ------
    AssertionError
        Listing the failing rows: requirement, DOF, z0, value, bound, margin.
    """
    __tracebackhide__ = True
    if isinstance(design_or_result, RequirementCheck):
        result = design_or_result
    else:
        result = check(design_or_result, requirements, z0=z0)
    if not result.passed:
        raise AssertionError(result.failure_text())
    return result


def assert_yield(result, requirements=None, at_least: float = 0.99,
                 confidence: float = 0.95):
    """Assert that a Monte Carlo run's yield is at least ``at_least``, on the lower bound.

    The lower end of the Clopper–Pearson interval (``confidence``) must reach
    ``at_least``: a run of 100 patients that all pass does not prove a 99 %
    yield (its lower bound is 96.4 %).

    Parameters
    ----------
    result : MonteCarloResult
        The run.
    requirements : RequirementSet, "thesis-design", "thesis-mc" or a TOML path
        Default :data:`armctl.THESIS_MC_REQUIREMENTS`.
    at_least : float, default 0.99
        Required yield [-].
    confidence : float, default 0.95
        Level of the interval.

    Returns
    -------
    PassRate

    Raises
    ------
    AssertionError
        With the yield, its interval and the rows with failing patients.
    """
    __tracebackhide__ = True
    if not (0.0 <= at_least <= 1.0):
        raise ValueError(f"at_least must be in [0, 1], got {at_least!r}")
    reqs = None if requirements is None else as_requirement_set(requirements)
    y = pass_rate(result, reqs, confidence=confidence)
    if y.interval[0] < at_least:
        failing = [(r, k) for r, k in y.rows if k]
        lines = [f"yield below {100 * at_least:g} % (on the lower {100 * confidence:g} % "
                 f"Clopper-Pearson bound): {y._head()}"]
        if failing:
            lines.append("requirement rows with failing patients:")
            lines += [f"  {r.requirement} {r.dof}" + ("" if r.z0 is None else f" z0={r.z0:g}")
                      + f": {k} patients fail; worst {r.value:.4g} {r.unit} against bound "
                        f"{r.bound:.4g} {r.unit} (margin {r.margin:.4g} {r.unit})"
                      for r, k in failing]
        if len(y.diverged):
            lines.append(f"diverged patients (counted as failures): "
                         f"{', '.join(str(i) for i in y.diverged[:20])}")
        raise AssertionError("\n".join(lines))
    return y
