"""The README's set-up commands are the ones CI runs."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text().splitlines()
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line and not line.startswith(("#", "set ", "cd "))]
    assert len(ci) == 1
    first_block = readme[readme.index("```bash") + 1: readme.index("```bash") + 3]
    assert first_block[1] == ci[0]
    assert "pytest" in ci[0]
    assert "dreamplan run" in first_block[0]
