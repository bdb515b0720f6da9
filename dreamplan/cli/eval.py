"""``dreamplan eval``: the published tables, reproduced side by side."""

from dataclasses import dataclass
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
    WORKERS,
    app,
    check_range,
    check_step_timeout,
    cli_field,
    flag,
    handle_errors,
    parsed_as,
    print_json,
    stderr_is_terminal,
)
from dreamplan.cli.console import console, shown, visible
from dreamplan.cli.robots import ROBOT_OPTION
from dreamplan.errors import DreamplanError
from dreamplan.execution.options import DEFAULT_CONTROLLER, DEFAULT_EVAL_EPISODES
from dreamplan.seeds import EVAL_SEED_START

__all__ = ["EvalArgs", "eval_cmd"]


@dataclass(frozen=True)
class EvalArgs:
    """``dreamplan eval``'s command line, parsed: one field per parameter, in ``--help`` order."""

    model: Optional[List[Path]] = cli_field(
        typer.Option(None, "--model", help="Model directory; repeat to compare models (default: the shipped model).")
    )
    condition: str = cli_field(
        typer.Option(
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
        )
    )
    episodes: int = cli_field(typer.Option(DEFAULT_EVAL_EPISODES, "--episodes", help="Episodes per condition."))
    seed_start: int = cli_field(
        typer.Option(EVAL_SEED_START, "--seed-start", help=f"First held-out scene seed (>= {EVAL_SEED_START}).")
    )
    workers: int = cli_field(WORKERS)
    controller: str = cli_field(
        typer.Option(DEFAULT_CONTROLLER, "--controller", help="Controller that executes the goals.")
    )
    controller_option: Optional[List[str]] = cli_field(CONTROLLER_OPTION)
    step_timeout: float = cli_field(STEP_TIMEOUT)
    out: Path = cli_field(typer.Option(Path("eval"), "--out", help="Output directory; rerun to resume."))
    as_json: bool = cli_field(flag("--json", help="Print the aggregates as JSON on stdout."))
    record: bool = cli_field(
        flag(
            "--record",
            help="Also write the results into the (single) model's manifest.json as metrics.execution_held_out.",
        )
    )
    videos: bool = cli_field(
        flag(
            "--videos", help="Also write a video (GIF) of each failed episode under failures/, linked from results.md."
        )
    )
    backend: str = cli_field(BACKEND_OPTION)
    address: Optional[str] = cli_field(ADDRESS_OPTION)
    fault: Optional[List[str]] = cli_field(
        typer.Option(
            None, "--fault", help="Inject a fault into every episode: drop, miss, moved-target or slip (repeatable)."
        )
    )
    recovery: bool = cli_field(
        flag("--recovery", help="Re-plan after a failed step (default: open loop, as the published conditions).")
    )
    robot: Optional[str] = cli_field(ROBOT_OPTION)


@app.command("eval")
@handle_errors
@parsed_as(EvalArgs)
def eval_cmd(a: EvalArgs) -> None:
    """Evaluate on held-out seeds; write results.json, results.md, plots and failure galleries."""
    import time

    # lazy: these load numpy, onnxruntime's planner module and the simulation, which --help must not
    from dreamplan.control.registry import parse_options
    from dreamplan.evaluation.runner import EvalConfig, expand_conditions, record_in_manifest, run_eval
    from dreamplan.planner.planner import default_model_dir
    from dreamplan.robots.registry import resolve_robot
    from dreamplan.sim.faults import parse_faults

    check_range("--seed-start", a.seed_start, EVAL_SEED_START, MAX_SEED // 2, "the held-out scene seeds")
    check_range(
        "--episodes",
        a.episodes,
        1,
        MAX_EPISODES,
        "per condition: every episode's record is kept in memory, "
        "and a condition may search up to a few times as many seeds from --seed-start",
    )
    check_range("--workers", a.workers, 1, MAX_WORKERS)
    check_step_timeout(a.step_timeout)
    conds = expand_conditions(a.condition)
    # the shipped model of the robot asked for (a robot TOML's own name)
    models = tuple(str(m) for m in (a.model or [default_model_dir(resolve_robot(a.robot).name if a.robot else None)]))
    if a.record and len(models) != 1:
        raise DreamplanError(f"--record writes into one model's manifest; got {len(models)} models")
    cfg = EvalConfig(
        models=models,
        conditions=conds,
        episodes=a.episodes,
        seed_start=a.seed_start,
        controller=a.controller,
        controller_options=parse_options(a.controller_option),
        step_timeout_s=a.step_timeout,
        faults=parse_faults(a.fault or ()),
        recovery=a.recovery,
        robot=a.robot,
    )
    t0 = time.perf_counter()
    if not a.as_json and stderr_is_terminal():
        # lazy: rich's progress bars only for a run on a terminal
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        with Progress(
            TextColumn("eval"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=True
        ) as progress:
            task = progress.add_task("", total=len(cfg.jobs()))
            res = run_eval(
                cfg,
                a.out,
                workers=a.workers,
                backend=a.backend,
                address=a.address,
                on_episode=lambda d, t, r: progress.update(task, completed=d),
                videos=a.videos,
            )
    else:
        res = run_eval(cfg, a.out, workers=a.workers, backend=a.backend, address=a.address, videos=a.videos)
    if a.record:
        where = f" --model {a.model[0]}" if a.model else ""
        cmd = (
            f"dreamplan eval{where} --condition {a.condition} --episodes {a.episodes} --seed-start {a.seed_start} "
            f"{cfg.controller_args()} --out {a.out} --record"
        )
        record_in_manifest(res, cfg, cmd)
    if a.as_json:
        print_json(res)
        return
    from rich.table import Table  # lazy: rich's tables only when one is printed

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
    plots = [
        str(a.out / p) for p in ("success.png", "accuracy_by_horizon.png", "sequences.png") if (a.out / p).is_file()
    ]
    typer.echo(visible(f"tables: {a.out / 'results.md'}; plots: {', '.join(plots) or 'none'}"))
