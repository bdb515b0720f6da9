"""Faults injected into the simulation, blocks located from the camera, the step
monitor that notices a failed step, and what is run after one."""

from __future__ import annotations

import numpy as np
import pytest

from dreamplan.control.expert import expert_plan
from dreamplan.control.registry import create
from dreamplan.errors import UnknownNameError
from dreamplan.execution.episode import execute_plan
from dreamplan.execution.recovery import next_plan, trim_repeats
from dreamplan.perception.blocks import locate_blocks
from dreamplan.perception.monitor import StepMonitor
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.faults import FAULTS, FaultInjector, parse_faults
from dreamplan.sim.loader import load_scene
from dreamplan.geometry import quat_from_yaw_top_down
from dreamplan.tasks import Goal, Subgoal, true_plan

SEEDS = (3, 21, 47)  # development seeds (< 10000)


def _oracle(seed: int, goal: Goal, faults: list[str]):
    """The true plan through the servo controller with ``faults``; per step the
    monitor's verdict, and the simulator's truth for comparison."""
    sim = load_scene(seed=seed)
    mon = StepMonitor(CameraModel.from_sim(sim))
    inj = FaultInjector(faults, goal, seed)
    steps = expert_plan(goal, sim.block_poses())
    checks, truth = [], []

    def before(i, sg):
        inj.before_step(sim, i, sg, steps[i].goal)
        return steps[i].goal

    def after(i, out):
        inj.after_step(sim, i, out.subgoal)
        checks.append(mon.check(out.subgoal, sim.observe()))
        truth.append((sim.held_block(), {c: np.array(p) for c, p in sim.block_positions().items()}))

    ep = execute_plan(sim, goal, [s.subgoal for s in steps], create("servo"), goal_source=before, on_step=after)
    return ep, inj, checks, truth


def test_fault_names_are_checked():
    assert parse_faults(["drop", "slip,drop", ""]) == ("drop", "slip")
    with pytest.raises(UnknownNameError, match="unknown fault 'dorp'.*did you mean 'drop'"):
        parse_faults(["dorp"])


@pytest.mark.parametrize("seed", SEEDS)
def test_blocks_are_located_from_the_camera_within_half_a_centimetre(seed):
    sim = load_scene(seed=seed)
    seen = locate_blocks(sim.observe(), CameraModel.from_sim(sim))
    for colour, true in sim.block_positions().items():
        assert seen[colour] is not None
        assert np.linalg.norm(seen[colour].position - np.array(true)) < 0.006


def test_located_centres_are_not_pulled_towards_the_camera():
    """The top face is read alone and area-weighted: the faces turned to the camera
    (and the denser sampling of the face's near part) do not shift the centre. The
    mean error along the camera's horizontal viewing direction stays under 1 mm (the
    plain mean of a 6 mm band was 2 mm off), the median x-y error under 1.5 mm."""
    along, xy = [], []
    for seed in range(1, 200, 10):  # validation seeds
        sim = load_scene(seed=seed)
        cam = CameraModel.from_sim(sim)
        seen = locate_blocks(sim.observe(), cam)
        for colour, true in sim.block_positions().items():
            d = seen[colour].position - np.array(true)
            toward = cam.position[:2] - np.array(true)[:2]
            along.append(float(d[:2] @ toward / np.linalg.norm(toward)))
            xy.append(float(np.hypot(*d[:2])))
    assert abs(np.mean(along)) < 0.001
    assert np.median(xy) < 0.0015


def test_a_block_out_of_view_is_not_seen():
    sim = load_scene(seed=3)
    adr = sim.block_qpos_adr["red"]
    sim.data.qpos[adr : adr + 3] = [3.0, 3.0, 0.0175]  # far off the table, outside the image
    import mujoco

    mujoco.mj_forward(sim.model, sim.data)
    seen = locate_blocks(sim.observe(), CameraModel.from_sim(sim))
    assert seen["red"] is None and seen["blue"] is not None


def test_camera_model_projects_what_it_backprojects():
    sim = load_scene(seed=3)
    cam = CameraModel.from_sim(sim)
    obs = sim.observe()
    pts = cam.backproject(obs.depth)
    uv = cam.project(pts[[10, 50, 80], [20, 48, 70]], obs.depth.shape[0])
    assert np.allclose(uv, [[20.5, 10.5], [48.5, 50.5], [70.5, 80.5]], atol=1e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_without_faults_nothing_is_injected_and_the_monitor_raises_no_alarm(seed):
    goal = Goal("red", "blue")
    ep, inj, checks, _ = _oracle(seed, goal, [])
    assert ep.success and inj.events == []
    assert all(c.ok for c in checks), [c.reason for c in checks]


def test_drop_lets_go_during_move_and_the_monitor_sees_the_empty_hand():
    ep, inj, checks, truth = _oracle(3, Goal("red", "blue"), ["drop"])
    assert [e.name for e in inj.events] == ["drop"] and inj.events[0].verb == "move"
    assert truth[3][0] is None  # nothing held after move
    assert [c.ok for c in checks[:4]] == [True, True, True, False]
    assert "not in the hand" in checks[3].reason


def test_slip_opens_the_gripper_after_grasp():
    ep, inj, checks, truth = _oracle(3, Goal("red", "blue"), ["slip"])
    assert not ep.success and inj.events[0].verb == "grasp"
    assert truth[1][0] is None
    assert not checks[1].ok and "open" in checks[1].reason


@pytest.mark.parametrize(
    "fault, block, lo, hi, step", [("miss", "red", 0.03, 0.05, 1), ("moved-target", "blue", 0.04, 0.08, 2)]
)
def test_pushes_move_the_named_block_by_the_stated_distance(fault, block, lo, hi, step):
    sim = load_scene(seed=21)
    before = np.array(sim.block_positions()[block])
    ep, inj, checks, truth = _oracle(21, Goal("red", "blue"), [fault])
    ev = inj.events[0]
    assert ev.name == fault and ev.detail["block"] == block and ev.step == step + 1
    assert lo - 1e-6 <= np.linalg.norm(ev.detail["push_m"]) <= hi + 1e-6
    after = truth[step][1][block]
    assert np.linalg.norm(after[:2] - before[:2]) > lo - 0.005  # it really moved (and stayed moved)
    assert not ep.success  # the oracle's goals were computed before the push
    assert not all(c.ok for c in checks)


def test_the_monitor_notices_a_block_carried_and_placed_beside_its_target():
    sim = load_scene(seed=3)
    goal = Goal("red", "blue")
    steps = expert_plan(goal, sim.block_poses())
    mon = StepMonitor(CameraModel.from_sim(sim))
    off = steps[3].goal.__class__(
        (steps[3].goal.position[0], steps[3].goal.position[1] + 0.06, steps[3].goal.position[2]),
        steps[3].goal.quaternion,
        steps[3].goal.gripper,
    )
    off_rel = steps[4].goal.__class__(
        (steps[4].goal.position[0], steps[4].goal.position[1] + 0.06, 0.03),
        steps[4].goal.quaternion,
        steps[4].goal.gripper,
    )
    plan = [(s.subgoal, s.goal) for s in steps[:3]] + [(steps[3].subgoal, off), (steps[4].subgoal, off_rel)]
    checks = []
    execute_plan(
        sim, goal, plan, create("servo"), on_step=lambda i, out: checks.append(mon.check(out.subgoal, sim.observe()))
    )
    assert [c.ok for c in checks] == [True, True, True, False, False]
    assert "red is carried" in checks[3].reason and "away from above blue" in checks[3].reason
    assert "red is not standing on a block" in checks[4].reason


def test_next_plan_accepts_a_continuation_and_retries_otherwise():
    plan = true_plan(Goal("red", "blue"))
    grasp_on = [plan[1], plan[2], plan[3], plan[4], plan[4]]  # after a slip: the planner goes on from grasp
    nxt = next_plan(plan, grasp_on, hand_empty=True)
    assert nxt.source == "re-planned" and list(nxt.subgoals) == plan[1:]
    move_on = [plan[3], plan[4], plan[4], plan[4], plan[4]]  # after a drop it would carry an empty hand
    nxt = next_plan(plan, move_on, hand_empty=True)
    assert nxt.source == "retry" and list(nxt.subgoals) == plan and "no block is in the hand" in nxt.reason
    other = true_plan(Goal("green", "blue"))  # never a different block than the person confirmed
    assert next_plan(plan, other, hand_empty=True).source == "retry"
    assert trim_repeats([plan[4], plan[4]]) == [plan[4]]


def test_every_fault_name_is_documented():
    import dreamplan.sim.faults as faults

    assert all(f"``{name}``" in faults.__doc__ for name in FAULTS)
    assert isinstance(Subgoal("align", "red", None), Subgoal)


def test_with_a_block_in_the_hand_recovery_carries_it_on():
    plan = true_plan(Goal("red", "blue"))
    # the planner would start over at align (opening the hand): not used; carry on from move
    nxt = next_plan(plan, plan, hand_empty=False)
    assert nxt.source == "retry" and list(nxt.subgoals) == plan[3:] and "a block is in the hand" in nxt.reason
    nxt = next_plan(plan, [plan[3], plan[4], plan[4]], hand_empty=False)
    assert nxt.source == "re-planned" and list(nxt.subgoals) == plan[3:]


def _put(sim, colour, x, y):
    """Move ``colour``'s block (on the table, unrotated) to (x, y) [m]: a test's scene edit."""
    import mujoco

    adr = sim.block_qpos_adr[colour]
    sim.data.qpos[adr : adr + 7] = [x, y, 0.0175, 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(sim.model, sim.data)


def test_the_yaw_of_a_square_is_read_from_its_outline():
    from dreamplan.perception.grasp import face_yaw

    g = np.stack(np.meshgrid(np.linspace(-0.0175, 0.0175, 8), np.linspace(-0.0175, 0.0175, 8)), -1).reshape(-1, 2)
    for deg in (0.0, 17.0, 63.0):
        a = np.radians(deg)
        pts = g @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) + [0.4, 0.1]
        assert abs(np.degrees(face_yaw(pts)) - deg) <= 1.0
    assert face_yaw(np.zeros((2, 2))) is None  # too few points to tell


def test_open_fingers_clear_a_neighbour_only_across_the_other_faces():
    from dreamplan.perception.grasp import NARROW_OPENING, finger_clearance

    neighbour = np.array([[0.0, 0.05]])  # a point of a neighbour 5 cm along +y from the grasp point
    across = finger_clearance(np.zeros(2), 0.0, neighbour)  # yaw 0: the fingers close along y, into it
    beside = finger_clearance(np.zeros(2), np.pi / 2, neighbour)  # turned: the fingers close along x
    assert across == 0.0 and beside > 0.03
    assert abs(finger_clearance(np.zeros(2), 0.0, neighbour, NARROW_OPENING) - (0.05 - 0.032 - 0.006)) < 1e-9
    assert finger_clearance(np.zeros(2), 0.0, np.zeros((0, 2))) == np.inf


def test_a_new_attempt_grasps_where_the_camera_sees_the_block_with_room_for_the_fingers():
    from dreamplan.execution.recovery import RetryGoals
    from dreamplan.geometry import yaw_of_quat
    from dreamplan.perception.grasp import finger_clearance
    from dreamplan.tasks import HOVER_HEIGHT, PoseGoal, grasp_yaw

    sim = load_scene(seed=3)
    cam = CameraModel.from_sim(sim)
    red = np.array(sim.block_positions()["red"])
    near = grasp_yaw(red, sim.block_poses()["red"].yaw)  # the grasp nearest the arm's reach
    actor = PoseGoal((red[0] + 0.02, red[1] - 0.015, 0.117), tuple(quat_from_yaw_top_down(near)), 1.0)  # 2.5 cm off
    # a neighbour 5.5 cm away along the direction the fingers would close in at that grasp
    close_dir = np.array([-np.sin(near), np.cos(near)])
    others = [c for c in sim.block_positions() if c != "red"]
    _put(sim, others[0], *(red[:2] + 0.055 * close_dir))
    obs = sim.observe()
    retry = RetryGoals(cam, {})
    align = retry.goal(Subgoal("align", "red", None), actor, obs)
    grasp = retry.goal(Subgoal("grasp", "red", None), PoseGoal((0.0, 0.0, 0.0), actor.quaternion, 0.0), obs)
    assert np.linalg.norm(np.array(grasp.position[:2]) - red[:2]) < 0.006  # the camera's x-y, not the actor's
    assert abs(grasp.position[2] - red[2]) < 0.002 and abs(align.position[2] - red[2] - HOVER_HEIGHT) < 0.002
    assert grasp.position[:2] == align.position[:2] and grasp.quaternion == align.quaternion
    yaw = yaw_of_quat(np.array(grasp.quaternion))
    # the fingers close across the faces turned away from the neighbour, fully open
    assert abs(np.cos(yaw - near)) < np.sin(np.radians(12)) and align.gripper == 1.0 and grasp.gripper == 0.0
    assert finger_clearance(red[:2], yaw, np.array([red[:2] + 0.055 * close_dir])) > 0.02
    # after that grasp failed, the next attempt does not try it again
    again = RetryGoals(cam, {}, ((retry.grasp.yaw, retry.grasp.opening),))
    other = again.goal(Subgoal("align", "red", None), actor, obs)
    assert (again.grasp.yaw, again.grasp.opening) != (retry.grasp.yaw, retry.grasp.opening)
    assert other.gripper <= 1.0


def test_a_new_attempt_places_where_the_camera_saw_the_target():
    from dreamplan.execution.recovery import RetryGoals
    from dreamplan.tasks import BLOCK_SIZE, HOVER_HEIGHT, PoseGoal

    sim = load_scene(seed=3)
    cam = CameraModel.from_sim(sim)
    blue = np.array(sim.block_positions()["blue"])
    seen = locate_blocks(sim.observe(), cam)
    actor = PoseGoal((blue[0] + 0.03, blue[1], 0.2), (0.0, 0.0, 1.0, 0.0), 0.0)
    retry = RetryGoals(cam, {"blue": seen["blue"]})
    move = retry.goal(Subgoal("move", "blue", "red"), actor, sim.observe())
    release = retry.goal(
        Subgoal("release", "blue", "red"), PoseGoal(actor.position, (1.0, 0.0, 0.0, 0.0), 1.0), sim.observe()
    )
    assert np.linalg.norm(np.array(move.position[:2]) - blue[:2]) < 0.006
    assert abs(move.position[2] - (blue[2] + BLOCK_SIZE + 0.003 + HOVER_HEIGHT)) < 0.002
    assert release.position[:2] == move.position[:2]
    assert abs(release.position[2] - move.position[2] + HOVER_HEIGHT) < 1e-9
    assert release.quaternion == move.quaternion == actor.quaternion and release.gripper == 1.0


def test_a_half_hidden_view_does_not_move_where_the_monitor_saw_a_block():
    from dreamplan.perception.blocks import colour_masks
    from dreamplan.sim.camera import Observation

    sim = load_scene(seed=3)
    cam = CameraModel.from_sim(sim)
    mon = StepMonitor(cam)
    obs = sim.observe()
    mon.look(obs)
    whole = mon.last_seen["blue"]
    # the arm hides most of blue (its pixels painted grey): that view is not kept
    rgb = obs.rgb.copy()
    mask = colour_masks(rgb)["blue"]
    rows = np.nonzero(mask.any(1))[0]
    hidden = mask & (np.arange(rgb.shape[0])[:, None] < rows[0] + 0.7 * (rows[-1] - rows[0] + 1))
    rgb[hidden] = 128
    mon.check(Subgoal("align", "red", None), Observation(rgb, obs.depth, obs.joints))
    assert mon.last_seen["blue"] is whole
    # a block pushed away and seen whole is seen where it is now
    _put(sim, "blue", *(np.array(sim.block_positions()["blue"][:2]) + [0.0, 0.05]))
    mon.check(Subgoal("align", "red", None), sim.observe())
    assert abs(mon.last_seen["blue"].position[1] - whole.position[1] - 0.05) < 0.006


def test_a_block_the_camera_no_longer_sees_is_not_grasped_for():
    from dreamplan.execution.options import RunOptions
    from dreamplan.execution.recovery import ClosedLoop, execute_with_recovery

    sim = load_scene(seed=3)
    goal = Goal("red", "blue")
    steps = {s.subgoal: s.goal for s in expert_plan(goal, sim.block_poses())}
    plan = list(steps)

    def goal_for(sg):
        if sg.verb == "grasp":  # red falls off the table just before the grasp
            _put(sim, "red", 3.0, 3.0)
        return steps[sg]

    run = execute_with_recovery(
        sim,
        goal,
        plan,
        create("servo"),
        loop=ClosedLoop(goal_for, sim.observe, CameraModel.from_sim(sim), lambda: plan),
        options=RunOptions(step_timeout_s=None),
    )
    assert len(run.attempts) == 1 and not run.episode.success
    assert "red is not seen by the camera" in run.stopped and "not grasped again" in run.stopped


def test_a_sighting_far_from_the_one_kept_replaces_it_even_half_hidden():
    from dreamplan.perception.blocks import BlockSighting
    from dreamplan.perception.monitor import SIGHTING_MOVED_M, replaces

    def seen(x: float, pixels: int) -> BlockSighting:
        return BlockSighting(np.array([x, 0.10, 0.0175]), np.array([48.0, 48.0]), pixels, 0.035)

    kept = seen(0.40, 40)
    half = seen(0.41, 15)  # the arm hides part of it: its centre read 1 cm off
    pushed = seen(0.40 - SIGHTING_MOVED_M - 0.01, 15)
    assert not replaces(half, kept) and replaces(pushed, kept)
    assert replaces(half, None) and replaces(seen(0.40, 30), kept)
