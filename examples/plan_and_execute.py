"""Plan from language and execute it with dreamplan's Python API (no torch needed).

    python examples/plan_and_execute.py "put the red block on the blue one" --seed 0
    python examples/plan_and_execute.py "put red on blue, then green on red" --seed 2
    python examples/plan_and_execute.py "put the leftmost block on the one farthest from you" --seed 3 --choose 1

``dreamplan.run`` does what ``dreamplan run`` does: the instruction gets a verdict
first, and only an ``ok`` one (or the reading ``--choose K`` names) is executed;
anything else (ambiguous, impossible, unsupported, unknown, unfamiliar) comes back
with the reason and exit code 3, and no block moves. Success is judged against the
placements that were asked for, not against what the model planned. The exit code
is the command's.
"""

from __future__ import annotations

import argparse
import sys

import dreamplan
from dreamplan.errors import DreamplanError


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instruction", nargs="?", default="put the red block on the blue one")
    ap.add_argument(
        "--seed", type=int, default=0, help="scene seed (below 10000: seeds from 10000 on are kept for evaluation)"
    )
    ap.add_argument("--controller", default="rrt-connect")
    ap.add_argument("--choose", type=int, default=None, help="execute reading K of the verdict (1-based)")
    ap.add_argument("--out", default=None, help="output directory (default: a new one under dreamplan-runs/)")
    a = ap.parse_args()

    try:
        report = dreamplan.run(a.instruction, seed=a.seed, controller=a.controller, choose=a.choose, out=a.out)
    except DreamplanError as exc:  # bad input: nothing was created
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    print(f"verdict: {report.verdict}: {report.reason}")
    if not report.executed:
        for r in report.readings:  # what could be meant, for --choose K
            print(f"  reading {r.number}: {r} (p = {r.probability:.2f})")
        print(report.message)
        return report.exit_code
    for step in report.steps:
        done = "skipped" if step.ok is None else f"{'ok' if step.ok else 'FAILED'}, {step.error_cm:.2f} cm"
        print(f"{step.number}. {step.caption}  ({done})")
    pe = report.as_dict()["placement_error_cm"]
    print(f"pictures: {report.contact_sheet}")
    print(f"success: {report.success} (placement error {pe['xy']:.2f} cm in xy, {pe['z']:.2f} cm in z)")
    return report.exit_code


if __name__ == "__main__":
    sys.exit(main())
