"""The Python API mirrors the command line: dreamplan.run / dreamplan.imagine, the verdict
gate inside, the typed report the command writes as JSON."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import dreamplan
from dreamplan.errors import DreamplanError
from dreamplan.reports import PlanReport, RunReport


def test_one_call_does_a_whole_task_of_two_placements(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    report = dreamplan.run("put red on blue, then green on red", seed=2)
    assert isinstance(report, RunReport)
    assert report.verdict == "ok" and report.executed and report.success and report.exit_code == 0
    assert [str(p) for p in report.placements] == ["red on blue", "green on red"]
    assert str(report.chosen) == "red on blue, then green on red"
    assert [s.caption for s in report.steps][3:5] == ["carry red over blue", "release red on blue"]
    assert len(report.steps) == 10 and all(s.ok for s in report.steps) and report.message == ""
    # the report is the one written, where the command would write it
    assert report.out_dir == tmp_path.joinpath(
        "dreamplan-runs", "run-put-red-on-blue-then-green-on-red-seed2"
    ).relative_to(tmp_path)
    assert json.loads((report.out_dir / "report.json").read_text()) == report.as_dict()
    assert report.contact_sheet is not None and report.contact_sheet.is_file()
    assert report.as_dict()["steps"][3]["verb"] == "move"  # the tuples stay in the JSON


def test_the_verdict_gate_is_inside(tmp_path):
    text = "put the leftmost block on the one farthest from you"
    stopped = dreamplan.run(text, seed=3, out=tmp_path / "a", controller="servo")
    assert stopped.verdict == "ambiguous" and not stopped.executed and not stopped.success
    assert stopped.exit_code == 3 and stopped.chosen is None and "not executed" in stopped.message
    assert [str(r) for r in stopped.readings] == ["green on yellow", "green on blue"]
    assert all(s.ok is None for s in stopped.steps)  # every step skipped
    doc = stopped.as_dict()
    assert doc["blocks_final"] == doc["blocks_initial"]
    chosen = dreamplan.run(text, seed=3, out=tmp_path / "b", controller="servo", choose=2)
    assert chosen.executed and str(chosen.chosen) == "green on blue" and chosen.success and chosen.exit_code == 0
    with pytest.raises(DreamplanError, match="offers 2 alternatives; choose 1-2"):
        dreamplan.run(text, seed=3, out=tmp_path / "c", controller="servo", choose=3)


def test_imagine_returns_plan_json_typed(tmp_path):
    plan = dreamplan.imagine("put red on blue", seed=0, out=tmp_path / "i")
    assert isinstance(plan, PlanReport) and plan.ok and plan.exit_code == 0 and plan.verdict == "ok"
    assert [s.caption for s in plan.steps] == [
        "align over red",
        "grasp red",
        "lift red",
        "carry red over blue",
        "release red on blue",
    ]
    assert plan.contact_sheet == tmp_path / "i" / "imagined_contact_sheet.png" and plan.contact_sheet.is_file()
    assert json.loads((tmp_path / "i" / "plan.json").read_text()) == plan.as_dict()
    vague = dreamplan.imagine("put the leftmost block on the one farthest from you", seed=3, out=tmp_path / "v")
    assert vague.verdict == "ambiguous" and vague.exit_code == 3
    assert all(r.contact_sheet is not None and r.contact_sheet.is_file() for r in vague.readings)


def test_the_true_plan_without_a_model(tmp_path):
    report = dreamplan.run(goal="red:blue", seed=1, controller="servo", out=tmp_path / "o")
    assert report.success and report.verdict is None and report.exit_code == 0 and len(report.steps) == 5


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda out: dreamplan.run("", out=out), "the instruction is empty"),
        (lambda out: dreamplan.run("  \n", out=out), "the instruction is empty"),
        (lambda out: dreamplan.imagine(" ", out=out), "the instruction is empty"),
        (lambda out: dreamplan.run(out=out), "say what to do"),
        (lambda out: dreamplan.run("put red on blue", goal="red:blue", out=out), "not both"),
        (lambda out: dreamplan.run(42, out=out), "the instruction must be text"),
        (lambda out: dreamplan.run("put red on blue", choose=0, out=out), "from 1; got 0"),
        (lambda out: dreamplan.run("put red on blue", controller="rrt", out=out), "did you mean 'rrt-connect'"),
        (lambda out: dreamplan.run("put red on blue", replan=False, max_attempts=2, out=out), "no effect"),
        (lambda out: dreamplan.run(goal="red:blue", choose=1, out=out), "apply to instructions"),
    ],
)
def test_bad_input_raises_before_anything_is_created(tmp_path, call, message):
    with pytest.raises(DreamplanError, match=message):
        call(tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_run_s_settings_are_its_options_fields_given_whole_or_one_by_one(tmp_path):
    """run's keywords besides where and what are the fields of RunOptions: given as one
    ``options`` object, or one by one (which replace that field); any other keyword is a
    TypeError naming the valid ones, before anything is created."""
    from dataclasses import fields

    from dreamplan.api import RunArguments
    from dreamplan.execution.options import RunOptions

    assert set(RunArguments.__annotations__) == {"scene", "seed", "goal", "model", "out"} | {
        f.name for f in fields(RunOptions) if f.name != "scene_problems"
    }
    with pytest.raises(TypeError, match="unexpected keyword argument 'sede'; valid: options, on_step, scene, seed"):
        dreamplan.run("put red on blue", sede=2, out=tmp_path / "out")
    whole = RunOptions(controller="servo", faults=("drop",))
    with pytest.raises(DreamplanError, match="apply to instructions"):  # the faults came in the object
        dreamplan.run(goal="red:blue", options=whole, out=tmp_path / "out")
    report = dreamplan.run(goal="red:blue", seed=1, options=whole, faults=(), out=tmp_path / "o")
    assert report.success and report.as_dict()["controller"] == "servo"  # the object's controller, faults replaced
    assert not (tmp_path / "out").exists()


def test_import_dreamplan_stays_light():
    code = (
        "import sys, dreamplan; dreamplan.run, dreamplan.imagine; "
        "print(sorted(m for m in ('mujoco', 'onnxruntime', 'torch', 'numpy', 'PIL', 'rich') if m in sys.modules))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"
    with pytest.raises(AttributeError, match="no attribute 'plan'"):
        dreamplan.plan  # noqa: B018
