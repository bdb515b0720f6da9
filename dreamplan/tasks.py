"""The task vocabulary: colours, verbs, subgoals, end-effector goals and the metric.

A placement is a goal ``(pick, place)``: put block ``pick`` on block ``place``. Its
true plan is always the five subgoals ``align, grasp, lift, move, release`` and each
subgoal has one true end-effector goal computed from the block poses. A task
(:class:`Task`) is a sequence of 1 to ``MAX_PLACEMENTS`` placements done in order (a
four-block tower at most); its plan is the placements' plans one after the other, at
most ``MAX_HORIZON`` subgoals.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from dreamplan.errors import DreamplanError, UnknownNameError
from dreamplan.geometry import fold_yaw, quat_from_yaw_top_down, quat_to_mat
from dreamplan.seeds import EVAL_SEED_START  # its home, light enough for --help; exported here too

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
    "MAX_PLACEMENTS",
    "MAX_HORIZON",
    "Goal",
    "Task",
    "as_task",
    "sequence_problems",
    "random_task",
    "task_plan",
    "task_errors",
    "supports",
    "Subgoal",
    "caption",
    "PoseGoal",
    "BlockPose",
    "parse_goal",
    "parse_task",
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
MAX_PLACEMENTS = 3  #: placements in one task at most (a four-block tower)
MAX_HORIZON = MAX_PLACEMENTS * HORIZON  #: subgoals in a task's plan at most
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


@dataclass(frozen=True)
class Task:
    """Placements done in order: ``placements[0]`` first. One placement is the
    published task; two or three build towers or several stacks."""

    placements: tuple[Goal, ...]

    def __post_init__(self) -> None:
        if not 1 <= len(self.placements) <= MAX_PLACEMENTS:
            raise DreamplanError(f"a task has 1 to {MAX_PLACEMENTS} placements, got {len(self.placements)}")
        if not all(isinstance(g, Goal) for g in self.placements):
            raise TypeError("a task's placements are Goals")

    @classmethod
    def of(cls, *pairs: tuple[str, str]) -> "Task":
        """``Task.of(("red", "blue"), ("green", "red"))``: red on blue, then green on red."""
        return cls(tuple(Goal(p, q) for p, q in pairs))

    def __len__(self) -> int:
        return len(self.placements)

    @property
    def first(self) -> Goal:
        return self.placements[0]

    def final_relations(self) -> dict[str, str]:
        """{block: the block it should stand on at the end}: each moved block's last placement."""
        out: dict[str, str] = {}
        for g in self.placements:
            out[g.pick] = g.place
        return out

    def as_dict(self) -> dict[str, list[dict[str, str]]]:
        return {"placements": [g.as_dict() for g in self.placements]}

    def __str__(self) -> str:
        return ", then ".join(f"{g.pick} on {g.place}" for g in self.placements)


def as_task(goal: "Goal | Task") -> Task:
    """A :class:`Task` of ``goal`` (a single placement becomes a one-placement task)."""
    return goal if isinstance(goal, Task) else Task((goal,))


def sequence_problems(task: Task, below: dict[str, str | None] | None = None) -> list[str]:
    """Why the placements of ``task`` cannot be done in order from the arrangement
    ``below`` ({block: the block it stands on, or None on the table}; default: every
    block on the table); empty when they can. A block can be picked up only when
    nothing stands on it and placed only on a block with nothing on it."""
    on: dict[str, str | None] = {c: None for c in COLOURS} if below is None else dict(below)
    problems: list[str] = []
    for n, g in enumerate(task.placements, 1):
        step = f"placement {n} ({g.pick} on {g.place})"
        if on.get(g.pick) == g.place:
            problems.append(f"{step}: the {g.pick} block already stands on the {g.place} block")
            break
        top_of = {v: k for k, v in on.items() if v is not None}
        if g.pick in top_of:
            problems.append(
                f"{step}: the {top_of[g.pick]} block stands on the {g.pick} block, so it cannot be picked up"
            )
            break
        if g.place in top_of:
            problems.append(f"{step}: the {top_of[g.place]} block already stands on the {g.place} block")
            break
        on[g.pick] = g.place
    return problems


def supports(positions: dict[str, np.ndarray]) -> dict[str, str | None]:
    """{block: the block it stands on, or None}, from block centres (3,) [m]: a block
    stands on another whose centre is within one block size below it (z) and within
    half a block size beside it (xy)."""
    out: dict[str, str | None] = {}
    for c, p in positions.items():
        p = np.asarray(p, float)
        out[c] = None
        for o, q in positions.items():
            q = np.asarray(q, float)
            if (
                o != c
                and abs(p[2] - q[2] - BLOCK_SIZE) < 0.4 * BLOCK_SIZE
                and np.hypot(*(p[:2] - q[:2])) < 0.5 * BLOCK_SIZE
            ):
                out[c] = o
    return out


def random_task(rng: np.random.Generator, k: int, below: dict[str, str | None] | None = None) -> Task:
    """A uniformly drawn task of ``k`` placements that can be done in order from the
    arrangement ``below`` (see :func:`sequence_problems`); no block is moved twice."""
    on = {c: None for c in COLOURS} if below is None else dict(below)
    for _ in range(1000):
        state = dict(on)
        moved: set[str] = set()
        pairs: list[tuple[str, str]] = []
        for _ in range(k):
            covered = {v for v in state.values() if v is not None}
            clear = [c for c in COLOURS if c not in covered]
            picks = [c for c in clear if c not in moved]
            options = [(p, q) for p in picks for q in clear if q != p and state[p] != q]
            if not options:
                break
            p, q = options[int(rng.integers(len(options)))]
            pairs.append((p, q))
            moved.add(p)
            state[p] = q
        if len(pairs) == k:
            return Task.of(*pairs)
    raise DreamplanError(f"no task of {k} placements can be done from this arrangement")


def parse_goal(text: str) -> Goal:
    """Parse ``"red:blue"`` (pick red, place it on blue)."""
    parts = [p.strip().lower() for p in text.split(":")]
    if len(parts) != 2 or not all(parts):
        raise DreamplanError(f"goal {text!r} is not PICK:PLACE, for example 'red:blue'; colours: {', '.join(COLOURS)}")
    return Goal(parts[0], parts[1])


def parse_task(text: str) -> "Task":
    """Parse ``"red:blue"`` or ``"red:blue,green:red"`` (placements in order)."""
    parts = [p for p in (q.strip() for q in text.split(",")) if p]
    if not parts:
        raise DreamplanError(f"goal {text!r} is empty; give PICK:PLACE[,PICK:PLACE...], for example 'red:blue'")
    return Task(tuple(parse_goal(p) for p in parts))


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
        """The step in English (:func:`caption`): "carry red over blue"."""
        return caption(self.verb, self.to_obj, self.with_obj)


def caption(verb: str, to_obj: str, with_obj: str | None = None) -> str:
    """A subgoal ``(verb, to_obj, with_obj)`` as a person reads it, the one wording of
    every table, picture and message: "align over red", "grasp red", "lift red",
    "carry red over blue", "release red on blue".

    Whatever a model predicts is said as it is: a held block the verb does not imply
    is added ("grasp red holding green"), a move or release with an empty hand says so
    ("move over blue, hand empty"), an unknown verb reads "VERB to_obj". JSON keeps
    the tuple (:meth:`Subgoal.as_dict`); this is for people only."""
    holding = f" holding {with_obj}" if with_obj else ""
    if verb == "align":
        return f"align over {to_obj}{holding}"
    if verb == "grasp":
        return f"grasp {to_obj}{holding}"
    if verb == "lift":
        return f"lift {to_obj}" + ("" if with_obj in (None, to_obj) else holding)
    if verb == "move":
        return f"carry {with_obj} over {to_obj}" if with_obj else f"move over {to_obj}, hand empty"
    if verb == "release":
        return f"release {with_obj} on {to_obj}" if with_obj else f"release over {to_obj}, hand empty"
    return f"{verb} {to_obj}{holding}"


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
                f"invalid pose goal: position must have 3 values and quaternion 4 of unit norm (got norm {n:.4f})"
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


def task_plan(task: "Task | Goal") -> list[Subgoal]:
    """The true subgoals of every placement of ``task``, in order (5 per placement)."""
    return [sg for g in as_task(task).placements for sg in true_plan(g)]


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

    def pose(x: float, y: float, z: float, q: tuple[float, float, float, float], g: float) -> PoseGoal:
        return PoseGoal((float(x), float(y), float(z)), q, g)

    return [
        pose(p[0], p[1], p[2] + HOVER_HEIGHT, q_pick, 1.0),  # align
        pose(p[0], p[1], p[2], q_pick, 0.0),  # grasp
        pose(p[0], p[1], p[2] + LIFT_HEIGHT, q_pick, 0.0),  # lift
        pose(d[0], d[1], on_top + HOVER_HEIGHT, q_place, 0.0),  # move
        pose(d[0], d[1], on_top, q_place, 1.0),  # release
    ]


def placement_error(goal: Goal, final: Mapping[str, ArrayLike]) -> tuple[float, float]:
    """(xy, z) distance [m] of the picked block from its intended place.

    The intended place is on top of the place block where that block is at the end:
    its xy, and its z plus one block size.
    """
    moved = np.asarray(final[goal.pick], dtype=float)
    base = np.asarray(final[goal.place], dtype=float)
    xy = float(np.hypot(*(moved[:2] - base[:2])))
    z = float(abs(moved[2] - (base[2] + BLOCK_SIZE)))
    return xy, z


def task_errors(task: "Task | Goal", final: Mapping[str, ArrayLike]) -> dict[str, tuple[float, float]]:
    """{moved block: (xy, z) distance [m] from the top of the block it should stand on
    at the end} (:meth:`Task.final_relations`), for block positions ``final``."""
    return {p: placement_error(Goal(p, q), final) for p, q in as_task(task).final_relations().items()}


def is_success(xy_error_m: float, z_error_m: float) -> bool:
    """Published criterion: within 1.5 cm in x and y and 0.5 cm in z.

    "Within 1.5 cm in x and y" is read as the horizontal distance, which is stricter
    than checking x and y separately.
    """
    return xy_error_m <= SUCCESS_XY_M and z_error_m <= SUCCESS_Z_M
