"""The ``dreamplan`` command line. Heavy libraries load inside commands only."""

from __future__ import annotations

from dreamplan.cli._common import app, reflow_help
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
    """Console-script entry point."""
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
