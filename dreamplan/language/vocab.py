"""The instruction vocabulary: words to ids, shared by training and the runtime (no torch)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

import numpy as np

from dreamplan.errors import DreamplanError
from dreamplan.language.generator import tokenize

__all__ = ["PAD_ID", "UNK_ID", "MAX_TOKENS", "Vocabulary"]

PAD_ID = 0
UNK_ID = 1
MAX_TOKENS = 48  #: the language encoder reads at most this many words


class Vocabulary:
    """Word <-> id. Id 0 is padding, 1 the unknown word."""

    def __init__(self, words: list[str]) -> None:
        self.words = ["<pad>", "<unk>", *[w for w in words if w not in ("<pad>", "<unk>")]]
        self.index = {w: i for i, w in enumerate(self.words)}

    @classmethod
    def build(cls, sentences: Iterable[str], min_count: int = 1) -> "Vocabulary":
        counts = Counter(t for s in sentences for t in tokenize(s))
        return cls(sorted(w for w, n in counts.items() if n >= min_count))

    def __len__(self) -> int:
        return len(self.words)

    def encode(self, text: str, max_tokens: int = MAX_TOKENS) -> tuple[np.ndarray, list[str]]:
        """(ids (max_tokens,) int64 padded with 0, the tokens). Raises on an over-long text."""
        toks = tokenize(text)
        return self.ids(toks, max_tokens), toks

    def ids(self, tokens: list[str], max_tokens: int = MAX_TOKENS) -> np.ndarray:
        """Token ids (max_tokens,) int64, padded with 0, unknown words as 1."""
        if len(tokens) > max_tokens:
            raise DreamplanError(f"instruction has {len(tokens)} words; at most {max_tokens} are understood")
        ids = np.zeros(max_tokens, dtype=np.int64)
        ids[: len(tokens)] = [self.index.get(t, UNK_ID) for t in tokens]
        return ids
