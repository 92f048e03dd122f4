"""Generated numbers of docs/requirements.md and docs/testing.md."""

from __future__ import annotations

import armctl


def testing_failure() -> str:
    c = armctl.check(armctl.ArmParameters.thesis(), armctl.THESIS_REQUIREMENTS)
    return "```text\nAssertionError: " + c.failure_text() + "\n```"


def thesis_check() -> str:
    c = armctl.check(armctl.ArmParameters.thesis(), armctl.THESIS_REQUIREMENTS)
    return "```text\n" + str(c) + "\n```"


BLOCKS = {
    "testing.failure": testing_failure,
    "requirements.thesis_check": thesis_check,
}
