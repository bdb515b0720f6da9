"""rrt-connect's collision check reads MuJoCo's contacts as arrays, poses the held
block with Python floats and lets MuJoCo compute only the contacts it reads (those of
the robot and the held block): the contacts it reports, and so the paths it plans,
are exactly those of reading one contact struct at a time with numpy quaternions, in
a model that computes every contact."""

import copy
import math

import numpy as np

from dreamplan.control import registry
from dreamplan.control.expert import expert_plan
from dreamplan.geometry import quat_mul
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import Goal


def _every_contact(checker):
    """A copy of the checker's model (its margins) with the scene's own contact masks
    (every contact computed, as before the check filtered pairs), and its data."""
    m = copy.copy(checker.model)
    src = checker.sim.model
    for name in ("geom_contype", "geom_conaffinity", "body_contype", "body_conaffinity"):
        getattr(m, name)[:] = getattr(src, name)
    d = checker._mj.MjData(m)
    d.qpos[:] = checker.data.qpos
    return m, d


def _contacts_one_by_one(checker, q, m, d):
    """The collision check as it read contacts before: one ``d.contact[i]`` at a time,
    in the model ``m`` (data ``d``) of :func:`_every_contact`."""
    from dreamplan_controllers.rrt_connect import _rotate

    mj, sim = checker._mj, checker.sim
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
    m, d = _every_contact(checker)
    colliding = 0
    for _ in range(n):
        q = rng.uniform(kin.lower, kin.upper)
        fast = checker.contacts(q)
        fast_qpos = checker.data.qpos.copy()
        slow, slow_qpos = _contacts_one_by_one(checker, q, m, d)
        assert fast == slow  # the same pairs, the same distances bit for bit
        assert np.array_equal(fast_qpos, slow_qpos)  # the held block posed bit for bit the same
        colliding += bool(fast)
    assert colliding > 10  # configurations in contact were checked, not only free ones


def test_contacts_equal_reading_one_contact_at_a_time_with_nothing_held():
    from dreamplan_controllers.rrt_connect import CollisionChecker

    checker = CollisionChecker(load_scene(seed=2))
    assert checker.held is None
    _same_at_random_configurations(checker)


def test_contacts_equal_reading_every_contact_on_the_panda():
    from dreamplan_controllers.rrt_connect import CollisionChecker

    checker = CollisionChecker(load_scene(seed=2, robot="panda"))
    _same_at_random_configurations(checker)


def test_the_check_computes_no_contact_between_two_other_geoms():
    """Two blocks pushed into each other touch, but the check, which reads only the
    robot's and the held block's contacts, has MuJoCo compute none for them."""
    from dreamplan_controllers.rrt_connect import CollisionChecker

    sim = load_scene(seed=2)
    checker = CollisionChecker(sim)
    red, blue = sim.block_qpos_adr["red"], sim.block_qpos_adr["blue"]
    checker.data.qpos[red : red + 3] = checker.data.qpos[blue : blue + 3] + [0.01, 0.0, 0.0]
    m, d = _every_contact(checker)
    checker.contacts(sim.arm_q)
    _contacts_one_by_one(checker, sim.arm_q, m, d)
    pair = {sim.block_geom["red"], sim.block_geom["blue"]}
    assert any(set(g.tolist()) == pair for g in d.contact.geom)  # they touch
    assert not any(set(g.tolist()) == pair for g in checker.data.contact.geom)


def test_contacts_equal_reading_one_contact_at_a_time_with_a_held_block():
    from dreamplan_controllers.rrt_connect import CollisionChecker

    sim = load_scene(seed=1)
    ctrl = registry.create("rrt-connect")
    for s in expert_plan(Goal("red", "blue"), sim.block_poses())[:3]:  # align, grasp, lift
        ctrl.execute(sim, s.goal)
    checker = CollisionChecker(sim)
    assert checker.held == "red"
    _same_at_random_configurations(checker)
