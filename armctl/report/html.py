"""The report page: the view model of ``results.json`` and its Jinja2 rendering."""

from __future__ import annotations

import base64

from . import sections as _sections

__all__ = ["Cells", "fmt", "not_met_text", "report_context", "render"]


def _lookup(results, key):
    node = results
    for part in key.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def fmt(value, digits=4):
    """A number as the page shows it: 4 significant digits, "–" for None, yes/no."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value == 0.0:
            return "0"
        if 1e-3 <= abs(value) < 1e6:
            return f"{value:.{digits}g}"
        return f"{value:.{digits - 1}e}"
    return str(value)


def not_met_text(n: dict) -> str:
    """A summary number that fails a requirement (``summary.not_met``) as one line."""
    unit = "" if n["unit"] in ("", "-") else f" {n['unit']}"
    return f"{n['label']}: {fmt(n['value'])}{unit}"


class Cells:
    """Builds table cells whose numbers are looked up in the results dict.

    ``num(key)`` is a numeric cell showing ``results[key]`` (dotted JSON path)
    and carrying the path (``data-key``) and the exact value (``data-value``);
    ``num(key, scale=s)`` shows ``s·results[key]`` (a unit conversion, e.g.
    [rad] to [deg]) and carries ``s`` (``data-scale``);
    ``nums(base, keys)`` one per key under ``base``;
    ``text(s)`` is a text cell; ``fmt(value)`` formats a number like a cell.
    """

    def __init__(self, results):
        self.results = results

    def num(self, key, digits=4, fail=False, scale=1.0):
        value = _lookup(self.results, key)
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        shown = scale * value if number and scale != 1.0 else value
        cell = {"text": fmt(shown, digits), "key": key, "numeric": True, "fail": bool(fail)}
        if number:
            cell["value"] = repr(value)
            if scale != 1.0:
                cell["scale"] = repr(scale)
        return cell

    def nums(self, base, keys, digits=4):
        """``num(f"{base}.{key}")`` for each of ``keys``."""
        return [self.num(f"{base}.{k}", digits) for k in keys]

    @staticmethod
    def text(s):
        return {"text": str(s), "numeric": False, "fail": False}

    @staticmethod
    def fail(s):
        """A text cell that marks a failed requirement (its row is highlighted)."""
        return {"text": str(s), "numeric": False, "fail": True}

    fmt = staticmethod(fmt)


def report_context(results: dict, figures: dict) -> dict:
    """The template's view of ``results``: sections with tables, figures and flags.

    Parameters
    ----------
    results : dict
        The content of ``results.json``.
    figures : dict of str to (section, bytes)
        PNG data per figure name.

    Returns
    -------
    dict
        ``{"title", "generated", "sections", "flags", ...}`` for
        ``templates/report.html.j2``.
    """
    T = Cells(results)
    sections = []
    titles = {s.name: s.title for s in _sections.REGISTRY}
    for sec in _sections.REGISTRY:
        data = results.get(sec.name)
        own = data.get("flags") if isinstance(data, dict) else None
        if sec.name == "summary":  # the summary's "flags" collects every section's
            own = list((own or {}).get("summary", [])) + [
                {"status": "not met", "message": not_met_text(n)}
                for n in data.get("not_met", [])]
        view = {"id": sec.name, "title": sec.title, "text": sec.describe(data),
                "tables": [], "figures": [], "available": True,
                "flags": list(own) if isinstance(own, list) else []}
        if isinstance(data, dict) and data.get("available") is False:
            view["available"] = False
            view["reason"] = data.get("reason", "")
        elif data is not None:
            view["tables"] = sec.view(results, T)
            for fname, (fsec, png) in figures.items():
                if fsec == sec.name:
                    view["figures"].append({"name": fname, "file": f"figures/{fname}.png",
                                            "caption": sec.caption(fname, data),
                                            "data": base64.b64encode(png).decode("ascii")})
        sections.append(view)
    banner = [{"section": name, "title": titles.get(name, name), **f}
              for name, fl in results.get("summary", {}).get("flags", {}).items() for f in fl]
    prov = results["provenance"]
    dofs = list(results.get("units", {}).get("dofs", ()))
    arm = results.get("arm", "thesis")
    model = ("Five-degree-of-freedom arm model after the thesis" if arm == "thesis" else
             f"The {arm} arm model ({len(dofs)} DOFs: {', '.join(dofs)}), an extension of "
             "the model of the thesis")
    return {"title": "armctl report", "generated": prov["date"], "sections": sections,
            "model": model,
            "flags": banner, "params_label": prov["parameter_source"],
            "version": prov["versions"]["armctl"]}


def render(context: dict) -> str:
    """``templates/report.html.j2`` rendered with ``context``."""
    try:
        import jinja2
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError("armctl report needs Jinja2: pip install 'armctl[report]'") from exc
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("armctl", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    return env.get_template("report.html.j2").render(**context)
