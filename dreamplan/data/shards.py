"""The demonstration dataset on disk: shards of episodes and a manifest.

Layout of a dataset directory::

    manifest.json          format, config, seeds, version, counts, per-shard sha256
    shard-00000.npz        episodes [0, shard_size), a zip of .npy arrays + meta.json
    shard-00001.npz        ...

A shard holds the frames of its episodes concatenated along the first axis;
``offsets`` (E + 1,) delimits episode e as ``offsets[e]:offsets[e + 1]``. Per frame:

=================  ===================  =============================================
array              shape, dtype         meaning
=================  ===================  =============================================
rgb                (T, S, S, 3) uint8    camera image
depth              (T, S, S) uint16      depth / 2 m, scaled to 0..65535
joints             (T, 8) float32        7 arm angles [rad], gripper opening [0, 1]
first              (T,) int32            frame index (in this shard) of the episode's
                                         initial observation
step               (T,) int8             subgoal being executed (0..4); 5 = done
key                (T,) bool             frame taken at a step boundary (or initial)
time               (T,) float32          simulated time [s]
next_subgoals      (T, 5, 3) int8        current and next subgoals (verb, to_obj,
                                         with_obj) from ``step`` on; -1 past the plan
next_goals         (T, 5, 8) float32     their true end-effector goals: position [m],
                                         quaternion (w, x, y, z), gripper; 0 past plan
blocks             (T, 4, 7) float32     block poses (position, quaternion) in
                                         COLOURS order; for training losses only
=================  ===================  =============================================

Indices: verbs index ``VERBS``; objects index ``OBJECTS`` (the colours, then
``"none"`` for an empty hand). ``meta.json`` lists each episode's seed, split, goal,
success, placement error, executed (noisy) goals and commands.

Shards are written atomically and byte-deterministically (fixed zip timestamps), so
the same collection command always yields the same checksums.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dreamplan.errors import DreamplanError
from dreamplan.io import atomic_write_bytes, read_manifest
from dreamplan.tasks import COLOURS

__all__ = [
    "FORMAT",
    "OBJECTS",
    "PAD",
    "DatasetError",
    "EpisodeRecord",
    "split_of",
    "shard_name",
    "encode_shard",
    "decode_shard",
    "sha256_file",
    "manifest_problem",
    "read_dataset_manifest",
    "Dataset",
]

FORMAT = "dreamplan.dataset/1"
OBJECTS: tuple[str, ...] = (*COLOURS, "none")
PAD = -1
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class DatasetError(DreamplanError):
    """A dataset directory that is missing, foreign, inconsistent or corrupt."""


def split_of(seed: int) -> str:
    """Split of a scene seed: ``test`` if seed % 10 == 0, ``val`` if 1, else ``train``."""
    r = int(seed) % 10
    return "test" if r == 0 else ("val" if r == 1 else "train")


def shard_name(index: int) -> str:
    return f"shard-{index:05d}.npz"


@dataclass
class EpisodeRecord:
    """One recorded episode: JSON-ready ``meta`` and per-frame ``arrays`` (see module doc)."""

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]


def encode_shard(episodes: list[EpisodeRecord]) -> bytes:
    """Deterministic zip bytes of the episodes (frames concatenated)."""
    names = list(episodes[0].arrays)
    lengths = [len(e.arrays["rgb"]) for e in episodes]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    arrays = {n: np.concatenate([e.arrays[n] for e in episodes]) for n in names}
    arrays["first"] = np.concatenate([np.full(n, offsets[i], dtype=np.int32) for i, n in enumerate(lengths)])
    arrays["offsets"] = offsets
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            b = io.BytesIO()
            np.lib.format.write_array(b, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            zf.writestr(info, b.getvalue(), compresslevel=6)
        info = zipfile.ZipInfo("meta.json", date_time=_ZIP_TIME)
        info.compress_type = zipfile.ZIP_DEFLATED
        zf.writestr(info, json.dumps([e.meta for e in episodes], sort_keys=True), compresslevel=6)
    return buf.getvalue()


def decode_shard(path: Path, *, arrays: bool = True) -> tuple[list[dict], dict[str, np.ndarray]]:
    """(episode metas, arrays) of a shard; raises :class:`DatasetError` if unreadable."""
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
            out = {}
            if arrays:
                for name in zf.namelist():
                    if name.endswith(".npy"):
                        out[name[:-4]] = np.lib.format.read_array(io.BytesIO(zf.read(name)), allow_pickle=False)
            return meta, out
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, EOFError) as exc:
        raise DatasetError(f"shard {path} is corrupt or truncated ({exc})") from exc


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


_SHARD_FILE = re.compile(r"shard-[0-9]{5,9}\.npz")
_SHA256 = re.compile(r"[0-9a-f]{64}")


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


#: the fields of a dataset manifest dreamplan reads: name -> (required, test, what is expected)
_FIELDS: dict[str, tuple[bool, Any, str]] = {
    "command": (True, lambda v: isinstance(v, str), "the collect command line (a string)"),
    "config": (
        True,
        lambda v: (
            isinstance(v, dict)
            and isinstance(v.get("shard_size"), int)
            and not isinstance(v.get("shard_size"), bool)
            and v["shard_size"] > 0
        ),
        "an object of collect settings with a positive integer shard_size",
    ),
    "seeds": (
        True,
        lambda v: isinstance(v, dict) and all(_count(v.get(k)) for k in ("start", "stop")) and v["start"] <= v["stop"],
        "an object {start, stop} of scene seeds, start <= stop",
    ),
    "shards": (True, lambda v: isinstance(v, list), "a list of shard objects"),
    "complete": (False, lambda v: isinstance(v, bool), "true or false"),
    "counts": (
        False,
        lambda v: isinstance(v, dict) and all(_count(x) for x in v.values()),
        "an object of non-negative counts",
    ),
    "looks": (False, lambda v: isinstance(v, dict), "an object"),
}
#: the fields of one shard object: name -> (test, what is expected)
_SHARD_FIELDS: dict[str, tuple[Any, str]] = {
    "index": (_count, "a non-negative integer"),
    "file": (
        lambda v: isinstance(v, str) and _SHARD_FILE.fullmatch(v) is not None,
        "a plain file name inside the dataset directory, shard-NNNNN.npz",
    ),
    "sha256": (lambda v: isinstance(v, str) and _SHA256.fullmatch(v) is not None, "64 lowercase hex digits"),
    "episodes": (_count, "a non-negative integer"),
    "first_episode": (_count, "a non-negative integer"),
    "successes": (_count, "a non-negative integer"),
    "frames": (_count, "a non-negative integer"),
}


def _short(v: Any) -> str:
    text = json.dumps(v, ensure_ascii=True)
    return text if len(text) <= 60 else text[:57] + "..."


def manifest_problem(man: Any) -> str | None:
    """The first field of dataset manifest ``man`` (already known to be a dict of
    ``FORMAT``) that is missing or wrong, as a message naming it; None if it is valid."""
    for name, (required, ok, expected) in _FIELDS.items():
        if name not in man:
            if required:
                return f"field {name!r} is missing (expected {expected})"
            continue
        if not ok(man[name]):
            return f"field {name!r} is {_short(man[name])} (expected {expected})"
    seen: set[str] = set()
    for k, shard in enumerate(man["shards"]):
        if not isinstance(shard, dict):
            return f"field 'shards[{k}]' is {_short(shard)} (expected an object with {', '.join(_SHARD_FIELDS)})"
        for name, (ok, expected) in _SHARD_FIELDS.items():
            if name not in shard:
                return f"field 'shards[{k}].{name}' is missing (expected {expected})"
            if not ok(shard[name]):
                return f"field 'shards[{k}].{name}' is {_short(shard[name])} (expected {expected})"
        if shard["file"] in seen:
            return f"field 'shards[{k}].file' lists {shard['file']!r} a second time"
        seen.add(shard["file"])
    return None


def read_dataset_manifest(path: Path, hint: str = "") -> dict[str, Any]:
    """The dataset manifest at ``path``, read with :func:`dreamplan.io.read_json`'s bounds
    and checked field by field (:func:`manifest_problem`); raises :class:`DatasetError`
    naming the file and the first wrong field."""
    man = read_manifest(path, FORMAT, DatasetError, hint)
    problem = manifest_problem(man)
    if problem is not None:
        raise DatasetError(f"{path} is not a valid dataset manifest: {problem}{hint}")
    return man


def write_shard(path: Path, episodes: list[EpisodeRecord]) -> str:
    """Write a shard atomically; return its sha256."""
    data = encode_shard(episodes)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


class Dataset:
    """A collected dataset, opened for reading. Checks format and shard checksums.

    ``verify=True`` hashes every shard (seconds per GB); a mismatch names the shard.
    """

    def __init__(self, root: str | Path, *, verify: bool = True) -> None:
        self.root = Path(root)
        man = self.root / "manifest.json"
        if not self.root.is_dir():
            raise DatasetError(f"{self.root} is not a directory; give a dataset made by dreamplan collect")
        if not man.is_file():
            raise DatasetError(
                f"{self.root} is not a dreamplan dataset (no manifest.json); "
                "make one with: dreamplan collect --episodes N --out DIR"
            )
        self.manifest = read_dataset_manifest(man, "; rerun the collect command to rewrite it")
        redo = self.manifest.get("command", "the dreamplan collect command that made it")
        for s in self.manifest["shards"]:
            p = self.root / s["file"]
            if not p.is_file():
                raise DatasetError(f"shard {p} listed in the manifest is missing; rerun `{redo}` to collect it again")
            if verify and sha256_file(p) != s["sha256"]:
                raise DatasetError(
                    f"shard {p} is corrupt or truncated (checksum mismatch); delete that file and "
                    f"rerun `{redo}` to collect it again"
                )
        self._meta: list[dict] | None = None

    @property
    def complete(self) -> bool:
        return bool(self.manifest.get("complete"))

    @property
    def shard_paths(self) -> list[Path]:
        return [self.root / s["file"] for s in self.manifest["shards"]]

    def episodes(self) -> list[dict]:
        """Metadata of every episode, in episode order."""
        if self._meta is None:
            self._meta = [m for p in self.shard_paths for m in decode_shard(p, arrays=False)[0]]
        return self._meta

    def load_shard(self, k: int) -> tuple[list[dict], dict[str, np.ndarray]]:
        return decode_shard(self.shard_paths[k])

    def episode(self, index: int) -> tuple[dict, dict[str, np.ndarray]]:
        """(meta, per-frame arrays) of episode ``index``."""
        size = int(self.manifest["config"]["shard_size"])
        n = len(self.episodes())
        if not 0 <= index < n:
            raise DatasetError(f"episode {index} does not exist; this dataset has episodes 0..{n - 1}")
        meta, arrays = self.load_shard(index // size)
        e = index % size
        lo, hi = arrays["offsets"][e], arrays["offsets"][e + 1]
        per = {k: v[lo:hi] for k, v in arrays.items() if k != "offsets"}
        per["first"] = per["first"] - lo
        return meta[e], per
