"""Robots: a robot described only by files outside the package is checked and runs the
oracle; the Panda has Franka's kinematics and hand; every controller conforms on every
registered robot; a model is refused for a robot it was not trained for."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from dreamplan.cli import app
from dreamplan.robots.description import RobotError, load_robot_file
from dreamplan.robots.registry import DEFAULT_ROBOT, check_model_robot, entries, model_robot, resolve_robot

DOC = Path(__file__).resolve().parents[2] / "docs" / "robots.md"
runner = CliRunner()


def _example(tmp_path: Path) -> Path:
    """The two files of docs/robots.md's complete example, written into ``tmp_path``."""
    text = DOC.read_text()
    example = text[text.index("## A complete example") :]
    toml = re.search(r"```toml\n(.*?)```", example, re.S).group(1)
    xml = re.search(r"```xml\n(.*?)```", example, re.S).group(1)
    (tmp_path / "robot.toml").write_text(toml)
    (tmp_path / re.search(r'^mjcf = "([^"]+)"', toml, re.M).group(1)).write_text(xml)
    return tmp_path / "robot.toml"


def test_a_robot_of_files_outside_the_package_passes_its_check_then_runs_the_oracle(tmp_path):
    robot = _example(tmp_path)
    desc = load_robot_file(robot)
    assert desc.name not in entries()  # nothing is registered
    checked = runner.invoke(app, ["robots", "check", str(robot), "--json"])
    assert checked.exit_code == 0, checked.output
    report = json.loads(checked.stdout)
    assert report["passed"] and {c["name"] for c in report["checks"]} == {
        "builds",
        "holds still",
        "gripper",
        "reaches",
        "grasps and lifts",
        "stays in view",
    }
    run = runner.invoke(
        app, ["run", "--goal", "red:blue", "--robot", str(robot), "--out", str(tmp_path / "run"), "--json"]
    )
    assert run.exit_code == 0, run.output
    assert json.loads(run.stdout)["success"] and json.loads(run.stdout)["robot"] == "my-arm"
    steps = json.loads(run.stdout)["steps"]
    assert len(steps) == 5 and all(s["ok"] for s in steps)


def test_a_robot_that_cannot_reach_its_claimed_workspace_fails_the_check(tmp_path):
    robot = _example(tmp_path)
    text = robot.read_text().replace("x = [0.30, 0.58]", "x = [0.30, 1.20]")
    robot.write_text(text)
    checked = runner.invoke(app, ["robots", "check", str(robot), "--json"])
    assert checked.exit_code == 1
    failed = [c for c in json.loads(checked.stdout)["checks"] if not c["ok"]]
    assert [c["name"] for c in failed] == ["reaches"] and "1.20" in failed[0]["detail"]


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t, x: ('colour = "red"\n' + t, x), "unknown key(s) colour; valid: arm_actuators"),
        (lambda t, x: (t.replace('site = "tool"', ""), x), "missing key(s) site"),
        (lambda t, x: (t.replace('site = "tool"', 'site = "hand"'), x), "site 'hand'"),
        (lambda t, x: (t, x.replace('<compiler angle="radian" autolimits="true"/>', "")), 'angle="radian"'),
        (
            lambda t, x: (
                t,
                x.replace('<body name="my_base" childclass', '<body name="my_base" pos="0 0 1" childclass'),
            ),
            "sets pos",
        ),
        (
            lambda t, x: (
                t,
                x.replace('name="lift" axis', 'name="lifts" axis').replace('joint="lift"', 'joint="lifts"'),
            ),
            "lacks what its description names: joint 'lift'",
        ),
    ],
)
def test_a_bad_description_is_refused_naming_what_is_wrong(tmp_path, edit, message):
    robot = _example(tmp_path)
    xml = tmp_path / "my_arm.xml"
    t, x = edit(robot.read_text(), xml.read_text())
    robot.write_text(t)
    xml.write_text(x)
    res = runner.invoke(app, ["scene", "show", "--robot", str(robot), "-o", str(tmp_path / "v.png")])
    assert res.exit_code == 2 and message in res.output, res.output
    assert "Traceback" not in res.output and not (tmp_path / "v.png").exists()


def test_the_panda_has_frankas_kinematics_limits_and_hand():
    from dreamplan._deps import mujoco as _mujoco
    from dreamplan.sim.loader import load_scene

    mj = _mujoco()
    sim = load_scene(seed=0, robot="panda")
    m, d = sim.model, sim.data
    jid = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, n) for n in sim.robot.arm_joints]
    np.testing.assert_allclose(
        m.jnt_range[jid],
        [
            [-2.8973, 2.8973],
            [-1.7628, 1.7628],
            [-2.8973, 2.8973],
            [-3.0718, -0.0698],
            [-2.8973, 2.8973],
            [-0.0175, 3.7525],
            [-2.8973, 2.8973],
        ],
    )
    # at zero angles the arm stands straight up: the grip point 0.333 + 0.316 + 0.384 - 0.107 - 0.1034 m
    # above the base, 0.088 m forward (the wrist offset a7), and every joint axis alternates z / +-y
    d.qpos[sim.arm_qpos_adr] = 0.0
    mj.mj_kinematics(m, d)
    np.testing.assert_allclose(sim.grip_pose()[0], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107 - 0.1034], atol=1e-6)
    np.testing.assert_allclose(d.xanchor[jid[3]], [0.0825, 0.0, 0.333 + 0.316], atol=1e-6)  # the elbow, a4
    np.testing.assert_allclose(
        np.abs(d.xaxis[jid]), [[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]], atol=1e-9
    )
    # the hand's stroke: 0 to 8 cm between the pads
    pads = sorted(g for g in sim.finger_geoms if m.geom_friction[g][0] > 1)
    for opening, gap in ((0.0, 0.0), (1.0, 0.08)):
        d.qpos[sim.finger_qpos_adr] = opening * 0.04
        mj.mj_kinematics(m, d)
        y = [
            (np.linalg.inv(d.site_xmat[sim.site].reshape(3, 3)) @ (d.geom_xpos[g] - d.site_xpos[sim.site]))[1]
            for g in pads
        ]
        inner = abs(y[0] - y[1]) - 2 * m.geom_size[pads[0]][1]
        assert inner == pytest.approx(gap, abs=1e-6)


def test_every_registered_robot_is_listed_and_passes_its_check_and_every_controller_conforms_on_it():
    from dreamplan.control.conformance import check_controller
    from dreamplan.control.registry import load_all
    from dreamplan.robots.check import check_robot

    listed = runner.invoke(app, ["robots", "--json"])
    assert listed.exit_code == 0, listed.output
    rows = {r["name"]: r for r in json.loads(listed.stdout)}
    assert {"capsule-arm", "panda"} <= set(rows) and rows[DEFAULT_ROBOT]["default"]
    controllers, errors = load_all()
    assert not errors and {"rrt-connect", "servo"} <= set(controllers)
    for robot in rows:
        for cls in controllers.values():
            report = check_controller(cls, robot=robot)
            assert report.reach_error_m < 0.005
    panda = check_robot("panda")
    assert panda.passed, panda.as_dict()


def test_a_scene_file_names_its_robot_and_loads_with_it(tmp_path):
    from dreamplan.sim.loader import load_scene, random_scene_xml

    path = tmp_path / "panda.xml"
    path.write_text(random_scene_xml(2, robot="panda"))
    sim = load_scene(path=path)
    assert sim.robot.name == "panda" and len(sim.arm_q) == 7
    assert "dreamplan_robot" not in random_scene_xml(2)  # the capsule arm's file is as it always was
    assert load_scene(path=_write(tmp_path / "capsule.xml", random_scene_xml(2))).robot.name == DEFAULT_ROBOT


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_a_model_is_refused_for_a_robot_its_manifest_does_not_name(tmp_path):
    from dreamplan.planner.planner import default_model_dir

    shipped = default_model_dir()
    assert model_robot(shipped) == DEFAULT_ROBOT  # its manifest has no robot field: the capsule arm
    check_model_robot(shipped, resolve_robot(None))
    with pytest.raises(RobotError, match="trained for the robot 'capsule-arm', but this scene's robot is 'panda'"):
        check_model_robot(shipped, resolve_robot("panda"))
    copy = tmp_path / "model"
    copy.mkdir()
    manifest = json.loads((shipped / "manifest.json").read_text())
    (copy / "manifest.json").write_text(json.dumps({**manifest, "robot": "panda"}))
    check_model_robot(copy, resolve_robot("panda"))
    res = runner.invoke(
        app, ["imagine", "put red on blue", "--robot", "panda", "--model", str(shipped), "--out", str(tmp_path / "out")]
    )
    assert res.exit_code == 2 and "trained for the robot 'capsule-arm'" in res.output
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_without_a_model_each_robot_gets_the_shipped_model_trained_for_it_or_a_clear_error(tmp_path):
    from dreamplan.planner.planner import default_model_dir, shipped_models

    shipped = shipped_models()
    assert default_model_dir() == shipped[DEFAULT_ROBOT]
    for robot, model in shipped.items():
        assert model_robot(model) == robot and default_model_dir(robot) == model
    robot = _example(tmp_path)  # a robot of files outside the package: no model was ever trained for it
    out = tmp_path / "out"
    res = runner.invoke(app, ["imagine", "put red on blue", "--robot", str(robot), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "no shipped model was trained for the robot" in res.output and DEFAULT_ROBOT in res.output
    assert "--model DIR" in res.output and "Traceback" not in res.output
    assert not out.exists()  # refused before anything was written


def test_a_trained_model_names_the_robot_of_its_datasets_and_two_robots_are_refused(tmp_path):
    from dreamplan.robots.registry import datasets_robot

    robot = _example(tmp_path)
    assert datasets_robot([{"looks": "mixed"}]) == DEFAULT_ROBOT  # datasets collected before robots: the capsule arm
    assert datasets_robot([{"robot": "panda"}, {"robot": "panda"}]) == "panda"
    assert datasets_robot([{"robot": str(robot)}]) == "my-arm"  # a file's robot by its name
    with pytest.raises(RobotError, match="different robots \\(capsule-arm, panda\\)"):
        datasets_robot([{"robot": None}, {"robot": "panda"}])


def test_the_gymnasium_environment_takes_a_robot():
    gymnasium = pytest.importorskip("gymnasium")
    import dreamplan.envs  # noqa: F401  (registers dreamplan/Tabletop-v0)

    env = gymnasium.make("dreamplan/Tabletop-v0", robot="panda", goal="red:blue")
    obs, _ = env.reset(seed=3)
    assert env.unwrapped.sim.robot.name == "panda" and obs["joints"].shape == (8,)
    np.testing.assert_allclose(obs["joints"][:7], env.unwrapped.sim.arm_q, atol=1e-5)
    with pytest.raises(RobotError, match="unknown robot 'pand'.*did you mean 'panda'"):
        gymnasium.make("dreamplan/Tabletop-v0", robot="pand")


def test_scene_show_overview_pictures_the_whole_robot(tmp_path):
    from PIL import Image

    paths = {}
    for view in ("workspace", "overview"):
        paths[view] = tmp_path / f"{view}.png"
        res = runner.invoke(
            app, ["scene", "show", "--robot", "panda", "--view", view, "--size", "64", "-o", str(paths[view])]
        )
        assert res.exit_code == 0, res.output
    images = {v: np.asarray(Image.open(p)) for v, p in paths.items()}
    assert images["overview"].shape == (64, 64, 3) and (images["overview"] != images["workspace"]).any()
    bad = runner.invoke(app, ["scene", "show", "--view", "top", "-o", str(tmp_path / "x.png")])
    assert bad.exit_code == 2 and "unknown view 'top'" in bad.output and not (tmp_path / "x.png").exists()


def test_a_robot_stands_where_its_description_places_it_and_a_scene_file_asks_for_its_description(tmp_path):
    from dreamplan._deps import mujoco as _mujoco
    from dreamplan.errors import SceneError
    from dreamplan.sim.loader import load_scene, random_scene_xml

    mj = _mujoco()
    robot = _example(tmp_path)
    robot.write_text(
        robot.read_text()
        .replace("position = [0.0, 0.0, 0.0]", "position = [-0.03, 0.02, 0.0]")
        .replace("yaw = 0.0", "yaw = 0.2")
    )
    sim = load_scene(seed=1, robot=robot)
    base = mj.mj_name2id(sim.model, mj.mjtObj.mjOBJ_BODY, "my_base")
    np.testing.assert_allclose(sim.data.xpos[base], [-0.03, 0.02, 0.0], atol=1e-9)
    np.testing.assert_allclose(sim.data.xquat[base], [np.cos(0.1), 0, 0, np.sin(0.1)], atol=1e-6)
    scene = _write(tmp_path / "scene.xml", random_scene_xml(1, robot=robot))
    with pytest.raises(SceneError, match="holds the robot 'my-arm'.*--robot FILE"):
        load_scene(path=scene)
    assert load_scene(path=scene, robot=robot).robot.name == "my-arm"


def test_a_start_pose_past_the_wrist_limit_takes_the_grip_half_a_turn_away():
    # scene seed 117 asks for a start yaw that Franka's 7th joint (+-2.90 rad) cannot turn to; a parallel
    # gripper grips the same half a turn away, so the scene builds with its grip point where the seed says
    from dreamplan.geometry import quat_from_yaw_top_down
    from dreamplan.sim.loader import load_scene
    from dreamplan.sim.scene import sample_layout

    sim = load_scene(seed=117, robot="panda")
    layout = sample_layout(117, "flat")
    pos, quat = sim.kinematics.forward(sim.data.qpos[sim.arm_qpos_adr])
    assert np.linalg.norm(pos - np.array(layout.start_grip)) < 1e-3
    down_half_turn = quat_from_yaw_top_down(layout.start_yaw + np.pi)
    assert min(np.linalg.norm(quat - down_half_turn), np.linalg.norm(quat + down_half_turn)) < 1e-2


#: sha256 of each shipped robot's MJCF as its shipped model was trained with it (panda: commit d7013b4);
#: the scenes embed it, so a change here changes every scene the model sees
TRAINED_MJCF_SHA256 = {
    "capsule-arm": "d05aa84217d2a5271aa83baba677c0b7db8f26ba9318fbdf27bf088043301222",
    "panda": "fa85732fcf14b07976e6c8b2adebea56f9b0bb0ee6210559b2f8323078b7206c",
}


@pytest.mark.parametrize("name", sorted(TRAINED_MJCF_SHA256))
def test_each_shipped_robot_is_built_byte_for_byte_as_its_model_was_trained(name):
    import hashlib

    robot = resolve_robot(name)
    assert hashlib.sha256(robot.mjcf.encode()).hexdigest() == TRAINED_MJCF_SHA256[name]
    assert robot.gripper.stroke_m == 2 * robot.gripper.open and robot.gripper.closed == 0.0


def test_a_robot_file_whose_mjcf_is_not_xml_names_the_mjcf_file(tmp_path):
    (tmp_path / "arm.xml").write_text("root:x:0:0:root:/root:/bin/bash\n")
    (tmp_path / "robot.toml").write_text('name = "x"\nmjcf = "arm.xml"\n')
    with pytest.raises(RobotError, match=r"its MJCF file .*arm\.xml is not well-formed XML"):
        load_robot_file(tmp_path / "robot.toml")
