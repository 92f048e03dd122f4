"""The steps of one Monte Carlo chunk, each a public function.

A chunk of patients goes through::

    sample_patients → patient_equilibria → reference_batch → ReferenceBatch.sample
        → feedforward_torque (nominal: applied; patients: needed)
        → simulate_patients → error_metrics

:func:`run_chunk` is exactly that sequence (plus bookkeeping: patients with no
equilibrium are kept with their own status, histories are kept in full or
for a seeded sample only). Each step is an ordinary public function, so a
closed-loop simulation or a compiled backend replaces one call.
"""

from __future__ import annotations

import numpy as np

from ..arms import arm_model
from ..closedloop import closed_loop_references, simulate_closed_loop_batch
from ..feedforward import feedforward_torque
from ..integrators import (
    batch_equilibrium,
    check_bounds,
    simulate_linear_batch,
    simulate_nonlinear_batch,
)
from ..kernels import error_statistics, reference_torques
from ..linear import linear_matrices
from ..model import _linear_models, equilibrium
from ..nonlinear import _model_and_P, nonlinear_equilibrium
from ..params import ArmParameters
from ..patients import sample_patients, unstack_parameters

__all__ = ["STATUSES", "DEFAULT_STRIDE", "default_stride", "patient_equilibria",
           "nominal_target", "simulate_patients", "run_chunk"]

#: Patient status values: simulated to the end; left the physical bounds (or
#: became non-finite) during the simulation; no static equilibrium found under
#: its excitation, so it has no initial state and was not simulated.
STATUSES: tuple[str, ...] = ("ok", "diverged", "no-equilibrium")
_STATUS_DTYPE = "U14"

#: Default output intervals per ETDRK4 step of the Monte Carlo: h = 8 ms at the
#: default dt = 1 ms, ~1e-7 m or rad from rtol = 1e-10 solves, open and closed loop
#: (docs/performance.md; the half step, a stage time, is still an output time).
DEFAULT_STRIDE: int = 8


def default_stride(dt: float, noise=None) -> int:
    """The Monte Carlo's output intervals per step: :data:`DEFAULT_STRIDE`, or fewer for noise.

    Sensor noise (:class:`armctl.SensorNoise`) is linear between its samples,
    so its sample time must be a whole number of steps: the largest stride
    ≤ :data:`DEFAULT_STRIDE` whose step ``stride·dt`` divides it (4 for the
    default noise, sampled every 4 ms, at dt = 1 ms).
    """
    if noise is None:
        return DEFAULT_STRIDE
    for s in range(DEFAULT_STRIDE, 1, -1):
        ratio = noise.sample_time / (s * dt)
        if round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9:
            return s
    return 1


def _take(params, idx):
    return {k: (v[idx] if np.ndim(v) else v) for k, v in params.items()}


def _linear_equilibria(params, z0):
    """``K⁻¹F`` of eq. (3.51) for stacked parameters and excitations (n,), batched."""
    model = _model_and_P(params)[0]
    _, _, K, F, B = _linear_models(model.pack(params).reshape(len(model.parameter_names), -1),
                                   model)
    F = F + B[:, :, model.inputs.index("z0")] * z0[:, None]
    return np.linalg.solve(K, F[:, :, None])[:, :, 0]


def _equilibria(solve, params, z0, idx, found, q0, causes):
    """``solve`` on the patients ``idx``; bisect a failing batch to find the patients that fail."""
    try:
        q = solve(_take(params, idx), z0[idx])
        if not np.all(np.isfinite(q)):
            raise FloatingPointError("non-finite equilibrium")
    except (RuntimeError, FloatingPointError, np.linalg.LinAlgError) as exc:
        if idx.size == 1:
            causes[int(idx[0])] = f"no static equilibrium found ({exc})"
            return
        half = idx.size // 2
        _equilibria(solve, params, z0, idx[:half], found, q0, causes)
        _equilibria(solve, params, z0, idx[half:], found, q0, causes)
        return
    q0[idx] = q
    found[idx] = True


def patient_equilibria(params, z0, model="nonlinear"):
    """Each patient's static equilibrium under its excitation (its initial state).

    Parameters
    ----------
    params : mapping
        Stacked patient parameters ``{name: array (n,)}``
        (:attr:`armctl.PatientSample.params`).
    z0 : array_like, shape (n,)
        Excitation of each patient [m].
    model : {"nonlinear", "linear"}
        Eq. (3.43) with q̇ = q̈ = 0 (batched Newton,
        :func:`armctl.integrators.batch_equilibrium`) or ``K⁻¹F`` of eq. (3.51),
        batched.

    Returns
    -------
    q0 : numpy.ndarray, shape (n, nq)
        Equilibria [m, rad]; NaN rows where none was found.
    found : numpy.ndarray of bool, shape (n,)
    causes : dict
        Row index → why no equilibrium was found (rows of ``found == False``).

    Notes
    -----
    One patient without an equilibrium must not cost the others theirs: a
    batch that fails is bisected until the failing patients are isolated
    (O(k log n) extra solves for k failures).
    """
    z0 = np.asarray(z0, dtype=float).reshape(-1)
    n = z0.size
    q0 = np.full((n, len(_model_and_P(params)[0].dofs)), np.nan)
    found = np.zeros(n, dtype=bool)
    causes: dict[int, str] = {}
    if n == 0:
        return q0, found, causes
    solve = (lambda P, z: batch_equilibrium(P, z0=z)) if model == "nonlinear" \
        else _linear_equilibria
    _equilibria(solve, params, z0, np.arange(n), found, q0, causes)
    return q0, found, causes


def nominal_target(p: ArmParameters, feedforward: str = "nonlinear") -> np.ndarray:
    """The nominal arm's unforced equilibrium under the design model [m, rad], shape (nq,).

    The target every patient's references end at (eq. 3.52, or the static
    solution of eq. 3.43 for a nonlinear design).
    """
    return nonlinear_equilibrium(p) if feedforward == "nonlinear" else equilibrium(p)


def _sampled_torque(samples, timepts, off_grid):
    """``f(times) -> (n, m)``: the samples at grid times, ``off_grid(times)`` elsewhere."""
    t = timepts
    step = t[1] - t[0]
    n = samples.shape[0]

    def torque(times):
        times = np.asarray(times, dtype=float)
        k = np.rint((times - t[0]) / step).astype(int)
        on = (k >= 0) & (k < t.size)
        on[on] &= np.abs(t[k[on]] - times[on]) <= 1e-9 * step
        if on.all():
            return samples[:, k]
        if off_grid is None:
            raise ValueError("the integrator asked for the torque between samples; pass "
                             "off_grid= to evaluate it there")
        out = np.empty((n, times.size))
        out[:, on] = samples[:, k[on]]
        out[:, ~on] = off_grid(times[~on])
        return out
    return torque


def simulate_patients(params, initial, timepts, torque, *, model="nonlinear", off_grid=None,
                      bounds=None, stride=DEFAULT_STRIDE, backend="auto"):
    """Simulate every patient from rest at ``initial`` under a torque on the actuated coordinate.

    The one simulation step of the Monte Carlo (open loop here; a batched
    closed-loop simulation replaces this call).

    Parameters
    ----------
    params : mapping
        Stacked patient parameters ``{name: array (n,)}``.
    initial : array_like, shape (n, nq)
        Initial displacements [m, rad] (at rest: zero rates).
    timepts : array_like, shape (nt,)
        Uniform output times [s].
    torque : array_like, shape (n, nt)
        Torque samples on ``timepts`` [N·m] (e.g.
        ``FeedforwardTorque.torque``).
    model : {"nonlinear", "linear"}
        Patient model: eq. (3.43) by batched ETDRK4
        (:func:`armctl.simulate_nonlinear_batch`, the torque evaluated at
        the stage times) or each patient's eq. (3.50) by exact first-order
        hold discretization (:func:`armctl.simulate_linear_batch`).
    off_grid : callable, optional
        ``off_grid(times (m,)) -> (n, m)``: the torque at stage times that
        are not output times (odd ``stride``, or past ``timepts[-1]``).
    bounds : sequence of nq floats, optional
        Physical bounds of the "diverged" status [m, rad] (default
        :func:`armctl.integrators.divergence_limits`).
    stride : int, default 8
        Output intervals per ETDRK4 step (nonlinear model; the default of
        :func:`armctl.monte_carlo`, :data:`DEFAULT_STRIDE`).
    backend : {"auto", "numpy", "numba"}, default "auto"
        Of the nonlinear integrator (:func:`armctl.simulate_nonlinear_batch`).

    Returns
    -------
    armctl.BatchResult
        Absolute displacements ``states`` (n, nq, nt) [m, rad], status,
        diverged_at, method.
    """
    t = np.asarray(timepts, dtype=float)
    q0 = np.asarray(initial, dtype=float)
    n = q0.shape[0]
    T = np.asarray(torque, dtype=float)
    if T.shape != (n, t.size):
        raise ValueError(f"torque must have shape ({n}, {t.size}) (patients, timepts), "
                         f"got {T.shape}")
    nq = q0.shape[1]
    if model == "nonlinear":
        x0 = np.hstack([q0, np.zeros((n, nq))])
        return simulate_nonlinear_batch(params, x0, t, _sampled_torque(T, t, off_grid),
                                        z0=0.0, stride=stride, velocities=False,
                                        bounds=bounds, backend=backend)
    pats = unstack_parameters(params)
    AB = [linear_matrices(q) for q in pats]
    A = np.stack([a for a, _ in AB])
    B = np.stack([b[:, 0] for _, b in AB])
    off = np.stack([equilibrium(q) for q in pats])
    y0 = np.hstack([q0 - off, np.zeros((n, nq))])
    b = check_bounds(bounds, pats[0].model)[:, 0]
    res = simulate_linear_batch(A, B, y0, t, T, offset=off, bounds=b)
    res.states = np.ascontiguousarray(res.states[:, :nq])
    return res


def _empty(n, nq):
    return {"status": np.full(n, "no-equilibrium", dtype=_STATUS_DTYPE),
            "diverged_at": np.full(n, np.nan), "final_errors": np.full((n, nq), np.nan),
            "final_torque_error": np.full(n, np.nan), "peak_torque": np.full(n, np.nan),
            "settling_time": np.full((n, nq + 1), np.nan),
            "overshoot": np.full((n, nq + 1), np.nan)}


def _owned(a):
    """``a`` itself if it owns its (C-contiguous) memory, else a copy: no view leaves a chunk."""
    return a if a.base is None and a.flags.c_contiguous else np.array(a)


def run_chunk(spec: dict) -> dict:
    """Simulate patients ``spec['start'] .. spec['stop'] − 1``; return per-patient arrays.

    ``spec`` holds the run's settings (see :func:`armctl.monte_carlo`). The
    returned arrays are fresh (no view of a working array survives the call):
    per-patient final values and metrics always, full histories for every
    patient when ``spec['histories']``, else for the patients listed in
    ``spec['sample']`` only. Module level, so processes and Dask workers can
    pickle it.
    """
    p = arm_model(spec.get("arm", "thesis")).parameters_type.from_dict(spec["nominal"])
    nq = len(p.model.dofs)
    start, stop = spec["start"], spec["stop"]
    t = np.asarray(spec["timepts"], dtype=float)
    model, ff = spec["model"], spec["feedforward"]
    sample = sample_patients(p, n=stop - start, dispersion=spec["dispersion"],
                             seed=spec["seed"], z0_range=spec["z0_range"],
                             distribution=spec["distribution"], start=start)
    n = len(sample)
    keep = np.asarray([i - start for i in spec.get("sample", ()) if start <= i < stop],
                      dtype=int)
    histories = bool(spec["histories"])
    out = _empty(n, nq)
    out.update(start=start, stop=stop, z0=sample.z0, factors=sample.factors, method=None,
               causes={})

    q0, found, causes = patient_equilibria(sample.params, sample.z0, model)
    out["causes"] = {start + i: c for i, c in causes.items()}
    idx = np.flatnonzero(found)
    if idx.size:
        params = _take(sample.params, idx)
        backend = spec.get("backend", "auto")
        if spec.get("controller") is not None:
            # Closed loop: the same references and feedforward plus feedback; it forms
            # the patients' own (needed) row-5 torques in the same pass.
            res = simulate_closed_loop_batch(
                p, spec["controller"], params, q0[idx], t, feedforward=ff,
                noise=spec.get("noise"), indices=start + idx, stride=spec["stride"],
                bounds=spec["bounds"], backend=backend, patient_torque=True)
            reference, applied, needed = res.reference, res.torque, res.needed_torque
        else:
            refs = closed_loop_references(p, q0[idx], ff)
            reference, applied, needed = _reference_torques(p, params, refs, t, ff, spec,
                                                            backend)

            def off_grid(times):
                return feedforward_torque(p, refs, times, model=ff,
                                          precision="double").torque

            res = simulate_patients(params, q0[idx], t, applied, model=model,
                                    off_grid=off_grid, bounds=spec["bounds"],
                                    stride=spec["stride"], backend=backend)
        torque_error = np.subtract(needed, applied, out=needed)
        del needed
        simulated = res.states
        kept = {"reference": reference, "simulated": simulated, "torque": applied,
                "torque_error": torque_error}
        if not histories and keep.size:
            rows = np.searchsorted(idx, keep)
            have = (rows < idx.size) & (idx[np.minimum(rows, idx.size - 1)] == keep)
            out["sample"] = {"indices": keep + start, **_nan_histories(
                keep.size, nq, t.size, have, {k: v[rows[have]] for k, v in kept.items()})}
        ok = res.status == "ok"
        # Errors (simulated − reference) reduced to settling times and overshoots;
        # the compiled backend does it in one pass without an (n, nq, nt) temporary.
        metrics = error_statistics(simulated, reference, torque_error, t,
                                   spec["settling_threshold"], ok, backend=backend)
        out["status"][idx] = res.status
        out["diverged_at"][idx] = res.diverged_at
        out["final_errors"][idx] = simulated[:, :, -1] - reference[:, :, -1]
        out["final_torque_error"][idx] = torque_error[:, -1]
        out["peak_torque"][idx] = np.max(np.abs(applied), axis=1)
        out["settling_time"][idx] = metrics["settling_time"]
        out["overshoot"][idx] = metrics["overshoot"]
        out["method"] = res.method
        if histories and idx.size == n:
            # Every patient simulated: the chunk's own arrays are the histories.
            out.update({k: _owned(v) for k, v in kept.items()})
        elif histories:
            out.update(_nan_histories(n, nq, t.size, idx, kept))
    if histories and "reference" not in out:
        out.update(_nan_histories(n, nq, t.size))
    if not histories and keep.size and "sample" not in out:
        out["sample"] = {"indices": keep + start, **_nan_histories(keep.size, nq, t.size)}
    return out


def _reference_torques(p, params, refs, t, ff, spec, backend):
    """Reference positions and applied (nominal) and needed (patient) torques [N·m], (n, nt).

    The same numbers as ``refs.sample(t, precision="double")`` and two
    :func:`armctl.feedforward_torque` calls with ``model=ff``; for the
    nonlinear model all three in one pass (:func:`armctl.kernels.reference_torques`).
    """
    if ff != "nonlinear":
        states = refs.sample(t, precision="double")
        applied = feedforward_torque(p, states, model=ff,
                                     torque_limit=spec["torque_limit"]).torque
        needed = feedforward_torque(params, states, model=ff,
                                    torque_limit=spec["torque_limit"]).torque
        return states.position, applied, needed
    reference, applied, needed = reference_torques(p.to_dict(), params, refs, t,
                                                   backend=backend)
    if not (np.all(np.isfinite(applied)) and np.all(np.isfinite(needed))):
        raise ValueError("feedforward torque is not finite; check the references")
    return reference, applied, needed


def _nan_histories(k, nq, nt, rows=None, values=None):
    """NaN histories of ``k`` patients, with ``values`` (a dict of them) written at ``rows``."""
    out = {"reference": np.full((k, nq, nt), np.nan), "simulated": np.full((k, nq, nt), np.nan),
           "torque": np.full((k, nt), np.nan), "torque_error": np.full((k, nt), np.nan)}
    for name, v in (values or {}).items():
        out[name][rows] = v
    return out
