"""Blocks located in an observation: found once per observation, never stale."""

import dataclasses

import numpy as np
import pytest

from dreamplan.perception import blocks
from dreamplan.perception.blocks import locate_blocks
from dreamplan.sim.loader import load_scene


def test_an_observation_seen_again_gives_its_sightings_and_a_changed_one_its_own():
    sim = load_scene(seed=3)
    obs = sim.observe()
    first = locate_blocks(obs, obs.camera)
    blocks._SEEN.clear()
    fresh = locate_blocks(obs, obs.camera)  # computed again
    again = locate_blocks(obs, obs.camera)  # looked up
    for a, b, c in zip(first.values(), fresh.values(), again.values()):
        assert (a is None) == (b is None) == (c is None)
        if a is not None:
            assert np.array_equal(a.position, b.position) and np.array_equal(b.position, c.position)
            assert a.pixels == b.pixels == c.pixels
    red = again["red"]
    assert red is not None
    with pytest.raises(ValueError):
        red.position[0] = 0.0  # shared: read-only
    again["red"] = None  # a caller's dict is its own
    assert locate_blocks(obs, obs.camera)["red"] is not None
    rgb = obs.rgb.copy()
    rgb[blocks.colour_masks(obs.rgb)["red"]] = (128, 128, 128)  # the red block painted grey: not the cached one
    hidden = locate_blocks(dataclasses.replace(obs, rgb=rgb), obs.camera)
    assert hidden["red"] is None and hidden["blue"] is not None
    moved = dataclasses.replace(obs.camera, position=obs.camera.position + np.array([0.0, 0.0, 0.01]))
    assert not np.array_equal(locate_blocks(obs, moved)["blue"].position, again["blue"].position)
