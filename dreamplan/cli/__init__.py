"""The ``dreamplan`` command line. Heavy libraries load inside commands only."""

from __future__ import annotations

import os
import sys

from dreamplan.cli._common import app, reflow_help, stop_on_termination
from dreamplan.cli.console import survive_closed_pipes
from dreamplan.cli.help_types import readable_help_types
from dreamplan.cli import controllers as _controllers  # noqa: F401  (registers commands)
from dreamplan.cli import data as _data  # noqa: F401
from dreamplan.cli import eval as _eval  # noqa: F401
from dreamplan.cli import model as _model  # noqa: F401
from dreamplan.cli import robots as _robots  # noqa: F401
from dreamplan.cli import run as _run  # noqa: F401
from dreamplan.cli import scene as _scene  # noqa: F401

__all__ = ["app", "main"]

reflow_help(app)
readable_help_types(app)


def main() -> None:
    """Console-script entry point. Unless set already, numpy's OpenBLAS gets one thread
    (``OPENBLAS_NUM_THREADS=1``, before any command imports numpy; evaluation and
    collection workers inherit it): dreamplan's matrices are small enough that a
    second thread buys nothing, and its start-up costs about 0.2 s of CPU per command
    (docs/benchmarks.md, "Cold start"). Standard output and error show a character
    their encoding lacks (``PYTHONIOENCODING=ascii`` and an emoji in the instruction)
    as an escape instead of failing; ``--json`` is ASCII anyway. A reader that stops
    reading (``| head``) stops no command (:func:`~dreamplan.cli.console.survive_closed_pipes`);
    SIGTERM and SIGHUP end a command as Ctrl-C does (:func:`~dreamplan.cli._common.stop_on_termination`)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    for stream in (sys.stdout, sys.stderr):  # a terminal or pipe that cannot show a character the user typed
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    survive_closed_pipes()
    stop_on_termination()
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
