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

- **over it**: when the goal is more than :data:`PLACE_XY_LIMIT_M` (a quarter of a
  block) from the target's seen centre horizontally, the goal's x and y become that
  centre. Within a quarter block per storey, the blocks above any storey of a
  four-block tower keep their centre of mass over it (offsets e, 2e, 3e average 2e,
  below half a block when e is below a quarter), so a goal that close keeps the
  actor's x and y;
- **not into it** (``release`` only): when the goal is so low that the carried block's
  underside (half a block below the gripper site, where it was grasped) would be
  below the target's seen top, the goal is raised to
  :data:`~dreamplan.tasks.RELEASE_CLEARANCE` above that top, the height the true
  goals use.

Orientation and gripper command are never changed. Only the camera's view is used
(as in :mod:`dreamplan.perception.blocks`), never the simulator's poses.
"""

from __future__ import annotations

import numpy as np

from dreamplan.perception.blocks import BlockSighting
from dreamplan.tasks import BLOCK_SIZE, RELEASE_CLEARANCE, PoseGoal

__all__ = ["PLACE_XY_LIMIT_M", "checked_placement"]

PLACE_XY_LIMIT_M = BLOCK_SIZE / 4  #: a move or release goal this far from the target's seen centre keeps its x, y [m]


def checked_placement(
    goal: PoseGoal, verb: str, target: str, seen: BlockSighting | None
) -> tuple[PoseGoal, str] | None:
    """The ``move`` or ``release`` ``goal`` onto block ``target`` (seen as ``seen``),
    moved over the target's seen centre and, for ``release``, raised out of it (see the
    module docstring), with a note saying what changed and why; None when the goal
    passes the checks, the target is not seen, or ``verb`` is neither. Metres."""
    if seen is None or verb not in ("move", "release"):
        return None
    x, y, z = (float(v) for v in goal.position)
    cx, cy = float(seen.position[0]), float(seen.position[1])
    said = []
    off = float(np.hypot(x - cx, y - cy))
    if off > PLACE_XY_LIMIT_M:
        x, y = cx, cy
        said.append(f"moved {off * 100:.1f} cm to over {target}'s seen centre")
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
