"""An ownership record (.dreamplan-owned.json) is untrusted input: a planted one can
never make dreamplan remove anything outside the output directory, nor a file it did
not write (issue 29, case 1 and 6)."""

from __future__ import annotations

import json
import os
import random
import shutil
from pathlib import Path

import pytest

from dreamplan.errors import OutputError
from dreamplan.outdir import OWNED_PATTERNS, RECORD_NAME, claim_out_dir, record_problem

ORACLE = ("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo")


def _record(out: Path, entries, complete: bool = False, command: str = "run") -> None:
    (out / RECORD_NAME).write_text(
        json.dumps(
            {"format": "dreamplan.owned/1", "command": command, "pid": 1, "complete": complete, "entries": entries}
        )
    )


def _tree(root: Path) -> dict[str, str]:
    """Every path under ``root`` (not following links) with its content or link target."""
    seen = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            seen[str(p.relative_to(root))] = (
                f"-> {os.readlink(p)}" if p.is_symlink() else "dir" if p.is_dir() else p.read_bytes().hex()
            )
    return seen


@pytest.fixture
def planted(tmp_path):
    """The issue's layout: victims/d/keep.txt beside runA/notes.txt."""
    (tmp_path / "victims" / "d").mkdir(parents=True)
    (tmp_path / "victims" / "d" / "keep.txt").write_text("keep")
    out = tmp_path / "runA"
    out.mkdir()
    (out / "notes.txt").write_text("notes")
    return tmp_path, out


@pytest.mark.parametrize(
    "entries, force, named",
    [
        (["../victims/d", "notes.txt"], False, "../victims/d"),
        (["."], True, '"."'),
        (["ABSOLUTE"], True, "/victims/d"),
        (["notes.txt"], True, "notes.txt"),
        (["report.json/../../victims"], True, "report.json/../../victims"),
        ([3], True, "3"),
    ],
)
def test_a_planted_record_is_refused_and_nothing_is_removed(cli, planted, entries, force, named):
    root, out = planted
    entries = [str(root / "victims" / "d") if e == "ABSOLUTE" else e for e in entries]
    _record(out, entries, complete=force)
    before = _tree(root)
    res = cli(*ORACLE, "--out", str(out), *(["--force"] if force else []))
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert line.startswith("error: refusing to use") and named in line and "nothing was removed" in line
    assert "Traceback" not in res.output
    assert _tree(root) == before


def test_a_directory_under_a_file_name_is_not_removed(cli, planted):
    _, out = planted
    (out / "report.json").mkdir()
    (out / "report.json" / "mine.txt").write_text("mine")
    _record(out, ["report.json"], complete=True)
    res = cli(*ORACLE, "--out", str(out), "--force")
    assert res.exit_code == 2 and "is a directory, where dreamplan writes a file" in res.stderr, res.output
    assert (out / "report.json" / "mine.txt").read_text() == "mine"


def test_a_deeply_nested_record_is_refused_without_a_traceback(cli, planted):
    _, out = planted
    (out / RECORD_NAME).write_text("[" * 100000 + "]" * 100000)
    res = cli(*ORACLE, "--out", str(out), "--force")
    assert res.exit_code == 2 and "nested" in res.stderr, res.output
    assert (out / "notes.txt").read_text() == "notes"


def test_a_genuine_record_still_lets_force_replace_the_runs_files(cli, tmp_path):
    out = tmp_path / "run"
    assert cli(*ORACLE, "--out", str(out)).exit_code == 0
    (out / "notes.txt").write_text("mine")
    res = cli(*ORACLE, "--out", str(out), "--force")
    assert res.exit_code == 0, res.stderr
    assert (out / "notes.txt").read_text() == "mine"


def test_every_commands_files_are_names_a_record_may_list():
    from dreamplan.evaluation.runner import EVAL_FILES
    from dreamplan.execution.pipeline import OUTPUT_FILES, PLAN_FILES

    assert set(OUTPUT_FILES + PLAN_FILES) <= set(OWNED_PATTERNS["run"])
    assert set(EVAL_FILES) <= set(OWNED_PATTERNS["eval"])
    for name in ("report.json", "step3_lift.png", "alternative_2_contact_sheet.png", "imagined_1_grasp.png"):
        assert record_problem(name, OWNED_PATTERNS["run"]) is None
    assert record_problem("shard-00003.npz", OWNED_PATTERNS["collect"]) is None


# -- property: no generated entry ever touches a path outside the directory -------------------

_PIECES = [
    "..",
    ".",
    "",
    "/",
    "report.json",
    "step1_align.png",
    "shard-0.npz",
    "failures",
    "x",
    "\x00",
    "\x1b[2J",
    "\u202e",
    "é",
    "日本",
    "\\",
    "~",
    "$HOME",
    "*",
    "[",
    "victims",
    "keep.txt",
    "link",
    "dirlink",
    "\n",
]


def _nasty(rng: random.Random) -> object:
    kind = rng.random()
    if kind < 0.05:
        return rng.choice([None, 1, 2.5, True, [], {}, ["a"]])
    if kind < 0.1:
        return rng.choice(["report.json", "step1_align.png", "x"]) * rng.randint(30, 200)  # very long
    parts = [rng.choice(_PIECES) for _ in range(rng.randint(1, 5))]
    sep = rng.choice(["/", "", "/../", "\\"])
    name = sep.join(parts)
    if rng.random() < 0.2:
        name = str(Path("/") / name)  # absolute
    return name


@pytest.mark.parametrize(
    "command, owned",
    [
        ("run", ["report.json", "initial.png", "step*_*.png"]),
        ("eval", ["results.json", "failures"]),
        ("collect", ["manifest.json", "shard-*"]),
    ],
)
def test_generated_records_never_touch_anything_outside(tmp_path, monkeypatch, command, owned):
    rng = random.Random(29)
    touched: list[str] = []
    real_unlink, real_rmtree = os.unlink, shutil.rmtree
    monkeypatch.setattr(
        os,
        "unlink",
        lambda p, *a, **k: (  # rmtree's own calls (dir_fd) are under its root
            k.get("dir_fd") is None and touched.append(os.fspath(p)),
            real_unlink(p, *a, **k),
        ),
    )
    monkeypatch.setattr(shutil, "rmtree", lambda p, *a, **k: (touched.append(os.fspath(p)), real_rmtree(p, *a, **k)))
    monkeypatch.chdir(tmp_path)
    for trial in range(60):
        case = tmp_path / f"t{trial}"
        outside = case / "victims"
        (outside / "d").mkdir(parents=True)
        (outside / "keep.txt").write_text("keep")
        (outside / "d" / "keep.txt").write_text("keep")
        out = case / "out"
        out.mkdir()
        (out / "notes.txt").write_text("mine")
        # entries that are links leading out, under names the command writes
        (out / "report.json").symlink_to(outside / "keep.txt")
        (out / "failures").symlink_to(outside / "d", target_is_directory=True)
        (out / "shard-0.npz").symlink_to(outside / "keep.txt")
        entries = [_nasty(rng) for _ in range(rng.randint(1, 4))]
        if rng.random() < 0.3:
            entries.append(rng.choice(["report.json", "failures", "shard-0.npz"]))
        _record(out, entries, complete=True, command=command)
        before_outside = _tree(outside)
        before_out = _tree(out)
        touched.clear()
        try:
            claim = claim_out_dir(out, command=command, owned=owned, force=True, resumable=command != "run")
        except OutputError as exc:
            assert "refusing" in str(exc) or "holds" in str(exc) or "did not write" in str(exc), str(exc)
            assert _tree(out) == before_out, entries  # refused: nothing removed
        else:
            claim.release()
            assert all(record_problem(e, (*OWNED_PATTERNS[command], *owned)) is None for e in entries)
        assert _tree(outside) == before_outside, entries
        for p in touched:
            assert Path(os.path.abspath(p)).parent == out.absolute(), (p, entries)
        assert (out / "notes.txt").read_text() == "mine"
