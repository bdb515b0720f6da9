"""``dreamplan train``: DreamCell training in stages on the CPU, checkpointed and resumable.

Stage 1 trains encoder, image decoder, world predictor, subgoal recovery, block-pose
head and actor jointly (Adam). Stage 2 freezes the encoder and trains the language
encoder and subgoal decoder on its latent space. Stage 3 (``stage3_epochs``, none by
default) refines what reads positions off that latent space, the block-pose head
(keypoints) and the actor, and the predictor whose imagined latents they read, with
stage 1's losses other than the image loss, on stage 2's cached latents: some of the
precision a short stage 1 leaves out, at a fraction of a stage-1 step's cost
(docs/model.md).
An "epoch" is ``epoch_samples`` randomly drawn training frames; a checkpoint is written
after every epoch, and a rerun of the same command resumes from the last one.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from dreamplan.data.shards import Dataset
from dreamplan.errors import DreamplanError
from dreamplan.io import atomic_write, atomic_write_text, write_json
from dreamplan.outdir import claim_out_dir, output_session, user_entries
from dreamplan.robots.registry import datasets_robot
from dreamplan.tasks import EVAL_SEED_START, VERBS
from dreamplan.language.vocab import Vocabulary
from dreamplan.training.frames import LOSS_POS_UNIT, POS_CENTER, POS_SCALE, Frames, Normalisation, part_rows
from dreamplan.training.dreamcell import DreamCell, DreamCellConfig
from dreamplan.training.parallel import Team
from dreamplan.training.spill import SpillArray

UV_LOSS_UNIT = 10 / 48  #: keypoint image-coordinate error unit: 10 px of a 96 px image, in [-1, 1] units
#: the parameters stage 2 trains (by name prefix); stage 1 trains all the others
STAGE2_PREFIXES = ("language.", "subgoals.", "plan_context.", "referents.")
#: the parameters stage 3 trains: the block-pose head and the actor (both read positions off z) and the
#: predictor (whose imagined latents they read)
STAGE3_PREFIXES = ("keypoints.", "actor.", "predictor.")

__all__ = [
    "TRAIN_FILES",
    "TrainConfig",
    "train",
    "claim_out_ready",
    "evaluate_actor",
    "evaluate_subgoals",
    "test_metrics",
    "load_run",
    "run_datasets",
    "step_batch",
    "stage3_frames",
    "check_team",
    "STAGE2_PREFIXES",
    "STAGE3_PREFIXES",
]


@dataclass
class TrainConfig:
    seed: int = 0
    batch: int = 32
    lr: float = 1e-3
    epoch_samples: int = 8192
    #: the Panda's recipe (docs/model.md): 18 stage-1 epochs of about 100 s on the idle 2-core machine (about
    #: 0.4 s per batch of 32) and 18 stage-2 epochs of about 30 s, 67.7 min in all; half as many train in 30 min
    #: to a model whose grasps miss (docs/benchmarks.md, "Training in 30 minutes and 8 GB")
    stage1_epochs: int = 18
    stage2_epochs: int = 18  #: on cached latents; plans of up to 15 steps
    #: the block-pose head, the actor and the predictor alone, on stage 2's cached latents; an epoch costs more
    #: than a stage-2 epoch, far less than a stage-1 one (0: none, the default; what it buys: docs/benchmarks.md)
    stage3_epochs: int = 0
    word_dropout: float = 0.1
    w_image: float = 1.0
    w_recovery: float = 0.2
    w_actor: float = 1.0
    w_pose: float = 1.0
    w_referents: float = 1.0  #: stage 2: cross-entropy of the referent resolver on (pick, place)
    w_imagined_pose: float = 2.0  #: block-pose loss on the imagined latent after subgoal k (prospection)
    w_uv: float = 0.5  #: keypoint image-coordinate loss (current and imagined), in UV_LOSS_UNIT
    val_frames: int = 384
    max_episodes: int | None = None  #: cap on training episodes (tests use tiny runs)
    threads: int = 1  #: intra-op threads of each training process
    workers: int = 2  #: data-parallel training processes (parallel.Team); each trains on its share of a batch
    sequence_stride: int = 2  #: keep every n-th frame between the step boundaries of multi-placement episodes
    model: dict[str, Any] = field(default_factory=dict)  #: DreamCellConfig overrides


def _pos_m(pred: torch.Tensor) -> torch.Tensor:
    return torch.as_tensor(POS_CENTER) + torch.as_tensor(POS_SCALE) * pred[..., :3]


def actor_loss(
    pred: torch.Tensor, pos: torch.Tensor, quat: torch.Tensor, grip: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """lambda (||p - p*||^2 + (1 - <q, q*>) + (g - g*)^2), positions in LOSS_POS_UNIT."""
    e = (
        ((_pos_m(pred) - pos) / LOSS_POS_UNIT).pow(2).sum(-1)
        + (1 - (pred[..., 3:7] * quat).sum(-1))
        + (pred[..., 7] - grip).pow(2)
    )
    m = mask.float()
    return (e * m).sum() / m.sum().clamp(min=1)


def _unroll(model: DreamCell, z: torch.Tensor, g: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(z before, z after) subgoal k of each sample (B, C, h, w): the predictor applied
    k + 1 times along the plan g (B, H, 15), each sample only as far as its own k
    (samples sorted by k, the batch shrinking step by step)."""
    order = torch.argsort(k, descending=True)
    ks = k[order]
    cur, gs = z[order], g[order]
    before, after = [], []
    for j in range(int(ks[0]) + 1):
        m = int((ks >= j).sum())
        cur = cur[:m]
        nxt = model.predictor(cur, gs[:m, j])
        lo = int((ks > j).sum())
        before.append(cur[lo:m])
        after.append(nxt[lo:m])
        cur = nxt
    inv = torch.argsort(order)
    return torch.cat(before[::-1])[inv], torch.cat(after[::-1])[inv]


def _stage1_loss(model: DreamCell, b: dict, tc: TrainConfig) -> tuple[torch.Tensor, dict[str, float]]:
    z = model.encoder(b["obs0"], b["obst"], b["joints"])
    ar = torch.arange(z.shape[0])
    k = b["k"]
    z_before, z_after = _unroll(model, z, b["g"], k)
    l_img = F.mse_loss(model.decoder(z), b["img_t"]) + F.mse_loss(model.decoder(z_after), b["img_k"])
    rec_t = model.recovery(z)
    rec_k = model.recovery(z_after)
    sub_k = b["subgoals"][ar, k]
    l_rec = F.cross_entropy(rec_t.reshape(-1, 6), b["prev"].reshape(-1)) + F.cross_entropy(
        rec_k.reshape(-1, 6), sub_k.clamp(min=0).reshape(-1)
    )
    parts = {"image": l_img.item(), "recovery": l_rec.item()}
    return _position_losses(model, b, tc, z, z_before, z_after, tc.w_image * l_img + tc.w_recovery * l_rec, parts)


def _position_losses(
    model: DreamCell,
    b: dict,
    tc: TrainConfig,
    z: torch.Tensor,
    z_before: torch.Tensor,
    z_after: torch.Tensor,
    loss: torch.Tensor | None,
    parts: dict[str, float],
) -> tuple[torch.Tensor, dict[str, float]]:
    """``loss`` (None: nothing yet) plus the losses of what reads positions off the
    latents (stages 1 and 3): the actor on z (B, C, h, w) and on z_before, subgoal k's
    (B, C, h, w); the block-pose head on z; with ``w_imagined_pose`` on z_after too,
    and the image coordinates of both. ``parts`` gets each term's value."""
    cam = _cam(model, b)
    ar = torch.arange(z.shape[0])
    k = b["k"]
    kp_t = model.keypoints(z, cam)
    kp_b = model.keypoints(z_before, cam)
    a0 = model.actor(z, b["g"][:, 0], kp_t, cam)
    ak = model.actor(z_before, b["g"][ar, k], kp_b, cam)
    l_act = actor_loss(
        a0, b["goal_pos"][:, 0], b["goal_quat"][:, 0], b["goal_grip"][:, 0], b["valid"][:, 0]
    ) + actor_loss(ak, b["goal_pos"][ar, k], b["goal_quat"][ar, k], b["goal_grip"][ar, k], b["valid"][ar, k])
    scale = torch.as_tensor(POS_SCALE) / LOSS_POS_UNIT  # block-pose error in LOSS_POS_UNIT
    l_pose = ((kp_t[2] - b["blocks"]) * scale).pow(2).sum(-1).mean()
    parts.update(actor=l_act.item(), pose=l_pose.item())
    # (summed in this order, so that stage 1's loss is the sum it always was, bit for bit)
    loss = tc.w_actor * l_act if loss is None else loss + tc.w_actor * l_act
    loss = loss + tc.w_pose * l_pose
    if tc.w_imagined_pose > 0:  # where the imagined latent puts every block after subgoal k
        kp_k = model.keypoints(z_after, cam)
        l_pose_k = ((kp_k[2] - b["blocks_k"]) * scale).pow(2).sum(-1).mean()
        loss = loss + tc.w_imagined_pose * l_pose_k
        parts["imagined_pose"] = l_pose_k.item()
        if tc.w_uv > 0:
            l_uv = ((kp_t[0] - b["uv"]) / UV_LOSS_UNIT).pow(2).sum(-1).mean() + (
                (kp_k[0] - b["uv_k"]) / UV_LOSS_UNIT
            ).pow(2).sum(-1).mean()
            loss = loss + tc.w_uv * l_uv
            parts["uv"] = l_uv.item()
    return loss, parts


def _channels_last(b: dict) -> dict:
    """The batch's image tensors in channels-last memory order (the layout oneDNN's CPU
    convolutions run fastest in; values unchanged)."""
    for key in ("obs0", "obst", "img_t", "img_k"):
        if key in b:
            b[key] = b[key].contiguous(memory_format=torch.channels_last)
    return b


def step_batch(
    frames: Frames,
    norm: Normalisation,
    rng: np.random.Generator,
    idx: np.ndarray,
    tc: TrainConfig,
    stage: int,
    cache: "LatentCache | None" = None,
    part: tuple[int, int] | None = None,
) -> dict:
    """The batch of one training step on frames ``idx`` (with ``part``, this process's
    share: :meth:`Frames.batch`): stage 1 with its images in channels-last order, stages 2
    and 3 without images, with the latents of ``cache``."""
    if stage == 1:
        return _channels_last(frames.batch(idx, norm, rng, word_dropout=tc.word_dropout, part=part))
    mine = idx if part is None else idx[part_rows(len(idx), *part)]
    return cache.add_to(frames.batch(idx, norm, rng, images=False, word_dropout=tc.word_dropout, part=part), mine)


def _cam(model: DreamCell, b: dict) -> torch.Tensor | None:
    """The batch's camera vectors (B, 13) where the model places blocks through the camera."""
    return b["cam"] if model.cfg.camera_geometry else None


def _latents(model: DreamCell, b: dict) -> tuple[torch.Tensor, torch.Tensor | None]:
    """z of the frame and, where the decoder reads keypoints, z0 of the episode's first frame."""
    z = model.encoder(b["obs0"], b["obst"], b["joints"])
    z0 = model.encoder(b["obs0"], b["obs0"], b["joints0"]) if model.cfg.plan_keypoints else None
    return z, z0


def _stage2_loss(model: DreamCell, b: dict, tc: TrainConfig) -> tuple[torch.Tensor, dict[str, float]]:
    if "z" in b:  # latents from the stage-2 cache
        z, z0 = b["z"], b.get("z0")
    else:
        with torch.no_grad():
            z, z0 = _latents(model, b)
    logits, roles = model.decode_plan(
        z, b["tokens"], teacher=b["g"], z0=z0, with_roles=True, cam=_cam(model, b)
    )  # (B, H, 3, K)
    target = b["subgoals"]
    loss = F.cross_entropy(logits.reshape(-1, 5), target.reshape(-1), ignore_index=-1)
    parts = {"subgoal": loss.item()}
    if roles is not None:
        l_ref = F.cross_entropy(roles.reshape(-1, 4), b["roles"].reshape(-1))
        loss = loss + tc.w_referents * l_ref
        parts["referents"] = l_ref.item()
    return loss, parts


def _stage3_loss(model: DreamCell, b: dict, tc: TrainConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """Stage 1's losses of the actor, the block-pose head and the image coordinates, on
    the current and the imagined latents, from cached latents: the predictor learns
    where its imagined latents put the blocks (no image is decoded, so not what they
    look like); the encoder, the decoder and the language parts stay as they were."""
    z_before, z_after = _unroll(model, b["z"], b["g"], b["k"])
    return _position_losses(model, b, tc, b["z"], z_before, z_after, None, {})


#: each stage's loss
_LOSSES = {1: _stage1_loss, 2: _stage2_loss, 3: _stage3_loss}


def _room_in_shared_memory(nbytes: int) -> bool:
    """Whether ``nbytes`` fit in the shared memory the team would put the latent cache in
    (torch shares tensors through files in /dev/shm; a container's is often 64 MB). When
    they do not, says so on stderr: the cache is then built by one process."""
    import shutil
    import sys

    try:
        free = shutil.disk_usage("/dev/shm").free
    except OSError:
        free = 0
    if free >= nbytes * 1.05:
        return True
    print(
        f"dreamplan train: the latent cache ({nbytes / 1e9:.1f} GB) does not fit in /dev/shm ({free / 1e9:.1f} GB "
        "free); building it in one process (slower; a larger /dev/shm, e.g. docker run --shm-size, lets the "
        "team share the work)",
        file=sys.stderr,
    )
    return False


class LatentCache:
    """Stage 2 trains on a frozen encoder: every training frame's latent z (N, C, h, w)
    and each episode's first-observation latent z0 (E, C, h, w), computed once and held
    as float16 (about 37 KB per frame), instead of two encoder passes per sample.

    ``workers`` > 1: the encoder passes are shared out, batch by batch, among a
    :class:`~dreamplan.training.parallel.Team` of that many one-thread processes
    writing into the cache in shared memory (/dev/shm; one process builds it when it
    does not fit there). Each batch is computed as one one-thread process would
    compute it, so with one thread per process the cache does not depend on how many
    processes built it (docs/benchmarks.md has the build times).

    ``spill``: a directory for the latents' scratch files
    (:class:`~dreamplan.training.spill.SpillArray`, which the team's processes write
    into and each batch reads its rows from): the same values, not held in memory."""

    def __init__(
        self,
        model: DreamCell,
        frames: Frames,
        norm: Normalisation,
        batch: int = 256,
        workers: int = 1,
        spill: Path | None = None,
    ) -> None:
        model.eval()
        q = model.cfg.image_size // 4
        firsts = frames.keys[:, 0]
        self.z: Any
        self.z0: Any
        if spill is not None:
            self.z = SpillArray(spill, (model.cfg.z_ch, q, q), np.float16, rows=len(frames))
            self.z0 = (
                SpillArray(spill, (model.cfg.z_ch, q, q), np.float16, rows=len(firsts))
                if model.cfg.plan_keypoints
                else None
            )
        else:
            # filled in place: one allocation of the final size (a list of parts and a cat would need twice that)
            self.z = torch.empty((len(frames), model.cfg.z_ch, q, q), dtype=torch.float16)
            self.z0 = (
                torch.empty((len(firsts), model.cfg.z_ch, q, q), dtype=torch.float16)
                if model.cfg.plan_keypoints
                else None
            )

        def put(target: Any, lo: int, z: torch.Tensor) -> None:
            if isinstance(target, SpillArray):
                target.write(lo, z.to(torch.float16).numpy())
            else:
                target[lo : lo + len(z)] = z

        # (batch of z or z0, its first row): every process takes every workers-th
        jobs = [(False, lo) for lo in range(0, len(frames), batch)]
        jobs += [(True, lo) for lo in range(0, len(firsts), batch)] if self.z0 is not None else []

        @torch.no_grad()
        def fill(rank: int) -> None:
            for first, lo in jobs[rank::workers]:
                if first:
                    f = firsts[lo : lo + batch]
                    x0 = torch.from_numpy(norm.image(frames.rgb[f], frames.depth[f]))
                    put(self.z0, lo, model.encoder(x0, x0, torch.from_numpy(norm.joints_(frames.joints[f]))))
                else:
                    idx = np.arange(lo, min(lo + batch, len(frames)))
                    x0 = torch.from_numpy(norm.image(frames.rgb[frames.first[idx]], frames.depth[frames.first[idx]]))
                    xt = torch.from_numpy(norm.image(frames.rgb[idx], frames.depth[idx]))
                    put(self.z, lo, model.encoder(x0, xt, torch.from_numpy(norm.joints_(frames.joints[idx]))))

        if (
            workers > 1
            and spill is None
            and not _room_in_shared_memory(self.z.nbytes + (0 if self.z0 is None else self.z0.nbytes))
        ):
            workers = 1  # (said by _room_in_shared_memory) one process builds it, on the process's threads
        if workers == 1:
            fill(0)
        else:
            for t in (self.z, self.z0):
                if isinstance(t, torch.Tensor):
                    t.share_memory_()  # the forked processes write their rows here (a spill file: already)
            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            try:
                with Team(workers, []) as team:
                    team.start(fill)
                    fill(0)
                    team.join()
            finally:
                torch.set_num_threads(threads)
        self.episode = torch.from_numpy(frames.episode)

    def add_to(self, b: dict, idx: np.ndarray) -> dict:
        """``b`` (a batch without images) with the cached latents of frames ``idx``."""
        t = torch.from_numpy(np.asarray(idx))
        if isinstance(self.z, SpillArray):
            b["z"] = torch.from_numpy(self.z[t.numpy()]).float()
            if self.z0 is not None:
                b["z0"] = torch.from_numpy(self.z0[self.episode[t].numpy()]).float()
            return b
        b["z"] = self.z[t].float()
        if self.z0 is not None:
            b["z0"] = self.z0[self.episode[t]].float()
        return b


@torch.no_grad()
def evaluate_actor(
    model: DreamCell, frames: Frames, norm: Normalisation, idx: np.ndarray, batch: int = 128
) -> dict[str, Any]:
    """End-effector error [cm] per verb of actor(z_t, true current subgoal)."""
    model.eval()
    errs: dict[str, list[float]] = {v: [] for v in VERBS}
    rng = np.random.default_rng(0)
    for s in range(0, len(idx), batch):
        b = frames.batch(idx[s : s + batch], norm, rng)
        z = model.encoder(b["obs0"], b["obst"], b["joints"])
        pred = model.actor(z, b["g"][:, 0], cam=_cam(model, b))
        e = (_pos_m(pred) - b["goal_pos"][:, 0]).norm(dim=-1) * 100
        for i in range(len(e)):
            if b["valid"][i, 0]:
                errs[VERBS[int(b["subgoals"][i, 0, 0])]].append(float(e[i]))
    return {
        v: {"mean_cm": round(float(np.mean(x)), 4), "median_cm": round(float(np.median(x)), 4), "n": len(x)}
        for v, x in errs.items()
        if x
    }


@torch.no_grad()
def evaluate_subgoals(
    model: DreamCell, frames: Frames, norm: Normalisation, idx: np.ndarray, batch: int = 128
) -> dict[str, Any]:
    """Greedy subgoal accuracy by horizon 1..H (verb, to_obj, with_obj, whole tuple), per
    command family, over every command of every frame in ``idx``; held-out natural apart;
    tasks of k > 1 placements also apart (``templated_k2``, ...). With the end of the
    plan marked, its row counts too (to_obj and with_obj "none")."""
    model.eval()
    n_cmd = frames.cmd_ids.shape[1]
    tallies: dict[str, np.ndarray] = {}
    counts: dict[str, np.ndarray] = {}
    held = np.array([[c["held_out"] for c in m["commands"]] for m in frames.episodes])
    n_place = np.array([len(m.get("task", [m.get("goal")])) for m in frames.episodes])
    rng = np.random.default_rng(0)
    for s in range(0, len(idx), batch):
        chunk = idx[s : s + batch]
        b = frames.batch(chunk, norm, rng)
        z, z0 = _latents(model, b)
        target = b["subgoals"].numpy()
        valid = target[..., 1] >= 0  # a subgoal, or the end of the plan
        for c in range(n_cmd):
            tok = torch.from_numpy(frames.cmd_ids[frames.episode[chunk], c])
            pred = model.decode_plan(z, tok, z0=z0, cam=_cam(model, b)).argmax(-1).numpy()  # (B, H, 3)
            ok = (pred == target) | (target < 0)  # the end row has no verb
            rows = np.concatenate([ok, ok.all(-1, keepdims=True)], -1)  # (B, H, 4)
            fam = "natural" if frames.cmd_natural[0, c] else "templated"
            groups = [fam]
            ho = held[frames.episode[chunk], c]
            kk = n_place[frames.episode[chunk]]
            sels = [(groups[0], np.ones(len(chunk), bool)), ("natural_held_out", ho & (fam == "natural"))]
            sels += [(f"{fam}_k{k}", kk == k) for k in (2, 3)]
            for name, sel in sels:
                if name != fam and not sel.any():
                    continue
                m = valid & sel[:, None]
                tallies.setdefault(name, np.zeros((frames.horizon, 4)))
                counts.setdefault(name, np.zeros(frames.horizon))
                tallies[name] += (rows * m[..., None]).sum(0)
                counts[name] += m.sum(0)
    out = {}
    for name in tallies:
        acc = tallies[name] / np.maximum(counts[name], 1)[:, None]
        out[name] = {
            "by_horizon": [
                {
                    "verb": round(float(a[0]), 4),
                    "to_obj": round(float(a[1]), 4),
                    "with_obj": round(float(a[2]), 4),
                    "tuple": round(float(a[3]), 4),
                }
                for a in acc
            ],
            "n": [int(v) for v in counts[name]],
        }
    return out


def stage3_frames(tc: TrainConfig, n_frames: int) -> np.ndarray:
    """The training frames every stage-3 step draws (``tc.stage3_epochs``, steps per
    epoch, ``tc.batch``), uniformly with replacement from ``n_frames``, from a generator
    of their own (seeded by ``tc.seed``): stages 1 and 2 draw the same frames with stage
    3 as without it, and stage 3 the same frames after a resume."""
    steps = max(1, tc.epoch_samples // tc.batch)
    return np.random.default_rng([tc.seed, 3]).integers(0, n_frames, (tc.stage3_epochs, steps, tc.batch))


def _sample_idx(frames: Frames, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(len(frames), size=min(n, len(frames)), replace=False))


def test_metrics(model: DreamCell, frames: Frames, norm: Normalisation) -> dict[str, Any]:
    """The figures ``train`` reports for its test split (``frames``, commands encoded by
    the model's vocabulary): actor error [cm] per verb over every frame and at the step
    starts (where the actor is queried at run time), subgoal accuracy by horizon over
    every frame and from each episode's first frame."""
    all_idx = np.arange(len(frames))
    step_start = np.unique(frames.keys[:, :-1].ravel())
    return {
        "split": "test",
        "test_episodes": len(frames.episodes),
        "test_frames": len(frames),
        "actor_error_true_subgoals": evaluate_actor(model, frames, norm, all_idx),
        "actor_error_true_subgoals_step_start": evaluate_actor(model, frames, norm, step_start),
        "subgoal_accuracy": evaluate_subgoals(model, frames, norm, all_idx),
        "subgoal_accuracy_episode_start": evaluate_subgoals(model, frames, norm, frames.keys[:, 0]),
    }


#: what ``train`` writes into its run directory
TRAIN_FILES = ["run.json", "checkpoint.pt", "log.jsonl", "metrics.json"]

#: training settings that runs made before they existed did not have (one process)
_BEFORE_SETTINGS: dict[str, Any] = {"workers": 1, "stage3_epochs": 0}

#: model options that runs made before they existed did not have
_BEFORE_OPTIONS = {"plan_keypoints": False, "referents": False, "camera_geometry": False, "end_of_plan": False}


def run_datasets(info: dict) -> list[dict]:
    """The dataset records of a run (``run.json``): one (``dataset``) or several (``datasets``)."""
    return info["datasets"] if "datasets" in info else [info["dataset"]]


def _check_seeds(records: list[dict]) -> None:
    """Refuse datasets whose scene seeds overlap (the same scene would sit in two splits'
    worth of data twice) or reach the evaluation seeds."""
    spans = sorted((r["seeds"]["start"], r["seeds"]["stop"], r["path"]) for r in records)
    for (a0, a1, pa), (b0, b1, pb) in zip(spans, spans[1:]):
        if b0 < a1:
            raise DreamplanError(
                f"datasets {pa} (seeds {a0}..{a1 - 1}) and {pb} (seeds {b0}..{b1 - 1}) share scene "
                "seeds; collect one of them from other seeds (--seed)"
            )
    for a0, a1, pa in spans:
        if a1 > EVAL_SEED_START:
            raise DreamplanError(
                f"dataset {pa} uses evaluation seeds ({a0}..{a1 - 1}); seeds {EVAL_SEED_START} and up "
                "are reserved for evaluation"
            )


def load_run(run_dir: Path) -> tuple[DreamCell, Vocabulary, Normalisation, dict]:
    """The trained model of a run directory (latest checkpoint)."""
    ck = run_dir / "checkpoint.pt"
    if not run_dir.is_dir():
        raise DreamplanError(f"{run_dir} is not a directory; give a run directory made by dreamplan train")
    if not ck.is_file():
        raise DreamplanError(f"{run_dir} has no checkpoint.pt; train a model into it first")
    state = torch.load(ck, map_location="cpu", weights_only=True)  # checkpoints are untrusted input
    info = json.loads((run_dir / "run.json").read_text())
    model = DreamCell(DreamCellConfig(**{**_BEFORE_OPTIONS, **info["model"]}))
    model.load_state_dict(state["model"])
    model.eval()
    return model, Vocabulary(info["vocabulary"]), Normalisation(**info["normalisation"]), info


def _write_log(run_dir: Path, log: list[dict]) -> None:
    """log.jsonl: one line per finished epoch, always the checkpoint's own log (a kill
    between the two writes is repaired on resume)."""
    atomic_write_text(run_dir / "log.jsonl", "".join(json.dumps(e) + "\n" for e in log))


_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  #: glibc mallopt parameters
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024  #: glibc's largest mmap threshold on 64-bit systems [bytes]


def _mallopt(*settings: tuple[int, int], trim: bool = False) -> None:
    """glibc's ``mallopt`` for each (parameter, value), then with ``trim``
    ``malloc_trim(0)``; no effect off glibc."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        for param, value in settings:
            libc.mallopt(param, value)
        if trim:
            libc.malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


def _allocator_for_loading() -> None:
    """Have glibc map every allocation above 128 KB on its own and give it back to the
    system when freed (``M_MMAP_THRESHOLD``, which also stops the threshold from
    growing). Loading frames makes and frees many episode-sized arrays; with the
    default, growing threshold they stay in the heap, and a run holding 170k frames
    used 17 GB instead of 9."""
    _mallopt((_M_MMAP_THRESHOLD, 128 * 1024))


def _allocator_for_steps() -> None:
    """After loading: return the free heap to the system, then keep what training frees
    for reuse (allocations up to 32 MB from the heap, which is not trimmed below 1 GB of
    free space). Mapped on their own, every step's activations came as fresh pages from
    the kernel: about 200,000 page faults a second per training process, more than half
    of its time in the kernel (2026-12-21)."""
    _mallopt(trim=True)
    _mallopt((_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX), (_M_TRIM_THRESHOLD, 1 << 30))


class _Phases:
    """Wall time [s] of a training run's phases: each :meth:`done` adds the time since
    the previous one to the named phase (``check_data``, ``read_frames``,
    ``stage1_steps``, ``stage2_steps``, ``validation``, ``latent_cache``,
    ``test_metrics``, ``other``: checkpoints, the model's set-up, the team's start)."""

    def __init__(self) -> None:
        self._s: dict[str, float] = {}
        self._t = self._t0 = time.perf_counter()

    @property
    def total(self) -> float:
        """Seconds since the first phase began."""
        return time.perf_counter() - self._t0

    def done(self, name: str) -> None:
        t = time.perf_counter()
        self._s[name] = self._s.get(name, 0.0) + t - self._t
        self._t = t

    @property
    def s(self) -> dict[str, float]:
        return {k: round(v, 1) for k, v in self._s.items()}


def check_team(workers: int, threads: int, batch: int) -> None:
    """Refuse training settings a run cannot use (raises :class:`DreamplanError` naming
    what is valid): at least one process and thread, more than one thread only in one
    process, and a team size that divides the batch."""
    if workers < 1 or threads < 1:
        raise DreamplanError(f"--workers and --threads must be at least 1 (got {workers} and {threads})")
    if workers > 1 and threads > 1:
        raise DreamplanError(
            f"--threads {threads} needs --workers 1: the processes of a training team run "
            "one thread each (or train in one process: --workers 1 --threads N)"
        )
    if batch % workers:
        raise DreamplanError(
            f"--workers {workers} must divide the batch of {batch} frames (equal shares); "
            f"valid: {', '.join(str(w) for w in range(1, batch + 1) if batch % w == 0)}"
        )


def claim_out_ready(run_dir: Path) -> None:
    """Refuse a ``run_dir`` that holds files but no training run, then lock it for
    ``train`` (resumable: a run directory of an earlier, interrupted run is adopted)."""
    run_dir = Path(run_dir)
    info_path = run_dir / "run.json"
    if run_dir.is_dir() and user_entries(run_dir) and not info_path.is_file():
        raise DreamplanError(
            f"{run_dir} is not empty and holds no dreamplan training run; choose another output directory"
        )
    claim_out_dir(run_dir, command="train", owned=TRAIN_FILES, resumable=True, adopt=info_path.is_file())


def _rank0(make_team: Any) -> bool:
    """Whether this process is rank 0 of the team ``make_team`` makes (its ``rank``)."""
    return int(getattr(make_team, "rank", 0)) == 0


def _save(path: Path, obj: dict) -> None:
    atomic_write(path, lambda fh: torch.save(obj, fh))


@output_session()
def train(
    data_dir: "Path | list[Path]",
    run_dir: Path,
    tc: TrainConfig,
    on_progress: Callable[[dict], None] | None = None,
    *,
    spill_to_disk: bool = True,
    team: "Callable[[int, list[torch.Tensor]], Any] | None" = None,
) -> dict[str, Any]:
    """Train (or resume training) into ``run_dir`` on one dataset or several (their
    successful episodes together); returns the final metrics. ``spill_to_disk``: the
    frames' images and stage 2's latents are kept in unlinked scratch files in
    ``run_dir`` and read per batch (:mod:`dreamplan.training.spill`; the same results
    as in memory, a fraction of the memory); False: all in memory.

    ``team(world, params)``: how the ``tc.workers`` training processes share each step
    (default: :class:`~dreamplan.training.parallel.Team`, processes forked here). Given
    another (:class:`dreamplan.training.ray_train.DistributedTeam`), every process of
    that team runs this function itself: the one of rank 0 checks and locks the run
    directory beforehand (:func:`dreamplan.training.ray_train.train_on_ray`'s driver
    does) and writes every file; the others only compute their shares."""
    distributed = team is not None
    make_team = team if team is not None else Team
    check_team(tc.workers, tc.threads, tc.batch)
    solo_threads = tc.threads * tc.workers  # this process alone: loading, evaluation
    torch.set_num_threads(solo_threads)
    phases = _Phases()
    _allocator_for_loading()
    dirs = [Path(d) for d in (data_dir if isinstance(data_dir, (list, tuple)) else [data_dir])]
    if len(set(d.resolve() for d in dirs)) != len(dirs):
        raise DreamplanError("the same dataset is given twice with --data")
    datasets = [Dataset(d) for d in dirs]
    for d, ds in zip(dirs, datasets):
        if not ds.complete:
            raise DreamplanError(f"dataset {d} is incomplete; finish it with `{ds.manifest.get('command')}`")
    records = [
        {
            "path": str(d),
            "command": ds.manifest["command"],
            "seeds": ds.manifest["seeds"],
            "config": ds.manifest["config"],
            "shards_sha256": [s["sha256"] for s in ds.manifest["shards"]],
        }
        for d, ds in zip(dirs, datasets)
    ]
    _check_seeds(records)
    datasets_robot([r["config"] for r in records])  # a model learns one robot: datasets of two are refused
    run_dir = Path(run_dir)
    info_path = run_dir / "run.json"
    ck_path = run_dir / "checkpoint.pt"
    if not distributed:  # (a distributed team's driver checked and claimed the directory)
        claim_out_ready(run_dir)
    phases.done("check_data")
    mcfg_probe = DreamCellConfig(vocab_size=2, **tc.model)
    resumed = info_path.is_file()
    if resumed:
        info = json.loads(info_path.read_text())
        recorded = {**_BEFORE_SETTINGS, **info["train_config"]}
        if recorded != asdict(tc) or [r["command"] for r in run_datasets(info)] != [r["command"] for r in records]:
            differ = ", ".join(
                f"{k}={recorded.get(k)!r} (now {v!r})" for k, v in asdict(tc).items() if recorded.get(k) != v
            )
            raise DreamplanError(
                f"{run_dir} holds a run with other settings or data"
                + (f" ({differ})" if differ else "")
                + "; resume it with its own settings "
                "(e.g. --workers, --threads) or choose another output directory"
            )
        mcfg_probe = DreamCellConfig(**{**_BEFORE_OPTIONS, **info["model"]})
    frame_opts = {
        "max_episodes": tc.max_episodes,
        "horizon": mcfg_probe.horizon,
        "end_of_plan": mcfg_probe.end_of_plan,
        "sequence_stride": tc.sequence_stride,
    }
    # all three splits from one reading of the shards (the test frames wait for the end); their images
    # and stage 2's latents in scratch files in the run directory, read per batch (peak memory: docs/benchmarks.md)
    run_dir.mkdir(parents=True, exist_ok=True)
    spill = run_dir if spill_to_disk else None
    train_frames, val_frames, test_frames = Frames.read(
        datasets, [("train",), ("val",), ("test",)], **frame_opts, spill=spill
    )
    _allocator_for_steps()
    phases.done("read_frames")
    if distributed and not resumed and not _rank0(make_team):
        vocab = norm = None  # rank 0 writes run.json (the vocabulary, the normalisation): read after the barrier
    elif resumed:
        vocab = Vocabulary(info["vocabulary"])
        norm = Normalisation(**info["normalisation"])
    else:
        vocab = Vocabulary.build(c["text"] for m in train_frames.episodes for c in m["commands"])
        sub = _sample_idx(train_frames, 2000, tc.seed)
        norm = Normalisation.fit(train_frames.rgb[sub], train_frames.depth[sub], train_frames.joints[sub])
        mcfg = DreamCellConfig(vocab_size=len(vocab), image_size=int(train_frames.rgb.shape[1]), **tc.model)
        info = {
            "format": "dreamplan.run/1",
            "train_config": asdict(tc),
            "model": mcfg.as_dict(),
            "vocabulary": vocab.words[2:],
            "normalisation": asdict(norm),
            **({"dataset": records[0]} if len(records) == 1 else {"datasets": records}),
            "train_episodes": len(train_frames.episodes),
            "train_frames": len(train_frames),
            "val_episodes": len(val_frames.episodes),
        }
        run_dir.mkdir(parents=True, exist_ok=True)
        write_json(info_path, info)
    if distributed:
        make_team.barrier()  # every process of the team, whether the run is new or resumed
        if vocab is None or norm is None:
            info = json.loads(info_path.read_text())
            vocab, norm = Vocabulary(info["vocabulary"]), Normalisation(**info["normalisation"])
    train_frames.commands(vocab)
    val_frames.commands(vocab)
    torch.manual_seed(tc.seed)
    model = DreamCell(DreamCellConfig(**{**_BEFORE_OPTIONS, **info["model"]}))
    stage1_params = [p for n, p in model.named_parameters() if not n.startswith(STAGE2_PREFIXES)]
    stage2_params = [p for n, p in model.named_parameters() if n.startswith(STAGE2_PREFIXES)]
    stage3_params = [p for n, p in model.named_parameters() if n.startswith(STAGE3_PREFIXES)]
    params = {1: stage1_params, 2: stage2_params, 3: stage3_params}
    opts = {stage: torch.optim.Adam(ps, lr=tc.lr) for stage, ps in params.items()}
    epoch, log = 0, []
    rng = np.random.default_rng(tc.seed)
    if ck_path.is_file():
        state = torch.load(ck_path, map_location="cpu", weights_only=True)  # no pickle: tensors and plain values
        model.load_state_dict(state["model"])
        for stage, opt_ in opts.items():
            if f"opt{stage}" in state:  # (checkpoints made before stage 3 existed have two)
                opt_.load_state_dict(state[f"opt{stage}"])
        epoch, log = state["epoch"], state["log"]
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        if _rank0(make_team):
            _write_log(run_dir, log)
    val_idx = _sample_idx(val_frames, tc.val_frames, tc.seed + 1)
    # stage s trains epochs bounds[s - 1] .. bounds[s] - 1 (0-based)
    bounds = [0, *np.cumsum([tc.stage1_epochs, tc.stage2_epochs, tc.stage3_epochs]).tolist()]
    total = bounds[-1]
    steps = max(1, tc.epoch_samples // tc.batch)
    stage3_draws = stage3_frames(tc, len(train_frames))  # (epochs, steps, batch)
    cache: LatentCache | None = None

    def _stage(epoch: int) -> int:
        """The stage (1, 2 or 3) epoch ``epoch`` (0-based) belongs to."""
        return 1 + int(np.searchsorted(bounds[1:], epoch, side="right"))

    model.to(memory_format=torch.channels_last)  # 1.6x faster convolutions on this CPU (docs/benchmarks.md)

    def run_epoch(team: Team, epoch: int) -> dict[str, Any]:
        """One epoch of training steps, this process's share of each batch (every team
        member runs it); the epoch's log entry without the validation figures."""
        stage = _stage(epoch)
        e_in_stage = epoch - bounds[stage - 1]
        n_stage = bounds[stage] - bounds[stage - 1]
        opt = opts[stage]
        part = None if team.world == 1 else (team.rank, team.world)
        if part is not None:  # each process its own dropout draws, the same after a resume
            torch.manual_seed(tc.seed * 1_000_003 + epoch * 1009 + team.rank)
        model.train()
        if stage == 2:
            model.encoder.eval()
        elif stage == 3:  # only the parts stage 3 trains in training mode (dropout on)
            model.eval()
            for part_ in (model.keypoints, model.actor, model.predictor):
                part_.train()
        t0 = time.perf_counter()
        sums: dict[str, float] = {}
        for s in range(steps):
            frac = (e_in_stage + s / steps) / n_stage
            for grp in opt.param_groups:
                grp["lr"] = tc.lr * 0.5 * (1 + math.cos(math.pi * frac))
            idx = stage3_draws[e_in_stage, s] if stage == 3 else rng.integers(0, len(train_frames), tc.batch)
            b = step_batch(train_frames, norm, rng, idx, tc, stage, cache, part)
            loss, parts = _LOSSES[stage](model, b, tc)
            opt.zero_grad()
            loss.backward()
            parts = team.average({**parts, "loss": loss.item()})
            opt.step()
            for kk, v in parts.items():
                if kk != "loss":
                    sums[kk] = sums.get(kk, 0.0) + v
            if on_progress is not None and team.rank == 0:
                on_progress(
                    {
                        "epoch": epoch + 1,
                        "epochs": total,
                        "stage": stage,
                        "step": s + 1,
                        "steps": steps,
                        "loss": parts["loss"],
                    }
                )
        return {
            "epoch": epoch + 1,
            "stage": stage,
            "train_s": round(time.perf_counter() - t0, 1),
            "losses": {k: round(v / steps, 5) for k, v in sums.items()},
        }

    while epoch < total:
        stage = _stage(epoch)
        stage_end = bounds[stage]
        if stage > 1 and cache is None:
            phases.done("other")
            # (each process of a distributed team builds the whole cache, on its one CPU)
            cache = LatentCache(model, train_frames, norm, workers=1 if distributed else tc.workers, spill=spill)
            phases.done("latent_cache")
        trained = {id(p_) for p_ in params[stage]}
        for p_ in model.parameters():  # no gradients to compute for the parts this stage does not train
            p_.requires_grad_(id(p_) in trained)
        first = epoch
        with make_team(tc.workers, params[stage]) as team:
            team.start(lambda rank: [run_epoch(team, e) for e in range(first, stage_end)])
            for epoch in range(first, stage_end):
                torch.set_num_threads(tc.threads)
                phases.done("other")
                entry = run_epoch(team, epoch)
                phases.done(f"stage{stage}_steps")
                if team.rank != 0:  # a distributed team's other processes: computing only
                    continue
                torch.set_num_threads(solo_threads)
                if stage in (1, 3):
                    entry["val_actor_cm"] = {
                        v: m["mean_cm"] for v, m in evaluate_actor(model, val_frames, norm, val_idx).items()
                    }
                else:
                    sg = evaluate_subgoals(model, val_frames, norm, val_idx[: tc.val_frames // 2])
                    entry["val_subgoal_h1"] = {k: v["by_horizon"][0]["tuple"] for k, v in sg.items()}
                phases.done("validation")
                log.append(entry)
                _save(
                    ck_path,
                    {
                        "model": model.state_dict(),
                        **{f"opt{stage_}": opt_.state_dict() for stage_, opt_ in opts.items()},
                        "epoch": epoch + 1,
                        "log": log,
                        "numpy_rng": rng.bit_generator.state,
                        "torch_rng": torch.get_rng_state(),
                    },
                )
                _write_log(run_dir, log)
                if on_progress is not None:
                    on_progress({"epoch_done": entry})
            team.join()
        epoch = stage_end
    if distributed and not _rank0(make_team):
        return {}
    metrics_path = run_dir / "metrics.json"
    if metrics_path.is_file():
        return json.loads(metrics_path.read_text())
    test_frames.commands(vocab)
    phases.done("other")
    metrics = test_metrics(model, test_frames, norm)
    phases.done("test_metrics")
    metrics.update({"train_wall_s_this_run": round(phases.total, 1), "phases_s_this_run": phases.s, "log": log})
    write_json(metrics_path, metrics)
    return metrics
