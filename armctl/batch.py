"""Deprecated alias of :mod:`armctl.integrators` (the batched integrators).

``import armctl.batch`` keeps working for one release; new code imports
:mod:`armctl.integrators` (and ``DIVERGENCE_LIMITS`` for ``DEFAULT_BOUNDS``).
"""

from .integrators import (
    DIVERGENCE_LIMITS,
    BatchResult,
    batch_equilibrium,
    batch_jacobian,
    etd_phi_functions,
    etdrk4_coefficients,
    simulate_linear_batch,
    simulate_nonlinear_batch,
)

__all__ = [
    "BatchResult",
    "DEFAULT_BOUNDS",
    "DIVERGENCE_LIMITS",
    "batch_equilibrium",
    "batch_jacobian",
    "etd_phi_functions",
    "etdrk4_coefficients",
    "simulate_linear_batch",
    "simulate_nonlinear_batch",
]

#: Deprecated name of :data:`armctl.integrators.DIVERGENCE_LIMITS`.
DEFAULT_BOUNDS = DIVERGENCE_LIMITS
