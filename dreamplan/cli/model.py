"""``dreamplan train`` and ``dreamplan export`` (need the train extra: torch)."""

from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

import typer

from dreamplan._deps import require
from dreamplan.backends import BACKENDS, DEFAULT_BACKEND
from dreamplan.cli._common import (
    MAX_SEED,
    MAX_WORKERS,
    app,
    check_range,
    cli_field,
    flag,
    handle_errors,
    parsed_as,
    print_json,
    stderr_is_terminal,
)
from dreamplan.cli.console import console, visible
from dreamplan.errors import DreamplanError, UnknownNameError

__all__ = ["TrainArgs", "train_cmd", "export_cmd"]


@dataclass(frozen=True)
class TrainArgs:
    """``dreamplan train``'s command line, parsed: one field per parameter, in ``--help`` order."""

    data: List[Path] = cli_field(
        typer.Option(
            ...,
            "--data",
            help="Dataset directory made by dreamplan collect; give it "
            "more than once to train on several (their seeds must not "
            "overlap).",
        )
    )
    out: Path = cli_field(typer.Option(..., "--out", help="Run directory (new, or one to resume)."))
    stage1_epochs: Optional[int] = cli_field(typer.Option(None, "--stage1-epochs", help="Override the default."))
    stage2_epochs: Optional[int] = cli_field(typer.Option(None, "--stage2-epochs", help="Override the default."))
    stage3_epochs: Optional[int] = cli_field(
        typer.Option(None, "--stage3-epochs", help="Override the default (0: no stage 3; docs/model.md).")
    )
    epoch_samples: Optional[int] = cli_field(typer.Option(None, "--epoch-samples", help="Frames per epoch."))
    seed: int = cli_field(typer.Option(0, "--seed", help="Random seed."))
    workers: Optional[int] = cli_field(
        typer.Option(
            None,
            "--workers",
            min=1,
            help="Training processes, each on its share of every batch (default 2; must divide the batch; "
            "docs/model.md).",
        )
    )
    threads: Optional[int] = cli_field(
        typer.Option(
            None,
            "--threads",
            min=1,
            help="CPU threads per training process "
            "(default 1: a resumed run is bitwise "
            "identical; above 1 needs --workers 1).",
        )
    )
    backend: str = cli_field(
        typer.Option(
            DEFAULT_BACKEND,
            "--backend",
            help="Where the training processes run: local (processes forked here) or ray (Ray Train; docs/cluster.md).",
        )
    )
    address: Optional[str] = cli_field(
        typer.Option(
            None,
            "--address",
            help="With --backend ray: HOST:PORT of a Ray cluster's head (or auto); default: a local Ray.",
        )
    )
    as_json: bool = cli_field(flag("--json", help="Quiet; print the final metrics as JSON."))


@app.command("train")
@handle_errors
@parsed_as(TrainArgs)
def train_cmd(a: TrainArgs) -> None:
    """Train a DreamCell on the CPU (three stages). Rerun the same command to resume."""
    for name, v, lo, hi in (
        ("--stage1-epochs", a.stage1_epochs, 0, 10_000),
        ("--stage2-epochs", a.stage2_epochs, 0, 10_000),
        ("--stage3-epochs", a.stage3_epochs, 0, 10_000),
        ("--epoch-samples", a.epoch_samples, 1, 10**9),
        ("--seed", a.seed, 0, MAX_SEED),
        ("--workers", a.workers, 1, MAX_WORKERS),
        ("--threads", a.threads, 1, MAX_WORKERS),
    ):
        check_range(name, v, lo, hi)
    if a.backend not in BACKENDS:
        raise UnknownNameError("backend", a.backend, BACKENDS)
    if a.address is not None and a.backend != "ray":
        raise DreamplanError("--address names a Ray cluster; use it with --backend ray")
    require("torch")
    from dreamplan.training.train import TrainConfig, train  # lazy: torch, only when training

    tc = TrainConfig(seed=a.seed)
    for name, v in (
        ("stage1_epochs", a.stage1_epochs),
        ("stage2_epochs", a.stage2_epochs),
        ("stage3_epochs", a.stage3_epochs),
        ("epoch_samples", a.epoch_samples),
        ("threads", a.threads),
        ("workers", a.workers),
    ):
        if v is not None:
            setattr(tc, name, v)
    if a.backend == "ray":
        from dreamplan.training.ray_train import train_on_ray  # lazy: Ray and torch, only on a Ray cluster

        metrics = train_on_ray(list(a.data), a.out, tc, address=a.address)
    elif not a.as_json and stderr_is_terminal():
        from rich.progress import Progress  # lazy: rich's progress bars only for a run on a terminal

        con = console(stderr=True)
        with Progress(console=con, transient=True) as progress:
            task = progress.add_task("train", total=None)

            def on_progress(ev: dict) -> None:
                if "epoch_done" in ev:
                    con.print(ev["epoch_done"])
                else:
                    progress.update(
                        task,
                        total=ev["steps"],
                        completed=ev["step"],
                        description=f"epoch {ev['epoch']}/{ev['epochs']} stage {ev['stage']} loss {ev['loss']:.3f}",
                    )

            metrics = train(list(a.data), a.out, tc, on_progress=on_progress)
    else:
        metrics = train(list(a.data), a.out, tc)
    if a.as_json:
        print_json({k: v for k, v in metrics.items() if k != "log"})
    else:
        sg = metrics["subgoal_accuracy"]
        typer.echo(
            f"done: {visible(str(a.out))}; test subgoal accuracy h=1: "
            + ", ".join(f"{k} {100 * v['by_horizon'][0]['tuple']:.1f} %" for k, v in sg.items())
        )
        typer.echo(
            "actor error with true subgoals (cm): "
            + ", ".join(f"{k} {v['mean_cm']:.2f}" for k, v in metrics["actor_error_true_subgoals"].items())
        )


@app.command("export")
@handle_errors
def export_cmd(
    run_dir: Path = typer.Argument(
        ...,
        help="Run directory made by dreamplan train, or a model directory "
        "(any format) to export again from its own dreamcell.pt.",
    ),
    out: Path = typer.Option(..., "--out", help="Model directory to write, e.g. models/dreamcell."),
    force: bool = flag("--force", help="Replace the model files in a non-empty --out."),
    as_json: bool = flag("--json", help="Print the manifest as JSON."),
) -> None:
    """Export a trained run to ONNX + manifest.json, checking parity with torch.

    Given a model directory instead (manifest.json + dreamcell.pt, no checkpoint.pt), it
    re-exports that model's weights in the current format, keeping its training record
    and metrics."""
    require("torch")
    require("onnx")
    from dreamplan.training.export import export_run, reexport_model  # lazy: torch and onnx, only when exporting

    if (run_dir / "manifest.json").is_file() and not (run_dir / "checkpoint.pt").is_file():
        man = reexport_model(run_dir, out, force=force)
    else:
        man = export_run(run_dir, out, force=force)
    if as_json:
        print_json(man)
    else:
        typer.echo(
            f"wrote {visible(str(out))}: {', '.join(man['files'])}; parity max abs diff "
            f"{max(man['parity']['max_abs_diff'].values()):.2e}, greedy plans identical"
        )
