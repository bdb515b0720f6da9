"""The committed language corpus (``tests/language/corpus/*.tsv``): sentences with what must happen.

Each line: ``expect`` (``run``: verdict ok with exactly these placements, in order;
``refuse``: any other verdict), ``placements`` (``pick>place`` pairs, comma-separated,
in order; ``-`` for refuse), the sentence, and a free-text kind. ``not_yet.tsv`` lists
the sentences the front end does not yet get right."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["CORPUS_DIR", "Line", "corpus", "not_yet"]

CORPUS_DIR = Path(__file__).parent / "language" / "corpus"


@dataclass(frozen=True)
class Line:
    """One corpus sentence: ``expect`` ("run" or "refuse"), ``placements`` ((pick, place), ...)
    in order (empty for refuse), the sentence, its kind, and the file it is in."""

    expect: str
    placements: tuple[tuple[str, str], ...]
    sentence: str
    kind: str
    source: str


def _rows(path: Path):
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if raw.strip() and not raw.startswith("#"):
            yield n, raw.split("\t")


def corpus(names: tuple[str, ...] = ()) -> list[Line]:
    """Every corpus line (of the files ``names``, default all but ``not_yet.tsv``)."""
    out = []
    files = (
        [CORPUS_DIR / n for n in names]
        if names
        else sorted(p for p in CORPUS_DIR.glob("*.tsv") if p.name != "not_yet.tsv")
    )
    for path in files:
        for n, cols in _rows(path):
            if len(cols) != 4 or cols[0] not in ("run", "refuse"):
                raise ValueError(f"{path.name}:{n}: want 'run|refuse<TAB>placements<TAB>sentence<TAB>kind'")
            pl = () if cols[1] == "-" else tuple(tuple(x.split(">")) for x in cols[1].split(","))
            if (cols[0] == "run") != bool(pl) or any(len(x) != 2 for x in pl):
                raise ValueError(f"{path.name}:{n}: 'run' needs placements like red>blue, 'refuse' needs '-'")
            out.append(Line(cols[0], pl, cols[2], cols[3], path.name))
    return out


def not_yet() -> dict[str, str]:
    """{sentence: what the front end gives instead} for the sentences it does not yet get right."""
    return {cols[0]: cols[1] if len(cols) > 1 else "" for _, cols in _rows(CORPUS_DIR / "not_yet.tsv")}
