"""``dreamplan run``: execute a task in the simulator and report what happened."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..errors import DreamplanError
from ._common import app, handle_errors, print_json, stderr_is_terminal


@app.command("run")
@handle_errors
def run_cmd(
    goal: str = typer.Option(..., "--goal", help="PICK:PLACE, e.g. red:blue: execute the true plan (oracle)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Scene seed (default 0)."),
    scene: Optional[Path] = typer.Option(None, "--scene", help="MJCF scene file instead of a seed."),
    controller: str = typer.Option("rrt-connect", "--controller", help="Registered controller (see: dreamplan controllers)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default: a new one under dreamplan-runs/)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an earlier run's files in --out."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout, nothing else."),
) -> None:
    """Execute the true plan for --goal (the published Oracle condition).

    Exit code 0: the block ended on its target; 1: the run failed; 2: bad input.
    """
    from ..run import run_oracle
    from ..tasks import parse_goal

    if seed is not None and scene is not None:
        raise DreamplanError("give either --seed or --scene, not both")
    g = parse_goal(goal)
    progress = None
    on_step = None
    if not as_json and stderr_is_terminal():
        from rich.progress import Progress

        progress = Progress(transient=True)
        task = progress.add_task(f"oracle {g.pick} on {g.place}", total=5)

        def on_step(i, outcome):  # noqa: ANN001
            progress.update(task, advance=1, description=f"{i + 1}/5 {outcome.subgoal}")

    if progress is not None:
        with progress:
            report, out_dir = run_oracle(g, seed=seed, scene=scene, controller=controller, out=out,
                                         force=force, on_step=on_step)
    else:
        report, out_dir = run_oracle(g, seed=seed, scene=scene, controller=controller, out=out, force=force)
    if as_json:
        print_json(report)
    else:
        _summary(report, out_dir)
    raise typer.Exit(code=0 if report["success"] else 1)


def _summary(report: dict, out_dir: Path) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{report['mode']}: {report['goal']['pick']} on {report['goal']['place']} "
                        f"({report['scene']}, {report['controller']})")
    for col in ("step", "subgoal", "error cm", "time s", "ok"):
        table.add_column(col)
    for i, s in enumerate(report["steps"], 1):
        held = f" with {s['with_obj']}" if s["with_obj"] else ""
        table.add_row(str(i), f"{s['verb']} {s['to_obj']}{held}", f"{s['error_cm']:.2f}",
                      f"{s['time_s']:.2f}", "yes" if s["ok"] else f"no: {s['message']}")
    con = Console()
    con.print(table)
    pe = report["placement_error_cm"]
    verdict = "[green]SUCCESS[/green]" if report["success"] else "[red]FAILED[/red]"
    con.print(f"{verdict}: placement error {pe['xy']:.2f} cm in xy, {pe['z']:.2f} cm in z "
              f"(limits 1.5 / 0.5 cm); {report['timings']['total_s']:.2f} s")
    con.print(f"report and pictures: {out_dir} (contact sheet: {report['images']['contact_sheet']})")
