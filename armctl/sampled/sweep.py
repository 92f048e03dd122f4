"""What the hardware buys: the default design over sample rates and encoder resolutions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._display import html_table, markdown_table, text_repr
from .design import sampled_design
from .hardware import Sensors
from .simulate import simulate_runs

__all__ = ["HardwareSweep", "hardware_sweep", "SWEEP_RATES", "SWEEP_BITS"]

#: Sample rates of the sweep [Hz].
SWEEP_RATES: tuple[float, ...] = (250.0, 500.0, 1000.0, 2000.0)
#: Encoder resolutions of the sweep [bits].
SWEEP_BITS: tuple[int, ...] = (12, 14, 17, 20)


@dataclass(frozen=True)
class HardwareSweep:
    """p99 |final θ error| and RMS sensor torque per sample rate and encoder.

    Attributes
    ----------
    design : str
        The design's name.
    rates : tuple of float
        Sample rates [Hz] (rows).
    bits : tuple of int
        Encoder resolutions [bits] (columns).
    p99_theta_error : numpy.ndarray, shape (rates, bits)
        99th percentile over the patients of |θ − θ_set| at the end [rad].
    sensor_torque_rms : numpy.ndarray, shape (rates, bits)
        RMS over patients and samples of the torque the sensors cause: the
        run with the sensors minus the same run with exact readings [N·m].
    margins : list of list of dict
        The design's margins per rate and encoder (:meth:`SampledController.margins`;
        the Kalman filter depends on the encoder).
    patients : int
    """

    design: str
    rates: tuple
    bits: tuple
    p99_theta_error: np.ndarray
    sensor_torque_rms: np.ndarray
    margins: list
    patients: int

    def header_rows(self) -> tuple[list, list]:
        """The header and the rows of cells (strings) of :meth:`table`."""
        header = ["rate [Hz]", "encoder [bits]", "step [deg]", "p99 abs(final θ error) [deg]",
                  "RMS sensor torque [N·m]", "GM [dB]", "PM [deg]"]
        rows = []
        for i, r in enumerate(self.rates):
            for j, b in enumerate(self.bits):
                m = self.margins[i][j]
                step = np.degrees(Sensors(encoder_bits=b).encoder_step)
                rows.append([f"{r:g}", str(b), f"{step:.3g}",
                             f"{np.degrees(self.p99_theta_error[i, j]):.3g}",
                             f"{self.sensor_torque_rms[i, j]:.3g}",
                             f"{m['gain_margin_db']:.3g}", f"{m['phase_margin_deg']:.3g}"])
        return header, rows

    def table(self) -> str:
        """A Markdown table: one row per rate and encoder."""
        return markdown_table(*self.header_rows())

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"design": self.design, "rates_hz": list(self.rates), "bits": list(self.bits),
                "patients": self.patients,
                "p99_final_theta_error_rad": self.p99_theta_error.tolist(),
                "sensor_torque_rms_Nm": self.sensor_torque_rms.tolist(),
                "margins": self.margins}

    def __str__(self) -> str:
        return (f"{self.design} over sample rate and encoder resolution, {self.patients} "
                f"patients\n{self.table()}")

    __repr__ = text_repr

    def _repr_html_(self) -> str:
        return html_table(*self.header_rows(), caption=f"{self.design} over sample rate and "
                                                       f"encoder resolution, {self.patients} "
                                                       "patients")

    def plot(self, axes=None):
        """p99 |final θ error| and RMS sensor torque against the encoder, one line per rate."""
        import matplotlib.pyplot as plt

        if axes is None:
            _, axes = plt.subplots(1, 2, figsize=(9, 3.5), layout="constrained")
        for i, r in enumerate(self.rates):
            axes[0].semilogy(self.bits, np.degrees(self.p99_theta_error[i]), "o-",
                             label=f"{r:g} Hz")
            axes[1].semilogy(self.bits, self.sensor_torque_rms[i], "o-", label=f"{r:g} Hz")
        axes[0].set(xlabel="encoder [bits]", ylabel="p99 |final θ error| [deg]")
        axes[1].set(xlabel="encoder [bits]", ylabel="RMS sensor torque [N·m]")
        axes[0].legend()
        return axes


def hardware_sweep(p, patients, *, design: str = "lqg", rates=SWEEP_RATES, bits=SWEEP_BITS,
                   duration: float = 1.0, seed: int = 0, engine=None) -> HardwareSweep:
    """The default design re-made for each sample rate and encoder, on the same patients.

    Parameters
    ----------
    p : ArmParameters
        Nominal arm.
    patients : PatientSample
    design : str, default "lqg"
        A key of :data:`armctl.sampled.design.SAMPLED_DESIGNS`.
    rates : sequence of float, default :data:`SWEEP_RATES`
        Sample rates [Hz] (one-sample delay at each).
    bits : sequence of int, default :data:`SWEEP_BITS`
        Encoder resolutions [bits] (the design's Kalman filter uses each).
    duration : float, default 1
        [s].
    seed : int, default 0
        Root seed of the sensor noise.
    engine : armctl.Engine, optional
        Backend, threads, chunks and executor of the simulations
        (:func:`simulate_sampled_batch`).

    Returns
    -------
    HardwareSweep
    """
    rates, bits = tuple(float(r) for r in rates), tuple(int(b) for b in bits)
    err = np.empty((len(rates), len(bits)))
    rms = np.empty_like(err)
    designs = [[sampled_design(p, design, sample_time=1.0 / rate, sensors=Sensors(encoder_bits=b))
                for b in bits] for rate in rates]
    for i, row in enumerate(designs):
        for j, c in enumerate(row):           # one cell at a time: memory of two runs
            ideal, r = simulate_runs([(c, True), (c, False)], patients, duration=duration,
                                     seed=seed, engine=engine)
            err[i, j] = np.percentile(np.abs(r.final_theta_error), 99)
            rms[i, j] = r.torque_rms_from(ideal)
    margins = [[c.margins() for c in row] for row in designs]
    return HardwareSweep(design=c.name, rates=rates, bits=bits, p99_theta_error=err,
                         sensor_torque_rms=rms, margins=margins, patients=len(patients))
