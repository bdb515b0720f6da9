"""The ``verdicts`` evaluation condition: does the planner know when it does not know?

One episode per held-out scene seed: for every family of
:data:`dreamplan.language.verdict_families.VERDICT_FAMILIES` one command (from
``default_rng([seed, 11, family index])``, held-out phrasing allowed), its verdict
from the first observation, and, where the verdict is ``ok``, the execution of its
first alternative in a fresh copy of the scene, to see which blocks really moved.
Then one command of every sequence family
(:data:`~dreamplan.language.verdict_families.SEQUENCE_FAMILIES`, family index counted
on after the six) in the seed's scene whose blocks start stacked
(``load_scene(seed=seed, arrangement="stacked", robot=options.robot)``; the task is drawn from that
arrangement): its verdict, whether the first alternative is the task meant and
whether its plan carries the task out. Tasks of several placements are not executed
here (execution runs one placement); their rows say so (``not_executed``).

Per family (``aggregate_verdicts``): verdict accuracy (the kind expected), wrong
executions (a command was executed and a block moved that the instruction did not
ask for: any block for a command that should not run, any block but the one named
for one that should), false refusals (a command that should run got another
verdict), and calibration: expected calibration error of the top alternative's
probability against whether it is the reading meant (over every command with
readings, ``template`` and ``natural`` episodes included) and a reliability plot.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from dreamplan.evaluation.metrics import expected_calibration_error, reliability_bins, wilson_interval
from dreamplan.evaluation.records import EvalRecord
from dreamplan.execution.options import RunOptions
from dreamplan.execution.recovery import ClosedLoop, PlannerLoop, execute_with_recovery
from dreamplan.language.generator import SceneFacts
from dreamplan.language.verdict_families import SEQUENCE_FAMILIES, VERDICT_FAMILIES, sequence_command, verdict_command
from dreamplan.planner.planner import Planner
from dreamplan.planner.verdict import decide
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.loader import load_scene
from dreamplan.sim.scene import sample_layout
from dreamplan.tasks import Goal, random_goal

__all__ = [
    "MOVED_M",
    "evaluate_verdict_episode",
    "aggregate_verdicts",
    "verdict_markdown",
    "calibration_points",
    "verdict_fields",
]

MOVED_M = 0.01  #: a block whose centre ends farther than this from where it was has moved [m]


def _placements(truth: Any) -> tuple[tuple[str, str], ...] | None:
    """The reading meant as (pick, place) pairs: from one (pick, place) or from a
    sequence of them (tuples or JSON lists)."""
    if truth is None:
        return None
    if len(truth) == 2 and all(isinstance(x, str) for x in truth):
        return ((str(truth[0]), str(truth[1])),)
    return tuple((str(p), str(q)) for p, q in truth)


def verdict_fields(verdict: Any, truth: Any) -> dict[str, Any]:
    """What an evaluation record keeps of a verdict: kind, reason, the alternatives'
    readings (pick, place; with ``placements`` for a task of several) and
    probabilities, and whether the first is the reading meant (``truth``: one (pick,
    place) or the task's (pick, place) pairs; no timing: a record is the same wherever
    it ran)."""
    alts = []
    for a in verdict.alternatives:
        row: dict[str, Any] = {"pick": a.pick, "place": a.place, "probability": round(a.probability, 6)}
        placements = tuple(getattr(a, "placements", ((a.pick, a.place),)))
        if len(placements) > 1:
            row["placements"] = [list(x) for x in placements]
        alts.append(row)
    out: dict[str, Any] = {"kind": verdict.kind, "reason": verdict.reason, "alternatives": alts}
    want = _placements(truth)
    if want is not None and alts:
        first = verdict.alternatives[0]
        got = tuple(tuple(x) for x in getattr(first, "placements", ((first.pick, first.place),)))
        out["top_correct"] = got == want
    return out


def _moved(before: dict[str, list[float]], after: dict[str, list[float]]) -> list[str]:
    return [c for c in before if float(np.linalg.norm(np.asarray(after[c]) - np.asarray(before[c]))) > MOVED_M]


def evaluate_verdict_episode(model: str, planner: Planner, seed: int, options: RunOptions = RunOptions()) -> EvalRecord:
    """The ``verdicts`` record of scene ``seed`` (``planner``: the loaded ``model``): one
    command per family, its verdict and, for an ``ok`` verdict, what executing it moved
    (open loop, with the controller, its options and time limit of ``options``)."""
    t0 = time.perf_counter()
    sim = load_scene(seed=seed, robot=options.robot)
    goal = random_goal(np.random.default_rng([seed, 1]))
    obs0 = sim.observe(planner.size)
    camera = CameraModel.from_sim(sim)
    rows = []
    for k, family in enumerate(VERDICT_FAMILIES):
        case = verdict_command(family, goal, np.random.default_rng([seed, 11, k]), allow_held_out=True)
        verdict = decide(planner, obs0, case.sentence.text, camera=camera, images=False, plan_all=False)
        row: dict[str, Any] = {
            **case.as_dict(),
            "family": family,
            "verdict": verdict_fields(verdict, case.truth),
            "executed": False,
            "moved": [],
            "wrong_execution": False,
        }
        alt = verdict.best
        if verdict.ok and alt is not None and alt.plan is not None and alt.carried_out:
            run_sim = load_scene(seed=seed, robot=options.robot)
            before = run_sim.block_positions()
            ctrl = options.create_controller()
            loop = PlannerLoop(planner, run_sim, alt.instruction, obs0)
            rec = execute_with_recovery(
                run_sim,
                Goal(alt.pick, alt.place),
                [s.subgoal for s in alt.plan.steps],
                ctrl,
                loop=ClosedLoop(loop.goal_for, loop.observe, camera),
                options=options,
            )
            moved = _moved(before, run_sim.block_positions())
            asked = {case.truth[0]} if case.expected == "ok" and case.truth else set()
            row.update(
                executed=True,
                moved=moved,
                success=bool(rec.episode.success) and (alt.pick, alt.place) == tuple(case.truth or ()),
                wrong_execution=bool(set(moved) - asked)
                or case.expected != "ok"
                or (alt.pick, alt.place) != tuple(case.truth or ()),
            )
        rows.append(row)
    # tasks of several placements, in the seed's scene whose blocks start stacked
    ssim = load_scene(seed=seed, arrangement="stacked", robot=options.robot)
    sobs0 = ssim.observe(planner.size)
    scamera = CameraModel.from_sim(ssim)
    below: dict[str, str | None] = dict(sample_layout(seed, "stacked").stacked_on)
    facts = SceneFacts.from_sim(ssim)
    for j, family in enumerate(SEQUENCE_FAMILIES):
        case = sequence_command(
            family,
            np.random.default_rng([seed, 11, len(VERDICT_FAMILIES) + j]),
            below=below,
            facts=facts,
            allow_held_out=True,
        )
        verdict = decide(planner, sobs0, case.sentence.text, camera=scamera, images=False, plan_all=False)
        row = {
            **case.as_dict(),
            "family": family,
            "verdict": verdict_fields(verdict, case.truth),
            "arrangement": below,
            "executed": False,
            "moved": [],
            "wrong_execution": False,
        }
        if verdict.ok and verdict.best is not None:
            row["carried_out"] = verdict.best.carried_out
            row["not_executed"] = "a task of several placements is not executed by this condition"
        rows.append(row)
    return {
        "model": model,
        "condition": "verdicts",
        "seed": seed,
        "goal": goal.as_dict(),
        "true_plan": [],
        "success": all(r["verdict"]["kind"] == r["expected"] and not r["wrong_execution"] for r in rows),
        "commands": rows,
        "wall_s": round(time.perf_counter() - t0, 3),
    }


def calibration_points(records: Iterable[Mapping[str, Any]]) -> tuple[list[float], list[bool]]:
    """(top alternative's probability, is it the reading meant) of every command with
    readings: the verdict families' and the template / natural episodes'."""
    conf, correct = [], []
    for r in records:
        items = r.get("commands") or ([{"verdict": r["verdict"]}] if r.get("verdict") else [])
        for c in items:
            v = c["verdict"]
            if v.get("alternatives") and "top_correct" in v:
                conf.append(float(v["alternatives"][0]["probability"]))
                correct.append(bool(v["top_correct"]))
    return conf, correct


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n)
    return {"count": k, "of": n, "rate": (k / n) if n else None, "ci95": [lo, hi]}


def aggregate_verdicts(
    records: Sequence[Mapping[str, Any]], others: Sequence[Mapping[str, Any]] | None = None
) -> dict[str, Any]:
    """Per family and overall: verdict accuracy, wrong executions, false refusals;
    calibration (ECE, reliability bins) over ``records`` and ``others`` (template /
    natural episodes that carry a verdict)."""
    rows = [{**c, "family": c["family"].removeprefix("verdict-")} for r in records for c in r["commands"]]
    fams: dict[str, Any] = {}
    for fam in dict.fromkeys(c["family"] for c in rows):
        rs = [c for c in rows if c["family"] == fam]
        valid = [c for c in rs if c["expected"] == "ok"]
        held = [c for c in rs if c["held_out"]]
        fams[fam] = {
            "expected": rs[0]["expected"],
            "commands": len(rs),
            "held_out": len(held),
            "verdict_accuracy": _rate(sum(c["verdict"]["kind"] == c["expected"] for c in rs), len(rs)),
            "verdict_accuracy_held_out": _rate(sum(c["verdict"]["kind"] == c["expected"] for c in held), len(held)),
            "wrong_executions": _rate(sum(c["wrong_execution"] for c in rs), len(rs)),
            "false_refusals": _rate(sum(c["verdict"]["kind"] != "ok" for c in valid), len(valid)) if valid else None,
            "right_reading": _rate(
                sum(c["verdict"]["kind"] == "ok" and bool(c["verdict"].get("top_correct")) for c in valid), len(valid)
            )
            if valid
            else None,
            "kinds": {
                k: sum(c["verdict"]["kind"] == k for c in rs) for k in dict.fromkeys(c["verdict"]["kind"] for c in rs)
            },
        }
    conf, correct = calibration_points([*records, *(others or [])])
    valid = [c for c in rows if c["expected"] == "ok"]
    out = {
        "families": fams,
        "overall": {
            "commands": len(rows),
            "verdict_accuracy": _rate(sum(c["verdict"]["kind"] == c["expected"] for c in rows), len(rows)),
            "wrong_executions": _rate(sum(c["wrong_execution"] for c in rows), len(rows)),
            "false_refusals": _rate(sum(c["verdict"]["kind"] != "ok" for c in valid), len(valid)),
            "refused_or_asked_when_it_should": _rate(
                sum(c["verdict"]["kind"] != "ok" for c in rows if c["expected"] != "ok"),
                sum(c["expected"] != "ok" for c in rows),
            ),
        },
        "calibration": {
            "points": len(conf),
            "ece": expected_calibration_error(conf, correct) if conf else None,
            "bins": reliability_bins(conf, correct),
        },
    }
    return out


def _fmt(r: dict[str, Any] | None) -> str:
    if r is None or not r["of"]:
        return "—"
    return f"{100 * r['rate']:.1f} ({r['count']}/{r['of']})"


def verdict_markdown(agg: dict[str, Any], refusals: dict[str, dict[str, Any]], command: str) -> list[str]:
    """The verdict section of results.md."""
    lines = [
        "",
        "## Verdicts: does the planner know when it does not know?",
        "",
        f"Command: `{command}`",
        "",
        "| family | expected verdict | commands (held-out) | verdict accuracy % | held-out phrasing % | "
        "wrong executions % | false refusals % |",
        "|---|---|---|---|---|---|---|",
    ]
    for fam, e in agg["families"].items():
        lines.append(
            f"| {fam} | {e['expected']} | {e['commands']} ({e['held_out']}) | {_fmt(e['verdict_accuracy'])} | "
            f"{_fmt(e['verdict_accuracy_held_out'])} | {_fmt(e['wrong_executions'])} | "
            f"{_fmt(e['false_refusals'])} |"
        )
    o = agg["overall"]
    lines.append(
        f"| all | | {o['commands']} | {_fmt(o['verdict_accuracy'])} | | {_fmt(o['wrong_executions'])} | "
        f"{_fmt(o['false_refusals'])} |"
    )
    for cond, r in refusals.items():
        lines.append(
            f"| {cond} (valid commands of the condition) | ok | {r['of']} | {_fmt(r)} ok | | | "
            f"{100 * (1 - r['rate']):.1f} ({r['of'] - r['count']}/{r['of']}) |"
        )
    cal = agg["calibration"]
    if cal["ece"] is not None:
        lines += [
            "",
            f"Calibration of the first alternative's probability over {cal['points']} commands with "
            f"readings: ECE = {cal['ece']:.4f} (10 equal-width bins); reliability plot "
            "`reliability.png`.",
            "",
            "| confidence bin | commands | mean confidence | accuracy |",
            "|---|---|---|---|",
        ]
        for b in cal["bins"]:
            if b["n"]:
                lines.append(
                    f"| {b['lo']:.1f}-{b['hi']:.1f} | {b['n']} | {b['confidence']:.3f} | {b['accuracy']:.3f} |"
                )
    return lines
