"""Pictures for people: PNG files, contact sheets, depth maps as grey images."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dreamplan.io import atomic_write_bytes, is_stdout, note_written, write_stdout_bytes

__all__ = [
    "save_png",
    "save_pngs",
    "PNG_WRITERS",
    "encode_png",
    "repeat_pixels",
    "PNG_LEVEL",
    "contact_sheet",
    "depth_to_rgb",
    "STEPS_PER_ROW",
    "BLANK_GREY",
    "plan_rows",
    "grid_sheet",
    "plan_sheet",
    "row_labels",
]

STEPS_PER_ROW = 5  #: steps per row of a plan's contact sheet: one placement (align .. release)
BLANK_GREY = 238  #: grey level of the empty tiles that pad a row of a contact sheet


def repeat_pixels(image: np.ndarray, ky: int, kx: int | None = None) -> np.ndarray:
    """``image`` (H, W) or (H, W, C) with every pixel repeated ``ky`` times down and
    ``kx`` (default ``ky``) times across: (H ky, W kx[, C]), of its dtype. What
    ``np.kron`` with a block of ones gives, at a quarter of its cost."""
    a = np.asarray(image)
    return np.repeat(np.repeat(a, ky, axis=0), ky if kx is None else kx, axis=1)


def depth_to_rgb(depth: np.ndarray) -> np.ndarray:
    """Grey-scale (H, W, 3) uint8 picture of a [0, 1] depth map, near = bright."""
    d = np.asarray(depth, dtype=float)
    lo, hi = float(d.min()), float(d.max())
    v = 1.0 - (d - lo) / max(hi - lo, 1e-6)
    return np.repeat((v * 255).astype(np.uint8)[..., None], 3, axis=2)


#: zlib level of the PNGs written: 3 takes a third of the CPU of PIL's default (6), the
#: files about 30 % larger (lossless either way: the same pixels)
PNG_LEVEL = 3
_PNG_COLOUR_TYPES = {1: 0, 3: 2, 4: 6}  #: channels -> PNG colour type (grey, RGB, RGBA)


def encode_png(image: np.ndarray) -> bytes:
    """The PNG file of an (H, W, 3) uint8 image ((H, W) grey and (H, W, 4) RGBA too):
    every row filtered with PNG's "Up" filter (the difference to the row above; the
    pictures' pixel-repeated rows then compress to almost nothing), deflated at
    :data:`PNG_LEVEL`. Plain numpy and zlib, no imaging library."""
    import struct
    import zlib

    a = np.asarray(image)
    if a.dtype != np.uint8:
        a = a.astype(np.uint8)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or a.shape[2] not in _PNG_COLOUR_TYPES or 0 in a.shape:
        raise ValueError(f"a PNG is written from an (H, W), (H, W, 3) or (H, W, 4) image, got shape {a.shape}")
    h, w, c = a.shape
    rows = np.ascontiguousarray(a).reshape(h, w * c)
    up = np.empty((h, w * c + 1), np.uint8)
    up[:, 0] = 2  # filter type "Up"
    up[:, 1:] = rows
    up[1:, 1:] -= rows[:-1]  # modulo 256

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    header = struct.pack(">IIBBBBB", w, h, 8, _PNG_COLOUR_TYPES[c], 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(up.tobytes(), PNG_LEVEL))
        + chunk(b"IEND", b"")
    )


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG (:func:`encode_png`), atomically (``-``: to
    stdout, which must not be a terminal)."""
    data = encode_png(image)
    if is_stdout(path):
        write_stdout_bytes(data, "PNG")
        return Path(path)
    return atomic_write_bytes(Path(path), data)


#: threads that encode and write a batch of PNGs (:func:`save_pngs`): zlib and the disk's
#: flushes run outside Python's lock, so the files of a batch are written side by side
PNG_WRITERS = 4


def save_pngs(pictures: Sequence[tuple[str | Path, np.ndarray]]) -> list[Path]:
    """Write every (path, (H, W, 3) uint8 image) of ``pictures`` as :func:`save_png`
    does, atomically, the batch recorded in its claimed output directory once before
    any is created (:func:`dreamplan.io.note_written`), encoded and written by
    :data:`PNG_WRITERS` threads; returns the paths in order. The first picture that
    cannot be written raises (:class:`~dreamplan.errors.OutputError`), after the others
    have been tried."""
    from concurrent.futures import ThreadPoolExecutor

    paths = [Path(p) for p, _ in pictures]
    if len(paths) < 2 or any(is_stdout(p) for p in paths):
        return [save_png(p, image) for p, image in pictures]
    note_written(*paths)
    with ThreadPoolExecutor(min(PNG_WRITERS, len(paths)), thread_name_prefix="png") as pool:
        done = [pool.submit(save_png, p, image) for p, image in pictures]
    return [d.result() for d in done]


def contact_sheet(
    images: list[np.ndarray],
    captions: list[str],
    *,
    scale: int = 3,
    columns: int | None = None,
    title: str | None = None,
) -> np.ndarray:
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


def plan_rows(subgoals: list, per_row: int = STEPS_PER_ROW) -> list[list[int]]:
    """The 0-based step indices of a plan laid out in rows: a row ends after each
    ``release`` (one placement per row) and after ``per_row`` steps, whichever comes
    first; a plan of no steps is one empty row. ``subgoals``: anything with a ``verb``
    (:class:`~dreamplan.tasks.Subgoal`)."""
    if per_row < 1:
        raise ValueError(f"per_row must be at least 1, got {per_row}")
    rows: list[list[int]] = [[]]
    for i, sg in enumerate(subgoals):
        if len(rows[-1]) == per_row:
            rows.append([])
        rows[-1].append(i)
        if sg.verb == "release" and i < len(subgoals) - 1:
            rows.append([])
    return rows


def grid_sheet(rows: list[list[tuple[np.ndarray, str]]], *, scale: int = 1, title: str | None = None) -> np.ndarray:
    """A contact sheet of rows of (image, caption) pairs (see :func:`contact_sheet`), each
    row padded to the longest with blank tiles (:data:`BLANK_GREY`) of the first image's
    size."""
    rows = [r for r in rows if r]
    if not rows:
        raise ValueError("grid_sheet needs at least one image")
    cols = max(len(r) for r in rows)
    blank = np.full_like(np.asarray(rows[0][0][0], np.uint8), BLANK_GREY)
    images: list[np.ndarray] = []
    captions: list[str] = []
    for r in rows:
        images += [im for im, _ in r] + [blank] * (cols - len(r))
        captions += [cap for _, cap in r] + [""] * (cols - len(r))
    return contact_sheet(images, captions, scale=scale, columns=cols, title=title)


def plan_sheet(
    lead: np.ndarray,
    lead_caption: str,
    tiles: list[np.ndarray],
    captions: list[str],
    subgoals: list,
    *,
    scale: int = 1,
    title: str | None = None,
    per_row: int = STEPS_PER_ROW,
) -> np.ndarray:
    """The contact sheet of a plan: the picture ``lead`` (the current observation) first,
    then one tile per step in rows of :func:`plan_rows` (one placement per row, at most
    ``per_row`` steps), so a plan of 15 steps is three rows of 1 + 5 tiles. A row after
    the first starts with a blank tile captioned with its placement (``placement 2:
    green on red``; ``again: green on red`` for executed steps that try the placement
    of the row before once more). ``tiles``/``captions``/``subgoals``: one per step,
    in order."""
    if not len(tiles) == len(captions) == len(subgoals):
        raise ValueError(
            f"plan_sheet needs one tile, caption and subgoal per step; got {len(tiles)}, "
            f"{len(captions)} and {len(subgoals)}"
        )
    blank = np.full_like(np.asarray(lead, np.uint8), BLANK_GREY)
    rows: list[list[tuple[np.ndarray, str]]] = []
    layout = plan_rows(subgoals, per_row)
    for r, (idx, label) in enumerate(zip(layout, row_labels(subgoals, layout))):
        head = (lead, lead_caption) if r == 0 else (blank, label)
        rows.append([head] + [(tiles[i], captions[i]) for i in idx])
    return grid_sheet(rows, scale=scale, title=title)


def row_labels(subgoals: list, rows: list[list[int]]) -> list[str]:
    """The caption of each row of :func:`plan_rows` ``rows``: "placement N:\\nX on Y"
    (its release), "placement N (continued)" for a row without one, and "again:\\nX on
    Y" for a row that tries the placement of the row before once more (executed steps
    after a failure; a plan never repeats a placement)."""
    labels, placement, new_placement, last = [], 1, True, None
    for idx in rows:
        release = next((subgoals[i] for i in idx if subgoals[i].verb == "release"), None)
        said = (release.with_obj, release.to_obj) if release is not None and release.with_obj else None
        what = f":\n{said[0]} on {said[1]}" if said else ""
        again = said is not None and said == last
        labels.append(
            ("again" + what) if again else f"placement {placement}" + (what if new_placement else " (continued)")
        )
        new_placement = release is not None
        placement += int(new_placement and not again)
        last = said if said is not None else last
    return labels
