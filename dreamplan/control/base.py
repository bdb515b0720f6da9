"""The controller seam: drive the arm to an end-effector goal, then apply the gripper.

A controller is a class deriving from :class:`Controller`, registered under the
``dreamplan.controllers`` entry-point group (see :mod:`dreamplan.control.registry`).
:func:`dreamplan.control.conformance.check_controller` is the check every registered
controller must pass.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from dreamplan.sim.kinematics import orientation_error

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.sim.simulator import Sim
    from dreamplan.tasks import PoseGoal

__all__ = [
    "Controller",
    "ControlResult",
    "REACH_TOLERANCE_M",
    "REACH_TOLERANCE_RAD",
    "pose_error",
    "apply_gripper",
    "Recorder",
]

REACH_TOLERANCE_M = 0.005  #: a goal counts as reached within this position error [m]
REACH_TOLERANCE_RAD = 0.08  #: ... and this orientation error [rad] (~4.6 deg)


@dataclass(frozen=True)
class ControlResult:
    """What happened when a controller executed one end-effector goal.

    reached: the final pose is within the reach tolerances.
    position_error_m / rotation_error_rad: final grip-site error [m], [rad].
    planning_time_s: wall time spent planning [s]; execution_time_s: simulated time
    spent moving [s]. trajectory: (T, 7) measured arm joint angles [rad], one row
    per control period. message: why a goal was not reached ("" when reached).
    note: what the controller did other than asked, e.g. a goal raised out of
    collision ("" when nothing).
    """

    reached: bool
    position_error_m: float
    rotation_error_rad: float
    planning_time_s: float
    execution_time_s: float
    trajectory: np.ndarray = field(repr=False)
    message: str = ""
    note: str = ""


class Controller(abc.ABC):
    """Drives the simulated arm to a :class:`~dreamplan.tasks.PoseGoal`.

    Subclasses set ``name`` (the registry name) and ``description`` (one line), are
    constructible without arguments and implement :meth:`execute`. A controller must
    not read object poses from the simulation beyond collision geometry; it must
    leave the simulation stepped forward in time, never reset it.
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
        from dreamplan.sim.simulator import CONTROL_DT

        for _ in range(int(round(max_time / CONTROL_DT))):
            self.step(1)
            if float(np.max(np.abs(self.sim.data.qvel[self.sim.arm_dof_adr]))) < tol:
                break

    def result(self, goal: "PoseGoal", planning_time_s: float, message: str = "", note: str = "") -> ControlResult:
        ep, er = pose_error(self.sim, goal)
        reached = ep <= REACH_TOLERANCE_M and er <= REACH_TOLERANCE_RAD and not message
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
        )


def apply_gripper(rec: Recorder, command: float, wait_s: float = 0.35) -> None:
    """Command the gripper and let the fingers move for ``wait_s`` simulated seconds."""
    from dreamplan.sim.scene import GRIPPER_MAX_OPENING
    from dreamplan.sim.simulator import CONTROL_DT

    if abs(rec.sim.data.ctrl[rec.sim.gripper_act] / GRIPPER_MAX_OPENING - command) < 1e-6:
        return
    rec.sim.command_gripper(command)
    rec.step(int(round(wait_s / CONTROL_DT)))
