"""Linear versus nonlinear arm: the free response of Table 5.3 in three models.

Section 5.2 of the thesis (Figs. 5.1–5.5) compares its linear model with the
nonlinear one. The thesis's linear model (eq. 3.50) is the Taylor expansion
of eq. (3.43) about ``q = 0`` (upper arm at θ̃), which is not an
equilibrium: the arm rests near θ ≈ −θ̃. :func:`compare_models` therefore
simulates three models of the same scenario,

(a) ``"linear"`` -- the thesis's linear model, :func:`armctl.linear_system`,
    from its equilibrium under z0 (eq. 3.51) to its unforced one (eq. 3.52);
(b) ``"jacobian"`` -- the Jacobian linearization of the nonlinear arm
    (``control.linearize``) about its true unforced equilibrium
    (:func:`armctl.nonlinear_equilibrium`), from the nonlinear equilibrium
    under z0;
(c) ``"nonlinear"`` -- eq. (3.43), :func:`armctl.nonlinear_system`, the
    reference,

and measures how far (a) and (b) are from (c).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np

from . import thesis
from ._display import html_table, text_repr
from ._io import jsonable
from ._validate import (
    check_params,
    check_solve_ivp_method,
    check_tolerances,
    check_z0,
    positive_float,
    samples_per_interval,
)
from .linear import is_unstable, linear_matrices
from .model import equilibrium
from .nonlinear import check_explicit_stiffness, nonlinear_equilibrium, nonlinear_system
from .params import ArmParameters
from .response import free_response
from .tracking import UnstableSystemWarning

__all__ = ["COMPARED_MODELS", "ModelComparison", "compare_models"]

#: The three compared models, in the order (a), (b), (c) (``armctl._validate.MODELS``
#: is the package's list of simulation models).
COMPARED_MODELS: tuple[str, ...] = ("linear", "jacobian", "nonlinear")

_LABELS = {"linear": "(a) thesis linear model, eq. (3.50)",
           "jacobian": "(b) Jacobian linearization at the true equilibrium",
           "nonlinear": "(c) nonlinear model, eq. (3.43)"}


@dataclass(frozen=True, eq=False)
class ModelComparison:
    """Free responses of the three models and their deviations.

    Attributes
    ----------
    params : ArmParameters
        Arm parameters.
    z0 : float
        Base excitation removed at t = 0 [m].
    timepts : numpy.ndarray, shape (nt,)
        Time [s].
    responses : dict of str to numpy.ndarray, shape (n, nt)
        Absolute displacements of the coordinates ``params.model.dofs``
        [m, rad] of each model in :data:`COMPARED_MODELS` (θ measured from θ̃).
    initial, final : dict of str to numpy.ndarray, shape (n,)
        Each model's equilibrium under z0 (the initial state) and without
        excitation (the state it settles to) [m, rad].
    deviations : dict
        ``deviations[model][dof]`` for ``model`` in ``("linear",
        "jacobian")``: ``max_abs`` = max |q_model − q_nonlinear| and ``rms``
        (root mean square over the samples) [m or rad], ``final`` = the
        deviation at ``t_final`` [m or rad], ``amplitude`` = max − min of the
        nonlinear response [m or rad], and ``max_rel``, ``rms_rel`` = the
        first two divided by ``amplitude`` [-].
    solver : dict
        How the nonlinear model was integrated.
    status : str
        "ok", or "unstable" when model (a) or (b) has a pole with a positive
        real part (:attr:`max_pole_real`): the responses then grow without
        bound and the deviations mean nothing.
    max_pole_real : dict of str to float
        Largest real part of the poles of (a) and (b) [1/s].

    Notes
    -----
    All three responses are sampled on the same grid. The thesis's linear
    model and the nonlinear one come from :func:`armctl.free_response`
    (exact modal solution; ``control.input_output_response``), the Jacobian
    model from ``control.initial_response``.
    """

    params: ArmParameters
    z0: float
    timepts: np.ndarray = field(repr=False)
    responses: dict = field(repr=False)
    initial: dict = field(repr=False)
    final: dict = field(repr=False)
    deviations: dict = field(repr=False)
    solver: dict = field(repr=False)
    status: str = "ok"
    max_pole_real: dict = field(default_factory=dict)

    @property
    def dofs(self) -> tuple[str, ...]:
        """The coordinates of the arm model, in the order of the responses' rows."""
        return self.params.model.dofs

    @property
    def ok(self) -> bool:
        """True when :attr:`status` is "ok"."""
        return self.status == "ok"

    def to_dict(self, timeseries: bool = False) -> dict:
        """JSON-ready result; the time histories only if ``timeseries``."""
        out = {
            "status": self.status,
            "max_pole_real": dict(self.max_pole_real),
            "z0": self.z0,
            "t_final": float(self.timepts[-1]),
            "n_samples": int(self.timepts.size),
            "models": {m: _LABELS[m] for m in COMPARED_MODELS},
            "units": dict(self.params.model.dof_units),
            "initial": {m: dict(zip(self.dofs, self.initial[m].tolist(), strict=True))
                        for m in COMPARED_MODELS},
            "final": {m: dict(zip(self.dofs, self.final[m].tolist(), strict=True))
                      for m in COMPARED_MODELS},
            "deviations": {m: {d: dict(v) for d, v in self.deviations[m].items()}
                           for m in self.deviations},
            "solver": dict(self.solver),
        }
        if timeseries:
            out["timepts"] = self.timepts.tolist()
            out["responses"] = {m: self.responses[m].tolist() for m in COMPARED_MODELS}
        return jsonable(out)

    def better_model(self) -> dict[str, str]:
        """Per DOF, which linearization has the smaller RMS deviation."""
        return {d: min(("linear", "jacobian"), key=lambda m: self.deviations[m][d]["rms"])
                for d in self.dofs}

    def _title(self) -> str:
        flag = ""
        if not self.ok:
            bad = ", ".join(f"{m} {v:+.4g} 1/s" for m, v in self.max_pole_real.items() if v > 0)
            flag = f"  ** UNSTABLE ({bad}): the deviations mean nothing **"
        return (f"Free response after removing z0 = {self.z0:g} m, deviation from the "
                f"nonlinear model over [0, {self.timepts[-1]:g}] s{flag}")

    _HEADER = ("dof", "amplitude", "(a) max", "(a) rms", "(a) max/amp", "(b) max",
               "(b) rms", "(b) max/amp", "unit")

    def _rows(self):
        rows = []
        for d in self.dofs:
            a, b = self.deviations["linear"][d], self.deviations["jacobian"][d]
            rows.append([d, a["amplitude"], a["max_abs"], a["rms"], a["max_rel"],
                         b["max_abs"], b["rms"], b["max_rel"], self.params.model.dof_units[d]])
        return rows

    def _repr_html_(self):
        return html_table(self._HEADER, self._rows(), caption=self._title())

    __repr__ = text_repr

    def __str__(self):
        lines = [self._title(),
                 f"{'dof':>6} {'amplitude':>11} | {'(a) max':>10} {'rms':>10} {'max/amp':>8}"
                 f" | {'(b) max':>10} {'rms':>10} {'max/amp':>8}  unit"]
        for d, amp, a_max, a_rms, a_rel, b_max, b_rms, b_rel, unit in self._rows():
            lines.append(f"{d:>6} {amp:11.4e} | {a_max:10.3e} {a_rms:10.3e} {a_rel:8.3g} | "
                         f"{b_max:10.3e} {b_rms:10.3e} {b_rel:8.3g}  [{unit}]")
        lines.append("(a) = thesis linear model about q = 0; (b) = Jacobian linearization "
                     "about the nonlinear equilibrium")
        return "\n".join(lines)

    def plot(self, dofs=None, axes=None, t_max=None):
        """The three responses of each DOF (Figs. 5.1–5.5 of the thesis).

        Displacements are drawn in [mm] and angles in [deg] (absolute, θ
        from θ̃).

        Parameters
        ----------
        dofs : sequence of str, optional
            DOFs to draw (default every coordinate), one axis each.
        axes : sequence of matplotlib Axes, optional
            Axes to draw into (as many as ``dofs``).
        t_max : float, optional
            Right end of the time axis [s].

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        dofs = list(self.dofs) if dofs is None else [dofs] if isinstance(dofs, str) \
            else list(dofs)
        for d in dofs:
            if d not in self.dofs:
                raise ValueError(f"unknown dof {d!r}; choose from {list(self.dofs)}")
        new = axes is None
        if new:
            fig, axes = plt.subplots(len(dofs), 1, figsize=(8, 1.9 * len(dofs) + 1.2),
                                     sharex=True, squeeze=False)
            h = fig.get_figheight()
            fig.subplots_adjust(left=0.11, right=0.98, top=1 - 0.95 / h, bottom=0.5 / h,
                                hspace=0.12)
            axes = axes[:, 0]
        else:
            axes = np.atleast_1d(axes)
            if len(axes) != len(dofs):
                raise ValueError(f"need {len(dofs)} axes, got {len(axes)}")
            fig = axes[0].figure
        styles = {"linear": dict(ls="--", color="C0"), "jacobian": dict(ls=":", color="C2", lw=2),
                  "nonlinear": dict(ls="-", color="C3", lw=1)}
        for ax, d in zip(axes, dofs, strict=True):
            i = self.dofs.index(d)
            scale, unit = ((180 / math.pi, "deg") if self.params.model.dof_units[d] == "rad"
                           else (1e3, "mm"))
            for m in COMPARED_MODELS:
                ax.plot(self.timepts, scale * self.responses[m][i], label=_LABELS[m],
                        **styles[m])
            ax.set_ylabel(f"{d} [{unit}]")
            ax.grid(True, alpha=0.3)
            if t_max is not None:
                ax.set_xlim(0, t_max)
        axes[-1].set_xlabel("time [s]")
        if new:   # one legend above the panels, off the curves
            fig.suptitle(f"Free response after removing z0 = {self.z0:g} m", y=1 - 0.1 / h)
            fig.legend(*axes[0].get_legend_handles_labels(), loc="upper center", ncol=3,
                       fontsize=8, frameon=False, bbox_to_anchor=(0.5, 1 - 0.4 / h))
        else:
            axes[0].set_title(f"Free response after removing z0 = {self.z0:g} m")
            axes[0].legend(fontsize=7)
        return fig


def _deviation(model, ref):
    err = model - ref
    amplitude = float(np.max(ref) - np.min(ref))
    max_abs = float(np.max(np.abs(err)))
    rms = float(np.sqrt(np.mean(err**2)))
    rel = (lambda x: x / amplitude) if amplitude > 0 else (lambda x: math.inf if x else 0.0)
    return {"max_abs": max_abs, "rms": rms, "final": float(err[-1]), "amplitude": amplitude,
            "max_rel": rel(max_abs), "rms_rel": rel(rms)}


def _jacobian_model(p, z0, timepts):
    """Model (b): its absolute response, its equilibria under z0 and unforced, the poles.

    ``control.linearize`` of :func:`armctl.nonlinear_system` about the unforced
    nonlinear equilibrium at rest, started from the nonlinear equilibrium
    under z0; the poles of (a) and (b) as ``{"linear", "jacobian"}``.
    """
    rest = np.zeros(len(p.model.dofs))
    qc_f = nonlinear_equilibrium(p)
    qc_i = nonlinear_equilibrium(p, z0=z0)
    jac = control.linearize(nonlinear_system(p), np.concatenate([qc_f, rest]),
                            np.zeros(len(p.model.inputs)), copy_names=True)
    poles = {"linear": np.linalg.eigvals(linear_matrices(p)[0]),
             "jacobian": np.linalg.eigvals(np.asarray(jac.A))}
    rb = control.initial_response(jac, timepts, np.concatenate([qc_i - qc_f, rest]))
    return qc_f[:, None] + np.asarray(rb.outputs), qc_i, qc_f, poles


def compare_models(p: ArmParameters, z0: float = thesis.NOMINAL_Z0, t_final: float = 1.0,
                   dt: float = 1e-4, rtol: float = 1e-9, atol: float = 1e-12,
                   solve_ivp_method: str = "RK45") -> ModelComparison:
    """Table 5.3 free response of the linear, Jacobian and nonlinear models.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.
    z0 : float, default 0.15
        Base excitation the arm rests under before t = 0 [m] (section 5.2,
        the nominal 15 cm of Table 5.3).
    t_final : float, default 1.0
        Simulated time [s].
    dt : float, default 1e-4
        Output sampling interval [s]; ``t_final / dt`` must be an integer
        (as in :func:`armctl.monte_carlo`).
    rtol, atol : float
        Tolerances of the nonlinear integration (``scipy.integrate.solve_ivp``
        through ``control.input_output_response``) [-, m or rad].
    solve_ivp_method : str, default "RK45"
        ``solve_ivp`` method for the nonlinear model.

    Returns
    -------
    ModelComparison

    Raises
    ------
    TypeError
        If ``p`` is not ArmParameters.
    ValueError
        Naming the argument: z0 not one finite number, t_final or dt not
        positive and finite, ``t_final / dt`` not an integer, rtol/atol not
        positive, an unknown solve_ivp_method; parameters too stiff for an
        explicit solve_ivp_method
        (:func:`armctl.nonlinear.check_explicit_stiffness`).

    Warns
    -----
    UnstableSystemWarning
        When model (a) or (b) is unstable; the result's ``status`` is then
        "unstable".

    Notes
    -----
    Each model starts at rest in its own equilibrium under the constant
    excitation z0 and, with z0 = ż0 = T = 0 from t = 0 on, settles to its
    own unforced equilibrium -- the Table 5.3 scenario (eqs. 3.51, 3.52).
    (a) is eq. (3.50) in :func:`armctl.linear_system`'s deviation
    coordinates (absolute = ``equilibrium(p) + y``); (b) is
    ``control.linearize(nonlinear_system(p), x_e, 0)`` with ``x_e`` the
    nonlinear unforced equilibrium at rest (absolute = ``x_e + y``), started
    from the nonlinear equilibrium under z0; (c) is eq. (3.43).

    Examples
    --------
    >>> cmp = compare_models(ArmParameters.thesis(), z0=0.05, t_final=0.2, dt=1e-3)
    >>> sorted(cmp.responses)
    ['jacobian', 'linear', 'nonlinear']
    """
    check_params(p, "p")
    z0 = check_z0(z0)
    t_final = positive_float("t_final", t_final, "s")
    dt = positive_float("dt", dt, "s")
    n = samples_per_interval(t_final, dt) + 1
    rtol, atol = check_tolerances(rtol, atol, "m, rad")
    solve_ivp_method = check_solve_ivp_method(solve_ivp_method)
    timepts = np.linspace(0.0, t_final, n)

    # (a) the thesis's linear model
    ya = np.asarray(free_response(p, z0=z0, timepts=timepts, model="linear").outputs)
    # (b) Jacobian linearization of eq. (3.43) about its unforced equilibrium
    yb, qc_i, qc_f, poles = _jacobian_model(p, z0, timepts)
    max_real = {m: float(np.max(v.real)) for m, v in poles.items()}
    status = "unstable" if any(is_unstable(v) for v in poles.values()) else "ok"
    if status == "unstable":
        warnings.warn(f"compare_models: unstable model(s), largest pole real parts "
                      f"{max_real} 1/s; the responses grow without bound",
                      UnstableSystemWarning, stacklevel=2)

    # (c) the nonlinear model (raises if the simulation diverges); refuse at once a
    # simulation an explicit method would take minutes on.
    check_explicit_stiffness(poles["jacobian"], t_final, solve_ivp_method)
    yc = np.asarray(free_response(p, z0=z0, timepts=timepts, model="nonlinear",
                                  solve_ivp_method=solve_ivp_method, rtol=rtol,
                                  atol=atol).outputs)

    responses = {"linear": ya, "jacobian": yb, "nonlinear": yc}
    deviations = {m: {d: _deviation(responses[m][i], yc[i]) for i, d in enumerate(p.model.dofs)}
                  for m in ("linear", "jacobian")}
    return ModelComparison(
        params=p, z0=z0, timepts=timepts, responses=responses,
        initial={"linear": equilibrium(p, z0=z0), "jacobian": qc_i, "nonlinear": qc_i},
        final={"linear": equilibrium(p), "jacobian": qc_f, "nonlinear": qc_f},
        deviations=deviations,
        solver={"method": str(getattr(solve_ivp_method, "__name__", solve_ivp_method)),
                "rtol": rtol, "atol": atol, "dt": dt},
        status=status, max_pole_real=max_real)
