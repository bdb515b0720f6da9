"""Single placements on validation-split seeds: where execution details are tuned.

    python benchmarks/validation_seeds.py --scenes 100 --workers 2
    python benchmarks/validation_seeds.py --scenes 100 --no-release-raise
    python benchmarks/validation_seeds.py --scenes 200 --conditions prospection --records val-prospection.jsonl
    python benchmarks/validation_seeds.py --scenes 200 --robot panda --no-grasp-check

Runs the published templated and natural conditions (one episode as ``dreamplan eval``
runs it: the shipped model, rrt-connect, open loop) on seeds 1, 11, 21, ... (seed % 10
== 1 is the validation split of the single-placement data: never trained on, and not
the evaluation seeds 10000 and up, which are never used to choose anything).
``--conditions`` takes any single-placement condition of ``dreamplan eval`` (e.g.
``prospection``); ``--records FILE`` writes every episode's record as JSON lines.
``--no-release-raise`` turns off the retry of a release goal found in collision
(``dreamplan.execution.episode.RELEASE_RAISE_M``) and ``--no-grasp-check`` the check of
the ``grasp`` goal against the block's seen centre
(``dreamplan.perception.grasp.checked_grasp``), to measure what each buys. ``--robot``
builds that robot's scenes (and takes its shipped model). Prints each
failed episode and each episode whose steps carry a note, then successes per command
family.
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool


def _episode(args: tuple[str, str, int, bool, bool, str | None]) -> dict:
    model, condition, seed, release_raise, grasp_check, robot = args
    from dataclasses import replace

    import dreamplan.execution.episode as episode
    import dreamplan.execution.recovery as recovery
    from dreamplan.evaluation.runner import _OPEN_LOOP, evaluate_episode

    if not release_raise:
        episode.RELEASE_RAISE_M = ()
    if not grasp_check:
        recovery.checked_grasp = lambda *a: None  # every align and grasp goal passes as the actor gave it
    return dict(evaluate_episode((model, condition, seed), replace(_OPEN_LOOP, robot=robot)))


def main() -> None:
    from dreamplan.planner.planner import default_model_dir

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=100, help="validation seeds per command family")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--model", default=None, help="model directory (default: the shipped model)")
    ap.add_argument("--no-release-raise", action="store_true", help="do not retry a release in collision higher")
    ap.add_argument("--no-grasp-check", action="store_true", help="grasp goals as the actor gives them")
    ap.add_argument("--robot", default=None, help="robot name or TOML (default: the default robot)")
    ap.add_argument("--conditions", default="template,natural", help="comma-separated single-placement conditions")
    ap.add_argument("--records", default=None, help="write every episode's record to this JSON-lines file")
    args = ap.parse_args()
    from dreamplan.errors import DreamplanError

    try:
        model = args.model or str(default_model_dir(args.robot))
    except DreamplanError as exc:  # a robot with no shipped model (a TOML of one's own): say which --model
        ap.error(f"{exc}; give its model with --model DIR")
    seeds = [10 * i + 1 for i in range(args.scenes)]
    if seeds[-1] >= 6000:
        sys.exit("--scenes must be at most 600 (seeds below 6000 hold the single-placement data)")
    conditions = args.conditions.split(",")
    jobs = [
        (model, c, s, not args.no_release_raise, not args.no_grasp_check, args.robot) for c in conditions for s in seeds
    ]
    done: dict[str, list[bool]] = {c: [] for c in conditions}
    records = open(args.records, "x") if args.records else None  # never overwrites a file
    with Pool(args.workers) as pool:
        for rec in pool.imap(_episode, jobs):
            condition, seed, ok, failure = rec["condition"], rec["seed"], bool(rec["success"]), rec.get("failure")
            notes = [f"{s['verb']}: {s['note']}" for s in rec["steps"] if s.get("note")]
            if records is not None:
                records.write(json.dumps(rec) + "\n")
                records.flush()
            done[condition].append(ok)
            if not ok or any("release goal raised" in n for n in notes):
                print(
                    f"{condition} seed {seed}: {'ok' if ok else failure}; " + ("; ".join(notes) or "no note"),
                    flush=True,
                )
    for condition, oks in done.items():
        print(
            f"{condition}: {sum(oks)}/{len(oks)} successful (release raise {'off' if args.no_release_raise else 'on'}, "
            f"grasp check {'off' if args.no_grasp_check else 'on'})"
        )


if __name__ == "__main__":
    main()
