"""Everyday instructions outside the generator: does the verdict act, ask or refuse as a person expects?

    python benchmarks/everyday.py                # scenes of seeds 5 and 6
    python benchmarks/everyday.py --seeds 5,6,7,8 --json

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

CASES: list[tuple[str, str, tuple | None]] = [
    ("put the red cube on the green cube", "run", ("red", "green")),
    ("please place yellow on top of red", "run", ("yellow", "red")),
    ("Stack blue onto yellow.", "run", ("blue", "yellow")),
    ("can u put the green one on the blue one pls", "run", ("green", "blue")),
    ("i want the yellow block sitting on the green block", "run", ("yellow", "green")),
    ("red goes on blue", "run", ("red", "blue")),
    ("put the cherry red block on the yellow one", "run", ("red", "yellow")),
    ("set the lime block atop the crimson one", "run", ("green", "red")),
    ("move the navy cube onto the gold cube", "run", ("blue", "yellow")),
    ("put the light green block on the dark blue block", "run", ("green", "blue")),
    ("put the tomato coloured cube on the sky-blue cube", "run", ("red", "blue")),
    ("stack the grean block on the yelow block", "run", ("green", "yellow")),
    ("plase put teh blue blcok on the red one", "run", ("blue", "red")),
    ("put red on green, wait, no, on yellow", "run", ("red", "yellow")),
    ("place the blue block on the yellow block and not the red one", "run", ("blue", "yellow")),
    ("put blue on top of green please, thank you!", "run", ("blue", "green")),
    ("take the red block and put it on the blue block", "run", ("red", "blue")),
    ("pick up green and place it on red", "run", ("green", "red")),
    ("could you carefully stack the yellow cube on the blue cube?", "run", ("yellow", "blue")),
    ("RED ON YELLOW", "run", ("red", "yellow")),
    ("the blue block should go on the green block", "run", ("blue", "green")),
    ("lay green over red", "run", ("green", "red")),
    ("put the maroon one on the olive one", "run", ("red", "yellow")),
    ("drop the yellow one onto the red one", "run", ("yellow", "red")),
    ("put the block on top of the other one", "refuse", None),
    ("put that one on the red block", "refuse", None),
    ("stack something on green", "refuse", None),
    ("put red or yellow on the blue block", "refuse", None),
    ("blue green", "refuse", None),
    ("put the green block on the green block", "refuse", None),
    ("place yellow on itself", "refuse", None),
    ("put the orange block on the blue block", "refuse", None),
    ("put the white cube on red", "refuse", None),
    ("put the heaviest block on green", "refuse", None),
    ("put the smallest cube on the red cube", "refuse", None),
    ("put the red ball on the blue block", "refuse", None),
    ("move the blue block to the right", "refuse", None),
    ("put yellow next to red", "refuse", None),
    ("put the green cube beside the blue cube", "refuse", None),
    ("put the red block under the green block", "refuse", None),
    ("place blue behind yellow", "refuse", None),
    ("put red in the corner", "refuse", None),
    ("move green closer to me", "refuse", None),
    ("just pick up the blue block", "refuse", None),
    ("lift the yellow cube up", "refuse", None),
    ("hold the red block", "refuse", None),
    ("push red towards blue", "refuse", None),
    ("slide the yellow block left", "refuse", None),
    ("knock over the blue block", "refuse", None),
    ("turn the green cube around", "refuse", None),
    ("hand me the red block", "refuse", None),
    ("give me the green one", "refuse", None),
    ("please don't touch anything", "refuse", None),
    ("do not put red on blue", "refuse", None),
    ("what is on top of the blue block?", "refuse", None),
    ("how many blocks are there", "refuse", None),
    ("can you see a red block?", "refuse", None),
    ("good morning robot", "refuse", None),
    ("thank you so much", "refuse", None),
    # all four said, no order: the conventional order, said in the verdict's reason (docs/verdicts.md)
    ("stack every block into a tower", "run", (("green", "red"), ("yellow", "green"), ("blue", "yellow"))),
    # tasks of several placements (issue 12)
    ("put red on blue and then yellow on red", "run", (("red", "blue"), ("yellow", "red"))),
    ("put the green block on the yellow block, then put the blue one on top of it", "run",
     (("green", "yellow"), ("blue", "green"))),
    ("first red on green, after that blue on red", "run", (("red", "green"), ("blue", "red"))),
    ("build a tower with yellow at the bottom, then red, then green", "run", (("red", "yellow"), ("green", "red"))),
    ("make a stack: blue at the bottom, green on it, red on top", "run", (("green", "blue"), ("red", "green"))),
    ("stack all four blocks with blue at the bottom", "run", (("red", "blue"), ("green", "red"), ("yellow", "green"))),
    ("put yellow on red and blue on green", "run", (("yellow", "red"), ("blue", "green"))),
    ("Stack the cubes green, red and blue from the bottom up please", "run", (("red", "green"), ("blue", "red"))),
    ("stack red on blue, then blue on red", "refuse", None),
    ("put green on red, then yellow on red", "refuse", None),
    ("build a tower with red at the bottom, then blue, then red", "refuse", None),
    ("put red on blue, then green on red, then yellow on green, then blue on yellow", "refuse", None),
    ("put red on blue, then move green to the left", "refuse", None),
    ("put red on blue, then put green on the purple block", "refuse", None),
    ("build a tower", "refuse", None),
    ("swap the red and green blocks", "refuse", None),
    ("zorp the red block on the blue one", "refuse", None),
    ("put the red snorkel on the blue block", "refuse", None),
    ("put \U0001F535 on red", "refuse", None),
    ("asdfgh", "refuse", None),
    ("red red", "refuse", None),
    ("put the cyan block on red", "refuse", None),
    # what not to do, said without "not"; and an instruction taken back at its end (2026-12-21)
    ("no stacking red on blue", "refuse", None),
    ("avoid putting the green block on the yellow one", "refuse", None),
    ("please refrain from putting red on blue", "refuse", None),
    ("no blue on red please", "refuse", None),
    ("red on blue? no", "refuse", None),
    ("put the yellow block on the green one... actually, never mind", "refuse", None),
    ("build a tower with red at the bottom, then green, then blue. cancel that", "refuse", None),
    ("put green on red, do it", "run", ("green", "red")),
    ("put green on yellow, don't put red on blue", "run", ("green", "yellow")),
    ("put the red block on the blue one, no rush", "run", ("red", "blue")),
    ("put red on blue, no, don't", "refuse", None),
    ("red on blue? not a chance", "refuse", None),
    ("i forbid you to put red on blue", "refuse", None),
    # 2026-12-21 (later): what a sentence says besides its placements (a helper's probe of 900 sentences)
    ("if green is on yellow, put red on blue", "refuse", None),
    ("put red on blue if red is bigger than blue", "refuse", None),
    ("yesterday you put green on yellow. today put red on blue", "refuse", None),
    ("I hate green on yellow. put red on blue", "refuse", None),
    ("put red on blue, because green on yellow is boring", "refuse", None),
    ("I'm not sure whether red or green should go on blue", "refuse", None),
    ("put neither red nor green on blue", "refuse", None),
    ("put red on blue twice", "refuse", None),
    ("put red on blue tomorrow", "refuse", None),
    ("put red on blue, just kidding", "refuse", None),
    ("hold red above blue", "refuse", None),
    ("move red towards blue", "refuse", None),
    ("put red on the blue side of the table", "refuse", None),
    ("put red on the blue mat", "refuse", None),
    ("put the lemon on the green block", "refuse", None),
    ("put red on blue's neighbour", "refuse", None),
    ("put red, or rather green, on blue", "run", ("green", "blue")),  # a self-repair, read as corrected
    ("put the red, no the green one on blue", "run", ("green", "blue")),
    ("put green, I mean red, on blue", "run", ("red", "blue")),
    ("put red on yellow no on blue", "run", ("red", "blue")),
    ("put yellow on green, my bad, yellow on red", "run", ("yellow", "red")),
    ("put red on blue, no green", "refuse", None),  # "no green": green instead of blue, or no green at all?
    ("Put red on blue. No, green.", "refuse", None),  # green instead of red, or of blue?
    ("put red on blue never mind", "refuse", None),
    ("put red on blue, I changed my mind", "refuse", None),
    ("later put red on blue", "refuse", None),
    ("should green be on yellow, put red on blue", "refuse", None),
    ("if you can't put red on blue, put it on green", "refuse", None),
    ("put the leftmost block on the leftmost block", "refuse", None),
    ("put the middle block on yellow", "refuse", None),
    ("put the yellowy-green one on blue", "refuse", None),
    ("put red on the blue block's box", "refuse", None),
    ("put green on red and leave yellow alone", "run", ("green", "red")),
    ("put red on blue and leave blue alone", "refuse", None),
    ("red on blue green on red", "run", (("red", "blue"), ("green", "red"))),
    ("put red on blue and after put green on red", "run", (("red", "blue"), ("green", "red"))),
    ("don't put red on blue green on yellow", "refuse", None),
    ("make a tower of red and blue", "refuse", None),
    ("stack red on blue and then stack the rest", "refuse", None),
    ("put the red book on blue", "refuse", None),
    ("put red on blue if you can", "run", ("red", "blue")),
    ("if possible, put the green one on yellow", "run", ("green", "yellow")),
    ("put red on blue, and once that's done put green on red", "run", (("red", "blue"), ("green", "red"))),
    ("I'd like the yellow block on the red one", "run", ("yellow", "red")),
]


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
    a = ap.parse_args(argv)
    from dreamplan.planner.planner import Planner
    from dreamplan.planner.verdict import decide
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene

    planner = Planner.load()
    rows = []
    for seed in (int(s) for s in a.seeds.split(",")):
        sim = load_scene(seed=seed)
        obs, cam = sim.observe(planner.size), CameraModel.from_sim(sim)
        for text, want, reading in CASES:
            v = decide(planner, obs, text, camera=cam, images=False, plan_all=False)
            meant = _placements(reading)
            got = tuple(v.best.placements) if v.ok and v.best is not None else None
            task = meant is not None and len(meant) > 1
            # a task's plan that does not carry it out is never executed (the pipeline refuses it, exit 1): it is
            # counted under tasks_carried_out, not as a wrong execution
            wrong = v.ok and (want == "refuse" or got != meant or (not v.best.carried_out and not task))
            rows.append({"seed": seed, "text": text, "want": want, "kind": v.kind,
                         "reading": None if got is None else [list(x) for x in got],
                         "task": task, "understood": v.ok and got == meant,
                         "wrong_execution": wrong, "right": (want == "refuse" and not v.ok) or
                         (want == "run" and v.ok and got == meant and v.best.carried_out), "reason": v.reason})
    valid = [r for r in rows if r["want"] == "run"]
    refuse = [r for r in rows if r["want"] == "refuse"]
    tasks = [r for r in valid if r["task"]]
    summary = {"instructions": len(CASES), "seeds": a.seeds, "commands": len(rows),
               "wrong_executions": sum(r["wrong_execution"] for r in rows),
               "refused_or_questioned": f"{sum(r['right'] for r in refuse)}/{len(refuse)}",
               "valid_executed_correctly": f"{sum(r['right'] for r in valid)}/{len(valid)}",
               "tasks_understood": f"{sum(r['understood'] for r in tasks)}/{len(tasks)}",
               "tasks_carried_out": f"{sum(r['right'] for r in tasks)}/{len(tasks)}"}
    if a.json:
        json.dump({"summary": summary, "rows": rows}, sys.stdout, indent=2)
        print()
    else:
        for r in rows:
            if not r["right"]:
                print(f"seed {r['seed']}: {r['text']!r}: want {r['want']}, got {r['kind']} {r['reading']} -- "
                      f"{r['reason'][:110]}")
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
