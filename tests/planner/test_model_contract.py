"""A model directory keeps the runtime's contract: every graph's input and output names,
element types and shapes as the planner feeds and reads them, checked at load with the
graph named, also when the manifest was re-sealed after a graph was swapped (issue 29,
case 4). Works on copies of the shipped model."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest

from dreamplan.data.shards import sha256_file
from dreamplan.planner.model_dir import ModelError, _contract_problems, write_manifest
from dreamplan.planner.planner import Planner

SHIPPED = Path(__file__).resolve().parents[2] / "models" / "dreamcell"


@pytest.fixture
def model(shipped_model_copy):
    return shipped_model_copy


def _swap(root: Path, graph: str, with_graph: str) -> None:
    """Put ``with_graph``'s ONNX file where ``graph``'s is and re-seal the manifest (its
    checksums and digest agree: only the contract can tell)."""
    man = json.loads((root / "manifest.json").read_text())
    target = root / man["graphs"][graph]
    shutil.copyfile(root / man["graphs"][with_graph], target)
    man["files"][man["graphs"][graph]] = sha256_file(target)
    write_manifest(root, man)


@pytest.mark.parametrize(
    "graph, with_graph, named",
    [
        ("encoder", "actor", "graph 'encoder' has inputs z, g, camera; the runtime feeds obs0"),
        ("actor", "decoder", "graph 'actor' has inputs z; the runtime feeds z"),
        ("decoder", "actor", "graph 'decoder' has inputs z, g, camera"),
        ("images", "decoder", "graph 'images' has inputs z"),
        ("plan", "encoder", "graph 'plan' has inputs obs0, obst, joints"),
    ],
)
def test_a_swapped_and_resealed_graph_is_refused_at_load(model, graph, with_graph, named):
    _swap(model, graph, with_graph)
    with pytest.raises(ModelError) as info:
        Planner.load(model)
    msg = str(info.value)
    assert msg.startswith(f"model {model} does not match its graphs: ") and named in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize("command", [("imagine", "put red on blue"), ("run", "put red on blue", "--yes")])
def test_the_cli_refuses_it_before_anything_moves(cli, model, tmp_path, command):
    _swap(model, "actor", "decoder")
    out = tmp_path / "out"
    res = cli(*command, "--model", str(model), "--seed", "1", "--out", str(out))
    assert res.exit_code == 2, res.output
    assert "graph 'actor'" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.output and not out.exists()


def _arg(name, dtype, shape):
    return SimpleNamespace(name=name, type=f"tensor({dtype})", shape=shape)


def _session(inputs, outputs):
    return SimpleNamespace(
        get_inputs=lambda: [_arg(*a) for a in inputs], get_outputs=lambda: [_arg(*a) for a in outputs]
    )


MANIFEST = {
    "verbs": ["align", "grasp", "lift", "move", "release"],
    "image": {"size": 96, "channels": ["r", "g", "b", "d"], "decoded_size": 48},
    "joints": {"mean": [0.0] * 8},
}
ENCODER = (
    [("obs0", "float", ["b", 4, 96, 96]), ("obst", "float", ["b", 4, 96, 96]), ("joints", "float", ["b", 8])],
    [("z", "float", ["b", 32, 24, 24])],
)


def test_types_ranks_and_shared_sizes_are_checked():
    ok = {
        "encoder": _session(*ENCODER),
        "decoder": _session([("z", "float", ["b", 32, 24, 24])], [("image", "float", ["b", 4, 48, 48])]),
    }
    assert _contract_problems(MANIFEST, ok) == []
    bad_type = {"encoder": _session(ENCODER[0][:2] + [("joints", "int64", ["b", 8])], ENCODER[1])}
    assert "graph 'encoder' input 'joints' is tensor(int64)" in _contract_problems(MANIFEST, bad_type)[0]
    bad_rank = {
        "encoder": _session(*ENCODER),
        "decoder": _session([("z", "float", ["b", 32, 24])], [("image", "float", ["b", 4, 48, 48])]),
    }
    assert (
        "graph 'decoder' input 'z' is tensor(float) of shape ['b', 32, 24]" in _contract_problems(MANIFEST, bad_rank)[0]
    )
    other_latent = {
        "encoder": _session(*ENCODER),
        "decoder": _session([("z", "float", ["b", 16, 24, 24])], [("image", "float", ["b", 4, 48, 48])]),
    }
    msg = _contract_problems(MANIFEST, other_latent)[0]
    assert "graph 'decoder' input 'z' has shape ['b', 16, 24, 24]: axis 1 is 16, the runtime needs 32" in msg
    assert "graph 'encoder' output 'z'" in msg
    reordered = {"encoder": _session(ENCODER[0], [("extra", "float", ["b"]), *ENCODER[1]])}
    assert "reads it as the first output" in _contract_problems(MANIFEST, reordered)[0]


def test_the_shipped_model_keeps_the_contract():
    assert Planner.load(SHIPPED).sessions


def test_a_deeply_nested_or_nan_manifest_is_refused_in_one_line(cli, model, tmp_path):
    for text, message in (
        ("[" * 100000 + "]" * 100000, "nested 100000 levels deep"),
        ('{"format": "dreamplan.model/6", "max_tokens": NaN}', "NaN is not a JSON number"),
    ):
        (model / "manifest.json").write_text(text)
        res = cli("imagine", "put red on blue", "--model", str(model), "--out", str(tmp_path / "o"))
        assert res.exit_code == 2 and message in res.stderr, res.output
        assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.output
