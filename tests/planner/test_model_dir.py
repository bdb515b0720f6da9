"""A model directory is fully verified or refused (issue 10, part 2).

Every test works on a copy of the shipped models/dreamcell in tmp_path; the shipped
files are never touched. ``reseal`` writes the digest again with the same code
``dreamplan export`` uses, as an exporter bug or a deliberate forger would: the checks
behind the digest must hold on their own.
"""

import json
import shutil
from pathlib import Path

import pytest

from dreamplan.planner.model_dir import (
    DIGEST_FIELD,
    ModelError,
    load_model_dir,
    manifest_digest,
    read_manifest_verified,
    write_manifest,
)
from dreamplan.planner.planner import GRAPHS, Planner

SHIPPED = Path(__file__).resolve().parents[2] / "models" / "dreamcell"


@pytest.fixture
def model(shipped_model_copy):
    return shipped_model_copy


def edit(root: Path, change, *, reseal: bool) -> None:
    """Apply ``change(manifest)`` to root/manifest.json, keeping (or resealing) its digest."""
    path = root / "manifest.json"
    man = json.loads(path.read_text())
    change(man)
    if reseal:
        write_manifest(root, man)
    else:
        path.write_text(json.dumps(man, indent=2))


def refused(root: Path) -> str:
    with pytest.raises(ModelError) as info:
        Planner.load(root)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_a_good_copy_loads_and_every_graph_is_open(model):
    p = Planner.load(model)
    assert set(p.sessions) == set(p.manifest["graphs"]) >= set(GRAPHS)
    assert p.manifest[DIGEST_FIELD] == manifest_digest(p.manifest)
    assert len(p.vocab) == len(p.manifest["vocabulary"])


def test_reformatting_the_manifest_keeps_it_valid(model):
    path = model / "manifest.json"
    path.write_text(json.dumps(json.loads(path.read_text()), indent=None))  # same content, other layout
    Planner.load(model)


def test_shipped_manifest_carries_its_digest():
    man = json.loads((SHIPPED / "manifest.json").read_text())
    assert man[DIGEST_FIELD] == manifest_digest(man)


def swap_red_blue(m):
    v = m["vocabulary"]
    i, j = v.index("red"), v.index("blue")
    v[i], v[j] = v[j], v[i]


def test_swapped_colour_words_are_refused(model):
    edit(model, swap_red_blue, reseal=False)
    msg = refused(model)
    assert "manifest.json was changed after export" in msg and DIGEST_FIELD in msg


@pytest.mark.parametrize("field", ["verbs", "image"])
def test_other_edited_content_is_refused(model, field):
    def change(m):
        if field == "verbs":
            m["verbs"][0], m["verbs"][1] = m["verbs"][1], m["verbs"][0]
        else:
            m["image"]["mean"][0] += 0.1

    edit(model, change, reseal=False)
    assert "changed after export" in refused(model)


def test_graph_outside_the_directory_is_refused(model, tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(model / "actor.onnx", other / "actor.onnx")

    def escape(m):
        m["graphs"]["actor"] = "../other/actor.onnx"
        m["files"]["../other/actor.onnx"] = m["files"].pop("actor.onnx")

    original = (model / "manifest.json").read_text()
    for reseal in (False, True):
        (model / "manifest.json").write_text(original)
        edit(model, escape, reseal=reseal)
        msg = refused(model)
        assert "graph 'actor' path '../other/actor.onnx' leaves the model directory" in msg


def test_absolute_path_is_refused(model):
    target = str((model / "actor.onnx").resolve())

    def absolute(m):
        m["graphs"]["actor"] = target
        m["files"][target] = m["files"].pop("actor.onnx")

    edit(model, absolute, reseal=True)
    assert f"graph 'actor' path {target!r} is not a relative path" in refused(model)


def test_symlink_out_of_the_directory_is_refused(model, tmp_path):
    outside = tmp_path / "elsewhere.onnx"
    shutil.move(model / "actor.onnx", outside)
    (model / "actor.onnx").symlink_to(outside)  # same bytes, so the checksum alone would pass
    msg = refused(model)
    assert "'actor.onnx' resolves to" in msg and "outside the model directory (symlink)" in msg


def test_every_graph_must_carry_a_checksum(model):
    edit(model, lambda m: m["files"].pop("actor.onnx"), reseal=True)
    assert "graph 'actor' file 'actor.onnx' is not listed under 'files'" in refused(model)


def test_missing_and_wrong_fields_are_each_named(model):
    def damage(m):
        del m["vocabulary"]
        m["max_tokens"] = "48"
        del m["image"]["std"]

    edit(model, damage, reseal=True)
    msg = refused(model)
    assert "field 'vocabulary' is missing (expected a list of distinct words" in msg
    assert "field 'max_tokens' is a string \"48\" (expected a positive integer)" in msg
    assert "field 'image.std' is missing" in msg
    assert "traceback" not in msg.lower()


def test_a_manifest_without_its_digest_is_refused(model):
    edit(model, lambda m: m.pop(DIGEST_FIELD), reseal=False)
    assert f"field {DIGEST_FIELD!r} is missing" in refused(model)


def test_graphs_the_planner_needs_are_required(model):
    edit(model, lambda m: m["graphs"].pop("decoder"), reseal=True)
    assert "field 'graphs' lacks decoder" in refused(model)


@pytest.mark.parametrize(
    "change, message",
    [
        (
            lambda m: m["image"].update(size=64),
            "graph 'encoder' input 'obs0' has shape ['batch', 4, 96, 96], axis 2 is 96 but the manifest's image.size gives 64",
        ),
        (
            lambda m: m["image"].update(
                channels=["r", "g", "b"], mean=m["image"]["mean"][:3], std=m["image"]["std"][:3]
            ),
            "axis 1 is 4 but the manifest's image.channels gives 3",
        ),
        (
            lambda m: m["image"].update(decoded_size=96),
            "graph 'decoder' output 'image' has shape ['batch', 4, 48, 48], axis 2 is 48 but the manifest's "
            "image.decoded_size gives 96",
        ),
        (
            lambda m: m["joints"].update(mean=m["joints"]["mean"][:7], std=m["joints"]["std"][:7]),
            "input 'joints' has shape ['batch', 8], axis 1 is 8 but the manifest's joints.mean gives 7",
        ),
        (lambda m: m["vocabulary"].append("zebra"), "graph 'plan' cannot embed token id {n} (the last of"),
        (
            lambda m: m["vocabulary"].pop(),
            "graph 'plan' accepts token id {n_minus} but the vocabulary has only {n_minus} words",
        ),
    ],
)
def test_dimensions_must_match_the_graphs(model, change, message):
    n = len(json.loads((model / "manifest.json").read_text())["vocabulary"])  # words before the change
    message = message.format(n=n, n_minus=n - 1)
    edit(model, change, reseal=True)
    msg = refused(model)
    assert msg.startswith(f"model {model} does not match its graphs: ") and message in msg, msg


def test_eval_record_reseals_and_refuses_an_edited_manifest(model):
    from dreamplan.evaluation.runner import EvalConfig, record_in_manifest

    cfg = EvalConfig(models=(str(model),), conditions=("template",), episodes=1, seed_start=10000)
    results = {"model:template": {"condition": "template", "episodes": 1, "successes": 1}}
    record_in_manifest(results, cfg, "dreamplan eval --record")
    man = read_manifest_verified(model)
    assert man["metrics"]["execution_held_out"]["conditions"]["model:template"]["successes"] == 1
    load_model_dir(model, required_graphs=GRAPHS)  # digest and checksums hold after the rewrite

    edit(model, swap_red_blue, reseal=False)
    with pytest.raises(ModelError, match="changed after export"):
        record_in_manifest(results, cfg, "dreamplan eval --record")  # never re-seals an edited manifest


@pytest.mark.parametrize(
    "damage, message",
    [
        (swap_red_blue, "changed after export"),
        (lambda m: m.pop("vocabulary"), "field 'vocabulary' is missing"),
        (lambda m: m["image"].update(size=64), "image.size gives 64"),
    ],
)
def test_cli_refuses_a_bad_model_in_one_line(cli, model, tmp_path, damage, message):
    edit(model, damage, reseal=message != "changed after export")
    out = tmp_path / "out"
    for args in (("imagine", "put red on blue"), ("run", "put red on blue", "--json")):
        res = cli(*args, "--model", str(model), "--out", str(out))
        assert res.exit_code == 2, res.output
        assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
        assert "Traceback" not in res.stderr
        assert (json.loads(res.stdout)["error"]["message"] in res.stderr) if "--json" in args else res.stdout == ""
    assert not out.exists()
