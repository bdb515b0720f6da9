"""Training step time of the DreamCell on this CPU, with and without each speed-up.

    python benchmarks/train_step.py --data data/dev300 --steps 20

Variants are run interleaved (round-robin, ``--rounds`` times ``--steps`` steps each)
so that a busy machine slows all of them alike; the figure is the median over rounds
of the mean step time [ms] at batch 32 (data batching included):

* stage 1 ``before``: the predictor unrolled over all five steps for every sample,
  contiguous (NCHW) tensors (the training of the first shipped models);
* stage 1 ``unroll-to-k``: each sample unrolled only to its own future step k;
* stage 1 ``channels-last``: both (the default of ``dreamplan train``);
* stage 2 ``encoder``: two encoder passes (z, z0) per sample, images batched;
* stage 2 ``cached``: latents from :class:`dreamplan.training.train.LatentCache`
  (its one-off build time is printed separately).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from dreamplan.data.shards import Dataset
from dreamplan.language.vocab import Vocabulary
from dreamplan.training import train as T
from dreamplan.training.dreamcell import DreamCell, DreamCellConfig
from dreamplan.training.frames import Frames, Normalisation


def _full_unroll(model, z, g, k):
    """The old unroll: every sample through all H predictor steps."""
    zs, zz = [z], z
    for j in range(model.cfg.horizon):
        zz = model.predictor(zz, g[:, j])
        zs.append(zz)
    st = torch.stack(zs, 1)
    ar = torch.arange(z.shape[0])
    return st[ar, k], st[ar, k + 1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("data/demos"))
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-episodes", type=int, default=300)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    frames = Frames(Dataset(args.data), ("train",), max_episodes=args.max_episodes)
    vocab = Vocabulary.build(c["text"] for m in frames.episodes for c in m["commands"])
    frames.commands(vocab)
    sub = np.arange(0, len(frames), max(1, len(frames) // 2000))
    norm = Normalisation.fit(frames.rgb[sub], frames.depth[sub], frames.joints[sub])
    tc = T.TrainConfig()
    torch.manual_seed(0)
    model = DreamCell(DreamCellConfig(vocab_size=len(vocab), image_size=int(frames.rgb.shape[1])))
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    cache = T.LatentCache(model, frames, norm)
    cache_s = time.perf_counter() - t0
    model.train()

    def stage1(unroll, channels_last):
        def step():
            model.to(memory_format=torch.channels_last if channels_last else torch.contiguous_format)
            b = frames.batch(rng.integers(0, len(frames), tc.batch), norm, rng)
            if channels_last:
                b = T._channels_last(b)
            saved = T._unroll
            T._unroll = unroll
            try:
                loss, _ = T._stage1_loss(model, b, tc)
            finally:
                T._unroll = saved
            opt.zero_grad()
            loss.backward()
            opt.step()
        return step

    def stage2(cached):
        def step():
            model.to(memory_format=torch.contiguous_format)
            idx = rng.integers(0, len(frames), tc.batch)
            if cached:
                b = cache.add_to(frames.batch(idx, norm, rng, images=False, word_dropout=0.1), idx)
            else:
                b = frames.batch(idx, norm, rng, word_dropout=0.1)
            loss, _ = T._stage2_loss(model, b, tc)
            opt.zero_grad()
            loss.backward()
            opt.step()
        return step

    variants = {"stage 1 before": stage1(_full_unroll, False), "stage 1 unroll-to-k": stage1(T._unroll, False),
                "stage 1 channels-last": stage1(T._unroll, True), "stage 2 encoder": stage2(False),
                "stage 2 cached": stage2(True)}
    times: dict[str, list[float]] = {k: [] for k in variants}
    for name, f in variants.items():  # warm-up
        f()
    for _ in range(args.rounds):
        for name, f in variants.items():
            t = time.perf_counter()
            for _ in range(args.steps):
                f()
            times[name].append((time.perf_counter() - t) / args.steps * 1000)
    print(f"{len(frames)} frames; batch {tc.batch}; {args.threads} threads; latent cache built in {cache_s:.1f} s "
          f"({cache_s / len(frames) * 1000:.2f} ms per frame)")
    for name, ts in times.items():
        print(f"{name:24s} {statistics.median(ts):7.1f} ms per step (rounds: {', '.join(f'{t:.0f}' for t in ts)})")


if __name__ == "__main__":
    main()
