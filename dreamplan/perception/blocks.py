"""Where the blocks are, from one RGB-D observation and the camera's calibration.

The depth map is back-projected through :class:`~dreamplan.sim.camera.CameraModel`;
only pixels standing out of the table plane (more than ``ABOVE_TABLE_M`` above z = 0)
can be block pixels, whatever the table's colour or texture. Each of those that is
coloured enough (saturation and value thresholds low enough for blocks whose top face
is washed out by bright light) gets the block colour whose hue is nearest, if within
``HUE_TOLERANCE``; the grey arm and fingers have almost no saturation. The block's
centre is the centre of its points within 1.5 mm of the highest one (its top face) in
x and y, each weighted by the area its pixel covers on the face (:func:`face_centre`),
half a block below that face in z.

Validation seeds 1, 11, ..., 991 (``python benchmarks/perception.py --scenes 100 --looks
LOOKS``): default look 0.074 cm median x-y error, 0.32 cm at most; random looks of the
training envelope (docs/scene.md) and held-out cameras about the same (docs/recovery.md);
no block missed. The earlier estimate (the plain mean of the points within 6 mm of the
top, which also took the top of the faces turned to the camera) was 2 mm too near the
camera on average (0.20 cm median).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dreamplan.sim.camera import CameraModel, Observation
from dreamplan.tasks import BLOCK_SIZE, COLOURS

__all__ = [
    "BlockSighting",
    "HUES",
    "MIN_PIXELS",
    "ABOVE_TABLE_M",
    "TOP_BAND_M",
    "colour_masks",
    "face_centre",
    "locate_blocks",
    "hue_saturation_value",
]

#: hue of each block colour, as a fraction of the colour circle (0 red, 1/3 green, 2/3 blue)
HUES: dict[str, float] = {"red": 0.0, "yellow": 54 / 360, "green": 128 / 360, "blue": 226 / 360}
HUE_TOLERANCE = 0.06  #: largest hue distance of a block's pixel from its colour [fraction of the circle]
MIN_SATURATION = 0.55  #: pixels paler than this are not block pixels (colour alone, no depth)
MIN_SATURATION_ABOVE = 0.30  #: ... among pixels above the table plane (washed-out top faces stay in)
MIN_VALUE = 0.15  #: pixels darker than this are not block pixels
ABOVE_TABLE_M = 0.004  #: pixels whose point is this far above the table top can be block pixels [m]
MIN_PIXELS = 4  #: fewer pixels than this: the block is not seen
TOP_BAND_M = 0.0015  #: points this close to a block's highest point form its top face [m]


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
    """Hue in [0, 1), saturation and value in [0, 1] of uint8 RGB pixels (..., 3), e.g. an
    (H, W, 3) image or (N, 3) pixels: arrays of the leading shape."""
    x = np.asarray(rgb, np.float32) / 255.0
    mx, mn = x.max(-1), x.min(-1)
    d = np.maximum(mx - mn, 1e-6)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    h = np.where(mx == r, ((g - b) / d) % 6, np.where(mx == g, (b - r) / d + 2, (r - g) / d + 4)) / 6
    return h % 1.0, (mx - mn) / np.maximum(mx, 1e-6), mx


def colour_masks(rgb: np.ndarray, above: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per block colour, a boolean (H, W) mask of the pixels that show it: each
    coloured pixel goes to the block colour of the nearest hue (within
    ``HUE_TOLERANCE``). ``above`` (H, W) bool: the pixels known to stand out of the table
    plane; only they are considered (and only their colour is computed: a few percent
    of the image), with the lower saturation threshold. Without it, colour alone
    decides (stricter saturation)."""
    rgb = np.asarray(rgb)
    if above is None:
        where, floor = ..., MIN_SATURATION  # every pixel
    else:
        where, floor = np.asarray(above, bool), MIN_SATURATION_ABOVE
        if where.shape != rgb.shape[:2]:
            raise ValueError(f"the mask of pixels above the table is {where.shape}, the image {rgb.shape[:2]}")
    h, s, v = hue_saturation_value(rgb[where])  # the candidate pixels only: (H, W) or (N,)
    names = list(HUES)
    dist = np.stack([np.abs(((h - HUES[c] + 0.5) % 1.0) - 0.5) for c in names])
    nearest = dist.argmin(0)
    ok = (s > floor) & (v > MIN_VALUE) & (dist.min(0) < HUE_TOLERANCE)
    out = {}
    for k, c in enumerate(names):
        mask = np.zeros(rgb.shape[:2], bool)
        mask[where] = ok & (nearest == k)
        out[c] = mask
    return out


def face_centre(face: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """The centre (x, y) [m] of a horizontal face from its back-projected points (N, 3)
    [m] seen from ``eye`` (3,) [m]: each point weighted by the area its pixel covers on
    the face (range^3 / height difference: range^2 for the pixel's solid angle, over the
    cosine between the ray and the vertical), so the face's near part, which the camera
    samples more densely, does not pull the centre towards the camera."""
    r = face - np.asarray(eye, float)
    w = np.linalg.norm(r, axis=1) ** 3 / np.maximum(np.abs(r[:, 2]), 1e-6)
    return (face[:, :2] * w[:, None]).sum(0) / w.sum()


#: the sightings of the last few observations, by their pixels and camera (:func:`locate_blocks`)
_SEEN: dict[bytes, dict[str, BlockSighting | None]] = {}
_SEEN_KEPT = 8


def _fingerprint(obs: Observation, camera: CameraModel) -> bytes:
    """A digest of everything :func:`locate_blocks` reads: the RGB and depth pixels
    (their shapes and types too) and the camera's calibration."""
    import hashlib

    h = hashlib.blake2b(digest_size=20)
    calibration = np.concatenate(
        [np.asarray(camera.position, np.float64).ravel(), np.asarray(camera.rotation, np.float64).ravel()]
        + [np.asarray([camera.fovy_deg], np.float64)]
    )
    for a in (np.asarray(obs.rgb), np.asarray(obs.depth), calibration):
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.digest()


def locate_blocks(
    obs: Observation,
    camera: CameraModel,
    *,
    points: np.ndarray | None = None,
    masks: dict[str, np.ndarray] | None = None,
) -> dict[str, BlockSighting | None]:
    """Every block colour's sighting in ``obs``, or None when the camera does not see it.
    ``points`` ((H, W, 3) [m], ``camera.backproject(obs.depth)``) and ``masks`` (its
    :func:`colour_masks` above the table): given where a caller has them already.

    The sightings of an observation are found once (about 1.3 ms of CPU) and kept for
    the last few observations, looked up by a digest of the pixels and the camera
    (a plan, its verdict, the scene check and the composed frames all look at the first
    observation); their arrays are read-only."""
    key = _fingerprint(obs, camera) if points is None and masks is None else None
    if key is not None and key in _SEEN:
        return dict(_SEEN[key])
    points = camera.backproject(obs.depth) if points is None else points
    masks = colour_masks(obs.rgb, above=points[..., 2] > ABOVE_TABLE_M) if masks is None else masks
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
        position = np.array([*face_centre(face, camera.position), top - BLOCK_SIZE / 2])
        pixel = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
        position.setflags(write=False)
        pixel.setflags(write=False)
        out[colour] = BlockSighting(position, pixel, n, top)
    if key is not None:
        if len(_SEEN) >= _SEEN_KEPT:
            _SEEN.pop(next(iter(_SEEN)))
        _SEEN[key] = out
        return dict(out)
    return out
