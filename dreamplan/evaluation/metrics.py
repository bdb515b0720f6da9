"""Evaluation metrics with known answers: success intervals, failure classes, accuracy."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from dreamplan.tasks import BLOCK_SIZE, SUCCESS_XY_M, SUCCESS_Z_M, Subgoal

if TYPE_CHECKING:  # the metrics themselves need no simulation
    from dreamplan.sim.simulator import Sim

__all__ = [
    "step_truth",
    "wilson_interval",
    "FAILURE_CLASSES",
    "classify_failure",
    "horizon_accuracy",
    "reliability_bins",
    "expected_calibration_error",
    "placements_in_a_row",
    "in_order_rates",
]

#: "stack disturbed" (tasks of several placements, dreamplan.evaluation.sequences): the block just
#: placed is where it should be, but an earlier placement (or the tower the scene started with) no
#: longer holds
FAILURE_CLASSES = (
    "wrong subgoal or object",
    "planner failure or time-out",
    "controller error",
    "grasp missed",
    "block dropped",
    "placement off",
    "stack disturbed",
    "other",
)

_PLANNING = {"unreachable", "goal_in_collision", "planning_timeout"}  # FailureKind values
_CONTROLLER_ERROR = {"controller_error", "step_timeout"}


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (as fractions)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def classify_failure(ep: Mapping[str, Any]) -> str:
    """Why a failed episode failed, from its record.

    Checked in order: a plan that differs from the true plan; a step whose failure
    kind (:class:`~dreamplan.control.base.FailureKind` value, the step's ``failure``)
    is a planning one (unreachable, goal in collision, planning time-out); a step
    where the controller raised, returned an invalid result or exceeded the step
    time limit; the picked block not in the hand after grasp or lift (a
    ``not_holding`` step lands here or in the next class); the block
    leaving the hand before release; otherwise the release put it beside its
    target (placement off); anything else is "other". Controller messages are
    never read: only the failure kinds count.
    """
    if ep.get("success"):
        raise ValueError("classify_failure needs a failed episode")
    if ep.get("plan") is not None and ep.get("true_plan") is not None and ep["plan"] != ep["true_plan"]:
        return "wrong subgoal or object"
    kinds = {s.get("failure", "none") for s in ep.get("steps", [])}
    if kinds & _PLANNING:
        return "planner failure or time-out"
    if kinds & _CONTROLLER_ERROR:
        return "controller error"
    held = ep.get("held_after_step") or []
    pick = ep["goal"]["pick"]
    if (len(held) >= 2 and held[1] != pick) or (len(held) >= 3 and held[2] != pick):
        return "grasp missed"
    if len(held) >= 4 and held[3] != pick:
        return "block dropped"
    err = ep.get("placement_error_cm") or {}
    if err and (err.get("xy", 0) > SUCCESS_XY_M * 100 or err.get("z", 0) > SUCCESS_Z_M * 100):
        return "placement off"
    return "other"


def horizon_accuracy(pred: Sequence[Mapping[str, Any]], true: Sequence[Mapping[str, Any]]) -> list[dict[str, bool]]:
    """Per horizon k = 1..len(true): is the k-th predicted subgoal's verb, to_obj, with_obj,
    tuple right? A plan that ends before the true one is wrong at every step it lacks."""
    out = []
    for p, t in zip(pred, true):
        r = {k: p[k] == t[k] for k in ("verb", "to_obj", "with_obj")}
        r["tuple"] = all(r.values())
        out.append(r)
    out += [dict.fromkeys(("verb", "to_obj", "with_obj", "tuple"), False) for _ in true[len(pred) :]]
    return out


def reliability_bins(confidence: list[float], correct: list[bool], bins: int = 10) -> list[dict[str, Any]]:
    """Equal-width confidence bins over [0, 1] (the last one closed): per bin its range,
    the number of predictions, their mean confidence and their accuracy (None when empty)."""
    out = []
    for b in range(bins):
        lo, hi = b / bins, (b + 1) / bins
        idx = [i for i, c in enumerate(confidence) if lo <= c < hi or (b == bins - 1 and c == 1.0)]
        out.append(
            {
                "lo": lo,
                "hi": hi,
                "n": len(idx),
                "confidence": sum(confidence[i] for i in idx) / len(idx) if idx else None,
                "accuracy": sum(bool(correct[i]) for i in idx) / len(idx) if idx else None,
            }
        )
    return out


def expected_calibration_error(confidence: list[float], correct: list[bool], bins: int = 10) -> float:
    """ECE: the mean over predictions of |accuracy - confidence| of their bin
    (``reliability_bins``); 0 for perfectly calibrated probabilities."""
    if len(confidence) != len(correct) or not confidence:
        raise ValueError("expected_calibration_error needs as many outcomes as confidences, at least one")
    n = len(confidence)
    return sum(
        b["n"] / n * abs(b["accuracy"] - b["confidence"]) for b in reliability_bins(confidence, correct, bins) if b["n"]
    )


def placements_in_a_row(placements: list[dict[str, Any]]) -> int:
    """How many placements of a task were completed in a row from the first (as CALVIN
    counts instructions in a row): the leading placements whose ``done_in_order`` is
    true (each placement's criterion right after its release, the earlier ones still
    holding). 0 when the first failed or nothing ran."""
    n = 0
    for p in placements:
        if not p.get("done_in_order"):
            break
        n += 1
    return n


def in_order_rates(episodes: list[list[dict[str, Any]]], k: int) -> list[dict[str, Any]]:
    """Per placement n = 1..k, over all ``episodes`` (each the list of its per-placement
    records; an episode that stopped early or never ran lacks the later ones, which count
    as not done): how many completed placements 1..n in order (``successes``), the rate
    and its 95 % Wilson interval (fractions)."""
    out = []
    for n in range(k):
        done = sum(placements_in_a_row(ps) > n for ps in episodes)
        out.append(
            {
                "placement": n + 1,
                "successes": done,
                "rate": done / len(episodes) if episodes else None,
                "ci95": list(wilson_interval(done, len(episodes))),
            }
        )
    return out


def step_truth(sim: Sim, sg: Subgoal) -> bool:
    """What really happened at a step, from the simulation (to score the monitor): the
    step's block centred between the fingers after grasp, lift and move (after move
    also within 3 cm of above its target); the held block standing on its target after
    release."""
    pos = {c: np.asarray(p) for c, p in sim.block_positions().items()}
    if sg.verb in ("grasp", "lift", "move"):
        block = sg.to_obj if sg.verb == "grasp" else sg.with_obj
        held = bool(
            block is not None
            and sim.held_block() == block
            and float(np.linalg.norm(pos[block] - sim.grip_pose()[0])) < 0.025
        )
        if sg.verb == "move" and held and block is not None and sg.to_obj != block:  # ... carried above its target
            return float(np.linalg.norm(pos[block][:2] - pos[sg.to_obj][:2])) <= 0.03
        return held
    if sg.verb == "release" and sg.with_obj is not None:
        a, b = pos[sg.with_obj], pos[sg.to_obj]
        return bool(
            sim.held_block() is None
            and float(np.linalg.norm(a[:2] - b[:2])) <= 0.015
            and abs(float(a[2] - b[2]) - BLOCK_SIZE) <= 0.005
        )
    return True
