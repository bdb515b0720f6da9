"""Shared fixtures. Tests are hermetic: scenes are built from seeds or inline MJCF."""

from __future__ import annotations

import pytest


@pytest.fixture
def cli():
    """Invoke the dreamplan CLI in-process; returns a function(args) -> Result."""
    from typer.testing import CliRunner

    from dreamplan.cli import app

    runner = CliRunner()

    def invoke(*args: str):
        return runner.invoke(app, list(args))

    return invoke
