"""Subgoal accuracy per language rule, plans from the first observation of each episode.

    python benchmarks/subgoal_rules.py --run runs/dreamcell --split val

Needs the training run directory (torch) and the dataset. For every episode of the
split and each of its commands: is the whole five-step plan right? Printed per rule
(a command counts for every rule that produced it), worst first.
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", default="runs/dreamcell")
    ap.add_argument("--data", default="data/demos")
    ap.add_argument("--split", default="val", choices=("train", "val", "test"))
    a = ap.parse_args()

    import numpy as np
    import torch

    from dreamplan.data.shards import Dataset
    from dreamplan.training.frames import Frames
    from dreamplan.training.train import load_run

    torch.set_num_threads(2)
    model, vocab, norm, info = load_run(Path(a.run))
    # the frames as the run trained on them: its horizon, the end of the plan marked or not, its sequence stride
    fr = Frames(
        Dataset(a.data, verify=False),
        (a.split,),
        horizon=model.cfg.horizon,
        end_of_plan=model.cfg.end_of_plan,
        sequence_stride=info["train_config"].get("sequence_stride", 1),
    )
    fr.commands(vocab)
    idx = fr.keys[:, 0]
    rng = np.random.default_rng(0)
    tally: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
    with torch.no_grad():
        for s in range(0, len(idx), 128):
            chunk = idx[s : s + 128]
            b = fr.batch(chunk, norm, rng)
            z = model.encoder(b["obs0"], b["obst"], b["joints"])
            # as training measures it: the first frame's latent where the decoder reads keypoints, the
            # camera where the model places blocks through it, the end-of-plan row's missing verb ignored
            z0 = model.encoder(b["obs0"], b["obs0"], b["joints0"]) if model.cfg.plan_keypoints else None
            cam = b["cam"] if model.cfg.camera_geometry else None
            target = b["subgoals"].numpy()
            for c in range(fr.cmd_ids.shape[1]):
                tokens = torch.from_numpy(fr.cmd_ids[fr.episode[chunk], c])
                pred = model.decode_plan(z, tokens, z0=z0, cam=cam).argmax(-1).numpy()
                for i, e in enumerate(fr.episode[chunk]):
                    good = bool(((pred[i] == target[i]) | (target[i] < 0)).all())
                    for r in fr.episodes[e]["commands"][c]["rules"]:
                        tally[r][0] += good
                        tally[r][1] += 1
    print(f"whole-plan accuracy per rule, {a.split} split, {len(idx)} episodes, run {a.run}")
    for r, (g, n) in sorted(tally.items(), key=lambda kv: kv[1][0] / kv[1][1]):
        print(f"  {r:28s} {g:5d} / {n:5d} = {100 * g / n:5.1f} %")


if __name__ == "__main__":
    main()
