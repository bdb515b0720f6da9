"""Training frames and latents kept in scratch files read per batch (issue 31): the same
numbers as in memory, nothing left in the run directory."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dreamplan.training.spill import SpillArray  # noqa: E402


def test_a_spilled_array_reads_back_what_was_written_in_any_order(tmp_path):
    rng = np.random.default_rng(0)
    ref = rng.integers(0, 65535, (50, 6, 6), dtype=np.uint16)
    arr = SpillArray(tmp_path, (6, 6), np.uint16)
    arr.append(ref[:20])
    arr.append(ref[20:])
    assert arr.shape == ref.shape and len(arr) == 50 and arr.nbytes == ref.nbytes
    assert list(tmp_path.iterdir()) == []  # unlinked at once: nothing in the directory
    idx = np.array([[3, 3, 49], [0, 17, 18]])
    for key in (7, -1, slice(5, 25), slice(None, None, 3), idx, np.array([], np.int64), ref[:, 0, 0] > 30000):
        assert np.array_equal(arr[key], ref[key]), key
    assert np.array_equal(np.asarray(arr), ref)
    with pytest.raises(IndexError):
        arr[np.array([50])]
    with pytest.raises(ValueError, match="do not fit"):
        arr.append(np.zeros((1, 5, 6), np.uint16))


def test_spilled_frames_give_the_batches_frames_in_memory_give(tiny_dataset, tmp_path):
    from dreamplan.data.shards import Dataset
    from dreamplan.training.frames import Frames, Normalisation

    opts = dict(horizon=15, end_of_plan=True)
    ds = Dataset(tiny_dataset)
    held = Frames.read(ds, [("train",), ("val",)], **opts)
    spilled = Frames.read(ds, [("train",), ("val",)], **opts, spill=tmp_path)
    assert list(tmp_path.iterdir()) == []
    for a, b in zip(held, spilled):
        assert isinstance(b.rgb, SpillArray) and isinstance(a.rgb, np.ndarray)
        assert np.array_equal(a.rgb, np.asarray(b.rgb)) and np.array_equal(a.depth, np.asarray(b.depth))
    norm = Normalisation.fit(held[0].rgb, held[0].depth, held[0].joints)
    idx = np.random.default_rng(3).integers(0, len(held[0]), 9)
    x, y = (f.batch(idx, norm, np.random.default_rng(1)) for f in (held[0], spilled[0]))
    assert set(x) == set(y) and all(torch.equal(x[k], y[k]) for k in x)


def test_a_team_fills_a_spilled_latent_cache_as_one_process_fills_one_in_memory(tiny_dataset, tmp_path):
    from dreamplan.data.shards import Dataset
    from dreamplan.language.vocab import Vocabulary
    from dreamplan.training.dreamcell import DreamCell, DreamCellConfig
    from dreamplan.training.frames import Frames, Normalisation
    from dreamplan.training.train import LatentCache

    frames = Frames(Dataset(tiny_dataset), ("train",), horizon=15, end_of_plan=True, spill=tmp_path)
    vocab = Vocabulary.build(c["text"] for m in frames.episodes for c in m["commands"])
    norm = Normalisation.fit(frames.rgb, frames.depth, frames.joints)
    torch.manual_seed(0)
    model = DreamCell(DreamCellConfig(vocab_size=len(vocab), image_size=int(frames.rgb.shape[1]), enc_ch=16))
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        alone = LatentCache(model, frames, norm, batch=16)
        team = LatentCache(model, frames, norm, batch=16, workers=2, spill=tmp_path)
    finally:
        torch.set_num_threads(threads)
    assert isinstance(team.z, SpillArray) and len(frames) > 2 * 16
    assert torch.equal(torch.from_numpy(np.asarray(team.z)), alone.z)
    assert torch.equal(torch.from_numpy(np.asarray(team.z0)), alone.z0)
    idx = np.array([0, 5, len(frames) - 1, 5])
    a, b = alone.add_to({}, idx), team.add_to({}, idx)
    assert torch.equal(a["z"], b["z"]) and torch.equal(a["z0"], b["z0"])
