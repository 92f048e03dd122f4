"""The armctl report: one self-contained HTML page, its figures and a JSON file.

:func:`build_report` runs every analysis of the package on one parameter set
-- parameters (Table 5.2), modes, the Table 5.3 step metrics beside the
thesis's (:data:`armctl.thesis.TABLE_5_3`), transmissibility Bode plots,
reference trajectories and feedforward torque, tracking, linear versus
nonlinear, and the Monte Carlo -- and writes

* ``DIR/report.html`` -- self-contained (figures embedded as base64 PNG), opens
  offline; rendered with Jinja2 from ``armctl/templates/report.html.j2``;
* ``DIR/figures/*.png`` -- the same figures as files;
* ``DIR/results.json`` -- every number shown, with units, flags and provenance.

Every number in an HTML table is taken from the results dictionary written to
``results.json`` (the cell carries its JSON path in ``data-key`` and the exact
value in ``data-value``). The directory is assembled in a temporary sibling
and swapped in atomically (:func:`armctl._io.atomic_dir`), so a reader sees the
complete old or the complete new report, never a half-written one.

An unstable arm (a pole of the linear model in the right half-plane), a
response that did not settle or diverged patients are flagged: a banner at the
top of the page, a flag in each affected section, ``Report.status ==
"unstable"`` and a non-zero exit of ``armctl report``.

Package layout
--------------
:mod:`armctl.report.sections`
    The :class:`Section` records, one per section, in :data:`REGISTRY`.
    **Adding a section is adding one record there**; its docstring shows how.
:mod:`armctl.report.build`
    :func:`build_report`: validation, scheduling (a second process and this
    one take the sections from the two ends of one queue), the summary and
    flags, provenance, rendering and the directory swap.
:mod:`armctl.report.html`
    The page's view model (:func:`report_context`) and the Jinja2 rendering.
"""

from __future__ import annotations

from .build import Report, build_report
from .html import report_context
from .sections import (
    FLAG_STATUSES,
    REGISTRY,
    SECTIONS,
    Headline,
    ReportContext,
    Section,
    flag,
    section,
)

__all__ = ["FLAG_STATUSES", "REGISTRY", "SECTIONS", "Headline", "Report", "ReportContext",
           "Section", "build_report", "flag", "report_context", "section"]
