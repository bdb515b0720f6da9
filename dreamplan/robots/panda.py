"""``panda``: a Franka Emika Panda with the Franka Hand, built from primitives.

Kinematics are the published Franka parameters (modified Denavit-Hartenberg, Franka's
"Robot and interface specifications"): link offsets d1 = 0.333, d3 = 0.316,
a4 = 0.0825, a5 = -0.0825, d5 = 0.384, a7 = 0.088 and the flange d = 0.107 [m]; every
joint turns about its own z axis; joint limits [rad] below; the hand is mounted on
the flange turned -45 degrees about its axis, its fingers start 0.0584 m from the
flange and the grip point (the published tool centre point) is 0.1034 m from it.
Each finger slides 0-0.04 m: the hand's stroke is 0-0.08 m between the pads.

Geometry is made of MuJoCo primitives (capsules, cylinders, boxes) sized like the real
links (about 12-13 cm thick at the shoulder and elbow, 9-10 cm at the wrist; the hand
20 cm across); no mesh is shipped or downloaded. Link masses come from the geoms'
volume at 900 kg/m^3 (2-5 kg a link, near the published ones); every body is
gravity-compensated (``gravcomp``), as the real arm's controller compensates gravity.
The arm's actuators are joint position servos with the published torque limits
(87 N m on joints 1-4, 12 N m on joints 5-7); the hand's grip force is capped at 20 N
(the real hand holds 70 N continuously; 20 N holds a 50 g cube with the pads' friction
without pressing the fingers into it).

Registered under the ``dreamplan.robots`` entry-point group by dreamplan's
``pyproject.toml``, as any third-party robot is.
"""

from __future__ import annotations

import math

from dreamplan.robots.description import RobotDescription
from dreamplan.robots.two_finger import TwoFingerArm, finger_class

__all__ = ["PANDA", "describe", "mjcf", "JOINT_LIMITS", "PANDA_HOME"]

PANDA = "panda"
#: published joint limits [rad], joints 1-7
JOINT_LIMITS = (
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
)
TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  #: published [N m]
#: (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]) of joints 1-7, modified Denavit-Hartenberg
DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
FLANGE_D = 0.107  #: flange offset along joint 7's axis [m]
FINGER_BASE = 0.0584  #: finger origin from the flange along the hand's axis [m]
TCP = 0.1034  #: grip point from the flange [m]
FINGER_SLIDE = 0.04  #: each finger's travel [m]
PANDA_HOME = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785)  #: posture inverse kinematics prefers [rad] (hand down, elbow up)
KP = (3000, 3000, 2000, 2000, 800, 800, 500)  #: position gains [N m / rad]

_WHITE = "0.93 0.93 0.92 1"
_DARK = "0.16 0.16 0.17 1"

# geoms of each link, in that link's frame (primitives sized like the real links)
_LINK_GEOMS = {
    1: [
        '<geom class="panda" type="capsule" fromto="0 0 -0.19 0 0 -0.06" size="0.065"/>',
        '<geom class="panda" type="cylinder" fromto="0 -0.065 0 0 0.065 0" size="0.065"/>',
    ],
    2: ['<geom class="panda" type="capsule" fromto="0 0 0 0 -0.2 0" size="0.062"/>'],
    3: [
        '<geom class="panda" type="capsule" fromto="0 0 -0.12 0 0 -0.03" size="0.058"/>',
        '<geom class="panda" type="capsule" fromto="0 0 0 0.0825 0 0" size="0.056"/>',
    ],
    4: [
        '<geom class="panda" type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.056"/>',
        '<geom class="panda" type="capsule" fromto="0 0 0 -0.0825 0.1 0" size="0.055"/>',
    ],
    5: [
        '<geom class="panda" type="capsule" fromto="0 0 -0.27 0 0 -0.1" size="0.05"/>',
        '<geom class="panda" type="capsule" fromto="0 0.03 -0.1 0 0.06 -0.01" size="0.04"/>',
        '<geom class="panda" type="cylinder" fromto="0 0 -0.05 0 0 0.02" size="0.05"/>',
    ],
    6: [
        '<geom class="panda" type="cylinder" fromto="0 0 -0.04 0 0 0.04" size="0.048"/>',
        '<geom class="panda" type="capsule" fromto="0 0 0 0.07 0 0" size="0.044"/>',
    ],
    7: [
        f'<geom class="panda" type="cylinder" fromto="0 0 -0.03 0 0 0.095" size="0.045" rgba="{_DARK}"/>',
        f'<geom class="panda" type="cylinder" fromto="0 0 0.095 0 0 {FLANGE_D}" size="0.032" rgba="{_DARK}"/>',
    ],
}


def _f(*v: float) -> str:
    return " ".join(f"{x:.7g}" for x in v)


def _link(i: int, inner: str) -> str:
    a, d, alpha = DH[i - 1]
    pos = (a, -math.sin(alpha) * d, math.cos(alpha) * d)
    quat = (math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0)
    lo, hi = JOINT_LIMITS[i - 1]
    attrs = f'pos="{_f(*pos)}"' + ("" if alpha == 0 else f' quat="{_f(*quat)}"')
    geoms = "\n".join(" " * (6 + 2 * i) + g for g in _LINK_GEOMS[i])
    pad = " " * (4 + 2 * i)
    return (
        f'{pad}<body name="panda_link{i}" {attrs} gravcomp="1">\n'
        f'{pad}  <joint name="panda_joint{i}" class="panda" range="{lo} {hi}"/>\n'
        f"{geoms}\n{inner}\n{pad}</body>"
    )


def _hand(indent: int) -> str:
    p = " " * indent
    q = (math.cos(-math.pi / 8), 0.0, 0.0, math.sin(-math.pi / 8))
    finger = []
    for side, sign in (("left", 1), ("right", -1)):
        finger.append(f"""{p}  <body name="panda_finger_{side}" pos="0 0 {FINGER_BASE}" gravcomp="1">
{p}    <joint name="panda_finger_{side}" class="panda_finger" type="slide" axis="0 {sign} 0" range="0 {FINGER_SLIDE}"/>
{p}    <geom class="panda_finger" type="box" pos="0 {sign * 0.0085:g} 0.034" size="0.0105 0.0085 0.0195"/>
{p}    <geom class="panda_finger_body" type="box" pos="0 {sign * 0.013:g} 0.008" size="0.0105 0.013 0.009"/>
{p}  </body>""")
    return f"""{p}<body name="panda_hand" pos="0 0 {FLANGE_D}" quat="{_f(*q)}" gravcomp="1">
{p}  <geom class="panda" type="cylinder" fromto="0 0 0 0 0 0.012" size="0.04"/>
{p}  <geom class="panda" type="box" pos="0 0 0.035" size="0.031 0.102 0.0235"/>
{p}  <site name="panda_grip" pos="0 0 {TCP}" size="0.006" rgba="1 0 1 0.5" group="3"/>
{chr(10).join(finger)}
{p}</body>"""


def _arm() -> TwoFingerArm:
    actuators = "\n".join(
        f'    <position name="panda_act{i}" joint="panda_joint{i}" kp="{KP[i - 1]}" kv="{0.04 * KP[i - 1]:g}" '
        f'ctrlrange="{JOINT_LIMITS[i - 1][0]} {JOINT_LIMITS[i - 1][1]}" forcerange="{-TORQUE_LIMITS[i - 1]:g} '
        f'{TORQUE_LIMITS[i - 1]:g}"/>'
        for i in range(1, 8)
    )
    inner = _hand(4 + 2 * 7 + 2)
    for i in range(7, 0, -1):
        inner = _link(i, inner)
    return TwoFingerArm(
        name=PANDA,
        summary="Franka Emika Panda with the Franka Hand: published kinematics and limits, primitive geometry",
        defaults=f"""    <default class="panda">
      <joint axis="0 0 1" armature="0.1" damping="1"/>
      <geom contype="4" conaffinity="1" rgba="{_WHITE}" density="900"/>
    </default>
{finger_class("panda_finger", _DARK)}
    <default class="panda_finger_body">
      <geom contype="8" conaffinity="1" rgba="{_DARK}" density="1500"/>
    </default>""",
        base="panda_link0",
        body=f"""      <geom class="panda" type="box" pos="-0.045 0 0.025" size="0.11 0.09 0.025"/>
      <geom class="panda" type="cylinder" fromto="0 0 0 0 0 0.15" size="0.075"/>
{inner}""",
        coupling="""    <joint name="panda_finger_coupling" joint1="panda_finger_right" joint2="panda_finger_left"
           polycoef="0 1 0 0 0" solref="0.004 1"/>""",
        actuators=f"""{actuators}
    <position name="panda_hand" joint="panda_finger_left" kp="1000" kv="20" ctrlrange="0 {FINGER_SLIDE}"
              forcerange="-20 20"/>""",
        arm_joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        arm_actuators=tuple(f"panda_act{i}" for i in range(1, 8)),
        site="panda_grip",
        gripper_actuator="panda_hand",
        finger_joints=("panda_finger_left", "panda_finger_right"),
        finger_slide_m=FINGER_SLIDE,
        home=PANDA_HOME,
        source="dreamplan.robots.panda",
    )


def mjcf() -> str:
    """The Panda's MJCF document (see :mod:`dreamplan.robots.mjcf` for the rules)."""
    return _DESCRIPTION.mjcf


def describe() -> RobotDescription:
    """The Panda's description (the ``dreamplan.robots`` entry point ``panda``)."""
    return _DESCRIPTION


_DESCRIPTION = _arm().description()
