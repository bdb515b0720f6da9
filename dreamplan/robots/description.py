"""What dreamplan needs to know about a robot: a small typed description beside its MJCF.

A robot is an arm of hinge joints driven by joint ``position`` actuators, ending in a
gripper whose fingers one ``position`` actuator opens and closes, with a site at the
grip point (its z axis the approach direction, its y axis the axis the fingers close
along). Everything else (links, geometry, masses, gains) lives in the robot's own MJCF
file, which the scene builder puts into every scene (:mod:`dreamplan.robots.mjcf`).

A description is read from a TOML file (:func:`load_robot_file`) whose ``mjcf`` key
names the MJCF file beside it, or built in Python by a package and registered under
the ``dreamplan.robots`` entry-point group (:mod:`dreamplan.robots.registry`). Units:
metres, radians.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dreamplan.errors import DreamplanError

__all__ = [
    "RobotError",
    "Gripper",
    "Placement",
    "Workspace",
    "RobotDescription",
    "load_robot_file",
    "description_from_mapping",
    "ROBOT_NAME_RE",
]

ROBOT_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,63}$")  #: a robot name: lower case, digits, - _ .


class RobotError(DreamplanError):
    """A robot description that cannot be read, or a robot that cannot be used here."""


@dataclass(frozen=True)
class Gripper:
    """The gripper: its ``position`` actuator, the actuator commands that open and close
    it fully, the finger joints whose positions measure the opening (each joint's range
    runs from closed to open) and ``stroke_m``: the distance between the finger pads
    fully open minus fully closed [m]."""

    actuator: str
    open: float
    closed: float
    finger_joints: tuple[str, ...]
    stroke_m: float


@dataclass(frozen=True)
class Placement:
    """Where the robot's base stands: ``position`` (3,) [m] in the world (table top at
    z = 0, x forward towards the blocks) and ``yaw`` [rad] about world z."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def is_origin(self) -> bool:
        return not any(self.position) and self.yaw == 0.0


@dataclass(frozen=True)
class Workspace:
    """The box the robot claims to reach with a top-down grasp: x, y, z ranges [m] of
    the grip point, world frame. It must hold the blocks' workspace
    (:data:`dreamplan.sim.scene.WORKSPACE_X` / ``WORKSPACE_Y``) from the table up to a
    hover above a three-block tower (``dreamplan robots check`` measures it)."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]


@dataclass(frozen=True)
class RobotDescription:
    """A robot: its name and one-line description, its MJCF text (a ``<mujoco>``
    document whose worldbody holds one body, the robot's base; see
    :mod:`dreamplan.robots.mjcf`), the arm's joint and actuator names in chain order,
    the end-effector site, the gripper, the home posture (one angle per arm joint [rad]:
    where inverse kinematics prefers the arm to be), the base placement and the
    reachable workspace. ``mjcf_dir``: the directory relative file names in the MJCF
    (meshes, textures) are read from (None: it names no files). ``source``: where the
    description came from, for messages."""

    name: str
    description: str
    mjcf: str = field(repr=False)
    arm_joints: tuple[str, ...]
    arm_actuators: tuple[str, ...]
    site: str
    gripper: Gripper
    home: tuple[float, ...]
    base: Placement = Placement()
    workspace: Workspace = Workspace((0.30, 0.58), (-0.20, 0.20), (0.0, 0.30))
    mjcf_dir: Path | None = None
    source: str = ""

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return len(self.arm_joints)

    def problems(self) -> list[str]:
        """What is wrong with this description on its own (empty: nothing); the MJCF is
        checked against it when a scene is built (:func:`dreamplan.robots.mjcf.check_robot_model`)."""
        p = []
        if not isinstance(self.name, str) or not ROBOT_NAME_RE.match(self.name):
            p.append(f"name {self.name!r} must be lower case letters, digits, '-', '_' or '.' (at most 64)")
        if not isinstance(self.description, str) or not self.description.strip() or "\n" in self.description.strip():
            p.append("description must be one non-empty line")
        if not self.arm_joints:
            p.append("arm_joints must name at least one joint")
        if len(set(self.arm_joints)) != len(self.arm_joints):
            p.append("arm_joints names a joint twice")
        if len(self.arm_actuators) != len(self.arm_joints):
            p.append(
                f"arm_actuators must name one actuator per arm joint ({len(self.arm_joints)}), "
                f"got {len(self.arm_actuators)}"
            )
        if len(self.home) != len(self.arm_joints):
            p.append(f"home must give one angle per arm joint ({len(self.arm_joints)}), got {len(self.home)}")
        elif not all(math.isfinite(v) for v in self.home):
            p.append("home angles must be finite numbers [rad]")
        g = self.gripper
        if not g.finger_joints:
            p.append("gripper.finger_joints must name at least one joint")
        if not (math.isfinite(g.open) and math.isfinite(g.closed)) or g.open == g.closed:
            p.append(f"gripper.open ({g.open}) and gripper.closed ({g.closed}) must be different numbers")
        if not (math.isfinite(g.stroke_m) and 0 < g.stroke_m < 0.5):
            p.append(f"gripper.stroke must be in (0, 0.5) m, got {g.stroke_m}")
        for axis in ("x", "y", "z"):
            lo, hi = getattr(self.workspace, axis)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                p.append(f"workspace.{axis} must be [low, high] with low < high [m], got [{lo}, {hi}]")
        if len(self.base.position) != 3 or not all(math.isfinite(v) for v in (*self.base.position, self.base.yaw)):
            p.append("base.position must be three finite numbers [m] and base.yaw a finite number [rad]")
        return p


def _names(value: Any, key: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise RobotError(f"{key} must be a list of names (strings), got {value!r}")
    return tuple(value)


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotError(f"{key} must be a number, got {value!r}")
    return float(value)


def _numbers(value: Any, key: str, n: int | None = None) -> tuple[float, ...]:
    if not isinstance(value, list) or (n is not None and len(value) != n):
        raise RobotError(f"{key} must be a list of {n if n is not None else 'some'} numbers, got {value!r}")
    return tuple(_number(v, f"{key}[{i}]") for i, v in enumerate(value))


_TOP_KEYS = {
    "name",
    "description",
    "mjcf",
    "arm_joints",
    "arm_actuators",
    "site",
    "home",
    "gripper",
    "base",
    "workspace",
}
_SECTION_KEYS = {
    "gripper": {"actuator", "open", "closed", "finger_joints", "stroke"},
    "base": {"position", "yaw"},
    "workspace": {"x", "y", "z"},
}


def description_from_mapping(
    data: Mapping[str, Any], *, mjcf: str, mjcf_dir: Path | None, source: str
) -> RobotDescription:
    """A :class:`RobotDescription` from the keys of a robot TOML file (see docs/robots.md)
    and the MJCF text it names; raises :class:`RobotError` naming every unknown,
    missing or ill-typed key."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise RobotError(f"robot {source}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(sorted(_TOP_KEYS))}")
    for section, keys in _SECTION_KEYS.items():
        sub = data.get(section, {})
        if not isinstance(sub, Mapping):
            raise RobotError(f"robot {source}: [{section}] must be a table")
        bad = sorted(set(sub) - keys)
        if bad:
            raise RobotError(
                f"robot {source}: unknown key(s) {', '.join(f'{section}.{b}' for b in bad)}; "
                f"valid: {', '.join(f'{section}.{k}' for k in sorted(keys))}"
            )
    missing = [
        k
        for k in ("name", "description", "mjcf", "arm_joints", "arm_actuators", "site", "home", "gripper")
        if k not in data
    ]
    missing += [
        f"gripper.{k}"
        for k in ("actuator", "open", "closed", "finger_joints", "stroke")
        if "gripper" in data and k not in data["gripper"]
    ]
    if missing:
        raise RobotError(f"robot {source}: missing key(s) {', '.join(missing)} (docs/robots.md lists them all)")
    for key in ("name", "description", "site"):
        if not isinstance(data[key], str):
            raise RobotError(f"robot {source}: {key} must be a string, got {data[key]!r}")
    g = data["gripper"]
    if not isinstance(g["actuator"], str):
        raise RobotError(f"robot {source}: gripper.actuator must be a string, got {g['actuator']!r}")
    base = data.get("base", {})
    ws = data.get("workspace", {})
    default_ws = RobotDescription.__dataclass_fields__["workspace"].default
    try:
        desc = RobotDescription(
            name=data["name"],
            description=data["description"],
            mjcf=mjcf,
            arm_joints=_names(data["arm_joints"], "arm_joints"),
            arm_actuators=_names(data["arm_actuators"], "arm_actuators"),
            site=data["site"],
            gripper=Gripper(
                g["actuator"],
                _number(g["open"], "gripper.open"),
                _number(g["closed"], "gripper.closed"),
                _names(g["finger_joints"], "gripper.finger_joints"),
                _number(g["stroke"], "gripper.stroke"),
            ),
            home=_numbers(data["home"], "home"),
            base=Placement(
                _numbers(base.get("position", [0, 0, 0]), "base.position", 3),  # type: ignore[arg-type]
                _number(base.get("yaw", 0.0), "base.yaw"),
            ),
            workspace=Workspace(
                *(_numbers(ws[a], f"workspace.{a}", 2) if a in ws else getattr(default_ws, a) for a in ("x", "y", "z"))
            ),  # type: ignore[arg-type]
            mjcf_dir=mjcf_dir,
            source=source,
        )
    except RobotError as exc:
        raise RobotError(f"robot {source}: {exc}") from None
    problems = desc.problems()
    if problems:
        raise RobotError(f"robot {source}: " + "; ".join(problems))
    return desc


def load_robot_file(path: str | Path) -> RobotDescription:
    """The robot described by the TOML file ``path``; its ``mjcf`` key names the MJCF
    file, relative to the TOML file's directory. Raises :class:`RobotError` naming what
    is wrong (unreadable file, bad TOML, unknown or missing keys)."""
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise RobotError(
            f"robot file {p} " + ("is a directory; give its robot.toml" if p.is_dir() else "does not exist")
        )
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotError(f"cannot read robot file {p}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise RobotError(f"robot file {p} is not valid TOML: {exc}") from exc
    mjcf_name = data.get("mjcf")
    if not isinstance(mjcf_name, str) or not mjcf_name:
        raise RobotError(f"robot {p}: mjcf must name the robot's MJCF file (relative to {p.parent})")
    mjcf_path = (p.parent / mjcf_name).resolve()
    if not mjcf_path.is_file():
        raise RobotError(f"robot {p}: its MJCF file {mjcf_path} does not exist")
    try:
        text = mjcf_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotError(f"cannot read robot MJCF {mjcf_path}: {exc}") from exc
    try:
        ET.fromstring(text)
    except ET.ParseError as exc:  # name the MJCF file itself, not only the TOML that points to it
        raise RobotError(f"robot {p}: its MJCF file {mjcf_path} is not well-formed XML: {exc}") from exc
    return description_from_mapping(data, mjcf=text, mjcf_dir=mjcf_path.parent, source=str(p))
