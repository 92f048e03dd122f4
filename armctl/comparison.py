"""The thesis's open-loop feedforward against feedback controllers, on the uncertain arm.

:func:`compare_controllers` runs, for the open-loop feedforward (the thesis,
chapter 4) and each controller of :mod:`armctl.controllers`:

nominal response
    The nominal arm released from its equilibrium under z0 = 0.15 m:
    settling time and overshoot of each absolute displacement with the
    MATLAB R2021a ``stepinfo`` definitions of Table 5.3
    (:func:`armctl.step_metrics`, ``definition="matlab-r2021a"``).
Monte Carlo
    The same patients (same seed) as :func:`armctl.monte_carlo`: final-error
    statistics per DOF (mean, std, p99 and max of |e|), peak torque and the
    fraction of patients whose torque reaches the limit.
stability
    Patients whose linearized closed loop (their own Jacobian at their final
    state, with the controller's linearized law) has every pole in the left
    half-plane.
margins
    Gain and phase margins of the loop broken at the torque input
    (``control.stability_margins``; none for the open loop).
transmissibility
    Peak over 0.1–1000 Hz of the z0 → θ gain of the linearized closed loop
    against the open loop's (ż0 = s·z0 folded in, as
    :func:`armctl.transmissibility` does).
sensor noise
    RMS torque over 1 s of the nominal arm at rest under the sensor noise of
    :data:`armctl.controllers.DEFAULT_SENSOR_NOISE` (8 seeded noise
    realisations), i.e. what the sensors alone make the actuator do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import _validate
from ._display import html_table, text_repr
from ._io import JsonResult, jsonable
from .arms import arm_model
from .closedloop import SensorNoise, simulate_closed_loop_batch
from .controllers import (
    CONTROLLERS,
    DEFAULT_SENSOR_NOISE,
    Controller,
    arm_linearization,
    make_controller,
)
from .engine import as_engine
from .integrators import batch_jacobian
from .metrics import step_metrics
from .nonlinear import accelerations, nonlinear_equilibrium
from .params import ArmParameters
from .patients import DEFAULT_Z0_RANGE
from .thesis import MONTE_CARLO, TORQUE_LIMIT

__all__ = ["ControllerComparison", "ControllerRow", "compare_controllers", "OPEN_LOOP"]

#: Name of the open-loop (feedforward only, the thesis's) entry.
OPEN_LOOP = "open loop"
_DEFAULT = ("lqr", "lqi", "lqg", "pid", "smc")
_BAND_HZ = (0.1, 1000.0)
_NOISE_SEEDS = 8


@dataclass(frozen=True, eq=False)
class ControllerRow:
    """Every metric of one controller (or the open loop).

    Attributes
    ----------
    name : str
        "open loop", "LQR", "LQI", "LQG", "PID" or "SMC".
    settling_time, overshoot : dict
        Nominal response per DOF [s], [%] (MATLAB R2021a definitions).
    final_errors : dict
        Per DOF: ``mean``, ``std`` of the final error and ``p99``, ``max``
        of its magnitude over the "ok" patients [m or rad].
    peak_torque : float
        Largest |T| over all patients and times [N·m].
    at_limit : float
        Fraction of the patients whose |T| reaches the limit [-].
    stable : int
        Patients whose linearized closed loop is stable.
    n : int
        Patients simulated.
    gain_margin : float
        At the torque input [-] (inf: no phase crossover; NaN: open loop).
    phase_margin : float
        [deg] (NaN for the open loop).
    transmissibility_peak : float
        Peak |z0 → θ| gain [rad/m] of the linearized loop.
    transmissibility_peak_hz : float
        Its frequency [Hz].
    noise_rms_torque : float
        RMS torque caused by the sensor noise alone [N·m].
    errors_sample : numpy.ndarray, shape (k, nq, nt)
        Error histories of a seeded sample of patients (for :meth:`plot`).
    """

    name: str
    settling_time: dict
    overshoot: dict
    final_errors: dict
    peak_torque: float
    at_limit: float
    stable: int
    n: int
    gain_margin: float
    phase_margin: float
    transmissibility_peak: float
    transmissibility_peak_hz: float
    noise_rms_torque: float
    errors_sample: np.ndarray = field(repr=False, default=None)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (without the history sample).

        Non-finite numbers become null; ``gain_margin_infinite`` and
        ``phase_margin_infinite`` tell an infinite margin (no crossover) from
        a missing one (the open loop has no loop to break).
        """
        flags = {"gain_margin_infinite": math.isinf(self.gain_margin),
                 "phase_margin_infinite": math.isinf(self.phase_margin)}
        return jsonable(flags | {k: getattr(self, k) for k in (
            "name", "settling_time", "overshoot", "final_errors", "peak_torque", "at_limit",
            "stable", "n", "gain_margin", "phase_margin", "transmissibility_peak",
            "transmissibility_peak_hz", "noise_rms_torque")})


def _scale(unit):
    """Display scale and unit of an error in ``unit`` ("m" or "rad")."""
    return (1e3, "mm") if unit == "m" else (180.0 / math.pi, "deg")


@dataclass(frozen=True, eq=False)
class ControllerComparison(JsonResult):
    """Result of :func:`compare_controllers`: one :class:`ControllerRow` per entry.

    Attributes
    ----------
    rows : tuple of ControllerRow
        The open loop first, then the controllers.
    settings : dict
        n, seed, z0 of the nominal response, torque limit, noise.
    timepts : numpy.ndarray
        Times of the error histories [s].
    sampled : armctl.sampled.SampledComparison or None
        The sampled-data laws that an exoskeleton runs, on the same patients
        (``compare_controllers(sample_time=...)``); the rows above are the
        ideal continuous-time designs.
    """

    rows: tuple
    settings: dict
    timepts: np.ndarray = field(repr=False, default=None)
    sampled: object = field(repr=False, default=None)

    def __getitem__(self, name) -> ControllerRow:
        for r in self.rows:
            if r.name.lower() == str(name).lower():
                return r
        raise KeyError(f"no controller {name!r} in the comparison; have "
                       f"{[r.name for r in self.rows]}")

    # -- tables -----------------------------------------------------------------
    @property
    def _model(self):
        return arm_model(self.settings.get("arm", "thesis"))

    def tables(self) -> list:
        """``[(caption, header, rows)]``: the nominal, Monte Carlo and robustness tables."""
        s = self.settings
        dofs, units = self._model.dofs, self._model.dof_units
        h1 = ["controller"] + [f"ts {d} [s]" for d in dofs] + [f"OS {d} [%]" for d in dofs]
        r1 = [[r.name] + [r.settling_time[d] for d in dofs] + [r.overshoot[d] for d in dofs]
              for r in self.rows]
        h2 = ["controller", "DOF", "mean", "std", "p99 |e|", "max |e|", "unit"]
        r2 = []
        for r in self.rows:
            for d in dofs:
                k, unit = _scale(units[d])
                f = r.final_errors[d]
                r2.append([r.name, d, k * f["mean"], k * f["std"], k * f["p99"], k * f["max"],
                           unit])
        a = self._model.actuated
        h3 = ["controller", "stable", "peak |T| [N·m]", "at limit [%]", "GM [-]", "PM [deg]",
              f"|z0→{'θ' if a == 'theta' else a}| peak [{units[a]}/m]", "at [Hz]",
              "noise RMS T [N·m]"]
        r3 = [[r.name, f"{r.stable}/{r.n}", r.peak_torque, 100.0 * r.at_limit, r.gain_margin,
               r.phase_margin, r.transmissibility_peak, r.transmissibility_peak_hz,
               r.noise_rms_torque] for r in self.rows]
        return [
            (f"Ideal (continuous-time laws, ideal measurements). Nominal arm released from "
             f"z0 = {s['z0']:g} m: settling time and overshoot "
             "(MATLAB R2021a stepinfo, Table 5.3's definitions)", h1, r1),
            (f"Ideal. Final errors at t = {s['t_final']:g} s over {s['n']} patients (seed "
             f"{s['seed']}), simulated − reference", h2, r2),
            (f"Ideal. Stability (closed-loop poles of each patient's linearization), torque "
             f"(limit ±{s['torque_limit']:g} N·m), margins at the continuous loop's torque "
             f"input, z0 → "
             f"{'θ' if a == 'theta' else a} transmissibility, RMS torque from sensor noise",
             h3, r3),
        ]

    __repr__ = text_repr

    def __str__(self) -> str:
        from ._display import format_cell
        out = []
        for caption, header, rows in self.tables():
            cells = [[format_cell(c, 4) for c in row] for row in rows]
            widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
            out.append(caption)
            out.append("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
            out += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
            out.append("")
        if self.sampled is not None:
            out = [f"Sampled-data laws (the loop that runs): {self.sampled}", ""] + out
        return "\n".join(out).rstrip()

    def _repr_html_(self) -> str:
        head = "" if self.sampled is None else html_table(
            *self.sampled.header_rows(), caption=f"Sampled-data laws: {self.sampled.hardware}")
        return head + "".join(html_table(h, r, caption=c) for c, h, r in self.tables())

    def to_dict(self) -> dict:
        """Settings, every row's metrics and the sampled-data rows (JSON-ready)."""
        return jsonable({"settings": self.settings, "rows": [r.to_dict() for r in self.rows],
                         "sampled": None if self.sampled is None else self.sampled.to_dict()})

    def plot(self, fig=None):
        """Error histories (θ [deg] and y1 [mm]) of the sampled patients, one column per
        controller, the same y scale along each row.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        rows = [r for r in self.rows if r.errors_sample is not None]
        ncol = max(len(rows), 1)
        if fig is None:
            fig = plt.figure(figsize=(min(1.75 * ncol + 0.9, 11.0), 4.6))
        axes = fig.subplots(2, ncol, sharex=True, sharey="row", squeeze=False)
        fig.subplots_adjust(left=0.09, right=0.99, top=0.84, bottom=0.12, wspace=0.12,
                            hspace=0.18)
        t = self.timepts
        dofs = self._model.dofs
        for j, r in enumerate(rows):
            for i, (dof, label, k, unit) in enumerate((("theta", "θ", 180 / math.pi, "deg"),
                                                        ("y1", "y1", 1e3, "mm"))):
                ax = axes[i, j]
                e = k * r.errors_sample[:, dofs.index(dof)]
                gap = np.full((e.shape[0], 1), np.nan)   # one Line2D: histories joined by NaN
                ax.plot(np.hstack([np.broadcast_to(t, e.shape), gap]).ravel(),
                        np.hstack([e, gap]).ravel(), lw=0.6, color=f"C{j}", alpha=0.7)
                ax.grid(True, alpha=0.3)
                ax.tick_params(labelsize=8)
                if j == 0:
                    ax.set_ylabel(f"{label} error [{unit}]", fontsize=9)
                if i == 0:
                    ax.set_title(r.name, fontsize=10)
                else:
                    ax.set_xlabel("t [s]", fontsize=9)
        k = rows[0].errors_sample.shape[0] if rows else 0
        fig.suptitle(f"Tracking errors (simulated − reference) of {k} seeded patients of "
                     f"{self.settings['n']}, same patients in every column", fontsize=10)
        return fig


# ---------------------------------------------------------------------------
# The metrics
# ---------------------------------------------------------------------------
def _null_controller(p) -> Controller:
    """The open loop as a controller record (zero feedback), for the shared simulations."""
    A, B, x_e = arm_linearization(p)
    return Controller(name=OPEN_LOOP, kind="none", params=p, measured=(p.model.actuated,),
                      Ac=np.zeros((0, 0)), Bc=np.zeros((0, 1)), Cc=np.zeros((1, 0)),
                      Dc=np.zeros((1, 1)), Baw=np.zeros(0), states=(), A=A, B=B,
                      equilibrium=x_e)


def _nominal(p, c, z0, t):
    q0 = nonlinear_equilibrium(p, z0=z0)[None]
    r = simulate_closed_loop_batch(p, c, [p], q0, t)
    m = step_metrics(t, r.positions[0], definition="matlab-r2021a")
    dofs = p.model.dofs
    return ({d: mm.settling_time for d, mm in zip(dofs, m, strict=True)},
            {d: mm.overshoot for d, mm in zip(dofs, m, strict=True)})


def _noise_rms(p, c, t, noise):
    q = np.repeat(nonlinear_equilibrium(p)[None], _NOISE_SEEDS, axis=0)
    r = simulate_closed_loop_batch(p, c, [p] * _NOISE_SEEDS, q, t, noise=noise,
                                   indices=np.arange(_NOISE_SEEDS))
    return float(np.sqrt(np.mean((r.torque - r.feedforward_torque) ** 2)))


def _input_columns(p):
    """∂ẋ/∂z0 and ∂ẋ/∂ż0 at the equilibrium (exact: the model is affine in them)."""
    q = nonlinear_equilibrium(p)
    P = p.to_dict()
    z = np.zeros(q.size)
    a0 = accelerations(q, z, P)
    bz = np.concatenate([z, accelerations(q, z, P, z0=1.0) - a0])
    bd = np.concatenate([z, accelerations(q, z, P, dz0=1.0) - a0])
    return bz, bd


def _transmissibility_peak(Acl, bz, bd, actuated):
    """Peak |z0 → q_a| gain of the linear closed loop ``Acl`` and its frequency [Hz]."""
    nx = Acl.shape[0]
    Bz = np.concatenate([bz, np.zeros(nx - bz.size)])
    Bd = np.concatenate([bd, np.zeros(nx - bd.size)])
    f = np.geomspace(*_BAND_HZ, 4000)
    s = 2j * np.pi * f
    lhs = s[:, None, None] * np.eye(nx) - Acl
    rhs = Bz[None, :, None] + s[:, None, None] * Bd[None, :, None]
    g = np.abs(np.linalg.solve(lhs, rhs)[:, actuated, 0])
    i = int(np.argmax(g))
    return float(g[i]), float(f[i])


def _stable_patients(c, params, q_final):
    """Count patients whose closed-loop linearization at their final state is stable."""
    ok = np.all(np.isfinite(q_final), axis=1)
    n_ok = int(ok.sum())
    if not n_ok:
        return 0
    P = {k: (np.asarray(v)[ok] if np.ndim(v) else v) for k, v in params.items()}
    nq = q_final.shape[1]
    ns = 2 * nq
    x = np.vstack([q_final[ok].T, np.zeros((nq, n_ok))])
    A = np.moveaxis(batch_jacobian(P, x), 2, 0)                  # (n, ns, ns)
    # B is the torque column of each patient (exact difference: affine in T).
    qd = np.zeros((nq, n_ok))
    Bl = accelerations(x[:nq], qd, P, torque=1.0) - accelerations(x[:nq], qd, P)
    B = np.concatenate([np.zeros((n_ok, nq)), Bl.T], axis=1)[:, :, None]
    Ac, Bc, Cc, Dc = c.linearized()
    Cm = np.eye(ns)[c.measured_index]
    nc = c.nstates
    top = np.concatenate([A - B @ (Dc @ Cm)[None], np.broadcast_to(-B @ Cc[None],
                                                                   (n_ok, ns, nc))], axis=2)
    bot = np.broadcast_to(np.hstack([Bc @ Cm, Ac])[None], (n_ok, nc, ns + nc))
    M = np.concatenate([top, bot], axis=1)
    return int(np.sum(np.max(np.linalg.eigvals(M).real, axis=1) < 0.0))


def _mc_stats(final_errors, status, dofs):
    ok = status == "ok"
    out = {}
    for i, d in enumerate(dofs):
        e = final_errors[ok, i]
        e = e[np.isfinite(e)]
        if e.size == 0:
            out[d] = {k: float("nan") for k in ("mean", "std", "p99", "max")}
            continue
        out[d] = {"mean": float(np.mean(e)), "std": float(np.std(e)),
                  "p99": float(np.percentile(np.abs(e), 99)), "max": float(np.max(np.abs(e)))}
    return out


def compare_controllers(p: ArmParameters, controllers=None, n: int = 1000, seed: int = 0, *,
                        z0: float = 0.15, noise=None, torque_limit: float = TORQUE_LIMIT,
                        history_sample: int = 20, engine=None, open_loop=None,
                        sample_time: float | None = 1e-3) -> ControllerComparison:
    """Compare the open-loop feedforward (the thesis) with feedback controllers.

    Parameters
    ----------
    p : ArmParameters
        Nominal parameters (Table 5.2).
    controllers : sequence of str or Controller, optional
        Default ``("lqr", "lqi", "lqg", "pid", "smc")`` with their default
        designs (:func:`armctl.make_controller`).
    n : int, default 1000
        Monte Carlo patients (the thesis's study; same patients as
        :func:`armctl.monte_carlo` with the same seed).
    seed : int, default 0
        Root seed of the patients.
    z0 : float, default 0.15
        Excitation of the nominal response [m].
    noise : SensorNoise or dict, optional
        Sensor noise of the noise study; default
        :data:`armctl.controllers.DEFAULT_SENSOR_NOISE` every 4 ms, seed 0.
        (The Monte Carlo itself is noise-free, so that its final errors
        measure the patients' model mismatch.)
    torque_limit : float, default 60
        Saturation [N·m] (section 5.5).
    history_sample : int, default 20
        Patients whose error histories are kept for :meth:`ControllerComparison.plot`.
    engine : armctl.Engine, optional
        Where each controller's Monte Carlo runs (:func:`armctl.monte_carlo`);
        default ``Engine()``, in this process.
    open_loop : MonteCarloResult, optional
        The open-loop run of the same patients, ``monte_carlo(p, n=n,
        seed=seed)``, when it has been run already (the report shares its
        Monte Carlo section's): used instead of simulating them again.
    sample_time : float or None, default 1e-3
        [s]. Also run the sampled-data laws of :mod:`armctl.sampled` (discrete
        LQG, PID and sliding mode with a one-sample delay, the encoder, the y1
        sensor and the actuator lag; :func:`armctl.sampled.compare_sampled`) and
        the open loop on the same patients, into ``.sampled``. None: only the
        continuous-time designs on ideal measurements (the rows, labelled "ideal"
        where they are shown).

    Returns
    -------
    ControllerComparison

    Examples
    --------
    >>> cmp = compare_controllers(ArmParameters.thesis(), ["lqi"], n=4)
    >>> [r.name for r in cmp.rows], cmp["LQI"].stable
    (['open loop', 'LQI'], 4)
    """
    from .montecarlo import monte_carlo
    _validate.check_params(p, "p")
    engine = as_engine(engine)
    n = _validate.check_int("n", n, 1)
    seed = _validate.check_int("seed", seed, 0)
    z0 = _validate.finite_float("z0", z0, "m")
    torque_limit = _validate.positive_float("torque_limit", torque_limit, "N·m")
    if sample_time is not None:
        sample_time = _validate.positive_float("sample_time", sample_time, "s")
    ctrls = _controllers(p, controllers, torque_limit)
    arm = p.model.name
    noise = _sensor_noise(p, noise)
    if open_loop is not None:
        _check_open_loop(open_loop, p, n, seed, torque_limit)
    t = np.linspace(0.0, 1.0, 1001)
    rows = []
    entries = [(None, _null_controller(p))] + [(c, c) for c in ctrls]
    for ctrl, sim in entries:
        ts, os_ = _nominal(p, sim, z0, t)
        if ctrl is None and open_loop is not None:
            mc = open_loop
        else:
            mc = monte_carlo(p, n=n, seed=seed, histories=False, history_sample=history_sample,
                             torque_limit=torque_limit, controller=ctrl, engine=engine)
        rows.append(_row(p, ctrl, sim, mc, ts, os_, t, noise, torque_limit, history_sample))
    settings = {"n": n, "seed": seed, "z0": z0, "t_final": 1.0, "torque_limit": torque_limit,
                "noise": noise.to_dict(), "metric_definition": "matlab-r2021a",
                "monte_carlo_noise": None}
    if arm != "thesis":
        settings["arm"] = arm
    return ControllerComparison(rows=tuple(rows), settings=settings, timepts=t,
                                sampled=_sampled(p, n, seed, sample_time, engine))


def _row(p, ctrl, sim, mc, ts, os_, t, noise, torque_limit, history_sample) -> ControllerRow:
    """One row of the comparison from the law's Monte Carlo ``mc`` and nominal metrics."""
    q_final = mc.final_errors + _final_reference(p)[None]
    stable = _stable_patients(sim, mc.params, q_final)
    peak = float(np.nanmax(mc.peak_torque)) if np.any(np.isfinite(mc.peak_torque)) \
        else float("nan")
    at_limit = float(np.mean(mc.peak_torque >= torque_limit * (1 - 1e-9)))
    if ctrl is None:
        gm = pm = float("nan")
    else:
        mg = ctrl.margins()
        gm, pm = mg["gain_margin"], mg["phase_margin_deg"]
    bz, bd = _input_columns(p)
    tp, tf = _transmissibility_peak(sim.closed_loop_matrix(), bz, bd, p.model.actuated_index)
    rms = 0.0 if ctrl is None else _noise_rms(p, sim, t, noise)
    return ControllerRow(
        name=sim.name, settling_time=ts, overshoot=os_,
        final_errors=_mc_stats(mc.final_errors, mc.status, p.model.dofs), peak_torque=peak,
        at_limit=at_limit, stable=stable, n=mc.n, gain_margin=gm, phase_margin=pm,
        transmissibility_peak=tp, transmissibility_peak_hz=tf, noise_rms_torque=rms,
        errors_sample=_errors_sample(mc, history_sample))


def _controllers(p, controllers, torque_limit) -> list:
    """``controllers=`` as Controller objects (names made by :func:`make_controller`)."""
    names = _DEFAULT if controllers is None else controllers
    if isinstance(names, (str, Controller)):
        names = [names]
    ctrls = []
    for c in names:
        if isinstance(c, str):
            if c.lower() not in CONTROLLERS:
                raise ValueError(f"controllers: unknown controller {c!r}; expected names of "
                                 f"{CONTROLLERS} or Controller objects")
            c = make_controller(p, c, torque_limit=torque_limit)
        elif not isinstance(c, Controller):
            raise ValueError(f"controllers must hold names of {CONTROLLERS} or Controller "
                             f"objects, got {type(c).__name__}")
        ctrls.append(c)
    return ctrls


def _sensor_noise(p, noise) -> SensorNoise:
    """``noise=`` as a SensorNoise of ``p``'s arm (default: the stated sensors it has)."""
    arm = p.model.name
    if noise is None:
        return SensorNoise({k: v for k, v in DEFAULT_SENSOR_NOISE.items()
                            if k in p.model.states}, model=arm)
    if isinstance(noise, dict):
        return SensorNoise(dict(noise), model=arm)
    if not isinstance(noise, SensorNoise):
        raise ValueError(f"noise must be None, a SensorNoise or a dict, got "
                         f"{type(noise).__name__}")
    return noise


def _sampled(p, n, seed, sample_time, engine):
    """The sampled-data laws on the Monte Carlo's patients (None for ``sample_time=None``)."""
    if sample_time is None:
        return None
    from .patients import sample_patients
    from .sampled import compare_sampled

    return compare_sampled(p, sample_patients(p, n, seed=seed), seed=seed,
                           sample_time=sample_time, engine=engine)


def _errors_sample(mc, k):
    """Error histories of the k seeded patients of :func:`history_sample_indices` (k, nq, nt)."""
    if mc.history_sample is not None:
        return mc.history_sample.errors
    if mc.simulated is None:
        return None
    from .montecarlo import history_sample_indices

    i = history_sample_indices(mc.n, k, mc.seed)
    return mc.simulated[i] - mc.reference[i]


def _check_open_loop(mc, p, n, seed, torque_limit):
    """``open_loop=`` must be the open-loop run of these patients."""
    want = {"n": n, "seed": seed, "model": "nonlinear", "feedforward": "nonlinear",
            "controller": None, "torque_limit": torque_limit, "t_final": 1.0, "dt": 1e-3,
            "dispersion": MONTE_CARLO.dispersion, "distribution": "uniform",
            "z0_range": tuple(DEFAULT_Z0_RANGE), "noise": None}
    got = dict(mc.settings, n=mc.n)
    bad = [f"{k} {got.get(k)!r} (expected {v!r})" for k, v in want.items() if got.get(k) != v]
    if mc.nominal != p:
        bad.append("other nominal parameters")
    if bad:
        raise ValueError("open_loop is not the open-loop Monte Carlo of these patients: "
                         + ", ".join(bad))


def _final_reference(p):
    return nonlinear_equilibrium(p)
