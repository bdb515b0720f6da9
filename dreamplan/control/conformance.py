"""A public conformance check for controllers.

Plugin authors run it on their own controller::

    from dreamplan.control.conformance import check_controller
    check_controller(MyController)          # raises ConformanceError listing failures

dreamplan's own tests run it over every registered controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from dreamplan.control.base import (
    REACH_TOLERANCE_M,
    ControlResult,
    Controller,
    FailureKind,
    pose_error,
    result_problems,
)
from dreamplan.errors import PluginError
from dreamplan.control.registry import validate
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import HOVER_HEIGHT, Goal, PoseGoal, true_pose_goals

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.robots.description import RobotDescription

__all__ = ["ConformanceError", "ConformanceReport", "check_controller"]


class ConformanceError(PluginError):
    """A controller that does not behave as the interface promises."""


@dataclass(frozen=True)
class ConformanceReport:
    """What the check measured: reach error [m] and simulated time [s] per probe."""

    name: str
    reach_error_m: float
    reach_time_s: float
    unreachable_message: str
    unreachable_failure: FailureKind


def _result_problems(res: object, label: str, n_joints: int) -> list[str]:
    return [f"{label}: {p}" for p in result_problems(res, n_joints)]


def check_controller(
    controller: type[Controller] | Controller, *, seed: int = 0, robot: "RobotDescription | str | None" = None
) -> ConformanceReport:
    """Run the controller on probe goals in a seeded scene with ``robot`` (a description,
    a registered name or a robot TOML path; None: the capsule arm); raise on any violation.
    dreamplan's tests run it for every registered controller on every registered robot.

    Checks: the class declares ``name`` and a one-line ``description``; it is
    constructible without arguments; on a reachable goal (above a block, gripper
    half open) it returns a :class:`ControlResult` whose reported error matches the
    measured one, reaches within tolerance with ``failure`` NONE, advances simulated
    time and applies the gripper command; on an unreachable goal it reports
    ``reached=False`` with a message and a :class:`~dreamplan.control.base.FailureKind`
    other than NONE instead of raising. Every result must be consistent: ``reached``
    exactly when ``failure`` is NONE.
    """
    cls = controller if isinstance(controller, type) else type(controller)
    problems = validate(cls, getattr(cls, "name", ""))
    if problems:
        raise ConformanceError(f"controller {cls.__name__}: " + "; ".join(problems))
    try:
        ctrl = controller() if isinstance(controller, type) else controller
    except Exception as exc:
        raise ConformanceError(f"controller {cls.name!r} is not constructible without arguments: {exc}") from exc

    sim = load_scene(seed=seed, robot=robot)
    align = true_pose_goals(Goal("red", "blue"), sim.block_poses())[0]
    goal = PoseGoal(align.position, align.quaternion, 0.5)
    t0 = sim.time
    try:
        res = ctrl.execute(sim, goal)
    except Exception as exc:
        raise ConformanceError(f"controller {cls.name!r} raised on a reachable goal: {exc!r}") from exc
    problems = _result_problems(res, "reachable goal", sim.robot.n_joints)
    if not problems:
        ep, _ = pose_error(sim, goal)
        if abs(ep - res.position_error_m) > 1e-3:
            problems.append(f"reachable goal: reported error {res.position_error_m:.4f} m, measured {ep:.4f} m")
        if not res.reached or ep > REACH_TOLERANCE_M:
            problems.append(f"reachable goal {HOVER_HEIGHT} m above a block not reached: {res.message}")
        if sim.time <= t0:
            problems.append("simulated time did not advance (did the controller reset the simulation?)")
        if abs(sim.gripper_opening - 0.5) > 0.1:
            problems.append(f"gripper command 0.5 not applied (opening {sim.gripper_opening:.2f})")
    far = PoseGoal((3.0, 0.0, 0.5), align.quaternion, 1.0)
    try:
        bad = ctrl.execute(sim, far)
    except Exception as exc:
        raise ConformanceError(
            f"controller {cls.name!r} raised on an unreachable goal instead of reporting it: {exc!r}"
        ) from exc
    problems += _result_problems(bad, "unreachable goal", sim.robot.n_joints)
    if isinstance(bad, ControlResult) and bad.reached:
        problems.append("unreachable goal 3 m away reported as reached")
    if problems:
        on = "" if sim.robot.name == "capsule-arm" else f" with robot {sim.robot.name!r}"
        raise ConformanceError(f"controller {cls.name!r} fails conformance{on}: " + "; ".join(problems))
    return ConformanceReport(cls.name, res.position_error_m, res.execution_time_s, bad.message, bad.failure)
