"""Recovery end to end: dreamplan run --fault re-plans and says so; --no-replan stops;
eval --fault/--recovery records attempts and scores the step monitor."""

from __future__ import annotations

import json

import pytest


def test_a_slipped_grasp_is_noticed_and_replanned(cli, tmp_path):
    res = cli(
        "run",
        "put the red block on the blue block",
        "--seed",
        "21",
        "--fault",
        "slip",
        "--yes",
        "--out",
        str(tmp_path / "r"),
    )
    assert res.exit_code == 0, res.stderr
    assert "attempt 1: step 'grasp red' failed" in res.stderr and "the gripper is open" in res.stderr
    assert ("re-planned" in res.stderr) or ("trying again" in res.stderr)
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["success"] is True and report["replan"] is True
    assert [f["fault"] for f in report["faults"]] == ["slip"]
    assert len(report["attempts"]) == 2 and report["attempts"][0]["failed"]["failure"] == "not_achieved"
    # every executed step is in the report once, numbered across attempts
    assert sum(len(a["steps"]) for a in report["attempts"]) == len(report["steps"])
    assert (tmp_path / "r" / "contact_sheet.png").is_file()


def test_without_replanning_the_run_stops_at_the_failed_step(cli, tmp_path):
    res = cli(
        "run",
        "put the red block on the blue block",
        "--seed",
        "21",
        "--fault",
        "slip",
        "--yes",
        "--no-replan",
        "--json",
        "--out",
        str(tmp_path / "r"),
    )
    assert res.exit_code == 1
    report = json.loads(res.stdout)  # --json: valid JSON, nothing else on stdout
    assert report["success"] is False and report["replan"] is False and len(report["attempts"]) == 1
    assert "failed" in report["stopped"] and report["skipped"]  # the slip shows at the next check


def test_no_fault_is_applied_unless_asked_for(cli, tmp_path):
    res = cli(
        "run", "put the red block on the blue block", "--seed", "21", "--yes", "--json", "--out", str(tmp_path / "r")
    )
    report = json.loads(res.stdout)
    assert res.exit_code == 0 and report["faults"] == [] and len(report["attempts"]) == 1
    assert all(c["ok"] for c in report["attempts"][0]["checks"])  # no false alarm on a clean run


@pytest.mark.parametrize(
    "args, message",
    [(["--fault", "dorp"], "unknown fault 'dorp'"), (["--max-attempts", "0"], "attempts must be at least 1")],
)
def test_bad_recovery_options_are_one_line(cli, tmp_path, args, message):
    res = cli("run", "put red on blue", "--yes", "--out", str(tmp_path / "r"), *args)
    assert res.exit_code == 2 and message in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_faults_need_an_instruction(cli, tmp_path):
    res = cli("run", "--goal", "red:blue", "--fault", "drop", "--out", str(tmp_path / "r"))
    assert res.exit_code == 2 and "apply to instruction runs" in res.stderr


def test_eval_with_a_fault_and_recovery_scores_the_monitor(cli, tmp_path):
    out = tmp_path / "ev"
    res = cli(
        "eval",
        "--condition",
        "template",
        "--episodes",
        "2",
        "--workers",
        "1",
        "--controller",
        "servo",
        "--fault",
        "slip",
        "--recovery",
        "--out",
        str(out),
        "--json",
    )
    assert res.exit_code == 0, res.stderr
    agg = json.loads(res.stdout)
    entry = next(iter(agg.values()))
    assert entry["faults_applied"] == 2 and entry["attempts_mean"] >= 2
    assert entry["monitor"]["failed_steps"] >= 2 and entry["monitor"]["detection_rate"] == 1.0
    recs = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert all(r["fault_names"] == ["slip"] and r["recovery"] for r in recs)
    from typing import get_type_hints

    from dreamplan.evaluation.records import EvalRecord, StepRecord

    documented, step_keys = set(get_type_hints(EvalRecord)), set(get_type_hints(StepRecord))
    assert all(set(r) <= documented and all(set(st) <= step_keys for st in r["steps"]) for r in recs), (
        "an eval record field is missing from dreamplan.evaluation.records"
    )
    assert "## Faults, recovery and the step monitor (faults: slip; recovery on)" in (out / "results.md").read_text()
    again = cli(
        "eval",
        "--condition",
        "template",
        "--episodes",
        "2",
        "--workers",
        "1",
        "--controller",
        "servo",
        "--out",
        str(out),
    )
    assert again.exit_code == 2 and "resume it with the same settings" in again.stderr


@pytest.mark.parametrize(
    "args", [["--no-replan", "--max-attempts", "2"], ["--goal", "red:blue", "--max-attempts", "2"]]
)
def test_recovery_options_that_would_be_ignored_are_refused(cli, tmp_path, args):
    lead = [] if "--goal" in args else ["put red on blue"]
    res = cli("run", *lead, "--yes", "--out", str(tmp_path / "r"), *args)
    assert res.exit_code == 2 and "--max-attempts" in res.stderr and "Traceback" not in res.stderr


def test_a_controller_that_raises_on_the_way_back_is_a_controller_error():
    from dreamplan.control.expert import expert_plan
    from dreamplan.control.registry import create
    from dreamplan.execution.options import RunOptions
    from dreamplan.execution.recovery import ClosedLoop, execute_with_recovery
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.faults import FaultInjector
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import Goal

    servo = create("servo")

    class BreaksOnTheWayBack(type(servo)):
        def execute(self, sim, goal):
            if goal.position[2] > 0.18:  # only the return to the start pose goes this high
                raise RuntimeError("joint limit driver crashed")
            return super().execute(sim, goal)

    sim = load_scene(seed=3)
    goal = Goal("red", "blue")
    steps = {s.subgoal: s.goal for s in expert_plan(goal, sim.block_poses())}
    plan = list(steps)
    loop = ClosedLoop(
        lambda sg: steps[sg], sim.observe, CameraModel.from_sim(sim), lambda: plan, FaultInjector(["slip"], goal, 3)
    )
    run = execute_with_recovery(
        sim, goal, plan, BreaksOnTheWayBack(), loop=loop, options=RunOptions(step_timeout_s=None)
    )
    assert len(run.attempts) == 1 and "could not move back to start" in run.stopped
    assert run.controller_error is not None and "joint limit driver crashed" in run.controller_error


class _OnceOff:
    """servo, except for its first release of a held block: ``off-once`` first lets the
    block slip along the finger pads (the gripper's x axis) so that it is put down
    ``OFF_M`` from the centre of the block below (read from the simulation: a test's
    stand-in for a hand that let the block slip after its grasp was measured);
    ``fails-once`` does not execute that release at all, the block left in the hand
    above its target. The placement checks correct the actor's goals, not a block that
    slipped in the hand afterwards, so the monitor's later checks still have work."""

    OFF_M = 0.0165  # beyond the task's 1.5 cm, within half a block: the block stays on its target
    fail = False

    def __init__(self) -> None:
        super().__init__()  # type: ignore[call-arg]
        self.done = False

    def execute(self, sim, goal):
        import mujoco
        import numpy as np

        from dreamplan.control.base import FailureKind, Recorder
        from dreamplan.geometry import quat_to_mat

        held = sim.held_block()
        if held is None or self.done or goal.gripper < 0.5:
            return super().execute(sim, goal)  # type: ignore[misc]
        self.done = True
        if self.fail:
            return Recorder(sim).result(goal, 0.0, message="no path (test)", failure=FailureKind.PLANNING_TIMEOUT)
        pos = {c: np.asarray(p) for c, p in sim.block_positions().items()}
        aim = np.asarray(goal.position[:2])
        base = min((c for c in pos if c != held), key=lambda c: float(np.linalg.norm(pos[c][:2] - aim)))
        x_axis = quat_to_mat(np.asarray(sim.grip_pose()[1]))[:2, 0]
        landing = aim + pos[held][:2] - sim.grip_pose()[0][:2]  # where the block would be put down
        slip = float((pos[base][:2] + self.OFF_M * x_axis - landing) @ x_axis)  # along the pads only
        adr = sim.block_qpos_adr[held]
        sim.data.qpos[adr : adr + 2] += slip * x_axis
        mujoco.mj_forward(sim.model, sim.data)
        return super().execute(sim, goal)  # type: ignore[misc]


@pytest.fixture
def once_off(monkeypatch):
    """Controllers ``off-once`` and ``fails-once`` (see :class:`_OnceOff`) registered as plugins."""
    import sys
    import types
    from importlib import metadata

    from dreamplan_controllers.servo import ServoController

    from dreamplan.control import registry

    off = type("OffOnce", (_OnceOff, ServoController), {"name": "off-once"})
    fails = type("FailsOnce", (_OnceOff, ServoController), {"name": "fails-once", "fail": True})
    mod = types.ModuleType("fake_once_off_plugins")
    mod.OffOnce, mod.FailsOnce = off, fails
    monkeypatch.setitem(sys.modules, "fake_once_off_plugins", mod)
    eps = [
        metadata.EntryPoint("off-once", "fake_once_off_plugins:OffOnce", registry.GROUP),
        metadata.EntryPoint("fails-once", "fake_once_off_plugins:FailsOnce", registry.GROUP),
        metadata.EntryPoint("servo", "dreamplan_controllers.servo:ServoController", registry.GROUP),
    ]
    monkeypatch.setattr(registry, "_entry_points", lambda: eps)


def test_a_held_block_is_never_left_in_the_air_when_the_attempts_run_out(cli, tmp_path, once_off):
    # found on seed 14 with a target pushed out of sight: with one attempt, yellow stayed in the air, 21 cm up
    run = ("run", "put yellow on green", "--seed", "14", "--controller", "fails-once", "--yes", "--json")
    res = cli(*run, "--max-attempts", "1", "--out", str(tmp_path / "one"))
    report = json.loads(res.stdout)
    assert res.exit_code == 1 and "yellow was put back down where it started" in report["stopped"]
    start, end = report["blocks_initial"]["yellow"], report["blocks_final"]["yellow"]
    assert sum((a - b) ** 2 for a, b in zip(start, end)) ** 0.5 < 0.01  # on the table, where it was
    res = cli(*run, "--max-attempts", "2", "--out", str(tmp_path / "two"))
    report = json.loads(res.stdout)
    assert res.exit_code == 0 and report["success"] is True and len(report["attempts"]) == 2


def test_a_placement_off_by_more_than_the_limit_is_seen_with_the_hand_risen_and_done_again(cli, tmp_path, once_off):
    # found on seed 24, target pushed after lift: yellow was released 1.68 cm off blue's centre (limit 1.5), every
    # step passed the monitor (3 cm right after a release) and the run said FAILED with no reason
    res = cli(
        "run", "put green on yellow", "--seed", "7", "--controller", "off-once", "--yes", "--json",
        "--out", str(tmp_path / "r"),
    )  # fmt: skip
    report = json.loads(res.stdout)
    assert res.exit_code == 0 and report["success"] is True and len(report["attempts"]) == 2
    first = report["attempts"][0]
    assert first["failed"]["subgoal"] == "release green on yellow"
    assert "with the hand risen" in first["failed"]["message"] and "limit 1.5 cm" in first["failed"]["message"]
    assert any(c.get("hand_away") for c in first["checks"])


def test_a_run_says_why_it_ended_early_and_which_fault_never_came(cli, tmp_path):
    res = cli(
        "run", "put red on blue", "--seed", "1", "--fault", "drop", "--yes", "--json", "--out", str(tmp_path / "r")
    )
    report = json.loads(res.stdout)  # the dropped red landed on blue: nothing left to do
    assert res.exit_code == 0 and any("the camera then saw the task done" in n for n in report["notes"])
    scene = tmp_path / "st4.xml"
    assert cli("scene", "save", "--seed", "4", "--arrangement", "stacked", "-o", str(scene)).exit_code == 0
    res = cli(
        "run",
        "put blue on red",
        "--scene",
        str(scene),
        "--fault",
        "miss",
        "--yes",
        "--json",
        "--out",
        str(tmp_path / "s"),
    )  # blue stands on green: "miss" pushes a block on the table only
    report = json.loads(res.stdout)
    assert report["faults"] == [] and "fault 'miss' was asked for but never applied in this run" in report["notes"]


def test_a_failed_run_whose_steps_all_went_through_says_what_is_off(cli, tmp_path, once_off):
    # found on seed 7 with --no-replan: green released 1.8 cm off yellow; the table showed every step "yes", then FAILED
    res = cli(
        "run", "put green on yellow", "--seed", "7", "--controller", "off-once", "--no-replan", "--yes", "--json",
        "--out", str(tmp_path / "r"),
    )  # fmt: skip
    report = json.loads(res.stdout)
    assert res.exit_code == 1 and report["stopped"] is None
    assert any(n.startswith("no step failed, but the placement ended") for n in report["notes"]), report["notes"]
