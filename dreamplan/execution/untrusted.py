"""Calling untrusted controller code: exceptions caught, a wall-time limit enforced.

:func:`call_with_time_limit` runs a function (a plugin's ``execute``) in the calling
thread. The time limit is enforced with ``SIGALRM`` (``signal.setitimer``): when the
limit passes, a :class:`StepTimeout` is raised inside the running code, and again
every second until it returns. That interrupts pure-Python loops (``while True:
pass``), ``time.sleep`` and code that calls back into Python; it cannot interrupt a
single long call into a C extension (it takes effect once the call returns) nor code
that catches ``BaseException`` and carries on forever. Because the controller runs
in the calling thread, the simulation is never touched by anything else once the
call is over, so the caller may keep using it (dreamplan stops the plan and lets
the scene settle).

The limit is enforced only in the main thread of a platform with ``SIGALRM`` and when
no other interval timer is running (the alarm is process-wide); otherwise the call
runs unbounded and a call that returns after the limit still counts as timed out.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["StepTimeout", "CallOutcome", "call_with_time_limit"]

_REFIRE_S = 1.0  #: after the limit, the alarm repeats this often until the call returns [s]


class StepTimeout(BaseException):
    """Raised inside a call that exceeded its time limit.

    A ``BaseException`` so that a plugin's ``except Exception`` does not swallow it.
    """


@dataclass(frozen=True)
class CallOutcome:
    """What came of one guarded call.

    value: the return value (None when it raised or timed out); error: the exception
    it raised (None otherwise); timed_out: the time limit passed; wall_time_s: [s].
    """

    value: Any
    error: BaseException | None
    timed_out: bool
    wall_time_s: float


def _can_alarm() -> bool:
    return (
        hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
        and signal.getitimer(signal.ITIMER_REAL)[0] == 0.0
    )


def call_with_time_limit(fn: Callable[[], Any], seconds: float | None) -> CallOutcome:
    """Call ``fn()``; catch what it raises; stop it after ``seconds`` of wall time.

    ``KeyboardInterrupt`` propagates (the user asked to stop); any other exception,
    ``SystemExit`` included, is returned in :attr:`CallOutcome.error`.
    """
    t0 = time.perf_counter()
    if seconds is None or not _can_alarm():
        try:
            value, error = fn(), None
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # noqa: BLE001 - untrusted code may raise anything
            value, error = None, exc
        wall = time.perf_counter() - t0
        late = seconds is not None and wall > seconds
        return CallOutcome(None if late else value, error, late, wall)

    state = {"armed": True, "fired": False}

    def on_alarm(signum: int, frame: object) -> None:
        if state["armed"]:
            state["fired"] = True
            raise StepTimeout(f"no return within {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    value, error = None, None
    try:
        try:
            try:
                signal.setitimer(signal.ITIMER_REAL, seconds, _REFIRE_S)
                value = fn()
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
                state["armed"] = False
        except StepTimeout:
            pass
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # noqa: BLE001 - untrusted code may raise anything
            error = exc
    finally:
        signal.signal(signal.SIGALRM, previous if previous is not None else signal.SIG_DFL)
    timed_out = state["fired"]
    return CallOutcome(None if timed_out else value, None if timed_out else error, timed_out, time.perf_counter() - t0)
