"""The ``ray`` backend of collect and eval: the same files as ``local``, a dying worker
retried without losing or repeating an episode, resume after a kill, one-line errors.

Ray is in the ``test`` extra, so these tests run wherever the suite runs. They share
one local Ray (2 CPUs) started once for the module: Ray's start-up costs seconds.
"""

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import ray

from dreamplan.backends.ray_cluster import EXIT_ONCE_ENV
from dreamplan.execution.collect import CollectConfig, collect
from dreamplan.data.shards import Dataset, decode_shard

SMALL = dict(episodes=6, shard_size=2, seed=100)
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray with 2 CPUs; the ray backend uses it rather than starting its own."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def local_ref(tmp_path_factory):
    """SMALL collected by the local backend (one process: the same bytes as any worker count)."""
    out = tmp_path_factory.mktemp("local") / "d"
    collect(CollectConfig(**SMALL), out, workers=1)
    return out


def _files(root: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(root.iterdir()) if p.name != "manifest.json"}


def _manifest(root: Path, *run_fields: str) -> dict:
    """The manifest without the last run's wall time (and ``run_fields``), with the
    output directory in its command as ``OUT``."""
    man = json.loads((root / "manifest.json").read_text())
    for k in ("collect_wall_s_last_run", *run_fields):
        man.pop(k)
    man["command"] = man["command"].replace(str(root), "OUT")
    return man


def test_ray_collect_writes_the_local_bytes_although_a_worker_dies(ray_cluster, local_ref, tmp_path, monkeypatch):
    marker = tmp_path / "died-once"
    monkeypatch.setenv(EXIT_ONCE_ENV, f"3:{marker}")  # episode 3's first attempt: its worker exits abruptly
    out = tmp_path / "d"
    man = collect(CollectConfig(**SMALL), out, workers=2, backend="ray")
    assert marker.exists()  # the worker really died ...
    assert man["complete"] and man["counts"]["episodes"] == 6  # ... and its episode was run again
    episodes = [m["index"] for f in sorted(out.glob("shard-*.npz")) for m in decode_shard(f, arrays=False)[0]]
    assert episodes == [0, 1, 2, 3, 4, 5]  # each episode exactly once, in order
    assert _files(out) == _files(local_ref)  # shards byte for byte
    assert _manifest(out) == _manifest(local_ref)  # nothing backend-specific in the manifest
    assert not list(out.glob(".*.tmp"))


def test_ray_collect_resumes_after_sigkill(ray_cluster, local_ref, tmp_path, cli):
    """The first run starts its own local Ray (num_cpus = --workers) and is killed with
    it after its first shard; the rerun continues on the module's Ray and ends with the local bytes."""
    out = tmp_path / "killed"
    args = [
        "collect",
        "--episodes",
        "6",
        "--shard-size",
        "2",
        "--seed",
        "100",
        "--workers",
        "2",
        "--out",
        str(out),
        "--backend",
        "ray",
        "--json",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "dreamplan", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        man = out / "manifest.json"
        if man.exists() and json.loads(man.read_text())["shards"]:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and the Ray it started, at once
    proc.wait()
    partial = json.loads((out / "manifest.json").read_text())
    assert 1 <= len(partial["shards"]) < 3 and not partial["complete"]
    res = cli(*args)
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["complete"] and summary["resumed_with_episodes"] >= 2
    assert _files(out) == _files(local_ref)
    assert _manifest(out, "resumed_with_episodes") == _manifest(local_ref, "resumed_with_episodes")
    Dataset(out)  # verifies every checksum


_TIMING = ("wall_s", "plan_latency_ms")


def _records(out: Path) -> dict[tuple, dict]:
    recs = {}
    for line in (out / "episodes.jsonl").read_text().splitlines():
        r = json.loads(line)
        for k in _TIMING:
            r.pop(k, None)
        if "gallery" in r:
            r["gallery"] = str(Path(r["gallery"]).relative_to(out))
        recs[(r["model"], r["condition"], r["seed"])] = r
    return recs


def test_ray_eval_records_equal_local(ray_cluster, tiny_model, tmp_path):
    pytest.importorskip("torch")  # the tiny model is trained in the test session
    from dreamplan.evaluation.runner import EvalConfig, run_eval

    # gt-action: the tiny model's actor runs the true subgoals and fails (its plans of template commands are
    # refused, as run refuses them): failure strips to compare
    cfg = EvalConfig(
        models=(str(tiny_model),), conditions=("oracle", "gt-action", "template"), episodes=2, controller="servo"
    )
    local = run_eval(cfg, tmp_path / "local", workers=1)
    remote = run_eval(cfg, tmp_path / "ray", workers=2, backend="ray")
    a, b = _records(tmp_path / "local"), _records(tmp_path / "ray")
    assert len(a) == 6 and a == b
    for key in local:  # aggregates too, apart from timing
        for k in ("median_wall_s", "plan_latency_ms_median"):
            local[key].pop(k, None)
            remote[key].pop(k, None)
    assert local == remote
    # failure strips drawn on a worker are written by the driver, where the record says
    assert any("gallery" in r for r in b.values())  # the tiny model's actor fails some
    for r in b.values():
        if "gallery" in r:
            assert (tmp_path / "ray" / r["gallery"]).read_bytes() == (tmp_path / "local" / r["gallery"]).read_bytes()


def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _refused(res, message: str) -> None:
    """Exit code 2 and one line on stderr that says ``message``; no traceback."""
    assert res.exit_code == 2, res.output
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "Traceback" not in res.output


def test_bad_backend_arguments_are_one_line_errors(cli, tmp_path, monkeypatch):
    port = _closed_port()
    out = tmp_path / "d"
    t0 = time.time()
    _refused(
        cli("collect", "--episodes", "2", "--out", str(out), "--backend", "ray", "--address", f"127.0.0.1:{port}"),
        f"cannot reach a Ray cluster at 127.0.0.1:{port}",
    )
    assert time.time() - t0 < 30  # Ray alone would keep trying for minutes
    _refused(
        cli(
            "eval",
            "--condition",
            "oracle",
            "--episodes",
            "1",
            "--out",
            str(tmp_path / "e"),
            "--backend",
            "ray",
            "--address",
            f"127.0.0.1:{port}",
        ),
        "cannot reach a Ray cluster",
    )
    _refused(
        cli("collect", "--episodes", "2", "--out", str(out), "--backend", "rya"),
        "unknown backend 'rya' (did you mean 'ray'?)",
    )
    _refused(
        cli("collect", "--episodes", "2", "--out", str(out), "--address", "10.0.0.1:6379"), "use it with --backend ray"
    )
    _refused(
        cli("collect", "--episodes", "2", "--out", str(out), "--backend", "ray", "--address", "nonsense"), "HOST:PORT"
    )
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    _refused(cli("collect", "--episodes", "2", "--out", str(out), "--backend", "ray"), "pip install 'dreamplan[ray]'")
    assert not out.exists()  # refused before anything was written


def test_local_backend_never_imports_ray(tmp_path):
    """The default path (collect and eval on local worker processes) runs without Ray."""
    code = f"""
import sys
from typer.testing import CliRunner
from dreamplan.cli import app
run = CliRunner().invoke
r = run(app, ["collect", "--episodes", "2", "--shard-size", "1", "--workers", "2", "--out", {str(tmp_path / "d")!r}])
assert r.exit_code == 0, r.output
r = run(app, ["eval", "--condition", "oracle", "--episodes", "2", "--workers", "2", "--controller", "servo",
              "--out", {str(tmp_path / "e")!r}, "--json"])
assert r.exit_code == 0, r.output
assert "ray" not in sys.modules, "ray was imported"
print("ok")
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
