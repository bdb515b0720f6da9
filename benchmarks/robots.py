"""Episode wall time per robot: the oracle (true plan) on the same scenes with each robot.

    python benchmarks/robots.py --seeds 0:20 [--robot capsule-arm --robot panda] [--controller rrt-connect]

For each seed the robots take turns (so that load on the machine falls on all of them
alike); an episode is the scene built (``load_scene``) and the five steps of the true
plan of ``random_goal(default_rng([seed, 1]))`` planned and executed
(``execute_plan``). Prints, per robot, successes, the median and 90th percentile wall
time of an episode [s] and the median's ratio to the first robot's. Seeds below 10000
(training range) by default; no figure here is tuned on evaluation seeds.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def episode(robot: str, seed: int, controller: str) -> tuple[bool, float]:
    from dreamplan.control.expert import expert_plan
    from dreamplan.control.registry import create
    from dreamplan.execution.episode import execute_plan
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import random_goal

    t0 = time.perf_counter()
    sim = load_scene(seed=seed, robot=robot)
    goal = random_goal(np.random.default_rng([seed, 1]))
    steps = expert_plan(goal, sim.block_poses())
    ep = execute_plan(sim, goal, [(s.subgoal, s.goal) for s in steps], create(controller))
    return bool(ep.success), time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0:20", help="first:last (exclusive) scene seeds")
    ap.add_argument(
        "--robot", action="append", help="robot name or robot.toml (repeatable; default capsule-arm and panda)"
    )
    ap.add_argument("--controller", default="rrt-connect")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    a = ap.parse_args()
    robots = a.robot or ["capsule-arm", "panda"]
    lo, hi = (int(x) for x in a.seeds.split(":"))
    for r in robots:  # warm up: imports, renderer-free model building, controller plugins
        episode(r, lo, a.controller)
    times: dict[str, list[float]] = {r: [] for r in robots}
    ok: dict[str, int] = {r: 0 for r in robots}
    for seed in range(lo, hi):
        for r in robots:
            success, t = episode(r, seed, a.controller)
            times[r].append(t)
            ok[r] += success
    base = float(np.median(times[robots[0]]))
    out = {
        r: {
            "episodes": len(times[r]),
            "successes": ok[r],
            "median_s": round(float(np.median(times[r])), 3),
            "p90_s": round(float(np.percentile(times[r], 90)), 3),
            "ratio_to_" + robots[0]: round(float(np.median(times[r])) / base, 2),
        }
        for r in robots
    }
    if a.json:
        print(json.dumps(out, indent=2))
        return
    print(f"oracle with {a.controller}, seeds {lo}-{hi - 1}")
    for r, f in out.items():
        print(
            f"{r:>14}: {f['successes']}/{f['episodes']} succeeded, episode {f['median_s']:.2f} s median, "
            f"{f['p90_s']:.2f} s p90, {f['ratio_to_' + robots[0]]:.2f}x {robots[0]}"
        )


if __name__ == "__main__":
    main()
