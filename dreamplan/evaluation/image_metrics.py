"""Image metrics with known answers: PSNR, SSIM (numpy only) and the colour-blob
visibility test used for imagined and real frames alike.

Visibility: the frame is brought to 48 x 48 px (2 x 2 block means of a 96 px frame;
a 48 px frame as it is), each pixel gets a block colour by
:func:`dreamplan.perception.blocks.colour_masks` (hue within 0.06 of the colour's,
saturation > 0.55, value > 0.2), and a block counts as visible when at least
:data:`VISIBLE_MIN_PIXELS` of its colour's pixels lie within
:data:`VISIBLE_RADIUS_PX` (48 px scale) of a reference pixel: where the block really
is after the step (evaluation only) -- so a block drawn in the wrong place, or
smeared away, is not visible.
"""

from __future__ import annotations

import numpy as np

from dreamplan.perception.blocks import colour_masks

__all__ = [
    "VISIBILITY_SIZE",
    "VISIBLE_MIN_PIXELS",
    "VISIBLE_RADIUS_PX",
    "psnr",
    "ssim",
    "to_size",
    "blob_pixels",
    "enough_pixels",
    "visible",
]

VISIBILITY_SIZE = 48  #: side of the frames the visibility test reads [px]
VISIBLE_MIN_PIXELS = 3  #: a block is visible with at least this many pixels of its colour (48 px frame)
VISIBLE_RADIUS_PX = 4.0  #: ... within this distance of where it is [px, 48 px frame]


def to_size(rgb: np.ndarray, size: int) -> np.ndarray:
    """``rgb`` (H, H, 3) uint8 resampled to (size, size, 3): block means when H is a
    multiple of size, pixel repetition when size is a multiple of H."""
    h = rgb.shape[0]
    if h == size:
        return np.asarray(rgb, np.uint8)
    if h % size == 0:
        k = h // size
        return np.rint(np.asarray(rgb, np.float32).reshape(size, k, size, k, 3).mean((1, 3))).astype(np.uint8)
    if size % h == 0:
        return np.kron(np.asarray(rgb, np.uint8), np.ones((size // h, size // h, 1), np.uint8))
    raise ValueError(f"cannot resample a {h} px image to {size} px (neither divides the other)")


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """Peak signal-to-noise ratio [dB] of two uint8 images of one shape (inf when equal)."""
    if a.shape != b.shape:
        raise ValueError(f"psnr needs images of one shape, got {a.shape} and {b.shape}")
    mse = float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def _gauss_filter(x: np.ndarray, sigma: float = 1.5, radius: int = 5) -> np.ndarray:
    """Separable gaussian filter of (H, W) ``x``, 'valid' region only."""
    t = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-(t**2) / (2 * sigma**2))
    g /= g.sum()
    n = 2 * radius + 1
    w, h = x.shape[1] - n + 1, x.shape[0] - n + 1
    y = g[0] * x[:, :w]
    for i in range(1, n):  # summed in order, as the taps lie
        y = y + g[i] * x[:, i : w + i]
    z = g[0] * y[:h]
    for i in range(1, n):
        z = z + g[i] * y[i : h + i]
    return z


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    """Structural similarity of two uint8 images of one shape (H, W[, 3]), in [-1, 1]:
    Wang et al. (2004) with an 11-tap gaussian window (sigma 1.5), K1 = 0.01,
    K2 = 0.03, L = 255, computed per channel on the valid region and averaged."""
    if a.shape != b.shape:
        raise ValueError(f"ssim needs images of one shape, got {a.shape} and {b.shape}")
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.ndim == 2:
        a, b = a[..., None], b[..., None]
    if min(a.shape[:2]) < 11:
        raise ValueError(f"ssim needs images of at least 11 x 11 px, got {a.shape[:2]}")
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2
    vals = []
    for ch in range(a.shape[2]):
        x, y = a[..., ch], b[..., ch]
        mx, my = _gauss_filter(x), _gauss_filter(y)
        sxx = _gauss_filter(x * x) - mx * mx
        syy = _gauss_filter(y * y) - my * my
        sxy = _gauss_filter(x * y) - mx * my
        m = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
        vals.append(float(m.mean()))
    return float(np.mean(vals))


def blob_pixels(rgb: np.ndarray, colour: str, at: tuple[float, float] | np.ndarray, source_size: int) -> int:
    """How many pixels of ``colour`` the 48 px version of ``rgb`` shows within
    :data:`VISIBLE_RADIUS_PX` of ``at`` (u, v) [px in a ``source_size`` px image]."""
    small = to_size(rgb, VISIBILITY_SIZE)
    mask = colour_masks(small)[colour]
    k = VISIBILITY_SIZE / source_size
    u, v = float(at[0]) * k, float(at[1]) * k
    vv, uu = np.mgrid[0:VISIBILITY_SIZE, 0:VISIBILITY_SIZE] + 0.5
    near = (uu - u) ** 2 + (vv - v) ** 2 <= VISIBLE_RADIUS_PX**2
    return int((mask & near).sum())


def enough_pixels(n: int) -> bool:
    """The colour-blob test's verdict on a count of :func:`blob_pixels`: visible or not."""
    return n >= VISIBLE_MIN_PIXELS


def visible(rgb: np.ndarray, colour: str, at: tuple[float, float] | np.ndarray, source_size: int) -> bool:
    """The colour-blob test: is the ``colour`` block seen at ``at`` in ``rgb``? (module doc)"""
    return enough_pixels(blob_pixels(rgb, colour, at, source_size))
