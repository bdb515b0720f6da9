"""Data-parallel training steps on one machine: a team of processes, one thread each.

Two intra-op threads in one process are about as fast on an idle machine, but beside
any other load they spend almost all their time waiting for each other (small
convolutions and matrices, batch 32; docs/benchmarks.md), and their results vary in
the last bits from run to run. A :class:`Team` instead runs ``world``
processes (this one, rank 0, and ``world - 1`` forked from it, which share its memory:
the frames, the latent cache, the model) that each compute the loss and gradients of
their share of every batch (:func:`dreamplan.training.frames.part_rows`). After each
backward pass the gradients are averaged through shared memory and every process takes
the same optimiser step, so the models stay equal.

The forked processes only compute: they write no file and report no progress; rank 0
evaluates and checkpoints. A process that dies or fails stops the training with an
error naming it; when rank 0 goes away, the others exit.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from dreamplan.errors import DreamplanError

__all__ = ["Team"]

_POLL_S = 1.0  #: how often rank 0, waiting for a gradient, checks that the others still live [s]
STEP_TIMEOUT_S = 900.0  #: rank 0 gives up on a process whose share of one step takes longer [s]


def _describe(exc: BaseException) -> str:
    """``exc``'s type and message, and where it was raised (file:line in function)."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno} in {frames[-1].name})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


class Team:
    """``world`` processes training one model together (``world`` 1: this process alone,
    nothing is shared and :meth:`average` returns its input).

    Use as a context manager around :meth:`start`: leaving it stops the forked
    processes. ``params``: the parameters whose gradients are averaged (those the
    optimiser steps), in the same order in every process.
    """

    def __init__(self, world: int, params: Sequence[torch.Tensor]) -> None:
        if world < 1:
            raise DreamplanError(f"a training team needs at least one process, not {world}")
        self.world = world
        self.rank = 0
        self.params = list(params)
        self._procs: list[mp.process.BaseProcess] = []
        self._conns: list = []  # rank 0: one pipe end per forked process
        self._conn = None  # a forked process: its pipe end to rank 0
        if world > 1:
            n = sum(p.numel() for p in self.params)
            self._grads = torch.zeros(world, n).share_memory_()  # one row per process
            self._mean = torch.zeros(n).share_memory_()
            self._has = torch.zeros(world, len(self.params), dtype=torch.bool).share_memory_()  # who got a gradient
            self._any = torch.zeros(len(self.params), dtype=torch.bool).share_memory_()  # ... in any process

    def start(self, work: Callable[[int], None]) -> None:
        """Fork ranks 1..world-1, each running ``work(rank)`` with one thread and exiting
        when it returns. Rank 0 (the caller) then runs its own share of the same steps."""
        if self.world == 1:
            return
        ctx = mp.get_context("fork")  # the forked processes share the parent's memory pages
        self._parent = os.getpid()
        for rank in range(1, self.world):
            parent_end, child_end = ctx.Pipe()
            p = ctx.Process(
                target=self._child,
                args=(rank, child_end, parent_end, work),
                daemon=True,
                name=f"dreamplan-train-{rank}",
            )
            p.start()
            child_end.close()
            self._procs.append(p)
            self._conns.append(parent_end)

    def _child(self, rank: int, conn, parent_end, work: Callable[[int], None]) -> None:
        # the copies of rank 0's pipe ends this fork holds would keep its own pipe open
        # after rank 0 dies: closed, a dead rank 0 is an end of file here
        for c in [parent_end, *self._conns]:
            c.close()
        self.rank, self._conn = rank, conn
        self._conns, self._procs = [], []
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # ^C reaches the whole group: rank 0 handles it, stops us
        for sig in (signal.SIGTERM, signal.SIGHUP):  # not the command line's handler; an ignored one (nohup) stays so
            if signal.getsignal(sig) is not signal.SIG_IGN:
                signal.signal(sig, signal.SIG_DFL)
        torch.set_num_threads(1)
        code = 0
        try:
            work(rank)
            conn.send(("done", None))
        except BaseException as e:  # noqa: BLE001 - reported to rank 0, which raises it
            code = 1
            if not (isinstance(e, (EOFError, BrokenPipeError)) and os.getppid() != self._parent):
                try:  # (an end of file because rank 0 is gone leaves nothing to report)
                    conn.send(("error", _describe(e)))
                except (EOFError, BrokenPipeError, OSError):
                    pass
        finally:
            os._exit(code)  # no exit handlers of the parent's copy (its progress display, its files)

    def average(self, parts: dict[str, float]) -> dict[str, float]:
        """After ``backward()``: replace every parameter's gradient by the mean over the
        team's processes, and return ``parts`` (loss values) averaged likewise. Every
        process must call it once per step."""
        if self.world == 1:
            return parts
        self._pack(self._grads[self.rank], self._has[self.rank])
        if self.rank == 0:
            shares = [parts] + [self._receive(r) for r in range(1, self.world)]
            torch.sum(self._grads, 0, out=self._mean)
            self._mean /= self.world
            self._any.copy_(self._has.any(0))  # like the mean, rewritten only once every process has read it
            mean = {k: sum(s[k] for s in shares) / self.world for k in parts}
            for c in self._conns:
                c.send(("mean", mean))
        else:
            self._conn.send(("grad", parts))
            kind, mean = self._conn.recv()  # EOFError when rank 0 is gone
        self._unpack(self._mean, self._any)
        return mean

    def _pack(self, row: torch.Tensor, has: torch.Tensor) -> None:
        o = 0
        for i, p in enumerate(self.params):
            n = p.numel()
            has[i] = p.grad is not None
            if p.grad is None:
                row[o : o + n].zero_()
            else:
                row[o : o + n].copy_(p.grad.reshape(-1))
            o += n

    def _unpack(self, flat: torch.Tensor, has: torch.Tensor) -> None:
        """Every parameter that got a gradient in any process gets the mean in every
        process (one process on the whole batch would have given it a gradient); a
        parameter without a gradient anywhere stays without (the optimiser skips it).
        The mean of the shares' gradients is the whole batch's for losses that are
        plain means over the batch; a loss averaged over a share's valid entries
        weights each share alike however many it has."""
        o = 0
        for i, p in enumerate(self.params):
            n = p.numel()
            if has[i]:
                if p.grad is None:
                    p.grad = flat[o : o + n].view(p.shape).clone()
                else:
                    p.grad.copy_(flat[o : o + n].view(p.shape))
            o += n

    def _receive(self, rank: int):
        conn, proc = self._conns[rank - 1], self._procs[rank - 1]
        waited = 0.0
        while not conn.poll(_POLL_S):
            waited += _POLL_S
            if not proc.is_alive():
                raise DreamplanError(
                    f"training process {rank} of {self.world} died (exit code {proc.exitcode}); "
                    "rerun the command to resume from the last checkpoint"
                )
            if waited > STEP_TIMEOUT_S:
                raise DreamplanError(
                    f"training process {rank} of {self.world} sent nothing for {waited:.0f} s; "
                    "rerun the command to resume from the last checkpoint (or train with "
                    "--workers 1)"
                )
        try:
            kind, value = conn.recv()
        except EOFError:
            proc.join(5)
            raise DreamplanError(
                f"training process {rank} of {self.world} died (exit code {proc.exitcode}); "
                "rerun the command to resume from the last checkpoint"
            ) from None
        if kind == "error":
            raise DreamplanError(f"training process {rank} of {self.world} failed: {value}")
        return value

    def join(self) -> None:
        """Wait for the forked processes to finish their work (rank 0, after its last step)."""
        for rank in range(1, self.world):
            self._receive(rank)  # their "done"
        for p in self._procs:
            p.join()
        for c in self._conns:
            c.close()
        self._procs, self._conns = [], []

    def __enter__(self) -> "Team":
        return self

    def __exit__(self, *exc) -> None:
        for p in self._procs:  # still running only when rank 0 stopped early (an error, ^C)
            p.terminate()
        for p in self._procs:
            p.join(10)
        for c in self._conns:
            c.close()
        self._procs, self._conns = [], []
