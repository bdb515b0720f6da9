import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dreamplan.execution.collect import CollectConfig, collect, record_episode
from dreamplan.data.shards import OBJECTS, PAD, Dataset, DatasetError
from dreamplan.errors import DreamplanError, OutputError
from dreamplan.tasks import VERBS

SMALL = dict(episodes=6, shard_size=2, seed=100)


def _sums(root: Path) -> dict[str, str]:
    return {s["file"]: s["sha256"] for s in json.loads((root / "manifest.json").read_text())["shards"]}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted single-worker collection of SMALL."""
    out = tmp_path_factory.mktemp("ref") / "d"
    man = collect(CollectConfig(**SMALL), out, workers=1)
    assert man["complete"] and man["counts"]["episodes"] == 6
    return out


def test_episode_record_contents():
    rec = record_episode(CollectConfig(episodes=1, seed=3), 0)
    a, m = rec.arrays, rec.meta
    t = m["frames"]
    assert t >= 15  # dense: the arm is seen between subgoals, not only at key frames
    assert a["rgb"].shape == (t, 96, 96, 3) and a["depth"].shape == (t, 96, 96)
    assert a["key"].sum() == 6  # the initial frame and one after each of the five steps
    assert list(np.unique(a["step"])) == [0, 1, 2, 3, 4, 5]
    assert (np.diff(a["step"]) >= 0).all() and (np.diff(a["time"]) > 0).all()
    # at the start, the window is the whole true plan
    pick, place = m["goal"]["pick"], m["goal"]["place"]
    first = [(VERBS[v], OBJECTS[o], OBJECTS[w]) for v, o, w in a["next_subgoals"][0]]
    assert first == [
        ("align", pick, "none"),
        ("grasp", pick, "none"),
        ("lift", pick, pick),
        ("move", place, pick),
        ("release", place, pick),
    ]
    # during release only one real subgoal remains, the rest is padding
    i = int(np.where(a["step"] == 4)[0][0])
    assert a["next_subgoals"][i][0][0] == VERBS.index("release")
    assert (a["next_subgoals"][i][1:] == PAD).all() and (a["next_goals"][i][1:] == 0).all()
    assert (a["next_subgoals"][-1] == PAD).all()
    # the true grasp goal sits at the picked block's initial centre
    grasp = a["next_goals"][0][1]
    np.testing.assert_allclose(grasp[:3], a["blocks"][0][OBJECTS.index(pick)][:3], atol=1e-5)
    assert m["split"] == "train" and len(m["commands"]) == 5
    assert {c["family"] for c in m["commands"]} == {"templated", "natural"}


def test_same_command_same_checksums_whatever_the_workers(reference, tmp_path):
    out = tmp_path / "d2"
    collect(CollectConfig(**SMALL), out, workers=2)
    assert _sums(out) == _sums(reference)


def test_sigkill_half_way_then_rerun_gives_identical_dataset(reference, tmp_path):
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "dreamplan",
        "collect",
        "--episodes",
        "6",
        "--shard-size",
        "2",
        "--seed",
        "100",
        "--workers",
        "1",
        "--out",
        str(out),
        "--json",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        man = out / "manifest.json"
        if man.exists() and json.loads(man.read_text())["shards"]:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = json.loads((out / "manifest.json").read_text())
    assert 1 <= len(partial["shards"]) < 3 and not partial["complete"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["resumed_with_episodes"] >= 2 and summary["complete"]
    assert _sums(out) == _sums(reference)
    assert not list(out.glob(".*.tmp"))
    Dataset(out)  # verifies every checksum


def test_foreign_directory_is_refused_untouched(tmp_path):
    (tmp_path / "thesis.tex").write_text("precious")
    with pytest.raises(DatasetError, match="holds no dreamplan dataset"):
        collect(CollectConfig(**SMALL), tmp_path, workers=1)
    assert [p.name for p in tmp_path.iterdir()] == ["thesis.tex"]


def test_other_settings_are_refused(reference):
    with pytest.raises(DatasetError, match=r"other settings \(noise 1.25 -> 0.5\)"):
        collect(CollectConfig(**SMALL, noise=0.5), reference, workers=1)


def test_corrupt_shard_is_named_and_recollected_after_deletion(reference, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    shard = out / "shard-00001.npz"
    shard.write_bytes(shard.read_bytes()[:1000])  # truncated
    with pytest.raises(DatasetError, match="shard-00001.npz is corrupt or truncated"):
        Dataset(out)
    with pytest.raises(DatasetError, match="delete that file and rerun"):
        collect(CollectConfig(**SMALL), out, workers=1)
    shard.unlink()
    collect(CollectConfig(**SMALL), out, workers=1)
    assert _sums(out) == _sums(reference)


def test_full_disk_keeps_what_was_written(tmp_path, monkeypatch):
    import errno

    real = os.replace

    def replace(src, dst):
        if str(dst).endswith("shard-00001.npz"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    out = tmp_path / "d"
    with pytest.raises(OutputError, match="No space left on device.*2 episodes already written are safe"):
        collect(CollectConfig(**SMALL), out, workers=1)
    ds = Dataset(out)
    assert [s["file"] for s in ds.manifest["shards"]] == ["shard-00000.npz"]
    assert not list(out.glob(".*.tmp"))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(episodes=0), "positive"),
        (dict(episodes=-3), "positive"),
        (dict(episodes=20, seed=9990), "reserved for evaluation"),
    ],
)
def test_bad_settings(tmp_path, kwargs, message):
    with pytest.raises(DreamplanError, match=message):
        collect(CollectConfig(**kwargs), tmp_path / "d", workers=1)
    assert not (tmp_path / "d").exists()


def test_cli_collect_errors_and_stats(cli, reference, tmp_path):
    res = cli("collect", "--episodes", "2", "--out", str(tmp_path / "x"), "--controller", "sevro")
    assert res.exit_code == 2 and "did you mean 'servo'" in res.stderr
    res = cli("data", "stats", str(tmp_path))
    assert res.exit_code == 2 and "not a dreamplan dataset" in res.stderr
    res = cli("data", "stats", str(reference), "--json")
    assert res.exit_code == 0
    st = json.loads(res.stdout)
    assert st["total"]["episodes"] == 6 and st["total"]["commands"] == 30
    assert sum(st["splits"][s]["episodes"] for s in ("train", "val", "test")) == 6
    assert st["splits"]["test"]["episodes"] == 1 and st["splits"]["val"]["episodes"] == 1  # seeds 100, 101
    assert set(st["total"]["families"]) == {"templated", "natural"}
    for split in ("train", "val"):
        assert st["splits"][split]["held_out_commands"] == 0
    looks = st["looks"]
    assert looks["mode"] == "mixed" and looks["kinds"] == {"default": 2, "random": 4}  # seeds 100-105
    fovy = looks["parameters"]["camera_fovy_deg"]
    assert 40 <= fovy["min"] < fovy["max"] <= 56 and fovy["envelope"] == [40.0, 56.0]
    assert looks["parameters"]["light_count"]["min"] == 1
    res = cli("data", "stats", str(reference))
    assert res.exit_code == 0 and "looks (mixed): default 2, random 4" in res.stdout
    assert "camera_fovy_deg" in res.stdout
    png = tmp_path / "ep.png"
    res = cli("data", "show", str(reference), "--episode", "2", "-o", str(png))
    assert res.exit_code == 0 and png.read_bytes()[:4] == b"\x89PNG"
    res = cli("data", "show", str(reference), "--episode", "99", "-o", str(tmp_path / "e.png"))
    assert res.exit_code == 2 and "episodes 0..5" in res.stderr


def test_mixed_collection_records_each_episodes_look_and_camera(reference):
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.look import Look
    from dreamplan.sim.scene import camera_pose, look_for_seed

    ds = Dataset(reference)
    assert ds.manifest["looks"]["mode"] == "mixed" and "--looks mixed" in ds.manifest["command"]
    kinds = []
    for i in range(6):
        meta, arr = ds.episode(i)
        look = Look.from_dict(meta["look"])
        assert look == look_for_seed(meta["seed"], "mixed")
        kinds.append(look.kind)
        cam = CameraModel.from_dict(meta["camera"])
        pos, rot = camera_pose(look)
        np.testing.assert_allclose(cam.position, pos, atol=1e-6)
        np.testing.assert_allclose(cam.rotation, rot, atol=1e-5)
        assert cam.fovy_deg == pytest.approx(look.fovy_deg)
    assert set(kinds) == {"default", "random"}  # seeds 100-105
    # a default-look episode of a mixed collection is the episode of a default-look collection
    k = kinds.index("default")
    meta, arr = ds.episode(k)
    rec = record_episode(CollectConfig(**{**SMALL, "looks": "default"}), k)
    for name, a in rec.arrays.items():
        np.testing.assert_array_equal(a, arr[name])
    assert rec.meta["camera"] == meta["camera"] and rec.meta["look"] == meta["look"]


def test_a_dataset_from_before_looks_continues_with_default_looks(reference, tmp_path):
    import shutil

    out = tmp_path / "old"
    shutil.copytree(reference, out)
    man = json.loads((out / "manifest.json").read_text())
    del man["config"]["looks"]
    (out / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(DatasetError, match=r"other settings \(looks 'default' -> 'mixed'\)"):
        collect(CollectConfig(**SMALL), out, workers=1)


def test_unknown_looks_are_refused(cli, tmp_path):
    res = cli("collect", "--episodes", "2", "--out", str(tmp_path / "x"), "--looks", "pretty")
    assert res.exit_code == 2 and "--looks must be one of default, random, mixed" in res.stderr
    assert not (tmp_path / "x").exists()
