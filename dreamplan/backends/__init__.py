"""Where the jobs of ``dreamplan collect`` and ``dreamplan eval`` run.

A :class:`Backend` maps a job function over job arguments and yields the results
to the driver, either in the order of the arguments (``ordered=True``: collect
writes shards in episode order) or as they complete (eval appends records to its
log as they arrive). The driver alone writes output files, each exactly once, so
the files never depend on the backend:

- ``local`` (the default): the driver's process (one worker or one job), else a
  pool of ``workers`` spawned processes on this machine. Needs nothing extra.
- ``ray``: Ray tasks, on a local Ray started for the run (``num_cpus=workers``) or
  on an existing cluster (``address``). A task whose worker process dies is run
  again (Ray task retries). Needs ``pip install "dreamplan[ray]"``; Ray is imported
  only when this backend is chosen.

Job functions and their arguments must be picklable and importable on the workers
(module-level functions of an installed package).
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Iterator, Sequence
from types import TracebackType
from typing import TypeVar

from dreamplan.errors import DreamplanError, UnknownNameError

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "DEFAULT_WORKERS", "Backend", "open_backend"]

BACKENDS: tuple[str, ...] = ("local", "ray")
DEFAULT_BACKEND = "local"  #: where episodes run unless told
DEFAULT_WORKERS = 2  #: worker processes (or Ray CPUs) of a collection or an evaluation unless told

A = TypeVar("A")
R = TypeVar("R")


class Backend(abc.ABC):
    """Runs jobs for a driver; use as a context manager (``close`` releases workers)."""

    #: the backend's name, as given to ``--backend``
    name: str = ""
    #: True when workers may run on other machines, so they must not write files the
    #: driver reads: they return the content instead
    remote: bool = False

    @abc.abstractmethod
    def map(self, fn: Callable[[A], R], args: Sequence[A], *, ordered: bool = True) -> Iterator[R]:
        """Yield ``fn(a)`` for every ``a`` in ``args``: in the order of ``args`` if
        ``ordered``, else as they complete. Each result is yielded exactly once."""

    def close(self) -> None:
        """Release what the backend started (nothing by default)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def open_backend(name: str = DEFAULT_BACKEND, *, workers: int = DEFAULT_WORKERS, address: str | None = None) -> Backend:
    """The backend called ``name`` for ``workers`` parallel jobs.

    ``address`` (``ray`` only) names an existing Ray cluster (``host:port`` of its
    head, or ``auto``); without it a local Ray is started on first use. Raises
    :class:`DreamplanError` for an unknown name, a missing Ray, an address given to
    ``local`` or an unreachable cluster, before any job runs.
    """
    if name not in BACKENDS:
        raise UnknownNameError("backend", name, BACKENDS)
    if workers < 1:
        raise DreamplanError(f"--workers must be at least 1, got {workers}")
    if name == "local":
        if address is not None:
            raise DreamplanError("--address names a Ray cluster; use it with --backend ray")
        from dreamplan.backends.local import LocalBackend  # lazy: it imports Backend from this package

        return LocalBackend(workers)
    from dreamplan.backends.ray_cluster import RayBackend  # lazy: it imports Backend from this package

    return RayBackend(workers, address=address)
