"""Data-parallel training: batch shares, the gradient average, a failing team member."""

from __future__ import annotations

import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dreamplan.errors import DreamplanError  # noqa: E402
from dreamplan.training.frames import Frames, part_rows  # noqa: E402
from dreamplan.training.parallel import Team  # noqa: E402


@pytest.mark.parametrize("n,world", [(32, 2), (32, 3), (5, 2), (4, 4), (3, 5)])
def test_batch_shares_cover_every_row_once(n, world):
    rows = [r for rank in range(world) for r in range(n)[part_rows(n, rank, world)]]
    assert rows == list(range(n))


def test_a_rank_outside_the_team_is_refused():
    with pytest.raises(ValueError, match="rank 2 is not one of 0..1"):
        part_rows(8, 2, 2)


def test_shares_of_a_batch_are_the_whole_batch_and_use_the_same_random_numbers(tiny_dataset):
    """What makes the team's steps the one-process steps: every process builds its rows of
    the same batch (the same futures, commands and word drop-outs) and its sampler ends in
    the same state."""
    from dreamplan.data.shards import Dataset
    from dreamplan.language.vocab import Vocabulary
    from dreamplan.training.frames import Normalisation

    frames = Frames(Dataset(tiny_dataset), ("train",), horizon=15, end_of_plan=True)
    frames.commands(Vocabulary.build(c["text"] for m in frames.episodes for c in m["commands"]))
    norm = Normalisation.fit(frames.rgb, frames.depth, frames.joints)
    idx = np.random.default_rng(1).integers(0, len(frames), 7)
    whole_rng = np.random.default_rng(5)
    whole = frames.batch(idx, norm, whole_rng, word_dropout=0.5)
    shares, states = [], []
    for rank in range(3):
        rng = np.random.default_rng(5)
        shares.append(frames.batch(idx, norm, rng, word_dropout=0.5, part=(rank, 3)))
        states.append(rng.bit_generator.state)
    assert set(shares[0]) == set(whole)
    for key, v in whole.items():
        assert torch.equal(torch.cat([s[key] for s in shares]), v), key
    assert all(s == whole_rng.bit_generator.state for s in states)


def _half_batch_step(team: Team, model, x, y) -> torch.Tensor:
    rows = part_rows(len(x), team.rank, team.world)
    model.zero_grad()
    loss = torch.nn.functional.mse_loss(model(x[rows]), y[rows])
    loss.backward()
    team.average({"loss": loss.item()})
    return model.weight.grad.clone()


def test_team_gradient_is_the_whole_batch_gradient():
    torch.manual_seed(0)
    model = torch.nn.Linear(6, 3)
    x, y = torch.randn(16, 6), torch.randn(16, 3)
    whole = torch.autograd.grad(torch.nn.functional.mse_loss(model(x), y), model.weight)[0]
    with Team(2, list(model.parameters())) as team:
        team.start(lambda rank: _half_batch_step(team, model, x, y))
        averaged = _half_batch_step(team, model, x, y)
        team.join()
    assert torch.allclose(averaged, whole, atol=1e-6)
    assert not torch.allclose(
        averaged, torch.autograd.grad(torch.nn.functional.mse_loss(model(x[:8]), y[:8]), model.weight)[0]
    )  # not just its own half


def test_a_parameter_only_one_share_reaches_gets_the_mean_gradient_in_every_process():
    """A parameter that only some shares use (a head for samples only one share holds),
    which one process on the whole batch would give a gradient, gets the mean gradient
    everywhere, so no process skips its update and the models stay equal; one that no
    share uses stays without a gradient (the optimiser skips it)."""
    torch.manual_seed(0)
    used, rare, unused = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    params = [*used.parameters(), *rare.parameters(), *unused.parameters()]
    x = torch.ones(1, 2)

    def step(team: Team) -> None:
        for p in params:
            p.grad = None
        loss = used(x).sum() + (rare(x).sum() if team.rank == 1 else 0)
        loss.backward()
        team.average({})
        if team.rank == 1 and not torch.equal(rare.weight.grad, torch.full((1, 2), 0.5)):
            raise AssertionError(f"rank 1 got {rare.weight.grad}")

    with Team(2, params) as team:
        team.start(lambda rank: step(team))
        step(team)
        team.join()
    assert torch.equal(rare.weight.grad, torch.full((1, 2), 0.5))  # rank 0 never used it: half of rank 1's
    assert torch.equal(used.weight.grad, torch.ones(1, 2))
    assert unused.weight.grad is None


def _average_beside(work) -> None:
    """Rank 0's first gradient average in a team of two whose rank 1 runs ``work``."""
    model = torch.nn.Linear(2, 1)
    with Team(2, list(model.parameters())) as team:
        team.start(work)
        model(torch.ones(1, 2)).sum().backward()
        team.average({})


def test_a_team_member_that_fails_stops_training_with_its_error():
    def work(rank: int) -> None:
        raise RuntimeError("out of shared memory")

    with pytest.raises(
        DreamplanError,
        match=r"training process 1 of 2 failed:.*out of shared memory "
        r"\(at test_parallel.py:\d+ in work\)",
    ):
        _average_beside(work)


def test_an_end_of_file_of_the_work_itself_is_reported_not_taken_for_rank_0_gone():
    """Only rank 0's pipe closing means "rank 0 is gone"; an EOFError the work raises
    (a truncated file, say) is an error like any other."""

    def work(rank: int) -> None:
        raise EOFError("shard ended early")

    with pytest.raises(DreamplanError, match="training process 1 of 2 failed: EOFError: shard ended early"):
        _average_beside(work)


def test_a_team_member_that_dies_is_named():
    with pytest.raises(DreamplanError, match=r"training process 1 of 2 died \(exit code 3\).*resume"):
        _average_beside(lambda rank: os._exit(3))


def test_one_reading_of_the_shards_gives_each_split_as_reading_it_alone(tiny_dataset):
    """dreamplan train reads the train, validation and test frames in one pass."""
    from dreamplan.data.shards import Dataset

    ds = Dataset(tiny_dataset)
    opts = dict(horizon=15, end_of_plan=True, max_episodes=3)
    together = Frames.read(ds, [("train",), ("val",), ("test",)], **opts)
    for split, f in zip(("train", "val", "test"), together):
        alone = Frames(ds, (split,), **opts)
        assert [m["seed"] for m in f.episodes] == [m["seed"] for m in alone.episodes]
        for name in (
            "rgb",
            "depth",
            "joints",
            "step",
            "next_subgoals",
            "next_goals",
            "blocks",
            "keys",
            "first",
            "episode",
            "camera",
            "roles",
        ):
            assert np.array_equal(getattr(f, name), getattr(alone, name)), (split, name)
    assert len(together[0].episodes) == 3  # the cap applies to each split


def test_a_split_without_episodes_is_named(tiny_dataset):
    from dreamplan.data.shards import Dataset

    with pytest.raises(DreamplanError, match="no successful episode of the nosuch split"):
        Frames(Dataset(tiny_dataset), ("nosuch",))


def _cache_inputs(tiny_dataset):
    """(a small model, the tiny dataset's training frames, their normalisation)."""
    from dreamplan.data.shards import Dataset
    from dreamplan.language.vocab import Vocabulary
    from dreamplan.training.dreamcell import DreamCell, DreamCellConfig
    from dreamplan.training.frames import Normalisation

    frames = Frames(Dataset(tiny_dataset), ("train",), horizon=15, end_of_plan=True)
    vocab = Vocabulary.build(c["text"] for m in frames.episodes for c in m["commands"])
    norm = Normalisation.fit(frames.rgb, frames.depth, frames.joints)
    torch.manual_seed(0)
    model = DreamCell(DreamCellConfig(vocab_size=len(vocab), image_size=int(frames.rgb.shape[1]), enc_ch=16))
    return model, frames, norm


def test_a_team_builds_the_latent_cache_one_process_builds(tiny_dataset):
    """Stage 2's latent cache shared out among two processes: every frame's latent (and
    every episode's first one) as one one-thread process computes it, none left unset."""
    from dreamplan.training.train import LatentCache

    model, frames, norm = _cache_inputs(tiny_dataset)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        alone = LatentCache(model, frames, norm, batch=16)
        torch.set_num_threads(2)
        team = LatentCache(model, frames, norm, batch=16, workers=2)  # batches 0, 2, .. here; 1, 3, .. forked
        assert torch.get_num_threads() == 2  # the caller's setting is given back
    finally:
        torch.set_num_threads(threads)
    assert len(frames) > 2 * 16 and team.z.is_shared()
    assert torch.equal(team.z, alone.z) and torch.equal(team.z0, alone.z0)
    assert team.z.abs().amax(dim=(1, 2, 3)).min() > 0  # no frame left as allocated


def test_a_latent_cache_too_big_for_shared_memory_is_built_in_one_process(tiny_dataset, monkeypatch, capsys):
    """A small /dev/shm (a container's) does not stop stage 2: the cache is built by one
    process, and the run says why."""
    import shutil

    from dreamplan.training import train as T

    model, frames, norm = _cache_inputs(tiny_dataset)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: shutil._ntuple_diskusage(64 << 20, 64 << 20, 1 << 20))
    cache = T.LatentCache(model, frames, norm, batch=16, workers=2)
    assert not cache.z.is_shared() and cache.z.abs().amax(dim=(1, 2, 3)).min() > 0
    assert "does not fit in /dev/shm" in capsys.readouterr().err
