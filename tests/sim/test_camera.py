"""The camera's renderers: sized to the scene they draw, never leaving a geom out."""

import numpy as np

from dreamplan.sim import camera
from dreamplan.sim.camera import MIN_SCENE_GEOMS, render_rgb, visible_pixels
from dreamplan.sim.loader import load_scene


def test_a_scene_fuller_than_its_renderer_is_drawn_whole(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the full scene to MUJOCO_LOG.TXT in the working directory
    sim = load_scene(seed=3)
    obs, view, seen = sim.observe(), render_rgb(sim, 192), visible_pixels(sim)
    assert camera._scene_geoms(sim.model) == MIN_SCENE_GEOMS  # the tabletop draws far fewer geoms
    camera._RENDERERS.clear()
    monkeypatch.setattr(camera, "_scene_geoms", lambda model: 4)  # room for 4 of its ~20 geoms
    again = load_scene(seed=3)
    obs2 = again.observe()
    np.testing.assert_array_equal(obs2.rgb, obs.rgb)
    np.testing.assert_array_equal(obs2.depth, obs.depth)
    np.testing.assert_array_equal(render_rgb(again, 192), view)
    assert visible_pixels(again) == seen
    for r in camera._RENDERERS.values():
        assert r.scene.maxgeom > r.scene.ngeom == again.model.ngeom  # type: ignore[attr-defined]


def _renders(sim):
    obs = sim.observe()
    return obs.rgb, obs.depth, render_rgb(sim, 192), visible_pixels(sim), sim.observe().rgb


def test_every_size_draws_with_one_context_and_the_same_pixels(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    for seed in (3, 7):
        camera._RENDERERS.clear()
        camera._CONTEXTS.clear()
        monkeypatch.setattr(camera, "_shared_view", lambda owner, size, max_geom: None)
        own = _renders(load_scene(seed=seed))  # every size with a context of its own
        monkeypatch.undo()
        monkeypatch.chdir(tmp_path)
        sim = load_scene(seed=seed)
        shared = _renders(sim)
        small, large = camera._RENDERERS[(id(sim.model), 96)], camera._RENDERERS[(id(sim.model), 192)]
        assert large._mjr_context is small._mjr_context  # type: ignore[attr-defined]
        for a, b in zip(own[:3], shared[:3]):
            np.testing.assert_array_equal(a, b)
        assert own[3] == shared[3]
        np.testing.assert_array_equal(own[4], shared[4])


def test_a_new_scene_frees_the_old_scenes_context(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    first = load_scene(seed=3)
    render_rgb(first, 192)
    view = render_rgb(first, 96)
    second = load_scene(seed=3)
    np.testing.assert_array_equal(render_rgb(second, 96), view)
    assert set(camera._CONTEXTS) == {id(second.model)}
    assert {k[0] for k in camera._RENDERERS} == {id(second.model)}


def test_an_observation_drawn_once_has_the_pixels_and_depth_of_two_renders(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(0)
    for seed, look in ((3, None), (8, None), (3, "random"), (5, "random")):
        sims = [load_scene(seed=seed, look=look) for _ in range(2)]
        for k in range(3):
            q = rng.uniform(-0.6, 0.6, 7)
            for s in sims:
                s.data.qpos[:7] = s.data.qpos[:7] + q if k else s.data.qpos[:7]
                camera._mujoco().mj_forward(s.model, s.data)
            once = sims[0].observe()
            with monkeypatch.context() as m:
                m.setattr(camera, "_rgb_and_depth", lambda r: None)  # one render for the colours, one for depth
                twice = sims[1].observe()
            np.testing.assert_array_equal(once.rgb, twice.rgb)
            np.testing.assert_array_equal(once.depth, twice.depth)
            assert once.depth.dtype == twice.depth.dtype == np.float32
