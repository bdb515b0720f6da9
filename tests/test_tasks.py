import math

import numpy as np
import pytest

from dreamplan.errors import DreamplanError, UnknownNameError
from dreamplan.geometry import quat_angle, quat_from_yaw_top_down, quat_to_mat
from dreamplan.tasks import (
    BLOCK_SIZE,
    COLOURS,
    VERBS,
    BlockPose,
    Goal,
    PoseGoal,
    is_success,
    parse_goal,
    placement_error,
    true_plan,
    true_pose_goals,
)


def test_parse_goal_and_errors():
    assert parse_goal("Red:blue") == Goal("red", "blue")
    with pytest.raises(UnknownNameError, match=r"'bleu' \(did you mean 'blue'\?\); valid: blue, green, red, yellow"):
        parse_goal("red:bleu")
    with pytest.raises(DreamplanError, match="cannot be stacked on itself"):
        parse_goal("red:red")
    with pytest.raises(DreamplanError, match="PICK:PLACE"):
        parse_goal("red")


def test_true_plan_is_five_published_steps():
    plan = true_plan(Goal("red", "blue"))
    assert [s.verb for s in plan] == list(VERBS)
    assert [(s.to_obj, s.with_obj) for s in plan] == [
        ("red", None),
        ("red", None),
        ("red", "red"),
        ("blue", "red"),
        ("blue", "red"),
    ]


def _blocks():
    poses = {}
    for i, c in enumerate(COLOURS):
        yaw = 0.3 * i
        poses[c] = BlockPose(
            np.array([0.35 + 0.08 * i, -0.1 + 0.05 * i, BLOCK_SIZE / 2]),
            np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]),
        )
    return poses


def test_true_pose_goals_geometry():
    blocks = _blocks()
    goals = true_pose_goals(Goal("red", "blue"), blocks)
    red, blue = blocks["red"].position, blocks["blue"].position
    assert [g.gripper for g in goals] == [1.0, 0.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(goals[1].position, red)  # grasp at the block's centre
    assert goals[0].position[2] > goals[1].position[2] + 0.05  # align hovers above
    np.testing.assert_allclose(goals[4].position[:2], blue[:2])
    assert goals[4].position[2] == pytest.approx(blue[2] + BLOCK_SIZE, abs=0.005)
    for g in goals:  # all top-down: the approach axis points at the table
        assert quat_to_mat(np.array(g.quaternion))[:, 2] == pytest.approx([0, 0, -1], abs=1e-9)
    # the fingers close along a face normal of the block: yaw equal modulo 90 degrees
    gyaw = math.atan2(*quat_to_mat(np.array(goals[1].quaternion))[[1, 0], 0])
    assert (gyaw - blocks["red"].yaw) % (math.pi / 2) == pytest.approx(0, abs=1e-9) or (gyaw - blocks["red"].yaw) % (
        math.pi / 2
    ) == pytest.approx(math.pi / 2, abs=1e-9)


@pytest.mark.parametrize("dx, ok", [(0.014, True), (0.016, False)])
def test_success_threshold_xy(dx, ok):
    g = Goal("red", "blue")
    final = {"blue": [0.4, 0.0, 0.0175], "red": [0.4 + dx, 0.0, 0.0175 + BLOCK_SIZE]}
    xy, z = placement_error(g, final)
    assert xy == pytest.approx(dx)
    assert is_success(xy, z) is ok


@pytest.mark.parametrize("dz, ok", [(0.004, True), (-0.006, False)])
def test_success_threshold_z(dz, ok):
    g = Goal("green", "yellow")
    final = {"yellow": [0.5, 0.1, 0.0175], "green": [0.5, 0.1, 0.0175 + BLOCK_SIZE + dz]}
    assert is_success(*placement_error(g, final)) is ok


def test_block_beside_target_is_not_success():
    g = Goal("red", "blue")
    final = {"blue": [0.4, 0.0, 0.0175], "red": [0.4, 0.004, 0.0175]}  # on the table, not on top
    assert not is_success(*placement_error(g, final))


def test_pose_goal_validation():
    q = tuple(quat_from_yaw_top_down(0.0))
    with pytest.raises(DreamplanError, match="outside"):
        PoseGoal((0, 0, 0), q, 1.5)
    with pytest.raises(DreamplanError, match="unit norm"):
        PoseGoal((0, 0, 0), (1, 1, 0, 0), 1.0)
    assert quat_angle(np.array(q), quat_from_yaw_top_down(2 * math.pi)) == pytest.approx(0, abs=1e-6)
