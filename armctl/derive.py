"""Equations of motion derived from an arm description, and their generated code.

From an :class:`~armctl.description.ArmDescription`, sympy derives
(Euler–Lagrange, eq. 3.32) ``M(q) q̈ = Q(q, q̇, z0, ż0) + T e_a``: the mass
matrix ``M = ∂²T/∂q̇²`` of the kinetic energy, and the generalized forces

``Q_i = ∂T/∂q_i − Σ_j ∂²T/∂q̇_i∂q_j q̇_j − ∂V/∂q_i − ∂D/∂q̇_i + F_i``

(V the potential, D the dissipation, F the description's other forces), with
the torque T on the actuated coordinate a. From them: the accelerations (a
symbolic sparse LDLᵀ solve of M, the actuated coordinate eliminated last, each
pivot simplified — for the thesis's arm the last pivot, the Schur complement
of the (z3, y1) block, simplifies to J), the Jacobians with respect to the
state, the inputs and the parameters, the
actuated row's inverse dynamics (the feedforward torque, eq. 4.19; eq. 4.18 is
the same row of the linear model), ``J_a θ̈ = Φ + T`` for the computed-torque
law, and the thesis's linear model, eq. (3.50): the Taylor expansion about
``q = 0``, ``q̇ = 0`` with ``M0 = M(0)``, ``C0 = −∂Q/∂q̇``, ``K0 = −∂Q/∂q``,
``F0 = Q(0, 0, 0, 0)`` and the input matrix ``∂(Q + T e_a)/∂[T, z0, ż0]``.

:func:`generate` writes all of it, with common-subexpression elimination, as
one Python module of numpy-ufunc functions per arm, ``armctl/_generated/<name>.py``
(checked in). The same source runs batched on numpy (the rows of ``x`` are
arrays over patients) and compiled by numba for one patient
(:meth:`armctl.description.ArmModel.compiled`). Regenerate with::

    python -m armctl.derive            # every registered arm
    python -m armctl.derive --check    # exit 1 naming the stale modules

sympy is needed here only (the generated modules import numpy alone).
"""

from __future__ import annotations

import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

from .description import INPUTS, ArmDescription

__all__ = ["Derivation", "derive", "generate", "generated_path", "main"]

GENERATED_DIR = Path(__file__).resolve().parent / "_generated"
_COMMAND = "python -m armctl.derive"
_WIDTH = 100


@dataclass(frozen=True)
class Derivation:
    """The symbolic equations of one arm (sympy objects).

    Attributes
    ----------
    q, qd, qdd : tuple of sympy.Symbol
        Positions, rates, accelerations (named ``<dof>``, ``<dof>_dot``,
        ``<dof>_ddot``).
    p : dict
        Parameter symbols by name.
    z0, dz0, T : sympy.Symbol
        Inputs.
    M : sympy.Matrix
        Mass matrix M(q).
    Q : sympy.Matrix
        Generalized forces without T.
    actuated : int
        Row of T.
    """

    description: ArmDescription
    q: tuple
    qd: tuple
    qdd: tuple
    p: dict
    z0: object
    dz0: object
    T: object
    M: object
    Q: object
    actuated: int


def derive(description: ArmDescription) -> Derivation:
    """The mass matrix and generalized forces of ``description`` (eq. 3.32).

    Raises
    ------
    ValueError
        If the kinetic energy depends on the inputs, or is not quadratic in
        the rates (the mass matrix would depend on them).
    """
    import sympy as sp

    d = description
    names = [c.name for c in d.coordinates]
    q = tuple(sp.Symbol(n, real=True) for n in names)
    qd = tuple(sp.Symbol(f"{n}_dot", real=True) for n in names)
    qdd = tuple(sp.Symbol(f"{n}_ddot", real=True) for n in names)
    p = {par.name: sp.Symbol(par.name, real=True) if par.angle else
         sp.Symbol(par.name, positive=True) for par in d.parameters}
    z0, dz0, T = (sp.Symbol(n, real=True) for n in ("z0", "dz0", "T"))
    qm, qdm = dict(zip(names, q, strict=True)), dict(zip(names, qd, strict=True))
    um = {"z0": z0, "dz0": dz0}
    KE = sp.expand(d.kinetic(qm, qdm, p, um))
    V = d.potential(qm, qdm, p, um)
    D = d.dissipation(qm, qdm, p, um)
    extra = d.forces(qm, qdm, p, um) if d.forces is not None else {}
    if KE.has(z0) or KE.has(dz0):
        raise ValueError(f"{d.name}: the kinetic energy must not depend on z0, dz0")
    n = len(q)
    M = sp.Matrix(n, n, lambda i, j: sp.simplify(sp.diff(KE, qd[i], qd[j])))
    if any(M[i, j].has(*qd) for i in range(n) for j in range(n)):
        raise ValueError(f"{d.name}: the kinetic energy must be quadratic in the rates")
    Q = []
    for i in range(n):
        dKdqd = sp.diff(KE, qd[i])
        gyro = sum(sp.diff(dKdqd, q[j]) * qd[j] for j in range(n))
        Qi = (sp.diff(KE, q[i]) - gyro - sp.diff(V, q[i]) - sp.diff(D, qd[i])
              + extra.get(names[i], 0))
        Q.append(sp.expand(Qi))
    return Derivation(d, q, qd, qdd, p, z0, dz0, T, M, sp.Matrix(Q), names.index(d.actuated))


# ---------------------------------------------------------------------------
# The sparse solve of M q̈ = r
# ---------------------------------------------------------------------------
def _elimination(M, actuated):
    """Symbolic LDLᵀ of the symmetric sparse M: pivots in min-degree order, actuated last.

    Returns the order and the reduced matrix: on and above the diagonal the
    reduced rows (every changed entry simplified, so the last pivot of the
    thesis's arm is J), below it the multipliers.
    """
    import sympy as sp

    n = M.shape[0]
    A = sp.Matrix(M)
    degree = [sum(1 for j in range(n) if j != i and A[i, j] != 0) for i in range(n)]
    order = sorted((i for i in range(n) if i != actuated), key=lambda i: (degree[i], i))
    order.append(actuated)
    for k_pos, k in enumerate(order):
        for i in order[k_pos + 1:]:
            if A[i, k] == 0:
                continue
            f = sp.simplify(A[i, k] / A[k, k])
            for j in order[k_pos + 1:]:
                if A[k, j] != 0:
                    A[i, j] = sp.simplify(sp.trigsimp(sp.factor(A[i, j] - f * A[k, j])))
            A[i, k] = f          # the multiplier, kept for the forward substitution
    return order, A


def _solve(order, A, rhs):
    """Statements ``[(symbol, expression)]`` solving M x = rhs with the elimination of M.

    The reduced right-hand sides and the solution are new symbols (``r_<i>``,
    the entries of the returned solution), so the code follows the
    substitution steps.
    """
    import sympy as sp

    n = len(order)
    b = list(rhs)
    steps = []
    for k_pos, k in enumerate(order):
        for i in order[k_pos + 1:]:
            if A[i, k] != 0 and b[k] != 0:
                b[i] = b[i] - A[i, k] * b[k]
    pivot = {k: A[k, k] for k in order}
    x = [None] * n
    for k_pos in range(n - 1, -1, -1):
        k = order[k_pos]
        later = order[k_pos + 1:]
        num = b[k] - sum((A[k, j] * x[j] for j in later if A[k, j] != 0), sp.Integer(0))
        sym = sp.Symbol(f"r_{k}")
        steps.append((sym, num / pivot[k]))
        x[k] = sym
    return steps, x, b, pivot


# ---------------------------------------------------------------------------
# Code printing
# ---------------------------------------------------------------------------
def _printer():
    import sympy as sp
    from sympy.printing.precedence import PRECEDENCE
    from sympy.printing.pycode import PythonCodePrinter

    class Printer(PythonCodePrinter):
        """numpy ufuncs; integer powers as products (no OverflowError on Python floats)."""

        def _print_sin(self, e):
            return f"np.sin({self._print(e.args[0])})"

        def _print_cos(self, e):
            return f"np.cos({self._print(e.args[0])})"

        def _print_Rational(self, e):
            return repr(float(e))

        def _print_Half(self, e):
            return "0.5"

        def _print_Pow(self, e, rational=False):
            base, ex = e.as_base_exp()
            if ex.is_Integer and 1 < abs(int(ex)) <= 4:
                b = self.parenthesize(base, PRECEDENCE["Mul"], strict=True)
                prod = "*".join([b] * abs(int(ex)))
                return prod if ex > 0 else f"1.0/({prod})"
            if ex == -1:
                return f"1.0/{self.parenthesize(base, PRECEDENCE['Mul'], strict=True)}"
            return super()._print_Pow(e, rational=rational)

        def _print_Mul(self, e):
            # A lone denominator b**k prints as "/b*b" through _print_Pow: parenthesize it.
            text = super()._print_Mul(e)
            den = [f for f in e.args if f.is_Pow and f.exp.is_Integer and -4 <= f.exp < -1]
            if len(den) == 1:
                b = self.parenthesize(den[0].base, PRECEDENCE["Mul"], strict=True)
                prod = "*".join([b] * -int(den[0].exp))
                if text.endswith("/" + prod):
                    text = f"{text[:-len(prod)]}({prod})"
            return text

        def _print_Float(self, e):
            return repr(float(e))

    del sp
    return Printer({"standard": "python3"})


def _wrap(target: str, code: str, indent: str = "    ") -> list[str]:
    line = f"{indent}{target} = {code}"
    if len(line) <= _WIDTH:
        return [line]
    body = textwrap.wrap(code, width=_WIDTH - len(indent) - 4, break_long_words=False,
                         break_on_hyphens=False)
    return [f"{indent}{target} = ("] + [f"{indent}    {b}" for b in body] + [f"{indent})"]


def _ordered(defs, statements):
    """The common subexpressions and the statements, each after the symbols it reads.

    ``sympy.cse`` lists its definitions first; one that reads a statement's
    symbol (a solution of the substitution) must follow that statement.
    """
    pending = list(defs) + list(statements)
    defined_by = {s for s, _ in pending}
    done, out = set(), []
    while pending:
        for k, (s, e) in enumerate(pending):
            if not ((e.free_symbols & defined_by) - done):
                out.append((s, e))
                done.add(s)
                del pending[k]
                break
        else:
            raise RuntimeError("cyclic generated statements")
    return out


def _function(name, args, doc, unpack, statements, outputs, printer):
    """Source of one generated function.

    ``unpack``: ``[(local, source)]`` read at the top (only those used);
    ``statements``: ``[(symbol, expression)]`` in order; ``outputs``:
    ``[(target, expression)]`` (target "return" for a scalar function).
    """
    import sympy as sp

    exprs = [e for _, e in statements] + [e for _, e in outputs]
    reduced_defs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("w"), order="none")
    ns = len(statements)
    stmts = _ordered(reduced_defs, [(s, e) for (s, _), e in
                                    zip(statements, reduced[:ns], strict=True)])
    outs = [(t, sp.sympify(e)) for (t, _), e in zip(outputs, reduced[ns:], strict=True)]
    needed = set().union(*(e.free_symbols for _, e in outs))
    kept = []
    for s, e in reversed(stmts):          # drop what no output reads
        if s in needed:
            kept.append((s, e))
            needed |= e.free_symbols
    stmts = kept[::-1]
    used = {str(s) for s in needed}
    lines = [f"def {name}({', '.join(args)}):", f'    """{doc}"""']
    lines += [f"    {local} = {src}" for local, src in unpack if local in used]
    lines += [ln for s, e in stmts for ln in _wrap(str(s), printer.doprint(e))]
    for target, e in outs:
        code = printer.doprint(e)
        if target == "return":
            lines += _wrap("result", code) + ["    return result"]
        else:
            lines += _wrap(target, code)
    return "\n".join(lines) + "\n"


def generate(description: ArmDescription) -> str:
    """Source of ``armctl/_generated/<name>.py`` for ``description``."""
    import sympy as sp

    d = derive(description)
    n = len(d.q)
    a = d.actuated
    printer = _printer()
    unpack_x = [(str(s), f"x[{k}]") for k, s in enumerate(d.q + d.qd)]
    unpack_p = [(name, f"P[{k}]") for k, name in enumerate(d.p)]
    unpack_a = [(str(s), f"qdd[{k}]") for k, s in enumerate(d.qdd)]
    Qsym = [sp.Symbol(f"Q_{i}") for i in range(n)]
    forces = [(Qsym[i], d.Q[i]) for i in range(n)]
    order, A = _elimination(d.M, a)
    rhs = list(Qsym)
    rhs[a] = rhs[a] + d.T
    steps, acc, reduced, pivot = _solve(order, A, rhs)
    zero = {s: 0 for s in d.q + d.qd}
    zero.update({d.z0: 0, d.dz0: 0})
    qacc = [sp.Symbol(f"r_{i}") for i in range(n)]
    # Full expressions of q̈ (for the Jacobians): substitute the steps, then Q.
    qdd_full = []
    env = {}
    for s, e in steps:                    # in substitution order: each reads earlier ones
        env[s] = e.subs(env)
    subs_Q = dict(forces)
    for i in range(n):
        qdd_full.append(env[qacc[i]].subs(subs_Q))
    states = d.q + d.qd
    jac_x = [[sp.diff(qdd_full[i], s) for s in states] for i in range(n)]
    jac_u = [[sp.diff(qdd_full[i], u) for u in (d.T, d.z0, d.dz0)] for i in range(n)]
    jac_p = [[sp.diff(qdd_full[i], s) for s in d.p.values()] for i in range(n)]
    Mrow = sum((d.M[a, j] * d.qdd[j] for j in range(n)), sp.Integer(0))
    lin_F = [d.Q[i].subs(zero) for i in range(n)]
    lin_K = [[-sp.diff(d.Q[i], s).subs(zero) for s in d.q] for i in range(n)]
    lin_C = [[-sp.diff(d.Q[i], s).subs(zero) for s in d.qd] for i in range(n)]
    lin_M = [[d.M[i, j].subs(zero) for j in range(n)] for i in range(n)]
    lin_B = [[sp.Integer(1 if (i == a and k == 0) else 0) if k == 0 else
              sp.diff(d.Q[i], (d.z0, d.dz0)[k - 1]).subs(zero) for k in range(3)]
             for i in range(n)]
    phi = sp.expand(reduced[a] - d.T)

    def mat(name, rows):
        return [(f"{name}[{i}, {j}]", e) for i, r in enumerate(rows) for j, e in enumerate(r)]

    fx = unpack_x + unpack_p
    funcs = [
        _function("mass_matrix", ["x", "P", "out"],
                  f"Mass matrix M(q), out ({n}, {n}) [kg, kg·m, kg·m²].", fx, [],
                  mat("out", [[d.M[i, j] for j in range(n)] for i in range(n)]), printer),
        _function("forces", ["x", "z0", "dz0", "P", "out"],
                  f"Generalized forces Q(q, q̇, z0, ż0) without T, out ({n},) [N, N·m].",
                  fx, [], [(f"out[{i}]", d.Q[i]) for i in range(n)], printer),
        _function("accelerations", ["x", "T", "z0", "dz0", "P", "out"],
                  f"Accelerations q̈ = M⁻¹ (Q + T e_a), out ({n},) [m/s², rad/s²].",
                  fx, forces + steps, [(f"out[{i}]", qacc[i]) for i in range(n)], printer),
        _function("state_jacobian", ["x", "T", "z0", "dz0", "P", "out"],
                  f"∂q̈/∂x, out ({n}, {2 * n}) (x = [q, q̇]) [1/s², 1/s].",
                  fx, [], mat("out", jac_x), printer),
        _function("input_jacobian", ["x", "T", "z0", "dz0", "P", "out"],
                  f"∂q̈/∂[T, z0, ż0], out ({n}, 3).", fx, [], mat("out", jac_u), printer),
        _function("parameter_jacobian", ["x", "T", "z0", "dz0", "P", "out"],
                  f"∂q̈/∂P, out ({n}, {len(d.p)}), P in PARAMETERS order [q̈ per parameter "
                  "unit].", fx, [], mat("out", jac_p), printer),
        _function("actuated_torque", ["x", "qdd", "z0", "dz0", "P"],
                  "Inverse dynamics of the actuated row: T = (M q̈)_a − Q_a [N·m] "
                  "(eq. 4.19).", fx + unpack_a, [], [("return", Mrow - d.Q[a])], printer),
        _function("actuated_inertia", ["x", "P"],
                  "J_a with J_a q̈_a = Φ + T: the last pivot of M (1/(M⁻¹)_aa) [kg·m²].",
                  fx, [], [("return", pivot[a])], printer),
        _function("actuated_bias", ["x", "z0", "dz0", "P"],
                  "Φ with J_a q̈_a = Φ + T: the actuated row after eliminating the "
                  "others [N·m].", fx, forces, [("return", phi)], printer),
        _function("linear_model", ["P", "M", "C", "K", "F", "B"],
                  "Eq. (3.50) about q = 0, q̇ = 0: M0, C0, K0 (n, n), F0 (n,), "
                  "B (n, 3) for [T, z0, ż0].", unpack_p, [],
                  mat("M", lin_M) + mat("C", lin_C) + mat("K", lin_K)
                  + [(f"F[{i}]", lin_F[i]) for i in range(n)] + mat("B", lin_B), printer),
    ]
    header = _header(description, tuple(d.p))
    torque = (Mrow - d.Q[a]).free_symbols
    reads_x = tuple(k for k, v in enumerate(d.q + d.qd) if v in torque)
    reads_a = tuple(k for k, v in enumerate(d.qdd) if v in torque)
    names = ["mass_matrix", "forces", "accelerations", "state_jacobian", "input_jacobian",
             "parameter_jacobian", "actuated_torque", "actuated_inertia", "actuated_bias",
             "linear_model"]
    body = (header + "import numpy as np\n\n"
            + f"__all__ = {names!r}\n".replace("'", '"')
            + f"\nDOFS = {tuple(c.name for c in description.coordinates)!r}\n".replace("'", '"')
            + f"PARAMETERS = {tuple(d.p)!r}\n".replace("'", '"')
            + "#: Entries of x and of qdd that actuated_torque reads (the others may hold "
            "anything).\n"
            + f"ACTUATED_TORQUE_X = {reads_x!r}\nACTUATED_TORQUE_QDD = {reads_a!r}\n"
            + "".join("\n\n" + f for f in funcs))
    return _format_all(body)


def _header(desc, params) -> str:
    """The generated module's docstring: what it is, from which command."""
    return (f'"""Equations of the arm model {desc.name!r}: GENERATED by ``{_COMMAND}``, '
            "do not edit.\n\n"
            f"{desc.title[:1].upper()}{desc.title[1:]}.\n\n"
            + textwrap.fill(f"Coordinates q = {[c.name for c in desc.coordinates]}; "
                            f"x = [q, q̇]; actuated: {desc.actuated!r}; inputs "
                            f"{list(INPUTS)}. Parameter vector P: {list(params)}.",
                            width=_WIDTH - 4) + "\n\n"
            "Every function is written with numpy ufuncs: called with arrays (the rows of\n"
            "x and P arrays over patients) it is batched numpy; compiled by numba\n"
            "(armctl.description.ArmModel.compiled) it runs one patient.\n"
            '"""\n\n')


def _format_all(text: str) -> str:
    """Break the ``__all__`` line like a hand-written one if it is too long."""
    out = []
    for line in text.splitlines():
        if line.startswith("__all__ = [") and len(line) > _WIDTH:
            items = line[len("__all__ = ["):-1].split(", ")
            out.append("__all__ = [")
            out += [f"    {it}," for it in items]
            out.append("]")
        elif line.startswith("PARAMETERS = (") and len(line) > _WIDTH:
            out += _wrap("PARAMETERS", line[len("PARAMETERS = ("):-1], indent="")
        else:
            out.append(line)
    return "\n".join(out) + "\n"


def generated_path(name: str) -> Path:
    """``armctl/_generated/<name>.py``."""
    return GENERATED_DIR / f"{name}.py"


def main(argv=None) -> int:
    """``python -m armctl.derive [--check] [NAME ...]``: (re)generate or check the modules."""
    from .arms import ARM_MODELS, arm_model

    args = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in args
    names = [a for a in args if a != "--check"] or list(ARM_MODELS)
    stale = []
    for name in names:
        t0 = time.perf_counter()
        source = generate(arm_model(name).description)
        took = time.perf_counter() - t0
        path = generated_path(name)
        current = path.read_text(encoding="utf-8") if path.exists() else None
        if check:
            if current != source:
                stale.append(name)
            continue
        if current != source:
            path.write_text(source, encoding="utf-8")
        print(f"{path.name}: {source.count(chr(10))} lines, generated in {took:.1f} s")
    if stale:
        print(f"stale generated modules: {stale}; run {_COMMAND}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
