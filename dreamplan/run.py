"""Running a task end to end and writing its artifacts (report, pictures).

:func:`run_oracle` executes the true plan of a goal without any model: the
published Oracle condition.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .episode import StepOutcome, run_episode
from .expert import expert_plan
from .io import prepare_out_dir, write_json
from .loader import load_scene
from .registry import create
from .report import build_report
from .tasks import Goal

__all__ = ["OUTPUT_FILES", "VIEW_SIZE", "run_oracle"]

OUTPUT_FILES = ["report.json", "initial.png", "step*_*.png", "contact_sheet.png"]
VIEW_SIZE = 256  #: side of the pictures written for people [px]


def run_oracle(goal: Goal, *, seed: int | None = None, scene: Path | None = None,
               controller: str = "rrt-connect", out: Path | None = None, force: bool = False,
               on_step: Callable[[int, StepOutcome], None] | None = None) -> tuple[dict[str, Any], Path]:
    """Execute ``goal``'s true plan; write report.json and PNGs to ``out``.

    Returns the report and the output directory. Bad input raises
    :class:`~dreamplan.errors.DreamplanError` before anything moves.
    """
    from .render import contact_sheet, render_rgb, save_png

    t0 = time.perf_counter()
    ctrl = create(controller)
    if seed is None and scene is None:
        seed = 0
    stem = f"oracle-{goal.pick}-on-{goal.place}-" + (f"seed{seed}" if scene is None else Path(scene).stem)
    sim = load_scene(seed=seed if scene is None else None, path=scene)
    out_dir = prepare_out_dir(out, default_stem=stem, owned=OUTPUT_FILES, force=force)
    t_scene = time.perf_counter() - t0

    steps = expert_plan(goal, sim.block_poses())
    plan = [(s.subgoal, s.goal) for s in steps]
    pictures = [render_rgb(sim, VIEW_SIZE)]
    captions = ["initial"]
    save_png(out_dir / "initial.png", pictures[0])
    step_files: list[str] = []
    render_s = 0.0

    def after(i: int, outcome: StepOutcome) -> None:
        nonlocal render_s
        t = time.perf_counter()
        img = render_rgb(sim, VIEW_SIZE)
        name = f"step{i + 1}_{outcome.subgoal.verb}.png"
        save_png(out_dir / name, img)
        step_files.append(str(out_dir / name))
        pictures.append(img)
        mark = "ok" if outcome.result.reached else "FAILED"
        captions.append(f"{i + 1}. {outcome.subgoal}\n{mark} {outcome.result.position_error_m * 100:.2f} cm")
        render_s += time.perf_counter() - t
        if on_step is not None:
            on_step(i, outcome)

    episode = run_episode(sim, goal, plan, ctrl, true_goals=[s.true_goal for s in steps], on_step=after)
    sheet = out_dir / "contact_sheet.png"
    save_png(sheet, contact_sheet(pictures, captions, scale=1))
    total = time.perf_counter() - t0
    report = build_report(
        episode=episode, plan=[s.subgoal for s in steps], mode="oracle", instruction=None,
        seed=sim.seed, scene=sim.source, controller=ctrl.name,
        images={"initial": str(out_dir / "initial.png"), "steps": step_files, "contact_sheet": str(sheet)},
        timings={
            "scene_s": t_scene,
            "episode_wall_s": episode.wall_time_s - render_s,
            "render_s": render_s,
            "sim_time_s": episode.sim_time_s,
            "real_time_factor": episode.sim_time_s / max(episode.wall_time_s - render_s, 1e-9),
            "total_s": total,
        },
        extra={"out_dir": str(out_dir)},
    )
    write_json(out_dir / "report.json", report)
    return report, out_dir
