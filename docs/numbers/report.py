"""Generated blocks of docs/reliability.md: the exit statuses and the report's flags.

Both come from the code (``armctl.cli.EXIT_CODES``, ``armctl.report.FLAG_STATUSES``), so
the page cannot disagree with what ``armctl`` does.
"""

from __future__ import annotations


def exit_codes() -> str:
    from armctl import cli

    names = {getattr(cli, n): n for n in dir(cli) if n.startswith("EXIT_") and n != "EXIT_CODES"}
    lines = ["| code | constant (`armctl.cli`) | meaning |", "|---:|---|---|"]
    for code, meaning in cli.EXIT_CODES.items():
        lines.append(f"| {code} | `{names[code]}` | {meaning} |")
    return "\n".join(lines)


def report_flags() -> str:
    from armctl.report import FLAG_STATUSES

    exits = {s: ("5 (`EXIT_INCOMPLETE`)" if s == "failed" else "4 (`EXIT_UNSTABLE`)")
             for s in FLAG_STATUSES}
    lines = ["| flag status | `armctl report` exits |", "|---|---|"]
    lines += [f"| `{s}` | {exits[s]} |" for s in FLAG_STATUSES]
    return "\n".join(lines)


def readme_exit_codes() -> str:
    from armctl import cli

    return "; ".join(f"{code} {meaning.split(' (')[0]}" for code, meaning in
                     cli.EXIT_CODES.items()) + "."


BLOCKS = {"reliability.exit_codes": exit_codes, "reliability.report_flags": report_flags,
          "readme.exit_codes": readme_exit_codes}
