"""Shared fixtures. Tests are hermetic: scenes are built from seeds or inline MJCF."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

#: the shipped capsule-arm model of this checkout: read it, never change it (copy it: shipped_model_copy)
SHIPPED_MODEL = Path(__file__).resolve().parents[1] / "models" / "dreamcell"


@pytest.fixture
def shipped_model_copy(tmp_path) -> Path:
    """A fresh copy of the shipped capsule-arm model (``tmp_path/model``), to edit or tamper with."""
    dst = tmp_path / "model"
    shutil.copytree(SHIPPED_MODEL, dst)
    return dst


@pytest.fixture
def cli():
    """Invoke the dreamplan CLI in-process; returns a function(args) -> Result."""
    from typer.testing import CliRunner

    from dreamplan.cli import app

    runner = CliRunner()

    def invoke(*args: str):
        return runner.invoke(app, list(args))

    return invoke


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """12 noise-free episodes (seeds 100-111: test 100, 110; val 101, 111)."""
    from dreamplan.execution.collect import CollectConfig, collect

    out = tmp_path_factory.mktemp("tiny") / "data"
    collect(CollectConfig(episodes=12, seed=100, noise=0.0, shard_size=4), out, workers=1)
    return out


TINY_TRAIN = dict(
    batch=4,
    epoch_samples=16,
    stage1_epochs=2,
    stage2_epochs=1,
    stage3_epochs=1,
    val_frames=16,
    model=dict(enc_ch=16, dec_hidden=32, lang_hidden=32, embed=16, actor_hidden=32),
)


@pytest.fixture(scope="session")
def tiny_run(tiny_dataset, tmp_path_factory):
    pytest.importorskip("torch")
    from dreamplan.training.train import TrainConfig, train

    out = tmp_path_factory.mktemp("run") / "run"
    train(tiny_dataset, out, TrainConfig(**TINY_TRAIN))
    return out


@pytest.fixture(scope="session")
def tiny_model(tiny_run, tmp_path_factory):
    from dreamplan.training.export import export_run

    out = tmp_path_factory.mktemp("model") / "tiny"
    export_run(tiny_run, out)
    return out
