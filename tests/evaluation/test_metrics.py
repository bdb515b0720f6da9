"""Metrics on tiny synthetic cases whose answers are known."""

import pytest

from dreamplan.evaluation.metrics import classify_failure, horizon_accuracy, wilson_interval
from dreamplan.tasks import BLOCK_SIZE, Goal, is_success, placement_error

PLAN = [
    {"verb": v, "to_obj": o, "with_obj": w}
    for v, o, w in [
        ("align", "red", None),
        ("grasp", "red", None),
        ("lift", "red", "red"),
        ("move", "blue", "red"),
        ("release", "blue", "red"),
    ]
]


@pytest.mark.parametrize("offset_cm, ok", [(1.4, True), (1.6, False)])
def test_placement_offset_decides_success(offset_cm, ok):
    final = {"blue": [0.45, 0.05, BLOCK_SIZE / 2], "red": [0.45, 0.05 + offset_cm / 100, 1.5 * BLOCK_SIZE]}
    assert is_success(*placement_error(Goal("red", "blue"), final)) is ok


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(90, 100)
    assert lo == pytest.approx(0.8256, abs=1e-3) and hi == pytest.approx(0.9448, abs=1e-3)
    assert wilson_interval(100, 100)[1] == pytest.approx(1.0) and wilson_interval(0, 10)[0] == pytest.approx(0.0)
    assert wilson_interval(100, 100)[0] == pytest.approx(0.963, abs=1e-3)


def test_horizon_accuracy():
    wrong = [dict(p) for p in PLAN]
    wrong[3] = {"verb": "move", "to_obj": "green", "with_obj": "red"}
    acc = horizon_accuracy(wrong, PLAN)
    assert [a["tuple"] for a in acc] == [True, True, True, False, True]
    assert acc[3] == {"verb": True, "to_obj": False, "with_obj": True, "tuple": False}


def _ep(**kw):
    base = {
        "success": False,
        "goal": {"pick": "red", "place": "blue"},
        "plan": PLAN,
        "true_plan": PLAN,
        "steps": [{"message": ""}] * 5,
        "held_after_step": [None, "red", "red", "red", None],
        "placement_error_cm": {"xy": 0.2, "z": 0.1},
    }
    base.update(kw)
    return base


@pytest.mark.parametrize(
    "kw, cls",
    [
        (dict(plan=PLAN[:4] + [{"verb": "release", "to_obj": "green", "with_obj": "red"}]), "wrong subgoal or object"),
        (
            dict(steps=[{"failure": "none"}, {"failure": "planning_timeout", "message": "no path"}]),
            "planner failure or time-out",
        ),
        (dict(steps=[{"failure": "unreachable", "message": "IK failed"}]), "planner failure or time-out"),
        (dict(steps=[{"failure": "goal_in_collision", "message": "IK failed"}]), "planner failure or time-out"),
        (dict(steps=[{"failure": "controller_error", "message": "raised ZeroDivisionError"}]), "controller error"),
        (dict(steps=[{"failure": "step_timeout", "message": "hung"}]), "controller error"),
        # the words today's controllers use decide nothing: only the failure kind does
        (dict(steps=[{"failure": "other", "message": "planner out of reach collision"}]), "other"),
        (
            dict(
                steps=[{"failure": "none"}, {"failure": "stopped_short", "message": "stopped 2 cm away"}],
                held_after_step=[None, None],
            ),
            "grasp missed",
        ),
        (dict(held_after_step=[None, None, None, None, None]), "grasp missed"),
        (dict(held_after_step=[None, "red", "red", None, None]), "block dropped"),
        (dict(placement_error_cm={"xy": 1.6, "z": 0.1}), "placement off"),
        ({}, "other"),
    ],
)
def test_failure_classes(kw, cls):
    assert classify_failure(_ep(**kw)) == cls


def test_classify_refuses_a_success():
    with pytest.raises(ValueError):
        classify_failure(_ep(success=True))


def test_a_plan_that_ends_early_is_wrong_at_the_steps_it_lacks():
    """A model that ends its plan after four steps (seen on held-out looks): the fifth
    step counts as wrong, and the evaluation's summary of such records still adds up."""
    from dreamplan.evaluation.runner import _accuracy

    acc = horizon_accuracy(PLAN[:4], PLAN)
    assert len(acc) == len(PLAN) and acc[3]["tuple"] and not any(acc[4].values())
    short = {"horizon_accuracy": acc[:4]}  # a record written before: four entries
    full = {"horizon_accuracy": horizon_accuracy(PLAN, PLAN)}
    summary = _accuracy([short, full, {"refused": "x"}])
    assert (
        len(summary) == 5
        and summary[0]["tuple"] == pytest.approx(2 / 3, abs=1e-4)
        and summary[4]["tuple"] == pytest.approx(1 / 3, abs=1e-4)
    )
