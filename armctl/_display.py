"""Display shared by the result objects: one HTML and one Markdown table renderer.

Every result class that prints a table with ``__str__`` renders the same rows
as HTML with ``_repr_html_`` by calling :func:`html_table`, so a result shows
as a table in Jupyter like a pandas object does.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence

__all__ = ["html_table", "markdown_table", "format_cell", "text_repr"]


def text_repr(obj) -> str:
    """``repr`` of a result object: its class name over its printed summary.

    What pandas and xarray do: a screenful that says what the object holds,
    not a dump of its arrays (those stay reachable as attributes).
    """
    return f"<{type(obj).__name__}>\n{obj}"


def format_cell(value, digits: int = 4) -> str:
    """Text of one table cell: floats to ``digits`` significant digits, others as ``str``.

    Non-finite floats print as ``inf``/``-inf``/``nan`` (never hidden), ``None`` as a dash.

    >>> format_cell(0.123456), format_cell(float("inf")), format_cell(None), format_cell("z1")
    ('0.1235', 'inf', '—', 'z1')
    """
    if value is None:
        return "—"
    if isinstance(value, bool):
        return str(value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{digits}g}"


def html_table(header: Sequence[str], rows: Iterable[Sequence], caption: str | None = None,
               digits: int = 4) -> str:
    """An HTML ``<table>`` with a header row, escaped cells and an optional caption.

    Parameters
    ----------
    header : sequence of str
        Column titles, units included (e.g. ``"ts [s]"``).
    rows : iterable of sequences
        Table rows; each cell goes through :func:`format_cell`.
    caption : str, optional
        Caption shown above the table.
    digits : int
        Significant digits of float cells.

    >>> t = html_table(["dof", "ts [s]"], [["z1", 0.0512345]], caption="<b>")
    >>> t.startswith("<table><caption>&lt;b&gt;</caption>"), "<td>0.05123</td>" in t
    (True, True)
    """
    parts = ["<table>"]
    if caption:
        parts.append(f"<caption>{html.escape(caption)}</caption>")
    parts.append("<thead><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
                 + "</tr></thead><tbody>")
    for row in rows:
        parts.append("<tr>" + "".join(f"<td>{html.escape(format_cell(c, digits))}</td>"
                                      for c in row) + "</tr>")
    parts.append("</tbody></table>")
    return "".join(parts)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A Markdown table of string cells, one line per row.

    >>> print(markdown_table(["dof", "ts [s]"], [["z1", "0.0512"]]))
    | dof | ts [s] |
    |---|---|
    | z1 | 0.0512 |
    """
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])
