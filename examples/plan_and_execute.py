"""Plan from language and execute it, with dreamplan's Python API (no torch needed).

    python examples/plan_and_execute.py "put the red block on the blue one" --seed 0

As ``dreamplan run`` does, the instruction first gets a verdict
(:func:`dreamplan.planner.verdict.decide`, told what looks unfamiliar in the scene):
only an instruction read one way, in a familiar scene that allows it, and planned by
the model as read, is executed; anything else is reported with the reason and exit
code 3, and no block moves. Success is judged against the
placement that was asked for, not against what the model planned.
"""

from __future__ import annotations

import argparse
import sys

from dreamplan.control.registry import create
from dreamplan.execution.episode import execute_plan
from dreamplan.perception.familiarity import scene_problems_for
from dreamplan.planner.planner import Planner
from dreamplan.planner.verdict import decide
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import Goal


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("instruction", nargs="?", default="put the red block on the blue one")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--controller", default="rrt-connect")
    a = ap.parse_args()

    planner = Planner.load()  # the shipped model (models/dreamcell); checksums are verified
    sim = load_scene(seed=a.seed)  # or load_scene(path="scene.xml")
    obs0 = sim.observe()  # rgb (96, 96, 3), depth (96, 96), joints (8,)

    # does the scene look like the ones the model knows? (a different table, light, camera, ...)
    unfamiliar = scene_problems_for(obs0, obs0.camera, planner)
    # parse, ground colours in the image, plan every reading
    verdict = decide(planner, obs0, a.instruction, scene_problems=unfamiliar)
    print(f"verdict: {verdict.kind}: {verdict.reason}")
    if not verdict.ok:
        return 3  # ambiguous, impossible, unsupported, unknown or unfamiliar: ask the person, move nothing
    reading = verdict.best
    if not reading.carried_out:  # the model's plan is not the reading: refuse, as dreamplan run does
        print("the imagined plan does not carry out the instruction; nothing was executed")
        return 3
    if reading.then:
        print("several placements: run them with `dreamplan run`, which re-plans after each one")
        return 3
    plan = reading.plan  # five subgoals, imagined images, end-effector goals
    for k, step in enumerate(plan.steps, 1):
        print(f"{k}. {step.subgoal}  p={step.probability:.2f}  goal {[round(v, 3) for v in step.goal.position]}")

    result = execute_plan(
        sim, Goal(reading.pick, reading.place), [s.subgoal for s in plan.steps], create(a.controller),
        # closed loop: before each step the actor looks at the current observation
        goal_source=lambda i, subgoal: planner.goal_for(obs0, sim.observe(), subgoal),
    )
    print(f"success: {result.success} (placement error {100 * result.placement_xy_m:.2f} cm in xy, "
          f"{100 * result.placement_z_m:.2f} cm in z)")
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
