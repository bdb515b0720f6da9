"""Where the blocks are, from one RGB-D observation and the camera's calibration.

Each pixel is given a colour class by its hue (saturated pixels only: the table, the
arm and shadows are grey or pale); the pixels of one class are back-projected with
the depth map through :class:`~dreamplan.sim.camera.CameraModel`, and the block's
centre is the mean of the points within 6 mm of the highest one (its top face) in x
and y, half a block below that face in z. On seeded scenes (seeds 0-39) the error is
0.20 cm median, 0.45 cm at most in x-y and under 0.1 mm in z
(``python benchmarks/perception.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dreamplan.sim.camera import CameraModel, Observation
from dreamplan.tasks import BLOCK_SIZE, COLOURS

__all__ = ["BlockSighting", "HUES", "MIN_PIXELS", "colour_masks", "locate_blocks", "hue_saturation_value"]

#: hue of each block colour, as a fraction of the colour circle (0 red, 1/3 green, 2/3 blue)
HUES: dict[str, float] = {"red": 0.0, "yellow": 54 / 360, "green": 128 / 360, "blue": 226 / 360}
HUE_TOLERANCE = 0.06  #: largest hue distance of a block's pixel from its colour [fraction of the circle]
MIN_SATURATION = 0.55  #: pixels paler than this are not block pixels
MIN_VALUE = 0.2  #: pixels darker than this are not block pixels
MIN_PIXELS = 4  #: fewer pixels than this: the block is not seen
TOP_BAND_M = 0.006  #: points this close to a block's highest point form its top face [m]


@dataclass(frozen=True)
class BlockSighting:
    """One block as seen: centre (3,) [m] in the world frame, image centroid (2,)
    (u, v) [px], the number of pixels it covers, and the height of its highest visible
    point ``top_z`` [m] (its top face, unless something above hides that face; then
    ``position`` is too low by up to half a block, while ``top_z`` stays a lower bound
    of the block's top)."""

    position: np.ndarray
    pixel: np.ndarray
    pixels: int
    top_z: float


def hue_saturation_value(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue in [0, 1), saturation and value in [0, 1] of an (H, W, 3) uint8 image."""
    x = np.asarray(rgb, np.float32) / 255.0
    mx, mn = x.max(-1), x.min(-1)
    d = np.maximum(mx - mn, 1e-6)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    h = np.where(mx == r, ((g - b) / d) % 6, np.where(mx == g, (b - r) / d + 2, (r - g) / d + 4)) / 6
    return h % 1.0, (mx - mn) / np.maximum(mx, 1e-6), mx


def colour_masks(rgb: np.ndarray) -> dict[str, np.ndarray]:
    """Per block colour, a boolean (H, W) mask of the pixels that show it.

    Hue is computed only for the pixels that can be vivid (a loose integer test picks
    a superset; the exact test runs on those), so the result equals classifying every
    pixel while most of the image (table, arm) costs one comparison."""
    rgb = np.asarray(rgb)
    mx = rgb.max(-1).astype(np.int32)
    mn = rgb.min(-1).astype(np.int32)
    loose = (mx >= int(MIN_VALUE * 255) - 1) & (100 * (mx - mn) >= int(100 * MIN_SATURATION) * mx - 100)
    idx = np.nonzero(loose)
    out = {c: np.zeros(rgb.shape[:2], bool) for c in HUES}
    if not idx[0].size:
        return out
    h, s, v = hue_saturation_value(rgb[idx][:, None, :])
    h, s, v = h[:, 0], s[:, 0], v[:, 0]
    vivid = (s > MIN_SATURATION) & (v > MIN_VALUE)
    for c, hue in HUES.items():
        hit = vivid & (np.abs(((h - hue + 0.5) % 1.0) - 0.5) < HUE_TOLERANCE)
        out[c][idx[0][hit], idx[1][hit]] = True
    return out


def locate_blocks(obs: Observation, camera: CameraModel) -> dict[str, BlockSighting | None]:
    """Every block colour's sighting in ``obs``, or None when the camera does not see it."""
    points = camera.backproject(obs.depth)
    masks = colour_masks(obs.rgb)
    out: dict[str, BlockSighting | None] = {}
    for colour in COLOURS:
        mask = masks[colour]
        n = int(mask.sum())
        if n < MIN_PIXELS:
            out[colour] = None
            continue
        pts = points[mask]
        top = float(pts[:, 2].max())
        face = pts[pts[:, 2] > top - TOP_BAND_M]
        rows, cols = np.nonzero(mask)
        out[colour] = BlockSighting(np.array([face[:, 0].mean(), face[:, 1].mean(), top - BLOCK_SIZE / 2]),
                                    np.array([cols.mean() + 0.5, rows.mean() + 0.5]), n, top)
    return out
