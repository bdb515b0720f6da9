"""A run's options and hooks, passed whole from the command line down to each step.

:class:`RunOptions` says how a run goes (which controller, its settings, the time
limit of one controller step, faults to inject, re-planning and its attempts, which
alternative to run, what to write besides the report); :class:`RunHooks` holds the
caller's callbacks (progress, confirmation, clarification). Both are frozen: a run
reads them, never changes them. Every default lives here once
(:data:`DEFAULT_CONTROLLER`, from :mod:`dreamplan.control`, :data:`DEFAULT_STEP_TIMEOUT_S`, :data:`DEFAULT_ATTEMPTS`);
the command line, evaluation and data collection take theirs from these names.

Importing this module loads no heavy library (the command line's ``--help`` reads the
defaults from it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dreamplan.control import DEFAULT_CONTROLLER  # its home; exported here with a run's other defaults
from dreamplan.errors import DreamplanError

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.control.base import Controller
    from dreamplan.execution.episode import StepOutcome
    from dreamplan.execution.recovery import Attempt, NextPlan

__all__ = [
    "DEFAULT_CONTROLLER",
    "DEFAULT_STEP_TIMEOUT_S",
    "DEFAULT_ATTEMPTS",
    "DEFAULT_EVAL_EPISODES",
    "DEFAULT_EXPERT_CONTROLLER",
    "DEFAULT_EXPERT_NOISE",
    "DEFAULT_SHARD_SIZE",
    "DEFAULT_LOOKS",
    "DEFAULT_TASKS",
    "RunOptions",
    "RunHooks",
    "check_step_timeout",
]

DEFAULT_STEP_TIMEOUT_S = 60.0  #: wall time one controller step may take by default [s]
DEFAULT_ATTEMPTS = 3  #: attempts at a plan before a run gives up (the first one included)
DEFAULT_EVAL_EPISODES = 100  #: episodes per evaluation condition (as the published tables)
# the collection of demonstrations (``dreamplan collect``, :class:`dreamplan.execution.collect.CollectConfig`)
DEFAULT_EXPERT_CONTROLLER = "servo"  #: the controller the expert drives
DEFAULT_EXPERT_NOISE = 1.25  #: the expert's noise: ~73 % expert success on seeds 2000-2099 (published expert: 47 %)
DEFAULT_SHARD_SIZE = 20  #: episodes per shard file
DEFAULT_LOOKS = "mixed"  #: a quarter of the scenes in the default look, the rest drawn from the training envelope
DEFAULT_TASKS = "single"  #: one placement per episode, every block on the table


def check_step_timeout(seconds: float | None) -> float | None:
    """``seconds`` if it is a valid step time limit [s] (None: no limit), else a one-line error."""
    if seconds is not None and not (isinstance(seconds, (int, float)) and 0 < seconds < float("inf")):
        raise DreamplanError(f"--step-timeout must be a positive number of seconds, got {seconds!r}")
    return seconds


@dataclass(frozen=True)
class RunOptions:
    """How a run goes; every field has the default a user gets without the flag.

    controller: a registered controller's name (``--controller``); controller_options:
    settings passed to its constructor (``--controller-option``); step_timeout_s: wall
    time one call of the controller may take [s] (None: no limit); faults: names from
    :data:`dreamplan.sim.faults.FAULTS` to inject (simulation only); replan: re-plan
    after a failed step (closed-loop recovery); max_attempts: attempts at a plan in all
    (the first included); choose: the alternative (1-based) of the verdict to run,
    None: the verdict decides; video: also write the episode (and the imagined plan) as
    a GIF; settle: let physics settle the scene before the run; force: take over a
    non-empty output directory dreamplan did not make; scene_problems: reasons the
    caller already knows why the scene looks unfamiliar (the first observation is
    checked in any case); robot: the robot in a seeded scene (``--robot``: a registered
    name or a robot TOML path; None: the capsule arm, or the robot a scene file names).
    """

    controller: str = DEFAULT_CONTROLLER
    controller_options: Mapping[str, Any] = field(default_factory=dict)
    step_timeout_s: float | None = DEFAULT_STEP_TIMEOUT_S
    faults: tuple[str, ...] = ()
    replan: bool = True
    max_attempts: int = DEFAULT_ATTEMPTS
    choose: int | None = None
    video: bool = False
    settle: bool = False
    force: bool = False
    scene_problems: tuple[str, ...] = ()
    robot: str | None = None

    def validated(self) -> RunOptions:
        """These options with the fault names checked and put in order; raises
        :class:`~dreamplan.errors.DreamplanError` naming the first bad value."""
        from dataclasses import replace

        from dreamplan.sim.faults import parse_faults  # lazy: this module stays light for --help (module docstring)

        check_step_timeout(self.step_timeout_s)
        if self.max_attempts < 1:
            raise DreamplanError(f"the number of attempts must be at least 1, got {self.max_attempts}")
        if self.choose is not None and self.choose < 1:
            raise DreamplanError(f"--choose takes the number of an alternative, from 1; got {self.choose}")
        return replace(self, faults=parse_faults(self.faults))

    def create_controller(self) -> Controller:
        """A new instance of the controller, built with ``controller_options``."""
        from dreamplan.control.registry import create  # lazy: this module stays light for --help (module docstring)

        return create(self.controller, **dict(self.controller_options))


@dataclass(frozen=True)
class RunHooks:
    """The caller's callbacks; each None by default (nothing is called).

    on_step(k, outcome): after each executed step, k counting across attempts and
    placements; on_attempt(attempt, next): after each attempt, with what runs next
    (None when the run ends); confirm(plan_doc, out_dir): True to execute the imagined
    plan, False to decline it; clarify(plan_doc, out_dir): the alternative (1-based) to
    run when the verdict is ambiguous or unfamiliar, None for none.
    """

    on_step: Callable[[int, StepOutcome], None] | None = None
    on_attempt: Callable[[Attempt, NextPlan | None], None] | None = None
    confirm: Callable[[dict[str, Any], Path], bool] | None = None
    clarify: Callable[[dict[str, Any], Path], int | None] | None = None
