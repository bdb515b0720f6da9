"""Controller plugins, discovered from the ``dreamplan.controllers`` entry-point group.

Plugins load on request, never as a side effect of importing dreamplan. The
built-in controllers are registered through the same group by dreamplan's own
``pyproject.toml``. A plugin that fails to import or does not satisfy
:class:`~dreamplan.control.base.Controller` raises :class:`~dreamplan.errors.PluginError`
naming the plugin; nothing is skipped silently.

A name registered by two packages is an error only when that name is used
(:func:`load`, :func:`create`); every other controller stays usable.
:func:`create` passes settings (``--controller-option key=value``) to the
controller's constructor, checked against its signature first.
"""

from __future__ import annotations

import contextlib
import inspect
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from dreamplan.control.base import Controller
from dreamplan.errors import ControllerOptionError, PluginError, UnknownNameError, suggest

__all__ = ["GROUP", "ControllerEntry", "entries", "load", "create", "load_all", "options", "parse_options"]

GROUP = "dreamplan.controllers"


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller: its name, ``module:Attr`` value and distribution.

    clashes: the other registrations of the same name, as "package (module:Attr)";
    empty unless two packages claim the name, which makes it unusable.
    """

    name: str
    value: str
    package: str
    _ep: metadata.EntryPoint
    clashes: tuple[str, ...] = ()

    def clash_error(self) -> PluginError | None:
        """The error using this name gives when more than one package registers it."""
        if not self.clashes:
            return None
        return PluginError(
            f"controller name {self.name!r} is registered more than once: by {self.package} ({self.value}) and by "
            f"{' and by '.join(self.clashes)}; uninstall all but one to use it (other controllers are unaffected)"
        )

    def load(self) -> type[Controller]:
        """Import and validate the controller class (a clashing name is refused)."""
        clash = self.clash_error()
        if clash is not None:
            raise clash
        try:
            obj = self._ep.load()
        except Exception as exc:
            raise PluginError(
                f"controller plugin {self.name!r} (package {self.package}, {self.value}) "
                f"failed to import: {type(exc).__name__}: {exc}"
            ) from exc
        problems = validate(obj, self.name)
        if problems:
            raise PluginError(
                f"controller plugin {self.name!r} (package {self.package}, {self.value}) "
                "does not satisfy dreamplan.control.base.Controller: " + "; ".join(problems)
            )
        return obj


def validate(obj: object, name: str) -> list[str]:
    """What is wrong with ``obj`` as the controller registered as ``name`` (empty: fine)."""
    if not isinstance(obj, type) or not issubclass(obj, Controller):
        return [f"{obj!r} is not a subclass of dreamplan.control.base.Controller"]
    problems = []
    if getattr(obj, "__abstractmethods__", None):
        problems.append("it does not implement " + ", ".join(sorted(obj.__abstractmethods__)))
    if obj.name != name:
        problems.append(f"its class attribute name is {obj.name!r}, but it is registered as {name!r}")
    desc = obj.description
    if not isinstance(desc, str) or not desc.strip() or "\n" in desc.strip():
        problems.append("its class attribute description must be one non-empty line")
    return problems


def _entry_points() -> list[metadata.EntryPoint]:
    return list(metadata.entry_points(group=GROUP))


def entries() -> dict[str, ControllerEntry]:
    """Registered controllers by name (nothing is imported).

    A name registered with different ``module:Attr`` values (two packages) is kept
    with its :attr:`ControllerEntry.clashes` filled in; it fails only when used.
    """
    found: dict[str, ControllerEntry] = {}
    for ep in _entry_points():
        dist = getattr(ep, "dist", None)
        package = dist.metadata["Name"] if dist is not None else ep.value.split(":")[0].split(".")[0]
        entry = ControllerEntry(ep.name, ep.value, package, ep)
        first = found.get(ep.name)
        if first is None:
            found[ep.name] = entry
        elif first.value != entry.value:  # the same value twice is one package seen twice
            other = f"{entry.package} ({entry.value})"
            if other not in first.clashes:
                found[ep.name] = ControllerEntry(
                    first.name, first.value, first.package, first._ep, (*first.clashes, other)
                )
    return dict(sorted(found.items()))


def load(name: str) -> type[Controller]:
    """The validated controller class registered as ``name``."""
    known = entries()
    if name not in known:
        raise UnknownNameError("controller", name, known)
    return known[name].load()


def _parameters(cls: type[Controller]) -> tuple[dict[str, inspect.Parameter], bool]:
    """The constructor's keyword parameters, and whether it takes any ``**kwargs``."""
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return {}, True  # a constructor that cannot be introspected: let it judge
    params = {n: p for n, p in sig.parameters.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    return params, any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())


def options(cls: type[Controller]) -> dict[str, Any]:
    """The settings ``cls`` accepts, with their defaults (``None`` when there is none)."""
    params, _ = _parameters(cls)
    return {n: (None if p.default is p.empty else p.default) for n, p in params.items()}


def _coerce(name: str, key: str, value: Any, default: Any) -> Any:
    """``value`` as the type of ``default`` (an int is a valid float), or an error."""
    if default is None or default is inspect.Parameter.empty:
        return value
    want = type(default)
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, str):
        ok, value = True, str(value) if not isinstance(value, str) else value
    else:
        ok = isinstance(value, want)
    if not ok:
        raise ControllerOptionError(
            f"controller {name!r} option {key!r} must be of type {want.__name__} (default {default!r}), got {value!r}"
        )
    return value


def create(name: str, **settings: Any) -> Controller:
    """A new instance of the controller registered as ``name``, built with ``settings``.

    Each setting must be a keyword parameter of the controller's constructor (unless
    it takes ``**kwargs``) and match its default's type (an int is accepted for a
    float). An unknown or ill-typed setting raises
    :class:`~dreamplan.errors.ControllerOptionError` listing the valid ones; a
    constructor that rejects a value raises :class:`~dreamplan.errors.PluginError`.
    """
    cls = load(name)
    params, any_kw = _parameters(cls)
    given = {}
    for key, value in settings.items():
        if key not in params and not any_kw:
            valid = ", ".join(f"{n}={d!r}" for n, d in options(cls).items()) or "none"
            raise ControllerOptionError(
                f"controller {name!r} has no option {key!r}{suggest(key, params)}; valid options (defaults): {valid}"
            )
        given[key] = _coerce(name, key, value, params[key].default if key in params else None)
    try:
        with contextlib.redirect_stdout(sys.stderr):  # stdout may carry --json output
            return cls(**given)
    except Exception as exc:
        what = " with " + ", ".join(f"{k}={v!r}" for k, v in given.items()) if given else ""
        raise PluginError(f"controller plugin {name!r} could not be constructed{what}: {exc}") from exc


def _parse_value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def parse_options(items: Iterable[str] | None) -> dict[str, Any]:
    """``["time_limit_s=5", "goal_lift_m=0"]`` as ``{"time_limit_s": 5, "goal_lift_m": 0}``.

    Values read as int, then float, then bool (true/false, yes/no, on/off), else str.
    A malformed item or a key given twice raises
    :class:`~dreamplan.errors.ControllerOptionError`.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ControllerOptionError(
                f"--controller-option {item!r} is not KEY=VALUE with KEY a setting name (e.g. time_limit_s=5)"
            )
        if key in out:
            raise ControllerOptionError(f"--controller-option {key!r} is given twice")
        out[key] = _parse_value(value.strip())
    return out


def load_all() -> tuple[dict[str, type[Controller]], list[PluginError]]:
    """Every registered controller class, and an error for each that failed to load."""
    ok: dict[str, type[Controller]] = {}
    errors: list[PluginError] = []
    for name, entry in entries().items():
        try:
            ok[name] = entry.load()
        except PluginError as exc:
            errors.append(exc)
    return ok, errors
