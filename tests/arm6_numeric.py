"""Numeric functions of the independent sympy derivation of ``arm6`` (tests/arm6_sympy.py).

For tests that compare armctl's analyses of arm6 with computations that use none of
armctl's equations: the Euler-Lagrange residual and its Taylor expansion at q = 0.
"""

import functools

import numpy as np
import sympy as sp

from armctl import arm_model
from tests import arm6_sympy


@functools.cache
def reference():
    """Numeric functions of tests/arm6_sympy.py at arm6's defaults (no armctl equations).

    Returns ``(p, M(q), rest(q, qd, z0), (M0, C0, K0, E0(z0)))``: the mass matrix and
    the rest of the Euler-Lagrange residual ``E = M q̈ + rest`` (T = ż0 = 0), and the
    Taylor expansion of E about q = q̇ = q̈ = 0 (eq. 3.50's linear model).
    """
    d = arm6_sympy.derive()
    p = arm_model("arm6").defaults()
    values = {d["P"][k]: v for k, v in p.to_dict().items()}
    fixed = {d["T"]: 0, d["dz0"]: 0}
    M = sp.lambdify([d["q"]], d["M"].subs(values), "numpy")
    rest = sp.lambdify([d["q"], d["qd"], d["z0"]], d["rest"].subs(fixed).subs(values), "numpy")
    zero = {s: 0 for s in list(d["q"]) + list(d["qd"]) + list(d["qdd"])}
    E = d["E"].subs(fixed)
    M0, C0, K0 = (np.array(E.jacobian(v).subs(zero).subs({d["z0"]: 0}).subs(values).evalf(30),
                           dtype=float) for v in (d["qdd"], d["qd"], d["q"]))
    E0 = sp.lambdify([d["z0"]], E.subs(zero).subs(values), "numpy")
    return (p, lambda q: np.array(M(q), dtype=float),
            lambda q, qd, z: np.array(rest(q, qd, z), dtype=float).ravel(),
            (M0, C0, K0, lambda z: np.array(E0(z), dtype=float).ravel()))
