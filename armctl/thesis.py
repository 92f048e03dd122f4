"""The thesis's published data: the one home of every number armctl reproduces.

Everything here is copied from the thesis "Optimal Design and Control of an
Upper-Limb Exoskeleton" (chapters 3-5) as printed, with the section, table,
figure or equation it comes from. Code, the report, ``analyses/`` and the
tests read these values; nothing else in armctl keeps a copy.

Contents
--------
- :data:`TABLE_5_2`: the fifteen optimal design parameters (Table 5.2).
- :data:`SYMBOL_CONSTANTS`: L, L_g, J, θ̃ and g (list of symbols).
- :data:`TABLE_5_3`: settling times and overshoots (Table 5.3) and
  :data:`TABLE_5_3_Z0` / :data:`NOMINAL_Z0`: its three scenarios.
- :data:`REQUIREMENTS`: the design requirements of Table 3.1 / Table 5-1
  (the constraints g_j of eq. 3.54).
- :data:`THESIS_KNOTS`, :data:`THESIS_RATES`, :data:`N_TERMS`: the
  exponential references of section 4.2 (eqs. 4.3-4.7).
- :data:`TORQUE_LIMIT`: the 60 N·m limit of section 5.5 (Fig. 5.30).
- :data:`MONTE_CARLO`: the Monte Carlo claims of sections 4.3, 5.5, the
  abstract and the conclusions.
- :data:`ERRATA`: the differences between the printed equations and the
  derivation, numbered once for the whole package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "TABLE_5_2",
    "SYMBOL_CONSTANTS",
    "TABLE_5_3",
    "TABLE_5_3_Z0",
    "NOMINAL_Z0",
    "TABLE_5_3_CONVENTION",
    "REQUIREMENTS",
    "THESIS_KNOTS",
    "THESIS_RATES",
    "N_TERMS",
    "TORQUE_LIMIT",
    "MonteCarloClaims",
    "MONTE_CARLO",
    "Erratum",
    "ERRATA",
    "erratum",
    "table_5_3",
]

#: Table 5.2, "Optimal value of parameter": the fifteen design parameters in
#: the table's order (k1..k5 [N/m], kt [N·m/rad], c1..c5 [N·s/m],
#: ct [N·m·s/rad], m1..m3 [kg]), digits as printed.
TABLE_5_2: dict[str, float] = {
    "k1": 27516.8906775296,
    "k2": 49795.0379601206,
    "k3": 266021.573689695,
    "k4": 7975.69428129992,
    "k5": 23469.7046188023,
    "kt": 5273.95576943902,
    "c1": 7.83758878839669,
    "c2": 117.817750777104,
    "c3": 775.950122973788,
    "c4": 418.050550772001,
    "c5": 663.039914042647,
    "ct": 80.4027185256979,
    "m1": 0.422425504229020,
    "m2": 1.19591727632143,
    "m3": 1.80742406776379,
}

#: Constants of the list of symbols: upper-arm length L = 0.29 m, elbow to
#: upper-arm centre of gravity L_g = 0.44 L [m] (the text near eq. 3.3 calls
#: it the half-length; the symbol list's 0.44 L is used), rotational inertia
#: J = 0.0149 kg·m², nominal upper-arm angle θ̃ = 10° [rad] and g = 9.81 m/s²
#: (the symbol list gives g without a value; 9.81 m/s² is the standard value).
SYMBOL_CONSTANTS: dict[str, float] = {
    "L": 0.29,
    "Lg": 0.44 * 0.29,
    "J": 0.0149,
    "theta_nom": math.radians(10.0),
    "g": 9.81,
}

#: The three base excitations of Table 5.3 [m] (z0 = 5, 15, 25 cm, ż0 = 0).
TABLE_5_3_Z0: tuple[float, ...] = (0.05, 0.15, 0.25)
#: The nominal excitation [m] the parameters were optimised at (section 5.3:
#: "nominal conditions (ż0 = 0, z0 = 15 cm)").
NOMINAL_Z0: float = 0.15

#: Table 5.3, "System response characteristics":
#: ``{z0 [m]: {dof: (settling time [s], overshoot [%])}}`` as printed.
TABLE_5_3: dict[float, dict[str, tuple[float, float]]] = {
    0.05: {"z1": (0.0335, 0.6721), "z2": (0.0373, 0.6224), "z3": (0.0382, 0.5885),
           "y1": (0.0563, 3.4939), "theta": (0.0904, 1.0778)},
    0.15: {"z1": (0.0342, 2.0143), "z2": (0.0372, 1.8666), "z3": (0.0383, 1.7713),
           "y1": (0.0581, 9.4824), "theta": (0.0899, 3.2331)},
    0.25: {"z1": (0.0352, 3.3450), "z2": (0.0375, 3.1428), "z3": (0.0385, 2.9628),
           "y1": (0.0563, 14.4696), "theta": (0.0897, 5.3905)},
}

#: The step-metric convention Table 5.3 follows: MATLAB ``stepinfo(y, t)``
#: on the absolute displacements with the definitions documented up to
#: R2021a (the name of that definition in :mod:`armctl.metrics`).
TABLE_5_3_CONVENTION: str = "matlab-r2021a"

#: Design requirements of Table 3.1 (repeated as Table 5-1), the constraints
#: of the Lagrangian of eq. (3.54) on the objective of eq. (3.53):
#: settling time < 0.1 s and overshoot < 15 % for every DOF.
REQUIREMENTS: dict[str, float] = {"settling_time": 0.1, "overshoot": 15.0}

#: Knot times of the references [s] (section 4.2, eqs. 4.3-4.7: conditions
#: at t = 0, 0.35, 0.65 and 1 s).
THESIS_KNOTS: tuple[float, ...] = (0.0, 0.35, 0.65, 1.0)
#: Decay rates r [1/s] of the references of z1, z2, z3, y1 (eqs. 4.3-4.6,
#: exp(−1.5 n t)) and θ (eq. 4.7, exp(−0.5 n t)).
THESIS_RATES: tuple[float, ...] = (1.5, 1.5, 1.5, 1.5, 0.5)
#: Number of exponential terms of every reference (eqs. 4.3-4.7, n = 1..8).
N_TERMS: int = 8

#: The maximum permissible elbow torque [N·m] (section 5.5, Fig. 5.30:
#: "remain below the maximum permissible value (< 60 N.m)").
TORQUE_LIMIT: float = 60.0


@dataclass(frozen=True)
class MonteCarloClaims:
    """What the thesis states about its Monte Carlo study (sections 4.3, 5.5).

    Attributes
    ----------
    n_patients : int
        Number of simulated patients (section 4.3; Figs. 5.25-5.30).
    dispersion : float
        Relative variation of every parameter, ±6 % [-] (section 4.3,
        abstract): masses, segment lengths, stiffnesses and dampers.
    settling_time : float
        "all the simulated displacement errors exhibit a fast decay during the
        first 0.25 sec" [s] (section 5.5, conclusion 5).
    overshoot : float
        "zero overshoot in both system displacements and elbow torque" [%]
        (abstract, conclusion 5).
    max_theta_error_deg : float
        Largest steady-state elbow-angle error, 4×10⁻³ [deg] (abstract,
        conclusion 6).
    min_y1_error : float
        Smallest (most negative) vertical elbow error, −1×10⁻⁵ [m]
        (abstract, conclusion 6).
    min_torque_error : float
        Smallest elbow-torque error, −0.4 [N·m] (abstract, conclusion 6).
    peak_torque : float
        Every torque profile stays below this [N·m] (section 5.5, Fig. 5.30).
    """

    n_patients: int = 1000
    dispersion: float = 0.06
    settling_time: float = 0.25
    overshoot: float = 0.0
    max_theta_error_deg: float = 4e-3
    min_y1_error: float = -1e-5
    min_torque_error: float = -0.4
    peak_torque: float = TORQUE_LIMIT


#: The Monte Carlo claims of the thesis.
MONTE_CARLO = MonteCarloClaims()


@dataclass(frozen=True)
class Erratum:
    """One difference between a printed equation and the derivation.

    Attributes
    ----------
    number : int
        The erratum's number, used everywhere in armctl ("erratum 2").
    where : str
        The equations or figures concerned.
    printed : str
        What the thesis prints.
    correct : str
        What the derivation gives, and what armctl implements.
    """

    number: int
    where: str
    printed: str
    correct: str


#: The errata, numbered once for the code, the docs and the tests.
ERRATA: tuple[Erratum, ...] = (
    Erratum(1, "eqs. (3.51), (3.52), (4.2)",
            "third load entry −k4·L·sin θ̃",
            "−k4·L·cos θ̃, as in eq. (3.50): the constant term of the expansion of "
            "eq. (3.43)(3)"),
    Erratum(2, "eqs. (4.16), (4.17)",
            "θ_ref's derivatives with exp(−1.5 n t)",
            "exp(−0.5 n t), θ's own rate of eq. (4.7): θ̇_ref = −0.5 Σ n E_n e^(−0.5nt), "
            "θ̈_ref = 0.25 Σ n² E_n e^(−0.5nt)"),
    Erratum(3, "eqs. (3.49)(5), (4.1)(5), (4.2), (4.18)",
            "ż3 and ẏ1 multiply the mass-matrix row (and (4.2) lists ẏ1 among the "
            "accelerations, y1 among the velocities)",
            "z̈3 and ÿ1, as in eqs. (3.43), (3.50) and (4.19)"),
    Erratum(4, "eqs. (3.41), (4.1)(3)",
            "(3.41) ends in \"= θ\"; (4.1)(3) carries a stray \"0\"",
            "\"= 0\" (\"= T_ref\" once the torque is applied, eq. 4.1)"),
    Erratum(5, "eqs. (3.4), (3.40), (3.42)",
            "dots dropped by the text extraction, e.g. damper terms on y1, z3",
            "the rates: the upper-arm centre moves with [ż3 − L_g θ̇ sin(θ+θ̃)] i + "
            "[ẏ1 + L_g θ̇ cos(θ+θ̃)] k; dampers act on ż3, ẏ1"),
    Erratum(6, "Figs. 5.6, 5.7 captions",
            "k6 and c6",
            "the six springs are k1..k5 and k_t, the six dampers c1..c5 and c_t"),
    Erratum(7, "eq. (3.50)",
            "the linearization about q = 0 freezes M at θ = 0",
            "q = 0 is not an equilibrium (q̈(0) = M⁻¹F ≠ 0), so the Jacobian of "
            "q̈ = M(q)⁻¹Q has the extra θ-column term −M⁻¹(∂M/∂θ)M⁻¹F; armctl implements "
            "eq. (3.50) as printed and compares it with the Jacobian model"),
)


def erratum(number: int) -> Erratum:
    """The erratum with this number.

    >>> erratum(1).where
    'eqs. (3.51), (3.52), (4.2)'
    """
    for e in ERRATA:
        if e.number == number:
            return e
    raise ValueError(f"no erratum number {number!r}; errata are numbered 1..{len(ERRATA)}")


def table_5_3(z0: float, dof: str) -> tuple[float, float]:
    """Table 5.3's (settling time [s], overshoot [%]) of ``dof`` at ``z0`` [m].

    >>> table_5_3(0.15, "z1")
    (0.0342, 2.0143)
    """
    for key, row in TABLE_5_3.items():
        if math.isclose(float(z0), key, rel_tol=0.0, abs_tol=1e-12):
            if dof not in row:
                raise ValueError(f"dof must be one of {tuple(row)}, got {dof!r}")
            return row[dof]
    raise ValueError(f"z0 must be one of Table 5.3's {TABLE_5_3_Z0} [m], got {z0!r}")
