"""Accuracy of block perception (dreamplan.perception.blocks) against the simulator's truth.

Locates the four blocks in the first observation of seeded scenes and compares with
their true centres, under the default look, random training-envelope looks, or
held-out looks of one family (inside or just outside the envelope). Validation-split
seeds by default (seed % 10 == 1), never evaluation seeds::

    python benchmarks/perception.py --scenes 40 --looks random
    python benchmarks/perception.py --scenes 40 --looks held-out:camera
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument(
        "--looks",
        default="random",
        help="default, random, held-out:FAMILY or outside:FAMILY (FAMILY: table, light, camera, block)",
    )
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    from dreamplan.perception.blocks import locate_blocks
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import COLOURS, EVAL_SEED_START

    seeds = [a.first_seed + 10 * k for k in range(a.scenes)]
    if seeds[-1] >= EVAL_SEED_START:
        raise SystemExit(f"seeds {EVAL_SEED_START} and up are reserved for evaluation")
    errors, missed, confused = [], 0, 0
    for s in seeds:
        sim = load_scene(seed=s, look=a.looks)
        seen = locate_blocks(sim.observe(), CameraModel.from_sim(sim))
        truth = sim.block_positions()
        for c in COLOURS:
            if seen[c] is None:
                missed += 1
                continue
            e = float(np.linalg.norm(seen[c].position[:2] - np.asarray(truth[c][:2])))
            errors.append(e)
            confused += e > 0.02
    e = np.array(errors) * 100 if errors else np.zeros(1)
    out = {
        "looks": a.looks,
        "scenes": len(seeds),
        "blocks": 4 * len(seeds),
        "missed": missed,
        "off_by_more_than_2cm": int(confused),
        "xy_error_cm": {
            "median": round(float(np.median(e)), 3),
            "p95": round(float(np.percentile(e, 95)), 3),
            "max": round(float(e.max()), 3),
        },
    }
    print(
        json.dumps(out)
        if a.json
        else f"{a.looks}: {len(seeds)} scenes, {missed} of {4 * len(seeds)} blocks not found, "
        f"{confused} off by > 2 cm; x-y error median {out['xy_error_cm']['median']} cm, "
        f"p95 {out['xy_error_cm']['p95']}, max {out['xy_error_cm']['max']}"
    )


if __name__ == "__main__":
    main()
