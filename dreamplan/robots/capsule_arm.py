"""``capsule-arm``: dreamplan's own arm, the default robot, and the one the shipped model knows.

Seven hinge joints with alternating z / y axes (links 0.33 / 0.32 / 0.38 m between the
shoulder, elbow and wrist), capsule links, a two-finger box gripper whose fingers
slide 0-4 cm each (8 cm between the pads fully open), coupled by a joint equality and
driven by one position actuator. Registered under the ``dreamplan.robots`` entry-point
group by dreamplan's ``pyproject.toml``, as any third-party robot is.

The MJCF below is written exactly as scenes have always contained it, so every seeded
scene file stays byte for byte what it was before robots were a seam.
"""

from __future__ import annotations

from dreamplan.robots.description import RobotDescription
from dreamplan.robots.two_finger import TwoFingerArm, finger_class

__all__ = ["CAPSULE_ARM", "describe", "mjcf"]

CAPSULE_ARM = "capsule-arm"
MAX_FINGER_SLIDE = 0.04  #: slide of each finger when fully open [m]

# (name, body offset along the parent's z [m], joint axis, range [rad], kp)
_ARM = [
    ("joint1", 0.06, "0 0 1", (-2.9, 2.9), 1500),
    ("joint2", 0.27, "0 1 0", (-1.9, 1.9), 1500),
    ("joint3", 0.16, "0 0 1", (-2.9, 2.9), 1000),
    ("joint4", 0.16, "0 1 0", (-0.2, 2.9), 1000),
    ("joint5", 0.19, "0 0 1", (-2.9, 2.9), 500),
    ("joint6", 0.19, "0 1 0", (-2.2, 2.2), 500),
    ("joint7", 0.07, "0 0 1", (-2.9, 2.9), 300),
]
_LINK_RADIUS = [0.055, 0.05, 0.045, 0.045, 0.04, 0.035, 0.03]
# length of the link geom that follows each joint, up to the next joint [m]
_LINK_LENGTH = [a[1] for a in _ARM[1:]] + [0.0]
CAPSULE_HOME = (0.0, 0.5, 0.0, 1.9, 0.0, 0.75, 0.0)  #: the posture inverse kinematics prefers [rad]


def _arm_xml() -> str:
    open_ = []
    for i, (name, offset, axis, rng_, _kp) in enumerate(_ARM):
        r, length = _LINK_RADIUS[i], _LINK_LENGTH[i]
        geom = f'<geom class="arm" type="capsule" fromto="0 0 0 0 0 {length:.4g}" size="{r}"/>' if length > 0 else ""
        open_.append(
            f'<body name="link{i + 1}" pos="0 0 {offset}" gravcomp="1">'
            f'<joint name="{name}" axis="{axis}" range="{rng_[0]} {rng_[1]}"/>'
            f"{geom}"
        )
    hand = f"""
      <geom class="arm" type="box" pos="0 0 0.02" size="0.025 0.06 0.015"/>
      <geom class="arm" type="cylinder" pos="0 0 -0.005" size="0.03 0.012"/>
      <site name="grip" pos="0 0 0.08" size="0.006" rgba="1 0 1 0.5" group="3"/>
      <body name="finger_left_body" pos="0 0.010 0.035" gravcomp="1">
        <joint name="finger_left" type="slide" axis="0 1 0" range="0 {MAX_FINGER_SLIDE}"/>
        <geom class="finger" type="box" pos="0 0 0.0275" size="0.012 0.006 0.0275"/>
      </body>
      <body name="finger_right_body" pos="0 -0.010 0.035" gravcomp="1">
        <joint name="finger_right" type="slide" axis="0 -1 0" range="0 {MAX_FINGER_SLIDE}"/>
        <geom class="finger" type="box" pos="0 0 0.0275" size="0.012 0.006 0.0275"/>
      </body>"""
    return "\n".join(open_) + hand + "</body>" * len(_ARM)


def _arm() -> TwoFingerArm:
    actuators = "\n".join(
        f'<position name="act_{name}" joint="{name}" kp="{kp}" kv="{0.04 * kp:.4g}" ctrlrange="{rng_[0]} {rng_[1]}"/>'
        for name, _, _, rng_, kp in _ARM
    )
    return TwoFingerArm(
        name=CAPSULE_ARM,
        summary="dreamplan's 7-joint capsule arm with a two-finger box gripper (the shipped model's robot)",
        defaults="""    <default class="arm">
      <geom contype="4" conaffinity="1" rgba="0.78 0.78 0.80 1" density="600"/>
    </default>
"""
        + finger_class("finger", "0.25 0.25 0.28 1"),
        base="base",
        body=f"""      <geom class="arm" type="cylinder" pos="0 0 0.03" size="0.07 0.03"/>
      {_arm_xml()}""",
        coupling="""    <joint name="finger_coupling" joint1="finger_right" joint2="finger_left" polycoef="0 1 0 0 0"
           solref="0.004 1"/>""",
        actuators=f"""    {actuators}
    <position name="gripper" joint="finger_left" kp="1000" kv="20" ctrlrange="0 {MAX_FINGER_SLIDE}"
              forcerange="-15 15"/>""",
        arm_joints=tuple(a[0] for a in _ARM),
        arm_actuators=tuple(f"act_{a[0]}" for a in _ARM),
        site="grip",
        gripper_actuator="gripper",
        finger_joints=("finger_left", "finger_right"),
        finger_slide_m=MAX_FINGER_SLIDE,
        home=CAPSULE_HOME,
        source="dreamplan.robots.capsule_arm",
    )


def mjcf() -> str:
    """The capsule arm's MJCF document (see :mod:`dreamplan.robots.mjcf` for the rules)."""
    return _DESCRIPTION.mjcf


def describe() -> RobotDescription:
    """The capsule arm's description (the ``dreamplan.robots`` entry point ``capsule-arm``)."""
    return _DESCRIPTION


_DESCRIPTION = _arm().description()
