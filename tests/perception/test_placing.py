"""A block is put down over the block below as the camera sees it, and never pressed
into it: on a tower, placements each within the task's 1.5 cm add up until the tower
falls (found on the Panda's model, validation seed 141)."""

from __future__ import annotations

import json

import numpy as np

from dreamplan.perception.blocks import BlockSighting, locate_blocks
from dreamplan.geometry import quat_from_yaw_top_down, quat_to_mat
from dreamplan.perception.placing import PLACE_XY_LIMIT_M, checked_placement, held_offset
from dreamplan.tasks import BLOCK_SIZE, RELEASE_CLEARANCE, PoseGoal

QUAT = (0.0, 1.0, 0.0, 0.0)


def _seen(x: float, y: float, top: float) -> BlockSighting:
    return BlockSighting(np.array([x, y, top - BLOCK_SIZE / 2]), np.array([48.0, 48.0]), 120, top)


def test_a_goal_off_the_target_is_moved_over_it_and_a_low_release_raised_out_of_it():
    base = _seen(0.50, -0.18, 0.105)  # the top of a tower of three
    low = PoseGoal((0.512, -0.18, 0.117), QUAT, 1.0)  # 1.2 cm off, 5.5 mm below the lowest that does not press
    placed, note = checked_placement(low, "release", "blue", base)
    assert np.allclose(placed.position, (0.50, -0.18, 0.105 + BLOCK_SIZE / 2 + RELEASE_CLEARANCE))
    assert placed.quaternion == QUAT and placed.gripper == 1.0
    assert "moved 1.2 cm to put the block over blue's seen centre" in note and "raised" in note
    # a move keeps its height (it hovers above), only x and y come over the target
    hover = PoseGoal((0.512, -0.18, 0.20), QUAT, 0.0)
    moved, note = checked_placement(hover, "move", "blue", base)
    assert np.allclose(moved.position, (0.50, -0.18, 0.20)) and "raised" not in note


def test_a_goal_close_enough_and_high_enough_keeps_the_actors_position():
    base = _seen(0.50, -0.18, 0.105)
    near = 0.9 * PLACE_XY_LIMIT_M
    ok = PoseGoal((0.50 + near, -0.18, 0.105 + BLOCK_SIZE / 2 + 0.001), QUAT, 1.0)
    assert checked_placement(ok, "release", "blue", base) is None
    assert checked_placement(ok, "release", "blue", None) is None  # not seen: the actor's goal
    assert checked_placement(PoseGoal((0.6, -0.1, 0.02), QUAT, 1.0), "grasp", "blue", base) is None
    # just past the limit is moved
    far = PoseGoal((0.50 + 1.1 * PLACE_XY_LIMIT_M, -0.18, 0.2), QUAT, 0.0)
    assert checked_placement(far, "move", "blue", base) is not None


def test_a_block_held_off_the_grippers_centre_is_put_over_the_target_not_the_gripper():
    yaw = 0.3
    quat = tuple(float(v) for v in quat_from_yaw_top_down(yaw))
    x_axis = quat_to_mat(np.asarray(quat))[:2, 0]  # the gripper's x axis: the fingers' width direction
    grip = np.array([0.40, 0.05, 0.016])
    seen_before = _seen(*(grip[:2] + 0.009 * x_axis + 0.004 * np.array([-x_axis[1], x_axis[0]])), 0.035)
    held = held_offset(seen_before, grip, quat)  # along the closing axis the fingers centre the block
    assert abs(held - 0.009) < 1e-6
    assert held_offset(None, grip, quat) is None and held_offset(_seen(0.5, 0.05, 0.035), grip, quat) is None
    base = _seen(0.50, -0.18, 0.07)
    over = PoseGoal((0.50, -0.18, 0.09), quat, 1.0)  # the gripper over the centre: the block lands 0.9 cm off
    assert checked_placement(over, "release", "blue", base) is None
    placed, note = checked_placement(over, "release", "blue", base, held=0.018)  # 1.8 cm off: beyond the limit
    assert np.allclose(np.asarray(placed.position[:2]) + 0.018 * x_axis, (0.50, -0.18))
    assert "held 1.8 cm off the gripper's centre" in note


def test_the_check_reads_the_target_from_the_camera():
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=4, arrangement="stacked")  # blue stands on green
    blue = np.asarray(sim.block_positions()["blue"])
    seen = locate_blocks(sim.observe(), CameraModel.from_sim(sim))["blue"]
    low = PoseGoal((blue[0] + 0.015, blue[1], blue[2] + BLOCK_SIZE - 0.006), QUAT, 1.0)
    placed, _ = checked_placement(low, "release", "blue", seen)
    true_release = blue[2] + BLOCK_SIZE + RELEASE_CLEARANCE
    assert np.hypot(*(np.asarray(placed.position[:2]) - blue[:2])) < 0.003  # perception's error, not the actor's
    assert abs(placed.position[2] - true_release) < 0.003


def test_a_release_the_actor_puts_off_the_target_lands_on_it(tmp_path):
    """The whole closed loop: an actor whose move and release goals are 1.4 cm off and
    5 mm low (as the Panda's model's fourth storey) still places the block on its target."""
    from dreamplan.control.expert import expert_plan
    from dreamplan.control.registry import create
    from dreamplan.execution.options import RunOptions
    from dreamplan.execution.recovery import ClosedLoop, execute_with_recovery
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import Goal, placement_error

    sim = load_scene(seed=4, arrangement="stacked")  # blue on green: red goes on top of the two
    goal = Goal("red", "blue")
    steps = {s.subgoal: s.goal for s in expert_plan(goal, sim.block_poses())}

    def off(sg):
        g = steps[sg]
        if sg.verb in ("move", "release"):
            x, y, z = g.position
            return PoseGoal((x + 0.014, y, z - 0.005), g.quaternion, g.gripper)
        return g

    plan = list(steps)
    loop = ClosedLoop(off, sim.observe, CameraModel.from_sim(sim))
    run = execute_with_recovery(
        sim, goal, plan, create("servo"), loop=loop, options=RunOptions(replan=False, step_timeout_s=None)
    )
    xy, z = placement_error(goal, {c: np.asarray(p) for c, p in run.episode.blocks_final.items()})
    assert run.episode.success and xy < 0.005 and z < 0.003
    notes = [c["goal_note"] for a in run.attempts for c in a.checks if "goal_note" in c]
    assert any(n.startswith("move goal moved 1.") for n in notes)  # 1.4 cm, as the camera sees it
    assert any(n.startswith("release goal moved") and "raised" in n for n in notes)


def test_a_run_says_which_goals_the_camera_changed(cli, tmp_path):
    """The terminal names every goal the checks changed (report.json has them too), so a
    person comparing the plan's goals with the steps run sees why they differ."""
    scene = tmp_path / "stacked.xml"
    assert cli("scene", "save", "--seed", "4", "--arrangement", "stacked", "-o", str(scene)).exit_code == 0
    out = tmp_path / "run"
    res = cli("run", "put red on blue", "--scene", str(scene), "--yes", "--controller", "servo", "--out", str(out))
    assert res.exit_code == 0, res.stderr
    report = json.loads((out / "report.json").read_text())
    notes = [(c["step"], c["goal_note"]) for a in report["attempts"] for c in a["checks"] if "goal_note" in c]
    assert notes  # red goes on blue, which stands on green: the release is checked against blue's seen top
    shown = res.stdout + res.stderr
    for step, note in notes:
        assert f"camera check, step {step}: {note[:40]}" in shown
