"""onnxruntime's optimised graphs cached outside the package (issue 31, cold start).

A planner loaded from the cache plans exactly what a planner built from the model
directory plans, opens only the graphs it is asked to run, and never trusts a cached
file it cannot verify: tampered, replaced by a symbolic link, or described by an entry
of another key, it is ignored and the graph built again from the verified model.
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from dreamplan.planner.graph_cache import CACHE_ENV, GraphCache, cache_root
from dreamplan.planner.planner import Planner

SHIPPED = Path(__file__).resolve().parents[2] / "models" / "dreamcell"


@pytest.fixture(scope="module")
def observation():
    from dreamplan.sim.loader import load_scene

    return load_scene(seed=3).observe(96)


@pytest.fixture(scope="module")
def reference(observation):
    """The plan of a planner without any cache (every graph optimised in memory)."""
    return Planner.load(SHIPPED, cache=False).imagine(observation, "put red on blue")


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """A cache directory after one load of the shipped model."""
    root = tmp_path_factory.mktemp("cache")
    first = Planner.load(SHIPPED, cache=root)
    assert set(first.sessions.opened) == set(first.manifest["graphs"])  # the first load checks every graph
    return root


def same_plan(a, b) -> None:
    assert [s.subgoal for s in a.steps] == [s.subgoal for s in b.steps]
    for x, y in zip(a.steps, b.steps):
        assert x.probability == y.probability and x.goal == y.goal
        assert np.array_equal(x.rgb, y.rgb) and np.array_equal(x.depth, y.depth)
        assert x.blocks == y.blocks


def entry_dir(root: Path) -> Path:
    (d,) = (root / "graphs").iterdir()
    return d


def test_a_cached_planner_opens_only_what_it_runs_and_plans_the_same(warm, observation, reference):
    p = Planner.load(SHIPPED, cache=warm)
    assert p.sessions.opened == ()
    assert set(p.sessions) == set(p.manifest["graphs"])  # every graph is there, none opened
    same_plan(p.imagine(observation, "put red on blue"), reference)
    assert set(p.sessions.opened) == {"encoder", "plan", "images"}
    entry = json.loads((entry_dir(warm) / "entry.json").read_text())
    assert set(entry["graphs"]) == set(p.manifest["graphs"])


def test_a_tampered_cached_graph_is_ignored_and_rebuilt(warm, tmp_path, observation, reference):
    root = tmp_path / "cache"
    shutil.copytree(warm, root)
    plan_file = entry_dir(root) / "plan.onnx"
    good = plan_file.read_bytes()
    plan_file.write_bytes(good[:-100] + bytes(100))  # a changed graph, same length
    p = Planner.load(SHIPPED, cache=root)
    same_plan(p.imagine(observation, "put red on blue"), reference)
    entry = json.loads((entry_dir(root) / "entry.json").read_text())
    import hashlib

    assert hashlib.sha256(plan_file.read_bytes()).hexdigest() == entry["graphs"]["plan"]["sha256"]


def test_a_symlinked_cache_file_is_not_followed(warm, tmp_path, observation, reference):
    root = tmp_path / "cache"
    shutil.copytree(warm, root)
    elsewhere = tmp_path / "elsewhere.onnx"
    plan_file = entry_dir(root) / "plan.onnx"
    elsewhere.write_bytes(plan_file.read_bytes())  # even the right bytes are not read through a link
    plan_file.unlink()
    plan_file.symlink_to(elsewhere)
    p = Planner.load(SHIPPED, cache=root)
    same_plan(p.imagine(observation, "put red on blue"), reference)
    assert elsewhere.read_bytes() and not elsewhere.is_symlink()


@pytest.mark.parametrize(
    "damage",
    [
        lambda e: e.update(key="0" * 64),  # an entry made for another model, runtime or CPU
        lambda e: e["graphs"].pop("decoder"),  # an entry that does not list the model's graphs
        lambda e: e["graphs"]["plan"].update(sha256="not a digest"),
    ],
)
def test_an_entry_that_does_not_fit_is_ignored(warm, tmp_path, observation, reference, damage):
    root = tmp_path / "cache"
    shutil.copytree(warm, root)
    path = entry_dir(root) / "entry.json"
    entry = json.loads(path.read_text())
    damage(entry)
    path.write_text(json.dumps(entry))
    p = Planner.load(SHIPPED, cache=root)
    assert set(p.sessions.opened) == set(p.manifest["graphs"])  # checked and built again from the model
    same_plan(p.imagine(observation, "put red on blue"), reference)
    assert json.loads(path.read_text())["key"] != "0" * 64


def test_a_cache_that_cannot_be_written_is_skipped(tmp_path, observation, reference):
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    p = Planner.load(SHIPPED, cache=blocked / "cache")
    same_plan(p.imagine(observation, "put red on blue"), reference)
    assert blocked.read_text() == "not a directory"


def test_the_cache_lives_in_the_user_cache_directory(monkeypatch, tmp_path):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "dreamplan"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_root() == tmp_path / "home" / ".cache" / "dreamplan"
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "mine"))
    assert cache_root() == tmp_path / "mine"
    man = json.loads((SHIPPED / "manifest.json").read_text())
    entry = GraphCache.for_model(man, "1.0", "all")
    assert entry.directory.parent == tmp_path / "mine" / "graphs"
    assert GraphCache.for_model({**man, "manifest_sha256": "f" * 64}, "1.0", "all").key != entry.key
    assert GraphCache.for_model(man, "1.1", "all").key != entry.key


def test_an_entry_whose_output_names_were_reordered_is_refused_not_run(warm, tmp_path, observation, reference):
    # the files still match their sha256, but the entry no longer describes the graph it names:
    # its outputs would be read under each other's names, so the planner refuses, naming the entry
    root = tmp_path / "cache"
    shutil.copytree(warm, root)
    path = entry_dir(root) / "entry.json"
    entry = json.loads(path.read_text())
    outputs = entry["graphs"]["plan"]["outputs"]
    assert len(outputs) > 1
    entry["graphs"]["plan"]["outputs"] = outputs[1:] + outputs[:1]
    path.write_text(json.dumps(entry))
    from dreamplan.planner.model_dir import ModelError

    with pytest.raises(ModelError, match="does not describe graph 'plan'.*remove that directory"):
        Planner.load(SHIPPED, cache=root).imagine(observation, "put red on blue")


def test_a_cache_others_may_write_is_not_trusted(warm, tmp_path, observation, reference):
    root = tmp_path / "cache"
    shutil.copytree(warm, root)
    entry_dir(root).chmod(0o777)
    p = Planner.load(SHIPPED, cache=root)
    assert set(p.sessions.opened) == set(p.manifest["graphs"])  # checked and built from the model
    same_plan(p.imagine(observation, "put red on blue"), reference)


def test_a_graph_name_that_is_no_plain_name_is_never_written(tmp_path):
    import dreamplan

    store = GraphCache(tmp_path / "cache" / "entry", "k")
    assert store.scratch() is not None
    for name in ("../evil", "/abs/evil", "a/b", "", "x" * 65):
        assert store.store({name: b"graph"}, {name: ((), ())}) is None
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["cache", "entry"]
    # and an entry made by another dreamplan (other checks) is another entry
    man = {"manifest_sha256": "0" * 64}
    a = GraphCache.for_model(man, "1.0", "all", tmp_path)
    version = dreamplan.__version__
    try:
        dreamplan.__version__ = version + ".dev1"
        b = GraphCache.for_model(man, "1.0", "all", tmp_path)
    finally:
        dreamplan.__version__ = version
    assert a.directory != b.directory


def test_the_cache_keeps_only_the_entries_used_most_recently(tmp_path):
    """Each model a user loads adds an entry (about 20 MB): a trial left 199 of them, 660 MB.
    Only the most recently used MAX_ENTRIES stay; what is not an entry's is never removed."""
    import os

    from dreamplan.planner.graph_cache import ENTRY, MAX_ENTRIES, prune

    graphs = tmp_path / "graphs"
    graphs.mkdir()
    made = []
    for k in range(MAX_ENTRIES + 4):
        d = graphs / f"{k:040x}"
        d.mkdir(mode=0o700)
        (d / ENTRY).write_text("{}")
        (d / "plan.onnx").write_bytes(b"x")
        os.utime(d / ENTRY, (1000 + k, 1000 + k))
        made.append(d)
    (made[0] / "notes.txt").write_text("mine")  # the oldest holds a file that is no entry's
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / ENTRY).write_text("{}")
    (graphs / f"{99:040x}").symlink_to(elsewhere)  # never followed
    removed = prune(graphs)
    kept = sorted(d for d in graphs.iterdir() if not d.is_symlink())
    assert made[-MAX_ENTRIES:] == kept[-MAX_ENTRIES:] and set(removed) == set(made[1:4])
    assert (made[0] / "notes.txt").read_text() == "mine" and (elsewhere / ENTRY).is_file()
