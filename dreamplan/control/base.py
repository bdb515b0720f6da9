"""The controller seam: drive the arm to an end-effector goal, then apply the gripper.

A controller is a class deriving from :class:`Controller`, registered under the
``dreamplan.controllers`` entry-point group (see :mod:`dreamplan.control.registry`).
:func:`dreamplan.control.conformance.check_controller` is the check every registered
controller must pass.
"""

from __future__ import annotations

import abc
import enum
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from dreamplan.sim.kinematics import orientation_error
from dreamplan.sim.simulator import CONTROL_DT

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.sim.simulator import Sim
    from dreamplan.tasks import PoseGoal

__all__ = [
    "Controller",
    "ControlResult",
    "FailureKind",
    "result_problems",
    "REACH_TOLERANCE_M",
    "REACH_TOLERANCE_RAD",
    "pose_error",
    "apply_gripper",
    "open_gripper",
    "Recorder",
]

REACH_TOLERANCE_M = 0.005  #: a goal counts as reached within this position error [m]
REACH_TOLERANCE_RAD = 0.08  #: ... and this orientation error [rad] (~4.6 deg)


class FailureKind(str, enum.Enum):
    """Why a step did not reach its goal; what evaluation classifies failures by.

    A controller sets one of the first six on its :class:`ControlResult`; the last
    four are set by dreamplan itself, which runs the controller as untrusted code and
    checks the step's outcome (:func:`dreamplan.execution.episode.execute_plan`). The values are the strings
    stored in ``report.json`` and in evaluation records.
    """

    NONE = "none"  #: the goal was reached (``reached=True``)
    UNREACHABLE = "unreachable"  #: no arm configuration puts the grip site on the goal
    GOAL_IN_COLLISION = "goal_in_collision"  #: every configuration reaching the goal collides
    PLANNING_TIMEOUT = "planning_timeout"  #: the motion planner found no path within its time limit
    STOPPED_SHORT = "stopped_short"  #: the arm moved but ended outside the reach tolerances
    OTHER = "other"  #: any other reason the controller gives in its message
    CONTROLLER_ERROR = "controller_error"  #: execute() raised, or returned something invalid
    STEP_TIMEOUT = "step_timeout"  #: execute() did not return within dreamplan's per-step time limit
    NOT_HOLDING = "not_holding"  #: after a grasp, lift or move the gripper does not hold the step's block
    NOT_ACHIEVED = "not_achieved"  #: the step monitor saw (camera, joint state) that the subgoal was not achieved

    @property
    def is_planning(self) -> bool:
        """A failure of the controller's planning: unreachable, in collision, out of time."""
        return self in (FailureKind.UNREACHABLE, FailureKind.GOAL_IN_COLLISION, FailureKind.PLANNING_TIMEOUT)

    @property
    def is_controller_error(self) -> bool:
        """The controller misbehaved as code (raised, invalid result, hung)."""
        return self in (FailureKind.CONTROLLER_ERROR, FailureKind.STEP_TIMEOUT)


@dataclass(frozen=True)
class ControlResult:
    """What happened when a controller executed one end-effector goal.

    reached: the final pose is within the reach tolerances.
    position_error_m / rotation_error_rad: final grip-site error [m], [rad].
    planning_time_s: wall time spent planning [s]; execution_time_s: simulated time
    spent moving [s]. trajectory: (T, n) measured arm joint angles [rad], one row
    per control period (n: the robot's arm joints, 7 for both built-in robots).
    message: why a goal was not reached ("" when reached).
    note: what the controller did other than asked, e.g. a goal raised out of
    collision ("" when nothing). failure: why the goal was not reached,
    :attr:`FailureKind.NONE` exactly when ``reached`` is true.
    """

    reached: bool
    position_error_m: float
    rotation_error_rad: float
    planning_time_s: float
    execution_time_s: float
    trajectory: np.ndarray = field(repr=False)
    message: str = ""
    note: str = ""
    failure: FailureKind = FailureKind.NONE


def result_problems(res: object, n_joints: int = 7) -> list[str]:
    """What is wrong with ``res`` as a controller's result (empty: nothing).

    A valid result is a :class:`ControlResult` with a finite (T, ``n_joints``) trajectory
    (the robot's arm joints; pass ``sim.robot.n_joints``),
    finite non-negative errors and times, string message and note, a
    :class:`FailureKind`, ``failure`` NONE exactly when ``reached``, and a message
    whenever the goal was not reached.
    """
    if not isinstance(res, ControlResult):
        return [f"execute() returned {type(res).__name__}, not ControlResult"]
    p = []
    try:
        traj = np.asarray(res.trajectory, dtype=float)
        if traj.ndim != 2 or traj.shape[1] != n_joints or len(traj) < 1 or not np.isfinite(traj).all():
            p.append(f"trajectory must be a finite (T, {n_joints}) array, got shape {traj.shape}")
    except (TypeError, ValueError):
        p.append(f"trajectory must be a finite (T, {n_joints}) array, got {type(res.trajectory).__name__}")
    for f in ("position_error_m", "rotation_error_rad", "planning_time_s", "execution_time_s"):
        v = getattr(res, f)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            p.append(f"{f} must be a non-negative number, got {v!r}")
    if not isinstance(res.reached, (bool, np.bool_)):
        p.append(f"reached must be a bool, got {res.reached!r}")
    for f in ("message", "note"):
        if not isinstance(getattr(res, f), str):
            p.append(f"{f} must be a str, got {type(getattr(res, f)).__name__}")
    if not isinstance(res.failure, FailureKind):
        p.append(f"failure must be a dreamplan.control.base.FailureKind, got {res.failure!r}")
    elif bool(res.reached) != (res.failure is FailureKind.NONE):
        p.append(
            f"reached={bool(res.reached)} contradicts failure={res.failure.value!r} "
            "(failure must be NONE exactly when the goal was reached)"
        )
    if not res.reached and not res.message:
        p.append("a goal not reached must come with a message saying why")
    return p


class Controller(abc.ABC):
    """Drives the simulated arm to a :class:`~dreamplan.tasks.PoseGoal`.

    Subclasses set ``name`` (the registry name) and ``description`` (one line), are
    constructible without arguments (settings are keyword arguments with defaults,
    which ``--controller-option key=value`` reaches) and implement :meth:`execute`. A controller must
    not read object poses from the simulation beyond collision geometry; it must
    leave the simulation stepped forward in time, never reset it.

    A controller works for any robot: it finds what it needs on the simulation it is
    given (``sim.robot``, the :class:`~dreamplan.robots.description.RobotDescription`:
    joint names, home posture, gripper; ``sim.kinematics``, ``sim.arm_q``,
    ``sim.robot_geoms``, ``sim.finger_geoms``), never in constants of one arm.
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""

    @abc.abstractmethod
    def execute(self, sim: "Sim", goal: "PoseGoal") -> ControlResult:
        """Move the grip site to ``goal``, apply ``goal.gripper``, report what happened."""


def pose_error(sim: "Sim", goal: "PoseGoal") -> tuple[float, float]:
    """Position [m] and orientation [rad] error of the grip site against ``goal``."""
    pos, quat = sim.grip_pose()
    ep = float(np.linalg.norm(np.asarray(goal.position) - pos))
    er = float(np.linalg.norm(orientation_error(np.asarray(goal.quaternion), quat)))
    return ep, er


class Recorder:
    """Collects the measured arm trajectory and simulated time of one execution."""

    def __init__(self, sim: "Sim") -> None:
        self.sim = sim
        self.rows: list[np.ndarray] = [sim.arm_q]
        self.t0 = sim.time
        self.wall0 = time.perf_counter()

    def step(self, periods: int = 1) -> None:
        for _ in range(periods):
            self.sim.step(1)
            self.rows.append(self.sim.arm_q)

    def settle(self, max_time: float = 1.0, tol: float = 0.02) -> None:
        """Step until the arm is still (joint speed < ``tol`` rad/s) or ``max_time`` [s]."""
        for _ in range(int(round(max_time / CONTROL_DT))):
            self.step(1)
            if float(np.max(np.abs(self.sim.data.qvel[self.sim.arm_dof_adr]))) < tol:
                break

    def result(
        self,
        goal: "PoseGoal",
        planning_time_s: float,
        message: str = "",
        note: str = "",
        failure: FailureKind | None = None,
    ) -> ControlResult:
        """The result against ``goal``, measured now.

        Pass ``failure`` (with a ``message``) when the controller gave up; without
        it, a ``message`` counts as :attr:`FailureKind.OTHER`. When neither is given
        the measured error decides: within the tolerances the goal is reached,
        otherwise the failure is :attr:`FailureKind.STOPPED_SHORT`.
        """
        ep, er = pose_error(self.sim, goal)
        if failure is FailureKind.NONE:
            failure = None
        if failure is None and message:
            failure = FailureKind.OTHER
        reached = failure is None and ep <= REACH_TOLERANCE_M and er <= REACH_TOLERANCE_RAD
        if not reached and failure is None:
            failure = FailureKind.STOPPED_SHORT
        if not reached and not message:
            message = f"stopped {ep * 100:.2f} cm / {np.degrees(er):.1f} deg from the goal"
        return ControlResult(
            reached=reached,
            position_error_m=ep,
            rotation_error_rad=er,
            planning_time_s=planning_time_s,
            execution_time_s=self.sim.time - self.t0,
            trajectory=np.asarray(self.rows, dtype=np.float32),
            message=message,
            note=note,
            failure=FailureKind.NONE if reached else failure,
        )


def open_gripper(sim: "Sim", wait_s: float = 0.35) -> None:
    """Open the gripper with the arm held still, and wait ``wait_s`` simulated seconds
    (what recovery does before going back to a block the hand lost)."""
    sim.command_gripper(1.0)
    sim.step(int(round(wait_s / CONTROL_DT)))


def apply_gripper(rec: Recorder, command: float, wait_s: float = 0.35) -> None:
    """Command the gripper and let the fingers move for ``wait_s`` simulated seconds."""
    if abs(rec.sim.gripper_command - command) < 1e-6:
        return
    rec.sim.command_gripper(command)
    rec.step(int(round(wait_s / CONTROL_DT)))
