"""Deprecated alias of :mod:`armctl.response` (renamed: it holds the free response).

``armctl.steps`` stays importable for one release; new code imports from
:mod:`armctl.response` (``free_response``, ``step_table``, ``StepTable``,
``StepRow``) and :mod:`armctl.linear` (``modal_free_response``). Importing
it emits a ``DeprecationWarning``; ``import armctl`` does not import it.
"""

import warnings

from ._validate import MODELS
from .linear import modal_free_response
from .response import (
    DEFAULT_SAMPLES,
    StepRow,
    StepTable,
    free_response,
    step_table,
)

__all__ = ["MODELS", "DEFAULT_SAMPLES", "StepRow", "StepTable", "free_response",
           "modal_free_response", "step_table"]

warnings.warn("armctl.steps is deprecated; import from armctl.response (free_response, "
              "step_table, StepTable, StepRow) and armctl.linear (modal_free_response)",
              DeprecationWarning, stacklevel=2)
