"""Controller plugins, discovered from the ``dreamplan.controllers`` entry-point group.

Plugins load on request, never as a side effect of importing dreamplan. The
built-in controllers are registered through the same group by dreamplan's own
``pyproject.toml``. A plugin that fails to import or does not satisfy
:class:`~dreamplan.control.base.Controller` raises :class:`~dreamplan.errors.PluginError`
naming the plugin; nothing is skipped silently.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata

from dreamplan.control.base import Controller
from dreamplan.errors import PluginError, UnknownNameError

__all__ = ["GROUP", "ControllerEntry", "entries", "load", "create", "load_all"]

GROUP = "dreamplan.controllers"


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller: its name, ``module:Attr`` value and distribution."""

    name: str
    value: str
    package: str
    _ep: metadata.EntryPoint

    def load(self) -> type[Controller]:
        """Import and validate the controller class."""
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
    """Registered controllers by name (nothing is imported). Duplicates are refused."""
    found: dict[str, ControllerEntry] = {}
    for ep in _entry_points():
        dist = getattr(ep, "dist", None)
        package = dist.metadata["Name"] if dist is not None else ep.value.split(":")[0].split(".")[0]
        entry = ControllerEntry(ep.name, ep.value, package, ep)
        other = found.get(ep.name)
        if other is not None and other.value != entry.value:
            raise PluginError(
                f"controller name {ep.name!r} is registered twice: by {other.package} "
                f"({other.value}) and by {entry.package} ({entry.value}); uninstall one"
            )
        found[ep.name] = entry
    return dict(sorted(found.items()))


def load(name: str) -> type[Controller]:
    """The validated controller class registered as ``name``."""
    known = entries()
    if name not in known:
        raise UnknownNameError("controller", name, known)
    return known[name].load()


def create(name: str) -> Controller:
    """A new instance of the controller registered as ``name``."""
    cls = load(name)
    try:
        return cls()
    except Exception as exc:
        raise PluginError(f"controller plugin {name!r} could not be constructed: {exc}") from exc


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
