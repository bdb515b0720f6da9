"""Self-repairs: an instruction that corrects itself as it goes, read as corrected.

People correct themselves mid-sentence, in speech above all: "put green, I mean red,
on blue", "put red on yellow, oops I meant blue", "red on green wait no red on blue",
"put red on blue. correction: yellow on blue". :func:`self_repaired` rewrites such a
text into what the person ended up saying ("put red on blue", "red on blue", "yellow
on blue") before the parser reads it, and names each repair so the verdict can say
how it was read.

Only repairs that are marked are read, and only with the four block colours:

- a **cue** says a repair: "I mean(t)", "sorry", "(or) rather" (not "rather than"),
  "actually", "oops", "whoops", "correction", "hang on", "hold on", "make that / it", "scratch that", "wait", "nope", "my bad",
  "my mistake", "typo"; a bare "no" counts before the place said again ("on yellow no on
  blue") or "the" ("the red no the green one"), else only with punctuation before it
  and after it, or with a comma or dash after the colour it brings ("red, no, green",
  "red, no green, on blue"; not "on blue, no green", which may forbid green);
  whatever the cue, a colour alone at the end after a whole placement is no repair
  ("put red on blue. No / Actually / Sorry, green.": green instead of red, or of
  blue?); "on yellow, I mean on blue" says which;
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
from collections.abc import Callable

from dreamplan.language.patterns import COLOUR_RE, NAME_RE, REL_RE

__all__ = ["self_repaired", "unread_repair"]

_COLOUR = COLOUR_RE
_NOUN = NAME_RE
#: what separates the parts of a repair: punctuation with spaces around, or spaces
_PUNCT = r"[,;:()!?.\-\u2013\u2014]"
_SEP = rf"\s*{_PUNCT}[\s,;:()!?.\-\u2013\u2014]*|\s+"  # no nested repeats: no slow backtracking on any text
_HESITATION = r"(?:hmm+|er+m?|uh+|um+|oh|ah)"
_STRONG = (
    r"(?:i\s+mean(?:t)?(?:\s+to\s+say)?|sorry|or\s+rather|rather(?!\s+than)|actually|oops|whoops|correction|"
    r"hang\s+on|hold\s+on|"
    r"make\s+(?:that|it)|scratch\s+that|wait|nope|my\s+bad|my\s+mistake|typo)"
)
_UNIT = rf"(?:{_STRONG}|no|{_HESITATION})"
_CUE = rf"{_UNIT}(?:(?:{_SEP}){_UNIT})*"
_REL = REL_RE
#: a colour repaired: "<colour> [block] <sep> <cue> <sep> [on] [the] <colour>"
_COLOUR_REPAIR = re.compile(
    rf"\b(?P<a>{_COLOUR}){_NOUN}(?P<s1>{_SEP})(?P<cue>{_CUE})(?P<s2>{_SEP})(?P<rel>{_REL}\s+)?(?P<the>the\s+)?"
    rf"(?P<b>{_COLOUR})\b",
    re.IGNORECASE,
)
#: a cue with what separates it on both sides, anywhere
_CUE_AT = re.compile(rf"(?P<s1>{_SEP})(?P<cue>{_CUE})(?P<s2>{_SEP})", re.IGNORECASE)
#: a whole placement (no punctuation inside): "<colour> ... on ... <colour>"
_PLACEMENT = re.compile(rf"\b{_COLOUR}\b[\w\s']*?\b{_REL}\b[\w\s']*?\b{_COLOUR}\b", re.IGNORECASE)
_PLACEMENT_FIRST = re.compile(
    rf"^(?:(?:put|place|stack|set|move|do|make\s+it)\s+)?(?:the\s+)?{_COLOUR}\b[\w\s']*?\b{_REL}\b[\w\s']*?"
    rf"\b{_COLOUR}\b",
    re.IGNORECASE,
)
#: what may stand between a placement and the cue that repairs it: punctuation and hesitations only
#: ("put red on blue, then, sorry, ...", "..., after that, oops, ...": a next step, not a repair)
_BETWEEN = re.compile(rf"{_NOUN}(?:\s|{_PUNCT}|\b{_HESITATION}\b)*", re.IGNORECASE)
#: words that add to what was said or order it, rather than replace it ("put green on red too")
_ADDING = re.compile(
    r"\b(?:too|also|as\s+well|first|then|again|next|afterwards|later|before|after|another|"
    r"additionally|plus)\b",
    re.IGNORECASE,
)
#: after a colour brought by a cue: a clause of its own ("actually green is fine where it is"), not a repair
_CLAUSE_AFTER = re.compile(
    r"\s+(?:is|are|was|were|stays?|remains?|should|must|can|could|will|would|looks?|seems?|"
    r"'s|isn't|doesn't|goes)\b",
    re.IGNORECASE,
)
_MAX_REPAIRS = 3
Request = Callable[[str], bool]


def _units(cue: str) -> list[str]:
    return [u.lower() for u in re.findall(_UNIT, cue, re.IGNORECASE)]


def _adds(words: str) -> bool:
    """The first clause of ``words`` (up to punctuation) adds to what was said or orders it."""
    return bool(_ADDING.search(re.split(r"[,;.!?]", words, maxsplit=1)[0]))


def _punctuated(sep: str) -> bool:
    return bool(sep.strip())


def _marked(m: "re.Match[str]", after: str) -> bool:
    """The cue of match ``m`` says a repair: a strong cue, or a bare "no" before the
    place said again or "the" ("on yellow no on blue", "the red no the green one"), or
    with punctuation before it and after it (or after the colour it brings: ``after``,
    the text after the match)."""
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


def _placement_repair(text: str, is_request: Request) -> tuple[str, str] | None:
    """``text`` with a placement repaired ("put red on blue, I mean green on blue" ->
    "green on blue"), and the text before; or None. The words before the cue must be
    a request of that one placement and nothing else (``is_request``: not "should I
    put red on blue", "never put red on blue", "I hate red on blue"); the words after
    it one placement that adds nothing ("..., actually, put green on red too")."""
    for m in _CUE_AT.finditer(text):
        left, right = text[: m.start()], text[m.end() :]
        if not _marked(m, right):
            continue
        placed = list(_PLACEMENT.finditer(left))
        if len(placed) != 1 or not _BETWEEN.fullmatch(left[placed[0].end() :]):
            continue
        if _PLACEMENT_FIRST.match(right) and not _adds(right) and is_request(left):
            return right, text
    return None


def _colour_repair(text: str) -> tuple[str, str] | None:
    """``text`` with a colour repaired ("put green, I mean red, on blue" -> "put red, on
    blue"; "on yellow, sorry, on blue" -> "on blue"), and the words of the repair; or None."""
    for m in _COLOUR_REPAIR.finditer(text):
        after = text[m.end() :]
        if not _marked(m, after):
            continue
        if (
            not m.group("rel")
            and re.fullmatch(rf"{_NOUN}[\s.!?]*", after, re.IGNORECASE)
            and _PLACEMENT.search(text[: m.start("s1")])
        ):
            continue  # "put red on blue. No, green.", "... Actually, green.": green instead of red, or of blue?
        a_is_place = re.search(rf"\b{_REL}\s+(?:the\s+)?$", text[: m.start()], re.IGNORECASE)
        if re.match(rf"{_NOUN}\s+{_REL}\b", after, re.IGNORECASE) and a_is_place:
            continue  # "..., then green on red, sorry, yellow on green": a place, then a whole placement
        if m.group("rel") and not a_is_place:
            continue  # "put red, sorry, on blue": the place follows the pick, nothing is repaired
        if _CLAUSE_AFTER.match(after) or _adds(after):
            continue  # "put red on blue, actually green is fine where it is"; "..., sorry, green as well"
        said = text[m.start() : m.end()]
        return text[: m.start()] + (m.group("the") or "") + m.group("b") + after, said
    return None


def self_repaired(text: str, is_request: Request = lambda _: True) -> tuple[str, tuple[str, ...]]:
    """``text`` with its marked self-repairs applied (see the module docstring), and
    how each repair was read (``"read 'green, I mean red' as 'red'"``); the text unchanged and
    ``()`` when it has none. ``is_request(words)``: the words before a cue are a plain
    request of one placement (the parser's verdict; a question, a condition, a story
    or a prohibition before the cue is no placement to repair)."""
    notes: list[str] = []
    for _ in range(_MAX_REPAIRS):
        got = _placement_repair(text, is_request)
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


#: a cue after a whole placement followed by more words: a repair or an addition not read above
_TAKE_BACK = r"(?:never\s+mind|nevermind|forget\s+(?:it|that)|cancel\s+that|scratch\s+that)"
_CUE_AFTER_PLACEMENT = re.compile(
    rf"(?P<pair>{_PLACEMENT.pattern})(?P<sep>{_SEP})(?P<lead>(?:(?:no|nope|then|and|but|next|after\s+that|"
    rf"step\s+\w+|[1-4][.)])(?:{_SEP}))*)"
    rf"(?P<cue>(?:{_STRONG}|{_TAKE_BACK})(?:(?:{_SEP}){_UNIT})*)(?P<rest>.*)$",
    re.IGNORECASE | re.DOTALL,
)
#: a cue led or followed by these adds a step rather than replacing one ("..., then sorry, green on red")
_ADDS_LEAD = re.compile(r"\b(?:then|and|next|after|also|plus|step)\b|[1-4][.)]", re.IGNORECASE)
_DOES = re.compile(rf"\b(?:{_COLOUR}|put|place|stack|move|set|leave|do|it|there|nothing)\b", re.IGNORECASE)


def unread_repair(text: str) -> tuple[str, tuple[str, str], bool] | None:
    """A correction :func:`self_repaired` did not read, or None: a cue after a whole
    placement followed by more that names a block or says to do something ("put red on
    blue, sorry, I forgot, green on red too", "..., no I mean put green there", "...
    never mind put green on red"). Returns the words from the cue on, the placement
    before it (pick, place) and whether the words after it add or order ("too",
    "first"). The parser decides with these: an addition after a cue, or the
    placement before a cue still in its reading, is refused (what is taken back or
    added is not clear); "put red on blue, wait, put it on green instead", read as red
    on green, runs. A cue with nothing after it ("put red on blue, sorry") is
    politeness, not a correction."""
    m = _CUE_AFTER_PLACEMENT.search(text)
    if m is None or not _DOES.search(m.group("rest")):
        return None
    colours = [c.lower() for c in re.findall(_COLOUR, m.group("pair"), re.IGNORECASE)]
    pick, place = colours[0], colours[-1]
    adds = bool(
        _ADDING.search(m.group("rest"))
        or _ADDS_LEAD.search(m.group("lead"))
        or re.match(r"\W*(?:and|then|next|also|plus)\b", m.group("rest"), re.IGNORECASE)
    )
    return (m.group("lead") + m.group("cue") + m.group("rest")).strip(), (pick, place), adds
