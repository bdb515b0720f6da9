"""Command-line values converted without pydantic are what typer's own conversion gives."""

import pytest
import typer.main

from dreamplan.cli import app, coercion, help_types

CASES = [
    ("imagine", ["put red on blue", "--seed", "3", "--json"]),
    ("imagine", ["put red on blue", "--seed", "-4", "--out", "/tmp/a b", "--force"]),
    ("imagine", ["put red on blue", "--seed", "007"]),
    ("imagine", ["put red on blue", "--seed", "0"]),
    ("imagine", ["put red on blue", "--seed", "3x"]),
    ("imagine", ["put red on blue", "--seed", ""]),
    ("imagine", ["put red on blue", "--seed", "99999999999999999999999"]),
    ("imagine", ["put red on blue", "--scene", "no/such/scene.xml", "--robot", "panda"]),
    ("run", ["put red on blue", "--seed", "3", "--yes", "--json"]),
    ("run", ["put red on blue", "--step-timeout", "2.5", "--fault", "drop", "--fault", "slip", "--choose", "2"]),
    ("run", ["put red on blue", "--controller-option", "k=v", "--max-attempts", "x"]),
    ("run", ["put red on blue", "--step-timeout", "fast"]),
]


def _parse(name, args):
    group = typer.main.get_command(app)
    with group.make_context("dreamplan", [name, *args], resilient_parsing=True) as top:
        cmd = group.get_command(top, name)
        try:
            with cmd.make_context(name, list(args), parent=top) as ctx:
                return "ok", {k: (type(v), v) for k, v in ctx.params.items()}
        except Exception as exc:  # click's usage errors: their message is what a user reads
            shown = exc.format_message() if hasattr(exc, "format_message") else str(exc)
            return type(exc).__name__, shown


@pytest.mark.parametrize(("name", "args"), CASES)
def test_values_and_errors_are_typers(monkeypatch, name, args):
    quick = _parse(name, args)
    monkeypatch.setattr(help_types, "quick_values", lambda params: params)  # typer's own conversion
    assert _parse(name, args) == quick


@pytest.mark.parametrize("option", ["--out", "--scene", "--model"])
@pytest.mark.parametrize("blank", ["", "  "])
def test_an_empty_path_is_refused_not_read_as_the_current_directory(option, blank):
    """typer reads "" as Path("."): `--out "$UNSET"` would write into the current directory."""
    status, message = _parse("imagine", ["put red on blue", option, blank])
    assert status == "BadParameter" and option in message and "empty" in message


def test_a_plain_command_line_needs_no_pydantic_adapter(monkeypatch):
    built, seen = [], []
    real = coercion.QuickValue.coerce

    def spy(self, value, param, ctx):
        out = real(self, value, param, ctx)
        seen.append(param.name)
        if self._typer is not None:
            built.append(param.name)
        return out

    monkeypatch.setattr(coercion.QuickValue, "coerce", spy)
    status, params = _parse("run", ["put red on blue", "--seed", "3", "--yes", "--json", "--out", "/tmp/x"])
    assert status == "ok" and params["seed"] == (int, 3) and params["step_timeout"] == (float, 60.0)
    assert {"seed", "out", "instruction", "step_timeout", "fault"} <= set(seen)
    assert built == []
