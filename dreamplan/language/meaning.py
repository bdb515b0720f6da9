"""What a sentence means: the one contract between the language front end and the verdict.

:func:`read` is the front door. The sentence is tokenized once
(:func:`dreamplan.language.tokens.tokenize`: lexicon classes, spelling corrected towards
the lexicon), then, in this order:

1. **speech act**: a word of the lexicon's ``acts`` ("imagine", "wise", "yesterday",
   "sits", "I think", "if", "on second thought", "otherwise"), an auxiliary before a
   block ("should red go on blue?") or "be" after one ("red is on blue") makes it a
   hypothetical, a question, a report of the past, a statement of how blocks stand, an
   opinion, a condition, a take-back or a fallback: refused (:class:`Refusal`),
   whatever else it says;
2. **grammar** (:mod:`dreamplan.language.grammar`): the whole sentence read as one
   request gives the placements in order and the blocks to keep;
3. **not read**: a sentence the grammar does not read whole is refused, with the reason
   its words give (a word the lexicon does not know, a place beside a block, a negation
   or a self-repair the grammar could not place, no block named, or else words the
   grammar does not put together: :func:`_unread`);
4. **consistency**: a tower or chain that names a block twice (it would loop), more
   placements than the planner does, and a block to keep that a placement moves or
   uses, are refused.

A :class:`Meaning` is frozen; the verdict (:mod:`dreamplan.planner.verdict`) reads it
alone. Each refusal is a :class:`Refusal` with one message template, filled with the
person's own words as typed."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from enum import Enum

from dreamplan.language.grammar import GrammarError, Reading, parse
from dreamplan.language.lexicon import lexicon
from dreamplan.language.tokens import Token, Tokens, tokenize
from dreamplan.language.reference import Reference, canonical_instruction, canonical_sequence
from dreamplan.tasks import COLOURS, MAX_PLACEMENTS

__all__ = ["SpeechAct", "Refusal", "Meaning", "read", "Reference", "canonical_instruction", "canonical_sequence"]


class SpeechAct(Enum):
    """What the sentence does: asks for placements, or something the robot must not act on."""

    REQUEST = "request"
    HYPOTHETICAL = "hypothetical"
    QUESTION = "question"
    REPORT = "report"
    STATEMENT = "statement"
    OPINION = "opinion"
    CONDITION = "condition"
    TAKE_BACK = "take back"
    FALLBACK = "fallback"
    CHIT_CHAT = "chit-chat"


class Refusal(Enum):
    """Why a sentence is not acted on: (verdict kind, message template). ``{said}``:
    the person's words, as typed; ``{colour}``: a block's colour."""

    HYPOTHETICAL = (
        "unsupported",
        "'{said}' supposes a placement rather than asking for one; nothing will move; "
        "say what to do, for example 'put red on blue'",
    )
    QUESTION = (
        "unsupported",
        "'{said}' makes it a question, not a request: the planner answers no questions and does not act on "
        "one; nothing will move; if a placement should be done, say so, for example 'put red on blue'",
    )
    REPORT = (
        "unsupported",
        "'{said}' tells what was done, not what to do; nothing will move; say what to do, "
        "for example 'put red on blue'",
    )
    STATEMENT = (
        "unsupported",
        "'{said}' tells how the blocks stand, not what to do; nothing will move; say what "
        "to do, for example 'put red on blue'",
    )
    OPINION = (
        "unsupported",
        "'{said}' says what someone thinks, not what to do; nothing will move; if it should be "
        "done, say so, for example 'put red on blue'",
    )
    TAKEN_BACK = (
        "unsupported",
        "'{said}' takes back what was asked; nothing will move; say again only what to do, "
        "for example 'put red on blue'",
    )
    CONDITION = (
        "unsupported",
        "'{said}' makes what to do depend on a condition, which the planner does not check; "
        "nothing will move; say only what to do, for example 'put red on blue'",
    )
    FALLBACK = (
        "unsupported",
        "'{said}' says what to do if something fails; the planner carries out one plan "
        "and cannot choose between plans; nothing will move; say one plan",
    )
    KEPT_MOVED = (
        "unsupported",
        "'{said}' keeps the {colour} block where it is, yet a placement moves it or "
        "puts a block on it; nothing will move; say which it should be",
    )
    TOO_MANY = (
        "unsupported",
        "'{said}' asks for {count} placements; the planner does at most {most} in one "
        "instruction (a tower of all four blocks); say the first {most} and the rest "
        "afterwards",
    )
    CYCLE = ("impossible", "'{said}' puts the {colour} block under itself: no tower can be built that way")
    TOO_LONG = (
        "unsupported",
        "the instruction is {count} characters long; say it in at most {most_chars}, for example "
        "'put red on blue, then green on red'",
    )
    UNKNOWN = (
        "unknown",
        "'{said}' {means} nothing to the planner and could change what is meant; nothing will move; say it "
        "with the block colours (red, green, yellow, blue), for example 'put red on blue'",
    )
    PLACE = (
        "unsupported",
        "'{said}' asks for a place other than on top of another block; the planner only stacks one block "
        "on another; nothing will move; say which block goes on which, for example 'put red on blue'",
    )
    UNDER = (
        "unsupported",
        "'{said}' asks to put a block under another; the planner only puts the block it moves on top of "
        "another; nothing will move; {instead}",
    )
    STOREY_MISPLACED = (
        "unsupported",
        "'{said}' says where a storey of the tower stands, but the list of storeys puts it elsewhere, so "
        "which block goes where is not clear; nothing will move; list the storeys from the bottom with the "
        "top one last, for example 'build a tower: blue at the bottom, then red, then green on top'",
    )
    TOWER_ORDER = (
        "unsupported",
        "'{said}' lists a tower's blocks without saying which end is the bottom; nothing will move; say "
        "it, for example 'build a tower with blue at the bottom, then red, then green'",
    )
    NO_BETWEEN = (
        "unsupported",
        "'{said}': a 'no' between two placements can take back the first or rule out the second, and "
        "it is not clear which; nothing will move; to correct it say 'no,' with a comma ('put green on "
        "blue, no, blue on green'), to rule a placement out say 'but not' ('put green on blue but not "
        "blue on green')",
    )
    NOTHING_BEFORE = (
        "unsupported",
        "'{said}' puts a block on the block placed before ('on top', 'on it'), but no block is placed "
        "before it; nothing will move; name the block it goes on, for example 'put green on red'",
    )
    NEGATED = (
        "unsupported",
        "'{said}' says what not to do, and what to do instead is not clear; nothing will move; say only "
        "what to do, for example 'put red on blue'",
    )
    REPAIRED = (
        "unsupported",
        "'{said}' corrects what was said, but what it replaces is not clear; nothing will move; say the "
        "placements again, for example 'put red on blue'",
    )
    OTHER_ACTION = (
        "unsupported",
        "'{said}' asks for something other than putting one block on another, which is all the planner "
        "does; nothing will move",
    )
    ITSELF = ("impossible", "'{said}': a block cannot be stacked on itself; nothing will move")
    SIZE = (
        "impossible",
        "'{said}' picks a block by its size, weight or shape, but the blocks are all alike in that; nothing will "
        "move; name the block by its colour",
    )
    IN_STACK = (
        "unsupported",
        "'{said}' names a block by where it stands in a stack, and the planner does not read which block that "
        "is; nothing will move; name the block by its colour, for example 'put red on blue'",
    )
    CHOICE = (
        "unsupported",
        "'{said}' offers a choice; the planner carries out one plan and cannot choose; nothing will move; "
        "say one, for example 'put red on blue'",
    )
    CHIT_CHAT = (
        "unsupported",
        "'{said}' is not an instruction; nothing will move; say what to do, for example 'put red on blue'",
    )
    ONE_STOREY = (
        "unsupported",
        "'{said}' says where one block stands in a tower, but not which blocks stand on or under it; nothing "
        "will move; say the tower's blocks, for example 'build a tower with red at the bottom, then blue'",
    )
    NO_PLACEMENT = (
        "unsupported",
        "'{said}' does not ask to put one block on another; nothing will move; say which block goes on "
        "which, for example 'put red on blue'",
    )
    NOT_READ = (
        "unsupported",
        "'{said}' is not read as placements the planner can do; nothing will move; say which block goes "
        "on which, for example 'put red on blue, then green on red'",
    )

    @property
    def verdict_kind(self) -> str:
        return self.value[0]

    def message(self, said: str, colour: str = "", count: int = 0, instead: str = "") -> str:
        """The template filled: ``said`` (the person's words; for UNKNOWN the words joined
        "a', 'b' and 'c", ``count`` of them), ``colour``, ``count``, ``instead`` (UNDER:
        what to say instead)."""
        return self.value[1].format(
            said=said,
            colour=colour,
            count=count,
            most=MAX_PLACEMENTS,
            most_chars=MAX_CHARS,
            means="means" if count <= 1 else "mean",
            instead=instead,
        )


MAX_CHARS = 500  #: a longer instruction is refused: no request of up to three placements needs more

_ACTS = {
    "act:hypothetical": (SpeechAct.HYPOTHETICAL, Refusal.HYPOTHETICAL),
    "act:question": (SpeechAct.QUESTION, Refusal.QUESTION),
    "act:report": (SpeechAct.REPORT, Refusal.REPORT),
    "act:statement": (SpeechAct.STATEMENT, Refusal.STATEMENT),
    "act:opinion": (SpeechAct.OPINION, Refusal.OPINION),
    "act:condition": (SpeechAct.CONDITION, Refusal.CONDITION),
    "act:take_back": (SpeechAct.TAKE_BACK, Refusal.TAKEN_BACK),
    "act:fallback": (SpeechAct.FALLBACK, Refusal.FALLBACK),
    "act:chit_chat": (SpeechAct.CHIT_CHAT, Refusal.CHIT_CHAT),
}


@dataclass(frozen=True)
class Meaning:
    """The sentence understood.

    ``text``: as typed; ``act``: its :class:`SpeechAct`; ``placements``: (pick, place)
    :class:`Reference` pairs in the order to do them (empty when there are none);
    ``kept``: colours of blocks to leave where they are; ``refusal`` and ``reason``:
    why it is not acted on (None and "" for a request; ``reason`` may also say why a
    request is asked about); ``kind``: the verdict kind of a refusal ("unsupported",
    "unknown", "impossible"), or "stack" / "ambiguous"; ``both_orders``: two blocks
    named without saying which goes on which; ``model_readable``: the model can read the
    sentence as typed (its training wording, the four colours, nothing corrected);
    ``reader``: "acts" (refused for its speech act) or "grammar";
    ``corrections`` {said: read}; ``unknown_words``;
    ``notes``: how it was read where that is not said word for word."""

    text: str
    act: SpeechAct = SpeechAct.REQUEST
    placements: tuple[tuple[Reference, Reference], ...] = ()
    kept: tuple[str, ...] = ()
    refusal: Refusal | None = None
    reason: str = ""
    kind: str = "stack"
    both_orders: bool = False
    model_readable: bool = False
    reader: str = "grammar"
    corrections: dict[str, str] = field(default_factory=dict)
    unknown_words: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def pick(self) -> Reference | None:
        return self.placements[0][0] if self.placements else None

    @property
    def place(self) -> Reference | None:
        return self.placements[0][1] if self.placements else None

    @property
    def then(self) -> tuple[tuple[Reference, Reference], ...]:
        """The placements after the first."""
        return self.placements[1:]

    @property
    def refused(self) -> bool:
        return self.refusal is not None

    def as_dict(self) -> dict:
        return {
            "act": self.act.value,
            "reader": self.reader,
            "kind": self.kind,
            "refusal": None if self.refusal is None else self.refusal.name,
            "reason": self.reason,
            "placements_read": [{"pick": a.as_dict(), "place": b.as_dict()} for a, b in self.placements],
            "kept": list(self.kept),
            "both_orders": self.both_orders,
            "corrections": dict(self.corrections),
            "unknown_words": list(self.unknown_words),
            "notes": list(self.notes),
        }


_PREVIOUS = Reference(text="(the block placed before)", previous=True)


@dataclass(frozen=True)
class _Fill:
    """What a refusal's message says besides the person's words (:meth:`Refusal.message`)."""

    colour: str = ""
    count: int = 0
    instead: str = ""


def _refused(
    text: str,
    toks: Tokens,
    refusal: Refusal,
    said: str,
    fill: _Fill = _Fill(),
    act: SpeechAct = SpeechAct.REQUEST,
    **kw: object,
) -> Meaning:
    return Meaning(
        text,
        act,
        refusal=refusal,
        reason=_as_typed(refusal.message(said, fill.colour, fill.count, fill.instead), text),
        kind=refusal.verdict_kind,
        corrections=dict(toks.corrections),
        unknown_words=toks.unknown,
        **kw,
    )  # type: ignore[arg-type]


def _from_grammar(text: str, toks: Tokens, reading: Reading) -> Meaning:
    kept = tuple(k.colour for k in reading.kept if k.colour)

    def ref(s) -> Reference:
        if s.previous:
            return _PREVIOUS
        return Reference(
            colour_words=(s.colour,) if s.colour else (),
            properties=s.properties,
            unspecified=s.unspecified,
            exclude=() if s.colour else kept,  # "put a block on red but leave yellow alone": not yellow
            text=s.text,
        )

    pairs = tuple((ref(a), ref(b)) for a, b in reading.placements)
    colours = {s.colour for pair in reading.placements for s in pair if s.colour}
    readable = reading.plain and not toks.corrections and colours <= set(COLOURS)
    return Meaning(
        text,
        placements=pairs,
        kept=tuple(k.colour for k in reading.kept),
        model_readable=readable,
        reader="grammar",
        corrections=dict(toks.corrections),
        unknown_words=toks.unknown,
        notes=reading.notes,
    )


def _as_typed(reason: str, text: str) -> str:
    """``reason`` with each quoted fragment of the normalised text (the tokens' words)
    ("'make a three block tower red green'") put back as the person typed it ("'make a 3
    block tower: red, green'"): the words of the text, compared lower-cased, without
    punctuation, a count as its word."""
    spans = [
        (m.start(), m.end(), lexicon().numbers.get(m.group().lower(), m.group().lower()))
        for m in re.finditer(r"[\w']+", text)
    ]

    def typed(m: "re.Match[str]") -> str:
        want = re.findall(r"[\w']+", m.group(1).lower())
        if not want or m.group(1) in text:
            return m.group(0)
        for i in range(len(spans) - len(want) + 1):
            if [w for _, _, w in spans[i : i + len(want)]] == want:
                return "'" + text[spans[i][0] : spans[i + len(want) - 1][1]] + "'"
        return m.group(0)

    return re.sub(r"'([^']+)'", typed, reason)


def _two_named(text: str, toks: Tokens) -> Meaning | None:
    """Two blocks named by their colours and nothing else ("red green", "red, blue"): one
    goes on the other, but which on which is not said: both orders are readings (the
    verdict asks which), or None for any other sentence."""
    words = [t for t in toks.tokens if t.cls not in ("filler", "sep")]
    if len(words) != 2 or any(t.cls != "colour" for t in words) or words[0].value == words[1].value:
        return None
    a, b = (Reference(colour_words=(t.value,), text=t.said) for t in words)
    return Meaning(
        text,
        placements=((a, b),),
        kind="ambiguous",
        reason="two blocks are named without saying which goes on which",
        both_orders=True,
        model_readable=not toks.corrections and {a.colour_words[0], b.colour_words[0]} <= set(COLOURS),
        corrections=dict(toks.corrections),
        unknown_words=toks.unknown,
    )


def _unread(text: str, toks: Tokens, failed: GrammarError | None = None) -> Meaning:
    """Why a sentence the grammar does not read is not acted on, from what its words are:
    a word the lexicon does not know; a place beside a block or on the table; what the
    grammar found the words say (``failed.why``: a storey out of its place, "on top" with
    nothing placed before); a block put under another; a negation or a self-repair the
    grammar could not place; no block named at all; or else words the grammar does not put
    together."""
    words = [t for t in toks.tokens if t.cls != "filler"]
    classes = [t.cls for t in words]
    for cls, refusal in (
        ("action", Refusal.OTHER_ACTION),
        ("itself", Refusal.ITSELF),
        ("size", Refusal.SIZE),
        ("or", Refusal.CHOICE),
    ):
        if cls in classes:
            said = text.strip() if refusal is Refusal.CHOICE else words[classes.index(cls)].said
            return _refused(text, toks, refusal, said, reader="grammar")
    for k in range(1, len(classes) - 1):  # "the middle block of the tower", "the second cube of the stack"
        if classes[k - 1 : k + 1] == ["noun", "of"] and "tower" in classes[k + 1 : k + 3]:
            j = k - 1
            while j > 0 and classes[j - 1] not in ("put", "pick", "on", "det", "sep"):
                j -= 1
            end = k + 1 + classes[k + 1 : k + 3].index("tower")
            said = " ".join(w.said for w in words[j : end + 1])
            return _refused(text, toks, Refusal.IN_STACK, said, reader="grammar")
    if toks.unknown:
        unknown = list(toks.unknown)
        said = unknown[0] if len(unknown) == 1 else "', '".join(unknown[:-1]) + "' and '" + unknown[-1]
        return _refused(text, toks, Refusal.UNKNOWN, said, _Fill(count=len(unknown)), reader="grammar")
    if "location" in classes:
        return _refused(text, toks, Refusal.PLACE, words[classes.index("location")].said, reader="grammar")
    why = _WHY.get(failed.why) if failed is not None else None
    if why is not None and failed is not None:
        return _refused(text, toks, why, failed.said or text.strip(), reader="grammar")
    under = _under(words)
    if under is not None:
        return _refused(text, toks, Refusal.UNDER, under[0], _Fill(instead=under[1]), reader="grammar")
    if "neg" in classes:
        return _refused(text, toks, Refusal.NEGATED, text.strip(), reader="grammar")
    if "repair" in classes:
        return _refused(text, toks, Refusal.REPAIRED, text.strip(), reader="grammar")
    named = sum(  # blocks named: a colour, "it", or a block's name not after its colour
        c in ("colour", "thing", "prev")
        or (c in ("noun", "property") and (k == 0 or classes[k - 1] in ("det", "on", "put")))
        for k, c in enumerate(classes)
    )
    if named < 2 and any(c in _STOREY_MARKS for c in classes):  # "red at the base": a storey of no tower
        return _refused(text, toks, Refusal.ONE_STOREY, text.strip(), reader="grammar")
    if named < 2:
        return _refused(text, toks, Refusal.NO_PLACEMENT, text.strip(), reader="grammar")
    return _refused(text, toks, Refusal.NOT_READ, text.strip(), reader="grammar")


#: what the grammar found the words say (GrammarError.why), as the refusal that says so
_WHY = {
    "storey_misplaced": Refusal.STOREY_MISPLACED,
    "no_direction": Refusal.TOWER_ORDER,
    "nothing_before": Refusal.NOTHING_BEFORE,
    "no_between": Refusal.NO_BETWEEN,
}


def _under(words: list[Token]) -> tuple[str, str] | None:
    """A block put under another ("put blue under red", "set the green cube beneath the
    yellow one"): the words that say it and what to say instead (the block said second
    put on the one said first, when both are named by their colours: that moves the
    other block), or None when no block is named right after an UNDER word."""
    for k, t in enumerate(words):
        if t.cls != "under" or k + 1 >= len(words) or words[k + 1].cls not in _REF_START + ("noun",):
            continue
        below = next((w for w in reversed(words[:k]) if w.cls in ("colour", "thing")), None)
        above = next((w for w in words[k + 1 :] if w.cls in ("colour", "thing")), None)
        said = " ".join(w.said for w in words)
        if below is not None and above is not None and below.value != above.value:
            instead = (
                f"to have {above.said} stand on {below.said}, say 'put {above.said} on {below.said}' "
                f"(that moves {above.said}, not {below.said})"
            )
        else:
            instead = "say which block goes on which, for example 'put red on blue'"
        return said, instead
    return None


_STOREY_MARKS = ("bottom", "middle")  #: lexicon classes that say where a storey of a tower stands
_REF_START = ("det", "colour", "thing")  #: classes a block's name starts with
_REF_END = ("colour", "thing", "noun")  #: classes a block's name ends with


def _act(toks: Tokens) -> tuple[SpeechAct, Refusal, str] | None:
    """The speech act of a sentence that is not a request, its refusal and the words that
    say so: a word of the lexicon's acts; an auxiliary or "be" before a block ("should red
    go on blue?", "is red on blue?": a question); "be" after a block ("red is on blue",
    "red has been put on blue": how things are)."""
    words = [t for t in toks.tokens if t.cls != "filler"]
    for k, t in enumerate(words):
        if t.cls in _ACTS:
            return (*_ACTS[t.cls], t.said)
        nxt = words[k + 1] if k + 1 < len(words) else None
        if t.cls in ("modal", "be") and nxt is not None and nxt.cls in _REF_START:
            return SpeechAct.QUESTION, Refusal.QUESTION, f"{t.said} {nxt.said}"
        if t.cls == "be" and k > 0 and words[k - 1].cls in _REF_END:
            j = k - 1
            while j > 0 and words[j - 1].cls in _REF_START + _REF_END + ("coloured",):
                j -= 1
            return SpeechAct.STATEMENT, Refusal.STATEMENT, " ".join(w.said for w in words[j : k + 1])
    return None


def _parsed(toks: Tokens) -> tuple[Tokens, Reading] | GrammarError:
    """The grammar's reading of ``toks``, or the error of reading it as typed. Where a typo is near two words ("piee":
    piece or pile), each way to read it is tried: read when every way the grammar reads gives
    the same placements, or else the ways that suppose the likeliest slips do ("palce":
    place, by two letters swapped, rather than pale, by one left out); and none is a speech act."""
    try:
        return toks, parse([t for t in toks.tokens if t.cls != "filler"])
    except GrammarError as e:
        failed = e
    found: list[tuple[Tokens, Reading]] = []
    for alt in toks.readings:
        if _act(alt) is not None:
            return failed
        try:
            found.append((alt, parse([t for t in alt.tokens if t.cls != "filler"])))
        except GrammarError:
            continue
    said = {(r.placements, r.kept, r.repeated) for _, r in found}
    if len(said) > 1:  # read as the likeliest slip, when one is likelier than every other
        fewest = min(t.slips for t, _ in found)
        found = [(t, r) for t, r in found if t.slips == fewest]
        said = {(r.placements, r.kept, r.repeated) for _, r in found}
    return found[0] if len(said) == 1 else failed


def read(text: str) -> Meaning:
    """The :class:`Meaning` of ``text`` (see the module's docstring for the order of the steps)."""
    if len(text) > MAX_CHARS:
        return Meaning(
            text,
            refusal=Refusal.TOO_LONG,
            reason=Refusal.TOO_LONG.message("", count=len(text)),
            kind=Refusal.TOO_LONG.verdict_kind,
            reader="grammar",
        )
    toks = tokenize(text)
    act = _act(toks)
    if act is not None:
        return _refused(text, toks, act[1], act[2], act=act[0], reader="acts")
    parsed = _parsed(toks)
    if isinstance(parsed, GrammarError):
        return _two_named(text, toks) or _unread(text, toks, parsed)
    else:
        toks, reading = parsed
        if reading.repeated:
            return _refused(text, toks, Refusal.CYCLE, text.strip(), _Fill(colour=reading.repeated))
        meaning = _from_grammar(text, toks, reading)
    if meaning.refused:
        return meaning
    used = {r.colour_words[0] for pair in meaning.placements for r in pair if r.explicit}
    moved = [k for k in meaning.kept if k in used]
    if moved:
        return _refused(
            text,
            toks,
            Refusal.KEPT_MOVED,
            text.strip(),
            _Fill(colour=moved[0]),
            placements=meaning.placements,
            reader=meaning.reader,
        )
    if len(meaning.placements) > MAX_PLACEMENTS:
        return _refused(
            text,
            toks,
            Refusal.TOO_MANY,
            text.strip(),
            _Fill(count=len(meaning.placements)),
            placements=meaning.placements,
            reader=meaning.reader,
        )
    return meaning
