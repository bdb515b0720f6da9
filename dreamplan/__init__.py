"""dreamplan: interpretable plans from language for a tabletop robot.

``dreamplan.run(text, ...)`` and ``dreamplan.imagine(text, ...)`` do what the commands
do and return their reports (:mod:`dreamplan.api`).

Importing dreamplan loads no heavy library (MuJoCo, OMPL, onnxruntime, torch); it
only selects MuJoCo's headless EGL renderer when ``MUJOCO_GL`` is unset and no
display exists, which must happen before MuJoCo is first imported, and opts out of
onnxruntime's telemetry (``ORT_DISABLE_TELEMETRY=1`` unless it is set already): on
Linux onnxruntime would otherwise write a device id and an event store under
``~/.cache/Microsoft`` on its first use, files dreamplan does not own.
"""

import os as _os

if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
_os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")  # read once, when onnxruntime first starts

__version__ = "0.1.0"
__all__ = ["__version__", "run", "imagine", "RunReport", "PlanReport"]

_LAZY = {
    "run": "dreamplan.api",
    "imagine": "dreamplan.api",
    "RunReport": "dreamplan.reports",
    "PlanReport": "dreamplan.reports",
}


def __getattr__(name: str):  # the API is imported on first use (PEP 562), so ``import dreamplan`` stays light
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dreamplan' has no attribute {name!r}")
