"""Training, resume and export of a tiny DreamCell (torch needed: the train extra)."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import TINY_TRAIN  # noqa: E402

from dreamplan.errors import DreamplanError  # noqa: E402
from dreamplan.training.dreamcell import DreamCell, DreamCellConfig  # noqa: E402
from dreamplan.training.train import TrainConfig, load_run, train  # noqa: E402


def test_shapes_and_greedy_plan():
    m = DreamCell(DreamCellConfig(vocab_size=30)).eval()
    obs = torch.randn(3, 4, 96, 96)
    z = m.encoder(obs, obs, torch.randn(3, 8))
    assert z.shape == (3, 32, 24, 24)
    g = torch.zeros(3, 15)
    g[:, 0] = g[:, 5] = g[:, 14] = 1
    assert m.predictor(z, g).shape == z.shape
    assert m.decoder(z).shape == (3, 4, 48, 48)
    cam = torch.randn(3, 13)
    a = m.actor(z, g, cam=cam)
    assert a.shape == (3, 8)
    assert torch.allclose(a[:, 3:7].norm(dim=1), torch.ones(3), atol=1e-5)
    assert ((a[:, 7] > 0) & (a[:, 7] < 1)).all()
    assert m.decode_plan(z, torch.randint(1, 30, (3, 48)), cam=cam).shape == (3, 15, 3, 5)  # three placements
    with pytest.raises(ValueError, match="camera"):
        m.actor(z, g)  # a model that places blocks through the camera cannot guess it


def test_unproject_inverts_the_scene_cameras_projection():
    """Keypoint pixels + depth through the calibrated camera land on the world points
    the MuJoCo camera projected there, also for a moved camera with another fovy."""
    from dreamplan.sim.camera import CameraModel
    from dreamplan.training.dreamcell import unproject
    from dreamplan.training.frames import project_uv

    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0.3, 0.6, 5), rng.uniform(-0.2, 0.2, 5), rng.uniform(0.0, 0.2, 5)])
    a = np.radians(12)
    rot = np.array([[0.0, -np.sin(0.9), np.cos(0.9)], [1.0, 0.0, 0.0], [0.0, np.cos(0.9), np.sin(0.9)]])
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) @ rot
    cam = CameraModel(np.array([0.83, 0.04, 0.55]), rot, 44.0)
    px = cam.project(pts, 96)  # pixels (u, v) as the sim's camera model computes them
    uv = project_uv(pts[None], cam.vector()[None])[0]
    assert np.allclose((uv + 1) * 48, px, atol=1e-3)
    depth = -((pts - cam.position) @ cam.rotation)[:, 2]
    back = unproject(
        torch.from_numpy(uv)[None], torch.from_numpy(depth[:, None]).float()[None], torch.from_numpy(cam.vector())[None]
    )[0].numpy()
    assert np.abs(back - pts).max() < 1e-5


def test_training_writes_run_and_test_metrics(tiny_run):
    info = json.loads((tiny_run / "run.json").read_text())
    assert info["dataset"]["seeds"] == {"start": 100, "stop": 112}
    assert "red" in info["vocabulary"] and info["train_episodes"] == 8
    metrics = json.loads((tiny_run / "metrics.json").read_text())
    assert metrics["split"] == "test" and metrics["test_episodes"] == 2
    for key in ("subgoal_accuracy", "subgoal_accuracy_episode_start"):
        assert set(metrics[key]) >= {"templated", "natural"}
    assert metrics["subgoal_accuracy_episode_start"]["templated"]["n"][0] == 2 * 2  # 2 episodes x 2 commands
    assert [e["stage"] for e in metrics["log"]] == [1, 1, 2, 3]
    for key in ("actor_error_true_subgoals", "actor_error_true_subgoals_step_start"):
        assert set(metrics[key]) == {"align", "grasp", "lift", "move", "release"}
    # step-start frames: one per step and test episode
    assert all(v["n"] == 2 for v in metrics["actor_error_true_subgoals_step_start"].values())
    # where the run's time went: every phase timed, together the run's wall time
    phases = metrics["phases_s_this_run"]
    assert set(phases) == {
        "check_data",
        "read_frames",
        "stage1_steps",
        "validation",
        "latent_cache",
        "stage2_steps",
        "stage3_steps",
        "test_metrics",
        "other",
    }
    assert sum(phases.values()) == pytest.approx(metrics["train_wall_s_this_run"], abs=0.1 * len(phases))
    for stage in (1, 2, 3):  # each epoch's steps booked to its stage's steps, not to validation or elsewhere
        steps = sum(e["train_s"] for e in metrics["log"] if e["stage"] == stage)
        assert steps - 0.2 <= phases[f"stage{stage}_steps"] <= steps + 0.5


ONE_THREAD = {**TINY_TRAIN, "threads": 1}  #: bitwise reproducible (see docs/model.md, resuming)


@pytest.fixture(scope="module")
def tiny_run_one_thread(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run1") / "run"
    train(tiny_dataset, out, TrainConfig(**ONE_THREAD))
    return out


def _assert_same_weights(run_a, run_b) -> None:
    """The two runs' checkpoints hold bitwise the same weights."""
    a, _, _, _ = load_run(run_a)
    b, _, _, _ = load_run(run_b)
    for (name, p), q in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(p, q), f"{name}: max difference {float((p - q).abs().max()):.3g}"


class _Stop(Exception):
    pass


def _stop_after_first_epoch(ev: dict) -> None:
    if "epoch_done" in ev:
        raise _Stop


def _train_first_epoch_only(data, out, tc: TrainConfig) -> None:
    """A training interrupted right after its first epoch's checkpoint."""
    with pytest.raises(_Stop):
        train(data, out, tc, on_progress=_stop_after_first_epoch)


def test_interrupted_training_resumes_to_the_same_weights(tiny_dataset, tiny_run_one_thread, tmp_path):
    out = tmp_path / "resumed"
    _train_first_epoch_only(tiny_dataset, out, TrainConfig(**ONE_THREAD))
    assert len((out / "log.jsonl").read_text().splitlines()) == 1
    train(tiny_dataset, out, TrainConfig(**ONE_THREAD))
    _assert_same_weights(out, tiny_run_one_thread)


_KILL_AT = """
import json, os, signal, sys
from pathlib import Path
from dreamplan.training.train import TrainConfig, train
data, out, kill_at = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
seen = [0]
def progress(ev):
    seen[0] += 1
    if seen[0] == kill_at:
        os.kill(os.getpid(), signal.SIGKILL)
train(data, out, TrainConfig(**json.loads(sys.argv[4])), on_progress=progress)
raise SystemExit("not killed")
"""


def _epochs(run) -> list[dict]:
    """log.jsonl without the wall times."""
    return [
        {k: v for k, v in json.loads(line).items() if k != "train_s"}
        for line in (run / "log.jsonl").read_text().splitlines()
    ]


def test_training_killed_at_several_points_resumes_to_the_same_weights(tiny_dataset, tiny_run_one_thread, tmp_path):
    """SIGKILL (no clean-up at all) a tiny training five times, each time resuming the run
    the previous process left; the end is the uninterrupted run, bit for bit."""
    import signal
    import subprocess
    import sys

    out = tmp_path / "killed"
    steps = TINY_TRAIN["epoch_samples"] // TINY_TRAIN["batch"]  # progress events: steps, then "epoch_done"
    # mid-epoch 1 (no checkpoint yet); at epoch 1's end (checkpoint written); mid-stage 2
    # (resumed from epoch 2); mid-stage 3 (resumed from stage 2's only epoch); after the
    # last epoch, before the test metrics
    kill_points = [3, steps + 1, steps + 3, steps + 3, steps + 1]
    epochs_done = []
    for k in kill_points:
        proc = subprocess.run(
            [sys.executable, "-c", _KILL_AT, str(tiny_dataset), str(out), str(k), json.dumps(ONE_THREAD)],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
        epochs_done.append(len((out / "log.jsonl").read_text().splitlines()) if (out / "log.jsonl").exists() else 0)
    assert epochs_done == [0, 1, 2, 3, 4]
    assert not (out / "metrics.json").exists()
    assert json.loads((out / ".dreamplan-owned.json").read_text())["complete"] is False
    metrics = train(tiny_dataset, out, TrainConfig(**ONE_THREAD))
    _assert_same_weights(out, tiny_run_one_thread)
    assert _epochs(out) == _epochs(tiny_run_one_thread)  # one line per epoch, none lost or repeated
    assert (
        metrics["subgoal_accuracy"]
        == json.loads((tiny_run_one_thread / "metrics.json").read_text())["subgoal_accuracy"]
    )
    assert json.loads((out / ".dreamplan-owned.json").read_text())["complete"] is True


ONE_PROCESS = {**ONE_THREAD, "workers": 1}  #: every batch whole in the run's own process


@pytest.fixture(scope="module")
def tiny_run_one_process(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run1p") / "run"
    train(tiny_dataset, out, TrainConfig(**ONE_PROCESS))
    return out


def test_a_run_from_before_training_teams_resumes_in_one_process(tiny_dataset, tiny_run_one_process, tmp_path):
    """A run directory written before --workers existed trained in one process: the
    default team is refused, naming the setting; --workers 1 resumes it (from its
    checkpoint, torch's random state included) to the uninterrupted run, bit for bit."""
    old = tmp_path / "old"
    _train_first_epoch_only(tiny_dataset, old, TrainConfig(**ONE_PROCESS))
    info = json.loads((old / "run.json").read_text())
    del info["train_config"]["workers"]  # as written before the setting existed
    (old / "run.json").write_text(json.dumps(info))
    with pytest.raises(DreamplanError, match=r"workers=1 \(now 2\).*--workers"):
        train(tiny_dataset, old, TrainConfig(**ONE_THREAD))
    metrics = train(tiny_dataset, old, TrainConfig(**ONE_PROCESS))
    _assert_same_weights(old, tiny_run_one_process)
    assert (
        metrics["subgoal_accuracy"]
        == json.loads((tiny_run_one_process / "metrics.json").read_text())["subgoal_accuracy"]
    )


@pytest.mark.parametrize(
    "settings,message",
    [
        ({"workers": 2, "threads": 2}, r"--threads 2 needs --workers 1"),
        ({"workers": 3}, r"--workers 3 must divide the batch of 4 frames.*valid: 1, 2, 4"),
    ],
)
def test_training_refuses_a_team_it_cannot_make(tiny_dataset, tmp_path, settings, message):
    with pytest.raises(DreamplanError, match=message):
        train(tiny_dataset, tmp_path / "run", TrainConfig(**{**TINY_TRAIN, **settings}))
    assert not (tmp_path / "run").exists()


def test_training_refuses_other_settings_and_foreign_dirs(tiny_dataset, tiny_run, tmp_path):
    with pytest.raises(DreamplanError, match=r"other settings or data \(lr=0.001 \(now 0.5\)\)"):
        train(tiny_dataset, tiny_run, TrainConfig(**{**TINY_TRAIN, "lr": 0.5}))
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(DreamplanError, match="holds no dreamplan training run"):
        train(tiny_dataset, tmp_path, TrainConfig(**TINY_TRAIN))


def test_export_manifest_and_parity(tiny_model):
    man = json.loads((tiny_model / "manifest.json").read_text())
    assert man["format"] == "dreamplan.model/6"
    assert set(man["graphs"]) == {"encoder", "plan", "images", "actor", "decoder", "plan_long"}
    assert man["horizon"] == 15 and man["plan_steps"] == 6 and man["end_of_plan"] is True
    assert set(man["parity"]["max_abs_diff"]) == {
        "encoder",
        "actor",
        "decoder",
        "plan.logits",
        "plan.goals",
        "plan.states",
        "plan.roles",
        "plan.blocks",
        "plan.pixels",
        "images",
        "images.last_blocks",
        "images.last_pixels",
    }
    assert max(man["parity"]["max_abs_diff"].values()) < 1e-4
    for key in ("vocabulary", "verbs", "objects", "image", "joints", "training", "metrics", "files"):
        assert key in man
    assert man["training"]["data"]["seeds"] == {"start": 100, "stop": 112}
    assert man["metrics"]["test_split"]["subgoal_accuracy"]
    from dreamplan.planner.model_dir import DIGEST_FIELD, manifest_digest

    assert man[DIGEST_FIELD] == manifest_digest(man)  # export seals the manifest


def test_export_fails_loudly_without_parity(tiny_run, tmp_path, monkeypatch):
    from dreamplan.training import export

    real = export._export_graph

    def broken_in(graph):
        def broken(module, inputs, outputs, path, axes=None):
            if path.name == f"{graph}.onnx":
                with torch.no_grad():
                    module.m.actor.out.bias.add_(1.0)
                real(module, inputs, outputs, path, axes)
                with torch.no_grad():
                    module.m.actor.out.bias.sub_(1.0)
            else:
                real(module, inputs, outputs, path, axes)

        return broken

    monkeypatch.setattr(export, "_export_graph", broken_in("actor"))
    with pytest.raises(export.ParityError, match="actor"):
        export.export_run(tiny_run, tmp_path / "m")
    assert not (tmp_path / "m" / "manifest.json").exists()
    # the actor inside the fused plan graph is checked too
    monkeypatch.setattr(export, "_export_graph", broken_in("plan"))
    with pytest.raises(export.ParityError, match="plan.goals"):
        export.export_run(tiny_run, tmp_path / "m2")
    assert not (tmp_path / "m2" / "manifest.json").exists()


def test_parity_on_real_observations(tiny_run, tmp_path):
    from dreamplan.sim.loader import load_scene
    from dreamplan.training.export import export_run
    from dreamplan.planner.planner import Planner

    model, vocab, norm, _ = load_run(tiny_run)
    sim = load_scene(seed=4)
    o = sim.observe()
    x = norm.image(o.rgb[None], o.depth[None])
    ids = np.stack([vocab.encode(t)[0] for t in ("put red on blue", "stack green on yellow")])
    cam = np.repeat(o.camera.vector()[None], 2, 0)
    real = {
        "obs0": np.repeat(x, 2, 0),
        "obst": np.repeat(x, 2, 0),
        "joints": np.repeat(norm.joints_(o.joints[None]), 2, 0),
        "tokens": ids,
        "camera": cam,
    }
    export_run(tiny_run, tmp_path / "m", real=real)
    plan = Planner.load(tmp_path / "m").imagine(o, "put red on blue")
    with torch.no_grad():
        z = model.encoder(*(torch.from_numpy(real[k][:1]) for k in ("obs0", "obst", "joints")))
        want = model.decode_plan(z, torch.from_numpy(ids[:1]), cam=torch.from_numpy(cam[:1])).argmax(-1)[0]
    verbs = ["align", "grasp", "lift", "move", "release"]
    assert [s.subgoal.verb for s in plan.steps] == [verbs[int(v)] for v in want[:, 0]]
