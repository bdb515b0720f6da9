"""The verdict on a plan with the shipped model: kinds, grounding, alternatives, the CLI
(exit 3, --yes, --choose, --json) and a terminal that is asked which reading."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from dreamplan.planner.planner import Planner
from dreamplan.planner.verdict import decide, ground_colour, seen_colours

SEED = 5


@pytest.fixture(scope="module")
def planner():
    return Planner.load()


@pytest.fixture(scope="module")
def scene(planner):
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=SEED)
    return sim, sim.observe(planner.size), CameraModel.from_sim(sim)


def _decide(planner, scene, text, **kw):
    sim, obs, cam = scene
    return decide(planner, obs, text, camera=cam, images=False, **kw)


@pytest.mark.parametrize(
    "text, kind, reading",
    [
        ("put red on blue", "ok", ("red", "blue")),
        ("Could you set the green cube atop the yellow one? thanks", "ok", ("green", "yellow")),
        ("put the yellow block on the blue block, not on the green one", "ok", ("yellow", "blue")),
        ("plaec teh rde blok on bleu", "ok", ("red", "blue")),
        ("put the block on the blue one", "ambiguous", None),
        ("red green", "ambiguous", None),
        ("put red on red", "impossible", None),
        ("put the purple block on blue", "impossible", None),
        ("put the biggest block on blue", "impossible", None),
        ("move the red block to the left", "unsupported", None),
        ("what colour is the leftmost block?", "unsupported", None),
        ("don't move anything", "unsupported", None),
        ("put the scarlet block on the navy block", "ok", ("red", "blue")),  # xkcd survey names
        ("set the crimson cube atop the azure one", "ok", ("red", "blue")),  # CSS azure is pale: the survey's
        ("put the zorblax block on the navy block", "unknown", None),
    ],
)
def test_each_verdict_kind(planner, scene, text, kind, reading):
    v = _decide(planner, scene, text)
    assert v.kind == kind, v.reason
    assert v.reason
    if reading is not None:
        assert (v.best.pick, v.best.place) == reading and v.best.carried_out
        assert v.best.probability == pytest.approx(1.0)
    if kind == "ambiguous":
        assert len(v.alternatives) >= 2 and sum(a.probability for a in v.alternatives) == pytest.approx(1.0)
        assert all(a.carried_out for a in v.alternatives)  # each reading has its own plan
        assert len({(a.pick, a.place) for a in v.alternatives}) == len(v.alternatives)
    if kind in ("impossible", "unsupported", "unknown"):
        assert not v.alternatives
    json.dumps(v.as_dict())


def test_unknown_words_are_named(planner, scene):
    v = _decide(planner, scene, "florp the red block onto the blue one")
    assert v.kind == "unknown" and v.unknown_words == ("florp",) and "'florp'" in v.reason


def test_colour_words_are_grounded_in_the_image_not_a_list(planner, scene):
    # none of these names appears in dreamplan's code: the CSS table gives RGB, the image the block
    source = "".join(p.read_text() for p in Path("dreamplan").rglob("*.py"))
    for word in ("tomato", "dodgerblue", "seagreen", "goldenrod"):
        assert word not in source
    v = _decide(planner, scene, "put the tomato cube on the dodger blue one")
    assert v.kind == "ok" and (v.best.pick, v.best.place) == ("red", "blue"), v.reason
    assert v.grounding == {"tomato": "red", "dodgerblue": "blue"} and v.best.carried_out
    v = _decide(planner, scene, "stack the goldenrod block on the sea green block")
    assert (v.kind, v.best.pick, v.best.place) == ("ok", "yellow", "green"), v.reason


def test_grounding_follows_what_the_camera_sees(scene):
    sim, obs, cam = scene
    seen = seen_colours(obs, cam)
    assert set(seen) == {"red", "green", "yellow", "blue"}
    assert ground_colour("crimson", seen)[0] == ["red"]
    assert ground_colour("navy", seen)[0] == ["blue"]
    assert ground_colour("white", seen)[0] == [] and ground_colour("hotpink", seen)[0] == []
    # the same word grounds to another block when the camera sees other colours
    rgb = obs.rgb.copy()
    from dreamplan.perception.blocks import colour_masks

    rgb[colour_masks(obs.rgb)["red"]] = (150, 150, 150)  # the red block out of view
    hidden = seen_colours(type(obs)(rgb, obs.depth, obs.joints), cam)
    assert "red" not in hidden and ground_colour("crimson", hidden)[0] == []


@pytest.mark.parametrize("word", ["olive green", "army green", "moss green", "khaki green", "pea green", "dark green"])
def test_a_shade_said_with_a_block_colour_last_is_that_block(scene, word):
    """ "olive green" is a green, though its hue is nearer the yellow block's (a trial moved yellow)."""
    sim, obs, cam = scene
    assert ground_colour(word, seen_colours(obs, cam))[0] == ["green"]


def test_a_shade_said_with_two_block_colours_names_both(scene):
    sim, obs, cam = scene
    seen = seen_colours(obs, cam)
    assert ground_colour("yellowish green", seen)[0] == ["green", "yellow"]
    assert ground_colour("bluish green", seen)[0] == ["green", "blue"]
    assert ground_colour("sky blue", seen)[0] == ["blue"] and ground_colour("pale blue", seen)[0] == ["blue"]


@pytest.mark.parametrize(
    "word", ["moss", "leaf", "pistachio", "avocado", "camo", "kiwi", "chartreuse", "lemon lime", "olive"]
)
def test_a_shade_people_call_green_is_never_read_as_the_yellow_block(scene, word):
    """HSV hue puts these nearer yellow; by perceptual hue they are green or between (asked)."""
    sim, obs, cam = scene
    got = ground_colour(word, seen_colours(obs, cam))[0]
    assert got and got != ["yellow"] and "green" in got, got


@pytest.mark.parametrize(
    ("hidden", "words"),
    [
        ("green", ["emerald", "mint", "lime", "fern", "moss", "olive", "chartreuse"]),
        ("yellow", ["lemon", "canary", "pear"]),
    ],
)
def test_a_shade_of_a_block_out_of_view_names_no_other_block(scene, hidden, words):
    """With the green block out of view, "mint" is no yellow (nor "lemon" green with the
    yellow one hidden): a review found the blocks beside the hidden one taken for it."""
    from dreamplan.perception.blocks import colour_masks

    sim, obs, cam = scene
    rgb = obs.rgb.copy()
    rgb[colour_masks(obs.rgb)[hidden]] = (150, 150, 150)
    seen = seen_colours(type(obs)(rgb, obs.depth, obs.joints), cam)
    assert hidden not in seen
    for word in words:
        assert ground_colour(word, seen)[0] == [], word


@pytest.mark.parametrize("word", ["lemon", "canary", "mustard", "gold", "banana", "butter"])
def test_yellows_stay_yellow(scene, word):
    sim, obs, cam = scene
    assert ground_colour(word, seen_colours(obs, cam))[0] == ["yellow"]


def test_a_block_the_camera_does_not_see_is_impossible(planner, scene):
    from dreamplan.perception.blocks import colour_masks

    sim, obs, cam = scene
    rgb = obs.rgb.copy()
    rgb[colour_masks(obs.rgb)["blue"]] = (150, 150, 150)
    v = decide(planner, type(obs)(rgb, obs.depth, obs.joints), "put red on blue", camera=cam, images=False)
    assert v.kind == "impossible" and "no blue block" in v.reason
    # when the scene also looks unfamiliar (a moved camera may leave a block out of view), the reason says so
    v = decide(
        planner,
        type(obs)(rgb, obs.depth, obs.joints),
        "put red on blue",
        camera=cam,
        images=False,
        scene_problems=["the camera is 6.3 cm from its usual place"],
    )
    assert v.kind == "impossible" and "no blue block" in v.reason and "6.3 cm from its usual place" in v.reason


def test_scene_problems_make_an_ok_verdict_unfamiliar(planner, scene):
    v = _decide(planner, scene, "put red on blue", scene_problems=["the table is a different colour"])
    assert v.kind == "unfamiliar" and "the table is a different colour" in v.reason and v.best.pick == "red"
    # a stronger verdict stays
    assert _decide(planner, scene, "put red on red", scene_problems=["x"]).kind == "impossible"


def test_alternatives_have_their_own_imagined_images(planner, scene):
    sim, obs, cam = scene
    v = decide(planner, obs, "put it on the blue one", camera=cam)
    assert v.kind == "ambiguous" and len(v.alternatives) == 3
    firsts = [a.plan.steps[0] for a in v.alternatives]
    assert all(s.rgb is not None for s in firsts)
    assert len({s.subgoal.to_obj for s in firsts}) == 3  # each aligns with its own block


# -- the command line ----------------------------------------------------------------------
def _report(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


def test_yes_never_overrides_a_verdict_and_exit_3_writes_why(cli, tmp_path):
    out = tmp_path / "r"
    res = cli(
        "run", "put the block on the blue one", "--seed", str(SEED), "--yes", "--controller", "servo", "--out", str(out)
    )
    assert res.exit_code == 3, res.stdout + res.stderr
    rep = _report(out)
    assert rep["needs_clarification"] and rep["executed"] is False and rep["verdict"]["kind"] == "ambiguous"
    assert not rep["steps"]  # nothing moved
    plan = json.loads((out / "plan.json").read_text())
    assert plan["verdict"]["kind"] == "ambiguous" and len(plan["verdict"]["alternatives"]) == 3
    for k in (1, 2, 3):
        assert (out / f"alternative_{k}_contact_sheet.png").is_file()
    assert "NEEDS CLARIFICATION" in res.stdout and "--choose" in res.stdout


def test_choose_executes_that_alternative(cli, tmp_path):
    out = tmp_path / "r"
    res = cli(
        "run",
        "put the block on the blue one",
        "--seed",
        str(SEED),
        "--choose",
        "2",
        "--controller",
        "servo",
        "--out",
        str(out),
    )
    assert res.exit_code == 0, res.stdout + res.stderr
    rep = _report(out)
    alt = rep["verdict"]["alternatives"][1]
    assert rep["chosen_alternative"] == 2 and rep["success"]
    assert rep["goal"] == {"pick": alt["pick"], "place": alt["place"]} and alt["place"] == "blue"
    res = cli(
        "run",
        "put the block on the blue one",
        "--seed",
        str(SEED),
        "--choose",
        "7",
        "--controller",
        "servo",
        "--out",
        str(tmp_path / "x"),
    )
    assert res.exit_code == 2 and "offers 3 alternatives" in res.stderr


@pytest.mark.parametrize(
    "text, kind",
    [
        ("put red on green", "ok"),
        ("red blue", "ambiguous"),
        ("put red on red", "impossible"),
        ("pick up the red block", "unsupported"),
        ("put the glorbix on blue", "unknown"),
    ],
)
def test_json_is_valid_for_every_verdict(cli, tmp_path, text, kind):
    res = cli("imagine", text, "--seed", str(SEED), "--json", "--out", str(tmp_path / "i"))
    doc = json.loads(res.stdout)
    assert doc["verdict"]["kind"] == kind and res.exit_code == (0 if kind == "ok" else 3)
    if kind != "ok":
        res = cli("run", text, "--seed", str(SEED), "--json", "--controller", "servo", "--out", str(tmp_path / "r"))
        rep = json.loads(res.stdout)
        assert res.exit_code == 3 and rep["verdict"]["kind"] == kind and rep["needs_clarification"]
        assert "Traceback" not in res.stdout + res.stderr


def test_unfamiliar_scene_stops_the_run_through_the_api(tmp_path):
    from dreamplan.cli._common import run_exit_code
    from dreamplan.execution.pipeline import run_instruction

    from dreamplan.execution.options import RunOptions

    rep, _ = run_instruction(
        "put red on blue",
        seed=SEED,
        out=tmp_path / "u",
        options=RunOptions(controller="servo", scene_problems=("the light is much dimmer than in training",)),
    )
    assert rep["verdict"]["kind"] == "unfamiliar" and not rep["executed"] and run_exit_code(rep) == 3
    json.dumps(rep)


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pty")
def test_a_terminal_is_asked_which_reading_and_the_chosen_one_runs(tmp_path):
    import pty
    import select
    import time

    out = tmp_path / "t"
    pid, fd = pty.fork()
    if pid == 0:  # the child: dreamplan on a terminal
        os.environ["COLUMNS"] = "200"
        os.execv(
            sys.executable,
            [
                sys.executable,
                "-m",
                "dreamplan",
                "run",
                "put the block on the blue one",
                "--seed",
                str(SEED),
                "--controller",
                "servo",
                "--out",
                str(out),
            ],
        )
    seen, answered = b"", False
    deadline = time.time() + 240
    while time.time() < deadline:
        r, _, _ = select.select([fd], [], [], 1.0)
        if not r:
            continue
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        seen += chunk
        if not answered and b"Which one should be executed?" in seen:
            os.write(fd, b"3\n")
            answered = True
    _, status = os.waitpid(pid, 0)
    text = seen.decode(errors="replace")
    assert answered, text
    assert "ambiguous" in text and "alternatives" in text and "Traceback" not in text
    assert os.waitstatus_to_exitcode(status) == 0, text
    rep = _report(out)
    alt = rep["verdict"]["alternatives"][2]
    assert rep["chosen_alternative"] == 3 and rep["goal"] == {"pick": alt["pick"], "place": "blue"}
    moved = {
        c
        for c in rep["blocks_initial"]
        if np.linalg.norm(np.asarray(rep["blocks_final"][c]) - np.asarray(rep["blocks_initial"][c])) > 0.01
    }
    assert rep["success"] and moved == {alt["pick"]}  # the chosen block, and only it, moved


def test_a_table_of_a_block_colour_does_not_hide_where_that_block_is():
    """The verdict's view of the blocks counts only pixels standing out of the table:
    a blue table does not make the blue block as wide as the table."""
    import dataclasses

    import numpy as np

    from dreamplan.planner.verdict import seen_colours
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=4)
    obs, cam = sim.observe(), CameraModel.from_sim(sim)
    points = cam.backproject(obs.depth)
    table = points[..., 2] < 0.002
    rgb = obs.rgb.copy()
    rgb[table] = (40, 70, 220)  # the table painted blue
    painted = dataclasses.replace(obs, rgb=rgb)
    true_x = (
        float(cam.project(np.asarray(sim.block_positions()["blue"])[None], obs.rgb.shape[0])[0, 0]) / obs.rgb.shape[0]
    )
    seen = seen_colours(painted, cam, distances=False)
    assert abs(seen["blue"].image_x - true_x) < 0.03
    assert abs(seen_colours(painted, None)["blue"].image_x - true_x) > abs(seen["blue"].image_x - true_x)


def test_a_near_tie_of_a_position_word_is_asked_about_not_left_to_the_model(planner):
    # seed 3: yellow and blue are 2.6 mm apart in distance from the robot; the model put yellow at p = 0.993
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=3)
    v = decide(planner, sim.observe(planner.size), "put the block farthest from the robot on green", images=False)
    assert v.kind == "ambiguous" and "fits more than one block about equally well" in v.reason
    assert {a.pick for a in v.alternatives} == {"yellow", "blue"}


@pytest.mark.parametrize(
    "text",
    [
        "put the leftmost block on the leftmost block",
        "put the block closest to the robot on the block closest to the robot",
    ],
)
def test_one_description_for_both_blocks_is_refused(planner, scene, text):
    # was: the place read as the leftmost of the other blocks (green on blue in seed 3)
    v = _decide(planner, scene, text)
    assert v.kind == "impossible" and "names both blocks" in v.reason and not v.alternatives


def test_a_block_not_said_is_asked_about_even_when_only_one_can_be_moved(planner):
    # stacked seed 5: green, red, blue in a tower, yellow alone; only blue can be picked up. "put the
    # block on yellow" and "the middle block of the tower" were ok: blue on yellow (the top one)
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=5, arrangement="stacked")
    obs = sim.observe(planner.size)
    v = decide(planner, obs, "put the block on yellow", images=False)
    assert v.kind == "ambiguous" and "does not say which block is the block to move" in v.reason
    assert [(a.pick, a.place) for a in v.alternatives] == [("blue", "yellow")]  # offered: --choose 1
    for text in ("put the middle block of the tower on yellow", "put the second block of the tower on yellow"):
        v = decide(planner, obs, text, images=False)
        assert v.kind == "unsupported" and "does not read which block that is" in v.reason
    assert decide(planner, obs, "put blue on yellow", images=False).kind == "ok"
