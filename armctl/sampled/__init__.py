"""Sampled-data elbow controllers: sensors, actuator, discrete designs, their loops.

The controllers an exoskeleton can run: a law stepped every ``sample_time``
on quantised, noisy readings, its command sent one computation delay later
through a zero-order hold and a lagging, saturating actuator.

- :mod:`~armctl.sampled.hardware`: :class:`Sensors`, :class:`Actuator`.
- :mod:`~armctl.sampled.plant`: the discrete design plant (ZOH, lag, delay).
- :mod:`~armctl.sampled.design`: :func:`sampled_lqg` (default),
  :func:`sampled_pid`, :func:`sampled_smc`, and the null law
  :func:`sampled_open_loop`.
- :mod:`~armctl.sampled.controller`: :class:`SampledController` (margins,
  closed loop, printing).
- :mod:`~armctl.sampled.stability`: every patient's discrete closed loop.
- :mod:`~armctl.sampled.simulate`: the batched sampled-data simulation.
- :mod:`~armctl.sampled.sweep`: the default design over sample rate and encoder.
- :mod:`~armctl.sampled.comparison`: every design and the open loop on the same patients.
"""

from .comparison import SampledComparison, compare_sampled
from .controller import SampledController
from .design import (
    SAMPLED_DESIGNS,
    sampled_design,
    sampled_lqg,
    sampled_open_loop,
    sampled_pid,
    sampled_smc,
)
from .hardware import Actuator, Sensors, measurement_noise
from .plant import SampledPlant, discretize, patient_linearizations, sampled_plant
from .simulate import SampledBatch, simulate_sampled_batch
from .stability import PatientStability, patient_stability
from .sweep import SWEEP_BITS, SWEEP_RATES, HardwareSweep, hardware_sweep

__all__ = ["Sensors", "Actuator", "measurement_noise", "SampledPlant", "sampled_plant",
           "discretize", "patient_linearizations", "SampledController", "sampled_lqg",
           "sampled_pid", "sampled_smc", "sampled_open_loop", "SAMPLED_DESIGNS",
           "sampled_design", "SampledBatch", "simulate_sampled_batch", "PatientStability",
           "patient_stability", "HardwareSweep", "hardware_sweep", "SWEEP_RATES", "SWEEP_BITS",
           "SampledComparison", "compare_sampled"]
