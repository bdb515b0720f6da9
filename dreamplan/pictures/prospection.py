"""Composed prospection frames: the imagined future drawn from the first observation's own pixels.

The learned decoder's imagined images (48 px) blur the blocks away. A composed frame
keeps the scene instead: for each imagined step it takes the FIRST observation (96 px
RGB-D), cuts every block's patch out of it (the blocks are located in the camera image
with :func:`dreamplan.perception.blocks.locate_blocks`, never read from a simulator),
fills each hole with the table around it (onion-peel inpainting), and pastes each block
at the pixel the plan puts it after that step
(the projection of :attr:`dreamplan.planner.planner.ImaginedStep.blocks`, the world
model's decode anchored to the blocks seen (:mod:`dreamplan.planner.anchoring`), through
the observation's camera, so the picture agrees with ``imagined_blocks`` in plan.json),
scaled by the ratio of its
camera-frame depths (where it is seen / where it is predicted), far blocks first, so a
block stacked on another is drawn over it. Optionally the arm is taken from the
learned image (pixels where the learned frame differs strongly from the first
observation and is not block-coloured).

So everything that moves in a composed frame moved because the learned latent said
so: latent -> predicted block positions -> composition from the observation's pixels.
A block predicted within :data:`MOVE_THRESHOLD_M` of where it is seen is drawn exactly
where it is (the world model's jitter of a few millimetres is not shown).
"""

from __future__ import annotations

import colorsys
import dataclasses
from dataclasses import dataclass

import numpy as np

from dreamplan.perception.blocks import HUES, BlockSighting, colour_masks, locate_blocks
from dreamplan.pictures.images import repeat_pixels
from dreamplan.sim.camera import CameraModel, Observation
from dreamplan.tasks import BLOCK_SIZE, COLOURS, supports

__all__ = [
    "MOVE_THRESHOLD_M",
    "BlockPatch",
    "SceneCutout",
    "ComposedFrame",
    "cut_scene",
    "compose_frame",
    "compose_plan",
    "inpaint",
    "moved_blocks",
]

MOVE_THRESHOLD_M = 0.01  #: a block predicted farther than this from where it is seen has moved [m]
#: a block put on another is pasted with its core pixels only, at its own size (see compose_frame)
STACKED_CORE_ONLY = True
_PATCH_RADIUS_PX = 9  #: a block's pixels lie within this distance of its centroid (96 px) [px]
_ARM_DIFF = 45.0  #: learned-vs-observation difference above which a pixel is taken as arm [grey levels]


@dataclass(frozen=True)
class BlockPatch:
    """One block cut from the first observation: its pixels ``rgb`` (h, w, 3) uint8 and
    ``alpha`` (h, w) float32 in [0, 1] of the box whose top-left pixel is ``origin``
    (u0, v0) [px]; the projection ``pixel`` (u, v) [px] of its seen centre
    ``position`` (3,) [m, world] and its camera-frame depth ``depth_m`` [m]."""

    colour: str
    rgb: np.ndarray
    alpha: np.ndarray
    origin: tuple[int, int]
    pixel: np.ndarray
    position: np.ndarray
    depth_m: float


@dataclass(frozen=True)
class SceneCutout:
    """The first observation taken apart: ``background`` (H, W, 3) uint8 with every seen
    block removed and its hole filled with the table, and the blocks' patches (None: a
    block the camera does not see)."""

    background: np.ndarray
    patches: dict[str, BlockPatch | None]
    camera: CameraModel


@dataclass(frozen=True)
class ComposedFrame:
    """One composed step: ``rgb`` (H, W, 3) uint8 at the observation's resolution, where
    each block was drawn ``pixels`` {colour: (u, v)} [px] and which blocks ``moved``
    (predicted farther than :data:`MOVE_THRESHOLD_M` from where they are seen)."""

    rgb: np.ndarray
    pixels: dict[str, tuple[float, float]]
    moved: tuple[str, ...]


def _dilate(mask: np.ndarray, r: int = 1) -> np.ndarray:
    out = mask.copy()
    for _ in range(r):
        m = out.copy()
        m[1:] |= out[:-1]
        m[:-1] |= out[1:]
        m[:, 1:] |= out[:, :-1]
        m[:, :-1] |= out[:, 1:]
        out = m
    return out


def inpaint(rgb: np.ndarray, hole: np.ndarray) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 with the pixels of ``hole`` (H, W) bool filled from their
    surroundings: ring by ring from the hole's edge inwards, each pixel the mean of its
    already known 8-neighbours."""
    out = np.asarray(rgb, np.uint8).copy()
    hole = np.asarray(hole, bool)
    if not hole.any():
        return out
    if hole.all():
        raise ValueError("inpaint needs at least one known pixel")
    rows, cols = np.nonzero(hole)  # work on the hole's box and its one-pixel rim
    v0, v1 = max(rows.min() - 1, 0), min(rows.max() + 2, hole.shape[0])
    u0, u1 = max(cols.min() - 1, 0), min(cols.max() + 2, hole.shape[1])
    if hole[v0:v1, u0:u1].all():
        v0, v1, u0, u1 = 0, hole.shape[0], 0, hole.shape[1]
    out[v0:v1, u0:u1] = _fill(out[v0:v1, u0:u1], hole[v0:v1, u0:u1])
    return out


def _fill(rgb: np.ndarray, hole: np.ndarray) -> np.ndarray:
    img = rgb.astype(np.float32)
    known = ~hole
    h, w = known.shape
    while not known.all():
        pad_i = np.pad(img * known[..., None], ((1, 1), (1, 1), (0, 0)))
        pad_k = np.pad(known.astype(np.float32), 1)
        acc = np.zeros_like(img)
        cnt = np.zeros((h, w), np.float32)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if dy == dx == 0:
                    continue
                acc += pad_i[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
                cnt += pad_k[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        ring = ~known & (cnt > 0)
        img[ring] = acc[ring] / cnt[ring, None]
        known = known | ring
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _cam_depth(camera: CameraModel, p: np.ndarray) -> float:
    """Distance [m] of world point ``p`` (3,) along the camera's viewing axis."""
    return float(-((np.asarray(p, float) - camera.position) @ camera.rotation)[2])


def cut_scene(
    obs: Observation, camera: CameraModel | None = None, sightings: dict[str, BlockSighting | None] | None = None
) -> SceneCutout:
    """Take the first observation apart: locate the blocks in its RGB-D (with its own
    camera calibration, or ``camera``), cut each one's patch, fill the holes."""
    cam = camera or obs.camera
    if cam is None:
        raise ValueError("composing needs the camera's calibration (the observation carries none)")
    seen = sightings if sightings is not None else locate_blocks(obs, cam)
    masks = colour_masks(obs.rgb)
    size = obs.rgb.shape[0]
    vv, uu = np.mgrid[0:size, 0:size]
    holes: list[np.ndarray] = []
    patches: dict[str, BlockPatch | None] = {}
    for c in COLOURS:
        s = seen.get(c)
        if s is None:
            patches[c] = None
            continue
        near = (uu + 0.5 - s.pixel[0]) ** 2 + (vv + 0.5 - s.pixel[1]) ** 2 <= (_PATCH_RADIUS_PX * size / 96) ** 2
        core = masks[c] & near
        if not core.any():
            patches[c] = None
            continue
        ring = _dilate(core, 1)
        holes.append(_dilate(core, 2))
        rows, cols = np.nonzero(ring)
        v0, v1, u0, u1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        alpha = np.where(core, 1.0, np.where(ring, 0.6, 0.0)).astype(np.float32)[v0:v1, u0:u1]
        pix = cam.project(np.asarray(s.position)[None], size)[0]
        patches[c] = BlockPatch(
            c,
            obs.rgb[v0:v1, u0:u1].copy(),
            alpha,
            (int(u0), int(v0)),
            pix,
            np.asarray(s.position, float),
            _cam_depth(cam, s.position),
        )
    background = obs.rgb.copy()
    remaining = np.any(holes, axis=0) if holes else np.zeros(obs.rgb.shape[:2], bool)
    for hole in holes:  # box by box; every block's pixels count as unknown, so none leaks into a fill
        rows, cols = np.nonzero(hole)
        box = (slice(max(rows.min() - 1, 0), rows.max() + 2), slice(max(cols.min() - 1, 0), cols.max() + 2))
        sub = np.zeros_like(remaining)
        sub[box] = remaining[box]
        background = inpaint(background, sub)
        remaining[box] = False
    return SceneCutout(np.array(background, np.uint8), patches, cam)


def _paste(canvas: np.ndarray, patch: BlockPatch, at: np.ndarray, scale: float) -> None:
    """Alpha-blend ``patch`` into ``canvas`` (float32, in place) moved so that its centre
    pixel lands on ``at`` (u, v) and scaled by ``scale`` about it (bilinear)."""
    h, w = patch.alpha.shape
    size = canvas.shape[0]
    # the patch's box in the destination
    corners = np.array([[patch.origin[0], patch.origin[1]], [patch.origin[0] + w, patch.origin[1] + h]], float)
    dst = (corners - patch.pixel) * scale + at
    u0, v0 = max(int(np.floor(dst[0, 0])) - 1, 0), max(int(np.floor(dst[0, 1])) - 1, 0)
    u1, v1 = min(int(np.ceil(dst[1, 0])) + 1, size), min(int(np.ceil(dst[1, 1])) + 1, size)
    if u1 <= u0 or v1 <= v0:
        return
    vv, uu = np.mgrid[v0:v1, u0:u1].astype(np.float32) + 0.5
    # source coordinates inside the patch (pixel centres at +0.5)
    su = (uu - at[0]) / scale + patch.pixel[0] - patch.origin[0] - 0.5
    sv = (vv - at[1]) / scale + patch.pixel[1] - patch.origin[1] - 0.5
    x0, y0 = np.floor(su).astype(int), np.floor(sv).astype(int)
    fx, fy = (su - x0)[..., None], (sv - y0)[..., None]
    rgba = np.concatenate([patch.rgb.astype(np.float32) * patch.alpha[..., None], patch.alpha[..., None]], -1)
    rgba = np.pad(rgba, ((1, 1), (1, 1), (0, 0)))  # zero alpha outside

    def at_(y: np.ndarray, x: np.ndarray) -> np.ndarray:
        return rgba[np.clip(y + 1, 0, h + 1), np.clip(x + 1, 0, w + 1)]

    s = (
        at_(y0, x0) * (1 - fx) * (1 - fy)
        + at_(y0, x0 + 1) * fx * (1 - fy)
        + at_(y0 + 1, x0) * (1 - fx) * fy
        + at_(y0 + 1, x0 + 1) * fx * fy
    )
    a = s[..., 3:4]
    region = canvas[v0:v1, u0:u1]
    region[:] = region * (1 - a) + s[..., :3]  # premultiplied: the colour is already times alpha


def _flat_patch(colour: str, pixel: np.ndarray, depth_m: float, camera: CameraModel, size: int) -> BlockPatch:
    """A flat square of the block's colour, the block's projected size: for a block the
    first observation does not show (nothing of it to cut)."""
    side = max(2, int(round(BLOCK_SIZE * camera.focal_px(size) / max(depth_m, 1e-3))))
    rgb = np.array(colorsys.hsv_to_rgb(HUES[colour], 0.85, 0.8)) * 255
    origin = (int(round(pixel[0] - side / 2)), int(round(pixel[1] - side / 2)))
    return BlockPatch(
        colour,
        np.broadcast_to(rgb.astype(np.uint8), (side, side, 3)).copy(),
        np.ones((side, side), np.float32),
        origin,
        np.asarray(pixel, float),
        np.zeros(3),
        depth_m,
    )


def _standing_on_blocks(blocks: dict[str, tuple[float, float, float]]) -> set[str]:
    """The blocks of ``blocks`` {colour: (x, y, z)} [m] standing on another of them."""

    return {c for c, b in supports({c: np.asarray(p, float) for c, p in blocks.items()}).items() if b is not None}


def moved_blocks(cut: SceneCutout, blocks: dict[str, tuple[float, float, float]]) -> tuple[str, ...]:
    """The blocks whose predicted position ``blocks`` {colour: (x, y, z)} [m] is farther
    than :data:`MOVE_THRESHOLD_M` from where the first observation shows them (a block
    not seen there counts as moved)."""
    out = []
    for c in COLOURS:
        p = cut.patches.get(c)
        if c in blocks and (p is None or float(np.linalg.norm(np.asarray(blocks[c]) - p.position)) > MOVE_THRESHOLD_M):
            out.append(c)
    return tuple(out)


def _arm_layer(canvas: np.ndarray, base: np.ndarray, learned: np.ndarray) -> None:
    """Take the arm from the learned image ``learned`` (h, w, 3) uint8 into ``canvas``
    (float32, in place): where the learned frame, upsampled, differs from the blurred
    first observation ``base`` by more than ``_ARM_DIFF`` and is not block-coloured."""
    size = canvas.shape[0]
    k = size // learned.shape[0]
    if k < 1 or learned.shape[0] * k != size:
        raise ValueError(f"the learned image ({learned.shape[0]} px) must divide the frame ({size} px)")
    small = learned.astype(np.float32)
    blur = base.astype(np.float32).reshape(size // k, k, size // k, k, 3).mean((1, 3))
    diff = np.abs(small - blur).mean(-1)
    vivid = np.zeros(diff.shape, bool)
    for m in colour_masks(learned).values():
        vivid |= m
    a_small = np.clip((diff - _ARM_DIFF) / _ARM_DIFF, 0, 1) * ~_dilate(vivid, 1)
    if not a_small.any():
        return
    a = repeat_pixels(a_small, k)[..., None]
    up = repeat_pixels(small, k)
    canvas[:] = canvas * (1 - a) + up * a


def compose_frame(
    cut: SceneCutout,
    blocks: dict[str, tuple[float, float, float]],
    pixels: dict[str, tuple[float, float]] | None = None,
    learned: np.ndarray | None = None,
) -> ComposedFrame:
    """One composed frame from the cut-apart first observation and the world model's
    prediction for a step: ``blocks`` {colour: (x, y, z)} [m, world], drawn at their
    projection through the observation's camera, or at ``pixels`` {colour: (u, v)} [px in
    the observation] when given. ``learned`` (h, w, 3) uint8: also take the arm from the
    learned image. Blocks are drawn far first."""
    size = cut.background.shape[0]
    if pixels is None:
        pixels = {
            c: tuple(float(v) for v in cut.camera.project(np.asarray(p, float)[None], size)[0])
            for c, p in blocks.items()
        }
    canvas = cut.background.astype(np.float32)
    if learned is not None:
        _arm_layer(canvas, cut.background, learned)
    moved = moved_blocks(cut, blocks)
    order = []
    for c in COLOURS:
        if c not in blocks or c not in pixels:
            continue
        p = cut.patches.get(c)
        depth = _cam_depth(cut.camera, blocks[c])
        if c not in moved and p is not None:  # drawn exactly where it is
            order.append((p.depth_m, c, p, p.pixel, 1.0))
            continue
        at = np.asarray(pixels[c], float)
        if p is None:
            p = _flat_patch(c, at, depth, cut.camera, size)
        order.append((depth, c, p, at, p.depth_m / max(depth, 1e-3) if p.depth_m > 0 else 1.0))
    drawn = {}
    on_block = _standing_on_blocks(blocks)
    for _, c, p, at, scale in sorted(order, key=lambda t: -t[0]):
        if STACKED_CORE_ONLY and c in on_block and c in moved:
            # a block put on another covers it as far as the block reaches, without the soft rim
            # that blends a patch into the table: the block below keeps its visible front face
            p = dataclasses.replace(p, alpha=np.where(p.alpha >= 1.0, 1.0, 0.0).astype(p.alpha.dtype))
            scale = 1.0
        _paste(canvas, p, at, float(np.clip(scale, 0.25, 4.0)))
        drawn[c] = (float(at[0]), float(at[1]))
    return ComposedFrame(np.clip(np.rint(canvas), 0, 255).astype(np.uint8), drawn, moved)


def compose_plan(plan, obs: Observation, camera: CameraModel | None = None, *, arm: bool = True) -> list[ComposedFrame]:
    """The composed frame of every imagined step of ``plan`` (an
    :class:`~dreamplan.planner.planner.ImaginedPlan` imagined from ``obs``, the first
    observation); ``arm``: take the arm from each step's learned image. Raises
    ValueError when the plan carries no predicted block positions (imagined without
    images, or a model that does not predict them)."""
    if any(s.blocks is None for s in plan.steps):
        raise ValueError(
            "the plan has no imagined block positions (imagine it with images=True, with a model that predicts them)"
        )
    cut = cut_scene(obs, camera)
    return [compose_frame(cut, s.blocks, None, s.rgb if arm and s.rgb is not None else None) for s in plan.steps]
