"""Is a scene physically possible? Rules every block of a scene must satisfy.

A scene can be played only if, before anything moves, every block

- sits flat on a face (tilted at most ``MAX_TILT_DEG``),
- rests on the table top or on the top face of another block (its bottom within
  ``REST_TOLERANCE`` of that surface, its centre above it): not floating, not sunk
  into or under the table, not beside the table's edge,
- does not intersect another block (by more than ``OVERLAP_TOLERANCE``),
- lies inside the arm's reach: a top-down grasp at its centre and the lift above it
  (``LIFT_HEIGHT``) both have an inverse-kinematics solution.

A scene file may hold nothing but the tabletop dreamplan builds: the arm, the table
and its surroundings, the four blocks (:func:`foreign_objects`). A fifth object on,
above or beside a block (a purple cube on the one to pick, a mug by the target) is
refused at load, named: the planner was never trained with one, does not see it as an
obstacle, and released blocks onto it.

The rules work on plain geometry (:class:`BlockState`, :class:`TableTop`) so that a
seeded layout can be checked without building or rendering a scene
(:func:`layout_state`); :func:`check_sim` applies them to a loaded simulation.
Lengths in metres, angles in degrees in messages.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan.errors import SceneError
from dreamplan.geometry import quat_from_yaw_top_down
from dreamplan.sim.scene import TABLE_HALF, WORKSPACE_X, WORKSPACE_Y, SceneLayout
from dreamplan.tasks import BLOCK_SIZE, COLOURS, LIFT_HEIGHT, grasp_yaw

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.sim.kinematics import ArmKinematics
    from dreamplan.sim.simulator import Sim

__all__ = [
    "REST_TOLERANCE",
    "MAX_TILT_DEG",
    "OVERLAP_TOLERANCE",
    "TABLE_GEOM",
    "BlockState",
    "TableTop",
    "Reach",
    "layout_state",
    "scene_problems",
    "sim_state",
    "arm_reach",
    "check_sim",
    "KnownObjects",
    "foreign_objects",
]

REST_TOLERANCE = 0.004  #: a block's bottom may be this far from its supporting surface [m]
MAX_TILT_DEG = 4.0  #: largest tilt of a resting block's face from horizontal [deg]
OVERLAP_TOLERANCE = 0.001  #: largest interpenetration of two blocks [m]
TABLE_GEOM = "table"  #: the box geom whose top face is the table top
_H = BLOCK_SIZE / 2


@dataclass(frozen=True)
class BlockState:
    """A block's centre (3,) [m] and rotation matrix (3, 3), world frame."""

    position: np.ndarray
    rotation: np.ndarray

    @property
    def tilt_deg(self) -> float:
        """Angle between world z and the block axis nearest to it [deg] (0: flat on a face)."""
        return math.degrees(math.acos(min(1.0, float(np.abs(self.rotation[2]).max()))))

    @property
    def half_height(self) -> float:
        """Vertical half extent [m]."""
        return float(_H * np.abs(self.rotation[2]).sum())

    def horizontal_axes(self) -> np.ndarray:
        """(2, 2): the two block axes nearest to horizontal, projected on xy, unit length."""
        order = np.argsort(np.abs(self.rotation[2]))[:2]
        axes = self.rotation[:2, order].T
        return axes / np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-9)

    def covers(self, xy: np.ndarray) -> bool:
        """Whether the point ``xy`` lies above (or below) this block's top face."""
        d = self.horizontal_axes() @ (np.asarray(xy, float) - self.position[:2])
        return bool(np.all(np.abs(d) <= _H))

    @property
    def yaw(self) -> float:
        """Heading of a horizontal face normal [rad]."""
        a = self.horizontal_axes()[0]
        return math.atan2(float(a[1]), float(a[0]))


@dataclass(frozen=True)
class TableTop:
    """The table's top face: height [m], centre (2,) [m], half sizes (2,) [m], and its
    in-plane axes (2, 2) (unit rows)."""

    z: float
    centre: np.ndarray
    half: np.ndarray
    axes: np.ndarray

    def covers(self, xy: np.ndarray) -> bool:
        d = self.axes @ (np.asarray(xy, float) - self.centre)
        return bool(np.all(np.abs(d) <= self.half))


#: whether the arm can grasp a block: colour, state -> bool
Reach = Callable[[str, BlockState], bool]


def _name(colour: str) -> str:
    return f"block {colour}"


def _overlap(a: BlockState, b: BlockState) -> float:
    """Interpenetration depth [m] of two blocks (0 if apart), boxes as upright prisms."""
    z = min(a.position[2] + a.half_height, b.position[2] + b.half_height) - max(
        a.position[2] - a.half_height, b.position[2] - b.half_height
    )
    if z <= 0:
        return 0.0
    depth = z
    d = b.position[:2] - a.position[:2]
    for axis in (*a.horizontal_axes(), *b.horizontal_axes()):  # separating axes of two squares
        ra = _H * np.abs(a.horizontal_axes() @ axis).sum()
        rb = _H * np.abs(b.horizontal_axes() @ axis).sum()
        depth = min(depth, ra + rb - abs(float(d @ axis)))
        if depth <= 0:
            return 0.0
    return float(depth)


def _cm(x: float) -> str:
    return f"{x * 100:.1f} cm"


def scene_problems(blocks: Mapping[str, BlockState], table: TableTop, reach: Reach | None = None) -> list[str]:
    """Every rule a block breaks, one message each (naming the block and the rule);
    empty if the scene is possible. ``reach=None`` skips the reach rule."""
    problems: list[str] = []
    for c, b in blocks.items():
        if b.tilt_deg > MAX_TILT_DEG:
            problems.append(
                f"{_name(c)} is tilted {b.tilt_deg:.1f} degrees; blocks must sit flat on a face "
                f"(at most {MAX_TILT_DEG:g} degrees)"
            )
    names = list(blocks)
    for i, a in enumerate(names):
        for o in names[i + 1 :]:
            depth = _overlap(blocks[a], blocks[o])
            if depth > OVERLAP_TOLERANCE:
                problems.append(f"{_name(a)} overlaps {_name(o)} by {_cm(depth)}; blocks must not intersect")
    for c, b in blocks.items():
        problem = _support_problem(c, b, blocks, table)
        if problem:
            problems.append(problem)
    if reach is not None:
        for c, b in blocks.items():
            if not reach(c, b):
                x, y, z = (float(v) for v in b.position)
                problems.append(
                    f"{_name(c)} at ({x:.2f}, {y:.2f}, {z:.2f}) m is out of the arm's reach (no top-down grasp "
                    f"reaches it); blocks must lie where the arm can grasp them, as in the seeded workspace "
                    f"x {WORKSPACE_X[0]:.2f}-{WORKSPACE_X[1]:.2f} m, y {WORKSPACE_Y[0]:.2f}-{WORKSPACE_Y[1]:.2f} m"
                )
    return problems


_REST_RULE = "blocks must rest on the table or on another block"


def _support_problem(c: str, b: BlockState, blocks: Mapping[str, BlockState], table: TableTop) -> str | None:
    """Why block ``c`` does not rest on the table or on a block, or None."""
    xy, bottom = b.position[:2], float(b.position[2]) - b.half_height
    surfaces: list[tuple[float, str]] = []  # (height [m], what) under the block's centre
    if table.covers(xy):
        surfaces.append((table.z, "the table"))
    for o, ob in blocks.items():
        if o != c and ob.covers(xy):
            surfaces.append((float(ob.position[2]) + ob.half_height, _name(o)))
    if any(abs(bottom - z) <= REST_TOLERANCE for z, _ in surfaces):
        return None
    if table.covers(xy) and bottom < table.z - REST_TOLERANCE:
        top = float(b.position[2]) + b.half_height
        if top <= table.z + REST_TOLERANCE:
            return f"{_name(c)} is under the table ({_cm(table.z - top)} below its top); {_REST_RULE}"
        return f"{_name(c)} sinks {_cm(table.z - bottom)} into the table; {_REST_RULE}"
    below = [(z, what) for z, what in surfaces if z < bottom]
    if below:
        z, what = max(below)
        return f"{_name(c)} floats {_cm(bottom - z)} above {what}; {_REST_RULE}"
    if not surfaces:
        return f"{_name(c)} at ({xy[0]:.2f}, {xy[1]:.2f}) m is not above the table (nothing under it); {_REST_RULE}"
    return None  # only blocks it intersects lie under it: reported as an overlap


# -- objects that are not part of the tabletop ---------------------------------------------
@dataclass(frozen=True)
class KnownObjects:
    """What dreamplan's own tabletop holds: the names of its bodies, each with its number
    of geoms, and the names of the geoms fixed to the world (table, floor, pedestal)."""

    bodies: Mapping[str, int]
    world_geoms: frozenset[str]


def _where(model, body: int) -> str:
    """Where body ``body`` of MuJoCo ``model`` is, in words, for a message."""
    parent = int(model.body_parentid[body])
    if parent == 0:
        x, y, z = (float(v) for v in model.body_pos[body])
        return f"at ({x:.2f}, {y:.2f}, {z:.2f}) m"
    return f"inside body {model.body(parent).name or f'#{parent}'!r}"


def foreign_objects(model, known: KnownObjects) -> list[str]:
    """Every body and world geom of MuJoCo ``model`` that ``known`` (the tabletop
    dreamplan builds) does not hold, and every geom added to one of its bodies, one
    phrase each naming it and where it is; empty when there is none."""
    out: list[str] = []
    for b in range(1, model.nbody):
        name = model.body(b).name
        if name not in known.bodies:
            out.append(f"body {name or f'#{b} (unnamed)'!r} {_where(model, b)}")
        elif int(model.body_geomnum[b]) > known.bodies[name]:
            out.append(
                f"{int(model.body_geomnum[b]) - known.bodies[name]} geom(s) more than dreamplan's own on body {name!r}"
            )
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) == 0 and model.geom(g).name not in known.world_geoms:
            x, y, z = (float(v) for v in model.geom_pos[g])
            name = model.geom(g).name
            out.append(f"geom {name or f'#{g} (unnamed)'!r} at ({x:.2f}, {y:.2f}, {z:.2f}) m")
    return out


# -- sources of states -------------------------------------------------------------------
def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def layout_state(layout: SceneLayout) -> tuple[dict[str, BlockState], TableTop]:
    """The blocks and table top of a seeded layout, without building a scene."""
    blocks = {c: BlockState(np.array([x, y, _H]), _yaw_matrix(yaw)) for c, (x, y, yaw) in layout.blocks.items()}
    table = TableTop(0.0, np.array(layout.table_xy, float), np.array(TABLE_HALF[:2], float), np.eye(2))
    return blocks, table


def sim_state(sim: "Sim") -> tuple[dict[str, BlockState], TableTop]:
    """The blocks and table top of a simulation's current state (positions after
    ``mj_forward``). The table is the box geom ``table``."""

    mujoco = _mujoco()
    m, d = sim.model, sim.data
    blocks = {c: BlockState(d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()) for c, b in sim.block_body.items()}
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, TABLE_GEOM)
    rot = d.geom_xmat[g].reshape(3, 3)
    up = int(np.abs(rot[2]).argmax())  # the box axis nearest to vertical
    flat = [k for k in range(3) if k != up]
    top = float(d.geom_xpos[g][2] + np.abs(rot[2]) @ m.geom_size[g])
    table = TableTop(top, d.geom_xpos[g][:2].copy(), m.geom_size[g][flat].copy(), rot[:2, flat].T.copy())
    return blocks, table


def arm_reach(kinematics: "ArmKinematics") -> Reach:
    """Reach rule from the arm's inverse kinematics: a top-down grasp at the block's
    centre and the same grasp ``LIFT_HEIGHT`` higher must both be solvable."""

    def reach(colour: str, b: BlockState) -> bool:
        p = np.asarray(b.position, float)
        q = quat_from_yaw_top_down(grasp_yaw(p, b.yaw))
        for target in (p, p + [0.0, 0.0, LIFT_HEIGHT]):
            if not kinematics.solve(target, q, kinematics.q_nominal, rng=np.random.default_rng(0)).ok:
                return False
        return True

    return reach


def check_sim(sim: "Sim") -> None:
    """Raise :class:`SceneError` naming every block of ``sim`` that breaks a rule."""
    blocks, table = sim_state(sim)
    problems = scene_problems({c: blocks[c] for c in COLOURS}, table, arm_reach(sim.kinematics))
    if problems:
        settles = any(w in p for p in problems for w in (" floats ", " sinks ", " tilted ", " overlaps "))
        raise SceneError(
            f"scene {sim.source} is not physically possible: "
            + "; ".join(problems)
            + (" (or pass --settle to let physics settle the scene first)" if settles else "")
        )
