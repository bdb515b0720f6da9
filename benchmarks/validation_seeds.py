"""Single placements on validation-split seeds: where execution details are tuned.

    python benchmarks/validation_seeds.py --scenes 100 --workers 2
    python benchmarks/validation_seeds.py --scenes 100 --no-release-raise
    python benchmarks/validation_seeds.py --scenes 200 --conditions prospection --records val-prospection.jsonl

Runs the published templated and natural conditions (one episode as ``dreamplan eval``
runs it: the shipped model, rrt-connect, open loop) on seeds 1, 11, 21, ... (seed % 10
== 1 is the validation split of the single-placement data: never trained on, and not
the evaluation seeds 10000 and up, which are never used to choose anything).
``--conditions`` takes any single-placement condition of ``dreamplan eval`` (e.g.
``prospection``); ``--records FILE`` writes every episode's record as JSON lines.
``--no-release-raise`` turns off the retry of a release goal found in collision
(``dreamplan.execution.episode.RELEASE_RAISE_M``) to measure what it buys. Prints each
failed episode and each episode whose steps carry a note, then successes per command
family (and for ``prospection``, in how many successful episodes every block was
imagined within 1.5 cm of where it ended).
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool


def _episode(args: tuple[str, str, int, bool]) -> dict:
    model, condition, seed, release_raise = args
    import dreamplan.execution.episode as episode
    from dreamplan.evaluation.runner import evaluate_episode

    if not release_raise:
        episode.RELEASE_RAISE_M = ()
    return dict(evaluate_episode((model, condition, seed)))


def main() -> None:
    from dreamplan.planner.planner import default_model_dir

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=100, help="validation seeds per command family")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--model", default=None, help="model directory (default: the shipped model)")
    ap.add_argument("--no-release-raise", action="store_true", help="do not retry a release in collision higher")
    ap.add_argument("--conditions", default="template,natural", help="comma-separated single-placement conditions")
    ap.add_argument("--records", default=None, help="write every episode's record to this JSON-lines file")
    args = ap.parse_args()
    model = args.model or str(default_model_dir())
    seeds = [10 * i + 1 for i in range(args.scenes)]
    if seeds[-1] >= 6000:
        sys.exit("--scenes must be at most 600 (seeds below 6000 hold the single-placement data)")
    conditions = args.conditions.split(",")
    jobs = [(model, c, s, not args.no_release_raise) for c in conditions for s in seeds]
    done: dict[str, list[bool]] = {c: [] for c in conditions}
    imagined: dict[str, list[bool]] = {c: [] for c in conditions}  # prospection: every block within 1.5 cm at the end
    records = open(args.records, "x") if args.records else None  # never overwrites a file
    with Pool(args.workers) as pool:
        for rec in pool.imap(_episode, jobs):
            condition, seed, ok, failure = rec["condition"], rec["seed"], bool(rec["success"]), rec.get("failure")
            notes = [f"{s['verb']}: {s['note']}" for s in rec["steps"] if s.get("note")]
            if records is not None:
                records.write(json.dumps(rec) + "\n")
                records.flush()
            done[condition].append(ok)
            final = (rec.get("prospection") or {}).get("final_within_tolerance")
            if ok and final is not None:
                imagined[condition].append(bool(final))
            if not ok or any("release goal raised" in n for n in notes):
                print(
                    f"{condition} seed {seed}: {'ok' if ok else failure}; " + ("; ".join(notes) or "no note"),
                    flush=True,
                )
    for condition, oks in done.items():
        print(
            f"{condition}: {sum(oks)}/{len(oks)} successful (release raise {'off' if args.no_release_raise else 'on'})"
        )
        if imagined[condition]:
            near = imagined[condition]
            print(f"{condition}: every block imagined within 1.5 cm of where it ended in {sum(near)}/{len(near)}")


if __name__ == "__main__":
    main()
