"""armctl: analysis and control of a five-degree-of-freedom human arm model.

The model and method follow the master's thesis "Optimal Design and Control
of an Upper-Limb Exoskeleton" (chapters 3-5).
"""

__version__ = "0.1.0"

# -- the thesis's published data (Tables 5.2, 5.3, knots, limits, errata) -----
from . import thesis

# -- arm models: descriptions, the registry, parameters -----------------------
from .arms import ARM_MODELS, arm_model
from .description import ArmDescription, ArmModel
from .params import DESIGN_PARAMETERS, PARAMETER_DESCRIPTIONS, PARAMETER_UNITS, ArmParameters

# -- the model: eq. (3.50) matrices, equilibria, linear and nonlinear systems -
from . import model
from .model import (
    DOFS,
    STATES,
    damping_matrix,
    equilibrium,
    input_matrix,
    load_vector,
    mass_matrix,
    stiffness_matrix,
)
from .linear import linear_matrices, linear_system
from .nonlinear import EquilibriumError, nonlinear_equilibrium, nonlinear_system

# -- step metrics, Table 5.3 and the design optimisation ------------------------
from .metrics import NotSettledWarning, StepMetrics, step_metrics, system_step_metrics
from .response import StepRow, StepTable, free_response, step_table
from .optimize import (
    OptimizationHistory,
    OptimizationResult,
    design_bounds,
    evaluate_design,
    optimize_parameters,
    random_start,
)

# -- requirements as objects, their checks and the Monte Carlo yield -----------
from .requirements import (
    THESIS_MC_REQUIREMENTS,
    THESIS_REQUIREMENTS,
    FinalError,
    Overshoot,
    PassRate,
    PeakTorque,
    RequirementCheck,
    RequirementSet,
    SettlingTime,
    check,
    pass_rate,
)
from . import testing
from .sensitivity import SensitivityResult, sensitivity

# -- frequency response, modes, linear versus nonlinear, the report -------------
from .frequency import ModalTable, Mode, Transmissibility, modal_table, transmissibility
from .compare import ModelComparison, compare_models
from .report import Report, build_report

# -- reference trajectories, feedforward torque and tracking -------------------
from .trajectory import (
    ExponentialReference,
    FitError,
    ReferenceBatch,
    ReferenceStates,
    ReferenceTrajectories,
    reference_batch,
    reference_trajectories,
)
from .feedforward import FeedforwardTorque, TorqueLimitError, feedforward_torque
from .tracking import (
    SimulationError,
    TrackingResult,
    UnstableSystemError,
    UnstableSystemWarning,
    track,
)

# -- Monte Carlo over random patients -------------------------------------------
from .patients import PatientSample, sample_patients
from .integrators import BatchResult, simulate_linear_batch, simulate_nonlinear_batch
from .montecarlo import MonteCarloResult, MonteCarloSummary, monte_carlo

# -- feedback control (thesis section 6.2, future work) ---------------------------
from .controllers import (
    Controller,
    lqg_controller,
    lqr_controller,
    make_controller,
    pid_controller,
    sliding_mode_controller,
)
from .closedloop import SensorNoise, closed_loop, simulate_closed_loop_batch
from .comparison import ControllerComparison, compare_controllers

__all__ = [
    "__version__",
    # thesis data
    "thesis",
    # parameters
    "arm_model", "ARM_MODELS", "ArmModel", "ArmDescription",
    "ArmParameters", "DESIGN_PARAMETERS", "PARAMETER_UNITS", "PARAMETER_DESCRIPTIONS",
    # model
    "model", "DOFS", "STATES", "mass_matrix", "damping_matrix", "stiffness_matrix", "load_vector",
    "input_matrix", "equilibrium", "linear_matrices", "linear_system", "nonlinear_system",
    "nonlinear_equilibrium", "EquilibriumError",
    # step metrics and optimisation
    "StepMetrics", "step_metrics", "StepRow", "StepTable", "free_response", "step_table",
    "NotSettledWarning", "system_step_metrics",
    "OptimizationHistory", "OptimizationResult", "design_bounds", "evaluate_design",
    "optimize_parameters", "random_start",
    # requirements
    "SettlingTime", "Overshoot", "PeakTorque", "FinalError", "RequirementSet",
    "RequirementCheck", "PassRate", "THESIS_REQUIREMENTS", "THESIS_MC_REQUIREMENTS", "check",
    "pass_rate", "testing", "sensitivity", "SensitivityResult",
    # frequency response
    "transmissibility", "Transmissibility", "modal_table", "ModalTable", "Mode",
    # linear versus nonlinear
    "compare_models", "ModelComparison",
    # the report
    "build_report", "Report",
    # reference trajectories, feedforward and tracking
    "ExponentialReference", "ReferenceTrajectories", "ReferenceBatch", "ReferenceStates",
    "FitError",
    "reference_trajectories", "reference_batch", "FeedforwardTorque", "TorqueLimitError",
    "feedforward_torque", "TrackingResult", "SimulationError", "UnstableSystemError",
    "UnstableSystemWarning", "track",
    # Monte Carlo
    "sample_patients", "PatientSample", "simulate_nonlinear_batch", "simulate_linear_batch",
    "BatchResult", "monte_carlo", "MonteCarloResult", "MonteCarloSummary",
    # feedback control
    "Controller", "lqr_controller", "lqg_controller", "pid_controller",
    "sliding_mode_controller", "make_controller", "closed_loop", "SensorNoise",
    "simulate_closed_loop_batch", "compare_controllers", "ControllerComparison",
]
