"""Shared CLI plumbing: the app, error handling, output helpers."""

from __future__ import annotations

import functools
import inspect
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import typer

from dreamplan.errors import DreamplanError
from dreamplan.execution.options import DEFAULT_STEP_TIMEOUT_S

__all__ = ["app", "handle_errors", "print_json", "stderr_is_terminal", "err", "output_file", "wrote",
           "CONTROLLER_OPTION", "STEP_TIMEOUT", "run_exit_code", "flag", "reflowed", "reflow_help"]

app = typer.Typer(
    name="dreamplan",
    help="Interpretable plans from language for a tabletop robot.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

F = TypeVar("F", bound=Callable[..., Any])

CONTROLLER_OPTION = typer.Option(
    None, "--controller-option", metavar="KEY=VALUE",
    help="A setting of the controller's constructor, e.g. time_limit_s=5; repeatable. Values are read as "
         "int, float, bool (true/false) or text; `dreamplan controllers` lists each controller's options.")
STEP_TIMEOUT = typer.Option(
    DEFAULT_STEP_TIMEOUT_S, "--step-timeout", metavar="SECONDS",
    help="Wall time one controller step may take; a step over it fails and stops the plan (exit 4).")


def flag(*names: str, help: str) -> Any:
    """An on/off option (default off): in the help without a value placeholder, since
    it takes none (``--json``, not ``--json <bool>``)."""
    return typer.Option(False, *names, help=help, metavar="")


def reflowed(doc: str | None) -> str | None:
    """``doc`` (a command's docstring) with each paragraph on one line: typer's rich help
    keeps the source's line breaks, which broke sentences mid-line on a terminal of
    another width; the terminal wraps them now. Paragraphs (blank lines) stay."""
    if not doc:
        return doc
    paragraphs = inspect.cleandoc(doc).split("\n\n")
    return "\n\n".join(" ".join(line.strip() for line in p.splitlines()) for p in paragraphs)


def reflow_help(typer_app: typer.Typer) -> None:
    """Give every command of ``typer_app`` (and of its sub-apps) its docstring
    :func:`reflowed` as its help (an explicit ``help=`` is reflowed too)."""
    for info in typer_app.registered_commands:
        info.help = reflowed(info.help or (info.callback.__doc__ if info.callback else None))
    for group in typer_app.registered_groups:
        if group.typer_instance is not None:
            reflow_help(group.typer_instance)


def run_exit_code(report: dict[str, Any]) -> int:
    """0 success, 1 task failed, 3 not executed: stopped by its verdict (needs
    clarification) or the plan declined at the prompt, 4 the controller raised,
    returned garbage or hung."""
    from dreamplan.errors import EXIT_CONTROLLER_ERROR, EXIT_NEEDS_CLARIFICATION, EXIT_TASK_FAILED

    if report.get("needs_clarification") or report.get("declined"):
        return EXIT_NEEDS_CLARIFICATION
    if report.get("controller_error"):
        return EXIT_CONTROLLER_ERROR
    return 0 if report.get("success") else EXIT_TASK_FAILED


def err(message: str) -> None:
    """One line on stderr."""
    typer.echo(f"error: {message}", err=True)


def handle_errors(fn: F) -> F:
    """Turn a :class:`DreamplanError` into one stderr line and its exit code."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except DreamplanError as exc:
            err(str(exc))
            raise typer.Exit(code=exc.exit_code) from None
        except KeyboardInterrupt:
            err("interrupted")
            raise typer.Exit(code=130) from None

    return wrapper  # type: ignore[return-value]


def print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=2) + "\n")
    sys.stdout.flush()


def stderr_is_terminal() -> bool:
    return sys.stderr.isatty()


def output_file(path: Path, force: bool) -> Path:
    """``path`` if this command may write it there: nothing is there yet, or a regular file
    and ``force``; its directory must exist. ``-`` (stdout) is returned as is.

    A symbolic link, fifo, socket, device or directory is refused, naming what it is,
    with or without ``force``.
    """
    from dreamplan.errors import OutputError
    from dreamplan.io import is_stdout, kind_of

    if is_stdout(path):
        return path
    kind = kind_of(path)
    if kind is not None and kind != "a regular file":
        raise OutputError(f"refusing to write {path}: it is {kind}; give the path of a regular file, "
                          "or -o - to write to stdout")
    if kind is not None and not force:
        raise OutputError(f"{path} already exists; choose another -o or pass --force to overwrite it")
    if not path.parent.is_dir():
        raise OutputError(f"directory {path.parent} does not exist")
    return path


def wrote(path: Path) -> None:
    """Say where the output went: on stdout, unless the output itself went there."""
    from dreamplan.io import is_stdout

    if not is_stdout(path):
        typer.echo(f"wrote {path}")
