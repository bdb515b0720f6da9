"""Generated natural commands the front end refuses (dreamplan.language.meaning.read): how many, and why.

    python benchmarks/generated_refusals.py                 # 3000 scenes x 4 commands
    python benchmarks/generated_refusals.py --scenes 500 --show 50

The commands come from the training generator (``generate_commands``: one templated
and three natural per scene, held-out phrasing allowed, its typos included) for
random goals and made-up block positions (no simulator, no evaluation seed). Every
one of them names one placement the parser should read; a refusal is a false one,
unless the generator's typo turned a word into another English word ("pace" for
"place"), which the parser does not guess (docs/verdicts.md). Prints the count and
the refused commands with their verdict, and which step read them (``acts``: refused for
their speech act; ``grammar``: read, or refused, by the grammar; ``--readers``: also for
every sentence of the committed corpus, tests/language/corpus/*.tsv).
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np


def main() -> None:
    from dreamplan.language.generator import SceneFacts, generate_commands
    from dreamplan.language.meaning import read
    from dreamplan.tasks import COLOURS, random_goal

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=3000)
    ap.add_argument("--show", type=int, default=30, help="refused commands to print")
    ap.add_argument("--readers", action="store_true", help="also count the readers of the committed corpus")
    a = ap.parse_args()
    refused, n = [], 0
    readers: Counter[str] = Counter()
    for s in range(a.scenes):
        rng = np.random.default_rng([s, 78])
        goal = random_goal(rng)
        xs, ds = rng.permutation([0.1, 0.35, 0.6, 0.85]), rng.permutation([0.3, 0.4, 0.5, 0.6])
        facts = SceneFacts(
            {c: float(xs[i]) for i, c in enumerate(COLOURS)}, {c: float(ds[i]) for i, c in enumerate(COLOURS)}
        )
        for c in generate_commands(goal, rng, facts, n_templated=1, n_natural=3, allow_held_out=True):
            n += 1
            p = read(c.text)
            readers[p.reader] += 1
            if p.refused:
                refused.append((c.text, p.kind, p.reason))
    print(f"{n} generated commands, {len(refused)} refused ({100 * len(refused) / n:.2f} %)")
    for text, kind, reason in refused[: a.show]:
        print(f"  {kind}: {text!r} -- {reason[:100]}")
    print("generated commands read by: " + ", ".join(f"{r} {readers[r]}" for r in ("acts", "grammar")))
    if a.readers:
        corpus = Path(__file__).resolve().parent.parent / "tests" / "language" / "corpus"
        said = [
            (f.name, raw.split("\t")[0], raw.split("\t")[2])
            for f in sorted(corpus.glob("*.tsv"))
            if f.name != "not_yet.tsv"
            for raw in f.read_text(encoding="utf-8").splitlines()
            if raw.strip() and not raw.startswith("#")
        ]
        got: Counter[tuple[str, str, str]] = Counter()
        for name, expect, text in said:
            got[(read(text).reader, name, expect)] += 1
        total = Counter(r for r, _, _ in got.elements())
        print(f"corpus ({len(said)} sentences) read by: " + ", ".join(f"{r} {total[r]}" for r in ("acts", "grammar")))
        for (reader, name, expect), k in sorted(got.items()):
            print(f"  {reader}: {name} {expect} {k}")


if __name__ == "__main__":
    main()
