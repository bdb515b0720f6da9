"""How to grasp a block the camera sees: its yaw, and a grasp whose open fingers have room.

A cube can be grasped across either pair of its side faces: two top-down gripper yaws
90 degrees apart (each the same as itself turned by 180). The gripper closes along
its site y axis; its finger pads stand :func:`finger_offset` to either side of the
grasp point along that axis, 5 cm when fully open. A block lying a few centimetres
from another one (a dropped block, say) may leave room for the open fingers on one
axis only, or for fingers opened only part way (``NARROW_OPENING``: 1.9 cm left on
either side of the cube's 3.5 cm), so yaw and opening are chosen from the camera's
view: the block's own yaw from the outline of its top face, and the other blocks' top
faces as the obstacles the fingers must keep clear of.

Two checks hold the actor's ``grasp`` goal to the block as the camera sees it: a block
standing on another is grasped at its own height (:func:`stacked_grasp`), and any grasp
comes over the block's seen centre and not below it (:func:`checked_grasp`).

Only the RGB-D observation and the camera's calibration are used (as in
:mod:`dreamplan.perception.blocks`), never the simulator's poses. On seeded scenes
(seeds 0-39, 96 px images) the yaw read from the top face is off by 0.6 degrees
median, 4.6 at the 90th percentile, 10.5 at most.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dreamplan.geometry import fold_yaw
from dreamplan.perception.blocks import MIN_PIXELS, BlockSighting, colour_masks, locate_blocks
from dreamplan.sim.camera import CameraModel, Observation
from dreamplan.sim.scene import GRIPPER_MAX_OPENING
from dreamplan.tasks import BLOCK_SIZE, COLOURS, PoseGoal

__all__ = [
    "CLOSED_FINGER_OFFSET_M",
    "FACE_BAND_M",
    "FINGER_HALF_M",
    "NARROW_OPENING",
    "STACKED_GRASP_BELOW_M",
    "GRASP_XY_LIMIT_M",
    "GraspChoice",
    "top_faces",
    "face_yaw",
    "finger_offset",
    "finger_clearance",
    "choose_grasp",
    "stacked_grasp",
    "checked_grasp",
]

CLOSED_FINGER_OFFSET_M = 0.01  #: distance of each finger pad's centre from the grasp point, closed, along site y [m]
FINGER_HALF_M = (0.012, 0.006)  #: half extents of a finger pad along site x and site y [m]
NARROW_OPENING = 0.55  #: gripper command that opens the fingers only part way (inner faces 2.6 cm from the centre)
_YAW_STEP_DEG = 1.0  #: resolution of the top-face yaw search [deg]
#: points this close to a block's highest point form the face read for its yaw and grip point [m]
#: (wider than ``blocks.TOP_BAND_M``: the outline needs the face's edges, which the yaw search was validated with)
FACE_BAND_M = 0.006
#: a grasp of a block standing on another closes at most this far below the block's seen centre [m]: closed
#: 1.5 cm below it, the fingers also held the block below and lifted both (stacked seed 4, "put blue on red")
STACKED_GRASP_BELOW_M = 0.003
#: an ``align`` or ``grasp`` goal within this of its block's seen centre horizontally keeps its x and y [m]
#: (a quarter block: about the room between a finger and the cube with the fingers opened part way,
#: ``NARROW_OPENING``, and the offset at which a placement is checked, ``placing.PLACE_XY_LIMIT_M``)
GRASP_XY_LIMIT_M = BLOCK_SIZE / 4


@dataclass(frozen=True)
class GraspChoice:
    """A top-down grasp of one block: the grip point (3,) [m] (the block's centre as
    seen), the gripper yaw [rad], the gripper command to approach with (``opening``,
    1 fully open) and its finger clearance [m] (nearest other block's seen top face to
    a finger pad)."""

    position: np.ndarray
    yaw: float
    opening: float
    clearance_m: float


def top_faces(obs: Observation, camera: CameraModel) -> dict[str, np.ndarray]:
    """Per colour seen, the world x-y (N, 2) [m] of its top-face points and, in a
    last column, their z [m]: an (N, 3) array (colours not seen are left out)."""
    points = camera.backproject(obs.depth)
    out: dict[str, np.ndarray] = {}
    for colour, mask in colour_masks(obs.rgb).items():
        if int(mask.sum()) < MIN_PIXELS:
            continue
        pts = points[mask]
        out[colour] = pts[pts[:, 2] > float(pts[:, 2].max()) - FACE_BAND_M]
    return out


def face_yaw(face_xy: np.ndarray) -> float | None:
    """Yaw [rad] in [0, pi/2) of a square seen as points (N, 2) [m]: the rotation whose
    axis-aligned bounding box is smallest. None for fewer than ``MIN_PIXELS`` points."""
    pts = np.asarray(face_xy, float)[:, :2]
    if len(pts) < MIN_PIXELS:
        return None
    c = pts - pts.mean(0)
    best, best_a = math.inf, 0.0
    for a in np.radians(np.arange(0.0, 90.0, _YAW_STEP_DEG)):
        ca, sa = math.cos(a), math.sin(a)
        u, v = c @ np.array([ca, sa]), c @ np.array([-sa, ca])
        ext = max(float(np.ptp(u)), float(np.ptp(v)))
        if ext < best:
            best, best_a = ext, float(a)
    return best_a


def finger_offset(opening: float) -> float:
    """Distance [m] of each finger pad's centre from the grasp point at gripper command
    ``opening`` (0 closed, 1 open)."""
    return CLOSED_FINGER_OFFSET_M + float(np.clip(opening, 0.0, 1.0)) * GRIPPER_MAX_OPENING


def finger_clearance(centre_xy: np.ndarray, yaw: float, obstacles_xy: np.ndarray, opening: float = 1.0) -> float:
    """Smallest distance [m] from any obstacle point (N, 2) [m] to either finger pad of
    a top-down gripper at ``centre_xy`` (2,) with ``yaw`` [rad] and gripper command
    ``opening``; inf without obstacles, 0 for a point inside a pad."""
    pts = np.asarray(obstacles_xy, float).reshape(-1, 2)
    if len(pts) == 0:
        return math.inf
    x_axis = np.array([math.cos(yaw), math.sin(yaw)])
    y_axis = np.array([-math.sin(yaw), math.cos(yaw)])  # the closing axis
    best = math.inf
    for side in (1.0, -1.0):
        pad = np.asarray(centre_xy, float)[:2] + side * finger_offset(opening) * y_axis
        rel = pts - pad
        u = np.maximum(np.abs(rel @ x_axis) - FINGER_HALF_M[0], 0.0)
        v = np.maximum(np.abs(rel @ y_axis) - FINGER_HALF_M[1], 0.0)
        best = min(best, float(np.hypot(u, v).min()))
    return best


def choose_grasp(
    obs: Observation,
    camera: CameraModel,
    colour: str,
    *,
    yaw_hint: float,
    min_clearance_m: float = 0.008,
    exclude: tuple[tuple[float, float], ...] = (),
) -> GraspChoice | None:
    """The grasp of ``colour``'s block as the camera sees it, or None when it is not seen.

    The two candidate yaws are the block's yaw seen from its top face (``yaw_hint``
    [rad], e.g. the actor's, when the face is too small to tell), folded to the one
    nearest the arm's azimuth, and that one turned 90 degrees. Tried in order: each yaw
    with the hand fully open, then each with it opened ``NARROW_OPENING``, leaving out
    the (yaw [rad], opening) pairs in ``exclude`` (grasps that failed before, matched
    within 5 degrees); the first whose fingers clear every other block's seen top face
    by ``min_clearance_m`` [m] is taken, or else the one with the most clearance. The grip point is the block's centre: the
    mean of its top face in x-y, half a block below it.
    """

    faces = top_faces(obs, camera)
    face = faces.get(colour)
    if face is None:
        return None
    centre = np.array([float(face[:, 0].mean()), float(face[:, 1].mean()), float(face[:, 2].max()) - BLOCK_SIZE / 2])
    seen_yaw = face_yaw(face)
    block_yaw = yaw_hint if seen_yaw is None else seen_yaw
    azimuth = math.atan2(float(centre[1]), float(centre[0]))
    near = fold_yaw(block_yaw, azimuth)
    far = fold_yaw(near + math.pi / 2, azimuth, math.pi)
    others = [f[:, :2] for c, f in faces.items() if c != colour and c in COLOURS]
    obstacles = np.concatenate(others) if others else np.zeros((0, 2))

    def tried(yaw: float, opening: float) -> bool:
        return any(abs(opening - o) < 1e-6 and abs(fold_yaw(yaw, y, math.pi) - y) < math.radians(5) for y, o in exclude)

    options = [
        GraspChoice(centre, yaw, opening, finger_clearance(centre[:2], yaw, obstacles, opening))
        for opening in (1.0, NARROW_OPENING)
        for yaw in (near, far)
        if not tried(yaw, opening)
    ]
    if not options:
        return None
    return next((o for o in options if o.clearance_m >= min_clearance_m), max(options, key=lambda o: o.clearance_m))


def stacked_grasp(goal: PoseGoal, colour: str, obs: Observation, camera: CameraModel) -> tuple[PoseGoal, str] | None:
    """The grasp ``goal`` of block ``colour`` raised to the block's seen centre when the
    camera sees that block standing on another one and the goal would close the fingers
    lower than :data:`STACKED_GRASP_BELOW_M` below that centre (the fingers would hold
    the block below as well and lift both); with a note saying so. None when the block
    is on the table, not seen, or the goal high enough. From the RGB-D observation and
    the camera's calibration only."""

    seen = locate_blocks(obs, camera).get(colour)
    if seen is None or float(seen.position[2]) < BLOCK_SIZE:
        return None
    lowest = float(seen.position[2]) - STACKED_GRASP_BELOW_M
    x, y, z = goal.position
    if z >= lowest:
        return None
    note = (
        f"grasp goal raised {(lowest - z) * 100:.1f} cm to {colour}'s seen centre: {colour} stands on another "
        "block, and fingers closed lower would hold that block too"
    )
    return PoseGoal((x, y, lowest), goal.quaternion, goal.gripper), note


def checked_grasp(goal: PoseGoal, colour: str, seen: BlockSighting | None) -> tuple[PoseGoal, str] | None:
    """The ``grasp`` ``goal`` of block ``colour`` checked against where the camera sees
    that block (``seen``: the view after ``align``, the hand hovering above it), with a
    note saying what changed and why; None when the goal passes or the block is not
    seen. Metres.

    - **over it**: a goal more than :data:`GRASP_XY_LIMIT_M` from the block's seen
      centre horizontally moves its x and y onto that centre (fingers closing that far
      off meet the cube, which no motion plan allows, or close beside it);
    - **not below it** (a block on the table; one standing on another is
      :func:`stacked_grasp`'s): a goal that would close the fingers more than
      :data:`STACKED_GRASP_BELOW_M` below the seen centre is raised to that height (the
      true goals close at the centre; lower only brings the fingertips into the table).

    The yaw, the rest of the orientation and the gripper command stay the actor's.
    ``align`` is not checked: in a task's later placements the view before it may have
    the hand over the last tower and show the block only in part.
    """
    if seen is None:
        return None
    x, y, z = (float(v) for v in goal.position)
    cx, cy, cz = (float(v) for v in seen.position)
    changed: list[str] = []
    off = math.hypot(x - cx, y - cy)
    if off > GRASP_XY_LIMIT_M:
        x, y = cx, cy
        changed.append(f"moved {off * 100:.1f} cm over {colour}'s seen centre (limit {GRASP_XY_LIMIT_M * 100:.3g} cm)")
    lowest = cz - STACKED_GRASP_BELOW_M
    if cz < BLOCK_SIZE and z < lowest:
        changed.append(
            f"raised {(lowest - z) * 100:.1f} cm to {STACKED_GRASP_BELOW_M * 1000:.0f} mm below {colour}'s seen centre"
        )
        z = lowest
    if not changed:
        return None
    return PoseGoal((x, y, z), goal.quaternion, goal.gripper), f"grasp goal {' and '.join(changed)}"
