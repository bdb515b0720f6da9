"""Text from outside (instructions, paths, scene file names, plugin messages) is shown,
never obeyed: rich markup in it prints as typed, terminal escapes and bidirectional
controls are written visibly, and the command's exit code is its own (issue 29,
cases 2, 3 and 9)."""

from __future__ import annotations

import json
import os
import sys
import types
from importlib import metadata

import pytest
from dreamplan_controllers.servo import ServoController

from dreamplan.cli.console import shown, visible
from dreamplan.control import registry

HOSTILE = "[/red]\x1b[2J\u202e[bold]"
NAME = HOSTILE.replace("/", "")  #: the same in one file name
RAW = ("\x1b", "\u202e")


def _clean(res) -> str:
    """Everything the command printed, checked for raw escapes and tracebacks."""
    text = res.stdout + res.stderr
    for ch in RAW:
        assert ch not in text, f"raw {ch!r} reached the output:\n{text}"
    assert "Traceback" not in text and "MarkupError" not in text, text
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    return text


class Oops(ServoController):
    """servo that raises on the grasp step with markup and escapes in its message."""

    name = "oops"
    description = f"test plugin {HOSTILE}"

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.calls = 0

    def execute(self, sim, goal):
        self.calls += 1
        if self.calls == 2:
            raise RuntimeError(f"oops {HOSTILE}")
        return super().execute(sim, goal)


@pytest.fixture
def plugins(monkeypatch):
    mod = types.ModuleType("fake_hostile_plugins")
    mod.Oops = Oops
    monkeypatch.setitem(sys.modules, "fake_hostile_plugins", mod)
    eps = [
        metadata.EntryPoint("oops", "fake_hostile_plugins:Oops", registry.GROUP),
        metadata.EntryPoint("servo", "dreamplan_controllers.servo:ServoController", registry.GROUP),
        metadata.EntryPoint(f"broken{HOSTILE}", "fake_hostile_plugins:Missing", registry.GROUP),
    ]
    monkeypatch.setattr(registry, "_entry_points", lambda: eps)


def test_shown_escapes_markup_and_writes_controls_visibly():
    assert shown("oops [/red]") == "oops \\[/red]"
    assert visible("a\x1bb\u202ec") == "a\\x1bb\\u202ec"
    assert shown(HOSTILE) == "\\[/red]\\x1b[2J\\u202e\\[bold]"


def test_markup_and_escapes_in_the_out_path(cli, tmp_path):
    out = tmp_path / f"p{HOSTILE}x"
    res = cli("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo", "--out", str(out))
    assert res.exit_code == 0, res.output
    text = _clean(res)
    assert visible(str(out)) in text and (out / "report.json").is_file()


def test_markup_and_escapes_in_a_scene_file_name(cli, tmp_path):
    (tmp_path / "sd[").mkdir()
    scene = tmp_path / "sd[" / f"b]s{NAME}.xml"
    res = cli("scene", "save", "--seed", "1", "-o", str(scene))
    assert res.exit_code == 0, res.output
    _clean(res)
    res = cli("run", "--goal", "red:blue", "--scene", str(scene), "--controller", "servo", "--out", str(tmp_path / "r"))
    assert res.exit_code == 0, res.output
    assert visible(str(scene)) in _clean(res)
    res = cli("scene", "show", "--scene", str(scene), "--size", "32", "-o", str(tmp_path / f"v{NAME}.png"))
    assert res.exit_code == 0, res.output
    _clean(res)
    res = cli("run", "--goal", "red:blue", "--scene", str(tmp_path / f"none{NAME}.xml"))
    assert res.exit_code == 2 and "does not exist" in _clean(res)


@pytest.mark.parametrize("command", ["imagine", "run"])
def test_markup_and_escapes_in_the_instruction(cli, tmp_path, command):
    extra = ("--controller", "servo", "--yes") if command == "run" else ()
    res = cli(command, f"put red on blue {HOSTILE}", "--seed", "1", "--out", str(tmp_path / "o"), *extra)
    assert res.exit_code in (0, 3), res.output
    text = _clean(res)
    assert "verdict:" in text or "NEEDS CLARIFICATION" in text


def test_a_plugins_message_with_markup_ends_in_exit_4(cli, tmp_path, plugins):
    out = tmp_path / "r"
    res = cli("run", "--goal", "red:blue", "--seed", "1", "--controller", "oops", "--out", str(out))
    assert res.exit_code == 4, res.output
    text = _clean(res)
    assert "oops [/red]\\x1b[2J\\u202e[bold]" in text
    assert json.loads((out / "report.json").read_text())["controller_error"]


def test_plugin_names_and_descriptions_in_the_controllers_table(cli, plugins):
    res = cli("controllers")
    assert res.exit_code == 2, res.output  # the broken plugin
    text = _clean(res)
    assert "test plugin [/red]" in text and "broken[/red]\\x1b" in text


def test_markup_and_escapes_in_the_eval_out_path(cli, tmp_path):
    out = tmp_path / f"e{HOSTILE}"
    res = cli(
        "eval", "--condition", "oracle", "--episodes", "1", "--controller", "servo", "--workers", "1", "--out", str(out)
    )
    assert res.exit_code == 0, res.output
    assert visible(str(out)) in _clean(res)


def test_a_fifo_as_scene_says_what_it_is(cli, tmp_path):
    fifo = tmp_path / "scene.xml"
    os.mkfifo(fifo)
    res = cli("run", "--goal", "red:blue", "--scene", str(fifo), "--controller", "servo")
    assert res.exit_code == 2
    line = _clean(res).strip()
    assert "fifo" in line and "does not exist" not in line
