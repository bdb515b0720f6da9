"""The simulation a controller drives: a MuJoCo model and data with named handles.

Units: metres, radians, seconds. A control period is ``CONTROL_DT`` (10 ms, five
physics steps of 2 ms).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan.robots.capsule_arm import describe as _capsule
from dreamplan.robots.mjcf import robot_parts
from dreamplan.sim.kinematics import ArmKinematics
from dreamplan.sim.scene import CAMERA, RENDER_NOISE_NUMERIC, block_body
from dreamplan.sim.camera import Observation, observe
from dreamplan.tasks import COLOURS, BlockPose

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

    from dreamplan.robots.description import RobotDescription
    from dreamplan.sim.look import Look

__all__ = ["Sim", "Observation", "CONTROL_DT"]

CONTROL_DT = 0.01  #: control period [s]


class Sim:
    """A tabletop simulation. Build it with :func:`dreamplan.sim.loader.load_scene`.

    ``look``: the :class:`~dreamplan.sim.look.Look` a seeded scene was built with (None
    for a scene file). ``render_noise``: std of the gaussian noise added to every
    observation's RGB [grey levels of 255], read from the model's custom numeric
    ``dreamplan_render_noise`` (0 when absent); ``frames_observed``: observations made
    since the last reset (the noise of frame k is seeded by (seed, k)). ``robot``: the
    :class:`~dreamplan.robots.description.RobotDescription` of the arm in the scene
    (None: the capsule arm); every handle below is found by its names.
    """

    def __init__(
        self,
        model: "mujoco.MjModel",
        *,
        source: str,
        seed: int | None,
        look: "Look | None" = None,
        robot: "RobotDescription | None" = None,
    ) -> None:

        mj = _mujoco()
        self._mj = mj
        self.model = model
        self.data = mj.MjData(model)
        self.source = source
        self.seed = seed
        self.look = look
        self.robot = robot = robot or _capsule()
        nid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_NUMERIC, RENDER_NOISE_NUMERIC)
        self.render_noise = float(model.numeric_data[model.numeric_adr[nid]]) if nid >= 0 else 0.0
        self.frames_observed = 0
        jid = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, n) for n in robot.arm_joints]
        self.arm_qpos_adr = model.jnt_qposadr[jid].copy()
        self.arm_dof_adr = model.jnt_dofadr[jid].copy()
        self.arm_act = np.array([mj.mj_name2id(model, mj.mjtObj.mjOBJ_ACTUATOR, n) for n in robot.arm_actuators])
        self.gripper_act = mj.mj_name2id(model, mj.mjtObj.mjOBJ_ACTUATOR, robot.gripper.actuator)
        fj = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, n) for n in robot.gripper.finger_joints]
        self.finger_qpos_adr = model.jnt_qposadr[fj].copy()
        self._finger_range = model.jnt_range[fj].copy()  # (k, 2): closed, open
        self.site = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, robot.site)
        self.camera = mj.mj_name2id(model, mj.mjtObj.mjOBJ_CAMERA, CAMERA)
        self.block_body = {c: mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, block_body(c)) for c in COLOURS}
        self.block_geom = {c: mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, block_body(c)) for c in COLOURS}
        self.block_qpos_adr = {c: int(model.jnt_qposadr[model.body_jntadr[b]]) for c, b in self.block_body.items()}
        finger_bodies = {int(model.jnt_bodyid[j]) for j in fj}
        self.finger_geoms = {g for g in range(model.ngeom) if model.geom_bodyid[g] in finger_bodies}
        root = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, _root_name(robot))
        #: every body of the robot (its base and all bodies nested in it)
        self.robot_bodies = {b for b in range(model.nbody) if _descends(model, b, root)}
        #: every geom of the robot, fingers included
        self.robot_geoms = {g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in self.robot_bodies}
        self.kinematics = ArmKinematics(
            model, self.arm_qpos_adr, self.arm_dof_adr, self.site, q_nominal=np.asarray(robot.home, float)
        )
        self.n_substeps = max(1, int(round(CONTROL_DT / model.opt.timestep)))
        self.observers: list[Callable[[Sim], None]] = []
        self.reset()

    # -- state -----------------------------------------------------------------
    def reset(self) -> None:
        """Return to the initial state: blocks where their ``<body pos>`` puts them, the
        arm and gripper as in the keyframe ``start`` (or joint zero, gripper open)."""
        mj = self._mj
        self.frames_observed = 0
        mj.mj_resetData(self.model, self.data)
        key = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_KEY, "start")
        robot = np.concatenate([self.arm_qpos_adr, self.finger_qpos_adr])
        if key >= 0:
            self.data.qpos[robot] = self.model.key_qpos[key][robot]
            self.data.ctrl[:] = self.model.key_ctrl[key]
        else:
            self.data.ctrl[self.arm_act] = self.arm_q
            self.data.ctrl[self.gripper_act] = self.robot.gripper.open
        mj.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        """Simulated time since reset [s]."""
        return float(self.data.time)

    @property
    def arm_q(self) -> np.ndarray:
        """Measured arm joint angles (n,) [rad], n = the robot's arm joints (7 for both built-ins)."""
        return self.data.qpos[self.arm_qpos_adr].copy()

    @property
    def arm_command(self) -> np.ndarray:
        """Commanded arm joint angles (n,) [rad]."""
        return self.data.ctrl[self.arm_act].copy()

    @property
    def gripper_opening(self) -> float:
        """Measured finger opening in [0, 1] (0 closed, 1 fully open): the mean over the
        finger joints of where each stands in its range."""
        lo, hi = self._finger_range[:, 0], self._finger_range[:, 1]
        return float(np.clip(np.mean((self.data.qpos[self.finger_qpos_adr] - lo) / (hi - lo)), 0, 1))

    @property
    def gripper_command(self) -> float:
        """The current gripper command in [0, 1] (0 closed, 1 open)."""
        g = self.robot.gripper
        return float((self.data.ctrl[self.gripper_act] - g.closed) / (g.open - g.closed))

    def command_arm(self, q: np.ndarray) -> None:
        """Set the arm's joint position targets (n,) [rad]."""
        self.data.ctrl[self.arm_act] = q

    def command_gripper(self, g: float) -> None:
        """Set the gripper command in [0, 1] (0 closed, 1 open)."""
        grip = self.robot.gripper
        self.data.ctrl[self.gripper_act] = grip.closed + float(np.clip(g, 0.0, 1.0)) * (grip.open - grip.closed)

    def step(self, periods: int = 1) -> None:
        """Advance ``periods`` control periods of ``CONTROL_DT``; after each, call every
        function in :attr:`observers` with this simulation (data recording)."""
        mj = self._mj
        for _ in range(periods):
            for _ in range(self.n_substeps):
                mj.mj_step(self.model, self.data)
            for fn in self.observers:
                fn(self)

    def grip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Grip site position (3,) [m] and quaternion (4,) (w, x, y, z)."""
        quat = np.zeros(4)
        self._mj.mju_mat2Quat(quat, self.data.site_xmat[self.site])
        return self.data.site_xpos[self.site].copy(), quat

    def block_poses(self) -> dict[str, BlockPose]:
        """Every block's pose, world frame."""
        out = {}
        for c, a in self.block_qpos_adr.items():
            q = self.data.qpos[a : a + 7]
            out[c] = BlockPose(q[:3].copy(), q[3:7].copy())
        return out

    def block_positions(self) -> dict[str, list[float]]:
        """{colour: [x, y, z]} of block centres [m]."""
        return {c: [round(float(v), 5) for v in p.position] for c, p in self.block_poses().items()}

    def held_block(self) -> str | None:
        """The block touching both fingers, or None. Uses contacts only."""
        touching: dict[str, set[int]] = {}
        geom_colour = {g: c for c, g in self.block_geom.items()}
        for i in range(self.data.ncon):
            con = self.data.contact[i]
            g1, g2 = int(con.geom1), int(con.geom2)
            for f, b in ((g1, g2), (g2, g1)):
                if f in self.finger_geoms and b in geom_colour:
                    touching.setdefault(geom_colour[b], set()).add(f)
        for colour, fingers in touching.items():
            if len(fingers) >= 2:
                return colour
        return None

    # -- sensing ---------------------------------------------------------------
    def observe(self, size: int | None = None) -> Observation:
        """Render the workspace camera. ``size``: image side [px], default the
        observation resolution in :mod:`dreamplan.sim.camera`."""
        return observe(self, size)


def _root_name(robot: "RobotDescription") -> str:

    return robot_parts(robot).root


def _descends(model: "mujoco.MjModel", body: int, root: int) -> bool:
    """Whether ``body`` is ``root`` or nested in it."""
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False
