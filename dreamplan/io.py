"""Files dreamplan writes: only regular files, created or replaced atomically.

Every writer here refuses a target that exists and is not a regular file (a symbolic
link, fifo, socket, character or block device, directory) with an
:class:`~dreamplan.errors.OutputError` naming the path and what it is; nothing is
written then. New files get the mode ``0666`` minus the process umask (0644 under
umask 022), as any other program's files. Bytes go to stdout only through
:func:`write_stdout_bytes`, which a command calls when the user asked for ``-``.

A directory claimed by :mod:`dreamplan.outdir` registers a hook with
:func:`watch_directory`; every writer tells that hook the name it is about to
create *before* creating it, so an interrupted command's files are always known.

JSON read back from disk (model and dataset manifests, ownership records) goes through
:func:`read_json`: at most :data:`JSON_MAX_BYTES` bytes, nested at most
:data:`JSON_MAX_DEPTH` levels, no ``NaN``/``Infinity``; anything else is one clear
error naming the file, never a ``RecursionError``.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import stat
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from dreamplan.errors import DreamplanError, OutputError

__all__ = [
    "STDOUT",
    "is_stdout",
    "kind_of",
    "check_target",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_json",
    "open_append",
    "write_stdout_bytes",
    "read_manifest",
    "read_json",
    "parse_json",
    "JSON_MAX_BYTES",
    "JSON_MAX_DEPTH",
    "SHARED_SETTLED_NS",
    "watch_directory",
    "unwatch_directory",
    "note_written",
]

STDOUT = "-"  #: the path a user gives for "write to stdout"

_KINDS = {
    stat.S_IFREG: "a regular file",
    stat.S_IFDIR: "a directory",
    stat.S_IFLNK: "a symbolic link",
    stat.S_IFIFO: "a fifo (named pipe)",
    stat.S_IFSOCK: "a socket",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
}

_watched: dict[Path, Callable[[str], None]] = {}

JSON_MAX_BYTES = 64 * 1024 * 1024  #: the largest JSON file dreamplan reads back [bytes]
JSON_MAX_DEPTH = 64  #: the deepest nesting of arrays and objects it accepts (its own files use < 10)
SHARED_SETTLED_NS = 2_000_000_000  #: read_json(shared=True) keeps a file changed at least this long ago [ns]
#: read_json(shared=True): (path, bounds) -> (the file's identity and times when read, its value)
_SHARED_JSON: dict[tuple[str, int, int], tuple[tuple[int, ...], Any]] = {}
_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)


def is_stdout(path: str | Path | None) -> bool:
    """True if the user asked for stdout (``-o -``)."""
    return path is not None and str(path) == STDOUT


def kind_of(path: str | Path) -> str | None:
    """What ``path`` is (``"a fifo (named pipe)"``, ...), without following a final
    symbolic link; None if nothing is there."""
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise OutputError(f"cannot inspect {path}: {exc.strerror or exc}") from exc
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def check_target(path: str | Path) -> Path:
    """``path`` if a file may be created or replaced there: nothing exists there yet, or a
    regular file does. Anything else is refused, naming what it is."""
    path = Path(path)
    kind = kind_of(path)
    if kind is not None and kind != "a regular file":
        raise OutputError(
            f"refusing to write {path}: it is {kind}; dreamplan only creates or replaces "
            "regular files (give another path)"
        )
    return path


def _absolute(path: Path) -> Path:
    return Path(os.path.abspath(path))


def watch_directory(directory: Path, hook: Callable[..., None]) -> None:
    """Call ``hook(*relative_names)`` before any writer here creates files under
    ``directory`` (used by :mod:`dreamplan.outdir` to record what a command owns)."""
    _watched[_absolute(directory)] = hook


def unwatch_directory(directory: Path) -> None:
    """Stop calling the hook of ``directory``."""
    _watched.pop(_absolute(directory), None)


def note_written(*paths: str | Path) -> None:
    """Tell the hook of a watched directory about ``paths`` (also for files written by
    another process, e.g. a worker, that this process learns about): one call of each
    hook for all of its paths, so a batch of files about to be written is recorded once."""
    if not _watched:
        return
    names: dict[Path, list[str]] = {}
    for path in paths:
        p = _absolute(Path(path))
        for d in (p.parent, *p.parent.parents):
            if d in _watched:
                names.setdefault(d, []).append(p.relative_to(d).as_posix())
                break
    for d, rel in names.items():
        _watched[d](*rel)


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Create or replace the regular file ``path`` with what ``write(fh)`` writes.

    The bytes go to a temporary file ``.NAME.XXXX.tmp`` beside it (mode 0666 minus the
    umask), are flushed to disk, and the temporary file is renamed over ``path``: a
    reader sees the old or the new file, never a partial one.
    """
    path = check_target(path)
    note_written(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o666)
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        check_target(path)  # appeared meanwhile (a fifo made while we wrote): still refused
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
        raise
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Create or replace the regular file ``path`` with ``data`` (see :func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    """UTF-8 ``text`` into ``path`` (see :func:`atomic_write`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any) -> Path:
    """Pretty JSON, atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def open_append(path: str | Path) -> IO[str]:
    """A text file opened for appending (created 0666 minus the umask); refuses anything
    that is not a regular file, and never follows a symbolic link."""
    path = check_target(path)
    note_written(path)
    try:
        # O_NONBLOCK: a fifo swapped in after the check fails instead of waiting for a reader
        fd = os.open(
            path,
            os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0),
            0o666,
        )
    except OSError as exc:
        check_target(path)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        check_target(path)
        raise OutputError(f"refusing to write {path}: it is not a regular file")
    os.set_blocking(fd, True)
    return os.fdopen(fd, "a", encoding="utf-8")


def write_stdout_bytes(data: bytes, what: str) -> None:
    """``data`` (``what``: e.g. ``"PNG"``) to stdout, which the user asked for with ``-``;
    refused when stdout is a terminal, where binary bytes would only garble it."""
    out = sys.stdout
    if what != "text" and out.isatty():
        raise OutputError(
            f"refusing to write {what} bytes to a terminal; redirect stdout (-o - > file) or give a file with -o"
        )
    buf = getattr(out, "buffer", None)
    if buf is not None:
        buf.write(data)
        buf.flush()
    else:  # a text-only stream (captured output)
        out.write(data.decode("latin-1"))
        out.flush()


def _nesting(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in JSON ``text`` (brackets inside strings not counted)."""
    depth = deepest = 0
    for ch in _JSON_STRING.sub("", text):
        if ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
        elif ch in "]}":
            depth -= 1
    return deepest


def parse_json(
    text: str, what: str, error: type[DreamplanError], *, max_depth: int = JSON_MAX_DEPTH, hint: str = ""
) -> Any:
    """``text`` (the JSON content of ``what``, e.g. a path) parsed, or ``error`` naming
    ``what`` and the problem: not JSON, nested deeper than ``max_depth``, or holding
    ``NaN``/``Infinity`` (not JSON, though Python writes them). Never a RecursionError."""
    if "[" in text or "{" in text:
        deepest = _nesting(text)
        if deepest > max_depth:
            raise error(
                f"{what} is refused: its JSON is nested {deepest} levels deep, more than the {max_depth} allowed{hint}"
            )

    def no_constant(name: str) -> Any:
        raise ValueError(f"{name} is not a JSON number")

    try:
        return json.loads(text, parse_constant=no_constant)
    except (ValueError, RecursionError) as exc:
        raise error(f"{what} is not valid JSON ({exc}){hint}") from None


def read_json(
    path: str | Path,
    error: type[DreamplanError],
    *,
    max_bytes: int = JSON_MAX_BYTES,
    max_depth: int = JSON_MAX_DEPTH,
    hint: str = "",
    shared: bool = False,
) -> Any:
    """The JSON in regular file ``path``, read with bounds: at most ``max_bytes`` bytes and
    ``max_depth`` levels of nesting (see :func:`parse_json`); ``error`` names the file
    and what is wrong (missing, not a regular file, too large, not UTF-8, not JSON).

    ``shared``: the value is kept for this process and given again, without reading the
    file, while the file is the same one unchanged (its device, inode, size, modification
    and change times [ns] as the open file reports them); the caller must not modify it
    (copy it first). A file changed less than :data:`SHARED_SETTLED_NS` before it is read
    is not kept: file times tick coarsely, so a second change within one tick, to the
    same size, would not show."""
    path = Path(path)
    kind = kind_of(path)
    if kind is None:
        raise error(f"{path} does not exist{hint}")
    if kind != "a regular file":
        raise error(f"{path} is {kind}, not a regular file{hint}")
    try:
        # O_NONBLOCK: a fifo swapped in after the check does not wait for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as fh:
            st = os.fstat(fh.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise error(f"{path} is not a regular file{hint}")
            key = (os.path.abspath(path), max_bytes, max_depth)
            version = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
            settled = time.time_ns() - max(st.st_mtime_ns, st.st_ctime_ns) > SHARED_SETTLED_NS
            kept = _SHARED_JSON.get(key) if shared else None
            if kept is not None and kept[0] == version:
                return kept[1]
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path} is unreadable ({exc.strerror or exc}){hint}") from None
    if len(data) > max_bytes:
        raise error(f"{path} is refused: it is larger than {max_bytes} bytes{hint}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path} is not UTF-8 text ({exc}){hint}") from None
    value = parse_json(text, str(path), error, max_depth=max_depth, hint=hint)
    if shared and settled:
        _SHARED_JSON[key] = (version, value)
    return value


def read_manifest(path: Path, fmt: str, error: type[DreamplanError], hint: str = "") -> dict[str, Any]:
    """A JSON manifest whose ``format`` is ``fmt``, read with :func:`read_json`'s bounds;
    raises ``error`` naming the file otherwise."""
    data = read_json(path, error, hint=hint)
    if not isinstance(data, dict) or data.get("format") != fmt:
        got = data.get("format") if isinstance(data, dict) else None
        raise error(f"{path} has format {got!r}, expected {fmt!r}{hint}")
    return data
