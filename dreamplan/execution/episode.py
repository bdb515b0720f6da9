"""Running an episode: execute a plan's end-effector goals with a controller, measure.

The same runner serves the oracle (true goals), the noisy expert and plans from the
learned model. The controller is untrusted code: an exception, an invalid result or
a step exceeding its wall-time limit (:mod:`dreamplan.execution.untrusted`) becomes a
failed step naming the controller. Whether a step is ok is dreamplan's own
measurement (the grip-site pose against the goal within the reach tolerances, and
after a grasp, lift or move the block the step needs in the gripper), never the
controller's word alone. A failed step stops the plan: the remaining steps are
skipped. The task's success is decided by the published placement criterion at the
end.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from dreamplan.control.base import (
    REACH_TOLERANCE_M,
    REACH_TOLERANCE_RAD,
    ControlResult,
    Controller,
    FailureKind,
    pose_error,
    result_problems,
)
from dreamplan.execution.options import DEFAULT_STEP_TIMEOUT_S, RunOptions
from dreamplan.execution.untrusted import call_with_time_limit
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import Goal, PoseGoal, Subgoal, Task, is_success, placement_error, task_errors

__all__ = [
    "StepOutcome",
    "EpisodeResult",
    "GoalSource",
    "StepCheck",
    "EpisodeSetup",
    "execute_plan",
    "execute_goal",
    "FINAL_SETTLE_S",
    "controller_label",
    "RETREAT_M",
    "retreat",
    "task_metric",
    "as_position",
    "as_quaternion",
    "RELEASE_RAISE_M",
    "release_higher",
]

FINAL_SETTLE_S = 0.5  #: simulated time the scene settles after the last step [s]
RETREAT_M = 0.06  #: after a release that another step follows, the open gripper first rises this far [m]
#: heights [m] a release goal the controller finds in collision is raised to, in turn: the
#: held block hangs lower in the fingers than the plan assumed and would meet the block
#: below; opening a few mm higher drops it onto that block instead (a third of a block at most)
RELEASE_RAISE_M = (0.003, 0.006, 0.009, 0.012)


@dataclass(frozen=True)
class StepOutcome:
    """One executed step: subgoal, the goal given to the controller, and its result.

    reached_position / reached_quaternion: grip-site pose after the step [m], (w, x, y, z).
    wall_time_s: wall time of the whole step [s]. true_goal: the true goal when known.
    ok: dreamplan measured the pose within the reach tolerances of ``goal``, the
    controller reported no failure and, after a grasp, lift or move, the gripper
    holds the step's block. failure: why the step failed (NONE when ok).
    message: why (the controller's message, or dreamplan's when they disagree or the
    controller misbehaved). result: the controller's result; when the controller
    raised, hung or returned something invalid, one dreamplan made up from its own
    measurement.
    """

    subgoal: Subgoal
    goal: PoseGoal
    result: ControlResult
    reached_position: np.ndarray
    reached_quaternion: np.ndarray
    wall_time_s: float
    true_goal: PoseGoal | None = None
    ok: bool = True
    failure: FailureKind = FailureKind.NONE
    message: str = ""

    def as_dict(self) -> dict:
        err_cm = float(np.linalg.norm(self.reached_position - np.asarray(self.goal.position)) * 100)
        out = {
            **self.subgoal.as_dict(),
            "target": self.goal.as_dict(),
            "reached": {
                "position": [round(float(v), 6) for v in self.reached_position],
                "quaternion": [round(float(v), 6) for v in self.reached_quaternion],
            },
            "error_cm": round(err_cm, 4),
            "rotation_error_deg": round(float(np.degrees(self.result.rotation_error_rad)), 3),
            "time_s": round(self.wall_time_s, 4),
            "planning_time_s": round(self.result.planning_time_s, 4),
            "sim_time_s": round(self.result.execution_time_s, 3),
            "ok": bool(self.ok),
            "failure": self.failure.value,
            "message": self.message,
            "note": self.result.note,
        }
        if self.true_goal is not None:
            out["true_target"] = self.true_goal.as_dict()
            out["goal_error_cm"] = round(
                float(np.linalg.norm(np.asarray(self.goal.position) - np.asarray(self.true_goal.position)) * 100), 4
            )
        return out


@dataclass
class EpisodeResult:
    """A finished episode: executed steps, the steps skipped after a failed one (with
    their 0-based index in the plan), block positions [m] before and after, the metric."""

    goal: Goal
    steps: list[StepOutcome]
    blocks_initial: dict[str, list[float]]
    blocks_final: dict[str, list[float]]
    placement_xy_m: float
    placement_z_m: float
    success: bool
    sim_time_s: float
    wall_time_s: float
    skipped: list[tuple[int, Subgoal]] = field(default_factory=list)
    #: a task of several placements: the task, and per placement in order
    #: {pick, place, done_in_order (the placement criterion right after its release, the
    #: earlier ones still holding), xy_cm / z_cm (at the end)}; the metric above is then the
    #: worst placement's at the end and ``success`` needs every one
    task: "Task | None" = None
    placements: list[dict] = field(default_factory=list)

    @property
    def controller_error(self) -> str | None:
        """The message of the step where the controller raised, misbehaved or hung, if any."""
        return next((s.message for s in self.steps if s.failure.is_controller_error), None)

    def skipped_dicts(self) -> list[dict]:
        """The skipped steps as JSON-ready dicts: ``step`` (1-based) and the subgoal."""
        return [{"step": i + 1, **sg.as_dict()} for i, sg in self.skipped]


GoalSource = Callable[[int, Subgoal], PoseGoal]
#: ``check(i, outcome)`` after step i: None (nothing to say) or (achieved, reason)
StepCheck = Callable[[int, "StepOutcome"], "tuple[bool, str] | None"]


@dataclass(frozen=True)
class EpisodeSetup:
    """How an episode runs besides its plan and controller (each default: a plain run).

    true_goals: the plan's true goals, when known, recorded beside the steps; pauses:
    simulated time held still after each step [s] (the expert's timing noise); check:
    the step monitor after each step (:data:`StepCheck`); hold_check: also fail a grasp,
    lift or move after which the simulation's contacts show the step's block not
    between the fingers; final_settle: let the scene settle ``FINAL_SETTLE_S`` after the
    last step; retreat_first: step 0 starts with :func:`retreat` (the plan continues
    after one that ended with a release); release_retry: a release whose goal is in
    collision is tried a few mm higher (:func:`release_higher`).
    """

    true_goals: list[PoseGoal] | None = None
    pauses: list[float] | None = None
    check: StepCheck | None = None
    hold_check: bool = True
    final_settle: bool = True
    retreat_first: bool = False
    release_retry: bool = True


def as_position(v: ArrayLike) -> tuple[float, float, float]:
    """``v`` (3 numbers) as a :class:`PoseGoal` position."""
    x, y, z = (float(c) for c in np.asarray(v, dtype=float))
    return x, y, z


def as_quaternion(v: ArrayLike) -> tuple[float, float, float, float]:
    """``v`` (4 numbers, w x y z) as a :class:`PoseGoal` quaternion."""
    w, x, y, z = (float(c) for c in np.asarray(v, dtype=float))
    return w, x, y, z


def controller_label(controller: Controller) -> str:
    """``'name' (module.Class)``: how messages name a controller plugin."""
    cls = type(controller)
    return f"{getattr(controller, 'name', '')!r} ({cls.__module__}.{cls.__qualname__})"


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _describe(exc: BaseException) -> str:
    """``Type: message`` of an exception whose ``__str__`` may itself be broken."""
    try:
        text = str(exc)
    except Exception:  # noqa: BLE001 - untrusted exception type
        text = "<unprintable exception>"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def execute_goal(
    sim: Sim, controller: Controller, pg: PoseGoal, step_timeout_s: float | None
) -> tuple[ControlResult, bool, FailureKind, str]:
    """Execute one goal as untrusted code; (result, ok, failure, message): ``ok`` when
    dreamplan measures the goal reached and the controller reported no failure."""
    t_sim, q0 = sim.time, sim.arm_q
    with contextlib.redirect_stdout(sys.stderr):  # a plugin's prints must not spoil --json on stdout
        call = call_with_time_limit(lambda: controller.execute(sim, pg), step_timeout_s)
    ep, er = pose_error(sim, pg)
    within = ep <= REACH_TOLERANCE_M and er <= REACH_TOLERANCE_RAD
    measured = f"{ep * 100:.2f} cm / {np.degrees(er):.1f} deg from the goal"
    who = f"controller {controller_label(controller)}"
    kind: FailureKind | None  # None: the call returned a valid result
    if call.timed_out:
        kind, why = (
            FailureKind.STEP_TIMEOUT,
            (
                f"{who} did not return within the step time limit of "
                f"{step_timeout_s:g} s (--step-timeout); the plan was stopped"
            ),
        )
    elif call.error is not None:
        kind, why = FailureKind.CONTROLLER_ERROR, _one_line(f"{who} raised {_describe(call.error)}")
    else:
        problems = result_problems(call.value, sim.robot.n_joints)
        kind, why = (
            (FailureKind.CONTROLLER_ERROR, _one_line(f"{who} returned an invalid result: " + "; ".join(problems)))
            if problems
            else (None, "")
        )
    if kind is not None:
        traj = np.asarray([q0, sim.arm_q], dtype=np.float32)
        made_up = ControlResult(False, ep, er, 0.0, max(0.0, sim.time - t_sim), traj, why, "", kind)
        return made_up, False, kind, why
    res: ControlResult = call.value
    if res.reached and not within:
        return res, False, FailureKind.STOPPED_SHORT, f"controller reported reached but dreamplan measured {measured}"
    if not res.reached:
        msg = res.message
        if within:
            msg += f" (dreamplan measured {measured}, within tolerance)"
        return res, False, res.failure, msg
    return res, True, FailureKind.NONE, res.message


def release_higher(
    sim: Sim, controller: Controller, pg: PoseGoal, step_timeout_s: float | None
) -> tuple[PoseGoal, ControlResult, bool, FailureKind, str] | None:
    """Retry a release whose goal the controller found in collision a little higher.

    Tries ``pg`` raised by each of :data:`RELEASE_RAISE_M` in turn; returns (raised goal,
    result, ok, failure, message) of the first raise the controller does not find in
    collision (its note says how far it was raised), or None when every raise still
    collides. Only a collision of the goal itself is retried: an unreachable goal, a
    time-out or a controller error is not made better by a few mm.
    """
    x, y, z = pg.position
    for dz in RELEASE_RAISE_M:
        raised = PoseGoal((x, y, z + dz), pg.quaternion, pg.gripper)
        res, ok, failure, message = execute_goal(sim, controller, raised, step_timeout_s)
        if failure is FailureKind.GOAL_IN_COLLISION:
            continue
        note = f"release goal raised {dz * 1000:.0f} mm: at the planned height the held block met what is below it"
        res = dataclasses.replace(res, note=f"{note}; the controller: {res.note}" if res.note else note)
        return raised, res, ok, failure, message
    return None


def _must_hold(sg: Subgoal) -> str | None:
    """The block the gripper must hold after ``sg``: the grasped one after a grasp, the
    carried one after a lift or a move; None when nothing is required."""
    if sg.verb == "grasp":
        return sg.to_obj
    if sg.verb in ("lift", "move"):
        return sg.with_obj
    return None


def retreat(sim: Sim, controller: Controller, step_timeout_s: float | None = DEFAULT_STEP_TIMEOUT_S) -> bool:
    """Raise the open gripper ``RETREAT_M`` straight up from where it is (after a
    release, before the next placement: moving sideways at once would drag the block
    just placed off its tower). Part of the step that follows it; True when reached."""
    pos, quat = sim.grip_pose()
    q = np.asarray(quat, float) / float(np.linalg.norm(quat))
    up = PoseGoal((float(pos[0]), float(pos[1]), float(pos[2] + RETREAT_M)), as_quaternion(q), 1.0)
    return execute_goal(sim, controller, up, step_timeout_s)[1]


def execute_plan(
    sim: Sim,
    goal: Goal,
    plan: Sequence[tuple[Subgoal, PoseGoal] | Subgoal],
    controller: Controller,
    *,
    goal_source: GoalSource | None = None,
    on_step: Callable[[int, StepOutcome], None] | None = None,
    options: RunOptions = RunOptions(),
    setup: EpisodeSetup = EpisodeSetup(),
) -> EpisodeResult:
    """Execute a plan in order with ``controller``, stopping at the first failed step.

    ``plan`` is a list of (subgoal, end-effector goal) pairs, or of subgoals whose goals
    ``goal_source(i, subgoal)`` computes just before step i runs (closed loop: a
    learned actor looking at the current observation). ``on_step(i, outcome)`` is
    called after each executed step (progress, pictures). ``options.step_timeout_s``:
    wall time one call of ``controller.execute`` may take [s] (None: no limit). The
    controller's exceptions and invalid results never propagate; they become a failed
    step (:attr:`FailureKind.CONTROLLER_ERROR` / :attr:`FailureKind.STEP_TIMEOUT`).

    ``setup`` (:class:`EpisodeSetup`) says the rest. ``setup.check(i, outcome)`` runs
    after every executed step, before ``on_step``: the step monitor of closed-loop
    recovery (or a fault injector's hook). When it returns ``(False, reason)`` the step
    fails with :attr:`FailureKind.NOT_ACHIEVED` and the plan stops. With
    ``setup.hold_check`` off (recovery: its decisions come from the monitor, which sees
    only what the robot sees) the simulation's contacts decide nothing. A release whose
    goal the controller finds in collision is retried a few mm higher
    (:func:`release_higher`; the step's goal and note say so) unless
    ``setup.release_retry`` is off (data collection: a demonstration records the goals
    it was given). A step that follows a release (the next placement of a sequence)
    starts with :func:`retreat`; with ``setup.retreat_first`` so does step 0.
    """
    step_timeout_s = options.step_timeout_s
    true_goals, pauses, check = setup.true_goals, setup.pauses, setup.check
    hold_check, retreat_first, release_retry = setup.hold_check, setup.retreat_first, setup.release_retry
    t_wall = time.perf_counter()
    t_sim = sim.time
    initial = sim.block_positions()
    steps: list[StepOutcome] = []
    skipped: list[tuple[int, Subgoal]] = []
    for i, item in enumerate(plan):
        if steps and not steps[-1].ok:
            skipped.append((i, item if isinstance(item, Subgoal) else item[0]))
            continue
        t0 = time.perf_counter()
        prev = plan[i - 1] if i > 0 else None
        if (i == 0 and retreat_first) or (
            prev is not None and (prev if isinstance(prev, Subgoal) else prev[0]).verb == "release"
        ):
            retreat(sim, controller, step_timeout_s)
        if isinstance(item, Subgoal):
            if goal_source is None:
                raise ValueError("a plan of bare subgoals needs a goal_source")
            sg, pg = item, goal_source(i, item)
        else:
            sg, pg = item
        res, ok, failure, message = execute_goal(sim, controller, pg, step_timeout_s)
        if release_retry and sg.verb == "release" and failure is FailureKind.GOAL_IN_COLLISION:
            higher = release_higher(sim, controller, pg, step_timeout_s)
            if higher is not None:
                pg, res, ok, failure, message = higher
        if pauses is not None and pauses[i] > 0:
            sim.step(int(round(pauses[i] / CONTROL_DT)))
        need = _must_hold(sg)
        if ok and hold_check and need is not None and sim.held_block() != need:
            ok, failure = False, FailureKind.NOT_HOLDING
            message = f"after {sg.verb} the gripper holds {sim.held_block() or 'nothing'}, not {need}"
        pos, quat = sim.grip_pose()
        out = StepOutcome(
            sg,
            pg,
            res,
            pos,
            quat,
            time.perf_counter() - t0,
            true_goals[i] if true_goals is not None else None,
            ok,
            failure,
            message,
        )
        verdict = check(i, out) if check is not None else None
        if ok and verdict is not None and not verdict[0]:
            out = dataclasses.replace(out, ok=False, failure=FailureKind.NOT_ACHIEVED, message=verdict[1])
        steps.append(out)
        if on_step is not None:
            on_step(i, out)
    if setup.final_settle:
        sim.step(int(round(FINAL_SETTLE_S / CONTROL_DT)))
    final = sim.block_positions()
    xy, z = placement_error(goal, final)
    return EpisodeResult(
        goal, steps, initial, final, xy, z, is_success(xy, z), sim.time - t_sim, time.perf_counter() - t_wall, skipped
    )


def task_metric(
    task: Task, final: Mapping[str, list[float]], in_order: list[bool]
) -> tuple[float, float, bool, list[dict]]:
    """(xy, z) [m] of the worst placement of ``task`` at the end (block positions
    ``final``), whether every placement holds, and the per-placement records (see
    :attr:`EpisodeResult.placements`; ``in_order``: each placement's check right after it,
    as far as the run got)."""
    errors = task_errors(task, {c: np.asarray(p) for c, p in final.items()})
    worst = max(errors.values(), key=lambda e: (not is_success(*e), e[0] + e[1]))
    records = []
    for n, g in enumerate(task.placements):
        # a placement that is one of the task's final relations has its error in ``errors``
        e = errors[g.pick] if task.final_relations().get(g.pick) == g.place else placement_error(g, final)
        records.append(
            {
                "pick": g.pick,
                "place": g.place,
                "done_in_order": bool(n < len(in_order) and all(in_order[: n + 1])),
                "xy_cm": round(e[0] * 100, 4),
                "z_cm": round(e[1] * 100, 4),
            }
        )
    return worst[0], worst[1], all(is_success(*e) for e in errors.values()), records
