"""Cold start: the wall time of whole ``dreamplan imagine`` and ``dreamplan run`` processes.

Each figure is the median (and min / max) of ``--repeats`` separate processes, the
command exactly as a user types it, with ``--json`` (stdout to /dev/null) and
``--out`` in a temporary directory (``--force`` after the first). One process of each
command runs first and is not counted: it writes Python's bytecode caches and
onnxruntime's optimised graphs (:mod:`dreamplan.planner.graph_cache`, here in a
temporary ``DREAMPLAN_CACHE_DIR``), as a user's first run does once. A wheel install
ships its bytecode compiled; ``PYTHONDONTWRITEBYTECODE`` is removed from the children's
environment so a clone behaves the same (``--no-bytecode`` keeps it, every module is
then compiled in every process). ``--cold-cache``: each process starts with an empty
graph cache. Each line also gives the median CPU time (user + system) of the
processes, which other work on the machine changes far less than the wall time.
Run on an idle machine::

    python benchmarks/cold_start.py --repeats 5
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = {
    "imagine": ["imagine", "put red on blue", "--seed", "3", "--json"],
    "run": ["run", "put red on blue", "--seed", "3", "--yes", "--json"],
}


def _once(args: list[str], out: Path, env: dict[str, str], first: bool) -> tuple[float, float]:
    """(wall time, CPU time: user + system of the process and its children) [s]."""
    import resource

    cmd = [sys.executable, "-m", "dreamplan", *args, "--out", str(out), *([] if first else ["--force"])]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {res.returncode}: {res.stderr.strip()[-400:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="processes per command (default 5)")
    ap.add_argument("--commands", default="imagine,run", help="comma-separated: imagine, run")
    ap.add_argument("--cold-cache", action="store_true", help="empty the graph cache before every process")
    ap.add_argument("--no-bytecode", action="store_true", help="keep PYTHONDONTWRITEBYTECODE if it is set")
    a = ap.parse_args()
    names = [c.strip() for c in a.commands.split(",") if c.strip()]
    unknown = [c for c in names if c not in COMMANDS]
    if unknown or a.repeats < 1:
        raise SystemExit(
            f"--commands takes {', '.join(COMMANDS)}; --repeats at least 1 (got {a.commands!r}, {a.repeats})"
        )
    tmp = Path(tempfile.mkdtemp(prefix="dreamplan-cold-"))
    env = dict(os.environ)
    if not a.no_bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    cache = tmp / "cache"
    env["DREAMPLAN_CACHE_DIR"] = str(cache)
    print(
        f"cold start, {a.repeats} processes per command, python {sys.version.split()[0]}, "
        f"{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}"
        + (", empty graph cache each time" if a.cold_cache else "")
    )
    try:
        for name in names:
            out = tmp / name
            _once(COMMANDS[name], out, env, first=True)  # bytecode and graph cache, not counted
            walls, cpus = [], []
            for _ in range(a.repeats):
                if a.cold_cache:
                    shutil.rmtree(cache, ignore_errors=True)
                wall, cpu = _once(COMMANDS[name], out, env, first=False)
                walls.append(wall)
                cpus.append(cpu)
            print(
                f"dreamplan {' '.join(repr(x) if ' ' in x else x for x in COMMANDS[name])}: "
                f"median {statistics.median(walls):.3f} s wall (min {min(walls):.3f}, max {max(walls):.3f}); "
                f"CPU {statistics.median(cpus):.3f} s (user + system, median)"
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
