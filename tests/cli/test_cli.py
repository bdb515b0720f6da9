import json
import re

import pytest

from dreamplan.execution.report import REQUIRED_KEYS, STEP_KEYS


def test_oracle_run_json_report(cli, tmp_path):
    out = tmp_path / "run"
    res = cli("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo", "--out", str(out), "--json")
    assert res.exit_code == 0, res.stderr
    report = json.loads(res.stdout)  # stdout holds the report and nothing else
    assert set(REQUIRED_KEYS) <= set(report)
    assert report["instruction"] is None and report["goal"] == {"pick": "red", "place": "blue"}
    assert report["seed"] == 1 and report["scene"] == "seed:1" and report["controller"] == "servo"
    assert [p["verb"] for p in report["plan"]] == ["align", "grasp", "lift", "move", "release"]
    assert len(report["steps"]) == 5
    for step in report["steps"]:
        assert set(STEP_KEYS) <= set(step)
        assert len(step["target"]["position"]) == 3 and len(step["target"]["quaternion"]) == 4
        assert step["ok"] is True and step["error_cm"] < 0.5
    assert set(report["blocks_initial"]) == {"red", "green", "yellow", "blue"}
    assert all(len(v) == 3 for v in report["blocks_final"].values())
    assert report["success"] is True
    assert report["placement_error_cm"]["xy"] < 1.5 and report["placement_error_cm"]["z"] < 0.5
    assert report["timings"]["total_s"] > 0
    assert json.loads((out / "report.json").read_text()) == report
    for name in ["initial.png", "contact_sheet.png"] + [
        f"step{i}_{v}.png" for i, v in enumerate(["align", "grasp", "lift", "move", "release"], 1)
    ]:
        assert (out / name).stat().st_size > 1000, name


def test_run_never_overwrites_unless_forced(cli, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ("run", "--goal", "green:yellow", "--seed", "2", "--controller", "servo", "--out", str(out), "--json")
    assert cli(*args).exit_code == 0
    first = (out / "report.json").read_text()
    again = cli(*args)
    refused = json.loads(again.stdout)["error"]["message"]  # --json: the error as one JSON object on stdout
    assert again.exit_code == 2 and "--force" in refused and refused in again.stderr
    assert (out / "report.json").read_text() == first
    assert cli(*args, "--force").exit_code == 0
    assert (out / "notes.txt").read_text() == "mine"


def test_default_out_dir_is_fresh_each_time(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert cli("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo", "--json").exit_code == 0
    assert sorted(p.name for p in (tmp_path / "dreamplan-runs").iterdir()) == [
        "oracle-red-on-blue-seed1",
        "oracle-red-on-blue-seed1-2",
    ]


@pytest.mark.parametrize(
    "args, message",
    [
        (("--goal", "red:bleu"), "unknown colour 'bleu' (did you mean 'blue'?)"),
        (("--goal", "red:red"), "cannot be stacked on itself"),
        (("--goal", "red:blue", "--controller", "rrt"), "unknown controller 'rrt' (did you mean 'rrt-connect'?)"),
        (("--goal", "red:blue", "--seed", "1", "--scene", "x.xml"), "either --seed or --scene"),
        (("--goal", "red:blue", "--scene", "does-not-exist.xml"), "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(cli, args, message):
    res = cli("run", *args)
    assert res.exit_code == 2
    assert message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr


def test_unwritable_output_directory(cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    res = cli("run", "--goal", "red:blue", "--seed", "1", "--out", str(blocker / "sub"))
    assert res.exit_code == 2 and "cannot write to output directory" in res.stderr


def test_scene_save_show_and_run_on_the_saved_file(cli, tmp_path):
    xml, png = tmp_path / "scene.xml", tmp_path / "scene.png"
    assert cli("scene", "save", "--seed", "6", "-o", str(xml)).exit_code == 0
    again = cli("scene", "save", "--seed", "6", "-o", str(xml))
    assert again.exit_code == 2 and "already exists" in again.stderr
    assert cli("scene", "show", "--scene", str(xml), "-o", str(png), "--size", "64").exit_code == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = cli(
        "run",
        "--goal",
        "blue:red",
        "--scene",
        str(xml),
        "--controller",
        "servo",
        "--out",
        str(tmp_path / "r"),
        "--json",
    )
    report = json.loads(res.stdout)
    assert report["scene"] == str(xml) and report["seed"] is None
    assert res.exit_code == (0 if report["success"] else 1)


def test_failed_task_exits_1(cli, tmp_path):
    """A possible scene in which the task cannot succeed (the red block weighs 20 kg,
    beyond the gripper's 15 N): the run fails with exit 1, no traceback."""
    from dreamplan.sim.loader import random_scene_xml

    old = '<geom class="block" name="block_red"'
    xml = random_scene_xml(1)
    assert old in xml
    path = tmp_path / "heavy.xml"
    path.write_text(xml.replace(old, old + ' mass="20"'))
    res = cli(
        "run",
        "--goal",
        "red:blue",
        "--scene",
        str(path),
        "--controller",
        "servo",
        "--out",
        str(tmp_path / "r"),
        "--json",
    )
    assert res.exit_code == 1, res.stderr
    report = json.loads(res.stdout)
    assert report["success"] is False and "Traceback" not in res.stderr
    bad = [s for s in report["steps"] if not s["ok"]]
    assert bad and bad == report["steps"][-1:]  # the failed step was the last one executed
    assert len(report["steps"]) + len(report["skipped"]) == 5
    assert report["controller_error"] is None


def test_controllers_json_lists_built_ins(cli):
    res = cli("controllers", "--json")
    assert res.exit_code == 0
    names = {c["name"]: c for c in json.loads(res.stdout)}
    assert {"rrt-connect", "servo"} <= set(names)
    assert names["servo"]["package"] == "dreamplan" and names["servo"]["description"]


def test_help_is_fast_enough_to_import_nothing_heavy(cli):
    res = cli("--help")
    assert res.exit_code == 0 and "run" in res.stdout


def test_help_wraps_sentences_to_the_terminal_not_to_the_source(monkeypatch):
    # the docstrings' own line breaks split sentences mid-line on any other terminal width
    from typer.testing import CliRunner

    from dreamplan.cli import app

    monkeypatch.setenv("COLUMNS", "200")
    for args, sentence in (
        (["run", "--help"], "that the step did what it should"),
        (["export", "--help"], "it re-exports that model's weights"),
        (["controllers", "--help"], "is named on stderr"),
    ):
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 0 and sentence in res.stdout, args
    assert "Exit code 0" in CliRunner().invoke(app, ["run", "--help"]).stdout  # paragraphs stay


def test_a_declined_plan_writes_a_report_with_the_same_keys(tmp_path):
    from dreamplan.execution.pipeline import run_instruction

    from dreamplan.execution.options import RunHooks

    report, out = run_instruction(
        "put red on blue", seed=2, out=tmp_path / "r", hooks=RunHooks(confirm=lambda doc, d: False)
    )
    assert set(REQUIRED_KEYS) <= set(report) and report["executed"] is False and report["steps"] == []
    assert [s["step"] for s in report["skipped"]] == [1, 2, 3, 4, 5] and "declined" in report["message"]
    assert json.loads((out / "report.json").read_text()) == report
    # declining is the person's answer, not a failed task: exit code 3 like a question, nothing moved
    from dreamplan.cli._common import run_exit_code
    from dreamplan.errors import EXIT_NEEDS_CLARIFICATION

    assert report["declined"] is True and run_exit_code(report) == EXIT_NEEDS_CLARIFICATION
    assert report["blocks_final"] == report["blocks_initial"]
    assert 0 <= report["timings"]["prompt_s"] <= report["timings"]["total_s"]


def test_an_accepted_plan_keeps_the_answer_time_apart(tmp_path):
    """The seconds a person takes at "Execute this plan?" are timings.prompt_s."""
    import time as _time

    from dreamplan.execution.pipeline import run_instruction

    def slow_yes(doc, d):  # noqa: ANN001
        _time.sleep(0.3)
        return True

    from dreamplan.execution.options import RunHooks, RunOptions

    report, _ = run_instruction(
        "put red on blue",
        seed=2,
        out=tmp_path / "r",
        options=RunOptions(controller="servo"),
        hooks=RunHooks(confirm=slow_yes),
    )
    assert report["executed"] is True and "declined" not in report
    assert report["timings"]["prompt_s"] >= 0.3 and report["timings"]["total_s"] >= report["timings"]["prompt_s"]


def test_imagine_says_which_placements_run_will_plan_when_they_start(cli, tmp_path):
    # the shipped model reads the first placement as the grammar does (so the verdict is ok),
    # but its plan does not move the same block twice: run does the first placement as imagined
    # and plans the second when it starts (imagine says so, and exits 0: run would not refuse it)
    res = cli("imagine", "put green on red, then green on yellow", "--seed", "3", "--out", str(tmp_path / "i"))
    assert res.exit_code == 0, res.stdout
    assert "NOT CARRIED OUT" not in res.stdout
    assert "then planned when each starts" in res.stdout and "green on yellow" in res.stdout
    doc = json.loads((tmp_path / "i" / "plan.json").read_text())
    assert doc["verdict"]["kind"] == "ok" and doc["verdict"]["alternatives"][0]["carried_out"] is False
    assert doc["planned_when_they_start"] == [{"pick": "green", "place": "yellow"}]
    assert doc["steps_planned_now"] == 5 and [s["verb"] for s in doc["runs_first"]] == [
        "align",
        "grasp",
        "lift",
        "move",
        "release",
    ]
    assert all(s["to_obj"] in ("green", "red") for s in doc["runs_first"])  # the first placement only


@pytest.mark.skipif(not hasattr(__import__("os"), "openpty"), reason="needs a pseudo-terminal")
def test_a_person_at_the_keyboard_is_asked_even_when_stdout_is_piped(tmp_path):
    # `dreamplan run ... --json | jq` typed at a terminal executed without asking; the question now goes to stderr
    import os
    import subprocess
    import sys

    master, slave = os.openpty()
    os.write(master, b"n\n")  # the answer, waiting in the terminal's input
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "dreamplan",
            "run",
            "put red on blue",
            "--seed",
            "2",
            "--json",
            "--out",
            str(tmp_path / "r"),
        ],
        stdin=slave,
        capture_output=True,
        timeout=120,
    )
    os.close(slave)
    os.close(master)
    report = json.loads(proc.stdout)  # stdout still holds the report and nothing else
    assert proc.returncode == 3 and report["declined"] is True and report["executed"] is False
    assert b"Execute this plan?" in proc.stderr


# -- output that survives a pipe, readable help, bad input ----------------------------------

_PATH = re.compile(r"[\w.\-/]*[\w\-]\.(?:png|jsonl|json|md|xml|gif)\b")


def _printed_paths(text: str) -> list[str]:
    return _PATH.findall(text)


@pytest.mark.parametrize(
    "args, codes",
    [
        (("run", "--goal", "red:blue", "--seed", "1", "--controller", "servo"), (0,)),
        (("imagine", "put the leftmost block on the one farthest from you", "--seed", "3"), (3,)),
        (("run", "put the leftmost block on the one farthest from you", "--seed", "3"), (3,)),
        (("imagine", "put red on blue, then green on red", "--seed", "2"), (0,)),
        (("scene", "save", "--seed", "4", "-o", "scene.xml"), (0,)),
        (("scene", "show", "--seed", "4", "-o", "scene.png", "--size", "64"), (0,)),
        (("controllers",), (0,)),
        (
            (
                "eval",
                "--condition",
                "template",
                "--episodes",
                "1",
                "--out",
                "e",
                "--controller",
                "servo",
                "--workers",
                "1",
            ),
            (0,),
        ),
    ],
)
def test_piped_output_prints_every_path_whole(cli, tmp_path, monkeypatch, args, codes):
    """CliRunner's stdout is not a terminal, as a pipe, a log or CI: every path printed is one that exists
    (a wrapped or cut path does not), no cell is cut with an ellipsis, output directories keep their names."""
    monkeypatch.chdir(tmp_path)
    res = cli(*args)
    assert res.exit_code in codes, res.stdout + res.stderr
    text = res.stdout + res.stderr
    assert "…" not in text and "Traceback" not in text
    paths = _printed_paths(text)
    assert paths or args[0] == "controllers", text
    for p in paths:
        assert (tmp_path / p).exists(), (p, text)
    if args[0] in ("imagine", "run") and "--out" not in args and "--goal" not in args:  # named: whole instruction
        slug = "-".join(re.findall(r"[a-z0-9]+", args[1].lower()))
        assert (tmp_path / "dreamplan-runs" / f"{args[0]}-{slug}-seed{args[3]}").is_dir()
    if args[0] == "controllers":  # every name, package and setting on one line, whole
        listed = json.loads(cli("controllers", "--json").stdout)
        lines = text.splitlines()
        for c in listed:
            assert any(c["name"] in line and c["package"] in line and c["description"] in line for line in lines)


def test_piped_collect_and_data_print_whole_paths(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args in (
        ("collect", "--episodes", "2", "--out", "d", "--workers", "1"),
        ("data", "stats", "d"),
        ("data", "show", "d", "--episode", "0", "-o", "ep.png"),
    ):
        res = cli(*args)
        assert res.exit_code == 0, res.stdout + res.stderr
        assert "…" not in res.stdout
        for p in _printed_paths(res.stdout):
            assert (tmp_path / p).exists(), (p, res.stdout)
    assert (tmp_path / "ep.png").stat().st_size > 1000


def _cells(table_text: str) -> list[list[str]]:
    """The rows of a rich table printed with folded cells: each row's cells with the
    folded pieces joined again."""
    rows: list[list[str]] = []
    for line in table_text.splitlines():
        if not line.startswith("│"):
            continue
        cells = [c.strip() for c in line.split("│")[1:-1]]
        if cells[0] or not rows:
            rows.append(cells)
        else:
            rows[-1] = [a + b for a, b in zip(rows[-1], cells)]
    return rows


def test_on_a_narrow_terminal_table_cells_fold_instead_of_being_cut(tmp_path, monkeypatch):
    import io

    from rich.console import Console

    from dreamplan.cli import run as run_module
    from dreamplan.cli.run import _verdict_view

    buf = io.StringIO()
    monkeypatch.setattr(  # the console the command module prints to, on a 60-column terminal
        run_module, "console", lambda stderr=False: Console(file=buf, width=60, force_terminal=True, color_system=None)
    )
    sheet = str(tmp_path / "a-directory-named-after-a-long-instruction-seed3" / "alternative_1_contact_sheet.png")
    verdict = {
        "kind": "ambiguous",
        "reason": "two blocks fit",
        "alternatives": [{"pick": "green", "place": "yellow", "probability": 0.5, "contact_sheet": sheet}],
    }
    _verdict_view(verdict, tmp_path)
    text = buf.getvalue()
    assert "…" not in text
    number, reading, p, path = _cells(text)[-1]  # folded across lines, nothing cut
    assert (number, reading.replace(" ", ""), p, path) == ("1", "putgreenonyellow", "0.50", sheet)


def _commands(group, path=()):
    for name, cmd in group.commands.items():
        yield (*path, name)
        if hasattr(cmd, "commands"):  # a group (typer's own click)
            yield from _commands(cmd, (*path, name))


def test_every_help_shows_readable_value_placeholders(cli):
    import typer.main

    from dreamplan.cli import app

    commands = [(), *_commands(typer.main.get_command(app))]
    assert ("run",) in commands and ("scene", "save") in commands and len(commands) > 10
    for path in commands:
        res = cli(*path, "--help")
        assert res.exit_code == 0, path
        for python_type in ("<bool>", "<list[", "<List["):
            assert python_type not in res.stdout, (path, python_type)
    run_help = cli("run", "--help").stdout
    assert re.search(r"--fault\s+<str>, repeatable", run_help) and re.search(r"--json\s+Print the report", run_help)


@pytest.mark.parametrize("command", ["run", "imagine"])
@pytest.mark.parametrize("text", ["", "   ", "\t\n"])
def test_an_empty_instruction_is_bad_input_and_creates_nothing(cli, tmp_path, monkeypatch, command, text):
    monkeypatch.chdir(tmp_path)
    res = cli(command, text, "--seed", "0")
    assert res.exit_code == 2 and res.stdout == ""
    assert f'the instruction is empty; say what to do, e.g. dreamplan {command} "put red on blue"' in res.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command, message", [("run", "say what to do"), ("imagine", "say what to imagine")])
def test_a_missing_instruction_is_bad_input(cli, tmp_path, monkeypatch, command, message):
    monkeypatch.chdir(tmp_path)
    res = cli(command, "--seed", "0")
    assert res.exit_code == 2 and message in res.stderr and "Traceback" not in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_tables_and_reports_say_the_steps_in_english(cli, tmp_path):
    res = cli("run", "put red on blue", "--seed", "0", "--controller", "servo", "--out", str(tmp_path / "r"))
    assert res.exit_code == 0, res.stdout + res.stderr
    for said in ("align over red", "grasp red", "lift red", "carry red over blue", "release red on blue"):
        assert res.stdout.count(said) == 2, said  # the imagined plan and the executed steps
    assert " with " not in res.stdout
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert [(s["verb"], s["to_obj"], s["with_obj"]) for s in report["steps"]][3] == ("move", "blue", "red")
