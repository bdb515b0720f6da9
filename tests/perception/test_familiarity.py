"""The unfamiliar-scene check: silent on training-like scenes, says what is wrong otherwise."""

import numpy as np
import pytest

from dreamplan.perception.familiarity import scene_features, scene_problems
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.loader import load_scene


def _first(seed, look=None):
    sim = load_scene(seed=seed, look=look)
    return sim, sim.observe(), CameraModel.from_sim(sim)


@pytest.mark.parametrize(
    "seed, look",
    [
        (1, None),
        (11, "random"),
        (21, "random"),
        (31, "held-out:camera"),
        (41, "held-out:table"),
        (51, "held-out:light"),
        (61, "held-out:block"),
    ],
)
def test_training_like_scenes_are_familiar(seed, look):
    _, obs, cam = _first(seed, look)
    assert scene_problems(obs, cam) == []


def test_a_camera_outside_the_envelope_is_named():
    from dataclasses import replace

    from dreamplan.sim.look import Look

    for change, words in [
        (dict(fovy_deg=37.0), "field of view is 37.0 degrees"),
        (dict(camera_offset=(0.0, 0.07, 0.0)), "7.0 cm from its usual place along y"),
        (dict(camera_angles=(0.0, 7.0, 0.0)), "turned 7.0 degrees in pitch"),
    ]:
        _, obs, cam = _first(71, replace(Look.default(), **change))
        assert any(words in p for p in scene_problems(obs, cam)), (change, scene_problems(obs, cam))


def test_a_camera_pointing_elsewhere_with_a_stale_calibration_is_named():
    import mujoco

    from dreamplan.sim.look import camera_rotation_offset

    sim, _, stale = _first(81)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, (stale.rotation @ camera_rotation_offset((25.0, 0.0, 0.0))).reshape(9))
    sim.model.cam_quat[sim.camera] = q
    mujoco.mj_forward(sim.model, sim.data)
    problems = scene_problems(sim.observe(), stale)
    assert any("lies on the table top where the camera's calibration puts it" in p for p in problems), problems


def test_missing_stacked_and_misplaced_blocks_and_a_closed_gripper_are_named():
    sim, _, cam = _first(91)
    red, blue, green = (sim.block_qpos_adr[c] for c in ("red", "blue", "green"))
    sim.data.qpos[red : red + 3] = [1.6, 1.6, -0.73]  # on the floor behind the camera
    x, y, _ = sim.data.qpos[blue : blue + 3]
    sim.data.qpos[green : green + 3] = [x, y, 0.0525]  # green on blue
    sim.data.qpos[sim.finger_qpos_adr] = 0.0
    sim._mj.mj_forward(sim.model, sim.data)
    problems = scene_problems(sim.observe(), cam)
    text = " | ".join(problems)
    assert "does not see the red block" in text
    assert "the green block does not rest on the table" in text
    assert "the gripper starts 0 % open" in text
    assert scene_features(sim.observe(), cam)["blocks"]["red"] is None


def test_a_strongly_coloured_or_black_table_is_named():
    from dataclasses import replace

    from dreamplan.sim.look import Look

    _, obs, cam = _first(101, replace(Look.default(), table_rgb=(0.05, 0.45, 0.95), table_rgb2=(0.05, 0.45, 0.95)))
    assert any("strongly coloured" in p for p in scene_problems(obs, cam))
    _, obs, cam = _first(101, replace(Look.default(), table_rgb=(0.01, 0.01, 0.01), table_rgb2=(0.01, 0.01, 0.01)))
    assert any("very dark" in p for p in scene_problems(obs, cam))


def test_two_things_of_one_colour_and_blocks_touching_are_named():
    # found by a helper's scenes: with a second red cube the grasp went between the two reds and moved yellow;
    # with green and yellow touching red, grasping red shoved them 4-16 cm
    sim = load_scene(seed=21)
    cam = CameraModel.from_sim(sim)
    assert scene_problems(sim.observe(), cam) == []
    sim.model.geom_rgba[sim.block_geom["green"]] = sim.model.geom_rgba[sim.block_geom["red"]]
    problems = scene_problems(sim.observe(), cam)
    assert any("2 separate red things" in p for p in problems), problems
    sim = load_scene(seed=21)
    red, green = sim.block_qpos_adr["red"], sim.block_qpos_adr["green"]
    sim.data.qpos[green : green + 2] = [sim.data.qpos[red], sim.data.qpos[red + 1] + 0.037]
    sim._mj.mj_forward(sim.model, sim.data)
    problems = scene_problems(sim.observe(), cam)
    assert any(p.startswith("the red and green blocks are 3.") and "apart" in p for p in problems), problems


@pytest.mark.parametrize("seed", [1, 11, 21, 31])
def test_a_tower_at_the_start_is_neither_two_things_nor_blocks_too_close(seed):
    sim = load_scene(seed=seed, arrangement="stacked")
    problems = scene_problems(sim.observe(), CameraModel.from_sim(sim), max_level=2)
    assert problems == [], problems


def test_a_thing_of_a_blocks_colour_touching_it_or_on_it_is_named():
    # a red box touching the red block merged with it into one red piece: the grasp squeezed both and flung red
    sim = load_scene(seed=21)
    red = sim.block_qpos_adr["red"]
    green = sim.block_qpos_adr["green"]
    sim.model.geom_rgba[sim.block_geom["green"]] = sim.model.geom_rgba[sim.block_geom["red"]]
    sim.data.qpos[green : green + 3] = [sim.data.qpos[red], sim.data.qpos[red + 1], sim.data.qpos[red + 2] + 0.035]
    sim._mj.mj_forward(sim.model, sim.data)  # a second red cube standing on the red block
    problems = scene_problems(sim.observe(), CameraModel.from_sim(sim), max_level=2)
    assert any("red thing the camera sees is larger than one block" in p for p in problems), problems


def test_the_median_is_numpys_to_the_bit():
    from dreamplan.perception.familiarity import _median

    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 4, 7, 10, 101, 1000):
        for dtype in (np.float32, np.float64):
            a = (rng.normal(size=n) * 40).astype(dtype)
            assert _median(a) == float(np.median(a))
            assert _median(np.round(a)) == float(np.median(np.round(a)))  # ties


def test_the_percentiles_are_numpys_to_the_bit():
    from dreamplan.perception.familiarity import _percentile

    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 5, 150, 2000):
        a = rng.normal(size=n) * 0.05
        for q in ((2, 98), (98,), (0, 100), (50,)):
            np.testing.assert_array_equal(_percentile(a, q), np.percentile(a, q))
            np.testing.assert_array_equal(_percentile(np.round(a, 2), q), np.percentile(np.round(a, 2), q))
