"""``dreamplan collect``: record demonstrations of the noisy expert, resumably.

Episode ``i`` of a collection with base seed ``S`` uses scene seed ``S + i``; its
goal, expert noise and commands come from generators seeded by that scene seed, so
every episode is fully determined by the config and its index, whichever worker
computes it and however often the command was interrupted. Episodes are grouped in
shards of ``shard_size``; a shard is written (atomically) once all of its episodes
exist, then the manifest is rewritten (atomically) to list it. A rerun of the same
command verifies the listed shards, skips them and computes only the rest.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from dreamplan import __version__
from dreamplan.backends import DEFAULT_BACKEND, DEFAULT_WORKERS, Backend, open_backend
from dreamplan.control.expert import ExpertStep, expert_plan
from dreamplan.control.registry import create
from dreamplan.data.shards import (
    FORMAT,
    OBJECTS,
    PAD,
    DatasetError,
    EpisodeRecord,
    read_dataset_manifest,
    sha256_file,
    shard_name,
    split_of,
    write_shard,
)
from dreamplan.errors import DreamplanError, OutputError
from dreamplan.execution.episode import EpisodeResult, EpisodeSetup, execute_plan
from dreamplan.execution.options import (
    DEFAULT_EXPERT_CONTROLLER,
    DEFAULT_EXPERT_NOISE,
    DEFAULT_LOOKS,
    DEFAULT_SHARD_SIZE,
    DEFAULT_STEP_TIMEOUT_S,
    DEFAULT_TASKS,
    RunOptions,
    check_step_timeout,
)
from dreamplan.io import write_json
from dreamplan.language.generator import SceneFacts, generate_commands
from dreamplan.language.sequences import sequence_commands
from dreamplan.outdir import claim_out_dir, output_session, user_entries
from dreamplan.robots.registry import resolve_robot
from dreamplan.sim.camera import OBS_SIZE, CameraModel
from dreamplan.sim.loader import load_scene
from dreamplan.sim.look import LOOK_MODES
from dreamplan.sim.scene import sample_layout
from dreamplan.sim.simulator import CONTROL_DT
from dreamplan.tasks import (
    COLOURS,
    EVAL_SEED_START,
    HORIZON,
    MAX_HORIZON,
    SUCCESS_XY_M,
    SUCCESS_Z_M,
    VERBS,
    Task,
    is_success,
    random_goal,
    random_task,
    task_errors,
)

__all__ = ["CollectConfig", "TASK_MODES", "episode_task", "record_episode", "collect"]

# settings whose default changed when they were introduced: what a dataset without them was collected with
_BEFORE_SETTING = {"looks": "default"}

TASK_MODES = ("single", "sequences")  #: what a collection's episodes ask for (``--tasks``)
STACKED_SHARE = 0.35  #: sequences: share of scenes that start with a tower (decided by each seed)
SEQUENCE_K = ((1, 0.0, 0.40), (2, 0.55, 0.35), (3, 0.45, 0.25))  #: sequences: (k, P(k) flat start, P(k) stacked start)


@dataclass(frozen=True)
class CollectConfig:
    """Everything that determines a dataset's content.

    noise: expert noise (see :mod:`dreamplan.control.expert`); record_every_s: simulated time
    between recorded frames [s] (plus one frame at every step boundary); obs_size:
    image side [px]; controller_options: settings passed to the controller's
    constructor (``--controller-option``); step_timeout_s: wall-time limit of one
    controller step [s].
    """

    episodes: int
    seed: int = 0
    controller: str = DEFAULT_EXPERT_CONTROLLER
    noise: float = DEFAULT_EXPERT_NOISE
    shard_size: int = DEFAULT_SHARD_SIZE
    obs_size: int = OBS_SIZE
    record_every_s: float = 0.25
    n_templated: int = 2
    n_natural: int = 3
    controller_options: dict[str, Any] = field(default_factory=dict)
    step_timeout_s: float = DEFAULT_STEP_TIMEOUT_S
    looks: str = DEFAULT_LOOKS
    tasks: str = DEFAULT_TASKS
    robot: str | None = None  #: the robot (a registered name or a robot TOML path; None: the capsule arm)

    def validate(self) -> None:
        if self.robot is not None:
            resolve_robot(self.robot)  # an unknown robot or a bad description: refused before any work
        if self.episodes <= 0:
            raise DreamplanError(f"--episodes must be a positive number, got {self.episodes}")
        if self.seed < 0:
            raise DreamplanError(f"--seed must be >= 0, got {self.seed}")
        last = self.seed + self.episodes - 1
        if last >= EVAL_SEED_START:
            raise DreamplanError(
                f"this collection would use scene seeds {self.seed}..{last}, but seeds {EVAL_SEED_START} and up "
                f"are reserved for evaluation; use at most {EVAL_SEED_START - self.seed} episodes from seed "
                f"{self.seed}"
            )
        if self.shard_size <= 0:
            raise DreamplanError(f"--shard-size must be positive, got {self.shard_size}")
        if self.noise < 0:
            raise DreamplanError(f"--noise must be >= 0, got {self.noise}")

        if self.looks not in LOOK_MODES:
            raise DreamplanError(f"--looks must be one of {', '.join(LOOK_MODES)}, got {self.looks!r}")
        if self.tasks not in TASK_MODES:
            raise DreamplanError(f"--tasks must be one of {', '.join(TASK_MODES)}, got {self.tasks!r}")
        check_step_timeout(self.step_timeout_s)

    def command(self, out: Path) -> str:
        return (
            f"dreamplan collect --episodes {self.episodes} --out {out} --seed {self.seed} "
            f"--controller {self.controller} --noise {self.noise:g} --shard-size {self.shard_size}"
            + "".join(f" --controller-option {k}={v}" for k, v in self.controller_options.items())
            + (f" --step-timeout {self.step_timeout_s:g}" if self.step_timeout_s != DEFAULT_STEP_TIMEOUT_S else "")
            + f" --looks {self.looks}"
            + (f" --tasks {self.tasks}" if self.tasks != DEFAULT_TASKS else "")
            + (f" --robot {self.robot}" if self.robot is not None else "")
        )


def _plan_rows(plan, true_goals) -> tuple[np.ndarray, np.ndarray]:
    sub = np.array(
        [[VERBS.index(s.verb), OBJECTS.index(s.to_obj), OBJECTS.index(s.with_obj or "none")] for s in plan],
        dtype=np.int8,
    )
    goals = np.array([[*g.position, *g.quaternion, g.gripper] for g in true_goals], dtype=np.float32)
    return sub, goals


def _window(sub: np.ndarray, goals: np.ndarray, step: int, width: int = HORIZON) -> tuple[np.ndarray, np.ndarray]:
    """Subgoals and goals from ``step`` on, padded to ``width``."""
    s = np.full((width, 3), PAD, dtype=np.int8)
    g = np.zeros((width, 8), dtype=np.float32)
    k = max(0, min(width, len(sub) - step))
    s[:k], g[:k] = sub[step : step + k], goals[step : step + k]
    return s, g


def episode_task(cfg: CollectConfig, seed: int) -> tuple["Task", str]:
    """(task, arrangement) of scene ``seed`` in a collection of ``cfg``: one random
    placement on a flat scene (``single``), or 1 to 3 placements that can be done in
    order, a share of the scenes starting with a tower (``sequences``)."""
    if cfg.tasks == "single":
        return Task((random_goal(np.random.default_rng([seed, 2])),)), "flat"
    rng = np.random.default_rng([seed, 5])
    arrangement = "stacked" if rng.uniform() < STACKED_SHARE else "flat"
    below: dict[str, str | None] = {c: None for c in COLOURS}
    below.update(sample_layout(seed, arrangement).stacked_on)
    p = np.array([row[2 if arrangement == "stacked" else 1] for row in SEQUENCE_K])
    k = int(rng.choice([row[0] for row in SEQUENCE_K], p=p / p.sum()))
    if arrangement == "stacked" and k == 1 and rng.uniform() < 0.5:  # on top of the tower: the stacked-start case
        top = next(c for c in COLOURS if below[c] is not None and c not in below.values())
        picks = [c for c in COLOURS if below[c] is None and c not in below.values()]
        if picks:
            return Task.of((picks[int(rng.integers(len(picks)))], top)), arrangement
    for kk in range(k, 0, -1):
        try:
            return random_task(rng, kk, below), arrangement
        except DreamplanError:
            continue
    raise DreamplanError(f"scene {seed}: no task can be done")  # pragma: no cover - one placement always can


def record_episode(cfg: CollectConfig, index: int) -> EpisodeRecord:
    """Run and record episode ``index`` of ``cfg`` (pure function of its arguments)."""
    seed = cfg.seed + index
    split = split_of(seed)
    task, arrangement = episode_task(cfg, seed)
    width = HORIZON if cfg.tasks == "single" else MAX_HORIZON
    sim = load_scene(seed=seed, look=cfg.looks, arrangement=arrangement, robot=cfg.robot)
    goal = task.first
    facts = SceneFacts.from_sim(sim)
    if len(task) == 1:
        commands = generate_commands(
            goal,
            np.random.default_rng([seed, 4]),
            facts,
            n_templated=cfg.n_templated,
            n_natural=cfg.n_natural,
            allow_held_out=(split == "test"),
        )
    else:
        commands = sequence_commands(
            task,
            np.random.default_rng([seed, 4]),
            facts,
            n_templated=cfg.n_templated,
            n_natural=cfg.n_natural,
            allow_held_out=(split == "test"),
            stacked_on=sample_layout(seed, arrangement).stacked_on,
        )
    expert_rng = np.random.default_rng([seed, 3])

    frames: dict[str, list] = {
        k: [] for k in ("rgb", "depth", "joints", "step", "key", "time", "next_subgoals", "next_goals", "blocks")
    }
    state = {"step": 0, "periods": 0, "base": 0}
    every = max(1, int(round(cfg.record_every_s / CONTROL_DT)))

    def snap(key: bool) -> None:
        obs = sim.observe(cfg.obs_size)
        bp = sim.block_poses()
        frames["rgb"].append(obs.rgb)
        frames["depth"].append(np.round(obs.depth * 65535).astype(np.uint16))
        frames["joints"].append(obs.joints)
        frames["step"].append(state["step"])
        frames["key"].append(key)
        frames["time"].append(sim.time)
        frames["blocks"].append(np.array([[*bp[c].position, *bp[c].quaternion] for c in COLOURS]))

    def periodic(_sim) -> None:
        state["periods"] += 1
        if state["periods"] % every == 0:
            snap(False)

    def boundary(i, _outcome) -> None:
        state["step"] = state["base"] + i + 1
        state["periods"] = 0
        snap(True)

    snap(True)
    sim.observers.append(periodic)
    controller = create(cfg.controller, **cfg.controller_options)
    # placement by placement: the expert's goals come from the blocks where they are when it starts
    steps: list[ExpertStep] = []
    episodes: list[EpisodeResult] = []
    placements_ok: list[bool] = []
    for n, g in enumerate(task.placements):
        state["base"] = len(steps)
        part = expert_plan(g, sim.block_poses(), noise=cfg.noise, rng=expert_rng)
        ep = execute_plan(
            sim,
            g,
            [(s.subgoal, s.goal) for s in part],
            controller,
            on_step=boundary,
            options=RunOptions(step_timeout_s=cfg.step_timeout_s),
            setup=EpisodeSetup(
                true_goals=[s.true_goal for s in part],
                pauses=[s.pause_s for s in part],
                retreat_first=n > 0,
                release_retry=False,
            ),
        )  # a demonstration keeps the goals it records
        steps += part
        episodes.append(ep)
        placements_ok.append(bool(ep.success))  # the placement criterion right after it
        if not placements_ok[-1]:
            break
    sim.observers.clear()
    final = sim.block_positions()
    errors = task_errors(task, final)
    success = len(placements_ok) == len(task) and all(placements_ok) and all(is_success(*e) for e in errors.values())
    worst = max(errors.values(), key=lambda e: (e[0] > SUCCESS_XY_M or e[1] > SUCCESS_Z_M, e[0] + e[1]))
    sub, true_goals = _plan_rows([s.subgoal for s in steps], [s.true_goal for s in steps])
    windows = [_window(sub, true_goals, int(t), width) for t in frames["step"]]
    frames["next_subgoals"] = [w[0] for w in windows]
    frames["next_goals"] = [w[1] for w in windows]
    arrays: dict[str, np.ndarray] = {
        "rgb": np.stack(frames["rgb"]).astype(np.uint8),
        "depth": np.stack(frames["depth"]).astype(np.uint16),
        "joints": np.stack(frames["joints"]).astype(np.float32),
        "step": np.array(frames["step"], dtype=np.int8),
        "key": np.array(frames["key"], dtype=bool),
        "time": np.array(frames["time"], dtype=np.float32),
        "next_subgoals": np.stack(frames["next_subgoals"]).astype(np.int8),
        "next_goals": np.stack(frames["next_goals"]).astype(np.float32),
        "blocks": np.stack(frames["blocks"]).astype(np.float32),
    }
    meta = {
        "index": index,
        "seed": seed,
        "split": split,
        "goal": goal.as_dict(),
        "success": bool(success),
        "placement_error_cm": [round(worst[0] * 100, 4), round(worst[1] * 100, 4)],
        "steps_ok": [bool(s.ok) for e in episodes for s in e.steps],
        "steps_skipped": [i + 5 * n for n, e in enumerate(episodes) for i, _ in e.skipped],
        "executed_goals": [
            [round(float(v), 6) for v in (*s.goal.position, *s.goal.quaternion, s.goal.gripper)] for s in steps
        ],
        "commands": [c.as_dict() for c in commands],
        "frames": int(len(arrays["rgb"])),
        "look": sim.look.as_dict() if sim.look is not None else None,
        "camera": CameraModel.from_sim(sim).as_dict(),
    }
    if cfg.tasks != "single":
        meta["task"] = task.as_dict()["placements"]
        meta["arrangement"] = arrangement
        meta["placements_ok"] = placements_ok
    return EpisodeRecord(meta, arrays)


def _job(args: tuple[CollectConfig, int]) -> EpisodeRecord:
    return record_episode(*args)


def _open_or_create(out: Path, cfg: CollectConfig) -> dict[str, Any]:
    """The manifest of ``out``: a new one, or the existing one after verifying it."""
    cmd = cfg.command(out)
    man_path = out / "manifest.json"
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} exists and is not a directory; choose another --out")
    if out.is_dir() and user_entries(out):
        if not man_path.is_file():
            raise DatasetError(
                f"{out} is not empty and holds no dreamplan dataset (no manifest.json); "
                "nothing was changed; choose an empty or new --out"
            )
        man = read_dataset_manifest(man_path, "; nothing was changed; choose another --out")
        old = man.get("config", {})
        defaults = {
            f.name: f.default_factory() if callable(f.default_factory) else f.default for f in fields(CollectConfig)
        }  # settings added since: an old dataset has the default
        defaults.update(_BEFORE_SETTING)
        diff = [
            f"{k} {old.get(k, defaults[k])!r} -> {v!r}" for k, v in asdict(cfg).items() if old.get(k, defaults[k]) != v
        ]
        if diff:
            raise DatasetError(
                f"{out} holds a dataset collected with other settings ({'; '.join(diff)}); "
                f"rerun `{man.get('command')}` to continue it, or choose another --out"
            )
        kept = []
        for s in man["shards"]:
            p = out / s["file"]
            if not p.is_file():
                continue  # deleted (for example after a corruption report): it is collected again
            if sha256_file(p) != s["sha256"]:
                raise DatasetError(
                    f"shard {p} is corrupt or truncated (checksum mismatch); nothing was changed; "
                    f"delete that file and rerun `{cmd}`: missing shards are collected again"
                )
            kept.append(s)
        man["shards"] = kept
        return man
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {out}: {exc.strerror or exc}") from exc
    return {
        "format": FORMAT,
        "dreamplan_version": __version__,
        "command": cmd,
        "config": asdict(cfg),
        "seeds": {"start": cfg.seed, "stop": cfg.seed + cfg.episodes},
        "splits": "by scene seed: test if seed % 10 == 0, val if seed % 10 == 1, else train",
        "held_out": ("natural-language rules and words in dreamplan.language.generator.HELD_OUT_* appear only in test"),
        "looks": {
            "mode": cfg.looks,
            "description": _LOOKS_DESCRIPTION[cfg.looks],
            "per_episode": "meta look (dreamplan.sim.look.Look.as_dict) and camera (CameraModel.as_dict)",
        },
        "shards": [],
        "counts": {},
        "complete": False,
    }


_LOOKS_DESCRIPTION = {
    "default": "every scene has the default look",
    "random": "every scene has a look drawn from the training envelope (dreamplan.sim.look.ENVELOPE)",
    "mixed": "a quarter of the scenes (decided by each seed's look generator) have the default look, "
    "the others a look drawn from the training envelope (dreamplan.sim.look.ENVELOPE)",
}


def _counts(shards: list[dict]) -> dict[str, Any]:
    c: dict[str, Any] = {"episodes": 0, "successes": 0, "frames": 0}
    for s in shards:
        for k in c:
            c[k] += s[k]
    return c


@output_session()
def collect(
    cfg: CollectConfig,
    out: Path,
    *,
    workers: int = DEFAULT_WORKERS,
    on_episode: Callable[[int, int, dict], None] | None = None,
    backend: str | Backend = DEFAULT_BACKEND,
    address: str | None = None,
) -> dict[str, Any]:
    """Collect (or continue collecting) ``cfg`` into ``out``; return the manifest.

    ``on_episode(done, total, meta)`` is called as each episode is recorded.
    ``backend`` runs the episodes (see :mod:`dreamplan.backends`: ``local`` processes,
    or ``ray`` with an optional cluster ``address``); the files do not depend on it.
    """
    cfg.validate()
    create(cfg.controller, **cfg.controller_options)  # unknown or broken controller, bad option: fail before any work
    runner = open_backend(backend, workers=workers, address=address) if isinstance(backend, str) else backend
    out = Path(out)
    man = _open_or_create(out, cfg)
    claim_out_dir(
        out,
        command="collect",
        owned=["manifest.json", "shard-*"],
        resumable=True,
        adopt=(out / "manifest.json").is_file(),
    )
    for tmp in out.glob(".shard-*.tmp"):  # left by a killed run; never listed anywhere
        tmp.unlink()
    n_shards = (cfg.episodes + cfg.shard_size - 1) // cfg.shard_size
    done = {s["index"] for s in man["shards"]}
    todo = [k for k in range(n_shards) if k not in done]
    jobs = [(cfg, i) for k in todo for i in range(k * cfg.shard_size, min(cfg.episodes, (k + 1) * cfg.shard_size))]
    already = sum(s["episodes"] for s in man["shards"])
    write_json(out / "manifest.json", man)
    t0 = time.perf_counter()

    pending: list[EpisodeRecord] = []
    count = already
    try:
        for rec in runner.map(_job, jobs, ordered=True):  # in episode order: shards are written in order
            pending.append(rec)
            count += 1
            if on_episode is not None:
                on_episode(count, cfg.episodes, rec.meta)
            k = rec.meta["index"] // cfg.shard_size
            last = min(cfg.episodes, (k + 1) * cfg.shard_size) - 1
            if rec.meta["index"] == last:
                name = shard_name(k)
                try:
                    digest = write_shard(out / name, pending)
                except OutputError as exc:
                    raise OutputError(
                        f"{exc}; the {count - len(pending)} episodes already written are safe; "
                        f"free space and rerun `{cfg.command(out)}` to continue"
                    ) from exc
                man["shards"].append(
                    {
                        "index": k,
                        "file": name,
                        "sha256": digest,
                        "episodes": len(pending),
                        "first_episode": pending[0].meta["index"],
                        "successes": sum(r.meta["success"] for r in pending),
                        "frames": sum(r.meta["frames"] for r in pending),
                    }
                )
                man["shards"].sort(key=lambda s: s["index"])
                man["counts"] = _counts(man["shards"])
                man["complete"] = len(man["shards"]) == n_shards
                write_json(out / "manifest.json", man)
                pending = []
    except KeyboardInterrupt:
        raise DreamplanError(
            f"interrupted; {man['counts'].get('episodes', 0)} episodes are safe in {out}; "
            f"rerun `{cfg.command(out)}` to continue"
        ) from None
    finally:
        if runner is not backend:  # started here: stopped here (a caller's backend stays the caller's)
            runner.close()
    man["counts"] = _counts(man["shards"])
    man["complete"] = len(man["shards"]) == n_shards
    man["collect_wall_s_last_run"] = round(time.perf_counter() - t0, 2)
    man["resumed_with_episodes"] = already
    write_json(out / "manifest.json", man)
    return man
