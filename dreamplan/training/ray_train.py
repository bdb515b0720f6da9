"""``dreamplan train --backend ray``: the same training, data-parallel on Ray Train.

A :class:`ray.train.torch.TorchTrainer` starts ``--workers`` training processes (one
CPU each) on a local Ray started for the run or on an existing cluster
(``--address HOST:PORT``), joined by ``torch.distributed`` (gloo). Every process runs
:func:`dreamplan.training.train.train` on its own copy of the frames, draws the same
batches and computes the loss and gradients of its share of each batch; the gradients
are averaged with one ``all_reduce`` per step (:class:`DistributedTeam`, the
counterpart of the forked :class:`~dreamplan.training.parallel.Team`) and every process
takes the same optimiser step. With one worker the steps are the local trainer's with
``--workers 1``; with two, the local trainer's with ``--workers 2`` (a sum of two is the
same in either order).

**Files.** The driver (the command's process) checks the datasets and locks the run
directory, as the local trainer does; the process of rank 0 writes run.json, every
epoch's checkpoint.pt and log.jsonl, and metrics.json there, the others write nothing.
On a cluster the run directory and the datasets must be at the same path on every
node (shared storage, e.g. NFS): the processes read the datasets themselves and rank
0 may run on any node. Ray's own records of the run go to a temporary directory on
the driver.

**Failures.** A training process that dies (killed, out of memory, its node lost)
stops the whole group; Ray Train starts it again (up to ``max_failures`` times) and
every process resumes from the last checkpoint.pt, as a rerun of the command does
after the driver itself was killed. Resumed runs compute what an uninterrupted run
computes.

Test hook: ``DREAMPLAN_TEST_TRAIN_EXIT_ONCE=STEP:PATH`` in the driver's environment
makes the process of the highest rank exit abruptly at its STEP-th training step
(counted from the start of that process) unless PATH exists, after creating it.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from dreamplan._deps import require
from dreamplan.backends.ray_cluster import _probe
from dreamplan.data.shards import Dataset
from dreamplan.errors import DreamplanError
from dreamplan.outdir import output_session
from dreamplan.training.train import TrainConfig, check_team, claim_out_ready, train

__all__ = ["DistributedTeam", "train_on_ray", "TRAIN_EXIT_ONCE_ENV"]

TRAIN_EXIT_ONCE_ENV = "DREAMPLAN_TEST_TRAIN_EXIT_ONCE"
MAX_FAILURES = 3  #: restarts of the training group after a process died


class _Steps:
    """One stage's step averaging in a :class:`DistributedTeam` (the interface of
    :class:`~dreamplan.training.parallel.Team`: ``rank``, ``world``, ``start``,
    ``average``, ``join``, a context manager)."""

    def __init__(self, rank: int, world: int, params: list[torch.Tensor], exit_once: tuple[int, str] | None) -> None:
        self.rank, self.world, self.params = rank, world, list(params)
        self._exit_once = exit_once
        self._n = sum(p.numel() for p in self.params)

    def start(self, work: Any) -> None:
        """Nothing to start: every process of the team runs the steps itself."""

    def join(self) -> None:
        """Nothing to wait for (each step's all_reduce already waited)."""

    def __enter__(self) -> "_Steps":
        return self

    def __exit__(self, *exc: Any) -> None:
        return None

    def average(self, parts: dict[str, float]) -> dict[str, float]:
        """After ``backward()``: every parameter's gradient replaced by the mean over the
        team's processes, and ``parts`` (loss values) averaged likewise."""
        DistributedTeam.steps += 1
        if self._exit_once is not None and self.rank == self.world - 1 and DistributedTeam.steps == self._exit_once[0]:
            try:
                fd = os.open(self._exit_once[1], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pass
            else:
                os.close(fd)
                os._exit(70)
        if self.world == 1:
            return parts
        import torch.distributed as dist

        flat = torch.zeros(self._n)
        has = torch.zeros(len(self.params))
        o = 0
        for i, p in enumerate(self.params):
            n = p.numel()
            if p.grad is not None:
                flat[o : o + n].copy_(p.grad.reshape(-1))
                has[i] = 1
            o += n
        keys = sorted(parts)
        values = torch.tensor([parts[k] for k in keys], dtype=torch.float64)
        dist.all_reduce(flat)
        dist.all_reduce(has)
        dist.all_reduce(values)
        flat /= self.world
        o = 0
        for i, p in enumerate(self.params):
            n = p.numel()
            if has[i] > 0:  # a gradient in any process: the mean in every process (as Team)
                if p.grad is None:
                    p.grad = flat[o : o + n].view(p.shape).clone()
                else:
                    p.grad.copy_(flat[o : o + n].view(p.shape))
            o += n
        return {k: float(v) / self.world for k, v in zip(keys, values)}


class DistributedTeam:
    """The training team of a ``torch.distributed`` process group (made by Ray Train):
    give it to :func:`~dreamplan.training.train.train` as ``team``. ``rank`` and
    ``world`` are the group's; :meth:`barrier` waits for every process."""

    steps = 0  #: training steps this process has averaged (for the test hook)

    def __init__(self, exit_once: tuple[int, str] | None = None) -> None:
        import torch.distributed as dist

        initialised = dist.is_available() and dist.is_initialized()
        self.rank = dist.get_rank() if initialised else 0
        self.world = dist.get_world_size() if initialised else 1
        self._exit_once = exit_once

    def __call__(self, world: int, params: list[torch.Tensor]) -> _Steps:
        if world != self.world:
            raise DreamplanError(f"the run is set for {world} training processes but Ray started {self.world}")
        return _Steps(self.rank, self.world, params, self._exit_once)

    def barrier(self) -> None:
        if self.world > 1:
            import torch.distributed as dist

            dist.barrier()


def _exit_once() -> tuple[int, str] | None:
    spec = os.environ.get(TRAIN_EXIT_ONCE_ENV)
    if not spec:
        return None
    step, _, path = spec.partition(":")
    if not step.isdigit() or not path:
        raise DreamplanError(f"{TRAIN_EXIT_ONCE_ENV} must be STEP:MARKER_PATH, got {spec!r}")
    return int(step), path


def _worker(config: dict[str, Any]) -> None:
    """What every Ray Train process runs: the local trainer with a distributed team."""
    torch.set_num_threads(1)
    hook = config.get("exit_once")
    team = DistributedTeam(tuple(hook) if hook else None)  # type: ignore[arg-type]
    train([Path(d) for d in config["data"]], Path(config["run_dir"]), TrainConfig(**config["tc"]), team=team)


def _start_ray(ray: Any, workers: int, address: str | None) -> bool:
    """Initialise Ray (a local one with ``workers`` CPUs, or join ``address``); returns
    whether this call started it."""
    if ray.is_initialized():
        return False
    quiet: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
    try:
        if address is None:
            ray.init(address="local", num_cpus=workers, include_dashboard=False, **quiet)
        else:
            _probe(address)
            ray.init(address=address, **quiet)
    except DreamplanError:
        raise
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError...
        where = f"the Ray cluster at {address}" if address else "a local Ray"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DreamplanError(f"cannot start or join {where}: {first}") from None
    return True


def train_on_ray(
    data_dirs: list[Path], run_dir: Path, tc: Any, *, address: str | None = None, max_failures: int = MAX_FAILURES
) -> dict[str, Any]:
    """Train (or resume) into ``run_dir`` with ``tc.workers`` Ray Train processes (one
    CPU each, ``tc.threads`` must be 1); returns the final metrics (metrics.json)."""
    ray = require("ray")
    try:
        from ray.train import FailureConfig, RunConfig, ScalingConfig
        from ray.train.torch import TorchConfig, TorchTrainer
    except ImportError as exc:
        raise DreamplanError(
            f"Ray Train is not installed ({exc}); install it with: pip install 'dreamplan[ray]'"
        ) from None
    check_team(tc.workers, tc.threads, tc.batch)
    if tc.threads != 1:
        raise DreamplanError(f"--threads {tc.threads}: a Ray training process runs one thread (give --workers instead)")
    dirs = [Path(d).resolve() for d in data_dirs]
    if len(set(dirs)) != len(dirs):
        raise DreamplanError("the same dataset is given twice with --data")
    for d in dirs:
        ds = Dataset(d, verify=False)  # every training process verifies the shards it reads
        if not ds.complete:
            raise DreamplanError(f"dataset {d} is incomplete; finish it with `{ds.manifest.get('command')}`")
    run_dir = Path(run_dir).resolve()
    with output_session():
        claim_out_ready(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        started = _start_ray(ray, tc.workers, address)
        storage = Path(tempfile.mkdtemp(prefix="dreamplan-ray-train-"))
        try:
            trainer = TorchTrainer(
                _worker,
                train_loop_config={
                    "data": [str(d) for d in dirs],
                    "run_dir": str(run_dir),
                    "tc": asdict(tc),
                    "exit_once": _exit_once(),
                },
                torch_config=TorchConfig(backend="gloo"),
                scaling_config=ScalingConfig(num_workers=tc.workers, use_gpu=False, resources_per_worker={"CPU": 1}),
                run_config=RunConfig(
                    name="dreamplan-train",
                    storage_path=str(storage),
                    failure_config=FailureConfig(max_failures=max_failures),
                ),
            )
            try:
                result = trainer.fit()
                error = getattr(result, "error", None)
            except Exception as exc:  # Ray Train raises TrainingFailedError after the last restart
                error = exc
            if error is not None:
                first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
                raise DreamplanError(
                    f"training on Ray failed after {max_failures} restarts: {first}; "
                    "rerun the same command to resume from the last checkpoint"
                ) from None
        finally:
            shutil.rmtree(storage, ignore_errors=True)
            if started:
                ray.shutdown()
    metrics_path = run_dir / "metrics.json"
    if not metrics_path.is_file():
        raise DreamplanError(f"training on Ray ended without {metrics_path}; rerun the same command to resume")
    return json.loads(metrics_path.read_text())
