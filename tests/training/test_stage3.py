"""Stage 3 (``--stage3-epochs``): the block-pose head, the actor and the predictor refined
on stage 2's cached latents, everything else left as stages 1 and 2 trained it."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import TINY_TRAIN  # noqa: E402


def test_stage_three_draws_are_fixed_by_the_seed():
    from dreamplan.training.train import TrainConfig, stage3_frames

    tc = TrainConfig(stage3_epochs=3, epoch_samples=64, batch=8)
    a = stage3_frames(tc, 1000)
    assert a.shape == (3, 8, 8) and np.array_equal(a, stage3_frames(tc, 1000)) and 0 <= a.min() and a.max() < 1000
    assert not np.array_equal(a, stage3_frames(TrainConfig(seed=1, stage3_epochs=3, epoch_samples=64, batch=8), 1000))
    assert stage3_frames(TrainConfig(), 1000).shape[0] == 0  # none by default


def test_stage_three_trains_the_block_pose_head_the_actor_and_the_predictor_alone(tiny_dataset, tmp_path):
    """The same run with and without stage 3: every other weight (encoder, decoder,
    language, subgoal decoder) bitwise the same, those three changed; stage 3's epoch
    logged with the actor's validation error."""
    from dreamplan.training.train import STAGE3_PREFIXES, TrainConfig, load_run, train

    weights = {}
    for n in (0, 1):
        out = tmp_path / f"stage3-{n}"
        train(tiny_dataset, out, TrainConfig(**{**TINY_TRAIN, "threads": 1, "workers": 1, "stage3_epochs": n}))
        weights[n] = load_run(out)[0].state_dict()
    changed = {name for name, p in weights[0].items() if not torch.equal(p, weights[1][name])}
    assert changed and all(name.startswith(STAGE3_PREFIXES) for name in changed)
    assert {name.split(".")[0] for name in changed} == {"keypoints", "actor", "predictor"}
    last = json.loads((tmp_path / "stage3-1" / "log.jsonl").read_text().splitlines()[-1])
    assert last["stage"] == 3 and last["val_actor_cm"] and {"actor", "pose"} <= set(last["losses"])


def test_a_run_made_before_stage_three_resumes_without_it(tiny_dataset, tmp_path):
    """run.json without the setting (written before it existed) is a run without stage 3:
    resumed by the default command, refused (naming the setting) with stage 3 asked for."""
    from dreamplan.errors import DreamplanError
    from dreamplan.training.train import TrainConfig, train

    out = tmp_path / "old"
    tc = {**TINY_TRAIN, "threads": 1, "workers": 1, "stage3_epochs": 0}
    train(tiny_dataset, out, TrainConfig(**tc))
    info = json.loads((out / "run.json").read_text())
    del info["train_config"]["stage3_epochs"]
    (out / "run.json").write_text(json.dumps(info))
    (out / "metrics.json").unlink()
    with pytest.raises(DreamplanError, match=r"stage3_epochs=0 \(now 2\)"):
        train(tiny_dataset, out, TrainConfig(**{**tc, "stage3_epochs": 2}))
    assert train(tiny_dataset, out, TrainConfig(**tc))["split"] == "test"
