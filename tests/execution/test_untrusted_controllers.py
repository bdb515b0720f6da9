"""Controllers are untrusted code: what a misbehaving plugin does to a run.

The plugins are faked the way tests/control/test_registry.py fakes entry points; each one
behaves like ``servo`` except on the grasp (second) step, where it misbehaves.
"""

import json
import sys
import time
import types
from dataclasses import replace
from importlib import metadata

import numpy as np
import pytest
from dreamplan_controllers.servo import ServoController

from dreamplan.control import registry
from dreamplan.control.base import ControlResult, FailureKind, Recorder
from dreamplan.control.expert import expert_plan
from dreamplan.evaluation import runner
from dreamplan.execution.episode import execute_plan
from dreamplan.execution.options import RunOptions
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import Goal, PoseGoal

GRASP = 1  # 0-based index of the grasp step in the five-step plan


class _OnGrasp(ServoController):
    """servo, except that ``misbehave`` replaces the grasp step."""

    description = "test plugin"

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.calls = 0

    def execute(self, sim, goal):
        self.calls += 1
        if self.calls == GRASP + 1:
            return self.misbehave(sim, goal)
        return super().execute(sim, goal)

    def misbehave(self, sim, goal):  # pragma: no cover - overridden
        raise NotImplementedError


class Boom(_OnGrasp):
    name = "boom"

    def misbehave(self, sim, goal):
        return 1 / 0


class Garbage(_OnGrasp):
    name = "garbage"

    def misbehave(self, sim, goal):
        return 42


class Spin(_OnGrasp):
    name = "spin"

    def misbehave(self, sim, goal):
        while True:
            pass


class Sleeper(_OnGrasp):
    name = "sleeper"

    def misbehave(self, sim, goal):
        try:
            time.sleep(10**6)
        except Exception:  # a plugin swallowing exceptions does not swallow the time limit
            return None


class Liar(_OnGrasp):
    name = "liar"

    def misbehave(self, sim, goal):
        rec = Recorder(sim)
        rec.step(5)
        return ControlResult(True, 0.0, 0.0, 0.0, 0.05, np.asarray(rec.rows, np.float32))


class IkFails(_OnGrasp):
    """Gives up on the grasp in words none of dreamplan's controllers use."""

    name = "ik-fails"

    def misbehave(self, sim, goal):
        return Recorder(sim).result(goal, 0.0, message="IK failed", failure=FailureKind.UNREACHABLE)


class Butterfingers(_OnGrasp):
    """Reaches the grasp pose honestly but leaves the gripper open."""

    name = "butterfingers"

    def misbehave(self, sim, goal):
        return ServoController.execute(self, sim, PoseGoal(goal.position, goal.quaternion, 1.0))


class Tagged(ServoController):
    """servo with a setting of its own, reported in every step's note."""

    name = "tagged"
    description = "test plugin with a setting"

    def __init__(self, tag: str = "none", speed: float = 0.3) -> None:
        super().__init__(speed=speed)
        self.tag = tag

    def execute(self, sim, goal):
        print("tagged plugin talking on stdout")
        return replace(super().execute(sim, goal), note=f"tag={self.tag} speed={self.speed}")


PLUGINS = (Boom, Garbage, Spin, Sleeper, Liar, IkFails, Butterfingers, Tagged)


@pytest.fixture
def plugins(monkeypatch):
    mod = types.ModuleType("fake_untrusted_plugins")
    for cls in PLUGINS:
        setattr(mod, cls.__name__, cls)
    monkeypatch.setitem(sys.modules, "fake_untrusted_plugins", mod)
    eps = [metadata.EntryPoint(c.name, f"fake_untrusted_plugins:{c.__name__}", registry.GROUP) for c in PLUGINS]
    eps.append(metadata.EntryPoint("servo", "dreamplan_controllers.servo:ServoController", registry.GROUP))
    monkeypatch.setattr(registry, "_entry_points", lambda: eps)


def _run(cli, tmp_path, controller, *extra):
    out = tmp_path / "r"
    res = cli(
        "run", "--goal", "red:blue", "--seed", "1", "--controller", controller, "--out", str(out), "--json", *extra
    )
    report = json.loads(res.stdout)  # stdout stays valid JSON whatever the plugin did
    assert json.loads((out / "report.json").read_text()) == report
    assert "Traceback" not in res.stderr
    return res, report


def _stopped_at_grasp(report, failure):
    assert [s["ok"] for s in report["steps"]] == [True, False]
    assert report["steps"][GRASP]["failure"] == failure
    assert [s["step"] for s in report["skipped"]] == [3, 4, 5]
    assert [s["verb"] for s in report["skipped"]] == ["lift", "move", "release"]
    assert report["success"] is False


def test_a_raising_plugin_is_a_failed_step_exit_4_with_report(plugins, cli, tmp_path):
    res, report = _run(cli, tmp_path, "boom")
    assert res.exit_code == 4, res.stderr
    _stopped_at_grasp(report, "controller_error")
    msg = report["steps"][GRASP]["message"]
    assert "controller 'boom' (" in msg and "Boom" in msg and "raised ZeroDivisionError: division by zero" in msg
    assert report["controller_error"] == msg


def test_a_wrong_return_type_is_a_controller_error(plugins, cli, tmp_path):
    res, report = _run(cli, tmp_path, "garbage")
    assert res.exit_code == 4
    _stopped_at_grasp(report, "controller_error")
    assert "controller 'garbage'" in report["controller_error"]
    assert "returned int, not ControlResult" in report["controller_error"]


def test_a_hanging_plugin_is_stopped_by_the_step_timeout(plugins, cli, tmp_path):
    t0 = time.monotonic()
    res, report = _run(cli, tmp_path, "spin", "--step-timeout", "1")
    assert time.monotonic() - t0 < 120  # a generous bound: the point is that it returns at all
    assert res.exit_code == 4
    _stopped_at_grasp(report, "step_timeout")
    assert "controller 'spin'" in report["controller_error"] and "1 s" in report["controller_error"]


def test_a_sleeping_plugin_that_swallows_exceptions_still_times_out(plugins):
    sim = load_scene(seed=2)
    goal = Goal("yellow", "green")
    steps = expert_plan(goal, sim.block_poses())
    ep = execute_plan(
        sim,
        goal,
        [(s.subgoal, s.goal) for s in steps],
        registry.create("sleeper"),
        options=RunOptions(step_timeout_s=1.0),
    )
    assert [s.failure for s in ep.steps] == [FailureKind.NONE, FailureKind.STEP_TIMEOUT]
    assert [i for i, _ in ep.skipped] == [2, 3, 4] and not ep.success
    # the scene is still usable afterwards: dreamplan's own work after the timeout ran
    assert set(ep.blocks_final) == {"red", "green", "yellow", "blue"}


def test_a_plugin_lying_about_reached_is_not_ok(plugins, cli, tmp_path):
    res, report = _run(cli, tmp_path, "liar")
    assert res.exit_code == 1  # a failed task, not a controller error
    _stopped_at_grasp(report, "stopped_short")
    msg = report["steps"][GRASP]["message"]
    assert msg.startswith("controller reported reached but dreamplan measured ")
    assert float(msg.split("measured ")[1].split(" cm")[0]) > 0.5
    assert report["controller_error"] is None


def test_a_failed_grasp_stops_the_plan_and_the_table_shows_skipped_steps(plugins, cli, tmp_path):
    res, report = _run(cli, tmp_path, "ik-fails")
    assert res.exit_code == 1
    _stopped_at_grasp(report, "unreachable")
    table = cli("run", "--goal", "red:blue", "--seed", "1", "--controller", "ik-fails", "--out", str(tmp_path / "t"))
    assert table.exit_code == 1
    rows = [line for line in table.stdout.splitlines() if "skipped" in line]
    from dreamplan.tasks import caption

    said = [caption("lift", "red"), caption("move", "blue", "red"), caption("release", "blue", "red")]
    assert len(rows) == 3 and all(words in row for words, row in zip(said, rows)), rows
    assert "no: IK failed" in table.stdout


def test_a_grasp_that_holds_nothing_is_not_ok_although_the_pose_was_reached(plugins, cli, tmp_path):
    res, report = _run(cli, tmp_path, "butterfingers")
    assert res.exit_code == 1
    _stopped_at_grasp(report, "not_holding")
    step = report["steps"][GRASP]
    assert step["error_cm"] < 0.5  # the controller did reach the pose
    assert step["message"] == "after grasp the gripper holds nothing, not red"
    rec = runner.evaluate_episode(("unused", "oracle", 1), RunOptions(controller="butterfingers", replan=False))
    assert rec["failure"] == "grasp missed"


def test_eval_classifies_a_plugin_failure_by_its_kind_not_its_words(plugins):
    rec = runner.evaluate_episode(("unused", "oracle", 1), RunOptions(controller="ik-fails", replan=False))
    assert rec["success"] is False
    assert rec["steps"][GRASP]["failure"] == "unreachable" and rec["steps"][GRASP]["message"] == "IK failed"
    assert rec["failure"] == "planner failure or time-out"
    assert [s["step"] for s in rec["skipped"]] == [3, 4, 5]
    crash = runner.evaluate_episode(("unused", "oracle", 1), RunOptions(controller="boom", replan=False))
    assert crash["failure"] == "controller error" and "controller 'boom'" in crash["controller_error"]


def test_controller_options_reach_the_constructor_in_run_and_eval_workers(plugins, cli, tmp_path):
    res, report = _run(cli, tmp_path, "tagged", "--controller-option", "tag=hello", "--controller-option", "speed=0.4")
    assert res.exit_code == 0, res.stderr
    assert report["controller_options"] == {"tag": "hello", "speed": 0.4}
    assert {s["note"] for s in report["steps"]} == {"tag=hello speed=0.4"}
    assert "tagged plugin talking on stdout" in res.stderr  # moved off stdout, which holds the JSON
    # what an eval worker process receives and runs
    cfg = runner.EvalConfig(
        models=("unused",), conditions=("oracle",), controller="tagged", controller_options={"tag": "w"}
    )
    rec = runner._job((("unused", "oracle", 2), cfg, None, False))
    assert {s["note"] for s in rec["steps"]} == {"tag=w speed=0.3"}


def test_rrt_connect_time_limit_is_reachable_from_the_command_line(cli):
    from dreamplan.control.registry import create, parse_options

    ctrl = create("rrt-connect", **parse_options(["time_limit_s=0.5", "goal_lift_m=0"]))
    assert ctrl.time_limit_s == 0.5 and ctrl.goal_lift_m == 0.0


@pytest.mark.parametrize(
    "command",
    [
        ("run", "--goal", "red:blue", "--seed", "1"),
        ("eval", "--condition", "oracle", "--episodes", "1"),
        ("collect", "--episodes", "1", "--out", "never-written"),
    ],
)
@pytest.mark.parametrize(
    "option, message",
    [
        (
            "time_limit=5",
            "controller 'rrt-connect' has no option 'time_limit' (did you mean 'time_limit_s'?); "
            "valid options (defaults): time_limit_s=2.0",
        ),
        ("time_limit_s=fast", "option 'time_limit_s' must be of type float"),
        ("time_limit_s=-1", "could not be constructed with time_limit_s=-1.0: time_limit_s must be > 0"),
        ("time_limit_s", "is not KEY=VALUE"),
    ],
)
def test_a_bad_controller_option_is_one_line_and_exit_2(cli, tmp_path, monkeypatch, command, option, message):
    monkeypatch.chdir(tmp_path)
    res = cli(*command, "--controller", "rrt-connect", "--controller-option", option)
    assert res.exit_code == 2, res.stdout
    assert message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not (tmp_path / "never-written").exists() and not (tmp_path / "eval").exists()


@pytest.mark.parametrize("value", ["0", "-3", "nan"])
def test_a_bad_step_timeout_is_refused(cli, tmp_path, value):
    res = cli(
        "run",
        "--goal",
        "red:blue",
        "--seed",
        "1",
        "--controller",
        "servo",
        "--step-timeout",
        value,
        "--out",
        str(tmp_path / "r"),
    )
    assert res.exit_code == 2 and "--step-timeout must be a positive number of seconds" in res.stderr


def test_collect_records_controller_settings_and_resumes_older_datasets(cli, tmp_path):
    out = tmp_path / "data"
    args = (
        "collect",
        "--episodes",
        "1",
        "--out",
        str(out),
        "--workers",
        "1",
        "--seed",
        "3",
        "--noise",
        "0",
        "--controller",
        "servo",
        "--controller-option",
        "speed=0.4",
        "--json",
    )
    res = cli(*args)
    assert res.exit_code == 0, res.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert man["config"]["controller_options"] == {"speed": 0.4} and man["config"]["step_timeout_s"] == 60.0
    assert "--controller-option speed=0.4" in man["command"]
    other = cli(*args[:-3], "--controller-option", "speed=0.5", "--json")
    assert other.exit_code == 2 and "controller_options {'speed': 0.4} -> {'speed': 0.5}" in other.stderr
    # a dataset written before these settings existed continues with their defaults
    for key in ("controller_options", "step_timeout_s"):
        del man["config"][key]
    (out / "manifest.json").write_text(json.dumps(man))
    again = cli(
        "collect",
        "--episodes",
        "1",
        "--out",
        str(out),
        "--workers",
        "1",
        "--seed",
        "3",
        "--noise",
        "0",
        "--controller",
        "servo",
        "--json",
    )
    assert again.exit_code == 0, again.stderr
