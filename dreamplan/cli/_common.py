"""Shared CLI plumbing: the app, error handling, output helpers, and how a command's
options are declared.

A command declares its options once, as data: a frozen dataclass whose fields are the
command's parameters in ``--help`` order, each field's typer declaration given by
:func:`cli_field` (the declarations several commands share are constants here:
:data:`SEED`, :data:`SCENE`, :data:`OUT`, ...). :func:`parsed_as` builds the signature
typer reads from that dataclass, so the command function takes the parsed command line
as one object::

    @dataclass(frozen=True)
    class ImagineArgs:
        instruction: Optional[str] = cli_field(INSTRUCTION)
        seed: Optional[int] = cli_field(SEED)

    @app.command("imagine")
    @handle_errors
    @parsed_as(ImagineArgs)
    def imagine_cmd(args: ImagineArgs) -> None: ...
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import math
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, get_type_hints

import typer

from dreamplan.backends import DEFAULT_BACKEND, DEFAULT_WORKERS
from dreamplan.cli.console import visible
from dreamplan.cli.help_types import ReadableGroup
from dreamplan.errors import DreamplanError, OutputError
from dreamplan.execution.options import DEFAULT_STEP_TIMEOUT_S

__all__ = [
    "BACKEND_OPTION",
    "ADDRESS_OPTION",
    "app",
    "handle_errors",
    "Terminated",
    "stop_on_termination",
    "ERROR_SCHEMA",
    "error_document",
    "print_json",
    "stderr_is_terminal",
    "err",
    "output_file",
    "wrote",
    "CONTROLLER_OPTION",
    "STEP_TIMEOUT",
    "run_exit_code",
    "flag",
    "reflowed",
    "reflow_help",
    "MAX_SEED",
    "MAX_EPISODES",
    "MAX_WORKERS",
    "MAX_STEP_TIMEOUT_S",
    "check_range",
    "check_step_timeout",
    "cli_field",
    "parsed_as",
    "INSTRUCTION",
    "SEED",
    "SCENE",
    "MODEL",
    "OUT",
    "FORCE",
    "SETTLE",
    "WORKERS",
]

ERROR_SCHEMA = "dreamplan.error/1"  #: the ``schema`` of the JSON a command prints on stdout when it fails


def error_document(kind: str, message: str, exit_code: int) -> dict[str, Any]:
    """What a command given ``--json`` prints on stdout when it stops on bad input or a
    usage error, in one shape for every command: ``{"schema": ERROR_SCHEMA, "ok": false,
    "error": {"kind", "message"}, "exit_code"}``; ``kind`` names the error (``usage``,
    ``bad_input``, ``unknown_name``, ``scene``, ``model``, ...: :func:`error_kind`),
    ``message`` is the line printed on stderr and ``exit_code`` the command's."""
    return {"schema": ERROR_SCHEMA, "ok": False, "error": {"kind": kind, "message": message}, "exit_code": exit_code}


def error_kind(exc: BaseException) -> str:
    """The ``kind`` of an error in :func:`error_document`: the error's class name in snake
    case without "Error" (``UnknownNameError`` -> ``unknown_name``, ``ModelError`` ->
    ``model``); ``bad_input`` for a plain :class:`DreamplanError`."""
    if type(exc) is DreamplanError:
        return "bad_input"
    name = type(exc).__name__.removesuffix("Error") or "bad_input"
    return "".join(f"_{c.lower()}" if c.isupper() and k else c.lower() for k, c in enumerate(name))


def _usage_failed(exc: Any, as_json: bool) -> None:
    """A usage error (an unknown option or command, a missing argument, a value out of
    range) as one or two plain lines on stderr, what was wrong and where the valid options
    are, instead of typer's boxed panel; with ``--json`` also :func:`error_document` on
    stdout."""
    message = exc.format_message()
    ctx: typer.Context | None = getattr(exc, "ctx", None)
    hint = _instruction_hint(message, ctx)
    if hint:
        message = f"{message}; {hint}"
    typer.echo(f"error: {visible(message)}", err=True)
    if ctx is not None:
        typer.echo(f"see the valid options and arguments: {visible(ctx.command_path)} --help", err=True)
    if as_json:
        print_json(error_document("usage", message, exc.exit_code))


def _instruction_hint(message: str, ctx: Any) -> str:
    """What a usage error of a command that takes an instruction most likely means: the
    instruction typed without quotes (words left over), or one that begins with '-'."""
    name = getattr(getattr(ctx, "command", None), "name", "")
    if name not in ("run", "imagine"):
        return ""
    if "unexpected extra argument" in message:
        return f'the instruction is one argument: put it in quotes, for example dreamplan {name} "put red on blue"'
    if message.startswith("No such option") and not message.split(":")[-1].strip().startswith("--"):
        return f'an instruction that begins with "-" goes after "--", for example dreamplan {name} -- "-red on blue"'
    return ""


class _Commands(ReadableGroup):
    """dreamplan's command group: readable placeholders in ``--help``
    (:class:`~dreamplan.cli.help_types.ReadableGroup`), and a usage error reported by
    :func:`_usage_failed` (plain lines, the JSON object with ``--json``), with the same
    exit code (2)."""

    def main(  # type: ignore[override]
        self,
        args: list[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        argv = list(sys.argv[1:] if args is None else args)
        if not standalone_mode:
            return super().main(argv, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(argv, prog_name, complete_var, standalone_mode=False, **extra)
        except typer.TyperException as exc:  # typer's own click: its usage errors derive from this public base
            if type(exc).__name__ == "NoArgsIsHelpError":  # the help is printed already (typer tells it by name too)
                sys.exit(exc.exit_code)  # type: ignore[attr-defined]
            options = argv[: argv.index("--")] if "--" in argv else argv  # after "--": arguments, not options
            _usage_failed(exc, "--json" in options)
            sys.exit(exc.exit_code)  # type: ignore[attr-defined]
        except typer.Abort:
            typer.echo("aborted", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=_Commands,
    name="dreamplan",
    help="Interpretable plans from language for a tabletop robot.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

F = TypeVar("F", bound=Callable[..., Any])

CONTROLLER_OPTION = typer.Option(
    None,
    "--controller-option",
    metavar="KEY=VALUE",
    help="A setting of the controller's constructor, e.g. time_limit_s=5; repeatable. Values are read as "
    "int, float, bool (true/false) or text; `dreamplan controllers` lists each controller's options.",
)
BACKEND_OPTION = typer.Option(
    DEFAULT_BACKEND,
    "--backend",
    help="Where episodes run: local (processes on this machine) or ray (needs the ray extra, docs/cluster.md).",
)
ADDRESS_OPTION = typer.Option(
    None,
    "--address",
    help="Ray cluster to join (HOST:PORT of its head, or auto); default: a local Ray with --workers CPUs.",
)
STEP_TIMEOUT = typer.Option(
    DEFAULT_STEP_TIMEOUT_S,
    "--step-timeout",
    metavar="SECONDS",
    help="Wall time one controller step may take; a step over it fails and stops the plan (exit 4).",
)
#: the declarations ``run`` and ``imagine`` share (``scene show`` and ``collect`` have their own wording)
INSTRUCTION = typer.Argument(None, help='What to do, e.g. "put red on blue".')
SEED = typer.Option(None, "--seed", help="Scene seed (default 0).")
SCENE = typer.Option(None, "--scene", help="MJCF scene file instead of a seed.")
MODEL = typer.Option(
    None, "--model", help="Model directory (default: the shipped model trained for the robot, see: dreamplan robots)."
)
OUT = typer.Option(None, "--out", help="Output directory (default: a new one under dreamplan-runs/).")
WORKERS = typer.Option(DEFAULT_WORKERS, "--workers", min=1, help="Worker processes.")  #: ``eval`` and ``collect``


MAX_SEED = 2**31 - 1  #: the largest scene seed a command takes
MAX_EPISODES = 100_000  #: the most episodes per condition or collection: every episode's record is held in memory
MAX_WORKERS = 256  #: the most worker processes a command starts
MAX_STEP_TIMEOUT_S = 86_400.0  #: the longest --step-timeout [s] (one day)


def check_range(option: str, value: Any, low: float | None = None, high: float | None = None, why: str = "") -> Any:
    """``value`` (of command-line ``option``) if it is a finite number from ``low`` to
    ``high`` (inclusive; None: unbounded); else a :class:`DreamplanError` naming the
    option, the valid range (``why``: what bounds it) and the value given. None
    (an option not given) passes. Commands call it before they claim or start anything."""
    if value is None:
        return value
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if number and math.isfinite(value) and (low is None or value >= low) and (high is None or value <= high):
        return value
    kind = "an integer" if isinstance(value, int) else "a finite number"
    if low is not None and high is not None:
        span = f" from {_num(low)} to {_num(high)}"
    elif low is not None:
        span = f" of at least {_num(low)}"
    else:
        span = f" of at most {_num(high)}" if high is not None else ""
    raise DreamplanError(f"{option} must be {kind}{span}{f' ({why})' if why else ''}, got {value!r}")


def check_step_timeout(value: float) -> float:
    """``--step-timeout`` if it is a positive number of seconds, at most a day; else a
    :class:`DreamplanError` saying so."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= MAX_STEP_TIMEOUT_S):
        raise DreamplanError(
            f"--step-timeout must be a positive number of seconds, at most "
            f"{_num(MAX_STEP_TIMEOUT_S)} (a day), got {value!r}"
        )
    return value


def _num(v: float) -> str:
    return str(v) if isinstance(v, int) else f"{v:g}"


A = TypeVar("A")
R = TypeVar("R")

_DECLARED = "dreamplan.cli"  #: the key of a field's typer declaration in its metadata


def cli_field(declaration: Any) -> Any:
    """A field of a command's options dataclass (see the module's docstring):
    ``declaration`` is typer's, ``typer.Option(...)`` or ``typer.Argument(...)``, with
    the default, the flag's names, its help and its checks."""
    return dataclasses.field(metadata={_DECLARED: declaration})


def parsed_as(options: type[A]) -> Callable[[Callable[[A], R]], Callable[..., R]]:
    """Make ``command(args: options)`` a typer command: the function typer registers
    has one keyword parameter per field of the dataclass ``options`` (its annotation
    and its :func:`cli_field` declaration), in field order, which is the order of
    ``--help``; the values typer parses are passed on as one ``options`` object."""
    fields = dataclasses.fields(options)  # type: ignore[arg-type]
    # the command modules do without ``from __future__ import annotations``: their fields' types are the types
    # themselves, and --help need not evaluate strings (get_type_hints: ~4 ms for the six commands)
    hints = (
        get_type_hints(options) if any(isinstance(f.type, str) for f in fields) else {f.name: f.type for f in fields}
    )
    params = [
        inspect.Parameter(
            f.name, inspect.Parameter.KEYWORD_ONLY, default=f.metadata[_DECLARED], annotation=hints[f.name]
        )
        for f in fields
    ]

    def decorate(command: Callable[[A], R]) -> Callable[..., R]:
        def parsed(**values: Any) -> R:
            return command(options(**values))

        functools.update_wrapper(parsed, command, assigned=("__module__", "__name__", "__qualname__", "__doc__"))
        del parsed.__wrapped__  # type: ignore[attr-defined]  # typer reads the signature below, not the command's (args: options)
        parsed.__signature__ = inspect.Signature(params, return_annotation=None)  # type: ignore[attr-defined]
        parsed.__annotations__ = {p.name: p.annotation for p in params}
        return parsed

    return decorate


def flag(*names: str, help: str) -> Any:
    """An on/off option (default off): in the help without a value placeholder, since
    it takes none (``--json``, not ``--json <bool>``)."""
    return typer.Option(False, *names, help=help, metavar="")


FORCE = flag("--force", help="Overwrite an earlier run's files in --out.")  #: ``run`` and ``imagine``
SETTLE = flag("--settle", help="Let physics settle the scene (1 s, arm still) before checking and using it.")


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
    """0 success, 1 task failed (or a file of the run could not be written after the arm
    moved: ``output_error``), 3 not executed: stopped by its verdict (needs
    clarification) or the plan declined at the prompt, 4 the controller raised,
    returned garbage or hung (:func:`dreamplan.reports.run_exit_code`, the rule the
    Python API's reports use too)."""
    from dreamplan.reports import run_exit_code as rule  # lazy: reports reads tasks, which loads numpy

    return rule(report)


def err(message: str) -> None:
    """One line on stderr; control and bidirectional characters of outside text in it
    (a path, a plugin's message) are written visibly (:func:`~dreamplan.cli.console.visible`)."""
    typer.echo(f"error: {visible(message)}", err=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP (``kill PID``, a closed terminal), raised where the process is as
    Ctrl-C would be, so a command ends the way an interrupted one does: its claims on its
    output directories released, a run's report marked unfinished, one line on stderr and,
    with ``--json``, an error document; exit code 128 + the signal's number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum
        self.what = f"terminated ({signal.Signals(signum).name})"


def stop_on_termination() -> None:
    """Have SIGTERM and SIGHUP raise :class:`Terminated` (the command line calls it once,
    before a command runs). A signal the process does not take by default is left as it
    is: ``nohup dreamplan train ...`` still ignores the terminal's hangup."""

    def raise_terminated(signum: int, frame: Any) -> None:
        raise Terminated(signum)

    for sig in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)):
        if sig is None or signal.getsignal(sig) is not signal.SIG_DFL:
            continue  # a signal the process was told to ignore stays ignored (nohup: SIGHUP)
        try:
            signal.signal(sig, raise_terminated)
        except (ValueError, OSError):  # not the main thread, or not allowed here
            pass


def handle_errors(fn: F) -> F:
    """Turn a :class:`DreamplanError` into one stderr line and its exit code; when the
    command was given ``--json`` (its ``as_json`` parameter), also :func:`error_document`
    on stdout, so a script reading stdout always gets one JSON object."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        as_json = bool(kwargs.get("as_json"))
        try:
            return fn(*args, **kwargs)
        except DreamplanError as exc:
            err(str(exc))
            if as_json:
                print_json(error_document(error_kind(exc), str(exc), exc.exit_code))
            raise typer.Exit(code=exc.exit_code) from None
        except KeyboardInterrupt as exc:
            # Ctrl-C (exit 130), or SIGTERM / SIGHUP turned into an interrupt (128 + the signal)
            what = getattr(exc, "what", "interrupted")
            code = 128 + getattr(exc, "signum", signal.SIGINT)
            err(what)
            if as_json:
                print_json(error_document("interrupted", what, code))
            raise typer.Exit(code=code) from None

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
    from dreamplan.io import is_stdout, kind_of  # lazy: io's secrets and tempfile cost --help ~10 ms

    if is_stdout(path):
        return path
    kind = kind_of(path)
    if kind is not None and kind != "a regular file":
        raise OutputError(
            f"refusing to write {path}: it is {kind}; give the path of a regular file, or -o - to write to stdout"
        )
    if kind is not None and not force:
        raise OutputError(f"{path} already exists; choose another -o or pass --force to overwrite it")
    if not path.parent.is_dir():
        raise OutputError(f"directory {path.parent} does not exist")
    return path


def wrote(path: Path) -> None:
    """Say where the output went: on stdout, unless the output itself went there."""
    from dreamplan.io import is_stdout  # lazy: io's secrets and tempfile cost --help ~10 ms

    if not is_stdout(path):
        typer.echo(f"wrote {visible(str(path))}")
