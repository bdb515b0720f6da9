"""``dreamplan scene save|show``: write or render a scene."""

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import typer

from dreamplan._deps import mujoco as _mujoco
from dreamplan.cli._common import (
    MAX_SEED,
    app,
    check_range,
    cli_field,
    flag,
    handle_errors,
    output_file,
    parsed_as,
    wrote,
)
from dreamplan.cli.robots import ROBOT_OPTION
from dreamplan.errors import OutputError
from dreamplan.seeds import EVAL_SEED_START

__all__ = ["scene_app", "save", "ShowArgs", "show"]

_VIEWS = ("workspace", "overview")  #: the cameras scene show renders from

_ARRANGEMENT = typer.Option(
    "flat",
    "--arrangement",
    help="How the blocks start: flat (all on the table) or stacked (a tower of two or three blocks).",
)
_FORCE = flag("--force", help="Overwrite an existing file.")

scene_app = typer.Typer(help="Write a seeded scene as editable MJCF, or render a scene.", no_args_is_help=True)
app.add_typer(scene_app, name="scene")


@scene_app.command("save")
@handle_errors
def save(
    seed: int = typer.Option(..., "--seed", help="Scene seed (>= 0)."),
    output: Path = typer.Option(..., "-o", "--output", help="MJCF file to write (- for stdout)."),
    force: bool = _FORCE,
    look: str = typer.Option(
        "default",
        "--look",
        help="Appearance: default (as always), random (drawn from the "
        f"training envelope; for seeds >= {EVAL_SEED_START} a held-out look), "
        "held-out:FAMILY or outside:FAMILY (FAMILY: table, light, "
        "camera, block); docs/scene.md.",
    ),
    arrangement: str = _ARRANGEMENT,
    robot: Optional[str] = ROBOT_OPTION,
) -> None:
    """Write the seeded scene as a self-contained MJCF file you can edit and load with --scene."""
    # lazy: the simulation's modules load numpy (and MuJoCo to build a scene), which --help must not; io and the
    # robots' registry (its entry points) cost --help ~50 ms
    from dreamplan.io import atomic_write_text, is_stdout, write_stdout_bytes
    from dreamplan.robots.registry import resolve_robot
    from dreamplan.sim.loader import random_scene_xml
    from dreamplan.sim.scene import ARRANGEMENTS, look_from_spec

    check_range("--seed", seed, 0, MAX_SEED)
    look_from_spec(max(seed, 0), look)  # an unknown look or arrangement: refused before anything is written
    if arrangement not in ARRANGEMENTS:
        raise OutputError(f"unknown arrangement {arrangement!r}; choose one of {', '.join(ARRANGEMENTS)}")
    desc = resolve_robot(robot)  # an unknown robot: refused before anything is written
    target = output_file(output, force)
    xml = random_scene_xml(seed, look, arrangement, desc)
    if is_stdout(target):
        write_stdout_bytes(xml.encode("utf-8"), "text")
    else:
        atomic_write_text(target, xml)
    wrote(output)


@dataclass(frozen=True)
class ShowArgs:
    """``dreamplan scene show``'s command line, parsed: one field per parameter, in ``--help`` order."""

    output: Path = cli_field(typer.Option(..., "-o", "--output", help="PNG file to write (- for stdout)."))
    seed: Optional[int] = cli_field(typer.Option(None, "--seed", help="Scene seed (default 0)."))
    look: Optional[str] = cli_field(
        typer.Option(None, "--look", help="Appearance of a seeded scene (as in scene save).")
    )
    arrangement: str = cli_field(_ARRANGEMENT)
    scene: Optional[Path] = cli_field(typer.Option(None, "--scene", help="MJCF scene file instead of a seed."))
    size: int = cli_field(typer.Option(480, "--size", min=32, max=2048, help="Image side [px]."))
    force: bool = cli_field(_FORCE)
    settle: bool = cli_field(
        flag("--settle", help="Let physics settle the scene (1 s, arm still) before checking and rendering it.")
    )
    robot: Optional[str] = cli_field(ROBOT_OPTION)
    view: str = cli_field(
        typer.Option(
            _VIEWS[0],
            "--view",
            help="workspace (the camera the planner sees through) or overview (beside the table: the whole robot).",
        )
    )


@scene_app.command("show")
@handle_errors
@parsed_as(ShowArgs)
def show(a: ShowArgs) -> None:
    """Render a scene from the workspace camera (or the overview camera) to a PNG."""
    # lazy: the simulation, the camera and the pictures load numpy, MuJoCo and PIL, which --help must not
    from dreamplan.pictures.images import save_png
    from dreamplan.sim.camera import render_rgb
    from dreamplan.sim.loader import load_scene

    check_range("--seed", a.seed, 0, MAX_SEED)
    if a.seed is not None and a.scene is not None:
        raise OutputError("give either --seed or --scene, not both")
    if a.look is not None and a.scene is not None:
        raise OutputError("a scene file carries its own look; give --look only with --seed")
    if a.arrangement != _ARRANGEMENT.default and a.scene is not None:
        raise OutputError("a scene file holds its own arrangement; give --arrangement only with --seed")
    if a.view not in _VIEWS:
        raise OutputError(f"unknown view {a.view!r}; choose workspace or overview")
    target = output_file(a.output, a.force)
    sim = load_scene(
        seed=None if a.scene else (a.seed if a.seed is not None else 0),
        path=a.scene,
        settle=a.settle,
        look=a.look,
        robot=a.robot,
        **({"arrangement": a.arrangement} if a.scene is None else {}),
    )
    if a.view == "overview":
        _to_overview(sim)
    save_png(target, render_rgb(sim, a.size))
    wrote(a.output)


def _to_overview(sim) -> None:  # noqa: ANN001
    """Move ``sim``'s workspace camera to the overview pose (a picture of the whole robot)."""
    import numpy as np

    from dreamplan.sim.scene import OVERVIEW_FOVY, overview_pose  # lazy: the scene's module loads numpy

    mj = _mujoco()
    pos, rot = overview_pose()
    quat = np.zeros(4)
    mj.mju_mat2Quat(quat, rot.reshape(9))
    c = sim.camera
    sim.model.cam_pos[c], sim.model.cam_quat[c], sim.model.cam_fovy[c] = pos, quat, OVERVIEW_FOVY
    mj.mj_forward(sim.model, sim.data)
