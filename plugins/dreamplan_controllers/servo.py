"""``servo``: a scripted Cartesian servo, straight line in task space, differential IK with mink.

Each control period the target moves along the straight line (and the slerp of the
orientations) from the start pose to the goal; mink (the MuJoCo differential
inverse-kinematics library) solves for the joint velocities that move the grip site
towards it, as a quadratic programme with the joints' limits as constraints and a
low-cost posture task pulling the arm towards the robot's home posture in the null
space of the grip-site task (a 7-joint arm has one redundant degree of freedom). The
IK runs on a model of the robot alone (:func:`dreamplan.robots.mjcf.robot_only_xml`),
so it never sees a block.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan._deps import require
from dreamplan.control.base import ControlResult, Controller, FailureKind, Recorder, apply_gripper
from dreamplan.geometry import quat_angle
from dreamplan.sim.kinematics import orientation_error
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import PoseGoal

__all__ = ["ServoController", "slerp", "MinkArm"]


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


class MinkArm:
    """Differential IK of one robot's grip site with mink, on a model of the robot alone.

    ``posture_cost``: weight of the pull towards the home posture (per radian, against
    1 per metre and per radian of grip-site error); ``damping``: the QP's Levenberg-
    Marquardt damping. Joint values are the arm joints, (n,) [rad].
    """

    _cache: dict[Any, Any] = {}

    def __init__(self, sim: Sim, posture_cost: float = 1e-2, damping: float = 1e-3) -> None:
        from dreamplan.robots.mjcf import robot_only_xml

        mj = _mujoco()
        self.mink = mink = require("mink")
        robot = sim.robot
        key = (robot, posture_cost)
        if key not in MinkArm._cache:
            model = mj.MjModel.from_xml_string(robot_only_xml(robot))
            MinkArm._cache.clear()
            MinkArm._cache[key] = model
        self.model = model = MinkArm._cache[key]
        jid = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, n) for n in robot.arm_joints]
        self.qadr = model.jnt_qposadr[jid].copy()
        self.site = robot.site
        self.damping = damping
        self.config = mink.Configuration(model)
        home = self.config.q.copy()
        home[self.qadr] = robot.home
        self.frame = mink.FrameTask(
            frame_name=robot.site, frame_type="site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-2
        )
        self.posture = mink.PostureTask(model, cost=posture_cost)
        self.posture.set_target(home)
        self.limits = [mink.ConfigurationLimit(model)]
        q = self.config.q.copy()
        q[self.qadr] = sim.arm_q
        self.config.update(q)

    @property
    def q(self) -> np.ndarray:
        """The arm joints of the IK's configuration (n,) [rad]."""
        return self.config.q[self.qadr].copy()

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Grip site position (3,) [m] and quaternion (4,) of the IK's configuration."""
        T = self.config.get_transform_frame_to_world(self.site, "site")
        return np.asarray(T.translation()), np.asarray(T.rotation().wxyz)

    def step(self, pos: np.ndarray, quat: np.ndarray, dt: float = CONTROL_DT, posture: bool = True) -> np.ndarray:
        """One IK step of ``dt`` [s] towards the pose (with the posture task unless
        ``posture`` is false); returns the new arm joints."""
        mink = self.mink
        self.frame.set_target(
            mink.SE3.from_rotation_and_translation(mink.SO3(np.asarray(quat, float)), np.asarray(pos, float))
        )
        tasks = [self.frame, self.posture] if posture else [self.frame]
        vel = mink.solve_ik(self.config, tasks, dt, solver="daqp", damping=self.damping, limits=self.limits)
        self.config.integrate_inplace(vel, dt)
        return self.q

    def converge(
        self, pos: np.ndarray, quat: np.ndarray, *, iterations: int = 300, tol_pos: float = 5e-4, tol_rot: float = 5e-3
    ) -> tuple[bool, float, float]:
        """Iterate onto the pose, the grip-site task alone (the posture task would hold the
        site a little off it); (met the tolerances, position error [m], rotation error [rad])."""
        ep = er = math.inf
        for _ in range(iterations):
            p, r = self.pose()
            ep = float(np.linalg.norm(np.asarray(pos) - p))
            er = float(np.linalg.norm(orientation_error(np.asarray(quat, float), r)))
            if ep < tol_pos and er < tol_rot:
                return True, ep, er
            self.step(pos, quat, dt=0.05, posture=False)
        return False, ep, er


class ServoController(Controller):
    """Straight-line Cartesian servo with differential IK (mink: joint limits as
    constraints, the home posture in the null space).

    speed: linear speed [m/s]; angular_speed: [rad/s]; the path follows a smooth
    (minimum-jerk) time profile and ends with a settle of at most ``settle_s`` [s];
    posture_cost: weight of the pull towards the robot's home posture.
    """

    name = "servo"
    description = "scripted Cartesian servo: straight line in task space, differential IK (mink)"

    def __init__(
        self, speed: float = 0.3, angular_speed: float = 2.0, settle_s: float = 0.6, posture_cost: float = 0.01
    ) -> None:
        for what, value in (("speed", speed), ("angular_speed", angular_speed)):
            if not value > 0:
                raise ValueError(f"{what} must be > 0, got {value}")
        if not settle_s >= 0:
            raise ValueError(f"settle_s must be >= 0, got {settle_s}")
        if not posture_cost >= 0:
            raise ValueError(f"posture_cost must be >= 0, got {posture_cost}")
        require("mink")
        self.speed = speed
        self.angular_speed = angular_speed
        self.settle_s = settle_s
        self.posture_cost = posture_cost

    def execute(self, sim: Sim, goal: PoseGoal) -> ControlResult:
        rec = Recorder(sim)
        t = time.perf_counter()
        ik = MinkArm(sim, self.posture_cost)
        ik_time = time.perf_counter() - t  # wall time spent in inverse kinematics: the servo's "planning"
        p0, r0 = sim.grip_pose()
        p1, r1 = np.asarray(goal.position, float), np.asarray(goal.quaternion, float)
        duration = max(float(np.linalg.norm(p1 - p0)) / self.speed, quat_angle(r0, r1) / self.angular_speed, 0.2)
        n = int(math.ceil(duration / CONTROL_DT))
        for k in range(1, n + 1):
            u = k / n
            s = u * u * u * (10 - 15 * u + 6 * u * u)  # minimum-jerk profile
            t = time.perf_counter()
            q = ik.step(p0 + s * (p1 - p0), slerp(r0, r1, s))
            ik_time += time.perf_counter() - t
            sim.command_arm(q)
            rec.step(1)
        # converge the command onto the goal itself, then let the arm catch up
        t = time.perf_counter()
        ok, ep, _ = ik.converge(p1, r1)
        ik_time += time.perf_counter() - t
        sim.command_arm(ik.q)
        rec.settle(self.settle_s)
        if not ok:
            return rec.result(
                goal,
                ik_time,
                failure=FailureKind.UNREACHABLE,
                message=(f"goal out of reach: inverse kinematics stops {ep * 100:.1f} cm away"),
            )
        apply_gripper(rec, goal.gripper)
        return rec.result(goal, ik_time)
