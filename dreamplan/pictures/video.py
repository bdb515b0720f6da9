"""Videos for people: captioned frames encoded as an animated GIF or WebP with Pillow.

A video is a list of (H, W, 3) uint8 frames, each shown for a duration [ms]. The
file format follows the file name's suffix (``VIDEO_FORMATS``); files are written
atomically. GIF plays everywhere (browsers, image viewers, Markdown previews);
animated WebP is smaller and keeps full colour, but merges runs of identical frames.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dreamplan.errors import OutputError
from dreamplan.io import atomic_write_bytes

__all__ = ["VIDEO_FORMATS", "CAPTION_LINE_PX", "caption_frame", "encode_video", "save_video"]

VIDEO_FORMATS = {".gif": "GIF", ".webp": "WEBP"}  #: file suffix -> Pillow format
CAPTION_LINE_PX = 14  #: height of one caption line [px]


def caption_frame(frame: np.ndarray, text: str, *, lines: int = 2) -> np.ndarray:
    """``frame`` (H, W, 3) uint8 with a light bar of ``lines`` text lines under it:
    returns (H + lines * CAPTION_LINE_PX + 4, W, 3) uint8. Lines of ``text`` beyond
    ``lines`` are dropped."""
    from PIL import Image, ImageDraw, ImageFont

    img = np.asarray(frame, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"a frame must be (H, W, 3) uint8, got shape {img.shape}")
    h, w = img.shape[:2]
    bar = lines * CAPTION_LINE_PX + 4
    out = Image.new("RGB", (w, h + bar), (245, 245, 245))
    out.paste(Image.fromarray(img), (0, 0))
    draw = ImageDraw.Draw(out)
    font = ImageFont.load_default()
    for k, line in enumerate(text.split("\n")[:lines]):
        draw.text((4, h + 2 + CAPTION_LINE_PX * k), line, fill=(20, 20, 20), font=font)
    return np.asarray(out)


def encode_video(frames: Sequence[np.ndarray], durations_ms: Sequence[int] | int, fmt: str = "GIF") -> bytes:
    """Encode ``frames`` (each (H, W, 3) uint8, all the same shape) as an animation
    that loops; ``durations_ms``: one display time per frame [ms], or one for all.
    ``fmt``: a value of :data:`VIDEO_FORMATS`."""
    from PIL import Image

    if not frames:
        raise ValueError("a video needs at least one frame")
    shape = np.asarray(frames[0]).shape
    if len(shape) != 3 or shape[2] != 3 or any(np.asarray(f).shape != shape for f in frames):
        raise ValueError(f"video frames must all be (H, W, 3) of one shape; the first is {shape}")
    if isinstance(durations_ms, int):
        durations = [durations_ms] * len(frames)
    else:
        durations = [int(d) for d in durations_ms]
    if len(durations) != len(frames) or min(durations) <= 0:
        raise ValueError("give one positive duration [ms] per frame")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    options: dict = {"quality": 80, "method": 4} if fmt == "WEBP" else {"optimize": False, "disposal": 1}
    buf = io.BytesIO()
    images[0].save(buf, format=fmt, save_all=True, append_images=images[1:], duration=durations, loop=0, **options)
    return buf.getvalue()


def save_video(path: str | Path, frames: Sequence[np.ndarray], durations_ms: Sequence[int] | int) -> Path:
    """Write ``frames`` to ``path`` as an animation in the format its suffix names
    (``.gif`` or ``.webp``), atomically; returns the path."""
    path = Path(path)
    fmt = VIDEO_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise OutputError(f"cannot write a video to {path}: the file name must end in {' or '.join(VIDEO_FORMATS)}")
    return atomic_write_bytes(path, encode_video(frames, durations_ms, fmt))
