"""How the tabletop looks: table, floor, lights, camera placement, block shades and
render noise, as one frozen value (:class:`Look`) and the envelopes it is drawn from.

``Look.default()`` is the scene as it always looked (the seeded MJCF is byte-identical
with it). ``Look.random(rng)`` draws from the TRAINING envelope; ``Look.held_out(rng,
family)`` draws evaluation looks: one family (``table``, ``light``, ``camera``,
``block``) changed from the default, either inside the envelope but in values training
never draws, or (``outside=True``) just outside it.

"Never drawn" is guaranteed by construction: the range of every continuous parameter
is cut into ``N_CELLS`` equal cells; training draws only from the cells whose index
``k % 5 != HELD_OUT_CELL`` (16 of 20), held-out looks only from the other four
(every cell shrunk by ``CELL_MARGIN`` on both sides, so rounding a drawn value never
moves it across a border). The envelope's numbers live here and only here (docs/scene.md tabulates them).

Units: colours are rgb in [0, 1]; angles [deg]; offsets [m]; render noise is the
standard deviation of a per-pixel gaussian in grey levels of 255.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from dreamplan.errors import DreamplanError
from dreamplan.tasks import COLOURS

__all__ = [
    "BLOCK_RGBA",
    "CAMERA_FOVY",
    "LOOK_MODES",
    "FAMILIES",
    "TEXTURES",
    "ENVELOPE",
    "OUTSIDE",
    "N_CELLS",
    "HELD_OUT_CELL",
    "CELL_MARGIN",
    "MIXED_DEFAULT_SHARE",
    "is_held_out_value",
    "LookError",
    "Look",
    "look_rng",
    "camera_rotation_offset",
    "camera_angles_of",
    "hsv",
    "block_shade",
]

# --- today's look (Look.default()) -------------------------------------------------
BLOCK_RGBA: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.12, 0.10, 1.0),
    "green": (0.12, 0.70, 0.20, 1.0),
    "yellow": (0.95, 0.85, 0.10, 1.0),
    "blue": (0.12, 0.25, 0.90, 1.0),
}
CAMERA_FOVY = 48.0  #: vertical field of view of the default look [deg]
_TABLE_RGB = (0.62, 0.52, 0.40)
_FLOOR_RGB = (0.35, 0.36, 0.38)
_SUN_DIR = (-0.2, 0.0, -1.0)
_SUN_DIFFUSE = 0.6
_HEADLIGHT = (0.35, 0.45)  # ambient, diffuse

# --- the training envelope ---------------------------------------------------------
TEXTURES: tuple[str, ...] = ("none", "checker", "gradient", "speckle")  #: table surface kinds
FAMILIES: tuple[str, ...] = ("table", "light", "camera", "block")  #: held-out look families
LOOK_MODES: tuple[str, ...] = ("default", "random", "mixed")  #: what ``--looks`` accepts
MIXED_DEFAULT_SHARE = 0.25  #: share of default-look episodes in a ``mixed`` collection

#: parameter -> (low, high). Hue and azimuth wrap around; the others are clipped.
ENVELOPE: dict[str, tuple[float, float]] = {
    "table_hue_deg": (0.0, 360.0),
    "table_saturation": (0.0, 0.40),
    "table_value": (0.25, 0.95),
    "table_texture_contrast": (-0.15, 0.15),  # value of the texture's second colour minus the first
    "table_texture_repeat": (4.0, 12.0),  # texture repeats per metre
    "floor_value": (0.15, 0.60),
    "floor_saturation": (0.0, 0.15),
    "light_count": (1, 3),
    "light_tilt_deg": (0.0, 35.0),  # from straight down
    "light_azimuth_deg": (0.0, 360.0),
    "light_diffuse_total": (0.30, 0.90),  # summed over the directional lights
    "headlight_ambient": (0.20, 0.50),
    "headlight_diffuse": (0.25, 0.60),
    "camera_offset_m": (-0.05, 0.05),  # per world axis
    "camera_angle_deg": (-5.0, 5.0),  # yaw, pitch, roll about the camera's own axes
    "camera_fovy_deg": (40.0, 56.0),
    "block_hue_deg": (-8.0, 8.0),  # shift of each block's hue from its colour
    "block_saturation_scale": (0.75, 1.0),
    "block_value_scale": (0.75, 1.10),
    "render_noise": (0.0, 3.0),  # per-pixel gaussian std [grey levels of 255]
}

#: just outside the envelope (held-out looks with outside=True): parameter -> bands
OUTSIDE: dict[str, tuple[tuple[float, float], ...]] = {
    "table_value": ((0.06, 0.17),),
    "table_saturation": ((0.50, 0.65),),
    "light_diffuse_total": ((0.08, 0.20), (1.10, 1.40)),
    "light_tilt_deg": ((45.0, 60.0),),
    "camera_offset_m": ((-0.08, -0.06), (0.06, 0.08)),
    "camera_angle_deg": ((-8.0, -6.5), (6.5, 8.0)),
    "camera_fovy_deg": ((36.0, 39.0), (57.0, 60.0)),
    "block_hue_deg": ((-15.0, -11.0), (11.0, 15.0)),
    "block_value_scale": ((0.50, 0.65),),
}

N_CELLS = 20  #: cells per continuous parameter range
HELD_OUT_CELL = 3  #: cells k with k % 5 == HELD_OUT_CELL are drawn only by held-out looks
CELL_MARGIN = 0.02  #: every cell is shrunk by this fraction of its width on each side before drawing
_LOOK_STREAM = 0x100C  # seeds the look generator (the layout uses another stream)


class LookError(DreamplanError):
    """A look that cannot be built: unknown mode or family, or a malformed look record."""


def hsv(rgb) -> tuple[float, float, float]:
    """(hue [deg] in [0, 360), saturation, value) of an rgb triple in [0, 1]."""
    h, s, v = colorsys.rgb_to_hsv(*(float(x) for x in rgb[:3]))
    return h * 360.0, s, v


def _rgb(h_deg: float, s: float, v: float) -> tuple[float, float, float]:
    r, g, b = colorsys.hsv_to_rgb((h_deg / 360.0) % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1)))
    return (round(r, 5), round(g, 5), round(b, 5))


def block_shade(colour: str, shade: tuple[float, float, float]) -> tuple[float, float, float]:
    """The rgb of block ``colour`` under ``shade`` = (hue shift [deg], saturation scale,
    value scale); the identity shade gives exactly :data:`BLOCK_RGBA`."""
    base = BLOCK_RGBA[colour][:3]
    if tuple(shade) == (0.0, 1.0, 1.0):
        return base
    h, s, v = hsv(base)
    return _rgb(h + shade[0], s * shade[1], v * shade[2])


def _cell_edges(name: str, held_out: bool) -> list[tuple[float, float]]:
    lo, hi = ENVELOPE[name]
    w = (hi - lo) / N_CELLS
    out = []
    for k in range(N_CELLS):
        if (k % 5 == HELD_OUT_CELL) == held_out:
            a, b = lo + k * w, lo + (k + 1) * w
            m = CELL_MARGIN * w
            out.append((a + m, b - m))
    return out


def _draw(rng: np.random.Generator, name: str, held_out: bool = False) -> float:
    """A value of parameter ``name``: from the training cells, or from the held-out cells."""
    cells = _cell_edges(name, held_out)
    a, b = cells[int(rng.integers(len(cells)))]
    return float(rng.uniform(a, b))


def is_held_out_value(name: str, value: float) -> bool:
    """Whether ``value`` of parameter ``name`` falls in one of its held-out cells."""
    lo, hi = ENVELOPE[name]
    if not lo <= value <= hi:
        return False
    k = min(N_CELLS - 1, int((value - lo) / (hi - lo) * N_CELLS))
    return k % 5 == HELD_OUT_CELL


def _draw_outside(rng: np.random.Generator, name: str) -> float:
    bands = OUTSIDE[name]
    a, b = bands[int(rng.integers(len(bands)))]
    return float(rng.uniform(a, b))


def _light_dir(tilt_deg: float, azimuth_deg: float) -> tuple[float, float, float]:
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    return (round(math.sin(t) * math.cos(a), 5), round(math.sin(t) * math.sin(a), 5), round(-math.cos(t), 5))


def _tilt_azimuth(d) -> tuple[float, float]:
    x, y, z = (float(v) for v in d)
    return math.degrees(math.atan2(math.hypot(x, y), -z)), math.degrees(math.atan2(y, x)) % 360.0


def camera_rotation_offset(angles_deg) -> np.ndarray:
    """(3, 3) rotation in the camera's own frame for (yaw, pitch, roll) [deg]: yaw about
    its y (up) axis, pitch about its x (right) axis, roll about its viewing axis (z)."""
    y, p, r = (math.radians(float(a)) for a in angles_deg)
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    rz = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    return ry @ rx @ rz


def camera_angles_of(rotation_offset) -> tuple[float, float, float]:
    """(yaw, pitch, roll) [deg] of a (3, 3) rotation in the camera's own frame: the
    inverse of :func:`camera_rotation_offset` (pitch within +-90 degrees)."""
    m = np.asarray(rotation_offset, float)
    pitch = math.asin(float(np.clip(-m[1, 2], -1.0, 1.0)))
    return (math.degrees(math.atan2(m[0, 2], m[2, 2])), math.degrees(pitch), math.degrees(math.atan2(m[1, 0], m[1, 1])))


@dataclass(frozen=True)
class Look:
    """Everything about the scene's appearance (nothing about its physics or layout).

    kind: where the look comes from (``default``, ``random``, ``held-out:<family>``,
    ``outside:<family>``). table_rgb, table_rgb2: the table top's colour and the
    texture's second colour; table_texture one of :data:`TEXTURES`, repeated
    ``table_texture_repeat`` times per metre; floor_rgb. lights: directional lights as
    ((dx, dy, dz) direction, diffuse intensity); headlight_ambient / headlight_diffuse:
    the camera-attached light. camera_offset (3,) [m] added to the camera position,
    camera_angles (yaw, pitch, roll) [deg] turning it about its own axes, fovy_deg.
    block_shades: per colour in ``COLOURS`` order, (hue shift [deg], saturation scale,
    value scale). render_noise: gaussian std per pixel and channel [grey levels].
    """

    kind: str
    table_rgb: tuple[float, float, float]
    table_texture: str
    table_rgb2: tuple[float, float, float]
    table_texture_repeat: float
    floor_rgb: tuple[float, float, float]
    lights: tuple[tuple[tuple[float, float, float], float], ...]
    headlight_ambient: float
    headlight_diffuse: float
    camera_offset: tuple[float, float, float]
    camera_angles: tuple[float, float, float]
    fovy_deg: float
    block_shades: tuple[tuple[float, float, float], ...]
    render_noise: float

    # -- construction -------------------------------------------------------------
    @classmethod
    def default(cls) -> "Look":
        """The scene as it always looked (renders bitwise identical to it)."""
        return cls(
            kind="default",
            table_rgb=_TABLE_RGB,
            table_texture="none",
            table_rgb2=_TABLE_RGB,
            table_texture_repeat=8.0,
            floor_rgb=_FLOOR_RGB,
            lights=((_SUN_DIR, _SUN_DIFFUSE),),
            headlight_ambient=_HEADLIGHT[0],
            headlight_diffuse=_HEADLIGHT[1],
            camera_offset=(0.0, 0.0, 0.0),
            camera_angles=(0.0, 0.0, 0.0),
            fovy_deg=CAMERA_FOVY,
            block_shades=tuple((0.0, 1.0, 1.0) for _ in COLOURS),
            render_noise=0.0,
        )

    @classmethod
    def random(cls, rng: np.random.Generator) -> "Look":
        """A look from the training envelope (every parameter changed at once)."""
        d = cls.default()
        return replace(
            d,
            kind="random",
            **_table(rng, False),
            **_light(rng, False),
            **_camera(rng, False),
            **_block(rng, False),
            render_noise=round(_draw(rng, "render_noise"), 4),
        )

    @classmethod
    def held_out(cls, rng: np.random.Generator, family: str, outside: bool = False) -> "Look":
        """An evaluation look: only ``family``'s parameters differ from the default,
        drawn from the held-out cells of the envelope (never drawn in training), or with
        ``outside`` at least one of them just outside the envelope (:data:`OUTSIDE`)."""
        if family not in FAMILIES:
            raise LookError(f"unknown look family {family!r}; choose one of {', '.join(FAMILIES)}")
        draw = {"table": _table, "light": _light, "camera": _camera, "block": _block}[family]
        changes = draw(rng, True)
        if outside:
            changes.update(_outside(rng, family, changes))
        return replace(cls.default(), kind=f"{'outside' if outside else 'held-out'}:{family}", **changes)

    # -- records --------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """JSON-ready record (lists for tuples); :meth:`from_dict` reads it back."""
        d = asdict(self)
        d["lights"] = [{"direction": list(di), "diffuse": df} for di, df in self.lights]
        d["block_shades"] = {c: list(s) for c, s in zip(COLOURS, self.block_shades)}
        for k in ("table_rgb", "table_rgb2", "floor_rgb", "camera_offset", "camera_angles"):
            d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Look":
        """The look of an :meth:`as_dict` record; :class:`LookError` naming what is wrong."""
        try:
            missing = [f.name for f in fields(cls) if f.name not in d]
            if missing:
                raise LookError(f"look record lacks {', '.join(missing)}")
            look = cls(
                kind=str(d["kind"]),
                table_rgb=_triple(d["table_rgb"]),
                table_texture=str(d["table_texture"]),
                table_rgb2=_triple(d["table_rgb2"]),
                table_texture_repeat=float(d["table_texture_repeat"]),
                floor_rgb=_triple(d["floor_rgb"]),
                lights=tuple((_triple(li["direction"]), float(li["diffuse"])) for li in d["lights"]),
                headlight_ambient=float(d["headlight_ambient"]),
                headlight_diffuse=float(d["headlight_diffuse"]),
                camera_offset=_triple(d["camera_offset"]),
                camera_angles=_triple(d["camera_angles"]),
                fovy_deg=float(d["fovy_deg"]),
                block_shades=tuple(_triple(d["block_shades"][c]) for c in COLOURS),
                render_noise=float(d["render_noise"]),
            )
        except LookError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise LookError(f"malformed look record ({type(exc).__name__}: {exc})") from None
        look.validate()
        return look

    def validate(self) -> None:
        """Raise :class:`LookError` if the look cannot be rendered as stated."""
        if self.table_texture not in TEXTURES:
            raise LookError(f"unknown table texture {self.table_texture!r}; choose one of {', '.join(TEXTURES)}")
        if not 1 <= len(self.lights) <= 8:
            raise LookError(f"a look needs 1 to 8 directional lights, got {len(self.lights)}")
        if not 1.0 < self.fovy_deg < 170.0:
            raise LookError(f"camera fovy {self.fovy_deg} deg is not a field of view (1-170)")
        if self.render_noise < 0:
            raise LookError(f"render noise must be >= 0, got {self.render_noise}")
        if len(self.block_shades) != len(COLOURS):
            raise LookError(f"a look needs a shade for each of {', '.join(COLOURS)}")

    # -- derived ----------------------------------------------------------------------
    def block_rgb(self, colour: str) -> tuple[float, float, float]:
        """The rgb of block ``colour`` in this look."""
        return block_shade(colour, self.block_shades[COLOURS.index(colour)])

    def parameters(self) -> dict[str, float]:
        """The look as named scalars in the units of :data:`ENVELOPE` (for statistics
        and checks); per-light and per-block values carry a suffix (``_1``, ``_red``)."""
        th, ts, tv = hsv(self.table_rgb)
        fh, fs, fv = hsv(self.floor_rgb)
        out: dict[str, float] = {
            "table_hue_deg": th,
            "table_saturation": ts,
            "table_value": tv,
            "table_texture_contrast": hsv(self.table_rgb2)[2] - tv,
            "table_texture_repeat": self.table_texture_repeat,
            "floor_value": fv,
            "floor_saturation": fs,
            "light_count": float(len(self.lights)),
            "light_diffuse_total": float(sum(df for _, df in self.lights)),
            "headlight_ambient": self.headlight_ambient,
            "headlight_diffuse": self.headlight_diffuse,
            "camera_fovy_deg": self.fovy_deg,
            "render_noise": self.render_noise,
        }
        for i, (di, _) in enumerate(self.lights, 1):
            out[f"light_tilt_deg_{i}"], out[f"light_azimuth_deg_{i}"] = _tilt_azimuth(di)
        for axis, v in zip("xyz", self.camera_offset):
            out[f"camera_offset_m_{axis}"] = v
        for name, v in zip(("yaw", "pitch", "roll"), self.camera_angles):
            out[f"camera_angle_deg_{name}"] = v
        for c, (dh, ss, vs) in zip(COLOURS, self.block_shades):
            out[f"block_hue_deg_{c}"], out[f"block_saturation_scale_{c}"], out[f"block_value_scale_{c}"] = dh, ss, vs
        return out


def _triple(v) -> tuple[float, float, float]:
    t = tuple(float(x) for x in v)
    if len(t) != 3:
        raise LookError(f"expected three numbers, got {list(v)}")
    return t  # type: ignore[return-value]


# --- drawing one family's parameters -------------------------------------------------
def _table(rng: np.random.Generator, held_out: bool) -> dict[str, Any]:
    h, s, v = (_draw(rng, n, held_out) for n in ("table_hue_deg", "table_saturation", "table_value"))
    texture = TEXTURES[int(rng.integers(len(TEXTURES)))]
    contrast = _draw(rng, "table_texture_contrast", held_out) if texture != "none" else 0.0
    repeat = _draw(rng, "table_texture_repeat", held_out)
    fv, fs = _draw(rng, "floor_value", held_out), _draw(rng, "floor_saturation", held_out)
    fh = float(rng.uniform(0, 360))
    return {
        "table_rgb": _rgb(h, s, v),
        "table_texture": texture,
        "table_rgb2": _rgb(h, s, v + contrast),
        "table_texture_repeat": round(repeat, 4),
        "floor_rgb": _rgb(fh, fs, fv),
    }


def _light(rng: np.random.Generator, held_out: bool) -> dict[str, Any]:
    n = int(rng.integers(ENVELOPE["light_count"][0], ENVELOPE["light_count"][1] + 1))
    total = _draw(rng, "light_diffuse_total", held_out)
    share = rng.dirichlet(np.full(n, 4.0)) if n > 1 else np.ones(1)
    lights = tuple(
        (
            _light_dir(_draw(rng, "light_tilt_deg", held_out), _draw(rng, "light_azimuth_deg", held_out)),
            round(float(total * w), 5),
        )
        for w in share
    )
    return {
        "lights": lights,
        "headlight_ambient": round(_draw(rng, "headlight_ambient", held_out), 5),
        "headlight_diffuse": round(_draw(rng, "headlight_diffuse", held_out), 5),
    }


def _camera(rng: np.random.Generator, held_out: bool) -> dict[str, Any]:
    off = tuple(round(_draw(rng, "camera_offset_m", held_out), 5) for _ in range(3))
    ang = tuple(round(_draw(rng, "camera_angle_deg", held_out), 4) for _ in range(3))
    return {"camera_offset": off, "camera_angles": ang, "fovy_deg": round(_draw(rng, "camera_fovy_deg", held_out), 4)}


def _block(rng: np.random.Generator, held_out: bool) -> dict[str, Any]:
    return {
        "block_shades": tuple(
            (
                round(_draw(rng, "block_hue_deg", held_out), 4),
                round(_draw(rng, "block_saturation_scale", held_out), 4),
                round(_draw(rng, "block_value_scale", held_out), 4),
            )
            for _ in COLOURS
        )
    }


def _outside(rng: np.random.Generator, family: str, inside: dict[str, Any]) -> dict[str, Any]:
    """Move one parameter of ``family`` just outside the envelope (others stay held-out)."""
    d = Look.default()
    if family == "table":
        h, s, v = hsv(inside["table_rgb"])
        if rng.uniform() < 0.5:
            v = _draw_outside(rng, "table_value")
        else:
            s = _draw_outside(rng, "table_saturation")
        return {"table_rgb": _rgb(h, s, v), "table_rgb2": _rgb(h, s, v), "table_texture": "none"}
    if family == "light":
        which = int(rng.integers(2))
        if which == 0:
            total = _draw_outside(rng, "light_diffuse_total")
            return {"lights": ((d.lights[0][0], round(total, 5)),)}
        tilt = _draw_outside(rng, "light_tilt_deg")
        return {"lights": ((_light_dir(tilt, float(rng.uniform(0, 360))), _SUN_DIFFUSE),)}
    if family == "camera":
        which = int(rng.integers(3))
        if which == 0:
            off = list(inside["camera_offset"])
            off[int(rng.integers(3))] = round(_draw_outside(rng, "camera_offset_m"), 5)
            return {"camera_offset": tuple(off)}
        if which == 1:
            ang = list(inside["camera_angles"])
            ang[int(rng.integers(3))] = round(_draw_outside(rng, "camera_angle_deg"), 4)
            return {"camera_angles": tuple(ang)}
        return {"fovy_deg": round(_draw_outside(rng, "camera_fovy_deg"), 4)}
    shades = [list(s) for s in inside["block_shades"]]
    k = int(rng.integers(len(COLOURS)))
    if rng.uniform() < 0.5:
        shades[k][0] = round(_draw_outside(rng, "block_hue_deg"), 4)
    else:
        shades[k][2] = round(_draw_outside(rng, "block_value_scale"), 4)
    return {"block_shades": tuple(tuple(s) for s in shades)}


def look_rng(seed: int) -> np.random.Generator:
    """The generator a scene seed's look is drawn from (independent of its layout's)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), _LOOK_STREAM]))
