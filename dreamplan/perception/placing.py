"""Where a block is put down, checked against where the camera sees the block below.

The actor's ``move`` and ``release`` goals put the carried block over its target and
open the fingers there. Each placement may land up to the task's 1.5 cm from the
target's centre and still count, but on a tower the offsets add up: found on the
Franka Panda's model (validation seed 141, four-block towers), green 0.9 cm off red,
blue 1.5 cm off green, yellow 1.0 cm off blue, and the top two blocks' centre of mass
came to rest beyond the edge of the block below; the tower fell as the hand opened.
The release goals of the top storey also came out up to 8 mm low, which presses the
carried block into the tower. So before each ``move`` and ``release`` onto a block,
the goal is checked against that block as the camera sees it
(:class:`~dreamplan.perception.blocks.BlockSighting`, taken with the hand away from it):

- **over it**: when the goal would put the carried block more than
  :data:`PLACE_XY_LIMIT_M` (a quarter of a block) from the target's seen centre
  horizontally, the goal's x and y move to put it over that centre. Within a quarter
  block per storey, the blocks above any storey of a four-block tower keep their
  centre of mass over it (offsets e, 2e, 3e average 2e, below half a block when e is
  below a quarter), so a goal that close keeps the actor's x and y;
- **not into it** (``release`` only): when the goal is so low that the carried block's
  underside (half a block below the gripper site, where it was grasped) would be
  below the target's seen top, the goal is raised to
  :data:`~dreamplan.tasks.RELEASE_CLEARANCE` above that top, the height the true
  goals use.

Both checks are about where the *block* goes, not the hand: a block grasped off its
centre along the fingers' width (the gripper's x axis; closing centres it along the
other axis) lands that far beside the gripper (validation seed 231: red grasped 0.9 cm
off its centre, then released over yellow's seen centre, landed 1.2 cm off it).
:func:`held_offset` measures that offset once the grasp has closed, from where the
camera saw the block before the grasp and where the gripper is (the robot's own joint
state), and the checks place the block, not the gripper, over the target.

Orientation and gripper command are never changed. Only the camera's view and the
robot's joint state are used (as in :mod:`dreamplan.perception.blocks`), never the
simulator's poses.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dreamplan.geometry import quat_to_mat
from dreamplan.perception.blocks import BlockSighting
from dreamplan.tasks import BLOCK_SIZE, RELEASE_CLEARANCE, PoseGoal

__all__ = ["PLACE_XY_LIMIT_M", "checked_placement", "held_offset"]

#: a carried block put down within this of the target's seen centre keeps the goal's x and y [m]
PLACE_XY_LIMIT_M = BLOCK_SIZE / 4


def _x_axis(quaternion: ArrayLike) -> np.ndarray:
    """The gripper's x axis (the fingers' width direction) in the table plane (2,)."""
    return quat_to_mat(np.asarray(quaternion, dtype=float))[:2, 0]


def held_offset(before: BlockSighting | None, grip_position: ArrayLike, grip_quaternion: ArrayLike) -> float | None:
    """Where a just-grasped block's centre sits along the gripper's x axis, from the
    gripper site [m] (+: along the axis): the block's centre as the camera saw it before
    the grasp (``before``) against the grip site's position and orientation (w, x, y, z)
    once the fingers closed (from the joint state). None when the block was not seen, or
    when the offset is half a block or more (not a grasp this measures)."""
    if before is None:
        return None
    d = np.asarray(before.position[:2], float) - np.asarray(grip_position, float)[:2]
    off = float(d @ _x_axis(grip_quaternion))
    return off if abs(off) < BLOCK_SIZE / 2 else None


def checked_placement(
    goal: PoseGoal, verb: str, target: str, seen: BlockSighting | None, held: float = 0.0
) -> tuple[PoseGoal, str] | None:
    """The ``move`` or ``release`` ``goal`` onto block ``target`` (seen as ``seen``),
    moved so that the carried block comes over the target's seen centre and, for
    ``release``, raised out of it (see the module docstring), with a note saying what
    changed and why; None when the goal passes the checks, the target is not seen, or
    ``verb`` is neither. ``held``: the carried block's offset along the gripper's x
    axis (:func:`held_offset`). Metres."""
    if seen is None or verb not in ("move", "release"):
        return None
    x, y, z = (float(v) for v in goal.position)
    shift = held * _x_axis(goal.quaternion)  # the carried block's centre, from the gripper site
    cx, cy = float(seen.position[0]) - float(shift[0]), float(seen.position[1]) - float(shift[1])
    said = []
    off = float(np.hypot(x - cx, y - cy))
    if off > PLACE_XY_LIMIT_M:
        x, y = cx, cy
        said.append(
            f"moved {off * 100:.1f} cm to put the block over {target}'s seen centre"
            + (f" (held {abs(held) * 100:.1f} cm off the gripper's centre)" if abs(held) >= 0.001 else "")
        )
    lowest = float(seen.top_z) + BLOCK_SIZE / 2
    if verb == "release" and z < lowest:
        said.append(
            f"raised {(lowest + RELEASE_CLEARANCE - z) * 100:.1f} cm: {target}'s top is seen at "
            f"{seen.top_z * 100:.1f} cm, and opening lower would press the block into it"
        )
        z = lowest + RELEASE_CLEARANCE
    if not said:
        return None
    return PoseGoal((x, y, z), goal.quaternion, goal.gripper), f"{verb} goal " + " and ".join(said)
