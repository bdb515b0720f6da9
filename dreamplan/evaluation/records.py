"""The typed record of one evaluation episode: one line of ``episodes.jsonl``.

A ``TypedDict`` because the record is stored as JSON and read back (resume, results
tables); the types say what each field holds. Positions in metres, errors in cm, times
in seconds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, TypedDict, cast

__all__ = [
    "StepRecord",
    "MonitorRecord",
    "PlacementRecord",
    "EvalRecord",
    "step_record",
    "placement_record",
    "add_monitor_checks",
]


class StepRecord(TypedDict, total=False):
    """One executed step: the subgoal, the reached-pose error [cm], the goal's error
    against the true goal [cm] (first attempt only), dreamplan's verdict and why."""

    verb: str
    to_obj: str
    with_obj: str | None
    error_cm: float
    goal_error_cm: float
    ok: bool
    failure: str  #: a dreamplan.control.base.FailureKind value
    message: str
    note: str


class MonitorRecord(TypedDict, total=False):
    """After one executed step: the step monitor's verdict and the simulation's truth."""

    verb: str
    monitor: bool
    truth: bool
    goal_note: str  #: how the camera changed the step's goal, when it did


class PlacementRecord(TypedDict):
    """One placement of a task (sequence conditions): the blocks, whether it held right
    after its release with the earlier placements still holding, and its (xy, z) error
    [cm] at the end (None when the instruction was not executed)."""

    pick: str
    place: str
    done_in_order: bool
    xy_cm: float | None
    z_cm: float | None


class _Required(TypedDict):
    model: str | None  #: None for the oracle, which does not depend on a model
    condition: str  #: a name registered in dreamplan.evaluation.conditions.REGISTRY
    seed: int  #: scene seed (>= dreamplan.tasks.EVAL_SEED_START)
    goal: dict[str, str]  #: {"pick": colour, "place": colour} (sequence conditions: the first placement)
    true_plan: list[dict[str, str | None]]
    success: bool
    wall_s: float


class EvalRecord(_Required, total=False):
    """One evaluation episode, as :func:`dreamplan.evaluation.runner.evaluate_episode`
    returns it and ``episodes.jsonl`` stores it."""

    plan: list[dict[str, str | None]] | None  #: the subgoals executed first (None: instruction refused)
    provenance: dict[str, str | None]  #: what made the record (stamped by the worker that ran it): {"code":
    #: digest of the dreamplan package, "model": digest of the model's graph and weight checksums or None};
    #: a resumed run refuses other provenance
    robot: str  #: the robot the episode ran with (stamped by the driver; absent in older records: the capsule arm)
    instruction: dict[str, Any]  #: the generated sentence (text, family, held_out)
    refused: str  #: why the runtime, or the verdict, refused the instruction
    verdict: dict[str, Any]  #: the verdict (dreamplan.evaluation.verdicts.verdict_fields): kind, reason, alternatives
    commands: list[dict[str, Any]]  #: condition "verdicts": one row per verdict family (command, verdict, execution)
    plan_latency_ms: float
    horizon_accuracy: list[dict[str, bool]]
    steps: list[StepRecord]
    skipped: list[dict[str, Any]]
    controller_error: str | None
    held_after_step: list[str | None]  #: the block between the fingers after each step (contacts)
    placement_error_cm: dict[str, float]  #: {"xy": ..., "z": ...}
    #: blocks other than the pick (and those a fault pushed) that ended > 2 cm from their start {colour: cm}
    disturbed: dict[str, float]
    failure: str  #: one of dreamplan.evaluation.metrics.FAILURE_CLASSES (failed episodes)
    fault_names: list[str]  #: the faults asked for
    faults: list[dict[str, Any]]  #: the faults applied (dreamplan.sim.faults.FaultEvent.as_dict)
    recovery: bool
    attempts: int
    monitor: list[MonitorRecord]
    stopped: str | None
    look: dict[str, Any]  #: appearance conditions: the scene's look (dreamplan.sim.look.Look.as_dict)
    unfamiliar: list[str]  #: appearance conditions: what looked unfamiliar in the first observation (empty: familiar)
    gallery: str  #: failure strip (PNG), path
    video: str  #: failure video (GIF), path
    prospection: dict[str, Any]  #: condition prospection: {"steps": [ProspectionStep], "final_within_tolerance"}
    prospection_gallery: str  #: condition prospection: imagined-vs-real strip (PNG), path
    # the sequence conditions (dreamplan.evaluation.sequences)
    task: list[dict[str, str]]  #: the placements in order, [{"pick", "place"}]
    k: int  #: the number of placements
    family: str  #: oracle, gt-action, template or natural
    arrangement: str  #: how the scene starts: flat or stacked
    stacked_on: dict[str, str]  #: the tower at the start {block: block under it} (empty when flat)
    outcome: str  #: executed, refused, wrong reading or wrong plan (dreamplan.evaluation.sequences.OUTCOMES)
    placements: list[PlacementRecord]
    placements_in_a_row: int  #: placements done in order from the first (CALVIN-style)
    placement_attempts: list[list[int]]  #: per placement that ran, the steps of each of its attempts
    final_errors_cm: dict[str, dict[str, float]]  #: per moved block {"xy", "z"} [cm] at the end
    start_tower_kept: bool  #: stacked scenes: the starting tower still stands at the end
    verdict_latency_ms: float
    #: placements planned when they started (the imagined plan did not carry them out in order)
    planned_when_they_start: int
    imagined_plan: list[dict[str, str | None]]  #: with planned_when_they_start: the plan as imagined


_STEP_KEYS = tuple(StepRecord.__annotations__)  # in the order a record lists them


def step_record(step: Mapping[str, Any]) -> StepRecord:
    """The fields of :class:`StepRecord` that ``step`` (an executed step as
    :meth:`dreamplan.execution.episode.StepOutcome.as_dict` gives it) holds, in the
    record's order; the rest (the poses reached, timings) are left out."""
    return cast(StepRecord, {k: step[k] for k in _STEP_KEYS if k in step})


def add_monitor_checks(rows: list[MonitorRecord], checks: Sequence[Mapping[str, Any]]) -> None:
    """Each executed step's row of ``rows`` given the monitor's verdict right after the
    step and, when the camera changed the step's goal (a grasp raised, a block put over
    its target), how: ``checks`` as
    :meth:`dreamplan.execution.recovery.RecoveredEpisode.step_checks` gives them, one per
    row, in order."""
    for row, chk in zip(rows, checks):
        row["monitor"] = chk["ok"]
        if "goal_note" in chk:
            row["goal_note"] = chk["goal_note"]


def placement_record(placement: Mapping[str, Any]) -> PlacementRecord:
    """A placement's record from the episode's (``EpisodeResult.placements``): the
    blocks, whether it held in order, its errors [cm]. A missing field is a KeyError."""
    return {
        "pick": str(placement["pick"]),
        "place": str(placement["place"]),
        "done_in_order": bool(placement["done_in_order"]),
        "xy_cm": None if placement["xy_cm"] is None else float(placement["xy_cm"]),
        "z_cm": None if placement["z_cm"] is None else float(placement["z_cm"]),
    }
