"""``rrt-connect``: OMPL RRTConnect in joint space with MuJoCo collision checking.

The planner knows the scene only as collision geometry: the table and the blocks as
MuJoCo geoms, with the held block attached to the gripper while carrying. It never
reads which block is which or where the goal block is.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan._deps import require
from dreamplan.control.base import REACH_TOLERANCE_M, ControlResult, Controller, FailureKind, Recorder, apply_gripper
from dreamplan.geometry import quat_conj, quat_mul
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.tasks import PoseGoal

__all__ = ["RRTConnectController", "CollisionChecker"]


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return quat_mul(quat_mul(q, np.concatenate([[0.0], v])), quat_conj(q))[1:]


def _mul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """:func:`~dreamplan.geometry.quat_mul` on Python floats: the same operations in the
    same order, so bitwise the same result, without numpy's per-scalar overhead (the
    collision check runs it about a thousand times per step)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _rotated(q: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, ...]:
    """:func:`_rotate` on Python floats, bitwise the same."""
    return _mul(_mul(q, (0.0, *v)), (q[0], -q[1], -q[2], -q[3]))[1:]


_MASK_BITS = 15  #: contact bitmasks below 2**15 can be widened by 16 bits inside an int32


def _read_pairs_only(m, involved: frozenset[int]) -> None:
    """Make the model copy ``m`` compute only the contacts the check reads: those that
    involve a geom of ``involved`` (the robot's and the held block's). Those pairs keep
    exactly their contacts; a pair of two other geoms (a block resting on the table)
    gets none, where MuJoCo would compute it at every check only for the check to skip it.

    Done with the contact bitmasks. A pair collides when (contype_a & conaffinity_b) or
    (contype_b & conaffinity_a). An involved geom's masks each get the other mask's
    bits shifted up by 16; another geom's conaffinity gets its contype's bits shifted
    up, and its contype becomes 0. Then a pair with an involved geom passes the test
    exactly when it passed before, and a pair of two other geoms never does. A model
    whose masks use bit 15 or above is left as it is (nothing is skipped, the checks
    are the same). The bodies' masks (the OR of their geoms', which the broad phase
    tests first) are made again from the geoms'."""
    t, a = m.geom_contype, m.geom_conaffinity
    if m.ngeom == 0 or int(max(t.max(), a.max())) >= 1 << _MASK_BITS or int(min(t.min(), a.min())) < 0:
        return
    t0, a0 = t.copy(), a.copy()
    for g in range(m.ngeom):
        t[g] = (t0[g] | (a0[g] << 16)) if g in involved else 0
        a[g] = a0[g] | (t0[g] << 16)
    # the broad phase first tests bodies, by the OR of their geoms' masks
    m.body_contype[:] = 0
    m.body_conaffinity[:] = 0
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        m.body_contype[b] |= t[g]
        m.body_conaffinity[b] |= a[g]


class CollisionChecker:
    """Is an arm configuration (n,) [rad] free of collisions, with safety margins?

    Works for any robot: its geoms are those of the robot's bodies
    (``sim.robot_geoms``). Uses a copy of the model whose arm geoms carry
    ``arm_margin`` [m] and fingers ``finger_margin`` [m], except the geoms that fewer
    than three arm joints move (the base and shoulder, which never approach the
    table); only contacts that involve the robot or the held block count. Geom pairs
    already touching in the start state (a block resting on the table as it is lifted)
    count only once they get ``2 mm`` deeper than at the start.
    """

    def __init__(self, sim: Sim, *, arm_margin: float = 0.01, finger_margin: float = 0.003) -> None:
        mj = _mujoco()
        self._mj = mj
        self.sim = sim
        m = copy.copy(sim.model)
        body_of = m.geom_bodyid
        arm_joint_bodies = {
            int(m.jnt_bodyid[j])
            for j in range(m.njnt)
            if int(m.jnt_qposadr[j]) in set(int(a) for a in sim.arm_qpos_adr)
        }

        def moved_by(b: int) -> int:  # how many arm joints move body b
            n = 0
            while b > 0:
                n += b in arm_joint_bodies
                b = int(m.body_parentid[b])
            return n

        self.robot_geoms = set(sim.robot_geoms)
        for g in self.robot_geoms:
            if g in sim.finger_geoms:
                m.geom_margin[g] = finger_margin
            elif moved_by(int(body_of[g])) >= 3:
                m.geom_margin[g] = arm_margin
        self.model = m
        self.data = mj.MjData(m)
        self.data.qpos[:] = sim.data.qpos
        self.held = sim.held_block()
        self.held_geom = sim.block_geom[self.held] if self.held else -1
        self._held_adr = sim.block_qpos_adr[self.held] if self.held else -1
        if self.held:
            # held block pose in the grip-site frame, from the current state
            pos, quat = sim.grip_pose()
            bp = sim.block_poses()[self.held]
            self._rel_p = _rotate(quat_conj(quat), bp.position - pos)
            self._rel_q = quat_mul(quat_conj(quat), bp.quaternion)
            self._rel = (tuple(self._rel_p.tolist()), tuple(self._rel_q.tolist()))
        self._robot_or_held = frozenset(self.robot_geoms | ({self.held_geom} if self.held else set()))
        _read_pairs_only(m, self._robot_or_held)
        adr = [int(a) for a in sim.arm_qpos_adr]
        #: where the arm's joints sit in qpos: a slice when they are consecutive (one numpy
        #: copy instead of an index gather, the same values)
        self._arm_adr: slice | np.ndarray = (
            slice(adr[0], adr[-1] + 1) if adr == list(range(adr[0], adr[0] + len(adr))) else sim.arm_qpos_adr
        )
        self._fingers = frozenset(sim.finger_geoms)
        self.allowed: dict[tuple[int, int], float] = {}
        self.allowed = {k: d - 0.002 for k, d in self.contacts(sim.arm_q).items()}
        self.checks = 0

    def contacts(self, q: np.ndarray) -> dict[tuple[int, int], float]:
        """Relevant geom pairs within margin at ``q`` and their signed distance [m]."""
        mj, m, d = self._mj, self.model, self.data
        d.qpos[self._arm_adr] = q
        mj.mj_kinematics(m, d)
        if self.held:
            sq = np.zeros(4)
            mj.mju_mat2Quat(sq, d.site_xmat[self.sim.site])
            q4 = tuple(sq.tolist())
            sp = d.site_xpos[self.sim.site].tolist()
            rel_p, rel_q = self._rel
            r = _rotated(q4, rel_p)
            a = self._held_adr
            d.qpos[a : a + 7] = (sp[0] + r[0], sp[1] + r[1], sp[2] + r[2], *_mul(q4, rel_q))
            mj.mj_kinematics(m, d)
        mj.mj_collision(m, d)
        out: dict[tuple[int, int], float] = {}
        if not d.ncon:
            return out
        # the contacts' geoms and distances read as two arrays, not one struct per contact
        pairs, dists = d.contact.geom.tolist(), d.contact.dist.tolist()
        involved, held, fingers = self._robot_or_held, self.held_geom, self._fingers
        for (g1, g2), dist in zip(pairs, dists):
            if g1 not in involved and g2 not in involved:
                continue
            if held >= 0 and ((g1 == held and g2 in fingers) or (g2 == held and g1 in fingers)):
                continue
            key = (g1, g2) if g1 <= g2 else (g2, g1)
            out[key] = min(out.get(key, math.inf), dist)
        return out

    def __call__(self, q) -> bool:
        self.checks += 1
        for key, dist in self.contacts(np.asarray(q)).items():
            limit = self.allowed.get(key)
            if limit is None or dist < limit:
                return False
        return True


MAX_SECONDS = 3600.0  #: the longest planning, simplification or settling time taken [s]


class RRTConnectController(Controller):
    """Joint-space RRT-connect (OMPL), executed through the joint position actuators.

    Plans in the joint space of whatever robot the simulation holds (its arm joints and
    their limits), with MuJoCo collision checks of that robot's geoms.

    time_limit_s: planning time limit [s]; simplify_s: path simplification budget [s];
    resolution: validity-checking resolution (fraction of the space's extent);
    max_joint_speed: peak joint speed of the executed path [rad/s]; goal_lift_m: when
    every inverse-kinematics solution of a goal is in collision (a predicted goal a
    little too low, a fingertip on the table or the held block in the one below), try
    the goal raised in 1 mm steps up to this height [m], kept below the reach
    tolerance so that a raised goal still counts as reached; 0 turns it off. A raised
    goal is reported in :attr:`ControlResult.note`.
    """

    name = "rrt-connect"
    description = "OMPL RRT-connect in joint space, MuJoCo collision checks, IK joint goal"

    def __init__(
        self,
        time_limit_s: float = 2.0,
        simplify_s: float = 0.2,
        resolution: float = 0.002,
        max_joint_speed: float = 1.5,
        settle_s: float = 0.6,
        ik_attempts: int = 6,
        goal_lift_m: float = 0.004,
        seed: int = 0,
    ) -> None:
        for what, value, low, high in (
            ("time_limit_s", time_limit_s, 0.0, MAX_SECONDS),
            ("resolution", resolution, 0.0, 1.0),
            ("max_joint_speed", max_joint_speed, 0.0, 100.0),
        ):
            if not low < value <= high:
                raise ValueError(f"{what} must be > {low:g} and <= {high:g}, got {value}")
        for what, value in (("simplify_s", simplify_s), ("settle_s", settle_s)):
            if not 0 <= value <= MAX_SECONDS:
                raise ValueError(f"{what} must be >= 0 and <= {MAX_SECONDS:g}, got {value}")
        if not 1 <= ik_attempts <= 1000:
            raise ValueError(f"ik_attempts must be >= 1 and <= 1000, got {ik_attempts}")
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31 - 1:
            raise ValueError(f"seed must be a whole number >= 0 and < {2**31 - 1}, got {seed}")
        self.time_limit_s = time_limit_s
        self.simplify_s = simplify_s
        self.resolution = resolution
        self.max_joint_speed = max_joint_speed
        self.settle_s = settle_s
        self.ik_attempts = ik_attempts
        if not 0 <= goal_lift_m < REACH_TOLERANCE_M:
            raise ValueError(f"goal_lift_m must be in [0, {REACH_TOLERANCE_M}) m, got {goal_lift_m}")
        self.goal_lift_m = goal_lift_m
        self.seed = seed

    def _joint_goal(
        self, sim: Sim, goal: PoseGoal, valid: CollisionChecker
    ) -> tuple[np.ndarray | None, str, FailureKind]:
        kin = sim.kinematics
        rng = np.random.default_rng(self.seed)
        q_init = sim.arm_q
        why, kind = "", FailureKind.NONE
        for attempt in range(self.ik_attempts):
            ik = kin.solve(goal.position, goal.quaternion, q_init, restarts=2 if attempt else 0, rng=rng)
            if not ik.ok:
                why = f"goal out of reach: inverse kinematics stops {ik.position_error * 100:.1f} cm away"
                kind = FailureKind.UNREACHABLE
            elif not valid(ik.q):
                why = "every inverse-kinematics solution for the goal is in collision"
                kind = FailureKind.GOAL_IN_COLLISION
            else:
                return ik.q, "", FailureKind.NONE
            q_init = np.clip(sim.arm_q + rng.normal(0, 0.4, len(q_init)), kin.lower, kin.upper)
        return None, why, kind

    def _plan(self, sim: Sim, q_goal: np.ndarray, valid: CollisionChecker) -> tuple[list[np.ndarray] | None, str]:
        ob = require("ompl.base")
        og = require("ompl.geometric")
        ou = require("ompl.util")
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(self.seed + 1)
        kin = sim.kinematics
        n = len(q_goal)
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for i in range(n):
            bounds.setLow(i, float(kin.lower[i]))
            bounds.setHigh(i, float(kin.upper[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(lambda s: valid([s[i] for i in range(n)]))
        ss.getSpaceInformation().setStateValidityCheckingResolution(self.resolution)
        start, goal = space.allocState(), space.allocState()
        q0 = np.clip(sim.arm_q, kin.lower, kin.upper)
        for i in range(n):
            start[i] = float(q0[i])
            goal[i] = float(q_goal[i])
        ss.setStartAndGoalStates(start, goal)
        ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
        status = ss.solve(self.time_limit_s)
        if not (status and ss.haveExactSolutionPath()):
            return None, f"planner found no collision-free path within {self.time_limit_s:g} s ({status.asString()})"
        ss.simplifySolution(self.simplify_s)
        path = ss.getSolutionPath()
        waypoints = [np.array([s[i] for i in range(n)]) for s in path.getStates()]
        del path, ss, start, goal, space, bounds  # free nanobind objects before exit
        return waypoints, ""

    def _free_goal(
        self, sim: Sim, goal: PoseGoal, valid: CollisionChecker
    ) -> tuple[np.ndarray | None, str, FailureKind, str]:
        """Joint goal, why there is none (and its kind), and a note when the goal had to be raised."""
        q_goal, why, kind = self._joint_goal(sim, goal, valid)
        if q_goal is not None or kind is not FailureKind.GOAL_IN_COLLISION:
            return q_goal, why, kind, ""
        x, y, z = goal.position
        for mm in range(1, int(round(self.goal_lift_m * 1000)) + 1):
            raised = PoseGoal((x, y, z + mm / 1000), goal.quaternion, goal.gripper)
            q_goal, _, _ = self._joint_goal(sim, raised, valid)
            if q_goal is not None:
                return q_goal, "", FailureKind.NONE, f"goal raised {mm} mm out of collision"
        return None, why, kind, ""

    def execute(self, sim: Sim, goal: PoseGoal) -> ControlResult:
        t0 = time.perf_counter()
        rec = Recorder(sim)
        valid = CollisionChecker(sim)
        q_goal, why, kind, note = self._free_goal(sim, goal, valid)
        waypoints = None
        if q_goal is not None:
            waypoints, why = self._plan(sim, q_goal, valid)
            kind = FailureKind.PLANNING_TIMEOUT
        planning = time.perf_counter() - t0
        if waypoints is None:
            return rec.result(goal, planning, message=why, failure=kind)
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            span = float(np.max(np.abs(b - a)))
            n = max(2, int(math.ceil(1.875 * span / self.max_joint_speed / CONTROL_DT)))
            for k in range(1, n + 1):
                u = k / n
                s = u * u * u * (10 - 15 * u + 6 * u * u)  # minimum jerk, stops at waypoints
                sim.command_arm(a + s * (b - a))
                rec.step(1)
        rec.settle(self.settle_s)
        apply_gripper(rec, goal.gripper)
        return rec.result(goal, planning, note=note)
