"""Recovery from injected faults on validation or training seeds, with the failures classified.

``dreamplan eval`` accepts only held-out seeds (>= 10000), which must not be used to
tune anything. This runs the very same episodes (``dreamplan.evaluation.runner.
evaluate_episode``: scene, goal, templated instruction, fault, monitor, re-planning)
on seeds below 10000, by default the validation split (seed % 10 == 1), and prints
success per fault and why each failed episode failed::

    nice -n 19 python benchmarks/recovery.py --episodes 100 --faults drop
    nice -n 19 python benchmarks/recovery.py --episodes 40 --faults none,drop,miss,moved-target,slip --json out.json

Each failure is classified from the episode's record (the last attempt's failed step
and the monitor's reason) and, for diagnosis only, from the simulation right after
the fault (the benchmark, not the planner, reads the simulator): whether the dropped
or pushed block came to rest tilted, leaning on another block, or within a finger's
width of one.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from typing import Any

import numpy as np

__all__ = ["classify", "run"]

_TILT_DEG = 5.0  #: a block tilted more than this after the fault counts as tilted [deg]
_CLOSE_M = 0.065  #: a block whose centre is closer than this to another's lies close to it [m]


def _after_fault(sim: Any, colour: str) -> dict[str, Any]:
    """How the faulted block lies (simulator truth, for diagnosis only)."""
    from dreamplan.tasks import BLOCK_SIZE

    poses = sim.block_poses()
    p = poses[colour]
    w, x, y, z = (float(v) for v in p.quaternion)
    up_z = 1 - 2 * (x * x + y * y)  # z component of the block's own z axis
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, up_z))))
    # a cube is "flat" also when lying on another face: tilt to the nearest face normal
    tilt = min(tilt % 90.0, 90.0 - tilt % 90.0)
    dist = min(
        float(np.linalg.norm(np.asarray(p.position[:2]) - np.asarray(q.position[:2])))
        for c, q in poses.items()
        if c != colour
    )
    return {
        "block": colour,
        "position_m": [round(float(v), 3) for v in p.position],
        "tilt_deg": round(tilt, 1),
        "nearest_m": round(dist, 4),
        "z_m": round(float(p.position[2]), 4),
        "on_table": bool(abs(float(p.position[2]) - BLOCK_SIZE / 2) < 0.004),
    }


def _recording_injector(store: list[dict[str, Any]]) -> type:
    """A FaultInjector that also records how the faulted block lies once the fault played out."""
    from dreamplan.sim.faults import FaultInjector

    class Recording(FaultInjector):
        def after_step(self, sim: Any, i: int, subgoal: Any) -> None:
            super().after_step(sim, i, subgoal)
            for ev in self.events:  # the first step end after the fault: it has played out
                if ev.detail.get("block") and not any(s["fault"] == ev.name for s in store):
                    store.append({"fault": ev.name, **_after_fault(sim, ev.detail["block"])})

    return Recording


def classify(rec: dict[str, Any], lie: dict[str, Any] | None) -> str:
    """One reason for a failed episode: what the block looked like after the fault
    (tilted, leaning on or close to another block) and how the last attempt failed."""
    steps = rec.get("steps") or []
    bad = next((s for s in reversed(steps) if not s.get("ok", True)), None)
    how = "no failed step" if bad is None else f"{bad['verb']}: {bad.get('failure', '?')}"
    msg = (bad or {}).get("message", "") or ""
    if "collision" in msg:
        how = f"{bad['verb']}: goal in collision" if bad else how
    elif "monitor" in msg:
        how = f"{bad['verb']}: monitor: " + msg.split("monitor: ")[-1].split(":")[0][:50]
    stopped = rec.get("stopped") or ""
    if not stopped:
        how = f"ran through, placed {rec.get('placement_error_cm', {}).get('xy', float('nan')):.1f} cm off"
    elif "not seen by the camera" in stopped:
        how = "block not seen by the camera after the fault"
    where = ""
    if lie is not None:
        if lie["tilt_deg"] > _TILT_DEG or not lie["on_table"]:
            where = "tilted/leaning, "
        elif lie["nearest_m"] < _CLOSE_M:
            where = "close to another block, "
        else:
            where = "lying free, "
    return where + how


def run(
    faults: list[str],
    seeds: list[int],
    model: str | None = None,
    controller: str = "rrt-connect",
    verbose: bool = False,
) -> dict[str, Any]:
    """Every (fault, seed) episode with recovery; per fault success, attempts, failure reasons."""
    import dreamplan.sim.faults as faults_mod
    from dreamplan.evaluation.runner import evaluate_episode
    from dreamplan.execution.options import RunOptions
    from dreamplan.planner.planner import default_model_dir

    model = model or str(default_model_dir())
    original = faults_mod.FaultInjector
    out: dict[str, Any] = {}
    try:
        for fault in faults:
            c: Counter[str] = Counter()
            reasons: Counter[str] = Counter()
            failed: list[dict[str, Any]] = []
            lies: Counter[str] = Counter()
            false_alarms = 0
            t0 = time.perf_counter()
            for seed in seeds:
                store: list[dict[str, Any]] = []
                faults_mod.FaultInjector = _recording_injector(store)  # type: ignore[misc]
                rec = evaluate_episode(
                    (model, "template", seed),
                    RunOptions(controller=controller, faults=() if fault == "none" else (fault,), replan=True),
                )
                lie = store[0] if store else None
                if lie is not None:
                    lies[
                        "tilted/leaning"
                        if lie["tilt_deg"] > _TILT_DEG or not lie["on_table"]
                        else "close"
                        if lie["nearest_m"] < _CLOSE_M
                        else "free"
                    ] += 1
                c["episodes"] += 1
                c["success"] += bool(rec["success"])
                c["attempts"] += int(rec.get("attempts", 1))
                false_alarms += sum(1 for m in rec.get("monitor", []) if m.get("truth") and not m.get("monitor", True))
                if not rec["success"]:
                    why = classify(rec, lie)
                    reasons[why] += 1
                    failed.append(
                        {
                            "seed": seed,
                            "reason": why,
                            "stopped": rec.get("stopped"),
                            "lie": lie,
                            "plan": [s["verb"] for s in rec.get("steps", [])],
                        }
                    )
                    if verbose:
                        print(fault, seed, why, "|", rec.get("stopped"), "|", lie, flush=True)
            n = max(c["episodes"], 1)
            out[fault] = {
                "episodes": c["episodes"],
                "success": c["success"],
                "success_pct": round(100 * c["success"] / n, 1),
                "attempts_mean": round(c["attempts"] / n, 2),
                "false_alarm_steps": false_alarms,
                "fault_block_after": dict(lies),
                "failure_reasons": dict(reasons.most_common()),
                "failed": failed,
                "wall_s": round(time.perf_counter() - t0, 1),
            }
    finally:
        faults_mod.FaultInjector = original  # type: ignore[misc]
    return out


def main() -> None:
    from dreamplan.tasks import EVAL_SEED_START

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100, help="scenes per fault")
    ap.add_argument("--first-seed", type=int, default=1, help="first scene seed (validation split: seed % 10 == 1)")
    ap.add_argument("--stride", type=int, default=10, help="seed step (10 keeps to one split)")
    ap.add_argument("--faults", default="drop", help="comma-separated: none, drop, miss, moved-target, slip")
    ap.add_argument("--controller", default="rrt-connect")
    ap.add_argument("--model", default=None, help="model directory (default: the shipped model)")
    ap.add_argument("--json", default=None, help="also write the full results (every failed seed) here")
    ap.add_argument("--verbose", action="store_true", help="print each failure as it happens")
    a = ap.parse_args()
    seeds = list(range(a.first_seed, EVAL_SEED_START, max(a.stride, 1)))[: a.episodes]
    if a.episodes < 1 or not seeds:
        raise SystemExit("error: --episodes must be at least 1 and the seeds below 10000")
    names = [f.strip() for f in a.faults.split(",") if f.strip()]
    from dreamplan.sim.faults import FAULTS

    unknown = [f for f in names if f != "none" and f not in FAULTS]
    if unknown:
        raise SystemExit(f"error: unknown fault(s) {unknown}; choose from none, {', '.join(FAULTS)}")
    res = run(names, seeds, a.model, a.controller, a.verbose)
    for fault, r in res.items():
        print(
            f"{fault}: {r['success']}/{r['episodes']} ({r['success_pct']} %), attempts {r['attempts_mean']}, "
            f"false alarms {r['false_alarm_steps']} steps, block after fault {r['fault_block_after']}, "
            f"{r['wall_s']} s"
        )
        for why, k in r["failure_reasons"].items():
            print(f"    {k:3d}  {why}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
