"""Closed loops of the nonlinear arm and a feedback controller, single and batched.

Scenario (the Monte Carlo's, thesis section 5.5): the patient rests in its
equilibrium under the excitation z0, which is removed at t = 0; the
references run from the patient's measured initial displacements to the
nominal arm's unforced equilibrium, the feedforward torque is the nominal
arm's along them, and the controller of :mod:`armctl.controllers` adds
feedback on the measured deviation from the references (saturated).

:func:`closed_loop`
    The loop as a ``control.InterconnectedSystem`` (``control.interconnect``
    of the patient's nonlinear arm, the controller and, for the LQG, the
    Kalman estimator of ``control.create_estimator_iosystem``), simulated
    with ``control.input_output_response`` like any python-control system.
:func:`simulate_closed_loop_batch`
    The same law for a whole batch of patients at once (the closed-loop
    Monte Carlo): exponential Runge–Kutta (ETDRK4, Cox & Matthews) on the
    stacked patients, with each patient's **closed-loop** Jacobian at its
    initial state as the exactly integrated linear part, so the stiff
    feedback (closed-loop poles down to about −7400 1/s) does not limit the
    step; the remainder (the arm's nonlinearity, the saturation, the
    references, the feedforward and the noise) is integrated explicitly with
    the fixed step ``h = stride·dt`` (4 ms by default). Its accuracy is
    tested against tight-tolerance solves (``tests/test_closedloop.py``).
    Two backends (``backend="auto"|"numpy"|"numba"``): batched numpy steps,
    or the compiled kernel of :mod:`armctl._closedloop_numba` (optional
    extra ``armctl[fast]``) with the law, the references, the feedforward,
    the dense output and the divergence check inline; the same states.
:class:`~armctl.noise.SensorNoise`
    Seeded sensor noise of the measured signals (:mod:`armctl.noise`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from . import kernels
from ._validate import (
    check_choice,
    check_params,
    positive_float,
    uniform_grid,
)
from .controllers import Controller, SlidingModeController
from .feedforward import feedforward_torque
from .integrators import batch_jacobian, check_bounds, etdrk4_coefficients, etdrk4_steps
from .noise import SensorNoise
from .nonlinear import (
    accelerations,
    nonlinear_equilibrium,
    nonlinear_system,
    numerical_jacobian,
)
from .params import ArmParameters
from .patients import stack_parameters
from .trajectory import reference_batch

__all__ = [
    "FEEDFORWARDS",
    "SensorNoise",
    "ClosedLoopBatch",
    "closed_loop",
    "closed_loop_references",
    "check_closed_loop_options",
    "simulate_closed_loop_batch",
]

#: Feedforward designs accepted by :func:`closed_loop` (the model of the
#: nominal torque and of the target equilibrium; "none": no feedforward,
#: target the nonlinear equilibrium).
FEEDFORWARDS: tuple[str, ...] = ("nonlinear", "linear", "none")

def check_closed_loop_options(p, controller, noise, model="nonlinear", torque_limit=None):
    """Validate ``controller=``, ``noise=`` and ``torque_limit=`` of a closed-loop run.

    Returns the :class:`~armctl.controllers.Controller` (a name is designed
    for ``p`` by :func:`armctl.make_controller`, with ``torque_limit`` when
    given) and the :class:`SensorNoise` or None. The applied saturation is the
    controller's own ``torque_limit``: a ``torque_limit`` that differs from
    the limit of a given Controller is a ValueError (design the controller
    with the limit instead). Raises ValueError naming the argument.
    """
    from .controllers import make_controller
    if torque_limit is not None:
        torque_limit = positive_float("torque_limit", torque_limit, "N·m")
    if isinstance(controller, str):
        kwargs = {} if torque_limit is None else {"torque_limit": torque_limit}
        controller = make_controller(p, controller, **kwargs)
    controller = _check_controller(controller)
    if torque_limit is not None and torque_limit != controller.torque_limit:
        raise ValueError(f"torque_limit={torque_limit:g} N·m differs from the controller's "
                         f"own limit ±{controller.torque_limit:g} N·m, which is the one "
                         f"applied: design the controller with torque_limit= (e.g. "
                         f"lqr_controller(p, torque_limit={torque_limit:g})) and leave "
                         f"torque_limit out")
    if model != "nonlinear":
        raise ValueError(f"controller= needs model='nonlinear' (the closed loop is simulated "
                         f"on eq. 3.43), got model={model!r}")
    return controller, _check_noise(noise, p.model)


def _check_noise(noise, model):
    if isinstance(noise, SensorNoise) and noise.model != model.name:
        raise ValueError(f"noise is for the arm model {noise.model!r}, the arm is "
                         f"{model.name!r}")
    if noise is None or isinstance(noise, SensorNoise):
        return noise
    if isinstance(noise, dict):
        return SensorNoise(std=dict(noise), model=model.name)
    raise ValueError(f"noise must be None, a SensorNoise or a dict of standard deviations, "
                     f"got {type(noise).__name__}")


# ---------------------------------------------------------------------------
# References and feedforward (double precision, any batch)
# ---------------------------------------------------------------------------
def _check_feedforward(feedforward):
    return check_choice("feedforward", feedforward, FEEDFORWARDS)


def closed_loop_references(p: ArmParameters, initial, feedforward: str = "nonlinear"):
    """References and feedforward torque from ``initial`` to the nominal target.

    Parameters
    ----------
    p : ArmParameters
        Nominal arm (design of the feedforward and the target).
    initial : array_like, shape (n, nq) or (nq,)
        Measured initial displacements [m, rad].
    feedforward : {"nonlinear", "linear", "none"}
        Model of the feedforward torque and the target (the nonlinear or the
        linear unforced equilibrium; "none" targets the nonlinear one).

    Returns
    -------
    ReferenceBatch
        The fitted references (eqs. 4.3–4.17, thesis knots and rates).
    """
    from .model import equilibrium
    feedforward = _check_feedforward(feedforward)
    qf = equilibrium(p) if feedforward == "linear" else nonlinear_equilibrium(p)
    return reference_batch(np.atleast_2d(initial), qf, arm=p.model)


# ---------------------------------------------------------------------------
# The closed loop as a python-control system
# ---------------------------------------------------------------------------
def _check_controller(controller):
    if not isinstance(controller, Controller):
        raise ValueError(f"controller must be a Controller (armctl.lqr_controller, ...), got "
                         f"{type(controller).__name__}")
    return controller


def closed_loop(p: ArmParameters, controller: Controller, *, patient=None, z0: float = 0.15,
                feedforward: str = "nonlinear", noise=None) -> ct.InterconnectedSystem:
    """The patient's nonlinear arm under a two-degree-of-freedom feedback controller.

    Parameters
    ----------
    p : ArmParameters
        Nominal arm (references, feedforward torque, controller design).
    controller : Controller
        From :func:`armctl.lqr_controller`, :func:`armctl.lqg_controller`,
        :func:`armctl.pid_controller` or :func:`armctl.sliding_mode_controller`;
        the applied torque is saturated at its ``torque_limit`` [N·m].
    patient : ArmParameters, optional
        The simulated arm (default ``p``).
    z0 : float, default 0.15
        Excitation the patient rests under before t = 0 [m]: the references
        start at the patient's equilibrium under it (its measured initial
        displacements), as in the Monte Carlo.
    feedforward : {"nonlinear", "linear", "none"}, default "nonlinear"
        Model of the feedforward torque and the target equilibrium.
    noise : SensorNoise or dict, optional
        Only used for its signal names here: the loop has one noise input
        ``n_<signal>`` per measured signal regardless (feed them with
        :meth:`SensorNoise.signal` or zeros).

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``z0`` [m], ``dz0`` [m/s] (an excitation on top of the
        scenario, normally 0) and ``n_<signal>`` (sensor noise, one per
        measured signal); outputs ``z1, z2, z3, y1`` [m], ``theta`` [rad]
        (absolute, θ from θ̃) and ``T`` [N·m]. The attribute
        ``initial_state`` holds the state at t = 0 (the patient at rest in
        its z0 equilibrium, controller states zero, and for the LQG the
        steady-state covariance).

    Notes
    -----
    Built with ``control.interconnect`` by signal name from: ``arm`` (the
    patient's eq. 3.43, :func:`armctl.nonlinear_system`'s update function,
    its coordinates and the measured states as outputs), ``ctrl`` (the law of
    :mod:`armctl.controllers` with the references and the feedforward as
    functions of time) and, for the LQG, ``est``:
    ``control.create_estimator_iosystem`` on the design linearization (inputs
    the measured deviations ``e_<signal>`` and the applied feedback torque
    ``dT``). It is stiff (closed-loop poles to about
    −7400 1/s): simulate with ``solve_ivp_method="LSODA"`` or "Radau", or
    "DOP853" at tight tolerances.

    Examples
    --------
    >>> from armctl.controllers import lqr_controller
    >>> p = ArmParameters.thesis()
    >>> sys = closed_loop(p, lqr_controller(p))
    >>> sys.input_labels[:2], sys.output_labels
    (['z0', 'dz0'], ['z1', 'z2', 'z3', 'y1', 'theta', 'T'])
    """
    check_params(p, "p")
    patient = check_params(p if patient is None else patient, "patient")
    c = _check_controller(controller)
    feedforward = _check_feedforward(feedforward)
    _check_noise(noise, p.model)
    try:
        z0 = float(z0)
    except (TypeError, ValueError):
        raise ValueError(f"z0 must be a number [m], got {z0!r}") from None
    if not math.isfinite(z0):
        raise ValueError(f"z0 must be finite [m], got {z0!r}")
    q0 = nonlinear_equilibrium(patient, z0=z0)
    refs = closed_loop_references(p, q0, feedforward)
    meas = list(c.measured)
    noise_in = [f"n_{s}" for s in meas]
    model = p.model
    states, ns = list(model.states), len(model.states)
    plant = nonlinear_system(patient)
    # the arm's outputs: the loop's (the coordinates) and the controller's (the measured states)
    used = [i for i, s in enumerate(states) if s in model.dofs or s in meas]
    arm = ct.nlsys(plant.updfcn, lambda t, x, u, params: x[used], inputs=list(model.inputs),
                   states=states, outputs=[states[i] for i in used], name="arm",
                   params=patient.to_dict())

    refs_at = _reference_signals(p, refs, feedforward)
    if c.kind != "lqg":
        systems = [arm, _feedback_system(c, refs_at, meas, noise_in)]
    else:
        systems = [arm, *_lqg_systems(c, model, refs_at, meas, noise_in)]
    sys = ct.interconnect(systems, inputs=["z0", "dz0"] + noise_in,
                          outputs=list(model.dofs) + ["T"], name=f"closed_loop_{c.kind}")
    # The initial state in the interconnection's order of the systems.
    sizes = {"arm": np.concatenate([q0, np.zeros(len(q0))])}
    if c.kind != "lqg":
        sizes["ctrl"] = np.zeros(c.nstates)
    else:
        sizes["ctrl"] = np.zeros(1)
        sizes["est"] = np.concatenate([np.zeros(ns),
                                       np.asarray(c.design["kalman_covariance"]).reshape(-1)])
    sys.initial_state = np.concatenate([sizes[s.name] for s in systems])
    return sys


def _reference_signals(p, refs, feedforward):
    """``refs_at(t) = (x_ref, T_ff)``: the reference state and feedforward torque at t [s]."""
    memo = {}

    def refs_at(t):
        # The update and output functions ask for the same time in turn.
        if memo.get("t") != t:
            states = refs.sample(np.array([t]), precision="double")
            xr = np.concatenate([states.position[0, :, 0], states.velocity[0, :, 0]])
            memo.update(t=t, value=(xr, float(_feedforward(p, states, feedforward)[0, 0])))
        return memo["value"]
    return refs_at


def _memoized(law):
    """``law(t, xi, u)`` evaluated once per point (the update and output functions ask in turn)."""
    memo = {}

    def at(t, xi, u):
        key = (t, xi.tobytes(), u.tobytes())
        if memo.get("key") != key:
            memo.update(key=key, law=law(t, xi, u))
        return memo["law"]
    return at


def _feedback_system(c, refs_at, meas, noise_in):
    """The law of :meth:`Controller.feedback` as the system ``ctrl`` (inputs y, noise; output T)."""
    idx, m, lim = c.measured_index, len(meas), c.torque_limit

    def _law(t, xi, u):
        xr, tff = refs_at(t)
        y = u[:m] + u[m:2 * m]
        yr = xr[idx]
        ufb, xid = c.feedback(y - yr, xi, y, yr)
        tu = tff + float(ufb)
        tt = min(max(tu, -lim), lim)
        return tt, np.asarray(xid, dtype=float) + c.Baw * (tt - tu)

    law = _memoized(_law)
    return ct.nlsys(lambda t, x, u, params: law(t, x, u)[1],
                    lambda t, x, u, params: np.array([law(t, x, u)[0]]),
                    inputs=meas + noise_in, outputs=["T"], states=list(c.states), name="ctrl")


def _lqg_systems(c, model, refs_at, meas, noise_in):
    """The LQG's ``ctrl`` (the θ-error integrator and the torque) and its Kalman estimator ``est``.

    ``est`` is ``control.create_estimator_iosystem`` on the design
    linearization, with the measured deviations ``e_<signal>`` and the
    applied feedback torque ``dT`` as its inputs.
    """
    idx, m, lim = c.measured_index, len(meas), c.torque_limit
    ns = len(model.states)
    d = c.design
    Kx, ki = c.gain[0, :ns], float(c.gain[0, ns])
    e_names = [f"e_{s}" for s in meas]
    xhat = [f"xhat[{i}]" for i in range(ns)]
    Ts = d["noise_sample_time_s"]
    QN = np.array([[d["disturbance_std_Nm"] ** 2 * Ts]])
    RN = np.diag(np.asarray(d["sensor_noise_std"]) ** 2 * Ts)
    lin = ct.ss(c.A, c.B, np.eye(ns)[idx], np.zeros((m, 1)), inputs=["dT"], outputs=e_names)
    est = ct.create_estimator_iosystem(lin, QN, RN, P0=np.asarray(d["kalman_covariance"]),
                                       name="est", measurement_labels=e_names,
                                       control_labels=["dT"])
    aw = float(c.Baw[-1])

    def _law(t, xi, u):
        xr, tff = refs_at(t)
        y = u[:m] + u[m:2 * m]
        e = y - xr[idx]
        xh = u[2 * m:2 * m + ns]
        tu = tff - float(Kx @ xh) - ki * float(xi[0])
        tt = min(max(tu, -lim), lim)
        return tt, tff, e, np.array([e[meas.index(model.actuated)] + aw * (tt - tu)])

    law = _memoized(_law)

    def out(t, x, u, params):
        tt, tff, e, _ = law(t, x, u)
        return np.concatenate([[tt, tt - tff], e])

    ctrl = ct.nlsys(lambda t, x, u, params: law(t, x, u)[3], out,
                    inputs=meas + noise_in + xhat, outputs=["T", "dT"] + e_names,
                    states=list(c.states[-1:]), name="ctrl")
    return ctrl, est


# ---------------------------------------------------------------------------
# Batched closed-loop simulation
# ---------------------------------------------------------------------------
@dataclass(eq=False)
class ClosedLoopBatch:
    """A batch of closed-loop simulations on the output grid.

    Attributes
    ----------
    timepts : numpy.ndarray, shape (nt,)
        Output times [s].
    positions : numpy.ndarray, shape (n, nq, nt)
        Absolute displacements [m, rad] (NaN after a patient diverged).
    reference : numpy.ndarray, shape (n, nq, nt)
        Reference displacements [m, rad].
    torque : numpy.ndarray, shape (n, nt)
        Applied (saturated) torque [N·m].
    feedforward_torque : numpy.ndarray, shape (n, nt)
        The feedforward part [N·m].
    final_state : numpy.ndarray, shape (n, 2·nq + nc)
        Arm and controller states at ``timepts[-1]``.
    status : numpy.ndarray of str, shape (n,)
        "ok" or "diverged".
    diverged_at : numpy.ndarray, shape (n,)
        First time out of bounds [s] (NaN if ok).
    method : str
        Integrator.
    needed_torque : numpy.ndarray or None, shape (n, nt)
        The actuated row of eq. (3.43) along each reference with the patient's
        own parameters [N·m]: the feedforward that would track it exactly
        (``patient_torque=True``; None otherwise).
    """

    timepts: np.ndarray
    positions: np.ndarray
    reference: np.ndarray
    torque: np.ndarray
    feedforward_torque: np.ndarray
    final_state: np.ndarray
    status: np.ndarray
    diverged_at: np.ndarray
    method: str
    needed_torque: np.ndarray | None = None

    @property
    def states(self) -> np.ndarray:
        """The displacements (n, nq, nt) [m, rad] (the name of :class:`armctl.BatchResult`)."""
        return self.positions

    @property
    def errors(self) -> np.ndarray:
        """``positions − reference`` (n, nq, nt) [m, rad]."""
        return self.positions - self.reference


def _mv(M, v):
    return np.einsum("ijn,jn->in", M, v)


def _compiled_law(c: Controller):
    """The compiled kernel's code of ``c``'s feedback law, or None if it has none."""
    if isinstance(c, SlidingModeController):
        if (type(c).feedback is SlidingModeController.feedback
                and c.measured == c.params.model.states):
            return "smc"
        return None
    return "linear" if type(c).feedback is Controller.feedback else None


def _resolve_backend(backend, c: Controller) -> str:
    """``"numpy"`` or ``"numba"``; "auto" falls back to numpy for a law without a compiled twin."""
    name = kernels.resolve_backend(backend)
    if name == "numba" and _compiled_law(c) is None:
        if backend == "numba":
            raise ValueError(f"backend='numba' compiles the linear controller record and the "
                             f"sliding-mode law; {type(c).__name__}.feedback has no compiled "
                             f"twin (use backend='numpy' or 'auto')")
        return "numpy"
    return name


@dataclass(frozen=True, eq=False)
class _Inputs:
    """References, feedforward and noise of a batch at its output and stage times.

    Time column ``ko[j]`` holds output time j, column ``ks[k]`` the stage
    time ``k·h/2`` (the same columns when every stage time is an output
    time). The numpy steps and the compiled kernel read the same arrays.
    """

    ref_q: np.ndarray       # (n, nq, ncol) reference displacements [m, rad]
    ref_v: np.ndarray       # (n, nq, ncol) reference rates [m/s, rad/s]
    tff: np.ndarray         # (n, ncol) feedforward torque [N·m]
    ko: np.ndarray          # (nt,) int
    ks: np.ndarray          # (2·nsteps + 1,) int
    noise: np.ndarray | None  # (n, m, n_samples) noise samples of the measured signals
    nk: np.ndarray          # (ncol,) int: noise sample before each column
    nw: np.ndarray          # (ncol,) weight of the next sample
    # The patients' own row-5 torque (n, nt) at the output times (patient_torque).
    needed: np.ndarray | None = None

    def measured(self, idx, cols):
        """References and noise of the states ``idx`` at columns ``cols``, each (m, n, len)."""
        nq = self.ref_q.shape[1]
        yr = np.stack([self.ref_q[:, s, cols] if s < nq else self.ref_v[:, s - nq, cols]
                       for s in idx])
        if self.noise is None:
            return yr, np.zeros_like(yr)
        k, w = self.nk[cols], self.nw[cols]
        nz = self.noise[:, :, k] * (1.0 - w) + self.noise[:, :, k + 1] * w
        return yr, np.ascontiguousarray(np.transpose(nz, (1, 0, 2)))


def _feedforward(p, states, feedforward):
    """Feedforward torque (n, nt) [N·m] along sampled references (eqs. 4.18/4.19, row 5 of 3.43)."""
    if feedforward == "none":
        return np.zeros(states.position.shape[::2])
    return feedforward_torque(p, states, model=feedforward).torque


def _sample_inputs(p, q0, t, h, nsteps, stride, feedforward, noise, indices, idx, backend,
                   P=None):
    """The :class:`_Inputs` of a batch starting at ``q0`` (n, nq) on the grid t, step h.

    With the patients' parameters ``P``, also their own row-5 torque along the
    references at the output times (``_Inputs.needed``; formed in the same pass
    as the feedforward, by the compiled reference kernel on that backend).
    """
    nt = t.size
    nint = nt - 1
    ko = np.arange(nt)
    if stride % 2 == 0 and nint % stride == 0:
        # Every stage time (a multiple of h/2) is an output time: reuse those columns.
        times, ks = t, np.arange(0, nt, stride // 2)
    else:
        stage_t = 0.5 * h * np.arange(2 * nsteps + 1)
        times, ks = np.concatenate([t, stage_t]), nt + np.arange(stage_t.size)
    refs = closed_loop_references(p, q0, feedforward)
    needed = None
    if feedforward != "linear" and refs.linear is not None and bool(np.all(refs.linear)):
        # The same numbers as sampling and feedforward_torque, in blocks of patients.
        C = np.ascontiguousarray(np.stack([refs.unit_curves(times, k) for k in range(3)]))
        final = np.ascontiguousarray(refs.final, dtype=float)
        delta = np.ascontiguousarray(refs.initial - refs.final, dtype=float)
        n = final.shape[0]
        ref_q, ref_v = np.empty((2, n, final.shape[1], times.size))
        tff = np.zeros((n, times.size))
        if P is not None:
            needed = np.empty((n, times.size))
        kernels.reference_blocks(final, delta, C, p.to_dict(), P, ref_q, tff, needed,
                                 velocity=ref_v, backend=backend)
        if needed is not None:
            needed = needed[:, :t.size]
        if feedforward == "none":
            tff[:] = 0.0
        elif not np.all(np.isfinite(tff)):
            raise ValueError("feedforward torque is not finite; check the references")
    else:
        # Each time grid sampled on its own (the columns: the output times, then the stage
        # times when they are not all output times).
        parts = [refs.sample(g, precision="double")
                 for g in ([t] if times is t else [t, times[nt:]])]
        ref_q, ref_v = (np.concatenate([getattr(s, k) for s in parts], axis=2)
                        for k in ("position", "velocity"))
        tff = np.concatenate([_feedforward(p, s, feedforward) for s in parts], axis=1)
        if P is not None:
            model = "linear" if feedforward == "linear" else "nonlinear"
            needed = feedforward_torque(P, parts[0], model=model).torque
    tff = np.ascontiguousarray(tff)
    if noise is None:
        S, nk, nw = None, np.zeros(times.size, dtype=np.int64), np.zeros(times.size)
    else:
        ratio = noise.sample_time / h
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"noise sample_time ({noise.sample_time:g} s) must be a multiple "
                             f"of the integrator step {h:g} s (stride·dt)")
        ns, nk, nw = noise.interpolation(times)
        S = np.ascontiguousarray(noise.samples(indices, ns)[:, idx])
    return _Inputs(ref_q=np.ascontiguousarray(ref_q), ref_v=np.ascontiguousarray(ref_v),
                   tff=tff, ko=ko, ks=ks.astype(np.int64), noise=S, nk=nk.astype(np.int64),
                   nw=nw, needed=needed)


def simulate_closed_loop_batch(p: ArmParameters, controller: Controller, params, initial,
                               timepts, *, feedforward: str = "nonlinear", noise=None,
                               indices=None, stride: int = 4, bounds=None,
                               backend: str = "auto",
                               patient_torque: bool = False) -> ClosedLoopBatch:
    """Simulate many patients under the same closed-loop law at once.

    Parameters
    ----------
    p : ArmParameters
        Nominal arm (references, feedforward, design).
    controller : Controller
        The feedback law; the torque is saturated at its ``torque_limit`` [N·m].
    params : mapping or sequence of ArmParameters
        The patients: ``{name: array (n,)}`` or a list of ArmParameters.
    initial : array_like, shape (n, nq)
        Each patient's initial displacements (at rest) [m, rad]; the
        references start there.
    timepts : array_like, shape (nt,)
        Uniform output times from 0 [s].
    feedforward : {"nonlinear", "linear", "none"}
        As in :func:`closed_loop`.
    noise : SensorNoise or dict, optional
        Sensor noise; ``sample_time`` must be a multiple of the step.
    indices : array_like of int, shape (n,), optional
        Global patient indices for the noise streams (default 0..n−1).
    stride : int, default 4
        Output intervals per ETDRK4 step (h = stride·dt).
    bounds : sequence of nq floats, optional
        Divergence bounds of ``|q|`` [m, rad] (default
        :func:`armctl.integrators.divergence_limits`).
    backend : {"auto", "numpy", "numba"}, default "auto"
        Batched numpy steps or the compiled kernel (optional extra
        ``armctl[fast]``); "auto" is numba when it is importable and the law
        has a compiled twin (the linear record and
        :class:`~armctl.controllers.SlidingModeController`). The same states
        to rounding (~1e-15 m, rad) and torque to ~3e-11 N·m (the PID's and
        LQG's large gains: the numpy law sums ``Dc e`` and ``Cc ξ`` by BLAS).
    patient_torque : bool, default False
        Also return ``needed_torque``, each patient's own row-5 torque along
        its reference (the Monte Carlo's torque error).

    Returns
    -------
    ClosedLoopBatch
        ``final_state`` is NaN for a diverged patient.

    Raises
    ------
    ValueError
        For bad shapes, a non-uniform grid, an unknown ``backend``, or "numba" for a law
        without a compiled twin.
    ImportError
        For ``backend="numba"`` without numba.

    Notes
    -----
    ETDRK4 on ``Ẋ = A_i X + N_i(X, t)`` for ``X = [x; ξ]`` (arm and
    controller states), ``A_i`` the closed-loop Jacobian of patient i at its
    initial state (exact for the linear record unsaturated at t = 0, else central
    differences), with the propagators and dense output of
    :func:`armctl.integrators.etdrk4_coefficients`; the torque of
    the output samples is the law on the dense states. The references are
    :meth:`armctl.ReferenceBatch.sample` (double precision) and the
    feedforward :func:`armctl.feedforward_torque`, formed in blocks of patients from
    the unit curves (:meth:`armctl.ReferenceBatch.unit_curves`,
    :func:`armctl.kernels.reference_blocks`).
    """
    check_params(p, "p")
    c = _check_controller(controller)
    feedforward = _check_feedforward(feedforward)
    noise = _check_noise(noise, p.model)
    lim = c.torque_limit
    backend = _resolve_backend(backend, c)
    P, q0, t, dt, stride, b = _check_batch(p.model, params, initial, timepts, stride, bounds)
    (n, nq), h = q0.shape, stride * dt
    idx = c.measured_index
    nsteps = -(-(t.size - 1) // stride)
    inp = _sample_inputs(p, q0, t, h, nsteps, stride, feedforward, noise,
                         np.arange(n) if indices is None else indices, idx, backend,
                         P if patient_torque else None)
    law, F_low, N_low = _numpy_law(c, P, nq)
    X, A, exact, law0 = _initial_jacobian(c, P, q0, inp, law, F_low)
    rows, coefficients = _coefficients(c, A, exact, t, h, stride, backend)
    args = (q0, X, A, exact, coefficients, inp, t, stride, nsteps, b)
    if backend == "numba":
        pos, torque, final, bad, when = _steps_numba(c, lim, P, idx, p, law0[0], *args)
    else:
        pos, torque, final, bad, when = _steps_numpy(law, N_low, idx, rows, c, lim, *args)
    status = np.where(bad, "diverged", "ok")
    return ClosedLoopBatch(timepts=t, positions=pos, reference=inp.ref_q[:, :, :t.size],
                           torque=torque, feedforward_torque=inp.tff[:, :t.size],
                           final_state=final, status=status, diverged_at=when,
                           method=f"closed-loop ETDRK4, fixed step {h:.3g} s",
                           needed_torque=inp.needed)


def _check_batch(model, params, initial, timepts, stride, bounds):
    """The checked ``P, q0 (n, nq), t, dt, stride, bounds (nq,)`` of a batch (ValueError)."""
    if not isinstance(params, dict):
        params = stack_parameters(params)
    P = {k: np.asarray(v, dtype=float) for k, v in params.items()}
    nq = len(model.dofs)
    q0 = np.atleast_2d(np.asarray(initial, dtype=float))
    n = q0.shape[0]
    if q0.shape != (n, nq) or not np.all(np.isfinite(q0)):
        raise ValueError(f"initial must be finite with shape (n, {nq}), got {q0.shape}")
    t, dt = uniform_grid(timepts, "timepts", start=0.0)
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"stride must be a positive integer, got {stride!r}")
    b = np.ascontiguousarray(check_bounds(bounds, model)[:, 0])
    return P, q0, t, dt, int(stride), b


def _numpy_law(c, P, nq):
    """``law, F_low, N_low`` of the numpy steps for the patients ``P`` (patients last).

    ``law(X, yr, nz, tff, parts=False)``: the applied torque and ξ̇ (with
    ``parts`` also ``T − T_u``, what the anti-windup reads); ``F_low``: rows
    nq: of the closed loop's right-hand side; ``N_low``: ``F_low − Alow X``,
    for the patients with exact controller rows (:func:`_exact_controller_rows`)
    those rows ``Bc (noise − y_ref) + Baw (T − T_u)`` (the kernel's
    arithmetic), or, ``reduced`` (:func:`_remainder_basis`), their
    coordinates ``[noise − y_ref; T − T_u]``.
    """
    idx, nc, lim = c.measured_index, c.nstates, c.torque_limit
    ns = 2 * nq

    def law(X, yr, nz, tff, parts=False):
        y = X[idx] + nz
        ufb, xid = c.feedback(y - yr, X[ns:], y, yr)
        tu = tff + ufb
        tt = np.clip(tu, -lim, lim)
        if not nc:
            return (tt, xid, None) if parts else (tt, xid)
        aw = c.Baw.reshape((-1,) + (1,) * np.ndim(tt)) * (tt - tu)
        return (tt, xid + aw, tt - tu) if parts else (tt, xid + aw)

    def F_low(X, yr, nz, tff):
        # (The kinematic rows ẋ_q = ẋ_rates are linear, exact in A.)
        tt, xid = law(X, yr, nz, tff)
        acc = accelerations(X[:nq], X[nq:ns], P, torque=tt)
        return np.concatenate([acc, xid]) if nc else acc

    def N_low(X, yr, nz, tff, Alow, exact, reduced):
        if not exact.any():
            return F_low(X, yr, nz, tff) - _mv(Alow, X)
        tt, xid, dtu = law(X, yr, nz, tff, parts=True)
        acc = accelerations(X[:nq], X[nq:ns], P, torque=tt) - _mv(Alow[:nq], X)
        if reduced:
            return np.concatenate([acc, nz - yr, dtu[None]])
        rows = c.Bc @ (nz - yr) + c.Baw[:, None] * dtu
        if not exact.all():
            rows = np.where(exact, rows, xid - _mv(Alow[nq:], X))
        return np.concatenate([acc, rows])
    return law, F_low, N_low


def _initial_jacobian(c, P, q0, inp, law, F_low):
    """The initial states X (d, n), the closed-loop Jacobian A (d, d, n) there, at t = 0.

    Returns ``X, A, exact, law0``: the mask of the patients with the law's
    exact controller rows (:func:`_exact_controller_rows`) and ``law(X,
    parts=True)`` at t = 0 (time column 0).
    """
    n, nq = q0.shape
    ns, idx, lim = 2 * nq, c.measured_index, c.torque_limit
    d = ns + c.nstates
    X = np.zeros((d, n))
    X[:nq] = q0.T
    yr0, nz0 = (a[:, :, 0] for a in inp.measured(idx, np.zeros(1, dtype=np.int64)))
    tf0 = inp.tff[:, 0]
    law0 = law(X, yr0, nz0, tf0, parts=True)
    A = np.empty((d, d, n))
    A[nq:] = _arm_rows(c, P, X, law0[0], lim, idx, lambda XX: F_low(XX, yr0, nz0, tf0))
    A[:nq] = 0.0
    A[np.arange(nq), np.arange(nq, ns)] = 1.0        # exact kinematic rows
    exact = _exact_controller_rows(c, A, law0, lim, idx)
    return X, A, exact, law0


def _coefficients(c, A, exact, t, h, stride, backend):
    """``rows`` (:func:`_dense_rows`) and the ETDRK4 coefficients of A (d, d, n), patients first.

    The propagators of the open-loop integrator (B = [0; I]: the remainder N
    is zero in the kinematic rows); with ``rows``, the dense output's one
    combined row ``[Dc S, Cc] X`` of the torque ``u_fb = −([Dc S, Cc] X + Dc
    (noise − y_ref))``.
    """
    nq = len(c.params.model.dofs)
    d = A.shape[0]
    rows = _dense_rows(c, t.size - 1, stride)
    combine = None
    if rows is not None:
        combine = np.zeros((1, d))
        combine[0, c.measured_index] = c.Dc[0]
        combine[0, 2 * nq:] = c.Cc[0]
    coefficients = etdrk4_coefficients(np.moveaxis(A, 2, 0), h, stride=stride, nout=rows,
                                       method="auto", combine=combine,
                                       basis=_remainder_basis(c, exact), backend=backend,
                                       dofs=nq)
    return rows, coefficients


def _arm_rows(c, P, X, tt, lim, idx, F_low0):
    """Rows nq: of the closed-loop Jacobian at X (d, n), t = 0 (the controller rows rough).

    For the linear record's law and a patient unsaturated at t = 0 the arm rows
    are the chain rule ``∂acc/∂x + (∂acc/∂T) ∂T/∂X`` with ``∂T/∂X = −[Dc S,
    Cc]`` exactly and ``∂acc/∂x`` the open-loop :func:`batch_jacobian` at the
    applied torque (the accelerations are affine in T: ``∂acc/∂T`` is their
    difference over T ± 1, exact to rounding); their controller rows are
    :func:`_exact_controller_rows`'. Any other law, or a batch with a patient
    saturated at t = 0, takes central differences of the whole loop ``F_low0``
    (the patients the chain rule covers then have their arm rows replaced).
    """
    d, n = X.shape
    nq = len(c.params.model.dofs)
    ns = 2 * nq
    chain = (np.abs(tt) < lim) if _compiled_law(c) == "linear" else np.zeros(n, dtype=bool)
    if chain.all():
        rows = np.zeros((d - nq, d, n))
    else:
        rows = numerical_jacobian(F_low0, X, h=1e-7)
    if not chain.any():
        return rows
    Pc = {k: (v[chain] if np.ndim(v) else v) for k, v in P.items()}
    x, T = X[:ns, chain], tt[chain]
    Ja = batch_jacobian(Pc, x, torque=T)[nq:]                               # (nq, ns, k)
    b = 0.5 * (accelerations(x[:nq], x[nq:], Pc, torque=T + 1.0)
               - accelerations(x[:nq], x[nq:], Pc, torque=T - 1.0))          # (nq, k)
    dT = np.zeros(d)
    dT[idx] = -c.Dc[0]
    dT[ns:] = -c.Cc[0]
    arm = b[:, None, :] * dT[None, :, None]
    arm[:, :ns] += Ja
    rows[:nq, :, chain] = arm
    return rows


def _exact_controller_rows(c, A, law0, lim, idx):
    """Give the patients unsaturated at t = 0 the law's own controller rows of A.

    The controller rows of the closed-loop Jacobian are ``[Bc S, Ac]`` (S:
    the measured states) wherever the torque is not saturated, where the
    anti-windup term ``Baw (T − T_u)`` is zero with its derivative; central
    differences give them only to ~1e-9. With the exact rows the remainder's
    controller rows are ``Bc (noise − y_ref) + Baw (T − T_u)``, a few products
    instead of a (nc × d) one. ``A`` (d, d, n) is changed in place for those
    patients; returns their mask (all False for a law without states or
    without a compiled twin, whose rows stay the differences).
    """
    n = A.shape[2]
    nc = c.nstates
    if not nc or _compiled_law(c) != "linear":
        return np.zeros(n, dtype=bool)
    tt, _, dtu = law0
    exact = (dtu == 0.0) & (np.abs(tt) < lim)
    ns = A.shape[1] - nc
    rows = np.zeros((nc, A.shape[1]))
    rows[:, idx] = c.Bc
    rows[:, ns:] = c.Ac
    A[ns:, :, exact] = rows[:, :, None]
    return exact


def _remainder_basis(c, exact):
    """A basis of the remainder's rows nq: for the ETDRK4 weights, or None for all of them.

    With exact controller rows (:func:`_exact_controller_rows`) the
    controller rows of the remainder are ``Bc (noise − y_ref) + Baw (T −
    T_u)``: the remainder is ``Q r`` with ``Q = diag(I5, [Bc, Baw])`` and ``r
    = [acc − A_low X; noise − y_ref; T − T_u]``. For a law with more states
    than measurements + 1 (the LQG: 11 states, 2 measurements) the weights
    of r (:func:`etdrk4_coefficients` ``basis``) have fewer columns than
    those of N (8 instead of 16), and every step's products shrink with them.
    Only when every patient of the batch has the exact rows (all are, unless
    saturated at t = 0; a mixed batch keeps the full weights).
    """
    nc, mi = c.nstates, c.measured_index.size
    if not nc or mi + 1 >= nc or not exact.size or not exact.all():
        return None
    nq = len(c.params.model.dofs)
    Q = np.zeros((nq + nc, nq + mi + 1))
    Q[:nq, :nq] = np.eye(nq)
    Q[nq:, nq:nq + mi] = c.Bc
    Q[nq:, nq + mi] = c.Baw
    return Q


def _dense_rows(c, nint, stride):
    """Rows of the state the dense output between the steps stores, or None for all.

    The linear controller record's torque is ``T_ff − ([Dc S, Cc] X + Dc
    (noise − y_ref))`` (S selects the measured states): between the steps it
    reads one combination of the state, stored as one combined row
    (:func:`etdrk4_coefficients` ``combine``) after the nq displacements.
    Every row is needed by another law, and when the grid ends inside a step
    (that output is the final state).
    """
    if _compiled_law(c) != "linear" or nint % stride:
        return None
    return len(c.params.model.dofs)


def _linear_output(c, kx, yr, nz, tff, lim):
    """Applied torque of the linear record from ``kx = [Dc S, Cc] X`` (its combined row).

    ``clip(T_ff − (Dc e + Cc ξ))`` with ``e = S X + noise − y_ref``, the law
    of :meth:`armctl.controllers.Controller.feedback`, between the steps where
    only that row is formed (the numpy twin of the compiled kernel's).
    """
    d = nz - yr
    u = -(kx + (c.Dc[0] @ d.reshape(d.shape[0], -1)).reshape(d.shape[1:]))
    return np.clip(tff + u, -lim, lim)


def _steps_numpy(law, N_low, idx, rows, c, lim, q0, X, A, exact, coefficients, inp, t, stride,
                 nsteps, b):
    """The ETDRK4 steps as batched numpy expressions (patients on the last axis).

    With ``rows`` (:func:`_dense_rows`), the dense outputs between the steps
    hold the displacements and the linear law's combined row only; the step's
    last output is its end state.
    """
    n, nq = X.shape[1], q0.shape[1]
    nint = t.size - 1
    eX2, p1h, Gend = (np.ascontiguousarray(np.moveaxis(M, 0, 2)) for M in coefficients[:3])
    Gd = np.ascontiguousarray(np.moveaxis(coefficients[3], 0, 3))   # (stride, rows, ncol, n)
    Alow = np.ascontiguousarray(A[nq:])
    # Stage-time inputs with the time first, for cheap slicing in the loop.
    yr_s, nz_s = (np.ascontiguousarray(np.transpose(a, (2, 0, 1)))
                  for a in inp.measured(idx, inp.ks))
    tf_s = np.ascontiguousarray(inp.tff[:, inp.ks].T)                              # (S, n)

    reduced = coefficients[1].shape[2] < X.shape[0] - nq    # _remainder_basis

    def N(Xs, k):
        return N_low(Xs, yr_s[k], nz_s[k], tf_s[k], Alow, exact, reduced)

    pos = np.empty((n, nq, t.size))
    pos[:, :, 0] = q0
    torque = np.empty((n, t.size))

    def torque_at(Xb, sl):
        # The output columns of this step only: (m, n, len) references and noise.
        cols = inp.ko[sl]
        yr, nz = inp.measured(idx, cols)
        return law(Xb, yr, nz, inp.tff[:, cols])[0]

    torque[:, 0] = torque_at(X[:, :, None], slice(0, 1))[:, 0]
    bad = np.zeros(n, dtype=bool)
    when = np.full(n, np.nan)

    def flag(out, dense, X, j):
        # A step whose outputs leave the bounds or are not finite (or whose end state
        # is not finite) diverges at its first output; its state is frozen at zero.
        out = (out | ~np.isfinite(dense).all(axis=(0, 2)) | ~np.isfinite(X).all(axis=0)
               | (np.abs(dense[:nq]) > b[:, None, None]).any(axis=(0, 2)))
        new = out & ~bad
        if new.any():
            when[new] = t[j + 1]
            bad[new] = True
            X[:, bad] = 0.0
    last_state = [X.T.copy()]

    def output(j, m, dense, X):
        if rows is not None:
            # Every step ends on the grid (m == stride): interior rows, then X.
            inner = slice(j + 1, j + stride)
            cols = inp.ko[inner]
            yr, nz = inp.measured(idx, cols)
            pos[:, :, inner] = np.transpose(dense[:nq], (1, 0, 2))
            pos[:, :, j + stride] = X[:nq].T
            torque[:, inner] = _linear_output(c, dense[rows], yr, nz, inp.tff[:, cols], lim)
            torque[:, j + stride] = torque_at(X[:, :, None],
                                              slice(j + stride, j + stride + 1))[:, 0]
            last_state[0] = X.T
            flag((np.abs(X[:nq]) > b[:, None]).any(axis=0), dense, X, j)
            return
        if dense.shape[2] < m:
            dense = np.concatenate([dense, X[:, :, None]], axis=2)
        sl = slice(j + 1, j + m + 1)
        pos[:, :, sl] = np.transpose(dense[:nq], (1, 0, 2))
        torque[:, sl] = torque_at(dense, sl)
        last_state[0] = dense[:, :, -1].T
        flag(False, dense, X, j)

    with np.errstate(over="ignore", invalid="ignore"):
        etdrk4_steps(N, X, (eX2, p1h, Gend, Gd), nsteps, nint, stride, 1, output)
    final = np.array(last_state[0])
    if bad.any():
        late = t[None, :] >= when[:, None]
        pos[np.broadcast_to(late[:, None, :], pos.shape)] = np.nan
        torque[late] = np.nan
        final[bad] = np.nan
    return pos, torque, final, bad, when


def _steps_numba(c, lim, P, idx, p, torque0, q0, X, A, exact, coefficients, inp, t, stride,
                 nsteps, b):
    """The same steps in the compiled kernel of :mod:`armctl._closedloop_numba`.

    ``torque0`` (n,): the applied torque at t = 0 (the law at the initial states, as
    the Jacobian's point; the kernel forms the torque of the later samples).
    Returns the numpy steps' arrays.
    """
    fn = kernels.compiled_kernel("closed_loop", module="_closedloop_numba")
    n, d, nq = X.shape[1], X.shape[0], q0.shape[1]
    eX2, p1h, Gend, Gd = coefficients
    if _compiled_law(c) == "smc":
        Pn = kernels.pack_parameters(c.params, 1)[0]
        smc = np.array([c.lam, c.eta, c.phi], dtype=float)
    else:                 # the linear record (an empty smc selects the linear law)
        Pn, smc = np.zeros(len(p.model.parameters)), np.zeros(0)
    noise = inp.noise if inp.noise is not None else np.zeros((n, 0, 0))
    pos = np.empty((n, nq, t.size))
    torque = np.empty((n, t.size))
    torque[:, 0] = torque0
    final = np.empty((n, d))
    when, bad = np.full(n, np.nan), np.zeros(n, dtype=np.bool_)

    def c2(M):
        return np.ascontiguousarray(M, dtype=np.float64)

    combined = smc.size == 0 and Gd.shape[2] < d     # _dense_rows: rows :nq + [Dc S, Cc] X
    signals = (inp.ref_q, inp.ref_v, inp.tff, inp.ks, inp.noise is not None, noise, inp.nk,
               inp.nw, idx.astype(np.int64))
    law = (c2(c.Ac), c2(c.Bc), c2(c.Dc[0]), c2(c.Baw), exact, Pn, float(lim), combined,
           p.model.actuated_index)
    coef = (eX2, p1h, Gend, Gd, c2(np.moveaxis(A[nq:], 2, 0)))
    kernels.patient_blocks(
        fn, n, kernels.model_functions(p), kernels.pack_parameters(P, n), np.zeros(n),
        c2(X.T), coef, signals, c2(c.Cc[0]), law, smc, b, t, (stride, 1, nsteps),
        (pos, torque, final, when), bad)
    return pos, torque, final, bad, when
