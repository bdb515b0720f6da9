"""Loading the shipped model and planning writes nothing in the user's home but
dreamplan's own graph cache (onnxruntime's telemetry would write a device id and an
event store under ~/.cache/Microsoft: dreamplan opts out before onnxruntime starts)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def test_planning_writes_nothing_in_home_but_dreamplans_cache(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("ORT_DISABLE_TELEMETRY", "XDG_CACHE_HOME", "DREAMPLAN_CACHE_DIR")
    }
    env["HOME"] = str(home)
    code = (
        "from dreamplan.planner.planner import Planner; from dreamplan.sim.loader import load_scene; "
        "p = Planner.load(); print(len(p.imagine(load_scene(seed=3).observe(p.size), 'put red on blue').steps))"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "5"
    written = sorted(str(p.relative_to(home)) for p in home.rglob("*") if p.is_file())
    assert written and all(Path(w).parts[:2] == (".cache", "dreamplan") for w in written), written
