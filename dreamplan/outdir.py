"""Output directories a command claims: one writer at a time, and only its own files.

A command that writes a directory (``run``, ``imagine``, ``eval``, ``collect``,
``train``) claims it with :func:`claim_out_dir` first:

- **Lock.** ``DIR/.dreamplan.lock`` is locked with ``flock`` for as long as the
  command runs and holds the holder's pid and command line; a second command is
  refused with a message naming them. The kernel drops the lock when its process
  ends, however it ends, so a lock file left by a killed process never blocks.
- **Ownership.** ``DIR/.dreamplan-owned.json`` lists the top-level entries the
  command created there; every writer of :mod:`dreamplan.io` records a name there
  *before* creating it. A file the command would write that is not listed (say
  the user's own ``results.md``) is never overwritten: the command is refused,
  naming it, with or without ``--force``.
- **Completion.** The record says ``"complete": false`` from the start until the
  command finishes. A run or imagine whose earlier run was interrupted replaces
  that run's files without ``--force``; ``--force`` removes exactly the files an
  earlier complete run recorded (no stale picture stays beside a new report).
  Resumable commands (eval, collect, train) keep their own files and continue.

The ``--out`` path itself must be a directory or nothing: a symbolic link or any
other kind of file is refused.

The ownership record is **untrusted input** (anyone who can write the directory can
plant one): it is read with :func:`dreamplan.io.read_json`'s bounds, and every entry
must be a plain name directly inside the directory (no ``/``, ``.``, ``..``, NUL,
control characters, leading dot, at most 255 bytes) matching a name the command
writes (:data:`OWNED_PATTERNS`). Otherwise the whole record is refused with an error
naming the entry, and nothing is removed.
"""

from __future__ import annotations

import atexit
import fcntl
import fnmatch
import json
import os
import shlex
import shutil
import stat
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from dreamplan.errors import OutputError
from dreamplan.io import kind_of, read_json, unwatch_directory, watch_directory, write_json

__all__ = [
    "LOCK_NAME",
    "RECORD_NAME",
    "BOOKKEEPING",
    "OutputClaim",
    "claim_out_dir",
    "directory_or_nothing",
    "shown_names",
    "prepare_out_dir",
    "output_session",
    "user_entries",
    "current_command_line",
    "OWNED_PATTERNS",
    "OWNED_DIRECTORIES",
    "record_problem",
]

LOCK_NAME = ".dreamplan.lock"  #: locked while a command writes the directory
RECORD_NAME = ".dreamplan-owned.json"  #: what the last command wrote there, and whether it finished
BOOKKEEPING = (LOCK_NAME, RECORD_NAME)
RECORD_FORMAT = "dreamplan.owned/1"
_GROUPS = {"run": "run", "imagine": "run"}  #: commands that may replace each other's files (plan.json)
#: every top-level name a command (by group) writes into its output directory, as glob patterns:
#: the only names an ownership record may list (a command's own ``owned`` patterns count too)
OWNED_PATTERNS: dict[str, tuple[str, ...]] = {
    "run": (
        "report.json",
        "initial.png",
        "step*_*.png",
        "contact_sheet.png",
        "episode.gif",
        "plan.json",
        "imagined_*.png",
        "learned_*.png",
        "composed_*.png",
        "imagined_contact_sheet.png",
        "alternative_*_contact_sheet.png",
        "imagined.gif",
    ),
    "eval": (
        "episodes.jsonl",
        "results.json",
        "results.md",
        "success.png",
        "accuracy_by_horizon.png",
        "reliability.png",
        "sequences.png",
        "gallery_*.png",
        "failures",
    ),
    "collect": ("manifest.json", "shard-*"),
    "train": ("run.json", "checkpoint.pt", "log.jsonl", "metrics.json"),
}
_NAME_BYTES = 255  #: the longest file name a Linux file system holds
OWNED_DIRECTORIES = frozenset({"failures"})  #: the only entries dreamplan writes as directories (eval's galleries)

_sessions: list[list["OutputClaim"]] = []


def current_command_line() -> str:
    """This process's command line, as a user would type it."""
    argv = list(sys.argv) or ["python"]
    if Path(argv[0]).name in ("dreamplan", "__main__.py"):
        argv[0] = "dreamplan"
    return shlex.join(argv)


def user_entries(directory: Path) -> list[Path]:
    """The entries of ``directory`` other than dreamplan's bookkeeping files."""
    return [p for p in Path(directory).iterdir() if p.name not in BOOKKEEPING]


def _group(command: str) -> str:
    return _GROUPS.get(command, command)


def shown_names(names: Iterable[str]) -> str:
    """Names for a message, sorted: the first four, then how many more."""
    names = sorted(names)
    return ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")


class OutputClaim:
    """A directory this process holds the lock of and records its files in.

    Use it as a context manager, or inside :func:`output_session`: it is marked
    complete when the block ends normally and released however it ends.
    """

    def __init__(self, path: Path, command: str, fd: int, entries: list[str], adopted: bool) -> None:
        self.path = path
        self.command = command
        self.adopted = adopted  #: earlier files were taken over from a directory with no record
        self._fd: int | None = fd
        self._entries = list(dict.fromkeys(entries))
        self._complete = False
        self._write_record()
        watch_directory(path, self._before_write)

    @property
    def entries(self) -> list[str]:
        """Top-level names this command's runs wrote into the directory."""
        return list(self._entries)

    def _write_record(self) -> None:
        write_json(
            self.path / RECORD_NAME,
            {
                "format": RECORD_FORMAT,
                "command": self.command,
                "command_line": current_command_line(),
                "pid": os.getpid(),
                "complete": self._complete,
                "entries": self._entries,
            },
        )

    def _before_write(self, *relatives: str) -> None:
        new = [top for top in dict.fromkeys(r.split("/", 1)[0] for r in relatives) if top not in BOOKKEEPING]
        new = [top for top in new if top not in self._entries]
        if new:
            self._entries.extend(new)
            self._write_record()

    def own(self, name: str) -> Path:
        """Record ``name`` (a top-level entry about to be created) and return its path."""
        self._before_write(name)
        return self.path / name

    def complete(self) -> None:
        """Mark the directory complete (the command finished)."""
        if self._fd is not None and not self._complete:
            self._complete = True
            self._write_record()

    def release(self) -> None:
        """Stop recording and drop the lock (removing the lock file)."""
        if self._fd is None:
            return
        unwatch_directory(self.path)
        _unlock(self.path, self._fd)
        self._fd = None

    def __enter__(self) -> "OutputClaim":
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        try:
            if exc_type is None:
                self.complete()
        finally:
            self.release()


def _lock(directory: Path) -> int:
    """An fd holding ``flock`` on ``directory/LOCK_NAME``; refuses if another process holds it."""
    path = directory / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as exc:
            kind = kind_of(path)
            if kind not in (None, "a regular file"):
                raise OutputError(f"refusing to use {path}: it is {kind}; remove it") from exc
            raise OutputError(f"cannot write to output directory {directory}: {exc.strerror or exc}") from exc
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            os.close(fd)
            raise OutputError(f"refusing to use {path}: it is {kind_of(path)}; remove it")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise OutputError(
                f"{directory} is in use by {holder}; wait for it to finish or choose another --out"
            ) from None
        try:
            now = os.lstat(path)
        except FileNotFoundError:
            now = None
        if now is not None and (now.st_dev, now.st_ino) == (st.st_dev, st.st_ino):
            break
        os.close(fd)  # the holder removed the file as we locked it: lock the new one
    os.ftruncate(fd, 0)
    os.write(fd, (json.dumps({"pid": os.getpid(), "command": current_command_line()}) + "\n").encode())
    return fd


def _unlock(directory: Path, fd: int) -> None:
    """Remove the lock file (while still holding it: a waiter re-checks the inode), unlock."""
    try:
        os.unlink(directory / LOCK_NAME)
    except OSError:
        pass
    os.close(fd)


def _holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        return f"pid {int(info['pid'])} ({info['command']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another dreamplan process"


def _plain_name_problem(name: object) -> str | None:
    """Why ``name`` is not a plain file name directly inside a directory, or None."""
    if not isinstance(name, str):
        return "is not a string"
    if name in ("", ".", ".."):
        return "is not a file name"
    if "/" in name or "\\" in name:
        return "is a path, not a plain name inside the directory"
    if any(not ch.isprintable() or ch in "\u2028\u2029" for ch in name):
        return "holds control or invisible characters"
    if name.startswith("."):
        return "starts with a dot (dreamplan writes no hidden files)"
    if len(name.encode("utf-8", "surrogatepass")) > _NAME_BYTES:
        return f"is longer than {_NAME_BYTES} bytes"
    return None


def record_problem(name: object, patterns: Iterable[str]) -> str | None:
    """Why ``name`` (an entry of an ownership record) may not be removed as a file of a
    command writing ``patterns`` (glob patterns of plain names), or None if it may."""
    problem = _plain_name_problem(name)
    if problem is None and not any(fnmatch.fnmatchcase(str(name), pat) for pat in patterns):
        problem = "is not a name dreamplan writes there"
    return problem


def _read_record(directory: Path) -> dict[str, Any] | None:
    """The directory's ownership record, its fields checked (not yet its entries);
    None if there is none."""
    path = directory / RECORD_NAME
    kind = kind_of(path)
    if kind is None:
        return None
    if kind != "a regular file":
        raise OutputError(f"refusing to use {path}: it is {kind}; remove it")
    hint = "; nothing was removed; remove that file if the directory holds no dreamplan output you want"
    rec = read_json(path, OutputError, max_bytes=16 * 1024 * 1024, hint=hint)
    if not isinstance(rec, dict) or rec.get("format") != RECORD_FORMAT:
        raise OutputError(
            f"refusing to use {path}: it is not a dreamplan ownership record (format {RECORD_FORMAT!r}){hint}"
        )
    for field, ok, expected in (
        ("command", isinstance(rec.get("command"), str), "a command name"),
        ("complete", isinstance(rec.get("complete"), bool), "true or false"),
        ("entries", isinstance(rec.get("entries"), list), "a list of file names"),
    ):
        if not ok:
            raise OutputError(
                f"refusing to use {path}: its field {field!r} is {_json_short(rec.get(field))}, "
                f"expected {expected}{hint}"
            )
    return rec


def _check_entries(directory: Path, rec: dict[str, Any], patterns: Iterable[str]) -> None:
    """Refuse the record if any entry is not a plain name of a file its command writes."""
    patterns = tuple(dict.fromkeys(patterns))
    for name in rec["entries"]:
        problem = record_problem(name, patterns)
        if problem is None and name not in OWNED_DIRECTORIES and kind_of(directory / name) == "a directory":
            problem = "is a directory, where dreamplan writes a file"
        if problem is not None:
            raise OutputError(
                f"refusing to use {directory / RECORD_NAME}: its entry {_json_short(name)} "
                f"{problem} (dreamplan {rec['command']} writes only {_listed(patterns)}); nothing "
                "was removed; remove that record if it is not dreamplan's"
            )


def _listed(patterns: tuple[str, ...]) -> str:
    return ", ".join(patterns[:4]) + (f" and {len(patterns) - 4} more patterns" if len(patterns) > 4 else "")


def _json_short(v: Any) -> str:
    text = json.dumps(v, ensure_ascii=True)
    return text if len(text) <= 80 else text[:77] + "..."


def _remove(directory: Path, names: Iterable[str], patterns: Iterable[str]) -> None:
    """Delete our earlier entries (plain names, checked by :func:`_check_entries`) and the
    temporary files ``.NAME.XXXX.tmp`` our writers leave when killed."""
    names = list(names)
    for name in names:
        if _plain_name_problem(name) is not None:  # never reached: the record was checked
            raise OutputError(f"refusing to remove {name!r}: not a plain name inside {directory}")
        p = directory / name
        kind = kind_of(p)
        if kind == "a directory":
            shutil.rmtree(p)  # does not follow symbolic links inside
        elif kind is not None:
            p.unlink()  # a symbolic link is removed, never what it points to
    patterns = list(patterns)
    for entry in os.scandir(directory):
        n = entry.name
        if not (n.startswith(".") and n.endswith(".tmp")) or entry.is_dir(follow_symlinks=False):
            continue
        base, _, token = n[1:-4].rpartition(".")
        if token.isalnum() and (base in names or any(fnmatch.fnmatchcase(base, pat) for pat in patterns)):
            os.unlink(directory / n)


def _fresh_dir(root: Path, stem: str) -> Path:
    n = 1
    while True:
        out = root / (stem if n == 1 else f"{stem}-{n}")
        try:
            out.mkdir(parents=True)
            return out
        except FileExistsError:
            n += 1
        except OSError as exc:
            raise OutputError(f"cannot create output directory {out}: {exc.strerror or exc}") from exc


def directory_or_nothing(out: Path) -> bool:
    """Whether a directory is at ``out`` (False: nothing is); a symbolic link or any other
    kind of file there is refused with an :class:`OutputError` naming it."""
    kind = kind_of(out)
    if kind == "a symbolic link":
        raise OutputError(
            f"output directory {out} is a symbolic link; give the directory it points to, or another --out"
        )
    if kind not in (None, "a directory"):
        raise OutputError(f"output path {out} exists and is {kind}, not a directory; choose another --out")
    return kind is not None


def claim_out_dir(
    out: Path | None,
    *,
    command: str,
    owned: Iterable[str],
    force: bool = False,
    resumable: bool = False,
    adopt: bool = False,
    default_stem: str | None = None,
    root: Path = Path("dreamplan-runs"),
) -> OutputClaim:
    """Lock ``out`` for ``command`` and check what it may write there.

    ``owned``: names or glob patterns of the top-level entries the command writes.
    ``out=None`` creates a fresh ``root/default_stem[-N]``. An existing entry matching
    ``owned`` that no earlier dreamplan command recorded is refused (with ``adopt``,
    for a directory without a record whose own manifest the caller has checked, they
    count as recorded). Not ``resumable``: an earlier complete run's entries are
    refused unless ``force``, and then removed; an interrupted one's are removed.
    ``resumable``: they are kept, for the command to continue.
    """
    owned = list(owned)
    if out is None:
        out = _fresh_dir(root, default_stem or command)
    out = Path(out)
    directory_or_nothing(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write to output directory {out}: {exc.strerror or exc}") from exc
    fd = _lock(out)
    try:
        rec = _read_record(out)
        if rec is not None and _group(str(rec.get("command"))) != _group(command):
            raise OutputError(f"{out} holds the output of `dreamplan {rec.get('command')}`; choose another --out")
        if rec is not None:
            _check_entries(out, rec, (*OWNED_PATTERNS.get(_group(command), ()), *owned))
        clash = sorted({p.name for pat in owned for p in out.glob(pat) if p.name not in BOOKKEEPING})
        ours = set(rec["entries"]) if rec is not None else (set(clash) if adopt else set())
        foreign = [n for n in clash if n not in ours]
        if foreign:
            raise OutputError(
                f"{out} holds {shown_names(foreign)}, which dreamplan {command} did not write and would "
                f"overwrite; move {'it' if len(foreign) == 1 else 'them'} away or choose another --out"
            )
        kept: list[str] = []
        if resumable:
            kept = sorted(ours & {p.name for p in out.iterdir()}) if rec is None else list(rec["entries"])
            _remove(out, [], owned)
        else:
            earlier = [n for n in (rec["entries"] if rec is not None else []) if kind_of(out / n) is not None]
            if earlier and rec is not None and rec.get("complete") and not force:
                raise OutputError(
                    f"{out} already holds results of an earlier run ({shown_names(earlier)}); choose "
                    "another --out or pass --force to replace them"
                )
            _remove(out, earlier, owned)
        claim = OutputClaim(out, command, fd, kept, adopted=rec is None and bool(kept))
    except (OutputError, OSError) as exc:
        _unlock(out, fd)
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write to output directory {out}: {exc.strerror or exc}") from exc
    if _sessions:
        _sessions[-1].append(claim)
    else:
        atexit.register(claim.release)
    return claim


def prepare_out_dir(
    out: Path | None,
    *,
    default_stem: str,
    owned: list[str],
    force: bool = False,
    root: Path = Path("dreamplan-runs"),
    command: str = "run",
) -> Path:
    """Claim the output directory of a run or imagine (see :func:`claim_out_dir`) and
    return it; the claim ends with the enclosing :func:`output_session`."""
    return claim_out_dir(out, command=command, owned=owned, force=force, default_stem=default_stem, root=root).path


@contextmanager
def output_session() -> Iterator[list[OutputClaim]]:
    """Claims made inside are marked complete if the block (or decorated function)
    ends normally, and released however it ends."""
    claims: list[OutputClaim] = []
    _sessions.append(claims)
    ok = False
    try:
        yield claims
        ok = True
    finally:
        _sessions.remove(claims)
        for c in claims:
            try:
                if ok:
                    c.complete()
            except OutputError:
                pass  # the record cannot be rewritten (a full disk): it stays incomplete, which is safe
            finally:
                c.release()
