"""An independent symbolic derivation of the arm's equations of motion.

Builds the kinetic (3.8), potential (3.20) and dissipation (3.31) energies with
sympy and applies the Euler-Lagrange equations (3.32) with the generalized
force T on the elbow angle. Nothing here uses armctl.
"""

from functools import lru_cache

import sympy as sp

NAMES = ("m1 m2 m3 k1 k2 k3 k4 k5 kt c1 c2 c3 c4 c5 ct L Lg J theta_nom g").split()


@lru_cache(maxsize=1)
def derive():
    t = sp.symbols("t")
    P = {n: sp.symbols(n, positive=True) for n in NAMES}
    m1, m2, m3 = P["m1"], P["m2"], P["m3"]
    k1, k2, k3, k4, k5, kt = (P[n] for n in ("k1", "k2", "k3", "k4", "k5", "kt"))
    c1, c2, c3, c4, c5, cT = (P[n] for n in ("c1", "c2", "c3", "c4", "c5", "ct"))
    L, Lg, J, thn, g = P["L"], P["Lg"], P["J"], P["theta_nom"], P["g"]
    z0f = sp.Function("z0")(t)
    T = sp.symbols("T")
    q = [sp.Function(n)(t) for n in ("z1", "z2", "z3", "y1", "theta")]
    z1, z2, z3, y1, th = q
    d = [sp.diff(x, t) for x in q]
    phi = th + thn
    # Position of the upper-arm centre of gravity, eq. (3.3), and its velocity.
    rg = sp.Matrix([z3 + Lg * sp.cos(phi), y1 + Lg * sp.sin(phi)])
    vg = rg.diff(t)
    KE = (m1 * d[0] ** 2 + m2 * d[1] ** 2 + m3 * vg.dot(vg) + J * d[4] ** 2) / 2  # (3.8)
    z4 = z3 + L * sp.cos(phi)  # (3.14)
    y2 = y1 + L * sp.sin(phi)  # (3.17)
    PE = (k1 * (z1 - z0f) ** 2 + k2 * (z2 - z1) ** 2 + k3 * (z3 - z2) ** 2 + kt * phi ** 2
          + k4 * z4 ** 2 + k5 * y2 ** 2) / 2 + m3 * g * (y1 + Lg * sp.sin(phi))  # (3.20)
    DE = (c1 * (d[0] - z0f.diff(t)) ** 2 + c2 * (d[1] - d[0]) ** 2 + c3 * (d[2] - d[1]) ** 2
          + cT * d[4] ** 2 + c4 * z4.diff(t) ** 2 + c5 * y2.diff(t) ** 2) / 2  # (3.31)
    Qgen = [0, 0, 0, 0, T]
    eqs = []
    for i in range(5):
        e = (sp.diff(sp.diff(KE, d[i]), t) - sp.diff(KE, q[i]) + sp.diff(PE, q[i])
             + sp.diff(DE, d[i]) - Qgen[i])  # (3.32)
        eqs.append(e)
    # Replace derivatives by plain symbols.
    qs = sp.symbols("q0:5")
    qds = sp.symbols("qd0:5")
    qdds = sp.symbols("qdd0:5")
    z0s, dz0s = sp.symbols("z0s dz0s")
    subs = {}
    for i in range(5):
        subs[sp.diff(q[i], t, 2)] = qdds[i]
    for i in range(5):
        subs[sp.diff(q[i], t)] = qds[i]
    subs[z0f.diff(t)] = dz0s
    eqs = [e.subs(subs) for e in eqs]
    subs2 = {q[i]: qs[i] for i in range(5)}
    subs2[z0f] = z0s
    eqs = [sp.expand(e.subs(subs2)) for e in eqs]
    E = sp.Matrix(eqs)
    Mq = E.jacobian(qdds)
    rest = sp.simplify(E - Mq * sp.Matrix(qdds))
    return dict(P=P, q=qs, qd=qds, qdd=qdds, z0=z0s, dz0=dz0s, T=T, E=E, M=Mq, rest=rest)
