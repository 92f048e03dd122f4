"""The printing shared by bench_cli.py and bench_report.py: JSON, or text lines and the load."""

from __future__ import annotations

import json


def emit(result: dict, as_json: bool, lines) -> int:
    """Print ``result`` as JSON, or ``lines`` then the load average line; returns 0.

    ``result`` holds ``load_before``, ``load_after`` (``os.getloadavg()``) and ``cpu_count``.
    """
    if as_json:
        print(json.dumps(result, indent=2))
        return 0
    for line in lines:
        print(line)
    print(f"load average {result['load_before'][0]:.2f} before, "
          f"{result['load_after'][0]:.2f} after, {result['cpu_count']} CPUs")
    return 0
