"""Test-split figures of trained models measured on the same frames: the figures
``dreamplan train`` writes to ``metrics.json`` (actor error per verb, subgoal accuracy
by horizon), here for every model given, on the test split of the datasets given. A
model trained on another collection of the same seeds (the shipped one, say) is thus
compared with a new run on equal terms: two collections of the same seeds differ a
little (docs/model.md), and so do their test splits. Each model's frames are read
with its own options (horizon, end of plan, stride of sequence frames); a model whose
options differ from the first's is measured on other frames, and this is printed.

    python benchmarks/test_split.py --data data/demos --data data/sequences \\
        --model models/dreamcell --model runs/dreamcell-v7 [--out test-split.json]

``--model``: a run directory (``checkpoint.pt``, ``run.json``) or an exported model
directory (``manifest.json``, ``dreamcell.pt``). The first model is the reference:
each other's figures are printed beside it with their difference. The test split is
by scene seed among the training seeds; datasets that reach the evaluation seeds (or
share seeds) are refused, as ``dreamplan train`` refuses them.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

from dreamplan.data.shards import Dataset
from dreamplan.training import train as T
from dreamplan.training.export import run_dir_from_model
from dreamplan.training.dreamcell import DreamCellConfig
from dreamplan.training.frames import Frames

HORIZONS = (1, 5, 10, 15)


def _load(path: Path, tmp: Path):
    """(model, vocabulary, normalisation, run info) of a run or model directory (a
    model directory through a run directory rebuilt under ``tmp``, a new one)."""
    if (path / "checkpoint.pt").is_file():
        return T.load_run(path)
    run = Path(tempfile.mkdtemp(dir=tmp)) / "run"
    run_dir_from_model(path, run)
    return T.load_run(run)


def _frame_options(info: dict) -> dict:
    cfg = DreamCellConfig(**{**T._BEFORE_OPTIONS, **info["model"]})
    return {
        "horizon": cfg.horizon,
        "end_of_plan": cfg.end_of_plan,
        "sequence_stride": info["train_config"].get("sequence_stride", 1),
    }


def _rows(m: dict) -> list[tuple[str, float, str]]:
    """(name, value, unit) of every figure compared; lower is better for "cm"."""
    rows = []
    for key in ("actor_error_true_subgoals_step_start", "actor_error_true_subgoals"):
        for verb, v in m[key].items():
            rows.append((f"{key} {verb}", v["mean_cm"], "cm"))
    for key in ("subgoal_accuracy_episode_start", "subgoal_accuracy"):
        for fam, v in m[key].items():
            by_h = v["by_horizon"]
            for h in HORIZONS:
                if h <= len(by_h) and v["n"][h - 1]:
                    rows.append((f"{key} {fam} h{h}", 100 * by_h[h - 1]["tuple"], "%"))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, action="append", required=True, help="dataset directory (repeatable)")
    ap.add_argument(
        "--model",
        type=Path,
        action="append",
        required=True,
        help="run or model directory (repeatable; the first is the reference)",
    )
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument("--out", type=Path, help="also write every model's figures to this JSON file")
    args = ap.parse_args()
    if args.out and args.out.exists():
        ap.error(f"{args.out} exists; give a new --out")
    torch.set_num_threads(args.threads)
    datasets = [Dataset(d) for d in args.data]
    for d, ds in zip(args.data, datasets):
        if not ds.complete:
            ap.error(f"dataset {d} is incomplete; finish it with `{ds.manifest.get('command')}`")
    T._check_seeds([{"path": str(d), "seeds": ds.manifest["seeds"]} for d, ds in zip(args.data, datasets)])
    results: dict[str, dict] = {}
    frames_by_opts: dict[str, Frames] = {}
    with tempfile.TemporaryDirectory(prefix="dreamplan-test-split-") as tmp:
        for path in args.model:
            model, vocab, norm, info = _load(path, Path(tmp))
            opts = _frame_options(info)
            key = json.dumps(opts, sort_keys=True)
            if frames_by_opts and key not in frames_by_opts:
                print(
                    f"note: {path} reads its frames with other options ({opts}) than {args.model[0]}: "
                    "its figures are of other frames",
                    flush=True,
                )
            if (path / "checkpoint.pt").is_file() and not (path / "metrics.json").is_file():
                print(f"note: {path} has not finished training; measuring its latest checkpoint", flush=True)
            if key not in frames_by_opts:
                frames_by_opts[key] = Frames.read(datasets, [("test",)], **opts)[0]
            frames = frames_by_opts[key]
            frames.commands(vocab)
            t = time.perf_counter()
            results[str(path)] = T.test_metrics(model, frames, norm)
            print(
                f"{path}: {results[str(path)]['test_episodes']} test episodes, "
                f"{results[str(path)]['test_frames']} frames, {time.perf_counter() - t:.0f} s",
                flush=True,
            )
    names = list(results)
    ref = dict((r[0], r[1]) for r in _rows(results[names[0]]))
    for name in names[1:]:
        better = worse = 0
        print(f"\n{name} against {names[0]}:")
        for row, value, unit in _rows(results[name]):
            if row not in ref:
                continue
            d = value - ref[row]
            good = d < 0 if unit == "cm" else d > 0
            better, worse = better + (good and d != 0), worse + (not good and d != 0)
            print(f"  {row:58s} {ref[row]:7.3f} -> {value:7.3f} {unit:2s} {d:+.3f}")
        print(f"  better in {better}, worse in {worse} figures")
    if args.out:
        args.out.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
