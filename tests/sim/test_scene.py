import numpy as np
import pytest

from dreamplan.sim.loader import load_scene, random_scene_xml
from dreamplan.sim.camera import OBS_SIZE, visible_pixels
from dreamplan.sim.scene import (
    BLOCK_RGBA,
    MIN_BLOCK_SPACING,
    TABLE_BOX_CENTRE,
    TABLE_BOX_SIZE,
    WORKSPACE_X,
    WORKSPACE_Y,
    sample_layout,
)
from dreamplan.tasks import BLOCK_SIZE, COLOURS


def test_same_seed_same_scene_and_different_seeds_differ():
    assert random_scene_xml(7) == random_scene_xml(7)
    assert sample_layout(7) == sample_layout(7)
    assert sample_layout(7).blocks != sample_layout(8).blocks


@pytest.mark.parametrize("seed", range(0, 400, 37))
def test_layout_respects_randomisation_rules(seed):
    lay = sample_layout(seed)
    half = TABLE_BOX_SIZE / 2
    assert abs(lay.table_xy[0] - TABLE_BOX_CENTRE[0]) <= half
    assert abs(lay.table_xy[1] - TABLE_BOX_CENTRE[1]) <= half
    xy = np.array([lay.blocks[c][:2] for c in COLOURS])
    assert ((xy[:, 0] >= WORKSPACE_X[0]) & (xy[:, 0] <= WORKSPACE_X[1])).all()
    assert ((xy[:, 1] >= WORKSPACE_Y[0]) & (xy[:, 1] <= WORKSPACE_Y[1])).all()
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(4)
    assert d.min() >= MIN_BLOCK_SPACING
    assert lay.start_grip[1] > WORKSPACE_Y[1]  # the arm starts off to one side


def test_seeded_scene_starts_at_rest_with_blocks_on_table():
    sim = load_scene(seed=3)
    before = sim.block_positions()
    q0 = sim.arm_q
    sim.step(100)  # 1 s of holding still
    after = sim.block_positions()
    for c in COLOURS:
        assert after[c][2] == pytest.approx(BLOCK_SIZE / 2, abs=1e-3)
        assert np.allclose(before[c], after[c], atol=1e-3)
    assert np.abs(sim.arm_q - q0).max() < 0.01  # gravity compensation: no sag
    assert sim.gripper_opening > 0.95


def test_noisy_control_raises_no_mujoco_warnings():
    sim = load_scene(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(200):
        sim.command_arm(sim.arm_q + rng.normal(0, 0.05, 7))
        sim.command_gripper(rng.uniform())
        sim.step(1)
    assert all(w.number == 0 for w in sim.data.warning), [w.number for w in sim.data.warning]
    assert np.isfinite(sim.data.qpos).all()


def test_observation_shapes():
    sim = load_scene(seed=11)
    obs = sim.observe()
    assert obs.rgb.shape == (OBS_SIZE, OBS_SIZE, 3) and obs.rgb.dtype == np.uint8
    assert obs.depth.shape == (OBS_SIZE, OBS_SIZE) and obs.depth.dtype == np.float32
    assert 0.0 < obs.depth.min() < obs.depth.max() <= 1.0
    assert obs.joints.shape == (8,)
    np.testing.assert_allclose(obs.joints[:7], sim.arm_q, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 8, 26, 300])
def test_every_block_clearly_visible_at_the_start(seed):
    seen = visible_pixels(load_scene(seed=seed))
    assert set(seen) == set(BLOCK_RGBA)
    assert min(seen.values()) >= 25, seen  # at least ~5 x 5 pixels of every cube
