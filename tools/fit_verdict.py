"""Fit the verdict's calibration on validation-split commands (never on seeds >= 10000).

    python tools/fit_verdict.py                      # 400 validation scenes, writes the JSON
    python tools/fit_verdict.py --scenes 100 --dry-run

Validation scenes are the seeds below 10000 with seed % 10 == 1 (the training data's
validation split). For each scene: its natural command (seen phrasing only, as
validation never uses held-out phrasing), a templated one and one command of every
verdict family. From each command's readings and the model's pick / place
distributions (one plan per command, the instruction as said):

Readings are taken without the camera's narrowing of position words ("leftmost",
"nearest"), so that the model's distribution alone weighs them: that distribution is
what the temperature calibrates (at run time the camera narrows first, and the model
weighs what remains).

- ``temperature`` minimises the negative log-likelihood of the reading meant, over
  commands with more than one reading whose probabilities depend on the model (a
  role named by its position), on a grid;
- ``ok_threshold``: among the values on a grid at which, of the commands with more
  than one reading, those whose first reading reaches it are wrong at most
  ``--max-wrong`` of the time (a wrong execution), the highest (the most cautious) that
  still lets run all but ``--max-refused`` (1 %) of the commands the most permissive of
  them lets run.

Writes ``dreamplan/planner/verdict_calibration.json`` with the command, the seeds and
what was measured.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

TEMPERATURES = (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0)
THRESHOLDS = (0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.93, 0.95, 0.97, 0.98, 0.99)


def collect(scenes: int) -> list[dict]:
    from dreamplan.language.generator import SceneFacts, natural, templated
    from dreamplan.language.meaning import read
    from dreamplan.language.verdict_families import VERDICT_FAMILIES, verdict_command
    from dreamplan.planner.planner import InstructionError, Planner
    from dreamplan.planner.verdict import readings, seen_colours
    from dreamplan.sim.camera import CameraModel
    from dreamplan.sim.loader import load_scene
    from dreamplan.tasks import EVAL_SEED_START, random_goal

    planner = Planner.load()
    seeds = [s for s in range(1, EVAL_SEED_START, 10)][:scenes]
    assert all(s < EVAL_SEED_START and s % 10 == 1 for s in seeds)
    rows = []
    for seed in seeds:
        sim = load_scene(seed=seed)
        goal = random_goal(np.random.default_rng([seed, 1]))
        obs = sim.observe(planner.size)
        seen = seen_colours(obs, CameraModel.from_sim(sim))
        rng = np.random.default_rng([seed, 5])
        texts = [
            ("template", templated(goal, rng).text, (goal.pick, goal.place)),
            ("natural", natural(goal, rng, SceneFacts.from_sim(sim)).text, (goal.pick, goal.place)),
        ]
        for k, fam in enumerate(VERDICT_FAMILIES):
            case = verdict_command(fam, goal, np.random.default_rng([seed, 11, k]))
            texts.append((fam, case.sentence.text, case.truth))
        for fam, text, truth in texts:
            parse = read(text)
            if parse.refused or not parse.placements:
                continue
            # without the camera's narrowing of "leftmost", "nearest", ...: the model's
            # distribution alone weighs those readings, which is what is calibrated
            options, _, grounding = readings(parse, seen, positional=False)
            if len(options) < 2 or truth is None or tuple(truth) not in options:
                continue
            pick_d = place_d = {}
            if parse.model_readable and not parse.both_orders:
                try:
                    pick_d, place_d = planner.imagine(obs, text, images=False).role_probabilities()
                except InstructionError:
                    pass
            rows.append(
                {
                    "seed": seed,
                    "family": fam,
                    "text": text,
                    "options": options,
                    "truth": list(truth),
                    "pick_d": pick_d,
                    "place_d": place_d,
                    "parse": parse,
                }
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    from dreamplan.planner.verdict import CALIBRATION_FILE, POSITION_WORDS, reading_probabilities

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=400)
    ap.add_argument("--max-wrong", type=float, default=0.002, help="largest error rate of ok multi-reading verdicts")
    ap.add_argument(
        "--max-refused",
        type=float,
        default=0.01,
        help="share of the most permissive threshold's ok commands a more cautious one may refuse",
    )
    ap.add_argument("--dry-run", action="store_true", help="print, do not write the JSON")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = collect(args.scenes)
    informative = [
        r
        for r in rows
        if r["pick_d"] and (set(r["parse"].pick.properties) | set(r["parse"].place.properties)) & POSITION_WORDS
    ]

    def probs(r: dict, t: float) -> np.ndarray:
        return reading_probabilities(r["parse"], r["options"], r["pick_d"], r["place_d"], t)

    nll = {}
    for t in TEMPERATURES:
        nll[t] = (
            float(
                np.mean(
                    [-math.log(max(probs(r, t)[r["options"].index(tuple(r["truth"]))], 1e-12)) for r in informative]
                )
            )
            if informative
            else 0.0
        )
    best = min(nll.values()) if informative else 0.0
    # ties (no validation error to learn from) go to the temperature nearest 1: the model as it is
    temperature = min((t for t in TEMPERATURES if nll[t] <= best + 1e-3), key=lambda t: abs(math.log(t)))
    table = {}
    for tau in THRESHOLDS:
        ok = wrong = 0
        for r in rows:
            p = probs(r, temperature)
            k = int(np.argmax(p))
            if p[k] >= tau:
                ok += 1
                wrong += tuple(r["options"][k]) != tuple(r["truth"])
        table[tau] = {"ok": ok, "wrong": wrong}
    n = len(rows)
    good = [tau for tau in THRESHOLDS if table[tau]["wrong"] <= args.max_wrong * n]
    most = max((table[tau]["ok"] for tau in good), default=0)
    # the most cautious threshold that still lets run all but at most --max-refused of the commands the
    # most permissive allowed one lets run (a single validation command must not decide between 0.7 and 0.99)
    threshold = max((tau for tau in good if table[tau]["ok"] >= (1 - args.max_refused) * most), default=max(THRESHOLDS))
    doc = {
        "temperature": temperature,
        "ok_threshold": threshold,
        "command": "python tools/fit_verdict.py"
        + (f" --scenes {args.scenes}" if args.scenes != 400 else "")
        + (f" --max-wrong {args.max_wrong}" if args.max_wrong != 0.002 else ""),
        "seeds": "validation split: seeds < 10000 with seed % 10 == 1, the first " + str(args.scenes),
        "multi_reading_commands": n,
        "informative_commands": len(informative),
        "nll_by_temperature": {str(k): round(v, 4) for k, v in nll.items()},
        "ok_and_wrong_by_threshold": {str(k): v for k, v in table.items()},
        "families": {f: sum(r["family"] == f for r in rows) for f in dict.fromkeys(r["family"] for r in rows)},
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(doc, indent=2))
    if not args.dry_run:
        Path(CALIBRATION_FILE).write_text(json.dumps(doc, indent=2) + "\n")
        print(f"wrote {CALIBRATION_FILE}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
