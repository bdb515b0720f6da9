"""Training data: frames of successful demonstrations, batched as tensors.

The frames' small arrays (joints, labels, block poses) are held in memory; their images
(RGB and depth, 46 KB a frame at 96 px) too, or, given a ``spill`` directory, in a
scratch file there that each batch reads its rows from (:mod:`dreamplan.training.spill`):
the same bytes, so the same batches, without holding every decoded image.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from dreamplan.data.shards import Dataset
from dreamplan.errors import DreamplanError
from dreamplan.sim.camera import CameraModel
from dreamplan.sim.loader import default_camera_vector
from dreamplan.training.spill import SpillArray
from dreamplan.tasks import COLOURS
from dreamplan.language.vocab import MAX_TOKENS, UNK_ID, Vocabulary

__all__ = [
    "Normalisation",
    "Frames",
    "POS_CENTER",
    "POS_SCALE",
    "LOSS_POS_UNIT",
    "episode_camera",
    "part_rows",
    "project_uv",
]

POS_CENTER = np.array([0.44, 0.0, 0.12], dtype=np.float32)  #: actor position centre [m]
POS_SCALE = np.array([0.35, 0.45, 0.30], dtype=np.float32)  #: tanh range around it [m]
LOSS_POS_UNIT = 0.05  #: position error unit in the actor loss [m]
START = 5  #: recovery class for "no subgoal done yet"
NONE = 4  #: the object index of "none" (OBJECTS)


@dataclass
class Normalisation:
    """Per-channel mean/std of RGB (in [0, 1]) and depth (in [0, 1]); joints mean/std."""

    image_mean: list[float]
    image_std: list[float]
    joints_mean: list[float]
    joints_std: list[float]

    @classmethod
    def fit(cls, rgb: np.ndarray, depth: np.ndarray, joints: np.ndarray) -> "Normalisation":
        rgb, depth, joints = np.asarray(rgb), np.asarray(depth), np.asarray(joints)
        x = np.concatenate([rgb.reshape(-1, 3) / 255.0, depth.reshape(-1, 1) / 65535.0], 1)
        return cls(
            x.mean(0).tolist(), (x.std(0) + 1e-3).tolist(), joints.mean(0).tolist(), (joints.std(0) + 1e-3).tolist()
        )

    def image(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(N, S, S, 3) uint8 + (N, S, S) depth in [0, 1] or uint16 -> (N, 4, S, S) float32."""
        d = depth.astype(np.float32)
        if depth.dtype == np.uint16:
            d = d / 65535.0
        x = np.concatenate([rgb.astype(np.float32) / 255.0, d[..., None]], -1)
        x = (x - np.array(self.image_mean, np.float32)) / np.array(self.image_std, np.float32)
        return np.ascontiguousarray(x.transpose(0, 3, 1, 2))

    def joints_(self, j: np.ndarray) -> np.ndarray:
        return ((j - np.array(self.joints_mean, np.float32)) / np.array(self.joints_std, np.float32)).astype(np.float32)


def episode_camera(meta: dict) -> np.ndarray:
    """The camera vector (13,) of an episode (``meta["camera"]``, recorded by
    collection); datasets from before it was recorded used the default scene's camera."""
    cam = meta.get("camera")
    if cam is not None:
        return CameraModel.from_dict(cam).vector()
    return default_camera_vector()


def project_uv(points: np.ndarray, cam: np.ndarray) -> np.ndarray:
    """Image coordinates (..., N, 2) in [-1, 1] (x right, y down) of world points
    (..., N, 3) [m] seen by cameras (..., 13) (see ``dreamcell.unproject``)."""
    rot = cam[..., 3:12].reshape(*cam.shape[:-1], 3, 3)
    pc = np.einsum("...nj,...jk->...nk", points - cam[..., None, :3], rot)
    z = np.maximum(-pc[..., 2], 1e-6) * cam[..., None, 12]
    return np.stack([pc[..., 0] / z, -pc[..., 1] / z], -1).astype(np.float32)


def one_hot_subgoals(s: np.ndarray) -> np.ndarray:
    """(..., 3) indices (-1 = pad) -> (..., 15) concatenated one-hots (zeros for pad)."""
    out = np.zeros((*s.shape[:-1], 15), dtype=np.float32)
    for j in range(3):
        idx = s[..., j].astype(int)
        valid = idx >= 0
        sub = out[..., j * 5 : (j + 1) * 5]
        np.put_along_axis(sub, np.where(valid, idx, 0)[..., None], valid[..., None].astype(np.float32), -1)
        out[..., j * 5 : (j + 1) * 5] = sub
    return out


def _windows(sub: np.ndarray, goals: np.ndarray, horizon: int, end_of_plan: bool) -> tuple[np.ndarray, np.ndarray]:
    """Plan windows (F, W, 3) / (F, W, 8) of a dataset cut or padded to ``horizon``;
    with ``end_of_plan`` the row after a window's last subgoal is the end of the plan:
    verb PAD (no verb), to_obj and with_obj "none"."""
    f, w = sub.shape[:2]
    s = np.full((f, horizon, 3), -1, dtype=np.int8)
    g = np.zeros((f, horizon, 8), dtype=np.float32)
    m = min(w, horizon)
    s[:, :m], g[:, :m] = sub[:, :m], goals[:, :m]
    if end_of_plan:
        n = (s[..., 0] >= 0).sum(1)
        rows = np.nonzero(n < horizon)[0]
        s[rows, n[rows], 1:] = NONE
    return s, g


@dataclass
class _Gathered:
    """The frames of one :class:`Frames` as they are read: per-array parts, step
    boundaries, each frame's first frame and episode, the episodes."""

    splits: tuple[str, ...]
    horizon: int
    spill: Path | None = None  #: where the images go (a scratch file), or None: in memory
    parts: dict[str, list] = field(default_factory=lambda: {k: [] for k in _ARRAYS})
    spilled: dict[str, SpillArray] = field(default_factory=dict)
    keys: list = field(default_factory=list)
    first: list = field(default_factory=list)
    episode: list = field(default_factory=list)
    episodes: list = field(default_factory=list)
    n: int = 0


_ARRAYS = ("rgb", "depth", "joints", "step", "next_subgoals", "next_goals", "blocks")
_IMAGES = ("rgb", "depth")  #: the arrays a spill directory takes


def _gather(
    ds: "Dataset | list[Dataset]",
    groups: list[tuple[str, ...]],
    *,
    max_episodes: int | None,
    horizon: int,
    end_of_plan: bool,
    sequence_stride: int,
    spill: Path | None = None,
) -> list[_Gathered]:
    """Read every shard once (the next one decoded in a thread meanwhile) and sort the
    frames of its successful episodes into the groups of splits they belong to (their
    images into scratch files in ``spill``, if given)."""
    out = [_Gathered(g, horizon, spill) for g in groups]
    with ThreadPoolExecutor(1) as pool:  # decoding (zlib) runs beside the sorting
        for d in ds if isinstance(ds, list) else [ds]:
            taken = [0] * len(groups)
            n_shards = len(d.shard_paths)
            ahead = pool.submit(d.load_shard, 0) if n_shards else None
            for k in range(n_shards):
                metas, arr = ahead.result()
                ahead = pool.submit(d.load_shard, k + 1) if k + 1 < n_shards else None
                for e, meta in enumerate(metas):
                    if not meta["success"]:
                        continue
                    for gi, g in enumerate(out):
                        if meta["split"] not in g.splits:
                            continue
                        if max_episodes is not None and taken[gi] >= max_episodes:
                            continue
                        _add_episode(g, meta, arr, e, end_of_plan, sequence_stride)
                        taken[gi] += 1
    return out


def _add_episode(g: _Gathered, meta: dict, arr: dict, e: int, end_of_plan: bool, sequence_stride: int) -> None:
    lo, hi = int(arr["offsets"][e]), int(arr["offsets"][e + 1])
    sel = np.arange(lo, hi)
    key = arr["key"][lo:hi]
    if sequence_stride > 1 and len(meta.get("task", ())) > 1:
        sel = sel[key | (np.arange(hi - lo) % sequence_stride == 0)]
        key = arr["key"][sel]
    for name in _ARRAYS:
        v = arr[name][sel]
        if name == "next_subgoals":
            v, goals = _windows(v, arr["next_goals"][sel], g.horizon, end_of_plan)
            g.parts["next_goals"].append(goals)
        elif name == "next_goals":
            continue
        if g.spill is not None and name in _IMAGES:
            if name not in g.spilled:
                g.spilled[name] = SpillArray(g.spill, v.shape[1:], v.dtype)
            g.spilled[name].append(v)
            continue
        g.parts[name].append(v)
    kf = np.where(key)[0][: g.horizon + 1]
    kf = np.concatenate([kf, np.full(g.horizon + 1 - len(kf), kf[-1])])  # padded with the last boundary
    g.keys.append(g.n + kf)
    g.first += [g.n] * len(sel)
    g.episode += [len(g.episodes)] * len(sel)
    g.episodes.append(meta)
    g.n += len(sel)


class Frames:
    """All frames of the successful episodes of some splits of one or more datasets.

    ``horizon``: width of the plan windows (the model's horizon; 5-wide windows of
    single-placement datasets are padded); ``end_of_plan``: mark the end of each plan
    (:func:`_windows`). ``sequence_stride``: of the frames between step boundaries of
    a multi-placement episode, keep every n-th (they are many and alike; the step
    boundaries are always kept). ``spill``: a directory for the images' scratch files
    (``rgb`` and ``depth`` are then :class:`~dreamplan.training.spill.SpillArray`, read
    per batch); None: every image in memory.
    """

    def __init__(
        self,
        ds: "Dataset | list[Dataset]",
        splits: tuple[str, ...],
        *,
        max_episodes: int | None = None,
        horizon: int = 5,
        end_of_plan: bool = False,
        sequence_stride: int = 1,
        spill: Path | None = None,
    ) -> None:
        (gathered,) = _gather(
            ds,
            [tuple(splits)],
            max_episodes=max_episodes,
            horizon=horizon,
            end_of_plan=end_of_plan,
            sequence_stride=sequence_stride,
            spill=spill,
        )
        self._finish(gathered)

    @classmethod
    def read(
        cls,
        ds: "Dataset | list[Dataset]",
        groups: list[tuple[str, ...]],
        *,
        max_episodes: int | None = None,
        horizon: int = 5,
        end_of_plan: bool = False,
        sequence_stride: int = 1,
        spill: Path | None = None,
    ) -> list["Frames"]:
        """One :class:`Frames` per group of splits (e.g. ``[("train",), ("val",)]``), from
        a single reading of the shards: the same frames as one ``Frames(ds, group)``
        each, for a third of the decoding when three are needed."""
        pending = _gather(
            ds,
            [tuple(g) for g in groups],
            max_episodes=max_episodes,
            horizon=horizon,
            end_of_plan=end_of_plan,
            sequence_stride=sequence_stride,
            spill=spill,
        )
        out = []
        while pending:
            f = cls.__new__(cls)
            f._finish(pending.pop(0))  # and dropped: its parts go before the next group's are joined
            out.append(f)
        return out

    def _finish(self, g: "_Gathered") -> None:
        if not g.episodes:
            raise DreamplanError(
                f"the datasets hold no successful episode of the {'/'.join(g.splits)} split; "
                "collect more episodes (scene seeds with seed % 10 == 0 are test, 1 validation)"
            )
        self.horizon = g.horizon
        self.episodes = g.episodes
        for name in list(g.parts):  # each array's parts freed as soon as it is joined
            parts = g.parts.pop(name)
            setattr(self, name, g.spilled[name] if name in g.spilled else np.concatenate(parts))
        self.keys = np.stack(g.keys)  # (E, horizon + 1) frame index of each step boundary (the last one repeated)
        self.camera = np.stack([episode_camera(m) for m in self.episodes]).astype(np.float32)  # (E, 13)
        self.roles = np.array(
            [[COLOURS.index(m["goal"]["pick"]), COLOURS.index(m["goal"]["place"])] for m in self.episodes],
            dtype=np.int64,
        )  # (E, 2)
        self.first = np.array(g.first)
        self.episode = np.array(g.episode)
        self.n = g.n

    def __len__(self) -> int:
        return self.n

    def commands(self, vocab: Vocabulary) -> None:
        """Encode every episode's commands (E, C, T) and whether each is natural (E, C)."""
        ids, fam = [], []
        for meta in self.episodes:
            cs = meta["commands"]
            ids.append(np.stack([vocab.encode(c["text"], MAX_TOKENS)[0] for c in cs]))
            fam.append([c["family"] == "natural" for c in cs])
        self.cmd_ids = np.stack(ids)
        self.cmd_natural = np.array(fam)

    def batch(
        self,
        idx: np.ndarray,
        norm: Normalisation,
        rng: np.random.Generator,
        *,
        images: bool = True,
        word_dropout: float = 0.0,
        part: tuple[int, int] | None = None,
    ) -> dict[str, torch.Tensor]:
        """Tensors for frames ``idx``: observations, labels, a future step and a command each.

        ``part`` (rank, world): only rank's share of the batch (the rows of
        :func:`part_rows`), drawn with the random numbers of the whole batch, so that the
        shares of one batch, made in different processes from equal ``rng`` states, are
        the whole batch's rows and leave ``rng`` in the same state."""
        idx = np.asarray(idx)
        ep = self.episode[idx]
        step = self.step[idx].astype(int)
        rows = slice(None) if part is None else part_rows(len(idx), *part)
        out: dict[str, torch.Tensor] = {}
        out["joints"] = torch.from_numpy(norm.joints_(self.joints[idx]))
        out["joints0"] = torch.from_numpy(norm.joints_(self.joints[self.first[idx]]))
        out["roles"] = torch.from_numpy(self.roles[ep])  # (B, 2): pick, place colour index
        sub = self.next_subgoals[idx]  # (B, H, 3)
        out["subgoals"] = torch.from_numpy(sub.astype(np.int64))
        out["g"] = torch.from_numpy(one_hot_subgoals(sub))  # (B, H, 15)
        goals = self.next_goals[idx]
        out["goal_pos"] = torch.from_numpy(goals[..., :3])
        out["goal_quat"] = torch.from_numpy(goals[..., 3:7])
        out["goal_grip"] = torch.from_numpy(goals[..., 7])
        out["valid"] = torch.from_numpy(sub[..., 0] >= 0)
        # recovery label of z_t: the subgoal completed last (START before the first)
        prev = np.full((len(idx), 3), START, dtype=np.int64)
        has = step > 0
        if has.any():
            ep_plan = self.next_subgoals[self.keys[ep[has], 0]]  # (b, H, 3): the plan at t = 0
            prev[has] = ep_plan[np.arange(has.sum()), step[has] - 1]
        out["prev"] = torch.from_numpy(prev)
        # one future: after applying subgoal k (0-based in the window), the key frame step + k + 1
        n_valid = np.maximum((sub[..., 0] >= 0).sum(1), 1)
        k = rng.integers(0, n_valid)
        out["k"] = torch.from_numpy(k)
        fut = self.keys[ep, np.minimum(step + k + 1, self.horizon)]  # the key frame after subgoal k
        bl = self.blocks[idx][..., :3]
        cam = self.camera[ep]
        out["cam"] = torch.from_numpy(cam)
        out["blocks"] = torch.from_numpy(((bl - POS_CENTER) / POS_SCALE).astype(np.float32))
        out["uv"] = torch.from_numpy(project_uv(bl, cam))
        # where the blocks are after subgoal k: the targets of the imagined latent's keypoints
        bk = self.blocks[fut][..., :3]
        out["blocks_k"] = torch.from_numpy(((bk - POS_CENTER) / POS_SCALE).astype(np.float32))
        out["uv_k"] = torch.from_numpy(project_uv(bk, cam))
        if hasattr(self, "cmd_ids"):
            c = rng.integers(0, self.cmd_ids.shape[1], len(idx))
            tok = self.cmd_ids[ep, c].copy()
            if word_dropout > 0:
                drop = (rng.uniform(size=tok.shape) < word_dropout) & (tok > 0)
                tok[drop] = UNK_ID
            out["tokens"] = torch.from_numpy(tok)
            out["natural"] = torch.from_numpy(self.cmd_natural[ep, c])
        if part is not None:
            out = {key: v[rows] for key, v in out.items()}
        if images:  # the costly part: only for this share's rows
            i, f = idx[rows], fut[rows]
            out["obs0"] = torch.from_numpy(norm.image(self.rgb[self.first[i]], self.depth[self.first[i]]))
            out["obst"] = torch.from_numpy(norm.image(self.rgb[i], self.depth[i]))
            out["img_t"] = torch.nn.functional.avg_pool2d(out["obst"], 2)
            out["img_k"] = torch.nn.functional.avg_pool2d(torch.from_numpy(norm.image(self.rgb[f], self.depth[f])), 2)
        return out


def part_rows(n: int, rank: int, world: int) -> slice:
    """The rows of a batch of ``n`` that process ``rank`` of ``world`` trains on: a
    contiguous share, the shares differing in size by at most one."""
    if not 0 <= rank < world:
        raise ValueError(f"rank {rank} is not one of 0..{world - 1}")
    return slice(n * rank // world, n * (rank + 1) // world)
