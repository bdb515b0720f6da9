"""Loading scenes: a seeded random scene, or a user's MJCF file, checked for what we need."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan.errors import SceneError
from dreamplan.geometry import quat_from_yaw_top_down
from dreamplan.sim.scene import (
    ARM_JOINTS,
    CAMERA,
    FINGER_JOINTS,
    GRIP_SITE,
    GRIPPER_ACTUATOR,
    block_body,
    sample_layout,
    scene_xml,
)
from dreamplan.sim.simulator import Sim
from dreamplan.tasks import BLOCK_SIZE, COLOURS

__all__ = ["random_scene_xml", "load_scene", "check_model"]


def random_scene_xml(seed: int) -> str:
    """Self-contained MJCF of the seeded scene, its ``start`` keyframe included."""
    if seed < 0:
        raise SceneError(f"seed must be a non-negative integer, got {seed}")
    mj = _mujoco()
    layout = sample_layout(seed)
    model = mj.MjModel.from_xml_string(scene_xml(layout))
    sim = Sim(model, source="<build>", seed=seed)
    target = np.array(layout.start_grip)
    ik = sim.kinematics.solve(target, quat_from_yaw_top_down(layout.start_yaw), sim.kinematics.q_nominal,
                              rng=np.random.default_rng(seed))
    if not ik.ok:  # pragma: no cover - the start box is inside the workspace by design
        raise SceneError(f"seed {seed}: no arm start pose reaches {target.round(3).tolist()}")
    qpos = sim.data.qpos.copy()
    qpos[sim.arm_qpos_adr] = ik.q
    qpos[sim.finger_qpos_adr] = model.jnt_range[
        [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, n) for n in FINGER_JOINTS], 1
    ]
    return scene_xml(layout, qpos)


def check_model(model, source: str) -> None:
    """Raise :class:`SceneError` naming everything ``model`` lacks that dreamplan needs."""
    mj = _mujoco()

    def has(kind, name: str) -> bool:
        return mj.mj_name2id(model, kind, name) >= 0

    O = mj.mjtObj
    problems: list[str] = []
    missing_joints = [j for j in (*ARM_JOINTS, *FINGER_JOINTS) if not has(O.mjOBJ_JOINT, j)]
    if missing_joints:
        problems.append("joints " + ", ".join(missing_joints))
    for j in ARM_JOINTS:
        jid = mj.mj_name2id(model, O.mjOBJ_JOINT, j)
        if jid >= 0 and model.jnt_type[jid] != mj.mjtJoint.mjJNT_HINGE:
            problems.append(f"joint {j} must be a hinge")
    for j in FINGER_JOINTS:
        jid = mj.mj_name2id(model, O.mjOBJ_JOINT, j)
        if jid >= 0 and model.jnt_type[jid] != mj.mjtJoint.mjJNT_SLIDE:
            problems.append(f"joint {j} must be a slide")
    missing_act = [a for a in (*(f"act_{j}" for j in ARM_JOINTS), GRIPPER_ACTUATOR)
                   if not has(O.mjOBJ_ACTUATOR, a)]
    if missing_act:
        problems.append("actuators " + ", ".join(missing_act))
    if not has(O.mjOBJ_SITE, GRIP_SITE):
        problems.append(f"site {GRIP_SITE!r} (the gripper's grip point)")
    if not has(O.mjOBJ_CAMERA, CAMERA):
        problems.append(f"camera {CAMERA!r}")
    missing_blocks = []
    for c in COLOURS:
        b = mj.mj_name2id(model, O.mjOBJ_BODY, block_body(c))
        g = mj.mj_name2id(model, O.mjOBJ_GEOM, block_body(c))
        if b < 0 or g < 0:
            missing_blocks.append(block_body(c))
            continue
        if model.body_jntnum[b] != 1 or model.jnt_type[model.body_jntadr[b]] != mj.mjtJoint.mjJNT_FREE:
            problems.append(f"block {block_body(c)} must have one free joint")
        if model.geom_type[g] != mj.mjtGeom.mjGEOM_BOX or not np.allclose(
            model.geom_size[g], BLOCK_SIZE / 2, atol=1e-4
        ):
            problems.append(f"block {block_body(c)} must be a {BLOCK_SIZE * 100:.1f} cm cube (box geom)")
    if missing_blocks:
        problems.append("blocks (body and box geom) " + ", ".join(missing_blocks))
    if problems:
        raise SceneError(f"scene {source} lacks what dreamplan needs: " + "; ".join(problems)
                         + " (write a complete example with: dreamplan scene save --seed 0 -o scene.xml)")


def load_scene(*, seed: int | None = None, path: str | Path | None = None) -> Sim:
    """A ready :class:`Sim` from a seed or from a user's MJCF file (exactly one)."""
    if (seed is None) == (path is None):
        raise SceneError("give exactly one of a seed or a scene file")
    mj = _mujoco()
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise SceneError(f"scene file {p} does not exist")
        try:
            model = mj.MjModel.from_xml_path(str(p))
        except Exception as exc:  # MuJoCo raises ValueError with the parser's message
            msg = str(exc).strip().splitlines()
            raise SceneError(f"cannot read scene file {p}: {' '.join(msg)[:300]}") from exc
        check_model(model, str(p))
        return Sim(model, source=str(p), seed=None)
    assert seed is not None
    model = mj.MjModel.from_xml_string(random_scene_xml(int(seed)))
    return Sim(model, source=f"seed:{seed}", seed=int(seed))
