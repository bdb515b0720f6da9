"""Parse and verdict latency of 20-word instructions, on one core.

    python benchmarks/language_latency.py            # 200 repeats of each sentence
    python benchmarks/language_latency.py --repeats 50

For each sentence of 20 words (written here, as people type them: the grammar's
forms), the time of ``dreamplan.language.meaning.read`` (the meaning alone) and of
``dreamplan.planner.verdict.decide`` with no planner on the first observation of scene
seed 5 (the meaning, what the camera sees, the readings and their feasibility; the
model's own plan is timed by benchmarks/plan_latency.py). The spelling corrector's
cache is cleared before each call. Prints p50 and p95 in milliseconds, over all
sentences and for those the grammar reads and those refused for their speech act;
the target is p95 <= 5 ms. Run it on one core
(``taskset -c 0``) on an otherwise idle machine: other processes show in the p95.
"""

from __future__ import annotations

import argparse
import json
import os
import time

SENTENCES = [
    "could you please take the red block and put it on top of the blue block then green on it",
    "take the red block in your hand, lift it off the table, move it to blue and let go now",
    "please put the yellow block on the green block, then put the red block on top of it, thanks robot",
    "make a stack for me: blue at the bottom, then red, then green on top of it, thank you robot",
    "put the leftmost block on the block nearest to you, and then put the green one on top please now",
    "put red on green, no wait, put red on blue please, and then put yellow on top of it now",
]


def _p(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    a = ap.parse_args(argv)
    from dreamplan.language import meaning, tokens
    from dreamplan.planner.verdict import decide
    from dreamplan.sim.loader import load_scene

    obs = load_scene(seed=5).observe()
    for s in SENTENCES:
        assert len(s.replace(",", " ").replace(":", " ").split()) == 20, (len(s.split()), s)
        decide(None, obs, s)  # load the lexicon, the colour tables and the parser once
    readers = {s: meaning.read(s).reader for s in SENTENCES}
    rows: dict[str, dict[str, float]] = {}
    for name, call in (("meaning", lambda s: meaning.read(s)), ("verdict", lambda s: decide(None, obs, s))):
        times: dict[str, list[float]] = {"all": [], "grammar": [], "acts": []}
        for _ in range(a.repeats):
            for s in SENTENCES:
                tokens._corrected.cache_clear()
                t0 = time.perf_counter()
                call(s)
                ms = 1000 * (time.perf_counter() - t0)
                times["all"].append(ms)
                times[readers[s]].append(ms)
        for part, xs in times.items():
            if xs:
                rows[f"{name}_{part}"] = {
                    "p50_ms": round(_p(xs, 0.5), 3),
                    "p95_ms": round(_p(xs, 0.95), 3),
                    "calls": len(xs),
                }
    print(
        json.dumps(
            {
                "sentences": len(SENTENCES),
                "words": 20,
                "read_by": {r: sum(v == r for v in readers.values()) for r in ("grammar", "acts")},
                **rows,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
