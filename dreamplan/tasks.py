"""The task vocabulary: colours, verbs, subgoals, end-effector goals and the metric.

A task is a goal ``(pick, place)``: put block ``pick`` on block ``place``. Its true
plan is always the five subgoals ``align, grasp, lift, move, release`` and each
subgoal has one true end-effector goal computed from the block poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dreamplan.errors import DreamplanError, UnknownNameError
from dreamplan.geometry import fold_yaw, quat_from_yaw_top_down, quat_to_mat

__all__ = [
    "COLOURS",
    "VERBS",
    "BLOCK_SIZE",
    "HOVER_HEIGHT",
    "LIFT_HEIGHT",
    "SUCCESS_XY_M",
    "SUCCESS_Z_M",
    "HORIZON",
    "EVAL_SEED_START",
    "SUBGOAL_CLASSES",
    "Goal",
    "Subgoal",
    "PoseGoal",
    "BlockPose",
    "parse_goal",
    "random_goal",
    "true_plan",
    "true_pose_goals",
    "grasp_yaw",
    "placement_error",
    "is_success",
]

COLOURS: tuple[str, ...] = ("red", "green", "yellow", "blue")
VERBS: tuple[str, ...] = ("align", "grasp", "lift", "move", "release")

BLOCK_SIZE = 0.035  #: cube edge length [m]
HOVER_HEIGHT = 0.10  #: gripper height above a block's centre for align / move [m]
LIFT_HEIGHT = 0.12  #: height the held block's centre is raised above its rest [m]
RELEASE_CLEARANCE = 0.003  #: gap left under the placed block before opening [m]
SUCCESS_XY_M = 0.015  #: published success threshold in x and y [m]
SUCCESS_Z_M = 0.005  #: published success threshold in z [m]
HORIZON = len(VERBS)  #: subgoals in one placement's plan
EVAL_SEED_START = 10000  #: scene seeds from here on are reserved for evaluation
SUBGOAL_CLASSES = len(VERBS)  #: classes per subgoal head: the verbs; the blocks and "none"


@dataclass(frozen=True)
class Goal:
    """Put block ``pick`` on top of block ``place`` (both colours)."""

    pick: str
    place: str

    def __post_init__(self) -> None:
        for c in (self.pick, self.place):
            if c not in COLOURS:
                raise UnknownNameError("colour", c, COLOURS)
        if self.pick == self.place:
            raise DreamplanError(
                f"pick and place are both {self.pick!r}: a block cannot be stacked on "
                "itself; choose two different colours"
            )

    def as_dict(self) -> dict[str, str]:
        return {"pick": self.pick, "place": self.place}


def parse_goal(text: str) -> Goal:
    """Parse ``"red:blue"`` (pick red, place it on blue)."""
    parts = [p.strip().lower() for p in text.split(":")]
    if len(parts) != 2 or not all(parts):
        raise DreamplanError(
            f"goal {text!r} is not PICK:PLACE, for example 'red:blue'; "
            f"colours: {', '.join(COLOURS)}"
        )
    return Goal(parts[0], parts[1])


def random_goal(rng: np.random.Generator) -> Goal:
    """A uniformly drawn (pick, place) pair of different colours."""
    pick, place = rng.choice(len(COLOURS), size=2, replace=False)
    return Goal(COLOURS[int(pick)], COLOURS[int(place)])


@dataclass(frozen=True)
class Subgoal:
    """One high-level step: ``verb`` acting on ``to_obj``, holding ``with_obj`` (or None)."""

    verb: str
    to_obj: str
    with_obj: str | None

    def as_dict(self) -> dict[str, str | None]:
        return {"verb": self.verb, "to_obj": self.to_obj, "with_obj": self.with_obj}

    def __str__(self) -> str:
        held = f" with {self.with_obj}" if self.with_obj else ""
        return f"{self.verb} {self.to_obj}{held}"


@dataclass(frozen=True)
class PoseGoal:
    """An end-effector goal for the gripper's grip site, world frame.

    position: (3,) [m]; quaternion: (4,) unit ``(w, x, y, z)``;
    gripper: command in [0, 1], 0 closed, 1 open, applied once the pose is reached.
    """

    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    gripper: float

    def __post_init__(self) -> None:
        q = np.asarray(self.quaternion, dtype=float)
        n = float(np.linalg.norm(q))
        if not (len(self.position) == 3 and len(q) == 4 and abs(n - 1.0) < 1e-3):
            raise DreamplanError(
                f"invalid pose goal: position must have 3 values and quaternion 4 of "
                f"unit norm (got norm {n:.4f})"
            )
        if not 0.0 <= self.gripper <= 1.0:
            raise DreamplanError(f"gripper command {self.gripper} is outside [0, 1]")

    def as_dict(self) -> dict[str, list[float] | float]:
        return {
            "position": [round(float(v), 6) for v in self.position],
            "quaternion": [round(float(v), 6) for v in self.quaternion],
            "gripper": round(float(self.gripper), 6),
        }


@dataclass(frozen=True)
class BlockPose:
    """A block's centre position (3,) [m] and orientation (4,) ``(w, x, y, z)``."""

    position: np.ndarray
    quaternion: np.ndarray

    @property
    def yaw(self) -> float:
        """Heading of the cube's x face normal [rad]."""
        r = quat_to_mat(self.quaternion)
        return math.atan2(r[1, 0], r[0, 0])


def true_plan(goal: Goal) -> list[Subgoal]:
    """The five true subgoals for ``goal``."""
    p, q = goal.pick, goal.place
    return [
        Subgoal("align", p, None),
        Subgoal("grasp", p, None),
        Subgoal("lift", p, p),
        Subgoal("move", q, p),
        Subgoal("release", q, p),
    ]


def grasp_yaw(position: np.ndarray, block_yaw: float) -> float:
    """Top-down gripper yaw [rad] that closes on a cube's faces, nearest the arm's reach.

    The arm reaching along azimuth ``atan2(y, x)`` with its wrist roll at zero points
    its gripper at that yaw; a cube is symmetric every 90 degrees.
    """
    azimuth = math.atan2(float(position[1]), float(position[0]))
    return fold_yaw(block_yaw, azimuth)


def true_pose_goals(goal: Goal, blocks: dict[str, BlockPose]) -> list[PoseGoal]:
    """True end-effector goal per subgoal of :func:`true_plan`, from block poses [m]."""
    src, dst = blocks[goal.pick], blocks[goal.place]
    p = np.asarray(src.position, dtype=float)
    d = np.asarray(dst.position, dtype=float)
    q_pick = tuple(quat_from_yaw_top_down(grasp_yaw(p, src.yaw)))
    q_place = tuple(quat_from_yaw_top_down(grasp_yaw(d, dst.yaw)))
    on_top = d[2] + BLOCK_SIZE + RELEASE_CLEARANCE

    def pose(x: float, y: float, z: float, q: tuple, g: float) -> PoseGoal:
        return PoseGoal((float(x), float(y), float(z)), q, g)

    return [
        pose(p[0], p[1], p[2] + HOVER_HEIGHT, q_pick, 1.0),  # align
        pose(p[0], p[1], p[2], q_pick, 0.0),  # grasp
        pose(p[0], p[1], p[2] + LIFT_HEIGHT, q_pick, 0.0),  # lift
        pose(d[0], d[1], on_top + HOVER_HEIGHT, q_place, 0.0),  # move
        pose(d[0], d[1], on_top, q_place, 1.0),  # release
    ]


def placement_error(goal: Goal, final: dict[str, np.ndarray]) -> tuple[float, float]:
    """(xy, z) distance [m] of the picked block from its intended place.

    The intended place is on top of the place block where that block is at the end:
    its xy, and its z plus one block size.
    """
    moved = np.asarray(final[goal.pick], dtype=float)
    base = np.asarray(final[goal.place], dtype=float)
    xy = float(np.hypot(*(moved[:2] - base[:2])))
    z = float(abs(moved[2] - (base[2] + BLOCK_SIZE)))
    return xy, z


def is_success(xy_error_m: float, z_error_m: float) -> bool:
    """Published criterion: within 1.5 cm in x and y and 0.5 cm in z.

    "Within 1.5 cm in x and y" is read as the horizontal distance, which is stricter
    than checking x and y separately.
    """
    return xy_error_m <= SUCCESS_XY_M and z_error_m <= SUCCESS_Z_M
