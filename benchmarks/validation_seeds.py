"""Single placements on validation-split seeds: where execution details are tuned.

    python benchmarks/validation_seeds.py --scenes 100 --workers 2
    python benchmarks/validation_seeds.py --scenes 100 --no-release-raise

Runs the published templated and natural conditions (one episode as ``dreamplan eval``
runs it: the shipped model, rrt-connect, open loop) on seeds 1, 11, 21, ... (seed % 10
== 1 is the validation split of the single-placement data: never trained on, and not
the evaluation seeds 10000 and up, which are never used to choose anything).
``--no-release-raise`` turns off the retry of a release goal found in collision
(``dreamplan.execution.episode.RELEASE_RAISE_M``) to measure what it buys. Prints each
failed episode and each episode whose steps carry a note, then successes per command
family.
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool


def _episode(args: tuple[str, str, int, bool]) -> tuple[str, int, bool, str | None, list[str]]:
    model, condition, seed, release_raise = args
    import dreamplan.execution.episode as episode
    from dreamplan.evaluation.runner import evaluate_episode

    if not release_raise:
        episode.RELEASE_RAISE_M = ()
    rec = evaluate_episode((model, condition, seed))
    notes = [f"{s['verb']}: {s['note']}" for s in rec["steps"] if s.get("note")]
    return condition, seed, bool(rec["success"]), rec.get("failure"), notes


def main() -> None:
    from dreamplan.planner.planner import default_model_dir

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=100, help="validation seeds per command family")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--model", default=None, help="model directory (default: the shipped model)")
    ap.add_argument("--no-release-raise", action="store_true", help="do not retry a release in collision higher")
    args = ap.parse_args()
    model = args.model or str(default_model_dir())
    seeds = [10 * i + 1 for i in range(args.scenes)]
    if seeds[-1] >= 6000:
        sys.exit("--scenes must be at most 600 (seeds below 6000 hold the single-placement data)")
    jobs = [(model, c, s, not args.no_release_raise) for c in ("template", "natural") for s in seeds]
    done: dict[str, list[bool]] = {"template": [], "natural": []}
    with Pool(args.workers) as pool:
        for condition, seed, ok, failure, notes in pool.imap(_episode, jobs):
            done[condition].append(ok)
            if not ok or any(n.startswith("release:") for n in notes):
                print(f"{condition} seed {seed}: {'ok' if ok else failure}; " + ("; ".join(notes) or "no note"),
                      flush=True)
    for condition, oks in done.items():
        print(f"{condition}: {sum(oks)}/{len(oks)} successful "
              f"(release raise {'off' if args.no_release_raise else 'on'})")


if __name__ == "__main__":
    main()
