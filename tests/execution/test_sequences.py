"""Tasks of several placements: the task model, stacked starts, sequence data and
their execution placement by placement."""

from __future__ import annotations

import numpy as np
import pytest

from dreamplan.errors import DreamplanError
from dreamplan.tasks import (
    BLOCK_SIZE,
    COLOURS,
    MAX_HORIZON,
    Task,
    random_task,
    sequence_problems,
    supports,
    task_errors,
    task_plan,
)


def test_task_plan_and_final_relations():
    t = Task.of(("red", "blue"), ("green", "red"))
    plan = task_plan(t)
    assert len(plan) == 10 and [s.verb for s in plan[5:]] == ["align", "grasp", "lift", "move", "release"]
    assert plan[9].to_obj == "red" and plan[9].with_obj == "green"
    assert t.final_relations() == {"red": "blue", "green": "red"}
    assert str(t) == "red on blue, then green on red"
    with pytest.raises(DreamplanError, match="1 to 3 placements"):
        Task(())
    with pytest.raises(DreamplanError, match="1 to 3 placements"):
        Task.of(("red", "blue"), ("green", "red"), ("yellow", "green"), ("blue", "yellow"))


def test_sequence_problems_name_the_block_in_the_way():
    assert sequence_problems(Task.of(("red", "blue"), ("green", "red"), ("yellow", "green"))) == []
    why = sequence_problems(Task.of(("red", "blue"), ("blue", "red")))
    assert why and "the red block stands on the blue block" in why[0] and "placement 2" in why[0]
    # from a stacked start: red stands on blue
    below = {"red": "blue", "blue": None, "green": None, "yellow": None}
    assert (
        "stands on the blue block, so it cannot be picked up" in sequence_problems(Task.of(("blue", "green")), below)[0]
    )
    assert "already stands on the blue block" in sequence_problems(Task.of(("green", "blue")), below)[0]
    assert sequence_problems(Task.of(("green", "red")), below) == []  # on top of the tower
    assert "already stands on" in sequence_problems(Task.of(("red", "blue")), below)[0]


def test_random_tasks_are_doable_and_move_each_block_once():
    rng = np.random.default_rng(0)
    below = {"red": "blue", "blue": None, "green": None, "yellow": None}
    for _ in range(200):
        k = int(rng.integers(1, 4))
        for start in (None, below):
            try:
                t = random_task(rng, k, start)
            except DreamplanError:
                assert start is below  # a tower at the start may leave fewer tasks
                continue
            assert len(t) == k and sequence_problems(t, start) == []
            picks = [g.pick for g in t.placements]
            assert len(set(picks)) == len(picks)
    # from a flat start, three placements always build the four-block tower
    for _ in range(20):
        t = random_task(rng, 3)
        assert all(t.placements[j].place == t.placements[j - 1].pick for j in (1, 2))


def test_supports_and_task_errors_from_positions():
    h = BLOCK_SIZE / 2
    pos = {
        "blue": np.array([0.4, 0.0, h]),
        "red": np.array([0.401, 0.002, h + BLOCK_SIZE]),
        "green": np.array([0.5, 0.1, h]),
        "yellow": np.array([0.3, -0.1, h]),
    }
    assert supports(pos) == {"blue": None, "red": "blue", "green": None, "yellow": None}
    errs = task_errors(Task.of(("red", "blue"), ("yellow", "green")), pos)
    assert errs["red"][0] < 0.003 and errs["red"][1] < 1e-6
    assert errs["yellow"][0] > 0.2  # not done


def test_stacked_arrangement_is_stable_and_keeps_the_flat_layout():
    from dreamplan.sim.loader import load_scene
    from dreamplan.sim.scene import sample_layout

    flat, stacked = sample_layout(3), sample_layout(3, "stacked")
    assert flat == sample_layout(3, "flat") and stacked.stacked_on and not flat.stacked_on
    moved = {c for c in COLOURS if flat.blocks[c] != stacked.blocks[c]}
    assert moved == set(stacked.stacked_on)  # only the blocks put on top move
    sim = load_scene(seed=3, arrangement="stacked")
    assert sim.source == "seed:3:stacked"
    start = sim.block_positions()
    sim.step(500)  # one simulated second
    end = sim.block_positions()
    assert max(np.linalg.norm(np.subtract(start[c], end[c])) for c in COLOURS) < 0.002
    got = supports({c: np.asarray(p) for c, p in end.items()})
    assert {c: b for c, b in got.items() if b} == stacked.stacked_on
    with pytest.raises(ValueError, match="arrangement"):
        sample_layout(3, "pyramid")


def test_sequence_episode_record(tmp_path):
    """A noise-free sequence episode: 5 subgoals per placement, plan windows 15 wide
    that hold the whole remaining plan, a retreat between placements, success."""
    from dreamplan.execution.collect import CollectConfig, episode_task, record_episode

    cfg = CollectConfig(episodes=1, seed=6003, noise=0.0, tasks="sequences")
    task, arrangement = episode_task(cfg, 6003)
    rec = record_episode(cfg, 0)
    m, a = rec.meta, rec.arrays
    assert m["task"] == task.as_dict()["placements"] and m["arrangement"] == arrangement
    assert m["success"] and all(m["placements_ok"]) and len(m["steps_ok"]) == 5 * len(task)
    assert a["next_subgoals"].shape[1:] == (MAX_HORIZON, 3)
    first = a["next_subgoals"][0]
    assert int((first[:, 0] >= 0).sum()) == 5 * len(task)  # the whole plan from the first frame
    assert int(a["step"].max()) == 5 * len(task)
    assert len(m["commands"]) == 5


def test_single_placement_collection_is_unchanged():
    """The default collection (one placement, flat scenes) records 5-wide windows and no
    task fields: datasets collected before sequences existed are reproduced byte for byte
    (tests/execution/test_collect.py checks the checksums)."""
    from dreamplan.execution.collect import CollectConfig, record_episode

    rec = record_episode(CollectConfig(episodes=1, seed=5, noise=0.0), 0)
    assert rec.arrays["next_subgoals"].shape[1:] == (5, 3)
    assert "task" not in rec.meta and "arrangement" not in rec.meta


def test_frames_pad_windows_and_mark_the_end():
    from dreamplan.training.frames import NONE, _windows

    sub = np.full((3, 5, 3), -1, np.int8)
    sub[0] = [[0, 0, 4], [1, 0, 4], [2, 0, 0], [3, 1, 0], [4, 1, 0]]
    sub[1, :2] = [[3, 1, 0], [4, 1, 0]]
    goals = np.ones((3, 5, 8), np.float32)
    s, g = _windows(sub, goals, 15, True)
    assert s.shape == (3, 15, 3) and g.shape == (3, 15, 8)
    assert (s[0, :5] == sub[0]).all() and list(s[0, 5]) == [-1, NONE, NONE] and (s[0, 6:] == -1).all()
    assert list(s[1, 2]) == [-1, NONE, NONE]
    assert list(s[2, 0]) == [-1, NONE, NONE]  # after the last step: the plan has ended
    s5, _ = _windows(sub, goals, 5, True)
    assert (s5[0] == sub[0]).all()  # a full window has no room for the end: none is marked
    s_old, _ = _windows(sub, goals, 5, False)
    assert (s_old == sub).all()


def test_oracle_sequence_runs_placement_by_placement():
    """execute_task with the true goals of each placement (computed when it starts)
    builds the tower; per-placement records and the task metric."""
    from dreamplan.control.registry import create
    from dreamplan.execution.sequence import execute_task, expert_loop, segments
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=42)
    task = Task.of(("red", "blue"), ("green", "red"))
    plan = task_plan(task)
    assert [len(p) for p in segments(plan)] == [5, 5]
    loop_for = expert_loop(sim, sim.observe, CameraModel.from_sim(sim))
    run = execute_task(sim, task, plan, create("servo"), loop_for=loop_for)
    ep = run.episode
    assert ep.success and ep.task == task and len(ep.steps) == 10 and run.stopped is None
    assert [p["done_in_order"] for p in ep.placements] == [True, True]
    assert all(p["xy_cm"] < 1.5 and p["z_cm"] < 0.5 for p in ep.placements)
    with pytest.raises(ValueError, match="not the task's"):
        execute_task(sim, Task.of(("red", "green")), plan, create("servo"), loop_for=loop_for)


def test_planner_cuts_the_plan_where_the_model_ends_it(tiny_model):
    """A format-5 model: ``plan`` (6 steps) first, ``plan_long`` only when the plan goes
    on past five steps; the plan is cut at the first step whose to_obj head says none."""
    from dreamplan.planner.planner import Planner
    from dreamplan.sim.loader import load_scene

    planner = Planner.load(tiny_model)
    assert planner.ends_plans and planner.max_steps == 15 and "plan_long" in planner.sessions
    none = planner.objects.index("none")
    obs = load_scene(seed=3).observe(planner.size)
    calls: list[str] = []
    run = planner._run

    def forced(end_at: int | None):
        def fake(graph: str, **feeds):
            calls.append(graph)
            out = run(graph, **feeds)
            if graph in ("plan", "plan_long"):
                lg = out[0].copy()
                lg[:, :, 1, none] = -1e3  # no step ends the plan ...
                if end_at is not None and end_at < lg.shape[1]:
                    lg[:, end_at, 1, none] = 1e3  # ... but this one
                out = [lg, *out[1:]]
            return out

        return fake

    for end_at, graphs, n in (
        (5, ["encoder", "plan", "images"], 5),
        (10, ["encoder", "plan", "plan_long", "images"], 10),
        (None, ["encoder", "plan", "plan_long", "images"], 15),
    ):
        calls.clear()
        planner._run = forced(end_at)
        plan = planner.imagine(obs, "put red on blue")
        assert calls == graphs and len(plan.steps) == n
        assert plan.end_probability == pytest.approx(1.0)
        assert len(plan.imagined_blocks()) == n
    planner._run = run


def test_the_step_monitor_sees_a_block_placed_on_a_tower():
    """Building a four-block tower with the true goals: the monitor's check after every
    step says it worked (a block released on a tower is measured from the tower's top,
    not from one block above the table)."""
    from dreamplan.control.registry import create
    from dreamplan.execution.sequence import execute_task, expert_loop
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=4)
    task = Task.of(("red", "blue"), ("green", "red"), ("yellow", "green"))
    loop_for = expert_loop(sim, sim.observe, CameraModel.from_sim(sim))
    run = execute_task(sim, task, task_plan(task), create("rrt-connect"), loop_for=loop_for)
    assert run.episode.success
    checks = [c for a in run.attempts for c in a.checks]
    assert len(checks) == 15
    bad = [c for c in checks if not c["ok"]]
    assert not bad, bad
