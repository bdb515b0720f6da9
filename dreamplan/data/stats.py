"""Dataset statistics: what ``dreamplan data stats`` prints."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from dreamplan.data.shards import Dataset
from dreamplan.language.generator import tokenize
from dreamplan.sim.look import ENVELOPE, Look

__all__ = ["dataset_stats", "look_envelope"]

SPLITS = ("train", "val", "test")


def _split_stats(eps: list[dict]) -> dict[str, Any]:
    vocab: set[str] = set()
    lengths: list[int] = []
    families: Counter[str] = Counter()
    rules: Counter[str] = Counter()
    held_out = 0
    for e in eps:
        for c in e["commands"]:
            toks = tokenize(c["text"])
            vocab.update(toks)
            lengths.append(len(toks))
            families[c["family"]] += 1
            rules.update(f"{c['family']}:{r}" for r in c["rules"])
            held_out += bool(c["held_out"])
    n = len(eps)
    ok = sum(e["success"] for e in eps)
    tasks: Counter[str] = Counter()
    for e in eps:
        k = len(e.get("task", [e.get("goal")]))
        where = e.get("arrangement", "flat")
        tasks[f"k={k} {where}"] += 1  # k placements, the blocks starting flat or stacked
        if e["success"]:
            tasks[f"k={k} {where} ok"] += 1
    ln = np.array(lengths) if lengths else np.zeros(1)
    hist = Counter(min(int(v) // 5 * 5, 30) for v in lengths)
    return {
        "episodes": n,
        "successes": ok,
        "success_rate": round(ok / n, 4) if n else None,
        "steps": int(sum(e["frames"] for e in eps)),
        "commands": len(lengths),
        "held_out_commands": held_out,
        "vocabulary_size": len(vocab),
        "sentence_length": {
            "min": int(ln.min()),
            "median": float(np.median(ln)),
            "mean": round(float(ln.mean()), 2),
            "max": int(ln.max()),
            "histogram": {(f"{k}-{k + 4}" if k < 30 else "30+"): hist[k] for k in sorted(hist)},
        },
        "tasks": dict(sorted(tasks.items())),
        "families": dict(sorted(families.items())),
        "rules": dict(sorted(rules.items())),
        "_vocab": vocab,
    }


def look_envelope(eps: list[dict]) -> dict[str, Any]:
    """The looks of episodes ``eps``: how many of each kind, the table textures, and
    per look parameter (names and units of :data:`dreamplan.sim.look.ENVELOPE`; the
    per-light and per-block values pooled) the [min, max] drawn next to the training
    envelope. Episodes recorded before looks existed count as ``default``."""
    kinds: Counter[str] = Counter()
    textures: Counter[str] = Counter()
    lo: dict[str, float] = {}
    hi: dict[str, float] = {}
    for e in eps:
        look = Look.from_dict(e["look"]) if e.get("look") else Look.default()
        kinds[look.kind.partition(":")[0] if look.kind.startswith(("held-out", "outside")) else look.kind] += 1
        textures[look.table_texture] += 1
        for name, v in look.parameters().items():
            base = next(k for k in ENVELOPE if name == k or name.startswith(k + "_"))
            lo[base] = min(lo.get(base, v), v)
            hi[base] = max(hi.get(base, v), v)
    return {
        "kinds": dict(sorted(kinds.items())),
        "table_textures": dict(sorted(textures.items())),
        "parameters": {
            k: {"min": round(lo[k], 4), "max": round(hi[k], 4), "envelope": list(ENVELOPE[k])}
            for k in ENVELOPE
            if k in lo
        },
    }


def dataset_stats(ds: Dataset) -> dict[str, Any]:
    """Counts over the whole dataset and per split (JSON-ready)."""
    eps = ds.episodes()
    per = {s: _split_stats([e for e in eps if e["split"] == s]) for s in SPLITS}
    total = _split_stats(eps)
    train_vocab = per["train"]["_vocab"] | per["val"]["_vocab"]
    unseen = sorted(per["test"]["_vocab"] - train_vocab)
    for d in (*per.values(), total):
        d.pop("_vocab")
    return {
        "dataset": str(ds.root),
        "complete": ds.complete,
        "command": ds.manifest.get("command"),
        "total": total,
        "splits": per,
        "test_words_unseen_in_train_val": unseen,
        "looks": {"mode": (ds.manifest.get("looks") or {}).get("mode", "default"), **look_envelope(eps)},
    }
