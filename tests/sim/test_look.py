"""Looks: the default look is today's scene, random looks stay in the training envelope,
held-out looks in values training never draws, and a look survives a scene file."""

import hashlib

import numpy as np
import pytest

from dreamplan.sim.camera import CameraModel, add_render_noise, render_rgb, visible_pixels
from dreamplan.sim.loader import load_scene, random_scene_xml
from dreamplan.sim.look import ENVELOPE, FAMILIES, OUTSIDE, Look, LookError, is_held_out_value, look_rng
from dreamplan.sim.scene import camera_pose, frames_blocks, look_for_seed, sample_layout
from dreamplan.tasks import COLOURS

# sha256 of random_scene_xml(0) + (3) + (10001) before looks existed (commit 32f42b7)
TODAY_XML_SHA256 = "048088e875eed68b80bd6ff03d0dbcc91096f71397d9748f3e954848ce58a847"


def _wrapped(name: str, value: float) -> float:
    return value % 360.0 if name in ("table_hue_deg", "light_azimuth_deg") else value


def _base(name: str) -> str:
    for k in ENVELOPE:
        if name == k or name.startswith(k + "_"):
            return k
    raise KeyError(name)


def test_default_look_is_todays_scene_byte_for_byte():
    xml = "".join(random_scene_xml(s) for s in (0, 3, 10001))
    assert hashlib.sha256(xml.encode()).hexdigest() == TODAY_XML_SHA256
    assert random_scene_xml(3, Look.default()) == random_scene_xml(3) == random_scene_xml(3, "default")


def test_default_look_observation_has_no_noise_and_noise_is_seeded_per_frame():
    sim = load_scene(seed=4)
    assert sim.render_noise == 0.0
    np.testing.assert_array_equal(sim.observe().rgb, render_rgb(sim, 96))
    img = np.full((8, 8, 3), 100, np.uint8)
    a, b, c = (add_render_noise(img, 2.0, 7, f) for f in (0, 0, 1))
    np.testing.assert_array_equal(a, b)
    assert (a != c).any() and (a != img).any()
    assert abs(float(a.astype(float).std()) - 2.0) < 0.6


@pytest.mark.parametrize("seed", range(0, 60, 3))
def test_random_looks_stay_in_the_training_envelope_and_out_of_held_out_cells(seed):
    look = Look.random(look_rng(seed))
    assert look.kind == "random"
    for name, value in look.parameters().items():
        base = _base(name)
        lo, hi = ENVELOPE[base]
        v = _wrapped(base, value)
        assert lo - 1e-9 <= v <= hi + 1e-9, (name, value)
        if base not in ("light_count", "table_texture_contrast"):  # a count; a difference clipped at white
            assert not is_held_out_value(base, v), (name, value)


def test_block_shades_and_scale_parameters_respect_cells():
    rng = np.random.default_rng(0)
    for _ in range(50):
        look = Look.random(rng)
        for dh, ss, vs in look.block_shades:
            for name, v in (("block_hue_deg", dh), ("block_saturation_scale", ss), ("block_value_scale", vs)):
                assert not is_held_out_value(name, v)
        # shades keep the colour name: the hue stays closest to its own block colour
        from dreamplan.sim.look import BLOCK_RGBA, hsv

        for c in COLOURS:
            h = hsv(look.block_rgb(c))[0]
            dist = {o: min(abs(h - hsv(BLOCK_RGBA[o])[0]), 360 - abs(h - hsv(BLOCK_RGBA[o])[0])) for o in COLOURS}
            assert min(dist, key=dist.get) == c


@pytest.mark.parametrize("family", FAMILIES)
def test_held_out_looks_change_one_family_in_cells_training_never_draws(family):
    rng = np.random.default_rng(1)
    default = Look.default().parameters()
    prefixes = {
        "table": ("table_", "floor_"),
        "light": ("light_", "headlight_"),
        "camera": ("camera_",),
        "block": ("block_",),
    }[family]
    for _ in range(20):
        look = Look.held_out(rng, family)
        assert look.kind == f"held-out:{family}"
        p = look.parameters()
        changed = {k for k in p if k not in default or abs(p[k] - default[k]) > 1e-9}
        assert changed and all(k.startswith(prefixes) for k in changed), changed
        for k in changed:
            base = _base(k)
            if base in ("light_count", "table_texture_contrast"):
                continue
            v = _wrapped(base, p[k])
            assert is_held_out_value(base, v), (k, p[k])
        out = Look.held_out(rng, family, outside=True)
        q = out.parameters()
        outside = [
            k
            for k in q
            if _base(k) in OUTSIDE
            and not (ENVELOPE[_base(k)][0] - 1e-9 <= _wrapped(_base(k), q[k]) <= ENVELOPE[_base(k)][1] + 1e-9)
        ]
        assert outside, q


def test_unknown_family_and_mode_are_refused():
    with pytest.raises(LookError, match="unknown look family 'sky'; choose one of table"):
        Look.held_out(np.random.default_rng(0), "sky")
    with pytest.raises(LookError, match="unknown look 'fancy'; choose one of default, random, mixed"):
        look_for_seed(3, "fancy")


def test_look_records_round_trip_and_malformed_ones_are_named():
    for look in (Look.default(), Look.random(look_rng(5)), Look.held_out(look_rng(6), "light", outside=True)):
        assert Look.from_dict(look.as_dict()) == look
    rec = Look.default().as_dict()
    del rec["fovy_deg"]
    with pytest.raises(LookError, match="lacks fovy_deg"):
        Look.from_dict(rec)
    rec = Look.default().as_dict() | {"table_texture": "marble"}
    with pytest.raises(LookError, match="unknown table texture 'marble'"):
        Look.from_dict(rec)


def test_evaluation_seeds_never_get_a_training_look():
    kinds = {look_for_seed(s, "random").kind for s in range(10000, 10040)}
    assert kinds <= {f"held-out:{f}" for f in FAMILIES} and len(kinds) >= 3
    assert {look_for_seed(s, "random").kind for s in range(0, 20)} == {"random"}
    mixed = [look_for_seed(s, "mixed").kind for s in range(200)]
    assert 0.15 < mixed.count("default") / 200 < 0.35 and set(mixed) == {"default", "random"}


@pytest.mark.parametrize("seed", [2, 9, 31, 57])
def test_a_random_look_scene_renders_its_look_and_frames_every_block(seed):
    sim = load_scene(seed=seed, look="random")
    look = sim.look
    assert look.kind == "random" and sim.render_noise == pytest.approx(look.render_noise)
    assert frames_blocks(sample_layout(seed), look)
    assert min(visible_pixels(sim).values()) >= 15
    cam = CameraModel.from_sim(sim)
    pos, rot = camera_pose(look)
    np.testing.assert_allclose(cam.position, pos, atol=1e-6)
    np.testing.assert_allclose(cam.rotation, rot, atol=1e-5)
    assert cam.fovy_deg == pytest.approx(look.fovy_deg)
    back = CameraModel.from_dict(cam.as_dict())
    np.testing.assert_allclose(back.rotation, cam.rotation, atol=1e-6)
    g = sim.model.geom("block_red").rgba[:3]
    np.testing.assert_allclose(g, look.block_rgb("red"), atol=1e-5)
    a, b = sim.observe(), sim.observe()
    if look.render_noise > 0:
        assert (a.rgb != b.rgb).any()  # a new noise draw per frame
    sim.reset()
    np.testing.assert_array_equal(sim.observe().rgb, a.rgb)  # ... the same after a reset


def test_a_saved_random_look_scene_loads_with_the_same_look(tmp_path):
    path = tmp_path / "s.xml"
    path.write_text(random_scene_xml(12, "random"))
    seeded, loaded = load_scene(seed=12, look="random"), load_scene(path=path)
    assert loaded.render_noise == pytest.approx(seeded.render_noise) and loaded.render_noise > 0
    for name in ("table", "block_blue", "floor"):
        np.testing.assert_allclose(loaded.model.geom(name).rgba, seeded.model.geom(name).rgba)
    np.testing.assert_allclose(loaded.model.light_dir, seeded.model.light_dir)
    assert CameraModel.from_sim(loaded).as_dict() == CameraModel.from_sim(seeded).as_dict()
    np.testing.assert_array_equal(render_rgb(loaded, 64), render_rgb(seeded, 64))


@pytest.mark.parametrize(
    "spec, seeds",
    [
        ("random", [1, 21]),
        ("random", [41, 61]),
        ("held-out:light", [11]),
        ("held-out:block", [31]),
        ("outside:table", [51, 71]),
    ],
)
def test_perception_finds_every_block_under_random_and_held_out_looks(spec, seeds):
    from dreamplan.perception.blocks import locate_blocks

    for seed in seeds:
        sim = load_scene(seed=seed, look=spec)
        seen = locate_blocks(sim.observe(), CameraModel.from_sim(sim))
        for c, p in sim.block_positions().items():
            assert seen[c] is not None, (seed, c)
            assert np.linalg.norm(seen[c].position[:2] - np.array(p[:2])) < 0.01, (seed, c, sim.look.kind)


def test_a_washed_out_top_face_is_still_its_colour():
    """Seed 1's random look lights the yellow block so brightly that its top face drops
    to saturation ~0.5: colour alone (the stricter threshold) misses it, depth keeps it."""
    from dreamplan.perception.blocks import colour_masks, locate_blocks

    sim = load_scene(seed=1, look="random")
    obs = sim.observe()
    seen = locate_blocks(obs, CameraModel.from_sim(sim))
    assert colour_masks(obs.rgb)["yellow"].sum() < 0.6 * seen["yellow"].pixels
    truth = np.array(sim.block_positions()["yellow"][:2])
    assert np.linalg.norm(seen["yellow"].position[:2] - truth) < 0.006


def test_scene_save_look_option(cli, tmp_path):
    out = tmp_path / "s.xml"
    res = cli("scene", "save", "--seed", "12", "--look", "random", "-o", str(out))
    assert res.exit_code == 0, res.stderr
    assert out.read_text() == random_scene_xml(12, "random") != random_scene_xml(12)
    res = cli("scene", "save", "--seed", "12", "--look", "sunny", "-o", str(tmp_path / "t.xml"))
    assert res.exit_code == 2 and "unknown look 'sunny'" in res.stderr and not (tmp_path / "t.xml").exists()
    res = cli("scene", "save", "--seed", "12", "--look", "held-out:sky", "-o", str(tmp_path / "t.xml"))
    assert res.exit_code == 2 and "unknown look family 'sky'" in res.stderr
    res = cli("scene", "show", "--scene", str(out), "--look", "random", "-o", str(tmp_path / "x.png"))
    assert res.exit_code == 2 and "carries its own look" in res.stderr
    res = cli("scene", "save", "--seed", "10003", "--look", "random", "-o", str(tmp_path / "e.xml"))
    assert res.exit_code == 0 and "dreamplan_tabletop_seed10003" in (tmp_path / "e.xml").read_text()
    assert look_for_seed(10003, "random").kind.startswith("held-out:")


def test_the_default_look_lies_in_training_cells():
    for name, value in Look.default().parameters().items():
        base = _base(name)
        if base in ("light_count", "table_texture_contrast"):
            continue
        lo, hi = ENVELOPE[base]
        v = _wrapped(base, value)
        assert lo <= v <= hi and not is_held_out_value(base, v), (name, value)


def test_training_looks_are_those_the_collected_dataset_has():
    """The looks (and their MJCF) of seeds 0-299 under --looks mixed, as collected from
    commit aac237c on: changing them would make new episodes unlike the dataset's."""
    import json

    from dreamplan.sim.scene import scene_xml

    h = hashlib.sha256()
    for s in range(0, 300):
        lk = look_for_seed(s, "mixed")
        h.update(json.dumps(lk.as_dict()).encode())
        h.update(scene_xml(sample_layout(s), None, lk).encode())
    assert h.hexdigest() == "17ae6965239ec906d27772156f5fdd126ac75218bd3c639fb6ecbcedbe9093df"
