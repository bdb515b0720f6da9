"""How long ``dreamplan train`` takes to read its frames: each split on its own
(train, validation, test: three readings of every shard, as before 2026-12-21) against
one reading for all three (:meth:`dreamplan.training.frames.Frames.read`, the next
shard decoded in a thread meanwhile).

    python benchmarks/load_frames.py --data data/demos --data data/sequences
    python benchmarks/load_frames.py --data data/demos --resident            # images held in memory
    python benchmarks/load_frames.py --data data/demos --resident --spill /tmp   # images in a scratch file

The two ways run one after the other (the separate readings first) in one process,
with the allocator as ``dreamplan train`` sets it for loading; each prints its wall
time [s] and the frames it read. ``--resident``: one reading of all three splits
only, then the process's peak resident memory (``ru_maxrss``) and its growth per
frame read, with the images held in memory or (``--spill DIR``) in scratch files in
DIR, as ``dreamplan train`` keeps them (:mod:`dreamplan.training.spill`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from dreamplan.data.shards import Dataset
from dreamplan.training import train as T
from dreamplan.training.dreamcell import DreamCellConfig
from dreamplan.training.frames import Frames

SPLITS = ("train", "val", "test")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, action="append", required=True, help="dataset directory (repeatable)")
    ap.add_argument("--resident", action="store_true", help="peak resident memory of one reading")
    ap.add_argument("--spill", type=Path, default=None, help="with --resident: keep the images in DIR")
    args = ap.parse_args()
    probe = DreamCellConfig(vocab_size=2)
    opts = dict(horizon=probe.horizon, end_of_plan=probe.end_of_plan, sequence_stride=T.TrainConfig().sequence_stride)
    datasets = [Dataset(d) for d in args.data]
    T._allocator_for_loading()
    if args.resident:
        import resource

        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t = time.perf_counter()
        frames = Frames.read(datasets, [(s,) for s in SPLITS], **opts, spill=args.spill)
        T._allocator_for_steps()
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        n = sum(len(f) for f in frames)
        where = f"images in scratch files in {args.spill}" if args.spill else "images in memory"
        print(
            f"one reading, {where}: {time.perf_counter() - t:.1f} s, {n} frames; peak resident "
            f"{peak / 1024:.0f} MB ({before / 1024:.0f} MB before reading), {(peak - before) / n:.1f} KB per frame"
        )
        return
    t = time.perf_counter()
    sizes = [len(Frames(datasets, (s,), **opts)) for s in SPLITS]
    print(f"each split on its own: {time.perf_counter() - t:.1f} s ({', '.join(map(str, sizes))} frames)")
    t = time.perf_counter()
    sizes = [len(f) for f in Frames.read(datasets, [(s,) for s in SPLITS], **opts)]
    print(f"one reading for all:   {time.perf_counter() - t:.1f} s ({', '.join(map(str, sizes))} frames)")


if __name__ == "__main__":
    main()
