"""onnxruntime's optimised graphs of a verified model, kept in a user cache directory.

Creating an onnxruntime session runs the graph optimiser (constant folding, fusions, the
NCHWc convolution layout): about 0.7 s for the six graphs of the shipped model on the
2-core benchmark machine. The optimised graph is a plain ONNX file; loading it without
optimising again takes a fraction of that. This module keeps those files:

- **where**: ``$DREAMPLAN_CACHE_DIR``, else ``$XDG_CACHE_HOME/dreamplan``, else
  ``~/.cache/dreamplan`` (:func:`cache_root`), never inside the installed package;
  one directory per entry under ``graphs/``.
- **keyed by** the manifest's checksum (``manifest_sha256``, which covers every graph's
  sha256, the vocabulary and the dimensions), the onnxruntime version, the optimisation
  level and the CPU (an NCHWc graph fits the vector width it was made for):
  :meth:`GraphCache.for_model`.
- **written** only after the model passed every check of
  :func:`dreamplan.planner.model_dir.load_model_dir` with those very sessions, each file
  atomically as a regular file (:mod:`dreamplan.io`), the entry's ``entry.json`` last;
  it lists each optimised file's sha256 and the graph's input and output names.
- **bounded**: after an entry is stored, only the :data:`MAX_ENTRIES` entries used most
  recently are kept (an entry's use touches its ``entry.json``); older ones are removed,
  file by file, and only files an entry holds (``entry.json``, ``*.onnx``): a directory
  holding anything else is left as it is (:func:`prune`).
- **read** only through :meth:`GraphCache.read`: a regular file (never through a
  symbolic link), whose bytes match the sha256 in an ``entry.json`` of the right schema
  and key. Anything else (missing, tampered, truncated, another key, unparsable) is
  ignored and the graph is built again from the model directory, whose files were
  verified against the manifest, and the entry rewritten. A cache directory that cannot
  be written is skipped: the planner then works as without a cache.

Importing this module imports neither onnxruntime nor torch.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import platform
import shutil
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dreamplan
from dreamplan.errors import DreamplanError
from dreamplan.io import atomic_write_bytes, write_json

__all__ = [
    "CACHE_ENV",
    "CACHE_SCHEMA",
    "CHECKS_VERSION",
    "CachedGraph",
    "GraphCache",
    "cache_root",
    "cpu_signature",
    "optimise",
    "prune",
    "MAX_ENTRIES",
]

CACHE_ENV = "DREAMPLAN_CACHE_DIR"  #: environment variable naming the cache directory
CHECKS_VERSION = 2  #: raised whenever the checks a model passes before its graphs are cached change
MAX_ENTRIES = 8  #: cache entries kept (about 3.5 MB a graph, 20 MB a model)
_ENTRY_DIR = re.compile(r"[0-9a-f]{40}")  #: an entry directory's name: its key's first 40 hex digits
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_]{1,64}")  #: graph names the cache stores (file names inside its entry)
CACHE_SCHEMA = "dreamplan.graph-cache/1"  #: ``entry.json``'s schema
ENTRY = "entry.json"


def _plain_names(names: Any) -> bool:
    """True when every graph name is a plain name (letters, digits, ``_``): the cache
    names its files after them, so any other name (``../x``, ``/abs``) is never cached."""
    return all(isinstance(n, str) and _PLAIN_NAME.fullmatch(n) for n in names)


def _private(directory: Path) -> bool:
    """True when ``directory`` is a real directory owned by this user that nobody else
    may write (what another user could write is never trusted)."""
    try:
        st = directory.lstat()
    except OSError:
        return False
    import stat

    return stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def cache_root() -> Path:
    """The user cache directory of dreamplan: ``$DREAMPLAN_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/dreamplan``, else ``~/.cache/dreamplan`` (not created here)."""
    given = os.environ.get(CACHE_ENV)
    if given:
        return Path(given).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "dreamplan"


def cpu_signature() -> str:
    """The CPU an optimised graph is made for: machine, model name and instruction-set
    flags (Linux ``/proc/cpuinfo``), else what :mod:`platform` says."""
    parts = [platform.machine(), platform.processor()]
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            seen = set()
            for line in fh:
                key, _, value = line.partition(":")
                key = key.strip()
                if key in ("model name", "flags", "Features", "CPU implementer", "CPU part") and key not in seen:
                    seen.add(key)
                    parts.append(f"{key}={' '.join(sorted(value.split()))}")
                elif not line.strip() and seen:
                    break  # the first processor describes them all
    except OSError:
        pass
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


@dataclass(frozen=True)
class CachedGraph:
    """One graph of a cache entry: its optimised ONNX file, that file's sha256 and the
    graph's input and output names (in order)."""

    name: str
    path: Path
    sha256: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]


def _read_regular(path: Path, limit: int = 1 << 31) -> bytes | None:
    """The bytes of the regular file ``path`` (not followed if a symbolic link), or None."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > limit:
            return None
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read()
    except OSError:
        return None
    finally:
        os.close(fd)


def optimise(ort: Any, source: bytes, options: Any, scratch: Path | None) -> tuple[Any, bytes | None]:
    """A session of the ONNX graph ``source`` with ``options`` (all optimisations), and the
    optimised graph as ONNX bytes (None when ``scratch``, a private directory for
    onnxruntime to write it into, is None or the file could not be written)."""
    if scratch is None:
        return ort.InferenceSession(source, options, providers=["CPUExecutionProvider"]), None
    target = Path(tempfile.mkdtemp(dir=scratch)) / "optimised.onnx"
    try:
        options.optimized_model_filepath = str(target)
        session = ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])
        return session, _read_regular(target)
    finally:
        options.optimized_model_filepath = ""
        shutil.rmtree(target.parent, ignore_errors=True)


class GraphCache:
    """The cache entry of one model (see the module docstring). Use :meth:`for_model`."""

    def __init__(self, directory: Path, key: str) -> None:
        self.directory = directory
        self.key = key

    @classmethod
    def for_model(
        cls, manifest: dict[str, Any], ort_version: str, level: str, root: Path | None = None
    ) -> "GraphCache":
        """The entry for ``manifest`` (verified), onnxruntime ``ort_version`` and the
        optimisation ``level``, under ``root`` (default :func:`cache_root`)."""

        ident = {
            "schema": CACHE_SCHEMA,
            "dreamplan": dreamplan.__version__,
            "checks": CHECKS_VERSION,
            "manifest_sha256": manifest["manifest_sha256"],
            "onnxruntime": ort_version,
            "level": level,
            "cpu": cpu_signature(),
        }
        key = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()
        return cls((root or cache_root()) / "graphs" / key[:40], key)

    # -- reading ------------------------------------------------------------------
    def entries(self, graphs: dict[str, str]) -> dict[str, CachedGraph] | None:
        """The cached graphs of an entry that lists exactly ``graphs`` (name -> file of
        the model) under this key, or None (no entry, or one that does not fit)."""
        if not _plain_names(graphs) or not _private(self.directory):
            return None
        raw = _read_regular(self.directory / ENTRY, limit=1 << 20)
        if raw is None:
            return None
        try:
            doc = json.loads(raw.decode("utf-8"))
            if doc.get("schema") != CACHE_SCHEMA or doc.get("key") != self.key or set(doc["graphs"]) != set(graphs):
                return None
            out = {}
            if not _plain_names(doc["graphs"]):
                return None
            for name, g in doc["graphs"].items():
                sha, inputs, outputs = g["sha256"], g["inputs"], g["outputs"]
                if not (isinstance(sha, str) and len(sha) == 64 and all(isinstance(n, str) for n in inputs + outputs)):
                    return None
                out[name] = CachedGraph(name, self.directory / f"{name}.onnx", sha, tuple(inputs), tuple(outputs))
        except (ValueError, KeyError, TypeError, AttributeError):
            return None
        try:
            os.utime(self.directory / ENTRY)  # used now: the last entry :func:`prune` would remove
        except OSError:
            pass
        return out

    @staticmethod
    def read(graph: CachedGraph) -> bytes | None:
        """The optimised graph's bytes when the file is a regular file matching its
        sha256, else None (ignored: the caller builds the graph again)."""
        data = _read_regular(graph.path)
        if data is None or hashlib.sha256(data).hexdigest() != graph.sha256:
            return None
        return data

    # -- writing ------------------------------------------------------------------
    def scratch(self) -> Path | None:
        """A directory (mode 0700) for onnxruntime to write optimised graphs into before
        they are stored, or None when the cache cannot be written."""
        try:
            self.directory.mkdir(parents=True, exist_ok=True, mode=0o700)
            return self.directory if _private(self.directory) else None
        except OSError:
            return None

    def store(
        self, blobs: dict[str, bytes], signatures: dict[str, tuple[tuple[str, ...], tuple[str, ...]]]
    ) -> dict[str, CachedGraph] | None:
        """Write every graph's optimised bytes (``blobs``: name -> bytes; ``signatures``:
        name -> (input names, output names)), then ``entry.json``; returns the entry's
        graphs, or None when it could not be written (nothing is then trusted)."""

        graphs: dict[str, dict[str, Any]] = {}
        if not _plain_names(blobs) or not _private(self.directory):
            return None
        try:
            for name, data in blobs.items():
                atomic_write_bytes(self.directory / f"{name}.onnx", data)
                graphs[name] = {
                    "sha256": hashlib.sha256(data).hexdigest(),
                    "inputs": list(signatures[name][0]),
                    "outputs": list(signatures[name][1]),
                }
            write_json(self.directory / ENTRY, {"schema": CACHE_SCHEMA, "key": self.key, "graphs": graphs})
        except (OSError, DreamplanError):
            return None
        prune(self.directory.parent, keep=self.directory)
        return {
            n: CachedGraph(n, self.directory / f"{n}.onnx", g["sha256"], tuple(g["inputs"]), tuple(g["outputs"]))
            for n, g in graphs.items()
        }

    def replace(self, graphs: dict[str, CachedGraph], name: str, data: bytes) -> dict[str, CachedGraph]:
        """Rewrite graph ``name``'s file, whose bytes no longer matched, with ``data`` (the
        optimised graph built again) and ``entry.json`` with its sha256; returns the
        entry's graphs (unchanged when the cache cannot be written)."""

        old = graphs[name]
        new = dict(graphs)
        new[name] = CachedGraph(name, old.path, hashlib.sha256(data).hexdigest(), old.inputs, old.outputs)
        try:
            atomic_write_bytes(old.path, data)
            write_json(
                self.directory / ENTRY,
                {
                    "schema": CACHE_SCHEMA,
                    "key": self.key,
                    "graphs": {
                        n: {"sha256": g.sha256, "inputs": list(g.inputs), "outputs": list(g.outputs)}
                        for n, g in new.items()
                    },
                },
            )
        except (OSError, DreamplanError):
            return graphs
        return new


def prune(graphs_dir: Path, keep: Path | None = None, most: int = MAX_ENTRIES) -> list[Path]:
    """Remove all but the ``most`` most recently used entries under ``graphs_dir`` (by
    their ``entry.json``'s time), never ``keep``; returns the entries removed. Only
    directories named as entries are touched, never through a symbolic link, and only the
    files an entry holds (``entry.json``, ``*.onnx``) are removed: a directory left
    holding anything else stays. Errors are ignored (a cache is never worth failing for)."""
    try:
        dirs = [d for d in graphs_dir.iterdir() if _ENTRY_DIR.fullmatch(d.name) and _private(d)]
    except OSError:
        return []

    def used(d: Path) -> float:
        try:
            return os.lstat(d / ENTRY).st_mtime
        except OSError:
            return 0.0

    removed = []
    for d in sorted(dirs, key=used, reverse=True)[most:]:
        if keep is not None and d == keep:
            continue
        try:
            for f in d.iterdir():
                if stat.S_ISREG(os.lstat(f).st_mode) and (f.name == ENTRY or f.suffix == ".onnx"):
                    f.unlink()
            d.rmdir()
            removed.append(d)
        except OSError:
            continue
    return removed
