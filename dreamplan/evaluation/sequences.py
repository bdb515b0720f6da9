"""The sequence conditions of ``dreamplan eval``: tasks of 1 to 3 placements.

Conditions (``--condition sequences`` runs them all; none is part of ``all``):

``sequence:K:FAMILY`` (K = 1, 2, 3; FAMILY one of :data:`PLAN_SOURCES`)
    Scene seed s starts flat (``arrangement="flat"``); the task is
    ``random_task(default_rng([s, 7]), K)`` (from a flat scene K = 3 is always a
    four-block tower). ``oracle``: the expert's true goals, each placement's computed
    from the block poses when that placement starts; ``gt-action``: the task's true
    subgoals, the actor predicts each goal; ``template`` / ``natural``: the instruction
    from :mod:`dreamplan.language.sequences` (one placement: from
    :mod:`dreamplan.language.generator`; natural with held-out phrasing allowed), drawn
    from ``default_rng([s, 5])``, judged by the verdict
    (:func:`dreamplan.planner.verdict.decide`) as the single-placement conditions are.
``stacked``
    "put X on Y" where Y tops a tower of two blocks at the start: the seeds from
    ``--seed-start`` on whose stacked layout (:func:`dreamplan.sim.scene.sample_layout`)
    holds a tower of two (about two seeds in three; seeds with a tower of three are
    passed over), X one of the two free blocks (``default_rng([s, 7])``), a templated
    instruction.

A model condition executes only what the verdict says and only when it says the task:
a verdict that is not ``ok`` is a refusal (``outcome`` ``refused``), an ``ok`` verdict
whose reading is not the task's placements in order is ``wrong reading``, a plan whose
placements are not the task's is ``wrong plan`` when nothing of it can start (one
placement, or not even the first placement planned right on its own); each is a
failure of class "wrong subgoal or object" and nothing moves. A task of several
placements whose plan carries out only its first placements runs them and plans each
later one when it starts, as ``dreamplan run`` does
(:func:`dreamplan.execution.sequence.plan_to_start`); ``planned_when_they_start``
counts those placements in the episode's record, ``plan`` is the plan that ran (each
placement's first attempt) and ``imagined_plan`` the one imagined. Otherwise the plan runs placement by placement
(:func:`dreamplan.execution.sequence.execute_task`, open loop unless ``--recovery``).

Success (whole task): at the end every block the task moved stands within 1.5 cm (xy)
and 0.5 cm (z) of the top of the block it should stand on
(:func:`dreamplan.tasks.task_errors`), and a tower the scene started with that the task
did not take apart still stands (a tower that falls is a failure). Per placement "in
order": the placement criterion right after its release with the earlier placements
still holding; ``placements_in_a_row`` counts them from the first (CALVIN-style).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dreamplan.control.expert import expert_plan
from dreamplan.errors import DreamplanError
from dreamplan.evaluation.conditions import (
    PLAN_SOURCES,
    REGISTRY,
    STACKED,
    TASK_STREAM,
    SequenceCondition,
    stacked_task,
)
from dreamplan.evaluation.metrics import (
    FAILURE_CLASSES,
    classify_failure,
    in_order_rates,
    placements_in_a_row,
    step_truth,
    wilson_interval,
)
from dreamplan.evaluation.records import EvalRecord, MonitorRecord, add_monitor_checks, placement_record, step_record
from dreamplan.evaluation.verdicts import verdict_fields
from dreamplan.execution.episode import StepOutcome
from dreamplan.execution.filming import EpisodeFilm
from dreamplan.execution.options import RunHooks, RunOptions
from dreamplan.execution.recovery import ClosedLoop, PlannerLoop
from dreamplan.execution.sequence import TaskStart, execute_task, expert_loop, own_plan, plan_to_start, runs_as_imagined
from dreamplan.language.generator import SceneFacts, Sentence, natural, templated
from dreamplan.language.sequences import natural_sequence, templated_sequence
from dreamplan.language.reference import canonical_instruction
from dreamplan.pictures.images import BLANK_GREY, grid_sheet, save_png
from dreamplan.pictures.plots import bar_chart, line_chart
from dreamplan.planner.planner import Planner
from dreamplan.planner.verdict import Alternative, decide
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.faults import FaultInjector
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import (
    MAX_PLACEMENTS,
    SUCCESS_XY_M,
    SUCCESS_Z_M,
    Goal,
    Task,
    is_success,
    placement_error,
    random_task,
    task_errors,
    task_plan,
    true_plan,
)

__all__ = [
    "INSTRUCTION_STREAM",
    "OUTCOMES",
    "sequence_condition",
    "sequence_task",
    "sequence_instruction",
    "evaluate_sequence_episode",
    "classify_sequence_failure",
    "aggregate_sequence",
    "sequence_markdown",
    "sequence_plot",
    "sequence_strip",
]

INSTRUCTION_STREAM = 5  #: the instruction of a scene seed s comes from default_rng([s, INSTRUCTION_STREAM])
#: what became of an episode's instruction: executed, or why nothing moved
OUTCOMES = ("executed", "refused", "wrong reading", "wrong plan")


def sequence_condition(name: str) -> SequenceCondition:
    """The registered sequence condition ``name`` (``sequence:K:SOURCE`` or ``stacked``);
    raises DreamplanError for any other name."""
    found = REGISTRY.get(name)
    if not isinstance(found, SequenceCondition):
        raise DreamplanError(
            f"{name!r} is not a sequence condition: use sequence:K:FAMILY with K from 1 to "
            f"{MAX_PLACEMENTS} and FAMILY one of {', '.join(PLAN_SOURCES)}, or {STACKED}"
        )
    return found


def sequence_task(condition: str, seed: int) -> tuple[Task, dict[str, str], str]:
    """(task, the tower at the start {block: block under it}, arrangement) of an episode
    of ``condition`` on scene ``seed``."""
    cond = sequence_condition(condition)
    k, arrangement = cond.k, cond.arrangement
    if cond.arrangement == "stacked":
        found = stacked_task(seed)
        if found is None:
            raise DreamplanError(
                f"scene seed {seed} starts with a tower of three, not two: the {STACKED} "
                "condition runs on the seeds its Condition.seeds gives"
            )
        return found[0], found[1], arrangement

    return random_task(np.random.default_rng([seed, TASK_STREAM]), k), {}, arrangement


def sequence_instruction(
    task: Task, family: str, seed: int, facts: SceneFacts | None = None, stacked_on: dict[str, str] | None = None
) -> Sentence:
    """The instruction (a :class:`~dreamplan.language.generator.Sentence`) of ``task`` in
    ``family`` (``template`` or ``natural``; natural may use held-out phrasing), drawn
    from ``default_rng([seed, INSTRUCTION_STREAM])``; ``facts``: the scene's
    :class:`~dreamplan.language.generator.SceneFacts` (references by property)."""
    rng = np.random.default_rng([seed, INSTRUCTION_STREAM])
    if family == "template":
        return templated(task.first, rng) if len(task) == 1 else templated_sequence(task, rng, stacked_on or None)
    if family == "natural":
        if len(task) == 1:
            return natural(task.first, rng, facts, allow_held_out=True)
        return natural_sequence(task, rng, facts, allow_held_out=True, stacked_on=stacked_on or None)
    raise DreamplanError(f"family {family!r} has no instruction (template or natural)")


def _pairs(task: Task) -> tuple[tuple[str, str], ...]:
    return tuple((g.pick, g.place) for g in task.placements)


def _reading(alt: Alternative) -> tuple[tuple[str, str], ...]:
    """The placements (pick, place) a verdict's alternative reads, in order."""
    return tuple((str(p), str(q)) for p, q in alt.placements)


def _said(pairs: Iterable[tuple[str, str]]) -> str:
    return ", then ".join(f"{p} on {q}" for p, q in pairs) or "nothing"


def evaluate_sequence_episode(
    model: str | None,
    condition: str,
    seed: int,
    planner: Planner | None = None,
    *,
    options: RunOptions = RunOptions(replan=False),
    gallery_dir: str | None = None,
    videos: bool = False,
) -> EvalRecord:
    """The record of one episode of a sequence condition on scene ``seed`` (see the module
    docstring); ``planner``: the loaded ``model`` (None for ``sequence:K:oracle``). With
    ``gallery_dir`` a failed episode leaves a strip there (:func:`sequence_strip`), with
    ``videos`` also a GIF; ``options.faults`` are injected into the first placement;
    with ``options.replan`` a failed step is re-planned (not for the oracle); the
    controller, its options and time limit come from ``options`` too. Times in
    seconds, errors in cm, latencies in ms."""
    t0 = time.perf_counter()
    faults, recovery = options.faults, options.replan
    cond = sequence_condition(condition)
    family, arrangement = cond.source, cond.arrangement
    task, stacked_on, _ = sequence_task(condition, seed)
    sim = load_scene(seed=seed, arrangement=arrangement, robot=options.robot)
    truth = task_plan(task)
    first_truth = expert_plan(task.first, sim.block_poses())
    ctrl = options.create_controller()
    camera = CameraModel.from_sim(sim)
    injector = FaultInjector(faults, task.first, seed) if faults else None
    rec: EvalRecord = {
        "model": None if family == "oracle" else model,
        "condition": condition,
        "seed": seed,
        "goal": task.first.as_dict(),
        "task": task.as_dict()["placements"],
        "k": len(task),
        "family": family,
        "arrangement": arrangement,
        "stacked_on": dict(stacked_on),
        "true_plan": [s.as_dict() for s in truth],
        "success": False,  # until the episode ends well
        "wall_s": 0.0,  # set when it ends
        "fault_names": list(faults),
        "recovery": bool(recovery),
    }
    gallery = gallery_dir is not None
    views: list[np.ndarray] = [sim.observe().rgb] if gallery else []
    imagined: list[np.ndarray | None] = []

    def not_executed(outcome: str, why: str) -> EvalRecord:
        rec.update(
            {
                "outcome": outcome,
                "refused": why,
                "success": False,
                "steps": [],
                "placements_in_a_row": 0,
                "placements": [
                    {"pick": g.pick, "place": g.place, "done_in_order": False, "xy_cm": None, "z_cm": None}
                    for g in task.placements
                ],
                "failure": "wrong subgoal or object",
                "wall_s": round(time.perf_counter() - t0, 3),
            }
        )
        rec.setdefault("plan", None)
        if gallery:
            rec["gallery"] = sequence_strip(rec, views, imagined, Path(str(gallery_dir)))
        return rec

    plan_missing = False  # later placements planned when they start (execute_task)
    if family == "oracle":
        plan = list(truth)
        # the expert's goals from the blocks where each placement finds them
        loop_for = expert_loop(sim, lambda: sim.observe(), camera, injector)
    else:
        if planner is None:
            raise DreamplanError(f"condition {condition} needs a model")
        obs0 = sim.observe(planner.size)
        planned_from = None
        if family == "gt-action":
            plan = list(truth)
        else:
            sentence = sequence_instruction(task, family, seed, SceneFacts.from_sim(sim), stacked_on)
            rec["instruction"] = sentence.as_dict()
            try:
                verdict = decide(planner, obs0, sentence.text, camera=camera, images=gallery, plan_all=False)
            except DreamplanError as exc:  # an instruction the runtime refuses: a refusal
                return not_executed("refused", str(exc))
            best = verdict.best
            reading = _reading(best) if best is not None else ()
            rec["verdict"] = {
                **verdict_fields(verdict, None),
                "reading": [list(p) for p in reading],
                "top_correct": reading == _pairs(task),
            }
            rec["verdict_latency_ms"] = round(verdict.latency_s * 1000, 3)
            if best is not None and best.plan is not None:
                imag = best.plan
                rec["plan"] = [s.subgoal.as_dict() for s in imag.steps]
                rec["plan_latency_ms"] = round(imag.latency_s * 1000, 3)
                if gallery and imag.steps and imag.steps[0].rgb is not None:
                    imagined = [s.rgb for s in imag.steps]
            if not verdict.ok or best is None or best.plan is None:
                return not_executed("refused", f"verdict {verdict.kind}: {verdict.reason}")
            if reading != _pairs(task):
                return not_executed(
                    "wrong reading", f"the verdict reads '{_said(reading)}', the task is '{_said(_pairs(task))}'"
                )
            plan = [s.subgoal for s in best.plan.steps]
            if not runs_as_imagined(task, plan):
                # steps after the last release, or placements not the task's: a task of several
                # placements starts with what it can and plans the rest when each starts, as run does
                part = plan_to_start(task, plan, lambda: own_plan(planner, obs0, task.first)) if len(task) > 1 else None
                if part is None:
                    return not_executed(
                        "wrong plan",
                        f"the imagined plan puts {_said(best.plan.placements())}, the task is '{_said(_pairs(task))}'",
                    )
                plan, plan_missing = part, True
                rec["imagined_plan"] = [s.subgoal.as_dict() for s in best.plan.steps]
                rec["planned_when_they_start"] = len(task) - sum(sg.verb == "release" for sg in part)
            planned_from = best.instruction

        def loop_for(g: Goal, j: int) -> ClosedLoop:
            said = planned_from if len(task) == 1 else canonical_instruction(g.pick, g.place)
            part = PlannerLoop(
                planner,
                sim,
                None if family == "gt-action" else said,
                obs0,
                true_plan(g) if family == "gt-action" else None,
            )
            return ClosedLoop(part.goal_for, lambda: sim.observe(), camera, part.replan, injector, plan=part.replan)

    rec["plan"] = [s.as_dict() for s in plan]
    held: list[str | None] = []
    monitor_rows: list[MonitorRecord] = []
    film = None
    if videos and gallery:
        film = EpisodeFilm(sim, list(plan))

    def on_step(i: int, outcome: StepOutcome) -> None:
        held.append(sim.held_block())
        monitor_rows.append({"verb": outcome.subgoal.verb, "truth": step_truth(sim, outcome.subgoal)})
        if gallery:
            views.append(sim.observe().rgb)
        if film is not None:
            film.subgoals[i : i + 1] = [outcome.subgoal]
            film.step_done(i, outcome)

    recovered = execute_task(
        sim,
        task,
        plan,
        ctrl,
        loop_for=loop_for,
        options=options,
        hooks=RunHooks(on_step=on_step),
        start=TaskStart([s.goal for s in first_truth], plan_missing),
    )
    ep = recovered.episode
    if plan_missing:  # the plan that ran: each placement's first attempt (late ones planned as they started)
        rec["plan"] = [sg.as_dict() for a in recovered.attempts if a.number == 1 for sg in a.subgoals]
    add_monitor_checks(monitor_rows, recovered.step_checks())
    steps = [step_record(st.as_dict()) for st in ep.steps]
    final = {c: np.asarray(p) for c, p in ep.blocks_final.items()}
    moved = {g.pick for g in task.placements}
    kept = {b: a for b, a in stacked_on.items() if b not in moved}  # the start tower, where the task leaves it
    tower_kept = all(is_success(*placement_error(Goal(b, a), final)) for b, a in kept.items())
    per_placement = [[len(a.episode.steps) for a in recovered.attempts if a.episode.goal == g] for g in task.placements]
    rec.update(
        {
            "outcome": "executed",
            "steps": steps,
            "skipped": ep.skipped_dicts(),
            "controller_error": recovered.controller_error,
            "held_after_step": held,
            "monitor": monitor_rows,
            "attempts": len(recovered.attempts),
            "placement_attempts": [p for p in per_placement if p],
            "faults": list(recovered.faults),
            "stopped": recovered.stopped,
            "placements": [placement_record(p) for p in ep.placements],
            "placements_in_a_row": placements_in_a_row(ep.placements),
            "final_errors_cm": {
                c: {"xy": round(e[0] * 100, 4), "z": round(e[1] * 100, 4)} for c, e in task_errors(task, final).items()
            },
            "placement_error_cm": {"xy": round(ep.placement_xy_m * 100, 4), "z": round(ep.placement_z_m * 100, 4)},
            "success": bool(ep.success and tower_kept),
            "wall_s": round(time.perf_counter() - t0, 3),
        }
    )
    if kept:
        rec["start_tower_kept"] = bool(tower_kept)
    if not rec["success"]:
        rec["failure"] = classify_sequence_failure(rec)
        if gallery:
            rec["gallery"] = sequence_strip(rec, views, imagined, Path(str(gallery_dir)))
            if film is not None:
                rec["video"] = str(film.finish(Path(str(gallery_dir)) / f"{_stem(rec)}.gif", ep))
    if film is not None:
        film.detach()
    return rec


def classify_sequence_failure(rec: Mapping[str, Any]) -> str:
    """Why a failed sequence episode failed (one of FAILURE_CLASSES), from its record.

    An instruction that was not executed (refused, wrong reading, wrong plan) or a plan
    other than the task's true plan: "wrong subgoal or object". Otherwise the first
    placement not done in order is judged as a single placement is
    (:func:`~dreamplan.evaluation.metrics.classify_failure` on its last attempt's steps
    and its own error at the end); a placement whose own block ends where it should
    (within the criterion) and whose steps all went through, while an earlier placement
    or the tower the scene started with no longer holds, is "stack disturbed"."""
    if rec.get("success"):
        raise ValueError("classify_sequence_failure needs a failed episode")
    if rec.get("outcome", "executed") != "executed":
        return "wrong subgoal or object"
    if rec.get("plan") is not None and rec.get("true_plan") is not None and rec["plan"] != rec["true_plan"]:
        return "wrong subgoal or object"
    placements = rec.get("placements") or []
    counts = rec.get("placement_attempts") or []
    j = next((n for n, p in enumerate(placements) if not p.get("done_in_order")), None)
    if j is None:  # every placement held right after it: the start tower fell, or one came undone at the end
        return "stack disturbed"
    if j >= len(counts) or not counts[j]:
        return "other"
    end = sum(sum(c) for c in counts[: j + 1])
    start = end - counts[j][-1]
    p = placements[j]
    sub: dict[str, Any] = {
        "success": False,
        "goal": {"pick": p["pick"], "place": p["place"]},
        "steps": (rec.get("steps") or [])[start:end],
        "held_after_step": (rec.get("held_after_step") or [])[start:end],
        "placement_error_cm": {"xy": p.get("xy_cm") or 0.0, "z": p.get("z_cm") or 0.0},
    }
    cls = classify_failure(sub)
    own_ok = p.get("xy_cm") is not None and p["xy_cm"] <= SUCCESS_XY_M * 100 and p["z_cm"] <= SUCCESS_Z_M * 100
    if cls == "other" and own_ok and all(s.get("ok", True) for s in sub["steps"]):
        return "stack disturbed"
    return cls


def aggregate_sequence(rs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The figures of one sequence condition (one model) over its records ``rs``:
    whole-task success with its 95 % Wilson interval, per placement n the share that
    completed placements 1..n in order (with intervals), the mean number of placements
    completed in a row and its distribution, what became of the instructions, failure
    classes, the per-step error [cm] (``error_cm`` for the oracle, else the actor's goal
    against the true one, known for the first placement only), the worst final
    placement error of the executed episodes (median, cm), latencies [ms] and wall time
    [s]. Fractions, not percent."""
    if not rs:
        raise ValueError("aggregate_sequence needs at least one record")
    c = rs[0]["condition"]
    cond = sequence_condition(c)
    k, family = cond.k, cond.source
    n, ok = len(rs), sum(bool(r["success"]) for r in rs)
    lo, hi = wilson_interval(ok, n)
    row = [int(r.get("placements_in_a_row", placements_in_a_row(r.get("placements") or []))) for r in rs]
    field = "error_cm" if family == "oracle" else "goal_error_cm"
    width = max([k * 5] + [len(r.get("steps") or []) for r in rs])
    errs = [
        [r["steps"][i][field] for r in rs if len(r.get("steps") or []) > i and field in r["steps"][i]]
        for i in range(width)
    ]
    executed = [r for r in rs if r.get("outcome", "executed") == "executed"]
    worst = [
        (r["placement_error_cm"]["xy"], r["placement_error_cm"]["z"]) for r in executed if r.get("placement_error_cm")
    ]
    entry: dict[str, Any] = {
        "condition": c,
        "model": rs[0]["model"],
        "episodes": n,
        "successes": ok,
        "success_rate": ok / n,
        "ci95": [lo, hi],
        "seeds": [min(r["seed"] for r in rs), max(r["seed"] for r in rs)],
        "sequence": {
            "placements": k,
            "family": family,
            "arrangement": cond.arrangement,
            "in_order": in_order_rates([r.get("placements") or [] for r in rs], k),
            "in_a_row_mean": round(float(np.mean(row)), 4),
            "in_a_row_counts": [sum(x == m for x in row) for m in range(k + 1)],
            "outcomes": {o: sum(r.get("outcome", "executed") == o for r in rs) for o in OUTCOMES},
            "final_error_cm_median": None
            if not worst
            else {
                "xy": round(float(np.median([w[0] for w in worst])), 4),
                "z": round(float(np.median([w[1] for w in worst])), 4),
            },
        },
        "step_error_cm": [round(float(np.mean(e)), 4) if e else None for e in errs],
        "failures": {f: sum(r.get("failure") == f for r in rs) for f in FAILURE_CLASSES},
        "median_wall_s": float(np.median([r["wall_s"] for r in rs])),
    }
    if cond.arrangement == "stacked":
        entry["sequence"]["start_tower_fell"] = sum(r.get("start_tower_kept") is False for r in rs)
    for name in ("plan_latency_ms", "verdict_latency_ms"):
        lat = [r[name] for r in rs if name in r]
        if lat:
            entry[f"{name}_median"] = float(np.median(lat))
    judged = [r for r in rs if r.get("verdict")]
    if judged:
        okd = sum(r["verdict"]["kind"] == "ok" for r in judged)
        entry["verdict_ok"] = {
            "count": okd,
            "of": len(judged),
            "rate": okd / len(judged),
            "ci95": list(wilson_interval(okd, len(judged))),
        }
    if family == "natural":
        for name, group in (
            ("held_out", [r for r in rs if r.get("instruction", {}).get("held_out")]),
            ("seen_phrasing", [r for r in rs if r.get("instruction") and not r["instruction"].get("held_out")]),
        ):
            m = sum(bool(r["success"]) for r in group)
            entry["sequence"][name] = {
                "episodes": len(group),
                "successes": m,
                "ci95": list(wilson_interval(m, len(group))),
            }
    return entry


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f}"


def sequence_markdown(res: dict[str, dict[str, Any]]) -> list[str]:
    """The "Sequences" section of results.md (lines) from the aggregates of the sequence
    conditions {key: entry}."""
    if not res:
        return []
    lines = [
        "",
        "## Sequences: tasks of 1 to 3 placements",
        "",
        "Success: at the end every moved block within 1.5 cm (xy) and 0.5 cm (z) of the top of the block it "
        "should stand on, and a tower the scene started with still standing. In order: placement n's "
        "criterion right after its release with the earlier placements still holding. `stacked`: X on Y, "
        "Y the top of a tower of two at the start"
        + next(
            (
                f" (the scene seeds with a tower of two from {e['seeds'][0]} to {e['seeds'][1]})"
                for e in res.values()
                if e["condition"] == STACKED and e.get("seeds")
            ),
            "",
        )
        + ".",
        "",
        "| condition | model | episodes | task success % (95 % CI) | placement 1 in order % | placement 2 % | "
        "placement 3 % | placements in a row (mean) | refused | wrong reading / plan | plan latency ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in res.values():
        s = e["sequence"]
        lo, hi = e["ci95"]
        in_order = [f"{_pct(p['rate'])} ({_pct(p['ci95'][0])}-{_pct(p['ci95'][1])})" for p in s["in_order"]]
        in_order += ["—"] * (MAX_PLACEMENTS - len(in_order))
        o = s["outcomes"]
        lat = e.get("plan_latency_ms_median")
        lines.append(
            f"| {e['condition']} | {Path(str(e['model'])).name if e['model'] else '—'} | {e['episodes']} | "
            f"{_pct(e['success_rate'])} ({_pct(lo)}-{_pct(hi)}), {e['successes']}/{e['episodes']} | "
            + " | ".join(in_order)
            + f" | {s['in_a_row_mean']:.2f} | {o['refused']} | "
            f"{o['wrong reading']} / {o['wrong plan']} | {'—' if lat is None else f'{lat:.1f}'} |"
        )
    lines += [
        "",
        "| condition | model | " + " | ".join(FAILURE_CLASSES) + " |",
        "|---|---|" + "---|" * len(FAILURE_CLASSES),
    ]
    for e in res.values():
        lines.append(
            f"| {e['condition']} | {Path(str(e['model'])).name if e['model'] else '—'} | "
            + " | ".join(str(e["failures"][f]) for f in FAILURE_CLASSES)
            + " |"
        )
    nat = [e for e in res.values() if "held_out" in e["sequence"]]
    if nat:
        lines += ["", "| condition | model | phrasing | episodes | task success % (95 % CI) |", "|---|---|---|---|---|"]
        for e in nat:
            for name in ("held_out", "seen_phrasing"):
                g = e["sequence"][name]
                if g["episodes"]:
                    lines.append(
                        f"| {e['condition']} | {Path(str(e['model'])).name} | {name.replace('_', ' ')} | "
                        f"{g['episodes']} | {_pct(g['successes'] / g['episodes'])} "
                        f"({_pct(g['ci95'][0])}-{_pct(g['ci95'][1])}) |"
                    )
    lines += [
        "",
        "Plot: `sequences.png` (task success by number of placements, and placements done in order); "
        "failure galleries: `gallery_*.png` (one row of imagined steps and one of real ones per placement).",
    ]
    return lines


def sequence_plot(res: dict[str, dict[str, Any]], out: Path) -> Path | None:
    """``sequences.png``: task success % with 95 % intervals per number of placements
    (groups K=1..3 and ``stacked``, one series per family and model), above the share
    completing placements 1..n in order (one line per K >= 2, family and model);
    returns its path (None without sequence results)."""
    if not res:
        return None
    models = list(dict.fromkeys(e["model"] for e in res.values() if e["model"]))

    def label(e: dict[str, Any]) -> str:
        fam = e["sequence"]["family"] if e["condition"] != STACKED else "template"
        return fam if e["model"] is None or len(models) <= 1 else f"{Path(str(e['model'])).name} {fam}"

    groups = [
        f"K={k}"
        for k in range(1, MAX_PLACEMENTS + 1)
        if any(e["sequence"]["placements"] == k and e["condition"] != STACKED for e in res.values())
    ]
    if any(e["condition"] == STACKED for e in res.values()):
        groups.append(STACKED)
    series: dict[str, list[float | None]] = {}
    errors: dict[str, list[tuple[float, float] | None]] = {}
    for e in res.values():
        g = STACKED if e["condition"] == STACKED else f"K={e['sequence']['placements']}"
        name = label(e)
        series.setdefault(name, [None] * len(groups))[groups.index(g)] = 100 * e["success_rate"]
        errors.setdefault(name, [None] * len(groups))[groups.index(g)] = (100 * e["ci95"][0], 100 * e["ci95"][1])
    bars = bar_chart(groups, series, errors, "task success by number of placements (95 % CI)")
    lines = {
        f"K={e['sequence']['placements']} {label(e)}": [100 * p["rate"] for p in e["sequence"]["in_order"]]
        + [None] * (MAX_PLACEMENTS - len(e["sequence"]["in_order"]))
        for e in res.values()
        if e["sequence"]["placements"] >= 2
    }
    pics = [bars]
    if lines:
        pics.append(
            line_chart(list(range(1, MAX_PLACEMENTS + 1)), lines, "placements 1..n done in order", "placement n")
        )
    w = max(p.shape[1] for p in pics)
    sheet = np.concatenate([np.pad(p, ((0, 0), (0, w - p.shape[1]), (0, 0)), constant_values=255) for p in pics], 0)
    return save_png(Path(out) / "sequences.png", sheet)


def _stem(rec: Mapping[str, Any]) -> str:
    return f"{rec['condition'].replace(':', '-')}_{rec['seed']}_{Path(str(rec['model'])).name}"


def sequence_strip(
    rec: Mapping[str, Any], views: list[np.ndarray], imagined: Sequence[np.ndarray | None], root: Path
) -> str:
    """A failed sequence episode as one PNG under ``root``; returns its path. Titled with
    the instruction and what went wrong; per placement a row of the steps the model
    imagined for it (``imagined``: one image per plan step; none for the oracle and
    gt-action, whose rows are left out) and a row of what really happened after each
    executed step (``views``: the start, then one observation per executed step, in
    order), the start first; rows hold at most five steps."""
    root.mkdir(parents=True, exist_ok=True)
    side = views[0].shape[0] if views else 96
    blank = np.full((side, side, 3), BLANK_GREY, np.uint8)

    def fit(im: np.ndarray) -> np.ndarray:
        f = max(1, side // im.shape[0])
        return np.kron(np.asarray(im, np.uint8), np.ones((f, f, 1), np.uint8))[:side, :side]

    def imagined_at(i: int) -> np.ndarray:
        im = imagined[i] if i < len(imagined) else None
        return blank if im is None else fit(im)

    plan = rec.get("plan") or rec["true_plan"]
    segs: list[list[int]] = [[]]  # the plan's step indices per placement (cut after each release)
    for i, d in enumerate(plan):
        segs[-1].append(i)
        if d["verb"] == "release":
            segs.append([])
    segs = [x for x in segs if x] or [[]]
    counts = rec.get("placement_attempts") or []
    steps = rec.get("steps") or []
    start = (views[0] if views else blank, "real: start")

    def after(s: int) -> tuple[np.ndarray, str]:
        st = steps[s] if s < len(steps) else {}
        what = f": {st['verb']} {st['to_obj']}" if st else ""
        return views[1 + s], f"real after {s + 1}{what}" + ("\nFAILED" if st and not st.get("ok", True) else "")

    rows: list[list[tuple[np.ndarray, str]]] = []
    done = 0  # executed steps shown so far
    for j in range(max(len(segs), len(rec["task"]))):
        g = rec["task"][j] if j < len(rec["task"]) else None
        what = f"placement {j + 1}:\n{g['pick']} on {g['place']}" if g else ""
        idx = segs[j] if j < len(segs) else []
        if imagined:  # a row of what the model imagined for this placement
            for c in range(0, max(1, len(idx)), 5):
                lead = start if j == 0 and c == 0 else (blank, "")
                rows.append(
                    [lead]
                    + [
                        (imagined_at(i), f"imagined {i + 1}\n{plan[i]['verb']} {plan[i]['to_obj']}")
                        for i in idx[c : c + 5]
                    ]
                )
        n = sum(counts[j]) if j < len(counts) else 0
        real = [after(s) for s in range(done, done + n) if 1 + s < len(views)]
        done += n
        for c in range(0, max(1, len(real)), 5):
            lead = (
                (start[0], f"real: start\n{what.replace(chr(10), ' ')}")
                if j == 0 and c == 0 and not imagined
                else (blank, what if c == 0 else "")
            )
            rows.append([lead] + real[c : c + 5])
    message = next((st["message"] for st in rec.get("steps", []) if st.get("message")), rec.get("refused", ""))
    said = f' "{rec["instruction"]["text"]}"' if rec.get("instruction") else ""
    task = ", then ".join(f"{g['pick']} on {g['place']}" for g in rec["task"])
    title = (
        f"{rec['condition']}, seed {rec['seed']} (task: {task}):{said} -- {rec.get('failure', 'failed')}, "
        f"{rec.get('placements_in_a_row', 0)} of {len(rec['task'])} placements in a row"
        + (f": {message}" if message else "")
    )
    path = root / f"{_stem(rec)}.png"
    save_png(path, grid_sheet(rows, scale=2, title=title))
    return str(path)
