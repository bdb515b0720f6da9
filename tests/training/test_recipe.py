"""The 30-minute recipe's savings change what is computed, never what a step sees:
stage 2's latent cache holds only the frames stage 2 draws, with the latents a cache of
every frame holds, and the test split's "every frame" figures come from a fixed sample."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")


def test_stage_two_draws_are_fixed_by_the_seed_before_stage_two_starts():
    from dreamplan.training.train import TrainConfig, stage2_frames

    tc = TrainConfig(stage2_epochs=3, epoch_samples=64, batch=8)
    a, b = stage2_frames(tc, 1000), stage2_frames(tc, 1000)
    assert a.shape == (3, 8, 8) and np.array_equal(a, b) and a.min() >= 0 and a.max() < 1000
    assert not np.array_equal(a, stage2_frames(TrainConfig(seed=1, stage2_epochs=3, epoch_samples=64, batch=8), 1000))


def test_a_cache_of_the_drawn_frames_gives_the_latents_a_cache_of_every_frame_gives(tiny_dataset, tmp_path):
    from dreamplan.data.shards import Dataset
    from dreamplan.language.vocab import Vocabulary
    from dreamplan.training.dreamcell import DreamCell, DreamCellConfig
    from dreamplan.training.frames import Frames, Normalisation
    from dreamplan.training.train import LatentCache

    frames = Frames(Dataset(tiny_dataset), ("train",), horizon=15, end_of_plan=True)
    vocab = Vocabulary.build(c["text"] for m in frames.episodes for c in m["commands"])
    norm = Normalisation.fit(frames.rgb, frames.depth, frames.joints)
    torch.manual_seed(0)
    model = DreamCell(DreamCellConfig(vocab_size=len(vocab), image_size=int(frames.rgb.shape[1]), enc_ch=16))
    drawn = np.random.default_rng(0).integers(0, len(frames), (2, 5))  # repeats, unsorted, as stage 2 draws
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        every = LatentCache(model, frames, norm, batch=16)
        some = LatentCache(model, frames, norm, batch=16, only=drawn)
        spilled = LatentCache(model, frames, norm, batch=16, workers=2, spill=tmp_path, only=drawn)
    finally:
        torch.set_num_threads(threads)
    assert len(some.z) == len(np.unique(drawn)) < len(frames)
    for cache in (some, spilled):  # the same frames' latents (batched otherwise: float16 rounding apart)
        a, b = every.add_to({}, drawn[1]), cache.add_to({}, drawn[1])
        assert torch.allclose(a["z"], b["z"], rtol=2e-3, atol=2e-3) and torch.equal(a["z0"], b["z0"])
        assert not torch.allclose(a["z"], every.add_to({}, drawn[0])["z"], rtol=2e-3, atol=2e-3)
    undrawn = np.setdiff1d(np.arange(len(frames)), drawn)[:1]
    with pytest.raises(ValueError, match="no cached latent"):
        some.add_to({}, undrawn)


def test_the_every_frame_figures_of_the_test_split_come_from_a_fixed_sample(tiny_dataset):
    from dreamplan.data.shards import Dataset
    from dreamplan.language.vocab import Vocabulary
    from dreamplan.training.dreamcell import DreamCell, DreamCellConfig
    from dreamplan.training.frames import Frames, Normalisation
    from dreamplan.training.train import test_metrics

    frames = Frames(Dataset(tiny_dataset), ("train",), horizon=15, end_of_plan=True)
    vocab = Vocabulary.build(c["text"] for m in frames.episodes for c in m["commands"])
    frames.commands(vocab)
    norm = Normalisation.fit(frames.rgb, frames.depth, frames.joints)
    torch.manual_seed(0)
    model = DreamCell(DreamCellConfig(vocab_size=len(vocab), image_size=int(frames.rgb.shape[1]), enc_ch=16))
    n = len(frames) // 2
    part, again, whole = (test_metrics(model, frames, norm, at_most=m) for m in (n, n, None))
    assert part["test_frames_every_frame"] == n and whole["test_frames_every_frame"] == len(frames)
    assert part == again  # the same sample every time
    count = lambda m: sum(v["n"] for v in m["actor_error_true_subgoals"].values())  # noqa: E731
    assert count(part) < count(whole)
    # the step starts are all of them either way
    assert part["actor_error_true_subgoals_step_start"] == whole["actor_error_true_subgoals_step_start"]


def test_stage_three_draws_only_frames_whose_latents_stage_two_holds():
    from dreamplan.training.train import TrainConfig, stage2_frames, stage3_frames

    tc = TrainConfig(stage2_epochs=2, stage3_epochs=3, epoch_samples=64, batch=8)
    three = stage3_frames(tc, 1000)
    assert three.shape == (3, 8, 8) and np.array_equal(three, stage3_frames(tc, 1000))
    assert np.isin(three, stage2_frames(tc, 1000)).all()
    alone = stage3_frames(TrainConfig(stage2_epochs=0, stage3_epochs=3, epoch_samples=64, batch=8), 1000)
    assert alone.shape == (3, 8, 8) and alone.max() < 1000 and len(np.unique(alone)) > 100  # every frame then


def test_stage_three_trains_the_block_pose_head_and_the_actor_and_nothing_else(tiny_dataset, tmp_path):
    """The same run with and without stage 3: every other weight bitwise the same, the
    two heads changed; stage 3's epoch logged with the actor's validation error."""
    import json

    from dreamplan.training.train import STAGE3_PREFIXES, TrainConfig, load_run, train

    from conftest import TINY_TRAIN

    runs = {}
    for n in (0, 1):
        out = tmp_path / f"stage3-{n}"
        train(tiny_dataset, out, TrainConfig(**{**TINY_TRAIN, "threads": 1, "workers": 1, "stage3_epochs": n}))
        runs[n] = load_run(out)[0].state_dict()
    changed = {name for name, p in runs[0].items() if not torch.equal(p, runs[1][name])}
    assert changed and all(name.startswith(STAGE3_PREFIXES) for name in changed)
    assert any(name.startswith("keypoints.") for name in changed) and any(name.startswith("actor.") for name in changed)
    last = json.loads((tmp_path / "stage3-1" / "log.jsonl").read_text().splitlines()[-1])
    assert last["stage"] == 3 and set(last["val_actor_cm"]) and {"actor", "pose"} <= set(last["losses"])
