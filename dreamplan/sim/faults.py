"""Faults a real table produces, injected into the simulation on request (tests, eval).

Named and seeded; a fault is applied at most once per episode, on the first time its
moment comes, and only when asked for (``dreamplan run --fault NAME``, ``dreamplan
eval --fault NAME``):

- ``drop``: the held block is let go half-way through the first ``move`` (the
  gripper opens once the grip site has covered half the horizontal distance to the
  move goal);
- ``miss``: the block to pick is pushed 3-5 cm in a random direction just before the
  first ``grasp``;
- ``moved-target``: the block to place on is pushed 4-8 cm right after the first
  ``lift``;
- ``slip``: the grasp fails: the gripper opens again right after the first ``grasp``
  closed it.

The injector is part of the simulated world, so unlike the planner it reads the
simulator's block poses (where to push). A push keeps the block on the table, inside
the arm's workspace and clear of the other blocks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan.errors import UnknownNameError
from dreamplan.sim.scene import MIN_BLOCK_SPACING, WORKSPACE_X, WORKSPACE_Y
from dreamplan.sim.simulator import CONTROL_DT, Sim

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.tasks import Goal, PoseGoal, Subgoal

__all__ = ["FAULTS", "FaultEvent", "FaultInjector", "parse_faults"]

FAULTS: tuple[str, ...] = ("drop", "miss", "moved-target", "slip")
_PUSH_M = {"miss": (0.03, 0.05), "moved-target": (0.04, 0.08)}  #: push distance ranges [m]
_WAIT_S = 0.4  #: simulated time a fault's effect is given to play out [s]


def parse_faults(names: Sequence[str]) -> tuple[str, ...]:
    """Validated fault names (each once, in the given order); "" items are ignored."""
    out: list[str] = []
    for raw in names:
        for name in (n.strip() for n in raw.split(",")):
            if not name:
                continue
            if name not in FAULTS:
                raise UnknownNameError("fault", name, FAULTS)
            if name not in out:
                out.append(name)
    return tuple(out)


@dataclass(frozen=True)
class FaultEvent:
    """A fault that was applied: its name, the step (1-based) and verb it hit, the
    simulated time [s] and what was done (``detail``: block, push vector [m], ...)."""

    name: str
    step: int
    verb: str
    sim_time_s: float
    detail: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "fault": self.name,
            "step": self.step,
            "verb": self.verb,
            "sim_time_s": round(self.sim_time_s, 3),
            **self.detail,
        }


class FaultInjector:
    """Applies the named faults to one episode of ``goal``.

    Call :meth:`before_step` and :meth:`after_step` around every executed step (the
    episode runner does); ``drop`` watches the motion through the simulation's
    observers. ``seed`` fixes the push directions and distances.
    """

    def __init__(self, names: Sequence[str], goal: "Goal", seed: int) -> None:
        self.names = parse_faults(names)
        self.goal = goal
        self.rng = np.random.default_rng([seed, 13])
        self.events: list[FaultEvent] = []
        self._done: set[str] = set()
        self._watch: Any = None

    def _log(self, sim: Sim, name: str, step: int, verb: str, **detail: Any) -> None:
        self._done.add(name)
        self.events.append(FaultEvent(name, step, verb, sim.time, detail))

    def _wants(self, name: str) -> bool:
        return name in self.names and name not in self._done

    def _push(self, sim: Sim, colour: str, lo: float, hi: float) -> list[float] | None:
        """Move ``colour``'s block by lo..hi m in a random free direction; the push [m]."""
        poses = sim.block_poses()
        here = poses[colour].position
        others = [p.position[:2] for c, p in poses.items() if c != colour]
        for _ in range(64):
            a = self.rng.uniform(0, 2 * np.pi)
            d = self.rng.uniform(lo, hi)
            new = here[:2] + d * np.array([np.cos(a), np.sin(a)])
            inside = WORKSPACE_X[0] <= new[0] <= WORKSPACE_X[1] and WORKSPACE_Y[0] <= new[1] <= WORKSPACE_Y[1]
            clear = all(np.linalg.norm(new - o) >= MIN_BLOCK_SPACING for o in others)
            if inside and clear and here[2] < 0.03:  # a block resting on the table
                adr = sim.block_qpos_adr[colour]
                dof = int(sim.model.jnt_dofadr[sim.model.body_jntadr[sim.block_body[colour]]])
                sim.data.qpos[adr : adr + 2] = new
                sim.data.qvel[dof : dof + 6] = 0
                _mujoco().mj_forward(sim.model, sim.data)
                return [round(float(v), 4) for v in new - here[:2]]
        return None

    def before_step(self, sim: Sim, i: int, subgoal: "Subgoal", goal: "PoseGoal") -> None:
        """Just before step ``i`` (0-based) runs ``subgoal`` towards ``goal``."""
        if subgoal.verb == "grasp" and self._wants("miss"):
            push = self._push(sim, self.goal.pick, *_PUSH_M["miss"])
            if push is not None:
                self._log(sim, "miss", i + 1, subgoal.verb, block=self.goal.pick, push_m=push)
        if subgoal.verb == "move" and self._wants("drop") and self._watch is None:
            start = sim.grip_pose()[0][:2].copy()
            target = np.asarray(goal.position[:2])
            half = 0.5 * float(np.linalg.norm(target - start))

            def watch(s: Sim) -> None:
                if "drop" in self._done or s.held_block() is None:
                    return
                if float(np.linalg.norm(s.grip_pose()[0][:2] - start)) >= half:
                    held = s.held_block()
                    s.command_gripper(1.0)
                    self._log(s, "drop", i + 1, subgoal.verb, block=held)

            self._watch = watch
            sim.observers.append(watch)

    def after_step(self, sim: Sim, i: int, subgoal: "Subgoal") -> None:
        """Right after step ``i`` (0-based) finished ``subgoal``."""
        if self._watch is not None and subgoal.verb == "move":
            sim.observers.remove(self._watch)
            self._watch = None
        if subgoal.verb == "grasp" and self._wants("slip"):
            held = sim.held_block()
            if held is not None:
                sim.command_gripper(1.0)
                sim.step(int(round(_WAIT_S / CONTROL_DT)))
                self._log(sim, "slip", i + 1, subgoal.verb, block=held)
        if subgoal.verb == "lift" and self._wants("moved-target"):
            push = self._push(sim, self.goal.place, *_PUSH_M["moved-target"])
            if push is not None:
                self._log(sim, "moved-target", i + 1, subgoal.verb, block=self.goal.place, push_m=push)
