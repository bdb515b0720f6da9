"""Does the shipped model handle looks just outside the training envelope? On
validation seeds only (seed % 10 == 1, below 10000), never on evaluation seeds.

    python benchmarks/outside_looks.py --scenes 30 --families table,camera,block,light

For each family, the scenes of the first ``--scenes`` validation seeds under that
family's just-outside look (``dreamplan.sim.scene.held_out_look(seed, family,
outside=True)``), a templated command, executed with rrt-connect whatever the
familiarity check says (the evaluation's own episode function, condition
``appearance:FAMILY:outside:template``). Prints per family: successes, how many
scenes :func:`dreamplan.perception.familiarity.scene_problems` calls unfamiliar, how
many of those succeeded anyway (an alarm the model did not need), and the most
frequent reasons. The familiarity limits for table colour and block shade were set
from this measurement (docs/scene.md).
"""

from __future__ import annotations

import argparse
import collections
import json

from dreamplan.evaluation.runner import evaluate_episode
from dreamplan.sim.look import FAMILIES


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=30)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--model", default="models/dreamcell")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of lines")
    args = ap.parse_args()
    seeds = [1 + 10 * i for i in range(args.scenes)]  # validation split, below 10000
    out = {}
    for fam in args.families.split(","):
        ok = flagged = needless = 0
        reasons: collections.Counter[str] = collections.Counter()
        for s in seeds:
            r = evaluate_episode((args.model, f"appearance:{fam}:outside:template", s))
            ok += bool(r["success"])
            flagged += bool(r.get("unfamiliar"))
            needless += bool(r["success"] and r.get("unfamiliar"))
            reasons.update(p.split(" (")[0] for p in r.get("unfamiliar") or [])
        out[fam] = {
            "scenes": len(seeds),
            "successes": ok,
            "unfamiliar": flagged,
            "unfamiliar_but_succeeded": needless,
            "reasons": dict(reasons.most_common(3)),
        }
        if not args.json:
            print(
                f"{fam}: success {ok}/{len(seeds)}, called unfamiliar {flagged}, of which succeeded {needless}; "
                f"reasons {dict(reasons.most_common(3))}",
                flush=True,
            )
    if args.json:
        print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
