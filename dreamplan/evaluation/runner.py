"""``dreamplan eval``: the published conditions on held-out seeds, resumable, in parallel.

Conditions (after the paper):

- ``oracle``: the true end-effector goals are executed;
- ``gt-action``: the true subgoals, the actor predicts each goal;
- ``template`` / ``natural``: the plan comes from an instruction (a templated
  command, or a natural one that may use held-out phrasing), the actor predicts
  the goals. The instruction first gets its verdict
  (:func:`dreamplan.planner.verdict.decide`): one that is not ``ok`` is not executed
  and counts as a failure and a false refusal (these commands are all valid);
- ``verdicts`` (not part of ``all``): one command of every verdict family per seed,
  its verdict and, where it is ``ok``, its execution
  (:mod:`dreamplan.evaluation.verdicts`).

- ``appearance``: ``template`` and ``natural`` under held-out looks
  (:func:`dreamplan.sim.scene.held_out_look`), one condition per look family, inside
  the training envelope (values training never drew) and just outside it, named
  ``appearance:FAMILY:inside|outside:template|natural``. The first observation is also
  judged by :func:`dreamplan.perception.familiarity.scene_problems`; the episode is
  executed either way, and its record says whether the scene was called unfamiliar.
  Just outside, an episode counts as handled when it succeeded or was called
  unfamiliar; inside, an unfamiliar verdict is a false alarm.
- ``sequence:K:FAMILY`` (K = 1..3; FAMILY ``oracle``, ``gt-action``, ``template``,
  ``natural``) and ``stacked``: tasks of several placements, and one placement on a
  tower the scene starts with (:mod:`dreamplan.evaluation.sequences`); ``sequences``
  names them all, ``sequence:K`` those of K placements (not part of ``all``).

Episode (condition c, seed s): the scene of seed s, the goal
``random_goal(default_rng([s, 1]))``, the instruction from ``default_rng([s, 5])``.
The actor runs closed loop: before each step it sees the current observation. The
per-step error is the L2 distance [cm] between the executed goal and the true goal
(for ``oracle``: between the reached pose and the goal). Success is judged against
the goal the instruction meant.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypedDict

import numpy as np

import dreamplan
from dreamplan.backends import DEFAULT_BACKEND, DEFAULT_WORKERS, Backend, open_backend
from dreamplan.control.expert import expert_plan
from dreamplan.errors import DreamplanError
from dreamplan.evaluation.conditions import (
    APPEARANCE_CONDITIONS,
    CONDITIONS,
    EXTRA_CONDITIONS,
    GROUPS,
    SEQUENCE_CONDITIONS,
    Appearance,
    Condition,
    Prospection,
    Published,
    SequenceCondition,
    Verdicts,
    condition,
    expand_conditions,
    is_condition,
    model_free,
)
from dreamplan.evaluation.metrics import (
    FAILURE_CLASSES,
    classify_failure,
    horizon_accuracy,
    step_truth,
    wilson_interval,
)
from dreamplan.evaluation.prospection import (
    ProspectionProbe,
    aggregate_prospection,
    prospection_markdown,
    prospection_strip,
)
from dreamplan.evaluation.records import EvalRecord, MonitorRecord, add_monitor_checks, step_record
from dreamplan.evaluation.sequences import (
    INSTRUCTION_STREAM,
    aggregate_sequence,
    evaluate_sequence_episode,
    sequence_markdown,
    sequence_plot,
)
from dreamplan.evaluation.verdicts import aggregate_verdicts, evaluate_verdict_episode, verdict_fields, verdict_markdown
from dreamplan.execution.episode import StepOutcome
from dreamplan.execution.filming import EpisodeFilm
from dreamplan.execution.options import (
    DEFAULT_CONTROLLER,
    DEFAULT_EVAL_EPISODES,
    DEFAULT_STEP_TIMEOUT_S,
    RunHooks,
    RunOptions,
    check_step_timeout,
)
from dreamplan.execution.recovery import (
    ClosedLoop,
    PlacementStart,
    PlannerLoop,
    RecoveredEpisode,
    execute_with_recovery,
)
from dreamplan.execution.report import disturbed_blocks, pushed_blocks
from dreamplan.execution.sequence import runs_as_imagined
from dreamplan.io import atomic_write_bytes, atomic_write_text, open_append, write_json
from dreamplan.language.generator import SceneFacts, Sentence, natural, templated
from dreamplan.outdir import claim_out_dir, output_session
from dreamplan.perception.familiarity import scene_problems
from dreamplan.pictures.images import contact_sheet, save_png
from dreamplan.pictures.plots import bar_chart, line_chart, reliability_chart
from dreamplan.planner.model_dir import read_manifest_verified, write_manifest
from dreamplan.planner.planner import Planner
from dreamplan.planner.verdict import decide
from dreamplan.robots.registry import check_model_robot, resolve_robot
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.faults import FaultInjector, parse_faults
from dreamplan.sim.loader import load_scene
from dreamplan.sim.simulator import Sim
from dreamplan.tasks import EVAL_SEED_START, HORIZON, Goal, PoseGoal, Subgoal, Task, random_goal

__all__ = [
    "CONDITIONS",
    "EXTRA_CONDITIONS",
    "APPEARANCE_CONDITIONS",
    "SEQUENCE_CONDITIONS",
    "EVAL_FILES",
    "EvalConfig",
    "evaluate_episode",
    "run_eval",
    "record_in_manifest",
    "expand_conditions",
    "PUBLISHED",
]


class _Published(TypedDict):
    execution: dict[str, tuple[list[float], float]]  #: per condition: goal error per step [cm], success [%]
    subgoal_tuple_by_horizon: dict[str, list[float]]  #: per instruction source: tuple accuracy per horizon [%]


PUBLISHED: _Published = {  # the paper's figures, docs/method.md
    "execution": {
        "oracle": ([0.04, 0.03, 0.04, 0.04, 0.04], 98.4),
        "gt-action": ([0.32, 0.31, 0.48, 0.63, 0.63], 90.4),
        "template": ([0.32, 0.39, 0.47, 0.65, 0.65], 87.8),
        "natural": ([0.51, 1.23, 1.50, 2.39, 2.40], 77.1),
    },
    "subgoal_tuple_by_horizon": {
        "template": [82.9, 86.8, 92.5, 97.3, 100.0],
        "natural": [79.6, 83.8, 89.1, 93.7, 98.2],
    },
}
#: what ``run_eval`` writes into its directory (names or patterns of top-level entries)
EVAL_FILES = [
    "episodes.jsonl",
    "results.json",
    "results.md",
    "success.png",
    "accuracy_by_horizon.png",
    "reliability.png",
    "sequences.png",
    "gallery_*.png",
    "failures",
]


@dataclass(frozen=True)
class EvalConfig:
    """What an evaluation runs. controller_options: settings passed to the controller's
    constructor (``--controller-option``); step_timeout_s: wall-time limit of one
    controller step [s]."""

    models: tuple[str, ...]
    conditions: tuple[str, ...]
    episodes: int = DEFAULT_EVAL_EPISODES
    seed_start: int = EVAL_SEED_START
    controller: str = DEFAULT_CONTROLLER
    controller_options: dict[str, Any] = field(default_factory=dict)
    step_timeout_s: float = DEFAULT_STEP_TIMEOUT_S
    faults: tuple[str, ...] = ()  #: faults injected into every episode (dreamplan.sim.faults)
    recovery: bool = False  #: re-plan after a failed step (the published conditions run open loop)
    robot: str | None = None  #: the robot (a registered name or a robot TOML path; None: the capsule arm)

    def controller_args(self) -> str:
        """The controller's and the robot's command-line flags, as a user would type them."""
        opts = "".join(f" --controller-option {k}={v}" for k, v in self.controller_options.items())
        timeout = f" --step-timeout {self.step_timeout_s:g}" if self.step_timeout_s != DEFAULT_STEP_TIMEOUT_S else ""
        faults = "".join(f" --fault {f}" for f in self.faults) + (" --recovery" if self.recovery else "")
        robot = f" --robot {self.robot}" if self.robot else ""  # a rerun must build the same robot's scenes
        return f"--controller {self.controller}{opts}{timeout}{faults}{robot}"

    def run_options(self) -> RunOptions:
        """How each episode runs: the controller, its options and time limit, the faults,
        and re-planning when ``recovery`` is on."""
        return RunOptions(
            controller=self.controller,
            controller_options=dict(self.controller_options),
            step_timeout_s=self.step_timeout_s,
            faults=tuple(self.faults),
            replan=self.recovery,
            robot=self.robot,
        )

    def parsed(self) -> tuple[Condition, ...]:
        """The conditions (registered objects) named by ``conditions``; raises
        :class:`~dreamplan.errors.UnknownNameError` for a name that is none."""
        return tuple(condition(c) for c in self.conditions)

    def jobs(self) -> list[tuple[str, str, int]]:
        """(model, condition name, scene seed) of every episode, in order."""
        out = []
        for m in self.models:
            for c in self.parsed():
                if c.model_free and m != self.models[0]:
                    continue  # the oracle does not depend on the model
                out += [(m, c.name, s) for s in c.seeds(self.seed_start, self.episodes)]
        return out


_PLANNERS: dict[str, Planner] = {}


def _planner(model: str) -> Planner:
    if model not in _PLANNERS:  # one thread: workers plan side by side
        _PLANNERS[model] = Planner.load(model, threads=1)
    return _PLANNERS[model]


def _instruction(cond: Condition, goal: Goal, sim: Sim, seed: int) -> Sentence:
    """The command of ``cond`` (templated or natural, :attr:`Condition.source`) for scene ``seed``."""
    rng = np.random.default_rng([seed, INSTRUCTION_STREAM])
    if cond.source == "template":
        return templated(goal, rng)
    return natural(goal, rng, SceneFacts.from_sim(sim), allow_held_out=True)


_OPEN_LOOP = RunOptions(replan=False)  # the published conditions: no re-planning


def evaluate_episode(
    job: tuple[str, str, int], options: RunOptions = _OPEN_LOOP, gallery_dir: str | None = None, videos: bool = False
) -> EvalRecord:
    """Run one evaluation episode (``job``: model, condition, scene seed); returns its
    JSON-ready record. ``options``: the controller, its options and time limit, the
    faults and re-planning (:meth:`EvalConfig.run_options`). With ``gallery_dir`` a
    failed episode leaves a strip there; with ``videos`` too, also a video of it
    (every episode is filmed, only failures are written). ``options.faults`` are
    injected (seeded by the scene seed); with ``options.replan`` a failed step is
    re-planned (not for the oracle, whose goals are the true ones of the first scene).
    After every step the step monitor's verdict and the simulation's truth are
    recorded (``monitor``)."""
    model, name, seed = job
    cond = condition(name)
    faults, recovery = options.faults, options.replan
    if isinstance(cond, Verdicts):
        return evaluate_verdict_episode(model, _planner(model), seed, options)
    if isinstance(cond, SequenceCondition):
        return evaluate_sequence_episode(
            model,
            name,
            seed,
            None if cond.model_free else _planner(model),
            options=options,
            gallery_dir=gallery_dir,
            videos=videos,
        )
    t0 = time.perf_counter()
    look = cond.look(seed) if isinstance(cond, Appearance) else None
    sim = load_scene(seed=seed, look=look, robot=options.robot)
    goal = random_goal(np.random.default_rng([seed, 1]))
    truth = expert_plan(goal, sim.block_poses())
    true_plan = [s.subgoal for s in truth]
    true_goals = [s.goal for s in truth]
    ctrl = options.create_controller()
    rec: EvalRecord = {
        "model": None if cond.model_free else model,
        "condition": name,
        "seed": seed,
        "goal": goal.as_dict(),
        "true_plan": [s.as_dict() for s in true_plan],
        "success": False,  # until the episode ends well
        "wall_s": 0.0,  # set when it ends
        "fault_names": list(faults),
        "recovery": bool(recovery),
    }
    if look is not None:
        rec["look"] = look.as_dict()
    base = cond.source
    held: list[str | None] = []
    views: list[np.ndarray] = []
    imagined: list[np.ndarray | None] = []

    film = None

    def filmed(subgoals: list[Subgoal]) -> None:
        nonlocal film
        if videos and gallery_dir is not None:
            film = EpisodeFilm(sim, subgoals)

    monitor_rows: list[MonitorRecord] = []
    probe = None  # the prospection measurement (condition prospection)

    def on_step(i: int, outcome: StepOutcome) -> None:
        held.append(sim.held_block())
        monitor_rows.append({"verb": outcome.subgoal.verb, "truth": step_truth(sim, outcome.subgoal)})
        if film is not None:
            film.subgoals[i : i + 1] = [outcome.subgoal]  # after a re-plan the film's steps follow what ran
        if gallery_dir is not None or probe is not None:
            views.append(sim.observe().rgb)
            if probe is not None:
                probe.after_step(sim, views[-1])
        if film is not None:
            film.step_done(i, outcome)

    injector = FaultInjector(faults, goal, seed) if faults else None
    camera = CameraModel.from_sim(sim)
    planned_from = None

    def run(
        plan: list[Subgoal], goal_for: Callable[[Subgoal], PoseGoal], replan: Callable[[], list[Subgoal]] | None
    ) -> RecoveredEpisode:
        return execute_with_recovery(
            sim,
            goal,
            plan,
            ctrl,
            loop=ClosedLoop(goal_for, lambda: sim.observe(), camera, replan, injector),
            options=options,
            hooks=RunHooks(on_step=on_step),
            start=PlacementStart(true_goals),
        )

    if cond.model_free:
        filmed(true_plan)
        by_subgoal = {s.subgoal: s.goal for s in truth}
        recovered = run(true_plan, lambda sg: by_subgoal[sg], None)
        rec["plan"] = rec["true_plan"]
    else:
        planner = _planner(model)
        obs0 = sim.observe(planner.size)
        if look is not None:
            rec["unfamiliar"] = scene_problems(obs0, camera)
        if gallery_dir is not None:
            views.append(obs0.rgb)
        if base == "gt-action":
            plan = true_plan
        else:
            sentence = _instruction(cond, goal, sim, seed)
            rec["instruction"] = sentence.as_dict()
            try:
                verdict = decide(
                    planner,
                    obs0,
                    sentence.text,
                    camera=camera,
                    images=gallery_dir is not None or isinstance(cond, Prospection),
                    plan_all=False,
                )
            except DreamplanError as exc:  # an instruction the runtime refuses counts as a failure
                rec.update(
                    {
                        "success": False,
                        "refused": str(exc),
                        "steps": [],
                        "plan": None,
                        "failure": "wrong subgoal or object",
                        "wall_s": round(time.perf_counter() - t0, 3),
                    }
                )
                return rec
            rec["verdict"] = verdict_fields(verdict, (goal.pick, goal.place))
            if not verdict.ok or verdict.best is None or verdict.best.plan is None:
                rec.update(
                    {
                        "success": False,
                        "refused": f"verdict {verdict.kind}: {verdict.reason}",
                        "steps": [],
                        "plan": None,
                        "failure": "wrong subgoal or object",
                        "wall_s": round(time.perf_counter() - t0, 3),
                    }
                )
                return rec
            imag = verdict.best.plan
            planned_from = verdict.best.instruction
            plan = [s.subgoal for s in imag.steps]
            rec["plan_latency_ms"] = round(imag.latency_s * 1000, 3)
            if not runs_as_imagined(Task.of((verdict.best.pick, verdict.best.place)), plan):
                # dreamplan run refuses a plan that is not the reading's five steps: so does the evaluation
                rec.update(
                    {
                        "success": False,
                        "refused": f"the imagined plan ({', '.join(map(str, plan))}) is not the five steps of "
                        f"'{verdict.best.pick} on {verdict.best.place}'",
                        "steps": [],
                        "plan": [s.as_dict() for s in plan],
                        "failure": "wrong subgoal or object",
                        "wall_s": round(time.perf_counter() - t0, 3),
                    }
                )
                return rec
            if gallery_dir is not None:
                imagined = [s.rgb for s in imag.steps]
            if isinstance(cond, Prospection):
                probe = ProspectionProbe(imag, obs0, goal.pick)
        planned = [s.as_dict() for s in plan]
        rec["plan"] = planned
        rec["horizon_accuracy"] = horizon_accuracy(planned, rec["true_plan"])
        filmed(list(plan))
        loop = PlannerLoop(
            planner,
            sim,
            None if base == "gt-action" else planned_from,
            obs0,
            list(true_plan) if base == "gt-action" else None,
        )
        recovered = run(list(plan), loop.goal_for, loop.replan if recovery else None)
    ep = recovered.episode
    add_monitor_checks(monitor_rows, recovered.step_checks())
    rec.update(
        {
            "faults": list(recovered.faults),
            "attempts": len(recovered.attempts),
            "monitor": monitor_rows,
            "stopped": recovered.stopped,
        }
    )
    steps = [step_record(st.as_dict()) for st in ep.steps]  # re-planned steps have no true goal: the scene
    # changed since the true plan was computed

    pushed = pushed_blocks(recovered.faults)
    # success is the published criterion; a block the task does not move that moved is recorded beside it
    rec.update(
        {
            "steps": steps,
            "skipped": ep.skipped_dicts(),
            "controller_error": ep.controller_error,
            "held_after_step": held,
            "success": bool(ep.success),
            "disturbed": disturbed_blocks(ep.blocks_initial, ep.blocks_final, {goal.pick} | pushed),
            "placement_error_cm": {"xy": round(ep.placement_xy_m * 100, 4), "z": round(ep.placement_z_m * 100, 4)},
            "wall_s": round(time.perf_counter() - t0, 3),
        }
    )
    if not ep.success:
        last = len(recovered.attempts[-1].episode.steps)  # why the run failed: its last attempt
        rec["failure"] = classify_failure(
            {**rec, "steps": steps[-last:], "held_after_step": held[-last:]} if len(recovered.attempts) > 1 else rec
        )
        if gallery_dir is not None:
            rec["gallery"] = _failure_strip(rec, views, imagined, Path(gallery_dir))
            if film is not None:
                rec["video"] = str(film.finish(Path(gallery_dir) / f"{_failure_stem(rec)}.gif", ep))
    if probe is not None:
        rec["prospection"] = probe.record()
        if gallery_dir is not None:
            rec["prospection_gallery"] = prospection_strip(
                probe,
                f'prospection, seed {seed}: "{sentence.text}" ({"success" if rec["success"] else "failed"})',
                Path(gallery_dir) / "prospection" / f"{seed}_{Path(str(model)).name}.png",
            )
    if film is not None:
        film.detach()
    return rec


def _failure_stem(rec: Mapping[str, Any]) -> str:
    """File name (without suffix) of a failed episode's strip and video."""
    return f"{rec['condition']}_{rec['seed']}_{Path(str(rec['model'])).name}"


def _failure_strip(
    rec: Mapping[str, Any], views: list[np.ndarray], imagined: Sequence[np.ndarray | None], root: Path
) -> str:
    """One PNG: the instruction and what went wrong above; the first observation, then
    the imagined steps (top row); the goal, then what really happened after each step."""
    root.mkdir(parents=True, exist_ok=True)
    side = views[0].shape[0] if views else 96
    plan = rec.get("plan") or rec["true_plan"]
    blank = np.full((side, side, 3), 230, np.uint8)
    top, top_caps = [views[0] if views else blank], ["real: start"]
    for k, s in enumerate(plan):
        im = imagined[k] if k < len(imagined) else None  # none imagined (gt-action, oracle): blank
        im = blank if im is None else im
        top.append(np.kron(im, np.ones((side // im.shape[0], side // im.shape[1], 1), np.uint8)))
        top_caps.append(f"imagined {k + 1}\n{s['verb']} {s['to_obj']}")
    goal = rec["goal"]
    bottom, bottom_caps = [blank], [f"true goal:\n{goal['pick']} on {goal['place']}"]
    for k, v in enumerate(views[1:]):
        bottom.append(v)
        bottom_caps.append(f"real after {k + 1}")
    cols = len(top)
    pad = (cols - len(bottom) % cols) % cols
    message = next((st["message"] for st in rec.get("steps", []) if st.get("message")), rec.get("refused", ""))
    said = f' "{rec["instruction"]["text"]}"' if rec.get("instruction") else ""
    title = f"{rec['condition']}, seed {rec['seed']}:{said} -- {rec.get('failure', 'failed')}" + (
        f": {message}" if message else ""
    )
    name = f"{_failure_stem(rec)}.png"
    save_png(
        root / name,
        contact_sheet(
            top + bottom + [blank] * pad, top_caps + bottom_caps + [""] * pad, scale=2, columns=cols, title=title
        ),
    )
    return str(root / name)


#: one episode's work for a worker: (job, the evaluation's config, gallery directory, videos)
_JobArgs = tuple[tuple[str, str, int], "EvalConfig", str, bool]


def _job(args: _JobArgs) -> EvalRecord:
    """One episode on a worker; ``args``: (job, the evaluation's config, gallery directory, videos)."""
    job, cfg, gallery, videos = args
    rec = evaluate_episode(job, cfg.run_options(), gallery, videos)
    rec["provenance"] = _provenance(rec)  # what the worker ran
    return rec


def _job_shipped(args: _JobArgs) -> tuple[EvalRecord, dict[str, bytes]]:
    """:func:`_job` for a worker that may not share the driver's disk: the episode's
    gallery files are written to a private directory and returned as bytes (by path
    relative to the gallery), with the record's paths pointing where the driver puts them."""
    import tempfile

    job, cfg, gallery, videos = args
    with tempfile.TemporaryDirectory(prefix="dreamplan-eval-") as tmp:
        rec = evaluate_episode(job, cfg.run_options(), tmp, videos)
        rec["provenance"] = _provenance(rec)  # what the worker ran
        files = {p.relative_to(tmp).as_posix(): p.read_bytes() for p in sorted(Path(tmp).rglob("*")) if p.is_file()}

    def moved(path: str) -> str:
        return str(Path(gallery) / Path(path).relative_to(tmp)) if path.startswith(tmp) else path

    if "gallery" in rec:  # the record's paths (records.EvalRecord): all under the gallery
        rec["gallery"] = moved(rec["gallery"])
    if "video" in rec:
        rec["video"] = moved(rec["video"])
    if "prospection_gallery" in rec:
        rec["prospection_gallery"] = moved(rec["prospection_gallery"])
    return rec, files


def _unship(result: tuple[EvalRecord, dict[str, bytes]], gallery: str) -> EvalRecord:
    """Write a shipped episode's files under ``gallery`` (on the driver); its record."""
    rec, files = result
    for rel, data in files.items():
        path = Path(gallery) / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, data)
    return rec


@functools.cache
def code_digest() -> str:
    """sha256 (first 16 hex digits) of the installed dreamplan package: every file
    under it (source and data such as the verdict calibration; not ``__pycache__``), by
    relative path and content. Changes with any change of the package, in a clone and
    in a wheel alike; computed once per process."""
    import hashlib

    root = Path(dreamplan.__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*")):
        if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _provenance(rec: Mapping[str, Any]) -> dict[str, str | None]:
    """What made an episode record: the dreamplan code and, for a model condition, the
    model this process loaded for it (:func:`_planner`): sha256 (first 16 hex digits)
    of its manifest's ``files``, the checksums of its graphs and weights (not the
    metrics recorded in the manifest)."""
    import hashlib

    model = rec.get("model")
    if model_free(rec.get("condition", "")) or not model:
        return {"code": code_digest(), "model": None}
    files = json.dumps(_planner(model).manifest["files"], sort_keys=True).encode()
    return {"code": code_digest(), "model": hashlib.sha256(files).hexdigest()[:16]}


_Key = tuple[str | None, str, int]  # (model, None for a model-free condition; condition name; scene seed)


def _job_key(job: tuple[str, str, int]) -> _Key:
    """:func:`_key` of a job (model, condition, seed)."""
    return (None if model_free(job[1]) else job[0], job[1], job[2])


def _key(rec: Mapping[str, Any]) -> _Key:
    return (None if model_free(rec["condition"]) else rec["model"], rec["condition"], rec["seed"])


@output_session()
def run_eval(
    cfg: EvalConfig,
    out: Path,
    *,
    workers: int = DEFAULT_WORKERS,
    on_episode: Callable[[int, int, EvalRecord], None] | None = None,
    videos: bool = False,
    backend: "str | Backend" = DEFAULT_BACKEND,
    address: str | None = None,
) -> dict[str, Any]:
    """Evaluate into ``out`` (resuming ``episodes.jsonl``); write results and plots.

    ``videos``: also write a video of each failed episode under ``failures/``, linked
    from results.md (episodes resumed from an earlier run keep what they had).
    ``backend`` runs the episodes (see :mod:`dreamplan.backends`); every file is
    written here, by the driver, whichever backend ran them.
    """
    conditions = cfg.parsed()  # an unknown name is refused before any work
    if cfg.episodes <= 0:
        raise DreamplanError(f"the number of episodes per condition must be positive, got {cfg.episodes}")
    if cfg.seed_start < EVAL_SEED_START:
        raise DreamplanError(
            f"evaluation seeds start at {EVAL_SEED_START} (lower seeds hold the training data); "
            f"got a first seed of {cfg.seed_start}"
        )
    check_step_timeout(cfg.step_timeout_s)

    if parse_faults(cfg.faults) != tuple(cfg.faults):
        raise DreamplanError(f"faults must be named once each, got {list(cfg.faults)}")
    cfg.run_options().create_controller()  # unknown controller or bad option: fail before any work
    runner = open_backend(backend, workers=workers, address=address) if isinstance(backend, str) else backend
    robot = resolve_robot(cfg.robot).name  # an unknown robot or a bad description: refused before any work
    if any(not c.model_free for c in conditions):
        for m in cfg.models:
            check_model_robot(_planner(m).root, resolve_robot(cfg.robot))  # refuse a missing or corrupt model,
            # or one trained for another robot, before any work
    claim = claim_out_dir(Path(out), command="eval", owned=EVAL_FILES, resumable=True)
    out = claim.path
    claim.own("failures")  # written by the workers, which record nothing themselves
    log = out / "episodes.jsonl"
    done: dict[_Key, EvalRecord] = {}
    wanted = {_job_key(j) for j in cfg.jobs()}
    if log.is_file():
        for line in log.read_text().splitlines():
            try:
                rec: EvalRecord = json.loads(line)
            except (ValueError, RecursionError):
                continue  # a line cut by an interruption (or nested past any record's depth): it runs again
            if (tuple(rec.get("fault_names", ())), bool(rec.get("recovery", False))) != (
                tuple(cfg.faults),
                bool(cfg.recovery),
            ):
                raise DreamplanError(
                    f"{out} holds an evaluation with faults {rec.get('fault_names', [])} and recovery "
                    f"{'on' if rec.get('recovery') else 'off'}; resume it with the same settings or choose "
                    "another output directory"
                )
            if _key(rec) in wanted and rec.get("provenance") != _provenance(rec):
                raise DreamplanError(
                    f"{out} holds episodes made by other dreamplan code or another model than this run's "
                    f"(episode {rec.get('condition')} seed {rec.get('seed')}: {rec.get('provenance') or 'no record'}, "
                    f"now {_provenance(rec)}); resuming would mix the results of two versions: choose "
                    "another output directory"
                )
            if rec.get("robot", "capsule-arm") != robot:
                raise DreamplanError(
                    f"{out} holds an evaluation of the robot {rec.get('robot', 'capsule-arm')!r}, "
                    f"not {robot!r}; resume it with that robot or choose another output directory"
                )
            done[_key(rec)] = rec
    jobs = [j for j in cfg.jobs() if _job_key(j) not in done]
    gallery = str(out / "failures")
    t0 = time.perf_counter()
    args = [(j, cfg, gallery, videos) for j in jobs]
    total = len(cfg.jobs())
    with open_append(log) as fh:

        def take(rec: EvalRecord) -> None:
            rec["robot"] = robot
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            done[_key(rec)] = rec
            if on_episode is not None:
                on_episode(len(done), total, rec)

        try:
            if runner.remote:
                for shipped in runner.map(_job_shipped, args, ordered=False):
                    take(_unship(shipped, gallery))
            else:
                for rec in runner.map(_job, args, ordered=False):
                    take(rec)
        finally:
            if runner is not backend:  # started here: stopped here (a caller's backend stays the caller's)
                runner.close()
    records = [done[k] for k in sorted(wanted, key=lambda k: (str(k[0]), k[1], k[2]))]
    results = aggregate(records, cfg)
    write_json(
        out / "results.json",
        {
            "config": {**cfg.__dict__, "models": list(cfg.models), "conditions": list(cfg.conditions)},
            "wall_s_this_run": round(time.perf_counter() - t0, 1),
            "aggregates": results,
            "episodes": records,
        },
    )
    atomic_write_text(out / "results.md", results_markdown(results, cfg, records))
    _plots(results, out)
    _galleries(records, out)
    return results


def record_in_manifest(results: dict[str, Any], cfg: EvalConfig, command: str) -> Path:
    """Write ``results`` (of a one-model evaluation) into that model's manifest.json as
    ``metrics.execution_held_out``, with the command, seeds and controller; returns the
    manifest's path. Only the manifest changes: it is verified first (a manifest edited
    since export is refused, never re-sealed) and written back with a fresh digest."""
    if len(cfg.models) != 1:
        raise DreamplanError(f"recording results needs exactly one evaluated model, got {len(cfg.models)}")
    root = Path(cfg.models[0])
    manifest = read_manifest_verified(root)
    manifest.setdefault("metrics", {})["execution_held_out"] = {
        "command": command,
        "seeds": [cfg.seed_start, cfg.seed_start + cfg.episodes - 1],
        "controller": cfg.controller,
        "controller_options": dict(cfg.controller_options),
        "conditions": {
            k: {f: v for f, v in e.items() if f not in ("model", "failures", "median_wall_s")}
            for k, e in results.items()
        },
    }
    return write_manifest(root, manifest)


def aggregate(records: list[EvalRecord], cfg: EvalConfig) -> dict[str, Any]:
    """Success with 95 % intervals, per-step goal error, accuracy by horizon, failures."""
    out: dict[str, Any] = {}
    for m in cfg.models:
        for cond in cfg.parsed():
            c = cond.name
            rs = [r for r in records if r["condition"] == c and (cond.model_free or r["model"] == m)]
            if not rs:
                continue
            if isinstance(cond, SequenceCondition):
                seq = aggregate_sequence(rs)
                seq.update(
                    attempts_mean=round(float(np.mean([r.get("attempts", 1) for r in rs])), 3),
                    faults_applied=sum(bool(r.get("faults")) for r in rs),
                    monitor=_monitor_scores(rs),
                )
                out[c if cond.model_free else f"{Path(m).name}:{c}"] = seq
                continue
            if isinstance(cond, Verdicts):
                others = [r for r in records if r["condition"] in ("template", "natural") and r["model"] == m]
                out[f"{Path(m).name}:{c}"] = {
                    "condition": c,
                    "model": m,
                    "episodes": len(rs),
                    "verdicts": aggregate_verdicts(rs, others),
                }
                continue
            key = c if cond.model_free else f"{Path(m).name}:{c}"
            n, ok = len(rs), sum(r["success"] for r in rs)
            lo, hi = wilson_interval(ok, n)
            field: Literal["error_cm", "goal_error_cm"] = "error_cm" if cond.model_free else "goal_error_cm"
            # per step, over the episodes that executed it (None: no episode got that far)
            done = [
                [r["steps"][i][field] for r in rs if len(r.get("steps", [])) > i and field in r["steps"][i]]
                for i in range(HORIZON)
            ]
            err = [float(np.mean(d)) if d else None for d in done]
            entry: dict[str, Any] = {
                "condition": c,
                "model": None if cond.model_free else m,
                "episodes": n,
                "successes": ok,
                "success_rate": ok / n,
                "ci95": [lo, hi],
                "step_error_cm": [None if e is None else round(e, 4) for e in err],
                "failures": {f: sum(r.get("failure") == f for r in rs) for f in FAILURE_CLASSES},
                "median_wall_s": float(np.median([r["wall_s"] for r in rs])),
            }
            if cond.from_instruction:
                entry["subgoal_accuracy"] = _accuracy(rs)
            if isinstance(cond, Prospection):
                entry["prospection"] = aggregate_prospection(rs)
            if isinstance(cond, Appearance):
                flagged = sum(bool(r.get("unfamiliar")) for r in rs)
                handled = sum(bool(r["success"] or r.get("unfamiliar")) for r in rs)
                entry["appearance"] = {
                    "family": cond.family,
                    "where": cond.where,
                    "commands": cond.source,
                    "unfamiliar": flagged,
                    "success_or_unfamiliar": handled,
                    "success_or_unfamiliar_rate": handled / n,
                    "ci95_success_or_unfamiliar": list(wilson_interval(handled, n)),
                    "silent_failures": n - handled,
                    "successes_not_flagged": sum(bool(r["success"] and not r.get("unfamiliar")) for r in rs),
                    "reasons": _reasons(rs),
                }
            if isinstance(cond, Published) and cond.source == "natural":
                ho = [r for r in rs if r.get("instruction", {}).get("held_out")]
                seen = [r for r in rs if r.get("instruction") and not r["instruction"]["held_out"]]
                for name, group in (("held_out", ho), ("seen_phrasing", seen)):
                    k = sum(r["success"] for r in group)
                    entry[name] = {
                        "episodes": len(group),
                        "successes": k,
                        "ci95": list(wilson_interval(k, len(group))),
                        "subgoal_accuracy": _accuracy(group),
                    }
            entry["attempts_mean"] = round(float(np.mean([r.get("attempts", 1) for r in rs])), 3)
            entry["faults_applied"] = sum(bool(r.get("faults")) for r in rs)
            entry["monitor"] = _monitor_scores(rs)
            if isinstance(cond, Published) and cond.from_instruction:
                judged = [r for r in rs if r.get("verdict")]
                okd = sum(r["verdict"]["kind"] == "ok" for r in judged)
                entry["verdict_ok"] = {
                    "count": okd,
                    "of": len(judged),
                    "rate": okd / len(judged) if judged else None,
                    "ci95": list(wilson_interval(okd, len(judged))),
                }
                entry["false_refusals"] = len(judged) - okd
            lat = [r["plan_latency_ms"] for r in rs if "plan_latency_ms" in r]
            if lat:
                entry["plan_latency_ms_median"] = float(np.median(lat))
            out[key] = entry
    return out


def _reasons(rs: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """How often each kind of unfamiliarity was said (the reason's words before any number)."""
    import re
    from collections import Counter

    c: Counter[str] = Counter()
    for r in rs:
        for p in r.get("unfamiliar") or []:
            c[re.split(r"\s[-\d(]", p, maxsplit=1)[0]] += 1
    return dict(c.most_common())


def _monitor_scores(rs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The step monitor against the simulation's truth, over every executed step:
    accuracy, false alarms (a step that went well called failed) per good step,
    detections per failed step."""
    rows = [m for r in rs for m in r.get("monitor", []) if "monitor" in m]
    good = [m for m in rows if m["truth"]]
    bad = [m for m in rows if not m["truth"]]
    return {
        "steps": len(rows),
        "failed_steps": len(bad),
        "accuracy": round(sum(m["monitor"] == m["truth"] for m in rows) / len(rows), 4) if rows else None,
        "false_alarm_rate": round(sum(not m["monitor"] for m in good) / len(good), 4) if good else None,
        "detection_rate": round(sum(not m["monitor"] for m in bad) / len(bad), 4) if bad else None,
    }


def _accuracy(rs: Sequence[Mapping[str, Any]]) -> list[dict[str, float]] | None:
    """Mean correctness per horizon of verb, to_obj, with_obj and the whole tuple; a
    refused instruction counts as wrong everywhere, and so does every step a plan that
    ended early lacks (records written before :func:`horizon_accuracy` said so too)."""
    wrong = dict.fromkeys(("verb", "to_obj", "with_obj", "tuple"), False)
    acc = [[*(r.get("horizon_accuracy") or []), *[wrong] * HORIZON][:HORIZON] for r in rs]
    if not acc:
        return None
    return [
        {k: round(float(np.mean([a[h][k] for a in acc])), 4) for k in ("verb", "to_obj", "with_obj", "tuple")}
        for h in range(HORIZON)
    ]


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f}"


def results_markdown(res: dict[str, Any], cfg: EvalConfig, records: Sequence[Mapping[str, Any]] | None = None) -> str:
    verdict_res = {k: e for k, e in res.items() if is_condition(e["condition"], Verdicts)}
    seq_res = {k: e for k, e in res.items() if is_condition(e["condition"], SequenceCondition)}
    res = {k: e for k, e in res.items() if not is_condition(e["condition"], (Verdicts, SequenceCondition))}
    named = list(cfg.conditions)
    for group in ("all", "appearance", "sequences"):
        members = GROUPS[group]
        if set(members) <= set(named):
            named = [group if c == members[0] else c for c in named if c == members[0] or c not in members]
    cmd = (
        f"dreamplan eval {' '.join('--model ' + m for m in cfg.models)} --condition "
        f"{','.join(named)} --episodes "
        f"{cfg.episodes} --seed-start {cfg.seed_start} {cfg.controller_args()}"
    )
    lines = [
        "# Evaluation results",
        "",
        f"Command: `{cmd}`",
        "",
        f"Held-out seeds {cfg.seed_start}-{cfg.seed_start + cfg.episodes - 1}; controller `{cfg.controller}`"
        + (f" with {cfg.controller_options}" if cfg.controller_options else "")
        + ".",
    ]
    head = len(lines)  # a run of sequence conditions only keeps the header, then its own section
    lines += [
        "",
        "## Execution: end-effector goal error (cm) per step and success",
        "",
        "| condition | source | align | grasp | lift | move | release | success % (95 % CI) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, e in res.items():
        c = e["condition"]
        if c in PUBLISHED["execution"]:
            pub_err, pub_succ = PUBLISHED["execution"][c]
            lines.append(f"| {c} | published | " + " | ".join(f"{v:.2f}" for v in pub_err) + f" | {pub_succ:.1f} |")
        lo, hi = e["ci95"]
        errs = " | ".join("-" if v is None else f"{v:.2f}" for v in e["step_error_cm"])
        lines.append(
            f"| {c} | ours ({key}) | "
            + errs
            + f" | {_pct(e['success_rate'])} ({_pct(lo)}-{_pct(hi)}), {e['successes']}/{e['episodes']} |"
        )
    lines += [
        "",
        "## Subgoal accuracy by horizon (plan from the first observation), %",
        "",
        "| source | family | part | h=1 | h=2 | h=3 | h=4 | h=5 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for fam in ("template", "natural"):
        pub = PUBLISHED["subgoal_tuple_by_horizon"][fam]
        lines.append(f"| published | {fam} | tuple | " + " | ".join(f"{v:.1f}" for v in pub) + " |")
        for key, e in res.items():
            if e["condition"] != fam or "subgoal_accuracy" not in e:
                continue
            if "appearance" in e:
                continue
            for part in ("verb", "to_obj", "with_obj", "tuple"):
                lines.append(
                    f"| ours ({key}) | {fam} | {part} | "
                    + " | ".join(_pct(a[part]) for a in e["subgoal_accuracy"])
                    + " |"
                )
    lines += [
        "",
        "## Failures by class",
        "",
        "| condition | " + " | ".join(FAILURE_CLASSES) + " |",
        "|---|" + "---|" * len(FAILURE_CLASSES),
    ]
    for key, e in res.items():
        lines.append(f"| {key} | " + " | ".join(str(e["failures"][f]) for f in FAILURE_CLASSES) + " |")
    nat = [e for e in res.values() if e["condition"] == "natural" and "held_out" in e]
    if nat:
        lines += ["", "## Natural language: held-out vs seen phrasing", ""]
        lines += [
            "| model | phrasing | episodes | success % (95 % CI) | subgoal tuple h=1 % |",
            "|---|---|---|---|---|",
        ]
        for e in nat:
            for name in ("held_out", "seen_phrasing"):
                g = e[name]
                if not g["episodes"]:
                    continue
                h1 = g["subgoal_accuracy"][0]["tuple"] if g["subgoal_accuracy"] else None
                lines.append(
                    f"| {Path(str(e['model'])).name} | {name.replace('_', ' ')} | {g['episodes']} | "
                    f"{_pct(g['successes'] / g['episodes'])} ({_pct(g['ci95'][0])}-{_pct(g['ci95'][1])}) | "
                    f"{_pct(h1)} |"
                )
    lines += [
        "",
        f"## Faults, recovery and the step monitor (faults: {', '.join(cfg.faults) or 'none'}; "
        f"recovery {'on' if cfg.recovery else 'off'})",
        "",
        "| condition | success % | attempts (mean) | episodes with a fault | monitor accuracy % | "
        "false alarms % of good steps | detected % of failed steps |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, e in res.items():
        mon = e.get("monitor") or {}
        lines.append(
            f"| {key} | {_pct(e['success_rate'])} | {e.get('attempts_mean', 1):.2f} | "
            f"{e.get('faults_applied', 0)}/{e['episodes']} | {_pct(mon.get('accuracy'))} | "
            f"{_pct(mon.get('false_alarm_rate'))} | {_pct(mon.get('detection_rate'))} |"
        )
    if verdict_res:
        for e in verdict_res.values():
            refusals = {
                f"{k}": v["verdict_ok"] for k, v in res.items() if v.get("verdict_ok") and v["model"] == e["model"]
            }
            lines += verdict_markdown(e["verdicts"], refusals, cmd)
    for key, e in res.items():
        if e.get("prospection"):
            lines += prospection_markdown(key, e["prospection"])
    app = [e for e in res.values() if "appearance" in e]
    if app:
        lines += [
            "",
            "## Appearance: held-out looks per family (inside the training envelope, and just outside)",
            "",
            "| model | family | looks | commands | episodes | success % (95 % CI) | called unfamiliar | "
            "success or unfamiliar % (95 % CI) | failed without a warning |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for e in app:
            a = e["appearance"]
            lo, hi = e["ci95"]
            slo, shi = a["ci95_success_or_unfamiliar"]
            lines.append(
                f"| {Path(str(e['model'])).name} | {a['family']} | {a['where']} | {a['commands']} | "
                f"{e['episodes']} | {_pct(e['success_rate'])} ({_pct(lo)}-{_pct(hi)}) | {a['unfamiliar']} | "
                f"{_pct(a['success_or_unfamiliar_rate'])} ({_pct(slo)}-{_pct(shi)}) | "
                f"{a['silent_failures']} |"
            )
        lines += [
            "",
            "Inside the envelope an unfamiliar verdict is a false alarm; just outside, an episode is "
            "handled when it succeeded or was called unfamiliar (`dreamplan.perception.familiarity`).",
        ]
    if seq_res:
        if not res and not verdict_res:
            lines = lines[:head]
        lines += sequence_markdown(seq_res)
    if res or verdict_res:
        lines += [
            "",
            "Plots: `success.png`, `accuracy_by_horizon.png`"
            + (", `reliability.png`" if verdict_res else "")
            + "; failure galleries: `gallery_*.png`.",
        ]
    lines.append("")
    filmed = [r for r in records or [] if r.get("video")]
    if filmed:
        lines += ["## Failure videos", ""]
        for r in filmed:
            said = f' "{r["instruction"]["text"]}"' if r.get("instruction") else ""
            name = Path(r["video"]).name
            lines.append(
                f"- [{r['condition']}, seed {r['seed']}:{said} ({r.get('failure', 'failed')})](failures/{name})"
            )
        lines.append("")
    return "\n".join(lines)


def _plots(res: dict[str, Any], out: Path) -> None:
    for key, e in res.items():
        if is_condition(e["condition"], Verdicts):
            cal = e["verdicts"]["calibration"]
            title = f"reliability of the verdict's probabilities ({key}" + (
                f", ECE {cal['ece']:.3f})" if cal["ece"] is not None else ")"
            )
            save_png(out / "reliability.png", reliability_chart(cal["bins"], title))
    seq_res = {k: e for k, e in res.items() if is_condition(e["condition"], SequenceCondition)}
    if seq_res:
        sequence_plot(seq_res, out)
    res = {k: e for k, e in res.items() if not is_condition(e["condition"], (Verdicts, SequenceCondition))}
    if not res:
        return

    conds = [c for c in CONDITIONS if any(e["condition"] == c for e in res.values())]
    models = sorted({e["model"] for e in res.values() if e["model"]})
    series: dict[str, list[float | None]] = {"published": [PUBLISHED["execution"][c][1] for c in conds]}
    errors: dict[str, list[tuple[float, float] | None]] = {"published": [None] * len(conds)}
    for m in models or [None]:
        name = Path(m).name if m else "ours"
        vals: list[float | None] = []
        errs: list[tuple[float, float] | None] = []
        for c in conds:
            e = next((e for e in res.values() if e["condition"] == c and (model_free(c) or e["model"] == m)), None)
            vals.append(None if e is None else 100 * e["success_rate"])
            errs.append(None if e is None else (100 * e["ci95"][0], 100 * e["ci95"][1]))
        series[name], errors[name] = vals, errs
    if conds:  # (a run of measurements only has no published success to compare with)
        save_png(out / "success.png", bar_chart(conds, series, errors, "success rate by condition (95 % CI)"))
    lines: dict[str, list[float | None]] = {
        f"published {f}": list(PUBLISHED["subgoal_tuple_by_horizon"][f]) for f in ("template", "natural")
    }
    for key, e in res.items():
        if "subgoal_accuracy" in e and "appearance" not in e:  # appearance conditions: their own table
            lines[key] = [100 * a["tuple"] for a in e["subgoal_accuracy"]]
    save_png(
        out / "accuracy_by_horizon.png",
        line_chart(list(range(1, HORIZON + 1)), lines, "subgoal accuracy (tuple)", "horizon", ymin=50.0),
    )


def _galleries(records: Sequence[Mapping[str, Any]], out: Path) -> None:
    from PIL import Image

    groups = [
        (cls.replace(" ", "_"), [r["gallery"] for r in records if r.get("failure") == cls and r.get("gallery")])
        for cls in FAILURE_CLASSES
    ]
    groups.append(("prospection", [r["prospection_gallery"] for r in records if r.get("prospection_gallery")]))
    for name, strips in groups:
        strips = [p for p in strips if Path(p).is_file()][:4]
        if not strips:
            continue
        ims = [Image.open(p).convert("RGB") for p in strips]
        w = max(i.width for i in ims)
        sheet = Image.new("RGB", (w, sum(i.height for i in ims) + 8 * len(ims)), (255, 255, 255))
        y = 0
        for i in ims:
            sheet.paste(i, (0, y))
            y += i.height + 8
            i.close()
        save_png(out / f"gallery_{name}.png", np.asarray(sheet))
