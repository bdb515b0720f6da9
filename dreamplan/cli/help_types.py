"""Value placeholders in ``--help`` that a person reads, not Python's type names.

Typer prints an option's annotation as its placeholder: ``--help <bool>``,
``--fault <list[str]>``, ``--data <list[Path]>``. Here every command and group of the
app gets a click class that, for each option without an explicit ``metavar``, shows

- nothing for an on/off flag (``--help``, ``--json``): it takes no value;
- the element's placeholder and "repeatable" for an option given several times
  (``--fault <str>, repeatable``, ``--data <path>, repeatable``);
- typer's own placeholder otherwise (``<int>``, ``<path>``, ``<float>``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, get_args, get_origin

import typer
from typer.core import TyperCommand, TyperGroup, TyperOption

from dreamplan.cli.coercion import quick_values

__all__ = ["placeholder", "ReadableCommand", "ReadableGroup", "readable_help_types"]

_NAMES = {str: "str", int: "int", float: "float", bool: "bool", Path: "path"}


def placeholder(param: Any) -> str | None:
    """The placeholder of ``param`` (a click parameter) in ``--help``: ``""`` for a
    flag, ``"<X>, repeatable"`` for an option given several times, ``None`` (typer's
    own) otherwise or when ``param`` already has a metavar."""
    if not isinstance(param, TyperOption) or param.metavar is not None:
        return None
    if param.is_flag or param.count:
        return ""
    desc = getattr(param, "type_descriptor", None)
    if desc is not None and desc.is_list and not desc.is_choice:
        annotation = desc.annotation
        if get_origin(annotation) is list:
            (element,) = get_args(annotation) or (str,)
            name = _NAMES.get(element, getattr(element, "__name__", "value").lower())
            return f"<{name}>, repeatable"
    return None


def _readable(params: list[Any]) -> list[Any]:
    for p in params:
        shown = placeholder(p)
        if shown is not None:
            p.metavar = shown
    return params


class ReadableCommand(TyperCommand):
    """A command whose options' placeholders are :func:`placeholder` (help option too),
    its values converted by :func:`~dreamplan.cli.coercion.quick_values`."""

    def get_params(self, ctx: Any) -> list[Any]:
        return quick_values(_readable(super().get_params(ctx)))


class ReadableGroup(TyperGroup):
    """A command group whose options' placeholders are :func:`placeholder`."""

    def get_params(self, ctx: Any) -> list[Any]:
        return quick_values(_readable(super().get_params(ctx)))


def readable_help_types(app: typer.Typer) -> None:
    """Give ``app``, its commands and its sub-apps (recursively) the readable classes;
    a command that names its own ``cls`` keeps it."""
    if not isinstance(app.info.cls, type) or app.info.cls is TyperGroup:  # typer's default
        app.info.cls = ReadableGroup
    for info in app.registered_commands:
        if not isinstance(info.cls, type) or info.cls is TyperCommand:
            info.cls = ReadableCommand
    for group in app.registered_groups:
        if group.typer_instance is not None:
            readable_help_types(group.typer_instance)
