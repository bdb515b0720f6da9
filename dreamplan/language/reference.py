"""How a sentence names the block of one role (:class:`Reference`), and the sentence the
model reads reliably for a reading (:func:`canonical_instruction`, :func:`canonical_sequence`)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Reference", "canonical_instruction", "canonical_sequence"]


@dataclass(frozen=True)
class Reference:
    """How the instruction names the block of one role.

    ``colour_words``: colour words as said (after typo correction; "crimson", "red");
    ``properties``: words that pick a block by where it is or its warmth ("leftmost",
    "warm", "other"); ``unspecified``: no colour or property ("the block", "a cube");
    ``same_as_pick``: the place role is the pick ("itself"); ``exclude``: colour words
    the instruction rules out for this role; ``text``: as typed; ``previous``: in a
    placement after the first, the block the placement just before moved ("put green on
    it", "that one", the next storey of a tower)."""

    colour_words: tuple[str, ...] = ()
    properties: tuple[str, ...] = ()
    unspecified: bool = False
    same_as_pick: bool = False
    exclude: tuple[str, ...] = ()
    text: str = ""
    previous: bool = False

    @property
    def explicit(self) -> bool:
        """Named by exactly one colour word and nothing else that could change the block."""
        return len(self.colour_words) == 1 and not self.properties and not self.unspecified

    def as_dict(self) -> dict:
        return {
            "text": self.text,
            "colour_words": list(self.colour_words),
            "properties": list(self.properties),
            "unspecified": self.unspecified,
            "same_as_pick": self.same_as_pick,
            "exclude": list(self.exclude),
            "previous": self.previous,
        }


def canonical_instruction(pick: str, place: str) -> str:
    """The templated sentence for a reading, which the model reads reliably."""
    return f"put the {pick} block on the {place} block"


def canonical_sequence(placements: tuple[tuple[str, str], ...] | list[tuple[str, str]]) -> str:
    """The templated sentence for a reading of one or more placements ((pick, place)
    pairs, in order): the placements' :func:`canonical_instruction` joined by ", then"
    ("put the red block on the blue block, then put the green block on the red
    block"); for one placement exactly :func:`canonical_instruction`."""
    if not placements:
        raise ValueError("a reading has at least one placement")
    return ", then ".join(canonical_instruction(p, q) for p, q in placements)
