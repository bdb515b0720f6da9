"""``dreamplan train --backend ray`` (issue 31): Ray Train's data-parallel processes
compute the local trainer's weights, and a training process killed mid-run is started
again from the last checkpoint without changing them."""

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("ray.train.torch")

from conftest import TINY_TRAIN  # noqa: E402


@pytest.mark.filterwarnings("ignore::DeprecationWarning:ray")  # Ray Data's own deprecations, on import
def test_two_ray_workers_with_one_killed_train_the_local_teams_weights(tiny_dataset, tiny_run, tmp_path, monkeypatch):
    from dreamplan.training.ray_train import TRAIN_EXIT_ONCE_ENV, train_on_ray
    from dreamplan.training.train import TrainConfig

    marker = tmp_path / "killed"
    # 4 steps an epoch: the process of rank 1 dies in the second epoch, after the first checkpoint
    monkeypatch.setenv(TRAIN_EXIT_ONCE_ENV, f"6:{marker}")
    out = tmp_path / "run"
    metrics = train_on_ray([tiny_dataset], out, TrainConfig(**TINY_TRAIN, workers=2))
    assert marker.exists()  # the kill happened, and the group was started again
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "checkpoint.pt",
        "log.jsonl",
        "metrics.json",
        "run.json",
    ]
    ours = torch.load(out / "checkpoint.pt", weights_only=True)
    local = torch.load(tiny_run / "checkpoint.pt", weights_only=True)  # the local trainer's 2 forked processes
    assert ours["epoch"] == local["epoch"] == 4
    assert all(torch.equal(ours["model"][k], local["model"][k]) for k in local["model"])
    assert metrics["test_frames"] > 0 and metrics["log"] == ours["log"]


@pytest.mark.parametrize(
    "args, message",
    [
        (("--address", "127.0.0.1:1"), "--address names a Ray cluster; use it with --backend ray"),
        (("--backend", "slurm"), "unknown backend 'slurm'"),
        (("--backend", "ray", "--threads", "2", "--workers", "1"), "a Ray training process runs one thread"),
    ],
)
def test_bad_backend_options_are_refused_in_one_line(cli, tiny_dataset, tmp_path, args, message):
    res = cli("train", "--data", str(tiny_dataset), "--out", str(tmp_path / "run"), *args)
    assert res.exit_code == 2, res.output
    assert message in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "run").exists()
