"""A command without --model reads the shipped model's manifest once (to find the model
of its robot, to load it, to check its robot), and a manifest changed since is read
again and checked again: the digest check runs on every load."""

import json
from collections import Counter
from pathlib import Path

import pytest

import dreamplan.io as dio
from dreamplan.planner.model_dir import ModelError, read_manifest_verified
from dreamplan.planner.planner import default_model_dir, shipped_models
from dreamplan.robots.registry import DEFAULT_ROBOT, check_model_robot, model_robot, resolve_robot


@pytest.fixture
def parsed(monkeypatch):
    """Counts the manifests parsed, by model directory name, from a fresh process's state."""
    monkeypatch.setattr(dio, "_SHARED_JSON", {})
    counts: Counter[str] = Counter()
    real = dio.parse_json

    def counting(text, where, *args, **kwargs):
        counts[Path(where).parent.name] += 1
        return real(text, where, *args, **kwargs)

    monkeypatch.setattr(dio, "parse_json", counting)
    return counts


def test_choosing_loading_and_checking_the_shipped_model_reads_its_manifest_once(parsed):
    root = default_model_dir()  # every shipped manifest is read to learn its robot
    manifest = read_manifest_verified(root)  # what Planner.load reads
    check_model_robot(root, resolve_robot(None))  # what a run checks before it plans
    assert model_robot(root) == DEFAULT_ROBOT and manifest["files"]
    assert parsed[root.name] == 1
    assert set(parsed) == {d.name for d in shipped_models().values()} and max(parsed.values()) == 1


def test_what_a_caller_changes_in_a_manifest_is_not_what_the_next_load_reads(parsed):
    root = default_model_dir()
    first = read_manifest_verified(root)
    first["files"].clear()
    assert read_manifest_verified(root)["files"]


def test_a_manifest_changed_after_it_was_read_is_read_again_and_refused(parsed, shipped_model_copy):
    model = shipped_model_copy
    assert read_manifest_verified(model)["name"] == read_manifest_verified(default_model_dir())["name"]
    man = model / "manifest.json"
    doc = json.loads(man.read_text())
    doc["horizon"] = int(doc["horizon"]) + 1  # an edit after export: the digest no longer matches
    man.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match="changed after export"):
        read_manifest_verified(model)
    assert parsed["model"] == 2
