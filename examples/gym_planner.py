"""The shipped planner acting in the Gymnasium environment (needs the ``gym`` extra).

    pip install 'dreamplan[gym]'
    python examples/gym_planner.py --seed 0 --controller servo --language natural

The planner sees what a policy may see: the observation's images, joint state and
instruction. ``info`` (the true plan and goal) is only printed for comparison.
Exit code 0 when the episode ends with reward 1. The environment's instructions are
generated for scenes that allow them, so the plan is executed as imagined; a
person's words get the verdict first: run them with ``dreamplan.run(text)``, as
``examples/plan_and_execute.py`` does, which judges them before anything moves.
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym

import dreamplan.envs  # registers dreamplan/Tabletop-v0
from dreamplan.envs import action_from_goal, to_observation
from dreamplan.errors import DreamplanError
from dreamplan.planner.planner import Planner


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--seed", type=int, default=0, help="scene seed (below 10000: seeds from 10000 on are kept for evaluation)"
    )
    ap.add_argument("--controller", default="rrt-connect")
    ap.add_argument("--language", default="templated", choices=["templated", "natural"])
    a = ap.parse_args(argv)
    try:
        return run(a.seed, a.controller, a.language)
    except DreamplanError as exc:  # bad input: one line, exit code 2
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code


def run(seed: int, controller: str, language: str) -> int:
    """One episode of the planner in the environment; 0 when it earns reward 1."""
    planner = Planner.load()  # the shipped model; no torch
    env = gym.make(dreamplan.envs.ENV_ID, controller=controller, language=language)
    obs, info = env.reset(seed=seed)
    obs0 = to_observation(obs)  # the scene the instruction was given in
    print(f"instruction: {obs['instruction']!r} (true goal: {info['goal']['pick']} on {info['goal']['place']})")

    plan = planner.imagine(obs0, obs["instruction"], images=False)
    reward, terminated, truncated = 0.0, False, False
    for k, step in enumerate(plan.steps, 1):
        goal = planner.goal_for(obs0, to_observation(obs), step.subgoal)  # closed loop: the current view
        obs, reward, terminated, truncated, info = env.step(action_from_goal(goal))
        ctrl = info["control"]
        print(
            f"{k}. {step.subgoal}  p={step.probability:.2f}  reached={ctrl['reached']}"
            + (f" ({ctrl['message']})" if ctrl["message"] else "")
        )
        if terminated or truncated:
            break
    env.close()
    pe = info["placement_error_m"]
    print(
        f"reward: {reward:.0f}  terminated: {terminated}  truncated: {truncated}  "
        f"placement error {pe['xy'] * 100:.2f} cm xy, {pe['z'] * 100:.2f} cm z"
    )
    return 0 if reward == 1.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
