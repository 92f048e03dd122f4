"""The batched engine on the six-DOF arm ``arm6`` against tight solve_ivp solves.

The right-hand side of every reference solve here is the independent sympy
derivation of tests/arm6_sympy.py, lambdified (nothing of armctl's equations):
``M(q) q̈ + rest(q, q̇, z0, ż0, T) = 0``. The laws of the controllers are
written out from their records (``Ac, Bc, Cc, Dc, Baw``; the sliding-mode law
from M and rest: ``J_a = 1/(M⁻¹)_aa``, ``Φ = J_a (M⁻¹(−rest))_a`` at T = 0), the
feedforward torque is the sympy row of the actuated coordinate along the
references. Both backends (numpy and numba) are held to 1e-6 [m, rad] on the
Monte Carlo's grid (dt = 1 ms, h = 8 ms), the accuracy the Monte Carlo claims.
"""

from functools import lru_cache

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import armctl
from armctl.closedloop import closed_loop_references, simulate_closed_loop_batch
from armctl.controllers import make_controller
from armctl.integrators import batch_equilibrium, simulate_nonlinear_batch
from armctl.kernels import numba_available
from armctl.patients import sample_patients
from tests import arm6_sympy

ARM = armctl.arm_model("arm6")
NQ = len(arm6_sympy.DOFS)
IA = arm6_sympy.DOFS.index("theta")
BACKENDS = ["numpy"] + (["numba"] if numba_available() else [])
TOL = 1e-6                       # [m, rad]
# The Monte Carlo's grid: dt = 1 ms, 8 output intervals per ETDRK4 step.
DT, STRIDE = 1e-3, 8

@lru_cache(maxsize=1)
def _sympy_functions():
    """``M(q, P)`` and ``rest(q, q̇, z0, ż0, T, P)`` of tests/arm6_sympy.py, lambdified."""
    d = arm6_sympy.derive()
    P = [d["P"][n] for n in arm6_sympy.NAMES]
    args = [*d["q"], *d["qd"], d["z0"], d["dz0"], d["T"], *P]
    return (sp.lambdify(args, d["M"], "numpy", cse=True),
            sp.lambdify(args, d["rest"], "numpy", cse=True))


def _mass_rest(x, T, P, z0=0.0):
    M, rest = _sympy_functions()
    args = (*x[:2 * NQ], z0, 0.0, T, *(P[n] for n in arm6_sympy.NAMES))
    return np.asarray(M(*args), dtype=float), np.asarray(rest(*args), dtype=float)[:, 0]


def _accelerations(x, T, P, z0=0.0):
    M, rest = _mass_rest(x, T, P, z0)
    return np.linalg.solve(M, -rest)


def _solve(rhs, x0, t):
    sol = solve_ivp(rhs, (t[0], t[-1]), x0, method="LSODA", t_eval=t, rtol=1e-10,
                    atol=1e-13)
    assert sol.success, sol.message
    return sol.y


@pytest.fixture(scope="module")
def patients():
    """Three ±6 % arm6 patients at rest under their excitations (every parameter scaled)."""
    s = sample_patients(ARM.defaults(), n=3, seed=5)
    assert s.factors.shape == (3, 20)            # 15 + k6, c6 design parameters, L, Lg, J
    q0 = batch_equilibrium(s.params, z0=s.z0)
    return s, q0


def _patient(s, i):
    return {k: float(v[i]) for k, v in s.params.items()}


@pytest.mark.parametrize("backend", BACKENDS)
def test_open_loop_batch_matches_solve_ivp(patients, backend):
    """simulate_nonlinear_batch on the Monte Carlo's grid: the patients released from
    their z0 equilibrium (z0 removed at t = 0) under a time-varying elbow torque."""
    s, q0 = patients
    t = np.arange(0.0, 0.4 + DT / 2, DT)

    def torque(tt):
        return 0.8 * np.sin(2 * np.pi * 2.0 * np.asarray(tt)) + 0.3

    x0 = np.hstack([q0, np.zeros_like(q0)])
    r = simulate_nonlinear_batch(s.params, x0, t, torque, stride=STRIDE, backend=backend)
    assert r.states.shape == (3, 2 * NQ, t.size) and np.all(r.status == "ok")
    for i in range(3):
        P = _patient(s, i)
        y = _solve(lambda tt, x, P=P: np.concatenate([x[NQ:],
                                                       _accelerations(x, torque(tt), P)]),
                   x0[i], t)
        err = np.max(np.abs(r.positions[i] - y[:NQ]))
        assert err < TOL, err
        # the motion is real: the arm moves by far more than the tolerance
        assert np.max(np.ptp(y[:NQ], axis=1)) > 1e3 * TOL


def _references(refs, i, tt):
    """Patient i's references ``q, q̇, q̈`` at time tt (the exponential sums, written out)."""
    a = np.asarray(refs.coefficients[i], dtype=float)            # (nq, N)
    k = np.arange(1, a.shape[1] + 1)
    lam = np.asarray(refs.rates, dtype=float)[:, None] * k[None, :]
    e = np.exp(-lam * tt)
    return (a * e).sum(1), (-lam * a * e).sum(1), (lam**2 * a * e).sum(1)


def _feedforward(p, x_ref, qdd_ref):
    """Nominal torque along the reference: the sympy actuated row with T = 0 (eq. 4.19)."""
    M, rest = _mass_rest(x_ref, 0.0, p)
    return float(M[IA] @ qdd_ref + rest[IA])


def _law(c, Pn):
    """``u_fb(x, ξ, x_ref)`` and ``ξ̇`` of controller c, written out from its record."""
    idx = c.measured_index
    if c.kind == "smc":
        def phi(x):
            M, rest = _mass_rest(x, 0.0, Pn)
            Mi = np.linalg.inv(M)
            Ja = 1.0 / Mi[IA, IA]
            return Ja, Ja * (Mi @ -rest)[IA]

        def law(x, xi, xr):
            e = x - xr
            Ja, ph = phi(x)
            sv = e[NQ + IA] + c.lam * e[IA]
            u = Ja * (-c.lam * e[NQ + IA] - c.eta * np.tanh(sv / c.phi))
            return u - (ph - phi(xr)[1]), np.zeros(0)
        return law

    def law(x, xi, xr):
        e = (x - xr)[idx]
        return -(c.Cc[0] @ xi + c.Dc[0] @ e), c.Ac @ xi + c.Bc @ e
    return law


@pytest.mark.parametrize("name", ["lqr", "lqi", "lqg", "pid", "smc"])
def test_closed_loop_batch_matches_solve_ivp(patients, name):
    """simulate_closed_loop_batch with each controller, both backends, on the Monte
    Carlo's grid: the nominal feedforward along the references plus the saturated law
    with back-calculation anti-windup."""
    s, q0 = patients
    p = ARM.defaults()
    c = make_controller(p, name)
    t = np.arange(0.0, 0.15 + DT / 2, DT)
    refs = closed_loop_references(p, q0)
    Pn = p.to_dict()
    law = _law(c, Pn)
    lim, nc = c.torque_limit, c.nstates
    runs = [simulate_closed_loop_batch(p, c, s.params, q0, t, stride=STRIDE, backend=b)
            for b in BACKENDS]
    for i in (1,):
        P = _patient(s, i)

        def rhs(tt, X, i=i, P=P):
            q, qd, qdd = _references(refs, i, tt)
            xr = np.concatenate([q, qd])
            u, xid = law(X[:2 * NQ], X[2 * NQ:], xr)
            tu = _feedforward(Pn, xr, qdd) + u
            T = min(max(tu, -lim), lim)
            return np.concatenate([X[NQ:2 * NQ], _accelerations(X, T, P),
                                   xid + c.Baw * (T - tu)])

        X0 = np.concatenate([q0[i], np.zeros(NQ + nc)])
        y = _solve(rhs, X0, t)
        for r in runs:
            assert r.status[i] == "ok"
            err = np.max(np.abs(r.positions[i] - y[:NQ]))
            assert err < TOL, (name, err)


def test_monte_carlo_matches_solve_ivp():
    """monte_carlo on arm6 (open loop, the nominal feedforward): its patients' simulated
    histories against the solve of each patient's own sympy equations under the torque
    along the references, both backends."""
    p = ARM.defaults()
    runs = [armctl.monte_carlo(p, n=2, seed=3, t_final=0.3, histories=True,
                               engine=armctl.Engine(backend=b)) for b in BACKENDS]
    r = runs[0]
    s = sample_patients(p, n=2, seed=3)
    np.testing.assert_array_equal(r.z0, s.z0)
    q0 = batch_equilibrium(s.params, z0=s.z0)
    refs = closed_loop_references(p, q0)
    Pn = p.to_dict()
    for i in range(2):
        P = _patient(s, i)

        def rhs(tt, x, i=i, P=P):
            q, qd, qdd = _references(refs, i, tt)
            T = _feedforward(Pn, np.concatenate([q, qd]), qdd)
            return np.concatenate([x[NQ:], _accelerations(x, T, P)])

        y = _solve(rhs, np.concatenate([q0[i], np.zeros(NQ)]), r.timepts)
        for run in runs:
            assert run.status[i] == "ok"
            assert np.max(np.abs(run.simulated[i] - y[:NQ])) < TOL
    assert r.settings["arm"] == "arm6" and "yf" in str(r.summary())
