"""Blocks the task does not move stay where they are, and a run that moves one says so.

Found by a new user: in a scene that starts with blue standing on green, "put blue on
red" grasped blue 1.5 cm below its centre, the fingers held green too, both were lifted,
green ended 17.7 cm away, and the run said SUCCESS (the placement criterion looks at
blue only)."""

from __future__ import annotations

import json

import numpy as np

from dreamplan.execution.report import DISTURBED_M, disturbed_blocks
from dreamplan.perception.grasp import STACKED_GRASP_BELOW_M, stacked_grasp
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import PoseGoal


def test_a_grasp_of_a_block_on_another_closes_at_its_own_height():
    sim = load_scene(seed=4, arrangement="stacked")  # blue stands on green
    blocks = sim.block_positions()
    assert blocks["blue"][2] > 0.05 and abs(blocks["blue"][0] - blocks["green"][0]) < 0.01
    obs, cam = sim.observe(), CameraModel.from_sim(sim)
    x, y, z = blocks["blue"]
    low = PoseGoal((x, y, z - 0.015), (0.0, 1.0, 0.0, 0.0), 0.0)
    raised, note = stacked_grasp(low, "blue", obs, cam)
    assert abs(raised.position[2] - (z - STACKED_GRASP_BELOW_M)) < 0.004  # the seen centre, within perception's error
    assert raised.position[:2] == low.position[:2] and "blue stands on another block" in note
    # high enough already, or a block on the table: the actor's goal is kept
    assert stacked_grasp(PoseGoal((x, y, z), low.quaternion, 0.0), "blue", obs, cam) is None
    r = blocks["red"]
    assert (
        r[2] < 0.03
        and stacked_grasp(PoseGoal((r[0], r[1], r[2] - 0.015), low.quaternion, 0.0), "red", obs, cam) is None
    )


def test_putting_the_top_block_of_a_stack_elsewhere_leaves_the_block_below(cli, tmp_path):
    scene = tmp_path / "stacked.xml"
    assert cli("scene", "save", "--seed", "4", "--arrangement", "stacked", "-o", str(scene)).exit_code == 0
    res = cli(
        "run",
        "put blue on red",
        "--scene",
        str(scene),
        "--yes",
        "--controller",
        "servo",
        "--json",
        "--out",
        str(tmp_path / "run"),
    )
    report = json.loads(res.stdout)
    assert res.exit_code == 0 and report["success"] and report["disturbed"] == {}, report.get("message")
    green0, green1 = (np.asarray(report[k]["green"]) for k in ("blocks_initial", "blocks_final"))
    assert np.linalg.norm(green1 - green0) < 0.005
    notes = [c["goal_note"] for a in report["attempts"] for c in a["checks"] if "goal_note" in c]
    assert notes and "raised" in notes[0]


def test_a_block_moved_that_the_task_does_not_move_is_named():
    start = {"red": [0.5, 0.0, 0.0175], "green": [0.4, 0.2, 0.0175], "blue": [0.4, -0.2, 0.0175]}
    end = {"red": [0.4, -0.2, 0.0525], "green": [0.5, 0.05, 0.0175], "blue": [0.405, -0.2, 0.0175]}
    assert disturbed_blocks(start, end, {"red"}) == {"green": 18.03}  # blue, 0.5 cm, is within DISTURBED_M
    assert DISTURBED_M == 0.02 and disturbed_blocks(start, end, {"red", "green"}) == {}


def test_the_report_of_a_placement_that_moved_another_block_is_no_success():
    from dreamplan.execution.episode import EpisodeResult
    from dreamplan.execution.report import ReportSource, build_report
    from dreamplan.tasks import Goal

    start = {"red": [0.5, 0.0, 0.0175], "green": [0.4, 0.2, 0.0175], "blue": [0.4, -0.2, 0.0175]}
    end = {"red": [0.4, -0.2, 0.0525], "green": [0.5, 0.05, 0.0175], "blue": [0.4, -0.2, 0.0175]}
    ep = EpisodeResult(Goal("red", "blue"), [], start, end, 0.001, 0.001, True, 1.0, 1.0)
    args = dict(
        plan=[],
        mode="instruction",
        instruction="put red on blue",
        source=ReportSource(0, "seed:0", "servo"),
        images={},
        timings={},
    )
    report = build_report(episode=ep, **args)
    assert report["placement_success"] is True and report["success"] is False
    assert report["disturbed"] == {"green": 18.03} and "green moved 18.0 cm" in report["message"]
    # a block a fault pushed is the fault's doing, not the robot's
    pushed = build_report(episode=ep, extra={"faults": [{"fault": "moved-target", "block": "green"}]}, **args)
    assert pushed["success"] is True and pushed["disturbed"] == {}
