"""rrt-connect's collision check reads MuJoCo's contacts as arrays and poses the held
block with Python floats: the contacts it reports, and so the paths it plans, are
exactly those of reading one contact struct at a time with numpy quaternions."""

import math

import numpy as np

from dreamplan.control import registry
from dreamplan.control.expert import expert_plan
from dreamplan.geometry import quat_mul
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import Goal


def _contacts_one_by_one(checker, q):
    """The collision check as it read contacts before: one ``d.contact[i]`` at a time."""
    from dreamplan_controllers.rrt_connect import _rotate

    mj, m, d, sim = checker._mj, checker.model, checker.data, checker.sim
    d.qpos[sim.arm_qpos_adr] = q
    mj.mj_kinematics(m, d)
    if checker.held:
        sp = d.site_xpos[sim.site]
        sq = np.zeros(4)
        mj.mju_mat2Quat(sq, d.site_xmat[sim.site])
        a = checker._held_adr
        d.qpos[a : a + 3] = sp + _rotate(sq, checker._rel_p)
        d.qpos[a + 3 : a + 7] = quat_mul(sq, checker._rel_q)
        mj.mj_kinematics(m, d)
    mj.mj_collision(m, d)
    out = {}
    held = checker.held_geom
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if not (g1 in checker.robot_geoms or g2 in checker.robot_geoms or g1 == held or g2 == held):
            continue
        if held >= 0 and ((g1 == held and g2 in sim.finger_geoms) or (g2 == held and g1 in sim.finger_geoms)):
            continue
        key = (min(g1, g2), max(g1, g2))
        out[key] = min(out.get(key, math.inf), float(c.dist))
    return out, d.qpos.copy()


def _same_at_random_configurations(checker, n=300):
    from dreamplan_controllers.rrt_connect import CollisionChecker

    assert isinstance(checker, CollisionChecker)
    kin = checker.sim.kinematics
    rng = np.random.default_rng(7)
    colliding = 0
    for _ in range(n):
        q = rng.uniform(kin.lower, kin.upper)
        fast = checker.contacts(q)
        fast_qpos = checker.data.qpos.copy()
        slow, slow_qpos = _contacts_one_by_one(checker, q)
        assert fast == slow  # the same pairs, the same distances bit for bit
        assert np.array_equal(fast_qpos, slow_qpos)  # the held block posed bit for bit the same
        colliding += bool(fast)
    assert colliding > 10  # configurations in contact were checked, not only free ones


def test_contacts_equal_reading_one_contact_at_a_time_with_nothing_held():
    from dreamplan_controllers.rrt_connect import CollisionChecker

    checker = CollisionChecker(load_scene(seed=2))
    assert checker.held is None
    _same_at_random_configurations(checker)


def test_contacts_equal_reading_one_contact_at_a_time_with_a_held_block():
    from dreamplan_controllers.rrt_connect import CollisionChecker

    sim = load_scene(seed=1)
    ctrl = registry.create("rrt-connect")
    for s in expert_plan(Goal("red", "blue"), sim.block_poses())[:3]:  # align, grasp, lift
        ctrl.execute(sim, s.goal)
    checker = CollisionChecker(sim)
    assert checker.held == "red"
    _same_at_random_configurations(checker)
