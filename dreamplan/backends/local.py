"""The ``local`` backend: this process, or a pool of spawned processes on this machine."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

from dreamplan.backends import DEFAULT_WORKERS, Backend

__all__ = ["LocalBackend"]

A = TypeVar("A")
R = TypeVar("R")


class LocalBackend(Backend):
    """``workers`` processes started with ``spawn`` for each :meth:`map`; with one worker
    (or one job) the jobs run in the driver's process, one after the other."""

    name = "local"
    remote = False

    def __init__(self, workers: int = DEFAULT_WORKERS) -> None:
        self.workers = workers

    def map(self, fn: Callable[[A], R], args: Sequence[A], *, ordered: bool = True) -> Iterator[R]:
        if self.workers <= 1 or len(args) <= 1:
            for a in args:
                yield fn(a)
            return
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(self.workers) as pool:
            if ordered:
                yield from pool.imap(fn, args, chunksize=1)
            else:
                yield from pool.imap_unordered(fn, args)
