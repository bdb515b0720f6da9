"""Did a step do what its subgoal says? Decided from the observation after the step.

Only what the robot sees is used: the gripper opening in the joint state, and the
blocks located in the RGB-D image with the camera's calibration
(:func:`dreamplan.perception.blocks.locate_blocks`). Never the simulator's poses.

- after ``grasp``, ``lift`` and ``move`` a block must be in the hand: a closed
  gripper stops on a 3.5 cm cube with its opening at 0.3-0.5 of the full stroke; fully
  closed (on nothing) or open means the block is not held;
- after ``lift`` the held block, when seen, must be off the table;
- after ``move`` the held block, when seen, must be above its target (within
  ``ON_XY_M`` of where the target was last seen whole);
- after ``release`` the placed block must be seen standing on the block it was
  placed on: part of it seen above one block's height (between ``STANDS_UP_M`` above
  it and ``ON_Z_M`` above two blocks' height), and its centre within ``ON_XY_M``
  horizontally of where the lower block was last seen whole (after ``align`` or ``lift``, when the hand is away from it: once a block
  stands on it, the camera sees only part of the lower block, and its centre read from
  that part is off by up to 2 cm).

A block the camera cannot see (the arm in front of it) is not held against the step:
the check passes on what it can see and says what it could not. Thresholds were set
on validation-split seeds (``python benchmarks/monitor.py``), never on evaluation
seeds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dreamplan.perception.blocks import BlockSighting, locate_blocks
from dreamplan.sim.camera import CameraModel, Observation
from dreamplan.tasks import BLOCK_SIZE, Subgoal

__all__ = [
    "StepCheck",
    "StepMonitor",
    "check_step",
    "replaces",
    "holds_block",
    "HELD_OPENING",
    "OPEN_OPENING",
    "ON_XY_M",
    "ON_Z_M",
    "STANDS_UP_M",
    "LIFTED_Z_M",
    "WHOLE_VIEW_RATIO",
    "SIGHTING_MOVED_M",
]

HELD_OPENING = (0.15, 0.80)  #: gripper opening (fraction of the stroke) that means "closed on a block"
OPEN_OPENING = 0.80  #: at least this opening means "open"
ON_XY_M = 0.03  #: a block stands on another when their centres are this close horizontally [m]
ON_Z_M = 0.01  #: a placed block's top is at most this far above two blocks' height [m]
STANDS_UP_M = 0.005  #: ... and at least this far above one block's height [m]
LIFTED_Z_M = 0.04  #: a lifted block's centre is at least this high above the table [m]
WHOLE_VIEW_RATIO = 0.6  #: a later view replaces where a block was seen when it shows this fraction of its pixels
SIGHTING_MOVED_M = 0.03  #: ... or shows it this far from there [m]: it was moved (a part hidden shifts a centre 1-2 cm)


@dataclass(frozen=True)
class StepCheck:
    """The monitor's verdict on one step: ``ok``, a reason a person can read, and what
    it measured (gripper opening, block positions [m] it relied on)."""

    ok: bool
    reason: str
    measured: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "reason": self.reason, **self.measured}


def _held_block(subgoal: Subgoal) -> str:
    return subgoal.to_obj if subgoal.verb == "grasp" else (subgoal.with_obj or subgoal.to_obj)


def holds_block(opening: float) -> bool:
    """The gripper ``opening`` (fraction of the stroke) is that of fingers closed on a block."""
    return HELD_OPENING[0] <= opening <= HELD_OPENING[1]


def _pos(s: BlockSighting | None) -> list[float] | None:
    return None if s is None else [round(float(v), 4) for v in s.position]


def replaces(new: BlockSighting, kept: BlockSighting | None, ratio: float = WHOLE_VIEW_RATIO) -> bool:
    """A later sighting ``new`` of a block is where it is now, rather than ``kept``: it
    shows at least ``ratio`` of ``kept``'s pixels (not half hidden), or it is more than
    ``SIGHTING_MOVED_M`` from it horizontally (the block was pushed: a target pushed
    after lift was aimed at where it had been, and the block put down on the empty
    table)."""
    if kept is None or new.pixels >= ratio * kept.pixels:
        return True
    return float(np.linalg.norm(np.asarray(new.position[:2]) - np.asarray(kept.position[:2]))) > SIGHTING_MOVED_M


class StepMonitor:
    """Checks every step of one episode; remembers where each block was last seen whole.

    Create one per episode with the camera's calibration; call :meth:`look` with an
    observation taken with the arm out of the way (the start pose) and :meth:`check`
    after every step with the observation taken then. After ``align`` and ``lift`` a
    block's sighting replaces the one kept only when it shows at least
    ``WHOLE_VIEW_RATIO`` of that one's pixels: with the arm above one block, a block
    close by may be half hidden, its centre read from the visible part off by 1-2 cm;
    or when it is more than ``SIGHTING_MOVED_M`` away, which no hidden part explains
    (:func:`replaces`).
    """

    def __init__(self, camera: CameraModel) -> None:
        self.camera = camera
        self.last_seen: dict[str, BlockSighting] = {}

    def look(self, obs: Observation) -> None:
        """Where every block is, from ``obs`` taken with the arm out of the camera's way."""
        for c, s in locate_blocks(obs, self.camera).items():
            if s is not None:
                self.last_seen[c] = s

    def check(self, subgoal: Subgoal, obs: Observation) -> StepCheck:
        """Whether the step that just executed ``subgoal`` achieved it, from ``obs``."""
        opening = float(obs.joints[-1])
        measured: dict[str, Any] = {"gripper_opening": round(opening, 3)}
        verb = subgoal.verb
        if verb in ("align", "lift"):
            for c, s in locate_blocks(obs, self.camera).items():
                if s is not None and replaces(s, self.last_seen.get(c)):
                    self.last_seen[c] = s
        if verb == "align":
            return StepCheck(True, "nothing to check after align", measured)
        if verb in ("grasp", "lift", "move"):
            block = _held_block(subgoal)
            if opening < HELD_OPENING[0]:
                return StepCheck(False, f"the gripper closed on nothing: {block} is not in the hand", measured)
            if opening > HELD_OPENING[1]:
                return StepCheck(False, f"the gripper is open: {block} is not in the hand", measured)
            if verb == "move" and subgoal.to_obj != block:
                # carried above its target: the held block, seen now, over where the target was
                # last seen whole (after lift: a target pushed meanwhile is seen where it is now)
                held_now = locate_blocks(obs, self.camera)[block]
                target = self.last_seen.get(subgoal.to_obj)
                measured[block], measured[subgoal.to_obj] = _pos(held_now), _pos(target)
                if held_now is not None and target is not None:
                    dxy = float(np.linalg.norm(held_now.position[:2] - target.position[:2]))
                    measured["offset_xy_m"] = round(dxy, 4)
                    if dxy > ON_XY_M:
                        return StepCheck(
                            False, f"{block} is carried {dxy * 100:.1f} cm away from above {subgoal.to_obj}", measured
                        )
            if verb == "lift":
                seen = locate_blocks(obs, self.camera)[block]  # not seen now (hidden): not held against it
                measured[block] = _pos(seen)
                if seen is not None and seen.position[2] < LIFTED_Z_M:
                    return StepCheck(
                        False,
                        f"{block} is still on the table after lift (its centre at {seen.position[2] * 100:.1f} cm)",
                        measured,
                    )
            return StepCheck(True, f"{block} is in the hand", measured)
        if verb == "release":
            placed, base = subgoal.with_obj, subgoal.to_obj
            if placed is None:
                ok = opening >= OPEN_OPENING
                return StepCheck(ok, "released" if ok else "the gripper did not open to release", measured)
            now = locate_blocks(obs, self.camera)
            a, b = now[placed], self.last_seen.get(base, now[base])
            measured[placed], measured[base] = _pos(a), _pos(b)
            if a is None:
                return StepCheck(False, f"{placed} is not seen after release (it should stand on {base})", measured)
            # standing on a block: some of it is seen above that block's top face (its own top face
            # may be hidden by the fingers right after release, so its centre is not used for height)
            # on a tower the base's own top is higher: measured from where the base was seen
            # (a base on the table counts as one block high, as for a single placement)
            base_top = BLOCK_SIZE if b is None or b.top_z < 1.5 * BLOCK_SIZE else float(b.top_z)
            raised = a.top_z - base_top
            measured["placed_top_above_one_block_m"] = round(raised, 4)
            if not (STANDS_UP_M <= raised <= BLOCK_SIZE + ON_Z_M):
                return StepCheck(
                    False,
                    f"{placed} is not standing on a block: its top is "
                    f"{a.top_z * 100:.1f} cm above the table"
                    + (f" ({base}'s top at {base_top * 100:.1f} cm)" if base_top > BLOCK_SIZE else ""),
                    measured,
                )
            if b is not None:
                dxy = float(np.linalg.norm(a.position[:2] - b.position[:2]))
                measured["offset_xy_m"] = round(dxy, 4)
                if dxy > ON_XY_M:
                    return StepCheck(False, f"{placed} is not on {base}: {dxy * 100:.1f} cm beside it", measured)
            if opening < OPEN_OPENING:
                return StepCheck(True, f"{placed} stands on {base}; the gripper did not open", measured)
            where = f"on {base}" if b is not None else f"on a block ({base} not visible)"
            return StepCheck(True, f"{placed} stands {where}", measured)
        return StepCheck(True, f"no check for {verb}", measured)


def check_step(subgoal: Subgoal, obs: Observation, camera: CameraModel) -> StepCheck:
    """One step checked on its own (no memory of earlier views): see :class:`StepMonitor`."""
    return StepMonitor(camera).check(subgoal, obs)
