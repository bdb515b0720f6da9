"""``dreamplan collect`` and ``dreamplan data stats|show``."""

from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

import typer

from dreamplan.cli._common import (
    ADDRESS_OPTION,
    BACKEND_OPTION,
    CONTROLLER_OPTION,
    MAX_EPISODES,
    MAX_WORKERS,
    STEP_TIMEOUT,
    WORKERS,
    app,
    check_range,
    check_step_timeout,
    cli_field,
    flag,
    handle_errors,
    output_file,
    parsed_as,
    print_json,
    stderr_is_terminal,
    wrote,
)
from dreamplan.cli.console import console, shown, visible
from dreamplan.cli.robots import ROBOT_OPTION
from dreamplan.execution.options import (
    DEFAULT_EXPERT_CONTROLLER,
    DEFAULT_EXPERT_NOISE,
    DEFAULT_LOOKS,
    DEFAULT_SHARD_SIZE,
    DEFAULT_TASKS,
)
from dreamplan.seeds import EVAL_SEED_START

__all__ = ["CollectArgs", "collect_cmd", "data_app", "stats_cmd", "show_cmd"]

data_app = typer.Typer(help="Inspect a collected dataset.", no_args_is_help=True)
app.add_typer(data_app, name="data")


@dataclass(frozen=True)
class CollectArgs:
    """``dreamplan collect``'s command line, parsed: one field per parameter, in ``--help`` order."""

    episodes: int = cli_field(typer.Option(..., "--episodes", help="Number of episodes (expert trials)."))
    out: Path = cli_field(typer.Option(..., "--out", help="Dataset directory (new, empty, or one to continue)."))
    workers: int = cli_field(WORKERS)
    controller: str = cli_field(
        typer.Option(DEFAULT_EXPERT_CONTROLLER, "--controller", help="Controller the expert uses.")
    )
    controller_option: Optional[List[str]] = cli_field(CONTROLLER_OPTION)
    step_timeout: float = cli_field(STEP_TIMEOUT)
    seed: int = cli_field(
        typer.Option(0, "--seed", help=f"Scene seed of episode 0; episode i uses seed + i (< {EVAL_SEED_START}).")
    )
    noise: float = cli_field(typer.Option(DEFAULT_EXPERT_NOISE, "--noise", help="Expert noise (0: exact true goals)."))
    shard_size: int = cli_field(typer.Option(DEFAULT_SHARD_SIZE, "--shard-size", help="Episodes per shard file."))
    looks: str = cli_field(
        typer.Option(
            DEFAULT_LOOKS,
            "--looks",
            help="Scene appearance: default (as always), random (drawn from "
            "the training envelope, docs/scene.md), or mixed (a quarter "
            "default, the rest random).",
        )
    )
    tasks: str = cli_field(
        typer.Option(
            DEFAULT_TASKS,
            "--tasks",
            help="What episodes ask for: single (one placement, every "
            "block on the table) or sequences (1 to 3 placements, a "
            "third of the scenes starting with a tower; docs/data.md).",
        )
    )
    as_json: bool = cli_field(flag("--json", help="Print a JSON summary on stdout, nothing else."))
    backend: str = cli_field(BACKEND_OPTION)
    address: Optional[str] = cli_field(ADDRESS_OPTION)
    robot: Optional[str] = cli_field(ROBOT_OPTION)


@app.command("collect")
@handle_errors
@parsed_as(CollectArgs)
def collect_cmd(a: CollectArgs) -> None:
    """Record demonstrations of the noisy expert. Rerun the same command to continue after an interruption."""
    # lazy: the registry and the collection load numpy and the simulation, which --help must not
    from dreamplan.control.registry import parse_options
    from dreamplan.execution.collect import CollectConfig, collect

    check_range("--seed", a.seed, 0, EVAL_SEED_START - 1, f"seeds from {EVAL_SEED_START} are reserved for evaluation")
    check_range(
        "--episodes",
        a.episodes,
        1,
        min(MAX_EPISODES, EVAL_SEED_START - max(a.seed, 0)),
        f"episode i uses scene seed {a.seed} + i; seeds from {EVAL_SEED_START} are reserved for evaluation",
    )
    check_range("--workers", a.workers, 1, MAX_WORKERS)
    check_range("--noise", a.noise, 0, 10, "sigma = noise x 6 mm per axis")
    check_range("--shard-size", a.shard_size, 1, MAX_EPISODES)
    check_step_timeout(a.step_timeout)
    cfg = CollectConfig(
        episodes=a.episodes,
        seed=a.seed,
        controller=a.controller,
        noise=a.noise,
        shard_size=a.shard_size,
        controller_options=parse_options(a.controller_option),
        step_timeout_s=a.step_timeout,
        looks=a.looks,
        tasks=a.tasks,
        robot=a.robot,
    )
    if not a.as_json and stderr_is_terminal():
        # lazy: rich's progress bars only for a run on a terminal
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        with Progress(
            TextColumn("collect"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.description}"),
            TimeRemainingColumn(),
            transient=True,
        ) as progress:
            task = progress.add_task("", total=a.episodes)
            ok = [0]

            def on_episode(done: int, total: int, meta: dict) -> None:
                ok[0] += meta["success"]
                progress.update(task, completed=done, description=f"{ok[0]} successes this run")

            man = collect(cfg, a.out, workers=a.workers, on_episode=on_episode, backend=a.backend, address=a.address)
    else:
        man = collect(cfg, a.out, workers=a.workers, backend=a.backend, address=a.address)
    c = man["counts"]
    summary = {
        "out": str(a.out),
        "complete": man["complete"],
        **c,
        "success_rate": round(c["successes"] / max(c["episodes"], 1), 4),
        "shards": len(man["shards"]),
        "resumed_with_episodes": man["resumed_with_episodes"],
        "wall_s": man["collect_wall_s_last_run"],
        "command": man["command"],
    }
    if a.as_json:
        print_json(summary)
    else:
        typer.echo(
            f"{visible(str(a.out))}: {c['episodes']} episodes ({c['successes']} successful, "
            f"{100 * summary['success_rate']:.1f} %), {c['frames']} recorded steps, "
            f"{len(man['shards'])} shards, {summary['wall_s']:.0f} s"
        )


@data_app.command("stats")
@handle_errors
def stats_cmd(
    directory: Path = typer.Argument(..., help="Dataset directory."),
    as_json: bool = flag("--json", help="Print JSON on stdout."),
) -> None:
    """Episodes, successes, steps, vocabulary, sentence lengths, families and rules, per split; the looks' envelope."""
    # lazy: the dataset's modules load numpy, which --help must not
    from dreamplan.data.shards import Dataset
    from dreamplan.data.stats import SPLITS, dataset_stats

    st = dataset_stats(Dataset(directory))
    if as_json:
        print_json(st)
        return
    from rich.table import Table  # lazy: rich's tables only when one is printed

    con = console()
    t = Table(title=f"{shown(directory)}{'' if st['complete'] else ' (incomplete: rerun the collect command)'}")
    t.add_column("", overflow="fold")
    for s in ("total", *SPLITS):
        t.add_column(s, justify="right", overflow="fold")
    cols = [st["total"]] + [st["splits"][s] for s in SPLITS]
    for label, fn in [
        ("episodes", lambda d: d["episodes"]),
        ("successes", lambda d: d["successes"]),
        ("success rate", lambda d: f"{100 * d['success_rate']:.1f} %" if d["success_rate"] is not None else "-"),
        ("steps", lambda d: d["steps"]),
        ("commands", lambda d: d["commands"]),
        ("held-out commands", lambda d: d["held_out_commands"]),
        ("vocabulary", lambda d: d["vocabulary_size"]),
        ("length median / max", lambda d: f"{d['sentence_length']['median']:g} / {d['sentence_length']['max']}"),
    ]:
        t.add_row(label, *(str(fn(d)) for d in cols))
    for k in sorted({k for d in cols for k in d.get("tasks", {})}):
        t.add_row(f"tasks: {shown(k)}", *(str(d.get("tasks", {}).get(k, 0)) for d in cols))
    keys = sorted({k for d in cols for k in (*d["families"], *d["rules"])})
    for k in keys:
        t.add_row(shown(k), *(str(d["families"].get(k, d["rules"].get(k, 0))) for d in cols))
    con.print(t)
    con.print(
        "sentence lengths (words): "
        + ", ".join(f"{k}: {v}" for k, v in st["total"]["sentence_length"]["histogram"].items())
    )
    con.print(f"test words never seen in train/val: {shown(', '.join(st['test_words_unseen_in_train_val']) or 'none')}")
    lk = st["looks"]
    lt = Table(
        title=shown(
            f"looks ({lk['mode']}): "
            + ", ".join(f"{k} {v}" for k, v in lk["kinds"].items())
            + "; table surfaces: "
            + ", ".join(f"{k} {v}" for k, v in lk["table_textures"].items())
        )
    )
    for col in ("parameter", "min", "max", "training envelope"):
        lt.add_column(col, justify="left" if col == "parameter" else "right", overflow="fold")
    for name, d in lk["parameters"].items():
        lt.add_row(shown(name), f"{d['min']:g}", f"{d['max']:g}", f"{d['envelope'][0]:g} .. {d['envelope'][1]:g}")
    con.print(lt)


@data_app.command("show")
@handle_errors
def show_cmd(
    directory: Path = typer.Argument(..., help="Dataset directory."),
    episode: int = typer.Option(..., "--episode", help="Episode index."),
    output: Path = typer.Option(..., "-o", "--output", help="PNG to write (- for stdout)."),
    force: bool = flag("--force", help="Overwrite an existing file."),
) -> None:
    """The episode's key frames as a strip, captioned with its subgoals and commands."""
    # lazy: the dataset, the pictures and tasks load numpy and PIL, which --help must not
    from dreamplan.data.shards import OBJECTS, Dataset
    from dreamplan.pictures.images import contact_sheet, save_png
    from dreamplan.tasks import VERBS, caption

    check_range("--episode", episode, 0)
    output_file(output, force)
    meta, arr = Dataset(directory, verify=False).episode(episode)
    keys = [i for i in range(len(arr["key"])) if arr["key"][i]]
    captions = []
    for i in keys:
        st = int(arr["step"][i])
        if st >= 5:
            captions.append("done\n" + ("success" if meta["success"] else "FAILED"))
            continue
        v, to, w = (int(x) for x in arr["next_subgoals"][i][0])
        said = caption(VERBS[v], OBJECTS[to], OBJECTS[w] if OBJECTS[w] != "none" else None)
        captions.append(f"next: {said}\nt={arr['time'][i]:.2f}s")
    sheet = contact_sheet([arr["rgb"][i] for i in keys], captions, scale=2)
    lines = [
        f"episode {episode}, seed {meta['seed']} ({meta['split']}): put {meta['goal']['pick']} on "
        f"{meta['goal']['place']}, {'success' if meta['success'] else 'failed'}"
    ]
    lines += [f"[{c['family']}{', held-out' if c['held_out'] else ''}] {c['text']}" for c in meta["commands"]]
    save_png(output, _with_footer(sheet, lines))
    wrote(output)


def _with_footer(image, lines: list[str]):
    import numpy as np
    from PIL import Image, ImageDraw, ImageFont

    h, w = image.shape[:2]
    out = Image.new("RGB", (max(w, 700), h + 16 * len(lines) + 8), (245, 245, 245))
    out.paste(Image.fromarray(image), (0, 0))
    d = ImageDraw.Draw(out)
    font = ImageFont.load_default()
    for k, line in enumerate(lines):
        d.text((6, h + 4 + 16 * k), line, fill=(20, 20, 20), font=font)
    return np.asarray(out)
