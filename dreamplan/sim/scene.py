"""The tabletop scene: seeded randomisation and the MJCF that describes it.

World frame: x forward from the robot, z up, the table top at z = 0 [m]. The arm
base sits at the origin. A layout is fully determined by its seed.

Randomisation (after the published setup):
- the table's centre is drawn uniformly in a 50 cm x 50 cm box centred in front of
  the robot; the table is large enough to always hold the block workspace;
- the four blocks are placed uniformly in the workspace window, at least
  ``MIN_BLOCK_SPACING`` apart (centre to centre) so that an open gripper fits
  between them, each with a uniform random yaw;
- the arm's start pose puts the gripper, pointing down, in a box off to the
  robot's left of the workspace, with a random yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dreamplan.tasks import BLOCK_SIZE, COLOURS

__all__ = [
    "ARM_JOINTS",
    "CAMERA",
    "GRIP_SITE",
    "GRIPPER_ACTUATOR",
    "FINGER_JOINTS",
    "BLOCK_RGBA",
    "WORKSPACE_X",
    "WORKSPACE_Y",
    "TABLE_BOX_CENTRE",
    "TABLE_BOX_SIZE",
    "TABLE_HALF",
    "MIN_BLOCK_SPACING",
    "GRIPPER_MAX_OPENING",
    "SceneLayout",
    "sample_layout",
    "scene_xml",
    "block_body",
]

ARM_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS: tuple[str, str] = ("finger_left", "finger_right")
GRIPPER_ACTUATOR = "gripper"
GRIP_SITE = "grip"
CAMERA = "workspace"

GRIPPER_MAX_OPENING = 0.04  #: slide of each finger when fully open [m]
WORKSPACE_X = (0.30, 0.58)  #: block centres, x range [m]
WORKSPACE_Y = (-0.20, 0.20)  #: block centres, y range [m]
TABLE_BOX_CENTRE = (0.45, 0.0)  #: centre of the box the table centre is drawn from [m]
TABLE_BOX_SIZE = 0.50  #: side of that box [m]
TABLE_HALF = (0.65, 0.65, 0.02)  #: table top half sizes [m]
MIN_BLOCK_SPACING = 0.085  #: minimum centre distance between blocks [m]
START_BOX = ((0.16, 0.30), (0.26, 0.38), (0.20, 0.30))  #: gripper start x, y, z [m]

BLOCK_RGBA: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.12, 0.10, 1.0),
    "green": (0.12, 0.70, 0.20, 1.0),
    "yellow": (0.95, 0.85, 0.10, 1.0),
    "blue": (0.12, 0.25, 0.90, 1.0),
}

# (name, body offset along the parent's z [m], joint axis, range [rad], kp)
_ARM = [
    ("joint1", 0.06, "0 0 1", (-2.9, 2.9), 1500),
    ("joint2", 0.27, "0 1 0", (-1.9, 1.9), 1500),
    ("joint3", 0.16, "0 0 1", (-2.9, 2.9), 1000),
    ("joint4", 0.16, "0 1 0", (-0.2, 2.9), 1000),
    ("joint5", 0.19, "0 0 1", (-2.9, 2.9), 500),
    ("joint6", 0.19, "0 1 0", (-2.2, 2.2), 500),
    ("joint7", 0.07, "0 0 1", (-2.9, 2.9), 300),
]
_LINK_RADIUS = [0.055, 0.05, 0.045, 0.045, 0.04, 0.035, 0.03]
# length of the link geom that follows each joint, up to the next joint [m]
_LINK_LENGTH = [a[1] for a in _ARM[1:]] + [0.0]


def block_body(colour: str) -> str:
    """MJCF body (and free joint) name of a block."""
    return f"block_{colour}"


@dataclass(frozen=True)
class SceneLayout:
    """Everything a seed decides. Positions in [m], angles in [rad]."""

    seed: int
    table_xy: tuple[float, float]
    blocks: dict[str, tuple[float, float, float]]  # colour -> (x, y, yaw)
    start_grip: tuple[float, float, float]
    start_yaw: float


def sample_layout(seed: int) -> SceneLayout:
    """Draw a layout from ``seed`` (any non-negative int); deterministic."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5CE7E]))
    half = TABLE_BOX_SIZE / 2
    table = (
        float(TABLE_BOX_CENTRE[0] + rng.uniform(-half, half)),
        float(TABLE_BOX_CENTRE[1] + rng.uniform(-half, half)),
    )
    placed: list[np.ndarray] = []
    while len(placed) < len(COLOURS):
        xy = np.array([rng.uniform(*WORKSPACE_X), rng.uniform(*WORKSPACE_Y)])
        if all(np.linalg.norm(xy - p) >= MIN_BLOCK_SPACING for p in placed):
            placed.append(xy)
    order = rng.permutation(len(COLOURS))
    blocks = {
        COLOURS[i]: (float(placed[k][0]), float(placed[k][1]), float(rng.uniform(0, math.pi / 2)))
        for k, i in enumerate(order)
    }
    start = tuple(float(rng.uniform(*r)) for r in START_BOX)
    azimuth = math.atan2(start[1], start[0])
    start_yaw = float(azimuth + rng.uniform(-0.5, 0.5))
    return SceneLayout(int(seed), table, blocks, start, start_yaw)  # type: ignore[arg-type]


def _f(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _camera_xyaxes(pos: np.ndarray, target: np.ndarray) -> str:
    fwd = target - pos
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return _f(np.concatenate([right, up]))


CAMERA_POS = np.array([0.80, 0.0, 0.56])  #: fixed camera position [m]
CAMERA_TARGET = np.array([0.44, 0.0, 0.0])  #: the point it looks at [m]
CAMERA_FOVY = 48.0  #: vertical field of view [deg]


def _arm_xml() -> str:
    open_ = []
    for i, (name, offset, axis, rng_, kp) in enumerate(_ARM):
        r, length = _LINK_RADIUS[i], _LINK_LENGTH[i]
        geom = (
            f'<geom class="arm" type="capsule" fromto="0 0 0 0 0 {length:.4g}" size="{r}"/>'
            if length > 0
            else ""
        )
        open_.append(
            f'<body name="link{i + 1}" pos="0 0 {offset}" gravcomp="1">'
            f'<joint name="{name}" axis="{axis}" range="{rng_[0]} {rng_[1]}"/>'
            f"{geom}"
        )
    hand = f"""
      <geom class="arm" type="box" pos="0 0 0.02" size="0.025 0.06 0.015"/>
      <geom class="arm" type="cylinder" pos="0 0 -0.005" size="0.03 0.012"/>
      <site name="{GRIP_SITE}" pos="0 0 0.08" size="0.006" rgba="1 0 1 0.5" group="3"/>
      <body name="finger_left_body" pos="0 0.010 0.035" gravcomp="1">
        <joint name="finger_left" type="slide" axis="0 1 0" range="0 {GRIPPER_MAX_OPENING}"/>
        <geom class="finger" type="box" pos="0 0 0.0275" size="0.012 0.006 0.0275"/>
      </body>
      <body name="finger_right_body" pos="0 -0.010 0.035" gravcomp="1">
        <joint name="finger_right" type="slide" axis="0 -1 0" range="0 {GRIPPER_MAX_OPENING}"/>
        <geom class="finger" type="box" pos="0 0 0.0275" size="0.012 0.006 0.0275"/>
      </body>"""
    return "\n".join(open_) + hand + "</body>" * len(_ARM)


def scene_xml(layout: SceneLayout, start_qpos: np.ndarray | None = None) -> str:
    """Self-contained MJCF for ``layout``.

    ``start_qpos`` (nq,) becomes the keyframe ``start`` (the episode's initial state).
    """
    blocks = []
    h = BLOCK_SIZE / 2
    for colour in COLOURS:
        x, y, yaw = layout.blocks[colour]
        quat = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
        blocks.append(
            f'<body name="{block_body(colour)}" pos="{x:.6g} {y:.6g} {h:.6g}" quat="{_f(quat)}">'
            f'<freejoint name="{block_body(colour)}"/>'
            f'<geom class="block" name="{block_body(colour)}" rgba="{_f(BLOCK_RGBA[colour])}"/>'
            "</body>"
        )
    actuators = "\n".join(
        f'<position name="act_{name}" joint="{name}" kp="{kp}" kv="{0.04 * kp:.4g}" '
        f'ctrlrange="{rng_[0]} {rng_[1]}"/>'
        for name, _, _, rng_, kp in _ARM
    )
    key = ("<!-- keyframe 'start': the arm's start pose. dreamplan reads only its arm and finger\n"
           "       entries; move a block by editing its <body pos> / quat above. -->\n  ") if start_qpos is not None else ""
    key += f'<keyframe><key name="start" qpos="{_f(start_qpos)}" ctrl="{_f(_ctrl_for(start_qpos))}"/></keyframe>' if start_qpos is not None else ""
    tx, ty = layout.table_xy
    return f"""<mujoco model="dreamplan_tabletop_seed{layout.seed}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <quality offsamples="0" shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <map znear="0.02" zfar="4"/>
  </visual>
  <default>
    <joint armature="0.05" damping="0.5"/>
    <default class="arm">
      <geom contype="4" conaffinity="1" rgba="0.78 0.78 0.80 1" density="600"/>
    </default>
    <default class="finger">
      <joint armature="0.01" damping="2"/>
      <geom contype="8" conaffinity="1" condim="4" friction="1.5 0.02 0.001" rgba="0.25 0.25 0.28 1"
            solref="0.004 1" solimp="0.95 0.99 0.001" density="1500"/>
    </default>
    <default class="block">
      <geom type="box" size="{h} {h} {h}" contype="2" conaffinity="15" condim="4" friction="1 0.01 0.001"
            mass="0.05" solref="0.004 1" solimp="0.95 0.99 0.001"/>
    </default>
    <default class="scenery">
      <geom contype="0" conaffinity="0"/>
    </default>
  </default>
  <worldbody>
    <light name="sun" directional="true" pos="0.4 0 2" dir="-0.2 0 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <geom name="floor" class="scenery" type="plane" pos="0 0 -0.75" size="3 3 0.1" rgba="0.35 0.36 0.38 1"/>
    <geom name="table" type="box" pos="{tx:.6g} {ty:.6g} {-TABLE_HALF[2]}" size="{_f(TABLE_HALF)}"
          contype="1" conaffinity="0" rgba="0.62 0.52 0.40 1" friction="1 0.01 0.001"/>
    <geom name="pedestal" class="scenery" type="cylinder" pos="0 0 -0.375" size="0.09 0.375" rgba="0.3 0.3 0.32 1"/>
    <camera name="{CAMERA}" pos="{_f(CAMERA_POS)}" xyaxes="{_camera_xyaxes(CAMERA_POS, CAMERA_TARGET)}" fovy="{CAMERA_FOVY}"/>
    <body name="base">
      <geom class="arm" type="cylinder" pos="0 0 0.03" size="0.07 0.03"/>
      {_arm_xml()}
    </body>
    {"".join(blocks)}
  </worldbody>
  <equality>
    <joint name="finger_coupling" joint1="finger_right" joint2="finger_left" polycoef="0 1 0 0 0"
           solref="0.004 1"/>
  </equality>
  <actuator>
    {actuators}
    <position name="{GRIPPER_ACTUATOR}" joint="finger_left" kp="1000" kv="20" ctrlrange="0 {GRIPPER_MAX_OPENING}"
              forcerange="-15 15"/>
  </actuator>
  {key}
</mujoco>
"""


def _ctrl_for(qpos: np.ndarray) -> np.ndarray:
    """Actuator controls that hold the arm at ``qpos`` (arm joints first) with the gripper open."""
    q = np.asarray(qpos, dtype=float)
    return np.concatenate([q[: len(ARM_JOINTS)], [GRIPPER_MAX_OPENING]])
