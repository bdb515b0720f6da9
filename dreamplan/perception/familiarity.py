"""Is a scene like the ones the model was trained on? Decided from the first
observation (RGB-D + joints) and the camera's calibration only, never the simulator.

:func:`scene_features` measures, :func:`scene_problems` compares with the training
envelope (docs/scene.md) and says what looks wrong, in words a person can act on:

- the camera's calibration: its position, orientation and field of view against the
  envelope of camera placements training drew (with a small tolerance);
- the table plane: the share of pixels whose back-projected point lies on the table
  top (z = 0). If the camera points elsewhere, or its calibration is not the camera's
  real pose, the table is not where the calibration says;
- the table's rendered colour (median over table-plane pixels): too dark, or too
  strongly coloured, for any training look;
- the blocks (:func:`~dreamplan.perception.blocks.locate_blocks`): each of the four
  must be seen, whole (not cut by the image border), resting on the table inside the
  workspace training scenes start in, with a hue near its colour's;
- the gripper must be open (every training episode starts open);
- one thing of each block colour: two separate pieces of one colour standing out of
  the table (a second red cube, a yellow box beside the yellow block) make the
  planner's block of that colour two places at once: its grasp went between them and
  moved another block (found by a helper's scenes, 2026-12-21);
- nothing else coloured: a saturated thing standing out of the table that is none of
  the four blocks' colours (a purple cube on the block to pick, on the target or above
  it) is named with where it is: training scenes hold nothing but the blocks, and the
  planner released blocks onto such a thing (issue 29). An unsaturated one (a grey
  mug) is not told from the arm by colour; a scene file holding one is refused at
  load (:func:`dreamplan.sim.scene_checks.foreign_objects`);
- blocks apart: two blocks on the table whose centres are closer than
  ``block_gap_m`` (training keeps 8.5 cm): fingers closing on one push the other
  (blocks touching on both sides were shoved 4-16 cm).

Thresholds (``LIMITS``) were chosen on validation-split seeds (seed % 10 == 1, below
10000) with training-envelope looks, at the extremes measured there plus a margin, so
that training-like scenes raise no alarm; those for table colour and block shade
beyond the just-outside looks the shipped model was measured to handle on validation
seeds (``benchmarks/outside_looks.py``); their false-alarm and detection rates are
printed by ``python benchmarks/familiarity.py`` (docs/scene.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dreamplan.perception.blocks import (
    ABOVE_TABLE_M,
    MIN_SATURATION_ABOVE,
    MIN_VALUE,
    colour_masks,
    hue_saturation_value,
    locate_blocks,
)
from dreamplan.sim.camera import CameraModel, Observation
from dreamplan.sim.look import BLOCK_RGBA, ENVELOPE, Look, camera_angles_of, hsv
from dreamplan.sim.scene import CAMERA_POS, WORKSPACE_X, WORKSPACE_Y, camera_pose
from dreamplan.tasks import BLOCK_SIZE, COLOURS

__all__ = ["LIMITS", "scene_features", "scene_problems", "scene_problems_for", "problems_from_features"]

PLANE_BAND_M = 0.004  #: a pixel's point this close to z = 0 lies on the table top [m]
CLIPPED_VALUE = 0.97  #: block pixels at least this bright are overexposed: their hue is not measured

#: thresholds of :func:`scene_problems` (units in the names); see the module docstring
LIMITS: dict[str, float] = {
    "camera_offset_m": 0.055,  # envelope 0.05 per axis
    "camera_angle_deg": 5.75,  # envelope 5 per angle
    "fovy_low_deg": 39.5,  # envelope 40-56
    "fovy_high_deg": 56.5,
    "table_plane_share": 0.60,  # least share of pixels on the table plane (training: >= 0.76)
    # table colour and block shade: beyond the looks just outside the envelope, which the shipped model
    # handles (validation seeds, benchmarks/outside_looks.py: 30/30 each; training: value >= 0.149,
    # saturation <= 0.40, block hue <= 9.2 degrees); the first limits, at the training extremes, called
    # 21 of 30 of those scenes unfamiliar although every one succeeded
    "table_value_min": 0.05,  # darkest median table brightness (just outside: 0.06-0.17, handled)
    "table_saturation_max": 0.70,  # most saturated median table colour (just outside: 0.50-0.65, handled)
    "block_hue_deg": 16.0,  # largest median hue distance of a block from its colour (just outside: 11-15)
    "edge_frac": 0.03,  # a block's pixel centroid this close to the image border: at the edge [of the side]
    #                     (training: >= 0.057, every start frames the blocks 6 % inside)
    "workspace_margin_m": 0.03,  # blocks within this of the training workspace window [m]
    "block_rest_z_m": 0.01,  # a block's top at most this above a block's height: on the table [m]
    "gripper_open_min": 0.8,  # the gripper opening at the start (fraction of the stroke)
    "block_gap_m": 0.06,  # least distance between the centres of two blocks on the table [m] (training: >= 0.085)
    "blob_gap_m": 0.03,  # two pieces of one colour this far apart are two things of that colour [m]
    "blob_min_pixels": 8,  # ... each at least this many pixels (a block covers 40-120 at 96 px)
    "block_span_m": 0.06,  # widest x-y span of one colour's points (a cube's face diagonal: 4.95 cm) [m]
    "block_height_m": 0.045,  # tallest z span of one colour's points (a cube: 3.5 cm) [m]
    # another coloured thing: saturated pixels of no block's colour, 2 px or more from every block's pixels,
    # between these heights (the arm and gripper are grey); validation seeds, every look family and stacked
    # starts: 0 such pixels in 40 scenes each (issue 29); a purple cube on or above a block: 41-60 pixels
    "stray_low_m": 0.008,  # lowest point of another thing [m] above the table
    "stray_high_m": 0.30,  # highest [m]
}


def _median(values: np.ndarray) -> float:
    """``np.median`` of a non-empty array without NaNs, the same value: ``np.median``
    imports numpy's masked arrays (about 18 ms of a command's CPU) to check for NaNs."""
    a = np.asarray(values).ravel()
    k = a.size // 2
    if a.size % 2:
        return float(np.partition(a, k)[k])
    return float(np.mean(np.partition(a, (k - 1, k))[k - 1 : k + 1]))


def _percentile(values: np.ndarray, q: tuple[float, ...]) -> np.ndarray:
    """``np.percentile(values, q)`` (its default, linear interpolation) of a non-empty
    float array without NaNs, the same values, (len(q),) float64; ``np.percentile``
    imports numpy's masked arrays too."""
    a = np.asarray(values, np.float64).ravel()
    virtual = (a.size - 1) * (np.asarray(q, np.float64) / 100)
    below = np.floor(virtual)
    gamma = virtual - below
    lo = below.astype(np.intp)
    hi = np.minimum(lo + 1, a.size - 1)
    part = np.partition(a, sorted({*lo.tolist(), *hi.tolist()}))
    x0, x1 = part[lo], part[hi]
    diff = x1 - x0
    return np.where(gamma >= 0.5, x1 - diff * (1 - gamma), x0 + diff * gamma)  # numpy's _lerp


def scene_features(obs: Observation, camera: CameraModel) -> dict[str, Any]:
    """What :func:`scene_problems` judges, measured from ``obs`` and ``camera``: the
    camera's offset from the default placement (``camera_offset_m`` (3,), ``camera_angles_deg``
    (yaw, pitch, roll), ``fovy_deg``), ``table_plane_share``, ``table_value`` and
    ``table_saturation`` (median over table-plane pixels, in [0, 1]), per block colour its
    sighting (``blocks``: position [m], top_z [m], pixels, ``centroid`` (u, v) as fractions
    of the image side, ``hue_deg``: median signed hue distance [deg] of its pixels that
    are not overexposed from its colour's hue, None if all are) or None, and ``gripper``
    (opening in [0, 1])."""

    _, rot0 = camera_pose(Look.default())
    offset = np.asarray(camera.position, float) - CAMERA_POS
    angles = camera_angles_of(rot0.T @ np.asarray(camera.rotation, float))
    points = camera.backproject(obs.depth)
    z = points[..., 2]
    plane = np.abs(z) < PLANE_BAND_M
    h, s, v = hue_saturation_value(obs.rgb)
    masks = colour_masks(obs.rgb, above=z > ABOVE_TABLE_M)
    block_px = np.any(np.stack(list(masks.values())), 0)
    table = plane & ~block_px
    size = obs.rgb.shape[0]
    blocks: dict[str, dict[str, Any] | None] = {}
    for c, seen in locate_blocks(obs, camera).items():
        if seen is None:
            blocks[c] = None
            continue
        unclipped = masks[c] & (v < CLIPPED_VALUE)
        dh = ((h[unclipped] - hsv(BLOCK_RGBA[c])[0] / 360.0 + 0.5) % 1.0 - 0.5) * 360.0
        blocks[c] = {
            "position": [round(float(x), 4) for x in seen.position],
            "top_z": round(seen.top_z, 4),
            "pixels": seen.pixels,
            "centroid": [round(float(x) / size, 4) for x in seen.pixel],
            "hue_deg": round(_median(dh), 2) if dh.size else None,
            "pieces": _pieces(masks[c], points),
            **_spans(points[masks[c]]),
        }
    return {
        "camera_offset_m": [round(float(x), 4) for x in offset],
        "camera_angles_deg": [round(float(a), 2) for a in angles],
        "fovy_deg": round(float(camera.fovy_deg), 3),
        "table_plane_share": round(float(plane.mean()), 4),
        "table_value": round(_median(v[table]), 4) if table.any() else None,
        "table_saturation": round(_median(s[table]), 4) if table.any() else None,
        "blocks": blocks,
        "stray": _stray_things(obs.rgb, points, masks, (h, s, v)),
        "gripper": round(float(obs.joints[-1]), 3),
    }


def _dilated(mask: np.ndarray, px: int) -> np.ndarray:
    """``mask`` (H, W) bool grown by ``px`` pixels (4-connected steps)."""
    out = mask.copy()
    for _ in range(px):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def _stray_things(
    rgb: np.ndarray, points: np.ndarray, masks: dict[str, np.ndarray], hsv_: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> list[dict[str, Any]]:
    """Coloured things standing out of the table that are no block: saturated pixels
    (as block pixels must be) of none of the blocks' colours, 2 px or more from every
    block pixel, between ``stray_low_m`` and ``stray_high_m``; one entry per thing
    (pieces as in :func:`_pieces`): its pixels and its centre (x, y, z) [m]."""
    _, s, v = hsv_
    z = points[..., 2]
    blocks = _dilated(np.any(np.stack(list(masks.values())), 0), 2)
    mask = (
        (z > LIMITS["stray_low_m"])
        & (z < LIMITS["stray_high_m"])
        & (s > MIN_SATURATION_ABOVE)
        & (v > MIN_VALUE)
        & ~blocks
    )
    if mask.sum() < LIMITS["blob_min_pixels"]:
        return []
    out = []
    for group in _groups(mask, points):
        centre = group.mean(0)
        out.append({"pixels": int(len(group)), "position": [round(float(x), 3) for x in centre]})
    return out


def _pieces(mask: np.ndarray, points: np.ndarray) -> int:
    """How many separate things ``mask`` (H, W) bool shows: its 8-connected pieces of at
    least ``blob_min_pixels`` pixels, merged when their points (``points`` (H, W, 3) [m])
    come within ``blob_gap_m`` of each other in x-y (one block seen in two parts)."""
    return len(_groups(mask, points))


def _groups(mask: np.ndarray, points: np.ndarray) -> list[np.ndarray]:
    """The things of :func:`_pieces`, each as its points (N, 3) [m]."""
    seen = np.zeros(mask.shape, bool)
    parts: list[np.ndarray] = []
    h, w = mask.shape
    for r0, c0 in zip(*np.nonzero(mask)):
        if seen[r0, c0]:
            continue
        stack, pix = [(r0, c0)], []
        seen[r0, c0] = True
        while stack:
            r, c = stack.pop()
            pix.append((r, c))
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] and not seen[rr, cc]:
                        seen[rr, cc] = True
                        stack.append((rr, cc))
        if len(pix) >= LIMITS["blob_min_pixels"]:
            idx = np.array(pix)
            parts.append(points[idx[:, 0], idx[:, 1], :])
    groups: list[np.ndarray] = []
    for part in parts:  # merge parts closer than blob_gap_m (a block cut in two by an edge or a shadow)
        near = [g for g in groups if _gap(g[:, :2], part[:, :2]) < LIMITS["blob_gap_m"]]
        merged = np.concatenate([part, *near]) if near else part
        groups = [g for g in groups if not any(g is n for n in near)] + [merged]
    return groups


def _spans(pts: np.ndarray) -> dict[str, float]:
    """The x-y span (the 98th percentile of pairwise distances) and the z span (2nd to
    98th percentile) [m] of one colour's points (N, 3): larger than one cube's when
    another thing of that colour touches the block or stands on it."""
    sub = pts[:: max(1, len(pts) // 150)]
    d = np.sqrt(((sub[:, None, :2] - sub[None, :, :2]) ** 2).sum(-1))
    z = _percentile(pts[:, 2], (2, 98))
    return {"span_m": round(float(_percentile(d, (98,))[0]), 4), "height_m": round(float(z[1] - z[0]), 4)}


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Least x-y distance [m] between two point sets (N, 2) and (M, 2), on a subsample."""
    a, b = a[:: max(1, len(a) // 60)], b[:: max(1, len(b) // 60)]
    return float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min())


def scene_problems(obs: Observation, camera: CameraModel, *, max_level: int = 0) -> list[str]:
    """Why the scene of this first observation is unlike every training scene, one
    sentence per problem; empty when it is familiar. ``obs``: the observation before
    anything moved (rgb (H, W, 3), depth (H, W), joints (8,)); ``camera``: the
    calibration of the camera that took it; ``max_level``: how many blocks high a
    block may stand at the start (0: on the table, a model trained on flat starts; 2:
    the top of a three-block tower, a model trained on stacked starts)."""
    return problems_from_features(scene_features(obs, camera), max_level=max_level)


def scene_problems_for(obs: Observation, camera: CameraModel, planner: Any) -> list[str]:
    """:func:`scene_problems` for the starts ``planner``'s model was trained on: towers
    of up to three blocks for a model that ends its own plans (trained on stacked
    starts, ``planner.ends_plans``), every block on the table otherwise (or no planner)."""
    level = 2 if planner is not None and planner.ends_plans else 0
    return scene_problems(obs, camera, max_level=level)


def problems_from_features(f: dict[str, Any], *, max_level: int = 0) -> list[str]:
    """:func:`scene_problems` of already measured :func:`scene_features`."""
    out: list[str] = []
    L = LIMITS
    off = np.asarray(f["camera_offset_m"])
    if np.abs(off).max() > L["camera_offset_m"]:
        axis = "xyz"[int(np.abs(off).argmax())]
        out.append(
            f"the camera is {100 * float(np.abs(off).max()):.1f} cm from its usual place along {axis} "
            f"(training moved it at most {100 * ENVELOPE['camera_offset_m'][1]:.0f} cm per axis)"
        )
    ang = np.asarray(f["camera_angles_deg"])
    if np.abs(ang).max() > L["camera_angle_deg"]:
        name = ("yaw", "pitch", "roll")[int(np.abs(ang).argmax())]
        out.append(
            f"the camera is turned {float(np.abs(ang).max()):.1f} degrees in {name} from its usual "
            f"direction (training turned it at most {ENVELOPE['camera_angle_deg'][1]:.0f} degrees)"
        )
    lo, hi = ENVELOPE["camera_fovy_deg"]
    if not L["fovy_low_deg"] <= f["fovy_deg"] <= L["fovy_high_deg"]:
        out.append(f"the camera's field of view is {f['fovy_deg']:.1f} degrees (training: {lo:.0f}-{hi:.0f})")
    if f["table_plane_share"] < L["table_plane_share"]:
        out.append(
            f"only {100 * f['table_plane_share']:.0f} % of the image lies on the table top where the "
            "camera's calibration puts it: the camera points elsewhere or its calibration is wrong"
        )
    if f["table_value"] is not None:
        if f["table_value"] < L["table_value_min"]:
            out.append(
                f"the table looks very dark (brightness {f['table_value']:.2f}, below "
                f"{L['table_value_min']:.2f}: darker than any training table)"
            )
        if f["table_saturation"] > L["table_saturation_max"]:
            out.append(
                f"the table is strongly coloured (saturation {f['table_saturation']:.2f}; training tables "
                f"were at most {ENVELOPE['table_saturation'][1]:.2f})"
            )
    missing = [c for c in COLOURS if f["blocks"][c] is None]
    if missing:
        out.append(
            f"the camera does not see the {' and '.join(missing)} block{'s' if len(missing) > 1 else ''} "
            "(every training scene shows all four)"
        )
    for c in COLOURS:
        b = f["blocks"][c]
        if b is None:
            continue
        x, y, _ = b["position"]
        m = L["workspace_margin_m"]
        e = L["edge_frac"]
        if min(b["centroid"]) < e or max(b["centroid"]) > 1 - e:
            out.append(f"the {c} block is at the edge of the image (partly out of view)")
        elif not (WORKSPACE_X[0] - m <= x <= WORKSPACE_X[1] + m and WORKSPACE_Y[0] - m <= y <= WORKSPACE_Y[1] + m):
            out.append(
                f"the {c} block at ({x:.2f}, {y:.2f}) m is outside the workspace training scenes start in "
                f"(x {WORKSPACE_X[0]:.2f}-{WORKSPACE_X[1]:.2f}, y {WORKSPACE_Y[0]:.2f}-{WORKSPACE_Y[1]:.2f} m)"
            )
        if b["top_z"] > (1 + max_level) * BLOCK_SIZE + L["block_rest_z_m"]:
            out.append(
                f"the {c} block does not rest on the table (its top is {100 * b['top_z']:.1f} cm high); "
                "training scenes start with every block on the table"
                if max_level == 0
                else f"the {c} block stands higher than the top of a tower of {max_level + 1} (its top is "
                f"{100 * b['top_z']:.1f} cm high); training scenes start with towers of at most "
                f"{max_level + 1} blocks"
            )
        if b["hue_deg"] is not None and abs(b["hue_deg"]) > L["block_hue_deg"]:
            out.append(f"the {c} block's colour is {abs(b['hue_deg']):.0f} degrees of hue away from the usual {c}")
    for c in COLOURS:
        b = f["blocks"][c]
        if b is not None and b.get("pieces", 1) > 1:
            out.append(
                f"the camera sees {b['pieces']} separate {c} things; every training scene has one {c} block, "
                f"so which one is meant, and where the {c} block is, is not clear"
            )
        elif b is not None and (
            b.get("span_m", 0.0) > L["block_span_m"] or b.get("height_m", 0.0) > L["block_height_m"]
        ):
            out.append(
                f"the {c} thing the camera sees is larger than one block ({100 * b['span_m']:.1f} cm across, "
                f"{100 * b['height_m']:.1f} cm tall; a block is 3.5 cm): something else of its colour touches "
                f"it or stands on it"
            )
    on_table = [
        c for c in COLOURS if f["blocks"][c] is not None and f["blocks"][c]["top_z"] < BLOCK_SIZE + L["block_rest_z_m"]
    ]
    for i, a in enumerate(on_table):
        for b in on_table[i + 1 :]:
            d = float(np.hypot(*(np.asarray(f["blocks"][a]["position"][:2]) - f["blocks"][b]["position"][:2])))
            if d < L["block_gap_m"]:
                out.append(
                    f"the {a} and {b} blocks are {100 * d:.1f} cm apart (centre to centre; training scenes "
                    f"keep at least 8.5 cm): fingers closing on one would push the other"
                )
    for thing in f.get("stray") or ():
        x, y, z = thing["position"]
        seen = {c: b["position"] for c, b in f["blocks"].items() if b is not None}
        near = min(seen, key=lambda c: float(np.hypot(seen[c][0] - x, seen[c][1] - y))) if seen else None
        where = (
            f", {100 * float(np.hypot(seen[near][0] - x, seen[near][1] - y)):.0f} cm from the {near} block"
            if near
            else ""
        )
        out.append(
            f"the camera sees a coloured thing that is not one of the four blocks at ({x:.2f}, {y:.2f}, "
            f"{z:.2f}) m{where} ({thing['pixels']} pixels); every training scene holds only the blocks"
        )
    if f["gripper"] < L["gripper_open_min"]:
        out.append(f"the gripper starts {100 * f['gripper']:.0f} % open (training episodes start fully open)")
    return out
