import pytest

from dreamplan.errors import SceneError
from dreamplan.sim.loader import load_scene, random_scene_xml

MINIMAL_BROKEN = """<mujoco><worldbody>
  <body name="block_red"><freejoint/><geom name="block_red" type="box" size="0.0175 0.0175 0.0175"/></body>
  <body name="block_blue"><geom name="block_blue" type="sphere" size="0.02"/></body>
</worldbody></mujoco>"""


def test_saved_scene_round_trips(tmp_path):
    path = tmp_path / "scene.xml"
    path.write_text(random_scene_xml(4))
    a, b = load_scene(path=path), load_scene(seed=4)
    assert a.block_positions() == b.block_positions()
    assert (a.arm_q == b.arm_q).all()
    assert a.seed is None and a.source == str(path)


def test_incomplete_scene_names_everything_missing(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text(MINIMAL_BROKEN)
    with pytest.raises(SceneError) as info:
        load_scene(path=path)
    msg = str(info.value)
    for needed in (
        "joint1",
        "joint7",
        "finger_left",
        "act_joint1",
        "gripper",
        "'grip'",
        "'workspace'",
        "block_green",
        "block_yellow",
        "block_blue must have one free joint",
        "cube",
        "geom 'table'",
    ):
        assert needed in msg, needed
    assert "no body block_green, block_yellow (a scene needs blocks red, green, yellow, blue)" in msg
    assert "dreamplan scene save" in msg


def test_edited_scene_missing_the_camera(tmp_path):
    xml = random_scene_xml(0)
    start = xml.index("<camera")
    xml = xml[:start] + xml[xml.index("/>", start) + 2 :]
    path = tmp_path / "nocam.xml"
    path.write_text(xml)
    with pytest.raises(SceneError, match=r"lacks what dreamplan needs: camera 'workspace'"):
        load_scene(path=path)


def test_unreadable_and_missing_files(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body>")
    with pytest.raises(SceneError, match="cannot read scene file"):
        load_scene(path=bad)
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(path=tmp_path / "nope.xml")
    with pytest.raises(SceneError, match="is a directory; give the MJCF file"):
        load_scene(path=tmp_path)
    with pytest.raises(SceneError, match="non-negative"):
        load_scene(seed=-1)
