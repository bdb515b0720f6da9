"""A reader that stops reading early (``dreamplan run ... | head -1``) stops no command:
it runs to its end, writes its files and exits with its own code."""

from __future__ import annotations

import os
import subprocess
import sys


def test_a_reader_that_stops_after_one_line_stops_nothing(tmp_path):
    out = tmp_path / "o"
    child = subprocess.Popen(
        [sys.executable, "-m", "dreamplan", "run", "put red on blue", "--seed", "3", "--yes", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert child.stdout is not None and child.stderr is not None
    first = child.stdout.readline()
    child.stdout.close()  # as `head -1` does: the rest of the output has no reader
    err = child.stderr.read().decode()
    child.stderr.close()
    assert child.wait(timeout=180) == 0, err
    assert first.strip() and "Traceback" not in err
    assert (out / "report.json").is_file() and (out / "plan.json").is_file()  # the run went to its end
