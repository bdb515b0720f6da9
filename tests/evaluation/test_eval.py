"""dreamplan eval end to end on two held-out seeds with a tiny model; resume."""

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")

from dreamplan.evaluation.runner import EvalConfig, run_eval  # noqa: E402


def test_eval_all_conditions_resume_and_outputs(tiny_model, tmp_path):
    cfg = EvalConfig(
        models=(str(tiny_model),),
        conditions=("oracle", "gt-action", "template", "natural"),
        episodes=2,
        controller="servo",
    )
    res = run_eval(cfg, tmp_path, workers=1)
    assert set(res) == {"oracle", "tiny:gt-action", "tiny:template", "tiny:natural"}
    oracle = res["oracle"]
    assert oracle["episodes"] == 2 and oracle["successes"] == 2  # true goals always work
    assert max(oracle["step_error_cm"]) < 0.5
    for key in ("tiny:template", "tiny:natural"):
        assert len(res[key]["subgoal_accuracy"]) == 5
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 8
    seeds = {json.loads(x)["seed"] for x in lines}
    assert seeds == {10000, 10001}
    md = (tmp_path / "results.md").read_text()
    assert "98.4" in md and "87.8" in md and "82.9" in md  # the published figures, side by side
    for png in ("success.png", "accuracy_by_horizon.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    failed = [json.loads(x) for x in lines if not json.loads(x)["success"]]
    for f in failed:
        assert f["failure"]
        assert Path(f["gallery"]).read_bytes()[:4] == b"\x89PNG"  # imagined vs real, captioned
    if failed:
        assert list(tmp_path.glob("gallery_*.png"))
    # a second run resumes: nothing is run again
    again = run_eval(cfg, tmp_path, workers=1)
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 8
    assert again["oracle"] == res["oracle"]


def test_eval_does_not_resume_records_of_other_code(tiny_model, tmp_path):
    """Records made by other dreamplan code (or without a record of what made them) are
    not mixed into a resumed run's results."""
    from dreamplan.errors import DreamplanError

    cfg = EvalConfig(models=(str(tiny_model),), conditions=("oracle", "template"), episodes=1, controller="servo")
    run_eval(cfg, tmp_path, workers=1)
    log = tmp_path / "episodes.jsonl"
    recs = [json.loads(x) for x in log.read_text().splitlines()]
    assert all(r["provenance"]["code"] for r in recs)
    assert [r["provenance"]["model"] is None for r in recs] == [r["condition"] == "oracle" for r in recs]
    run_eval(cfg, tmp_path, workers=1)  # the same code and model: resumes
    recs[-1]["provenance"]["code"] = "0" * 16
    log.write_text("".join(json.dumps(r) + "\n" for r in recs))
    with pytest.raises(DreamplanError, match="episodes made by other dreamplan code or another model"):
        run_eval(cfg, tmp_path, workers=1)
    del recs[-1]["provenance"]
    log.write_text("".join(json.dumps(r) + "\n" for r in recs))
    with pytest.raises(DreamplanError, match="no record"):
        run_eval(cfg, tmp_path, workers=1)


def test_eval_refuses_training_seeds_and_unknown_conditions(tiny_model, tmp_path):
    from dreamplan.errors import DreamplanError

    with pytest.raises(DreamplanError, match="evaluation seeds start at 10000"):
        run_eval(EvalConfig(models=(str(tiny_model),), conditions=("oracle",), seed_start=5), tmp_path)
    with pytest.raises(DreamplanError, match=r"unknown condition 'templat' \(did you mean 'template'\?\)"):
        run_eval(EvalConfig(models=(str(tiny_model),), conditions=("templat",)), tmp_path)


def test_eval_compares_several_models_in_one_table(tiny_model, tmp_path):
    import shutil

    other = tmp_path / "models" / "tiny-copy"
    shutil.copytree(tiny_model, other)
    cfg = EvalConfig(
        models=(str(tiny_model), str(other)), conditions=("oracle", "template"), episodes=1, controller="servo"
    )
    res = run_eval(cfg, tmp_path / "out", workers=1)
    assert set(res) == {"oracle", "tiny:template", "tiny-copy:template"}  # the oracle once, a row per model
    md = (tmp_path / "out" / "results.md").read_text()
    assert "ours (tiny:template)" in md and "ours (tiny-copy:template)" in md
    # same weights, same seed, same instruction: the same outcome
    assert res["tiny:template"]["successes"] == res["tiny-copy:template"]["successes"]


def test_eval_record_writes_the_results_into_the_models_manifest(tiny_model, tmp_path, cli):
    import shutil

    from dreamplan.planner.planner import Planner

    model = tmp_path / "tiny"
    shutil.copytree(tiny_model, model)
    before = {p.name: p.read_bytes() for p in model.iterdir() if p.name != "manifest.json"}
    r = cli(
        "eval",
        "--model",
        str(model),
        "--condition",
        "template",
        "--episodes",
        "1",
        "--controller",
        "servo",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "ev"),
        "--record",
        "--json",
    )
    assert r.exit_code == 0, r.output
    rec = json.loads((model / "manifest.json").read_text())["metrics"]["execution_held_out"]
    assert rec["seeds"] == [10000, 10000] and rec["controller"] == "servo"
    assert rec["conditions"]["tiny:template"]["episodes"] == 1
    assert "--record" in rec["command"] and "--episodes 1" in rec["command"]
    assert {p.name: p.read_bytes() for p in model.iterdir() if p.name != "manifest.json"} == before
    Planner.load(model)  # checksums still hold
    # two models: refused before any episode runs
    r = cli("eval", "--model", str(model), "--model", str(tiny_model), "--record", "--out", str(tmp_path / "ev2"))
    assert r.exit_code == 2 and "--record writes into one model's manifest" in r.output
    assert not (tmp_path / "ev2").exists()


def test_appearance_conditions_record_the_look_and_the_familiarity_verdict(tiny_model, tmp_path, cli):
    from dreamplan.evaluation.runner import APPEARANCE_CONDITIONS, expand_conditions

    assert len(expand_conditions("appearance")) == 16 == len(APPEARANCE_CONDITIONS)
    assert expand_conditions("appearance:camera") == tuple(c for c in APPEARANCE_CONDITIONS if ":camera:" in c)
    assert expand_conditions("all,appearance:light:inside:natural")[-1] == "appearance:light:inside:natural"
    conds = ("appearance:camera:outside:template", "appearance:table:inside:natural")
    cfg = EvalConfig(models=(str(tiny_model),), conditions=conds, episodes=2, controller="servo")
    res = run_eval(cfg, tmp_path, workers=1)
    recs = [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert len(recs) == 4
    for r in recs:
        family, where = r["condition"].split(":")[1:3]
        assert r["look"]["kind"] == f"{'outside' if where == 'outside' else 'held-out'}:{family}"
        assert isinstance(r["unfamiliar"], list) and r["instruction"]["family"] in ("templated", "natural")
    e = res["tiny:appearance:camera:outside:template"]["appearance"]
    assert e["family"] == "camera" and e["where"] == "outside" and e["commands"] == "template"
    assert e["success_or_unfamiliar"] + e["silent_failures"] == 2
    md = (tmp_path / "results.md").read_text()
    assert "## Appearance: held-out looks per family" in md and "| tiny | camera | outside | template | 2 |" in md
    res = cli(
        "eval",
        "--model",
        str(tiny_model),
        "--condition",
        "appearance:sky",
        "--episodes",
        "1",
        "--out",
        str(tmp_path / "bad"),
    )
    assert res.exit_code == 2 and "unknown condition 'appearance:sky'" in res.stderr


def test_the_command_an_evaluation_writes_down_builds_the_same_robot_again():
    # results.md and --record name the command that reproduces the figures: without the robot, a rerun of a
    # Panda evaluation would build the capsule arm's scenes (and refuse the Panda's model)
    from dreamplan.evaluation.runner import EvalConfig

    args = EvalConfig(models=("models/dreamcell-panda",), conditions=("template",), robot="panda", recovery=True)
    assert args.controller_args().endswith("--recovery --robot panda")
    assert "--robot" not in EvalConfig(models=("m",), conditions=("template",)).controller_args()
