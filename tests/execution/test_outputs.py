"""Outputs never clobber: only regular files, the umask's mode, one writer per directory,
only a command's own files replaced (issue 10)."""

from __future__ import annotations

import fcntl
import json
import os
import stat
from pathlib import Path

import pytest

from dreamplan.errors import OutputError
from dreamplan.execution.options import RunHooks, RunOptions
from dreamplan.io import atomic_write_bytes, open_append, write_json
from dreamplan.outdir import LOCK_NAME, RECORD_NAME

ORACLE = ("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def umask():
    """Set the process umask for one test."""
    saved = os.umask(0o022)
    os.umask(saved)

    def set_(mask: int) -> None:
        os.umask(mask)

    yield set_
    os.umask(saved)


def _one_line(res) -> str:
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    return lines[0]


def _hold_lock(directory, pid: int, command: str) -> int:
    fd = os.open(directory / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.write(fd, json.dumps({"pid": pid, "command": command}).encode())
    return fd


# -- what a path is -------------------------------------------------------------------


@pytest.mark.parametrize("args", [("scene", "save", "--seed", "1"), ("scene", "show", "--size", "32")])
def test_fifo_as_output_file_is_refused_and_left_a_fifo(cli, tmp_path, args):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    res = cli(*args, "-o", str(fifo), "--force")
    assert res.exit_code == 2
    line = _one_line(res)
    assert str(fifo) in line and "fifo" in line and "-o -" in line
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_symlink_as_output_file_is_refused_and_its_target_kept(cli, tmp_path):
    mine = tmp_path / "mine.xml"
    mine.write_text("my own scene")
    link = tmp_path / "link.xml"
    link.symlink_to(mine)
    res = cli("scene", "save", "--seed", "1", "-o", str(link), "--force")
    assert res.exit_code == 2 and "symbolic link" in _one_line(res)
    assert link.is_symlink() and mine.read_text() == "my own scene"


def test_out_that_is_a_fifo_symlink_or_file_is_refused_with_json_stdout_empty(cli, tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    plain = tmp_path / "plain"
    plain.write_text("notes")
    for path, kind in ((link, "symbolic link"), (fifo, "fifo"), (plain, "regular file")):
        res = cli(*ORACLE, "--out", str(path), "--json")
        assert res.exit_code == 2, path
        line = _one_line(res)
        assert str(path) in line and kind in line, line
        assert json.loads(res.stdout)["error"]["message"] in line  # --json: the error as JSON on stdout, nothing else
    assert link.is_symlink() and list(real.iterdir()) == []
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and plain.read_text() == "notes"


def test_every_writer_refuses_a_fifo_or_a_symlink(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    target = tmp_path / "target"
    target.write_text("keep")
    link = tmp_path / "link"
    link.symlink_to(target)
    from dreamplan.pictures.images import save_png
    import numpy as np

    for path in (fifo, link):
        for write in (
            lambda p: atomic_write_bytes(p, b"x"),
            lambda p: write_json(p, {}),
            lambda p: save_png(p, np.zeros((4, 4, 3), np.uint8)),
            lambda p: open_append(p).close(),
        ):
            with pytest.raises(OutputError, match="refusing to write"):
                write(path)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and link.is_symlink() and target.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "pipe", "target"]  # no temporary file left


def test_single_file_outputs_go_to_stdout_with_dash(cli):
    xml = cli("scene", "save", "--seed", "1", "-o", "-")
    assert xml.exit_code == 0, xml.stderr
    assert xml.stdout.lstrip().startswith("<mujoco") and "wrote" not in xml.stdout
    png = cli("scene", "show", "--size", "32", "-o", "-")
    assert png.exit_code == 0, png.stderr
    assert png.stdout_bytes.startswith(PNG_MAGIC)


def test_data_show_to_stdout(cli, tiny_dataset):
    res = cli("data", "show", str(tiny_dataset), "--episode", "0", "-o", "-")
    assert res.exit_code == 0, res.stderr
    assert res.stdout_bytes.startswith(PNG_MAGIC)


# -- modes --------------------------------------------------------------------------


def test_files_follow_the_umask(cli, tmp_path, umask):
    umask(0o022)
    assert cli("scene", "save", "--seed", "1", "-o", str(tmp_path / "s.xml")).exit_code == 0
    assert stat.S_IMODE((tmp_path / "s.xml").stat().st_mode) == 0o644
    out = tmp_path / "run"
    assert cli(*ORACLE, "--out", str(out)).exit_code == 0
    files = [p for p in out.iterdir()]
    assert {"report.json", "initial.png", "contact_sheet.png", RECORD_NAME} <= {p.name for p in files}
    assert {stat.S_IMODE(p.stat().st_mode) for p in files} == {0o644}
    umask(0o077)
    assert cli("scene", "save", "--seed", "2", "-o", str(tmp_path / "private.xml")).exit_code == 0
    assert stat.S_IMODE((tmp_path / "private.xml").stat().st_mode) == 0o600


# -- one writer at a time -------------------------------------------------------------


def test_second_run_into_a_claimed_directory_is_refused_naming_the_holder(cli, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    fd = _hold_lock(out, 4242, "dreamplan run --goal green:blue --out run")
    try:
        res = cli(*ORACLE, "--out", str(out), "--json")
        assert res.exit_code == 2 and json.loads(res.stdout)["exit_code"] == 2
        line = _one_line(res)
        assert "pid 4242" in line and "dreamplan run --goal green:blue --out run" in line and str(out) in line
        assert not (out / "report.json").exists() and not (out / RECORD_NAME).exists()
    finally:
        os.close(fd)
    res = cli(*ORACLE, "--out", str(out), "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["success"] is True


def test_eval_into_a_claimed_directory_is_refused(cli, tmp_path):
    out = tmp_path / "eval"
    out.mkdir()
    fd = _hold_lock(out, 4343, "dreamplan eval --out eval")
    try:
        res = cli(
            "eval",
            "--condition",
            "oracle",
            "--episodes",
            "1",
            "--controller",
            "servo",
            "--workers",
            "1",
            "--out",
            str(out),
            "--json",
        )
        assert res.exit_code == 2 and json.loads(res.stdout)["exit_code"] == 2
        assert "pid 4343" in _one_line(res)
        assert not (out / "episodes.jsonl").exists()
    finally:
        os.close(fd)


def test_lock_file_left_by_a_dead_process_does_not_block(cli, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / LOCK_NAME).write_text(json.dumps({"pid": 999999, "command": "dreamplan run (killed)"}))
    res = cli(*ORACLE, "--out", str(out))
    assert res.exit_code == 0, res.stderr
    assert not (out / LOCK_NAME).exists()  # released on exit


# -- only a command's own files ---------------------------------------------------------


def test_completed_run_records_what_it_wrote(cli, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert cli(*ORACLE, "--out", str(out)).exit_code == 0
    rec = json.loads((out / RECORD_NAME).read_text())
    assert rec["command"] == "run" and rec["complete"] is True
    assert sorted(rec["entries"]) == sorted(p.name for p in out.iterdir() if p.name not in (RECORD_NAME, "notes.txt"))
    assert (out / "notes.txt").read_text() == "mine"


def test_eval_refuses_a_users_results_md(cli, tmp_path):
    out = tmp_path / "eval"
    out.mkdir()
    (out / "results.md").write_text("# my own notes\n")
    res = cli(
        "eval",
        "--condition",
        "oracle",
        "--episodes",
        "1",
        "--controller",
        "servo",
        "--workers",
        "1",
        "--out",
        str(out),
        "--json",
    )
    assert res.exit_code == 2 and json.loads(res.stdout)["error"]["kind"] == "output"  # --json: the error object
    line = _one_line(res)
    assert "results.md" in line and "did not write" in line
    assert (out / "results.md").read_text() == "# my own notes\n"
    assert sorted(p.name for p in out.iterdir()) == ["results.md"]


def test_force_never_replaces_a_file_dreamplan_did_not_write(cli, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "report.json").write_text('{"mine": true}')
    res = cli(*ORACLE, "--out", str(out), "--force")
    assert res.exit_code == 2 and "report.json" in _one_line(res)
    assert (out / "report.json").read_text() == '{"mine": true}'


def test_force_clears_the_earlier_runs_files(cli, tmp_path):
    out = tmp_path / "run"
    res = cli("imagine", "put red on blue", "--seed", "1", "--out", str(out))
    assert res.exit_code == 0, res.stderr
    assert list(out.glob("imagined_*.png"))
    again = cli(*ORACLE, "--out", str(out), "--json")
    assert again.exit_code == 2 and "--force" in _one_line(again) and json.loads(again.stdout)["ok"] is False
    forced = cli(*ORACLE, "--out", str(out), "--force", "--json")
    assert forced.exit_code == 0, forced.stderr
    assert not list(out.glob("imagined_*")) and not (out / "plan.json").exists()
    report = json.loads(forced.stdout)
    written = {p.name for p in out.iterdir()} - {RECORD_NAME}
    assert written == {"report.json", "initial.png", "contact_sheet.png"} | {
        f"step{i}_{s['verb']}.png" for i, s in enumerate(report["steps"], 1)
    }


def test_interrupted_run_is_replaced_without_force(cli, tmp_path):
    from dreamplan.execution.pipeline import run_oracle
    from dreamplan.tasks import Goal

    out = tmp_path / "run"

    def stop(i, outcome):  # noqa: ANN001
        if i == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_oracle(
            Goal("red", "blue"), seed=1, out=out, options=RunOptions(controller="servo"), hooks=RunHooks(on_step=stop)
        )
    rec = json.loads((out / RECORD_NAME).read_text())
    assert rec["complete"] is False and "initial.png" in rec["entries"]
    assert (out / "step2_grasp.png").exists() and not (out / "report.json").exists()
    (out / ".initial.png.dead.tmp").write_bytes(b"partial")  # what a SIGKILL mid-write leaves
    res = cli("run", "--goal", "green:yellow", "--seed", "1", "--controller", "servo", "--out", str(out), "--json")
    assert res.exit_code == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["goal"] == {"pick": "green", "place": "yellow"}
    assert json.loads((out / RECORD_NAME).read_text())["complete"] is True
    assert not (out / ".initial.png.dead.tmp").exists()
    names = {p.name for p in out.iterdir()} - {RECORD_NAME}
    assert names == {"report.json", "initial.png", "contact_sheet.png"} | {
        f"step{i}_{s['verb']}.png" for i, s in enumerate(report["steps"], 1)
    }


# -- the files of a run, as docs/outputs.md lists them -----------------------------------


def _documented_files() -> list[dict]:
    """The rows of docs/outputs.md's file table: name pattern (a regex), commands, when."""
    import re as _re

    doc = (Path(__file__).resolve().parents[2] / "docs" / "outputs.md").read_text()
    start = doc.index("<!-- files:")
    rows = []
    for line in doc[start:].splitlines()[3:]:
        if not line.startswith("| `"):
            break
        name, by, when = (c.strip() for c in line.strip("|").split("|")[:3])
        pattern = _re.escape(name.strip("`")).replace("K", r"\d+").replace("VERB", "(align|grasp|lift|move|release)")
        rows.append(
            {
                "name": name.strip("`"),
                "re": _re.compile(pattern + "$"),
                "by": {b.strip() for b in by.split(",")},
                "when": when,
            }
        )
    return rows


@pytest.mark.parametrize("command", ["imagine", "run"])
def test_a_run_writes_exactly_the_files_docs_outputs_lists(cli, tmp_path, command):
    rows = _documented_files()
    assert {r["name"] for r in rows} >= {"plan.json", "report.json", "imagined_contact_sheet.png"}
    out = tmp_path / "out"
    args = ["--controller", "servo"] if command == "run" else []
    res = cli(command, "put red on blue", "--seed", "0", "--out", str(out), *args)
    assert res.exit_code == 0, res.stdout + res.stderr
    written = sorted(p.name for p in out.iterdir() if p.name not in (".dreamplan-owned.json", ".dreamplan.lock"))
    for name in written:  # every file written is listed, for this command, as written always
        match = [r for r in rows if r["re"].match(name)]
        assert len(match) == 1 and command in match[0]["by"] and match[0]["when"] == "always", name
    for r in rows:  # every file listed as always written for this command is there
        if command in r["by"] and r["when"] == "always":
            assert any(r["re"].match(n) for n in written), r["name"]
    count = {"imagine": 17, "run": 25}[command]  # the figures docs/outputs.md and the README give
    assert len(written) == count
    doc = (Path(__file__).resolve().parents[2] / "docs" / "outputs.md").read_text()
    assert "writes 17 files" in doc and "25 in all" in doc
