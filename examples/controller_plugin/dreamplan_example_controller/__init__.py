"""An example dreamplan controller plugin: linear interpolation in joint space."""

from __future__ import annotations

import math
import time

from dreamplan.control.base import ControlResult, Controller, Recorder, apply_gripper
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import PoseGoal

__all__ = ["JointInterpController"]


class JointInterpController(Controller):
    """IK to the goal, then a straight joint-space line at ``joint_speed`` [rad/s]."""

    name = "joint-interp"
    description = "example plugin: IK goal, straight line in joint space, no collision checks"

    def __init__(self, joint_speed: float = 1.0) -> None:
        self.joint_speed = joint_speed

    def execute(self, sim: Sim, goal: PoseGoal) -> ControlResult:
        t0 = time.perf_counter()
        rec = Recorder(sim)
        ik = sim.kinematics.solve(goal.position, goal.quaternion, sim.arm_q)
        planning = time.perf_counter() - t0
        if not ik.ok:
            return rec.result(goal, planning, message=f"goal out of reach ({ik.position_error * 100:.1f} cm)")
        start = sim.arm_q
        span = float(abs(ik.q - start).max())
        steps = max(2, math.ceil(span / self.joint_speed / CONTROL_DT))
        for k in range(1, steps + 1):
            sim.command_arm(start + (ik.q - start) * k / steps)
            rec.step()
        rec.settle(0.6)
        apply_gripper(rec, goal.gripper)
        return rec.result(goal, planning)
