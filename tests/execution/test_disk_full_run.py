"""A disk that fills while the arm moves: the run does not stop midway or claim that
nothing ran (exit 2); it writes what it can of report.json, names the file it could
not write, and exits 1 (issue 29, case 9)."""

from __future__ import annotations

import errno
import json

import pytest

from dreamplan import io


@pytest.fixture
def disk_full_after(monkeypatch):
    """Every write fails with ENOSPC once a file whose name starts with ``prefix`` is
    written (``report``: also report.json, else report.json still fits)."""

    def arm(prefix: str, report_fits: bool = True) -> None:
        real = io.atomic_write
        full = {"on": False}

        def atomic_write(path, write):
            name = str(path).rsplit("/", 1)[-1]
            if name.startswith(prefix):
                full["on"] = True
            if full["on"] and not (report_fits and name in ("report.json", ".dreamplan-owned.json")):
                raise io.OutputError(f"cannot write {path}: {errno.errorcode[errno.ENOSPC]} No space left on device")
            return real(path, write)

        monkeypatch.setattr(io, "atomic_write", atomic_write)

    return arm


@pytest.mark.parametrize("args", [("run", "--goal", "red:blue"), ("run", "put red on blue", "--yes")])
def test_a_full_disk_mid_run_still_writes_the_report_and_says_the_arm_moved(cli, tmp_path, disk_full_after, args):
    disk_full_after("step2_")
    out = tmp_path / "r"
    res = cli(*args, "--seed", "1", "--controller", "servo", "--out", str(out))
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output and "OUTPUT ERROR" in res.stdout and "step2_grasp.png" in res.stdout
    report = json.loads((out / "report.json").read_text())
    assert "No space left on device" in report["output_error"] and "step2_grasp.png" in report["output_error"]
    assert len(report["steps"]) == 5 and report["success"]  # the arm finished the placement
    assert (out / "step1_align.png").is_file() and not (out / "step2_grasp.png").exists()


def test_when_not_even_the_report_fits_it_is_printed(cli, tmp_path, disk_full_after):
    disk_full_after("step3_", report_fits=False)
    out = tmp_path / "r"
    res = cli("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo", "--out", str(out), "--json")
    assert res.exit_code == 1, res.output
    report = json.loads(res.stdout)
    assert "report.json is not written" in report["output_error"]
    assert not (out / "report.json").exists()


def test_a_full_disk_before_the_arm_moves_is_bad_input_and_nothing_moves(cli, tmp_path, disk_full_after):
    disk_full_after("initial.png")
    res = cli("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo", "--out", str(tmp_path / "r"))
    assert res.exit_code == 2 and "No space left on device" in res.stderr, res.output
