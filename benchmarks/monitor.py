"""Accuracy of the step monitor (dreamplan.perception.monitor) against the simulator's truth.

Runs templated commands with the shipped planner, closed loop, with and without each
fault, and compares the monitor's verdict after every step with what really happened
(a block between the fingers after grasp/lift/move; the picked block on its target
after release). Validation-split seeds only by default (seed % 10 == 1), never
evaluation seeds::

    python benchmarks/monitor.py --episodes 40 --controller rrt-connect
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np


def truth(sim, sg, goal) -> bool:
    from dreamplan.tasks import is_success, placement_error

    if sg.verb in ("grasp", "lift", "move"):
        # in the hand: touching both fingers and centred between them (not pinched by a fingertip)
        centre = np.asarray(sim.block_positions()[goal.pick])
        held = sim.held_block() == goal.pick and float(np.linalg.norm(centre - sim.grip_pose()[0])) < 0.025
        if sg.verb == "move" and held:  # ... and carried above its target
            return float(np.linalg.norm(centre[:2] - np.asarray(sim.block_positions()[goal.place])[:2])) <= 0.03
        return held
    if sg.verb == "release":
        return is_success(*placement_error(goal, sim.block_positions())) and sim.held_block() is None
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--controller", default="rrt-connect")
    ap.add_argument("--faults", default="none,drop,miss,moved-target,slip")
    ap.add_argument("--verbose", action="store_true", help="print every step where monitor and truth disagree")
    a = ap.parse_args()
    from dreamplan.control.registry import create
    from dreamplan.execution.episode import execute_plan
    from dreamplan.language.generator import templated
    from dreamplan.perception.monitor import StepMonitor
    from dreamplan.planner.planner import Planner
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.faults import FaultInjector
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import EVAL_SEED_START, random_goal

    planner = Planner.load()
    ctrl = create(a.controller)
    seeds = [s for s in range(a.first_seed, EVAL_SEED_START, 10)][: a.episodes]
    table: dict[str, Counter] = {}
    for fault in a.faults.split(","):
        c = table.setdefault(fault, Counter())
        for seed in seeds:
            sim = load_scene(seed=seed)
            cam = CameraModel.from_sim(sim)
            goal = random_goal(np.random.default_rng([seed, 1]))
            instr = templated(goal, np.random.default_rng([seed, 5])).text
            obs0 = sim.observe(planner.size)
            plan = planner.imagine(obs0, instr)
            mon = StepMonitor(cam)
            mon.look(obs0)  # as the recovery runner does: all blocks seen with the arm away
            inj = FaultInjector([] if fault == "none" else [fault], goal, seed)

            def gs(i, sg):
                g = planner.goal_for(obs0, sim.observe(planner.size), sg)
                inj.before_step(sim, i, sg, g)
                return g

            def after(i, out):
                inj.after_step(sim, i, out.subgoal)
                chk = mon.check(out.subgoal, sim.observe(planner.size))
                verdict = chk.ok
                real = truth(sim, out.subgoal, goal)
                if a.verbose and verdict != real:
                    print(fault, seed, out.subgoal, "real", real, chk.as_dict(), sim.block_positions(), flush=True)
                c[("ok" if real else "failed") + "/" + ("ok" if verdict else "alarm")] += 1
                c[f"{out.subgoal.verb}:{'ok' if real else 'failed'}/{'ok' if verdict else 'alarm'}"] += 1

            execute_plan(sim, goal, [s.subgoal for s in plan.steps], ctrl, goal_source=gs, on_step=after)
            c["episodes"] += 1
            c["fault applied"] += bool(inj.events)
    out = {}
    for fault, c in table.items():
        ok_n = c["ok/ok"] + c["ok/alarm"]
        bad_n = c["failed/ok"] + c["failed/alarm"]
        out[fault] = {
            "episodes": c["episodes"],
            "fault_applied": c["fault applied"],
            "steps": ok_n + bad_n,
            "false_alarm_rate": round(c["ok/alarm"] / max(ok_n, 1), 4),
            "detection_rate": round(c["failed/alarm"] / bad_n, 4) if bad_n else None,
            "accuracy": round((c["ok/ok"] + c["failed/alarm"]) / max(ok_n + bad_n, 1), 4),
            "missed": {k: v for k, v in c.items() if k.endswith("failed/ok") and ":" in k},
            "false_alarms": {
                k: v for k, v in c.items() if k.endswith("ok/alarm") and ":" in k and k.split(":")[1].startswith("ok")
            },
        }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
