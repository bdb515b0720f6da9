"""Prospection: composed frames, the arrow overlay, plan.json's imagined blocks, the
image metrics and the eval's prospection records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dreamplan.evaluation.image_metrics import VISIBLE_MIN_PIXELS, blob_pixels, psnr, ssim, visible
from dreamplan.perception.blocks import colour_masks, locate_blocks
from dreamplan.pictures.overlay import ARROW_RGB, draw_arrows, movement_arrows, prospection_sheet
from dreamplan.pictures.prospection import compose_frame, cut_scene, inpaint
from dreamplan.tasks import COLOURS, PoseGoal, Subgoal


@pytest.fixture(scope="module")
def scene():
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=3)
    obs = sim.observe()
    return sim, obs, locate_blocks(obs, obs.camera)


def _free_spot(obs, seen) -> np.ndarray:
    """A table point [m] at least 8 cm from every block, inside the view."""
    taken = [s.position[:2] for s in seen.values()]
    for x in np.linspace(0.35, 0.6, 11):
        for y in np.linspace(-0.15, 0.15, 11):
            if min(np.linalg.norm(np.array([x, y]) - t) for t in taken) > 0.08:
                return np.array([x, y, seen["red"].position[2]])
    raise AssertionError("no free spot in the scene")


def test_composer_keeps_untouched_blocks_and_moves_the_moved_one(scene):
    _, obs, seen = scene
    cut = cut_scene(obs)
    blocks = {c: tuple(s.position) for c, s in seen.items()}
    target = _free_spot(obs, seen)
    blocks["red"] = tuple(target)
    frame = compose_frame(cut, blocks)
    assert frame.moved == ("red",)
    for c in ("green", "yellow", "blue"):  # untouched: drawn where they are, pixel for pixel
        assert visible(frame.rgb, c, seen[c].pixel, 96)
        mask = colour_masks(obs.rgb)[c]
        assert np.array_equal(frame.rgb[mask], obs.rgb[mask])
    # the moved block is seen at the projection of its new position, not where it was
    at = obs.camera.project(target[None], 96)[0]
    assert visible(frame.rgb, "red", at, 96)
    assert blob_pixels(frame.rgb, "red", seen["red"].pixel, 96) == 0
    rows, cols = np.nonzero(colour_masks(frame.rgb)["red"])
    assert np.hypot(cols.mean() + 0.5 - at[0], rows.mean() + 0.5 - at[1]) < 1.5


def test_composer_draws_at_the_given_pixel_and_ignores_jitter(scene):
    _, obs, seen = scene
    cut = cut_scene(obs)
    blocks = {c: tuple(s.position) for c, s in seen.items()}
    blocks["blue"] = tuple(seen["blue"].position + [0.004, -0.003, 0.0])  # under 1 cm: not moved
    frame = compose_frame(cut, blocks, {**{c: tuple(s.pixel) for c, s in seen.items()}, "blue": (70.0, 20.0)})
    assert frame.moved == ()
    assert np.array_equal(frame.rgb[colour_masks(obs.rgb)["blue"]], obs.rgb[colour_masks(obs.rgb)["blue"]])
    blocks["blue"] = tuple(seen["blue"].position + [0.05, 0.0, 0.0])
    frame = compose_frame(cut, blocks, {**{c: tuple(s.pixel) for c, s in seen.items()}, "blue": (70.0, 20.0)})
    assert frame.moved == ("blue",) and frame.pixels["blue"] == (70.0, 20.0)
    assert visible(frame.rgb, "blue", (70.0, 20.0), 96)


def test_inpaint_fills_a_hole_from_its_surroundings():
    img = np.zeros((20, 20, 3), np.uint8)
    img[:, :10] = 100
    img[:, 10:] = 200
    hole = np.zeros((20, 20), bool)
    hole[8:12, 2:6] = True
    img2 = img.copy()
    img2[hole] = (255, 0, 0)
    out = inpaint(img2, hole)
    assert np.array_equal(out, img)  # a flat region is filled flat


def _plan(blocks_per_step, rgb):
    from dreamplan.planner.planner import ImaginedPlan, ImaginedStep

    goal = PoseGoal((0.5, 0.0, 0.1), (1.0, 0.0, 0.0, 0.0), 1.0)
    steps = [
        ImaginedStep(
            Subgoal("align", "red", None),
            1.0,
            (1.0, 1.0, 1.0),
            goal,
            rgb,
            np.zeros(rgb.shape[:2]),
            {},
            b,
            {c: (0.0, 0.0) for c in b},
        )
        for b in blocks_per_step
    ]
    return ImaginedPlan("put red on blue", ["put", "red", "on", "blue"], [], steps, 0.1)


def test_overlay_draws_arrows_only_for_moved_blocks(scene):
    _, obs, seen = scene
    cut = cut_scene(obs)
    still = {c: tuple(s.position) for c, s in seen.items()}
    moved = {**still, "red": tuple(_free_spot(obs, seen))}
    f_still, f_moved = compose_frame(cut, still), compose_frame(cut, moved)
    assert movement_arrows(cut, f_still) == []
    arrows = movement_arrows(cut, f_moved)
    assert len(arrows) == 1 and np.allclose(arrows[0][0], cut.patches["red"].pixel)
    assert np.allclose(arrows[0][1], f_moved.pixels["red"])
    drawn = draw_arrows(np.zeros((192, 192, 3), np.uint8), arrows, 96)
    magenta = np.all(drawn == ARROW_RGB, -1)
    assert magenta.sum() > 20
    rows, cols = np.nonzero(magenta)
    end = np.array(arrows[0][1]) * 2
    assert np.min(np.hypot(cols - end[0], rows - end[1])) < 8  # the head points at the imagined place

    learned = np.full((48, 48, 3), 200, np.uint8)
    view = np.full((192, 192, 3), 200, np.uint8)

    def magenta_in(plan, frames):
        return int(np.all(prospection_sheet(plan, cut, frames, view) == ARROW_RGB, -1).sum())

    base = magenta_in(_plan([still, still], learned), [f_still, f_still])
    assert magenta_in(_plan([still, moved], learned), [f_still, f_moved]) > base + 20


def test_psnr_and_ssim_known_answers():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (32, 32, 3)).astype(np.uint8)
    assert psnr(a, a) == float("inf") and ssim(a, a) == pytest.approx(1.0)
    b = np.clip(a.astype(int) + 10, 0, 255).astype(np.uint8)
    mse = np.mean((a.astype(float) - b) ** 2)
    assert psnr(a, b) == pytest.approx(10 * np.log10(255**2 / mse))
    flat = np.full((16, 16), 10.0)
    c1 = (0.01 * 255) ** 2  # two flat images: SSIM is the luminance term (2 x y + C1) / (x^2 + y^2 + C1)
    assert ssim(flat.astype(np.uint8), np.full((16, 16), 40, np.uint8)) == pytest.approx(
        (2 * 10 * 40 + c1) / (10**2 + 40**2 + c1)
    )
    assert ssim(a, 255 - a) < 0  # anti-correlated
    noise = rng.normal(0, 1, a.shape)

    def noisy(k: float) -> np.ndarray:
        return np.clip(a + k * noise, 0, 255).astype(np.uint8)

    assert 0 < ssim(a, noisy(60)) < ssim(a, noisy(20)) < ssim(a, noisy(5)) < 1  # more noise, less similar
    with pytest.raises(ValueError):
        ssim(a, a[:16])


def test_blob_visibility_test():
    img = np.full((96, 96, 3), (200, 180, 150), np.uint8)
    img[40:47, 60:67] = (220, 20, 20)  # a 7 px red square
    assert visible(img, "red", (63.5, 43.5), 96)
    assert not visible(img, "red", (20.0, 20.0), 96)
    assert not visible(img, "blue", (63.5, 43.5), 96)
    small = np.full((48, 48, 3), (200, 180, 150), np.uint8)
    small[21, 31] = (220, 20, 20)  # a one-pixel smear is not a block
    assert not visible(small, "red", (63.0, 43.0), 96)


def test_imagine_writes_imagined_blocks_and_composed_frames(cli, tmp_path):
    out = tmp_path / "im"
    res = cli("imagine", "put red on blue", "--seed", "2", "--out", str(out), "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    on_disk = json.loads((out / "plan.json").read_text())
    assert on_disk["imagined_blocks"] == doc["imagined_blocks"]
    assert len(doc["imagined_blocks"]) == 5 and len(doc["imagined_pixels"]) == 5
    for step in doc["imagined_blocks"]:
        assert set(step) == set(COLOURS) and all(len(p) == 3 for p in step.values())
    assert [p.split("/")[-1] for p in doc["images"]["composed"]] == [
        f"composed_{k}_{s['verb']}.png" for k, s in enumerate(doc["plan"], 1)
    ]
    for p in doc["images"]["composed"]:
        assert (out / p.split("/")[-1]).read_bytes()[:4] == b"\x89PNG"
    seen = doc["images"]["composer"]["observed_blocks"]
    assert set(seen) == set(COLOURS) and all(v is not None for v in seen.values())
    assert len(doc["images"]["composer"]["moved"]) == 5
    # the positions are the world model's decode anchored to the blocks seen: the blocks the
    # plan does not carry stand exactly where the camera sees them, red rests on blue
    learned = doc["imagined_blocks_learned"]
    assert len(learned) == 5 and all(set(step) == set(COLOURS) for step in learned)
    final = doc["imagined_blocks"][-1]
    for c in ("green", "yellow", "blue"):
        assert final[c] == pytest.approx(seen[c], abs=1e-4)
    assert final["red"] == pytest.approx([seen["blue"][0], seen["blue"][1], seen["blue"][2] + 0.035], abs=1e-4)
    assert final != learned[-1]
    # the imagined frame of each step is the composed one (beside the learned depth); the
    # decoder's own RGB | depth is written beside it
    from PIL import Image

    for k, s in enumerate(doc["plan"], 1):
        imagined = np.asarray(Image.open(out / f"imagined_{k}_{s['verb']}.png"))
        composed = np.asarray(Image.open(out / f"composed_{k}_{s['verb']}.png"))
        learned_png = np.asarray(Image.open(out / f"learned_{k}_{s['verb']}.png"))
        side = composed.shape[0]
        assert imagined.shape == learned_png.shape == (side, 2 * side, 3)
        assert np.array_equal(imagined[:, :side], composed)
        assert np.array_equal(imagined[:, side:], learned_png[:, side:])  # the same depth
    assert [p.split("/")[-1] for p in doc["images"]["learned"]] == [
        f"learned_{k}_{s['verb']}.png" for k, s in enumerate(doc["plan"], 1)
    ]


def test_eval_prospection_records(tiny_model, tmp_path, monkeypatch):
    pytest.importorskip("torch")
    from dreamplan.evaluation import runner
    from dreamplan.evaluation.runner import EvalConfig, run_eval

    # the tiny model's plans are no real plans, which the evaluation (as run) refuses; the
    # records of prospection are what this test reads, so its plan is run as it is
    monkeypatch.setattr(runner, "runs_as_imagined", lambda task, subgoals: True)

    res = run_eval(
        EvalConfig(models=(str(tiny_model),), conditions=("prospection",), episodes=1, controller="servo"),
        tmp_path,
        workers=1,
    )
    rec = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["condition"] == "prospection" and rec["instruction"]["family"] == "templated"
    steps = rec["prospection"]["steps"]
    assert len(steps) == len(rec["steps"]) >= 1
    for s in steps:
        assert s["moved"] == rec["goal"]["pick"]
        assert set(s["error_cm"]) == set(COLOURS) and all(e >= 0 for e in s["error_cm"].values())
        assert set(s["visible"]) == set(s["blob_pixels"]) == {"learned", "composed", "real"}
        for src, counts in s["blob_pixels"].items():  # the counts behind each verdict
            assert set(counts) == set(COLOURS)
            assert all(s["visible"][src][c] == (n >= VISIBLE_MIN_PIXELS) for c, n in counts.items())
        assert -1 <= s["ssim_learned"] <= 1 and -1 <= s["ssim_composed"] <= 1 and s["psnr_composed"] > 0
        for c in COLOURS:  # the error is the distance of the imagined to the real position
            assert s["error_cm"][c] == pytest.approx(
                100 * np.linalg.norm(np.subtract(s["imagined"][c], s["real"][c])), abs=2e-3
            )
    agg = res["tiny:prospection"]["prospection"]
    assert agg["episodes"] == 1 and agg["per_step"][0]["episodes"] == 1
    assert (tmp_path / "gallery_prospection.png").read_bytes()[:4] == b"\x89PNG"
    assert "## Prospection" in (tmp_path / "results.md").read_text()


def test_a_block_put_on_another_leaves_the_one_below_visible(scene):
    """In the composed frame the block below a stack keeps its visible front face (the
    block on top is pasted without the soft rim that blends a patch into the table)."""
    from dreamplan.tasks import BLOCK_SIZE

    _, obs, seen = scene
    cut = cut_scene(obs)
    blocks = {c: tuple(s.position) for c, s in seen.items()}
    blocks["red"] = tuple(np.asarray(seen["blue"].position) + [0.0, 0.0, BLOCK_SIZE])
    frame = compose_frame(cut, blocks)
    size = obs.rgb.shape[0]
    where = {c: obs.camera.project(np.asarray(p)[None], size)[0] for c, p in blocks.items()}
    assert visible(frame.rgb, "red", where["red"], size)
    assert visible(frame.rgb, "blue", where["blue"], size)
    for c in ("green", "yellow"):
        assert visible(frame.rgb, c, where[c], size)
