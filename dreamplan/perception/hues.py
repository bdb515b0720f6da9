"""Perceptual hue: the OKLCh hue angle of an sRGB colour.

HSV hue is uneven to the eye: it gives yellow a narrow band and stretches the
yellow-greens, so shades that people call green (moss, leaf, pistachio) come out
nearer a yellow block than a green one. OKLab (Björn Ottosson, 2020) is a colour
space built so that equal distances look about equally different; the angle of its
(a, b) plane is a hue that spaces yellow, yellow-green and green as they look.
"""

from __future__ import annotations

import math

__all__ = ["oklch"]

_M1 = (
    (0.4122214708, 0.5363325363, 0.0514459929),
    (0.2119034982, 0.6806995451, 0.1073969566),
    (0.0883024619, 0.2817188376, 0.6299787005),
)
_M2 = (
    (0.2104542553, 0.7936177850, -0.0040720468),
    (1.9779984951, -2.4285922050, 0.4505937099),
    (0.0259040371, 0.7827717662, -0.8086757660),
)


def _linear(c: float) -> float:
    c = c / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def oklch(rgb: tuple[float, float, float]) -> tuple[float, float, float]:
    """(lightness 0-1, chroma, hue [deg] 0-360) of an sRGB colour given as 0-255 values."""
    lin = [_linear(float(c)) for c in rgb]
    lms = [math.copysign(abs(v) ** (1 / 3), v) for v in (sum(m * x for m, x in zip(row, lin)) for row in _M1)]
    light, a, b = (sum(m * x for m, x in zip(row, lms)) for row in _M2)
    return light, math.hypot(a, b), math.degrees(math.atan2(b, a)) % 360.0
