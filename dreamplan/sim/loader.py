"""Loading scenes: a seeded random scene, or a user's MJCF file, checked for what we
need (:func:`check_model`) and for being physically possible
(:func:`dreamplan.sim.scene_checks.check_sim`), optionally after letting physics settle
it (:func:`settle_scene`)."""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING
from pathlib import Path

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan.errors import DreamplanError, SceneError
from dreamplan.geometry import quat_from_yaw_top_down
from dreamplan.io import kind_of
from dreamplan.robots.description import RobotDescription, RobotError
from dreamplan.robots.mjcf import check_robot_model
from dreamplan.robots.registry import DEFAULT_ROBOT, resolve_robot
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.scene import CAMERA, ROBOT_TEXT, block_body, look_from_spec, ARRANGEMENTS, sample_layout, scene_xml
from dreamplan.sim.look import Look
from dreamplan.sim.scene_checks import TABLE_GEOM, KnownObjects, check_sim, foreign_objects
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import BLOCK_SIZE, COLOURS

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

__all__ = [
    "SETTLE_S",
    "random_scene_xml",
    "resolve_look",
    "load_scene",
    "check_model",
    "settle_scene",
    "default_camera_vector",
    "compile_robot_scene",
    "scene_robot",
]

SETTLE_S = 1.0  #: simulated time a scene settles for with --settle [s]
_NEEDS_BLOCKS = f"a scene needs blocks {', '.join(COLOURS)}"


def random_scene_xml(
    seed: int,
    look: "Look | str | None" = None,
    arrangement: str = "flat",
    robot: "RobotDescription | str | Path | None" = None,
) -> str:
    """Self-contained MJCF of the seeded scene, its ``start`` keyframe included, as it
    looks in ``look``: a :class:`Look`, or a look name of
    :func:`~dreamplan.sim.scene.look_from_spec` (``default``, ``random``, ``mixed``,
    ``held-out:FAMILY``, ``outside:FAMILY``); None is the default look.
    ``arrangement``: ``flat`` (every block on the table) or ``stacked`` (one tower of
    two or three blocks), see :data:`~dreamplan.sim.scene.ARRANGEMENTS`. ``robot``: a
    description, a registered robot's name or the path of a robot TOML file
    (:func:`~dreamplan.robots.registry.resolve_robot`; None: the capsule arm); its start
    pose puts the grip point where the seed says, pointing down."""
    if seed < 0:
        raise SceneError(f"seed must be a non-negative integer, got {seed}")
    if arrangement not in ARRANGEMENTS:
        raise SceneError(f"unknown arrangement {arrangement!r}; choose one of {', '.join(ARRANGEMENTS)}")
    look = resolve_look(seed, look)
    robot = resolve_robot(robot)
    layout = sample_layout(seed, arrangement)
    sim = Sim(compile_robot_scene(scene_xml(layout, robot=robot), robot), source="<build>", seed=seed, robot=robot)
    model = sim.model
    target = np.array(layout.start_grip)
    kin = sim.kinematics
    # the capsule arm keeps the start poses its training data has; another robot starts from its home posture
    # turned to face the start point, so that inverse kinematics does not twist the arm to reach it
    nominal = None if robot.name == DEFAULT_ROBOT else kin.facing(target[:2])
    # a parallel gripper turned half a turn grips the same: when the wrist's limits keep it from the seeded
    # yaw, the start pose takes the yaw half a turn away (the capsule arm never needs it)
    for yaw in (layout.start_yaw, layout.start_yaw + np.pi):
        ik = kin.solve(
            target,
            quat_from_yaw_top_down(yaw),
            kin.q_nominal if nominal is None else nominal,
            rng=np.random.default_rng(seed),
            nominal=nominal,
        )
        if ik.ok:
            break
    if not ik.ok:
        raise SceneError(
            f"seed {seed}: robot {robot.name!r} has no start pose putting its grip point at "
            f"{target.round(3).tolist()} m pointing down (the seeded start box); check its reach "
            "with: dreamplan robots check"
        )
    qpos = sim.data.qpos.copy()
    qpos[sim.arm_qpos_adr] = ik.q
    fj = [_mujoco().mj_name2id(model, _mujoco().mjtObj.mjOBJ_JOINT, n) for n in robot.gripper.finger_joints]
    qpos[sim.finger_qpos_adr] = model.jnt_range[fj, 1]
    ctrl = sim.data.ctrl.copy()
    ctrl[sim.arm_act] = ik.q
    ctrl[sim.gripper_act] = robot.gripper.open
    return scene_xml(layout, qpos, look, robot, start_ctrl=ctrl)


def compile_robot_scene(xml: str, robot: "RobotDescription") -> "mujoco.MjModel":
    """The compiled model of a seeded scene's MJCF ``xml`` with ``robot`` in it; a robot
    whose MJCF MuJoCo refuses, or that lacks what its description names, raises
    :class:`~dreamplan.robots.description.RobotError` naming the robot's file."""

    mj = _mujoco()
    try:
        model = mj.MjModel.from_xml_string(xml)
    except Exception as exc:
        msg = " ".join(str(exc).strip().splitlines())[:400]
        raise RobotError(
            f"robot {robot.source or robot.name}: MuJoCo cannot build a scene with its MJCF: {msg}"
        ) from exc
    problems = check_robot_model(model, robot)
    if problems:
        raise RobotError(
            f"robot {robot.source or robot.name}: its MJCF lacks what its description names: " + "; ".join(problems)
        )
    return model


def resolve_look(seed: int, look: "Look | str | None") -> Look:
    """``look`` as a :class:`Look`: itself, the named look of ``seed``
    (:func:`~dreamplan.sim.scene.look_from_spec`), or the default look for None."""
    if look is None:
        return Look.default()
    if isinstance(look, str):
        return look_from_spec(seed, look)
    return look


def check_model(model, source: str, robot: "RobotDescription | None" = None) -> None:
    """Raise :class:`SceneError` naming everything ``model`` lacks that dreamplan needs
    (with ``robot``, default the capsule arm: every joint, actuator and site its
    description names)."""

    mj = _mujoco()

    def has(kind, name: str) -> bool:
        return mj.mj_name2id(model, kind, name) >= 0

    O = mj.mjtObj
    robot = resolve_robot(robot)
    problems: list[str] = []
    robot_problems = check_robot_model(model, robot)
    if robot_problems:
        problems.append(f"robot {robot.name!r}'s " + ", ".join(robot_problems))
    if not has(O.mjOBJ_CAMERA, CAMERA):
        problems.append(f"camera {CAMERA!r}")
    tid = mj.mj_name2id(model, O.mjOBJ_GEOM, TABLE_GEOM)
    if tid < 0 or model.geom_type[tid] != mj.mjtGeom.mjGEOM_BOX:
        problems.append(f"geom {TABLE_GEOM!r} (a box whose top face is the table top)")
    missing_blocks = []
    for c in COLOURS:
        b = mj.mj_name2id(model, O.mjOBJ_BODY, block_body(c))
        g = mj.mj_name2id(model, O.mjOBJ_GEOM, block_body(c))
        if b < 0:
            missing_blocks.append(block_body(c))
            continue
        if g < 0:
            problems.append(f"body {block_body(c)} has no box geom named {block_body(c)}")
            continue
        if model.body_jntnum[b] != 1 or model.jnt_type[model.body_jntadr[b]] != mj.mjtJoint.mjJNT_FREE:
            problems.append(f"block {block_body(c)} must have one free joint")
        if model.geom_type[g] != mj.mjtGeom.mjGEOM_BOX or not np.allclose(
            model.geom_size[g], BLOCK_SIZE / 2, atol=1e-4
        ):
            problems.append(f"block {block_body(c)} must be a {BLOCK_SIZE * 100:.1f} cm cube (box geom)")
    if missing_blocks:
        problems.append(f"no body {', '.join(missing_blocks)} ({_NEEDS_BLOCKS})")
    if problems:
        raise SceneError(
            f"scene {source} lacks what dreamplan needs: "
            + "; ".join(problems)
            + " (write a complete example with: dreamplan scene save --seed 0 -o scene.xml)"
        )
    extra = foreign_objects(model, _tabletop_objects(robot))
    if extra:
        raise SceneError(
            f"scene {source} holds {'; '.join(extra)}, which dreamplan's tabletop does not (the arm, "
            "the table and the four blocks): the planner was never trained with another object and "
            "would not see it as an obstacle; remove it (a complete example: dreamplan scene save "
            "--seed 0 -o scene.xml)"
        )


@lru_cache(maxsize=8)
def _tabletop_objects(robot: "RobotDescription") -> KnownObjects:
    """The bodies and world geoms of the tabletop dreamplan builds (any seed's) with
    ``robot``: its own bodies are part of the scene, anything else is not."""
    model = _mujoco().MjModel.from_xml_string(scene_xml(sample_layout(0, "flat"), robot=robot))
    return KnownObjects(
        {model.body(b).name: int(model.body_geomnum[b]) for b in range(1, model.nbody)},
        frozenset(model.geom(g).name for g in range(model.ngeom) if int(model.geom_bodyid[g]) == 0),
    )


def _missing_block_bodies(path: Path) -> list[str]:
    """Block bodies the MJCF text of ``path`` does not define (its own file only)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return []
    names = {b.get("name") for b in root.iter("body")}
    return [block_body(c) for c in COLOURS if block_body(c) not in names]


def settle_scene(sim: Sim, seconds: float = SETTLE_S) -> None:
    """Let physics settle ``sim`` for ``seconds`` of simulated time with the arm
    holding its start pose, then make the settled block poses the scene's initial
    state (what :meth:`Sim.reset` returns to)."""
    sim.reset()
    sim.step(max(1, int(round(seconds / CONTROL_DT))))
    for adr in sim.block_qpos_adr.values():
        sim.model.qpos0[adr : adr + 7] = sim.data.qpos[adr : adr + 7]
        for k in range(sim.model.nkey):
            sim.model.key_qpos[k][adr : adr + 7] = sim.data.qpos[adr : adr + 7]
    sim.reset()


def scene_robot(model) -> str | None:
    """The robot name a scene file records in its custom text ``dreamplan_robot``
    (:data:`~dreamplan.sim.scene.ROBOT_TEXT`), or None (the capsule arm)."""
    mj = _mujoco()
    tid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_TEXT, ROBOT_TEXT)
    if tid < 0:
        return None
    adr, size = int(model.text_adr[tid]), int(model.text_size[tid])
    return bytes(model.text_data[adr : adr + size]).split(b"\0")[0].decode("utf-8", "replace") or None


def load_scene(
    *,
    seed: int | None = None,
    path: str | Path | None = None,
    settle: bool = False,
    look: "Look | str | None" = None,
    arrangement: str = "flat",
    robot: "RobotDescription | str | Path | None" = None,
) -> Sim:
    """A ready :class:`Sim` from a seed or from a user's MJCF file (exactly one).

    ``look`` (seeded scenes only; a file carries its own look): see
    :func:`random_scene_xml`; None is the default look. ``arrangement`` (seeded
    scenes only): ``flat`` or ``stacked`` (:func:`random_scene_xml`). ``robot``: the
    arm in a seeded scene (:func:`random_scene_xml`; None: the capsule arm); for a file,
    the robot its custom text names (:func:`scene_robot`) unless given here, a file
    that names none holds the capsule arm.

    A file is refused (:class:`SceneError`) if it lacks what dreamplan needs or if a
    block is not where it could physically be (floating, under the table, tilted,
    overlapping another, out of the arm's reach); ``settle`` lets physics settle
    the scene first (:func:`settle_scene`), then checks it.
    """
    if (seed is None) == (path is None):
        raise SceneError("give exactly one of a seed or a scene file")
    if path is not None and look is not None:
        raise SceneError("a scene file carries its own look; give a look only with a seed")
    mj = _mujoco()
    if path is not None:
        p = Path(path)
        if not p.is_file():
            kind = kind_of(p) if not p.is_symlink() or p.exists() else "a broken symbolic link"
            if kind == "a symbolic link":  # to something that is not a regular file
                kind = f"a symbolic link to {kind_of(p.resolve())}"
            raise SceneError(
                f"scene file {p} "
                + (
                    "does not exist"
                    if kind is None
                    else f"is {kind}"
                    + ("" if kind == "a directory" else ", not a regular file")
                    + "; give the MJCF file (e.g. written by dreamplan scene save)"
                )
            )
        try:
            model = mj.MjModel.from_xml_path(str(p))
        except Exception as exc:  # MuJoCo raises ValueError with the parser's message
            msg = " ".join(str(exc).strip().splitlines())[:300]
            missing = _missing_block_bodies(p)
            if missing:
                raise SceneError(
                    f"scene {p} has no body {', '.join(missing)}; {_NEEDS_BLOCKS} (MuJoCo: {msg})"
                ) from exc
            raise SceneError(f"cannot read scene file {p}: {msg}") from exc
        if robot is None:
            named = scene_robot(model)
            try:
                robot = resolve_robot(named)
            except DreamplanError as exc:
                raise SceneError(
                    f"scene {p} holds the robot {named!r}, which cannot be loaded ({exc}); "
                    "give its description with --robot FILE"
                ) from exc
        desc = resolve_robot(robot)
        check_model(model, str(p), desc)
        sim = Sim(model, source=str(p), seed=None, robot=desc)
        if settle:
            settle_scene(sim)
        check_sim(sim)
        return sim
    assert seed is not None
    look = resolve_look(int(seed), look)
    desc = resolve_robot(robot)
    model = compile_robot_scene(random_scene_xml(int(seed), look, arrangement, desc), desc)
    source = f"seed:{seed}" + ("" if arrangement == "flat" else f":{arrangement}")
    sim = Sim(model, source=source, seed=int(seed), look=look, robot=desc)
    if settle:
        settle_scene(sim)
    return sim


@lru_cache(maxsize=1)
def default_camera_vector() -> np.ndarray:
    """The default look's camera as the planner's camera vector (13,) float32
    (:meth:`~dreamplan.sim.camera.CameraModel.vector`), read from a seeded scene once:
    for observations and datasets that carry no calibration of their own."""

    v = CameraModel.from_sim(load_scene(seed=0)).vector()
    v.setflags(write=False)  # shared by every caller
    return v
