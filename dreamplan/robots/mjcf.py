"""A robot's MJCF, cut into the pieces a scene is built from, and checked against its description.

A robot's MJCF file is a ``<mujoco>`` document with:

- ``<compiler angle="radian"/>`` (the scene's angles are radians),
- ``<worldbody>`` holding exactly one body: the robot's base, with everything else
  nested in it, and no position or orientation of its own (the description's
  ``[base]`` places it),
- ``<actuator>`` with the arm's joint ``position`` actuators and the gripper's,
- optionally ``<default>`` holding only named classes (``<default class="...">``; the
  scene's own classes ``block`` and ``scenery`` are taken), ``<equality>`` (e.g. the
  fingers' coupling), ``<asset>``, ``<contact>``, ``<tendon>`` and ``<sensor>``.

The scene's options (2 ms timestep, implicit-fast integrator, elliptic cones), its
visual settings and keyframe are the scene's own: a robot file may not set them. The
pieces are cut from the file's text as written (so a scene file shows the robot
exactly as its author wrote it); relative ``file=`` names in ``<asset>`` become
absolute paths under the description's ``mjcf_dir``.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

from dreamplan._deps import mujoco as _mujoco
from dreamplan.robots.description import RobotDescription, RobotError

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

__all__ = ["RobotParts", "robot_parts", "robot_only_xml", "check_robot_model", "SCENE_CLASSES"]

SCENE_CLASSES = ("block", "scenery")  #: default classes the scene defines itself
_SECTIONS = ("compiler", "default", "asset", "worldbody", "actuator", "equality", "contact", "tendon", "sensor")
_TAG = re.compile(
    r"<!--.*?-->|<\?.*?\?>|<!\[CDATA\[.*?\]\]>"
    r"|<(/?)([A-Za-z_][\w.:-]*)((?:[^>\"']|\"[^\"]*\"|'[^']*')*?)(/?)>",
    re.S,
)


@dataclass(frozen=True)
class RobotParts:
    """MJCF text pieces of a robot, as they go into a scene: ``defaults`` (named default
    classes), ``body`` (the base body, placed), ``actuators``, ``equality`` (the inside
    of those sections, stripped; "" when absent) and ``extra`` (whole ``<asset>``,
    ``<contact>``, ``<tendon>`` and ``<sensor>`` sections, "" when none). ``root``: the
    base body's name."""

    defaults: str
    body: str
    actuators: str
    equality: str
    extra: str
    root: str


def _sections(text: str, source: str) -> dict[str, list[tuple[int, int, int, int]]]:
    """Top-level sections of the document: tag -> [(start, inner_start, inner_end, end)]."""
    out: dict[str, list[tuple[int, int, int, int]]] = {}
    stack: list[tuple[str, int, int]] = []
    for m in _TAG.finditer(text):
        if m.group(2) is None:
            continue
        closing, tag, selfclose = m.group(1) == "/", m.group(2), m.group(4) == "/"
        if closing:
            if not stack or stack[-1][0] != tag:
                raise RobotError(f"robot MJCF {source}: unbalanced </{tag}>")
            name, start, inner = stack.pop()
            if len(stack) == 1:
                out.setdefault(name, []).append((start, inner, m.start(), m.end()))
        elif selfclose:
            if len(stack) == 1:
                out.setdefault(tag, []).append((m.start(), m.end(), m.end(), m.end()))
        else:
            stack.append((tag, m.start(), m.end()))
    return out


def _quat_yaw(yaw: float) -> str:
    return f"{math.cos(yaw / 2):.9g} 0 0 {math.sin(yaw / 2):.9g}"


def _absolute_files(section: str, desc: RobotDescription) -> str:
    if desc.mjcf_dir is None:
        return section

    def fix(m: re.Match) -> str:
        name = m.group(2)
        path = (desc.mjcf_dir / name) if not name.startswith("/") else None  # type: ignore[operator]
        return f'{m.group(1)}"{path if path is not None else name}"'

    return re.sub(r'(\bfile=)"([^"]*)"', fix, section)


def robot_parts(desc: RobotDescription) -> RobotParts:
    """The scene pieces of ``desc``'s MJCF (see the module docstring); raises
    :class:`RobotError` naming what the file does wrong."""
    return _parts(desc)


@lru_cache(maxsize=16)
def _parts(desc: RobotDescription) -> RobotParts:
    text, source = desc.mjcf, desc.source or desc.name
    position, yaw = desc.base.position, desc.base.yaw
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotError(f"robot MJCF {source} is not well-formed XML: {exc}") from exc
    if root.tag != "mujoco":
        raise RobotError(f"robot MJCF {source}: the document must be <mujoco>, not <{root.tag}>")
    tags = [c.tag for c in root]
    bad = sorted({t for t in tags if t not in _SECTIONS})
    if bad:
        raise RobotError(
            f"robot MJCF {source}: section(s) {', '.join('<' + b + '>' for b in bad)} are the scene's "
            f"to set, not a robot's; a robot file may hold {', '.join('<' + s + '>' for s in _SECTIONS)}"
        )
    for t in ("compiler", "default", "worldbody", "actuator", "equality"):
        if tags.count(t) > 1:
            raise RobotError(f"robot MJCF {source}: give one <{t}> section, not {tags.count(t)}")
    comp = root.find("compiler")
    if comp is None or comp.get("angle") != "radian":
        raise RobotError(
            f'robot MJCF {source}: it must say <compiler angle="radian"/> (the scene measures angles '
            "in radians; MuJoCo's default is degrees)"
        )
    wb = root.find("worldbody")
    bodies = [] if wb is None else list(wb)
    if len(bodies) != 1 or bodies[0].tag != "body" or not bodies[0].get("name"):
        raise RobotError(
            f"robot MJCF {source}: <worldbody> must hold exactly one named <body> (the robot's base, "
            f"everything else nested in it), found {[b.tag for b in bodies] or 'nothing'}"
        )
    base = bodies[0]
    placed = sorted(a for a in ("pos", "quat", "euler", "axisangle", "xyaxes", "zaxis") if base.get(a) is not None)
    if placed:
        raise RobotError(
            f"robot MJCF {source}: the base body {base.get('name')!r} sets {', '.join(placed)}; "
            "leave them out and place the robot with [base] position and yaw in its description"
        )
    defaults = root.find("default")
    if defaults is not None:
        if defaults.attrib or any(c.tag != "default" or not c.get("class") for c in defaults):
            raise RobotError(
                f'robot MJCF {source}: <default> may hold only named classes (<default class="...">), '
                "so the robot's defaults do not change the scene's"
            )
        taken = sorted({c.get("class") for c in defaults.iter("default")} & set(SCENE_CLASSES))
        if taken:
            raise RobotError(f"robot MJCF {source}: default class(es) {', '.join(taken)} are the scene's; rename them")
    if root.find("actuator") is None:
        raise RobotError(f"robot MJCF {source}: it has no <actuator> section (the arm's and gripper's actuators)")
    spans = _sections(text, source)

    def inner(tag: str) -> str:
        if tag not in spans:
            return ""
        _, a, b, _ = spans[tag][0]
        return text[a:b].strip()

    body = inner("worldbody")
    if any(position) or yaw:
        m = re.match(r"<body\b((?:[^>\"']|\"[^\"]*\"|'[^']*')*?)(/?)>", body)
        assert m is not None
        attrs = f' pos="{" ".join(f"{v:.6g}" for v in position)}"' + (f' quat="{_quat_yaw(yaw)}"' if yaw else "")
        body = f"<body{m.group(1)}{attrs}{m.group(2)}>" + body[m.end() :]
    extra = "".join(
        _absolute_files(text[s:e], desc) if t == "asset" else text[s:e]
        for t in ("asset", "contact", "tendon", "sensor")
        for s, _, _, e in spans.get(t, [])
    )
    return RobotParts(inner("default"), body, inner("actuator"), inner("equality"), extra, str(base.get("name")))


def check_robot_model(model: "mujoco.MjModel", desc: RobotDescription) -> list[str]:
    """What ``model`` (a compiled scene) lacks that ``desc`` promises: its joints
    (arm joints hinges, finger joints slides or hinges), joint ``position`` actuators on
    the arm joints in order, the gripper actuator and the site. Empty: nothing."""
    mj = _mujoco()
    objs = mj.mjtObj
    problems: list[str] = []
    jids = {}
    for j in (*desc.arm_joints, *desc.gripper.finger_joints):
        jid = mj.mj_name2id(model, objs.mjOBJ_JOINT, j)
        if jid < 0:
            problems.append(f"joint {j!r}")
        jids[j] = jid
    for j in desc.arm_joints:
        if jids[j] >= 0 and int(model.jnt_type[jids[j]]) != int(mj.mjtJoint.mjJNT_HINGE):
            problems.append(f"joint {j!r} must be a hinge")
    for j in desc.gripper.finger_joints:
        kinds = (int(mj.mjtJoint.mjJNT_SLIDE), int(mj.mjtJoint.mjJNT_HINGE))
        if jids[j] >= 0 and int(model.jnt_type[jids[j]]) not in kinds:
            problems.append(f"finger joint {j!r} must be a slide or a hinge")
        elif jids[j] >= 0 and not model.jnt_limited[jids[j]]:
            problems.append(f"finger joint {j!r} needs a range (closed to open)")
    for j, a in zip(desc.arm_joints, desc.arm_actuators):
        aid = mj.mj_name2id(model, objs.mjOBJ_ACTUATOR, a)
        if aid < 0:
            problems.append(f"actuator {a!r}")
        elif jids.get(j, -1) >= 0 and (
            int(model.actuator_trntype[aid]) != int(mj.mjtTrn.mjTRN_JOINT) or model.actuator_trnid[aid][0] != jids[j]
        ):
            problems.append(f'actuator {a!r} must drive joint {j!r} (a <position joint="{j}"> actuator)')
    if mj.mj_name2id(model, objs.mjOBJ_ACTUATOR, desc.gripper.actuator) < 0:
        problems.append(f"gripper actuator {desc.gripper.actuator!r}")
    if mj.mj_name2id(model, objs.mjOBJ_SITE, desc.site) < 0:
        problems.append(f"site {desc.site!r} (the grip point)")
    return problems


def robot_only_xml(desc: RobotDescription) -> str:
    """An MJCF document holding only ``desc``'s robot, placed as in a scene (no table,
    blocks or camera): for inverse kinematics on the robot alone."""
    p = robot_parts(desc)
    defaults = f"<default>{p.defaults}</default>" if p.defaults else ""
    equality = f"<equality>{p.equality}</equality>" if p.equality else ""
    return (
        f'<mujoco model="{desc.name}-alone"><compiler angle="radian" autolimits="true"/>{defaults}'
        f"<worldbody>{p.body}</worldbody>{equality}<actuator>{p.actuators}</actuator>{p.extra}</mujoco>"
    )
