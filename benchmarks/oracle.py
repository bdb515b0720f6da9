"""Oracle benchmark: execute true plans over many seeds with each controller.

    python benchmarks/oracle.py --seeds 10000:10200 --controller servo --controller rrt-connect

Prints success rate, median and p90 wall time per episode, planning time per
segment and the simulator's real-time factor. The goal of seed s is drawn from
``np.random.default_rng([s, 1])``. Seeds >= 10000 are the held-out evaluation seeds.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time

import numpy as np


def episode(args: tuple[str, int]) -> dict:
    from dreamplan.execution.episode import execute_plan
    from dreamplan.control.expert import expert_plan
    from dreamplan.sim.loader import load_scene
    from dreamplan.control.registry import create
    from dreamplan.tasks import random_goal

    name, seed = args
    t0 = time.perf_counter()
    sim = load_scene(seed=seed)
    t_scene = time.perf_counter() - t0
    goal = random_goal(np.random.default_rng([seed, 1]))
    steps = expert_plan(goal, sim.block_poses())
    ep = execute_plan(sim, goal, [(s.subgoal, s.goal) for s in steps], create(name))
    return {
        "controller": name,
        "seed": seed,
        "goal": goal.as_dict(),
        "success": ep.success,
        "placement_xy_cm": ep.placement_xy_m * 100,
        "placement_z_cm": ep.placement_z_m * 100,
        "scene_s": t_scene,
        "episode_s": ep.wall_time_s,
        "total_s": time.perf_counter() - t0,
        "sim_s": ep.sim_time_s,
        "planning_s": [s.result.planning_time_s for s in ep.steps],
        "steps_ok": [s.ok for s in ep.steps],
        "steps_skipped": [i for i, _ in ep.skipped],
        # a step skipped after a failed one has no error: NaN keeps the rows aligned
        "step_error_cm": [s.result.position_error_m * 100 for s in ep.steps] + [float("nan")] * len(ep.skipped),
        "messages": [s.message for s in ep.steps if s.message],
    }


def summarise(rows: list[dict]) -> dict:
    total = np.array([r["total_s"] for r in rows])
    epi = np.array([r["episode_s"] for r in rows])
    plan = np.array([p for r in rows for p in r["planning_s"]])
    err = np.array([r["step_error_cm"] for r in rows])
    n_ok = sum(r["success"] for r in rows)
    return {
        "episodes": len(rows),
        "success_rate": n_ok / len(rows),
        "successes": n_ok,
        "failed_seeds": [r["seed"] for r in rows if not r["success"]],
        "wall_s_per_episode": {"median": float(np.median(total)), "p90": float(np.percentile(total, 90))},
        "execution_wall_s": {"median": float(np.median(epi)), "p90": float(np.percentile(epi, 90))},
        "planning_s_per_segment": {
            "median": float(np.median(plan)),
            "p90": float(np.percentile(plan, 90)),
            "max": float(plan.max()),
        },
        "real_time_factor": float(sum(r["sim_s"] for r in rows) / epi.sum()),
        "step_error_cm_mean": [round(float(v), 4) for v in np.nanmean(err, axis=0)],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="10000:10050", help="START:STOP (stop excluded)")
    ap.add_argument("--controller", action="append", help="repeatable; default: servo and rrt-connect")
    ap.add_argument("--workers", type=int, default=1, help="processes (1 gives the cleanest timings)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON only")
    a = ap.parse_args()
    start, stop = (int(v) for v in a.seeds.split(":"))
    names = a.controller or ["servo", "rrt-connect"]
    jobs = [(n, s) for n in names for s in range(start, stop)]
    t0 = time.perf_counter()
    if a.workers > 1:
        with mp.get_context("spawn").Pool(a.workers) as pool:
            rows = list(pool.imap(episode, jobs, chunksize=4))
    else:
        rows = [episode(j) for j in jobs]
    out = {
        "seeds": a.seeds,
        "workers": a.workers,
        "wall_s": time.perf_counter() - t0,
        "controllers": {n: summarise([r for r in rows if r["controller"] == n]) for n in names},
    }
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return
    print(f"oracle benchmark, seeds {a.seeds}, {a.workers} worker(s), {out['wall_s']:.0f} s in all")
    for n, s in out["controllers"].items():
        print(
            f"\n{n}: success {s['successes']}/{s['episodes']} = {100 * s['success_rate']:.1f} %"
            f"  (failed seeds: {s['failed_seeds'] or 'none'})"
        )
        print(
            f"  wall per episode (scene build + execution): median {s['wall_s_per_episode']['median']:.2f} s,"
            f" p90 {s['wall_s_per_episode']['p90']:.2f} s"
        )
        print(
            f"  planning per segment: median {1000 * s['planning_s_per_segment']['median']:.1f} ms,"
            f" p90 {1000 * s['planning_s_per_segment']['p90']:.1f} ms,"
            f" max {1000 * s['planning_s_per_segment']['max']:.0f} ms"
        )
        print(f"  simulator real-time factor: {s['real_time_factor']:.1f}x")
        print(f"  mean reached-pose error per step [cm]: {s['step_error_cm_mean']}")


if __name__ == "__main__":
    main()
