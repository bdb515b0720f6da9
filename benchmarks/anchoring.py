"""How the anchoring thresholds decide where imagined blocks end (validation seeds).

    python benchmarks/validation_seeds.py --scenes 200 --conditions prospection --records val-prospection.jsonl
    python benchmarks/anchoring.py val-prospection.jsonl

Reads the prospection records of validation-split episodes (never evaluation seeds),
locates the blocks in each episode's first observation as the runtime does, anchors
the world model's decoded positions (``imagined_learned``) with
:func:`dreamplan.planner.anchoring.anchor_blocks` for several (STILL_M, REST_XY_M)
pairs (``REST_Z_M`` as shipped) and prints, over the successful episodes, the share whose final imagined
positions put every block within 1.5 cm of where it ended (the decodes alone
first), with the 50/90/95th percentiles of the worst block's error [cm].
"""

from __future__ import annotations

import argparse
import json

import numpy as np

PAIRS = ((0.01, 0.02), (0.015, 0.025), (0.02, 0.03), (0.025, 0.03), (0.03, 0.035), (0.04, 0.05))


def main() -> None:
    import dreamplan.planner.anchoring as anchoring
    from dreamplan.perception.blocks import locate_blocks
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import EVAL_SEED_START, Subgoal

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", help="JSON lines written by validation_seeds.py --records")
    args = ap.parse_args()
    rows = [json.loads(line) for line in open(args.records)]
    rows = [r for r in rows if r["success"] and r.get("prospection")]
    if any(r["seed"] >= EVAL_SEED_START for r in rows):
        raise SystemExit(
            f"the records hold evaluation seeds (>= {EVAL_SEED_START}); thresholds are never chosen on them"
        )
    seen = {}
    for r in rows:
        sim = load_scene(seed=r["seed"])
        found = locate_blocks(sim.observe(), CameraModel.from_sim(sim))
        seen[r["seed"]] = {c: None if s is None else s.position for c, s in found.items()}

    def worst(final: dict, real: dict) -> float:
        return max(100 * float(np.linalg.norm(np.subtract(final[c], real[c]))) for c in real)

    def key(step: dict) -> dict:  # records before anchoring hold the decode under "imagined"
        return step.get("imagined_learned", step["imagined"])

    learned = [worst(key(r["prospection"]["steps"][-1]), r["prospection"]["steps"][-1]["real"]) for r in rows]
    print(
        f"REST_Z_M {anchoring.REST_Z_M:.3f} m; {len(rows)} successful episodes; "
        f"decodes alone: {sum(e <= 1.5 for e in learned)}/{len(rows)} "
        f"within 1.5 cm, worst-block p50/90/95 {np.percentile(learned, [50, 90, 95]).round(2)} cm"
    )
    for still, rest in PAIRS:
        anchoring.STILL_M, anchoring.REST_XY_M = still, rest
        errs = []
        for r in rows:
            steps = r["prospection"]["steps"]
            plan = [Subgoal(p["verb"], p["to_obj"], p["with_obj"]) for p in r["plan"]][: len(steps)]
            final = anchoring.anchor_blocks(plan, [key(s) for s in steps], seen[r["seed"]])[-1]
            errs.append(worst(final, steps[-1]["real"]))
        print(
            f"STILL_M {still:.3f} REST_XY_M {rest:.3f}: {sum(e <= 1.5 for e in errs)}/{len(rows)} within 1.5 cm, "
            f"worst-block p50/90/95 {np.percentile(errs, [50, 90, 95]).round(2)} cm"
        )


if __name__ == "__main__":
    main()
