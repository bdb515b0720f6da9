"""The one exception hierarchy dreamplan raises at its users.

Every error a user can cause derives from :class:`DreamplanError`; the CLI catches
that type once, prints its message as one line on stderr and exits with
:attr:`DreamplanError.exit_code` (2: bad input). Messages name what was wrong and
what would be valid.

Exit codes of the commands that execute plans: 0 the task succeeded,
:data:`EXIT_TASK_FAILED` (1) it failed, :data:`EXIT_BAD_INPUT` (2) bad input, nothing
ran, :data:`EXIT_NEEDS_CLARIFICATION` (3) the verdict on the instruction was not
``ok`` (ambiguous, impossible, unsupported, unknown words, unfamiliar scene) and no
alternative was chosen, or the person declined the plan at the prompt
(``"declined": true``): nothing moved, plan.json and report.json say why,
:data:`EXIT_CONTROLLER_ERROR` (4) the controller plugin raised, returned an
invalid result or exceeded the per-step time limit (the report is still written).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = [
    "EXIT_TASK_FAILED",
    "EXIT_BAD_INPUT",
    "EXIT_CONTROLLER_ERROR",
    "EXIT_NEEDS_CLARIFICATION",
    "DreamplanError",
    "UnknownNameError",
    "SceneError",
    "OutputError",
    "PluginError",
    "ControllerOptionError",
    "MissingDependencyError",
    "suggest",
]


EXIT_TASK_FAILED = 1  #: the run finished but the block did not end on its target
EXIT_BAD_INPUT = 2  #: a DreamplanError: bad input, nothing was executed
#: the verdict was not ok and no alternative was chosen, or the plan was declined; nothing moved
EXIT_NEEDS_CLARIFICATION = 3
EXIT_CONTROLLER_ERROR = 4  #: the controller raised, returned garbage or hung; report.json is written


class DreamplanError(Exception):
    """Root of every error dreamplan reports to a user (exit code 2: bad input)."""

    exit_code: int = 2


def suggest(name: str, valid: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest valid name, or ``""``."""
    valid = list(valid)
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.5)
    if not close and name:
        close = [v for v in valid if v.startswith(name) or name in v][:1]
    return f" (did you mean {close[0]!r}?)" if close else ""


class UnknownNameError(DreamplanError, KeyError):
    """A name (colour, controller, verb) that is not one of the valid choices."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        valid = sorted(valid)
        self.kind, self.name, self.valid = kind, name, valid
        super().__init__(f"unknown {kind} {name!r}{suggest(name, valid)}; valid: {', '.join(valid)}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0])


class SceneError(DreamplanError):
    """A scene file that cannot be read or lacks what dreamplan needs."""


class OutputError(DreamplanError):
    """An output location that cannot be written, or would overwrite earlier work."""


class PluginError(DreamplanError):
    """A controller plugin that fails to load or does not satisfy the interface."""


class ControllerOptionError(DreamplanError):
    """A ``--controller-option`` that is malformed or not a setting of the chosen controller."""


class MissingDependencyError(DreamplanError):
    """An optional dependency that is not installed; the message names the extra."""
