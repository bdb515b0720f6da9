"""``dreamplan/Tabletop-v0``: the tabletop as a Gymnasium environment, stepped per subgoal.

One step executes one end-effector goal (the action, see :mod:`dreamplan.envs.spaces`)
with a registered controller, as the planner's actor does for one subgoal. An episode
is at most ``MAX_STEPS`` (5) steps:

- it *terminates* with reward 1 as soon as the picked block rests on the place
  block by the published placement criterion (:func:`dreamplan.tasks.is_success`,
  judged after ``FINAL_SETTLE_S`` of settling, no block held);
- it is *truncated* with reward 0 after the fifth step otherwise.

``reset(seed=N)`` loads the scene of seed N; the goal is drawn from seed N and the
instruction generated from it exactly as ``dreamplan eval`` does (goal from
``default_rng([N, 1])``, instruction from ``default_rng([N, 5])``), without held-out
phrasing. ``reset()`` without a seed draws the scene seed below 10000 (seeds from
10000 on are the held-out evaluation scenes). ``info`` carries the ground truth for
imitation and evaluation (true subgoals, true goals, the goal, the placement error):
it is privileged and must not be fed to a policy that is evaluated.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dreamplan._deps import require
from dreamplan.control.expert import ExpertStep, expert_plan
from dreamplan.control.registry import create
from dreamplan.errors import DreamplanError, UnknownNameError
from dreamplan.envs.spaces import (
    INSTRUCTION_CHARSET,
    MAX_INSTRUCTION_CHARS,
    action_from_goal,
    action_space,
    goal_from_action,
    observation_dict,
    observation_space,
)
from dreamplan.execution.episode import FINAL_SETTLE_S
from dreamplan.execution.options import DEFAULT_CONTROLLER
from dreamplan.language.generator import SceneFacts, natural, templated
from dreamplan.robots.registry import resolve_robot
from dreamplan.sim.camera import render_rgb
from dreamplan.sim.loader import load_scene
from dreamplan.sim.simulator import CONTROL_DT, Sim
from dreamplan.seeds import EVAL_SEED_START
from dreamplan.tasks import Goal, is_success, parse_goal, placement_error, random_goal

gymnasium = require("gymnasium")

__all__ = ["TabletopEnv", "EpisodeError", "MAX_STEPS", "LANGUAGES", "SCENE_SEEDS", "RESET_OPTIONS"]

MAX_STEPS = 5  #: steps (end-effector goals) per episode, as many as the planner's plan
LANGUAGES = ("templated", "natural")  #: instruction families the environment generates
SCENE_SEEDS = EVAL_SEED_START  #: ``reset()`` without a seed draws the scene seed from [0, SCENE_SEEDS)
RESET_OPTIONS = ("goal", "instruction", "language")  #: keys ``reset(options=...)`` accepts


class EpisodeError(DreamplanError):
    """A call the episode's state does not allow (step before reset, step after the end)."""


def _goal(value: str | Goal | None) -> Goal | None:
    if value is None or isinstance(value, Goal):
        return value
    return parse_goal(str(value))


def _check_language(language: str) -> str:
    if language not in LANGUAGES:
        raise UnknownNameError("instruction language", language, LANGUAGES)
    return language


def _check_instruction(text: str) -> str:
    if not isinstance(text, str) or not text.strip():
        raise DreamplanError("the instruction is empty; say what to stack, for example 'put red on blue'")
    bad = sorted(set(text) - INSTRUCTION_CHARSET)
    if bad:
        raise DreamplanError(f"the instruction contains characters outside printable ASCII: {''.join(bad)!r}")
    if len(text) > MAX_INSTRUCTION_CHARS:
        raise DreamplanError(f"the instruction has {len(text)} characters; at most {MAX_INSTRUCTION_CHARS}")
    return text


class TabletopEnv(gymnasium.Env):
    """The tabletop: four blocks, an arm, one instruction per episode.

    Parameters
    ----------
    controller:
        Registered controller that executes each goal (``rrt-connect``, ``servo``, or a plugin's).
    language:
        ``"templated"`` or ``"natural"``: the family of generated instructions.
    goal:
        Fixed goal for every episode (``"red:blue"`` or a :class:`~dreamplan.tasks.Goal`);
        default: drawn from the scene seed.
    instruction:
        Fixed instruction text for every episode; needs ``goal`` (what it means).
    render_mode:
        ``None`` or ``"rgb_array"`` (``render()`` returns (render_size, render_size, 3) uint8).
    render_size:
        Side of rendered frames [px].
    robot:
        The arm: a registered robot's name (``"panda"``) or a robot TOML path; default the capsule arm.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(
        self,
        *,
        controller: str = DEFAULT_CONTROLLER,
        language: str = "templated",
        goal: str | Goal | None = None,
        instruction: str | None = None,
        render_mode: str | None = None,
        render_size: int = 256,
        robot: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UnknownNameError("render mode", str(render_mode), self.metadata["render_modes"])
        if render_size < 16:
            raise DreamplanError(f"render_size must be at least 16 px, got {render_size}")
        self.language = _check_language(language)
        self.fixed_goal = _goal(goal)
        self.fixed_instruction = None if instruction is None else _check_instruction(instruction)
        if self.fixed_instruction is not None and self.fixed_goal is None:
            raise DreamplanError("a fixed instruction needs the goal it means, e.g. goal='red:blue'")
        self.controller = create(controller)
        self.robot = resolve_robot(robot)  # robot=: a registered name or a robot TOML path; None: the capsule arm
        if self.robot.n_joints != 7:
            raise DreamplanError(
                f"the environment's observation holds 7 arm joints; robot {self.robot.name!r} has {self.robot.n_joints}"
            )
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self.action_space = action_space()
        self.observation_space = observation_space()
        self.sim: Sim | None = None
        self.goal: Goal | None = None
        self.instruction: dict[str, Any] = {}
        self.scene_seed: int | None = None
        self._truth: list[ExpertStep] = []
        self._steps = 0
        self._done = False

    # -- episode ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Load the scene of ``seed`` (or of a drawn seed), choose goal and instruction.

        ``options``: ``goal`` ("red:blue"), ``instruction`` (text; needs ``goal``),
        ``language`` ("templated" / "natural") for this episode only.
        Returns ``(observation, info)``.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise UnknownNameError("reset option", unknown[0], RESET_OPTIONS)
        if seed is not None and seed < 0:
            raise DreamplanError(f"seed must be a non-negative integer, got {seed}")
        scene_seed = int(seed) if seed is not None else int(self.np_random.integers(0, SCENE_SEEDS))
        goal = _goal(options.get("goal")) or self.fixed_goal
        text = options.get("instruction", None if "goal" in options else self.fixed_instruction)
        if text is not None and goal is None:
            raise DreamplanError(
                "an instruction needs the goal it means: reset(options={'goal': 'red:blue', 'instruction': ...})"
            )
        language = _check_language(options.get("language", self.language))
        sim = load_scene(seed=scene_seed, robot=self.robot)
        goal = goal or random_goal(np.random.default_rng([scene_seed, 1]))
        if text is not None:
            sentence = {"text": _check_instruction(text), "family": "given", "rules": [], "held_out": False}
        else:
            sentence = self._generate(goal, sim, scene_seed, language)
        self.sim, self.goal, self.instruction, self.scene_seed = sim, goal, sentence, scene_seed
        self._truth = expert_plan(goal, sim.block_poses())
        self._steps, self._done = 0, False
        return self._observation(), self._info()

    @staticmethod
    def _generate(goal: Goal, sim: Sim, scene_seed: int, language: str) -> dict[str, Any]:
        rng = np.random.default_rng([scene_seed, 5])
        s = templated(goal, rng) if language == "templated" else natural(goal, rng, SceneFacts.from_sim(sim))
        return s.as_dict()

    def step(self, action: np.ndarray):
        """Execute one end-effector goal; returns ``(obs, reward, terminated, truncated, info)``."""
        if self.sim is None or self.goal is None:
            raise EpisodeError("call reset() before step()")
        if self._done:
            raise EpisodeError(
                f"the episode is over (at most {MAX_STEPS} steps, or the block was placed); call reset()"
            )
        goal = goal_from_action(action)
        sim = self.sim
        result = self.controller.execute(sim, goal)
        self._steps += 1
        held = sim.held_block()
        xy, z = placement_error(self.goal, sim.block_positions())
        last = self._steps >= MAX_STEPS
        success = False
        if last or (held is None and is_success(xy, z)):
            sim.step(int(round(FINAL_SETTLE_S / CONTROL_DT)))  # judge the block at rest, as execute_plan does
            held = sim.held_block()
            xy, z = placement_error(self.goal, sim.block_positions())
            success = held is None and is_success(xy, z)
        terminated = success
        truncated = last and not success
        self._done = terminated or truncated
        control = {
            "reached": bool(result.reached),
            "position_error_m": float(result.position_error_m),
            "rotation_error_rad": float(result.rotation_error_rad),
            "execution_time_s": float(result.execution_time_s),
            "message": result.message,
            "note": result.note,
        }
        info = self._info(xy, z, held, success)
        info["control"] = control
        info["goal_executed"] = goal.as_dict()
        return self._observation(), 1.0 if success else 0.0, terminated, truncated, info

    # -- views -----------------------------------------------------------------------
    def _observation(self) -> dict[str, Any]:
        assert self.sim is not None
        return observation_dict(self.sim.observe(), self.instruction["text"])

    def _info(
        self, xy: float | None = None, z: float | None = None, held: str | None = None, success: bool = False
    ) -> dict[str, Any]:
        """Fresh objects on every call (callers keep what they are given)."""
        assert self.sim is not None and self.goal is not None
        if xy is None or z is None:
            xy, z = placement_error(self.goal, self.sim.block_positions())
            held = self.sim.held_block()
        return {
            "scene_seed": self.scene_seed,
            "step": self._steps,
            "goal": self.goal.as_dict(),
            "instruction": {**self.instruction, "rules": list(self.instruction["rules"])},
            "true_plan": [s.subgoal.as_dict() for s in self._truth],
            "true_goals": [s.true_goal.as_dict() for s in self._truth],
            "true_actions": np.stack([action_from_goal(s.true_goal) for s in self._truth]),
            "placement_error_m": {"xy": float(xy), "z": float(z)},
            "held_block": held,
            "success": bool(success),
        }

    def render(self) -> np.ndarray | None:
        """The workspace camera at ``render_size`` px (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        if self.sim is None:
            raise EpisodeError("call reset() before render()")
        return render_rgb(self.sim, self.render_size)

    def close(self) -> None:
        """Drop the simulation; calling it again is harmless."""
        self.sim = None
