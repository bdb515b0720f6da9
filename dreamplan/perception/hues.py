"""Perceptual hue: the OKLCh hue angle of an sRGB colour.

HSV hue is uneven to the eye: it gives yellow a narrow band and stretches the
yellow-greens, so shades that people call green (moss, leaf, pistachio) come out
nearer a yellow block than a green one. OKLab (Björn Ottosson, 2020) is a colour
space built so that equal distances look about equally different; the angle of its
(a, b) plane is a hue that spaces yellow, yellow-green and green as they look.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from dreamplan.perception.blocks import HUES
from dreamplan.sim.look import BLOCK_RGBA
from dreamplan.tasks import COLOURS

__all__ = ["oklch", "between_blocks", "BETWEEN_MARGIN", "BY_HUE", "nominal"]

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


#: a colour whose perceptual hue is this close to the middle between two blocks' (as a
#: fraction of their distance) could be either: the middle third between them
BETWEEN_MARGIN = 1 / 3


#: the block colours in the order of their nominal hues (perception's ``HUES``)
BY_HUE = tuple(sorted(HUES, key=HUES.__getitem__))


def nominal(colour: str) -> tuple[float, tuple[float, float, float]]:
    """A block colour's nominal HSV hue [deg] and RGB (0-255), as the scene paints it."""
    return 360 * HUES[colour], tuple(255 * v for v in BLOCK_RGBA[colour][:3])  # type: ignore[return-value]


def _gap(a: float, b: float) -> float:
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def between_blocks(
    rgb: tuple[float, float, float], hue_deg: float, seen: Mapping[str, tuple[float, tuple[float, float, float]]]
) -> tuple[str, ...] | None:
    """Where a colour lies between two blocks that HSV hue draws farther apart than they
    look, judged perceptually; None when it lies between no such pair.

    ``rgb`` (0-255) and ``hue_deg`` (its HSV hue [deg]) are the colour's; ``seen``: each
    seen block's HSV hue [deg] and RGB (0-255); a block not in it takes part with its
    :func:`nominal` colour. A pair of blocks next to each other in :data:`BY_HUE` (never
    two that a block out of view stands between: with the green block hidden, "emerald"
    is no yellow) counts when their OKLCh hue distance is smaller than their HSV one (of the four
    blocks, yellow and green: HSV stretches the yellow-greens and puts moss and leaf
    nearer yellow). Returns the nearer block by OKLCh hue (one name), or both (in the
    order of ``COLOURS``) when the colour is within :data:`BETWEEN_MARGIN` of the middle,
    or nearer the lighter block by hue but clearly nearer the darker one by lightness
    (by the same margin of their lightness difference: olive, a dark yellow, looks green
    to people)."""
    blocks = {c: seen[c] if c in seen else nominal(c) for c in BY_HUE}
    order = sorted(blocks, key=lambda c: blocks[c][0])
    adjacent = set(zip(BY_HUE, BY_HUE[1:]))
    for a, b in zip(order, order[1:]):
        if (a, b) not in adjacent and (b, a) not in adjacent:
            continue  # a block's seen hue moved it past a neighbour's: not a pair of neighbours
        lo, hi = blocks[a][0], blocks[b][0]
        if not lo <= hue_deg <= hi:
            continue
        (la, _, ha), (lb, _, hb), (light, _, h) = oklch(blocks[a][1]), oklch(blocks[b][1]), oklch(rgb)
        apart = _gap(ha, hb)
        if apart >= hi - lo:
            return None
        to_a, to_b = _gap(h, ha), _gap(h, hb)
        nearer, other = (a, b) if to_a < to_b else (b, a)
        lightness = {a: la, b: lb}
        # nearer the darker block's lightness than the lighter one's, by the same margin as the hues
        far, close = abs(light - lightness[nearer]), abs(light - lightness[other])
        darker_look = lightness[other] < lightness[nearer] and far - close >= BETWEEN_MARGIN * abs(la - lb)
        if abs(to_a - to_b) < BETWEEN_MARGIN * apart or darker_look:
            return tuple(c for c in COLOURS if c in (a, b))
        return (nearer,)
    return None
