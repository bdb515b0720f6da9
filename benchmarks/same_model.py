"""Is a retrained model "the same" as the shipped one? Issue 31's rule, measured.

A candidate counts as the same when each headline held-out figure lies within the 95 %
(Wilson) interval of the reference model's, or beyond it on the better side: the
published conditions with a model in them (GT action, templated, natural; the oracle
has none), the verdicts, prospection, tasks of two and three placements
(re-planning, as ``run`` does), held-out looks inside the training envelope and
re-planning after each fault. Each group of figures is one ``dreamplan eval`` command
per model (printed as it starts, so any figure can be rerun by hand), written under
``--out`` (``OUT/candidate/GROUP``, ``OUT/reference/GROUP``); a group whose
``results.json`` already holds every episode for the same model is read, not run again::

    python benchmarks/same_model.py --reference models/dreamcell --candidate models-new/dreamcell-s3 --out eval/same
    python benchmarks/same_model.py --reference models/dreamcell --candidate M --groups published,faults

It prints one row per figure (reference, its interval, candidate, same or not) and
writes them to ``OUT/same_model.json``. Held-out seeds (>= 10000), as ``dreamplan
eval`` takes: a measurement, never a tuning tool. Exit status 0 whether or not the
candidate is the same; 1 when an evaluation failed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["GROUPS", "figures", "compare", "main"]

#: group -> (the eval arguments besides --model, --episodes, --out; episodes as a fraction of --episodes)
GROUPS: dict[str, tuple[list[str], float]] = {
    "published": (["--condition", "all,verdicts,prospection"], 1.0),
    "sequences": (
        ["--condition", "sequence:2:template,sequence:3:template,sequence:2:natural,sequence:3:natural", "--recovery"],
        1.0,
    ),
    "appearance": (
        [
            "--condition",
            ",".join(
                f"appearance:{f}:inside:{c}"
                for f in ("table", "light", "camera", "block")
                for c in ("template", "natural")
            ),
        ],
        0.5,
    ),
    "fault-drop": (["--condition", "template", "--fault", "drop", "--recovery"], 1.0),
    "fault-moved-target": (["--condition", "template", "--fault", "moved-target", "--recovery"], 1.0),
    "fault-slip": (["--condition", "template", "--fault", "slip", "--recovery"], 1.0),
}
_ALIASES = {"faults": ["fault-drop", "fault-moved-target", "fault-slip"]}


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    from dreamplan.evaluation.metrics import wilson_interval

    return wilson_interval(k, n, z)


def figures(results: dict[str, Any], group: str) -> dict[str, tuple[int, int, bool]]:
    """The headline figures of one ``results.json``: name -> (count, of, higher is better)."""
    out: dict[str, tuple[int, int, bool]] = {}
    for agg in results["aggregates"].values():
        cond = agg["condition"]
        if cond == "oracle":  # the true plan: no model in it
            continue
        name = cond if not group.startswith("fault-") else f"{cond} {group}"
        if "verdicts" in agg:
            o = agg["verdicts"]["overall"]
            for key, better in (("verdict_accuracy", True), ("wrong_executions", False), ("false_refusals", False)):
                out[f"verdicts: {key.replace('_', ' ')}"] = (o[key]["count"], o[key]["of"], better)
            continue
        out[f"{name}: success"] = (agg["successes"], agg["episodes"], True)
        if "prospection" in agg:
            fin = agg["prospection"]["final"]
            n = fin["successful_episodes"]
            out[f"{name}: every block imagined within 1.5 cm"] = (round(fin["all_blocks_within_1_5_cm"] * n), n, True)
    return out


def compare(ref: dict[str, tuple[int, int, bool]], cand: dict[str, tuple[int, int, bool]]) -> list[dict[str, Any]]:
    """One row per figure both have: the candidate is the same when its rate lies within the
    reference's 95 % interval or beyond it on the better side."""
    rows = []
    for name, (k, n, better) in ref.items():
        if name not in cand:
            continue
        ck, cn, _ = cand[name]
        lo, hi = _wilson(k, n)
        rate = ck / cn if cn else float("nan")
        same = rate >= lo - 1e-12 if better else rate <= hi + 1e-12
        rows.append(
            {
                "figure": name,
                "reference": [k, n],
                "interval": [round(lo, 4), round(hi, 4)],
                "candidate": [ck, cn],
                "same": bool(same),
            }
        )
    return rows


def _complete(path: Path, model: str, args: list[str], episodes: int) -> dict[str, Any] | None:
    """``path``'s results.json when it holds every episode of this command for ``model``, else None."""
    f = path / "results.json"
    if not f.is_file():
        return None
    r = json.loads(f.read_text())
    cfg = r["config"]
    if [str(Path(m).resolve()) for m in cfg.get("models") or []] != [str(Path(model).resolve())]:
        return None  # another model's results (the directory is rerun into: eval refuses what it did not write)
    faults = [args[i + 1] for i, x in enumerate(args) if x == "--fault"]
    if cfg.get("recovery") != ("--recovery" in args) or sorted(cfg.get("faults") or []) != sorted(faults):
        return None
    if not r["aggregates"] or any(agg["episodes"] < episodes for agg in r["aggregates"].values()):
        return None
    return r


def _evaluate(model: str, role: str, group: str, episodes: int, out: Path, workers: int) -> dict[str, Any]:
    """The results of ``group`` for ``model`` (``role``: reference or candidate, its directory under ``out``)."""
    args, share = GROUPS[group]
    n = max(1, round(episodes * share))
    path = out / role / group
    done = _complete(path, model, args, n)
    if done is not None:
        print(f"# {group} of {model}: read {path / 'results.json'}", flush=True)
        return done
    cmd = [
        "dreamplan",
        "eval",
        "--model",
        model,
        *args,
        "--episodes",
        str(n),
        "--workers",
        str(workers),
        "--out",
        str(path),
    ]
    print("$ " + " ".join(cmd), flush=True)
    proc = subprocess.run([sys.executable, "-m", "dreamplan", *cmd[1:]], stdout=subprocess.DEVNULL)
    if proc.returncode != 0:
        raise SystemExit(f"same_model.py: `{' '.join(cmd)}` failed (exit {proc.returncode})")
    return json.loads((path / "results.json").read_text())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reference", required=True, help="the shipped model's directory")
    p.add_argument("--candidate", required=True, help="the retrained model's directory")
    p.add_argument("--out", type=Path, default=Path("eval/same"))
    p.add_argument("--episodes", type=int, default=200, help="episodes per condition (looks: half as many)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--groups", default=",".join(["published", "sequences", "appearance", "faults"]))
    a = p.parse_args(argv)
    groups = [g for name in a.groups.split(",") for g in _ALIASES.get(name, [name])]
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        p.error(f"unknown group {unknown[0]!r}; valid: {', '.join([*GROUPS, *_ALIASES])}")
    rows: list[dict[str, Any]] = []
    for group in groups:
        # the candidate first: a miss shows early
        cand = figures(_evaluate(a.candidate, "candidate", group, a.episodes, a.out, a.workers), group)
        ref = figures(_evaluate(a.reference, "reference", group, a.episodes, a.out, a.workers), group)
        rows += [{"group": group, **r} for r in compare(ref, cand)]
    print("\n| figure | reference | 95 % interval | candidate | same |\n|---|---|---|---|---|")
    for r in rows:
        (k, n), (lo, hi), (ck, cn) = r["reference"], r["interval"], r["candidate"]
        same = "yes" if r["same"] else "NO"
        print(f"| {r['figure']} | {k}/{n} | {100 * lo:.1f}-{100 * hi:.1f} % | {ck}/{cn} | {same} |")
    verdict = all(r["same"] for r in rows)
    tally = f"{sum(r['same'] for r in rows)}/{len(rows)} figures"
    print(f"\nthe candidate is {'the same' if verdict else 'not the same'} by issue 31's rule ({tally})")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "same_model.json").write_text(
        json.dumps(
            {"reference": a.reference, "candidate": a.candidate, "episodes": a.episodes, "same": verdict, "rows": rows},
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
