"""The imagined plan's contact sheet: per step the learned image beside the composed
frame, with arrows from where each moved block is to where the world model puts it.

The arrows are drawn at the picture's resolution (crisp lines, not scaled pixels) from
the block's pixel in the first observation (where it is seen) to its imagined pixel
after the step (``ImaginedStep.pixels``), only for blocks predicted to move more than
:data:`dreamplan.pictures.prospection.MOVE_THRESHOLD_M`.
"""

from __future__ import annotations

import numpy as np

from dreamplan.pictures.images import plan_sheet, repeat_pixels
from dreamplan.pictures.prospection import ComposedFrame, SceneCutout, compose_frame

__all__ = ["ARROW_RGB", "draw_arrows", "movement_arrows", "prospection_sheet"]

ARROW_RGB = (255, 0, 255)  #: colour of the movement arrows (magenta: no block has it)


def _upscale(img: np.ndarray, side: int) -> np.ndarray:
    k = max(1, side // img.shape[0])
    return repeat_pixels(np.asarray(img, np.uint8), k)


def draw_arrows(
    image: np.ndarray, arrows: list[tuple[tuple[float, float], tuple[float, float]]], source_size: int, width: int = 2
) -> np.ndarray:
    """``image`` (S, S, 3) uint8 with an arrow per (start, end) pair, given as (u, v)
    [px] in a ``source_size`` px image (scaled to S); a copy."""
    from PIL import Image, ImageDraw

    im = Image.fromarray(np.asarray(image, np.uint8).copy())
    draw = ImageDraw.Draw(im)
    k = image.shape[0] / source_size
    for (u0, v0), (u1, v1) in arrows:
        a, b = np.array([u0, v0]) * k, np.array([u1, v1]) * k
        d = b - a
        n = float(np.linalg.norm(d))
        if n > 1e-6:  # stop short of the block's centre so the head does not hide it
            b = b - d / n * min(3 * k, 0.3 * n)
            d, n = b - a, float(np.linalg.norm(b - a))
        draw.line([tuple(a), tuple(b)], fill=ARROW_RGB, width=width)
        draw.ellipse(
            [a[0] - 2 * width, a[1] - 2 * width, a[0] + 2 * width, a[1] + 2 * width], outline=ARROW_RGB, width=width
        )
        if n > 1e-6:
            d /= n
            L = min(4 * width + 4, n)
            left = b - d * L + np.array([-d[1], d[0]]) * L * 0.5
            right = b - d * L - np.array([-d[1], d[0]]) * L * 0.5
            draw.polygon([tuple(b), tuple(left), tuple(right)], fill=ARROW_RGB)
    return np.asarray(im)


def movement_arrows(cut: SceneCutout, frame: ComposedFrame) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """(start, end) pixel pairs (u, v) [px in the observation] of the blocks ``frame`` moved:
    from where the first observation shows each to where the frame draws it."""
    out = []
    for c in frame.moved:
        p = cut.patches.get(c)
        if p is not None and c in frame.pixels:
            out.append(((float(p.pixel[0]), float(p.pixel[1])), frame.pixels[c]))
    return out


def prospection_sheet(
    plan, cut: SceneCutout, frames: list[ComposedFrame], current_view: np.ndarray, side: int = 192
) -> np.ndarray:
    """The contact sheet (H, W, 3) uint8 of an imagined plan: first the current view
    beside the first observation with each seen block ringed; then per step the learned
    image (upscaled) beside the composed frame with arrows for the moved blocks,
    captioned with the step's subgoal and probability; ``side`` [px] per picture. The
    steps are laid out in rows of five, one placement per row
    (:func:`dreamplan.pictures.images.plan_sheet`), so a plan of 15 steps is three rows."""

    size = cut.background.shape[0]
    seen = [
        ((float(p.pixel[0]), float(p.pixel[1])), (float(p.pixel[0]), float(p.pixel[1])))
        for p in cut.patches.values()
        if p is not None
    ]
    view = current_view if current_view.shape[0] == side else _upscale(current_view, side)[:side, :side]
    lead = np.concatenate([view, draw_arrows(_upscale(_unlearned(cut), side), seen, size)], 1)
    tiles, captions = [], []
    for k, (st, fr) in enumerate(zip(plan.steps, frames), 1):
        learned = _upscale(st.rgb, side) if st.rgb is not None else np.full((side, side, 3), 230, np.uint8)
        composed = draw_arrows(_upscale(fr.rgb, side), movement_arrows(cut, fr), size)
        moved = ", ".join(fr.moved) or "none"
        tiles.append(np.concatenate([learned, composed], 1))
        captions.append(f"{k}. {st.subgoal}  p = {st.probability:.2f}\nlearned | composed (moved: {moved})")
    return plan_sheet(
        lead,
        "current view | blocks located in the\nfirst observation (circles)",
        tiles,
        captions,
        [st.subgoal for st in plan.steps][: len(tiles)],
        scale=1,
        title=f'"{plan.instruction}": imagined by the world model; left the learned image, right '
        "the first observation recomposed at the predicted block positions",
    )


def _unlearned(cut: SceneCutout) -> np.ndarray:
    """The first observation as the composer saw it: background with every block put back."""

    blocks = {c: tuple(p.position) for c, p in cut.patches.items() if p is not None}
    pixels = {c: (float(p.pixel[0]), float(p.pixel[1])) for c, p in cut.patches.items() if p is not None}
    return compose_frame(cut, blocks, pixels).rgb
