"""Closed-loop recovery: check every step, re-plan after a failed one.

When the step monitor (:mod:`dreamplan.perception.monitor`) finds that a step did not
do what its subgoal says, the planner imagines a new plan from the current
observation, with the instruction and the first observation (what was asked is still
what the person asked). The subgoal decoder was trained on demonstrations, which hold
no failures: from a scene after a fault its plan is often a sensible continuation
("grasp red, lift, move, release" when a grasp slipped at the block) but sometimes
not (asked right after a drop it said "move" with an empty hand, the fingers being
closed). So the new plan is accepted only when

- it continues the plan the person confirmed: after dropping repeats of its last
  step (the decoder pads a plan that ends early with more ``release``), it is a
  suffix of that plan, so it stacks the same block on the same block; and
- it agrees with what the monitor saw: with the block not in the hand it must
  start by going to the block (``align``, or ``grasp`` with the gripper open); with
  the block in the hand it must go on carrying it (``lift``, ``move``, ``release``).

Otherwise the placement is tried again: from ``align`` with an empty hand (after
opening it and returning to the start pose), from ``move`` with the block in it.
Either way every goal is computed just before its step: by the actor from the
current observation in the first attempt, from where the camera sees the blocks in
a new one (:class:`RetryGoals`). A block to pick that the camera no longer sees is
not grasped for again: the run stops and says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np

from dreamplan.control.base import FailureKind, open_gripper
from dreamplan.errors import DreamplanError
from dreamplan.execution.episode import (
    EpisodeResult,
    EpisodeSetup,
    as_position,
    as_quaternion,
    execute_goal,
    execute_plan,
    retreat,
)
from dreamplan.execution.options import RunHooks, RunOptions
from dreamplan.geometry import quat_from_yaw_top_down, yaw_of_quat
from dreamplan.perception.blocks import locate_blocks
from dreamplan.perception.grasp import checked_grasp, choose_grasp, stacked_grasp
from dreamplan.perception.monitor import LIFTED_Z_M, OPEN_OPENING, StepCheck, StepMonitor, holds_block, replaces
from dreamplan.perception.placing import checked_placement, held_offset
from dreamplan.tasks import BLOCK_SIZE, HOVER_HEIGHT, LIFT_HEIGHT, RELEASE_CLEARANCE, SUCCESS_XY_M, PoseGoal, Subgoal

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.control.base import Controller
    from dreamplan.execution.episode import StepOutcome
    from dreamplan.planner.planner import Planner
    from dreamplan.sim.camera import CameraModel, Observation
    from dreamplan.sim.faults import FaultInjector
    from dreamplan.perception.blocks import BlockSighting
    from dreamplan.perception.grasp import GraspChoice
    from dreamplan.sim.simulator import Sim
    from dreamplan.tasks import Goal

__all__ = [
    "TARGET_VIEW_RATIO",
    "PUT_BACK_CLEAR_M",
    "NextPlan",
    "Attempt",
    "RecoveredEpisode",
    "ClosedLoop",
    "PlacementStart",
    "NoteKind",
    "RunNote",
    "PlannerLoop",
    "PutBack",
    "RetryGoals",
    "next_plan",
    "trim_repeats",
    "execute_with_recovery",
    "start_pose",
]
TARGET_VIEW_RATIO = 0.9  #: a later view of a target is used unless it shows fewer pixels than this times the first


@dataclass(frozen=True)
class NextPlan:
    """The subgoals to run next, and how they were chosen: ``"re-planned"`` (the
    planner's new plan was accepted) or ``"retry"`` (the placement again from the
    start), with a reason a person can read."""

    subgoals: tuple[Subgoal, ...]
    source: str
    reason: str


def trim_repeats(subgoals: list[Subgoal]) -> list[Subgoal]:
    """``subgoals`` without repeats of the last one at its end."""
    out = list(subgoals)
    while len(out) > 1 and out[-1] == out[-2]:
        out.pop()
    return out


def next_plan(
    confirmed: list[Subgoal], replanned: list[Subgoal], *, hand_empty: bool, gripper_open: bool = True
) -> NextPlan:
    """What to run after a failed step.

    confirmed: the plan the run started with (what the person accepted).
    replanned: the planner's plan from the current observation.
    hand_empty: the monitor saw no block in the hand. gripper_open: the fingers are
    open (a grasp straight away needs them open; otherwise the plan must start with
    ``align``, which approaches from above).
    """
    new, confirmed = trim_repeats(replanned), trim_repeats(list(confirmed))
    k = len(new)
    is_suffix = 0 < k <= len(confirmed) and list(confirmed[-k:]) == new
    first = new[0].verb if new else ""
    if hand_empty:
        fits_hand = first == "align" or (first == "grasp" and gripper_open)
    else:  # a block is held: go on carrying it, never open the hand to start over
        fits_hand = first in ("lift", "move", "release")
    if is_suffix and fits_hand:
        return NextPlan(
            tuple(new), "re-planned", f"the planner's new plan continues the confirmed plan from '{new[0]}'"
        )
    if not is_suffix:
        why = "it does not continue the confirmed plan"
    elif hand_empty:
        why = f"it starts with '{new[0]}' although no block is in the hand" + (
            "" if first != "grasp" else " and the gripper is closed"
        )
    else:
        why = f"it starts with '{new[0]}' although a block is in the hand"
    if not hand_empty:
        carry = [i for i, sg in enumerate(confirmed) if sg.verb in ("move", "release")]
        rest = tuple(confirmed[carry[0] :]) if carry else tuple(confirmed)
        return NextPlan(
            rest, "retry", f"the planner's new plan was not used ({why}); carrying the block on from '{rest[0]}'"
        )
    return NextPlan(
        tuple(confirmed), "retry", f"the planner's new plan was not used ({why}); trying the whole placement again"
    )


@dataclass(frozen=True)
class Attempt:
    """One attempt at the plan: its number (1-based), the subgoals it ran, how they
    were chosen (``"plan"`` for the first, then ``"re-planned"`` or ``"retry"``) and
    why, the episode it produced and the monitor's verdict after each executed step."""

    number: int
    subgoals: tuple[Subgoal, ...]
    source: str
    reason: str
    episode: "EpisodeResult"
    checks: tuple[dict, ...]

    @property
    def failed_step(self) -> "StepOutcome | None":
        return next((s for s in self.episode.steps if not s.ok), None)

    def as_dict(self, first_step: int) -> dict:
        """JSON-ready; ``first_step``: the run-wide number (1-based) of its first step."""
        bad = self.failed_step
        return {
            "attempt": self.number,
            "source": self.source,
            "reason": self.reason,
            "plan": [s.as_dict() for s in self.subgoals],
            "steps": list(range(first_step, first_step + len(self.episode.steps))),
            "checks": list(self.checks),
            "failed": None
            if bad is None
            else {"subgoal": str(bad.subgoal), "failure": bad.failure.value, "message": bad.message},
        }


class NoteKind(str, Enum):
    """What a :class:`RunNote` says, for code that decides from it."""

    #: the last placement, looked at again with the hand risen, is off the task's limit (no attempt was left)
    SEEN_WITH_HAND_RISEN = "seen_with_hand_risen"
    #: a step failed, but the camera then saw the task done, so the rest of the plan was not run
    DONE_EARLY = "done_early"
    #: a fault that was asked for never found its moment in the run
    FAULT_NOT_APPLIED = "fault_not_applied"
    #: why a run whose steps all went through failed
    WHY_FAILED = "why_failed"
    #: a task's later placements were planned when they started (the imagined plan did not carry them out)
    PLANNED_AT_START = "planned_at_start"


@dataclass(frozen=True)
class RunNote:
    """Something a person should know about a run besides its steps: its ``kind``
    (:class:`NoteKind`, what code decides from) and its ``text`` (what the report says)."""

    kind: NoteKind
    text: str

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class RecoveredEpisode:
    """Every attempt of one run, the faults that were injected, and the run as one
    :class:`~dreamplan.execution.episode.EpisodeResult` (all executed steps in order;
    blocks before the first attempt and after the last; the placement metric at the
    end). ``stopped``: why the run gave up (None when its last attempt went through)."""

    attempts: tuple[Attempt, ...]
    faults: tuple[dict, ...]
    episode: "EpisodeResult"
    stopped: str | None
    controller_error: str | None = None  #: the controller raised, misbehaved or hung (in a step or between attempts)
    notes: tuple[RunNote, ...] = ()  #: what a person should know besides (a run that ended early, and why)

    def step_checks(self) -> list[dict]:
        """The monitor's verdict right after each executed step, in order (one per step
        of ``episode.steps``; not the second look at a placement with the hand risen)."""
        return [c for a in self.attempts for c in a.checks if not c.get("hand_away")]

    def attempts_dicts(self) -> list[dict]:
        out, k = [], 1
        for a in self.attempts:
            out.append(a.as_dict(k))
            k += len(a.episode.steps)
        return out


class PlannerLoop:
    """The learned planner closed around one run: the ``goal_for`` and ``replan`` that
    :func:`execute_with_recovery` takes.

    Each attempt has its own first observation, as an episode has: the one the run
    began with, then the one taken when the planner plans again (the actor's goals are
    computed from it and the current observation). The blocks the person named are
    always looked up in ``obs0``, the scene the instruction was given in. ``subgoals``:
    the plan to run again instead of asking the planner (the true plan of the
    evaluation's gt-action condition).
    """

    def __init__(
        self,
        planner: "Planner",
        sim: "Sim",
        instruction: str | None,
        obs0: "Observation",
        subgoals: list[Subgoal] | None = None,
    ) -> None:
        self.planner, self.sim, self.instruction, self.obs0 = planner, sim, instruction, obs0
        self.subgoals = subgoals
        self.start = obs0  #: the first observation of the current attempt

    def observe(self) -> "Observation":
        return self.sim.observe(self.planner.size)

    def goal_for(self, sg: Subgoal) -> "PoseGoal":
        """The actor's goal for ``sg`` from this attempt's first and the current observation."""
        return self.planner.goal_for(self.start, self.observe(), sg)

    def replan(self) -> list[Subgoal]:
        """A new attempt starts from what the camera sees now; its plan."""
        self.start = self.observe()
        if self.subgoals is not None:
            return list(self.subgoals)
        assert self.instruction is not None, "a PlannerLoop without subgoals plans from its instruction"
        return [
            st.subgoal
            for st in self.planner.imagine(
                self.start, self.instruction, obs0=self.obs0, restart=True, images=False
            ).steps
        ]


class RetryGoals:
    """The goals of a new attempt (after a failed one), from what the camera sees.

    The actor was trained on scenes whose blocks lie at least 8.5 cm apart and never
    move before they are grasped; a block that was dropped or pushed may lie a few
    centimetres from another one, where its goals are off by 1-2 cm and a grasp across
    the faces the actor chose can put a finger into the neighbour. So in a new
    attempt the goals keep only the actor's gripper command (and its orientation while
    carrying), and take the rest from the camera, as the true goals are defined
    (:func:`dreamplan.tasks.true_pose_goals`):

    - ``align`` (``grasp`` when the attempt starts there): the block's centre and
      yaw located in the current observation, the arm away from it; of the two yaws
      that grasp a cube, the one whose open fingers keep clear of the other blocks
      (:func:`dreamplan.perception.grasp.choose_grasp`), the other one after a grasp
      that collided or was out of reach, one not tried yet (``failed``: the (yaw [rad],
      opening) of those grasps). ``align`` hovers ``HOVER_HEIGHT`` above the centre;
      ``grasp`` goes to it; ``lift`` raises it by ``LIFT_HEIGHT``;
    - ``move`` and ``release``: above the target where the monitor last saw it whole
      (after ``align`` or ``lift``, see :class:`~dreamplan.perception.monitor.StepMonitor`),
      or where the attempt's first view saw it when that view shows clearly more of it
      (``TARGET_VIEW_RATIO``), ``HOVER_HEIGHT`` above its top and then just on it (a
      target moved since is seen anew: the monitor replaces a sighting that moved,
      and an attempt with the block in the hand looks again from the start pose first).

    Every goal falls back on the actor's when the block is not seen.
    """

    def __init__(
        self, camera: "CameraModel", last_seen: "dict[str, BlockSighting]", failed: tuple[tuple[float, float], ...] = ()
    ) -> None:
        self.camera, self.last_seen, self.failed = camera, last_seen, failed
        self.first_seen: "dict[str, BlockSighting | None] | None" = None  #: blocks in the attempt's first view
        self.grasp: "GraspChoice | None" = None  #: chosen at the attempt's first approach to the block
        #: the orientation of the move, kept for release
        self.carry_quat: tuple[float, float, float, float] | None = None

    def goal(self, sg: Subgoal, actor: "PoseGoal", obs: "Observation") -> "PoseGoal":
        """The goal for ``sg`` in a new attempt; ``actor``: the actor's goal, ``obs``: the
        current observation."""
        verb = sg.verb
        if self.first_seen is None:
            self.first_seen = locate_blocks(obs, self.camera)
        if verb in ("align", "grasp") and (self.grasp is None or verb == "align") and sg.to_obj:
            hint = yaw_of_quat(np.asarray(actor.quaternion, float))
            self.grasp = choose_grasp(obs, self.camera, sg.to_obj, yaw_hint=hint, exclude=self.failed)
        if verb in ("align", "grasp", "lift"):
            if self.grasp is None:
                return actor
            x, y, z = (float(v) for v in self.grasp.position)
            z += {"align": HOVER_HEIGHT, "grasp": 0.0, "lift": LIFT_HEIGHT}[verb]
            quat = as_quaternion(quat_from_yaw_top_down(self.grasp.yaw))
            # approach with the fingers opened as far as the neighbours leave room for
            gripper = min(actor.gripper, self.grasp.opening) if verb == "align" else actor.gripper
            return PoseGoal((x, y, z), quat, gripper)
        if verb in ("move", "release") and sg.to_obj:
            target = self._target(sg.to_obj)
            if target is None:
                return actor
            if verb == "move" or self.carry_quat is None:
                self.carry_quat = as_quaternion(actor.quaternion)
            x, y, z = (float(v) for v in target.position)
            z += BLOCK_SIZE + RELEASE_CLEARANCE + (HOVER_HEIGHT if verb == "move" else 0.0)
            return PoseGoal((x, y, z), self.carry_quat, actor.gripper)
        return actor

    def _target(self, colour: str) -> "BlockSighting | None":
        """Where to place on ``colour``: where the monitor last saw it whole, unless the
        attempt's first view shows more of it (a view after ``lift`` may have the arm
        or the held block hide part of a target close by, which shifts its centre)."""
        later = self.last_seen.get(colour)
        first = (self.first_seen or {}).get(colour)
        if later is None or (first is not None and first.pixels > later.pixels / TARGET_VIEW_RATIO):
            return first if first is not None else later
        return later


def start_pose(sim: "Sim") -> "PoseGoal":
    """The gripper's pose now, open: where a run (or a task) starts, out of the camera's way."""
    pos, quat = sim.grip_pose()
    return PoseGoal(as_position(pos), as_quaternion(quat), 1.0)


def _to_task_limit(check: "StepCheck", release: Subgoal) -> "StepCheck":
    """A release's ``check`` held to the task's own limit (``SUCCESS_XY_M``): failed when
    the offset it measured is larger (the monitor alone allows ``ON_XY_M`` right after
    a release, the fingers hiding part of the block)."""
    off = check.measured.get("offset_xy_m")
    if check.ok and off is not None and off > SUCCESS_XY_M:
        return StepCheck(
            False,
            f"{release.with_obj} stands {off * 100:.1f} cm from the centre of {release.to_obj} "
            f"(limit {SUCCESS_XY_M * 100:.1f} cm)",
            check.measured,
        )
    return check


PUT_BACK_CLEAR_M = 0.06  #: the start spot of a block is free when no other block is seen this close [m]


@dataclass(frozen=True)
class PutBack:
    """A held ``block`` to put down where the camera saw it before the run (``origin``,
    None: not seen), with the camera's calibration, the current observation
    (``observe()``) and the controller's step time limit [s]."""

    block: str
    origin: "BlockSighting | None"
    camera: "CameraModel"
    observe: Callable[[], "Observation"]
    step_timeout_s: float | None


def _put_back(
    sim: "Sim", controller: "Controller", job: PutBack, seen_now: "dict[str, BlockSighting | None]", trusted: bool
) -> str:
    """Put the held block down where it started when that spot is free, rise, and look
    whether it stands there; what was done, for the person. ``seen_now``: the blocks
    located in the current observation; ``trusted``: the controller did not misbehave
    (else it is not used again and the block stays held)."""
    block, still = job.block, f"{job.block} is still held in the gripper"
    if not trusted:
        return f"{still} (the controller misbehaved, so it was not used to put it down)"
    if job.origin is None:
        return f"{still} (where it started was not seen, so it was not put down)"
    x, y = (float(v) for v in job.origin.position[:2])

    def near(colour: str, s: "BlockSighting | None") -> bool:
        return s is not None and float(np.hypot(s.position[0] - x, s.position[1] - y)) < PUT_BACK_CLEAR_M

    taken = [c for c, s in seen_now.items() if c != block and near(c, s)]
    if taken:
        return f"{still} (where it started is taken by {' and '.join(taken)}, so it was not put down)"
    q = start_pose(sim).quaternion
    for g in (
        PoseGoal((x, y, BLOCK_SIZE / 2 + HOVER_HEIGHT), q, 0.0),
        PoseGoal((x, y, BLOCK_SIZE / 2 + RELEASE_CLEARANCE), q, 1.0),
    ):
        ok, msg = execute_goal(sim, controller, g, job.step_timeout_s)[1::2]
        if not ok:
            return f"{still} (putting it back where it started failed: {msg})"
    retreat(sim, controller, job.step_timeout_s)
    seen = locate_blocks(job.observe(), job.camera).get(block)
    if seen is not None and near(block, seen) and seen.position[2] < 1.5 * BLOCK_SIZE:
        return f"{block} was put back down where it started"
    return f"{block} was let go above where it started; the camera does not see it standing there"


def _retryable(step: "StepOutcome") -> bool:
    """A failed step worth another attempt: not a controller that misbehaved as code."""
    return not step.failure.is_controller_error


@dataclass(frozen=True)
class ClosedLoop:
    """How a run sees and acts around its controller.

    goal_for(subgoal): the actor's goal from the current observation (called just
    before each step); observe(): the current observation; camera: its calibration;
    replan(): the planner's new plan from the current observation, or None to run
    without recovery; faults: the faults injected before and after steps (None: none);
    plan(): the placement's plan from the current observation, for a placement of a
    task that is planned when it starts (:func:`~dreamplan.execution.sequence.execute_task`;
    None: the run cannot plan, as the oracle's).
    """

    goal_for: Callable[[Subgoal], "PoseGoal"]
    observe: Callable[[], "Observation"]
    camera: "CameraModel"
    replan: Callable[[], list[Subgoal]] | None = None
    faults: "FaultInjector | None" = None
    plan: Callable[[], list[Subgoal]] | None = None


@dataclass(frozen=True)
class PlacementStart:
    """Where a placement starts. true_goals: the confirmed plan's true goals, when known
    (evaluation), recorded beside the first attempt's steps; retreat_first: the arm has
    just released a block (the previous placement of a task), so the first attempt rises
    from it first (:func:`~dreamplan.execution.episode.retreat`); home: the pose out of
    the camera's way that a new attempt starts from (None: the pose when the placement
    starts; a task passes its own start, not the release before)."""

    true_goals: "list[PoseGoal] | None" = None
    retreat_first: bool = False
    home: "PoseGoal | None" = None


def execute_with_recovery(
    sim: "Sim",
    goal: "Goal",
    subgoals: list[Subgoal],
    controller: "Controller",
    *,
    loop: ClosedLoop,
    options: RunOptions = RunOptions(),
    hooks: RunHooks = RunHooks(),
    start: PlacementStart = PlacementStart(),
) -> RecoveredEpisode:
    """Execute ``subgoals`` closed loop, check every step, re-plan after a failed one.

    ``loop`` (:class:`ClosedLoop`) gives the actor's goals, the observations and the
    re-planning; with ``loop.replan`` None, or ``options.replan`` off, the run goes
    without recovery: then the monitor's verdicts are recorded but decide nothing, and
    a step fails on the simulation's own measurement, as without a monitor. At most
    ``options.max_attempts`` attempts in all; each controller step within
    ``options.step_timeout_s``. ``hooks.on_step(k, outcome)``: after each executed
    step, k counting across attempts; ``hooks.on_attempt(attempt, next)``: after each
    attempt, with what runs next (None when the run ends). ``start``: see
    :class:`PlacementStart`. Raises :class:`~dreamplan.errors.DreamplanError` when
    ``options.max_attempts`` is below 1.
    """
    from dataclasses import replace

    max_attempts, step_timeout_s = options.max_attempts, options.step_timeout_s
    if max_attempts < 1:
        raise DreamplanError(f"the number of attempts must be at least 1, got {max_attempts}")
    goal_for, observe, camera, faults = loop.goal_for, loop.observe, loop.camera, loop.faults
    replan = loop.replan if options.replan else None
    on_step, on_attempt = hooks.on_step, hooks.on_attempt
    true_goals, retreat_first, home = start.true_goals, start.retreat_first, start.home
    monitor = StepMonitor(camera)
    recover = replan is not None
    attempts: list[Attempt] = []
    current, source, reason = list(subgoals), "plan", "the confirmed plan"
    done = 0  # steps executed in earlier attempts
    if home is None:  # where the run started (a task's later placements pass the task's start)
        home = start_pose(sim)
    failed_grasps: list[tuple[float, float]] = []  # (yaw, opening) of new attempts' grasps that could not be planned
    controller_error: str | None = None  # the controller misbehaved between attempts (not in any step)
    stopped: str | None = None
    t_sim0 = sim.time
    empty = True  # the hand is empty (before the first attempt, and after one that left it so)
    pick = next((sg.to_obj for sg in subgoals if sg.verb == "grasp" and sg.to_obj), None)
    origin: "BlockSighting | None" = None  # where the camera saw the block to pick before the run
    held: list[float] = [0.0]  # the block in the hand: its centre along the gripper's x axis [m] (placing.held_offset)
    notes_run: list[RunNote] = []
    for number in range(1, max_attempts + 1):
        checks: list[dict] = []

        if number == 1 or empty:  # the arm is at the start pose, out of the camera's way
            monitor.look(observe())
        if number == 1 and pick is not None:
            origin = monitor.last_seen.get(pick)
        # where each block was seen as the attempt starts, the arm out of the way: a grasp's offset is read against it
        seen_at_start = dict(monitor.last_seen)
        retry = RetryGoals(camera, monitor.last_seen, tuple(failed_grasps)) if number > 1 else None

        notes: dict[int, str] = {}  # step (in this attempt) -> how its goal was changed

        def goal_source(
            i: int, sg: Subgoal, retry: RetryGoals | None = retry, notes: dict[int, str] = notes, base: int = done
        ) -> "PoseGoal":
            g = goal_for(sg)
            placing = sg.verb in ("move", "release") and sg.with_obj is not None and sg.to_obj is not None
            now = observe() if retry is not None or sg.verb == "grasp" or placing else None  # one render for all checks
            if retry is not None:
                assert now is not None  # observed above whenever there is a retry
                g = retry.goal(sg, g, now)
            elif sg.verb == "grasp" and sg.to_obj is not None:  # around the block's centre as seen now
                assert now is not None  # observed above for every grasp
                seen = locate_blocks(now, camera).get(sg.to_obj) or monitor.last_seen.get(sg.to_obj)
                aimed = checked_grasp(g, sg.to_obj, seen)
                if aimed is not None:
                    g, notes[i] = aimed
            if sg.verb == "grasp":  # a block on another is grasped at its own height, never with the one below
                assert now is not None  # observed above for every grasp
                raised = stacked_grasp(g, sg.to_obj, now, camera)
                if raised is not None:
                    g, note = raised
                    notes[i] = f"{notes[i]}; {note}" if i in notes else note
            if placing:  # over the block below as the camera sees it, never pressed into it
                assert now is not None and sg.to_obj is not None  # observed above for every placing step
                kept, fresh = monitor.last_seen.get(sg.to_obj), locate_blocks(now, camera).get(sg.to_obj)
                # the hand above the target hides part of it now: where it was seen whole, unless it moved since
                target = fresh if fresh is not None and replaces(fresh, kept) else kept
                placed = checked_placement(g, sg.verb, sg.to_obj, target, held[0])
                if placed is not None:
                    g, notes[i] = placed
            if faults is not None:
                faults.before_step(sim, base + i, sg, g)  # run-wide step numbers, as in the report
            return g

        def check(
            i: int,
            out: "StepOutcome",
            checks: list[dict] = checks,
            notes: dict[int, str] = notes,
            base: int = done,
            seen_at_start: "dict[str, BlockSighting]" = seen_at_start,
        ) -> tuple[bool, str] | None:
            if out.subgoal.verb == "grasp" and out.subgoal.to_obj is not None:  # the block's place in the hand
                # against the fullest view of the block before the grasp: as the attempt started, or after align
                # (the hand above the tower the last placement built may hide it at the start)
                views = [
                    v for v in (seen_at_start.get(out.subgoal.to_obj), monitor.last_seen.get(out.subgoal.to_obj)) if v
                ]
                before = max(views, key=lambda v: v.pixels) if views else None
                off = held_offset(before, out.reached_position, out.reached_quaternion)
                held[0] = 0.0 if off is None else off
            if faults is not None:
                faults.after_step(sim, base + i, out.subgoal)
            verdict = monitor.check(out.subgoal, observe())
            note = {"goal_note": notes[i]} if i in notes else {}
            checks.append({"step": base + i + 1, **verdict.as_dict(), **note})
            return (verdict.ok, f"monitor: {verdict.reason}") if recover else None

        def after(i: int, out: "StepOutcome", base: int = done) -> None:
            if on_step is not None:
                on_step(base + i, out)

        setup = EpisodeSetup(
            true_goals=true_goals if number == 1 else None,
            check=check,
            hold_check=not recover,
            retreat_first=retreat_first and number == 1,
        )
        ep = execute_plan(
            sim, goal, current, controller, goal_source=goal_source, on_step=after, options=options, setup=setup
        )
        last_step = ep.steps[-1] if ep.steps else None
        away = None  # the placement looked at again with the hand risen
        if (
            recover
            and last_step is not None
            and last_step.ok
            and last_step.subgoal.verb == "release"
            and last_step.subgoal.with_obj
        ):
            # right after a release the fingers hide the block and the monitor allows 3 cm; with the hand
            # risen the camera measures the placement well: hold it to the task's own limit
            away = (
                _to_task_limit(monitor.check(last_step.subgoal, observe()), last_step.subgoal)
                if retreat(sim, controller, step_timeout_s)
                else None
            )
            if away is not None:
                checks.append({"step": done + len(ep.steps), "hand_away": True, **away.as_dict()})
            if away is not None and not away.ok:
                if number < max_attempts:  # placed again in the next attempt
                    ep.steps[-1] = replace(
                        last_step,
                        ok=False,
                        failure=FailureKind.NOT_ACHIEVED,
                        message=f"monitor, with the hand risen: {away.reason}",
                    )
                else:  # no attempt left: the placement stays, and the run says what the camera sees
                    notes_run.append(
                        RunNote(NoteKind.SEEN_WITH_HAND_RISEN, f"with the hand risen the camera sees: {away.reason}")
                    )
        attempt = Attempt(number, tuple(current), source, reason, ep, tuple(checks))
        attempts.append(attempt)
        done += len(ep.steps)
        bad = attempt.failed_step
        nxt: NextPlan | None = None
        done_already = None
        if bad is not None and recover and _retryable(bad) and (away is None or away.ok):
            # the failed step may still have left the task done (a dropped block landing on its target; not
            # the release the hand-risen look just failed, on this very scene)
            final = next((sg for sg in reversed(subgoals) if sg.verb == "release"), None)
            if final is not None:
                # with the hand away from it the camera measures the placement well: hold it to the
                # task's own limit, not to the monitor's looser one (made for right after a release)
                seen = _to_task_limit(monitor.check(final, observe()), final)
                if seen.ok and "offset_xy_m" in seen.measured:
                    done_already = seen.reason
        if done_already is not None:
            assert bad is not None  # done_already is only looked for after a failed step
            notes_run.append(
                RunNote(
                    NoteKind.DONE_EARLY,
                    f"step '{bad.subgoal}' failed, but the camera then saw the "
                    f"task done ({done_already}), so the rest of the plan was not run",
                )
            )
            bad = None  # nothing left to do
        if bad is not None and recover and _retryable(bad) and number < max_attempts:
            opening = float(observe().joints[-1])
            # a goal the controller could not plan for at the block left the hand as it was: empty
            # (maybe opened only part way for a narrow approach, which reads like a held block)
            empty = not holds_block(opening) or (bad.failure.is_planning and bad.subgoal.verb in ("align", "grasp"))
            if empty:
                # nothing in the hand: open it and go back to where the run started, so the
                # new attempt begins, like an episode, with the arm out of the camera's way
                if opening <= OPEN_OPENING:
                    open_gripper(sim)
                back, what = home, "move back to start"
            else:
                # a block in the hand: carry it back above the start, out of the camera's way, and look
                # again (a target pushed while the arm hid it was aimed at where it had been)
                back, what = PoseGoal(home.position, start_pose(sim).quaternion, 0.0), f"carry {pick} back to look"
            _, ok, kind, msg = execute_goal(sim, controller, back, step_timeout_s)
            if not ok:
                stopped = f"step '{bad.subgoal}' failed ({bad.message}); could not {what}: {msg}"
                if kind.is_controller_error:
                    controller_error = msg
            elif not empty:
                monitor.look(observe())
            if stopped is None and empty and pick is not None and locate_blocks(observe(), camera).get(pick) is None:
                # a block the camera cannot see is not grasped for: the hand would close on whatever is there
                stopped = (
                    f"step '{bad.subgoal}' failed ({bad.message}); {pick} is not seen by the camera "
                    "(off the table or out of view), so it is not grasped again"
                )
            if stopped is None:
                assert replan is not None  # recover is set exactly when there is a replan
                opening = float(observe().joints[-1])
                nxt = next_plan(list(subgoals), replan(), hand_empty=empty, gripper_open=opening > OPEN_OPENING)
        elif bad is not None:
            stopped = f"step '{bad.subgoal}' failed ({bad.message})" + (
                ""
                if not recover
                else f"; gave up after {number} attempt{'s' if number > 1 else ''}"
                if _retryable(bad)
                else "; the controller misbehaved, so it was not retried"
            )
        if (
            bad is not None
            and bad.failure.is_planning
            and bad.subgoal.verb in ("align", "grasp")
            and retry is not None
            and retry.grasp is not None
        ):
            failed_grasps.append((retry.grasp.yaw, retry.grasp.opening))
        if on_attempt is not None:
            on_attempt(attempt, nxt)
        if nxt is None:
            break
        current, source, reason = list(nxt.subgoals), nxt.source, nxt.reason
    last = attempts[-1].episode
    blocks_final = last.blocks_final
    if stopped is not None and pick is not None:
        now = observe()
        if holds_block(float(now.joints[-1])):  # never left holding a block in the air
            seen_now = locate_blocks(now, camera)
            in_hand = seen_now.get(pick)
            if in_hand is not None and in_hand.position[2] >= LIFTED_Z_M:
                stopped += "; " + _put_back(
                    sim,
                    controller,
                    PutBack(pick, origin, camera, observe, step_timeout_s),
                    seen_now,
                    trusted=controller_error is None and last.controller_error is None,
                )
                blocks_final = sim.block_positions()
            else:  # fingers closed on something that is not the pick seen in the hand: nothing is moved
                stopped += (
                    f"; the gripper is closed, and the camera does not see {pick} in it; the arm was left as it is"
                )
    steps = [s for a in attempts for s in a.episode.steps]
    first = attempts[0].episode
    before_last = len(steps) - len(last.steps)
    whole = EpisodeResult(
        goal,
        steps,
        first.blocks_initial,
        blocks_final,
        last.placement_xy_m,
        last.placement_z_m,
        last.success,
        sim.time - t_sim0,
        sum(a.episode.wall_time_s for a in attempts),
        [(before_last + i, sg) for i, sg in last.skipped],
    )
    events = tuple(e.as_dict() for e in (faults.events if faults is not None else []))
    return RecoveredEpisode(
        tuple(attempts), events, whole, stopped, controller_error or whole.controller_error, tuple(notes_run)
    )
