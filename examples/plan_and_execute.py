"""Plan from language and execute it, with dreamplan's Python API (no torch needed).

    python examples/plan_and_execute.py "put the red block on the blue one" --seed 0
"""

from __future__ import annotations

import argparse

from dreamplan.execution.episode import execute_plan
from dreamplan.sim.loader import load_scene
from dreamplan.control.registry import create
from dreamplan.planner.planner import Planner
from dreamplan.tasks import Goal


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("instruction", nargs="?", default="put the red block on the blue one")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--controller", default="rrt-connect")
    a = ap.parse_args()

    planner = Planner.load()  # the shipped model (models/dreamcell); checksums are verified
    sim = load_scene(seed=a.seed)  # or load_scene(path="scene.xml")
    obs0 = sim.observe()  # rgb (96, 96, 3), depth (96, 96), joints (8,)

    plan = planner.imagine(obs0, a.instruction)  # five subgoals, imagined images, goals
    for k, step in enumerate(plan.steps, 1):
        print(f"{k}. {step.subgoal}  p={step.probability:.2f}  goal {[round(v, 3) for v in step.goal.position]}")

    pick, place = plan.implied_goal()
    result = execute_plan(
        sim, Goal(pick, place), [s.subgoal for s in plan.steps], create(a.controller),
        # closed loop: before each step the actor looks at the current observation
        goal_source=lambda i, subgoal: planner.goal_for(obs0, sim.observe(), subgoal),
    )
    print(f"success: {result.success} (placement error {100 * result.placement_xy_m:.2f} cm in xy, "
          f"{100 * result.placement_z_m:.2f} cm in z)")


if __name__ == "__main__":
    main()
