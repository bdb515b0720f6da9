"""Every benchmark a doc cites still runs: a tiny run of each, as its docstring shows it.

The figures a benchmark prints are measurements for docs/, never checked here; what
is checked is that the script runs to the end (exit 0) and prints its summary. A new
script in benchmarks/ needs an entry in TINY (and a doc that cites it).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"

#: benchmark -> its tiny arguments ({data}, {run}, {model}, {tmp}: the tiny dataset, run and model, a
#: temporary directory). Validation or development seeds only, as the benchmarks default to.
TINY: dict[str, list[str]] = {
    "anchoring.py": ["{tmp}/prospection.jsonl"],  # reads what validation_seeds.py --records wrote
    "cold_start.py": ["--repeats", "1", "--commands", "imagine"],
    "collect.py": ["--episodes", "2", "--workers", "1"],
    "edited_scenes.py": ["--seeds", "1-1", "--edits", "none"],
    "everyday.py": ["--seeds", "5"],
    "familiarity.py": ["--scenes", "1"],
    "generated_refusals.py": ["--scenes", "5"],
    "language_latency.py": ["--repeats", "1"],
    "load_frames.py": ["--data", "{data}"],
    "monitor.py": ["--episodes", "1", "--controller", "servo", "--faults", "none"],
    "oracle.py": ["--seeds", "1:2", "--controller", "servo"],
    "outside_looks.py": ["--scenes", "1", "--families", "table"],
    "perception.py": ["--scenes", "2"],
    "plan_latency.py": ["--repeats", "2", "--no-torch"],
    "plan_sizes.py": ["smaller", "--repeats", "2"],
    "prospection.py": ["--seeds", "1", "--repeats", "1"],
    "recovery.py": ["--episodes", "1", "--faults", "drop", "--controller", "servo"],
    "robots.py": ["--seeds", "0:1"],
    "same_model.py": [
        "--reference",
        "{model}",
        "--candidate",
        "{model}",
        "--episodes",
        "1",
        "--workers",
        "1",
        "--groups",
        "fault-slip",
        "--out",
        "{tmp}/same",
    ],
    "seen_order.py": ["--scenes", "1"],
    "stacked_composition.py": ["--scenes", "1", "--workers", "1", "--shipped-only"],
    "subgoal_rules.py": ["--run", "{run}", "--data", "{data}", "--split", "val"],
    "test_split.py": ["--data", "{data}", "--model", "{model}", "--threads", "1"],
    "towers.py": ["--condition", "sequence:2:template", "--episodes", "1", "--workers", "1", "--controller", "servo"],
    "train_step.py": ["--data", "{data}", "--steps", "1", "--rounds", "1", "--threads", "1", "--max-episodes", "4"],
    "validation_seeds.py": [
        "--scenes",
        "1",
        "--workers",
        "1",
        "--conditions",
        "prospection",
        "--records",
        "{tmp}/prospection.jsonl",
    ],
}
NEEDS_TORCH = {"load_frames.py", "plan_sizes.py", "same_model.py", "subgoal_rules.py", "test_split.py", "train_step.py"}
FIRST = ["validation_seeds.py"]  # anchoring.py reads its records


def _cited() -> set[str]:
    text = "\n".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    return set(re.findall(r"benchmarks/([A-Za-z0-9_]+\.py)", text))


def test_every_benchmark_is_cited_by_a_doc_and_has_a_tiny_run():
    scripts = {p.name for p in BENCH.glob("*.py")}
    assert scripts == set(TINY), "give each script in benchmarks/ a tiny run in TINY (and drop gone ones)"
    assert scripts <= _cited(), f"benchmarks no doc cites: {sorted(scripts - _cited())}"


@pytest.fixture(scope="module")
def shared_tmp(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bench")


@pytest.mark.parametrize("name", FIRST + sorted(set(TINY) - set(FIRST)))
def test_benchmark_runs_tiny(name, shared_tmp, request):
    fill = {"tmp": str(shared_tmp)}
    if name in NEEDS_TORCH:
        pytest.importorskip("torch")
        fill["data"] = str(request.getfixturevalue("tiny_dataset"))
        fill["run"] = str(request.getfixturevalue("tiny_run"))
        fill["model"] = str(request.getfixturevalue("tiny_model"))
    args = [a.format(**fill) for a in TINY[name]]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), str(ROOT / "plugins"), os.environ.get("PYTHONPATH")])),
    }
    res = subprocess.run(
        [sys.executable, str(BENCH / name), *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, f"{name} {' '.join(args)}:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    assert res.stdout.strip(), f"{name} printed nothing"
    assert "Traceback" not in res.stderr


def test_same_model_reads_back_only_results_of_the_same_model_and_command(tmp_path):
    """A finished group is read back, not rerun, only when it holds the same model's
    episodes of the same command: two model directories of one name never share results."""
    import importlib.util
    import json

    spec = importlib.util.spec_from_file_location("same_model", BENCH / "same_model.py")
    assert spec is not None and spec.loader is not None
    same_model = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(same_model)
    args = same_model.GROUPS["fault-slip"][0]
    results = {
        "config": {"models": [str(tmp_path / "a" / "dreamcell")], "recovery": True, "faults": ["slip"]},
        "aggregates": {"m:template": {"condition": "template", "episodes": 200, "successes": 200}},
    }
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "results.json").write_text(json.dumps(results))
    read = same_model._complete
    assert read(tmp_path / "out", str(tmp_path / "a" / "dreamcell"), args, 200) is not None
    assert read(tmp_path / "out", str(tmp_path / "b" / "dreamcell"), args, 200) is None  # another model, one name
    assert read(tmp_path / "out", str(tmp_path / "a" / "dreamcell"), args, 201) is None  # too few episodes
    drop = same_model.GROUPS["fault-drop"][0]
    assert read(tmp_path / "out", str(tmp_path / "a" / "dreamcell"), drop, 200) is None  # another fault
