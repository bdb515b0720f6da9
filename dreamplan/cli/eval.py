"""``dreamplan eval``: the published tables, reproduced side by side."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from dreamplan.cli._common import (
    ADDRESS_OPTION,
    BACKEND_OPTION,
    CONTROLLER_OPTION,
    MAX_EPISODES,
    MAX_SEED,
    MAX_WORKERS,
    STEP_TIMEOUT,
    app,
    check_range,
    check_step_timeout,
    flag,
    handle_errors,
    print_json,
    stderr_is_terminal,
)
from dreamplan.cli.robots import ROBOT_OPTION
from dreamplan.execution.options import DEFAULT_CONTROLLER


@app.command("eval")
@handle_errors
def eval_cmd(
    model: Optional[List[Path]] = typer.Option(
        None, "--model", help="Model directory; repeat to compare models (default: the shipped model)."
    ),
    condition: str = typer.Option(
        "all",
        "--condition",
        help="oracle, gt-action, template, natural, all (these "
        "four), verdicts (the verdict on instructions that "
        "should and should not run), prospection (templated "
        "commands, imagined vs real), appearance (held-out "
        "looks per family), appearance:FAMILY, sequences "
        "(tasks of 1-3 placements: sequence:K:FAMILY for K "
        "1-3 and FAMILY oracle, gt-action, template, natural, "
        "and stacked), sequence:K, or a comma-separated list.",
    ),
    episodes: int = typer.Option(100, "--episodes", help="Episodes per condition."),
    seed_start: int = typer.Option(10000, "--seed-start", help="First held-out scene seed (>= 10000)."),
    workers: int = typer.Option(2, "--workers", min=1, help="Worker processes."),
    controller: str = typer.Option(DEFAULT_CONTROLLER, "--controller", help="Controller that executes the goals."),
    controller_option: Optional[List[str]] = CONTROLLER_OPTION,
    step_timeout: float = STEP_TIMEOUT,
    out: Path = typer.Option(Path("eval"), "--out", help="Output directory; rerun to resume."),
    as_json: bool = flag("--json", help="Print the aggregates as JSON on stdout."),
    record: bool = flag(
        "--record", help="Also write the results into the (single) model's manifest.json as metrics.execution_held_out."
    ),
    videos: bool = flag(
        "--videos", help="Also write a video (GIF) of each failed episode under failures/, linked from results.md."
    ),
    backend: str = BACKEND_OPTION,
    address: Optional[str] = ADDRESS_OPTION,
    fault: Optional[List[str]] = typer.Option(
        None, "--fault", help="Inject a fault into every episode: drop, miss, moved-target or slip (repeatable)."
    ),
    recovery: bool = flag(
        "--recovery", help="Re-plan after a failed step (default: open loop, as the published conditions)."
    ),
    robot: Optional[str] = ROBOT_OPTION,
) -> None:
    """Evaluate on held-out seeds; write results.json, results.md, plots and failure galleries."""
    import time

    from dreamplan.control.registry import parse_options
    from dreamplan.errors import DreamplanError
    from dreamplan.evaluation.runner import EvalConfig, expand_conditions, record_in_manifest, run_eval
    from dreamplan.planner.planner import default_model_dir
    from dreamplan.robots.registry import resolve_robot
    from dreamplan.sim.faults import parse_faults
    from dreamplan.tasks import EVAL_SEED_START

    check_range("--seed-start", seed_start, EVAL_SEED_START, MAX_SEED // 2, "the held-out scene seeds")
    check_range(
        "--episodes",
        episodes,
        1,
        MAX_EPISODES,
        "per condition: every episode's record is kept in memory, "
        f"and a condition may search up to a few times as many seeds from --seed-start",
    )
    check_range("--workers", workers, 1, MAX_WORKERS)
    check_step_timeout(step_timeout)
    conds = expand_conditions(condition)
    # the shipped model of the robot asked for (a robot TOML's own name)
    models = tuple(str(m) for m in (model or [default_model_dir(resolve_robot(robot).name if robot else None)]))
    if record and len(models) != 1:
        raise DreamplanError(f"--record writes into one model's manifest; got {len(models)} models")
    cfg = EvalConfig(
        models=models,
        conditions=conds,
        episodes=episodes,
        seed_start=seed_start,
        controller=controller,
        controller_options=parse_options(controller_option),
        step_timeout_s=step_timeout,
        faults=parse_faults(fault or ()),
        recovery=recovery,
        robot=robot,
    )
    t0 = time.perf_counter()
    if not as_json and stderr_is_terminal():
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        with Progress(
            TextColumn("eval"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=True
        ) as progress:
            task = progress.add_task("", total=len(cfg.jobs()))
            res = run_eval(
                cfg,
                out,
                workers=workers,
                backend=backend,
                address=address,
                on_episode=lambda d, t, r: progress.update(task, completed=d),
                videos=videos,
            )
    else:
        res = run_eval(cfg, out, workers=workers, backend=backend, address=address, videos=videos)
    if record:
        where = f" --model {model[0]}" if model else ""
        cmd = (
            f"dreamplan eval{where} --condition {condition} --episodes {episodes} --seed-start {seed_start} "
            f"{cfg.controller_args()} --out {out} --record"
        )
        record_in_manifest(res, cfg, cmd)
    if as_json:
        print_json(res)
        return
    from dreamplan.cli.console import console, shown, visible
    from rich.table import Table

    t = Table(title=f"dreamplan eval ({time.perf_counter() - t0:.0f} s)")
    for col in ("condition", "success %", "95 % CI", "goal error cm per step (sequences: placements in order)"):
        t.add_column(col, overflow="fold")
    for key, e in res.items():
        if e["condition"] == "verdicts":
            v = e["verdicts"]["overall"]
            cal = e["verdicts"]["calibration"]
            typer.echo(
                f"{key}: verdict accuracy {100 * v['verdict_accuracy']['rate']:.1f} %, wrong executions "
                f"{100 * v['wrong_executions']['rate']:.2f} %, false refusals "
                f"{100 * (v['false_refusals']['rate'] or 0):.2f} %, ECE "
                + ("-" if cal["ece"] is None else f"{cal['ece']:.4f}")
            )
            continue
        if "sequence" in e:  # a task of several placements: how far it got, in order
            detail = (
                "placements in order % "
                + ", ".join(f"{100 * p['rate']:.1f}" for p in e["sequence"]["in_order"])
                + f"; in a row {e['sequence']['in_a_row_mean']:.2f}"
            )
        else:
            detail = ", ".join("-" if v is None else f"{v:.2f}" for v in e["step_error_cm"])
        t.add_row(
            shown(key),
            f"{100 * e['success_rate']:.1f} ({e['successes']}/{e['episodes']})",
            f"{100 * e['ci95'][0]:.1f}-{100 * e['ci95'][1]:.1f}",
            detail,
        )
    console().print(t)
    plots = [str(out / p) for p in ("success.png", "accuracy_by_horizon.png", "sequences.png") if (out / p).is_file()]
    typer.echo(visible(f"tables: {out / 'results.md'}; plots: {', '.join(plots) or 'none'}"))
