"""A task whose imagined plan gets its later placements wrong (a tower's storeys in
another order) runs what it can and plans each later placement when it starts; a
placement whose own plan is wrong is never run, and nothing else moves."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from dreamplan.execution.recovery import NoteKind
from dreamplan.execution.sequence import TaskStart, carried_segments, execute_task, expert_loop, plan_to_start
from dreamplan.tasks import Goal, Subgoal, Task, task_plan, true_plan

TOWER = Task.of(("red", "blue"), ("green", "red"), ("yellow", "green"))
SWAPPED = true_plan(Goal("red", "blue")) + true_plan(Goal("yellow", "red")) + true_plan(Goal("green", "yellow"))


def test_the_plan_keeps_only_the_placements_it_carries_out_in_order():
    assert carried_segments(TOWER, task_plan(TOWER)) == [true_plan(g) for g in TOWER.placements]
    assert carried_segments(TOWER, SWAPPED) == [true_plan(Goal("red", "blue"))]
    # a segment with the right release but a wrong grasp is not the placement
    odd = [Subgoal("align", "green", None), *true_plan(Goal("red", "blue"))[1:]]
    assert carried_segments(TOWER, odd) == []


def test_what_can_start_falls_back_on_the_first_placement_planned_on_its_own():
    never = lambda: pytest.fail("the first placement is carried out: not planned again")  # noqa: E731
    assert plan_to_start(TOWER, SWAPPED, never) == true_plan(Goal("red", "blue"))
    wrong_first = true_plan(Goal("green", "blue")) + true_plan(Goal("red", "green"))
    asked: list[int] = []

    def own(good: bool):
        def plan() -> list[Subgoal]:
            asked.append(1)
            return true_plan(Goal("red", "blue") if good else Goal("yellow", "blue")) + true_plan(Goal("green", "red"))

        return plan

    assert plan_to_start(TOWER, wrong_first, own(True)) == true_plan(Goal("red", "blue"))
    assert plan_to_start(TOWER, wrong_first, own(False)) is None  # nothing can start: the plan is refused
    assert len(asked) == 2


def _tower_run(seed: int, plan_of_later):
    """Two placements, red on blue then green on red, from a plan that swaps the second
    for yellow on red; the expert's goals; ``plan_of_later(goal)``: what the planner
    plans for a placement that starts late. Returns (run, blocks before, the arm's
    height [m] whenever a late placement was planned)."""
    from dreamplan.control.registry import create
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=seed)
    task = Task.of(("red", "blue"), ("green", "red"))
    plan = true_plan(Goal("red", "blue")) + true_plan(Goal("yellow", "red"))
    expert = expert_loop(sim, sim.observe, CameraModel.from_sim(sim))
    heights: list[float] = []

    def loop_for(g: Goal, j: int):
        def plan_now() -> list[Subgoal]:
            heights.append(float(sim.grip_pose()[0][2]))
            return plan_of_later(g)

        return replace(expert(g, j), plan=plan_now)

    before = {c: np.asarray(p).copy() for c, p in sim.block_positions().items()}
    with pytest.raises(ValueError, match="not the task's"):  # without plan_missing the plan is refused whole
        execute_task(sim, task, plan, create("servo"), loop_for=loop_for)
    run = execute_task(sim, task, plan, create("servo"), loop_for=loop_for, start=TaskStart(plan_missing=True))
    return run, before, heights, sim


def test_a_later_placement_planned_when_it_starts_builds_the_tower():
    run, _, heights, sim = _tower_run(42, true_plan)
    ep = run.episode
    assert ep.success and run.stopped is None and len(ep.steps) == 10
    assert [p["done_in_order"] for p in ep.placements] == [True, True]
    assert [n.kind for n in run.notes].count(NoteKind.PLANNED_AT_START) == 1
    assert "placement 2 planned when it started" in " ".join(n.text for n in run.notes)
    # planned once, with the arm back up out of the camera's way (not low over the tower it just built)
    assert len(heights) == 1 and heights[0] > 0.2


def test_a_later_placement_whose_own_plan_is_wrong_is_not_run():
    run, before, _, sim = _tower_run(42, lambda g: true_plan(Goal("yellow", g.place)))
    ep = run.episode
    assert not ep.success and len(ep.steps) == 5  # the first placement only
    assert run.stopped is not None and "placement 2 (green on red)" in run.stopped
    assert "does not carry out 'green on red'" in run.stopped and "yellow on red" in run.stopped
    now = sim.block_positions()
    for colour in ("green", "yellow"):  # neither the block asked for nor the one the plan named moved
        assert np.linalg.norm(np.asarray(now[colour]) - before[colour]) < 0.005, colour
    assert [s for _, s in ep.skipped] == true_plan(Goal("green", "red"))
    assert all(np.allclose(ep.blocks_final[c], now[c]) for c in now)  # after the arm went home, not before


@dataclass
class _Step:
    subgoal: Subgoal


@dataclass
class _Plan:
    """What the pipeline reads of an imagined plan."""

    subgoals: list[Subgoal]

    @property
    def steps(self) -> list[_Step]:
        return [_Step(s) for s in self.subgoals]

    def placements(self) -> list[tuple[str | None, str | None]]:
        return [(s.with_obj, s.to_obj) for s in self.subgoals if s.verb == "release"]

    def implied_goal(self) -> tuple[str | None, str | None]:
        return self.subgoals[0].to_obj, self.subgoals[-1].to_obj


class _Planner:
    def __init__(self, plan: list[Subgoal]) -> None:
        self.plan, self.asked = plan, []

    def imagine(self, obs, text, **kwargs):  # noqa: ANN001, ANN003
        self.asked.append(text)
        return _Plan(self.plan)


def test_run_starts_what_it_can_and_names_the_placements_planned_later():
    from dreamplan.execution.pipeline import _later_doc, _start
    from dreamplan.planner.verdict import Alternative

    rest = (("green", "red"), ("yellow", "green"))
    alt = Alternative("red", "blue", 1.0, "build a tower", _Plan(SWAPPED), then=rest)
    start = _start(alt, _Planner([]), obs0=None)
    assert start is not None and start.subgoals == true_plan(Goal("red", "blue")) and start.later == rest
    assert _later_doc(start) == {
        "runs_first": [sg.as_dict() for sg in true_plan(Goal("red", "blue"))],
        "steps_planned_now": 5,
        "planned_when_they_start": [{"pick": "green", "place": "red"}, {"pick": "yellow", "place": "green"}],
    }
    whole = Alternative("red", "blue", 1.0, "t", _Plan(task_plan(TOWER)), then=rest)
    assert _start(whole, _Planner([]), obs0=None).as_imagined
    # nothing right from the first placement on: the first is asked for on its own, with its own sentence
    wrong = Alternative(
        "red", "blue", 1.0, "t", _Plan(task_plan(Task.of(("green", "blue"), ("red", "green")))), then=rest
    )
    planner = _Planner(true_plan(Goal("red", "blue")))
    own = _start(wrong, planner, obs0=None)
    assert own.subgoals == true_plan(Goal("red", "blue")) and own.imagined_steps == 0
    assert own.later == rest  # none of the imagined steps runs: the first is planned again, from its own sentence
    assert planner.asked == ["put the red block on the blue block"]
    assert _start(wrong, _Planner(true_plan(Goal("green", "blue"))), obs0=None) is None
    # one placement: a plan that does not carry it out is never started
    single = Alternative("red", "blue", 1.0, "t", _Plan(true_plan(Goal("red", "green"))))
    assert _start(single, _Planner(true_plan(Goal("red", "blue"))), obs0=None) is None


def test_imagine_says_a_task_that_can_start_is_not_refused():
    from dreamplan.reports import plan_exit_code

    doc = {"verdict": {"kind": "ok", "alternatives": [{"carried_out": False}]}}
    assert plan_exit_code(doc) == 1  # run would refuse it
    later = {**doc, "runs_first": [], "planned_when_they_start": [{"pick": "green", "place": "red"}]}
    assert plan_exit_code(later) == 0


def test_a_plan_with_steps_after_its_last_release_runs_only_its_placements():
    from dreamplan.execution.pipeline import _later_doc, _start
    from dreamplan.planner.verdict import Alternative

    rest = (("green", "red"), ("yellow", "green"))
    trailing = task_plan(TOWER) + [Subgoal("align", "blue", None)]
    alt = Alternative("red", "blue", 1.0, "t", _Plan(trailing), then=rest)
    start = _start(alt, _Planner([]), obs0=None)
    assert start.subgoals == task_plan(TOWER) and start.later == () and not start.as_imagined
    doc = _later_doc(start)
    assert doc["planned_when_they_start"] == [] and doc["steps_planned_now"] == 15 and len(doc["runs_first"]) == 15


def test_the_film_of_a_run_grows_with_the_placements_planned_later():
    from dreamplan.execution.pipeline import _after_step

    class Film:
        def __init__(self) -> None:
            self.subgoals, self.done = list(true_plan(Goal("red", "blue"))), []

        def step_done(self, i, outcome):  # noqa: ANN001
            self.done.append((i, self.subgoals[i]))

    class Pics:
        def after(self, i, outcome):  # noqa: ANN001
            pass

    @dataclass
    class Outcome:
        subgoal: Subgoal

    film = Film()
    after = _after_step(Pics(), film, None)
    for i, sg in enumerate(task_plan(Task.of(("red", "blue"), ("green", "red")))):
        after(i, Outcome(sg))
    assert [sg for _, sg in film.done] == task_plan(Task.of(("red", "blue"), ("green", "red")))


def test_a_plan_that_skips_a_step_is_not_run_as_imagined():
    """The Panda's model, on a table of a colour it never saw, planned 'grasp, lift, move,
    release' without 'align' (held-out looks): the placements are right, the steps not."""
    from dreamplan.execution.pipeline import _start
    from dreamplan.execution.sequence import runs_as_imagined
    from dreamplan.planner.verdict import Alternative

    one = Task.of(("yellow", "red"))
    skipped = true_plan(Goal("yellow", "red"))[1:]
    assert runs_as_imagined(one, true_plan(Goal("yellow", "red"))) and not runs_as_imagined(one, skipped)
    assert not runs_as_imagined(TOWER, task_plan(TOWER)[:-1])
    alt = Alternative("yellow", "red", 1.0, "t", _Plan(skipped))
    assert _start(alt, _Planner(true_plan(Goal("yellow", "red"))), obs0=None) is None  # refused, not re-planned
