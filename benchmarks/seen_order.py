"""Does the verdict see the blocks in the right left-to-right order under other looks?

    python benchmarks/seen_order.py --scenes 100

Validation-split seeds only (seed % 10 == 1, never evaluation seeds). For each seed and
each look family (table, light, block, camera), inside and just outside the training
envelope (``dreamplan.sim.scene.held_out_look``), compares the leftmost and the
rightmost block of :func:`dreamplan.planner.verdict.seen_colours` (what "the leftmost
block" resolves to) with the true ones (the blocks' centres projected through the
camera; only where the true gap to the next block is at least 5 % of the image width),
for the colour-only masks and for masks of the pixels above the table (the shipped
reading). Prints the scenes where either is wrong and the counts.
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    from dreamplan.planner.verdict import seen_colours
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene
    from dreamplan.sim.scene import held_out_look

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=100)
    a = ap.parse_args()
    wrong = {"colour only": 0, "above the table": 0}
    n = 0
    for seed in (10 * i + 1 for i in range(a.scenes)):
        for family in ("table", "light", "block", "camera"):
            for outside in (False, True):
                sim = load_scene(seed=seed, look=held_out_look(seed, family, outside=outside))
                obs, cam = sim.observe(), CameraModel.from_sim(sim)
                x = {
                    c: float(cam.project(np.asarray(p)[None], obs.rgb.shape[0])[0, 0]) / obs.rgb.shape[0]
                    for c, p in sim.block_positions().items()
                }
                order = sorted(x, key=x.get)
                for name, seen in (
                    ("colour only", seen_colours(obs, None)),
                    ("above the table", seen_colours(obs, cam, distances=False)),
                ):
                    got = sorted(seen, key=lambda c: seen[c].image_x)
                    ok = (x[order[1]] - x[order[0]] < 0.05 or (got and got[0] == order[0])) and (
                        x[order[-1]] - x[order[-2]] < 0.05 or (got and got[-1] == order[-1])
                    )
                    if not ok:
                        wrong[name] += 1
                        print(
                            f"seed {seed} {family} {'outside' if outside else 'inside'} ({name}): "
                            f"true {order}, seen {got}"
                        )
                n += 1
    print(f"{n} scenes; leftmost or rightmost block wrong: " + ", ".join(f"{k} {v}" for k, v in wrong.items()))


if __name__ == "__main__":
    main()
