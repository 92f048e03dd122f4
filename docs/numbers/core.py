"""Generated numbers of docs/model.md, docs/frequency.md and docs/linear-vs-nonlinear.md.

Each function recomputes one block from today's armctl at Table 5.2's parameters.
The three comparison runs (z0 = 5, 15, 25 cm; about 1.6 s each) are cached.
"""

from __future__ import annotations

import functools
import math

import numpy as np

import armctl
from armctl import thesis
from armctl.model import DOF_UNITS, DOFS

P = armctl.ArmParameters.thesis()
_NAMES = {"z1": "z1", "z2": "z2", "z3": "z3", "y1": "y1", "theta": "θ"}


def _g(x, digits=4):
    """``x`` to ``digits`` significant digits, with a proper minus sign."""
    return f"{x:.{digits}g}".replace("-", "−")


def _e(x, digits=3):
    return f"{x:.{digits - 1}e}".replace("-", "−")


@functools.cache
def _cmp(z0):
    return armctl.compare_models(P, z0=z0, t_final=1.0, dt=1e-4)


@functools.cache
def _modes(which="linear"):
    if which == "linear":
        return armctl.modal_table(P)
    raise ValueError(which)


def _jacobian_model_frequencies():
    """Natural frequencies [Hz] of the Jacobian linearization at the true equilibrium."""
    import control

    x_e = np.concatenate([armctl.nonlinear_equilibrium(P), np.zeros(5)])
    jac = control.linearize(armctl.nonlinear_system(P), x_e, np.zeros(3))
    wn, _, poles = control.damp(jac, doprint=False)
    keep = np.asarray(poles).imag >= 0
    return np.sort(np.asarray(wn)[keep] / (2 * math.pi))


# -- docs/model.md ------------------------------------------------------------------------

def model_constants():
    c = thesis.SYMBOL_CONSTANTS
    return (f"`L` = {_g(c['L'])} m, `Lg` = {_g(c['Lg'] / c['L'])} L = {_g(c['Lg'])} m (the "
            "symbol list's value; the text near eq. 3.3 calls Lg the half-length), "
            f"`J` = {_g(c['J'])} kg·m², `theta_nom` = θ̃ = {_g(math.degrees(c['theta_nom']))}°, "
            f"`g` = {_g(c['g'])} m/s².")


def model_equilibria():
    lines = ["| z0 [m] | θ linear [°] | θ nonlinear [°] | y1 linear [mm] | y1 nonlinear [mm] |",
             "|---|---|---|---|---|"]
    for z0 in (0.0, thesis.NOMINAL_Z0):
        a = armctl.equilibrium(P, z0=z0)
        b = armctl.nonlinear_equilibrium(P, z0=z0)
        lines.append(f"| {_g(z0)} | {math.degrees(a[4]):+.3f} | {math.degrees(b[4]):+.3f} | "
                     f"{1e3 * a[3]:+.3f} | {1e3 * b[3]:+.3f} |".replace("-", "−"))
    return "\n".join(lines)


def model_errata():
    lines = []
    for e in thesis.ERRATA:
        lines.append(f"{e.number}. **{e.where}** — printed: {e.printed}; derivation (implemented):"
                     f" {e.correct}.")
    return "\n".join(lines)


def model_linearization_term():
    from armctl.nonlinear import accelerations, numerical_jacobian

    M = armctl.mass_matrix(P)
    K = armctl.stiffness_matrix(P)
    A_thesis = -np.linalg.solve(M, K)
    x0 = np.zeros(10)
    J = numerical_jacobian(lambda x: accelerations(x[:5], x[5:], P), x0)[:, :5]
    z3_thesis, z3_true = A_thesis[2, 4], J[2, 4]
    th_change = abs(J[4, 4] / A_thesis[4, 4] - 1.0)
    return (f"At Table 5.2's parameters it changes the z3 entry of the θ column from "
            f"{_g(z3_thesis, 5)} to {_g(z3_true, 5)} s⁻² and the θ entry by "
            f"{100 * th_change:.0f} %.")


def model_modes():
    lines = ["| eigenvalue [1/s] | natural frequency [Hz] | damping ratio | "
             "dominant DOF (energy share) |", "|---|---|---|---|"]
    for m in _modes():
        ev = (f"{m.pole.real:.2f} ± {m.pole.imag:.2f}j" if m.oscillatory
              else f"{m.pole.real:.2f}").replace("-", "−")
        zeta = f"{m.damping_ratio:.4f}" if m.oscillatory else "1 (real)"
        dom = _NAMES[m.dominant_dof]
        lines.append(f"| {ev} | {m.natural_frequency:.3f} | {zeta} | "
                     f"{dom} ({m.participation[m.dominant_dof]:.3f}) |")
    fast = max(_modes(), key=lambda m: m.natural_frequency)
    # RK4-type explicit steppers are stable for |λ| h below about 2.8.
    lines += ["", f"The fast real pole at {_g(fast.pole.real, 4)} s⁻¹ (J is small next to "
              "m3·Lg², and the elbow is stiffly damped) makes the model stiff for explicit "
              f"integrators: a step below about {1e3 * 2.8 / abs(fast.pole.real):.1f} ms is "
              "needed for stability, which the Monte Carlo's integrator has to respect."]
    return "\n".join(lines)


# -- docs/frequency.md --------------------------------------------------------------------

def frequency_folding():
    tr = armctl.transmissibility(P)
    hand = max(_modes(), key=lambda m: m.participation["z1"] if m.oscillatory else 0.0)
    f = hand.natural_frequency
    s = 2j * math.pi * f
    share = abs(P.c1 * s) / abs(P.k1 + P.c1 * s)
    del tr
    return (f"Treating z0 and dz0 as independent inputs instead would drop the damper path "
            f"c1·s: {100 * share:.0f} % of the hand's excitation at the {f:.0f} Hz hand mode, "
            f"all of it above k1/(2π c1) ≈ {P.k1 / (2 * math.pi * P.c1):.0f} Hz; it also "
            "lowers every relative degree by one.")


def frequency_results():
    tr = armctl.transmissibility(P)
    d = tr.to_dict()["from_z0"]
    asym = {"z1": "c1 / (m1 s)", "z2": "c1 c2 / (m1 m2 s²)",
            "z3": "c1 c2 c3 (M⁻¹)₃₃ / (m1 m2 s³)", "y1": "c1 c2 c3 (M⁻¹)₄₃ / (m1 m2 s³)",
            "theta": "c1 c2 c3 (M⁻¹)₅₃ / (m1 m2 s³)"}
    lines = ["| z0 → | DC gain | peak gain | peak at | relative degree | "
             "high-frequency asymptote |", "|---|---|---|---|---|---|"]
    for dof in DOFS:
        r = d[dof]
        peak = (f"{_g(r['peak_gain'])} | {r['peak_frequency_hz']:.1f} Hz" if r["resonant"]
                else "= DC | —")
        lines.append(f"| {_NAMES[dof]} [{tr.units(dof, 'z0')}] | {_g(r['dc_gain'])} | {peak} | "
                     f"{r['relative_degree']} | {asym[dof]} |")
    res = [dof for dof in DOFS if d[dof]["resonant"]]
    f_res = np.mean([d[dof]["peak_frequency_hz"] for dof in res])
    ratio = np.mean([d[dof]["peak_gain"] / abs(d[dof]["dc_gain"]) for dof in res])
    t = d_T = tr.to_dict()["from_T"]["theta"]
    del t
    lines += ["", f"The resonant DOFs ({', '.join(_NAMES[r] for r in res)}) peak near "
              f"{f_res:.0f} Hz at {ratio:.1f} times their static response. T → θ has DC gain "
              f"{_g(d_T['dc_gain'])} rad/(N·m) ({math.degrees(d_T['dc_gain']):.4f}° per N·m), "
              f"relative degree {d_T['relative_degree']} and asymptote 1/(J s²) "
              f"(coefficient {_g(d_T['high_frequency_coefficient'])} = 1/J)."]
    return "\n".join(lines)


def frequency_modes():
    lines = ["| mode | f_n [Hz] | ζ | f_d [Hz] | dominant DOF (kinetic-energy share) |",
             "|---|---|---|---|---|"]
    modes = _modes()
    for i, m in enumerate(modes, 1):
        zeta = f"{m.damping_ratio:.3f}" if m.oscillatory else "1 (real pole)"
        fd = f"{m.damped_frequency:.2f}" if m.oscillatory else "—"
        lines.append(f"| {i} | {m.natural_frequency:.2f} | {zeta} | {fd} | "
                     f"{_NAMES[m.dominant_dof]} ({m.participation[m.dominant_dof]:.3f}) |")
    n_pairs = sum(m.oscillatory for m in modes)
    ringing = [m for m in modes if m.oscillatory and m.damping_ratio < 0.5]
    ring = ", ".join(f"{_NAMES[m.dominant_dof]}-dominated mode (ζ = {m.damping_ratio:.2f})"
                     for m in ringing)
    lines += ["", f"Ten states give {n_pairs} complex pairs and {10 - 2 * n_pairs} real poles: "
              f"the optimal design of Table 5.2 is heavily damped; only the {ring} rings."]
    return "\n".join(lines)


def frequency_jacobian_modes():
    lin = np.array([m.natural_frequency for m in _modes()])
    jac = _jacobian_model_frequencies()
    rel = np.abs(jac / lin - 1.0)
    k = int(np.argmax(rel))
    others = np.delete(rel, k)
    return (f"the Jacobian linearization at the true equilibrium moves mode {k + 1} from "
            f"{lin[k]:.2f} to {jac[k]:.2f} Hz and the others by less than "
            f"{math.ceil(100 * others.max())} %.")


# -- docs/linear-vs-nonlinear.md ----------------------------------------------------------

def lvn_deviations():
    c = _cmp(thesis.NOMINAL_Z0)
    lines = [f"Deviation from the nonlinear model at z0 = {100 * c.z0:g} cm (`print(cmp)`):", "",
             "| DOF | amplitude of (c) | (a) max | (a) RMS | (a) max / amplitude | (b) max | "
             "(b) RMS | (b) max / amplitude |", "|---|---|---|---|---|---|---|---|"]
    for d in DOFS:
        a, b = c.deviations["linear"][d], c.deviations["jacobian"][d]
        lines.append(f"| {_NAMES[d]} [{DOF_UNITS[d]}] | {_e(a['amplitude'], 4)} | "
                     f"{_e(a['max_abs'])} | {_e(a['rms'])} | {_g(a['max_rel'], 3)} | "
                     f"{_e(b['max_abs'], 2)} | {_e(b['rms'], 2)} | {_g(b['max_rel'], 2)} |")
    return "\n".join(lines)


def lvn_scaling():
    th = {z0: _cmp(z0).deviations for z0 in thesis.TABLE_5_3_Z0}
    a5, a25 = th[0.05]["linear"]["theta"]["max_abs"], th[0.25]["linear"]["theta"]["max_abs"]
    b = [th[z0]["jacobian"]["theta"]["max_abs"] for z0 in thesis.TABLE_5_3_Z0]
    return (f"At z0 = 5 cm and 25 cm the (a) columns hardly change (θ: max {_e(a5)} and "
            f"{_e(a25)} rad), while the (b) deviations of y1 and θ scale with z0²: "
            f"{_e(b[0])} → {_e(b[1])} → {_e(b[2])} rad (the test "
            "`test_jacobian_error_is_second_order_in_the_excitation` checks the factor 4 "
            "between 1 and 2 cm).")


def lvn_equilibria():
    rows = [("linear, unforced (eq. 3.52)", armctl.equilibrium(P)),
            ("nonlinear, unforced", armctl.nonlinear_equilibrium(P)),
            (f"linear, z0 = {100 * thesis.NOMINAL_Z0:g} cm (eq. 3.51)",
             armctl.equilibrium(P, z0=thesis.NOMINAL_Z0)),
            (f"nonlinear, z0 = {100 * thesis.NOMINAL_Z0:g} cm",
             armctl.nonlinear_equilibrium(P, z0=thesis.NOMINAL_Z0))]
    th_nom = math.degrees(P.theta_nom)
    lines = ["| | θ [deg] (from θ̃) | upper-arm angle θ + θ̃ [deg] | z1 [mm] | y1 [mm] |",
             "|---|---|---|---|---|"]
    for name, q in rows:
        th = math.degrees(q[4])
        lines.append(f"| {name} | {th:+.3f} | {th + th_nom:+.3f} | {1e3 * q[0]:+.2f} | "
                     f"{1e3 * q[3]:+.3f} |".replace("-", "−"))
    lin_f, nl_f, lin_i, nl_i = (q for _, q in rows)
    lines += ["", f"The nonlinear hand starts {1e3 * (nl_i[0] - lin_i[0]):.2f} mm further out "
              "than the linear one — the thesis's \"slightly larger initial amplitude\" of Figs. "
              f"5.1–5.3 — and the linear model settles {1e3 * abs(nl_f[0] - lin_f[0]):.2f} mm "
              f"(z1), {1e3 * abs(nl_f[3] - lin_f[3]):.1f} mm (y1) and "
              f"{math.degrees(abs(nl_f[4] - lin_f[4])):.2f}° (θ) away from where the nonlinear "
              "arm comes to rest."]
    return "\n".join(lines)


def lvn_which():
    rel = [_cmp(z0).deviations["jacobian"]["theta"]["max_rel"] for z0 in thesis.TABLE_5_3_Z0]
    horiz = max(_cmp(z0).deviations["jacobian"][d]["max_rel"] for z0 in thesis.TABLE_5_3_Z0
                for d in ("z1", "z2", "z3"))
    a_rel = [_cmp(z0).deviations["linear"][d]["max_rel"] for z0 in thesis.TABLE_5_3_Z0
             for d in ("y1", "theta")]
    rest = math.degrees(armctl.nonlinear_equilibrium(P)[4] + P.theta_nom)
    return (f"The Jacobian linearization about the true equilibrium, (b), tracks the nonlinear "
            f"arm to within {100 * rel[0]:.1f} %, {100 * rel[1]:.1f} % and {100 * rel[2]:.1f} % "
            f"of the elbow angle's motion at z0 = 5, 15 and 25 cm (and to {horiz:.0e} of the "
            f"horizontal DOFs' motion); the thesis's model, (a), misses the elbow's vertical "
            f"displacement and angle by {10 * math.floor(min(a_rel) / 10):.0f}–"
            f"{10 * math.ceil(max(a_rel) / 10):.0f} times their actual motion. The reason is "
            "where (a) is linearized. The torsional spring k_t(θ + θ̃) pulls the upper arm back "
            "to θ + θ̃ ≈ 0, so the arm rests near θ = −θ̃ and the upper arm lies almost along "
            f"the horizontal z axis ({rest:+.3f}° at rest). The thesis expands eq. (3.43) about "
            f"θ = 0, i.e. an upper arm tilted by θ̃ = {math.degrees(P.theta_nom):g}°, which is "
            f"{math.degrees(P.theta_nom):g}° away from any state the arm visits.")


def _stiffness_at(q):
    """Tangent stiffness −∂Q/∂q of the static forces of eq. (3.43) at positions q."""
    from armctl.nonlinear import generalized_forces, numerical_jacobian

    return -numerical_jacobian(lambda x: generalized_forces(x, np.zeros_like(x), P), q)


def lvn_couplings():
    q_rest = armctl.nonlinear_equilibrium(P)
    K0, Kr = _stiffness_at(np.zeros(5)), _stiffness_at(q_rest)
    k35_nom, k35_rest = K0[4, 2], Kr[4, 2]
    shift_lin = armctl.equilibrium(P, z0=thesis.NOMINAL_Z0)[4] - armctl.equilibrium(P)[4]
    shift_nl = (armctl.nonlinear_equilibrium(P, z0=thesis.NOMINAL_Z0)[4] - q_rest[4])
    err_ratio = _cmp(thesis.NOMINAL_Z0).deviations["linear"]["theta"]["max_rel"]
    lin = np.array([m.natural_frequency for m in _modes()])
    jac = _jacobian_model_frequencies()
    k = int(np.argmax(np.abs(jac / lin - 1.0)))
    amp = _cmp(thesis.NOMINAL_Z0).deviations["linear"]["theta"]["amplitude"]
    return "\n".join([
        f"* The coupling of the horizontal elbow motion z3 into the elbow torque is "
        f"k4 L sin(θ + θ̃). At {math.degrees(P.theta_nom):g}° it is {_g(k35_nom)} N (the K₃₅ "
        f"entry of eq. 3.50); at the true rest it is {_g(k35_rest, 3)} N, "
        f"{k35_nom / k35_rest:.0f} times smaller.",
        "  A horizontal push along an almost horizontal upper arm barely rotates it. The "
        f"thesis's model therefore turns the {100 * thesis.NOMINAL_Z0:g} cm hand excitation "
        f"into a spurious {math.degrees(abs(shift_lin)):.2f}° elbow rotation (its eq. 3.51 "
        f"shift), where the nonlinear arm rotates by {math.degrees(abs(shift_nl)):.3f}°. The "
        f"ratio of the couplings, {k35_nom / k35_rest:.0f}, is close to the ratio of the "
        f"elbow-angle error to the elbow's motion ({err_ratio:.0f} in the table).",
        "* The elbow stiffness K₅₅ (k_t plus the shoulder-spring and gravity terms in cos²−sin² "
        f"and sin) is {K0[4, 4]:.0f} N·m/rad at {math.degrees(P.theta_nom):g}° and "
        f"{Kr[4, 4]:.0f} N·m/rad at the rest, and K₄₅ (k5 L cos(θ + θ̃)) is "
        f"{K0[4, 3]:.0f} N against {Kr[4, 3]:.0f} N (tangent stiffnesses −∂Q/∂q of eq. 3.43); "
        f"these shift the slow modes by a few per cent ({lin[k]:.2f} → {jac[k]:.2f} Hz for the "
        "real pole dominated by y1; the other modes move less).",
        "* Being expanded about a non-equilibrium point, (a) is affine (M q̈ + C q̇ + K q = F); "
        "its equilibrium K⁻¹F is not the nonlinear one, which leaves the constant offsets above.",
        "",
        f"The motion itself is small: at the true equilibrium the elbow angle swings by "
        f"{_e(amp, 2)} rad for z0 = {100 * thesis.NOMINAL_Z0:g} cm, so the nonlinear terms (sin, "
        "cos of θ + θ̃, the centripetal θ̇² terms and the configuration-dependent mass matrix) "
        "contribute only at second order — exactly what (b) neglects."])


BLOCKS = {
    "model.constants": model_constants,
    "model.equilibria": model_equilibria,
    "model.errata": model_errata,
    "model.linearization_term": model_linearization_term,
    "model.modes": model_modes,
    "frequency.folding": frequency_folding,
    "frequency.results": frequency_results,
    "frequency.modes": frequency_modes,
    "frequency.jacobian_modes": frequency_jacobian_modes,
    "linear-vs-nonlinear.deviations": lvn_deviations,
    "linear-vs-nonlinear.scaling": lvn_scaling,
    "linear-vs-nonlinear.equilibria": lvn_equilibria,
    "linear-vs-nonlinear.which": lvn_which,
    "linear-vs-nonlinear.couplings": lvn_couplings,
}
