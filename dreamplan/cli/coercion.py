"""Command-line values converted without pydantic where the result is plain.

typer (0.29 and later) converts every option's value, even an option left out, with a
pydantic ``TypeAdapter``: importing pydantic and building the adapters of a command
costs about 0.15 s of CPU per process, more than the plan itself. :func:`quick_values`
gives each parameter of a command a converter that returns, without pydantic, what
typer's adapter returns for the values whose conversion has one obvious result:

- an option left out (``None``): ``None``, or ``()`` for a repeatable one, as typer;
- ``str``: a ``str`` value, unchanged;
- ``int``: an ``int`` value, unchanged, or a string of decimal digits (an optional
  minus, no leading zero, at most 18 digits), read by ``int``;
- ``float``: a ``float`` value, unchanged;
- ``Path``: a non-empty string, checked by typer's own path rules (exists, file or
  directory, ...) as a ``Path``; an empty (or blank) one is refused, as typer would
  read it as the current directory (the one rule here typer does not have; where
  typer's internals differ and this module is not used, typer's reading stands);

when the parameter has no parser, range or file mode. Anything else (a malformed
number, a list, a choice, an option with constraints) goes to typer's own converter,
so its errors and results are typer's. A typer without these parts (an older or newer
one) is left alone.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

__all__ = ["quick_values", "QuickValue"]

_INT = re.compile(r"-?(?:0|[1-9][0-9]{0,17})")


class QuickValue:
    """The converter of one parameter: the plain cases here, the rest typer's
    (built on first need). ``coerce(value, param, ctx)`` is what typer calls."""

    def __init__(self, descriptor: Any) -> None:
        self.descriptor = descriptor
        self._typer: Any = None

    def _plain(self, value: Any, param: Any, ctx: Any) -> tuple[bool, Any]:
        d = self.descriptor
        info = d.parameter_info
        if d.file_annotation is not None or info.parser is not None:
            return False, None
        kind = d.validation_annotation
        if kind is str and type(value) is str:
            return True, value
        if kind is int and info.min is None and info.max is None and not info.clamp:
            if type(value) is int:
                return True, value
            if type(value) is str and _INT.fullmatch(value):
                return True, int(value)
        if kind is float and info.min is None and info.max is None and not info.clamp and type(value) is float:
            return True, value
        if kind is Path and type(value) is str and not value.strip():
            import typer

            # Path("") is the current directory: an unset shell variable would write or read there
            raise typer.BadParameter("is empty; give a path (an unset shell variable?)", ctx=ctx, param=param)
        if kind is Path and type(value) is str and value and "\0" not in value and info.path_type is None:
            from typer._param_types import coerce_cli_path

            return True, coerce_cli_path(Path(value), info, path_type=Path, param=param, ctx=ctx)
        return False, None

    def coerce(self, value: Any, param: Any, ctx: Any) -> Any:
        multi = param.multiple or param.nargs == -1
        if value is None:
            return () if multi else None
        if not multi:
            done, result = self._plain(value, param, ctx)
            if done:
                return result
        if self._typer is None:
            from typer._coercion import build_runtime_param

            self._typer = build_runtime_param(self.descriptor)
        return self._typer.coerce(value, param=param, ctx=ctx)


def _usable(param: Any) -> bool:
    """Whether ``param`` is a typer parameter of the layout :class:`QuickValue` knows."""
    d = getattr(param, "type_descriptor", None)
    info = getattr(d, "parameter_info", None)
    return (
        hasattr(param, "_runtime_param")
        and d is not None
        and all(hasattr(d, a) for a in ("validation_annotation", "file_annotation"))
        and all(hasattr(info, a) for a in ("parser", "min", "max", "clamp", "path_type"))
    )


def quick_values(params: list[Any]) -> list[Any]:
    """Give each of ``params`` (a command's click parameters) a :class:`QuickValue`
    unless it has a converter already; returns ``params``."""
    try:
        import typer._coercion  # noqa: F401  (the converter of the rest)
        import typer._param_types  # noqa: F401  (typer's path rules)
    except ImportError:
        return params
    for p in params:
        if _usable(p) and p._runtime_param is None:
            p._runtime_param = QuickValue(p.type_descriptor)
    return params
