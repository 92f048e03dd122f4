"""The Table 5.3 scenario: free response from the excited to the unforced equilibrium.

The arm rests in its static equilibrium under a constant hand excitation z0
(eq. 3.51); at t = 0 the excitation is removed (z0 = ż0 = 0, T = 0) and the arm
settles to its unforced equilibrium (eq. 3.52). :func:`free_response`
simulates this, :func:`step_table` tabulates the step metrics of each absolute
displacement (the thesis's Table 5.3 and Figs. 5.9-5.13).

The linear response is computed exactly from the modal (eigen) decomposition
of the deviation system of :func:`armctl.linear_matrices`
(:func:`armctl.linear.modal_free_response`), no ODE solver.

A design whose response does not settle is flagged, never reported as
settled: :func:`step_table` marks a row ``"unstable"`` when the simulated
model has a pole with non-negative real part (eq. 3.50's, or those of the
nonlinear model's Jacobian :func:`armctl.linear.jacobian_matrix`;
:class:`armctl.UnstableSystemWarning`), and ``"not settled"`` when the last
sample is outside the settling band around the exact final equilibrium
(eq. 3.52, or the nonlinear model's; :class:`armctl.metrics.NotSettledWarning`);
such rows have ``settling_time = inf``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ._display import html_table, text_repr
from ._io import JsonResult, jsonable
from ._validate import (
    check_choice,
    check_model,
    check_params,
    check_solve_ivp_method,
    check_times,
    check_tolerances,
    check_z0,
    fraction,
    positive_float,
    reject_unknown,
)
from .linear import jacobian_matrix, linear_matrices, modal_free_response
from .metrics import (
    DEFINITIONS,
    SETTLING_THRESHOLD,
    NotSettledWarning,
    StepMetrics,
    step_metrics,
)
from .model import equilibrium
from .params import ArmParameters
from .stepbatch import check_excitations

__all__ = ["DEFAULT_SAMPLES", "StepRow", "StepTable", "free_response", "step_table"]

#: Default number of samples on [0, t_final] for :func:`step_table`: 0.1 ms
#: steps on the default 1 s. The interpolated metrics are converged there
#: (a 0.5 ms grid, the optimizer's, agrees to 0.2 %; docs/reproduction.md).
DEFAULT_SAMPLES = 10001

#: Default simulated time [s]: ten times θ's settling time in Table 5.3
#: (0.09 s), so the last sample is the settled value.
DEFAULT_T_FINAL = 1.0

def _label(dof: str) -> str:
    from .arms import coordinate

    return coordinate(dof).label


def _timepts(timepts, t_final):
    if timepts is None:
        return np.linspace(0.0, positive_float("t_final", t_final, "s"), DEFAULT_SAMPLES)
    t = check_times(timepts)
    if t[0] < 0:
        raise ValueError(f"timepts must start at t >= 0 [s], got {float(t[0])!r}")
    return t


def free_response(p: ArmParameters, z0=0.15, timepts=None, model="linear",
                  t_final=DEFAULT_T_FINAL, **kwargs) -> ct.TimeResponseData:
    """Free response of the arm released from its equilibrium under ``z0``.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    z0 : float, default 0.15
        Hand excitation held until ``t = 0`` [m] (Table 5.3: 0.05, 0.15,
        0.25).
    timepts : array_like, optional
        Output times [s]; default ``DEFAULT_SAMPLES`` points on
        ``[0, t_final]``.
    model : {"linear", "nonlinear"}
        ``"linear"``: eq. (3.50), starting at ``equilibrium(p, z0)``
        (eq. 3.51), exact modal solution. ``"nonlinear"``: eq. (3.43) via
        :func:`armctl.nonlinear_system` and
        :func:`control.input_output_response`, starting at
        ``nonlinear_equilibrium(p, z0)``.
    t_final : float, default 1.0
        Final time [s] when ``timepts`` is not given.
    **kwargs
        ``solve_ivp_method`` (default "BDF": the system is stiff) and
        ``rtol``/``atol`` (default 1e-8/1e-10 [m, rad]) for the nonlinear
        model; anything else raises TypeError.

    Returns
    -------
    control.TimeResponseData
        Outputs the coordinates ``p.model.dofs`` as **absolute**
        displacements [m, rad], states ``p.model.states`` (absolute),
        inputs all zero.

    Raises
    ------
    TypeError
        ``p`` not ArmParameters, or an unknown keyword.
    ValueError
        Naming the argument: a bad ``model``, ``z0``, ``t_final``,
        ``timepts``, ``solve_ivp_method``, ``rtol`` or ``atol``.
    armctl.tracking.SimulationError
        The nonlinear simulation diverged (non-finite states).

    Notes
    -----
    The thesis's scenario for Table 5.3 and Figs. 5.9-5.13: initial state
    eq. (3.51), final state eq. (3.52), inputs zero for t ≥ 0.

    Examples
    --------
    >>> p = ArmParameters.thesis()
    >>> r = free_response(p, z0=0.05)
    >>> bool(np.allclose(r.outputs[:, 0], equilibrium(p, z0=0.05)))
    True
    >>> bool(np.allclose(r.outputs[:, -1], equilibrium(p), atol=1e-12))
    True
    """
    method = check_solve_ivp_method(kwargs.pop("solve_ivp_method", "BDF"))
    rtol, atol = check_tolerances(kwargs.pop("rtol", 1e-8), kwargs.pop("atol", 1e-10))
    reject_unknown("free_response", kwargs)
    check_params(p, "p")
    check_model(model)
    z0 = check_z0(z0)
    t = _timepts(timepts, t_final)
    arm = p.model
    n, rest = len(arm.dofs), np.zeros(len(arm.dofs))
    if model == "linear":
        A, _ = linear_matrices(p)
        qf = equilibrium(p)
        x0 = np.concatenate([equilibrium(p, z0=z0) - qf, rest])
        with np.errstate(over="ignore", invalid="ignore"):
            dev = modal_free_response(A, x0, t, outputs=2 * n)
        states = dev + np.concatenate([qf, rest])[:, None]
        return ct.TimeResponseData(
            t, states[:n], states, np.zeros((len(arm.inputs), t.size)), sysname="arm_linear",
            output_labels=list(arm.dofs), state_labels=list(arm.states),
            input_labels=list(arm.inputs), title=f"free response, linear, z0={z0} m")
    from .nonlinear import nonlinear_equilibrium, nonlinear_system
    from .tracking import SimulationError

    sys = nonlinear_system(p)
    x0 = np.concatenate([nonlinear_equilibrium(p, z0=z0), rest])
    resp = ct.input_output_response(
        sys, t, np.zeros((len(arm.inputs), t.size)), x0, solve_ivp_method=method,
        solve_ivp_kwargs={"rtol": rtol, "atol": atol})
    if not np.all(np.isfinite(resp.outputs)):
        raise SimulationError(f"nonlinear free response diverged for z0={z0!r} m "
                              f"(solve_ivp_method={method!r}, rtol={rtol!r})")
    return resp


@dataclass(frozen=True)
class StepRow:
    """One row of a step table: metrics of one DOF at one excitation.

    Attributes
    ----------
    z0 : float
        Excitation removed at t = 0 [m].
    dof : str
        Coordinate of the arm model (``p.model.dofs``).
    metrics : StepMetrics
        Its step metrics (``metrics.status`` says whether it settled).
    unit : str
        Unit of the coordinate ("m", "rad").
    """

    z0: float
    dof: str
    metrics: StepMetrics
    unit: str = "m"

    @property
    def status(self) -> str:
        """``"settled"``, ``"not settled"`` or ``"unstable"`` (:data:`armctl.metrics.STATUSES`)."""
        return self.metrics.status

    @property
    def settled(self) -> bool:
        """True if this DOF settled within the simulated time."""
        return self.metrics.settled

    def __str__(self) -> str:
        m = self.metrics
        return (f"{_label(self.dof)} at z0 = {100 * self.z0:g} cm: ts {m.settling_time:.4f} "
                f"[s], OS {m.overshoot:.4f} [%] ({m.status})")

    def _repr_html_(self) -> str:
        m = self.metrics
        return html_table(["DOF", "z0 [cm]", "ts [s]", "OS [%]", "status"],
                          [(_label(self.dof), 100 * self.z0, m.settling_time, m.overshoot,
                            m.status)])

    def to_dict(self) -> dict:
        """``{"z0", "dof", "unit", <metric fields>, "status", "settled", "risen"}`` (strict JSON).

        Non-finite metrics (``settling_time`` of an unsettled row) are None.
        """
        d = {"z0": self.z0, "dof": self.dof, "unit": self.unit}
        m = self.metrics.to_dict()
        m.pop("definition")
        d.update(m)
        return d


@dataclass(frozen=True)
class StepTable(JsonResult):
    """Result of :func:`step_table`: rows plus the responses they came from.

    Attributes
    ----------
    rows : tuple of StepRow
        One per (z0, dof), z0-major.
    definition : str
        Step-metric definition (:data:`armctl.metrics.DEFINITIONS`).
    model : str
        ``"linear"`` or ``"nonlinear"``.
    responses : dict
        ``{z0: control.TimeResponseData}``.
    settling_threshold : float
        Width of the settling band (fraction, 0.02 = 2 %).
    steady_state : tuple of float
        The exact final equilibrium each response must reach [m, rad]
        (eq. 3.52 for the linear model, the nonlinear model's own).
    max_pole_real_part : float or None
        Largest real part of the poles [1/s] of the simulated model
        (the linear model's, or those of the nonlinear model's Jacobian about
        its unforced equilibrium, :func:`armctl.linear.jacobian_matrix`); ``>= 0``
        makes every row ``"unstable"``.
    """

    rows: tuple
    definition: str
    model: str
    responses: dict = field(repr=False, compare=False)
    settling_threshold: float = SETTLING_THRESHOLD
    steady_state: tuple = field(default=(), repr=False)
    max_pole_real_part: float | None = None

    @property
    def status(self) -> str:
        """``"unstable"`` or ``"not settled"`` if any row is, else ``"settled"``."""
        statuses = {r.status for r in self.rows}
        for s in ("unstable", "not settled"):
            if s in statuses:
                return s
        return "settled"

    @property
    def settled(self) -> bool:
        """True if every row settled."""
        return self.status == "settled"

    def unsettled(self) -> tuple:
        """The rows that did not settle (unstable or not settled by the last sample)."""
        return tuple(r for r in self.rows if not r.settled)

    @property
    def dofs(self) -> tuple[str, ...]:
        """The coordinates of the rows, in the arm model's order."""
        return tuple(dict.fromkeys(r.dof for r in self.rows))

    def with_definition(self, definition) -> StepTable:
        """The same responses measured with another step-metric definition."""
        check_choice("definition", definition, DEFINITIONS)
        steady = np.asarray(self.steady_state) if len(self.steady_state) else None
        units = {r.dof: r.unit for r in self.rows}
        return _tabulate(self.responses, definition, self.model, self.settling_threshold,
                         steady, self.max_pole_real_part, units)

    def get(self, z0, dof) -> StepMetrics:
        """Metrics of ``dof`` at excitation ``z0`` [m]."""
        for row in self.rows:
            if np.isclose(row.z0, z0) and row.dof == dof:
                return row.metrics
        raise KeyError(f"no row for z0={z0!r}, dof={dof!r}")

    def to_dict(self) -> dict:
        """``{"definition", "model", "status", "settled", ..., "rows": [...]}`` (strict JSON)."""
        return jsonable({"definition": self.definition, "model": self.model,
                         "status": self.status, "settled": self.settled,
                         "settling_threshold": self.settling_threshold,
                         "max_pole_real_part": self.max_pole_real_part,
                         "rows": [r.to_dict() for r in self.rows]})

    def flags(self) -> list[str]:
        """One line per problem (unstable model, DOFs not settled); empty if all settled."""
        lines = []
        if self.status == "unstable":
            about = ("the linear model" if self.model == "linear"
                     else "the nonlinear model's Jacobian at its equilibrium")
            lines.append(f"UNSTABLE: {about} has a pole with real part "
                         f"{self.max_pole_real_part:+.4g} 1/s >= 0; the response diverges "
                         "(ts = inf, OS = inf)")
        bad = [r for r in self.rows if r.status == "not settled"]
        if bad:
            which = ", ".join(f"{r.dof} at {100 * r.z0:g} cm" for r in bad)
            t_end = max(float(resp.time[-1]) for resp in self.responses.values())
            lines.append(f"NOT SETTLED by t = {t_end:g} s (ts = inf): {which}")
        return lines

    __repr__ = text_repr

    def __str__(self) -> str:
        z0s = sorted({r.z0 for r in self.rows})
        head = f"{'DOF':<20}" + "".join(
            f"| {f'z0 = {100 * z:g} cm':<12}{'ts [s]':>8}  {'OS [%]':>9}  " for z in z0s)
        lines = [f"step metrics, {self.model} model, definition {self.definition!r}: "
                 f"{self.status}", head, "-" * len(head)]
        for dof in self.dofs:
            line = f"{_label(dof):<20}"
            for z in z0s:
                m = self.get(z, dof)
                mark = "" if m.settled else "!"
                line += f"| {mark:<12}{m.settling_time:>8.4f}  {m.overshoot:>9.4f}  "
            lines.append(line)
        return "\n".join(lines + self.flags())

    def _repr_html_(self) -> str:
        rows = [(_label(r.dof), 100 * r.z0, r.metrics.settling_time, r.metrics.overshoot,
                 r.status) for r in self.rows]
        caption = (f"step metrics, {self.model} model, definition {self.definition!r}: "
                   f"{self.status}")
        extra = self.flags()
        if extra:
            caption += " — " + "; ".join(extra)
        return html_table(["DOF", "z0 [cm]", "ts [s]", "OS [%]", "status"], rows,
                          caption=caption)

    def plot(self, axes=None, t_max=None, dofs=None, title=None, marks=False):
        """Absolute displacement against time, one panel per DOF, one line per z0.

        The analog of Figs. 5.9-5.13; the legend gives each line's settling
        time and overshoot (or its status if it did not settle).

        Parameters
        ----------
        axes : sequence of matplotlib axes, optional
            One per DOF of ``dofs`` (default: a new figure, one panel each).
        t_max : float, optional
            Plot only ``t <= t_max`` [s]; by default every sample is drawn and
            the axes show three times the longest settling time (the
            transient), the whole horizon when a response did not settle.
        dofs : sequence of str, optional
            Which coordinates to draw (default every one of the table's).
        title : str, optional
            Title of the first panel (default: model and status).
        marks : bool, default False
            Also mark each line's metrics (:meth:`StepMetrics.plot`).

        Returns
        -------
        numpy.ndarray of matplotlib.axes.Axes
        """
        import matplotlib.pyplot as plt

        dofs = self.dofs if dofs is None else tuple(dofs)
        units = {r.dof: r.unit for r in self.rows}
        for dof in dofs:
            check_choice("dofs", dof, self.dofs)
        new = axes is None
        if new:
            fig, axes = plt.subplots(len(dofs), 1, figsize=(9, 1.7 * len(dofs) + 0.9),
                                     sharex=True, squeeze=False)
            fig.subplots_adjust(left=0.1, right=0.66, top=1 - 0.45 / fig.get_figheight(),
                                bottom=0.5 / fig.get_figheight(), hspace=0.15)
        axes = np.asarray(axes).ravel()
        view = t_max       # the axes' range; without t_max every sample is drawn
        if t_max is None:
            ts = [r.metrics.settling_time for r in self.rows if r.dof in dofs]
            if all(math.isfinite(v) for v in ts) and ts:
                view = 3.0 * max(ts)
        if axes.size != len(dofs):
            raise ValueError(f"axes must hold one axes per DOF ({len(dofs)}), got {axes.size}")
        for z0, resp in self.responses.items():
            keep = slice(None) if t_max is None else resp.time <= t_max
            for ax, dof in zip(axes, dofs, strict=True):
                m = self.get(z0, dof)
                note = (f"ts {m.settling_time:.4f} s, OS {m.overshoot:.2f} %" if m.settled
                        else m.status)
                (line,) = ax.plot(resp.time[keep], resp.outputs[self.dofs.index(dof)][keep],
                                  label=f"z0 = {100 * z0:g} cm ({note})")
                if marks:
                    m.plot(ax, color=line.get_color())
        for ax, dof in zip(axes, dofs, strict=True):
            ax.set_ylabel(f"{_label(dof)} [{units[dof]}]")
            ax.grid(True, alpha=0.3)
            if new:   # beside the panel, off the data
                ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8,
                          frameon=False)
            else:
                ax.legend(loc="best", fontsize=7)
            if view is not None:
                ax.set_xlim(0.0, view)
        axes[0].set_title(title or f"free response, {self.model} model ({self.status})")
        axes[-1].set_xlabel("time [s]")
        return axes


def _tabulate(responses, definition, model, settling_threshold, steady_state, max_re, units):
    """Rows of a :class:`StepTable` from the responses, flags included.

    ``units`` maps each coordinate, in the outputs' order, to its unit.
    """
    unstable = max_re is not None and max_re >= 0.0
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotSettledWarning)   # one warning below instead
        for z, resp in responses.items():
            ms = step_metrics(resp.time, resp.outputs, definition=definition,
                              settling_threshold=settling_threshold,
                              steady_state=steady_state)
            if unstable:
                ms = tuple(m.with_status("unstable") for m in ms)
            rows.extend(StepRow(z, dof, m, units[dof]) for dof, m in zip(units, ms, strict=True))
    steady = () if steady_state is None else tuple(float(v) for v in steady_state)
    table = StepTable(tuple(rows), definition, model, responses, settling_threshold, steady,
                      max_re)
    flags = table.flags()
    if flags:
        from .tracking import UnstableSystemWarning

        category = UnstableSystemWarning if unstable else NotSettledWarning
        warnings.warn("step_table: " + "; ".join(flags), category, stacklevel=3)
    return table


def step_table(p: ArmParameters, z0=(0.05, 0.15, 0.25), model="linear",
               definition="matlab-r2021a", t_final=DEFAULT_T_FINAL, timepts=None,
               settling_threshold=SETTLING_THRESHOLD, **kwargs) -> StepTable:
    """Settling time and overshoot of every DOF, the thesis's Table 5.3.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters (Table 5.2: ``ArmParameters.thesis()``).
    z0 : float or sequence of float, default (0.05, 0.15, 0.25)
        Excitations removed at t = 0 [m] (Table 5.3's, ``armctl.thesis.TABLE_5_3_Z0``).
    model : {"linear", "nonlinear"}
        Model to simulate (:func:`free_response`).
    definition : {"matlab-r2021a", "matlab", "python-control"}
        Step-metric definition (:func:`armctl.step_metrics`); the thesis
        uses ``"matlab-r2021a"``.
    t_final : float, default 1.0
        Simulated time [s]; ``yfinal`` is the last sample.
    timepts : array_like, optional
        Sample times [s] (default ``DEFAULT_SAMPLES`` points on
        ``[0, t_final]``).
    settling_threshold : float, default 0.02
        Width of the settling band (:func:`armctl.step_metrics`; 2 % is
        MATLAB's default, the thesis's).
    **kwargs
        Passed to :func:`free_response` (nonlinear solver options).

    Returns
    -------
    StepTable
        Rows ``(z0, dof, metrics)`` with a ``status`` each, JSON via
        :meth:`StepTable.to_dict`.

    Warns
    -----
    armctl.UnstableSystemWarning
        If the model is unstable (a pole with real part ≥ 0, see
        :attr:`StepTable.max_pole_real_part`): every row ``"unstable"``, ts and OS inf.
    armctl.metrics.NotSettledWarning
        If a DOF of a stable model has not settled by the last sample (its
        last sample is outside the settling band around the exact final
        equilibrium): ``"not settled"``, ts inf.

    Notes
    -----
    The metrics are those of the **absolute** displacements (equilibrium
    plus deviation) with ``yinit = 0``, as the thesis's MATLAB ``stepinfo``
    calls; see ``docs/reproduction.md``.

    Examples
    --------
    >>> tab = step_table(ArmParameters.thesis(), z0=0.15)
    >>> round(tab.get(0.15, "z1").settling_time, 4), tab.status  # Table 5.3: 0.0342
    (0.0338, 'settled')
    """
    check_params(p, "p")
    check_model(model)
    check_choice("definition", definition, DEFINITIONS)
    settling_threshold = fraction("settling_threshold", settling_threshold)
    z0s = check_excitations(z0)
    responses = {}
    for z in z0s:
        responses[z] = free_response(p, z0=z, timepts=timepts, model=model, t_final=t_final,
                                     **kwargs)
    if model == "linear":
        A, final = linear_matrices(p)[0], equilibrium(p)
    else:
        from .nonlinear import nonlinear_equilibrium

        A, final = jacobian_matrix(p), nonlinear_equilibrium(p)
    max_re = float(np.max(np.linalg.eigvals(A).real))
    return _tabulate(responses, definition, model, settling_threshold, final, max_re,
                     p.model.dof_units)
