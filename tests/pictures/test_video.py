"""Videos: run/imagine --video, eval --videos, and the encoder (seeds below 10000 in runs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dreamplan.errors import OutputError
from dreamplan.execution.filming import FINAL_HOLD_MS, FRAME_PERIODS
from dreamplan.pictures.video import save_video
from dreamplan.sim.simulator import CONTROL_DT


def _decode(path: Path) -> tuple[str, list[np.ndarray], list[int]]:
    """Format, every frame as RGB, and each frame's duration [ms]."""
    frames, durations = [], []
    with Image.open(path) as im:
        fmt = im.format
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
            durations.append(int(im.info["duration"]))
    return fmt, frames, durations


def test_run_video_films_the_executed_episode_in_simulated_time(cli, tmp_path):
    r = cli(
        "run",
        "put red on blue",
        "--seed",
        "1",
        "--controller",
        "servo",
        "--yes",
        "--video",
        "--out",
        str(tmp_path / "run"),
        "--json",
    )
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout)
    video = Path(report["images"]["video"])
    assert video == tmp_path / "run" / "episode.gif"
    fmt, frames, durations = _decode(video)
    assert fmt == "GIF"
    assert len(frames) > len(report["steps"]) and len(report["steps"]) == 5
    assert frames[0].shape == frames[-1].shape and frames[0].shape[1] == 256
    assert not np.array_equal(frames[1], frames[len(frames) // 2])  # the arm moves
    # plays back in simulated real time: one frame every FRAME_PERIODS control periods
    played_s = (sum(durations) - FINAL_HOLD_MS) / 1000
    assert durations[1] == round(FRAME_PERIODS * CONTROL_DT * 1000)
    assert abs(played_s - report["timings"]["sim_time_s"]) < 2 * FRAME_PERIODS * CONTROL_DT + 1e-6


def test_oracle_run_video_and_no_video_unless_asked(cli, tmp_path):
    r = cli(
        "run",
        "--goal",
        "red:blue",
        "--seed",
        "2",
        "--controller",
        "servo",
        "--out",
        str(tmp_path / "a"),
        "--json",
        "--video",
    )
    assert r.exit_code == 0, r.output
    fmt, frames, _ = _decode(tmp_path / "a" / "episode.gif")
    assert fmt == "GIF" and len(frames) > 5
    r = cli("run", "--goal", "red:blue", "--seed", "2", "--controller", "servo", "--out", str(tmp_path / "b"), "--json")
    assert r.exit_code == 0, r.output
    assert "video" not in json.loads(r.stdout)["images"]
    assert not [p for p in (tmp_path / "b").iterdir() if p.suffix in (".gif", ".webp")]
    r = cli("imagine", "put red on blue", "--seed", "2", "--out", str(tmp_path / "c"), "--json")
    assert r.exit_code == 0 and "video" not in json.loads(r.stdout)["images"]
    assert not [p for p in (tmp_path / "c").iterdir() if p.suffix in (".gif", ".webp")]


def test_imagine_video_shows_the_current_view_then_each_imagined_step(cli, tmp_path):
    r = cli("imagine", "put the red block on the blue one", "--seed", "3", "--video", "--out", str(tmp_path), "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    fmt, frames, durations = _decode(Path(doc["images"]["video"]))
    assert fmt == "GIF" and len(frames) == len(doc["plan"]) + 1 == 6
    assert len(set(durations)) == 1 and durations[0] >= 500  # slow enough to read the captions
    assert not any(np.array_equal(frames[k], frames[k + 1]) for k in range(5))


def test_save_video_writes_gif_and_webp_atomically_and_refuses_other_names(tmp_path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (32, 48, 3), dtype=np.uint8) for _ in range(7)]
    for name, fmt in (("a.gif", "GIF"), ("a.webp", "WEBP")):
        got_fmt, got, durations = _decode(save_video(tmp_path / name, frames, 100))
        assert got_fmt == fmt and len(got) == 7 and got[0].shape == (32, 48, 3)
        assert durations == [100] * 7
    with pytest.raises(OutputError, match=r"must end in \.gif or \.webp"):
        save_video(tmp_path / "a.mp4", frames, 100)
    with pytest.raises(OutputError, match="cannot write"):
        save_video(tmp_path / "missing" / "a.gif", frames, 100)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.webp"]  # no temporary files left


def test_eval_videos_film_each_failed_episode_and_link_it_from_results(tiny_model, tmp_path, cli):
    pytest.importorskip("torch")
    r = cli(
        "eval",
        "--model",
        str(tiny_model),
        "--condition",
        "gt-action",
        "--episodes",
        "1",
        "--controller",
        "servo",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "ev"),
        "--videos",
        "--json",
    )
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "ev" / "episodes.jsonl").read_text().splitlines()[0])
    assert not rec["success"], "the tiny model was expected to fail this episode"
    video = Path(rec["video"])
    assert video.parent == tmp_path / "ev" / "failures" and video.stem == Path(rec["gallery"]).stem
    fmt, frames, _ = _decode(video)
    assert fmt == "GIF" and len(frames) > len(rec["steps"])
    md = (tmp_path / "ev" / "results.md").read_text()
    assert "## Failure videos" in md and f"(failures/{video.name})" in md
    # without --videos: the strip, no video
    r = cli(
        "eval",
        "--model",
        str(tiny_model),
        "--condition",
        "gt-action",
        "--episodes",
        "1",
        "--controller",
        "servo",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "plain"),
        "--json",
    )
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "plain" / "episodes.jsonl").read_text().splitlines()[0])
    assert "video" not in rec and Path(rec["gallery"]).is_file()
    assert not list((tmp_path / "plain" / "failures").glob("*.gif"))
    assert "Failure videos" not in (tmp_path / "plain" / "results.md").read_text()


def test_film_captions_follow_the_executed_steps_and_mark_failures(tmp_path):
    from dreamplan.control.expert import expert_plan
    from dreamplan.control.registry import create
    from dreamplan.execution.episode import execute_plan
    from dreamplan.execution.filming import EpisodeFilm
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import Goal, PoseGoal

    sim = load_scene(seed=4)
    goal = Goal("red", "blue")
    steps = expert_plan(goal, sim.block_poses())
    out_of_reach = PoseGoal((1.5, 0.0, 0.3), steps[1].goal.quaternion, 0.0)
    film = EpisodeFilm(sim, [s.subgoal for s in steps])
    assert sim.observers == [film._observe]
    # a plan that stops after its second step, which fails
    ep = execute_plan(
        sim,
        goal,
        [(steps[0].subgoal, steps[0].goal), (steps[1].subgoal, out_of_reach)],
        create("servo"),
        on_step=film.step_done,
    )
    caps = film.captions(ep)
    assert len(caps) == len(film.frames) and caps[0].startswith("start")
    whats = [c.split("\n")[0] for c in caps]
    assert "step 1/5: align over red" in whats and "step 2/5: grasp red (failed)" in whats
    assert whats[-1] == "stopped after step 2/5: settling"
    assert not any(w.startswith("step 3/5") for w in whats)
    path = film.finish(tmp_path / "partial.gif", ep)
    assert sim.observers == []  # filming stopped
    _, frames, _ = _decode(path)
    assert len(frames) == len(caps) + 1  # and a closing frame with the verdict
