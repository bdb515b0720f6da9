"""Is the block below a stack still visible in the composed final frame?

    python benchmarks/stacked_composition.py --scenes 60
    python benchmarks/stacked_composition.py --scenes 400 --shipped-only

Validation-split seeds only (1, 11, 21, ...; never evaluation seeds). Runs the
``prospection`` evaluation episode (templated command, shipped model, rrt-connect) with
the block put on another pasted with its soft rim and scaled by depth (before) and with
its core pixels at its own size (``dreamplan.pictures.prospection.STACKED_CORE_ONLY``,
shipped), and counts, over the successful episodes, in how many final frames the
colour-blob test sees the block below (composed and real) and the moved block, and
how many pixels of the block below's colour the test finds (48 px frame; it needs
``VISIBLE_MIN_PIXELS``): how close to the threshold a stack's lower block is seen.
``--shipped-only``: the shipped composition alone (half the time). ``--plain-centres``:
block centres as perception read them before 2026-12-20 (the plain mean of the points
within 6 mm of a block's top, which includes the top of the faces turned to the camera)
instead of the area-weighted top face (``dreamplan.perception.blocks.face_centre``).
"""

from __future__ import annotations

import argparse
from collections import Counter
from multiprocessing import Pool

from dreamplan.evaluation.image_metrics import enough_pixels


def _episode(args: tuple[int, bool, bool]) -> tuple[int, int, bool] | None:
    seed, core_only, plain = args
    import dreamplan.perception.blocks as blocks
    import dreamplan.pictures.prospection as prospection
    from dreamplan.evaluation.runner import evaluate_episode
    from dreamplan.planner.planner import default_model_dir

    prospection.STACKED_CORE_ONLY = core_only
    if plain:
        blocks.TOP_BAND_M = 0.006
        blocks.face_centre = lambda face, eye: face[:, :2].mean(0)
    rec = evaluate_episode((str(default_model_dir()), "prospection", seed))
    if not rec["success"]:
        return None
    final = rec["prospection"]["steps"][-1]
    below = rec["goal"]["place"]
    px = final["blob_pixels"]
    return px["composed"][below], px["real"][below], final["visible"]["composed"][final["moved"]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--shipped-only", action="store_true", help="only the shipped composition (core pixels)")
    ap.add_argument("--plain-centres", action="store_true", help="the block centres perception read before")
    a = ap.parse_args()
    for core_only in (True,) if a.shipped_only else (False, True):
        with Pool(a.workers) as pool:
            jobs = [(10 * i + 1, core_only, a.plain_centres) for i in range(a.scenes)]
            rs = [r for r in pool.map(_episode, jobs) if r]
        seen = [(enough_pixels(r[0]), enough_pixels(r[1])) for r in rs]
        print(
            f"{'core pixels, own size' if core_only else 'soft rim, scaled by depth'}: block below visible in "
            f"{sum(c for c, _ in seen)}/{len(rs)} composed final frames ({sum(r for _, r in seen)} real; "
            f"missed in both {sum(not c and not r for c, r in seen)}), moved block in {sum(r[2] for r in rs)}"
        )
        for name, i in (("composed", 0), ("real", 1)):  # how far from the threshold the block below is seen
            hist = Counter(min(r[i], 8) for r in rs)
            print(f"  block below, {name}: " + ", ".join(f"{n if n < 8 else '8+'} px {hist[n]}" for n in range(9)))


if __name__ == "__main__":
    main()
