"""Filming episodes: frames of an executed plan while it runs, and of an imagined plan.

:class:`EpisodeFilm` hooks one observer into :attr:`dreamplan.sim.simulator.Sim.observers`
that renders the workspace camera every ``every`` control periods (default 4, i.e.
every 40 ms of simulated time) and remembers which step was executing; captions
(the step, whether it failed, the time) are drawn when the film is finished, once
the episode's outcome is known, so a plan that stops early is captioned truthfully.
Nothing is rendered unless a film is attached: runs that do not ask for a video pay
nothing. :func:`imagined_frames` turns an imagined plan into frames (the current
view, then the predicted RGB | depth of each step with its subgoal and probability).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dreamplan.pictures.images import depth_to_rgb
from dreamplan.pictures.video import caption_frame, save_video
from dreamplan.sim.camera import render_rgb
from dreamplan.sim.simulator import CONTROL_DT

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.execution.episode import EpisodeResult, StepOutcome
    from dreamplan.planner.planner import ImaginedPlan
    from dreamplan.sim.simulator import Sim
    from dreamplan.tasks import Subgoal

__all__ = [
    "EpisodeFilm",
    "imagined_frames",
    "save_imagined_video",
    "FRAME_PERIODS",
    "FILM_SIZE",
    "IMAGINED_FRAME_MS",
    "FINAL_HOLD_MS",
]

FRAME_PERIODS = 4  #: control periods between two frames (4 x 10 ms = 40 ms: 25 frames per simulated second)
FILM_SIZE = 256  #: side of a filmed frame [px]
IMAGINED_FRAME_MS = 1200  #: display time of each frame of an imagined plan [ms]
FINAL_HOLD_MS = 2000  #: display time of the closing frame of an episode [ms]


class EpisodeFilm:
    """Frames of one episode, rendered while it executes.

    Create it before :func:`dreamplan.execution.episode.execute_plan` with the plan's
    subgoals, pass :meth:`step_done` on as (or call it from) ``on_step``, then call
    :meth:`finish` with the episode's result to write the video. Frames play back in
    simulated real time. ``seconds`` is the wall time spent rendering [s].
    """

    def __init__(
        self, sim: "Sim", subgoals: list["Subgoal"], *, size: int = FILM_SIZE, every: int = FRAME_PERIODS
    ) -> None:
        if every < 1:
            raise ValueError("every must be at least one control period")
        self.sim, self.subgoals, self.size, self.every = sim, list(subgoals), int(size), int(every)
        self.frames: list[np.ndarray] = []  # (size, size, 3) uint8, uncaptioned
        self.frame_steps: list[int] = []  # per frame: index of the step executing (-1: before the first)
        self.frame_times: list[float] = []  # per frame: simulated time since the film started [s]
        self.current = 0  # index of the step now executing
        self.seconds = 0.0
        self._periods = 0
        self._t0 = sim.time
        self._shoot(-1)
        sim.observers.append(self._observe)

    def _shoot(self, step: int) -> None:
        t = time.perf_counter()
        self.frames.append(render_rgb(self.sim, self.size))
        self.frame_steps.append(step)
        self.frame_times.append(self.sim.time - self._t0)
        self.seconds += time.perf_counter() - t

    def _observe(self, sim: "Sim") -> None:
        self._periods += 1
        if self._periods % self.every == 0:
            self._shoot(self.current)

    def captions(self, episode: "EpisodeResult | None" = None) -> list[str]:
        """One caption per frame: the step executing (marked when it failed) and the
        time; frames after the last executed step say how the plan ended."""
        n = len(self.subgoals)
        executed = len(episode.steps) if episode is not None else min(self.current, n)
        out = []
        for step, t in zip(self.frame_steps, self.frame_times):
            if step < 0:
                what = "start"
            elif step < executed or (episode is None and step < n):
                failed = episode is not None and not episode.steps[step].result.reached
                what = f"step {step + 1}/{n}: {self.subgoals[step]}" + (" (failed)" if failed else "")
            elif executed >= n:
                what = "plan done: settling"
            else:
                what = f"stopped after step {executed}/{n}: settling"
            out.append(f"{what}\nt = {t:.2f} s")
        return out

    def step_done(self, i: int, outcome: "StepOutcome") -> None:
        """Record that step ``i`` finished (the captions move on to step ``i + 1``)."""
        self.current = i + 1

    def detach(self) -> None:
        """Stop filming (remove the observer from the simulation); idempotent."""
        if self._observe in self.sim.observers:
            self.sim.observers.remove(self._observe)

    def finish(self, path: str | Path, episode: "EpisodeResult | None" = None) -> Path:
        """Stop filming, add a closing frame with the verdict, write the video to
        ``path`` (``.gif`` or ``.webp``); returns the path."""
        self.detach()
        self._shoot(self.current)
        captions = self.captions(episode)
        if episode is not None:
            verdict = "SUCCESS" if episode.success else "FAILED"
            captions[-1] = (
                f"{verdict}: placement error\n{episode.placement_xy_m * 100:.2f} cm xy, "
                f"{episode.placement_z_m * 100:.2f} cm z"
            )
        else:
            captions[-1] = "end"
        frame_ms = max(1, int(round(self.every * CONTROL_DT * 1000)))
        t = time.perf_counter()
        frames = [caption_frame(f, c) for f, c in zip(self.frames, captions)]
        out = save_video(path, frames, [frame_ms] * (len(frames) - 1) + [FINAL_HOLD_MS])
        self.seconds += time.perf_counter() - t
        return out


def imagined_frames(plan: "ImaginedPlan", current_view: np.ndarray) -> list[np.ndarray]:
    """Captioned frames of an imagined plan: ``current_view`` (S, S, 3) uint8 next to a
    blank, then per step the predicted RGB | depth scaled to S; each (S + bar, 2 S, 3)."""
    side = current_view.shape[0]

    def up(img: np.ndarray) -> np.ndarray:
        k = max(1, side // img.shape[0])
        big = np.kron(img, np.ones((k, k, 1), np.uint8))
        out = np.full((side, side, 3), 230, np.uint8)
        out[: big.shape[0], : big.shape[1]] = big[:side, :side]
        return out

    blank = np.full((side, side, 3), 230, np.uint8)
    frames = [
        caption_frame(
            np.concatenate([current_view, blank], 1),
            f"now: {plan.instruction[:60]}\nimagined plan of {len(plan.steps)} steps follows",
        )
    ]
    for k, st in enumerate(plan.steps, 1):
        if st.rgb is None or st.depth is None:
            raise ValueError("the plan was imagined without images (images=False)")
        tile = np.concatenate([up(st.rgb), up(depth_to_rgb(st.depth))], 1)
        frames.append(
            caption_frame(
                tile, f"imagined {k}/{len(plan.steps)}: {st.subgoal}\np = {st.probability:.2f}   (RGB | depth)"
            )
        )
    return frames


def save_imagined_video(plan: "ImaginedPlan", current_view: np.ndarray, path: str | Path) -> Path:
    """Write :func:`imagined_frames` as a video, each frame shown ``IMAGINED_FRAME_MS``."""
    return save_video(path, imagined_frames(plan, current_view), IMAGINED_FRAME_MS)
