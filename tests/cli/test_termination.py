"""SIGTERM and SIGHUP end a command as Ctrl-C does: one line on stderr, an error document
with --json, exit code 128 + the signal (the process used to die silently, --json empty)."""

from __future__ import annotations

import json
import os
import signal

import pytest
import typer

from dreamplan.cli._common import handle_errors, stop_on_termination


@pytest.fixture
def handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_termination_signal_ends_a_command_with_an_error_document(handlers, capsys, sig, code):
    signal.signal(sig, signal.SIG_DFL)  # as a command started from a terminal (pytest may run under nohup)
    stop_on_termination()

    @handle_errors
    def command(as_json: bool = True) -> None:
        os.kill(os.getpid(), sig)
        raise AssertionError("the signal did not stop the command")  # pragma: no cover

    with pytest.raises(typer.Exit) as e:
        command(as_json=True)
    assert e.value.exit_code == code
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["exit_code"] == code and doc["error"]["kind"] == "interrupted"
    assert signal.Signals(sig).name in doc["error"]["message"] and signal.Signals(sig).name in err


def test_a_signal_the_process_ignores_stays_ignored(handlers):
    """Under nohup SIGHUP is ignored: the command line must not make it stop a command."""
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    stop_on_termination()
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) not in (signal.SIG_IGN, signal.SIG_DFL)
