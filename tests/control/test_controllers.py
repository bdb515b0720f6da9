import numpy as np
import pytest

from dreamplan.control import registry
from dreamplan.control.conformance import ConformanceError, check_controller
from dreamplan.control.base import ControlResult, Controller, FailureKind, Recorder
from dreamplan.execution.episode import execute_plan
from dreamplan.control.expert import expert_plan
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import Goal, PoseGoal

BUILT_INS = ("rrt-connect", "servo")


def test_built_ins_are_registered_through_entry_points():
    found = registry.entries()
    for name in BUILT_INS:
        assert name in found and found[name].package == "dreamplan"
        assert found[name].value.startswith("dreamplan_controllers.")


@pytest.mark.parametrize("name", sorted(registry.entries()))
def test_every_registered_controller_conforms(name):
    report = check_controller(registry.load(name))
    assert report.reach_error_m < 0.005
    assert report.unreachable_message
    assert report.unreachable_failure is FailureKind.UNREACHABLE  # a goal 3 m away


@pytest.mark.parametrize("name", BUILT_INS)
@pytest.mark.parametrize("seed, goal", [(1, Goal("red", "blue")), (2, Goal("yellow", "green"))])
def test_oracle_episode_succeeds(name, seed, goal):
    sim = load_scene(seed=seed)
    steps = expert_plan(goal, sim.block_poses())
    ep = execute_plan(sim, goal, [(s.subgoal, s.goal) for s in steps], registry.create(name))
    assert all(s.result.reached for s in ep.steps), [s.result.message for s in ep.steps]
    assert ep.success, (ep.placement_xy_m, ep.placement_z_m)
    assert ep.placement_xy_m < 0.005
    # the other blocks stay where they were
    for c in ("green", "yellow", "red", "blue"):
        if c != goal.pick:
            assert np.allclose(ep.blocks_initial[c], ep.blocks_final[c], atol=0.005)


def test_rrt_connect_reports_collision_goal_and_timeout_as_failures():
    from dreamplan_controllers.rrt_connect import RRTConnectController

    sim = load_scene(seed=1)
    red = sim.block_poses()["red"].position
    inside = PoseGoal(tuple(red - [0, 0, 0.03]), (0.0, 0.0, 1.0, 0.0), 1.0)  # fingers through the table
    res = RRTConnectController().execute(sim, inside)
    assert not res.reached and "collision" in res.message and res.failure is FailureKind.GOAL_IN_COLLISION
    # a goal behind a wall of blocks with an impossible time budget
    goal = expert_plan(Goal("red", "blue"), sim.block_poses())[0].goal
    res = RRTConnectController(time_limit_s=1e-6, simplify_s=0.0).execute(sim, goal)
    assert isinstance(res, ControlResult)
    if not res.reached:  # a direct connection may still be found in the first iteration
        assert "planner found no collision-free path" in res.message
        assert res.failure is FailureKind.PLANNING_TIMEOUT
    else:
        assert res.failure is FailureKind.NONE


def test_rrt_connect_raises_a_goal_a_few_millimetres_in_collision():
    from dreamplan_controllers.rrt_connect import RRTConnectController

    sim = load_scene(seed=1)
    grasp = expert_plan(Goal("blue", "green"), sim.block_poses())[1].goal
    x, y, z = grasp.position
    low = PoseGoal((x, y, z - 0.006), grasp.quaternion, grasp.gripper)  # fingertips 6 mm too low
    strict = RRTConnectController(goal_lift_m=0.0).execute(load_scene(seed=1), low)
    assert not strict.reached and "every inverse-kinematics solution for the goal is in collision" in strict.message
    res = RRTConnectController().execute(sim, low)
    assert res.reached and res.message == "" and res.failure is FailureKind.NONE
    assert res.note.startswith("goal raised ") and res.note.endswith(" mm out of collision")
    raised_mm = int(res.note.split()[2])
    assert 1 <= raised_mm <= 4
    assert res.position_error_m < 0.005  # still within the reach tolerance of the goal it was given
    # far below the table is still refused, not silently lifted centimetres
    deep = PoseGoal((x, y, z - 0.03), grasp.quaternion, grasp.gripper)
    res = RRTConnectController().execute(load_scene(seed=1), deep)
    assert not res.reached and "collision" in res.message and res.note == ""
    with pytest.raises(ValueError, match="goal_lift_m"):
        RRTConnectController(goal_lift_m=0.01)


@pytest.mark.parametrize(
    "option",
    [
        {"seed": -1},
        {"seed": 2**40},
        {"time_limit_s": 1e308},
        {"time_limit_s": 0.0},
        {"simplify_s": float("inf")},
        {"resolution": 2.0},
        {"ik_attempts": 10**9},
    ],
)
def test_rrt_connect_refuses_an_option_it_cannot_honour_before_anything_runs(option):
    """A value the planner would fail on later (a negative seed at the first step, 1e308 s
    that OMPL turns into an immediate time-out) is refused when the controller is made."""
    from dreamplan_controllers.rrt_connect import RRTConnectController

    (name,) = option
    with pytest.raises(ValueError, match=name):
        RRTConnectController(**option)


def test_rrt_connect_carries_the_held_block_without_hitting_others():
    from dreamplan_controllers.rrt_connect import CollisionChecker

    sim = load_scene(seed=1)
    goal = Goal("red", "blue")
    steps = expert_plan(goal, sim.block_poses())
    ctrl = registry.create("rrt-connect")
    for s in steps[:2]:
        ctrl.execute(sim, s.goal)
    checker = CollisionChecker(sim)
    assert checker.held == "red"
    # lowering the held block into the blue block is a collision; the current state is not
    q = sim.kinematics.solve(
        sim.block_poses()["blue"].position + [0, 0, 0.02], np.array(steps[4].goal.quaternion), sim.arm_q
    ).q
    assert checker(sim.arm_q) and not checker(q)


class _NotReaching(Controller):
    name = "lazy"
    description = "never moves"

    def execute(self, sim, goal):
        return ControlResult(True, 0.0, 0.0, 0.0, 0.0, np.zeros((1, 7)))


def test_conformance_catches_a_controller_that_lies():
    with pytest.raises(ConformanceError, match="reported error .* measured"):
        check_controller(_NotReaching)


def test_servo_reports_an_unreachable_goal_by_kind():
    sim = load_scene(seed=1)
    goal = expert_plan(Goal("red", "blue"), sim.block_poses())[0].goal
    far = PoseGoal((1.5, 0.0, 0.3), goal.quaternion, 1.0)
    res = registry.create("servo").execute(sim, far)
    assert not res.reached and res.failure is FailureKind.UNREACHABLE and "out of reach" in res.message


def test_recorder_result_kinds():
    sim = load_scene(seed=1)
    goal = expert_plan(Goal("red", "blue"), sim.block_poses())[0].goal
    rec = Recorder(sim)
    short = rec.result(goal, 0.0)  # the arm has not moved: measured far from the goal
    assert not short.reached and short.failure is FailureKind.STOPPED_SHORT and short.message.startswith("stopped ")
    said = rec.result(goal, 0.0, message="gave up")
    assert said.failure is FailureKind.OTHER and said.message == "gave up"
    kind = rec.result(goal, 0.0, message="IK failed", failure=FailureKind.UNREACHABLE)
    assert kind.failure is FailureKind.UNREACHABLE and not kind.reached


class _Inconsistent(Controller):
    """Reaches properly (servo), but reports reached=False with no failure kind."""

    name = "inconsistent"
    description = "failure kind does not match reached"

    def execute(self, sim, goal):
        from dataclasses import replace

        res = registry.create("servo").execute(sim, goal)
        return replace(res, reached=not res.reached, message=res.message or "said so")


class _NoKindForFarGoal(Controller):
    name = "no-kind"
    description = "an unreachable goal reported without a failure kind"

    def execute(self, sim, goal):
        from dataclasses import replace

        res = registry.create("servo").execute(sim, goal)
        return replace(res, failure=FailureKind.NONE) if not res.reached else res


@pytest.mark.parametrize(
    "cls, problem",
    [
        (_Inconsistent, "reached=False contradicts failure='none'"),
        (_NoKindForFarGoal, "unreachable goal: reached=False contradicts failure='none'"),
    ],
)
def test_conformance_requires_consistent_failure_kinds(cls, problem):
    with pytest.raises(ConformanceError, match=problem):
        check_controller(cls)


def _lowered(steps, index, dz):
    x, y, z = steps[index].goal.position
    return [
        (s.subgoal, PoseGoal((x, y, z - dz), s.goal.quaternion, s.goal.gripper) if i == index else s.goal)
        for i, s in enumerate(steps)
    ]


def test_a_release_goal_in_collision_is_retried_higher_and_the_block_lands():
    from dreamplan.execution.episode import RELEASE_RAISE_M
    from dreamplan_controllers.rrt_connect import RRTConnectController

    goal = Goal("red", "blue")
    sim = load_scene(seed=1)
    steps = expert_plan(goal, sim.block_poses())
    # the held block pushed 9 mm lower: the controller alone (no lift) refuses it ...
    low = _lowered(steps, 4, 0.009)
    alone = load_scene(seed=1)
    for sg, pg in low[:4]:
        RRTConnectController().execute(alone, pg)
    assert RRTConnectController(goal_lift_m=0.0).execute(alone, low[4][1]).failure is FailureKind.GOAL_IN_COLLISION
    # ... the run retries it higher
    ep = execute_plan(sim, goal, low, RRTConnectController(goal_lift_m=0.0))
    release = ep.steps[4]
    assert release.ok and release.result.note.startswith("release goal raised ")
    raised_mm = int(release.result.note.split()[3])
    assert 1 <= raised_mm <= round(max(RELEASE_RAISE_M) * 1000)
    assert release.goal.position[2] == pytest.approx(steps[4].goal.position[2] - 0.009 + raised_mm / 1000)
    assert ep.success, (ep.placement_xy_m, ep.placement_z_m)
    for c in ("green", "yellow"):
        assert np.allclose(ep.blocks_initial[c], ep.blocks_final[c], atol=0.005)


def test_only_a_release_a_little_too_low_is_raised():
    from dreamplan_controllers.rrt_connect import RRTConnectController

    goal = Goal("red", "blue")
    # 4 cm into the blue block is no small error: refused, nothing dropped from above
    sim = load_scene(seed=1)
    steps = expert_plan(goal, sim.block_poses())
    ep = execute_plan(sim, goal, _lowered(steps, 4, 0.04), RRTConnectController(goal_lift_m=0.0))
    assert not ep.success and ep.steps[4].failure is FailureKind.GOAL_IN_COLLISION
    assert ep.steps[4].result.note == "" and ep.steps[4].goal.position[2] < steps[4].goal.position[2]
    # a grasp in collision is not retried higher: the block would be gripped off-centre
    sim = load_scene(seed=1)
    ep = execute_plan(sim, goal, _lowered(steps, 1, 0.009), RRTConnectController(goal_lift_m=0.0))
    assert len(ep.steps) == 2 and ep.steps[1].failure is FailureKind.GOAL_IN_COLLISION
