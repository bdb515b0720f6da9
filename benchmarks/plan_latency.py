"""Plan latency at batch 1: onnxruntime (the shipped runtime) against torch eager.

    python benchmarks/plan_latency.py                 # the shipped model (needs the train extra for torch)
    python benchmarks/plan_latency.py --model models/dreamcell --repeats 200
    python benchmarks/plan_latency.py --profile       # + time per onnxruntime graph call
    python benchmarks/plan_latency.py --ort-profile plan   # + onnxruntime's per-node profile of a graph
    python benchmarks/plan_latency.py --threads 1     # onnxruntime (and torch) on one intra-op thread
    python benchmarks/plan_latency.py --compare-threads   # the shipped model on one and on two threads, interleaved
    python benchmarks/plan_latency.py --variant runs/other/model   # + another model directory (format 3 or later), same run
    python benchmarks/plan_latency.py --cpu --profile --no-torch  # CPU time per plan and per graph call (a loaded machine)

"verdict + plan" = ``dreamplan.planner.verdict.decide`` (what ``dreamplan run`` and
``imagine`` call): the instruction's parse, the blocks seen in the observation and
the plan of the reading, for the same instruction.

"Plan" = ``Planner.imagine(obs, text, images=False)``: encode the observation and
the instruction, decode five subgoals (six with a model that ends its own plans: the
sixth says the plan ends; "3 placements" times a four-block tower, which also runs the
15-step ``plan_long``), roll the predictor forward and compute the
actor's goal for each step; "with images" also decodes the predicted RGB-D of every
step. The torch path runs the same weights (``dreamcell.pt`` in the model directory)
part by part (``reference_plan`` over the steps that have a goal, decoder in one call
for the five latents). All paths run on the runtime's default number of intra-op
threads (``dreamplan.planner.planner.default_threads``: two on a machine with two
cores or more) unless ``--threads``, and are timed in rotating blocks of 10
consecutive calls (A x 10, B x 10, C x 10, A x 10, ...; see :func:`interleaved`) so
that load from other processes hits them alike while each runs with warm caches;
figures are medians and 90th percentiles over ``--repeats`` calls after 5 warm-up
rounds, and the fastest call (on a loaded machine the closest to what a quiet one
gives).
"""

from __future__ import annotations

import argparse
import collections
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Callable


def _summary(ts: list[float]) -> dict[str, float]:
    ts = sorted(ts)
    return {
        "median_ms": round(1000 * statistics.median(ts), 3),
        "p90_ms": round(1000 * ts[int(0.9 * len(ts))], 3),
        "min_ms": round(1000 * ts[0], 3),
    }


def interleaved(
    fns: dict[str, Callable[[], object]],
    repeats: int,
    block: int = 10,
    warmup: int = 5,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, dict[str, float]]:
    """Median / p90 / fastest [ms] of each function over ``repeats`` timed calls, made
    in rotating blocks: ``block`` consecutive calls of one function, then the next
    function, and so on, each block led by one untimed call. A plan is called again
    and again with its weights warm in the caches, as in a control loop, while slow
    drifts of the machine's load hit every function alike. ``clock``: ``time.process_time``
    times the CPU of the process (every thread) instead of the wall."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    ts: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(-(-repeats // block)):
        for k, fn in fns.items():
            fn()
            for _ in range(block):
                t = clock()
                fn()
                ts[k].append(clock() - t)
    return {k: _summary(v[:repeats]) for k, v in ts.items()}


def node_profile(
    planner, graph: str, obs, text: str, runs: int = 50, top: int = 12, threads: int | None = None
) -> None:
    """Print the slowest nodes of ``graph`` (median kernel time [us] per run) from
    onnxruntime's profiler, the feeds recorded from ``runs`` plans."""
    import os

    import onnxruntime as ort

    from dreamplan.planner.planner import session_options

    feeds: list[dict] = []
    run = planner._run

    def record(name: str, **f):
        if name == graph:
            feeds.append(f)
        return run(name, **f)

    planner._run = record
    planner.imagine(obs, text, images=True)
    planner._run = run
    opts = session_options(threads)
    opts.enable_profiling = True
    sess = ort.InferenceSession(str(planner.root / f"{graph}.onnx"), opts, providers=["CPUExecutionProvider"])
    for _ in range(runs):
        sess.run(None, feeds[0])
    path = sess.end_profiling()
    events = json.loads(Path(path).read_text())
    os.remove(path)
    per: dict[tuple[str, str], list[float]] = collections.defaultdict(list)
    for e in events:
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            per[(e["args"]["op_name"], e["name"][: -len("_kernel_time")])].append(e["dur"])
    total = sum(statistics.median(v) * len(v) / runs for v in per.values())
    print(
        f"  onnxruntime profile of {graph}: {sum(len(v) for v in per.values()) / runs:.0f} nodes per run, "
        f"{total:.0f} us of kernels per run; slowest nodes (median us):"
    )
    for (op, name), v in sorted(per.items(), key=lambda kv: -statistics.median(kv[1]))[:top]:
        print(f"    {op:12s} {statistics.median(v):8.1f}  {name}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="model directory (default: the shipped model)")
    ap.add_argument("--repeats", type=int, default=100)
    ap.add_argument("--seed", type=int, default=3, help="scene seed of the observation (a training seed)")
    ap.add_argument(
        "--threads",
        type=int,
        default=None,
        help="intra-op threads of onnxruntime and torch (default: the runtime's default)",
    )
    ap.add_argument("--profile", action="store_true", help="also time every onnxruntime graph call")
    ap.add_argument(
        "--variant",
        action="append",
        default=[],
        help="another model directory to time in the same run (format 3 or later)",
    )
    ap.add_argument("--no-torch", action="store_true", help="skip torch eager")
    ap.add_argument(
        "--ort-profile",
        metavar="GRAPH",
        default=None,
        help="also print onnxruntime's own per-node profile of GRAPH (e.g. plan) over 50 plans",
    )
    ap.add_argument(
        "--compare-threads",
        action="store_true",
        help="only the onnxruntime plans, on one and on two intra-op threads, interleaved",
    )
    ap.add_argument("--json", action="store_true")
    ap.add_argument(
        "--cpu",
        action="store_true",
        help="time the CPU of the process (user + system, every thread) instead of the wall: on a loaded "
        "machine; with --profile the Python around the graph calls is the plan's time less theirs",
    )
    a = ap.parse_args()
    if not a.no_torch and not a.compare_threads:
        import importlib.util

        if importlib.util.find_spec("torch") is None:
            ap.error(
                "torch eager needs torch (pip install torch==2.13.0 && pip install -e '.[train]'); "
                "or time onnxruntime alone with --no-torch"
            )

    import numpy as np

    from dreamplan.planner.planner import Planner, default_threads
    from dreamplan.sim.loader import load_scene

    if a.threads is None:
        a.threads = default_threads()
    planner = Planner.load(a.model, threads=a.threads)
    from dreamplan.planner.verdict import decide
    from dreamplan.sim.camera import CameraModel

    sim = load_scene(seed=a.seed)
    obs = sim.observe(planner.size)
    camera = CameraModel.from_sim(sim)
    text = "put the red block on the blue one"

    if a.compare_threads:  # the same model loaded twice, timed in turns
        one, two = Planner.load(a.model, threads=1), Planner.load(a.model, threads=2)
        res = interleaved(
            {
                f"{n} plan{suffix}": (lambda p=p, im=im: p.imagine(obs, text, images=im))
                for n, p in (("1 thread", one), ("2 threads", two))
                for suffix, im in (("", False), ("_with_images", True))
            },
            a.repeats,
        )
        if a.json:
            json.dump({"repeats": a.repeats, "model": str(planner.root), "results": res}, sys.stdout, indent=2)
            print()
            return
        print(
            f"onnxruntime on one and two intra-op threads, {a.repeats} calls each in rotating blocks "
            f"(median / p90 / min, ms), model {planner.root}:"
        )
        for n in ("1 thread", "2 threads"):
            r, ri = res[f"{n} plan"], res[f"{n} plan_with_images"]
            print(
                f"  {n:10s} plan {r['median_ms']:.2f} / {r['p90_ms']:.2f} / {r['min_ms']:.2f}   with images "
                f"{ri['median_ms']:.2f} / {ri['p90_ms']:.2f} / {ri['min_ms']:.2f}"
            )
        return

    fns: dict[str, Callable[[], object]] = {
        "onnxruntime plan": lambda: planner.imagine(obs, text, images=False),
        "onnxruntime plan_with_images": lambda: planner.imagine(obs, text, images=True),
        # what `dreamplan run` does now: the verdict (parse, perception of the first
        # observation, the model's plan of the reading) before the plan is shown
        "verdict + plan": lambda: decide(planner, obs, text, camera=camera, images=False),
        "verdict + plan_with_images": lambda: decide(planner, obs, text, camera=camera, images=True),
    }
    tower = "build a tower with blue at the bottom, then red, then green, then yellow"
    if planner.ends_plans:  # a model of several placements: a whole tower too (plan, then plan_long)
        fns["onnxruntime tower-of-4 plan"] = lambda: planner.imagine(obs, tower, images=False)
        fns["onnxruntime tower-of-4 plan_with_images"] = lambda: planner.imagine(obs, tower, images=True)
    variants: dict[str, object] = {}
    for v in a.variant:
        if json.loads((Path(v) / "manifest.json").read_text())["format"] == "dreamplan.model/2":
            sys.exit(
                f"{v} is a format-2 model: its seven-graph runtime, benchmarks/format2.py, was removed; "
                "time it from a checkout of commit b13c4ce"
            )
        else:
            p3 = variants[v] = Planner.load(v, threads=a.threads)
            fns[f"{v} plan"] = lambda p3=p3: p3.imagine(obs, text, images=False)
            if "images" in p3.sessions:  # development exports before the images graph lack it
                fns[f"{v} plan_with_images"] = lambda p3=p3: p3.imagine(obs, text, images=True)

    if not a.no_torch:
        import torch

        from dreamplan.training.dreamcell import DreamCell, DreamCellConfig
        from dreamplan.training.export import plan_steps, reference_plan

        torch.set_num_threads(a.threads)
        model = DreamCell(DreamCellConfig(**planner.manifest["model_config"]))
        model.load_state_dict(torch.load(planner.root / "dreamcell.pt", map_location="cpu", weights_only=True))
        model.eval()
        ids, toks, _ = planner.encode_instruction(text)
        x = torch.from_numpy(planner._image(obs))
        j = torch.from_numpy(planner._joints(obs))
        tok = torch.from_numpy(ids)
        cam = torch.from_numpy(obs.camera.vector()[None]) if model.cfg.camera_geometry else None

        # the steps of one placement with a goal (a plan graph that probes the end runs one
        # more subgoal head: an LSTM step, not timed here)
        steps = plan_steps(model.cfg) - (plan_steps(model.cfg) < model.cfg.horizon)

        @torch.no_grad()
        def torch_plan(images: bool) -> None:
            latents = reference_plan(model, tok, model.encoder(x, x, j), None, cam, steps)[3]
            if images:  # decoded images and the imagined block positions of every step
                model.decoder(latents[0])
                model.keypoints(latents[0], None if cam is None else cam.expand(len(latents[0]), -1))

        fns["torch_eager plan"] = lambda: torch_plan(False)
        fns["torch_eager plan_with_images"] = lambda: torch_plan(True)

    calls: dict[str, list[float]] = collections.defaultdict(list)
    clock = time.process_time if a.cpu else time.perf_counter
    if a.profile:

        def timed(obj, label: str) -> None:
            run = obj._run

            def timed_run(graph: str, **feeds: np.ndarray) -> list[np.ndarray]:
                t = clock()
                out = run(graph, **feeds)
                calls[f"{label}{graph}"].append(clock() - t)
                return out

            obj._run = timed_run

        timed(planner, "")
        for v, obj in variants.items():
            timed(obj, f"{v}: ")
    res = interleaved(fns, a.repeats, clock=clock)
    if a.ort_profile:
        node_profile(planner, a.ort_profile, obs, text, threads=a.threads)
    out = {"repeats": a.repeats, "threads": a.threads, "model": str(planner.root), "results": res}
    if "torch_eager plan" in res:
        out["speedup_plan"] = round(res["torch_eager plan"]["median_ms"] / res["onnxruntime plan"]["median_ms"], 2)
    if a.profile:
        out["graph_calls"] = {g: _summary(ts) for g, ts in calls.items()}
    if a.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return
    print(
        f"batch-1 plan {'CPU time' if a.cpu else 'latency'} over {a.repeats} calls in rotating blocks "
        f"(median / p90 / min, ms), model {planner.root}, {a.threads} thread(s):"
    )
    for n in dict.fromkeys(k.rsplit(" ", 1)[0] for k in res):
        r, ri = res[f"{n} plan"], res.get(f"{n} plan_with_images")
        print(
            f"  {n:26s} plan {r['median_ms']:.2f} / {r['p90_ms']:.2f} / {r['min_ms']:.2f}   "
            + (f"with images {ri['median_ms']:.2f} / {ri['p90_ms']:.2f} / {ri['min_ms']:.2f}" if ri else "")
        )
    if "speedup_plan" in out:
        print(f"  onnxruntime is {out['speedup_plan']}x faster than torch eager (plan, no images)")
    for g, s in out.get("graph_calls", {}).items():
        print(
            f"  graph {g:8s} {s['median_ms']:.3f} / {s['p90_ms']:.3f} / {s['min_ms']:.3f} ms per call "
            f"({len(calls[g])} calls)"
        )


if __name__ == "__main__":
    main()
