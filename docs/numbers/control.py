"""Generated blocks of docs/control.md: the designs, the comparison and the discussion.

The comparison runs :func:`armctl.compare_controllers` on ``N_DOC`` patients (not
1000, to keep the generator cheap: a few seconds); ``armctl controllers`` runs the
thesis's 1000. The thesis's claims come from ``armctl.thesis``.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

import armctl
from armctl._display import format_cell
from armctl.comparison import OPEN_LOOP, compare_controllers
from armctl.controllers import CONTROLLERS, DEFAULT_ALLOWED_DEVIATIONS, make_controller
from armctl.thesis import MONTE_CARLO, TORQUE_LIMIT

#: Patients of the documented comparison.
N_DOC = 1000


@cache
def _p():
    return armctl.ArmParameters.thesis()


@cache
def _cmp():
    return compare_controllers(_p(), n=N_DOC, seed=0, sample_time=None)   # sampled: sampled.py


def _md(header, rows, digits=4):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        out.append("| " + " | ".join(format_cell(c, digits) for c in r) + " |")
    return "\n".join(out)


def designs() -> str:
    p = _p()
    rows = []
    for name in CONTROLLERS:
        c = make_controller(p, name)
        ev = np.linalg.eigvals(c.closed_loop_matrix())
        d = c.design
        if c.kind in ("lqr", "lqi", "lqg"):
            k = c.gain[0]
            tuning = f"K_θ = {k[4]:.4g} N·m/rad, K_θ̇ = {k[9]:.4g} N·m·s/rad"
            if c.kind != "lqr":
                tuning += f", k_i = {k[10]:.4g} N·m/(rad·s)"
        elif c.kind == "pid":
            tuning = (f"kp = {d['kp']:.4g} N·m/rad, ki = {d['ki']:.4g} N·m/(rad·s), "
                      f"kd = {d['kd']:.4g} N·m·s/rad, τ = {1e3 * d['filter_tau_s']:.3g} ms, "
                      f"Tt = {1e3 * d['tracking_time_s']:.3g} ms")
        else:
            tuning = (f"λ = {d['lambda_1_s']:g} 1/s, η = {d['eta_rad_s2']:g} rad/s², "
                      f"φ = {d['boundary_layer_rad_s']:g} rad/s")
        m = c.margins()
        rows.append([c.name, ", ".join(c.measured) if len(c.measured) < 10 else "full state",
                     c.nstates, tuning, float(ev.real.max()), float(ev.real.min()),
                     m["gain_margin"], m["phase_margin_deg"]])
    header = ["controller", "measures", "states", "gains", "slowest pole [1/s]",
              "fastest pole [1/s]", "GM [-]", "PM [deg]"]
    allowed = ", ".join(f"{k} {v:.3g}" for k, v in DEFAULT_ALLOWED_DEVIATIONS.items())
    return (_md(header, rows) + "\n\nBryson's allowed deviations [m, rad, m/s, rad/s, rad·s, "
            f"N·m]: {allowed}.")


def comparison() -> str:
    cmp = _cmp()
    out = [f"{N_DOC} patients, seed 0 (those of `armctl montecarlo` and of the sampled-data "
           "table above); nominal response from z0 = 0.15 m; torque limit "
           f"±{TORQUE_LIMIT:g} N·m.", ""]
    for caption, header, rows in cmp.tables():
        out += [f"*{caption}*", "", _md(header, rows), ""]
    return "\n".join(out).rstrip()


def discussion() -> str:
    cmp = _cmp()
    ol, lqi, lqr = cmp[OPEN_LOOP], cmp["LQI"], cmp["LQR"]
    deg = 180.0 / math.pi
    th_ol, th_lqi = ol.final_errors["theta"]["p99"], lqi.final_errors["theta"]["p99"]
    z3_ol, z3_lqi = ol.final_errors["z3"]["p99"], lqi.final_errors["z3"]["p99"]
    y1_ol, y1_lqi = ol.final_errors["y1"]["p99"], lqi.final_errors["y1"]["p99"]
    ts_ol = ol.settling_time["theta"]
    thesis_peak = armctl.transmissibility(_p()).peaks("z0")["theta"]["gain"]
    return "\n".join([
        f"- **θ, the actuated DOF, is corrected.** The p99 of |final θ error| drops from "
        f"{th_ol * deg:.3g}° (open loop) to {th_lqi * deg:.3g}° with the LQI "
        f"({th_ol / th_lqi:.0f}× smaller; LQR without the integrator: "
        f"{lqr.final_errors['theta']['p99'] * deg:.3g}°, a "
        f"{th_ol / lqr.final_errors['theta']['p99']:.0f}× reduction set by its finite "
        "stiffness). The thesis claims a worst θ error of "
        f"{MONTE_CARLO.max_theta_error_deg:g}°; the open loop's worst here is "
        f"{ol.final_errors['theta']['max'] * deg:.3g}°.",
        f"- **z1, z2, z3 are not.** Their p99 final errors are {1e3 * z3_ol:.3g} mm (z3, open "
        f"loop) and {1e3 * z3_lqi:.3g} mm (LQI): unchanged to the digits shown. At rest, "
        "once θ is held, the hand, forearm and horizontal elbow positions are fixed by the "
        "patient's own springs k1…k4 (one torque, five DOFs): the references end at the "
        "*nominal* arm's equilibrium, which a ±6 % patient does not share. No controller "
        "acting through the elbow torque alone can remove that; it is the patient's "
        "equilibrium, not a tracking error.",
        f"- **y1 moves a little** (p99 {1e3 * y1_ol:.3g} mm → {1e3 * y1_lqi:.3g} mm): "
        "it is coupled to θ through the shoulder spring k5·L·cos(θ+θ̃).",
        f"- **Settling and overshoot.** The nominal θ (absolute signal, MATLAB R2021a "
        f"definition) settles in {ts_ol:.3g} s open loop and {lqi.settling_time['theta']:.3g} s "
        f"with LQI, overshoot {ol.overshoot['theta']:.2g} % and "
        f"{lqi.overshoot['theta']:.2g} %: the references set the motion (θ's rate is "
        "0.5 1/s, erratum 2) and feedback follows them rather than shortening it. The "
        f"thesis's settling within {MONTE_CARLO.settling_time:g} s with zero overshoot "
        "describes those references; feedback neither makes nor breaks it.",
        f"- **Cost.** The feedback torque stays small (peak |T| {lqi.peak_torque:.3g} N·m "
        f"with LQI against {ol.peak_torque:.3g} N·m open loop; no patient reaches "
        f"{TORQUE_LIMIT:g} N·m), but the sensors now drive the actuator: "
        f"{lqi.noise_rms_torque:.3g} N·m RMS from the stated sensor noise alone (LQG "
        f"{cmp['LQG'].noise_rms_torque:.3g} N·m, PID {cmp['PID'].noise_rms_torque:.3g} N·m).",
        "- **The hand excitation.** Linearized at the true (nonlinear) equilibrium, where "
        "θ + θ̃ ≈ 0, z0 barely reaches θ (peak "
        f"{ol.transmissibility_peak:.3g} rad/m at {ol.transmissibility_peak_hz:.3g} Hz); "
        f"the LQI lowers it to {lqi.transmissibility_peak:.3g} rad/m. The thesis's "
        "eq. (3.50), expanded about θ = 0 (`armctl.transmissibility`), gives "
        f"{thesis_peak:.3g} rad/m, {thesis_peak / ol.transmissibility_peak:.0f}× more: "
        "there the k4·L·sin(θ+θ̃) coupling of z3 into θ is evaluated at θ̃ = 10°.",
    ])


BLOCKS = {"control.designs": designs, "control.comparison": comparison,
          "control.discussion": discussion}
