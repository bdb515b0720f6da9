"""Four-block towers (or any sequence condition) on validation seeds, with each failure shown.

``dreamplan eval --condition sequence:3:template`` accepts only held-out seeds (>= 10000),
which must not be used to tune anything. This runs the very same episodes
(:func:`dreamplan.evaluation.sequences.evaluate_sequence_episode`) on seeds below 10000,
by default the validation split (seed % 10 == 1), and prints the success rate, the
placements in order, and for every failed episode its class, where it stopped and how
far each placement ended from its target::

    python benchmarks/towers.py --robot panda --episodes 100
    python benchmarks/towers.py --robot panda --condition sequence:2:natural --no-recovery --json out.json

The goals the camera changed (a grasp raised, a block put over its target) are counted too.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from multiprocessing import get_context
from typing import Any

__all__ = ["run_seed", "main"]

_ARGS: dict[str, Any] = {}


def _init(args: dict[str, Any]) -> None:
    _ARGS.update(args)


def run_seed(seed: int) -> dict[str, Any]:
    """The record of one episode on scene ``seed`` (the settings given to the pool)."""
    from dreamplan.evaluation.runner import _planner  # one onnxruntime thread per worker
    from dreamplan.evaluation.sequences import evaluate_sequence_episode
    from dreamplan.execution.options import RunOptions

    cond, model = _ARGS["condition"], _ARGS["model"]
    planner = None if cond.endswith(":oracle") else _planner(model)
    opts = RunOptions(controller=_ARGS["controller"], replan=_ARGS["recovery"], robot=_ARGS["robot"])
    rec = evaluate_sequence_episode(model, cond, seed, planner, options=opts)
    return dict(rec)


def _summary(rec: dict[str, Any]) -> str:
    places = rec.get("placements") or []
    errs = " ".join(
        f"{p['pick']}>{p['place']}:{'ok' if p.get('done_in_order') else 'x'}"
        + (f"({p['xy_cm']:.1f}cm)" if p.get("xy_cm") is not None else "")
        for p in places
    )
    notes = [m.get("goal_note") for m in rec.get("monitor") or [] if m.get("goal_note")]
    return f"{rec.get('failure', '?')} | {errs} | stopped: {rec.get('stopped') or rec.get('refused')} {notes or ''}"


def main() -> None:
    from dreamplan.planner.planner import default_model_dir
    from dreamplan.tasks import EVAL_SEED_START

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--condition", default="sequence:3:template", help="a sequence condition (sequence:K:FAMILY)")
    ap.add_argument("--robot", default=None, help="robot name or TOML (default: the default robot)")
    ap.add_argument("--model", default=None, help="model directory (default: the robot's shipped model)")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1, help="first scene seed (validation split: seed % 10 == 1)")
    ap.add_argument("--stride", type=int, default=10, help="seed step (10 keeps to one split)")
    ap.add_argument("--controller", default="rrt-connect")
    ap.add_argument("--no-recovery", dest="recovery", action="store_false", help="open loop (default: re-plan)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None, help="also write every record here")
    a = ap.parse_args()
    seeds = list(range(a.first_seed, EVAL_SEED_START, max(a.stride, 1)))[: a.episodes]
    if a.episodes < 1 or not seeds:
        raise SystemExit("error: --episodes must be at least 1 and the seeds below 10000")
    model = a.model or str(default_model_dir(a.robot))
    args = {"condition": a.condition, "model": model, "controller": a.controller, "recovery": a.recovery}
    args["robot"] = a.robot
    t0 = time.perf_counter()
    recs: list[dict[str, Any]] = []
    with get_context("fork").Pool(a.workers, initializer=_init, initargs=(args,)) as pool:
        for rec in pool.imap(run_seed, seeds):
            recs.append(rec)
            if not rec["success"]:
                print(f"seed {rec['seed']}: {_summary(rec)}", flush=True)
    n = len(recs)
    ok = sum(bool(r["success"]) for r in recs)
    k = max(len(r.get("placements") or []) for r in recs)
    in_order = [sum(bool((r.get("placements") or [{}] * k)[j].get("done_in_order")) for r in recs) for j in range(k)]
    fails = Counter(r.get("failure", "?") for r in recs if not r["success"])
    changed = sum(1 for r in recs for m in r.get("monitor") or [] if m.get("goal_note"))
    print(
        f"{a.condition} robot={a.robot or 'default'} recovery={a.recovery}: {ok}/{n} = {100 * ok / n:.1f} % "
        f"(seeds {seeds[0]}..{seeds[-1]} step {a.stride}); placements done in order {in_order}; "
        f"failures {dict(fails.most_common())}; goals changed by the camera {changed}; "
        f"{time.perf_counter() - t0:.0f} s"
    )
    if a.json:
        with open(a.json, "w") as f:
            json.dump(recs, f, indent=1)


if __name__ == "__main__":
    main()
