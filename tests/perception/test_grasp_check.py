"""A grasp closes the fingers around the block as the camera sees it: goals a
centimetre or more off make fingers meet the cube (no motion plan) or close beside it
(a Panda model trained for half as long, docs/benchmarks.md)."""

from __future__ import annotations

import numpy as np

from dreamplan.perception.blocks import BlockSighting, locate_blocks
from dreamplan.perception.grasp import GRASP_XY_LIMIT_M, STACKED_GRASP_BELOW_M, checked_grasp
from dreamplan.tasks import BLOCK_SIZE, PoseGoal

QUAT = (0.0, 1.0, 0.0, 0.0)


def _seen(x: float, y: float, centre_z: float) -> BlockSighting:
    return BlockSighting(np.array([x, y, centre_z]), np.array([48.0, 48.0]), 120, centre_z + BLOCK_SIZE / 2)


def test_a_grasp_off_the_block_comes_over_its_centre_and_up_to_it():
    red = _seen(0.45, 0.10, BLOCK_SIZE / 2)
    off = PoseGoal((0.45 + 0.012, 0.10 - 0.009, BLOCK_SIZE / 2 - 0.008), QUAT, 0.0)  # 1.5 cm off, 8 mm low
    aimed, note = checked_grasp(off, "red", red)
    assert np.allclose(aimed.position, (0.45, 0.10, BLOCK_SIZE / 2 - STACKED_GRASP_BELOW_M))
    assert aimed.quaternion == QUAT and aimed.gripper == 0.0  # the actor's yaw and gripper command stay
    assert note == (
        "grasp goal moved 1.5 cm over red's seen centre (limit 0.875 cm) "
        "and raised 0.5 cm to 3 mm below red's seen centre"
    )


def test_a_goal_close_to_the_centre_and_not_low_keeps_the_actors_position():
    red = _seen(0.45, 0.10, BLOCK_SIZE / 2)
    near = PoseGoal((0.45 + 0.9 * GRASP_XY_LIMIT_M, 0.10, BLOCK_SIZE / 2 - 0.002), QUAT, 0.0)  # 2 mm low: kept
    assert checked_grasp(near, "red", red) is None
    assert checked_grasp(near, "red", None) is None  # not seen: the actor's goal
    low = PoseGoal((0.45, 0.10, BLOCK_SIZE / 2 - 0.004), QUAT, 0.0)  # 4 mm low: raised
    assert checked_grasp(low, "red", red) is not None
    just_past = PoseGoal((0.45, 0.10 + 1.1 * GRASP_XY_LIMIT_M, BLOCK_SIZE / 2), QUAT, 0.0)
    assert checked_grasp(just_past, "red", red) is not None


def test_a_block_on_another_is_left_to_the_stacked_check_for_its_height():
    on_green = _seen(0.45, 0.10, 1.5 * BLOCK_SIZE)
    low = PoseGoal((0.45 + 0.012, 0.10, 1.5 * BLOCK_SIZE - 0.012), QUAT, 0.0)
    aimed, note = checked_grasp(low, "red", on_green)
    assert np.allclose(aimed.position, (0.45, 0.10, 1.5 * BLOCK_SIZE - 0.012)) and "raised" not in note


def test_the_check_reads_the_block_from_the_camera():
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=6)
    green = np.asarray(sim.block_positions()["green"])
    seen = locate_blocks(sim.observe(), CameraModel.from_sim(sim))["green"]
    off = PoseGoal((green[0] - 0.02, green[1] + 0.01, green[2] - 0.01), QUAT, 0.0)
    aimed, _ = checked_grasp(off, "green", seen)
    assert np.hypot(*(np.asarray(aimed.position[:2]) - green[:2])) < 0.003  # perception's error, not the actor's
    assert abs(aimed.position[2] - green[2]) < 0.005


def test_a_grasp_the_actor_puts_off_the_block_still_picks_and_places_it():
    """The whole closed loop: an actor whose align and grasp goals are 1.6 cm off and
    whose grasp is 12 mm low still grasps the block and places it (without the check
    the fingers close beside it); the run's checks say why. Only the grasp is checked:
    the align hovers where the actor put it."""
    from dreamplan.control.expert import expert_plan
    from dreamplan.control.registry import create
    from dreamplan.execution.options import RunOptions
    from dreamplan.execution.recovery import ClosedLoop, execute_with_recovery
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import Goal

    sim = load_scene(seed=6)
    goal = Goal("green", "yellow")
    steps = {s.subgoal: s.goal for s in expert_plan(goal, sim.block_poses())}

    def off(sg):
        g = steps[sg]
        if sg.verb in ("align", "grasp"):
            x, y, z = g.position
            return PoseGoal((x + 0.016, y, z - (0.012 if sg.verb == "grasp" else 0.0)), g.quaternion, g.gripper)
        return g

    loop = ClosedLoop(off, sim.observe, CameraModel.from_sim(sim))
    run = execute_with_recovery(
        sim, goal, list(steps), create("servo"), loop=loop, options=RunOptions(replan=False, step_timeout_s=None)
    )
    assert run.episode.success
    notes = [c["goal_note"] for a in run.attempts for c in a.checks if "goal_note" in c]
    assert any(n.startswith("grasp goal moved 1.") and "raised" in n for n in notes)
