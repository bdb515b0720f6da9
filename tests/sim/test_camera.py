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
