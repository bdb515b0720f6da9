"""Install ``examples/controller_plugin`` offline, as a user's ``pip install`` would, for
the tests that use it (its own tests and the README's example)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

__all__ = ["install_example_plugin"]

ROOT = Path(__file__).resolve().parent.parent


def install_example_plugin(target: Path, work: Path) -> Path:
    """Copy the example plugin to ``work`` (a build outside the checkout) and install it
    with pip, offline and without dependencies, into the directory ``target``; returns
    ``target`` (put it on PYTHONPATH)."""
    source = work / "controller_plugin"
    shutil.copytree(
        ROOT / "examples" / "controller_plugin", source, ignore=shutil.ignore_patterns("build", "*.egg-info")
    )
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--target",
            str(target),
            str(source),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return target
