"""The one console every command prints through, and the one way outside text is shown.

Two rules live here and nowhere else:

- **Output survives a pipe.** On a terminal, rich wraps to the terminal's width; when
  stdout (or stderr) is not a terminal (a log, ``| tee``, CI), nothing is wrapped or cut:
  a path is printed whole on one line, whatever its length.
- **A reader that stops early stops nothing.** When the reader of stdout or stderr goes
  away (``dreamplan run ... | head -1``), what is written after is discarded
  (:func:`survive_closed_pipes`): the command still runs to its end, writes its files and
  exits with its own code, where it used to stop at its next line of output with exit 1.
- **Text from outside is shown, never obeyed.** Instructions, file names, plugin messages
  and scene names go through :func:`shown` before they reach a rich string: markup
  (``[/red]``) is escaped, and control and bidirectional characters (``ESC``, U+202E)
  are written visibly as ``\\x1b`` / ``\\u202e`` instead of acting on the terminal.
"""

from __future__ import annotations

import os
import sys
import unicodedata
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # rich is imported when a console is made, not at import time
    from rich.console import Console

__all__ = ["console", "shown", "visible", "survive_closed_pipes", "NOT_A_TERMINAL_WIDTH"]

NOT_A_TERMINAL_WIDTH = 100_000
"""Columns given to a console that does not print to a terminal: wide enough that no
line of dreamplan's is ever wrapped or cut."""

# Unicode's bidirectional controls (Cf, but they reorder what follows on a terminal).
_BIDI = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def visible(text: str) -> str:
    """``text`` with every control, format or bidirectional character written as its
    Python escape (``\\x1b``, ``\\u202e``); tabs become one space, and newlines stay only
    if they are the text's own line breaks (``\\n``). Printable text is unchanged."""
    out: list[str] = []
    for ch in str(text):
        if ch == "\n":
            out.append(ch)
        elif ch == "\t":
            out.append(" ")
        elif ch in _BIDI or unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
        else:
            out.append(ch)
    return "".join(out)


def shown(text: Any) -> str:
    """``text`` (anything: its ``str``) made safe to put inside a rich markup string:
    :func:`visible`, then rich markup escaped, so ``"oops [/red]"`` prints as typed."""
    from rich.markup import escape

    return escape(visible(str(text)))


def console(stderr: bool = False) -> "Console":
    """A rich console on stdout (or stderr): the terminal's width on a terminal; when
    not a terminal, :data:`NOT_A_TERMINAL_WIDTH` columns with soft wrapping, so no path,
    name or table cell is wrapped, folded or cut with an ellipsis."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        tty = False
    if tty:
        return Console(stderr=stderr)
    return Console(
        stderr=stderr, width=NOT_A_TERMINAL_WIDTH, soft_wrap=True, no_color=True, highlight=False, emoji=False
    )


class _PipeSafe:
    """A text stream whose writes, once its reader has gone (EPIPE), go to the null device:
    its file descriptor is pointed there, so what it still buffers is flushed without error."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def _gone(self) -> None:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, self._stream.fileno())
        except (OSError, ValueError):  # no file descriptor: nothing more can be done
            pass
        finally:
            os.close(null)

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._gone()
            return len(text)

    def writelines(self, lines: Any) -> None:
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._gone()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def survive_closed_pipes() -> None:
    """Make stdout and stderr discard what is written once their reader has gone (see the
    module's first rule); the command line calls it before a command runs."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, _PipeSafe):
            setattr(sys, name, _PipeSafe(stream))
