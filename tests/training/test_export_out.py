"""Where ``dreamplan export`` may write: a new or empty directory, or (with ``--force``)
a dreamplan model directory it replaces. A dataset, a run, a user's files or anything
that is not a directory is refused, naming what would be lost, and left as it was."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from dreamplan.errors import DreamplanError
from dreamplan.planner.planner import default_model_dir
from dreamplan.training.export import claim_model_dir


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _model_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "model"
    shutil.copytree(default_model_dir(), dst)
    return dst


def test_a_new_or_empty_directory_is_made_and_replaces_nothing(tmp_path):
    assert claim_model_dir(tmp_path / "a" / "b") == [] and (tmp_path / "a" / "b").is_dir()
    (tmp_path / "empty").mkdir()
    assert claim_model_dir(tmp_path / "empty") == []


def test_a_model_directory_is_replaced_only_with_force(tmp_path):
    model = _model_copy(tmp_path)
    with pytest.raises(DreamplanError, match="--force"):
        claim_model_dir(model)
    listed = json.loads((model / "manifest.json").read_text())["files"]
    assert sorted(claim_model_dir(model, force=True)) == sorted(listed)


def test_a_dataset_is_not_replaced_even_with_force(tmp_path):
    data = tmp_path / "ds"
    data.mkdir()
    (data / "manifest.json").write_text(json.dumps({"format": "dreamplan.dataset/1", "episodes": 2}))
    (data / "shard-00000.npz").write_bytes(b"frames")
    before = _tree(data)
    with pytest.raises(DreamplanError, match="not a dreamplan model directory") as e:
        claim_model_dir(data, force=True)
    assert "shard-00000.npz" in str(e.value)
    assert _tree(data) == before


def test_a_users_manifest_is_not_replaced(tmp_path):
    app = tmp_path / "app"
    app.mkdir()
    (app / "manifest.json").write_text('{"name": "my-web-app"}')
    with pytest.raises(DreamplanError, match="not a dreamplan model directory"):
        claim_model_dir(app, force=True)
    assert (app / "manifest.json").read_text() == '{"name": "my-web-app"}'


def test_a_users_file_beside_a_model_is_named_and_kept(tmp_path):
    model = _model_copy(tmp_path)
    (model / "notes.md").write_text("my notes")
    before = _tree(model)
    with pytest.raises(DreamplanError, match="'notes.md'"):
        claim_model_dir(model, force=True)
    assert _tree(model) == before


@pytest.mark.parametrize("what", ["file", "symlink", "fifo"])
def test_an_out_that_is_not_a_directory_is_refused(tmp_path, what):
    out = tmp_path / "out"
    if what == "file":
        out.write_text("x")
    elif what == "symlink":
        (tmp_path / "real").mkdir()
        out.symlink_to(tmp_path / "real")
    else:
        os.mkfifo(out)
    with pytest.raises(DreamplanError, match="symbolic link|not a directory"):
        claim_model_dir(out, force=True)


def test_a_model_file_that_is_a_symbolic_link_is_refused_and_its_target_kept(tmp_path):
    """A review found torch.save following a planted dreamcell.pt link and overwriting its target."""
    model = _model_copy(tmp_path)
    precious = tmp_path / "precious.pt"
    precious.write_bytes(b"mine")
    (model / "dreamcell.pt").unlink()
    (model / "dreamcell.pt").symlink_to(precious)
    with pytest.raises(DreamplanError, match="not a regular"):
        claim_model_dir(model, force=True)
    assert precious.read_bytes() == b"mine"


def test_an_interrupted_export_is_named_as_one(tmp_path):
    half = tmp_path / "half"
    half.mkdir()
    (half / "encoder.onnx").write_bytes(b"graph")
    with pytest.raises(DreamplanError, match="interrupted, remove the directory"):
        claim_model_dir(half, force=True)
