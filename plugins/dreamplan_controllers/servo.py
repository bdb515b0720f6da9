"""``servo``: a scripted Cartesian servo, straight line in task space, differential IK."""

from __future__ import annotations

import math
import time

import numpy as np

from dreamplan.control.base import ControlResult, Controller, FailureKind, Recorder, apply_gripper
from dreamplan.geometry import quat_angle
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import PoseGoal

__all__ = ["ServoController", "slerp"]


def slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation between unit quaternions, ``s`` in [0, 1]."""
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        q = a + s * (b - a)
        return q / np.linalg.norm(q)
    th = math.acos(d)
    return (math.sin((1 - s) * th) * a + math.sin(s * th) * b) / math.sin(th)


class ServoController(Controller):
    """Straight-line Cartesian servo with damped-least-squares differential IK.

    speed: linear speed [m/s]; angular_speed: [rad/s]; the path follows a smooth
    (minimum-jerk) time profile and ends with a settle of at most ``settle_s`` [s].
    """

    name = "servo"
    description = "scripted Cartesian servo: straight line in task space, differential IK"

    def __init__(self, speed: float = 0.3, angular_speed: float = 2.0, settle_s: float = 0.6) -> None:
        for what, value in (("speed", speed), ("angular_speed", angular_speed)):
            if not value > 0:
                raise ValueError(f"{what} must be > 0, got {value}")
        if not settle_s >= 0:
            raise ValueError(f"settle_s must be >= 0, got {settle_s}")
        self.speed = speed
        self.angular_speed = angular_speed
        self.settle_s = settle_s

    def execute(self, sim: Sim, goal: PoseGoal) -> ControlResult:
        rec = Recorder(sim)
        ik_time = 0.0  # wall time spent in inverse kinematics: the servo's "planning"
        kin = sim.kinematics
        p0, r0 = sim.grip_pose()
        p1, r1 = np.asarray(goal.position, float), np.asarray(goal.quaternion, float)
        duration = max(float(np.linalg.norm(p1 - p0)) / self.speed,
                       quat_angle(r0, r1) / self.angular_speed, 0.2)
        n = int(math.ceil(duration / CONTROL_DT))
        q = sim.arm_q
        for k in range(1, n + 1):
            u = k / n
            s = u * u * u * (10 - 15 * u + 6 * u * u)  # minimum-jerk profile
            target_p = p0 + s * (p1 - p0)
            target_r = slerp(r0, r1, s)
            t = time.perf_counter()
            for _ in range(2):
                q = kin.step_towards(q, target_p, target_r)
            ik_time += time.perf_counter() - t
            sim.command_arm(q)
            rec.step(1)
        # converge the command onto the goal itself, then let the arm catch up
        t = time.perf_counter()
        ik = kin.solve(p1, r1, q, restarts=0)
        ik_time += time.perf_counter() - t
        if not ik.ok:
            sim.command_arm(ik.q)
            rec.settle(self.settle_s)
            return rec.result(goal, ik_time, failure=FailureKind.UNREACHABLE, message=(
                f"goal out of reach: inverse kinematics stops {ik.position_error * 100:.1f} cm away"))
        sim.command_arm(ik.q)
        rec.settle(self.settle_s)
        apply_gripper(rec, goal.gripper)
        return rec.result(goal, ik_time)
