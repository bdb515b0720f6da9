"""Running an episode: execute a plan's end-effector goals with a controller, measure.

The same runner serves the oracle (true goals), the noisy expert and, later, plans
from the learned model. Every step is executed even after a failed one; the task's
success is decided by the published placement criterion at the end.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dreamplan.control.base import ControlResult, Controller
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import Goal, PoseGoal, Subgoal, is_success, placement_error

__all__ = ["StepOutcome", "EpisodeResult", "GoalSource", "execute_plan", "FINAL_SETTLE_S"]

FINAL_SETTLE_S = 0.5  #: simulated time the scene settles after the last step [s]


@dataclass(frozen=True)
class StepOutcome:
    """One executed step: subgoal, the goal given to the controller, and its result.

    reached_position / reached_quaternion: grip-site pose after the step [m], (w, x, y, z).
    wall_time_s: wall time of the whole step [s]. true_goal: the true goal when known.
    """

    subgoal: Subgoal
    goal: PoseGoal
    result: ControlResult
    reached_position: np.ndarray
    reached_quaternion: np.ndarray
    wall_time_s: float
    true_goal: PoseGoal | None = None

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
            "ok": bool(self.result.reached),
            "message": self.result.message,
            "note": self.result.note,
        }
        if self.true_goal is not None:
            out["true_target"] = self.true_goal.as_dict()
            out["goal_error_cm"] = round(
                float(np.linalg.norm(np.asarray(self.goal.position) - np.asarray(self.true_goal.position)) * 100), 4)
        return out


@dataclass
class EpisodeResult:
    """A finished episode: steps, block positions [m] before and after, the metric."""

    goal: Goal
    steps: list[StepOutcome]
    blocks_initial: dict[str, list[float]]
    blocks_final: dict[str, list[float]]
    placement_xy_m: float
    placement_z_m: float
    success: bool
    sim_time_s: float
    wall_time_s: float


GoalSource = Callable[[int, Subgoal], PoseGoal]


def execute_plan(sim: Sim, goal: Goal, plan: list[tuple[Subgoal, PoseGoal]] | list[Subgoal], controller: Controller,
                *, goal_source: GoalSource | None = None, true_goals: list[PoseGoal] | None = None,
                pauses: list[float] | None = None,
                on_step: Callable[[int, StepOutcome], None] | None = None) -> EpisodeResult:
    """Execute a plan in order with ``controller``.

    ``plan`` is a list of (subgoal, end-effector goal) pairs, or of subgoals whose goals
    ``goal_source(i, subgoal)`` computes just before step i runs (closed loop: a
    learned actor looking at the current observation). ``pauses`` [s]: simulated time
    held still after each step (the expert's timing noise). ``on_step(i, outcome)`` is
    called after each step (progress, pictures).
    """
    t_wall = time.perf_counter()
    t_sim = sim.time
    initial = sim.block_positions()
    steps: list[StepOutcome] = []
    for i, item in enumerate(plan):
        t0 = time.perf_counter()
        if isinstance(item, Subgoal):
            if goal_source is None:
                raise ValueError("a plan of bare subgoals needs a goal_source")
            sg, pg = item, goal_source(i, item)
        else:
            sg, pg = item
        res = controller.execute(sim, pg)
        if pauses is not None and pauses[i] > 0:
            sim.step(int(round(pauses[i] / CONTROL_DT)))
        pos, quat = sim.grip_pose()
        out = StepOutcome(sg, pg, res, pos, quat, time.perf_counter() - t0,
                          true_goals[i] if true_goals is not None else None)
        steps.append(out)
        if on_step is not None:
            on_step(i, out)
    sim.step(int(round(FINAL_SETTLE_S / CONTROL_DT)))
    final = sim.block_positions()
    xy, z = placement_error(goal, final)
    return EpisodeResult(goal, steps, initial, final, xy, z, is_success(xy, z),
                         sim.time - t_sim, time.perf_counter() - t_wall)
