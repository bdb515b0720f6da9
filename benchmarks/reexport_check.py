"""A re-exported model plans exactly as the old one: same subgoals, same goals.

    git archive a9d6a99 models/dreamcell | tar -x -C /tmp/old      # the format-2 export
    python benchmarks/reexport_check.py --old /tmp/old/models/dreamcell --scenes 50
    git archive 6d72305 models/dreamcell | tar -x -C /tmp/f5       # the format-5 export
    python benchmarks/reexport_check.py --old /tmp/f5/models/dreamcell --scenes 50

For each of ``--scenes`` seeded scenes (seeds below 10000: training-range layouts;
the held-out evaluation seeds start at 10000) and each instruction, the old model
(format 2, seven graphs, run by ``format2.Format2Planner`` exactly as the old
runtime did; format 4 and later by this runtime) and the new one (``--new``, default
the shipped model) imagine the plan from the first observation, and once more from
a later observation (the arm moved) with references resolved in the first. Prints
how many plans are identical and the largest differences of goal (position [m],
quaternion, gripper), head probabilities, decoded pixels and (format 4 and later)
the imagined block positions [m], decoded and anchored; exits 1 unless every plan
is identical and the goals agree within ``--tol``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

TEXTS = ("put red on blue", "stack the yellow block on the green one", "put the green cube onto the red one",
         "place the leftmost block on the rightmost one", "blue on yellow please")
#: plans of several placements, for models that plan them (format 5 and later)
SEQUENCES = ("build a tower with blue at the bottom, then red, then green, then yellow",
             "put red on blue and then green on yellow")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True, help="the old model directory (format 2, or 4 and later)")
    ap.add_argument("--new", default=None, help="the re-exported model directory (default: the shipped model)")
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--seed-start", type=int, default=0)
    ap.add_argument("--tol", type=float, default=1e-5)
    a = ap.parse_args()
    if a.seed_start + a.scenes > 10000:
        raise SystemExit("use seeds below 10000 (the evaluation seeds start at 10000)")

    import numpy as np

    import json

    from dreamplan.planner.planner import Planner
    from dreamplan.sim.loader import load_scene

    new = Planner.load(a.new)
    if json.loads((Path(a.old) / "manifest.json").read_text()).get("format") == "dreamplan.model/2":
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from format2 import Format2Planner

        old, texts = Format2Planner(a.old, new), TEXTS
    else:
        old = Planner.load(a.old)
        texts = TEXTS + (SEQUENCES if old.ends_plans and new.ends_plans else ())
    n = same = 0
    worst = {"goal": 0.0, "probability": 0.0, "pixel": 0, "blocks": 0.0, "anchored": 0.0}
    for seed in range(a.seed_start, a.seed_start + a.scenes):
        sim = load_scene(seed=seed)
        first = sim.observe(new.size)
        sim.command_arm(sim.arm_q + 0.15)
        sim.step(50)
        later = sim.observe(new.size)
        for text in texts:
            for obs, obs0 in ((first, None), (later, first)):
                plan = new.imagine(obs, text, obs0=obs0, images=True)
                if isinstance(old, Planner):
                    was = old.imagine(obs, text, obs0=obs0, images=True)
                    subgoals = [s.subgoal for s in was.steps]
                    probs = [s.head_probabilities for s in was.steps]
                    goals, rgbs = [s.goal for s in was.steps], [s.rgb for s in was.steps]
                    for key, learned in (("blocks", True), ("anchored", False)):
                        x, y = was.imagined_blocks(learned=learned), plan.imagined_blocks(learned=learned)
                        if x is not None and y is not None and len(x) == len(y):
                            d = max(float(np.abs(np.subtract(u[c], v[c])).max()) for u, v in zip(x, y) for c in u)
                            worst[key] = max(worst[key], d)
                else:
                    subgoals, probs, goals, rgbs = old.imagine(obs, text, obs0=obs0, images=True)
                n += 1
                same += [s.subgoal for s in plan.steps] == subgoals
                for s, g, p, r in zip(plan.steps, goals, probs, rgbs):
                    d = np.abs(np.r_[s.goal.position, s.goal.quaternion, s.goal.gripper]
                               - np.r_[g.position, g.quaternion, g.gripper]).max()
                    worst["goal"] = max(worst["goal"], float(d))
                    dp = float(np.abs(np.array(s.head_probabilities) - p).max())
                    worst["probability"] = max(worst["probability"], dp)
                    worst["pixel"] = max(worst["pixel"], int(np.abs(s.rgb.astype(int) - r).max()))
    print(f"{same} of {n} plans identical ({a.scenes} scenes x {len(texts)} instructions x 2 observations); "
          f"max |goal difference| {worst['goal']:.2e}, max |head probability difference| "
          f"{worst['probability']:.2e}, max rgb difference {worst['pixel']} / 255"
          + (f", max |imagined block difference| {worst['blocks']:.2e} m decoded, {worst['anchored']:.2e} m "
             "anchored" if isinstance(old, Planner) else ""))
    sys.exit(0 if same == n and worst["goal"] <= a.tol else 1)


if __name__ == "__main__":
    main()
