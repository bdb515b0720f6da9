"""The model shipped in models/dreamcell: intact, documented, and it plans correctly."""

import json
import sys
from pathlib import Path

import pytest

from dreamplan.planner.planner import Planner, default_model_dir

ROOT = Path(__file__).resolve().parents[2]
TRUE = {
    ("red", "blue"): [
        ("align", "red", None),
        ("grasp", "red", None),
        ("lift", "red", "red"),
        ("move", "blue", "red"),
        ("release", "blue", "red"),
    ],
    ("yellow", "green"): [
        ("align", "yellow", None),
        ("grasp", "yellow", None),
        ("lift", "yellow", "yellow"),
        ("move", "green", "yellow"),
        ("release", "green", "yellow"),
    ],
}


@pytest.fixture(scope="module")
def planner():
    return Planner.load()


def test_manifest_describes_the_model(planner):
    man = planner.manifest
    assert default_model_dir() == ROOT / "models" / "dreamcell"
    data = man["training"]["data"]  # two datasets: single placements and sequences
    assert [d["command"].split(" --out")[0] for d in data] == [
        "dreamplan collect --episodes 6000",
        "dreamplan collect --episodes 4000",
    ]
    assert all("--looks mixed" in d["command"] for d in data)  # trained on randomised appearance
    assert "--tasks sequences" in data[1]["command"]
    assert planner.reads_camera and planner.ends_plans  # camera geometry; plans of 1 to 3 placements
    assert all(d["seeds"]["stop"] <= 10000 for d in data)  # no evaluation seed in the training data
    assert man["metrics"]["test_split"]["subgoal_accuracy"]["templated"]
    assert set(man["files"]) >= {f"{g}.onnx" for g in man["graphs"]}


@pytest.mark.parametrize("seed", [0, 20, 30])  # test-split scenes: never trained on
@pytest.mark.parametrize(
    "text, goal",
    [("put red on blue", ("red", "blue")), ("stack the yellow block on the green one", ("yellow", "green"))],
)
def test_plans_are_right_on_unseen_scenes(planner, seed, text, goal):
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=seed)
    plan = planner.imagine(sim.observe(), text, images=False)
    assert [(s.subgoal.verb, s.subgoal.to_obj, s.subgoal.with_obj) for s in plan.steps] == TRUE[goal]
    grasp = plan.steps[1].goal.position
    block = sim.block_poses()[goal[0]].position
    assert sum((a - b) ** 2 for a, b in zip(grasp, block)) ** 0.5 < 0.01  # within 1 cm of the block


@pytest.mark.parametrize("seed", [0, 20])
def test_imagined_final_blocks_show_the_stack(planner, seed):
    """plan.json's imagined_blocks after release: the picked block on top of the place
    block (where that block stands now), every other block where it is."""
    import numpy as np
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import BLOCK_SIZE

    sim = load_scene(seed=seed)
    before = {c: np.asarray(p) for c, p in sim.block_positions().items()}
    final = planner.imagine(sim.observe(), "put red on blue").imagined_blocks()[-1]
    want = dict(before, red=before["blue"] + np.array([0.0, 0.0, BLOCK_SIZE]))
    for colour, p in final.items():
        assert np.linalg.norm(np.asarray(p) - want[colour]) < 0.015, (colour, p, want[colour])


def test_readme_main_command_succeeds(tmp_path):
    import subprocess

    res = subprocess.run(
        [sys.executable, "-m", "dreamplan", "run", "put red on blue", "--out", str(tmp_path / "r"), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    report = json.loads(res.stdout)
    assert res.returncode == 0 and report["success"], report.get("message")
    assert report["goal"] == {"pick": "red", "place": "blue"}


def test_python_api_example_runs(tmp_path):
    import subprocess

    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "plan_and_execute.py"),
            "--seed",
            "0",
            "--controller",
            "servo",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert lines[0].startswith("verdict: ok") and lines[1].startswith("1. align over red")
    assert lines[-1].startswith("success: True")


@pytest.mark.parametrize(
    "instruction,kind",
    [
        ("put the red block on the red block", "impossible"),
        ("put the purple block on the blue one", "impossible"),
        ("no stacking red on blue", "unsupported"),
    ],
)
def test_python_api_example_moves_nothing_it_should_not(instruction, kind, tmp_path):
    """The documented API example asks for the verdict first: an instruction the CLI
    refuses is refused here too (exit 3), and nothing is executed."""
    import subprocess

    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "plan_and_execute.py"),
            instruction,
            "--seed",
            "0",
            "--controller",
            "servo",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 3, res.stderr
    assert res.stdout.startswith(f"verdict: {kind}") and "success" not in res.stdout
