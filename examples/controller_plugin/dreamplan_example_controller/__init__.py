"""An example dreamplan controller plugin: linear interpolation in joint space."""

from __future__ import annotations

import math
import time

from dreamplan.control.base import ControlResult, Controller, FailureKind, Recorder, apply_gripper
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import PoseGoal

__all__ = ["JointInterpController"]


class JointInterpController(Controller):
    """IK to the goal, then a straight joint-space line at ``joint_speed`` [rad/s].

    Settings (keyword arguments with defaults, reachable as ``--controller-option
    KEY=VALUE``): joint_speed: peak joint speed [rad/s]; settle_s: longest wait for
    the arm to come to rest at the end [s].
    """

    name = "joint-interp"
    description = "example plugin: IK goal, straight line in joint space, no collision checks"

    def __init__(self, joint_speed: float = 1.0, settle_s: float = 0.6) -> None:
        if not joint_speed > 0:
            raise ValueError(f"joint_speed must be > 0 rad/s, got {joint_speed}")
        if not settle_s >= 0:
            raise ValueError(f"settle_s must be >= 0 s, got {settle_s}")
        self.joint_speed = joint_speed
        self.settle_s = settle_s

    def execute(self, sim: Sim, goal: PoseGoal) -> ControlResult:
        t0 = time.perf_counter()
        rec = Recorder(sim)
        ik = sim.kinematics.solve(goal.position, goal.quaternion, sim.arm_q)
        planning = time.perf_counter() - t0
        if not ik.ok:
            # say why, and which kind of failure it is: evaluation classifies by the kind
            return rec.result(
                goal,
                planning,
                failure=FailureKind.UNREACHABLE,
                message=f"no joint solution, {ik.position_error * 100:.1f} cm short",
            )
        start = sim.arm_q
        span = float(abs(ik.q - start).max())
        steps = max(2, math.ceil(span / self.joint_speed / CONTROL_DT))
        for k in range(1, steps + 1):
            sim.command_arm(start + (ik.q - start) * k / steps)
            rec.step()
        rec.settle(self.settle_s)
        apply_gripper(rec, goal.gripper)
        # no failure given: the Recorder measures the pose and reports STOPPED_SHORT
        # if the arm ended outside the reach tolerances
        return rec.result(goal, planning)
