"""Collection throughput: successful demonstrations per minute.

    python benchmarks/collect.py --episodes 200 --workers 2
    python benchmarks/collect.py --episodes 200 --workers 2 --backend ray
    python benchmarks/collect.py --episodes 200 --backend ray --address HEAD:6379

Collects into a temporary directory (removed afterwards) with the default settings
of ``dreamplan collect`` and prints episodes and successful demonstrations per
minute, frames per episode and bytes per episode on disk. With ``--backend ray``
the (local, ``num_cpus=--workers``) Ray is started first and its start-up time is
printed separately: the rates are those of the collection itself; ``total_wall_s``
includes the start-up.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=5100, help="first scene seed (default: beyond the shipped dataset)")
    ap.add_argument("--backend", default="local", help="local (default) or ray")
    ap.add_argument("--address", default=None, help="Ray cluster to join (ray only; default: a local Ray)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    from dreamplan.backends import open_backend
    from dreamplan.execution.collect import CollectConfig, collect

    backend = open_backend(a.backend, workers=a.workers, address=a.address)
    t_start = time.perf_counter()
    if a.backend == "ray":
        list(backend.map(abs, [0]))  # starts (or joins) Ray: timed on its own
    start = time.perf_counter() - t_start
    with backend, tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "d"
        t0 = time.perf_counter()
        man = collect(CollectConfig(episodes=a.episodes, seed=a.seed), out, workers=a.workers, backend=backend)
        wall = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in out.iterdir())
    c = man["counts"]
    res = {
        "backend": a.backend,
        "episodes": c["episodes"],
        "successes": c["successes"],
        "workers": a.workers,
        "startup_s": round(start, 1),
        "wall_s": round(wall, 1),
        "total_wall_s": round(start + wall, 1),
        "episodes_per_min": round(60 * c["episodes"] / wall, 1),
        "successful_demos_per_min": round(60 * c["successes"] / wall, 1),
        "frames_per_episode": round(c["frames"] / c["episodes"], 1),
        "mb_per_episode": round(size / c["episodes"] / 1e6, 3),
    }
    if a.json:
        json.dump(res, sys.stdout, indent=2)
        print()
    else:
        print(
            f"{a.backend}: {res['episodes']} episodes in {res['wall_s']} s with {a.workers} workers "
            f"(+ {res['startup_s']} s start-up): "
            f"{res['episodes_per_min']} episodes/min, "
            f"{res['successful_demos_per_min']} successful demonstrations/min "
            f"({res['successes']} successes); {res['frames_per_episode']} frames and {res['mb_per_episode']} MB "
            "per episode"
        )


if __name__ == "__main__":
    main()
