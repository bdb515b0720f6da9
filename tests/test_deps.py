"""The error for a heavy library that cannot be imported says what is wrong and what to do."""

from __future__ import annotations

import pytest

from dreamplan._deps import require
from dreamplan.errors import MissingDependencyError


def test_a_missing_library_says_what_to_install():
    with pytest.raises(
        MissingDependencyError, match=r"not_a_module_xyz is not installed.*pip install not_a_module_xyz"
    ):
        require("not_a_module_xyz")


def test_an_installed_library_whose_import_fails_is_not_called_missing(tmp_path, monkeypatch):
    # e.g. onnxruntime after an import interrupted by ^C: "initialization failed"
    pkg = tmp_path / "broken_lib_xyz"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("raise ImportError('initialization failed')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(MissingDependencyError) as info:
        require("broken_lib_xyz")
    assert "is installed but could not be imported (initialization failed)" in str(info.value)
    assert "pip install" not in str(info.value)
