"""Pictures for people: PNG files, contact sheets, depth maps as grey images."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dreamplan.io import atomic_write_bytes, is_stdout, write_stdout_bytes

__all__ = ["save_png", "contact_sheet", "depth_to_rgb"]


def depth_to_rgb(depth: np.ndarray) -> np.ndarray:
    """Grey-scale (H, W, 3) uint8 picture of a [0, 1] depth map, near = bright."""
    d = np.asarray(depth, dtype=float)
    lo, hi = float(d.min()), float(d.max())
    v = 1.0 - (d - lo) / max(hi - lo, 1e-6)
    return np.repeat((v * 255).astype(np.uint8)[..., None], 3, axis=2)


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically (``-``: to stdout, which must not
    be a terminal)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, format="PNG")
    if is_stdout(path):
        write_stdout_bytes(buf.getvalue(), "PNG")
        return Path(path)
    return atomic_write_bytes(Path(path), buf.getvalue())


def contact_sheet(images: list[np.ndarray], captions: list[str], *, scale: int = 3,
                  columns: int | None = None, title: str | None = None) -> np.ndarray:
    """Tile images (each (H, W, 3) uint8) left to right with a caption (at most two
    lines) under each, ``columns`` per row; an optional ``title`` above, wrapped."""
    import textwrap

    from PIL import Image, ImageDraw, ImageFont

    if not images:
        raise ValueError("contact_sheet needs at least one image")
    h, w = images[0].shape[:2]
    H, W = h * scale, w * scale
    cols = columns or len(images)
    rows = (len(images) + cols - 1) // cols
    cap_h = 34
    width = cols * (W + 6) + 6
    title_lines = textwrap.wrap(title, max(20, (width - 12) // 6)) if title else []
    top = 15 * len(title_lines) + (6 if title_lines else 0)
    sheet = Image.new("RGB", (width, top + rows * (H + cap_h + 6) + 6), (245, 245, 245))
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default()
    for k, line in enumerate(title_lines):
        draw.text((8, 6 + 15 * k), line, fill=(20, 20, 20), font=font)
    for i, (img, cap) in enumerate(zip(images, captions)):
        r, c = divmod(i, cols)
        x, y = 6 + c * (W + 6), top + 6 + r * (H + cap_h + 6)
        tile = Image.fromarray(np.asarray(img, dtype=np.uint8)).resize((W, H), Image.NEAREST)
        sheet.paste(tile, (x, y))
        for k, line in enumerate(cap.split("\n")[:2]):
            draw.text((x + 2, y + H + 3 + 15 * k), line, fill=(20, 20, 20), font=font)
    return np.asarray(sheet)
