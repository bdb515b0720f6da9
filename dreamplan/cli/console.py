"""The one console every command prints through, and the one way outside text is shown.

Two rules live here and nowhere else:

- **Output survives a pipe.** On a terminal, rich wraps to the terminal's width; when
  stdout (or stderr) is not a terminal (a log, ``| tee``, CI), nothing is wrapped or cut:
  a path is printed whole on one line, whatever its length.
- **Text from outside is shown, never obeyed.** Instructions, file names, plugin messages
  and scene names go through :func:`shown` before they reach a rich string: markup
  (``[/red]``) is escaped, and control and bidirectional characters (``ESC``, U+202E)
  are written visibly as ``\\x1b`` / ``\\u202e`` instead of acting on the terminal.
"""

from __future__ import annotations

import sys
import unicodedata
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # rich is imported when a console is made, not at import time
    from rich.console import Console

__all__ = ["console", "shown", "visible", "NOT_A_TERMINAL_WIDTH"]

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
