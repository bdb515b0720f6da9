"""Rendering the workspace camera, and pictures for people (PNGs, contact sheets).

Observation resolution: ``OBS_SIZE`` = 96 px square. The camera frames the block
workspace (about 0.45 m across at the table), so one pixel is about 5 mm on the
table and a 3.5 cm cube covers about 7 x 7 pixels: enough for a sub-pixel readout
to reach the ~3 mm actor precision the published method reports, while keeping
stored demonstrations and CPU training affordable (see docs/scene.md).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._deps import mujoco as _mujoco
from .errors import DreamplanError
from .io import atomic_write_bytes

if TYPE_CHECKING:  # pragma: no cover
    from .sim import Observation, Sim

__all__ = ["RenderError", "OBS_SIZE", "DEPTH_MAX_M", "observe", "render_rgb", "visible_pixels", "save_png", "contact_sheet", "depth_to_rgb"]

OBS_SIZE = 96  #: default observation side [px]
DEPTH_MAX_M = 2.0  #: depth cap [m]; depth is stored as metres / DEPTH_MAX_M in [0, 1]

class RenderError(DreamplanError):
    """Rendering is impossible in this process (no OpenGL context)."""


_RENDERERS: dict[tuple[int, int], object] = {}


def _renderer(sim: "Sim", size: int):
    """One renderer per (model, size) per process: creating one costs ~0.2-0.4 s."""
    mj = _mujoco()
    key = (id(sim.model), size)
    r = _RENDERERS.get(key)
    if r is None:
        for k in [k for k in _RENDERERS if k[0] != id(sim.model)]:
            _RENDERERS.pop(k).close()  # type: ignore[attr-defined]
        sim.model.vis.quality.offsamples = 0
        sim.model.vis.global_.offwidth = max(sim.model.vis.global_.offwidth, size)
        sim.model.vis.global_.offheight = max(sim.model.vis.global_.offheight, size)
        try:
            r = mj.Renderer(sim.model, height=size, width=size)
        except Exception as exc:  # mujoco.FatalError when no GL context can be made
            raise RenderError(
                f"cannot create an OpenGL context to render ({exc}); on a machine without a "
                f"display set MUJOCO_GL=egl before MuJoCo is imported (now: MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL', 'unset')})"
            ) from exc
        r.scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = False
        r.scene.flags[mj.mjtRndFlag.mjRND_REFLECTION] = False
        _RENDERERS[key] = r
    return r


def render_rgb(sim: "Sim", size: int) -> np.ndarray:
    """(size, size, 3) uint8 image from the workspace camera."""
    r = _renderer(sim, size)
    r.disable_depth_rendering()
    r.update_scene(sim.data, camera=sim.camera)
    return r.render().copy()


def observe(sim: "Sim", size: int | None = None) -> "Observation":
    """RGB-D observation plus joint state (see :class:`dreamplan.sim.Observation`)."""
    from .sim import Observation

    size = size or OBS_SIZE
    rgb = render_rgb(sim, size)
    r = _renderer(sim, size)
    r.enable_depth_rendering()
    r.update_scene(sim.data, camera=sim.camera)
    depth = np.clip(r.render() / DEPTH_MAX_M, 0.0, 1.0).astype(np.float32)
    r.disable_depth_rendering()
    joints = np.concatenate([sim.arm_q, [sim.gripper_opening]]).astype(np.float32)
    return Observation(rgb, depth, joints)


def visible_pixels(sim: "Sim", size: int | None = None) -> dict[str, int]:
    """How many pixels of each block the workspace camera sees (segmentation render)."""
    mj = _mujoco()
    r = _renderer(sim, size or OBS_SIZE)
    r.enable_segmentation_rendering()
    r.update_scene(sim.data, camera=sim.camera)
    seg = r.render()
    r.disable_segmentation_rendering()
    is_geom = seg[..., 1] == int(mj.mjtObj.mjOBJ_GEOM)
    return {c: int((is_geom & (seg[..., 0] == g)).sum()) for c, g in sim.block_geom.items()}


def depth_to_rgb(depth: np.ndarray) -> np.ndarray:
    """Grey-scale (H, W, 3) uint8 picture of a [0, 1] depth map, near = bright."""
    d = np.asarray(depth, dtype=float)
    lo, hi = float(d.min()), float(d.max())
    v = 1.0 - (d - lo) / max(hi - lo, 1e-6)
    return np.repeat((v * 255).astype(np.uint8)[..., None], 3, axis=2)


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, format="PNG")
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
