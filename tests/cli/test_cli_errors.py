"""What a person or a script meets when a command is used wrongly: a usage error in one or two
plain lines, and with --json one JSON error object on stdout, with the exit code of the failure."""

import json

import pytest

from dreamplan.cli._common import ERROR_SCHEMA, error_kind
from dreamplan.errors import DreamplanError, SceneError, UnknownNameError


def _error(res, kind: str, code: int = 2) -> str:
    """The one JSON error object on stdout (its shape checked), its message also on stderr."""
    doc = json.loads(res.stdout)
    assert doc == {"schema": ERROR_SCHEMA, "ok": False, "error": doc["error"], "exit_code": code}, doc
    assert set(doc["error"]) == {"kind", "message"} and doc["error"]["kind"] == kind, doc
    assert doc["error"]["message"] in res.stderr
    assert res.exit_code == code
    return doc["error"]["message"]


@pytest.mark.parametrize(
    "args, said, help_of",
    [
        (("run", "put red on blue", "--bogus"), "No such option: --bogus", "dreamplan run --help"),
        (("eval", "--workers", "0"), "'--workers'", "dreamplan eval --help"),
        (("robots", "check"), "Missing argument", "dreamplan robots check --help"),
        (("scene", "show", "--seed", "x"), "'--seed'", "dreamplan scene show --help"),
        (("runn",), "No such command 'runn'", "dreamplan --help"),
    ],
)
def test_a_usage_error_is_two_plain_lines_and_exit_2(cli, args, said, help_of):
    res = cli(*args)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 2, res.stderr  # typer's box was 4 lines and more
    assert lines[0].startswith("error: ") and said in lines[0], lines
    assert help_of in lines[1], lines
    assert not any(c in res.stderr for c in "╭│╰"), res.stderr
    assert res.stdout == ""


@pytest.mark.parametrize(
    "args, hint",
    [
        (("run", "put", "red", "on", "blue"), 'put it in quotes, for example dreamplan run "put red on blue"'),
        (("imagine", "-put red on blue"), 'goes after "--"'),
    ],
)
def test_an_instruction_typed_wrongly_gets_told_how_to_type_it(cli, args, hint):
    res = cli(*args)
    assert res.exit_code == 2 and hint in res.stderr.splitlines()[0], res.stderr
    other = cli("imagine", "put red on blue", "--bogus").stderr  # a mistyped option gets no such hint
    assert "quotes" not in other and 'goes after "--"' not in other


def test_a_usage_error_with_json_is_also_one_json_object(cli):
    res = cli("run", "--json", "put red on blue", "--workers", "2")
    assert "--workers" in _error(res, "usage")
    assert len(res.stderr.strip().splitlines()) == 2


def test_no_arguments_still_shows_the_help(cli):
    res = cli()
    assert res.exit_code == 2 and "Usage: dreamplan" in res.stdout and "error:" not in res.stderr


@pytest.mark.parametrize(
    "args, kind, said",
    [
        (("run", "--goal", "red:purple"), "unknown_name", "unknown colour 'purple'"),
        (("run", "   "), "bad_input", "the instruction is empty"),
        (("imagine", ""), "bad_input", "the instruction is empty"),
        (("run", "--goal", "red:blue", "--controller", "no-such-controller"), "unknown_name", "no-such-controller"),
        (("run", "put red on blue", "--model", "/nonexistent/model"), "model", "/nonexistent/model"),
        (("run", "--goal", "red:blue", "--seed", "-1"), "bad_input", "--seed must be"),
    ],
)
def test_bad_input_with_json_prints_one_json_error_on_stdout(cli, tmp_path, monkeypatch, args, kind, said):
    monkeypatch.chdir(tmp_path)
    res = cli(*args, "--json")
    assert said in _error(res, kind)
    assert len(res.stderr.strip().splitlines()) == 1 and res.stderr.startswith("error: ")
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_bad_scene_file_with_json_is_a_scene_error(cli, tmp_path):
    scene = tmp_path / "scene.xml"
    scene.write_text("<mujoco><worldbody>")
    res = cli("run", "--goal", "red:blue", "--scene", str(scene), "--out", str(tmp_path / "out"), "--json")
    assert str(scene) in _error(res, "scene")


def test_without_json_stdout_stays_empty_on_bad_input(cli):
    res = cli("run", "--goal", "red:purple")
    assert res.exit_code == 2 and res.stdout == "" and "unknown colour 'purple'" in res.stderr


def test_error_kinds_are_named_after_the_error():
    assert error_kind(DreamplanError("x")) == "bad_input"
    assert error_kind(UnknownNameError("colour", "purple", ["red"])) == "unknown_name"
    assert error_kind(SceneError("x")) == "scene"


def test_a_machine_that_cannot_render_gets_exit_2_and_no_output_directory(tmp_path):
    """The first render comes before the output directory is claimed: exit 2 writes nothing."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    for command in (["imagine", "put red on blue"], ["run", "put red on blue", "--yes"]):
        out = tmp_path / command[0]
        r = subprocess.run(
            [sys.executable, "-m", "dreamplan", *command, "--out", str(out)],
            capture_output=True,
            text=True,
            env={**env, "MUJOCO_GL": "glfw"},
            timeout=120,
        )
        assert r.returncode == 2 and "OpenGL" in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not out.exists()
