"""Files: atomic writes and output directories that never clobber earlier work."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from dreamplan.errors import DreamplanError, OutputError

__all__ = ["atomic_write_bytes", "atomic_write_text", "write_json", "read_manifest", "prepare_out_dir"]


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file and ``os.replace``."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            os.unlink(tmp)  # type: ignore[possibly-undefined]
        except (OSError, UnboundLocalError):
            pass
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, obj: Any) -> Path:
    """Pretty JSON, atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def read_manifest(path: Path, fmt: str, error: type[DreamplanError], hint: str = "") -> dict[str, Any]:
    """A JSON manifest whose ``format`` is ``fmt``; raises ``error`` naming the file otherwise."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise error(f"{path} is unreadable ({exc}){hint}") from exc
    if not isinstance(data, dict) or data.get("format") != fmt:
        got = data.get("format") if isinstance(data, dict) else None
        raise error(f"{path} has format {got!r}, expected {fmt!r}{hint}")
    return data


def prepare_out_dir(out: Path | None, *, default_stem: str, owned: list[str],
                    force: bool = False, root: Path = Path("dreamplan-runs")) -> Path:
    """Create and return the output directory for a command.

    ``out=None`` picks a fresh directory ``root/default_stem[-N]``. An explicit
    directory that already holds any of the files this command writes (``owned``,
    names or glob patterns) is refused unless ``force``; other files in it are never
    touched.
    """
    if out is None:
        base = root / default_stem
        out, n = base, 1
        while out.exists():
            n += 1
            out = root / f"{default_stem}-{n}"
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"output path {out} exists and is not a directory; choose another --out")
    if out.exists() and not force:
        clash = sorted({p.name for pat in owned for p in out.glob(pat)})
        if clash:
            shown = ", ".join(clash[:4]) + (" ..." if len(clash) > 4 else "")
            raise OutputError(
                f"{out} already holds results of an earlier run ({shown}); "
                "choose another --out or pass --force to overwrite them"
            )
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".dreamplan-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"cannot write to output directory {out}: {exc.strerror or exc}") from exc
    return out
