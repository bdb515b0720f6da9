"""Robots, discovered from the ``dreamplan.robots`` entry-point group, or read from a file.

An entry point names a :class:`~dreamplan.robots.description.RobotDescription`, or a
function of no arguments returning one (``my_robot = "my_pkg.robot:describe"``); its
name must be the description's name. dreamplan's own robots (``capsule-arm``, the
default, and ``panda``) are registered by its ``pyproject.toml`` exactly so. Nothing
loads as a side effect of importing dreamplan; a plugin that fails to import or
returns something else raises :class:`~dreamplan.robots.description.RobotError`
naming it. A robot can also be given as the path of its TOML description
(:func:`~dreamplan.robots.description.load_robot_file`), registering nothing.

A model directory names the robot it was trained for in its manifest (``robot``;
absent: the capsule arm, which every model made before robots were a seam knows);
:func:`check_model_robot` refuses a model used with another robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from dreamplan.errors import DreamplanError, suggest
from dreamplan.io import read_json
from dreamplan.robots.capsule_arm import CAPSULE_ARM, describe
from dreamplan.robots.description import RobotDescription, RobotError, load_robot_file

__all__ = [
    "ROBOT_GROUP",
    "DEFAULT_ROBOT",
    "RobotEntry",
    "entries",
    "load",
    "load_all",
    "resolve_robot",
    "model_robot",
    "check_model_robot",
    "datasets_robot",
]

ROBOT_GROUP = "dreamplan.robots"
DEFAULT_ROBOT = CAPSULE_ARM  #: the robot of a scene that names none, and of a model whose manifest names none


@dataclass(frozen=True)
class RobotEntry:
    """A registered robot: its name, ``module:attr`` value and distribution; ``clashes``:
    other registrations of the same name ("package (module:attr)"), which make it unusable."""

    name: str
    value: str
    package: str
    _ep: metadata.EntryPoint
    clashes: tuple[str, ...] = ()

    def load(self) -> RobotDescription:
        """Import the entry point and return its checked description."""
        where = f"robot plugin {self.name!r} (package {self.package}, {self.value})"
        if self.clashes:
            raise RobotError(
                f"robot name {self.name!r} is registered more than once: by {self.package} "
                f"({self.value}) and by {' and by '.join(self.clashes)}; uninstall all but one"
            )
        try:
            obj = self._ep.load()
            desc = obj() if callable(obj) and not isinstance(obj, RobotDescription) else obj
        except RobotError as exc:
            raise RobotError(f"{where}: {exc}") from exc
        except Exception as exc:
            raise RobotError(f"{where} failed to load: {type(exc).__name__}: {exc}") from exc
        if not isinstance(desc, RobotDescription):
            raise RobotError(
                f"{where} gave {type(desc).__name__}, not a dreamplan.robots.description."
                "RobotDescription (or a function returning one)"
            )
        problems = desc.problems()
        if desc.name != self.name:
            problems.append(f"its description is named {desc.name!r}, but it is registered as {self.name!r}")
        if problems:
            raise RobotError(f"{where}: " + "; ".join(problems))
        return desc


def entries() -> dict[str, RobotEntry]:
    """Registered robots by name (nothing is imported)."""
    found: dict[str, RobotEntry] = {}
    for ep in metadata.entry_points(group=ROBOT_GROUP):
        dist = getattr(ep, "dist", None)
        package = dist.metadata["Name"] if dist is not None else ep.value.split(":")[0].split(".")[0]
        entry = RobotEntry(ep.name, ep.value, package, ep)
        first = found.get(ep.name)
        if first is None:
            found[ep.name] = entry
        elif first.value != entry.value:
            found[ep.name] = RobotEntry(
                first.name, first.value, first.package, first._ep, (*first.clashes, f"{entry.package} ({entry.value})")
            )
    return dict(sorted(found.items()))


def load(name: str) -> RobotDescription:
    """The description of the robot registered as ``name``."""
    known = entries()
    if name not in known:
        hint = (
            "; dreamplan's own robots are missing too: reinstall dreamplan (pip install -e .) so that its "
            "entry points are seen"
            if not known
            else ""
        )
        raise RobotError(
            f"unknown robot {name!r}{suggest(name, known)}; registered: "
            f"{', '.join(known) or 'none'}, or give the path of a robot.toml{hint}"
        )
    return known[name].load()


def load_all() -> tuple[dict[str, RobotDescription], list[RobotError]]:
    """Every registered robot's description, and an error for each that failed to load."""
    ok: dict[str, RobotDescription] = {}
    errors: list[RobotError] = []
    for name, entry in entries().items():
        try:
            ok[name] = entry.load()
        except RobotError as exc:
            errors.append(exc)
    return ok, errors


def resolve_robot(robot: "RobotDescription | str | Path | None") -> RobotDescription:
    """``robot`` as a description: itself; None: the default robot (the capsule arm);
    a path (a name ending in ``.toml``, or holding a path separator) of a robot TOML
    file; otherwise a registered robot's name."""
    if robot is None:
        return describe()
    if isinstance(robot, RobotDescription):
        return robot
    text = str(robot)
    if isinstance(robot, Path) or text.endswith(".toml") or "/" in text or "\\" in text:
        return load_robot_file(text)
    return load(text)


def model_robot(model_dir: str | Path) -> str:
    """The robot the model in ``model_dir`` was trained for: its manifest's ``robot``
    field, or :data:`DEFAULT_ROBOT` when the manifest has none (every model made before
    robots were a seam); an unreadable manifest is left to the model loader to report.
    The manifest is read as the loader reads it and kept for it (``read_json(shared=True)``):
    a command that picks a model by its robot, loads it and checks it reads the file once."""
    try:
        manifest = read_json(Path(model_dir) / "manifest.json", RobotError, shared=True)
    except DreamplanError:
        return DEFAULT_ROBOT
    robot = manifest.get("robot", DEFAULT_ROBOT) if isinstance(manifest, dict) else DEFAULT_ROBOT
    return robot if isinstance(robot, str) and robot else DEFAULT_ROBOT


def check_model_robot(model_dir: str | Path, robot: RobotDescription) -> None:
    """Refuse (:class:`RobotError`) the model in ``model_dir`` for a scene with ``robot``
    unless the model was trained for that robot: its images, joint state and actions are
    that robot's."""
    trained = model_robot(model_dir)
    if trained != robot.name:
        raise RobotError(
            f"the model in {model_dir} was trained for the robot {trained!r}, but this scene's robot is "
            f"{robot.name!r}: its camera images and joint angles would be unlike anything the model has seen. Use "
            f"a model trained for {robot.name!r} (--model DIR; its manifest names its robot), run the true plan "
            f"without a model (dreamplan run --goal red:blue --robot {robot.name}), or use the robot {trained!r}"
        )


def datasets_robot(configs: list[dict]) -> str:
    """The name of the robot that collected every dataset of ``configs`` (their
    collection configs, whose ``robot`` is a name, a robot TOML path or absent: the
    capsule arm), for the manifest of a model trained on them; raises
    :class:`RobotError` when they name different robots or one cannot be read."""
    names = set()
    for cfg in configs:
        given = cfg.get("robot")
        try:
            names.add(resolve_robot(given).name)
        except RobotError as exc:
            raise RobotError(f"the robot {given!r} a dataset was collected with cannot be read ({exc})") from exc
    if len(names) > 1:
        raise RobotError(
            f"the datasets were collected with different robots ({', '.join(sorted(names))}); "
            "a model learns one robot: train on datasets of one robot"
        )
    return names.pop() if names else DEFAULT_ROBOT
