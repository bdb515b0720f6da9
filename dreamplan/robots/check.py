"""Does a described robot work here? The check ``dreamplan robots check`` runs.

A robot passes when, in seeded tabletop scenes:

- **builds**: its MJCF goes into a scene and has every joint, actuator and site its
  description names, and it starts in every probe scene (the seeded start point
  reached pointing down);
- **holds still**: with its gravity compensation and gains, standing at its start pose
  for 1 s it sags less than 1 cm at the grip point;
- **gripper**: the gripper opens to at least 90 % and closes to at most 10 % of its
  range, and its stroke leaves a cube 1 cm of room on each side;
- **reaches**: a top-down grasp (inverse kinematics) reaches every point of a grid over
  the blocks' workspace at a block's height and at the hover height above a
  three-block tower, and every corner of the workspace its description claims;
- **grasps and lifts**: ``rrt-connect`` aligns above a block, grasps it and lifts it
  :data:`~dreamplan.tasks.LIFT_HEIGHT`, the block held between both fingers, in each
  probe scene;
- **stays in view**: the workspace camera sees every block at the start (the robot
  hides none of them) and the grip point is inside the image while a block is lifted.

Lengths in metres (messages in cm).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dreamplan.control import DEFAULT_CONTROLLER
from dreamplan.control.expert import expert_plan
from dreamplan.control.registry import create
from dreamplan.errors import DreamplanError
from dreamplan.geometry import quat_from_yaw_top_down
from dreamplan.robots.description import RobotDescription
from dreamplan.robots.registry import resolve_robot
from dreamplan.sim.camera import OBS_SIZE, CameraModel, visible_pixels
from dreamplan.sim.loader import load_scene
from dreamplan.sim.scene import WORKSPACE_X, WORKSPACE_Y
from dreamplan.tasks import BLOCK_SIZE, HOVER_HEIGHT, LIFT_HEIGHT, Goal

__all__ = ["CheckItem", "RobotCheck", "check_robot", "PROBE_SEEDS", "MIN_BLOCK_PIXELS"]

PROBE_SEEDS = (0, 1, 2)  #: training-range scenes the check runs in (never evaluation seeds)
MIN_BLOCK_PIXELS = 12  #: a block counts as seen with this many pixels at the observation size
_SAG_M = 0.01
_GRID = 4  #: grid points per workspace side


@dataclass(frozen=True)
class CheckItem:
    """One check: its name, whether it passed and what was measured (one line)."""

    name: str
    ok: bool
    detail: str


@dataclass(frozen=True)
class RobotCheck:
    """Every check of one robot, in order; ``seconds``: wall time of the check [s]."""

    robot: str
    source: str
    items: tuple[CheckItem, ...]
    seconds: float

    @property
    def passed(self) -> bool:
        return all(i.ok for i in self.items)

    def as_dict(self) -> dict:
        return {
            "robot": self.robot,
            "source": self.source,
            "passed": self.passed,
            "seconds": round(self.seconds, 2),
            "checks": [{"name": i.name, "ok": i.ok, "detail": i.detail} for i in self.items],
        }


def _reach_item(sim, robot: RobotDescription) -> CheckItem:
    kin = sim.kinematics
    rng = np.random.default_rng(0)
    heights = (BLOCK_SIZE / 2, BLOCK_SIZE / 2 + 2 * BLOCK_SIZE + HOVER_HEIGHT)
    points = [
        (x, y, z) for x in np.linspace(*WORKSPACE_X, _GRID) for y in np.linspace(*WORKSPACE_Y, _GRID) for z in heights
    ]
    ws = robot.workspace
    points += [(x, y, z) for x in ws.x for y in ws.y for z in ws.z]
    missed = []
    for p in points:
        yaw = float(np.arctan2(p[1], p[0]))
        if not kin.solve(np.array(p), quat_from_yaw_top_down(yaw), kin.facing(np.array(p[:2])), rng=rng).ok:
            missed.append(p)
    n = len(points)
    if not missed:
        return CheckItem(
            "reaches",
            True,
            f"top-down grasps reach all {n} probe points (the blocks' workspace, "
            "and the corners of the workspace the description claims)",
        )
    first = ", ".join(f"({x:.2f}, {y:.2f}, {z:.2f})" for x, y, z in missed[:3])
    return CheckItem("reaches", False, f"{len(missed)} of {n} probe points out of reach, e.g. {first} m")


def _grasp_lift(seed: int, robot: RobotDescription) -> tuple[bool, str, bool, str]:
    """Grasp and lift red in scene ``seed``: (lifted, detail, in view, detail)."""
    sim = load_scene(seed=seed, robot=robot)
    ctrl = create(DEFAULT_CONTROLLER)
    z0 = float(sim.block_poses()["red"].position[2])
    for step in expert_plan(Goal("red", "blue"), sim.block_poses())[:3]:
        res = ctrl.execute(sim, step.goal)
        if not res.reached:
            return False, f"seed {seed}: {step.subgoal.verb} red not reached: {res.message}", True, ""
    held, z = sim.held_block(), float(sim.block_poses()["red"].position[2])
    lifted = held == "red" and z - z0 > 0.8 * LIFT_HEIGHT
    detail = (
        f"seed {seed}: red lifted {(z - z0) * 100:.1f} cm, held between both fingers"
        if lifted
        else f"seed {seed}: after the lift red is {(z - z0) * 100:.1f} cm above its rest and "
        f"{'held' if held == 'red' else 'not held'}"
    )
    u, v = CameraModel.from_sim(sim).project(sim.grip_pose()[0], OBS_SIZE)[0]
    inside = bool(0 <= u < OBS_SIZE and 0 <= v < OBS_SIZE)
    return lifted, detail, inside, f"seed {seed}: grip point at pixel ({u:.0f}, {v:.0f}) of {OBS_SIZE}"


def check_robot(robot: "RobotDescription | str | Path") -> RobotCheck:
    """Run every check on ``robot`` (a description, a registered name or the path of a
    robot TOML file); a description that cannot be read raises
    :class:`~dreamplan.robots.description.RobotError`, a robot that fails a check is
    reported, not raised."""
    t0 = time.perf_counter()
    desc = resolve_robot(robot)
    items: list[CheckItem] = []

    def done() -> RobotCheck:
        return RobotCheck(desc.name, desc.source, tuple(items), time.perf_counter() - t0)

    sims = []
    try:
        for seed in PROBE_SEEDS:
            sims.append(load_scene(seed=seed, robot=desc))
    except DreamplanError as exc:
        items.append(CheckItem("builds", False, str(exc)))
        return done()
    items.append(
        CheckItem(
            "builds",
            True,
            f"scenes {', '.join(map(str, PROBE_SEEDS))} built; "
            f"{desc.n_joints} arm joints, gripper {desc.gripper.actuator!r}",
        )
    )
    sim = sims[0]
    p0 = sim.grip_pose()[0]
    sim.step(100)
    sag = float(np.linalg.norm(sim.grip_pose()[0] - p0))
    items.append(
        CheckItem(
            "holds still",
            sag < _SAG_M,
            f"the grip point moved {sag * 100:.2f} cm in 1 s at the start pose (limit {_SAG_M * 100:.0f} cm)",
        )
    )
    sim.command_gripper(1.0)
    sim.step(40)
    opened = sim.gripper_opening
    sim.command_gripper(0.0)
    sim.step(40)
    closed = sim.gripper_opening
    room = desc.gripper.stroke_m - BLOCK_SIZE
    ok = opened >= 0.9 and closed <= 0.1 and room >= 0.02
    items.append(
        CheckItem(
            "gripper",
            ok,
            f"opens to {opened:.2f}, closes to {closed:.2f} of its range; stroke "
            f"{desc.gripper.stroke_m * 100:.1f} cm leaves a "
            f"{BLOCK_SIZE * 100:.1f} cm cube {room * 50:.1f} cm a side (need 1)",
        )
    )
    sim.reset()
    items.append(_reach_item(sim, desc))
    seen = [min(visible_pixels(s).values()) for s in sims]
    lifts = [_grasp_lift(seed, desc) for seed in PROBE_SEEDS]
    items.append(CheckItem("grasps and lifts", all(lf[0] for lf in lifts), "; ".join(lf[1] for lf in lifts)))
    in_view = min(seen) >= MIN_BLOCK_PIXELS and all(lf[2] for lf in lifts)
    items.append(
        CheckItem(
            "stays in view",
            in_view,
            f"at the start every block shows at least {min(seen)} pixels (need {MIN_BLOCK_PIXELS}); "
            + "; ".join(lf[3] for lf in lifts),
        )
    )
    return done()
