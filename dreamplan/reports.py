"""The typed reports of ``dreamplan.run`` and ``dreamplan.imagine``: what the commands write as JSON.

:class:`RunReport` is ``report.json`` (what ``dreamplan run --json`` prints),
:class:`PlanReport` is ``plan.json`` (``dreamplan imagine --json``), each with the
fields a script reads most as typed attributes and the whole document, unchanged, as
:meth:`RunReport.as_dict` / :meth:`PlanReport.as_dict`. Their ``exit_code`` is the
command's exit code for the same outcome (:func:`run_exit_code`,
:func:`plan_exit_code`). Positions are in metres, errors in cm, times in s.

Step captions are in English (:func:`dreamplan.tasks.caption`); the subgoal tuples
``(verb, to_obj, with_obj)`` stay in the JSON and on each step.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dreamplan.errors import EXIT_CONTROLLER_ERROR, EXIT_NEEDS_CLARIFICATION, EXIT_TASK_FAILED
from dreamplan.tasks import caption

__all__ = [
    "Placement",
    "Reading",
    "PlannedStep",
    "ExecutedStep",
    "PlanReport",
    "RunReport",
    "run_exit_code",
    "plan_exit_code",
]


def run_exit_code(report: dict[str, Any]) -> int:
    """The exit code of ``dreamplan run`` for ``report`` (report.json): 0 success, 1 the
    task failed (or a file of the run could not be written after the arm moved:
    ``output_error``), 3 not executed (stopped by its verdict, or the plan declined),
    4 the controller raised, returned garbage or hung."""
    if report.get("needs_clarification") or report.get("declined"):
        return EXIT_NEEDS_CLARIFICATION
    if report.get("controller_error"):
        return EXIT_CONTROLLER_ERROR
    if report.get("output_error"):  # the arm moved, but not every file was written
        return EXIT_TASK_FAILED
    return 0 if report.get("success") else EXIT_TASK_FAILED


def plan_exit_code(doc: dict[str, Any]) -> int:
    """The exit code of ``dreamplan imagine`` for ``doc`` (plan.json): 0 an ``ok``
    verdict whose plan carries out its reading (or can start a task of several
    placements: ``runs_first``, and run plans the rest when each starts), 1 an
    ``ok`` verdict whose imagined plan does not (run would refuse it), 3 any other verdict."""
    verdict = doc["verdict"]
    if verdict["kind"] != "ok":
        return EXIT_NEEDS_CLARIFICATION
    best = verdict["alternatives"][0] if verdict["alternatives"] else {}
    return EXIT_TASK_FAILED if best.get("carried_out") is False and "runs_first" not in doc else 0


@dataclass(frozen=True)
class Placement:
    """One placement: ``pick`` put on ``place``."""

    pick: str
    place: str

    def __str__(self) -> str:
        return f"{self.pick} on {self.place}"


@dataclass(frozen=True)
class Reading:
    """A reading of the instruction the verdict offers (an alternative; ``number`` from 1,
    as ``--choose`` takes it): its placements in order, its probability, whether the
    model's plan carries it out, and its contact sheet (None when none was written)."""

    number: int
    placements: tuple[Placement, ...]
    probability: float
    carried_out: bool | None
    contact_sheet: Path | None

    def __str__(self) -> str:
        return ", then ".join(str(p) for p in self.placements)


@dataclass(frozen=True)
class PlannedStep:
    """A step of the imagined plan: its subgoal tuple and English ``caption``, the model's
    ``probability`` of it, the actor's end-effector goal ``position`` (3,) [m] and whether
    the gripper is open there."""

    number: int
    verb: str
    to_obj: str
    with_obj: str | None
    caption: str
    probability: float
    position: tuple[float, float, float]
    gripper_open: bool


@dataclass(frozen=True)
class ExecutedStep:
    """A step as executed: ``ok`` (None: skipped because an earlier step failed),
    the goal error [cm], its wall time [s] and the controller's or monitor's message."""

    number: int
    verb: str
    to_obj: str
    with_obj: str | None
    caption: str
    ok: bool | None
    error_cm: float | None
    time_s: float | None
    message: str


def _readings(verdict: dict[str, Any]) -> tuple[Reading, ...]:
    out = []
    for k, a in enumerate(verdict.get("alternatives") or [], 1):
        placements = a.get("placements") or [{"pick": a["pick"], "place": a["place"]}]
        sheet = a.get("contact_sheet")
        out.append(
            Reading(
                k,
                tuple(Placement(p["pick"], p["place"]) for p in placements),
                float(a["probability"]),
                a.get("carried_out"),
                Path(sheet) if sheet else None,
            )
        )
    return tuple(out)


def _planned(plan: list[dict[str, Any]]) -> tuple[PlannedStep, ...]:
    return tuple(
        PlannedStep(
            k,
            s["verb"],
            s["to_obj"],
            s["with_obj"],
            caption(s["verb"], s["to_obj"], s["with_obj"]),
            float(s["probability"]),
            tuple(float(v) for v in s["goal"]["position"]),  # type: ignore[arg-type]
            s["goal"]["gripper"] > 0.5,
        )
        for k, s in enumerate(plan, 1)
    )


@dataclass(frozen=True)
class PlanReport:
    """What ``dreamplan.imagine`` returns: plan.json, typed.

    ``verdict`` is ok, ambiguous, impossible, unsupported, unknown or unfamiliar, with its
    ``reason``; ``readings`` the alternatives it offers (the first is the plan shown);
    ``steps`` the imagined plan of the first reading (empty when there is none);
    ``contact_sheet`` the picture to open (``imagined_contact_sheet.png``; None without
    a plan); ``exit_code`` as ``dreamplan imagine`` exits."""

    instruction: str
    verdict: str
    reason: str
    readings: tuple[Reading, ...]
    steps: tuple[PlannedStep, ...]
    out_dir: Path
    contact_sheet: Path | None
    exit_code: int
    _doc: dict[str, Any] = field(repr=False, compare=False)

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> "PlanReport":
        """The typed view of a plan.json document (kept whole, see :meth:`as_dict`)."""
        sheet = (doc.get("images") or {}).get("contact_sheet")
        return cls(
            doc["instruction"],
            doc["verdict"]["kind"],
            doc["verdict"]["reason"],
            _readings(doc["verdict"]),
            _planned(doc.get("plan") or []),
            Path(doc["out_dir"]),
            Path(sheet) if sheet else None,
            plan_exit_code(doc),
            copy.deepcopy(doc),
        )

    @property
    def ok(self) -> bool:
        """The verdict is ``ok`` and the plan carries out its reading, or, for a task of
        several placements, can start it (``runs_first``; exit code 0)."""
        return self.exit_code == 0

    def as_dict(self) -> dict[str, Any]:
        """plan.json as written (a copy)."""
        return copy.deepcopy(self._doc)


@dataclass(frozen=True)
class RunReport:
    """What ``dreamplan.run`` returns: report.json, typed.

    ``executed``: anything moved; ``success``: every placement asked for ended within
    the limits and no other block was disturbed; ``verdict`` / ``reason`` as in
    :class:`PlanReport` (None for an oracle run); ``chosen``: the reading executed
    (None when none was); ``steps`` every executed step, across re-planned attempts, then
    the skipped ones; ``placements`` the task's placements; ``message`` why it stopped
    or failed ("" when it succeeded); ``out_dir`` and ``contact_sheet``
    (``contact_sheet.png``; None when nothing was executed); ``exit_code`` as ``dreamplan
    run`` exits."""

    instruction: str | None
    verdict: str | None
    reason: str | None
    readings: tuple[Reading, ...]
    chosen: Reading | None
    executed: bool
    success: bool
    placements: tuple[Placement, ...]
    steps: tuple[ExecutedStep, ...]
    message: str
    out_dir: Path
    contact_sheet: Path | None
    exit_code: int
    _doc: dict[str, Any] = field(repr=False, compare=False)

    @classmethod
    def from_dict(cls, report: dict[str, Any]) -> "RunReport":
        """The typed view of a report.json document (kept whole, see :meth:`as_dict`)."""
        verdict = report.get("verdict") or {}
        readings = _readings(verdict) if verdict else ()
        k = report.get("chosen_alternative")
        task = report.get("task") or ([report["goal"]] if report["goal"].get("pick") else [])
        steps = [
            ExecutedStep(
                i,
                s["verb"],
                s["to_obj"],
                s["with_obj"],
                caption(s["verb"], s["to_obj"], s["with_obj"]),
                bool(s["ok"]),
                float(s["error_cm"]),
                float(s["time_s"]),
                s.get("message") or "",
            )
            for i, s in enumerate(report["steps"], 1)
        ]
        steps += [
            ExecutedStep(
                int(s["step"]),
                s["verb"],
                s["to_obj"],
                s["with_obj"],
                caption(s["verb"], s["to_obj"], s["with_obj"]),
                None,
                None,
                None,
                "skipped",
            )
            for s in report.get("skipped") or []
        ]
        sheet = (report.get("images") or {}).get("contact_sheet")
        executed = bool(report.get("executed", bool(report["steps"])))
        return cls(
            report.get("instruction"),
            verdict.get("kind"),
            verdict.get("reason"),
            readings,
            readings[k - 1] if k and k <= len(readings) else None,
            executed,
            bool(report["success"]),
            tuple(Placement(p["pick"], p["place"]) for p in task),
            tuple(steps),
            "" if report["success"] else str(report.get("message") or ""),
            Path(report["out_dir"]),
            Path(sheet) if sheet and executed else None,
            run_exit_code(report),
            copy.deepcopy(report),
        )

    def as_dict(self) -> dict[str, Any]:
        """report.json as written (a copy)."""
        return copy.deepcopy(self._doc)
