"""dreamplan works from a built wheel, not only from a checkout.

The wheel is built offline from a copy of the checkout, installed (not editable) into
a fresh virtual environment, and used from a directory outside the checkout: the
shipped model and the built-in controllers must come with it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src") / "dreamplan"
    local = {".git", ".venv", "build", "dist", "data", "runs", "eval", "scratch", "dreamplan-runs"}  # top level only
    anywhere = shutil.ignore_patterns("*.egg-info", "__pycache__", ".pytest_cache")

    def ignore(d: str, names: list[str]) -> set[str]:
        return set(anywhere(d, names)) | ({n for n in names if n in local} if Path(d) == ROOT else set())

    shutil.copytree(ROOT, src, ignore=ignore)
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(dist),
            str(src),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    wheels = list(dist.glob("dreamplan-*.whl"))
    assert len(wheels) == 1
    venv = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    res = subprocess.run(
        [str(venv / "bin" / "pip"), "install", "--quiet", str(wheels[0])], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr[-2000:]
    return venv


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return env


def test_wheel_runs_the_oracle_and_the_main_command_outside_the_checkout(wheel_venv, tmp_path):
    exe = str(wheel_venv / "bin" / "dreamplan")
    res = subprocess.run(
        [exe, "run", "--goal", "red:blue", "--controller", "servo", "--json", "--out", str(tmp_path / "oracle")],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["success"] is True
    res = subprocess.run(
        [exe, "run", "put red on blue", "--yes", "--json", "--out", str(tmp_path / "main")],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["success"] is True and report["goal"] == {"pick": "red", "place": "blue"}


def test_wheel_loads_the_shipped_model_from_site_packages(wheel_venv, tmp_path):
    code = (
        "import sys, dreamplan, dreamplan.training, dreamplan_controllers\n"
        "from dreamplan.planner.planner import Planner\n"
        "p = Planner.load()\n"
        "print(p.root)\n"
        "print(dreamplan.__file__)\n"
        "print('torch' in sys.modules)\n"
    )
    res = subprocess.run(
        [str(wheel_venv / "bin" / "python"), "-c", code],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    root, pkg, torch_loaded = res.stdout.split()
    assert Path(root).is_relative_to(wheel_venv) and Path(pkg).is_relative_to(wheel_venv)
    assert not Path(root).is_relative_to(ROOT)
    assert torch_loaded == "False"


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_pyproject_lists_every_package_and_maps_plugins_and_models():
    """Packaging lives in pyproject.toml alone: every package directory is listed, the
    built-in controllers come from plugins/ and the shipped models from models/."""
    cfg = _pyproject()["tool"]["setuptools"]
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "dreamplan").rglob("__init__.py")
        if "__pycache__" not in p.parts
    }
    found |= {".".join(p.parent.relative_to(ROOT / "plugins").parts) for p in (ROOT / "plugins").rglob("__init__.py")}
    found.add("dreamplan_models")
    assert set(cfg["packages"]) == found, "add the new packages to [tool.setuptools] packages in pyproject.toml"
    assert cfg["package-dir"] == {
        "dreamplan_controllers": "plugins/dreamplan_controllers",
        "dreamplan_models": "models",
    }
    assert not (ROOT / "setup.py").exists() and not (ROOT / "setup.cfg").exists()


def test_the_version_is_written_once():
    project = _pyproject()["project"]
    assert "version" not in project and project["dynamic"] == ["version"]
    assert _pyproject()["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "dreamplan.__version__"}


def test_the_wheel_holds_the_models_the_controllers_and_the_data_files(wheel_venv):
    site = next(wheel_venv.glob("lib/python*/site-packages"))
    shipped = {
        p.relative_to(ROOT / "models").as_posix()
        for p in (ROOT / "models").rglob("*")
        if p.is_file() and p.suffix in (".onnx", ".pt", ".json")
    }
    assert shipped and all((site / "dreamplan_models" / rel).is_file() for rel in shipped)
    assert (site / "dreamplan_controllers" / "rrt_connect.py").is_file()
    for rel in ("py.typed", "planner/verdict_calibration.json", "language/common_words.txt"):
        assert (site / "dreamplan" / rel).is_file(), rel
    meta = next(site.glob("dreamplan-*.dist-info"))
    import dreamplan

    assert meta.name == f"dreamplan-{dreamplan.__version__}.dist-info"
