"""The onnxruntime planner, imagine and run through the CLI, on a tiny exported model."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")  # the tiny model is trained here; the runtime itself never imports torch

from dreamplan.planner.planner import InstructionError, ModelError, Planner  # noqa: E402


def test_runtime_never_imports_torch(tiny_model):
    code = (
        f"import sys; from dreamplan.planner.planner import Planner; from dreamplan.sim.loader import load_scene; "
        f"p = Planner.load({str(tiny_model)!r}); plan = p.imagine(load_scene(seed=1).observe(), 'put red on blue'); "
        f"print(len(plan.steps), 'torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    steps, torch_loaded = out.stdout.split()
    assert 1 <= int(steps) <= 15 and torch_loaded == "False"


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty"),
        ("   ", "empty"),
        ("asdf qwerty zzz", "means anything to the model"),
        ("the the please", "means anything to the model"),
        ("put the purple block on blue", "no purple block in the scene"),
        ("put red on blue " * 20, "at most 48"),
    ],
)
def test_bad_instructions_are_refused(tiny_model, text, message):
    with pytest.raises(InstructionError, match=message):
        Planner.load(tiny_model).encode_instruction(text)


def test_unknown_words_are_reported_not_fatal(tiny_model):
    ids, toks, unknown = Planner.load(tiny_model).encode_instruction("kindly deposit red upon blue")
    assert unknown and set(unknown) <= {"kindly", "deposit", "upon"}
    assert ids[0, : len(toks)].min() >= 1


def test_missing_or_corrupt_model_is_named(tiny_model, tmp_path):
    import shutil

    with pytest.raises(ModelError, match="manifest.json is missing"):
        Planner.load(tmp_path)
    with pytest.raises(ModelError, match="it does not exist"):
        Planner.load(tmp_path / "nowhere")
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(ModelError, match="is a file, not a model directory"):
        Planner.load(tmp_path / "a-file")
    bad = tmp_path / "bad"
    shutil.copytree(tiny_model, bad)
    (bad / "actor.onnx").write_bytes(b"garbage")
    with pytest.raises(ModelError, match=r"actor.onnx does not match its checksum"):
        Planner.load(bad)
    (bad / "actor.onnx").unlink()
    with pytest.raises(ModelError, match=r"actor.onnx is missing"):
        Planner.load(bad)


def test_imagined_plan_contents(tiny_model):
    from dreamplan.sim.loader import load_scene

    p = Planner.load(tiny_model)
    plan = p.imagine(load_scene(seed=2).observe(), "put red on blue")
    assert 1 <= len(plan.steps) <= 15  # the tiny untrained model ends its plan anywhere (format 5)
    for s in plan.steps:
        assert 0 < s.probability <= 1 and len(s.head_probabilities) == 3
        assert s.rgb.shape == (48, 48, 3) and s.depth.shape == (48, 48)
        assert s.subgoal.to_obj in ("red", "green", "yellow", "blue")
    doc = plan.as_dict()
    assert [set(x) >= {"verb", "to_obj", "with_obj", "probability", "goal"} for x in doc["plan"]] == [True] * len(
        plan.steps
    )


def test_cli_imagine_json(cli, tiny_model, tmp_path):
    out = tmp_path / "im"
    res = cli("imagine", "put red on blue", "--seed", "1", "--model", str(tiny_model), "--out", str(out), "--json")
    doc = json.loads(res.stdout)
    # the untrained tiny model may plan something else than red on blue: then imagine says so by its exit code
    assert res.exit_code == (0 if doc["verdict"]["alternatives"][0]["carried_out"] else 1), res.stderr
    assert doc["instruction"] == "put red on blue" and 1 <= len(doc["plan"]) <= 15
    assert json.loads((out / "plan.json").read_text()) == doc
    for f in doc["images"]["steps"] + [doc["images"]["contact_sheet"]]:
        assert Path(f).read_bytes()[:4] == b"\x89PNG"
    again = cli("imagine", "put red on blue", "--seed", "1", "--model", str(tiny_model), "--out", str(out))
    assert again.exit_code == 2 and "--force" in again.stderr


def test_cli_run_instruction_report(cli, tiny_model, tmp_path):
    from dreamplan.execution.report import REQUIRED_KEYS

    res = cli(
        "run",
        "put red on blue",
        "--seed",
        "1",
        "--model",
        str(tiny_model),
        "--controller",
        "servo",
        "--out",
        str(tmp_path / "r"),
        "--json",
    )
    report = json.loads(res.stdout)
    assert res.exit_code == (0 if report["success"] else 1)
    assert set(REQUIRED_KEYS) <= set(report)
    assert report["instruction"] == "put red on blue" and 1 <= len(report["imagined_plan"]) <= 15
    assert "contact_sheet" in report["imagined_images"]


@pytest.mark.parametrize(
    "args, message",
    [
        (("run", "put red on blue", "--goal", "red:blue"), "not both"),
        (("run",), "say what to do: an instruction"),
        (("run", "put red on blue", "--model", "/nonexistent"), "no model at /nonexistent"),
        (("imagine", "put red on blue", "--model", "/nonexistent"), "no model at"),
        (("imagine", "", "--model", "/nonexistent"), "the instruction is empty"),
    ],
)
def test_cli_run_bad_input(cli, args, message):
    res = cli(*args)
    assert res.exit_code == 2 and message in res.stderr


def test_cli_run_never_blocks_without_a_terminal(cli, tiny_model, tmp_path):
    res = cli(
        "run",
        "put green on yellow",
        "--seed",
        "2",
        "--model",
        str(tiny_model),
        "--controller",
        "servo",
        "--out",
        str(tmp_path / "r"),
    )
    assert res.exit_code in (0, 1), res.stderr
    assert "Execute this plan?" not in res.stdout
    assert "imagined plan" in res.stdout and (tmp_path / "r" / "report.json").is_file()


@pytest.mark.parametrize(
    "text, kind, message",
    [
        ("put the purple block on blue", "impossible", "no purple block"),
        ("flibber gnarf", "unknown", "'flibber' and 'gnarf'"),
    ],
)
def test_cli_instruction_it_cannot_act_on_needs_clarification(cli, tiny_model, tmp_path, text, kind, message):
    res = cli("imagine", text, "--model", str(tiny_model), "--out", str(tmp_path / "x"))
    assert res.exit_code == 3, res.stderr
    doc = json.loads((tmp_path / "x" / "plan.json").read_text())
    assert doc["verdict"]["kind"] == kind and message in doc["verdict"]["reason"]
    assert doc["plan"] == [] and message in res.stdout
