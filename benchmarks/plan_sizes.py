"""Plan latency of narrower DreamCells (random weights, never trained): how much of
issue 31's 3 ms plan a smaller network would buy, before any retraining.

    python benchmarks/plan_sizes.py                 # every size below
    python benchmarks/plan_sizes.py default smaller

Each size is exported as ``dreamplan export`` exports a trained model (the encoder,
plan and images graphs of ``dreamplan.training.export``), then timed in onnxruntime
as the planner runs it (two intra-op threads, no spinning): the median wall and CPU
time [ms] of 100 plans at batch 1 (encoder + plan graph), and of 100 with the
imagined images, the two kinds interleaved. Needs torch (the export). Writes the
graphs into a temporary directory.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SIZES", "main", "time_size"]

#: DreamCellConfig overrides per size (the shipped models are "default")
SIZES: dict[str, dict[str, int]] = {
    "default": {},
    "z24": {"z_ch": 24},
    "small": {"z_ch": 24, "pred_ch": 24, "bottleneck": 12, "actor_ch": 24},
    "smaller": {"z_ch": 16, "pred_ch": 16, "bottleneck": 8, "actor_ch": 16, "enc_ch": 48},
}


def time_size(overrides: dict[str, int], out: Path, repeats: int = 100) -> dict[str, Any]:
    """Median wall and CPU ms of a plan, and of a plan with images, for a DreamCell with
    ``overrides`` (graphs written into ``out``)."""
    import onnxruntime as ort
    import torch

    from dreamplan.training import export
    from dreamplan.training.dreamcell import DreamCell, DreamCellConfig

    torch.manual_seed(0)
    model = DreamCell(DreamCellConfig(vocab_size=120, **overrides)).eval()
    specs = export._specs(model)
    for name in ("encoder", "plan", "images"):
        module, inputs, outputs, axes = specs[name]
        export._export_graph(module, inputs, outputs, out / f"{name}.onnx", axes)
    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.intra_op_num_threads, opts.inter_op_num_threads = 2, 1
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.log_severity_level = 3
    sessions = {
        n: ort.InferenceSession(str(out / f"{n}.onnx"), opts, providers=["CPUExecutionProvider"])
        for n in ("encoder", "plan", "images")
    }
    rng = np.random.default_rng(0)
    obs = {
        "obs0": rng.normal(size=(1, 4, 96, 96)).astype(np.float32),
        "obst": rng.normal(size=(1, 4, 96, 96)).astype(np.float32),
        "joints": rng.normal(size=(1, 8)).astype(np.float32),
    }
    camera = specs["plan"][1]["camera"][:1].numpy()
    tokens = np.array([[5, 9, 7, 12, 3]], dtype=np.int64)
    g = np.zeros((1, 15), np.float32)
    g[0, [0, 5, 14]] = 1

    def plan(images: bool) -> None:
        z = sessions["encoder"].run(None, obs)[0]
        states = sessions["plan"].run(None, {"tokens": tokens, "z": z, "camera": camera})[3]
        if images:
            sessions["images"].run(None, {"states": states, "g": g, "camera": camera})

    times: dict[str, list[tuple[float, float]]] = {"plan": [], "plan+images": []}
    for _ in range(repeats):
        for kind, images in (("plan", False), ("plan+images", True)):
            wall, cpu = time.perf_counter(), time.process_time()
            plan(images)
            times[kind].append(((time.perf_counter() - wall) * 1000, (time.process_time() - cpu) * 1000))
    result: dict[str, Any] = {
        kind: {
            "wall_ms": round(statistics.median(w for w, _ in v), 2),
            "cpu_ms": round(statistics.median(c for _, c in v), 2),
        }
        for kind, v in times.items()
    }
    result["parameters"] = sum(p.numel() for p in model.parameters())
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sizes", nargs="*", help=f"of {', '.join(SIZES)} (default: all)")
    ap.add_argument("--repeats", type=int, default=100)
    args = ap.parse_args()
    unknown = [n for n in args.sizes if n not in SIZES]
    if unknown:
        ap.error(f"unknown size {', '.join(unknown)}: choose from {', '.join(SIZES)}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.sizes or list(SIZES):
            out = Path(tmp) / name
            out.mkdir()
            print(name, SIZES[name], time_size(SIZES[name], out, args.repeats), flush=True)


if __name__ == "__main__":
    main()
