"""Imagined block positions anchored to what the camera sees (dreamplan.planner.anchoring)."""

from __future__ import annotations

import numpy as np
import pytest

from dreamplan.planner.anchoring import REST_XY_M, STILL_M, anchor_blocks, uncovered
from dreamplan.tasks import BLOCK_SIZE, Subgoal, task_plan, Task

SEEN = {
    "red": (0.40, -0.10, 0.0175),
    "green": (0.50, 0.00, 0.0175),
    "yellow": (0.35, 0.12, 0.0175),
    "blue": (0.45, 0.15, 0.0175),
}


def _plan(*pairs: tuple[str, str]) -> list[Subgoal]:
    return task_plan(Task.of(*pairs))


def _decodes(plan: list[Subgoal], noise: float, rng: np.random.Generator) -> list[dict]:
    """What a world model might decode: the true consequence of each step plus noise."""
    where = {c: np.array(p) for c, p in SEEN.items()}
    out = []
    for sg in plan:
        if sg.verb in ("lift", "move"):
            base = where[sg.to_obj] if sg.verb == "move" else where[sg.with_obj]
            where[sg.with_obj] = base + [0, 0, 0.1]
        elif sg.verb == "release":
            where[sg.with_obj] = where[sg.to_obj] + [0, 0, BLOCK_SIZE]
        out.append({c: tuple(p + rng.normal(0, noise, 3)) for c, p in where.items()})
    return out


def test_uncarried_blocks_stay_where_seen_and_the_released_one_rests_on_its_support():
    plan = _plan(("red", "blue"))
    decodes = _decodes(plan, 0.006, np.random.default_rng(0))
    anchored = anchor_blocks(plan, decodes, SEEN)
    assert len(anchored) == 5
    for step, d, sg in zip(anchored, decodes, plan):
        for c in ("green", "yellow", "blue"):  # never carried: exactly where the camera sees them
            assert step[c] == pytest.approx(SEEN[c])
        if sg.verb in ("lift", "move"):  # the carried block: the world model's own decode
            assert step["red"] == pytest.approx(d["red"])
    final = anchored[-1]["red"]
    assert final == pytest.approx((SEEN["blue"][0], SEEN["blue"][1], SEEN["blue"][2] + BLOCK_SIZE))
    # before it is carried, red stays where it is seen as well
    assert anchored[0]["red"] == pytest.approx(SEEN["red"]) and anchored[1]["red"] == pytest.approx(SEEN["red"])


def test_a_tower_rests_each_block_on_the_anchored_one_below():
    plan = _plan(("red", "blue"), ("green", "red"), ("yellow", "green"))
    anchored = anchor_blocks(plan, _decodes(plan, 0.005, np.random.default_rng(1)), SEEN)
    final = anchored[-1]
    bx, by, bz = SEEN["blue"]
    for storey, c in enumerate(("red", "green", "yellow"), 1):
        assert final[c] == pytest.approx((bx, by, bz + storey * BLOCK_SIZE))
    assert final["blue"] == pytest.approx(SEEN["blue"])


def test_what_the_world_model_imagines_elsewhere_is_kept():
    plan = _plan(("red", "blue"))
    decodes = _decodes(plan, 0.0, np.random.default_rng(2))
    far = np.array(SEEN["green"]) + [STILL_M + 0.02, 0, 0]
    decodes[-1]["green"] = tuple(far)  # an untouched block imagined 5 cm away: the person should see it
    decodes[-1]["red"] = tuple(np.array(SEEN["yellow"]) + [0, 0, BLOCK_SIZE])  # red imagined on yellow, not on blue
    anchored = anchor_blocks(plan, decodes, SEEN)
    assert anchored[-1]["green"] == pytest.approx(tuple(far))
    assert np.linalg.norm(np.subtract(anchored[-1]["red"][:2], SEEN["blue"][:2])) > REST_XY_M
    assert anchored[-1]["red"] == pytest.approx(decodes[-1]["red"])


def test_a_block_the_camera_does_not_see_keeps_its_decode():
    plan = _plan(("red", "blue"))
    decodes = _decodes(plan, 0.004, np.random.default_rng(3))
    anchored = anchor_blocks(plan, decodes, dict(SEEN, yellow=None))
    for step, d in zip(anchored, decodes):
        assert step["yellow"] == pytest.approx(d["yellow"])
        assert step["green"] == pytest.approx(SEEN["green"])  # the others are still anchored
    with pytest.raises(ValueError, match="5 subgoals but 4 steps"):
        anchor_blocks(plan, decodes[:4], SEEN)


def test_a_released_block_imagined_beside_its_support_on_the_table_keeps_its_decode():
    plan = _plan(("red", "blue"))
    decodes = _decodes(plan, 0.0, np.random.default_rng(4))
    beside = np.array(SEEN["blue"]) + [0.025, 0, 0]  # 2.5 cm off in xy, on the table: a block lower
    decodes[-1]["red"] = tuple(beside)
    assert anchor_blocks(plan, decodes, SEEN)[-1]["red"] == pytest.approx(tuple(beside))
    decodes[-1]["red"] = tuple(beside + [0, 0, BLOCK_SIZE])  # the same xy one block up: it rests on blue
    assert anchor_blocks(plan, decodes, SEEN)[-1]["red"] == pytest.approx(
        (SEEN["blue"][0], SEEN["blue"][1], SEEN["blue"][2] + BLOCK_SIZE)
    )


def test_a_block_seen_under_another_is_not_anchored():
    stacked = dict(SEEN, red=(0.45, 0.15, 0.0175 + BLOCK_SIZE))  # red seen on blue
    assert uncovered(stacked)["blue"] is None and uncovered(stacked)["red"] is not None
    plan = _plan(("green", "red"))
    where = {c: np.array(p) for c, p in stacked.items()}
    decodes = [{c: tuple(p + [0.004, 0, 0]) for c, p in where.items()} for _ in plan]
    decodes[-1]["green"] = tuple(where["red"] + [0, 0, BLOCK_SIZE])
    final = anchor_blocks(plan, decodes, stacked)[-1]
    assert final["blue"] == pytest.approx(decodes[-1]["blue"])  # its sighting is not used
    assert final["red"] == pytest.approx(stacked["red"])
    assert final["green"] == pytest.approx((0.45, 0.15, 0.0175 + 2 * BLOCK_SIZE))


def test_an_uncarried_block_imagined_away_for_a_step_is_shown_there_then_back_where_it_stood():
    """In a tower the world model may lift the block under the carried one for a step; it is
    shown where imagined at that step, and where it stands afterwards."""
    plan = _plan(("red", "blue"), ("green", "red"))
    decodes = _decodes(plan, 0.0, np.random.default_rng(5))
    lift2 = 7  # the second placement's lift (green carried)
    decodes[lift2]["red"] = tuple(np.array(decodes[lift2]["red"]) + [0, 0, 0.035])
    anchored = anchor_blocks(plan, decodes, SEEN)
    on_blue = (SEEN["blue"][0], SEEN["blue"][1], SEEN["blue"][2] + BLOCK_SIZE)
    assert anchored[lift2]["red"] == pytest.approx(decodes[lift2]["red"])
    assert anchored[lift2 + 1]["red"] == pytest.approx(on_blue) and anchored[-1]["red"] == pytest.approx(on_blue)
    assert anchored[-1]["green"] == pytest.approx((on_blue[0], on_blue[1], on_blue[2] + BLOCK_SIZE))
