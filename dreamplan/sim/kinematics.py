"""Inverse kinematics of the grip site by damped least squares on MuJoCo Jacobians."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dreamplan.geometry import quat_conj, quat_mul

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

__all__ = ["IKResult", "IKTolerance", "ArmKinematics", "orientation_error"]


def orientation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector (3,) [rad] taking ``current`` to ``target``."""
    qe = quat_mul(target, quat_conj(current))
    if qe[0] < 0:
        qe = -qe
    v = qe[1:]
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return np.zeros(3)
    return 2.0 * np.arctan2(s, qe[0]) * v / s


@dataclass(frozen=True)
class IKResult:
    """Joint solution (n,) [rad], whether it met tolerance, residual errors [m], [rad]."""

    q: np.ndarray
    ok: bool
    position_error: float
    rotation_error: float


@dataclass(frozen=True)
class IKTolerance:
    """When an inverse-kinematics solution is good enough: the grip site within
    ``position_m`` [m] of the target position and ``rotation_rad`` [rad] of its orientation."""

    position_m: float = 5e-4
    rotation_rad: float = 5e-3


class ArmKinematics:
    """Forward and inverse kinematics of the arm's grip site on a scratch ``MjData``.

    The scratch data never touches the simulation's state. Joint values are the arm
    joints only, (n,) [rad], in the order of ``qpos_adr``.
    """

    def __init__(
        self,
        model: "mujoco.MjModel",
        qpos_adr: np.ndarray,
        dof_adr: np.ndarray,
        site_id: int,
        q_nominal: np.ndarray | None = None,
    ) -> None:
        import mujoco

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.qpos_adr = np.asarray(qpos_adr)
        self.dof_adr = np.asarray(dof_adr)
        self.site_id = site_id
        jnt = [int(np.where(model.jnt_qposadr == a)[0][0]) for a in self.qpos_adr]
        self.lower = model.jnt_range[jnt, 0].copy()
        self.upper = model.jnt_range[jnt, 1].copy()
        self.q_nominal = (
            np.asarray(q_nominal, dtype=float)
            if q_nominal is not None
            else np.array([0.0, 0.5, 0.0, 1.9, 0.0, 0.75, 0.0])[: len(self.qpos_adr)]
        )
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def set_background(self, qpos: np.ndarray) -> None:
        """Copy a full (nq,) state into the scratch data (fingers, blocks)."""
        self.data.qpos[:] = qpos

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grip site position (3,) [m] and quaternion (4,) for arm joints ``q``."""
        mj = self._mj
        self.data.qpos[self.qpos_adr] = q
        mj.mj_kinematics(self.model, self.data)
        pos = self.data.site_xpos[self.site_id].copy()
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, self.data.site_xmat[self.site_id])
        return pos, quat

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, n) site Jacobian (linear rows first) at ``q``."""
        mj = self._mj
        self.data.qpos[self.qpos_adr] = q
        mj.mj_kinematics(self.model, self.data)
        mj.mj_comPos(self.model, self.data)
        mj.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return np.vstack([self._jacp[:, self.dof_adr], self._jacr[:, self.dof_adr]])

    def facing(self, xy: np.ndarray) -> np.ndarray:
        """The nominal posture (n,) [rad] with the first arm joint turned so that the grip
        site faces the point ``xy`` (2,) [m] as it faces its own direction at the nominal
        posture; unchanged when the first joint's axis is not vertical."""
        mj = self._mj
        q = self.q_nominal.copy()
        self.data.qpos[self.qpos_adr] = q
        mj.mj_kinematics(self.model, self.data)
        jid = int(np.where(self.model.jnt_qposadr == self.qpos_adr[0])[0][0])
        axis, anchor = self.data.xaxis[jid], self.data.xanchor[jid]
        if abs(float(axis[2])) < 0.99:
            return q
        grip = self.data.site_xpos[self.site_id]
        turn = np.arctan2(xy[1] - anchor[1], xy[0] - anchor[0]) - np.arctan2(grip[1] - anchor[1], grip[0] - anchor[0])
        q[0] += float(np.sign(axis[2])) * float((turn + np.pi) % (2 * np.pi) - np.pi)
        return np.clip(q, self.lower, self.upper)

    def step_towards(
        self,
        q: np.ndarray,
        pos: np.ndarray,
        quat: np.ndarray,
        damping: float = 0.02,
        max_step: float = 0.2,
        null_gain: float = 0.05,
        nominal: np.ndarray | None = None,
    ) -> np.ndarray:
        """One damped-least-squares step from ``q`` towards the pose; returns new q. The
        null-space drift goes towards ``nominal`` (n,) [rad] (default :attr:`q_nominal`)."""
        cur_p, cur_q = self.forward(q)
        err = np.concatenate([pos - cur_p, orientation_error(quat, cur_q)])
        J = self.jacobian(q)
        JJt = J @ J.T + (damping**2) * np.eye(6)
        dq = J.T @ np.linalg.solve(JJt, err)
        # secondary task: drift towards a comfortable posture inside the null space
        Jpinv = J.T @ np.linalg.solve(JJt, np.eye(6))
        target = self.q_nominal if nominal is None else nominal
        dq += (np.eye(len(q)) - Jpinv @ J) @ (null_gain * (target - q))
        n = float(np.max(np.abs(dq)))
        if n > max_step:
            dq *= max_step / n
        return np.clip(q + dq, self.lower, self.upper)

    def solve(
        self,
        pos: np.ndarray,
        quat: np.ndarray,
        q_init: np.ndarray,
        *,
        iterations: int = 150,
        tolerance: IKTolerance = IKTolerance(),
        restarts: int = 8,
        rng: np.random.Generator | None = None,
        nominal: np.ndarray | None = None,
    ) -> IKResult:
        """Joint angles putting the grip site at ``pos`` (3,) [m] with ``quat`` (4,).

        Starts from ``q_init``, then from random postures around ``nominal`` (n,) [rad]
        (default :attr:`q_nominal`, also the null-space target) if that fails:
        ``restarts`` of them, ``iterations`` steps from each, until within ``tolerance``.
        """
        centre = self.q_nominal if nominal is None else np.asarray(nominal, float)
        pos, quat = np.asarray(pos, float), np.asarray(quat, float)
        rng = rng or np.random.default_rng(0)
        best: IKResult | None = None
        for attempt in range(restarts + 1):
            if attempt == 0:
                q = np.clip(np.asarray(q_init, float), self.lower, self.upper)
            else:
                span = 0.5 + 0.1 * attempt
                q = np.clip(centre + rng.uniform(-span, span, len(centre)), self.lower, self.upper)
            for _ in range(iterations):
                q = self.step_towards(q, pos, quat, damping=0.01, max_step=0.3, nominal=nominal)
                p, r = self.forward(q)
                ep = float(np.linalg.norm(pos - p))
                er = float(np.linalg.norm(orientation_error(quat, r)))
                if ep < tolerance.position_m and er < tolerance.rotation_rad:
                    return IKResult(q, True, ep, er)
            res = IKResult(q, False, ep, er)
            if best is None or ep + 0.1 * er < best.position_error + 0.1 * best.rotation_error:
                best = res
        assert best is not None
        return best
