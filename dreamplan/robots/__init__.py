"""Robots: what dreamplan needs to know about an arm (description), its MJCF cut into a
scene's pieces (mjcf), discovery by name through the ``dreamplan.robots`` entry point or
from a TOML file (registry), the check a described robot must pass (check), and the two
built-in robots: the capsule arm (capsule_arm, the default) and the Franka Emika Panda
(panda)."""
