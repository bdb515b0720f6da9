"""The README cannot drift from the tool: its set-up commands are the ones CI runs, every
command and snippet it shows is run here and prints what the README says, its results
table is docs/results.md's, and the files it names are those docs/outputs.md lists."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from example_plugin import install_example_plugin

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_ci_runs_the_readme_test_command():
    readme = README.splitlines()
    ci = [
        line
        for line in (ROOT / ".ci" / "run").read_text().splitlines()
        if line and not line.startswith(("#", "set ", "cd "))
    ]
    assert len(ci) == 1
    first_block = readme[readme.index("```bash") + 1 : readme.index("```bash") + 3]
    assert first_block[1] == ci[0]
    assert "pytest" in ci[0]
    assert "dreamplan run" in first_block[0]
    assert readme[2] == "```bash"  # the set-up commands are the README's first lines


def _fenced(text: str) -> list[tuple[str, list[str]]]:
    """The README's fenced blocks, in order: (language, lines)."""
    return [(m.group(1), m.group(2).splitlines()) for m in re.finditer(r"```(\w*)\n(.*?)```", text, re.S)]


def _examples() -> list[tuple[str, list[str], list[str]]]:
    """("shell", commands, expected output) per ```text block of `$ ` commands, and
    ("python", code, expected output) per ```python block followed by a ```text block
    that shows its output."""
    blocks, out = _fenced(README), []
    for i, (lang, lines) in enumerate(blocks):
        if lang == "text" and lines and lines[0].startswith("$ "):
            out.append(("shell", lines, []))
        elif (
            lang == "python"
            and i + 1 < len(blocks)
            and blocks[i + 1][0] == "text"
            and not blocks[i + 1][1][0].startswith("$ ")
        ):
            out.append(("python", lines, blocks[i + 1][1]))
    return out


def _normalised(line: str) -> str:
    """A line with the wall time a run took (``; 4.39 s`` at the end) left out."""
    return re.sub(r"; \d+\.\d+ s$", "; <wall time> s", line.rstrip())


def _shows(expected: list[str], actual: str) -> None:
    """Every expected line is printed, in order; lines not separated by ``...`` are
    printed one after the other."""
    got = [_normalised(x) for x in actual.splitlines()]
    pos, glued = 0, False
    for line in expected:
        if line.strip() == "...":
            glued = False
            continue
        want = _normalised(line)
        if glued:
            assert pos < len(got) and got[pos] == want, f"expected {want!r} next, got {got[pos : pos + 1]}\n{actual}"
            pos += 1
        else:
            assert want in got[pos:], f"{want!r} not printed (after line {pos}):\n{actual}"
            pos = got.index(want, pos) + 1
        glued = True


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
    """A fresh directory to run the README in, and the environment to run it with."""
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return tmp_path_factory.mktemp("readme"), env


def _install_example_plugin(cwd: Path, env: dict) -> None:
    """`pip install ./examples/controller_plugin`, offline, into a directory of the sandbox."""
    (cwd / "plugin-src").mkdir()
    target = install_example_plugin(cwd / "site", cwd / "plugin-src")
    env["PYTHONPATH"] = str(target) + os.pathsep + env.get("PYTHONPATH", "")


def _run(line: str, cwd: Path, env: dict) -> str:
    args = shlex.split(line)
    if args[:2] == ["pip", "install"]:
        if args[2] == "./examples/controller_plugin":
            _install_example_plugin(cwd, env)
        else:  # an extra: its packages are installed in the test environment already
            assert args[2:] == ["-e", ".[gym]"], line
            pytest.importorskip("gymnasium")
        return ""
    assert args[0] == "dreamplan", line
    res = subprocess.run(
        [sys.executable, "-m", "dreamplan", *args[1:]], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode in (0, 3), (line, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    return res.stdout


@pytest.mark.parametrize("kind, lines, shown", _examples(), ids=lambda v: v if isinstance(v, str) else None)
def test_every_readme_example_prints_what_the_readme_shows(sandbox, kind, lines, shown):
    cwd, env = sandbox
    if kind == "python":
        if "dreamplan.envs" in "\n".join(lines):
            pytest.importorskip("gymnasium")
        res = subprocess.run(
            [sys.executable, "-c", "\n".join(lines)], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
        )
        assert res.returncode == 0, res.stderr
        _shows(shown, res.stdout)
        return
    commands = [i for i, line in enumerate(lines) if line.startswith("$ ")]
    for k, i in enumerate(commands):
        expected = lines[i + 1 : commands[k + 1] if k + 1 < len(commands) else len(lines)]
        out = _run(lines[i][2:], cwd, env)
        _shows(expected, out)


def test_the_readme_examples_cover_the_first_run_and_the_five_next_steps():
    said = "\n".join("\n".join(lines) for _, lines, _ in _examples())
    for what in (
        '$ dreamplan run "put red on blue"',
        "$ dreamplan imagine",
        "build a tower",
        "--scene scene.xml",
        "--controller joint-interp",
        "make_token_env",
        'dreamplan.run("put red on blue, then green on red", seed=2)',
    ):
        assert what in said, what


def test_the_readme_results_table_is_docs_results():
    results = (ROOT / "docs" / "results.md").read_text()
    section = README[README.index("## Results") :]
    rows = re.findall(r"^\| `([\w-]+)`: [^|]+\| ([\d.]+) % \| ([\d.]+) % \|$", section, re.M)
    assert [r[0] for r in rows] == ["oracle", "gt-action", "template", "natural"]
    for condition, ours, published in rows:
        measured = re.search(rf"^\| {condition} \| ours \([^)]*\) \|(?: [\d.]+ \|){{5}} ([\d.]+) \(", results, re.M)
        paper = re.search(rf"^\| {condition} \| published \|(?: [\d.]+ \|){{5}} ([\d.]+) \|", results, re.M)
        assert measured and paper, condition
        assert (ours, published) == (measured.group(1), paper.group(1)), condition


def test_the_files_the_readme_names_are_the_ones_docs_outputs_lists():
    outputs = (ROOT / "docs" / "outputs.md").read_text()
    listed = set(re.findall(r"^\| `([^`]+)` \|", outputs, re.M))
    section = README[README.index("## What a run writes") : README.index("## Next steps")]
    named = set(re.findall(r"`([\w]+\.(?:png|json|gif))`", section))
    assert named and named <= listed, named - listed
    assert "A run writes 25 files" in section and "25 in all" in outputs


def test_every_command_the_readme_names_in_passing_exists_with_its_options(cli):
    """Inline mentions (`dreamplan scene save --seed N --arrangement stacked ...`) name real commands and
    options: each is looked up in that command's --help."""
    spans = [" ".join(s.split()) for s in re.findall(r"`(dreamplan [^`]+)`", README)]
    assert any("--arrangement stacked" in s for s in spans)
    for span in spans:
        words = shlex.split(span)[1:]
        path = []
        for w in words:
            if w.startswith("-") or not re.fullmatch(r"[a-z]+", w):
                break
            path.append(w)
        if path == [] and words[0] == "COMMAND":
            continue
        res = cli(*path, "--help")
        assert res.exit_code == 0, span
        for option in (w.split("=")[0] for w in words if w.startswith("--")):
            assert re.search(rf"{re.escape(option)}\b", res.stdout), (span, option)
