"""Arrays kept on disk while training reads them: rows in an unlinked scratch file.

Decoded training frames are large (a 96 px frame's RGB and depth: 46 KB; 170,000
frames: 7.8 GB) and stage 2's latent cache as large again. A :class:`SpillArray` holds
the rows in a scratch file instead of the process's memory and reads the rows a batch
asks for with ``pread``: the operating system keeps what it can of the file in its page
cache (reclaimable; not the process's resident memory) and a step reads a few MB. The
bytes are the same as in memory, so training computes the same numbers.

The scratch file is created (mode 0600, never through a symbolic link, under a fresh
random name) in the directory given, normally the run directory, and unlinked at once:
it never shows among the directory's files and its space is freed when the process and
the processes forked from it (a training team, which read and write it at the same
offsets) have exited, also after a crash.
"""

from __future__ import annotations

import os
import secrets
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from dreamplan.errors import DreamplanError

__all__ = ["SpillArray", "room_on_disk"]


def room_on_disk(directory: Path, nbytes: int) -> bool:
    """Whether ``nbytes`` (and 5 % more) fit on the file system of ``directory``."""
    try:
        return shutil.disk_usage(directory).free >= nbytes * 1.05
    except OSError:
        return False


class SpillArray:
    """An array of shape (rows, *row_shape) and ``dtype`` in an unlinked file under
    ``directory``; rows are added with :meth:`append` or written with :meth:`write` and
    read by indexing (an int, a slice or an array of ints: a new in-memory array)."""

    def __init__(self, directory: str | Path, row_shape: tuple[int, ...], dtype: Any, rows: int = 0) -> None:
        self.row_shape = tuple(int(s) for s in row_shape)
        self.dtype = np.dtype(dtype)
        self.row_bytes = int(np.prod(self.row_shape, dtype=np.int64)) * self.dtype.itemsize
        self.rows = 0
        path = Path(directory) / f".dreamplan-spill-{secrets.token_hex(8)}.tmp"
        try:
            self._fd = os.open(
                path,
                os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0),
                0o600,
            )
        except OSError as exc:
            raise DreamplanError(
                f"cannot create a scratch file in {directory} for the training frames: {exc.strerror or exc}"
            ) from exc
        os.unlink(path)
        if rows:
            os.ftruncate(self._fd, rows * self.row_bytes)
            self.rows = rows

    # -- shape ------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return (self.rows, *self.row_shape)

    @property
    def nbytes(self) -> int:
        return self.rows * self.row_bytes

    def __len__(self) -> int:
        return self.rows

    # -- writing ----------------------------------------------------------------------
    def _rows_of(self, values: np.ndarray) -> np.ndarray:
        v = np.ascontiguousarray(values, dtype=self.dtype)
        if v.shape[1:] != self.row_shape:
            raise ValueError(f"rows of shape {v.shape[1:]} do not fit an array of rows {self.row_shape}")
        return v

    def write(self, lo: int, values: np.ndarray) -> None:
        """Rows ``lo .. lo + len(values)`` (within the array or right after it)."""
        v = self._rows_of(values)
        data = memoryview(v).cast("B")
        off = lo * self.row_bytes
        try:
            while data:
                n = os.pwrite(self._fd, data, off)
                data, off = data[n:], off + n
        except OSError as exc:
            raise DreamplanError(
                f"cannot keep the training frames in a scratch file: {exc.strerror or exc} "
                "(free some disk space in the run directory's file system)"
            ) from exc
        self.rows = max(self.rows, lo + len(v))

    def append(self, values: np.ndarray) -> None:
        """Add rows at the end."""
        self.write(self.rows, values)

    # -- reading ----------------------------------------------------------------------
    def _read(self, lo: int, n: int, out: np.ndarray) -> None:
        view = memoryview(out).cast("B")
        off, done = lo * self.row_bytes, 0
        while done < len(view):
            got = os.preadv(self._fd, [view[done:]], off + done)
            if got <= 0:
                raise DreamplanError("the training frames' scratch file ended early (was it truncated?)")
            done += got

    def __getitem__(self, key: Any) -> np.ndarray:
        if isinstance(key, (int, np.integer)):
            i = int(key) + (self.rows if key < 0 else 0)
            if not 0 <= i < self.rows:
                raise IndexError(f"row {key} of {self.rows}")
            out = np.empty(self.row_shape, self.dtype)
            self._read(i, 1, out)
            return out
        if isinstance(key, slice):
            lo, hi, step = key.indices(self.rows)
            if step != 1:
                return self[np.arange(lo, hi, step)]
            out = np.empty((max(hi - lo, 0), *self.row_shape), self.dtype)
            if hi > lo:
                self._read(lo, hi - lo, out)
            return out
        idx = np.asarray(key)
        if idx.dtype == bool:
            idx = np.nonzero(idx)[0]
        idx = idx.astype(np.int64, copy=False)
        flat = idx.ravel()
        flat = np.where(flat < 0, flat + self.rows, flat)
        if flat.size and (flat.min() < 0 or flat.max() >= self.rows):
            raise IndexError(f"row index out of range for an array of {self.rows} rows")
        rows, inverse = np.unique(flat, return_inverse=True)
        got = np.empty((len(rows), *self.row_shape), self.dtype)
        # runs of consecutive rows are read in one call each
        breaks = np.nonzero(np.diff(rows) != 1)[0] + 1
        for a, b in zip(np.r_[0, breaks], np.r_[breaks, len(rows)]) if len(rows) else ():
            self._read(int(rows[a]), int(b - a), got[a:b])
        return got[inverse.reshape(-1)].reshape(*idx.shape, *self.row_shape)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        out = self[:]
        return out if dtype is None else out.astype(dtype)

    def close(self) -> None:
        """Free the file (its space returns once every process holding it has closed it)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __del__(self) -> None:
        try:
            self.close()
        except (OSError, AttributeError):
            pass
