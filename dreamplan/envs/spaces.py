"""The tabletop environment's spaces, and actions to and from end-effector goals.

Action: a flat ``Box`` of 8 float32, one end-effector goal of the grip site, world
frame: ``[px, py, pz, qw, qx, qy, qz, gripper]``.

- ``px, py, pz`` in [-1, 1]: the goal position, scaled linearly onto the box
  ``POSITION_LOW`` .. ``POSITION_HIGH`` [m] (-1 the low, +1 the high end; the blocks'
  workspace with room around it): ``x_m = low + (p + 1) / 2 * (high - low)``. The
  scaling keeps the action space normalised, as Gymnasium's checker and most
  reinforcement-learning libraries expect;
- ``qw, qx, qy, qz`` in [-1, 1]: the goal orientation (w, x, y, z), normalised by
  the environment, so any non-zero 4-vector is a rotation;
- ``gripper`` in [0, 1]: 0 closed, 1 open, applied once the pose is reached.

:func:`action_from_goal` and :func:`goal_from_action` convert between actions and
:class:`~dreamplan.tasks.PoseGoal` (metres), so code that thinks in end-effector
goals never sees the scaling.

Observation: a ``Dict`` of ``rgb`` (96, 96, 3) uint8 and ``depth`` (96, 96) float32
in [0, 1] (metres / 2) from the workspace camera, ``joints`` (8,) float32 (7 arm
angles [rad] and the gripper opening in [0, 1]) and ``instruction`` (text of at
most ``MAX_INSTRUCTION_CHARS`` printable ASCII characters).
"""

from __future__ import annotations

import string

import numpy as np

from dreamplan._deps import require
from dreamplan.errors import DreamplanError
from dreamplan.sim.camera import OBS_SIZE, Observation
from dreamplan.tasks import PoseGoal

__all__ = [
    "ActionError",
    "ACTION_SIZE",
    "POSITION_LOW",
    "POSITION_HIGH",
    "MAX_INSTRUCTION_CHARS",
    "INSTRUCTION_CHARSET",
    "action_space",
    "observation_space",
    "action_from_goal",
    "position_to_action",
    "action_to_position",
    "goal_from_action",
    "observation_dict",
    "to_observation",
]

ACTION_SIZE = 8  #: x, y, z [m], qw, qx, qy, qz, gripper [0, 1]
POSITION_LOW = (0.10, -0.40, 0.0)  #: lowest goal position x, y, z [m]
POSITION_HIGH = (0.75, 0.40, 0.45)  #: highest goal position x, y, z [m]
MAX_INSTRUCTION_CHARS = 256  #: longest instruction [characters]
INSTRUCTION_CHARSET = frozenset(string.ascii_letters + string.digits + string.punctuation + " ")
JOINT_LIMIT_RAD = float(np.pi)  #: bound of every arm angle in the observation [rad]


class ActionError(DreamplanError):
    """An action that is not one end-effector goal of the action space."""


def action_space():
    """``Box(8,)`` float32: scaled position and quaternion in [-1, 1], gripper in [0, 1]."""
    spaces = require("gymnasium").spaces
    low = np.array([-1, -1, -1, -1, -1, -1, -1, 0], np.float32)
    high = np.ones(ACTION_SIZE, np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def _low_high() -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(POSITION_LOW, np.float64), np.asarray(POSITION_HIGH, np.float64)


def position_to_action(position_m: np.ndarray) -> np.ndarray:
    """Goal position (3,) [m] -> its three action values in [-1, 1] (inside the box)."""
    low, high = _low_high()
    return 2.0 * (np.asarray(position_m, np.float64) - low) / (high - low) - 1.0


def action_to_position(p: np.ndarray) -> np.ndarray:
    """Three action values in [-1, 1] -> the goal position (3,) [m]."""
    low, high = _low_high()
    return low + (np.asarray(p, np.float64) + 1.0) / 2.0 * (high - low)


def observation_space(size: int = OBS_SIZE):
    """``Dict(rgb, depth, joints, instruction)``; see the module docstring."""
    spaces = require("gymnasium").spaces
    joint_low = np.array([-JOINT_LIMIT_RAD] * 7 + [0.0], np.float32)
    joint_high = np.array([JOINT_LIMIT_RAD] * 7 + [1.0], np.float32)
    return spaces.Dict(
        {
            "rgb": spaces.Box(0, 255, (size, size, 3), np.uint8),
            "depth": spaces.Box(0.0, 1.0, (size, size), np.float32),
            "joints": spaces.Box(joint_low, joint_high, dtype=np.float32),
            "instruction": spaces.Text(MAX_INSTRUCTION_CHARS, min_length=1, charset=INSTRUCTION_CHARSET),
        }
    )


def action_from_goal(goal: PoseGoal) -> np.ndarray:
    """The (8,) float32 action that asks for ``goal``; raises :class:`ActionError` when
    its position lies outside the box ``POSITION_LOW`` .. ``POSITION_HIGH``."""
    p = position_to_action(np.asarray(goal.position))
    if np.any(np.abs(p) > 1 + 1e-6):
        raise ActionError(
            f"goal position {[round(v, 4) for v in goal.position]} m is outside the action "
            f"space ({list(POSITION_LOW)} .. {list(POSITION_HIGH)} m)"
        )
    return np.array([*np.clip(p, -1, 1), *goal.quaternion, goal.gripper], np.float32)


def goal_from_action(action: np.ndarray) -> PoseGoal:
    """The end-effector goal an action asks for; raises :class:`ActionError` for an
    action of the wrong shape, with non-finite values, a position outside the bounds,
    a zero quaternion or a gripper command outside [0, 1]."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (ACTION_SIZE,):
        raise ActionError(f"an action is {ACTION_SIZE} numbers (x, y, z, qw, qx, qy, qz, gripper), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ActionError(f"the action has non-finite values: {a.tolist()}")
    p, quat, grip = a[:3], a[3:7], float(a[7])
    tol = 1e-6
    if np.any(np.abs(p) > 1 + tol):
        raise ActionError(
            f"scaled goal position {np.round(p, 4).tolist()} is outside [-1, 1] (the box "
            f"{list(POSITION_LOW)} .. {list(POSITION_HIGH)} m)"
        )
    pos = action_to_position(np.clip(p, -1, 1))
    norm = float(np.linalg.norm(quat))
    if norm < 1e-3:
        raise ActionError(
            f"the goal quaternion {np.round(quat, 4).tolist()} is (nearly) zero; give a rotation "
            "(w, x, y, z), e.g. 0 0 1 0 for the gripper pointing down"
        )
    if not -tol <= grip <= 1 + tol:
        raise ActionError(f"gripper command {grip:.4f} is outside [0, 1] (0 closed, 1 open)")
    return PoseGoal(
        tuple(float(v) for v in pos),
        tuple(float(v) for v in quat / norm),  # type: ignore[arg-type]
        float(np.clip(grip, 0.0, 1.0)),
    )


def observation_dict(obs: Observation, instruction: str) -> dict:
    """An environment observation (fresh arrays) from a simulator observation."""
    return {
        "rgb": np.array(obs.rgb, np.uint8),
        "depth": np.array(obs.depth, np.float32),
        "joints": np.clip(np.array(obs.joints, np.float32), -JOINT_LIMIT_RAD, JOINT_LIMIT_RAD),
        "instruction": instruction,
    }


def to_observation(obs: dict) -> Observation:
    """The planner's view of an environment observation (rgb, depth, joints)."""
    return Observation(np.asarray(obs["rgb"]), np.asarray(obs["depth"]), np.asarray(obs["joints"]))
