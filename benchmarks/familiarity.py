"""False alarms and detections of the unfamiliar-scene check (dreamplan.perception.familiarity).

The first observation of seeded scenes is judged by ``scene_problems`` under:

- training-like looks, which must raise no alarm (false-alarm rate): the default look,
  random looks of the training envelope, and held-out looks inside the envelope;
- training-like stacked starts (``stacked``: towers of two or three, random looks,
  judged for a model trained on them), which must raise no alarm either;
- unfamiliar scenes (detection rate): held-out looks just outside the envelope per
  family (not all of them need be detectable: such a scene may also simply work), a
  block moved out of the camera's view, the camera turned away by 25 degrees with
  its calibration updated (``turned``) or not (``stale-calibration``), one block
  painted another's colour (``two-of-a-colour``) and one block moved against another
  (``touching``).

Validation-split seeds only (seed % 10 == 1, below 10000), never evaluation seeds::

    python benchmarks/familiarity.py --scenes 100
    python benchmarks/familiarity.py --scenes 300 --conditions random --extremes
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np

FAMILIAR = ["default", "random", "held-out:table", "held-out:light", "held-out:camera", "held-out:block"]
UNFAMILIAR = [
    "outside:table",
    "outside:light",
    "outside:camera",
    "outside:block",
    "block-out-of-view",
    "turned",
    "stale-calibration",
    "two-of-a-colour",
    "touching",
]
#: also judged: the stacked starts (towers of two or three) a model that ends its plans is trained on
FAMILIAR_STACKED = "stacked"


def observe(seed: int, condition: str):
    """(observation, calibration) of scene ``seed`` under ``condition``."""
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene
    from dreamplan.sim.look import camera_rotation_offset
    from dreamplan.tasks import COLOURS

    look = condition if condition in FAMILIAR or condition.startswith("outside:") else "default"
    look = "random" if condition == FAMILIAR_STACKED else look
    sim = load_scene(seed=seed, look=look, arrangement="stacked" if condition == FAMILIAR_STACKED else "flat")
    camera = CameraModel.from_sim(sim)
    if condition == "two-of-a-colour":  # one block painted another's colour: two red things, no green one
        a, b = COLOURS[(seed // 10) % 4], COLOURS[(seed // 10 + 1) % 4]
        sim.model.geom_rgba[sim.block_geom[b]] = sim.model.geom_rgba[sim.block_geom[a]]
    elif condition == "touching":  # one block moved against another (their faces 2 mm apart)
        a, b = COLOURS[(seed // 10) % 4], COLOURS[(seed // 10 + 1) % 4]
        pa, pb = sim.data.qpos[sim.block_qpos_adr[a] :][:3], sim.block_qpos_adr[b]
        sim.data.qpos[pb : pb + 2] = [pa[0], pa[1] + 0.037]
        sim.model.qpos0[pb : pb + 3] = sim.data.qpos[pb : pb + 3]
        sim._mj.mj_forward(sim.model, sim.data)
    elif condition == "block-out-of-view":
        colour = COLOURS[(seed // 10) % 4]
        adr = sim.block_qpos_adr[colour]
        sim.data.qpos[adr : adr + 3] = [1.6, 1.6, -0.73]  # on the floor, far behind the camera
        sim.model.qpos0[adr : adr + 3] = sim.data.qpos[adr : adr + 3]
        sim._mj.mj_forward(sim.model, sim.data)
    elif condition in ("turned", "stale-calibration"):
        import mujoco

        sign = 1 if seed % 20 < 10 else -1
        turn = camera_rotation_offset((25.0 * sign, 0.0, 0.0))
        q = np.zeros(4)
        rot = sim.data.cam_xmat[sim.camera].reshape(3, 3) @ turn
        mujoco.mju_mat2Quat(q, rot.reshape(9))
        sim.model.cam_quat[sim.camera] = q
        sim._mj.mj_forward(sim.model, sim.data)
        if condition == "turned":
            camera = CameraModel.from_sim(sim)
    return sim.observe(), camera


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=100, help="scenes per condition")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--conditions", default=",".join(FAMILIAR + [FAMILIAR_STACKED] + UNFAMILIAR))
    ap.add_argument("--extremes", action="store_true", help="also print the extremes of each measured feature")
    ap.add_argument("--verbose", action="store_true", help="print every problem found")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--features", help="also write every scene's measured features to this JSON file")
    a = ap.parse_args()
    from dreamplan.perception.familiarity import problems_from_features, scene_features
    from dreamplan.tasks import EVAL_SEED_START

    seeds = [a.first_seed + 10 * k for k in range(a.scenes)]
    if seeds[-1] >= EVAL_SEED_START:
        raise SystemExit(f"seeds {EVAL_SEED_START} and up are reserved for evaluation")
    rows, dump = [], {}
    for cond in a.conditions.split(","):
        flagged, reasons = 0, Counter()
        ext: dict[str, list[float]] = {}
        for s in seeds:
            obs, cam = observe(s, cond)
            f = scene_features(obs, cam)
            dump.setdefault(cond, []).append({"seed": s, **f})
            problems = problems_from_features(f, max_level=2 if cond == FAMILIAR_STACKED else 0)
            flagged += bool(problems)
            for p in problems:
                reasons[p.split(" (")[0].split(" at (")[0][:60]] += 1
                if a.verbose:
                    print(f"  {cond} seed {s}: {p}")
            if a.extremes:
                vals = {
                    "camera_offset_m": float(np.abs(f["camera_offset_m"]).max()),
                    "camera_angle_deg": float(np.abs(f["camera_angles_deg"]).max()),
                    "fovy_deg": f["fovy_deg"],
                    "table_plane_share": f["table_plane_share"],
                    "table_value": f["table_value"] or 0.0,
                    "table_saturation": f["table_saturation"] or 0.0,
                    "block_hue_deg": max(
                        (abs(b["hue_deg"]) for b in f["blocks"].values() if b and b["hue_deg"] is not None), default=0.0
                    ),
                    "block_top_z_m": max((b["top_z"] for b in f["blocks"].values() if b), default=0.0),
                }
                for k, v in vals.items():
                    ext.setdefault(k, []).append(v)
        kind = "false alarms" if cond in FAMILIAR or cond == FAMILIAR_STACKED else "detected"
        row = {
            "condition": cond,
            "scenes": len(seeds),
            kind: flagged,
            "rate": round(flagged / len(seeds), 4),
            "reasons": dict(reasons.most_common()),
        }
        if ext:
            row["extremes"] = {k: [round(min(v), 4), round(max(v), 4)] for k, v in ext.items()}
        rows.append(row)
        if not a.json:
            print(
                f"{cond:>20}: {kind} {flagged}/{len(seeds)} ({100 * flagged / len(seeds):.1f} %)"
                + (f"  {dict(reasons.most_common(4))}" if reasons else "")
            )
            if ext:
                print("    " + ", ".join(f"{k} {v[0]}..{v[1]}" for k, v in row["extremes"].items()))
    if a.features:
        with open(a.features, "w") as fh:
            json.dump(dump, fh)
    if a.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
