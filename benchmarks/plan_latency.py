"""Plan latency at batch 1: onnxruntime (the shipped runtime) against torch eager.

    python benchmarks/plan_latency.py                 # the shipped model (needs the train extra for torch)
    python benchmarks/plan_latency.py --model models/dreamcell --repeats 200

"Plan" = encode the observation and the instruction, decode five subgoals, roll the
predictor forward and compute the actor's goal for each step; "with images" also
decodes the predicted RGB-D of every step. Both paths run the same weights
(``dreamcell.pt`` in the model directory) on one thread each, in one process.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="model directory (default: the shipped model)")
    ap.add_argument("--repeats", type=int, default=100)
    ap.add_argument("--seed", type=int, default=3, help="scene seed of the observation (a training seed)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()

    import numpy as np

    from dreamplan.sim.loader import load_scene
    from dreamplan.planner.planner import Planner

    planner = Planner.load(a.model)
    obs = load_scene(seed=a.seed).observe(planner.size)
    text = "put the red block on the blue one"

    def timed(fn) -> dict:
        for _ in range(5):
            fn()
        ts = []
        for _ in range(a.repeats):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        ts.sort()
        return {"median_ms": round(1000 * statistics.median(ts), 3), "p90_ms": round(1000 * ts[int(0.9 * len(ts))], 3)}

    res = {"onnxruntime": {"plan": timed(lambda: planner.imagine(obs, text, images=False)),
                           "plan_with_images": timed(lambda: planner.imagine(obs, text, images=True))}}

    import torch
    import torch.nn.functional as F

    from dreamplan.training.dreamcell import K, DreamCell, DreamCellConfig

    torch.set_num_threads(1)
    man = planner.manifest
    model = DreamCell(DreamCellConfig(**man["model_config"]))
    model.load_state_dict(torch.load(planner.root / "dreamcell.pt", map_location="cpu", weights_only=True))
    model.eval()
    ids, _, _ = planner.encode_instruction(text)
    x = torch.from_numpy(planner._image(obs))
    j = torch.from_numpy(((obs.joints - planner._jmean) / planner._jstd).astype(np.float32)[None])
    tok = torch.from_numpy(ids)

    @torch.no_grad()
    def torch_plan(images: bool) -> None:
        z = model.encoder(x, x, j)
        h, c, inp, _ = model.plan_initial(z, model.encode_language(tok))
        for _ in range(model.cfg.horizon):
            logits, h, c = model.subgoals.step(inp, h, c)
            g = torch.cat([F.one_hot(logits[:, k].argmax(-1), K).float() for k in range(3)], 1)
            inp = model.subgoals.embed(g)
            model.actor(z, g)
            z = model.predictor(z, g)
            if images:
                model.decoder(z)

    res["torch_eager"] = {"plan": timed(lambda: torch_plan(False)), "plan_with_images": timed(lambda: torch_plan(True))}
    res["speedup_plan"] = round(res["torch_eager"]["plan"]["median_ms"] / res["onnxruntime"]["plan"]["median_ms"], 2)
    if a.json:
        json.dump(res, sys.stdout, indent=2)
        print()
        return
    print(f"batch-1 plan latency over {a.repeats} runs (median / p90, ms), model {planner.root}:")
    for rt in ("onnxruntime", "torch_eager"):
        r = res[rt]
        print(f"  {rt:12s} plan {r['plan']['median_ms']:.2f} / {r['plan']['p90_ms']:.2f}   "
              f"with images {r['plan_with_images']['median_ms']:.2f} / {r['plan_with_images']['p90_ms']:.2f}")
    print(f"  onnxruntime is {res['speedup_plan']}x faster than torch eager (plan, no images)")


if __name__ == "__main__":
    main()
