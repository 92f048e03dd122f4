"""An independent symbolic derivation of the six-DOF arm ``arm6``'s equations of motion.

The thesis's arm (tests/sympy_arm.py's energies, written out again here) plus
the forearm's vertical displacement yf: kinetic + m2 ẏf²/2, potential
+ k6 (yf − y1)²/2 + m2 g yf, dissipation + c6 (ẏf − ẏ1)²/2. The
Euler-Lagrange equations (3.32) with the generalized force T on the elbow
angle, taken with time derivatives of functions of t. Nothing here uses armctl.
"""

from functools import lru_cache

import sympy as sp

NAMES = ("m1 m2 m3 k1 k2 k3 k4 k5 kt k6 c1 c2 c3 c4 c5 ct c6 L Lg J theta_nom g").split()
DOFS = ("z1", "z2", "z3", "y1", "theta", "yf")


@lru_cache(maxsize=1)
def derive():
    t = sp.symbols("t")
    P = {n: sp.symbols(n, positive=True) for n in NAMES}
    m1, m2, m3 = P["m1"], P["m2"], P["m3"]
    k1, k2, k3, k4, k5, kt, k6 = (P[n] for n in ("k1", "k2", "k3", "k4", "k5", "kt", "k6"))
    c1, c2, c3, c4, c5, cT, c6 = (P[n] for n in ("c1", "c2", "c3", "c4", "c5", "ct", "c6"))
    L, Lg, J, thn, g = P["L"], P["Lg"], P["J"], P["theta_nom"], P["g"]
    z0f = sp.Function("z0")(t)
    T = sp.symbols("T")
    q = [sp.Function(n)(t) for n in DOFS]
    z1, z2, z3, y1, th, yf = q
    d = [sp.diff(x, t) for x in q]
    phi = th + thn
    # Upper-arm centre of gravity (eq. 3.3) and the shoulder-spring ends (3.14, 3.17).
    rg = sp.Matrix([z3 + Lg * sp.cos(phi), y1 + Lg * sp.sin(phi)])
    vg = rg.diff(t)
    z4 = z3 + L * sp.cos(phi)
    y2 = y1 + L * sp.sin(phi)
    # The forearm mass m2 moves horizontally (z2) and vertically (yf).
    KE = (m1 * d[0] ** 2 + m2 * (d[1] ** 2 + d[5] ** 2) + m3 * vg.dot(vg)
          + J * d[4] ** 2) / 2
    PE = ((k1 * (z1 - z0f) ** 2 + k2 * (z2 - z1) ** 2 + k3 * (z3 - z2) ** 2 + kt * phi ** 2
           + k4 * z4 ** 2 + k5 * y2 ** 2 + k6 * (yf - y1) ** 2) / 2
          + m3 * g * (y1 + Lg * sp.sin(phi)) + m2 * g * yf)
    DE = (c1 * (d[0] - z0f.diff(t)) ** 2 + c2 * (d[1] - d[0]) ** 2 + c3 * (d[2] - d[1]) ** 2
          + cT * d[4] ** 2 + c4 * z4.diff(t) ** 2 + c5 * y2.diff(t) ** 2
          + c6 * (d[5] - d[3]) ** 2) / 2
    Qgen = [0, 0, 0, 0, T, 0]
    eqs = [sp.diff(sp.diff(KE, d[i]), t) - sp.diff(KE, q[i]) + sp.diff(PE, q[i])
           + sp.diff(DE, d[i]) - Qgen[i] for i in range(6)]   # (3.32)
    n = len(DOFS)
    qs = sp.symbols(f"q0:{n}")
    qds = sp.symbols(f"qd0:{n}")
    qdds = sp.symbols(f"qdd0:{n}")
    z0s, dz0s = sp.symbols("z0s dz0s")
    subs = {sp.diff(q[i], t, 2): qdds[i] for i in range(n)}
    subs.update({sp.diff(q[i], t): qds[i] for i in range(n)})
    subs[z0f.diff(t)] = dz0s
    eqs = [e.subs(subs) for e in eqs]
    subs2 = {q[i]: qs[i] for i in range(n)}
    subs2[z0f] = z0s
    E = sp.Matrix([sp.expand(e.subs(subs2)) for e in eqs])
    Mq = E.jacobian(qdds)
    rest = sp.simplify(E - Mq * sp.Matrix(qdds))
    return dict(P=P, q=qs, qd=qds, qdd=qdds, z0=z0s, dz0=dz0s, T=T, E=E, M=Mq, rest=rest)


@lru_cache(maxsize=1)
def numeric():
    """Numeric functions of the independent derivation (sympy.lambdify; armctl not used).

    ``equations(P, q, qd, qdd, z0, dz0, T)`` -> E (6,): the residual of eq. (3.32);
    ``mass(P, q)`` -> M (6, 6); ``rest(P, q, qd, z0, dz0, T)`` -> E − M q̈;
    ``linear(P)`` -> (M0, C0, K0, F0, B0) of the Taylor expansion at q = q̇ = 0 (eq. 3.50),
    B0 (6, 3) the input matrix of [T, z0, ż0].
    ``P`` is a mapping of the parameters by name.
    """
    import numpy as np

    d = derive()
    syms = [d["P"][n] for n in NAMES]
    args = syms + list(d["q"]) + list(d["qd"]) + [d["z0"], d["dz0"], d["T"]]
    E = sp.lambdify(syms + list(d["q"]) + list(d["qd"]) + list(d["qdd"])
                    + [d["z0"], d["dz0"], d["T"]], list(d["E"]), "numpy")
    M = sp.lambdify(args, d["M"], "numpy")
    rest = sp.lambdify(args, list(d["rest"]), "numpy")
    zero = {s: 0 for s in list(d["q"]) + list(d["qd"]) + list(d["qdd"])}
    zero.update({d["z0"]: 0, d["dz0"]: 0, d["T"]: 0})
    lin = sp.lambdify(syms, [d["E"].jacobian(v).subs(zero) for v in (d["qdd"], d["qd"], d["q"])]
                      + [-d["E"].subs(zero),
                         -d["E"].jacobian([d["T"], d["z0"], d["dz0"]]).subs(zero)], "numpy")

    def values(P):
        return [P[n] for n in NAMES]

    return {
        "equations": lambda P, q, qd, qdd, z0, dz0, T: np.array(
            E(*values(P), *q, *qd, *qdd, z0, dz0, T), dtype=float),
        "mass": lambda P, q: np.array(M(*values(P), *q, *([0.0] * 6), 0.0, 0.0, 0.0),
                                      dtype=float),
        "rest": lambda P, q, qd, z0, dz0, T: np.array(rest(*values(P), *q, *qd, z0, dz0, T),
                                                      dtype=float).reshape(-1),
        "linear": lambda P: tuple(np.array(m, dtype=float).reshape(shape) for m, shape in
                                  zip(lin(*values(P)), [(6, 6)] * 3 + [(6,), (6, 3)],
                                      strict=True)),
    }
