"""Impossible scenes are refused, possible ones accepted (issue 10, part 3).

Scene files are made the way a user makes them: ``dreamplan scene save`` output
(``random_scene_xml``), then one block's ``<body pos/quat>`` edited.
"""

import json
import re

import numpy as np
import pytest

from dreamplan.errors import SceneError
from dreamplan.sim.loader import load_scene, random_scene_xml
from dreamplan.sim.scene import sample_layout
from dreamplan.sim.scene_checks import arm_reach, layout_state, scene_problems
from dreamplan.tasks import BLOCK_SIZE

SEED = 6  # blocks of this seed: red (0.358, 0.129), green (0.384, -0.112), yellow (0.533, -0.195)
H = BLOCK_SIZE / 2


def block_xy(xml: str, colour: str) -> tuple[float, float]:
    m = re.search(rf'<body name="block_{colour}" pos="([^"]+)"', xml)
    x, y, _ = (float(v) for v in m.group(1).split())
    return x, y


def moved(colour: str, pos=None, quat=None, seed: int = SEED) -> str:
    """The saved scene of ``seed`` with one block's body pose edited."""
    xml = random_scene_xml(seed)
    m = re.search(rf'<body name="block_{colour}" pos="([^"]+)" quat="([^"]+)">', xml)
    p = " ".join(f"{v:.6g}" for v in pos) if pos is not None else m.group(1)
    q = " ".join(f"{v:.6g}" for v in quat) if quat is not None else m.group(2)
    return xml[: m.start()] + f'<body name="block_{colour}" pos="{p}" quat="{q}">' + xml[m.end() :]


def refusal(tmp_path, xml: str, **kw) -> str:
    path = tmp_path / "scene.xml"
    path.write_text(xml)
    with pytest.raises(SceneError) as info:
        load_scene(path=path, **kw)
    return str(info.value)


def on_green(dz: float = 0.0) -> tuple[float, float, float]:
    x, y = block_xy(random_scene_xml(SEED), "green")
    return x, y, 3 * H + dz


def test_floating_block_is_named(tmp_path):
    msg = refusal(tmp_path, moved("red", (0.40, 0.0, H + 0.40)))
    assert "block red floats 40.0 cm above the table; blocks must rest on the table or on another block" in msg
    assert "--settle" in msg


def test_block_under_the_table(tmp_path):
    msg = refusal(tmp_path, moved("red", (0.40, 0.0, -0.10)))
    assert "block red is under the table" in msg


def test_block_sunk_into_the_table(tmp_path):
    assert "block red sinks 1.2 cm into the table" in refusal(tmp_path, moved("red", (0.40, 0.0, 0.005)))


def test_overlapping_blocks(tmp_path):
    xml = random_scene_xml(SEED)
    x, y = block_xy(xml, "green")
    quat = [float(v) for v in re.search(r'<body name="block_green" pos="[^"]+" quat="([^"]+)"', xml).group(1).split()]
    yaw = 2 * np.arctan2(quat[3], quat[0])
    shift = 0.01 * np.array([np.cos(yaw), np.sin(yaw)])  # 1 cm along green's own x axis, same orientation
    msg = refusal(tmp_path, moved("red", (x + shift[0], y + shift[1], H), quat))
    assert "block red overlaps block green by 2.5 cm; blocks must not intersect" in msg
    assert "block red floats" not in msg  # green's top face is level with red's: no false support problem


def test_tilted_block(tmp_path):
    angle = np.radians(12.0)
    msg = refusal(tmp_path, moved("red", quat=(np.cos(angle / 2), np.sin(angle / 2), 0, 0)))
    assert "block red is tilted 12.0 degrees" in msg


@pytest.mark.parametrize("pos", [(0.95, 0.0, H), (0.72, 0.30, H), (0.05, 0.0, H)])  # far, far to the side, at the base
def test_block_out_of_reach(tmp_path, pos):
    msg = refusal(tmp_path, moved("blue", pos))
    assert f"block blue at ({pos[0]:.2f}, {pos[1]:.2f}, 0.02) m is out of the arm's reach" in msg
    assert msg.count("block blue") == 1  # nothing else is wrong with it
    assert "--settle" not in msg  # settling cannot bring it closer


def test_block_beside_the_table(tmp_path):
    msg = refusal(tmp_path, moved("red", (0.45, 0.9, H)))
    assert "block red at (0.45, 0.90) m is not above the table" in msg


def test_missing_block_body_is_named(tmp_path):
    xml = random_scene_xml(SEED)
    m = re.search(r'<body name="block_red".*?</body>', xml)
    msg = refusal(tmp_path, xml[: m.start()] + xml[m.end() :])
    assert "has no body block_red; a scene needs blocks red, green, yellow, blue" in msg


def test_a_stack_is_valid(tmp_path):
    path = tmp_path / "stack.xml"
    path.write_text(moved("red", on_green()))
    sim = load_scene(path=path)
    red, green = sim.block_poses()["red"].position, sim.block_poses()["green"].position
    assert red[2] - green[2] == pytest.approx(BLOCK_SIZE, abs=1e-6)
    # but a block hovering 1 cm above the stack is not
    assert "block red floats 1.0 cm above block green" in refusal(tmp_path, moved("red", on_green(0.01)))


def test_settle_makes_a_slightly_floating_block_valid(tmp_path):
    xml = moved("red", (0.40, 0.0, H + 0.01))
    assert "floats 1.0 cm above the table" in refusal(tmp_path, xml)
    path = tmp_path / "settle.xml"
    path.write_text(xml)
    sim = load_scene(path=path, settle=True)
    assert sim.block_poses()["red"].position[2] == pytest.approx(H, abs=0.002)  # it has dropped onto the table
    arm = sim.arm_q
    sim.step(10)
    sim.reset()  # the settled scene is the initial state
    assert sim.block_poses()["red"].position[2] == pytest.approx(H, abs=0.002)
    assert np.allclose(sim.arm_q, arm)


def test_settle_does_not_rescue_an_impossible_scene(tmp_path):
    assert "under the table" in refusal(tmp_path, moved("red", (0.40, 0.0, -0.10)), settle=True)


def test_every_seeded_layout_is_possible():
    reach = arm_reach(load_scene(seed=0).kinematics)  # the arm is the same in every scene
    for seed in range(301):
        blocks, table = layout_state(sample_layout(seed))
        assert scene_problems(blocks, table, reach) == [], seed


def test_a_saved_scene_of_a_seed_loads_with_all_checks(tmp_path):
    for seed in (0, 1, 2):
        path = tmp_path / f"s{seed}.xml"
        path.write_text(random_scene_xml(seed))
        assert load_scene(path=path).block_positions() == load_scene(seed=seed).block_positions()


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda: moved("red", (0.40, 0.0, H + 0.40)), "block red floats 40.0 cm above the table"),
        (lambda: moved("red", (0.40, 0.0, -0.10)), "block red is under the table"),
        (
            lambda: moved(
                "red",
                (block_xy(random_scene_xml(SEED), "green")[0] + 0.01, block_xy(random_scene_xml(SEED), "green")[1], H),
            ),
            "block red overlaps block green",
        ),
        (lambda: moved("blue", (0.95, 0.0, H)), "block blue at (0.95, 0.00, 0.02) m is out of the arm's reach"),
        (
            lambda: (lambda x, m: x[: m.start()] + x[m.end() :])(
                random_scene_xml(SEED), re.search(r'<body name="block_red".*?</body>', random_scene_xml(SEED))
            ),
            "has no body block_red",
        ),
    ],
)
def test_cli_refuses_an_impossible_scene_in_one_line(cli, tmp_path, edit, message):
    path = tmp_path / "scene.xml"
    path.write_text(edit())
    for args in (("run", "--goal", "red:blue", "--controller", "servo", "--json"), ("scene", "show", "-o")):
        target = tmp_path / ("shown.png" if args[0] == "scene" else "run")
        res = cli(*args, *((str(target),) if args[0] == "scene" else ("--out", str(target))), "--scene", str(path))
        assert res.exit_code == 2, res.output
        assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
        assert "Traceback" not in res.stderr
        assert (json.loads(res.stdout)["error"]["message"] in res.stderr) if "--json" in args else res.stdout == ""
        assert not target.exists()


def test_cli_settle_option(cli, tmp_path):
    path = tmp_path / "scene.xml"
    path.write_text(moved("red", (0.40, 0.0, H + 0.01)))
    png = tmp_path / "shown.png"
    assert cli("scene", "show", "-o", str(png), "--scene", str(path)).exit_code == 2
    res = cli("scene", "show", "-o", str(png), "--scene", str(path), "--settle", "--size", "64")
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:4] == b"\x89PNG"
    res = cli("imagine", "put red on blue", "--scene", str(path), "--settle", "--out", str(tmp_path / "im"), "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["scene"] == str(path)
