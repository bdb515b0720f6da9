"""Control: the controller seam (base), plugin discovery (registry), the conformance check
every controller must pass (conformance) and the scripted expert that turns true block poses
into end-effector goals (expert).

The package itself imports nothing, so the command line's ``--help`` can read
:data:`DEFAULT_CONTROLLER` from here (``dreamplan.execution.options`` exports it too).
"""

__all__ = ["DEFAULT_CONTROLLER"]

DEFAULT_CONTROLLER = "rrt-connect"  #: the controller a run, an evaluation, the robot check and the environment use
