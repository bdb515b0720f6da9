"""Training step time of the DreamCell on this CPU, with and without each speed-up.

    python benchmarks/train_step.py --data data/dev300 --steps 20
    python benchmarks/train_step.py --data data/dev-demos --data data/dev-seq --profile

``--data`` may be given several times (single placements and sequences together, as
``dreamplan train`` takes them; frames as training windows them: the model's horizon,
the end of the plan marked, sequence frames strided). ``--profile``: instead of the
variants, where a stage-1 step of the default variant spends its time (torch's
profiler over ``--steps`` steps: forward / backward / optimiser split, the operators
with the most self time, and each convolution's share with its input shape).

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

The allocator is set as ``dreamplan train`` sets it (``--mapped-allocations``: as it
was before 2026-12-21, every allocation above 128 KB mapped anew from the kernel).

``--compare-workers``: instead, a stage-1 and a stage-2 step (the defaults above) in
one process with ``--threads`` threads against a team of ``--workers`` processes of
one thread each (:class:`dreamplan.training.parallel.Team`, each on its share of the
batch, gradients averaged), in turns; the figure is the wall time per step of the
whole batch. Before them, the latent cache's build both ways (ms per frame), and
whether the team's cache equals one one-thread process's bit for bit.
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


def _profile(model, frames, norm, opt, rng, tc, steps: int) -> None:
    """Where a stage-1 step (channels-last, unrolled to each sample's k) spends its time."""
    from collections import defaultdict

    from torch.profiler import ProfilerActivity, profile

    model.to(memory_format=torch.channels_last)
    model.train()
    split = defaultdict(float)

    def step() -> None:
        t = [time.perf_counter()]
        b = T._channels_last(frames.batch(rng.integers(0, len(frames), tc.batch), norm, rng, word_dropout=0.1))
        t.append(time.perf_counter())
        loss, _ = T._stage1_loss(model, b, tc)
        t.append(time.perf_counter())
        opt.zero_grad()
        loss.backward()
        t.append(time.perf_counter())
        opt.step()
        t.append(time.perf_counter())
        for name, a, z in zip(("batch", "forward", "backward", "optimiser"), t, t[1:]):
            split[name] += (z - a) * 1000

    for _ in range(3):
        step()
    split.clear()
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for _ in range(steps):
            step()
    total = sum(split.values())
    print(
        f"{len(frames)} frames; stage-1 step {total / steps:.1f} ms (under the profiler): "
        + ", ".join(f"{k} {v / total * 100:.0f} %" for k, v in split.items())
    )
    ops = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    cpu = sum(e.self_cpu_time_total for e in ops)
    print(
        "operators by self time: " + ", ".join(f"{e.key} {e.self_cpu_time_total / cpu * 100:.1f} %" for e in ops[:10])
    )
    conv = sorted(
        (
            e
            for e in prof.key_averages(group_by_input_shape=True)
            if e.key
            in (
                "aten::convolution_backward",
                "aten::mkldnn_convolution",
                "aten::_slow_conv2d_forward",
                "aten::_slow_conv2d_backward",
            )
        ),
        key=lambda e: -e.self_cpu_time_total,
    )
    share = sum(e.self_cpu_time_total for e in conv) / cpu * 100
    print(
        f"convolutions, forward and backward: {share:.0f} % of the self time; the largest (input shape, weight shape):"
    )
    for e in conv[:8]:
        shapes = e.input_shapes[1:3] if e.key.endswith("backward") else e.input_shapes[:2]  # (input, weight)
        print(f"  {e.key:30s} {e.self_cpu_time_total / cpu * 100:5.1f} %  {shapes}")


def _compare_workers(model, frames, norm, rng, tc, args) -> None:
    """Stage-1 and stage-2 steps: one process of ``args.threads`` threads against a team
    of ``args.workers`` one-thread processes, in turns (``args.rounds`` x ``args.steps``)."""
    from dreamplan.training.parallel import Team

    model.to(memory_format=torch.channels_last)
    builds: dict[int, list[float]] = {1: [], args.workers: []}  # (--compare-workers needs --workers 2 or more)
    for _ in range(args.rounds):  # the latent cache's build, in turns
        for world in builds:
            torch.set_num_threads(args.threads if world == 1 else 1)
            t = time.perf_counter()
            cache = T.LatentCache(model, frames, norm, workers=world)
            builds[world].append((time.perf_counter() - t) / len(frames) * 1000)
    torch.set_num_threads(1)
    alone = T.LatentCache(model, frames, norm)
    same = torch.equal(cache.z, alone.z) and (cache.z0 is None or torch.equal(cache.z0, alone.z0))  # z and z0
    print(
        f"latent cache build: 1 process x {args.threads} threads {statistics.median(builds[1]):.3f} ms per frame, "
        f"{args.workers} processes x 1 thread {statistics.median(builds[args.workers]):.3f} ms per frame "
        f"(median of {args.rounds}); the team's cache {'equals' if same else 'DIFFERS from'} one one-thread "
        "process's"
    )
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    params = list(model.parameters())

    def steps(team: Team, stage: int) -> None:
        part = None if team.world == 1 else (team.rank, team.world)
        for _ in range(args.steps):
            b = T.step_batch(frames, norm, rng, rng.integers(0, len(frames), tc.batch), tc, stage, cache, part)
            loss, parts = (T._stage1_loss if stage == 1 else T._stage2_loss)(model, b, tc)
            opt.zero_grad()
            loss.backward()
            team.average(parts)
            opt.step()

    def run(world: int, stage: int) -> float:
        for name, p in model.named_parameters():  # stage 2 trains on a frozen stage 1, as in train
            p.requires_grad_(stage == 1 or name.startswith(T.STAGE2_PREFIXES))
        t = time.perf_counter()
        torch.set_num_threads(args.threads if world == 1 else 1)
        with Team(world, params) as team:
            team.start(lambda rank: steps(team, stage))
            steps(team, stage)
            team.join()
        return (time.perf_counter() - t) / args.steps * 1000

    names = {(1, s): f"stage {s}, 1 process x {args.threads} threads" for s in (1, 2)}
    names.update({(args.workers, s): f"stage {s}, {args.workers} processes x 1 thread" for s in (1, 2)})
    times: dict[tuple[int, int], list[float]] = {k: [] for k in names}
    for key in names:  # warm-up
        run(*key)
    for _ in range(args.rounds):
        for key in names:
            times[key].append(run(*key))
    print(f"{len(frames)} frames; batch {tc.batch}; {args.rounds} rounds of {args.steps} steps, in turns")
    for key, ts in times.items():
        print(
            f"{names[key]:36s} {statistics.median(ts):7.1f} ms per step (rounds: {', '.join(f'{t:.0f}' for t in ts)})"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--data", type=Path, action="append", default=None, help="dataset directory (repeatable; default data/demos)"
    )
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-episodes", type=int, default=300, help="per dataset")
    ap.add_argument("--profile", action="store_true", help="profile the default stage-1 step instead")
    ap.add_argument(
        "--compare-workers",
        action="store_true",
        help="one process of --threads threads against a team of --workers one-thread processes",
    )
    ap.add_argument("--workers", type=int, default=2, help="team size for --compare-workers")
    ap.add_argument(
        "--mapped-allocations",
        action="store_true",
        help="keep the loading allocator for the steps (every allocation above 128 KB mapped anew, "
        "as dreamplan train did before 2026-12-21)",
    )
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    probe = DreamCellConfig(vocab_size=2)
    T._allocator_for_loading()  # the allocator as dreamplan train sets it
    frames = Frames(
        [Dataset(d) for d in (args.data or [Path("data/demos")])],
        ("train",),
        max_episodes=args.max_episodes,
        horizon=probe.horizon,
        end_of_plan=probe.end_of_plan,
        sequence_stride=T.TrainConfig().sequence_stride,
    )
    if not args.mapped_allocations:
        T._allocator_for_steps()
    vocab = Vocabulary.build(c["text"] for m in frames.episodes for c in m["commands"])
    frames.commands(vocab)
    sub = np.arange(0, len(frames), max(1, len(frames) // 2000))
    norm = Normalisation.fit(frames.rgb[sub], frames.depth[sub], frames.joints[sub])
    tc = T.TrainConfig()
    torch.manual_seed(0)
    model = DreamCell(DreamCellConfig(vocab_size=len(vocab), image_size=int(frames.rgb.shape[1])))
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    rng = np.random.default_rng(0)
    if args.profile:
        _profile(model, frames, norm, opt, rng, T.TrainConfig(), args.steps)
        return
    if args.compare_workers:
        if args.workers < 2:
            ap.error("--compare-workers needs --workers 2 or more")
        _compare_workers(model, frames, norm, rng, tc, args)
        return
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

    variants = {
        "stage 1 before": stage1(_full_unroll, False),
        "stage 1 unroll-to-k": stage1(T._unroll, False),
        "stage 1 channels-last": stage1(T._unroll, True),
        "stage 2 encoder": stage2(False),
        "stage 2 cached": stage2(True),
    }
    times: dict[str, list[float]] = {k: [] for k in variants}
    for name, f in variants.items():  # warm-up
        f()
    for _ in range(args.rounds):
        for name, f in variants.items():
            t = time.perf_counter()
            for _ in range(args.steps):
                f()
            times[name].append((time.perf_counter() - t) / args.steps * 1000)
    print(
        f"{len(frames)} frames; batch {tc.batch}; {args.threads} threads; latent cache built in {cache_s:.1f} s "
        f"({cache_s / len(frames) * 1000:.2f} ms per frame)"
    )
    for name, ts in times.items():
        print(f"{name:24s} {statistics.median(ts):7.1f} ms per step (rounds: {', '.join(f'{t:.0f}' for t in ts)})")


if __name__ == "__main__":
    main()
