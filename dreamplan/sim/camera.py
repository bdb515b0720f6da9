"""The workspace camera: observations (RGB-D + joints) and renders of the scene.

Observation resolution: ``OBS_SIZE`` = 96 px square. The camera frames the block
workspace (about 0.45 m across at the table), so one pixel is about 5 mm on the
table and a 3.5 cm cube covers about 7 x 7 pixels: enough for a sub-pixel readout
to reach the ~3 mm actor precision the published method reports, while keeping
stored demonstrations and CPU training affordable (see docs/scene.md).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from dreamplan._deps import mujoco as _mujoco
from dreamplan.errors import DreamplanError

__all__ = [
    "RenderError",
    "Observation",
    "CameraModel",
    "Viewed",
    "OBS_SIZE",
    "MIN_SCENE_GEOMS",
    "DEPTH_MAX_M",
    "CAMERA_VECTOR_DIM",
    "observe",
    "render_rgb",
    "add_render_noise",
    "visible_pixels",
]

OBS_SIZE = 96  #: default observation side [px]
DEPTH_MAX_M = 2.0  #: depth cap [m]; depth is stored as metres / DEPTH_MAX_M in [0, 1]
CAMERA_VECTOR_DIM = 13  #: :meth:`CameraModel.vector`: position (3), rotation (9, row-major), tan(fovy / 2)
_NOISE_STREAM = 0x4015E  # seeds render noise (with the scene seed and the frame)


class Viewed(Protocol):
    """What the camera needs of a simulation (:class:`dreamplan.sim.simulator.Sim` has
    it): the MuJoCo ``model`` and ``data``, the workspace camera's id, the scene seed,
    the render noise [grey levels], the observations taken since reset, the arm's
    joint angles [rad] and the gripper opening in [0, 1], and each block's geom id."""

    model: Any
    data: Any
    camera: int
    seed: int | None
    render_noise: float
    frames_observed: int
    block_geom: dict[str, int]

    @property
    def arm_q(self) -> np.ndarray: ...

    @property
    def gripper_opening(self) -> float: ...


@dataclass(frozen=True)
class Observation:
    """What the robot sees: rgb (H, W, 3) uint8, depth (H, W) float32 in [0, 1]
    (metres / 2, capped at 2 m), joints (8,) = 7 arm angles [rad] + gripper opening in [0, 1],
    and the calibration of the camera that took it (None: unknown, the default scene's)."""

    rgb: np.ndarray
    depth: np.ndarray
    joints: np.ndarray
    camera: "CameraModel | None" = None


@dataclass(frozen=True)
class CameraModel:
    """The workspace camera's calibration: what a robot knows about its own camera.

    position (3,) [m] and rotation (3, 3) (columns: the camera's x right, y up and
    z backwards axes in the world frame; it looks along -z), vertical field of view
    ``fovy_deg`` [deg]. Pixels are square; (u, v) = (column, row) from the top left.
    """

    position: np.ndarray
    rotation: np.ndarray
    fovy_deg: float

    @classmethod
    def from_sim(cls, sim: Viewed) -> "CameraModel":
        """The calibration of ``sim``'s workspace camera (no object poses involved)."""
        c = sim.camera
        return cls(sim.data.cam_xpos[c].copy(), sim.data.cam_xmat[c].reshape(3, 3).copy(), float(sim.model.cam_fovy[c]))

    def vector(self) -> np.ndarray:
        """(CAMERA_VECTOR_DIM,) float32: position [m], rotation row-major, tan(fovy / 2);
        the camera input of the planner's graphs."""
        return np.concatenate(
            [
                np.asarray(self.position, np.float64).ravel(),
                np.asarray(self.rotation, np.float64).ravel(),
                [np.tan(np.radians(self.fovy_deg) / 2)],
            ]
        ).astype(np.float32)

    def as_dict(self) -> dict:
        """JSON-ready record: position [3 floats, m], rotation [9 floats, row-major 3 x 3,
        columns = camera x right, y up, z backwards in the world], fovy_deg."""
        return {
            "position": [round(float(v), 7) for v in self.position],
            "rotation": [round(float(v), 7) for v in np.asarray(self.rotation).reshape(9)],
            "fovy_deg": round(float(self.fovy_deg), 6),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        """The calibration of an :meth:`as_dict` record."""
        try:
            pos = np.asarray(d["position"], float).reshape(3)
            rot = np.asarray(d["rotation"], float).reshape(3, 3)
            fovy = float(d["fovy_deg"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DreamplanError(
                f"malformed camera record ({type(exc).__name__}: {exc}); it needs position "
                "(3 numbers), rotation (9 numbers) and fovy_deg"
            ) from None
        return cls(pos, rot, fovy)

    def focal_px(self, size: int) -> float:
        """Focal length [px] for a ``size`` x ``size`` image."""
        return (size / 2) / float(np.tan(np.radians(self.fovy_deg) / 2))

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """World points (H, W, 3) [m] of an observation's depth map (H, W) in [0, 1]."""
        h, w = depth.shape
        f = self.focal_px(h)
        u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        d = np.asarray(depth, np.float64) * DEPTH_MAX_M
        pc = np.stack([(u - w / 2) / f * d, -(v - h / 2) / f * d, -d], -1)
        return pc @ self.rotation.T + self.position

    def project(self, points: np.ndarray, size: int) -> np.ndarray:
        """Pixel coordinates (N, 2) (u, v) of world points (N, 3) [m] in a ``size`` px image."""
        pc = (np.atleast_2d(points) - self.position) @ self.rotation
        f = self.focal_px(size)
        z = np.maximum(-pc[:, 2], 1e-9)
        return np.stack([size / 2 + f * pc[:, 0] / z, size / 2 - f * pc[:, 1] / z], -1)


class RenderError(DreamplanError):
    """Rendering is impossible in this process (no OpenGL context)."""


_RENDERERS: dict[tuple[int, int], object] = {}
#: per model, the renderer whose OpenGL context and MuJoCo render context every other
#: size of that model draws with (one context per model: a second one costs about 20 ms of CPU)
_CONTEXTS: dict[int, object] = {}
#: room a renderer's scene makes for geoms at least (mujoco.Renderer's default is 10000:
#: allocating that costs about 25 ms of CPU per renderer; the tabletop draws about 20)
MIN_SCENE_GEOMS = 1000
#: what :func:`_shared_view` borrows of a ``mujoco.Renderer`` (the attributes its
#: ``render`` reads); a MuJoCo whose renderer lacks one gets a renderer of its own instead
_RENDERER_STATE = ("_gl_context", "_mjr_context", "_width", "_height", "_model", "_scene", "_scene_option", "_rect")


def _scene_geoms(model: Any) -> int:
    """Geoms a renderer's scene makes room for: twice what ``model`` can draw (geoms,
    sites, tendon segments, bodies' frames, flex elements, skins), at least
    :data:`MIN_SCENE_GEOMS`; a fuller scene gets a larger one (:func:`_updated`)."""
    drawable = model.ngeom + model.nsite + model.ntendon + model.nwrap + model.nbody + model.nflexelem + model.nskin
    return max(MIN_SCENE_GEOMS, 2 * int(drawable))


_VIEW_CLASSES: dict[Any, type] = {}


def _view_class(renderer: Any) -> type:
    """``renderer`` (``mujoco.Renderer``) whose ``close`` only forgets the contexts it
    borrowed (they are its owner's to free); made once per renderer class."""
    cls = _VIEW_CLASSES.get(renderer)
    if cls is None:

        def close(self: Any) -> None:
            self._mjr_context = None
            self._gl_context = None

        cls = _VIEW_CLASSES[renderer] = type("_SharedView", (renderer,), {"close": close})
    return cls


def _shared_view(owner: Any, size: int, max_geom: int) -> Any:
    """A ``size`` x ``size`` renderer that draws with ``owner``'s OpenGL and MuJoCo render
    contexts (its own scene, option and viewport): the same pixels as a renderer of its
    own, without a second context. None when ``owner`` cannot lend them (another MuJoCo
    renderer layout, or its offscreen buffer is smaller than ``size``)."""
    mj = _mujoco()
    ctx = getattr(owner, "_mjr_context", None)
    if ctx is None or not all(hasattr(owner, a) for a in _RENDERER_STATE):
        return None
    if size > min(int(ctx.offWidth), int(ctx.offHeight)):
        return None

    cls: Any = _view_class(type(owner))
    view = object.__new__(cls)
    view.__dict__.update({a: getattr(owner, a) for a in _RENDERER_STATE[:2]})
    view._width = view._height = size
    view._model = owner._model
    view._scene = mj.MjvScene(model=owner._model, maxgeom=max_geom)
    view._scene_option = mj.MjvOption()
    view._rect = mj.MjrRect(0, 0, size, size)
    view._depth_rendering = False
    view._segmentation_rendering = False
    return view


def _forget(key: tuple[int, int]) -> None:
    """Drop the renderer of ``key``; it is closed unless it holds its model's contexts."""
    r = _RENDERERS.pop(key)
    if _CONTEXTS.get(key[0]) is not r:
        r.close()  # type: ignore[attr-defined]


def _renderer(sim: Viewed, size: int, max_geom: int | None = None):
    """One renderer per (model, size) per process, all sizes of a model drawing with one
    OpenGL context (the first one in a process costs about 30 ms of CPU, each further
    renderer about 5 ms: its scene)."""
    mj = _mujoco()
    key = (id(sim.model), size)
    r = _RENDERERS.get(key)
    if r is None:
        for k in [k for k in _RENDERERS if k[0] != id(sim.model)]:
            _forget(k)
        for m in [m for m in _CONTEXTS if m != id(sim.model)]:
            _CONTEXTS.pop(m).close()  # type: ignore[attr-defined]
        sim.model.vis.quality.offsamples = 0
        sim.model.vis.global_.offwidth = max(sim.model.vis.global_.offwidth, size)
        sim.model.vis.global_.offheight = max(sim.model.vis.global_.offheight, size)
        geoms = max_geom or _scene_geoms(sim.model)
        owner = _CONTEXTS.get(id(sim.model))
        r = _shared_view(owner, size, geoms) if owner is not None else None
        if r is None:
            try:
                r = mj.Renderer(sim.model, height=size, width=size, max_geom=geoms)
            except Exception as exc:  # mujoco.FatalError when no GL context can be made
                raise RenderError(
                    f"cannot create an OpenGL context to render ({exc}); on a machine without a "
                    f"display set MUJOCO_GL=egl before MuJoCo is imported (now: MUJOCO_GL="
                    f"{os.environ.get('MUJOCO_GL', 'unset')})"
                ) from exc
            if owner is None:
                _CONTEXTS[id(sim.model)] = r
        r.scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = False
        r.scene.flags[mj.mjtRndFlag.mjRND_REFLECTION] = False
        _RENDERERS[key] = r
    return r


def _updated(sim: Viewed, size: int):
    """The renderer of ``size`` with the scene of ``sim`` from its camera; a scene that
    filled its renderer's room is drawn again by one with ten times the room (no geom
    is ever left out)."""
    r = _renderer(sim, size)
    r.update_scene(sim.data, camera=sim.camera)
    while r.scene.ngeom >= r.scene.maxgeom:
        _forget((id(sim.model), size))
        r = _renderer(sim, size, max_geom=10 * r.scene.maxgeom)
        r.update_scene(sim.data, camera=sim.camera)
    return r


def render_rgb(sim: Viewed, size: int) -> np.ndarray:
    """(size, size, 3) uint8 image from the workspace camera."""
    r = _updated(sim, size)
    r.disable_depth_rendering()
    return r.render().copy()


def _rgb_and_depth(r: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """The colour image (H, W, 3) uint8 and the depth (H, W) float32 [m] of one render of
    ``r``'s scene (``mujoco.Renderer.render`` draws the scene once for each): the same
    pixels and the same depth, converted from the depth buffer as MuJoCo's renderer
    does. None when ``r`` lacks the contexts and viewport read here."""
    mj = _mujoco()
    ctx, rect = getattr(r, "_mjr_context", None), getattr(r, "_rect", None)
    if ctx is None or rect is None or not hasattr(r, "_gl_context"):
        return None
    if r._gl_context:
        r._gl_context.make_current()
    rgb = np.empty((rect.height, rect.width, 3), np.uint8)
    z = np.empty((rect.height, rect.width), np.float32)
    mj.mjr_render(rect, r.scene, ctx)
    mj.mjr_readPixels(rgb, z, rect, ctx)
    extent = r.model.stat.extent
    znear, zfar = np.float32(r.model.vis.map.znear * extent), np.float32(r.model.vis.map.zfar * extent)
    z64 = z.astype(np.float64)
    if r.scene.camera[0].orthographic:
        z64 = zfar - z64 * (zfar - znear)
    else:
        c = np.float32(-0.5) * (-(zfar + znear) / (zfar - znear)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * zfar * znear) / (zfar - znear))
        z64 = d / (z64 + c)
    depth = z64.astype(np.float32)
    if r._gl_context:
        rgb, depth = np.flipud(rgb).copy(), np.flipud(depth).copy()
    return rgb, depth


def add_render_noise(rgb: np.ndarray, std: float, seed: int, frame: int) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 plus gaussian noise of ``std`` grey levels per pixel and
    channel, rounded and clipped; the noise is a pure function of (``seed``, ``frame``)."""
    if std <= 0:
        return rgb
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _NOISE_STREAM, int(frame)]))
    noisy = rgb.astype(np.float32) + rng.normal(0.0, std, rgb.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def observe(sim: Viewed, size: int | None = None) -> Observation:
    """RGB-D observation plus joint state (see :class:`Observation`). The RGB carries
    the scene's render noise (``sim.render_noise``), seeded by the scene seed (0 for a
    scene file) and the number of observations since reset."""
    size = size or OBS_SIZE
    r = _updated(sim, size)
    both = _rgb_and_depth(r)
    if both is None:  # a MuJoCo renderer without the parts read here: one render each
        r.disable_depth_rendering()
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth_m = r.render()
        r.disable_depth_rendering()
    else:
        rgb, depth_m = both
    frame = sim.frames_observed
    sim.frames_observed += 1
    rgb = add_render_noise(rgb, sim.render_noise, sim.seed or 0, frame)
    depth = np.clip(depth_m / DEPTH_MAX_M, 0.0, 1.0).astype(np.float32)
    joints = np.concatenate([sim.arm_q, [sim.gripper_opening]]).astype(np.float32)
    return Observation(rgb, depth, joints, CameraModel.from_sim(sim))


def visible_pixels(sim: Viewed, size: int | None = None) -> dict[str, int]:
    """How many pixels of each block the workspace camera sees (segmentation render)."""
    mj = _mujoco()
    r = _updated(sim, size or OBS_SIZE)
    r.enable_segmentation_rendering()
    seg = r.render()
    r.disable_segmentation_rendering()
    is_geom = seg[..., 1] == int(mj.mjtObj.mjOBJ_GEOM)
    return {c: int((is_geom & (seg[..., 0] == g)).sum()) for c, g in sim.block_geom.items()}
