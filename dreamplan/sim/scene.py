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
  robot's left of the workspace, with a random yaw;
- with the ``stacked`` arrangement (:data:`ARRANGEMENTS`) the scene starts with one
  tower of two (two thirds of the seeds) or three blocks: the blocks on top stand on
  the one below, shifted at most 3 mm and turned at most 0.15 rad, drawn from a
  stream of their own, so the flat layout of a seed does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from dreamplan.sim.look import (  # noqa: F401 (BLOCK_RGBA, CAMERA_FOVY re-exported)
    BLOCK_RGBA,
    CAMERA_FOVY,
    FAMILIES,
    LOOK_MODES,
    MIXED_DEFAULT_SHARE,
    Look,
    LookError,
    camera_rotation_offset,
    look_rng,
)
from dreamplan.robots.capsule_arm import describe as _capsule
from dreamplan.robots.mjcf import robot_parts
from dreamplan.tasks import EVAL_SEED_START
from dreamplan.tasks import BLOCK_SIZE, COLOURS

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.robots.description import RobotDescription

__all__ = [
    "ARM_JOINTS",
    "CAMERA",
    "CAMERA_POS",
    "RENDER_NOISE_NUMERIC",
    "CAMERA_TARGET",
    "CAMERA_FOVY",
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
    "ARRANGEMENTS",
    "sample_layout",
    "scene_xml",
    "look_xml",
    "camera_pose",
    "frames_blocks",
    "look_for_seed",
    "held_out_look",
    "look_from_spec",
    "VIEW_MARGIN",
    "LOOK_DRAWS",
    "block_body",
    "ROBOT_TEXT",
    "OVERVIEW_POS",
    "OVERVIEW_TARGET",
    "OVERVIEW_FOVY",
    "overview_pose",
]

# The capsule arm's names (dreamplan.robots.capsule_arm); other robots name their own
ARM_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS: tuple[str, str] = ("finger_left", "finger_right")
GRIPPER_ACTUATOR = "gripper"
GRIP_SITE = "grip"
CAMERA = "workspace"
RENDER_NOISE_NUMERIC = "dreamplan_render_noise"  #: MJCF custom numeric holding the render noise std
ROBOT_TEXT = "dreamplan_robot"  #: MJCF custom text naming a scene's robot (absent: the capsule arm)

GRIPPER_MAX_OPENING = 0.04  #: slide of each finger when fully open [m] (the capsule arm's; the Panda's is the same)
WORKSPACE_X = (0.30, 0.58)  #: block centres, x range [m]
WORKSPACE_Y = (-0.20, 0.20)  #: block centres, y range [m]
TABLE_BOX_CENTRE = (0.45, 0.0)  #: centre of the box the table centre is drawn from [m]
TABLE_BOX_SIZE = 0.50  #: side of that box [m]
TABLE_HALF = (0.65, 0.65, 0.02)  #: table top half sizes [m]
MIN_BLOCK_SPACING = 0.085  #: minimum centre distance between blocks [m]
START_BOX = ((0.16, 0.30), (0.26, 0.38), (0.20, 0.30))  #: gripper start x, y, z [m]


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
    #: {block: the block it starts on}; blocks not listed start on the table
    stacked_on: dict[str, str] = field(default_factory=dict)

    def level(self, colour: str) -> int:
        """0 on the table, 1 on one block, 2 on two."""
        n, c = 0, colour
        while c in self.stacked_on:
            n, c = n + 1, self.stacked_on[c]
        return n


ARRANGEMENTS = ("flat", "stacked")  #: how a seeded scene's blocks start (see the module docstring)


def sample_layout(seed: int, arrangement: str = "flat") -> SceneLayout:
    """Draw a layout from ``seed`` (any non-negative int) and ``arrangement`` (one of
    :data:`ARRANGEMENTS`); deterministic."""
    if arrangement not in ARRANGEMENTS:
        raise ValueError(f"arrangement must be one of {', '.join(ARRANGEMENTS)}, got {arrangement!r}")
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
    layout = SceneLayout(int(seed), table, blocks, start, start_yaw)  # type: ignore[arg-type]
    return _stack(layout) if arrangement == "stacked" else layout


def _stack(layout: SceneLayout) -> SceneLayout:
    """``layout`` with one tower of two or three blocks (its own random stream)."""
    rng = np.random.default_rng(np.random.SeedSequence([layout.seed, 0x57AC]))
    height = 2 if rng.uniform() < 2 / 3 else 3
    order = [COLOURS[int(i)] for i in rng.permutation(len(COLOURS))[:height]]  # bottom first
    blocks = dict(layout.blocks)
    on: dict[str, str] = {}
    for below, top in zip(order, order[1:]):
        x, y, yaw = blocks[below]
        dx, dy = rng.uniform(-0.003, 0.003, 2)
        blocks[top] = (float(x + dx), float(y + dy), float(yaw + rng.uniform(-0.15, 0.15)))
        on[top] = below
    return replace(layout, blocks=blocks, stacked_on=on)


def _f(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _camera_axes(pos: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    fwd = target - pos
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return right, up


CAMERA_POS = np.array([0.80, 0.0, 0.56])  #: camera position of the default look [m]
CAMERA_TARGET = np.array([0.44, 0.0, 0.0])  #: the point the default camera looks at [m]
VIEW_MARGIN = 0.06  #: a drawn look's camera keeps every block centre this far inside the image [of its side]
LOOK_DRAWS = 50  #: draws of a look before giving up on framing the blocks (then: the default camera)


OVERVIEW_POS = np.array([1.15, -1.05, 0.95])  #: a camera beside the table that shows the whole robot [m]
OVERVIEW_TARGET = np.array([0.25, 0.05, 0.28])  #: the point it looks at [m]
OVERVIEW_FOVY = 45.0  #: its vertical field of view [deg]


def overview_pose() -> tuple[np.ndarray, np.ndarray]:
    """The overview camera (for pictures of the robot, never an observation): position
    (3,) [m] and rotation (3, 3) (columns: x right, y up, z backwards), as :func:`camera_pose`."""
    right, up = _camera_axes(OVERVIEW_POS, OVERVIEW_TARGET)
    return OVERVIEW_POS.copy(), np.stack([right, up, np.cross(right, up)], 1)


def camera_pose(look: Look) -> tuple[np.ndarray, np.ndarray]:
    """The workspace camera of ``look``: position (3,) [m] (the default one moved by the
    look's offset) and rotation (3, 3) (columns: its x right, y up, z backwards axes;
    the default orientation turned by the look's angles about the camera's own axes)."""
    pos = CAMERA_POS + np.asarray(look.camera_offset, float) if any(look.camera_offset) else CAMERA_POS.copy()
    right, up = _camera_axes(CAMERA_POS, CAMERA_TARGET)
    r = np.stack([right, up, np.cross(right, up)], 1)
    if any(look.camera_angles):
        r = r @ camera_rotation_offset(look.camera_angles)
    return pos, r


def _camera_element(look: Look) -> str:
    pos, r = camera_pose(look)
    return f'<camera name="{CAMERA}" pos="{_f(pos)}" xyaxes="{_f(np.concatenate([r[:, 0], r[:, 1]]))}" fovy="{float(look.fovy_deg)}"/>'


def frames_blocks(layout: SceneLayout, look: Look) -> bool:
    """Whether the camera of ``look`` sees every block of ``layout`` at the start: each
    block's centre projects at least ``VIEW_MARGIN`` of the image side inside the image."""
    pos, r = camera_pose(look)
    f = 0.5 / math.tan(math.radians(look.fovy_deg) / 2)
    for x, y, _ in layout.blocks.values():
        pc = (np.array([x, y, BLOCK_SIZE / 2]) - pos) @ r
        if pc[2] >= 0:
            return False
        u, v = 0.5 + f * pc[0] / -pc[2], 0.5 - f * pc[1] / -pc[2]
        if not (VIEW_MARGIN <= u <= 1 - VIEW_MARGIN and VIEW_MARGIN <= v <= 1 - VIEW_MARGIN):
            return False
    return True


def look_for_seed(seed: int, mode: str) -> Look:
    """The look of scene ``seed`` under ``mode`` (one of :data:`LOOK_MODES`), drawn from
    the seed's look generator (:func:`look_rng`, independent of the layout's).

    ``random`` draws from the training envelope, redrawing (up to ``LOOK_DRAWS`` times)
    until the camera frames every block of the seed's layout (:func:`frames_blocks`);
    an evaluation seed (>= ``EVAL_SEED_START``) gets a held-out look instead (inside
    the envelope, its family drawn from the seed), so no evaluation scene shows a
    training look. ``mixed`` is the default look for a share ``MIXED_DEFAULT_SHARE``
    of seeds, ``random`` otherwise. ``default`` is :meth:`Look.default`.
    """
    if mode not in LOOK_MODES:
        raise LookError(
            f"unknown look {mode!r}; choose one of {', '.join(LOOK_MODES)}, held-out:FAMILY or "
            f"outside:FAMILY (FAMILY: {', '.join(FAMILIES)})"
        )
    if mode == "default":
        return Look.default()
    rng = look_rng(seed)
    if mode == "mixed" and rng.uniform() < MIXED_DEFAULT_SHARE:
        return Look.default()
    layout = sample_layout(seed)
    look = Look.default()
    for _ in range(LOOK_DRAWS):
        if seed >= EVAL_SEED_START:
            look = Look.held_out(rng, FAMILIES[int(rng.integers(len(FAMILIES)))])
        else:
            look = Look.random(rng)
        if frames_blocks(layout, look):
            return look
    return replace(
        look,
        camera_offset=(0.0, 0.0, 0.0),
        camera_angles=(0.0, 0.0, 0.0),  # pragma: no cover
        fovy_deg=CAMERA_FOVY,
    )


def look_from_spec(seed: int, spec: str) -> Look:
    """The look of scene ``seed`` named by ``spec``: a mode (``default``, ``random``,
    ``mixed``: :func:`look_for_seed`) or ``held-out:FAMILY`` / ``outside:FAMILY``
    (:func:`held_out_look`; FAMILY one of table, light, camera, block)."""
    kind, sep, family = spec.partition(":")
    if not sep:
        return look_for_seed(seed, spec)
    if kind not in ("held-out", "outside"):
        raise LookError(
            f"unknown look {spec!r}; choose one of {', '.join(LOOK_MODES)}, held-out:FAMILY or "
            f"outside:FAMILY (FAMILY: {', '.join(FAMILIES)})"
        )
    if family not in FAMILIES:
        raise LookError(f"unknown look family {family!r} in {spec!r}; choose one of {', '.join(FAMILIES)}")
    return held_out_look(seed, family, outside=(kind == "outside"))


def held_out_look(seed: int, family: str, outside: bool = False) -> Look:
    """The evaluation look of scene ``seed`` for ``family`` (:meth:`Look.held_out`, from
    the seed's look generator). Inside the envelope it is redrawn, like a training look,
    until the camera frames every block of the seed's layout; just outside it is taken
    as drawn (a block out of view is one of the things an unfamiliar scene may show)."""
    rng = look_rng(seed)
    look = Look.held_out(rng, family, outside)
    if outside:
        return look
    layout = sample_layout(seed)
    for _ in range(LOOK_DRAWS):
        if frames_blocks(layout, look):
            return look
        look = Look.held_out(rng, family, outside)
    return replace(
        look,
        camera_offset=(0.0, 0.0, 0.0),
        camera_angles=(0.0, 0.0, 0.0),  # pragma: no cover
        fovy_deg=CAMERA_FOVY,
    )


def look_xml(look: Look) -> dict[str, str]:
    """MJCF fragments of ``look``: ``asset`` (table texture), ``headlight``, ``lights``,
    ``floor``, ``table`` (the table geom's colour attribute), ``camera`` and ``custom``
    (the render noise, read back by :class:`~dreamplan.sim.simulator.Sim`)."""
    look.validate()
    asset = ""
    # two decimals where they suffice: the default look's file stays byte-identical to earlier versions
    table_colour = 'rgba="' + " ".join(f"{x:.2f}" if round(x, 2) == x else f"{x:.6g}" for x in look.table_rgb) + ' 1"'
    if look.table_texture != "none":
        builtin = {"checker": "checker", "gradient": "gradient", "speckle": "flat"}[look.table_texture]
        marks = (
            ' mark="random" random="0.05" markrgb="' + _f(look.table_rgb2) + '"'
            if look.table_texture == "speckle"
            else ""
        )
        asset = (
            f'<asset><texture name="table_texture" type="2d" builtin="{builtin}" rgb1="{_f(look.table_rgb)}" '
            f'rgb2="{_f(look.table_rgb2)}" width="128" height="128"{marks}/>'
            f'<material name="table_material" texture="table_texture" texuniform="true" '
            f'texrepeat="{_f([look.table_texture_repeat] * 2)}" rgba="1 1 1 1"/></asset>\n  '
        )
        table_colour = 'material="table_material"'
    lights = []
    for i, (direction, diffuse) in enumerate(look.lights):
        name = "sun" if i == 0 else f"sun{i + 1}"
        lights.append(
            f'<light name="{name}" directional="true" pos="0.4 0 2" dir="{_f(direction)}" '
            f'diffuse="{_f([diffuse] * 3)}" castshadow="false"/>'
        )
    custom = (
        f'<custom><numeric name="{RENDER_NOISE_NUMERIC}" data="{look.render_noise:g}"/></custom>\n  '
        if look.render_noise > 0
        else ""
    )
    return {
        "asset": asset,
        "headlight": (
            f'<headlight ambient="{_f([look.headlight_ambient] * 3)}" '
            f'diffuse="{_f([look.headlight_diffuse] * 3)}" specular="0 0 0"/>'
        ),
        "lights": "\n    ".join(lights),
        "floor": f'rgba="{_f(look.floor_rgb)} 1"',
        "table": table_colour,
        "camera": _camera_element(look),
        "custom": custom,
    }


def scene_xml(
    layout: SceneLayout,
    start_qpos: np.ndarray | None = None,
    look: Look | None = None,
    robot: "RobotDescription | None" = None,
    start_ctrl: np.ndarray | None = None,
) -> str:
    """Self-contained MJCF for ``layout`` as it looks in ``look`` (default: :meth:`Look.default`),
    with ``robot`` (default: the capsule arm) standing at its base placement.

    ``start_qpos`` (nq,) and ``start_ctrl`` (nu,) become the keyframe ``start`` (the
    episode's initial state; without ``start_ctrl``, the capsule arm's controls holding
    ``start_qpos`` with the gripper open). A robot other than the capsule arm is named
    in the custom text ``dreamplan_robot`` (:data:`ROBOT_TEXT`), so that loading the
    file finds it again.
    """

    look = look or Look.default()
    robot = robot or _capsule()
    parts = robot_parts(robot)
    blocks = []
    h = BLOCK_SIZE / 2
    for colour in COLOURS:
        x, y, yaw = layout.blocks[colour]
        z = h + layout.level(colour) * (BLOCK_SIZE + 1e-4)  # a tenth of a millimetre apart: no initial contact force
        quat = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
        blocks.append(
            f'<body name="{block_body(colour)}" pos="{x:.6g} {y:.6g} {z:.6g}" quat="{_f(quat)}">'
            f'<freejoint name="{block_body(colour)}"/>'
            f'<geom class="block" name="{block_body(colour)}" rgba="{_f(look.block_rgb(colour))} 1"/>'
            "</body>"
        )
    key = (
        (
            "<!-- keyframe 'start': the arm's start pose. dreamplan reads only its arm and finger\n"
            "       entries; move a block by editing its <body pos> / quat above. -->\n  "
        )
        if start_qpos is not None
        else ""
    )
    if start_qpos is not None:
        ctrl = _ctrl_for(start_qpos) if start_ctrl is None else start_ctrl
        key += f'<keyframe><key name="start" qpos="{_f(start_qpos)}" ctrl="{_f(ctrl)}"/></keyframe>'
    tx, ty = layout.table_xy
    lx = look_xml(look)
    custom = lx["custom"]
    if robot.name != _capsule().name:
        custom += f'<custom><text name="{ROBOT_TEXT}" data="{robot.name}"/></custom>\n  '
    bx, by = robot.base.position[:2]
    defaults = parts.defaults + "\n    " if parts.defaults else ""
    equality = f"  <equality>\n    {parts.equality}\n  </equality>\n" if parts.equality else ""
    extra = parts.extra + "\n  " if parts.extra else ""
    return f"""<mujoco model="dreamplan_tabletop_seed{layout.seed}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  {custom}{lx["asset"]}<visual>
    <quality offsamples="0" shadowsize="0"/>
    {lx["headlight"]}
    <map znear="0.02" zfar="4"/>
  </visual>
  <default>
    <joint armature="0.05" damping="0.5"/>
    {defaults}<default class="block">
      <geom type="box" size="{h} {h} {h}" contype="2" conaffinity="15" condim="4" friction="1 0.01 0.001"
            mass="0.05" solref="0.004 1" solimp="0.95 0.99 0.001"/>
    </default>
    <default class="scenery">
      <geom contype="0" conaffinity="0"/>
    </default>
  </default>
  <worldbody>
    {lx["lights"]}
    <geom name="floor" class="scenery" type="plane" pos="0 0 -0.75" size="3 3 0.1" {lx["floor"]}/>
    <geom name="table" type="box" pos="{tx:.6g} {ty:.6g} {-TABLE_HALF[2]}" size="{_f(TABLE_HALF)}"
          contype="1" conaffinity="0" {lx["table"]} friction="1 0.01 0.001"/>
    <geom name="pedestal" class="scenery" type="cylinder" pos="{bx:.6g} {by:.6g} -0.375" size="0.09 0.375" rgba="0.3 0.3 0.32 1"/>
    {lx["camera"]}
    {parts.body}
    {"".join(blocks)}
  </worldbody>
{equality}  <actuator>
    {parts.actuators}
  </actuator>
  {extra}{key}
</mujoco>
"""


def _ctrl_for(qpos: np.ndarray) -> np.ndarray:
    """The capsule arm's actuator controls that hold it at ``qpos`` (arm joints first) with the gripper open."""
    q = np.asarray(qpos, dtype=float)
    return np.concatenate([q[: len(ARM_JOINTS)], [GRIPPER_MAX_OPENING]])
