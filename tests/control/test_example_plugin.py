"""The example third-party plugin, built and installed offline into a temp dir."""

import json
import os
import subprocess
import sys

import pytest
from example_plugin import install_example_plugin


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    target = install_example_plugin(tmp_path_factory.mktemp("site"), tmp_path_factory.mktemp("src"))
    env = dict(os.environ)
    env["PYTHONPATH"] = str(target) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _dreamplan(env, *args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "dreamplan", *args], env=env, cwd=cwd, capture_output=True, text=True, timeout=300
    )


def test_example_plugin_is_listed(plugin_env, tmp_path):
    res = _dreamplan(plugin_env, "controllers", "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rows = {r["name"]: r for r in json.loads(res.stdout)}
    assert rows["joint-interp"]["package"] == "dreamplan-example-controller"
    assert {"rrt-connect", "servo"} <= set(rows)


def test_example_plugin_runs_an_episode_end_to_end(plugin_env, tmp_path):
    res = _dreamplan(
        plugin_env,
        "run",
        "--goal",
        "red:blue",
        "--seed",
        "3",
        "--controller",
        "joint-interp",
        "--out",
        str(tmp_path / "r"),
        "--json",
        cwd=tmp_path,
    )
    report = json.loads(res.stdout)
    assert res.returncode == 0, res.stderr
    assert report["controller"] == "joint-interp" and report["success"] is True
    assert res.stderr == ""  # no warnings or leak noise


def test_example_plugin_takes_settings_from_the_command_line(plugin_env, tmp_path):
    res = _dreamplan(
        plugin_env,
        "run",
        "--goal",
        "green:yellow",
        "--seed",
        "2",
        "--controller",
        "joint-interp",
        "--controller-option",
        "joint_speed=1.5",
        "--out",
        str(tmp_path / "r"),
        "--json",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["controller_options"] == {"joint_speed": 1.5} and report["success"] is True
    bad = _dreamplan(
        plugin_env,
        "run",
        "--goal",
        "green:yellow",
        "--seed",
        "2",
        "--controller",
        "joint-interp",
        "--controller-option",
        "joint_speed=0",
        cwd=tmp_path,
    )
    assert bad.returncode == 2 and "joint_speed must be > 0" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    listed = _dreamplan(plugin_env, "controllers", "--json", cwd=tmp_path)
    rows = {r["name"]: r for r in json.loads(listed.stdout)}
    assert rows["joint-interp"]["options"] == {"joint_speed": 1.0, "settle_s": 0.6}


def test_example_plugin_passes_the_public_conformance_check(plugin_env, tmp_path):
    code = (
        "from dreamplan.control.conformance import check_controller; "
        "from dreamplan_example_controller import JointInterpController as C; "
        "r = check_controller(C); print(r.name, r.unreachable_failure.value)"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], env=plugin_env, cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "joint-interp unreachable"
