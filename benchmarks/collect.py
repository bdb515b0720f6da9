"""Collection throughput: successful demonstrations per minute.

    python benchmarks/collect.py --episodes 200 --workers 2

Collects into a temporary directory (removed afterwards) with the default settings
of ``dreamplan collect`` and prints episodes and successful demonstrations per
minute, frames per episode and bytes per episode on disk.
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
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    from dreamplan.data.collect import CollectConfig, collect

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "d"
        t0 = time.perf_counter()
        man = collect(CollectConfig(episodes=a.episodes, seed=a.seed), out, workers=a.workers)
        wall = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in out.iterdir())
    c = man["counts"]
    res = {"episodes": c["episodes"], "successes": c["successes"], "workers": a.workers, "wall_s": round(wall, 1),
           "episodes_per_min": round(60 * c["episodes"] / wall, 1),
           "successful_demos_per_min": round(60 * c["successes"] / wall, 1),
           "frames_per_episode": round(c["frames"] / c["episodes"], 1),
           "mb_per_episode": round(size / c["episodes"] / 1e6, 3)}
    if a.json:
        json.dump(res, sys.stdout, indent=2)
        print()
    else:
        print(f"{res['episodes']} episodes in {res['wall_s']} s with {a.workers} workers: "
              f"{res['episodes_per_min']} episodes/min, {res['successful_demos_per_min']} successful demonstrations/min "
              f"({res['successes']} successes); {res['frames_per_episode']} frames and {res['mb_per_episode']} MB "
              "per episode")


if __name__ == "__main__":
    main()
