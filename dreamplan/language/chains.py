"""Placements said one after another the way people dictate them.

"red on blue green on red yellow on green" (speech without punctuation), "step one
red on blue step two green on red", "1. red on blue 2. green on red", "put red on blue
also put green on yellow", "start with red on blue, then do green on yellow", "put red
on blue and after put green on red" (after as "afterwards"): each says its placements
in the order to do them, but the sequence parser found no joint between them and the
instruction was refused ("asks for more than one stacking"), or, for "and after
put", read as the reverse order. :func:`joined` rewrites these joints into the ones
the parser reads (", then", "and then", "1)"), before the instruction is parsed.
Nothing else is changed, and a text without such a joint is returned as it is; two
placements with nothing between them are not joined in a sentence with a negation
("don't put red on blue green on yellow": neither, or only the first?).
"""

from __future__ import annotations

import re

from dreamplan.language.patterns import COLOUR_RE, NAME_RE, REL_RE

__all__ = ["joined"]

_COL = COLOUR_RE
_NAME = NAME_RE
_REL = REL_RE
_STACK_VERB = r"(?:put|place|stack|set|move)"
_VERB = rf"(?:{_STACK_VERB}|then)"
#: a whole placement with nothing between its words but words ("the red block on top of the blue one")
_PAIR = rf"(?:the\s+)?{_COL}{_NAME}\s+{_REL}\s+(?:the\s+)?{_COL}{_NAME}"
_NUMBERS = r"(?:one|two|three|four|first|second|third|fourth|[1-4])"

#: (pattern, replacement, kept when the text orders by "last"): each joint rewritten
_REWRITES: tuple[tuple[str, str, bool], ...] = (
    # "and after put green on red", "and after green on red": after as "afterwards", not "after <clause>"
    (rf"\band\s+after\s+(?={_VERB}\b|(?:the\s+)?{_COL}{_NAME}\s+{_REL}\b)", "and then ", True),
    # "also", "as well as", "and also" between two placements: "and"
    (rf"(?<=[a-z])\s*,?\s+(?:and\s+also|as\s+well\s+as|also)\s+(?=(?:{_VERB}\s+)?{_PAIR})", " and ", True),
    # "start with red on blue", "do red on blue first": the request itself ("do green on yellow last, red on
    # blue first" keeps its "do": the order is the words', not the text's, and the guards refuse it)
    (
        rf"^\s*(?:(?:ok|okay|so|please)\W+)*(?:start|begin)\s+(?:with|by)\s+(?=(?:{_VERB}\s+)?(?:the\s+)?{_COL})",
        "",
        True,
    ),
    (rf"(?:^\s*|(?<=\bthen\s))do\s+(?=(?:the\s+)?{_COL}{_NAME}\s+{_REL}\b)", "", False),
)
_LAST = re.compile(r"\b(?:last|lastly|finally)\b", re.IGNORECASE)
#: numbered steps: "1. red on blue 2. green on red" (as "1) ... 2) ..."), "step one ... step two ..." (as
#: "..., then ..."); only numbered 1, 2, 3, ... in the order said ("step two ... step one ..." is left as said)
_NUMBERED = (
    rf"(?:(?<=^)|(?<=\s))([1-4])\.\s+(?=(?:{_VERB}\s+)?(?:the\s+)?{_COL})",
    rf"\bstep\s+({_NUMBERS})\b\s*[:,.-]?\s*",
)
_ORDINAL = {
    "one": 1,
    "two": 2,
    "three": 3,
    "four": 4,
    "first": 1,
    "second": 2,
    "third": 3,
    "fourth": 4,
    "1": 1,
    "2": 2,
    "3": 3,
    "4": 4,
}
_NEGATION = re.compile(r"\b(?:not|never|no|nor|neither|don'?t|dont|without|avoid|nothing)\b", re.IGNORECASE)
#: two placements with nothing between them: "red on blue green on red"
_BARE = re.compile(rf"({_PAIR})\s+(?=(?:{_STACK_VERB}\s+)?{_PAIR})", re.IGNORECASE)


def joined(text: str) -> str:
    """``text`` with the joints between its placements written as the parser reads them
    (see the module docstring); unchanged when it has none."""
    out = text
    ordered_last = bool(_LAST.search(out))
    for pattern, repl, with_last in _REWRITES:
        if with_last or not ordered_last:
            out = re.sub(pattern, repl, out, flags=re.IGNORECASE)
    for k, pattern in enumerate(_NUMBERED):
        numbers = [_ORDINAL[n.lower()] for n in re.findall(pattern, out, re.IGNORECASE)]
        if numbers and numbers == list(range(1, len(numbers) + 1)):
            seen = iter(range(len(numbers)))
            out = re.sub(
                pattern,
                lambda m: f"{m.group(1)}) " if k == 0 else (", then " if next(seen) else ", "),
                out,
                flags=re.IGNORECASE,
            )
    if not _NEGATION.search(out):  # "don't put red on blue green on yellow": neither, or only the first?
        out = _BARE.sub(r"\1, then ", out)
    out = re.sub(r"^\s*,\s*", "", re.sub(r"\s*,\s*,", ",", out))
    return out if out.strip() else text
