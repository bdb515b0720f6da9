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

``--phases`` prints instead where a process's CPU time goes: the median over
``--repeats`` processes of the CPU time (``time.process_time``) spent inside each
function of :data:`PHASES` (nested calls counted once). To time another tree, run from
a directory outside both (the children put their working directory first on the path):
``cd /tmp && PYTHONPATH=OTHER_TREE python TREE/benchmarks/cold_start.py --phases``::

    python benchmarks/cold_start.py --phases --repeats 5

``--floor`` prints the time of processes that only import the libraries a command
needs (numpy, MuJoCo, onnxruntime, typer, lark, PIL): what no change to dreamplan can
take away::

    python benchmarks/cold_start.py --floor --repeats 10

``--renders`` prints the CPU time of the renders a ``run`` process makes, each
measured in a fresh process (the first observation, which makes the OpenGL context,
the 192 and 256 px views, 15 further observations)::

    python benchmarks/cold_start.py --renders --repeats 5
"""

from __future__ import annotations

import argparse
import os
import resource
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


#: the functions ``--phases`` times in a whole process (module:qualified name)
PHASES = (
    "dreamplan.planner.planner:Planner.load",
    "dreamplan.planner.model_dir:verify_files",
    "dreamplan.sim.loader:load_scene",
    "dreamplan.sim.simulator:Sim.observe",
    "dreamplan.sim.camera:render_rgb",
    "dreamplan.planner.verdict:decide",
    "dreamplan.language.meaning:read",
    "dreamplan.perception.familiarity:scene_problems_for",
    "dreamplan.planner.planner:Planner.imagine",
    "dreamplan.perception.blocks:locate_blocks",
    "dreamplan.execution.pipeline:write_imagined",
    "dreamplan.pictures.images:save_png",
    "dreamplan.pictures.overlay:prospection_sheet",
    "dreamplan.execution.episode:execute_plan",
)

#: run in the child of ``--phases``: wraps every function of PHASES, runs the command, prints JSON on stderr
_PHASES_CHILD = r"""
import atexit, importlib, json, runpy, sys, time
names = sys.argv[1].split(","); sys.argv = ["dreamplan", *sys.argv[2:]]
t0 = time.process_time(); spent = dict.fromkeys(names, 0.0); depth = dict.fromkeys(names, 0)
def wrap(name, f):
    def timed(*a, **k):
        depth[name] += 1; t = time.process_time()
        try:
            return f(*a, **k)
        finally:
            depth[name] -= 1
            if not depth[name]:
                spent[name] += time.process_time() - t
    return timed
atexit.register(lambda: print("PHASES" + json.dumps({"process": time.process_time() - t0, **spent}), file=sys.stderr))
import dreamplan.cli
spent["import dreamplan.cli"] = time.process_time() - t0
for name in names:
    mod, qual = name.split(":"); obj = importlib.import_module(mod); *owner, attr = qual.split(".")
    for o in owner: obj = getattr(obj, o)
    raw = obj.__dict__[attr]; f = raw.__func__ if isinstance(raw, (classmethod, staticmethod)) else raw
    w = wrap(name, f); setattr(obj, attr, type(raw)(w) if isinstance(raw, (classmethod, staticmethod)) else w)
    if not owner:  # names imported elsewhere with from-imports
        for m in list(sys.modules.values()):
            if getattr(m, attr, None) is f: setattr(m, attr, w)
try:
    runpy.run_module("dreamplan", run_name="__main__")
except SystemExit:
    pass
"""


#: run in the child of ``--renders``: the renders of a ``run`` process in a fresh process, CPU s as JSON on stdout
_RENDERS_CHILD = r"""
import json, time
t0 = time.process_time()
from dreamplan.sim.loader import load_scene
from dreamplan.sim.camera import render_rgb
sim = load_scene(seed=3); t = [time.process_time()]
sim.observe(); t.append(time.process_time())
render_rgb(sim, 192); render_rgb(sim, 256); t.append(time.process_time())
for _ in range(15): sim.observe()
t.append(time.process_time())
print(json.dumps({"first observation": t[1] - t[0], "views of 192 and 256 px": t[2] - t[1],
                  "15 further observations": t[3] - t[2], "all renders": t[3] - t[0]}))
"""


def _renders(env: dict[str, str], repeats: int) -> None:
    """Print the median CPU time [ms] of the renders a ``run`` process makes (its first
    observation, the 192-px view and the 256-px film frame, 15 further observations:
    what ``run "put red on blue" --seed 3`` renders) over ``repeats`` fresh processes."""
    import json

    runs = [
        json.loads(
            subprocess.run(
                [sys.executable, "-c", _RENDERS_CHILD], capture_output=True, env=env, text=True, check=True
            ).stdout
        )
        for _ in range(repeats + 1)
    ][1:]  # the first writes bytecode: not counted
    print(f"renders of seed 3 in a fresh process: CPU ms, median of {repeats} processes")
    for name in runs[0]:
        print(f"  {name:55s} {1000 * statistics.median(r[name] for r in runs):8.1f}")


def _phases(args: list[str], out: Path, env: dict[str, str], repeats: int) -> None:
    """Print the median CPU time [ms] of each of :data:`PHASES` over ``repeats`` processes."""
    import json

    runs = []
    for k in range(repeats + 1):  # the first writes bytecode and the graph cache: not counted
        cmd = [sys.executable, "-c", _PHASES_CHILD, ",".join(PHASES), *args, "--out", str(out)]
        res = subprocess.run(
            [*cmd, *([] if k == 0 else ["--force"])],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=env,
            text=True,
        )
        line = next((x for x in res.stderr.splitlines() if x.startswith("PHASES")), None)
        if line is None:
            raise SystemExit(f"{' '.join(cmd)} printed no phases: {res.stderr.strip()[-400:]}")
        if k:
            runs.append(json.loads(line[len("PHASES") :]))
    print(f"dreamplan {' '.join(repr(x) if ' ' in x else x for x in args)}: CPU ms, median of {repeats} processes")
    for name in runs[0]:
        print(f"  {name:55s} {1000 * statistics.median(r[name] for r in runs):8.1f}")


def _timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall time, CPU time: user + system of the process and its children) [s] of one
    process running ``cmd``; a process that fails stops the benchmark, naming it."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {res.returncode}: {res.stderr.strip()[-400:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _once(args: list[str], out: Path, env: dict[str, str], first: bool) -> tuple[float, float]:
    """:func:`_timed` of one ``dreamplan`` process (``--force`` after the first)."""
    return _timed([sys.executable, "-m", "dreamplan", *args, "--out", str(out), *([] if first else ["--force"])], env)


#: the third-party libraries a run or imagine process imports, whatever dreamplan does
FLOOR_IMPORTS = "numpy, mujoco, onnxruntime, typer, lark, PIL.Image"


def _floor(env: dict[str, str], repeats: int) -> None:
    """Median wall and CPU time of ``repeats`` processes that only import
    :data:`FLOOR_IMPORTS` (with OpenBLAS on one thread, as the command line sets it): the
    part of a cold start no change to dreamplan can take away."""
    env = {**env, "OPENBLAS_NUM_THREADS": env.get("OPENBLAS_NUM_THREADS", "1")}
    cmd = [sys.executable, "-c", f"import {FLOOR_IMPORTS}"]
    _timed(cmd, env)  # bytecode, not counted
    walls, cpus = zip(*(_timed(cmd, env) for _ in range(repeats)))
    print(
        f"import {FLOOR_IMPORTS}: median {statistics.median(walls):.3f} s wall (min {min(walls):.3f}); "
        f"CPU {statistics.median(cpus):.3f} s (median)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="processes per command (default 5)")
    ap.add_argument("--commands", default="imagine,run", help="comma-separated: imagine, run")
    ap.add_argument("--cold-cache", action="store_true", help="empty the graph cache before every process")
    ap.add_argument("--no-bytecode", action="store_true", help="keep PYTHONDONTWRITEBYTECODE if it is set")
    ap.add_argument("--phases", action="store_true", help="print the CPU time of each phase of PHASES instead")
    ap.add_argument("--renders", action="store_true", help="print the CPU time of a run's renders instead")
    ap.add_argument(
        "--floor", action="store_true", help="print the wall and CPU time of importing the libraries alone instead"
    )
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
        if a.renders:
            _renders(env, a.repeats)
            return
        if a.floor:
            _floor(env, a.repeats)
            return
        for name in names:
            out = tmp / name
            if a.phases:
                _phases(COMMANDS[name], out, env, a.repeats)
                continue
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
