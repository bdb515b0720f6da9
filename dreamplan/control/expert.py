"""The scripted expert: the true plan, optionally made sub-optimal by noise.

``noise`` = 0 executes the exact true goals (the published Oracle condition).
``noise`` > 0 perturbs every goal's position (sigma = ``noise`` x 6 mm per axis) and
yaw (sigma = ``noise`` x 0.08 rad), and the timing (a random pause of up to
``noise`` x 0.4 s after each step), as the published expert was slightly sub-optimal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dreamplan.geometry import quat_mul
from dreamplan.tasks import BlockPose, Goal, PoseGoal, Subgoal, true_plan, true_pose_goals

__all__ = ["ExpertStep", "expert_plan"]

POSITION_SIGMA_M = 0.006  #: position noise per axis at noise = 1 [m]
YAW_SIGMA_RAD = 0.08  #: yaw noise at noise = 1 [rad]
PAUSE_MAX_S = 0.4  #: longest pause after a step at noise = 1 [s]


@dataclass(frozen=True)
class ExpertStep:
    """One step the expert executes: the subgoal, the true goal, the executed goal
    (perturbed when noisy) and the pause after it [s]."""

    subgoal: Subgoal
    true_goal: PoseGoal
    goal: PoseGoal
    pause_s: float


def expert_plan(
    goal: Goal, blocks: dict[str, BlockPose], *, noise: float = 0.0, rng: np.random.Generator | None = None
) -> list[ExpertStep]:
    """The expert's five steps for ``goal`` given the initial block poses."""
    if noise < 0:
        raise ValueError("noise must be >= 0")
    rng = rng or np.random.default_rng(0)
    steps = []
    for sg, pg in zip(true_plan(goal), true_pose_goals(goal, blocks)):
        executed, pause = pg, 0.0
        if noise > 0:
            dp = rng.normal(0.0, noise * POSITION_SIGMA_M, 3)
            dyaw = float(rng.normal(0.0, noise * YAW_SIGMA_RAD))
            dq = np.array([math.cos(dyaw / 2), 0.0, 0.0, math.sin(dyaw / 2)])
            q = quat_mul(dq, np.asarray(pg.quaternion))
            executed = PoseGoal(tuple(np.asarray(pg.position) + dp), tuple(q / np.linalg.norm(q)), pg.gripper)
            pause = float(rng.uniform(0.0, noise * PAUSE_MAX_S))
        steps.append(ExpertStep(sg, pg, executed, pause))
    return steps
