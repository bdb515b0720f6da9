"""The error for a heavy library that cannot be imported says what is wrong and what to do."""

from __future__ import annotations

import pytest

from dreamplan._deps import require
from dreamplan.errors import MissingDependencyError


#: a compiled module's init interrupted: its binding (pybind11, nanobind) reports an ImportError
_INTERRUPTED_INIT = (
    "try:\n    raise {stop}\nexcept KeyboardInterrupt as e:\n    raise ImportError('initialization failed') from e\n"
)


def _library(tmp_path, monkeypatch, name: str, init: str) -> None:
    """An importable package ``name`` whose ``__init__`` is ``init``."""
    pkg = tmp_path / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text(init)
    monkeypatch.syspath_prepend(str(tmp_path))


def test_a_missing_library_says_what_to_install():
    with pytest.raises(
        MissingDependencyError, match=r"not_a_module_xyz is not installed.*pip install not_a_module_xyz"
    ):
        require("not_a_module_xyz")


def test_an_installed_library_whose_import_fails_is_not_called_missing(tmp_path, monkeypatch):
    # e.g. onnxruntime after an import interrupted by ^C: "initialization failed"
    _library(tmp_path, monkeypatch, "broken_lib_xyz", "raise ImportError('initialization failed')\n")
    with pytest.raises(MissingDependencyError) as info:
        require("broken_lib_xyz")
    assert "is installed but could not be imported (initialization failed)" in str(info.value)
    assert "pip install" not in str(info.value)


def test_ctrl_c_while_a_compiled_module_initialises_is_an_interrupt_not_a_broken_install(tmp_path, monkeypatch):
    # a binding (pybind11, nanobind) turns the pending KeyboardInterrupt of its init into an ImportError
    _library(tmp_path, monkeypatch, "interrupted_lib_xyz", _INTERRUPTED_INIT.format(stop="KeyboardInterrupt"))
    with pytest.raises(KeyboardInterrupt):
        require("interrupted_lib_xyz")


def _dreamplan(args, **env):
    import os
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "dreamplan", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        timeout=120,
    )


def test_an_unknown_mujoco_gl_is_named_with_the_values_that_work(tmp_path):
    import json

    r = _dreamplan(["imagine", "put red on blue", "--json", "--out", str(tmp_path / "o")], MUJOCO_GL="bogus")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    doc = json.loads(r.stdout)
    assert "MUJOCO_GL" in doc["error"]["message"] and "egl" in doc["error"]["message"]


def test_an_ascii_terminal_shows_a_character_it_lacks_as_an_escape(tmp_path):
    r = _dreamplan(["imagine", "put \U0001f534 on blue", "--out", str(tmp_path / "o")], PYTHONIOENCODING="ascii")
    assert "Traceback" not in r.stderr and "UnicodeEncodeError" not in r.stderr
    assert r.returncode == 3 and "\\U0001f534" in r.stdout + r.stderr  # refused, and says which word


def test_a_termination_while_a_compiled_module_initialises_keeps_its_signal(tmp_path, monkeypatch):
    from dreamplan.cli._common import Terminated

    _library(
        tmp_path,
        monkeypatch,
        "terminated_lib_xyz",
        "from dreamplan.cli._common import Terminated\n" + _INTERRUPTED_INIT.format(stop="Terminated(15)"),
    )
    with pytest.raises(Terminated) as info:
        require("terminated_lib_xyz")
    assert info.value.signum == 15
