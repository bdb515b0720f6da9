"""dreamplan: interpretable plans from language for a tabletop robot.

Importing dreamplan loads no heavy library (MuJoCo, OMPL, onnxruntime, torch); it
only selects MuJoCo's headless EGL renderer when ``MUJOCO_GL`` is unset and no
display exists, which must happen before MuJoCo is first imported.
"""

import os as _os

if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

__version__ = "0.1.0"
__all__ = ["__version__"]
