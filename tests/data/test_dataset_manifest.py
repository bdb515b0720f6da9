"""A dataset manifest is checked field by field before anything is read: one clear
error naming the field, never a traceback, never a file outside the directory
(issue 29, cases 5 and 6)."""

from __future__ import annotations

import json
import shutil

import pytest


@pytest.fixture
def dataset(tiny_dataset, tmp_path):
    out = tmp_path / "data"
    shutil.copytree(tiny_dataset, out)
    return out


def _edit(d, change):
    man = json.loads((d / "manifest.json").read_text())
    change(man)
    (d / "manifest.json").write_text(json.dumps(man))


def _del(key):
    return lambda m: m.pop(key)


def _shard(key, value=None, delete=False):
    def change(m):
        if delete:
            m["shards"][0].pop(key)
        else:
            m["shards"][0][key] = value

    return change


@pytest.mark.parametrize(
    "change, field",
    [
        (_del("shards"), "'shards' is missing"),
        (_shard("sha256", delete=True), "'shards[0].sha256' is missing"),
        (lambda m: m.__setitem__("shards", [1, 2]), "'shards[0]' is 1"),
        (_shard("file", "../other/shard-00000.npz"), "'shards[0].file'"),
        (_shard("file", "/etc/passwd"), "'shards[0].file'"),
        (_shard("file", "manifest.json"), "'shards[0].file'"),
        (_shard("sha256", "XYZ"), "'shards[0].sha256'"),
        (_shard("episodes", -1), "'shards[0].episodes'"),
        (lambda m: m["config"].pop("shard_size"), "'config'"),
        (lambda m: m.__setitem__("seeds", {"start": "a"}), "'seeds'"),
        (lambda m: m.__setitem__("complete", "yes"), "'complete'"),
    ],
)
@pytest.mark.parametrize("command", ["stats", "collect"])
def test_a_wrong_field_is_named_without_a_traceback(cli, dataset, change, field, command):
    _edit(dataset, change)
    if command == "stats":
        res = cli("data", "stats", str(dataset))
    else:  # resuming: the same settings as the tiny dataset
        res = cli(
            "collect",
            "--episodes",
            "12",
            "--seed",
            "100",
            "--noise",
            "0",
            "--shard-size",
            "4",
            "--workers",
            "1",
            "--out",
            str(dataset),
            "--json",
        )
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert line.startswith("error: ") and "manifest.json" in line and field in line, line
    assert "Traceback" not in res.stderr
    assert (json.loads(res.stdout)["error"]["message"] in line) if command == "collect" else res.stdout == ""


def test_a_deeply_nested_manifest_is_refused(cli, dataset):
    (dataset / "manifest.json").write_text("[" * 100000 + "]" * 100000)
    res = cli("data", "stats", str(dataset))
    assert res.exit_code == 2 and "nested" in res.stderr, res.output


def test_an_oversized_manifest_is_refused(dataset, monkeypatch):
    from dreamplan import io
    from dreamplan.data.shards import Dataset, DatasetError

    monkeypatch.setattr(io, "JSON_MAX_BYTES", 100)
    monkeypatch.setattr(io.read_json, "__kwdefaults__", {**io.read_json.__kwdefaults__, "max_bytes": 100})
    with pytest.raises(DatasetError, match="larger than 100 bytes"):
        Dataset(dataset)


def test_the_collected_manifest_passes(dataset):
    from dreamplan.data.shards import Dataset

    assert len(Dataset(dataset).episodes()) == 12
