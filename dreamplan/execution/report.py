"""The run report (``report.json``): schema and construction.

Schema ``dreamplan.report/1``; positions in metres, world frame; errors in cm.
``steps`` holds the executed steps (``ok``: dreamplan measured the goal reached;
``failure``: a :class:`~dreamplan.control.base.FailureKind` value); ``skipped`` the
steps not executed because an earlier one failed (``step`` is 1-based);
``controller_error`` the message when the controller raised, returned an invalid
result or exceeded the step time limit (else null); ``controller_options`` the
settings the controller was built with.

``success`` needs the published placement criterion (``placement_success``: every
placement within 1.5 cm in x-y and 0.5 cm in z) and no block moved that the task
does not move: ``disturbed`` {colour: cm} lists each block other than the task's
picks that ended more than :data:`DISTURBED_M` from where it started (a block a
fault pushed does not count), e.g. a block below the picked one lifted with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dreamplan import __version__
from dreamplan.execution.episode import EpisodeResult
from dreamplan.tasks import Subgoal

__all__ = [
    "SCHEMA",
    "REQUIRED_KEYS",
    "STEP_KEYS",
    "DISTURBED_M",
    "ReportSource",
    "build_report",
    "not_executed_report",
    "disturbed_blocks",
    "pushed_blocks",
]

DISTURBED_M = 0.02  #: a block the task does not move that ends farther than this from its start was disturbed [m]

SCHEMA = "dreamplan.report/1"
REQUIRED_KEYS = (
    "schema",
    "instruction",
    "goal",
    "seed",
    "scene",
    "controller",
    "mode",
    "plan",
    "steps",
    "blocks_initial",
    "blocks_final",
    "success",
    "placement_error_cm",
    "images",
    "timings",
    "skipped",
    "controller_error",
    "controller_options",
)
STEP_KEYS = ("verb", "to_obj", "with_obj", "target", "reached", "error_cm", "time_s", "ok", "failure", "message")


@dataclass(frozen=True)
class ReportSource:
    """Where a run ran, as its report says: the scene ``seed`` (None for a scene file),
    the scene's name (``seed:N`` or the file), the controller's name and the settings it
    was built with."""

    seed: int | None
    scene: str
    controller: str
    controller_options: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "scene": self.scene,
            "controller": self.controller,
            "controller_options": dict(self.controller_options),
        }


def build_report(
    *,
    episode: EpisodeResult,
    plan: list[Subgoal],
    mode: str,
    instruction: str | None,
    source: ReportSource,
    images: dict[str, Any],
    timings: dict[str, float],
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The report of one episode as a JSON-ready dict (``timings`` in seconds)."""
    report: dict[str, Any] = {
        "schema": SCHEMA,
        "dreamplan_version": __version__,
        "mode": mode,
        "instruction": instruction,
        "goal": episode.goal.as_dict(),
        **source.as_dict(),
        "plan": [s.as_dict() for s in plan],
        "steps": [s.as_dict() for s in episode.steps],
        "skipped": episode.skipped_dicts(),
        "controller_error": episode.controller_error,
        "blocks_initial": episode.blocks_initial,
        "blocks_final": episode.blocks_final,
        "success": bool(episode.success),
        "placement_error_cm": {
            "xy": round(episode.placement_xy_m * 100, 4),
            "z": round(episode.placement_z_m * 100, 4),
        },
        "images": images,
        "timings": {k: round(float(v), 4) for k, v in timings.items()},
    }
    if episode.task is not None and len(episode.task) > 1:
        report["placements"] = list(episode.placements)
        report["placements_in_a_row"] = sum(1 for _ in _leading(p["done_in_order"] for p in episode.placements))
    report.update(extra or {})
    picks = [p.pick for p in episode.task.placements] if episode.task is not None else [episode.goal.pick]
    moved = disturbed_blocks(
        episode.blocks_initial, episode.blocks_final, set(picks) | pushed_blocks(report.get("faults") or [])
    )
    report["placement_success"] = report["success"]
    report["disturbed"] = moved
    if moved:
        report["success"] = False
        said = ", ".join(f"{c} moved {cm:.1f} cm" for c, cm in moved.items())
        said += ", which the task does not move" + (
            "; the placement itself is within the limits" if report["placement_success"] else ""
        )
        dropped = [f for f in report.get("faults") or [] if f.get("fault") == "drop"]
        if dropped:  # a block let fall by an injected fault may knock another one
            said += " (after the injected drop of step " + ", ".join(str(f.get("step")) for f in dropped) + ")"
        report["message"] = f"{report['message']}; {said}" if report.get("message") else said
    return report


def pushed_blocks(faults: list[dict[str, Any]] | tuple[dict[str, Any], ...]) -> set[str]:
    """The blocks the injected ``faults`` (``FaultEvent.as_dict()`` records) moved: their doing, not the robot's."""
    return {str(f["block"]) for f in faults if f.get("block")}


def disturbed_blocks(
    initial: dict[str, list[float]], final: dict[str, list[float]], moving: set[str]
) -> dict[str, float]:
    """{colour: distance [cm]} of the blocks not in ``moving`` that ended more than
    :data:`DISTURBED_M` from where they started (positions (3,) [m])."""
    out = {}
    for c, p0 in initial.items():
        if c in moving or c not in final:
            continue
        d = float(np.linalg.norm(np.asarray(final[c], float) - np.asarray(p0, float)))
        if d > DISTURBED_M:
            out[c] = round(d * 100, 2)
    return out


def _leading(flags):
    """The leading True values of ``flags``."""
    for f in flags:
        if not f:
            return
        yield f


def not_executed_report(
    *,
    plan: list[Subgoal],
    goal: dict[str, str | None],
    instruction: str,
    source: ReportSource,
    blocks: dict[str, list[float]],
    message: str,
    timings: dict[str, float],
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The report of a run whose plan was not executed (declined, or not a stack of one
    block on another): the same keys as :func:`build_report`, every step ``skipped``,
    ``executed`` false and ``message`` saying why."""
    report: dict[str, Any] = {
        "schema": SCHEMA,
        "dreamplan_version": __version__,
        "mode": "instruction",
        "instruction": instruction,
        "goal": dict(goal),
        **source.as_dict(),
        "plan": [s.as_dict() for s in plan],
        "steps": [],
        "skipped": [{"step": k, **s.as_dict()} for k, s in enumerate(plan, 1)],
        "controller_error": None,
        "blocks_initial": blocks,
        "blocks_final": blocks,
        "success": False,
        "placement_error_cm": None,
        "images": {},
        "timings": {k: round(float(v), 4) for k, v in timings.items()},
        "executed": False,
        "message": message,
    }
    report.update(extra or {})
    return report
