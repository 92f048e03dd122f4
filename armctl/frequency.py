"""Frequency response of the linear arm: transmissibility and modes.

The base excitation enters eq. (3.50) as ``k1 z0 + c1 ż0`` in the hand row.
For a frequency response ż0 is not a second, independent input: it is
``s·z0``. :func:`transmissibility` folds the two columns of
:func:`armctl.linear.linear_system` into one proper SISO system per degree of
freedom, ``G(s) = G_z0(s) + s·G_dz0(s)``; the elbow torque T enters the
actuated coordinate's row (θ's, row 5 of eq. 4.2). :func:`modal_table` lists
the natural frequencies, damping ratios and the degree of freedom that
dominates each mode.

Computing code never plots; :meth:`Transmissibility.plot` and
:meth:`ModalTable.plot` draw with python-control's ``bode_plot`` and
matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from ._display import html_table, text_repr
from ._io import jsonable
from ._validate import check_choice, check_params
from .arms import coordinate
from .linear import linear_system
from .model import mass_matrix
from .params import ArmParameters

__all__ = [
    "DEFAULT_BAND_HZ",
    "Transmissibility",
    "Mode",
    "ModalTable",
    "transmissibility",
    "modal_table",
    "fold_rate_input",
]

#: Default frequency band of the Bode plots and of the peak search [Hz]:
#: 0.1 Hz, well below the slowest mode of Table 5.2's arm (6.3 Hz), where the
#: gains have reached their DC values, to 1 kHz, just below the fast elbow
#: pole (1050 Hz, docs/model.md) and far above the frequencies of human arm
#: motion and of the thesis's excitations.
DEFAULT_BAND_HZ: tuple[float, float] = (0.1, 1000.0)


#: Plot names of the DOFs.


def _check_band(band_hz):
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise ValueError(f"band_hz must be a pair (low, high) [Hz], got {band_hz!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo < hi):
        raise ValueError(f"band_hz must satisfy 0 < low < high, finite [Hz], got {band_hz!r}")
    return lo, hi


def _check_plot_kwargs(kwargs):
    """TypeError naming any keyword neither ``control.bode_plot`` nor a Line2D accepts."""
    import inspect

    from matplotlib.lines import Line2D

    named = set(inspect.signature(control.bode_plot).parameters) - {"data", "kwargs"}
    bad = sorted(k for k in kwargs if k not in named and not hasattr(Line2D, f"set_{k}"))
    if bad:
        raise TypeError(f"Transmissibility.plot() got unexpected keyword argument(s) {bad} "
                        "(neither control.bode_plot nor a matplotlib line accepts them)")


def fold_rate_input(sys: control.StateSpace, signal: str, rate: str,
                    name: str | None = None) -> control.StateSpace:
    """Merge an input and the input carrying its time derivative into one.

    For ``y = G_u(s) u + G_du(s) du`` with ``du = s·u`` this returns the state
    space of ``G(s) = G_u(s) + s·G_du(s)``, with the single input ``signal``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous-time system with named inputs ``signal`` and ``rate``.
    signal, rate : str
        Names of the input ``u`` and of the input carrying ``du/dt``.
    name : str, optional
        Name of the returned system.

    Returns
    -------
    control.StateSpace
        Same states and outputs, one input ``signal``.

    Raises
    ------
    ValueError
        If an input name is unknown, the system is discrete-time, or the rate
        input has a direct feedthrough (``s·D`` would be improper).

    Notes
    -----
    With ``s (sI − A)⁻¹ = I + A (sI − A)⁻¹``,
    ``s C (sI − A)⁻¹ b = C b + C (sI − A)⁻¹ A b``, so the folded system is
    ``(A, b_u + A b_du, C, d_u + C b_du)`` -- exact and proper whenever
    ``d_du = 0``. For the arm the rate input ``dz0`` enters the velocity
    equation of the hand, ``C b_du = 0`` (positions are the outputs), so the
    folded system is strictly proper.

    Examples
    --------
    >>> import control
    >>> sys = control.ss([[0, 1], [-4, -1]], [[0, 0], [4, 1]], [[1, 0]], [[0, 0]],
    ...                  inputs=["u", "du"], outputs=["y"])
    >>> g = fold_rate_input(sys, "u", "du")
    >>> complex(g(2j))  # (4 + s) / (s² + s + 4) at s = 2j
    (1-2j)
    """
    if not isinstance(sys, control.StateSpace):
        raise TypeError(f"sys must be control.StateSpace, got {type(sys).__name__}")
    if not sys.isctime():
        raise ValueError("fold_rate_input needs a continuous-time system, got dt="
                         f"{sys.dt!r}")
    names = list(sys.input_labels)
    for label, value in (("signal", signal), ("rate", rate)):
        if value not in names:
            raise ValueError(f"{label}={value!r} is not an input of the system; inputs: {names}")
    iu, idu = names.index(signal), names.index(rate)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if np.any(D[:, idu] != 0.0):
        raise ValueError(f"input {rate!r} has a direct feedthrough D={D[:, idu]!r}; "
                         "s·D is improper")
    b = B[:, [iu]] + A @ B[:, [idu]]
    d = D[:, [iu]] + C @ B[:, [idu]]
    return control.ss(A, b, C, d, inputs=[signal], outputs=list(sys.output_labels),
                      states=list(sys.state_labels), name=name)


def _relative_degree(sys: control.StateSpace, tol: float = 1e-10) -> int:
    """Relative degree of a SISO state space from its Markov parameters.

    The state matrix is balanced first (``scipy.linalg.matrix_balance``, a
    diagonal similarity, which leaves the Markov parameters unchanged) so that
    ``||A||`` is close to the spectral radius; ``C A^(r-1) B`` then counts as
    zero below ``tol·||C|| ||B|| ||A||^(r-1)``.
    """
    from scipy.linalg import matrix_balance

    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if abs(D[0, 0]) > 0.0:
        return 0
    A, T = matrix_balance(A, permute=False)
    scale = np.diag(T)
    B = B / scale[:, None]
    C = C * scale[None, :]
    nA = max(np.linalg.norm(A, 2), 1e-300)
    nB, nC = np.linalg.norm(B), np.linalg.norm(C)
    v = B.copy()
    for r in range(1, A.shape[0] + 1):
        markov = float((C @ v)[0, 0])
        if abs(markov) > tol * nC * nB * nA ** (r - 1):
            return r
        v = A @ v
    return A.shape[0] + 1  # numerically zero transfer function


def _markov(sys: control.StateSpace, r: int) -> float:
    """The Markov parameter ``C A^(r-1) B`` (the 1/s^r coefficient at high frequency)."""
    A, B, C = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    return float((C @ np.linalg.matrix_power(A, r - 1) @ B)[0, 0])


def _evaluate(sys: control.StateSpace, frequency_hz) -> np.ndarray:
    """Complex gain of a continuous SISO state space at ``frequency_hz`` [Hz]."""
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    return response(sys, 2j * np.pi * f)


def response(sys: control.StateSpace, points) -> np.ndarray:
    """``C (pI − A)⁻¹ B + D`` of a SISO state space at the complex points ``points``.

    ``p = jω`` for a continuous system, ``p = e^{jωTs}`` for a discrete one;
    every point in one batched solve (python-control evaluates a state space
    one frequency at a time).
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    p = np.atleast_1d(np.asarray(points, dtype=complex))
    lhs = p[:, None, None] * np.eye(A.shape[0]) - A
    x = np.linalg.solve(lhs, np.broadcast_to(B.astype(complex), (p.size,) + B.shape))
    return (C @ x)[:, 0, 0] + D[0, 0]


def loop_margins(L: control.StateSpace, omega) -> tuple[float, float, float, float]:
    """Gain margin [-], phase margin [deg], phase and gain crossovers [rad/s] of the loop L.

    ``control.stability_margins`` of L's frequency response on the grid
    ``omega`` [rad/s] (continuous or discrete L; the polynomial form of a
    high-order loop overflows). No crossover: an infinite margin.
    """
    omega = np.asarray(omega, dtype=float)
    points = 1j * omega if L.isctime() else np.exp(1j * omega * L.dt)
    resp = control.frd(response(L, points).reshape(1, 1, -1), omega, dt=L.dt)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(resp)
    return float(gm), float(pm), float(wpc), float(wgc)


def _peak(sys: control.StateSpace, band_hz=DEFAULT_BAND_HZ, num: int = 2000):
    """Largest gain of a SISO system over a band and its frequency [Hz]."""
    from scipy.optimize import minimize_scalar

    f = np.geomspace(band_hz[0], band_hz[1], num)
    mag = np.abs(_evaluate(sys, f))
    i = int(np.argmax(mag))
    lo, hi = f[max(i - 1, 0)], f[min(i + 1, num - 1)]
    if 0 < i < num - 1:
        res = minimize_scalar(lambda x: -abs(_evaluate(sys, x)[0]),
                              bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-9 * hi})
        if -res.fun >= mag[i]:
            return float(-res.fun), float(res.x)
    return float(mag[i]), float(f[i])


def _resonant(peak: dict, dc: float, band_hz) -> bool:
    """True when the gain peaks inside the band above its DC value (a resonance);
    otherwise the largest gain is the DC gain at the band's lower edge."""
    return bool(peak["frequency_hz"] > band_hz[0] and peak["gain"] > abs(dc))


@dataclass(frozen=True, eq=False)
class Transmissibility:
    """Transfer functions of the linear arm, one SISO system per DOF.

    Attributes
    ----------
    params : ArmParameters
        The arm the systems were built for.
    base : dict of str to control.StateSpace
        ``base[dof]`` is the transmissibility from the base excitation z0
        to ``dof`` (every coordinate of ``params.model``) with ż0 = s·z0
        folded in [m/m] (θ: [rad/m]).
    torque : dict of str to control.StateSpace
        ``torque[dof]`` is the response of ``dof`` to the elbow torque T
        [m/(N·m)] (θ: [rad/(N·m)]).

    Notes
    -----
    All systems share the states of :func:`armctl.linear_system`; the
    outputs are deviations from the equilibrium (eq. 3.52), so the DC gains
    are the static sensitivities ∂q/∂z0 and ∂q/∂T of eq. (3.51).
    """

    params: ArmParameters
    base: dict = field(repr=False)
    torque: dict = field(repr=False)

    @property
    def torque_to_theta(self) -> control.StateSpace:
        """Response of the actuated coordinate (the elbow angle θ) to T [rad/(N·m)]."""
        return self.torque[self.params.model.actuated]

    def units(self, dof: str, source: str = "z0") -> str:
        """Unit of the gain from ``source`` (``"z0"`` or ``"T"``) to ``dof``."""
        check_choice("source", source, ("z0", "T"))
        denominator = "m" if source == "z0" else "(N·m)"
        return f"{self.params.model.dof_units[dof]}/{denominator}"

    def _systems(self, source):
        check_choice("source", source, ("z0", "T"))
        return self.base if source == "z0" else self.torque

    def dc_gain(self, source: str = "z0") -> dict[str, float]:
        """Static gains from ``source`` to every DOF (eq. 3.51 sensitivities)."""
        return {dof: float(np.real(control.dcgain(sys)))
                for dof, sys in self._systems(source).items()}

    def relative_degree(self, source: str = "z0") -> dict[str, int]:
        """Relative degree of each transfer function (high-frequency roll-off
        is ``20·r`` dB per decade)."""
        return {dof: _relative_degree(sys) for dof, sys in self._systems(source).items()}

    def high_frequency_gain(self, source: str = "z0") -> dict[str, float]:
        """Leading coefficient ``g`` of the asymptote ``G(s) ≈ g / s^r`` as s → ∞."""
        out = {}
        for dof, sys in self._systems(source).items():
            out[dof] = _markov(sys, _relative_degree(sys))
        return out

    def peaks(self, source: str = "z0", band_hz=DEFAULT_BAND_HZ) -> dict[str, dict]:
        """Resonant peak of each gain over ``band_hz`` [Hz].

        Returns
        -------
        dict
            ``{dof: {"gain": |G|max, "frequency_hz": f [Hz]}}``; a gain that
            only falls with frequency peaks at the lower band edge.
        """
        out = {}
        band_hz = _check_band(band_hz)
        for dof, sys in self._systems(source).items():
            gain, f = _peak(sys, band_hz)
            out[dof] = {"gain": gain, "frequency_hz": f}
        return out

    def frequency_response(self, frequency_hz, source: str = "z0") -> dict[str, np.ndarray]:
        """Complex gains at the frequencies ``frequency_hz`` [Hz]."""
        f = np.asarray(frequency_hz, dtype=float)
        return {dof: _evaluate(sys, f).reshape(f.shape)
                for dof, sys in self._systems(source).items()}

    def to_dict(self, band_hz=DEFAULT_BAND_HZ) -> dict:
        """JSON-ready summary: DC gains, peaks, relative degrees, units.

        ``resonant`` is True when the gain peaks inside the band above its DC
        value (otherwise the "peak" is the band's lower edge).
        """
        out = {}
        for source in ("z0", "T"):
            dc = self.dc_gain(source)
            pk = self.peaks(source, band_hz)
            rd = self.relative_degree(source)
            hf = self.high_frequency_gain(source)
            out[source] = {dof: {"dc_gain": dc[dof], "peak_gain": pk[dof]["gain"],
                                 "peak_frequency_hz": pk[dof]["frequency_hz"],
                                 "resonant": _resonant(pk[dof], dc[dof], band_hz),
                                 "relative_degree": rd[dof],
                                 "high_frequency_coefficient": hf[dof],
                                 "unit": self.units(dof, source)}
                           for dof in self.base}
        return jsonable({"band_hz": list(band_hz), "from_z0": out["z0"], "from_T": out["T"]})

    _HEADER = ("dof", "DC gain", "peak gain", "peak [Hz]", "rel. degree", "unit")

    def _rows(self):
        """One row per DOF; the peak columns are None for a gain without a resonance."""
        pk = self.peaks("z0")
        dc = self.dc_gain("z0")
        rd = self.relative_degree("z0")
        rows = []
        for dof in self.base:
            res = _resonant(pk[dof], dc[dof], DEFAULT_BAND_HZ)
            rows.append([dof, dc[dof], pk[dof]["gain"] if res else None,
                         pk[dof]["frequency_hz"] if res else None, rd[dof],
                         self.units(dof, "z0")])
        return rows

    def _footer(self) -> str:
        t, a = self.torque_to_theta, self.params.model.actuated
        return (f"T → {a}: DC gain {float(np.real(control.dcgain(t))):.5g} "
                f"[{self.units(a, 'T')}], relative degree {_relative_degree(t)}")

    def _repr_html_(self):
        return html_table(self._HEADER, self._rows(),
                          caption="Transmissibility z0 → DOF (ż0 = s·z0 folded in; — : no "
                                  "resonance, the gain only falls from its DC value); "
                                  + self._footer())

    __repr__ = text_repr

    def __str__(self):
        lines = ["Transmissibility z0 → DOF (ż0 = s·z0 folded in)",
                 f"{'dof':>6} {'DC gain':>12} {'peak gain':>12} {'peak [Hz]':>10} "
                 f"{'rel.deg':>7}  unit"]
        for dof, dc, gain, f, rd, unit in self._rows():
            peak = (f"{gain:12.5g} {f:10.4g}" if gain is not None
                    else f"{'no resonance':>23}")
            lines.append(f"{dof:>6} {dc:12.5g} {peak} {rd:7d}  [{unit}]")
        lines.append(self._footer())
        return "\n".join(lines)

    def plot(self, source: str = "z0", dofs=None, band_hz=DEFAULT_BAND_HZ, **kwargs):
        """Bode plot of the gains from ``source`` with ``control.bode_plot``.

        Parameters
        ----------
        source : {"z0", "T"}
            Excitation: base displacement or elbow torque.
        dofs : sequence of str, optional
            DOFs to draw; all five by default (``["theta"]`` is a good
            choice for ``source="T"``).
        band_hz : (float, float)
            Frequency band [Hz].
        **kwargs
            Passed to ``control.bode_plot`` (its own keywords and matplotlib
            line properties).

        Returns
        -------
        control.ControlPlot

        Raises
        ------
        TypeError
            Naming a keyword that neither ``control.bode_plot`` nor a
            matplotlib line accepts.
        ValueError
            For an unknown ``source``, dof or a bad ``band_hz``.
        """
        _check_plot_kwargs(kwargs)
        band_hz = _check_band(band_hz)
        systems = self._systems(source)
        known = list(self.params.model.dofs)
        dofs = known if dofs is None else list(dofs)
        for dof in dofs:
            if dof not in systems:
                raise ValueError(f"unknown dof {dof!r}; choose from {known}")
        omega_limits = (2 * np.pi * band_hz[0], 2 * np.pi * band_hz[1])
        omega_num = kwargs.pop("omega_num", 800)
        responses = [control.frequency_response(systems[dof], omega_limits=omega_limits,
                                                omega_num=omega_num)
                     for dof in dofs]
        kwargs.setdefault("Hz", True)
        kwargs.setdefault("dB", True)
        # the phase of the lowest frequency on the principal branch (−180°, 180°]: a
        # positive DC gain starts at 0°, not −360°
        kwargs.setdefault("initial_phase", 0.0)
        names = ", ".join(coordinate(d).symbol for d in dofs)
        kwargs.setdefault("title", f"Transmissibility z0 → {names} (ż0 = s·z0 folded in)"
                          if source == "z0" else f"Elbow torque T → {names}")
        units = sorted({self.units(dof, source) for dof in dofs})
        kwargs.setdefault("magnitude_label", "gain [dB re 1 " + " or 1 ".join(units) + "]")
        own_figure = kwargs.get("ax") is None
        if own_figure:
            import matplotlib.pyplot as plt

            plt.figure(figsize=(8, 6))  # bode_plot would otherwise reuse a current figure
            kwargs.setdefault("show_legend", False)
        labels = [f"{source} → {coordinate(dof).symbol} [{self.units(dof, source)}]"
                  for dof in dofs]
        cplt = control.bode_plot(responses, label=labels, **kwargs)
        if own_figure and len(dofs) > 1:   # one legend below the axes, off the curves
            fig = cplt.figure
            fig.subplots_adjust(bottom=0.16)
            fig.legend(cplt.lines[0, 0], labels, loc="lower center", ncol=3, fontsize=8,
                       frameon=False)
        return cplt


def transmissibility(p: ArmParameters) -> Transmissibility:
    """Transfer functions from the base excitation and the elbow torque.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.

    Returns
    -------
    Transmissibility
        ``.base[dof]``: z0 → dof with ż0 = s·z0 folded in;
        ``.torque[dof]``: T → dof; ``.torque_to_theta``: T → θ.

    Notes
    -----
    Built from :func:`armctl.linear_system` (eq. 3.50, with T in the
    actuated coordinate's row as in eq. 4.2): the excitation appears as
    ``k1 z0 + c1 ż0`` in the hand row, so
    ``G(s) = (M s² + C s + K)⁻¹ e1 (k1 + c1 s)``, folded exactly by
    :func:`fold_rate_input`. The hand's transmissibility has relative
    degree 1 (the damper c1 passes ż0 straight to the hand's acceleration),
    the forearm's 2, and the elbow's three DOFs 3.

    Examples
    --------
    >>> tr = transmissibility(ArmParameters.thesis())
    >>> tr.relative_degree()
    {'z1': 1, 'z2': 2, 'z3': 3, 'y1': 3, 'theta': 3}
    """
    p = check_params(p, "p")
    sys = linear_system(p)
    folded = fold_rate_input(sys, "z0", "dz0", name="z0_to_q")
    dofs = p.model.dofs
    base = {dof: folded[i, 0] for i, dof in enumerate(dofs)}
    torque = {dof: sys[i, list(sys.input_labels).index("T")] for i, dof in enumerate(dofs)}
    for dof in dofs:
        base[dof].name = f"z0_to_{dof}"
        torque[dof].name = f"T_to_{dof}"
    return Transmissibility(params=p, base=base, torque=torque)


@dataclass(frozen=True)
class Mode:
    """One vibration mode of the linear arm.

    Attributes
    ----------
    pole : complex
        Eigenvalue of the state matrix [1/s] (the one with Im ≥ 0 of a pair).
    natural_frequency : float
        Undamped natural frequency ``|pole| / 2π`` [Hz].
    damping_ratio : float
        ``−Re(pole) / |pole|`` [-] (1 for a real pole).
    damped_frequency : float
        ``Im(pole) / 2π`` [Hz] (0 for a real pole).
    oscillatory : bool
        True for a complex pair.
    dominant_dof : str
        DOF with the largest share of the mode's kinetic energy.
    participation : dict of str to float
        Share of each DOF in ``Σ M_ii |v_i|²`` of the position part of the
        eigenvector [-], summing to 1.
    shape : dict of str to float
        Mass-weighted mode shape ``sqrt(M_ii)·v_i`` of the position part of
        the eigenvector, rotated so the dominant entry is real and positive
        and scaled so it is 1 [-] (the real part after the rotation).
    """

    pole: complex
    natural_frequency: float
    damping_ratio: float
    damped_frequency: float
    oscillatory: bool
    dominant_dof: str
    participation: dict
    shape: dict

    def to_dict(self) -> dict:
        """JSON-ready mode."""
        return {"pole_real": self.pole.real, "pole_imag": self.pole.imag,
                "natural_frequency_hz": self.natural_frequency,
                "damping_ratio": self.damping_ratio,
                "damped_frequency_hz": self.damped_frequency,
                "oscillatory": self.oscillatory, "dominant_dof": self.dominant_dof,
                "participation": dict(self.participation), "shape": dict(self.shape)}


class ModalTable(tuple):
    """The modes of the linear arm sorted by natural frequency (a tuple of
    :class:`Mode`); prints as a table, converts to JSON with :meth:`to_dict`."""

    __slots__ = ()

    def to_dict(self) -> list[dict]:
        """One JSON-ready dict per mode."""
        return jsonable([m.to_dict() for m in self])

    _HEADER = ("mode", "f_n [Hz]", "zeta [-]", "f_d [Hz]", "dominant", "share [-]")

    def _rows(self):
        return [[i, m.natural_frequency, m.damping_ratio, m.damped_frequency, m.dominant_dof,
                 m.participation[m.dominant_dof]] for i, m in enumerate(self, 1)]

    def _repr_html_(self):
        return html_table(self._HEADER, self._rows(),
                          caption="Modes of the linear arm (eq. 3.50)")

    __repr__ = text_repr

    def __str__(self):
        lines = [f"{'mode':>4} {'f_n [Hz]':>10} {'zeta [-]':>9} {'f_d [Hz]':>10} "
                 f"{'dominant':>9} {'share':>6}"]
        for i, fn, zeta, fd, dom, share in self._rows():
            lines.append(f"{i:>4} {fn:10.4f} {zeta:9.4f} {fd:10.4f} {dom:>9} {share:6.3f}")
        return "\n".join(lines)

    def plot(self, ax=None):
        """Stacked bars of each mode's participation per DOF."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(8, 3.8))
            fig.subplots_adjust(left=0.09, right=0.98, top=0.9, bottom=0.33)
        x = np.arange(1, len(self) + 1)
        bottom = np.zeros(len(self))
        for dof in self[0].participation:
            share = np.array([m.participation[dof] for m in self])
            ax.bar(x, share, bottom=bottom, label=dof)
            bottom += share
        ax.set_xticks(x, [f"{m.natural_frequency:.1f} Hz\nζ={m.damping_ratio:.2f}"
                          for m in self], fontsize=8)
        ax.set_ylabel("kinetic-energy share [-]")
        ax.set_title("Modal participation (linear model)")
        ax.legend(fontsize=8, ncol=len(self[0].participation), loc="upper center",
                  bbox_to_anchor=(0.5, -0.3), frameon=False)
        return ax


def modal_table(p: ArmParameters) -> ModalTable:
    """Natural frequencies, damping ratios and dominant DOFs of the linear arm.

    Parameters
    ----------
    p : ArmParameters
        Arm parameters.

    Returns
    -------
    ModalTable
        One :class:`Mode` per complex-conjugate pair or real pole, sorted by
        natural frequency [Hz].

    Notes
    -----
    Frequencies and damping ratios come from ``control.damp`` of
    :func:`armctl.linear_system` (eq. 3.50). The dominant DOF is the one with
    the largest share of ``M_ii |v_i|²``, ``v`` the position part of the
    eigenvector and ``M_ii`` the diagonal of the mass matrix of eq. (3.50):
    weighting by mass makes metres and radians comparable (both shares are
    in [kg·m²]) and equals the mode's kinetic-energy distribution when the
    mass coupling of the elbow is ignored.

    Examples
    --------
    >>> modes = modal_table(ArmParameters.thesis())
    >>> [round(m.natural_frequency, 1) for m in modes]  # [Hz], the table of docs/model.md
    [6.3, 9.5, 15.0, 40.4, 66.9, 98.1, 1050.0]
    """
    p = check_params(p, "p")
    sys = linear_system(p)
    wn, zeta, poles = control.damp(sys, doprint=False)
    A = np.asarray(sys.A, dtype=float)
    eigval, eigvec = np.linalg.eig(A)
    labels = list(sys.state_labels)
    dofs = p.model.dofs
    try:
        pos = [labels.index(dof) for dof in dofs]
    except ValueError:  # unnamed states: positions first, as documented
        pos = list(range(len(dofs)))
    mdiag = np.diag(mass_matrix(p))
    modes = []
    for w, z, lam in zip(wn, zeta, poles, strict=True):
        if lam.imag < 0:
            continue
        k = int(np.argmin(np.abs(eigval - lam)))
        v = eigvec[pos, k]
        energy = mdiag * np.abs(v) ** 2
        share = energy / energy.sum()
        # signed shape: rotate so the dominant entry is real and positive
        j = int(np.argmax(share))
        phase = v[j] / abs(v[j])
        vs = np.real(v / phase)
        scaled = vs * np.sqrt(mdiag)
        scaled = scaled / np.max(np.abs(scaled))
        modes.append(Mode(
            pole=complex(lam), natural_frequency=float(w) / (2 * math.pi),
            damping_ratio=float(z), damped_frequency=float(abs(lam.imag)) / (2 * math.pi),
            oscillatory=bool(lam.imag > 0), dominant_dof=dofs[j],
            participation={d: float(s) for d, s in zip(dofs, share, strict=True)},
            shape={d: float(s) for d, s in zip(dofs, scaled, strict=True)}))
    modes.sort(key=lambda m: (m.natural_frequency, m.damping_ratio))
    return ModalTable(modes)
