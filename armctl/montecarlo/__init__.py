"""Monte Carlo over random patients under the analytic feedforward (sections 4.3, 5.5).

Scenario (thesis section 5.5): every patient rests in its own equilibrium
under its excitation z0 and the excitation is removed at t = 0. The
controller does not know the patient: the reference trajectories run from
the patient's *measured* initial displacements to the *nominal* arm's
unforced equilibrium, and the elbow torque is the feedforward of the
*nominal* parameters along them (eqs. 4.18/4.19, or row 5 of eq. 3.43),
applied open loop. Each patient's own model is simulated under that torque.

Definitions
-----------
errors
    ``simulated − reference`` displacements [m, rad].
torque
    The applied feedforward torque, designed from the nominal parameters
    [N·m].
torque_error
    The torque the *patient's own* model would need to follow the reference
    (row 5 of its equations evaluated on the reference, with the patient's
    parameters) minus the applied torque [N·m]. Zero for the nominal arm.
status
    ``"ok"``; ``"diverged"`` when a state became NaN or left the physical
    bounds (:func:`armctl.integrators.divergence_limits`), its histories NaN from
    then on; ``"no-equilibrium"`` when the patient has no static
    equilibrium under its z0 (no initial state: not simulated, NaN values,
    the cause recorded). Every patient is kept and counted; statistics are
    over the "ok" ones.
settling time
    Per patient and channel, the time after which ``|e(t) − e(t_final)|``
    stays within ``settling_threshold`` (default 2 %) of its peak over the
    run: the settling definition of MATLAB ``stepinfo`` applied to the error.

Layout
------
:mod:`.pipeline`
    The steps of one chunk as public functions and :func:`run_chunk`.
:mod:`.statistics`
    Per-patient metrics and population statistics.
:mod:`.result`
    :class:`MonteCarloResult`, :class:`MonteCarloSummary`, files.
:mod:`.run`
    :func:`monte_carlo`: the chunks, run by an :class:`armctl.Engine` (in this
    process or on any executor: local processes, a Dask cluster).
"""

from __future__ import annotations

from .pipeline import STATUSES, nominal_target, patient_equilibria, run_chunk, simulate_patients
from .result import HistorySample, MonteCarloResult, MonteCarloSummary
from .run import MODELS, history_sample_indices, monte_carlo
from .statistics import channels, describe, error_metrics, overshoots, settling_times

__all__ = ["MODELS", "STATUSES", "channels", "monte_carlo", "MonteCarloResult",
           "MonteCarloSummary", "HistorySample", "run_chunk", "patient_equilibria",
           "nominal_target", "simulate_patients", "error_metrics", "settling_times",
           "overshoots", "describe", "history_sample_indices"]
