"""Running a task end to end and writing its artifacts (report, plan, pictures).

- :func:`run_oracle` executes the true plan of a goal without any model (the
  published Oracle condition).
- :func:`imagine_plan` asks the learned planner for a plan and writes it (no motion).
- :func:`run_instruction` imagines, optionally asks for confirmation, then executes
  the plan: before each step the actor turns the current observation and the
  step's subgoal into an end-effector goal, which the controller executes.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dreamplan.control.expert import expert_plan
from dreamplan.errors import DreamplanError, OutputError
from dreamplan.execution.episode import EpisodeResult, EpisodeSetup, StepOutcome, execute_plan
from dreamplan.execution.filming import EpisodeFilm, save_imagined_video
from dreamplan.execution.options import RunHooks, RunOptions
from dreamplan.execution.recovery import ClosedLoop, NoteKind, PlannerLoop, RunNote, execute_with_recovery
from dreamplan.execution.report import ReportSource, build_report, not_executed_report
from dreamplan.execution.sequence import (
    TaskStart,
    carried_segments,
    execute_task,
    expert_loop,
    own_plan,
    plan_to_start,
    runs_as_imagined,
)
from dreamplan.io import write_json
from dreamplan.language.reference import canonical_instruction
from dreamplan.outdir import output_session, prepare_out_dir
from dreamplan.perception.familiarity import scene_problems_for
from dreamplan.pictures.images import depth_to_rgb, plan_sheet, repeat_pixels, save_png, save_pngs
from dreamplan.pictures.overlay import prospection_sheet
from dreamplan.pictures.prospection import compose_frame, cut_scene
from dreamplan.planner.planner import Planner, default_model_dir
from dreamplan.planner.verdict import decide
from dreamplan.robots.registry import check_model_robot
from dreamplan.sim.camera import CameraModel, render_rgb
from dreamplan.sim.faults import FaultInjector
from dreamplan.sim.loader import load_scene
from dreamplan.tasks import (
    SUCCESS_XY_M,
    SUCCESS_Z_M,
    Goal,
    Subgoal,
    Task,
    as_task,
    sequence_problems,
    supports,
    task_plan,
)

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.planner.planner import ImaginedPlan
    from dreamplan.planner.verdict import Alternative, Verdict
    from dreamplan.sim.simulator import Observation, Sim

__all__ = [
    "OUTPUT_FILES",
    "PLAN_FILES",
    "VIEW_SIZE",
    "EPISODE_VIDEO",
    "PLAN_VIDEO",
    "run_oracle",
    "imagine_plan",
    "run_instruction",
    "write_imagined",
]

EPISODE_VIDEO = "episode.gif"  #: the executed episode as a video (``--video``)
PLAN_VIDEO = "imagined.gif"  #: the imagined plan as a video (``--video``)
OUTPUT_FILES = ["report.json", "initial.png", "step*_*.png", "contact_sheet.png", EPISODE_VIDEO]
PLAN_FILES = [
    "plan.json",
    "imagined_*.png",
    "learned_*.png",
    "composed_*.png",
    "imagined_contact_sheet.png",
    "alternative_*_contact_sheet.png",
    PLAN_VIDEO,
]
VIEW_SIZE = 256  #: side of the pictures written for people [px]
PLAN_SCHEMA = "dreamplan.plan/1"


def _placements(alt) -> tuple[tuple[str, str], ...]:
    """The placements a verdict's alternative asks for, in order."""
    return tuple(getattr(alt, "placements", ((alt.pick, alt.place),)))


def _slug(text: str, limit: int = 120) -> str:
    """``text`` as a directory name: its words, lower case, joined by '-'; past
    ``limit`` characters (file names end at 255 bytes) cut after a whole word."""
    slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
    if len(slug) > limit:
        slug = slug[: limit + 1].rsplit("-", 1)[0] if "-" in slug[: limit + 1] else slug[:limit]
    return slug or "plan"


def _scene(seed: int | None, scene: Path | None, options: RunOptions) -> "Sim":
    """The scene of ``seed`` (default 0) or of the MJCF file ``scene``, with ``options.robot``."""
    if seed is not None and scene is not None:
        raise DreamplanError("give either --seed or --scene, not both")
    return load_scene(
        seed=0 if seed is None and scene is None else seed, path=scene, settle=options.settle, robot=options.robot
    )


def _planner_for(model: Path | None, sim: "Sim") -> Planner:
    """The model ``model`` (default: the shipped model trained for the scene's robot);
    a model knows one robot's images and joints, so one trained for another is refused."""
    planner = Planner.load(model if model is not None else default_model_dir(sim.robot.name))
    check_model_robot(planner.root, sim.robot)
    return planner


def _out(
    seed: int | None,
    scene: Path | None,
    out: Path | None,
    stem: str,
    owned: list[str],
    options: RunOptions,
    command: str = "run",
) -> Path:
    """The output directory ``out`` (default ``STEM-seedN`` or ``STEM-SCENEFILE``), claimed for ``owned``."""
    tag = f"seed{0 if seed is None else seed}" if scene is None else Path(scene).stem
    return prepare_out_dir(out, default_stem=f"{stem}-{tag}", owned=owned, force=options.force, command=command)


class _Pictures:
    """The executed episode as pictures: initial view, one per step, a contact sheet."""

    def __init__(self, sim: "Sim", out_dir: Path) -> None:
        self.sim, self.out_dir = sim, out_dir
        self.images = [render_rgb(sim, VIEW_SIZE)]
        self.captions = ["initial"]
        self.subgoals: list = []
        self.files: list[str] = []
        self.seconds = 0.0
        self.error: str | None = None  #: the first file that could not be written once the arm moved
        save_png(out_dir / "initial.png", self.images[0])

    def after(self, i: int, outcome: StepOutcome) -> None:
        t = time.perf_counter()
        img = render_rgb(self.sim, VIEW_SIZE)
        name = f"step{i + 1}_{outcome.subgoal.verb}.png"
        try:  # the arm has moved: a full disk must not stop it midway, nor hide the report
            save_png(self.out_dir / name, img)
            self.files.append(str(self.out_dir / name))
        except OutputError as exc:
            self.error = self.error or str(exc)
        self.images.append(img)
        self.subgoals.append(outcome.subgoal)
        mark = "ok" if outcome.ok else "FAILED"
        err_cm = float(np.linalg.norm(outcome.reached_position - np.asarray(outcome.goal.position))) * 100
        self.captions.append(f"{i + 1}. {outcome.subgoal}\n{mark} {err_cm:.2f} cm")
        self.seconds += time.perf_counter() - t

    def finish(self) -> dict[str, Any]:
        """The contact sheet: the initial view, then the executed steps in rows of five
        (one placement per row)."""
        sheet = self.out_dir / "contact_sheet.png"
        try:
            save_png(
                sheet,
                plan_sheet(
                    self.images[0], self.captions[0], self.images[1:], self.captions[1:], self.subgoals, scale=1
                ),
            )
        except OutputError as exc:
            self.error = self.error or str(exc)
        return {
            "initial": str(self.out_dir / "initial.png"),
            "steps": self.files,
            "contact_sheet": None if self.error else str(sheet),
        }


def _write_report(out_dir: Path, report: dict[str, Any], pics: _Pictures) -> None:
    """report.json after the arm moved: a file that could not be written (a full disk)
    is named under ``output_error`` and the report is still written if it can be; if
    it cannot, ``output_error`` says so (the command prints the report)."""
    if pics.error:
        report["output_error"] = pics.error
    try:
        write_json(out_dir / "report.json", report)
    except OutputError as exc:
        report["output_error"] = f"{exc} (report.json is not written)"


def _source(sim: "Sim", controller: str, options: RunOptions) -> ReportSource:
    """Where the run ran, for its report: the scene and the controller with its settings."""
    return ReportSource(sim.seed, sim.source, controller, dict(options.controller_options))


def _timings(t0: float, t_scene: float, episode: EpisodeResult, render_s: float, **extra: float) -> dict[str, float]:
    wall = episode.wall_time_s - render_s
    return {
        "scene_s": t_scene,
        "episode_wall_s": wall,
        "render_s": render_s,
        "sim_time_s": episode.sim_time_s,
        "real_time_factor": episode.sim_time_s / max(wall, 1e-9),
        **extra,
        "total_s": time.perf_counter() - t0,
    }


def _after_step(
    pics: "_Pictures", film: "EpisodeFilm | None", on_step: Callable[[int, StepOutcome], None] | None
) -> Callable[[int, StepOutcome], None]:
    """After each executed step: its picture, the film's caption, the caller's hook."""

    def after(i: int, outcome: StepOutcome) -> None:
        pics.after(i, outcome)
        if film is not None:
            if i >= len(film.subgoals):  # a placement planned when it started: not in the plan filmed
                film.subgoals.append(outcome.subgoal)
            film.step_done(i, outcome)
        if on_step is not None:
            on_step(i, outcome)

    return after


def _film(sim: "Sim", subgoals: list) -> "EpisodeFilm":
    return EpisodeFilm(sim, subgoals)


def _finish_film(film: "EpisodeFilm | None", episode: EpisodeResult, out_dir: Path, images: dict[str, Any]) -> float:
    """Write the film (if any) as ``EPISODE_VIDEO``, list it in ``images``; returns the
    wall time [s] spent rendering its frames during the episode."""
    if film is None:
        return 0.0
    during = film.seconds
    try:
        images["video"] = str(film.finish(out_dir / EPISODE_VIDEO, episode))
    except OutputError as exc:
        images["video_error"] = str(exc)
    return during


@output_session()
def run_oracle(
    goal: "Goal | Task",
    *,
    seed: int | None = None,
    scene: Path | None = None,
    out: Path | None = None,
    options: RunOptions = RunOptions(),
    hooks: RunHooks = RunHooks(),
) -> tuple[dict[str, Any], Path]:
    """Execute ``goal``'s true plan (a placement, or a :class:`~dreamplan.tasks.Task` of
    several done in order) in scene ``seed`` (default 0) or the MJCF file ``scene``;
    write report.json and PNGs to ``out`` (and, with ``options.video``, the executed
    episode as ``episode.gif``).

    Returns the report and the output directory. Bad input raises
    :class:`~dreamplan.errors.DreamplanError` before anything moves. Of ``options``
    (:class:`~dreamplan.execution.options.RunOptions`) the oracle uses the controller,
    its options, the step time limit [s], ``video``, ``settle`` and ``force``;
    ``hooks.on_step`` is told after each step.
    """
    t0 = time.perf_counter()
    options = options.validated()
    ctrl = options.create_controller()
    task = as_task(goal)
    stem = "oracle-" + "-then-".join(f"{g.pick}-on-{g.place}" for g in task.placements)
    sim = _scene(seed, scene, options)
    out_dir = _out(seed, scene, out, stem, OUTPUT_FILES, options)
    t_scene = time.perf_counter() - t0
    if len(task) > 1:
        return _run_oracle_task(task, sim, ctrl, out_dir, (t0, t_scene), options, hooks)
    goal = task.first
    problems = sequence_problems(task, supports({c: np.asarray(p) for c, p in sim.block_positions().items()}))
    if problems:
        raise DreamplanError(f"the goal cannot be done in this scene: {problems[0]}")
    steps = expert_plan(goal, sim.block_poses())
    pics = _Pictures(sim, out_dir)
    film = _film(sim, [s.subgoal for s in steps]) if options.video else None

    after = _after_step(pics, film, hooks.on_step)

    episode = execute_plan(
        sim,
        goal,
        [(s.subgoal, s.goal) for s in steps],
        ctrl,
        on_step=after,
        options=options,
        setup=EpisodeSetup(true_goals=[s.true_goal for s in steps]),
    )
    images = pics.finish()
    render_s = pics.seconds + _finish_film(film, episode, out_dir, images)
    report = build_report(
        episode=episode,
        plan=[s.subgoal for s in steps],
        mode="oracle",
        instruction=None,
        source=_source(sim, ctrl.name, options),
        images=images,
        timings=_timings(t0, t_scene, episode, render_s),
        extra={"out_dir": str(out_dir), "robot": sim.robot.name},
    )
    _write_report(out_dir, report, pics)
    return report, out_dir


def _run_oracle_task(
    task: Task, sim: "Sim", ctrl, out_dir: Path, started: tuple[float, float], options: RunOptions, hooks: RunHooks
) -> tuple[dict[str, Any], Path]:
    """:func:`run_oracle` for several placements: each placement's true goals computed
    from the block poses when it starts (:func:`~dreamplan.execution.sequence.execute_task`).
    ``started``: (the run's ``perf_counter`` at its start, the seconds the scene took)."""
    t0, t_scene = started
    problems = sequence_problems(task, supports({c: np.asarray(p) for c, p in sim.block_positions().items()}))
    if problems:
        raise DreamplanError(f"the placements cannot be done in order in this scene: {problems[0]}")
    plan = task_plan(task)
    pics = _Pictures(sim, out_dir)
    film = _film(sim, plan) if options.video else None
    run = execute_task(
        sim,
        task,
        plan,
        ctrl,
        loop_for=expert_loop(sim, sim.observe, CameraModel.from_sim(sim)),
        options=options,
        hooks=RunHooks(on_step=_after_step(pics, film, hooks.on_step)),
    )
    episode = run.episode
    images = pics.finish()
    render_s = pics.seconds + _finish_film(film, episode, out_dir, images)
    report = build_report(
        episode=episode,
        plan=plan,
        mode="oracle",
        instruction=None,
        source=_source(sim, ctrl.name, options),
        images=images,
        timings=_timings(t0, t_scene, episode, render_s),
        extra={"out_dir": str(out_dir), "stopped": run.stopped, "robot": sim.robot.name},
    )
    _write_report(out_dir, report, pics)
    return report, out_dir


def _tiles(plan: "ImaginedPlan", current_view: np.ndarray) -> tuple[list[np.ndarray], list[str]]:
    """The current view, then each imagined step's picture upscaled to its size, with captions."""
    side = current_view.shape[0]
    tiles, captions = [current_view], ["current observation"]
    for k, st in enumerate(plan.steps, 1):
        assert st.rgb is not None  # only a plan whose images were decoded gets a sheet (write_alternatives)
        tiles.append(repeat_pixels(st.rgb, side // st.rgb.shape[0], side // st.rgb.shape[1]))
        captions.append(f"{k}. {st.subgoal}\np = {st.probability:.2f}")
    return tiles, captions


def _plan_sheet(
    plan: "ImaginedPlan", tiles: list[np.ndarray], captions: list[str], title: str | None = None
) -> np.ndarray:
    """The contact sheet of ``_tiles``: the current view first, then the steps in rows of
    five, one placement per row (:func:`dreamplan.pictures.images.plan_sheet`)."""
    return plan_sheet(
        tiles[0], captions[0], tiles[1:], captions[1:], [st.subgoal for st in plan.steps], scale=1, title=title
    )


def write_alternatives(verdict: "Verdict", current_view: np.ndarray, out_dir: Path) -> list[str]:
    """One contact sheet per alternative of ``verdict`` (``alternative_K_contact_sheet.png``,
    K from 1: the current observation, then that reading's imagined steps in rows of five,
    one placement per row), titled with the reading and its probability; returns their paths.
    No sheet for an ok verdict of one reading: imagined_contact_sheet.png shows it."""
    files: list[str] = []
    if verdict.kind == "ok" and len(verdict.alternatives) == 1:  # imagined_contact_sheet.png shows it
        return files
    for k, alt in enumerate(verdict.alternatives, 1):
        if alt.plan is None or not alt.plan.steps or alt.plan.steps[0].rgb is None:
            continue
        tiles, captions = _tiles(alt.plan, current_view)
        name = out_dir / f"alternative_{k}_contact_sheet.png"
        reading = ", then ".join(f"{p} on {q}" for p, q in _placements(alt))
        save_png(name, _plan_sheet(alt.plan, tiles, captions, title=f"{k}. {reading} (p = {alt.probability:.2f})"))
        files.append(str(name))
    return files


def write_imagined(
    plan: "ImaginedPlan", current_view: np.ndarray, out_dir: Path, observation: "Observation | None" = None
) -> dict[str, Any]:
    """PNG per imagined step (``imagined_K_VERB.png``: imagined RGB | depth) and a contact
    sheet that starts with the current observation, the steps in rows of five (one
    placement per row, so a plan of 15 steps is three rows); returns their paths.

    With the first ``observation`` and a plan that carries imagined block positions, the
    imagined RGB of each step is its composed frame (the observation's own pixels with
    every block where the plan puts it, :mod:`dreamplan.pictures.prospection`; also
    alone as ``composed_K_VERB.png``), the learned decoder's RGB | depth go to
    ``learned_K_VERB.png``, and the contact sheet shows learned | composed frames with
    arrows for the moved blocks. Without them the imagined RGB is the decoder's."""
    side = current_view.shape[0]

    def up(img: np.ndarray) -> np.ndarray:  # pixel repetition to the observation's size
        return repeat_pixels(img, side // img.shape[0], side // img.shape[1])

    frames = cut = None
    if observation is not None and plan.imagined_blocks() is not None:
        cut = cut_scene(observation)
        # imagined_blocks() is not None: every step carries its blocks, none is left out
        frames = [compose_frame(cut, st.blocks, None, st.rgb) for st in plan.steps if st.blocks is not None]
    files, learned, tiles, captions = [], [], [current_view], ["current observation"]
    pngs: list[tuple[Path, np.ndarray]] = []  # written together at the end (save_pngs)
    for k, st in enumerate(plan.steps, 1):
        assert st.rgb is not None and st.depth is not None  # a plan whose images were decoded (_verdict_images)
        rgb, depth = up(st.rgb), up(depth_to_rgb(st.depth))
        name = f"imagined_{k}_{st.subgoal.verb}.png"
        pngs.append((out_dir / name, np.concatenate([up(frames[k - 1].rgb) if frames else rgb, depth], 1)))
        files.append(str(out_dir / name))
        if frames:
            pngs.append((out_dir / f"learned_{k}_{st.subgoal.verb}.png", np.concatenate([rgb, depth], 1)))
            learned.append(str(out_dir / f"learned_{k}_{st.subgoal.verb}.png"))
        tiles.append(rgb)
        captions.append(f"{k}. {st.subgoal}\np = {st.probability:.2f}")
    sheet = out_dir / "imagined_contact_sheet.png"
    if frames is None or cut is None:  # (cut is set exactly when frames are: for the type checker)
        save_pngs([*pngs, (sheet, _plan_sheet(plan, tiles, captions))])
        return {"steps": files, "contact_sheet": str(sheet)}

    composed = []
    for k, (st, fr) in enumerate(zip(plan.steps, frames), 1):
        name = f"composed_{k}_{st.subgoal.verb}.png"
        pngs.append((out_dir / name, up(fr.rgb)))
        composed.append(str(out_dir / name))
    save_pngs([*pngs, (sheet, prospection_sheet(plan, cut, frames, current_view, side))])
    seen = {c: None if p is None else [round(float(v), 5) for v in p.position] for c, p in cut.patches.items()}
    seen_px = {c: None if p is None else [round(float(v), 2) for v in p.pixel] for c, p in cut.patches.items()}
    return {
        "steps": files,
        "learned": learned,
        "composed": composed,
        "contact_sheet": str(sheet),
        "composer": {"observed_blocks": seen, "observed_pixels": seen_px, "moved": [list(fr.moved) for fr in frames]},
    }


def _plan_doc(
    plan: "ImaginedPlan | None",
    planner: "Planner",
    sim: "Sim",
    images: dict[str, Any],
    verdict: "Verdict | None" = None,
    instruction: str | None = None,
) -> dict[str, Any]:
    """plan.json: the plan executed or offered first (none when the verdict offers no
    reading), the verdict with its alternatives, the model and the scene."""
    if plan is not None:
        pick, place = plan.implied_goal()
        body = {**plan.as_dict(), "implied_goal": {"pick": pick, "place": place}}
        if instruction is not None and instruction != plan.instruction:
            body["planned_from"] = plan.instruction
            body["instruction"] = instruction
    else:
        body = {
            "instruction": instruction,
            "tokens": [],
            "unknown_words": [],
            "plan": [],
            "implied_goal": {"pick": None, "place": None},
            "latency_ms": 0.0,
        }
    doc = {
        "schema": PLAN_SCHEMA,
        **body,
        "model": str(planner.root),
        "model_name": planner.manifest.get("name"),
        "seed": sim.seed,
        "scene": sim.source,
        "images": images,
    }
    if verdict is not None:
        doc["verdict"] = verdict.as_dict()
        if not verdict.ok and "placements" in doc:  # what the offered plan would do: never what runs
            doc["reading_not_executed"] = doc.pop("placements")
        if verdict.unknown_words:
            doc["unknown_words"] = list(dict.fromkeys([*doc["unknown_words"], *verdict.unknown_words]))
    return doc


def _verdict_images(
    verdict: "Verdict", view: np.ndarray, out_dir: Path, observation: "Observation | None" = None
) -> dict[str, Any]:
    """The first alternative's imagined pictures (the usual files, composed frames from
    the first ``observation`` too) and one contact sheet per alternative; the paths also
    go into the verdict's alternatives in plan.json."""
    best = verdict.best
    images: dict[str, Any] = {}
    if best is not None and best.plan is not None and best.plan.steps and best.plan.steps[0].rgb is not None:
        images = write_imagined(best.plan, view, out_dir, observation)
    sheets = write_alternatives(verdict, view, out_dir)
    if sheets:
        images["alternatives"] = sheets
    return images


def _with_sheets(doc: dict[str, Any]) -> dict[str, Any]:
    for k, alt in enumerate(doc.get("verdict", {}).get("alternatives", []), 1):
        sheet = next(
            (p for p in doc["images"].get("alternatives", []) if Path(p).name == f"alternative_{k}_contact_sheet.png"),
            None,
        )
        if sheet:
            alt["contact_sheet"] = sheet
    return doc


def _scene_problems(
    obs0: "Observation", camera: "CameraModel", given: tuple[str, ...], planner: "Planner | None" = None
) -> tuple[str, ...]:
    """Why the scene looks unfamiliar: what the caller says, then what the first
    observation shows to ``planner``'s model
    (:func:`dreamplan.perception.familiarity.scene_problems_for`)."""
    return tuple(dict.fromkeys([*given, *scene_problems_for(obs0, camera, planner)]))


@dataclass(frozen=True)
class _Start:
    """What an alternative runs: ``subgoals`` (its plan, or the part of a task's plan
    that can start, :func:`~dreamplan.execution.sequence.plan_to_start`), the
    placements planned only when they start (``later``), how many of the imagined
    plan's steps run as imagined (``imagined_steps``; 0 when the first placement was
    planned again on its own) and whether the plan runs just as imagined."""

    subgoals: list[Subgoal]
    later: tuple[tuple[str, str], ...] = ()
    imagined_steps: int = 0
    as_imagined: bool = True


def _start(alt: "Alternative | None", planner: Planner, obs0: "Observation") -> _Start | None:
    """How ``alt`` runs (:class:`_Start`), or None when it cannot: no plan, or a plan
    that does not carry out its reading where no part of it can start (one placement,
    or a task whose first placement the planner does not plan right even on its own).
    A task's plan runs as imagined only when it is exactly its placements (nothing
    after the last release)."""
    if alt is None or alt.plan is None:
        return None
    subgoals = [s.subgoal for s in alt.plan.steps]
    placements = _placements(alt)
    task = Task.of(*placements)
    if runs_as_imagined(task, subgoals):
        return _Start(subgoals)
    if len(task) < 2:  # its own sentence is the one already planned from
        return None
    kept = carried_segments(task, subgoals)
    part = plan_to_start(task, subgoals, lambda: own_plan(planner, obs0, task.first))
    if part is None:
        return None
    n = sum(sg.verb == "release" for sg in part)  # placements that run first: those kept, or the first alone
    return _Start(part, tuple(placements[n:]), sum(len(p) for p in kept), as_imagined=False)


def _later_doc(start: _Start | None) -> dict[str, Any]:
    """plan.json's and report.json's word on a task's plan that does not run just as
    imagined: what runs first, and the placements planned when they start."""
    if start is None or start.as_imagined:
        return {}
    return {
        "runs_first": [sg.as_dict() for sg in start.subgoals],
        "steps_planned_now": start.imagined_steps,
        "planned_when_they_start": [{"pick": p, "place": q} for p, q in start.later],
    }


@output_session()
def imagine_plan(
    instruction: str,
    *,
    seed: int | None = None,
    scene: Path | None = None,
    model: Path | None = None,
    out: Path | None = None,
    options: RunOptions = RunOptions(),
    on_plan: Callable[[dict[str, Any], Path], None] | None = None,
) -> tuple[dict[str, Any], Path]:
    """Imagine the plan for ``instruction`` in a scene and write plan.json + pictures
    (``options.settle``: let physics settle the scene first, see
    :func:`~dreamplan.sim.loader.load_scene`; ``options.video``: also the imagined plan
    as ``imagined.gif``; ``options.force``: take over ``out``). plan.json carries the
    verdict (:func:`dreamplan.planner.verdict.decide`) with every alternative and its
    contact sheet; ``options.scene_problems``: further reasons the scene looks
    unfamiliar (the first observation is checked in any case, :func:`_scene_problems`).

    ``on_plan(doc, out_dir)`` is called once the plan and its verdict are known and
    before any picture is written (about a tenth of a second before the end), with
    plan.json as it will be except ``images``, which is empty then (the same dict, its
    pictures filled in after the call returns): the command line shows the plan first.
    plan.json itself is written, and returned, only complete."""
    sim = _scene(seed, scene, options)
    planner = _planner_for(model, sim)
    obs0 = sim.observe(planner.size)  # the first render: where none can be made, no directory is claimed yet
    out_dir = _out(seed, scene, out, f"imagine-{_slug(instruction)}", PLAN_FILES, options, command="imagine")
    camera = CameraModel.from_sim(sim)
    verdict = decide(
        planner,
        obs0,
        instruction,
        camera=camera,
        scene_problems=_scene_problems(obs0, camera, options.scene_problems, planner),
    )
    plan = verdict.best.plan if verdict.best is not None else None
    doc = _plan_doc(plan, planner, sim, {}, verdict, instruction)  # its pictures come below
    if verdict.ok:
        doc.update(_later_doc(_start(verdict.best, planner, obs0)))
    doc["out_dir"] = str(out_dir)
    if on_plan is not None:
        on_plan(doc, out_dir)
    view = render_rgb(sim, 192)
    images = _verdict_images(verdict, view, out_dir, obs0)
    if options.video and plan is not None:
        images["video"] = str(save_imagined_video(plan, view, out_dir / PLAN_VIDEO))
    doc["images"] = images
    write_json(out_dir / "plan.json", _with_sheets(doc))
    return doc, out_dir


@output_session()
def run_instruction(
    instruction: str,
    *,
    seed: int | None = None,
    scene: Path | None = None,
    model: Path | None = None,
    out: Path | None = None,
    options: RunOptions = RunOptions(),
    hooks: RunHooks = RunHooks(),
) -> tuple[dict[str, Any], Path]:
    """Imagine, judge, confirm (``hooks.confirm(plan_doc, out_dir)``; None: go ahead),
    execute, report (with ``options.video``, the executed episode also as ``episode.gif``).
    The scene is ``seed`` (default 0) or the MJCF file ``scene``; ``model``: the model
    directory (default: the shipped one); ``options``:
    :class:`~dreamplan.execution.options.RunOptions`.

    The verdict (:func:`dreamplan.planner.verdict.decide`, from the instruction and the
    first observation) decides what may run: an ``ok`` verdict executes its reading
    (after ``confirm``); any other verdict executes nothing, unless ``options.choose``
    (K, 1-based) names one of its alternatives, or, for ``ambiguous`` and
    ``unfamiliar``, ``hooks.clarify(plan_doc, out_dir)`` returns one (None: none). A run stopped by its verdict
    returns a report with ``needs_clarification`` true, a plan declined at ``confirm``
    one with ``declined`` true (both exit code 3 on the command line; a plan that does
    not carry out its reading is refused before anyone is asked, unless it is a task
    of several placements that can start: then the placements it does not carry out
    are planned when they start, :func:`~dreamplan.execution.sequence.execute_task`,
    and plan.json and the report name them as ``planned_when_they_start``). The seconds spent in
    ``confirm`` and ``clarify`` are ``timings.prompt_s`` (``total_s`` includes them).
    ``options.scene_problems``: further reasons the scene looks unfamiliar (the first
    observation is checked in any case).

    Every step is checked from the observation after it (the step monitor); with
    ``options.replan`` (the default) a failed step makes the planner plan again from
    the current observation, up to ``options.max_attempts`` attempts in all
    (:func:`~dreamplan.execution.recovery.execute_with_recovery`; ``hooks.on_attempt``
    is told after each). ``options.faults``: names from
    :data:`dreamplan.sim.faults.FAULTS` to inject (simulation only; none unless asked
    for)."""
    t0 = time.perf_counter()
    options = options.validated()
    ctrl = options.create_controller()
    choose, replan, confirm, clarify = options.choose, options.replan, hooks.confirm, hooks.clarify
    sim = _scene(seed, scene, options)
    planner = _planner_for(model, sim)
    t_scene = time.perf_counter() - t0
    obs0 = sim.observe(planner.size)  # the first render: where none can be made, no directory is claimed yet
    out_dir = _out(seed, scene, out, f"run-{_slug(instruction)}", OUTPUT_FILES + PLAN_FILES, options)
    camera = CameraModel.from_sim(sim)
    verdict = decide(
        planner,
        obs0,
        instruction,
        camera=camera,
        scene_problems=_scene_problems(obs0, camera, options.scene_problems, planner),
    )
    imagined = _verdict_images(verdict, render_rgb(sim, 192), out_dir, obs0)
    best = verdict.best
    doc = _with_sheets(_plan_doc(best.plan if best is not None else None, planner, sim, imagined, verdict, instruction))
    write_json(out_dir / "plan.json", doc)
    alt, problem, stop, declined = None, None, None, False
    start: _Start | None = None  # what alt runs
    n_alts = len(verdict.alternatives)
    prompt_s = 0.0  # the seconds the person takes to answer, kept apart

    def runs(a: "Alternative") -> _Start | None:
        """What ``a`` runs (:func:`_start`); plan.json says so when it is not just the imagined plan."""
        s = _start(a, planner, obs0)
        later = _later_doc(s)
        if later:
            doc.update(later)
            write_json(out_dir / "plan.json", doc)
        return s

    def asked(question: Callable[[dict[str, Any], Path], Any]) -> Any:
        nonlocal prompt_s
        t = time.perf_counter()
        try:
            return question(doc, out_dir)
        finally:
            prompt_s += time.perf_counter() - t

    if choose is not None and n_alts and verdict.kind in ("ok", "ambiguous", "unfamiliar"):
        if choose > n_alts:
            raise DreamplanError(
                f"--choose {choose}: the verdict ({verdict.kind}) offers {n_alts} "
                f"alternative{'s' if n_alts != 1 else ''}; choose 1-{n_alts} "
                f"(see {out_dir / 'plan.json'})"
            )
        alt = verdict.alternatives[choose - 1]
        start = runs(alt)
    elif verdict.ok:
        alt = best
        start = runs(alt) if alt is not None else None
        # a plan of which nothing can start is refused below, not offered
        if confirm is not None and start is not None and not asked(confirm):
            declined = True
            problem = "not executed: the plan was declined"
    elif verdict.kind in ("ambiguous", "unfamiliar") and clarify is not None and n_alts:
        k = asked(clarify)
        if k is not None and 1 <= k <= n_alts:
            alt = verdict.alternatives[k - 1]
            start = runs(alt)
        else:
            stop = f"not executed: {verdict.kind}: {verdict.reason} (no alternative was chosen)"
    else:
        stop = f"not executed: {verdict.kind}: {verdict.reason}"
    if alt is not None and problem is None and start is None:
        made = ", then ".join(f"{p} on {q}" for p, q in alt.plan.placements()) if alt.plan is not None else ""
        want = ", then ".join(f"{p} on {q}" for p, q in _placements(alt))
        if made == want and alt.plan is not None:  # the right placements, but not their steps
            steps = ", ".join(str(s.subgoal) for s in alt.plan.steps)
            problem = (
                f"the imagined plan for '{want}' is not its steps (align, grasp, lift, move, release for "
                f"each placement): it plans {steps}; nothing was executed"
            )
        else:
            problem = (
                f"the imagined plan does not carry out '{want}' (it would put {made or 'nothing anywhere'}); "
                "nothing was executed"
            )
    plan = alt.plan if alt is not None and alt.plan is not None else (best.plan if best is not None else None)
    pick, place = (alt.pick, alt.place) if alt is not None else (None, None)
    subgoals = start.subgoals if start is not None else [s.subgoal for s in plan.steps] if plan is not None else []
    extra = {
        "out_dir": str(out_dir),
        "imagined_plan": doc["plan"] if plan is None or best is None or plan is best.plan else plan.as_dict()["plan"],
        "imagined_images": imagined,
        "model": str(planner.root),
        "plan_latency_ms": plan.as_dict()["latency_ms"] if plan else 0.0,
        "verdict": doc["verdict"],
        "chosen_alternative": None if alt is None else 1 + list(verdict.alternatives).index(alt),
    }
    extra["robot"] = sim.robot.name
    if alt is not None:
        extra["task"] = [{"pick": p, "place": q} for p, q in _placements(alt)]
        extra.update(_later_doc(start))
    message = stop or problem  # neither is ever empty: None exactly when both are
    if message is not None:
        if stop is not None:
            extra["needs_clarification"] = True
        if declined:
            extra["declined"] = True
        report = not_executed_report(
            plan=subgoals,
            goal={"pick": pick, "place": place},
            instruction=instruction,
            source=_source(sim, ctrl.name, options),
            blocks=sim.block_positions(),
            message=message,
            timings={"total_s": time.perf_counter() - t0, "prompt_s": prompt_s},
            extra=extra,
        )
        write_json(out_dir / "report.json", report)
        return report, out_dir
    assert alt is not None and plan is not None
    goal = Goal(pick, place)  # type: ignore[arg-type]
    task = Task.of(*_placements(alt))
    pics = _Pictures(sim, out_dir)
    film = _film(sim, subgoals) if options.video else None
    actor_s = 0.0

    loop = PlannerLoop(planner, sim, alt.instruction, obs0)

    def timed(fn):
        """``fn`` (a goal_for) with its wall time added to ``actor_s``."""

        def call(sg) -> Any:
            nonlocal actor_s
            t = time.perf_counter()
            out = fn(sg)
            actor_s += time.perf_counter() - t
            return out

        return call

    goal_for = timed(loop.goal_for)

    after = _after_step(pics, film, hooks.on_step)

    executed: list = []

    def attempt_done(attempt, nxt) -> None:
        executed.extend(s.subgoal for s in attempt.episode.steps)
        if film is not None and nxt is not None:
            film.subgoals = [*executed, *nxt.subgoals]
        if hooks.on_attempt is not None:
            hooks.on_attempt(attempt, nxt)

    faults = options.faults
    injector = FaultInjector(faults, goal, sim.seed if sim.seed is not None else 0) if faults else None
    run_hooks = RunHooks(on_step=after, on_attempt=attempt_done)
    if len(task) == 1:
        run = execute_with_recovery(
            sim,
            goal,
            subgoals,
            ctrl,
            loop=ClosedLoop(goal_for, loop.observe, camera, loop.replan, injector),
            options=options,
            hooks=run_hooks,
        )
    else:

        def loop_for(g: Goal, j: int) -> ClosedLoop:
            part = PlannerLoop(planner, sim, canonical_instruction(g.pick, g.place), obs0)
            return ClosedLoop(timed(part.goal_for), loop.observe, camera, part.replan, injector, plan=part.replan)

        run = execute_task(
            sim,
            task,
            subgoals,
            ctrl,
            loop_for=loop_for,
            options=options,
            hooks=run_hooks,
            start=TaskStart(plan_missing=start is not None and not start.as_imagined),
        )
    episode = run.episode
    notes = list(run.notes)
    fired = {f["fault"] for f in run.faults}
    for name in injector.names if injector is not None else ():
        if name not in fired:  # its moment never came (a block on a tower not missed, a step not reached)
            notes.append(
                RunNote(NoteKind.FAULT_NOT_APPLIED, f"fault '{name}' was asked for but never applied in this run")
            )
    if not episode.success and run.stopped is None and not any(n.kind is NoteKind.SEEN_WITH_HAND_RISEN for n in notes):
        # every step went through, and the run failed: say why

        last = run.attempts[-1] if run.attempts else None
        seen = next((c["reason"] for c in (last.checks if last else ()) if not c.get("ok", True)), None)
        notes.append(
            RunNote(
                NoteKind.WHY_FAILED,
                ("the step monitor saw: " + seen + (" (--no-replan: nothing was done about it)" if not replan else ""))
                if seen
                else f"no step failed, but the placement ended {episode.placement_xy_m * 100:.2f} cm off in xy and "
                f"{episode.placement_z_m * 100:.2f} cm in z (limits {SUCCESS_XY_M * 100:g} / {SUCCESS_Z_M * 100:g} cm)",
            )
        )
    extra.update(
        {
            "replan": replan,
            "attempts": run.attempts_dicts(),
            "faults": list(run.faults),
            "stopped": run.stopped,
            "controller_error": run.controller_error,
            "notes": [n.text for n in notes],
        }
    )
    images = pics.finish()
    render_s = pics.seconds + _finish_film(film, episode, out_dir, images)
    report = build_report(
        episode=episode,
        plan=subgoals,
        mode="instruction",
        instruction=instruction,
        source=_source(sim, ctrl.name, options),
        images=images,
        timings=_timings(t0, t_scene, episode, render_s, actor_s=actor_s, prompt_s=prompt_s),
        extra={**extra, "executed": True},
    )
    _write_report(out_dir, report, pics)
    return report, out_dir
