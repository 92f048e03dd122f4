"""The sampled-data designs and the open loop compared on the same patients."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._display import html_table, markdown_table, text_repr
from .controller import MARGIN_KEYS
from .design import SAMPLED_DESIGNS, sampled_design, sampled_open_loop
from .simulate import simulate_runs
from .stability import patient_plants, patient_stability

__all__ = ["COLUMNS", "SampledComparison", "compare_sampled"]

#: Columns of the sampled-data table (:meth:`SampledComparison.header_rows` and the
#: report's): the key of a row, the header, and the factor from the row's value
#: (SI, as the key's suffix says) to the header's unit; None for a text column.
COLUMNS = (
    ("p99_final_theta_error_rad", "p99 abs(final θ error) [deg]", math.degrees(1.0)),
    ("max_final_theta_error_rad", "max [deg]", math.degrees(1.0)),
    ("p99_final_theta_error_counts", "p99 [counts]", 1.0),
    ("peak_torque_Nm", "peak abs(T) [N·m]", 1.0),
    ("time_at_limit_percent", "at limit [%]", 1.0),
    ("sensor_torque_rms_Nm", "RMS sensor torque [N·m]", 1.0),
    ("chattering_Nm", "chattering [N·m/sample]", 1.0),
    ("chattering_exact_readings_Nm", "chattering, exact readings [N·m/sample]", 1.0),
    ("gain_margin_db", "GM [dB]", 1.0),
    ("phase_margin_deg", "PM [deg]", 1.0),
    ("stable", "stable patients", None),
)


@dataclass(frozen=True)
class SampledComparison:
    """One row per law: the Monte Carlo's figures, the margins, the patients' stability.

    Attributes
    ----------
    rows : list of dict
        Per law (the open loop first): :meth:`SampledBatch.summary`, the final
        error in encoder counts, the RMS torque the sensors cause
        (:meth:`SampledBatch.torque_rms_from` the run with exact readings), the
        chattering with exact readings, :meth:`SampledController.margins` and
        ``stable`` ("k/n" patients, :func:`patient_stability`).
    patients : int
    hardware : str
        Sample time, delay, sensors and actuator, as printed.
    """

    rows: list
    patients: int
    hardware: str

    def header_rows(self) -> tuple[list, list]:
        """The header and the rows of cells (strings) of :meth:`table`."""
        rows = [[r["controller"]] + [r[k] if scale is None else "–" if r[k] is None
                                     else f"{scale * r[k]:.3g}" for k, _, scale in COLUMNS]
                for r in self.rows]
        return ["law"] + [h for _, h, _ in COLUMNS], rows

    def table(self) -> str:
        """A Markdown table of the rows."""
        return markdown_table(*self.header_rows())

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"patients": self.patients, "hardware": self.hardware, "rows": self.rows}

    def __str__(self) -> str:
        return f"{self.patients} patients; {self.hardware}\n{self.table()}"

    __repr__ = text_repr

    def _repr_html_(self) -> str:
        return html_table(*self.header_rows(), caption=f"{self.patients} patients; "
                                                       f"{self.hardware}")


def compare_sampled(p, patients, *, designs=tuple(SAMPLED_DESIGNS), duration: float = 1.0,
                    seed: int = 0, engine=None, **hardware) -> SampledComparison:
    """Every sampled-data design and the open loop on the same patients and sensors.

    Parameters
    ----------
    p : ArmParameters
        Nominal arm.
    patients : PatientSample
        E.g. ``armctl.sample_patients(p)``.
    designs : sequence of str, default all of :data:`SAMPLED_DESIGNS`
    duration : float, default 1
        [s].
    seed : int, default 0
        Root seed of the sensor noise.
    engine : armctl.Engine, optional
        Backend, threads, chunks and executor of the simulations
        (:func:`simulate_sampled_batch`).
    **hardware
        ``sample_time``, ``delay``, ``sensors``, ``actuator`` for every law.

    Returns
    -------
    SampledComparison
    """
    laws = [sampled_open_loop(p, **hardware)] + [sampled_design(p, d, **hardware)
                                                 for d in designs]
    Phi = patient_plants(laws[0].plant, patients)        # the same hardware for every law
    # every law with the sensors and with exact readings (the null law ignores its readings:
    # its run with exact ones is the same run)
    runs = simulate_runs([(c, False) for c in laws] + [(c, True) for c in laws[1:]], patients,
                         duration=duration, seed=seed, engine=engine)
    rows = []
    for j, c in enumerate(laws):
        noisy = runs[j]
        exact = runs[len(laws) + j - 1] if j else noisy
        stable = patient_stability(c, patients, Phi=Phi).stable
        row = noisy.summary()
        # the null law has no loop to break: no margins (not the inf of "no crossover")
        row.update(dict.fromkeys(MARGIN_KEYS) if c is laws[0] else c.margins())
        row.update(p99_final_theta_error_counts=row["p99_final_theta_error_rad"]
                   / c.plant.sensors.encoder_step,
                   sensor_torque_rms_Nm=noisy.torque_rms_from(exact),
                   chattering_exact_readings_Nm=float(np.mean(exact.chattering)),
                   p99_final_theta_error_exact_rad=float(np.percentile(
                       np.abs(exact.final_theta_error), 99)),
                   stable=f"{int(stable.sum())}/{stable.size}")
        rows.append(row)
    pl = laws[0].plant
    hw = (f"Ts = {1e3 * pl.sample_time:g} ms, delay {pl.delay} sample(s), {pl.sensors}; "
          f"{pl.actuator}")
    return SampledComparison(rows=rows, patients=len(patients), hardware=hw)
