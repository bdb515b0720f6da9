"""``dreamplan robots``: list the registered robots; ``dreamplan robots check``: check one."""

from __future__ import annotations

from typing import Any

import typer

from dreamplan.cli._common import app, err, flag, handle_errors, print_json
from dreamplan.cli.console import console, shown

__all__ = ["ROBOT_OPTION", "robots_app"]

#: ``--robot``, shared by every command that builds a scene
ROBOT_OPTION = typer.Option(
    None,
    "--robot",
    help="The robot: a registered name (see: dreamplan robots; default "
    "capsule-arm, or the one a --scene file names) or a robot.toml "
    "(docs/robots.md).",
)

robots_app = typer.Typer(
    help="List the registered robots (no subcommand), or check a described robot.", invoke_without_command=True
)
app.add_typer(robots_app, name="robots")


@robots_app.callback()
@handle_errors
def robots_cmd(ctx: typer.Context, as_json: bool = flag("--json", help="Print a JSON list on stdout.")) -> None:
    """List the registered robots (name, package, description, joints, the shipped model
    trained for it, which run and imagine use without --model); the default is
    capsule-arm. A robot that fails to load is named on stderr (exit 2); the others are
    listed and stay usable."""
    if ctx.invoked_subcommand is not None:
        return
    from dreamplan.planner.planner import shipped_models  # lazy: numpy and the planner's module, not for --help
    from dreamplan.robots.registry import DEFAULT_ROBOT, entries, load_all  # lazy: its entry points cost --help ~40 ms

    known = entries()
    models = shipped_models()
    loaded, errors = load_all()
    rows: list[dict[str, Any]] = [
        {
            "name": n,
            "default": n == DEFAULT_ROBOT,
            "package": known[n].package,
            "entry_point": known[n].value,
            "description": d.description,
            "arm_joints": list(d.arm_joints),
            "gripper_stroke_m": d.gripper.stroke_m,
            "shipped_model": str(models[n]) if n in models else None,  # what run and imagine use without --model
        }
        for n, d in loaded.items()
    ]
    if as_json:
        print_json(rows)
    else:
        from rich.table import Table  # lazy: rich's tables only when one is printed

        table = Table(title="dreamplan robots")
        for col in ("name", "package", "description", "joints", "shipped model"):
            table.add_column(col)
        for r in rows:
            table.add_row(
                shown(r["name"]) + (" (default)" if r["default"] else ""),
                shown(r["package"]),
                shown(r["description"]),
                str(len(r["arm_joints"])),
                shown(r["shipped_model"].rsplit("/", 1)[-1]) if r["shipped_model"] else "none (give --model)",
            )
        console().print(table)
    for e in errors:
        err(str(e))
    if errors:
        raise typer.Exit(code=2)


@robots_app.command("check")
@handle_errors
def check_cmd(
    robot: str = typer.Argument(..., help="A robot description (robot.toml) or a registered robot's name."),
    as_json: bool = flag("--json", help="Print the checks as JSON on stdout."),
) -> None:
    """Check that a robot builds into a scene, holds still, opens and closes its gripper,
    reaches the workspace, grasps and lifts a cube, and stays in the camera's view
    (docs/robots.md). Exit 0 when every check passes, 1 when one fails, 2 when the
    description cannot be read."""
    from dreamplan.robots.check import check_robot  # lazy: the check loads numpy, MuJoCo and the controllers

    report = check_robot(robot)
    if as_json:
        print_json(report.as_dict())
    else:
        from rich.table import Table  # lazy: rich's tables only when one is printed

        table = Table(title=f"dreamplan robots check: {shown(report.robot)}")
        for col in ("check", "ok", "measured"):
            table.add_column(col)
        for item in report.items:
            table.add_row(item.name, "yes" if item.ok else "NO", shown(item.detail))
        console().print(table)
        verdict = "PASSED" if report.passed else "FAILED"
        console().print(f"{verdict}: robot {shown(report.robot)} ({shown(report.source)}), {report.seconds:.1f} s")
    if not report.passed:
        raise typer.Exit(code=1)
