"""Executing a task of several placements: one placement after the other, each with
the closed-loop recovery of a single placement.

A plan of a task is cut after every ``release``: one segment per placement. Each
segment runs through :func:`~dreamplan.execution.recovery.execute_with_recovery` as a
single placement does, with its own re-planning: after a failed step the planner plans
that placement again from the current observation, asked with the placement's own
canonical sentence ("put the green block on the red block"; a scene with a tower is one
the model was trained to start from), so the placements already done are not planned
again. The actor's goals keep reading the run's first observation and the current one,
as in the demonstrations. A segment that stops (its attempts used up, a block out of
view, a controller error) stops the task: the later placements are skipped.

A plan whose later placements are not the task's (the model imagined a tower's
storeys in another order) is not thrown away whole: its segments that carry out the
task's placements from the first on run as planned (:func:`plan_to_start`), and each
placement after them is planned when it starts, from what the camera sees then, with
the arm back out of the camera's way, asked with that placement's own canonical
sentence (:attr:`~dreamplan.execution.recovery.ClosedLoop.plan`). A placement so
planned runs only when its plan is exactly that placement's five subgoals; otherwise
the task stops there, with the blocks placed so far left where they are and nothing
else moved. A note says which placements were planned late.

Whether each placement holds right after its release is measured on the simulation
(the placement criterion, earlier placements still holding) for the report and the
evaluation only; what the run does next is decided by the step monitor, as for a
single placement.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from dataclasses import dataclass, replace

from dreamplan.control.expert import expert_plan
from dreamplan.execution.episode import EpisodeResult, execute_goal, retreat, task_metric
from dreamplan.execution.options import RunHooks, RunOptions
from dreamplan.execution.recovery import (
    Attempt,
    ClosedLoop,
    NoteKind,
    PlacementStart,
    RecoveredEpisode,
    RunNote,
    execute_with_recovery,
    start_pose,
)
from dreamplan.language.reference import canonical_instruction
from dreamplan.tasks import Goal, Subgoal, Task, is_success, placement_error, true_plan

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.control.base import Controller
    from dreamplan.planner.planner import Planner
    from dreamplan.execution.episode import StepOutcome
    from dreamplan.sim.camera import CameraModel, Observation
    from dreamplan.sim.faults import FaultInjector
    from dreamplan.sim.simulator import Sim
    from dreamplan.tasks import PoseGoal

__all__ = [
    "segments",
    "carried_segments",
    "runs_as_imagined",
    "plan_to_start",
    "own_plan",
    "execute_task",
    "TaskStart",
    "expert_loop",
    "LoopFor",
]


#: ``loop_for(goal, j)``: placement j's (0-based) :class:`~dreamplan.execution.recovery.ClosedLoop`
LoopFor = Callable[[Goal, int], ClosedLoop]


def expert_loop(
    sim: "Sim", observe: Callable[[], "Observation"], camera: "CameraModel", faults: "FaultInjector | None" = None
) -> LoopFor:
    """The oracle's ``loop_for``: each placement's goals are the expert's, computed from
    where the blocks are when that placement starts (the simulation's truth: for the
    oracle and tests, never for the learned planner); no re-planning. ``observe`` and
    ``camera``: what the step monitor reads; ``faults``: injected (into the first
    placement, :func:`execute_task`)."""

    def loop_for(g: Goal, j: int) -> ClosedLoop:
        goals = {s.subgoal: s.goal for s in expert_plan(g, sim.block_poses())}
        return ClosedLoop(goals.__getitem__, observe, camera, None, faults)

    return loop_for


def segments(subgoals: list[Subgoal]) -> list[list[Subgoal]]:
    """``subgoals`` cut after every ``release`` (a trailing part without one is kept)."""
    out: list[list[Subgoal]] = [[]]
    for sg in subgoals:
        out[-1].append(sg)
        if sg.verb == "release":
            out.append([])
    return [s for s in out if s]


def carried_segments(task: Task, subgoals: list[Subgoal]) -> list[list[Subgoal]]:
    """The segments of the plan ``subgoals`` that carry out ``task``'s placements from
    the first on, in order: segment j is kept while it is exactly placement j's five
    subgoals (:func:`~dreamplan.tasks.true_plan`); the first that is not ends the list."""
    kept: list[list[Subgoal]] = []
    for g, part in zip(task.placements, segments(subgoals)):
        if part != true_plan(g):
            break
        kept.append(part)
    return kept


def runs_as_imagined(task: Task, subgoals: list[Subgoal]) -> bool:
    """The plan ``subgoals`` is exactly ``task``'s placements: every segment its
    placement's five subgoals, in order, and nothing after the last release (a plan
    that skips a step, grasping without aligning first, or adds one, is not)."""
    kept = carried_segments(task, subgoals)
    return len(kept) == len(task) and sum(map(len, kept)) == len(subgoals)


def own_plan(planner: "Planner", obs0: "Observation", g: Goal) -> list[Subgoal]:
    """The planner's plan of the placement ``g`` alone, from the first observation
    ``obs0``, asked with its canonical sentence ("put the red block on the blue block")."""
    said = canonical_instruction(g.pick, g.place)
    return [s.subgoal for s in planner.imagine(obs0, said, obs0=obs0, images=False).steps]


def plan_to_start(task: Task, subgoals: list[Subgoal], plan_first: Callable[[], list[Subgoal]]) -> list[Subgoal] | None:
    """The part of ``task``'s plan ``subgoals`` that can start (the later placements are
    planned when they start, :func:`execute_task`): the plan's :func:`carried_segments`;
    when not even the first placement is carried out, the first placement planned on its
    own (``plan_first()``: the planner asked with its canonical sentence), its first
    segment when that is exactly the placement's five subgoals; None when it is not
    either (nothing can start: the plan is refused)."""
    kept = carried_segments(task, subgoals)
    if kept:
        return [sg for part in kept for sg in part]
    own = segments(plan_first())
    return list(own[0]) if own and own[0] == true_plan(task.first) else None


def _planned_at_start(
    sim: "Sim", controller: "Controller", loop: ClosedLoop, g: Goal, home: "PoseGoal", options: RunOptions
) -> tuple[list[Subgoal] | None, str, str | None]:
    """A placement planned when it starts: the arm rises from the block it released and
    goes back to ``home`` (out of the camera's way, where the task started), then
    ``loop.plan()`` plans from what the camera sees. Returns (the placement's five
    subgoals, "", None) or (None, why it cannot run, the controller's error if it
    misbehaved on the way)."""
    if loop.plan is None:
        return None, "the run has no planner to plan it with", None
    retreat(sim, controller, options.step_timeout_s)  # straight up first (if it can): never drag the block just placed
    _, ok, kind, msg = execute_goal(sim, controller, home, options.step_timeout_s)
    if not ok:
        why = f"the arm could not go back out of the camera's way to plan it ({msg})"
        return None, why, msg if kind.is_controller_error else None
    planned = segments(loop.plan())
    if not planned or planned[0] != true_plan(g):
        made = ", then ".join(f"{p[-1].with_obj} on {p[-1].to_obj}" for p in planned if p[-1].verb == "release")
        why = f"its plan does not carry out '{g.pick} on {g.place}' (it would put {made or 'nothing anywhere'})"
        return None, why, None
    return list(planned[0]), "", None


@dataclass(frozen=True)
class TaskStart:
    """How a task's run starts. ``true_goals``: the first placement's true goals
    (evaluation; the later ones depend on where the blocks end up), recorded beside
    its steps; ``plan_missing``: only the plan's :func:`carried_segments` run as
    planned (at least the first placement must be among them), each later placement
    is planned when it starts (see the module docstring)."""

    true_goals: "list[PoseGoal] | None" = None
    plan_missing: bool = False


def execute_task(
    sim: "Sim",
    task: Task,
    subgoals: list[Subgoal],
    controller: "Controller",
    *,
    loop_for: LoopFor,
    options: RunOptions = RunOptions(),
    hooks: RunHooks = RunHooks(),
    start: TaskStart = TaskStart(),
) -> RecoveredEpisode:
    """Execute the plan ``subgoals`` of ``task`` placement by placement (see the module
    docstring); returns every attempt of every placement and the run as one episode
    whose metric is the task's (:func:`~dreamplan.execution.episode.task_metric`).

    ``loop_for(goal, j)``: placement ``j``'s (0-based) closed loop (the actor's goals,
    observations, re-planning: None to run without recovery), as
    :class:`~dreamplan.execution.recovery.PlannerLoop` gives. Its ``faults`` are
    injected into the first placement only (the fault conditions measure single
    placements). ``hooks.on_step(k, outcome)`` counts steps across placements and
    attempts. ``options``: as for
    :func:`~dreamplan.execution.recovery.execute_with_recovery`. ``start``
    (:class:`TaskStart`): the first placement's true goals, and whether later
    placements are planned when they start (``loop_for``'s
    :attr:`~dreamplan.execution.recovery.ClosedLoop.plan`). Raises ValueError when the
    plan's placements are not the task's (without ``start.plan_missing``) or not even
    its first placement (with it).
    """
    true_goals, plan_missing = start.true_goals, start.plan_missing
    parts = segments(subgoals)
    made = [(p[-1].with_obj, p[-1].to_obj) for p in parts if p[-1].verb == "release"]
    if plan_missing:
        kept = carried_segments(task, subgoals)
        if not kept:
            raise ValueError(f"the plan {made} does not start the task ({task}) with its first placement")
        parts = kept  # the rest is planned when each placement starts
    elif made != [(g.pick, g.place) for g in task.placements] or len(parts) != len(task):
        raise ValueError(f"the plan's placements {made} are not the task's ({task})")
    attempts: list[Attempt] = []
    runs: list[RecoveredEpisode] = []
    in_order: list[bool] = []
    done = 0
    home = start_pose(sim)  # out of the camera's way: where every placement's new attempt starts from
    late: list[int] = []  # placements planned when they started
    stopped_late: str | None = None
    error_late: str | None = None  # the controller misbehaved on the way to plan one
    for j, g in enumerate(task.placements):

        def step_done(i: int, out: "StepOutcome", base: int = done) -> None:
            if hooks.on_step is not None:
                hooks.on_step(base + i, out)

        loop = loop_for(g, j)
        if j < len(parts):
            part, retreat_first = parts[j], j > 0
        else:
            planned, why, error_late = _planned_at_start(sim, controller, loop, g, home, options)
            if planned is None:
                stopped_late = f"placement {j + 1} ({g.pick} on {g.place}) was to be planned when it started: {why}"
                break
            part, retreat_first = planned, False  # the arm is already back out of the way
            late.append(j + 1)
        begin = PlacementStart(
            true_goals[: len(part)] if true_goals is not None and j == 0 else None,
            retreat_first=retreat_first,
            home=home,
        )
        run = execute_with_recovery(
            sim,
            g,
            list(part),
            controller,
            loop=loop if j == 0 else replace(loop, faults=None),
            options=options,
            hooks=replace(hooks, on_step=step_done),
            start=begin,
        )
        runs.append(run)
        attempts += run.attempts
        done += len(run.episode.steps)
        now = sim.block_positions()
        later = {k.pick for k in task.placements[j + 1 :]}  # blocks still to move: their old places may change
        in_order.append(
            all(is_success(*placement_error(h, now)) for h in task.placements[: j + 1] if h.pick not in later)
        )
        if run.stopped is not None:
            break
    first, last = runs[0].episode, runs[-1].episode
    steps = [s for r in runs for s in r.episode.steps]
    rest = [  # the placements not run: their planned subgoals, or the five they would have had
        sg
        for j, g in enumerate(task.placements)
        if j >= len(runs)
        for sg in (parts[j] if j < len(parts) else true_plan(g))
    ]
    skipped = [(len(steps) - len(last.steps) + i, sg) for i, sg in last.skipped] + [
        (len(steps) + len(last.skipped) + i, sg) for i, sg in enumerate(rest)
    ]
    # after a late placement that could not run, the arm has moved since the last step: look again
    final = sim.block_positions() if stopped_late is not None else last.blocks_final
    xy, z, ok, records = task_metric(task, final, in_order)
    whole = EpisodeResult(
        task.first,
        steps,
        first.blocks_initial,
        final,
        xy,
        z,
        ok,
        sum(r.episode.sim_time_s for r in runs),
        sum(r.episode.wall_time_s for r in runs),
        skipped,
        task=task,
        placements=records,
    )
    stopped = next((r.stopped for r in runs if r.stopped is not None), stopped_late)
    events = tuple(e for r in runs for e in r.faults)
    controller_error = next((r.controller_error for r in runs if r.controller_error), error_late)
    notes = [RunNote(n.kind, f"placement {j}: {n.text}") for j, r in enumerate(runs, 1) for n in r.notes]
    if late:
        notes.append(
            RunNote(
                NoteKind.PLANNED_AT_START,
                f"placement{'s' if len(late) > 1 else ''} {', '.join(map(str, late))} planned when "
                f"{'they' if len(late) > 1 else 'it'} started, from what the camera saw then (the imagined "
                "plan did not carry out the task's placements in order from there)",
            )
        )
    return RecoveredEpisode(tuple(attempts), events, whole, stopped, controller_error, tuple(notes))
