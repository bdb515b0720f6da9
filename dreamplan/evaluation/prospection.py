"""Prospection measured: how well the imagined future matches what happens.

For an evaluation episode whose plan was imagined with images, after each executed
step (first attempt, in plan order) a :class:`ProspectionProbe` compares

- the imagined block positions of that step (``ImaginedStep.blocks``, the world
  model's decode anchored to the observation, [m]; and the decode alone,
  ``ImaginedStep.learned_blocks``) with the real ones after the step (the simulation's
  truth, allowed in evaluation only) -> error [cm] per block, the picked block being
  "moved" and the other three "untouched";
- the colour-blob visibility (:mod:`dreamplan.evaluation.image_metrics`) of every
  block, at its real place after the step, in the learned imagined frame, in the
  composed frame (:mod:`dreamplan.pictures.prospection`) and in the real frame;
- PSNR [dB] and SSIM of the learned (upscaled 48 -> 96 px by pixel repetition) and
  of the composed imagined frame against the real 96 px frame after the step.

:func:`aggregate_prospection` turns the records into the per-step table and the
issue's acceptance figures; :func:`prospection_markdown` into results.md's section.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from dreamplan.errors import DreamplanError
from dreamplan.evaluation.image_metrics import blob_pixels, enough_pixels, psnr, ssim, to_size
from dreamplan.pictures.images import contact_sheet, save_png
from dreamplan.pictures.prospection import compose_plan
from dreamplan.planner.planner import ImaginedPlan
from dreamplan.sim.camera import CameraModel, Observation
from dreamplan.sim.simulator import Sim
from dreamplan.tasks import COLOURS, HORIZON

__all__ = [
    "FINAL_TOLERANCE_M",
    "ProspectionStep",
    "ProspectionProbe",
    "aggregate_prospection",
    "prospection_markdown",
    "prospection_strip",
]

FINAL_TOLERANCE_M = 0.015  #: the final step's imagined blocks must lie this close to where they end [m]
_SOURCES = ("learned", "composed", "real")


class ProspectionStep(TypedDict):
    """One executed step's prospection record. Positions in metres (world frame),
    errors in cm; ``visible`` {source: {colour: bool}} for learned, composed, real, and
    ``blob_pixels`` the counts behind it (the colour-blob test's pixels of each block's
    colour near its real place, 48 px frame; visible by ``image_metrics.enough_pixels``)."""

    verb: str
    moved: str  #: the picked block (the one the plan moves)
    imagined: dict[str, list[float]]  #: ``ImaginedStep.blocks`` (anchored to the observation)
    real: dict[str, list[float]]
    error_cm: dict[str, float]
    imagined_learned: dict[str, list[float]]  #: ``ImaginedStep.learned_blocks`` (the world model's decode)
    error_cm_learned: dict[str, float]
    visible: dict[str, dict[str, bool]]
    blob_pixels: dict[str, dict[str, int]]
    psnr_learned: float
    psnr_composed: float
    ssim_learned: float
    ssim_composed: float


class ProspectionProbe:
    """Collects the prospection record of one episode: build it with the imagined plan
    (imagined with images), the first observation it was imagined from and the block
    the plan picks; call :meth:`after_step` after each executed step."""

    def __init__(self, plan: ImaginedPlan, obs0: Observation, pick: str) -> None:
        self.rgbs: list[np.ndarray] = []  #: per step, the image the model imagined (s, s, 3) uint8
        self.blocks: list[dict[str, tuple[float, float, float]]] = []  #: per step, where it imagined the blocks [m]
        for s in plan.steps:
            if s.rgb is None or s.blocks is None:
                raise DreamplanError(
                    "condition prospection needs a model that imagines block positions and images "
                    "(model format 4 or later) and a plan imagined with images"
                )
            self.rgbs.append(s.rgb)
            self.blocks.append(s.blocks)
        self.plan, self.pick = plan, pick
        self.frames = compose_plan(plan, obs0)
        self.obs0 = obs0
        self.real_frames: list[np.ndarray] = []
        self.steps: list[ProspectionStep] = []

    def after_step(self, sim: Sim, real_rgb: np.ndarray) -> None:
        """Record the next step against the scene now (``real_rgb`` (96, 96, 3) uint8:
        the camera's observation after the step). Steps past the plan's are ignored."""
        k = len(self.steps)
        if k >= len(self.plan.steps):
            return
        st, fr, imagined = self.plan.steps[k], self.frames[k], self.blocks[k]
        size = real_rgb.shape[0]
        real = {c: [float(v) for v in p] for c, p in sim.block_positions().items()}
        where = CameraModel.from_sim(sim).project(np.array([real[c] for c in COLOURS]), size)
        learned = to_size(self.rgbs[k], size)
        learned_at = st.learned_blocks if st.learned_blocks is not None else imagined
        px = {
            src: {c: blob_pixels(img, c, where[i], size) for i, c in enumerate(COLOURS)}
            for src, img in (("learned", learned), ("composed", fr.rgb), ("real", real_rgb))
        }
        vis = {src: {c: enough_pixels(n) for c, n in counts.items()} for src, counts in px.items()}
        self.real_frames.append(np.asarray(real_rgb, np.uint8))
        self.steps.append(
            ProspectionStep(
                verb=st.subgoal.verb,
                moved=self.pick,
                imagined={c: [round(float(v), 5) for v in imagined[c]] for c in COLOURS},
                real={c: [round(v, 5) for v in real[c]] for c in COLOURS},
                error_cm={c: round(100 * float(np.linalg.norm(np.asarray(imagined[c]) - real[c])), 3) for c in COLOURS},
                imagined_learned={c: [round(float(v), 5) for v in learned_at[c]] for c in COLOURS},
                error_cm_learned={
                    c: round(100 * float(np.linalg.norm(np.asarray(learned_at[c]) - real[c])), 3) for c in COLOURS
                },
                visible=vis,
                blob_pixels=px,
                psnr_learned=round(psnr(learned, real_rgb), 3),
                psnr_composed=round(psnr(fr.rgb, real_rgb), 3),
                ssim_learned=round(ssim(learned, real_rgb), 4),
                ssim_composed=round(ssim(fr.rgb, real_rgb), 4),
            )
        )

    def record(self) -> dict[str, Any]:
        """The episode's ``prospection`` field: the steps, and whether every block of the
        plan's final step was imagined within :data:`FINAL_TOLERANCE_M` of where it ended
        (None when the episode did not execute every step)."""
        final = final_learned = None
        if len(self.steps) == len(self.plan.steps):
            final = all(e <= FINAL_TOLERANCE_M * 100 for e in self.steps[-1]["error_cm"].values())
            final_learned = all(e <= FINAL_TOLERANCE_M * 100 for e in self.steps[-1]["error_cm_learned"].values())
        return {
            "steps": list(self.steps),
            "final_within_tolerance": final,
            "final_within_tolerance_learned": final_learned,
        }


def _rate(xs: list[bool]) -> float | None:
    return round(sum(xs) / len(xs), 4) if xs else None


def _mean(xs: list[float]) -> float | None:
    xs = [x for x in xs if np.isfinite(x)]
    return round(float(np.mean(xs)), 4) if xs else None


def aggregate_prospection(records: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """Per step (1..HORIZON): mean and 95th-percentile error [cm] of the moved and of the
    untouched blocks, visibility rates (learned, composed, real; moved and untouched),
    mean PSNR [dB] and SSIM; and the acceptance figures over the successful episodes
    that executed every step (final step): share with every block within
    :data:`FINAL_TOLERANCE_M`, moved and untouched visibility in each source. None
    when no record carries prospection."""
    rs = [r for r in records if r.get("prospection")]
    if not rs:
        return None
    per_step: list[dict[str, Any] | None] = []
    for h in range(HORIZON):
        rows = [r["prospection"]["steps"][h] for r in rs if len(r["prospection"]["steps"]) > h]
        if not rows:
            per_step.append(None)
            continue
        moved_err = [s["error_cm"][s["moved"]] for s in rows]
        still_err = [e for s in rows for c, e in s["error_cm"].items() if c != s["moved"]]
        entry: dict[str, Any] = {
            "verb": rows[0]["verb"],
            "episodes": len(rows),
            "error_cm_moved": _mean(moved_err),
            "error_cm_moved_p95": round(float(np.percentile(moved_err, 95)), 3),
            "error_cm_untouched": _mean(still_err),
            "error_cm_untouched_p95": round(float(np.percentile(still_err, 95)), 3),
            "psnr_learned": _mean([s["psnr_learned"] for s in rows]),
            "psnr_composed": _mean([s["psnr_composed"] for s in rows]),
            "ssim_learned": _mean([s["ssim_learned"] for s in rows]),
            "ssim_composed": _mean([s["ssim_composed"] for s in rows]),
        }
        for src in _SOURCES:
            entry[f"visible_moved_{src}"] = _rate([s["visible"][src][s["moved"]] for s in rows])
            entry[f"visible_untouched_{src}"] = _rate(
                [v for s in rows for c, v in s["visible"][src].items() if c != s["moved"]]
            )
        per_step.append(entry)
    ok = [r for r in rs if r["success"] and r["prospection"]["final_within_tolerance"] is not None]
    finals = [r["prospection"]["steps"][-1] for r in ok]
    final: dict[str, Any] = {
        "successful_episodes": len(ok),
        "all_blocks_within_1_5_cm": _rate([r["prospection"]["final_within_tolerance"] for r in ok]),
        "all_blocks_within_1_5_cm_learned": _rate(
            [
                r["prospection"].get("final_within_tolerance_learned")
                for r in ok
                if r["prospection"].get("final_within_tolerance_learned") is not None
            ]
        ),
    }
    for src in _SOURCES:
        final[f"visible_moved_{src}"] = _rate([s["visible"][src][s["moved"]] for s in finals])
        final[f"visible_untouched_{src}"] = _rate(
            [v for s in finals for c, v in s["visible"][src].items() if c != s["moved"]]
        )
    return {"episodes": len(rs), "per_step": per_step, "final": final}


def _f(v: float | None, pct: bool = False, nd: int = 2) -> str:
    if v is None:
        return "—"
    return f"{100 * v:.1f}" if pct else f"{v:.{nd}f}"


def prospection_markdown(key: str, agg: dict[str, Any]) -> list[str]:
    """results.md lines of one model's prospection figures (``key``: the condition's key)."""
    fin = agg["final"]
    lines = [
        "",
        f"## Prospection ({key}, {agg['episodes']} episodes)",
        "",
        "Imagined vs real after each executed step: block position error (cm; mean, 95th percentile), "
        "colour-blob visibility % at the block's real place (learned imagined frame / composed frame / real "
        "frame), PSNR dB and SSIM of the imagined frame against the real one (learned / composed).",
        "",
        "| step | episodes | moved err cm | moved p95 | untouched err cm | untouched p95 | moved visible % "
        "(L / C / R) | untouched visible % (L / C / R) | PSNR L / C | SSIM L / C |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for h, e in enumerate(agg["per_step"], 1):
        if e is None:
            continue
        vm = " / ".join(_f(e[f"visible_moved_{s}"], True) for s in _SOURCES)
        vu = " / ".join(_f(e[f"visible_untouched_{s}"], True) for s in _SOURCES)
        lines.append(
            f"| {h} {e['verb']} | {e['episodes']} | {_f(e['error_cm_moved'])} | {_f(e['error_cm_moved_p95'])} "
            f"| {_f(e['error_cm_untouched'])} | {_f(e['error_cm_untouched_p95'])} | {vm} | {vu} | "
            f"{_f(e['psnr_learned'], nd=1)} / {_f(e['psnr_composed'], nd=1)} | "
            f"{_f(e['ssim_learned'], nd=3)} / {_f(e['ssim_composed'], nd=3)} |"
        )
    lines += [
        "",
        f"Final step, over the {fin['successful_episodes']} successful episodes: every block imagined "
        f"within 1.5 cm of where it ended in {_f(fin['all_blocks_within_1_5_cm'], True)} % "
        f"(the world model's decode alone: {_f(fin.get('all_blocks_within_1_5_cm_learned'), True)} %); "
        "the moved block "
        f"visible in the imagined final frame {_f(fin['visible_moved_composed'], True)} % composed, "
        f"{_f(fin['visible_moved_learned'], True)} % learned ({_f(fin['visible_moved_real'], True)} % in the "
        f"real frame); untouched blocks {_f(fin['visible_untouched_composed'], True)} % composed, "
        f"{_f(fin['visible_untouched_learned'], True)} % learned ({_f(fin['visible_untouched_real'], True)} % "
        "real). Strips: `gallery_prospection.png`.",
        "",
    ]
    return lines


def prospection_strip(probe: ProspectionProbe, title: str, path: Path) -> str:
    """One PNG of an episode's prospection: the first observation, then per step the
    learned imagined frame (top row), the composed frame (middle) and the real frame
    after the step (bottom); returns its path."""
    size = probe.obs0.rgb.shape[0]
    blank = np.full((size, size, 3), 230, np.uint8)
    n = len(probe.plan.steps)
    rows: list[np.ndarray] = [probe.obs0.rgb]
    caps = ["first observation"]
    rows += [to_size(rgb, size) for rgb in probe.rgbs]
    caps += [f"learned {k}\n{s.subgoal.verb} {s.subgoal.to_obj}" for k, s in enumerate(probe.plan.steps, 1)]
    rows += [blank] + [f.rgb for f in probe.frames]
    caps += [""] + [f"composed {k}" for k in range(1, n + 1)]
    real = probe.real_frames + [blank] * (n - len(probe.real_frames))
    rows += [blank] + real
    caps += [""] + [f"real after {k}" if k <= len(probe.real_frames) else "not executed" for k in range(1, n + 1)]
    path.parent.mkdir(parents=True, exist_ok=True)
    save_png(path, contact_sheet(rows, caps, scale=2, columns=n + 1, title=title))
    return str(path)
