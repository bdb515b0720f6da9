"""The ``ray`` backend: jobs as Ray tasks, on a local Ray or an existing cluster.

Results travel back to the driver through Ray's object store; workers write nothing
the driver reads. A task whose worker process dies (killed, out of memory, node
lost) is run again up to ``max_retries`` times; an exception raised by the job
itself is not retried (jobs are deterministic, a rerun would fail the same way) and
reaches the driver as the original exception.

Test hook: ``DREAMPLAN_TEST_WORKER_EXIT_ONCE=K:PATH`` in the driver's environment
makes the worker running job ``K`` (its position in the arguments of a
:meth:`RayBackend.map`) exit abruptly unless ``PATH`` exists, after creating it:
the job's first attempt dies, its retry runs normally.
"""

from __future__ import annotations

import logging
import os
import socket
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from dreamplan._deps import require
from dreamplan.backends import DEFAULT_WORKERS, Backend
from dreamplan.errors import DreamplanError

__all__ = ["RayBackend", "EXIT_ONCE_ENV"]

EXIT_ONCE_ENV = "DREAMPLAN_TEST_WORKER_EXIT_ONCE"

A = TypeVar("A")
R = TypeVar("R")


def _task(fn: Callable[[Any], Any], index: int, arg: Any, exit_once: tuple[int, str] | None) -> Any:
    """What a Ray worker runs for job ``index``: ``fn(arg)`` (after the test hook)."""
    if exit_once is not None and exit_once[0] == index:
        try:
            fd = os.open(exit_once[1], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.close(fd)
            os._exit(70)
    return fn(arg)


def _exit_once() -> tuple[int, str] | None:
    spec = os.environ.get(EXIT_ONCE_ENV)
    if not spec:
        return None
    index, _, path = spec.partition(":")
    if not index.isdigit() or not path:
        raise DreamplanError(f"{EXIT_ONCE_ENV} must be JOB_INDEX:MARKER_PATH, got {spec!r}")
    return int(index), path


def _probe(address: str) -> None:
    """Fail fast (Ray itself waits minutes) when nothing listens at ``address``."""
    if address == "auto":
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise DreamplanError(f"--address must be HOST:PORT of a Ray head node (or 'auto'), got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as exc:
        raise DreamplanError(
            f"cannot reach a Ray cluster at {address} ({exc.strerror or exc}); start one with `ray start --head` "
            "on the head node, or leave out --address to run on a local Ray"
        ) from None


class RayBackend(Backend):
    """Ray tasks (one CPU each). Without ``address`` a local Ray with ``num_cpus=workers``
    is started on first use and shut down by :meth:`close`; a Ray this process had
    already initialised is used as it is and left running."""

    name = "ray"
    remote = True

    def __init__(self, workers: int = DEFAULT_WORKERS, *, address: str | None = None, max_retries: int = 3) -> None:
        self._ray = require("ray")
        self.workers = workers
        self.address = address
        self.max_retries = max_retries
        self._owned = False
        self._slots = 0
        if address is not None:
            _probe(address)

    def _start(self) -> None:
        ray = self._ray
        if not ray.is_initialized():
            quiet: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
            try:
                if self.address is None:
                    ray.init(address="local", num_cpus=self.workers, include_dashboard=False, **quiet)
                else:
                    ray.init(address=self.address, **quiet)
            except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError...
                where = f"the Ray cluster at {self.address}" if self.address else "a local Ray"
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise DreamplanError(f"cannot start or join {where}: {first}") from None
            self._owned = True
        self._slots = max(1, int(ray.cluster_resources().get("CPU", self.workers)))

    def map(self, fn: Callable[[A], R], args: Sequence[A], *, ordered: bool = True) -> Iterator[R]:
        if not args:
            return
        if not self._slots:
            self._start()
        ray = self._ray
        task = ray.remote(_task).options(num_cpus=1, max_retries=self.max_retries, retry_exceptions=False)
        hook = _exit_once()
        fn_ref = ray.put(fn)
        window = 4 * self._slots  # tasks in flight: keeps every CPU busy, bounds the driver's memory
        todo = iter(enumerate(args))
        pending: deque[tuple[int, Any]] = deque()

        def submit() -> None:
            for i, a in todo:
                pending.append((i, task.remote(fn_ref, i, a, hook)))
                if len(pending) >= window:
                    return

        try:
            submit()
            while pending:
                if ordered:
                    i, ref = pending.popleft()
                else:
                    ready, _ = ray.wait([r for _, r in pending], num_returns=1)
                    k = next(k for k, (_, r) in enumerate(pending) if r == ready[0])
                    i, ref = pending[k]
                    del pending[k]
                result = self._get(ref, i)
                del ref
                submit()
                yield result
        finally:
            for _, ref in pending:  # the driver stopped early (error, interrupt): drop the rest
                try:
                    ray.cancel(ref)
                except Exception:  # already finished, or Ray is gone: nothing left to drop
                    pass

    def _get(self, ref: Any, index: int) -> Any:
        ray = self._ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, BaseException):
                raise cause from None  # the job's own error, as the local backend raises it
            raise DreamplanError(f"job {index} failed on Ray: {str(exc).strip().splitlines()[0]}") from None
        except ray.exceptions.RayError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise DreamplanError(
                f"job {index} failed on Ray ({type(exc).__name__}: {first}) after {self.max_retries} retries; "
                "finished work is safe: rerun the same command to continue"
            ) from None

    def close(self) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False
        self._slots = 0
