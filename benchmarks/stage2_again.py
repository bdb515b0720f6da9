"""Train stage 2 of a finished run again from its stage-1 weights: how much the stage-2
figures (subgoal accuracy) vary from one stage-2 training to the next on the same
encoder, or what other stage-2 settings do to them.

    python benchmarks/stage2_again.py runs/dreamcell-v7 runs/v7-stage2-again \\
        --workers 1 --threads 2 --sample-seed 7 --dropout-seed 12345
    dreamplan train --data data/demos --data data/sequences --out runs/v7-stage2-again \\
        --workers 1 --threads 2

The first command writes a new run directory that stands at the end of stage 1: the
source run's ``run.json`` with the given team settings (``--workers``, ``--threads``,
``--stage2-epochs``) and a checkpoint with the source's stage-1 weights (frozen in
stage 2, so the source's final checkpoint still holds them as stage 1 left them), the
stage-2 parameters initialised as a fresh run of the source's seed initialises them,
a fresh stage-2 optimiser, and the batch sampler and dropout seeded by
``--sample-seed`` and ``--dropout-seed`` (a finished run's own sampler state at that
point is not kept; with ``--workers`` above 1 ``dreamplan train`` reseeds dropout at
every epoch from the run's seed, so ``--dropout-seed`` has no effect there). The
second command, ``dreamplan train`` with the same settings and the source's data,
resumes it: stage 2 (latent cache, 40 epochs) and the test-split metrics in
``metrics.json``, comparable with the source's (and ``benchmarks/test_split.py``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from dreamplan.errors import DreamplanError
from dreamplan.training import train as T
from dreamplan.training.dreamcell import DreamCell, DreamCellConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("source", type=Path, help="a finished run directory (checkpoint.pt, run.json)")
    ap.add_argument("out", type=Path, help="the new run directory (must not exist)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--stage2-epochs", type=int, help="default: the source's")
    ap.add_argument("--sample-seed", type=int, default=7, help="seeds the batch sampler of stage 2")
    ap.add_argument("--dropout-seed", type=int, default=12345, help="seeds torch (dropout) for stage 2")
    args = ap.parse_args()
    if args.out.exists():
        ap.error(f"{args.out} exists; give a new directory")
    info = json.loads((args.source / "run.json").read_text())
    state = torch.load(args.source / "checkpoint.pt", map_location="cpu", weights_only=True)
    tc = {**T._BEFORE_SETTINGS, **info["train_config"], "workers": args.workers, "threads": args.threads}
    if args.stage2_epochs is not None:
        tc["stage2_epochs"] = args.stage2_epochs
    try:
        T.check_team(tc["workers"], tc["threads"], tc["batch"])  # as dreamplan train will check them
    except DreamplanError as exc:
        ap.error(str(exc))
    if state["epoch"] < tc["stage1_epochs"]:
        ap.error(f"{args.source} has not finished stage 1 (epoch {state['epoch']} of {tc['stage1_epochs']})")
    torch.manual_seed(tc["seed"])  # as train() seeds before building the model: the same initial weights
    model = DreamCell(DreamCellConfig(**{**T._BEFORE_OPTIONS, **info["model"]}))
    weights = {k: (v if k.startswith(T.STAGE2_PREFIXES) else state["model"][k]) for k, v in model.state_dict().items()}
    model.load_state_dict(weights)
    opt2 = torch.optim.Adam([p for n, p in model.named_parameters() if n.startswith(T.STAGE2_PREFIXES)], lr=tc["lr"])
    torch.manual_seed(args.dropout_seed)
    args.out.mkdir(parents=True)
    (args.out / "run.json").write_text(json.dumps({**info, "train_config": tc}, indent=1) + "\n")
    torch.save({"model": model.state_dict(), "opt1": state["opt1"], "opt2": opt2.state_dict(),
                "epoch": tc["stage1_epochs"], "log": state["log"][: tc["stage1_epochs"]],
                "numpy_rng": np.random.default_rng(args.sample_seed).bit_generator.state,
                "torch_rng": torch.get_rng_state()}, args.out / "checkpoint.pt")
    print(f"{args.out}: at the end of stage 1 of {args.source}; now run dreamplan train with --out {args.out} "
          f"--workers {tc['workers']} --threads {tc['threads']}"
          + (f" --stage2-epochs {tc['stage2_epochs']}" if args.stage2_epochs is not None else "")
          + " and the source's --data")


if __name__ == "__main__":
    main()
