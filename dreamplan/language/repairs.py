"""Self-repairs: an instruction that corrects itself as it goes, read as corrected.

People correct themselves mid-sentence, in speech above all: "put green, I mean red,
on blue", "put red on yellow, oops I meant blue", "red on green wait no red on blue",
"put red on blue. correction: yellow on blue". :func:`self_repaired` rewrites such a
text into what the person ended up saying ("put red on blue", "red on blue", "yellow
on blue") before the parser reads it, and names each repair so the verdict can say
how it was read.

Only repairs that are marked are read, and only with the four block colours:

- a **cue** says a repair: "I mean(t)", "sorry", "(or) rather", "actually", "oops",
  "whoops", "correction", "make that / it", "scratch that", "wait", "nope", "my bad",
  "my mistake", "typo"; a bare "no" counts before the place said again ("on yellow no on
  blue") or "the" ("the red no the green one"), else only with punctuation before it
  and after it, or with a comma or dash after the colour it brings ("red, no, green",
  "red, no green, on blue"; not "on blue, no green", which may forbid green,
  nor "put red on blue. No, green.", where green may replace either);
  hesitations ("um", "err", "hmm") may stand beside a cue but are none
  themselves ("put red on blue, er, green" stays a question of two blocks);
- a **placement repaired**: the cue stands between two whole placements, the one
  before it the only one said so far ("put red on blue, I mean green on blue"): the
  later one stays;
- a **colour repaired**: the cue stands between two colours ("green, I mean red",
  "on yellow, sorry, on blue"): the later one stays in the earlier one's place.

What is not marked this way, or says more ("put green on red, sorry I mixed them up,
red on green"), is left as it is; the parser then refuses a colour taken back that
its reading would still use (:func:`dreamplan.language.guards.corrections_said`).
"""

from __future__ import annotations

import re

__all__ = ["self_repaired"]

_COLOUR = r"(?:red|green|yellow|blue)"
_NOUN = r"(?:\s+(?:block|cube|one|box|brick|piece))?"
#: what separates the parts of a repair: punctuation with spaces around, or spaces
_SEP = r"(?:\s*(?:[,;:()!?]|\.{1,3}|-{1,2}|\u2013|\u2014)\s*)+|\s+"
_HESITATION = r"(?:hmm+|er+m?|uh+|um+|oh|ah)"
_STRONG = (r"(?:i\s+mean(?:t)?(?:\s+to\s+say)?|sorry|or\s+rather|rather|actually|oops|whoops|correction|"
           r"make\s+(?:that|it)|scratch\s+that|wait|nope|my\s+bad|my\s+mistake|typo)")
_UNIT = rf"(?:{_STRONG}|no|{_HESITATION})"
_CUE = rf"{_UNIT}(?:(?:{_SEP}){_UNIT})*"
_REL = r"(?:on\s+top\s+of|onto|on|atop|upon)"
#: a colour repaired: "<colour> [block] <sep> <cue> <sep> [on] [the] <colour>"
_COLOUR_REPAIR = re.compile(
    rf"\b(?P<a>{_COLOUR}){_NOUN}(?P<s1>{_SEP})(?P<cue>{_CUE})(?P<s2>{_SEP})(?P<rel>{_REL}\s+)?(?P<the>the\s+)?"
    rf"(?P<b>{_COLOUR})\b", re.IGNORECASE)
#: a cue with what separates it on both sides, anywhere
_CUE_AT = re.compile(rf"(?P<s1>{_SEP})(?P<cue>{_CUE})(?P<s2>{_SEP})", re.IGNORECASE)
#: a whole placement (no punctuation inside): "<colour> ... on ... <colour>"
_PLACEMENT = re.compile(rf"\b{_COLOUR}\b[\w\s']*?\b{_REL}\b[\w\s']*?\b{_COLOUR}\b", re.IGNORECASE)
_PLACEMENT_FIRST = re.compile(
    rf"^(?:(?:put|place|stack|set|move|do|make\s+it)\s+)?(?:the\s+)?{_COLOUR}\b[\w\s']*?\b{_REL}\b[\w\s']*?"
    rf"\b{_COLOUR}\b", re.IGNORECASE)
#: the words before a cue that make what follows the next step, not a repair ("..., then, sorry, ...")
_SEQUENCE_END = re.compile(r"\b(?:then|and|next|after|afterwards|also|first|second)\W*$", re.IGNORECASE)
_MAX_REPAIRS = 3


def _units(cue: str) -> list[str]:
    return [u.lower() for u in re.findall(_UNIT, cue, re.IGNORECASE)]


def _punctuated(sep: str) -> bool:
    return bool(sep.strip())


def _marked(m: "re.Match[str]", after: str) -> bool:
    """The cue of match ``m`` says a repair: a strong cue, or a bare "no" with
    punctuation before it and after it (or after the colour it brings: ``after``)."""
    units = _units(m.group("cue"))
    if any(re.fullmatch(_STRONG, u) for u in units):
        return True
    if "no" not in units:
        return False
    if m.groupdict().get("rel") or m.groupdict().get("the") or re.match(r"the\s", after, re.IGNORECASE):
        return True  # "on yellow no on blue": the place said again; "the red no the green one"
    if not _punctuated(m.group("s1")):
        return False
    return _punctuated(m.group("s2")) or bool(re.match(r"\s*(?:[,;)]|-|\u2013|\u2014)", after))


def _placement_repair(text: str) -> tuple[str, str] | None:
    """``text`` with a placement repaired ("put red on blue, I mean green on blue" ->
    "green on blue"), and the text before; or None."""
    for m in _CUE_AT.finditer(text):
        left, right = text[:m.start()], text[m.end():]
        if not _marked(m, right) or _SEQUENCE_END.search(left):
            continue
        if len(_PLACEMENT.findall(left)) == 1 and _PLACEMENT_FIRST.match(right):
            return right, text
    return None


def _colour_repair(text: str) -> tuple[str, str] | None:
    """``text`` with a colour repaired ("put green, I mean red, on blue" -> "put red, on
    blue"; "on yellow, sorry, on blue" -> "on blue"), and the words of the repair; or None."""
    for m in _COLOUR_REPAIR.finditer(text):
        after = text[m.end():]
        if not _marked(m, after):
            continue
        strong = any(re.fullmatch(_STRONG, u) for u in _units(m.group("cue")))
        if not strong and not m.group("rel") and re.fullmatch(rf"{_NOUN}[\s.!?]*", after, re.IGNORECASE) and \
                _PLACEMENT.search(text[:m.start("s1")]):
            continue  # "put red on blue. No, green.": green instead of red, or of blue?
        if re.match(rf"{_NOUN}\s+{_REL}\b", after, re.IGNORECASE) and re.search(
                rf"\b{_REL}\s+(?:the\s+)?$", text[:m.start()], re.IGNORECASE):
            continue  # "..., then green on red, sorry, yellow on green": a place, then a whole placement
        said = text[m.start():m.end()]
        return text[:m.start()] + (m.group("the") or "") + m.group("b") + after, said
    return None


def self_repaired(text: str) -> tuple[str, tuple[str, ...]]:
    """``text`` with its marked self-repairs applied (see the module docstring), and
    how each repair was read (``"read 'green, I mean red' as 'red'"``); the text unchanged and
    ``()`` when it has none."""
    notes: list[str] = []
    for _ in range(_MAX_REPAIRS):
        got = _placement_repair(text)
        kind = "placement"
        if got is None:
            got, kind = _colour_repair(text), "colour"
        if got is None:
            break
        new, said = got
        if kind == "placement":
            notes.append(f"read {said.strip()!r} as {new.strip()!r}")
        else:
            notes.append(f"read {said.strip()!r} as {re.findall(_COLOUR, said, re.IGNORECASE)[-1].lower()!r}")
        text = new
    return text, tuple(notes)
