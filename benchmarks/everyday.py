"""Everyday instructions outside the generator: does the verdict act, ask or refuse as a person expects?

    python benchmarks/everyday.py                # scenes of seeds 5 and 6
    python benchmarks/everyday.py --seeds 5,6,7,8 --json
    python benchmarks/everyday.py --seeds 5,6,7,8 --corpus people.tsv

Each instruction below was written by hand, as a person would type it, and is not
produced by the generator; with it is what should happen: ``run`` with its (pick,
place), or ``refuse`` (any verdict other than ok is right: ambiguous counts as
asking). A ``run`` reading is one (pick, place) or, for a task of several
placements (issue 12), the (pick, place) pairs in order. Nothing is executed: an ok
verdict's plan must carry out its reading (its releases make the reading's
placements, in order), which is what execution would run. Reported: wrong executions
(an ok verdict whose reading is not the one asked for, or any ok verdict for a
``refuse``; for one placement also a plan that does not carry out its reading),
refused-or-questioned rate of the ``refuse`` instructions, the share of valid ones
executed correctly, and of the valid tasks of several placements the share
understood (ok with the right placements) and the share whose plan carries them out
(a model of one placement cannot; such a plan is never executed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: the cases, as committed data (tests/language/corpus/everyday.tsv; how to add one: docs/language.md)
CORPUS_FILE = Path(__file__).resolve().parent.parent / "tests" / "language" / "corpus" / "everyday.tsv"


def _cases(path: Path = CORPUS_FILE) -> list[tuple[str, str, tuple | None]]:
    """(sentence, "run" or "refuse", its (pick, place) pairs in order or None) per corpus line."""
    out: list[tuple[str, str, tuple | None]] = []
    for raw in path.read_text(encoding="utf-8").splitlines():
        if raw.strip() and not raw.startswith("#"):
            want, pairs, text, _ = raw.split("\t")
            out.append((text, want, None if pairs == "-" else tuple(tuple(x.split(">")) for x in pairs.split(","))))
    return out


CASES = _cases()


def _placements(reading: tuple | None) -> tuple[tuple[str, str], ...] | None:
    """A case's reading as (pick, place) pairs (one pair for a single placement)."""
    if reading is None:
        return None
    if isinstance(reading[0], str):
        return (tuple(reading),)
    return tuple(tuple(x) for x in reading)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="5,6")
    ap.add_argument("--json", action="store_true")
    ap.add_argument(
        "--corpus",
        default=CORPUS_FILE.name,
        help="a file of tests/language/corpus/ (default everyday.tsv; people.tsv: the sentences as people speak)",
    )
    a = ap.parse_args(argv)
    cases = _cases(CORPUS_FILE.with_name(a.corpus))
    from dreamplan.planner.planner import Planner
    from dreamplan.planner.verdict import decide
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    planner = Planner.load()
    rows = []
    for seed in (int(s) for s in a.seeds.split(",")):
        sim = load_scene(seed=seed)
        obs, cam = sim.observe(planner.size), CameraModel.from_sim(sim)
        for text, want, reading in cases:
            v = decide(planner, obs, text, camera=cam, images=False, plan_all=False)
            meant = _placements(reading)
            got = tuple(v.best.placements) if v.ok and v.best is not None else None
            task = meant is not None and len(meant) > 1
            # a task's plan that does not carry it out is never executed (the pipeline refuses it, exit 1): it is
            # counted under tasks_carried_out, not as a wrong execution
            wrong = v.ok and (want == "refuse" or got != meant or (not v.best.carried_out and not task))
            rows.append(
                {
                    "seed": seed,
                    "text": text,
                    "want": want,
                    "kind": v.kind,
                    "reading": None if got is None else [list(x) for x in got],
                    "task": task,
                    "understood": v.ok and got == meant,
                    "wrong_execution": wrong,
                    "right": (want == "refuse" and not v.ok)
                    or (want == "run" and v.ok and got == meant and v.best.carried_out),
                    "reason": v.reason,
                }
            )
    valid = [r for r in rows if r["want"] == "run"]
    refuse = [r for r in rows if r["want"] == "refuse"]
    tasks = [r for r in valid if r["task"]]
    summary = {
        "corpus": a.corpus,
        "instructions": len(cases),
        "seeds": a.seeds,
        "commands": len(rows),
        "wrong_executions": sum(r["wrong_execution"] for r in rows),
        "refused_or_questioned": f"{sum(r['right'] for r in refuse)}/{len(refuse)}",
        "valid_executed_correctly": f"{sum(r['right'] for r in valid)}/{len(valid)}",
        "tasks_understood": f"{sum(r['understood'] for r in tasks)}/{len(tasks)}",
        "tasks_carried_out": f"{sum(r['right'] for r in tasks)}/{len(tasks)}",
    }
    if a.json:
        json.dump({"summary": summary, "rows": rows}, sys.stdout, indent=2)
        print()
    else:
        for r in rows:
            if not r["right"]:
                print(
                    f"seed {r['seed']}: {r['text']!r}: want {r['want']}, got {r['kind']} {r['reading']} -- "
                    f"{r['reason'][:110]}"
                )
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
