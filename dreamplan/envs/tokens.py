"""The tabletop with its instruction as token ids, for libraries that take only arrays.

``Tabletop-v0`` observes its instruction as text (a ``Text`` space). Libraries that
build a policy from the observation space (Stable-Baselines3's ``MultiInputPolicy``,
most PPO and behaviour-cloning code) take only ``Box`` (and discrete) spaces, and
Stable-Baselines3's ``check_env`` stops at the text. :class:`TokenInstruction` turns
the instruction into a ``Box`` of ``max_tokens`` word ids:

- ids come from a :class:`~dreamplan.language.vocab.Vocabulary` (default: the shipped
  model's, so the ids are those the DreamCell's language encoder reads); 0 pads the
  end, 1 is a word the vocabulary does not have;
- :attr:`TokenInstruction.vocabulary` is the word list, ``vocabulary[i]`` the word of
  id ``i``; :meth:`TokenInstruction.decode` turns ids back into words;
- ``info["instruction"]["text"]`` still holds the text (``info`` is privileged: for
  imitation and metrics only).

Everything else (``rgb``, ``depth``, ``joints``, actions, reward, episodes) is the
wrapped environment's, unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dreamplan._deps import require
from dreamplan.errors import DreamplanError
from dreamplan.language.vocab import MAX_TOKENS, PAD_ID, Vocabulary
from dreamplan.planner.model_dir import read_manifest_verified
from dreamplan.planner.planner import default_model_dir

gymnasium = require("gymnasium")

__all__ = ["TokenInstruction", "shipped_vocabulary", "make_token_env"]


def shipped_vocabulary() -> Vocabulary:
    """The shipped model's vocabulary (its manifest, verified; no onnxruntime needed)."""
    return Vocabulary(read_manifest_verified(default_model_dir())["vocabulary"])


class TokenInstruction(gymnasium.ObservationWrapper, gymnasium.utils.RecordConstructorArgs):
    """``env`` with ``observation["instruction"]`` as ``Box(0, len(vocabulary) - 1,
    (max_tokens,), int64)``: the instruction's word ids, padded with 0.

    ``vocabulary``: a :class:`~dreamplan.language.vocab.Vocabulary` or a word list
    (default :func:`shipped_vocabulary`); ``max_tokens``: ids per instruction (default
    48, what the planner reads). An instruction of more words is refused with a
    :class:`~dreamplan.errors.DreamplanError` at ``reset``.
    """

    def __init__(
        self, env: Any, vocabulary: Vocabulary | list[str] | None = None, max_tokens: int = MAX_TOKENS
    ) -> None:
        if not isinstance(max_tokens, int) or max_tokens < 1:
            raise DreamplanError(f"max_tokens must be a positive integer, got {max_tokens!r}")
        space = env.observation_space
        if not isinstance(space, gymnasium.spaces.Dict) or "instruction" not in space.spaces:
            raise DreamplanError(
                "TokenInstruction wraps an environment whose observation is a Dict with an "
                "'instruction', such as dreamplan/Tabletop-v0"
            )
        if vocabulary is None:
            vocabulary = shipped_vocabulary()
        vocab = vocabulary if isinstance(vocabulary, Vocabulary) else Vocabulary(list(vocabulary))
        gymnasium.utils.RecordConstructorArgs.__init__(self, vocabulary=list(vocab.words), max_tokens=max_tokens)
        gymnasium.ObservationWrapper.__init__(self, env)
        self.vocab = vocab
        self.max_tokens = max_tokens
        spaces = dict(space.spaces)
        spaces["instruction"] = gymnasium.spaces.Box(0, len(self.vocab) - 1, (max_tokens,), np.int64)
        self.observation_space = gymnasium.spaces.Dict(spaces)

    @property
    def vocabulary(self) -> list[str]:
        """The words by id: ``vocabulary[0]`` is ``"<pad>"``, ``vocabulary[1]`` ``"<unk>"``."""
        return list(self.vocab.words)

    def encode(self, text: str) -> np.ndarray:
        """The ids (max_tokens,) int64 of ``text``."""
        return self.vocab.encode(text, self.max_tokens)[0]

    def decode(self, ids: np.ndarray) -> list[str]:
        """The words of ``ids``, padding left out (unknown words as ``"<unk>"``)."""
        return [self.vocab.words[int(i)] for i in np.asarray(ids).ravel() if int(i) != PAD_ID]

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        return {**observation, "instruction": self.encode(observation["instruction"])}


def make_token_env(**kwargs: Any) -> TokenInstruction:
    """``gym.make("dreamplan/Tabletop-v0", **kwargs)`` wrapped in :class:`TokenInstruction`
    (keyword ``vocabulary`` and ``max_tokens`` go to the wrapper)."""
    wrapper = {k: kwargs.pop(k) for k in ("vocabulary", "max_tokens") if k in kwargs}
    import dreamplan.envs  # noqa: F401  (registers the id; lazy: dreamplan.envs imports this module)

    return TokenInstruction(gymnasium.make("dreamplan/Tabletop-v0", **kwargs), **wrapper)
