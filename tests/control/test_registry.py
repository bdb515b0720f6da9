"""Plugin discovery with faked installed distributions (nothing is installed)."""

import json
import sys
import types
from importlib import metadata

import pytest

from dreamplan.control import registry
from dreamplan.control.base import Controller
from dreamplan.errors import ControllerOptionError, PluginError, UnknownNameError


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


@pytest.mark.parametrize(
    "value, problem",
    [
        ("fake_dreamplan_plugins:Misnamed", "registered as 'good'"),
        ("fake_dreamplan_plugins:NotAClass", "not a subclass"),
        ("missing_module_xyz:Thing", "failed to import: ModuleNotFoundError"),
    ],
)
def test_broken_plugin_is_named_never_skipped(fake_plugins, value, problem):
    fake_plugins(("good", value))
    with pytest.raises(PluginError, match=problem) as info:
        registry.load("good")
    assert "'good'" in str(info.value)
    ok, errors = registry.load_all()
    assert ok == {} and len(errors) == 1


@pytest.mark.parametrize(
    "name, value, problem",
    [
        ("nodesc", "fake_dreamplan_plugins:NoDescription", "description must be one non-empty line"),
        ("abstract", "fake_dreamplan_plugins:Abstract", "does not implement execute"),
    ],
)
def test_interface_violations(fake_plugins, name, value, problem):
    fake_plugins((name, value))
    with pytest.raises(PluginError, match=problem):
        registry.load(name)


def test_a_duplicate_name_fails_only_when_used(fake_plugins, cli):
    fake_plugins(
        ("good", "fake_dreamplan_plugins:Good"),
        ("good", "fake_dreamplan_plugins:Misnamed"),
        ("servo", "dreamplan_controllers.servo:ServoController"),
    )
    found = registry.entries()  # listing does not raise
    assert found["good"].clashes == ("fake_dreamplan_plugins (fake_dreamplan_plugins:Misnamed)",)
    with pytest.raises(PluginError, match="'good' is registered more than once") as info:
        registry.create("good")
    assert "fake_dreamplan_plugins:Good" in str(info.value) and "fake_dreamplan_plugins:Misnamed" in str(info.value)
    assert registry.create("servo").name == "servo"  # the other names stay usable
    listing = cli("controllers", "--json")
    assert listing.exit_code == 2 and "'good' is registered more than once" in listing.stderr
    assert [r["name"] for r in json.loads(listing.stdout)] == ["servo"]


def test_run_with_another_controller_works_while_a_name_clashes(fake_plugins, cli, tmp_path):
    fake_plugins(
        ("rrt-connect", "dreamplan_controllers.rrt_connect:RRTConnectController"),
        ("rrt-connect", "fake_dreamplan_plugins:Good"),
        ("servo", "dreamplan_controllers.servo:ServoController"),
    )
    res = cli(
        "run", "--goal", "red:blue", "--seed", "1", "--controller", "servo", "--out", str(tmp_path / "r"), "--json"
    )
    assert res.exit_code == 0, res.stderr
    bad = cli("run", "--goal", "red:blue", "--seed", "1", "--out", str(tmp_path / "r2"))
    assert bad.exit_code == 2 and "'rrt-connect' is registered more than once" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


class Tunable(Controller):
    name = "tunable"
    description = "takes settings"

    def __init__(self, limit_s: float = 2.0, tries: int = 3, strict: bool = False, label: str = "x") -> None:
        if limit_s <= 0:
            raise ValueError(f"limit_s must be > 0, got {limit_s}")
        self.limit_s, self.tries, self.strict, self.label = limit_s, tries, strict, label

    def execute(self, sim, goal):  # pragma: no cover
        raise NotImplementedError


def test_create_passes_settings_to_the_constructor(fake_plugins):
    sys.modules["fake_dreamplan_plugins"].Tunable = Tunable
    fake_plugins(("tunable", "fake_dreamplan_plugins:Tunable"))
    c = registry.create("tunable", **registry.parse_options(["limit_s=5", "tries=4", "strict=true", "label=abc"]))
    assert (c.limit_s, c.tries, c.strict, c.label) == (5.0, 4, True, "abc") and isinstance(c.limit_s, float)
    assert registry.options(Tunable) == {"limit_s": 2.0, "tries": 3, "strict": False, "label": "x"}


@pytest.mark.parametrize(
    "settings, error, message",
    [
        (
            {"limit": 1.0},
            ControllerOptionError,
            r"no option 'limit' \(did you mean 'limit_s'\?\); valid options "
            r"\(defaults\): limit_s=2.0, tries=3, strict=False, label='x'",
        ),
        ({"tries": 2.5}, ControllerOptionError, "option 'tries' must be of type int"),
        ({"strict": 1}, ControllerOptionError, "option 'strict' must be of type bool"),
        ({"limit_s": -1}, PluginError, "could not be constructed with limit_s=-1.0: limit_s must be > 0"),
    ],
)
def test_bad_settings_name_the_valid_ones(fake_plugins, settings, error, message):
    sys.modules["fake_dreamplan_plugins"].Tunable = Tunable
    fake_plugins(("tunable", "fake_dreamplan_plugins:Tunable"))
    with pytest.raises(error, match=message):
        registry.create("tunable", **settings)


def test_parse_options_types_and_errors():
    assert registry.parse_options(["a=1", "b=1.5", "c=false", "d=hello", "e=1e-3", "f="]) == {
        "a": 1,
        "b": 1.5,
        "c": False,
        "d": "hello",
        "e": 0.001,
        "f": "",
    }
    assert registry.parse_options(None) == {}
    for bad in (["novalue"], ["=3"], ["two words=1"], ["a=1", "a=2"]):
        with pytest.raises(ControllerOptionError):
            registry.parse_options(bad)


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

    code = (
        "import sys, dreamplan, dreamplan.cli, dreamplan.control.registry; "
        "print(sorted(m for m in ('mujoco','ompl','onnxruntime','torch','dreamplan_controllers') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
