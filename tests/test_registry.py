"""Plugin discovery with faked installed distributions (nothing is installed)."""

import sys
import types
from importlib import metadata

import pytest

from dreamplan.control import registry
from dreamplan.control.base import Controller
from dreamplan.errors import PluginError, UnknownNameError


class Good(Controller):
    name = "good"
    description = "a fine controller"

    def execute(self, sim, goal):  # pragma: no cover - never run here
        raise NotImplementedError


class Misnamed(Good):
    name = "other"


class NoDescription(Controller):
    name = "nodesc"
    description = ""

    def execute(self, sim, goal):  # pragma: no cover
        raise NotImplementedError


class Abstract(Controller):
    name = "abstract"
    description = "forgot execute"


@pytest.fixture
def fake_plugins(monkeypatch):
    mod = types.ModuleType("fake_dreamplan_plugins")
    for cls in (Good, Misnamed, NoDescription, Abstract):
        setattr(mod, cls.__name__, cls)
    mod.NotAClass = 42
    monkeypatch.setitem(sys.modules, "fake_dreamplan_plugins", mod)

    def install(*pairs):
        eps = [metadata.EntryPoint(n, v, registry.GROUP) for n, v in pairs]
        monkeypatch.setattr(registry, "_entry_points", lambda: eps)

    return install


def test_valid_plugin_loads_and_constructs(fake_plugins):
    fake_plugins(("good", "fake_dreamplan_plugins:Good"))
    assert isinstance(registry.create("good"), Good)
    assert registry.entries()["good"].package == "fake_dreamplan_plugins"


@pytest.mark.parametrize("value, problem", [
    ("fake_dreamplan_plugins:Misnamed", "registered as 'good'"),
    ("fake_dreamplan_plugins:NotAClass", "not a subclass"),
    ("missing_module_xyz:Thing", "failed to import: ModuleNotFoundError"),
])
def test_broken_plugin_is_named_never_skipped(fake_plugins, value, problem):
    fake_plugins(("good", value))
    with pytest.raises(PluginError, match=problem) as info:
        registry.load("good")
    assert "'good'" in str(info.value)
    ok, errors = registry.load_all()
    assert ok == {} and len(errors) == 1


@pytest.mark.parametrize("name, value, problem", [
    ("nodesc", "fake_dreamplan_plugins:NoDescription", "description must be one non-empty line"),
    ("abstract", "fake_dreamplan_plugins:Abstract", "does not implement execute"),
])
def test_interface_violations(fake_plugins, name, value, problem):
    fake_plugins((name, value))
    with pytest.raises(PluginError, match=problem):
        registry.load(name)


def test_duplicate_names_are_refused(fake_plugins):
    fake_plugins(("good", "fake_dreamplan_plugins:Good"), ("good", "fake_dreamplan_plugins:Misnamed"))
    with pytest.raises(PluginError, match="registered twice"):
        registry.entries()


def test_unknown_name_suggests(fake_plugins):
    fake_plugins(("good", "fake_dreamplan_plugins:Good"))
    with pytest.raises(UnknownNameError, match=r"did you mean 'good'"):
        registry.load("goood")


def test_cli_lists_good_plugins_and_names_broken_ones(fake_plugins, cli):
    fake_plugins(("good", "fake_dreamplan_plugins:Good"), ("bad", "missing_module_xyz:Thing"))
    res = cli("controllers", "--json")
    assert res.exit_code == 2
    assert '"name": "good"' in res.stdout
    assert "controller plugin 'bad'" in res.stderr


def test_importing_dreamplan_loads_no_plugins_and_no_heavy_libraries():
    import subprocess

    code = ("import sys, dreamplan, dreamplan.cli, dreamplan.control.registry; "
            "print(sorted(m for m in ('mujoco','ompl','onnxruntime','torch','dreamplan_controllers') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
