"""A scene file holding anything besides dreamplan's tabletop (the arm, the table, the
four blocks) is refused at load, naming the object, before anything moves (issue 29,
case 8: a fifth block on the block to pick, on the target or above it was planned as
`ok` and the run ended holding a block 10 cm up)."""

from __future__ import annotations

import re

import pytest

from dreamplan.errors import SceneError
from dreamplan.sim.loader import load_scene, random_scene_xml

SEED = 1


def _with(extra: str, xml: str | None = None) -> str:
    xml = xml or random_scene_xml(SEED)
    return xml.replace("  </worldbody>", f"    {extra}\n  </worldbody>")


def _block_pos(xml: str, colour: str) -> list[float]:
    return [float(v) for v in re.search(rf'<body name="block_{colour}" pos="([^"]+)"', xml).group(1).split()]


def _purple(at, joint: bool = False) -> str:
    x, y, z = at
    return (
        f'<body name="block_purple" pos="{x} {y} {z}">{"<freejoint/>" if joint else ""}'
        '<geom class="block" name="block_purple" rgba="0.6 0.1 0.8 1"/></body>'
    )


XML = random_scene_xml(SEED)
RED, BLUE = _block_pos(XML, "red"), _block_pos(XML, "blue")


@pytest.mark.parametrize(
    "extra, named",
    [
        (_purple((RED[0], RED[1], 0.0525)), "body 'block_purple' at (0.46, 0.16, 0.05) m"),  # on the block to pick
        (
            _purple((BLUE[0], BLUE[1], 0.0525), joint=True),
            "body 'block_purple' at (0.37, 0.15, 0.05) m",
        ),  # on the target
        (_purple((BLUE[0], BLUE[1], 0.10)), "body 'block_purple' at (0.37, 0.15, 0.10) m"),  # floating above it
        (
            f'<body name="mug" pos="{RED[0] + 0.05} {RED[1]} 0.03"><geom type="cylinder" size="0.02 0.03"/></body>',
            "body 'mug' at (0.51, 0.16, 0.03) m",
        ),  # beside it
        ('<body pos="0.9 0.9 0.02"><geom type="sphere" size="0.01"/></body>', "body '#15 (unnamed)' at (0.90, 0.90"),
        ('<geom type="box" size="0.01 0.01 0.01" pos="0.4 0.1 0.01"/>', "geom '#"),  # fixed to the world
    ],
)
def test_a_fifth_object_is_refused_at_load_and_named(tmp_path, extra, named):
    path = tmp_path / "scene.xml"
    path.write_text(_with(extra))
    with pytest.raises(SceneError) as info:
        load_scene(path=path)
    msg = str(info.value)
    assert named in msg and "which dreamplan's tabletop does not" in msg, msg


def test_a_second_geom_on_a_block_is_refused(tmp_path):
    xml = XML.replace(
        '<geom class="block" name="block_red"',
        '<geom type="sphere" size="0.01" pos="0 0 0.03"/><geom class="block" name="block_red"',
        1,
    )
    path = tmp_path / "scene.xml"
    path.write_text(xml)
    with pytest.raises(SceneError, match="1 geom\\(s\\) more than dreamplan's own on body 'block_red'"):
        load_scene(path=path)


@pytest.mark.parametrize(
    "look, arrangement", [(None, "flat"), ("random", "stacked"), ("outside:camera", "flat"), ("held-out:table", "flat")]
)
def test_saved_scenes_hold_nothing_foreign(tmp_path, look, arrangement):
    path = tmp_path / "scene.xml"
    path.write_text(random_scene_xml(7, look, arrangement))
    load_scene(path=path)


@pytest.mark.parametrize(
    "args", [("run", "put red on blue", "--yes"), ("run", "--goal", "red:blue"), ("imagine", "put red on blue")]
)
def test_nothing_moves_and_nothing_is_written(cli, tmp_path, args):
    path = tmp_path / "scene.xml"
    path.write_text(_with(_purple((RED[0], RED[1], 0.0525))))
    out = tmp_path / "out"
    res = (
        cli(*args, "--scene", str(path), "--controller", "servo", "--out", str(out))
        if args[0] == "run"
        else cli(*args, "--scene", str(path), "--out", str(out))
    )
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "block_purple" in lines[0] and "Traceback" not in res.output
    assert not out.exists()


# -- the camera's view: a coloured thing that is no block makes the scene unfamiliar -------------


def test_a_purple_cube_on_a_block_is_seen_as_not_a_block():
    from dreamplan.perception.familiarity import scene_problems
    from dreamplan.sim.camera import CameraModel

    sim = load_scene(seed=21)
    cam = CameraModel.from_sim(sim)
    assert scene_problems(sim.observe(), cam) == []
    red, green = sim.block_qpos_adr["red"], sim.block_qpos_adr["green"]
    sim.model.geom_rgba[sim.block_geom["green"]] = [0.6, 0.1, 0.8, 1.0]  # green painted purple, put on red
    sim.data.qpos[green : green + 3] = [sim.data.qpos[red], sim.data.qpos[red + 1], sim.data.qpos[red + 2] + 0.035]
    sim._mj.mj_forward(sim.model, sim.data)
    problems = scene_problems(sim.observe(), cam)
    assert any(
        p.startswith("the camera sees a coloured thing that is not one of the four blocks at (")
        and "from the red block" in p
        for p in problems
    ), problems


@pytest.mark.parametrize("at", [(RED[0], RED[1], 0.0525), (BLUE[0], BLUE[1], 0.10)])
def test_past_the_load_check_the_verdict_is_unfamiliar_and_nothing_moves(cli, tmp_path, monkeypatch, at):
    import json

    import dreamplan.sim.loader as loader

    monkeypatch.setattr(loader, "foreign_objects", lambda model, known: [])  # as if the object were not in the file
    path = tmp_path / "scene.xml"
    path.write_text(_with(_purple(at)))
    out = tmp_path / "out"
    res = cli("run", "put red on blue", "--yes", "--scene", str(path), "--controller", "servo", "--out", str(out))
    assert res.exit_code == 3, res.output
    report = json.loads((out / "report.json").read_text())
    assert report["verdict"]["kind"] == "unfamiliar" and not report.get("steps")
    assert "not one of the four blocks" in report["verdict"]["reason"]
