"""Blocks to leave as they are: "put green on red and leave yellow alone".

A person often says which blocks must not be touched beside what to do: "leave blue
where it is", "without moving green", "green and yellow stay put", "keep away from
the red block", "leave the rest alone", "nothing else". Read as placements, such a
block was a second block to move (the verdict asked which one). :func:`kept_still`
takes these phrases out of the text before it is parsed and names the blocks they
keep; :func:`dreamplan.language.understanding.understand` then refuses a reading that
would move one of them, or put a block on one, and leaves them out of a block the
instruction does not name ("put a block on red but leave yellow and blue alone").

Only the four block colours are read here; a phrase about anything else stays in the
text and the parser reads (or refuses) it as before.
"""

from __future__ import annotations

import re

from dreamplan.language.patterns import COLOUR_RE, NAME_RE, REL_RE

__all__ = ["kept_still", "KEPT_REST"]

KEPT_REST = "(the rest)"  #: what a phrase keeping every block not named ("leave the rest alone") keeps

_COL = COLOUR_RE
_NAME = NAME_RE
_NOT_PLACED = rf"(?!\s+{REL_RE}\b)"  #: "... without touching yellow and green on red": green is a pick
_LIST = (
    rf"(?:the\s+)?{_COL}{_NAME}{_NOT_PLACED}(?:\s*(?:,|\band\b|&|\bor\b)\s*(?:the\s+)?{_COL}{_NAME}"
    rf"{_NOT_PLACED})*"
)
#: words that may lead such a phrase (each matched in one way only: no nested repeats, no slow backtracking)
_LEAD_WORDS = r"(?:and|but|please|just|also|while)"
_LEAD = rf"(?:[\s,;]*\b{_LEAD_WORDS}\b)*[\s,;]*"
#: where a list of blocks that stay can begin: not inside a placement ("put red on blue, green stays")
_START = r"(?:^|(?<=[,;.:!?])|(?<=\band\b)|(?<=\bbut\b))\s*"
_STILL = (
    r"(?:alone|be|untouched|undisturbed|still|in\s+place|in\s+its\s+place|put|as\s+is|"
    r"as\s+(?:it|they)\s+(?:is|are)|where\s+(?:it|they)\s+(?:is|are))"
)
_PHRASES = [
    rf"{_LEAD}\b(?:leave|keep|leaving|keeping)\s+(?P<c>{_LIST})\s+{_STILL}\b",
    rf"{_LEAD}\b(?:without|not)\s+(?:moving|touching|disturbing|bumping)\s+(?P<c>{_LIST})",
    rf"{_START}(?P<c>{_LIST})\s+(?:stays?|remains?|should\s+stay|must\s+stay)\s+{_STILL}\b",
    rf"{_START}(?P<c>{_LIST})\s+(?:must|should|shall|may)\s*(?:not|n't)\s+(?:move|be\s+moved|be\s+touched)\b",
    rf"{_LEAD}\b(?:stay|keep)\s+(?:well\s+)?(?:away|clear)\s+(?:from|of)\s+(?P<c>{_LIST})",
]
_REST = [
    rf"{_LEAD}\b(?:leave|keep)\s+(?:the\s+rest|everything\s+else|the\s+others|the\s+other\s+(?:blocks|cubes|ones))"
    rf"(?:\s+{_STILL})?\b",
    rf"{_LEAD}\b(?:without|not)\s+(?:moving|touching|disturbing)\s+(?:any(?:thing|\s+other\s+(?:blocks?|cubes?))|"
    r"the\s+(?:rest|others|other\s+(?:blocks|cubes|ones)))\b",
    rf"{_LEAD}\b(?:and\s+)?(?:don'?t|do\s+not)\s+(?:move|touch)\s+anything\s+else\b",
    rf"{_LEAD}\bnothing\s+else\b",
]
#: a phrase under a negation is not one that keeps a block ("don't leave red alone")
_NEGATED = re.compile(r"\b(?:don't|dont|do\s+not|never|not)\s+(?:\w+\s+){0,1}?(?:leave|keep|let)\b", re.IGNORECASE)


def kept_still(text: str) -> tuple[str, tuple[str, ...], tuple[str, ...]]:
    """``text`` without its phrases that keep blocks as they are, the colours they keep
    (in the order said; :data:`KEPT_REST` for "the rest") and the phrases as said; the
    text unchanged and ``()``, ``()`` when it has none."""
    original = text
    kept: list[str] = []
    said: list[str] = []
    for pattern in _PHRASES + _REST:
        for m in list(re.finditer(pattern, text, re.IGNORECASE)):
            colours = re.findall(_COL, m.group("c"), re.IGNORECASE) if "c" in m.groupdict() else [KEPT_REST]
            kept += [c.lower() for c in colours]
            said.append(re.sub(rf"^(?:{_LEAD_WORDS}\s+)+", "", m.group(0).strip(" ,;"), flags=re.IGNORECASE))
        text = re.sub(pattern, " ", text, flags=re.IGNORECASE)
    text = re.sub(r"\s+", " ", text).strip(" ,;")
    if not said or not re.search(_COL, text, re.IGNORECASE):  # nothing left to do: read as said
        return original, (), ()
    pronoun = re.search(r"\b(?:it|them|that\s+one|this\s+one)\b", text, re.IGNORECASE)
    if _NEGATED.search(original) or (pronoun and not re.search(_COL, text[: pronoun.start()], re.IGNORECASE)):
        return original, (), ()  # "don't leave red alone, put it on blue"; "leave green alone, put it on blue"
    return text, tuple(dict.fromkeys(kept)), tuple(said)
