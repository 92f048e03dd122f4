"""Tests of armctl.stepbatch: batched Table 5.3 step metrics of stacked parameters."""

import numpy as np
import pytest
from scipy.linalg import expm

import armctl
from armctl.model import damping_matrix, load_vector, mass_matrix, stiffness_matrix
from armctl.patients import patient_parameters, unstack_parameters
from armctl.stepbatch import batch_step_metrics

#: Fine grid of the independent solution [s]: 0.01 ms on [0, 0.3] s, fifty times
#: finer than batch_step_metrics' default 0.5 ms grid.
_FINE = np.linspace(0.0, 0.3, 30001)


def _expm_metrics(p, z0):
    """Settling times [s] and overshoots [%] of every DOF, written out here.

    The free response of eq. (3.50) from the z0 equilibrium (eq. 3.51) to the
    unforced one (eq. 3.52), stepped with expm(A dt) on :data:`_FINE`; MATLAB
    R2021a's stepinfo: the band is 2 % of the largest error, the settling time
    the last sample outside it, the overshoot the largest error past yfinal in
    the direction of yfinal, relative to |yfinal| (yinit = 0).
    """
    M, C, K = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    qf = np.linalg.solve(K, load_vector(p))
    x = np.concatenate([np.linalg.solve(K, load_vector(p, z0=z0)) - qf, np.zeros(n)])
    step = expm(A * (_FINE[1] - _FINE[0]))
    e = np.empty((_FINE.size, n))
    for k in range(_FINE.size):
        e[k] = x[:n]
        x = step @ x
    outside = np.abs(e) > 0.02 * np.abs(e).max(axis=0)
    ts = np.array([_FINE[np.flatnonzero(outside[:, i]).max()] for i in range(n)])
    os_ = 100.0 * np.maximum(0.0, (np.sign(qf) * e).max(axis=0)) / np.abs(qf)
    return ts, os_


def _stacked_arm6(rng, n):
    model = armctl.arm_model("arm6")
    base = model.defaults().to_dict()
    scaled = set(model.scaled_parameters)
    return {k: v * rng.uniform(0.94, 1.06, n) if k in scaled else v for k, v in base.items()}


@pytest.mark.parametrize("arm", ["thesis", "arm6"])
def test_stacked_parameters_against_expm_per_arm(arm):
    # patients with their own L, Lg, J as stacked arrays (what sensitivity samples), every
    # arm against its own expm solution on a 50x finer grid: the settling time within
    # 0.03 ms (the fine grid's step is 0.01 ms; the differences seen are about 0.012 ms),
    # the overshoot within 1e-4 of itself (seen: 1e-5, the fine grid's own error)
    rng = np.random.default_rng(3)
    if arm == "thesis":
        params = patient_parameters(armctl.ArmParameters.thesis(),
                                    rng.uniform(0.94, 1.06, (4, 18)))
    else:
        params = _stacked_arm6(rng, 3)
    b = batch_step_metrics(params, z0=0.15, arm=arm)
    model = armctl.arm_model(arm)
    arms = [model.parameters_type(**{k: float(np.broadcast_to(v, (b.unstable.size,))[i])
                                     for k, v in params.items()})
            for i in range(b.unstable.size)]
    assert b.dofs == model.dofs and not b.unstable.any()
    for i, p in enumerate(arms):
        ts, os_ = _expm_metrics(p, 0.15)
        np.testing.assert_allclose(b.settling_time[i, 0], ts, atol=3e-5, err_msg=f"arm {i}")
        np.testing.assert_allclose(b.overshoot[i, 0], os_, rtol=1e-4, atol=1e-9,
                                   err_msg=f"arm {i}")
    # the same arms as parameter objects: the same numbers to the bit
    objects = batch_step_metrics(arms, z0=0.15)
    np.testing.assert_array_equal(objects.settling_time, b.settling_time)
    np.testing.assert_array_equal(objects.overshoot, b.overshoot)


def test_stacked_chunks_and_scalars():
    # chunks of 3 arms over 7 patients give the arms' values of one block; a scalar
    # parameter broadcasts (θ̃ and g are scalars here)
    rng = np.random.default_rng(5)
    params = patient_parameters(armctl.ArmParameters.thesis(),
                                rng.uniform(0.94, 1.06, (7, 18)))
    params["g"] = 9.81
    whole = batch_step_metrics(params, z0=(0.05, 0.15))
    chunked = batch_step_metrics(params, z0=(0.05, 0.15), chunk_size=3)
    np.testing.assert_array_equal(whole.settling_time, chunked.settling_time)
    one = batch_step_metrics(unstack_parameters(params)[4:5], z0=(0.05, 0.15))
    np.testing.assert_array_equal(one.settling_time[0], whole.settling_time[4])
