"""The sequence conditions of dreamplan eval: names, seeds and tasks, short oracle runs,
the aggregation of placements in a row, failure classes, and plan sheets in rows of five."""

import json

import numpy as np
import pytest

from dreamplan.errors import DreamplanError
from dreamplan.evaluation.metrics import FAILURE_CLASSES, in_order_rates, placements_in_a_row
from dreamplan.evaluation.runner import EvalConfig, expand_conditions
from dreamplan.evaluation.conditions import REGISTRY, SEQUENCE_CONDITIONS, condition, model_free, stacked_task
from dreamplan.execution.options import RunOptions
from dreamplan.evaluation.sequences import (
    aggregate_sequence,
    classify_sequence_failure,
    sequence_condition,
    sequence_instruction,
    sequence_task,
)
from dreamplan.tasks import Goal, Subgoal, Task, true_plan


# -- names -------------------------------------------------------------------------------
def test_sequences_expands_to_every_sequence_condition_and_all_stays_the_published_four():
    seq = expand_conditions("sequences")
    assert seq == SEQUENCE_CONDITIONS and len(seq) == 13 and seq[-1] == "stacked"
    assert {c for c in seq if c != "stacked"} == {
        f"sequence:{k}:{f}" for k in (1, 2, 3) for f in ("oracle", "gt-action", "template", "natural")
    }
    assert expand_conditions("all") == ("oracle", "gt-action", "template", "natural")
    assert expand_conditions("sequence:2") == tuple(
        f"sequence:2:{f}" for f in ("oracle", "gt-action", "template", "natural")
    )
    assert expand_conditions("all,sequences,stacked")[4:] == SEQUENCE_CONDITIONS  # no repeats
    assert expand_conditions("sequence:7") == ("sequence:7",)  # left for run_eval to refuse
    for name, parts in (("sequence:3:natural", (3, "natural", "flat")), ("stacked", (1, "template", "stacked"))):
        c = sequence_condition(name)
        assert (c.k, c.source, c.arrangement) == parts and c is condition(name)
    for bad in ("sequence:4:oracle", "sequence:0:template", "sequence:2:spoken", "sequence:2", "template"):
        with pytest.raises(DreamplanError, match="not a sequence condition"):
            sequence_condition(bad)
    assert model_free("oracle") and model_free("sequence:2:oracle")
    assert not model_free("sequence:2:template") and not model_free("stacked")


def test_run_eval_refuses_an_unknown_sequence_condition_before_any_work(tmp_path):
    from dreamplan.evaluation.runner import run_eval

    with pytest.raises(DreamplanError, match=r"unknown condition 'sequence:4:oracle'"):
        run_eval(EvalConfig(models=("none",), conditions=("sequence:4:oracle",)), tmp_path / "out")
    with pytest.raises(DreamplanError, match=r"did you mean 'sequence:2:natural'"):
        run_eval(EvalConfig(models=("none",), conditions=("sequence:2:natrual",)), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_oracle_sequences_run_once_whatever_the_models():
    cfg = EvalConfig(models=("a", "b"), conditions=("sequence:2:oracle", "sequence:2:template"), episodes=3)
    jobs = cfg.jobs()
    assert [j for j in jobs if j[1] == "sequence:2:oracle"] == [
        ("a", "sequence:2:oracle", s) for s in (10000, 10001, 10002)
    ]
    assert len([j for j in jobs if j[1] == "sequence:2:template"]) == 6


# -- tasks and seeds -------------------------------------------------------------------------
def test_flat_sequence_tasks_are_seeded_and_doable_in_order():
    from dreamplan.tasks import sequence_problems

    for k in (1, 2, 3):
        for seed in range(10000, 10020):
            task, below, arrangement = sequence_task(f"sequence:{k}:template", seed)
            assert len(task) == k and below == {} and arrangement == "flat"
            assert sequence_problems(task) == []
            assert sequence_task(f"sequence:{k}:natural", seed)[0] == task  # the same task in every family
        if k == 3:  # from a flat scene three placements are a four-block tower
            from dreamplan.language.sequences import tower_of

            assert tower_of(task) is not None and len(set(tower_of(task))) == 4


def test_stacked_condition_puts_a_free_block_on_the_top_of_a_tower_of_two():
    from dreamplan.sim.loader import load_scene
    from dreamplan.sim.scene import sample_layout
    from dreamplan.tasks import BLOCK_SIZE

    seeds = condition("stacked").seeds(10000, 12)
    assert len(seeds) == 12 and seeds == sorted(seeds) and seeds[0] >= 10000
    skipped = [s for s in range(10000, seeds[-1]) if s not in seeds]
    assert skipped, "some seeds start with a tower of three"
    for s in skipped:
        assert len(sample_layout(s, "stacked").stacked_on) == 2 and stacked_task(s) is None
        with pytest.raises(DreamplanError, match="tower of three"):
            sequence_task("stacked", s)
    picks = set()
    for s in seeds:
        task, on, arrangement = sequence_task("stacked", s)
        assert arrangement == "stacked" and len(task) == 1 and on == sample_layout(s, "stacked").stacked_on
        ((top, bottom),) = on.items()
        g = task.first
        assert g.place == top and g.pick not in on and g.pick not in on.values()
        picks.add(g.pick)
    assert len(picks) > 1
    sim = load_scene(seed=seeds[0], arrangement="stacked")  # the scene really has that tower
    task, on, _ = sequence_task("stacked", seeds[0])
    ((top, bottom),) = on.items()
    pos = sim.block_positions()
    assert abs(pos[top][2] - pos[bottom][2] - BLOCK_SIZE) < 0.005
    assert abs(pos[task.first.pick][2] - pos[bottom][2]) < 0.005  # X stands on the table


def test_sequence_instructions_name_the_task_and_natural_may_use_held_out_phrasing():
    task = Task.of(("red", "blue"), ("green", "red"), ("yellow", "green"))
    from dreamplan.language.sequences import templated_sequence

    for seed in range(10000, 10010):
        t = sequence_instruction(task, "template", seed)
        assert t.family == "templated" and t.rules[0].startswith("seq_")
        assert t == templated_sequence(task, np.random.default_rng([seed, 5]))  # seeded, from sequences.py
    held = [sequence_instruction(task, "natural", s).held_out for s in range(10000, 10060)]
    assert any(held) and not all(held)
    one = sequence_instruction(Task.of(("red", "blue")), "template", 10000)
    assert "red" in one.text and "blue" in one.text and "then" not in one.text
    with pytest.raises(DreamplanError, match="no instruction"):
        sequence_instruction(task, "oracle", 10000)


# -- short oracle runs -------------------------------------------------------------------------
@pytest.mark.parametrize("k", [1, 2, 3])
def test_oracle_sequence_episodes_succeed_with_per_placement_records(k):
    from dreamplan.evaluation.runner import evaluate_episode

    for seed in (10000, 10001):
        rec = evaluate_episode((None, f"sequence:{k}:oracle", seed), RunOptions(controller="servo", replan=False))
        task, _, _ = sequence_task(f"sequence:{k}:oracle", seed)
        assert rec["model"] is None and rec["k"] == k and rec["outcome"] == "executed"
        assert rec["task"] == task.as_dict()["placements"]
        assert rec["success"], rec.get("failure")
        assert [(p["pick"], p["place"]) for p in rec["placements"]] == [(g.pick, g.place) for g in task.placements]
        assert all(p["done_in_order"] and p["xy_cm"] < 1.5 and p["z_cm"] < 0.5 for p in rec["placements"])
        assert rec["placements_in_a_row"] == k and rec["placement_attempts"] == [[5]] * k
        assert len(rec["steps"]) == 5 * k and rec["plan"] == rec["true_plan"]
        assert set(rec["final_errors_cm"]) == {g.pick for g in task.placements}
        assert max(s["error_cm"] for s in rec["steps"]) < 0.5
        assert "failure" not in rec and json.loads(json.dumps(rec)) == rec


def test_a_run_of_oracle_sequences_writes_the_tables_and_the_plot(tmp_path):
    from dreamplan.evaluation.runner import run_eval

    cfg = EvalConfig(models=("unused",), conditions=("sequence:2:oracle",), episodes=1, controller="servo")
    res = run_eval(cfg, tmp_path, workers=1)
    e = res["sequence:2:oracle"]
    assert e["successes"] == 1 and e["sequence"]["in_a_row_mean"] == 2.0
    assert [p["rate"] for p in e["sequence"]["in_order"]] == [1.0, 1.0]
    md = (tmp_path / "results.md").read_text()
    assert "## Sequences" in md and "| sequence:2:oracle | — | 1 | 100.0" in md
    assert "## Execution" not in md  # a run of sequences only: no empty published tables
    assert "--condition sequence:2:oracle" in md
    assert (tmp_path / "sequences.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "results.json").read_text())["aggregates"]["sequence:2:oracle"]["episodes"] == 1


# -- aggregation and failure classes on synthetic records -------------------------------------------
def _rec(success, done, seed=10000, outcome="executed", failure=None, k=3):
    placements = [{"pick": "x", "place": "y", "done_in_order": d, "xy_cm": 0.1, "z_cm": 0.1} for d in done]
    r = {
        "model": "m",
        "condition": f"sequence:{k}:template",
        "seed": seed,
        "k": k,
        "success": success,
        "placements": placements,
        "outcome": outcome,
        "wall_s": 1.0,
        "steps": [],
        "placement_error_cm": {"xy": 0.1, "z": 0.1},
    }
    if failure:
        r["failure"] = failure
    return r


def test_placements_in_a_row_counts_the_leading_placements_done_in_order():
    assert placements_in_a_row([]) == 0
    assert placements_in_a_row([{"done_in_order": True}, {"done_in_order": False}, {"done_in_order": True}]) == 1
    assert placements_in_a_row([{"done_in_order": True}] * 3) == 3
    assert placements_in_a_row([{"done_in_order": False}, {"done_in_order": True}]) == 0
    rates = in_order_rates([[{"done_in_order": True}] * 3, [{"done_in_order": True}], []], 3)
    assert [r["successes"] for r in rates] == [2, 1, 1] and rates[0]["rate"] == pytest.approx(2 / 3)
    assert rates[2]["ci95"][0] < 1 / 3 < rates[2]["ci95"][1]


def test_aggregate_sequence_on_known_records():
    rs = [
        _rec(True, [True, True, True], 10000),
        _rec(False, [True, True, False], 10001, failure="placement off"),
        _rec(False, [True, False, False], 10002, failure="grasp missed"),
        _rec(False, [False, False, False], 10003, outcome="refused", failure="wrong subgoal or object"),
    ]
    e = aggregate_sequence(rs)
    assert e["episodes"] == 4 and e["successes"] == 1 and e["success_rate"] == 0.25
    assert e["ci95"][0] < 0.25 < e["ci95"][1]
    s = e["sequence"]
    assert [p["successes"] for p in s["in_order"]] == [3, 2, 1]
    assert s["in_a_row_mean"] == pytest.approx((3 + 2 + 1 + 0) / 4)
    assert s["in_a_row_counts"] == [1, 1, 1, 1]
    assert s["outcomes"] == {"executed": 3, "refused": 1, "wrong reading": 0, "wrong plan": 0}
    assert e["failures"]["placement off"] == 1 and e["failures"]["grasp missed"] == 1
    assert set(e["failures"]) == set(FAILURE_CLASSES) and e["seeds"] == [10000, 10003]
    from dreamplan.evaluation.sequences import sequence_markdown

    md = "\n".join(sequence_markdown({"m:sequence:3:template": e}))
    assert "| sequence:3:template | m | 4 | 25.0 (" in md and "| 0.50 (" not in md and "| 1.50 |" in md


def _executed(task, done, held, errors, oks=None, attempts=None):
    steps = [{**sg.as_dict(), "ok": True} for g in task.placements for sg in true_plan(g)]
    for i in oks or []:
        steps[i]["ok"] = False
    return {
        "success": False,
        "outcome": "executed",
        "task": task.as_dict()["placements"],
        "plan": [sg.as_dict() for g in task.placements for sg in true_plan(g)],
        "true_plan": [sg.as_dict() for g in task.placements for sg in true_plan(g)],
        "steps": steps,
        "held_after_step": held,
        "placement_attempts": attempts or [[5]] * len(task),
        "placements": [
            {**g.as_dict(), "done_in_order": d, "xy_cm": e[0], "z_cm": e[1]}
            for g, d, e in zip(task.placements, done, errors)
        ],
    }


def test_a_failed_sequence_is_classified_by_its_first_placement_not_done_in_order():
    task = Task.of(("red", "blue"), ("green", "red"))
    good = [None, "red", "red", "red", None]
    # the second grasp missed
    rec = _executed(task, [True, False], good + [None, None, None, None, None], [(0.1, 0.1), (8.0, 3.0)])
    assert classify_sequence_failure(rec) == "grasp missed"
    # the second placement landed beside its target
    rec = _executed(task, [True, False], good + [None, "green", "green", "green", None], [(0.1, 0.1), (2.5, 0.1)])
    assert classify_sequence_failure(rec) == "placement off"
    # the second block is on red, but red was knocked off blue
    rec = _executed(task, [True, False], good + [None, "green", "green", "green", None], [(3.0, 3.5), (0.2, 0.1)])
    assert classify_sequence_failure(rec) == "stack disturbed"
    # not executed, or another plan: wrong subgoal or object
    assert classify_sequence_failure({**rec, "outcome": "wrong reading"}) == "wrong subgoal or object"
    assert classify_sequence_failure({**rec, "plan": rec["plan"][:5]}) == "wrong subgoal or object"
    with pytest.raises(ValueError):
        classify_sequence_failure({"success": True})


# -- pictures in rows of five --------------------------------------------------------------------------
def _fake_plan(task, side=48):
    from dreamplan.planner.planner import ImaginedPlan, ImaginedStep
    from dreamplan.tasks import PoseGoal

    goal = PoseGoal((0.5, 0.0, 0.1), (1.0, 0.0, 0.0, 0.0), 1.0)
    rng = np.random.default_rng(0)
    steps = [
        ImaginedStep(
            sg,
            0.9,
            (0.9, 1.0, 1.0),
            goal,
            rng.integers(0, 255, (side, side, 3), dtype=np.uint8),
            rng.uniform(0, 1, (side, side)),
        )
        for g in task.placements
        for sg in true_plan(g)
    ]
    return ImaginedPlan(str(task), [], [], steps, 0.01)


def test_plan_rows_put_one_placement_per_row_and_at_most_five_steps():
    from dreamplan.pictures.images import plan_rows

    plan = [sg for g in (Goal("red", "blue"), Goal("green", "red"), Goal("yellow", "green")) for sg in true_plan(g)]
    assert plan_rows(plan) == [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9], [10, 11, 12, 13, 14]]
    odd = [Subgoal("align", "red", None)] * 7 + [Subgoal("release", "blue", "red"), Subgoal("align", "green", None)]
    assert plan_rows(odd) == [[0, 1, 2, 3, 4], [5, 6, 7], [8]]
    assert plan_rows([]) == [[]]


def test_a_placement_tried_again_is_captioned_again_not_as_the_next_placement():
    # executed steps of "put blue on red": the release failed, the re-plan tried the same placement twice more
    from dreamplan.pictures.images import plan_rows, row_labels

    steps = [sg for _ in range(3) for sg in true_plan(Goal("blue", "red"))]
    assert row_labels(steps, plan_rows(steps)) == [
        "placement 1:\nblue on red",
        "again:\nblue on red",
        "again:\nblue on red",
    ]
    task = [sg for g in (Goal("red", "blue"), Goal("green", "red")) for sg in true_plan(g)]
    assert row_labels(task, plan_rows(task)) == ["placement 1:\nred on blue", "placement 2:\ngreen on red"]


@pytest.mark.parametrize("k", [1, 3])
def test_the_imagined_contact_sheet_has_rows_of_five_steps(tmp_path, k):
    from PIL import Image

    from dreamplan.execution.pipeline import write_imagined

    task = Task.of(*[("red", "blue"), ("green", "red"), ("yellow", "green")][:k])
    view = np.full((96, 96, 3), 120, np.uint8)
    out = write_imagined(_fake_plan(task), view, tmp_path)
    assert len(out["steps"]) == 5 * k and (tmp_path / "imagined_15_release.png").exists() == (k == 3)
    with Image.open(out["contact_sheet"]) as sheet:
        px = np.asarray(sheet.convert("RGB"))
    cap, pad = 34, 6  # dreamplan.pictures.images.contact_sheet's caption band and gap [px]
    assert px.shape[1] == 6 * (96 + pad) + pad  # the current view, then five steps
    assert px.shape[0] == k * (96 + cap + pad) + pad  # one row per placement
    if k == 3:  # rows after the first start with a blank tile
        assert np.all(px[pad + (96 + cap + pad) + 10, pad + 10] == 238)
        assert np.all(px[pad + 10, pad + 10] == 120)


def test_the_alternatives_sheet_and_the_failure_strip_of_a_long_plan(tmp_path):
    from PIL import Image

    from dreamplan.evaluation.sequences import sequence_strip
    from dreamplan.execution.pipeline import write_alternatives
    from dreamplan.planner.verdict import Alternative, Verdict

    task = Task.of(("red", "blue"), ("green", "red"), ("yellow", "green"))
    plan = _fake_plan(task)
    view = np.full((96, 96, 3), 120, np.uint8)
    # an ok verdict of one reading has no sheet of its own (imagined_contact_sheet.png shows it); asked, it has
    (sheet,) = write_alternatives(
        Verdict("ambiguous", "", (Alternative("red", "blue", 0.9, "x", plan),)), view, tmp_path
    )
    with Image.open(sheet) as im:
        w, h = im.size
    assert w == 6 * 102 + 6 and h > 3 * (96 + 40)  # three rows under the title
    rec = _executed(task, [True, False, False], [None] * 8, [(0.1, 0.1), (5.0, 2.0), (5.0, 2.0)], attempts=[[5], [3]])
    rec.update(
        condition="sequence:3:template",
        seed=10000,
        model="m",
        failure="grasp missed",
        placements_in_a_row=1,
        instruction={"text": "build a tower"},
    )
    path = sequence_strip(rec, [view] * 9, [s.rgb for s in plan.steps], tmp_path / "failures")
    with Image.open(path) as strip:
        w, h = strip.size
    side = 2 * 96  # the strip is drawn at twice the size
    assert w == 6 * (side + 6) + 6
    assert 6 * (side + 34 + 6) < h < 7 * (side + 34 + 6)  # per placement a row imagined and a row real
    path = sequence_strip(rec, [view] * 9, [], tmp_path / "failures")  # nothing imagined (oracle, gt-action)
    with Image.open(path) as strip:
        assert 3 * (side + 34 + 6) < strip.size[1] < 4 * (side + 34 + 6)  # the real rows only


# -- the model conditions run (whatever the shipped model makes of them) -------------------------------
@pytest.mark.parametrize("condition", ["sequence:1:template", "sequence:2:natural", "stacked"])
def test_model_sequence_episodes_give_consistent_records(condition, tmp_path):
    from dreamplan.evaluation.runner import evaluate_episode
    from dreamplan.evaluation.sequences import OUTCOMES
    from dreamplan.planner.planner import default_model_dir

    model = str(default_model_dir())
    seed = REGISTRY[condition].seeds(10000, 1)[0]
    rec = evaluate_episode(
        (model, condition, seed), RunOptions(controller="servo", replan=False), gallery_dir=str(tmp_path)
    )
    task, _, _ = sequence_task(condition, seed)
    assert rec["model"] == model and rec["outcome"] in OUTCOMES and rec["instruction"]["text"]
    assert [(p["pick"], p["place"]) for p in rec["placements"]] == [(g.pick, g.place) for g in task.placements]
    assert rec["placements_in_a_row"] == placements_in_a_row(rec["placements"])
    assert "reading" in rec.get("verdict", {"reading": []})
    if rec["outcome"] != "executed":  # refused, or read or planned as another task: nothing moved
        assert not rec["success"] and rec["steps"] == [] and rec["placements_in_a_row"] == 0
        assert rec["failure"] == "wrong subgoal or object" and rec["refused"]
    else:
        assert rec["verdict"]["kind"] == "ok" and rec["verdict"]["top_correct"]
        assert rec["plan_latency_ms"] > 0 and len(rec["steps"]) >= 1
        assert (
            rec["success"] == (rec["placements_in_a_row"] == len(task) and rec.get("start_tower_kept", True))
            or not rec["success"]
        )
    if condition == "stacked" and rec["outcome"] == "executed":
        assert "start_tower_kept" in rec
    if not rec["success"]:
        assert rec["failure"] in FAILURE_CLASSES and (tmp_path / rec["gallery"].rsplit("/", 1)[1]).is_file()


def test_the_reading_of_an_alternative_of_one_and_of_several_placements():
    from dreamplan.evaluation.sequences import _reading
    from dreamplan.planner.verdict import Alternative

    assert _reading(Alternative("red", "blue", 0.9)) == (("red", "blue"),)
    two = (("red", "blue"), ("green", "red"))
    assert _reading(Alternative("red", "blue", 0.9, then=(("green", "red"),))) == two
