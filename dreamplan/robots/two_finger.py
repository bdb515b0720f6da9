"""One builder for the arms dreamplan ships: a serial arm ending in a two-finger
gripper whose fingers slide, coupled by a joint equality and driven by one position
actuator.

:class:`TwoFingerArm` holds what differs between such arms (the MJCF of their links,
defaults and actuators, and the names a :class:`~dreamplan.robots.description.RobotDescription`
needs); :meth:`TwoFingerArm.mjcf` puts the pieces into the one document layout the
robots share and :meth:`TwoFingerArm.description` the description around it. Each
piece is written out exactly as given (with its own indentation), so a robot's MJCF,
and every scene built with it, is byte for byte what the robot's module wrote before
it used this builder.
"""

from __future__ import annotations

from dataclasses import dataclass

from dreamplan.robots.description import Gripper, RobotDescription, Workspace

__all__ = ["TABLETOP_WORKSPACE", "TwoFingerArm", "finger_class"]

#: where the shipped robots reach on the tabletop: x, y, z ranges [m] in the scene's frame
TABLETOP_WORKSPACE = Workspace((0.30, 0.58), (-0.20, 0.20), (0.0, 0.30))


def finger_class(name: str, rgba: str) -> str:
    """The ``<default>`` class of the finger pads (indented four spaces): their joints'
    armature and damping, and pads that grip (friction 1.5, soft contact) coloured ``rgba``."""
    return f"""    <default class="{name}">
      <joint armature="0.01" damping="2"/>
      <geom contype="8" conaffinity="1" condim="4" friction="1.5 0.02 0.001" rgba="{rgba}"
            solref="0.004 1" solimp="0.95 0.99 0.001" density="1500"/>
    </default>"""


@dataclass(frozen=True)
class TwoFingerArm:
    """An arm with a two-finger gripper, as the parts of its MJCF and its names.

    The MJCF text fields are written into the document as they are: ``defaults`` (the
    ``<default>`` classes, indented four spaces), ``body`` (what the base body named
    ``base`` holds: its geoms and the chain of links down to the fingers), ``coupling``
    (the ``<joint>`` equality that makes the fingers move together) and ``actuators``
    (the arm's ``<position>`` servos and then the gripper's). Names: ``arm_joints`` and
    ``arm_actuators`` in order from the base, the grip ``site``, the gripper's actuator
    and its ``finger_joints`` (each slides ``0 .. finger_slide_m`` [m], so the pads open
    twice that), the ``home`` posture [rad] and the module that describes it (``source``).
    """

    name: str
    summary: str  #: one line for ``dreamplan robots``
    defaults: str
    base: str
    body: str
    coupling: str
    actuators: str
    arm_joints: tuple[str, ...]
    arm_actuators: tuple[str, ...]
    site: str
    gripper_actuator: str
    finger_joints: tuple[str, str]
    finger_slide_m: float
    home: tuple[float, ...]
    source: str

    def mjcf(self) -> str:
        """The robot's MJCF document (see :mod:`dreamplan.robots.mjcf` for the rules)."""
        return f"""<mujoco model="{self.name}">
  <compiler angle="radian" autolimits="true"/>
  <default>
{self.defaults}
  </default>
  <worldbody>
    <body name="{self.base}">
{self.body}
    </body>
  </worldbody>
  <equality>
{self.coupling}
  </equality>
  <actuator>
{self.actuators}
  </actuator>
</mujoco>
"""

    def description(self) -> RobotDescription:
        """The robot's description, its MJCF included; the gripper is open at
        ``finger_slide_m``, closed at 0, and reaches over :data:`TABLETOP_WORKSPACE`."""
        return RobotDescription(
            name=self.name,
            description=self.summary,
            mjcf=self.mjcf(),
            arm_joints=self.arm_joints,
            arm_actuators=self.arm_actuators,
            site=self.site,
            gripper=Gripper(
                self.gripper_actuator,
                open=self.finger_slide_m,
                closed=0.0,
                finger_joints=self.finger_joints,
                stroke_m=2 * self.finger_slide_m,
            ),
            home=self.home,
            workspace=TABLETOP_WORKSPACE,
            source=self.source,
        )
