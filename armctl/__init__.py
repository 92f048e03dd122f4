"""armctl: analysis and control of human arm / upper-limb exoskeleton models.

The model and method follow the master's thesis "Optimal Design and Control
of an Upper-Limb Exoskeleton" (chapters 3-5): its five-degree-of-freedom arm
is the default (``armctl.arm_model("thesis")``); ``"arm6"`` adds the
forearm's vertical displacement (docs/new-arm.md).

The public names below are imported from their modules on first use
(PEP 562), so that ``import armctl`` and ``armctl --help`` do not load
python-control and matplotlib; ``armctl.X`` and ``from armctl import X`` work
as for an eager import.
"""

import importlib

__version__ = "0.1.0"

# -- in the `armctl` command, Ctrl-C during these imports: one line, exit 130 --
from ._io import startup_interrupts as _startup_interrupts

_startup_interrupts()

# -- the thesis's published data (Tables 5.2, 5.3, knots, limits, errata) -----
from . import thesis  # noqa: F401 - public submodule

# ``armctl.sensitivity`` is the function, not its module of the same name: import
# it now, before any other import of the module could bind the module instead.
from .sensitivity import SensitivityResult, sensitivity

#: Public names by the module that defines them, grouped by topic.
_EXPORTS: dict[str, tuple[str, ...]] = {
    # -- arm models: descriptions, the registry
    "arms": ("ARM_MODELS", "arm_model"),
    "description": ("ArmDescription", "ArmModel"),
    # -- parameters
    "params": ("ArmParameters", "DESIGN_PARAMETERS", "PARAMETER_UNITS",
               "PARAMETER_DESCRIPTIONS"),
    # -- the model: eq. (3.50) matrices, equilibria, linear and nonlinear systems
    "model": ("DOFS", "STATES", "mass_matrix", "damping_matrix", "stiffness_matrix",
              "load_vector", "input_matrix", "equilibrium"),
    "linear": ("linear_matrices", "linear_system"),
    "nonlinear": ("nonlinear_system", "nonlinear_equilibrium", "EquilibriumError"),
    # -- step metrics, Table 5.3 and the design optimisation
    "metrics": ("StepMetrics", "step_metrics", "NotSettledWarning", "system_step_metrics"),
    "response": ("StepRow", "StepTable", "free_response", "step_table"),
    "optimize": ("OptimizationHistory", "OptimizationResult", "design_bounds",
                 "evaluate_design", "optimize_parameters", "random_start"),
    # -- requirements as objects, their checks and the Monte Carlo yield
    "requirements": ("SettlingTime", "Overshoot", "PeakTorque", "FinalError",
                     "RequirementSet", "RequirementCheck", "PassRate",
                     "THESIS_DESIGN_REQUIREMENTS", "THESIS_MC_REQUIREMENTS", "check",
                     "pass_rate"),
    # -- frequency response, modes, linear versus nonlinear, the report
    "frequency": ("transmissibility", "Transmissibility", "modal_table", "ModalTable", "Mode"),
    "compare": ("compare_models", "ModelComparison"),
    "report": ("build_report", "Report"),
    # -- reference trajectories, feedforward torque and tracking
    "trajectory": ("ExponentialReference", "ReferenceTrajectories", "ReferenceBatch",
                   "ReferenceStates", "FitError", "reference_trajectories",
                   "reference_batch"),
    "feedforward": ("FeedforwardTorque", "TorqueLimitError", "feedforward_torque"),
    "tracking": ("TrackingResult", "SimulationError", "UnstableSystemError",
                 "UnstableSystemWarning", "track"),
    # -- execution settings of the functions that run many simulations
    "engine": ("Engine", "process_pool"),
    # -- Monte Carlo over random patients
    "patients": ("sample_patients", "PatientSample"),
    "integrators": ("simulate_nonlinear_batch", "simulate_linear_batch", "BatchResult"),
    "montecarlo": ("monte_carlo", "MonteCarloResult", "MonteCarloSummary"),
    # -- feedback control (thesis section 6.2, future work)
    "controllers": ("Controller", "lqr_controller", "lqg_controller", "pid_controller",
                    "sliding_mode_controller", "make_controller"),
    "closedloop": ("closed_loop", "SensorNoise", "simulate_closed_loop_batch"),
    "comparison": ("compare_controllers", "ControllerComparison"),
    "sampled": ("Sensors", "Actuator", "SampledController", "sampled_lqg", "sampled_pid",
                "sampled_smc", "patient_stability", "simulate_sampled_batch"),
}

#: Public submodules.
_MODULES: tuple[str, ...] = ("thesis", "model", "testing")

_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *_MODULES, "sensitivity", "SensitivityResult", *_WHERE]


def __getattr__(name):
    if name in _WHERE:
        value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    elif name in _MODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
