"""English words for the parser: spelling distance and the words too common to be typos."""

from __future__ import annotations

from functools import lru_cache

__all__ = ["edit_distance", "common_words"]


def edit_distance(a: str, b: str) -> int:
    """Damerau-Levenshtein distance (optimal string alignment): a transposition costs 1."""
    d = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i in range(len(a) + 1):
        d[i][0] = i
    for j in range(len(b) + 1):
        d[0][j] = j
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[-1][-1]


@lru_cache(maxsize=1)
def common_words() -> frozenset[str]:
    """Common English words (``common_words.txt``, written by ``tools/common_words.py``
    from wordfreq: Zipf frequency >= 4): never read as a typo of another word."""
    from importlib import resources

    text = resources.files("dreamplan.language").joinpath("common_words.txt").read_text()
    return frozenset(w for w in text.split("\n") if w and not w.startswith("#"))
