"""Deprecated alias of :mod:`armctl.integrators` (the batched integrators).

``import armctl.batch`` keeps working for one release and emits a
``DeprecationWarning``; new code imports :mod:`armctl.integrators` (and
``DIVERGENCE_LIMITS`` for ``DEFAULT_BOUNDS``). ``import armctl`` does not import it.
"""

import warnings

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
    "DIVERGENCE_LIMITS",
    "batch_equilibrium",
    "batch_jacobian",
    "etd_phi_functions",
    "etdrk4_coefficients",
    "simulate_linear_batch",
    "simulate_nonlinear_batch",
]

warnings.warn("armctl.batch is deprecated; import from armctl.integrators",
              DeprecationWarning, stacklevel=2)



def __getattr__(name):
    if name == "DEFAULT_BOUNDS":   # deprecated name of DIVERGENCE_LIMITS (one release)
        warnings.warn("armctl.batch.DEFAULT_BOUNDS is deprecated; use "
                      "armctl.integrators.DIVERGENCE_LIMITS", DeprecationWarning, stacklevel=2)
        return DIVERGENCE_LIMITS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
