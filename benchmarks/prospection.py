"""What composing the imagined frames costs, beside the plan itself.

    python benchmarks/prospection.py                      # the shipped model, development seeds 0-9
    python benchmarks/prospection.py --model DIR --seeds 20 --repeats 20

Per scene (development seeds, never evaluation ones): ``Planner.imagine(obs, text)``
with images (the plan latency), then the composer: ``cut_scene`` (locate the blocks
in the first observation, cut them out, inpaint the holes; once per plan) and
``compose_frame`` for each of the five steps, with the arm taken from the learned
image and without; and the contact sheet with arrows. Medians and fastest calls [ms]
over ``--repeats`` calls per scene, pooled over the scenes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time


def _time(fn, repeats: int) -> list[float]:
    fn()  # warm
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=None, help="model directory (default: the shipped model)")
    ap.add_argument("--seeds", type=int, default=10, help="development seeds 0..N-1")
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args(argv)
    if args.seeds > 10000:
        raise SystemExit("seeds >= 10000 are held out for evaluation")

    from dreamplan.pictures.overlay import prospection_sheet
    from dreamplan.pictures.prospection import compose_frame, cut_scene
    from dreamplan.planner.planner import Planner
    from dreamplan.sim.camera import render_rgb
    from dreamplan.sim.loader import load_scene

    planner = Planner.load(args.model)
    ts: dict[str, list[float]] = {
        "plan_with_images": [],
        "cut_scene": [],
        "compose_frame": [],
        "compose_frame_no_arm": [],
        "contact_sheet": [],
    }
    for seed in range(args.seeds):
        sim = load_scene(seed=seed)
        obs = sim.observe(planner.size)
        text = "put red on blue" if seed % 2 else "stack the green block on the yellow one"
        ts["plan_with_images"] += _time(lambda: planner.imagine(obs, text), args.repeats)
        plan = planner.imagine(obs, text)
        ts["cut_scene"] += _time(lambda: cut_scene(obs), args.repeats)
        cut = cut_scene(obs)
        for st in plan.steps:
            ts["compose_frame"] += _time(lambda: compose_frame(cut, st.blocks, None, st.rgb), args.repeats)
            ts["compose_frame_no_arm"] += _time(lambda: compose_frame(cut, st.blocks), args.repeats)
        frames = [compose_frame(cut, st.blocks, None, st.rgb) for st in plan.steps]
        view = render_rgb(sim, 192)
        ts["contact_sheet"] += _time(lambda: prospection_sheet(plan, cut, frames, view), max(1, args.repeats // 2))
    print(
        json.dumps(
            {
                k: {
                    "median_ms": round(1000 * statistics.median(v), 3),
                    "min_ms": round(1000 * min(v), 3),
                    "calls": len(v),
                }
                for k, v in ts.items()
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
