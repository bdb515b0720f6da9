"""English words for the corrector: the words too common to be typos."""

from __future__ import annotations

from functools import lru_cache

__all__ = ["common_words"]


@lru_cache(maxsize=1)
def common_words() -> frozenset[str]:
    """Common English words (``common_words.txt``, written by ``tools/common_words.py``
    from wordfreq: Zipf frequency >= 4): never read as a typo of another word."""
    from importlib import resources

    text = resources.files("dreamplan.language").joinpath("common_words.txt").read_text()
    return frozenset(w for w in text.split("\n") if w and not w.startswith("#"))
