"""Lazy access to heavy optional libraries, with errors that name what to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from dreamplan.errors import MissingDependencyError

__all__ = ["require", "mujoco"]

_EXTRA = {"torch": "train", "onnx": "train", "onnxscript": "train", "gymnasium": "gym", "ray": "ray"}


def require(name: str) -> ModuleType:
    """Import ``name`` or raise :class:`MissingDependencyError` saying how to get it."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        extra = _EXTRA.get(name)
        how = (
            f"pip install 'dreamplan[{extra}]'" if extra else "pip install -e ."
        )
        if name == "torch":
            how = "pip install torch==2.13.0 (the CPU build), then " + how
        raise MissingDependencyError(f"{name} is not installed ({exc}); install it with: {how}") from exc


def mujoco() -> ModuleType:
    """Import MuJoCo (``import dreamplan`` has already chosen EGL when headless)."""
    return require("mujoco")
