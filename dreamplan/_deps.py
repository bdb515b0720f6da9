"""Lazy access to heavy optional libraries, with errors that name what to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from dreamplan.errors import DreamplanError, MissingDependencyError

__all__ = ["require", "mujoco"]

_EXTRA = {"torch": "train", "onnx": "train", "onnxscript": "train", "gymnasium": "gym", "ray": "ray"}
_PIP = {"PIL": "pillow"}  #: import name -> package name, where they differ


def require(name: str) -> ModuleType:
    """Import ``name`` or raise :class:`MissingDependencyError` saying how to get it."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        stop = _interrupt_in(exc)
        if stop is not None:  # ^C (or SIGTERM) while a compiled module initialised: its binding reports an ImportError
            raise stop from exc
        if not isinstance(exc, ModuleNotFoundError) or (exc.name or name).split(".")[0] != name.split(".")[0]:
            # installed, but its import failed (a library it loads, or an import interrupted by ^C earlier
            # in this process): reinstalling is not the advice
            raise MissingDependencyError(f"{name} is installed but could not be imported ({exc})") from exc
        extra = _EXTRA.get(name)
        # an extra's libraries with dreamplan's own pins (in a clone: pip install -e '.[extra]'); a core one as itself
        how = f"pip install 'dreamplan[{extra}]'" if extra else f"pip install {_PIP.get(name, name)}"
        if name == "torch":
            how = "pip install torch==2.13.0 (the CPU build), then " + how
        raise MissingDependencyError(f"{name} is not installed ({exc}); install it with: {how}") from exc


def _interrupt_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt (or subclass: a termination) among the causes of ``exc``, or None."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


def mujoco() -> ModuleType:
    """Import MuJoCo (``import dreamplan`` has already chosen EGL when headless). A
    ``MUJOCO_GL`` that MuJoCo does not know is named, with the values that work."""
    try:
        return require("mujoco")
    except RuntimeError as exc:
        if "MUJOCO_GL" not in str(exc):
            raise
        raise DreamplanError(
            f"{exc}; set MUJOCO_GL to egl (headless rendering), glfw (a display) or osmesa, or leave it unset"
        ) from None
