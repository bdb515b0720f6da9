"""What an instruction says besides its placements that the planner cannot honour.

A sentence can name placements and still not ask for them, or ask for them with
something the planner cannot do: "if green is on yellow, put red on blue" (a
condition the planner does not check), "yesterday you put green on yellow, today
put red on blue" (a placement told, not asked for), "I'm not sure whether red or
green should go on blue", "put red on blue twice / tomorrow / for 5 seconds / upside
down", "hold red above blue", "put red on the blue side of the table". Read as
placements, each of these moved a block nobody asked for (or not as asked). Each
rule here finds one such thing in the tokens of the instruction and says why the
instruction is refused (verdict ``unsupported``); :func:`dreamplan.language.
understanding.understand` applies them before it reads any placement.

The rules look at words, not at meaning: they refuse some sentences a person would
find clear ("put red on blue, since blue is free") rather than guess; that is the
side a planner that moves a robot errs on. A condition about the person ("if you
can", "when you're ready") is not a condition on the blocks and is let through.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from dreamplan.tasks import COLOURS

__all__ = ["Token", "refusal", "corrections_said"]


class Token(Protocol):
    """A token of :func:`dreamplan.language.understanding._tokens`: its read ``word``
    (lower case, typo-corrected), the ``said`` text, its ``clause`` index (clauses are
    cut at punctuation), its class ``cls`` ("unknown" for a word the lexicon does not
    know) and its ``colour`` (a colour name or None)."""

    word: str
    said: str
    clause: int
    cls: str
    colour: str | None


#: words that make the rest of their clause a condition
_CONDITION = frozenset({"if", "unless", "whenever", "provided", "providing", "assuming", "supposing", "iff"})
_CONDITION_PHRASES = (
    ("in", "case"),
    ("as", "long", "as"),
    ("so", "long", "as"),
    ("on", "condition"),
    ("only", "if"),
    ("only", "when"),
    ("as", "soon", "as"),
)
#: a fallback said after the request ("..., failing that, put it on green", "otherwise", "or else", "if not")
_FALLBACK_PHRASES = (
    ("failing", "that"),
    ("failing", "this"),
    ("otherwise",),
    ("or", "else"),
    ("if", "not"),
    ("if", "that", "fails"),
    ("else",),
    ("or", "if", "not"),
)
#: "if you can't / cannot / are unable to / fail to ...": a fallback the planner would have to choose by
_FAILING = frozenset({"not", "cannot", "unable", "fail", "fails", "failed", "impossible", "doesn't", "won't"})
#: "when" / "once" start a condition when their clause says how the blocks stand ("when green is on yellow");
#: "once that's done" and "when you've put red on blue" are an order, read by the sequence parser
_STATE_VERBS = frozenset(
    {
        "is",
        "are",
        "was",
        "were",
        "sits",
        "stands",
        "lies",
        "rests",
        "sitting",
        "standing",
        "lying",
        "resting",
        "been",
        "be",
        "free",
        "clear",
        "empty",
        "there",
    }
)
#: the verb of the request: a condition before it ends there ("if you can put red on blue")
_MAIN_VERBS = frozenset(
    {"put", "place", "stack", "move", "set", "get", "take", "grab", "pick", "lift", "do", "make", "build", "pile"}
)
_BLOCK_WORDS = frozenset(
    {
        "block",
        "blocks",
        "cube",
        "cubes",
        "box",
        "boxes",
        "one",
        "ones",
        "piece",
        "pieces",
        "brick",
        "bricks",
        "on",
        "onto",
        "atop",
        "top",
        "put",
        "place",
        "stack",
        "move",
        "set",
    }
)
#: words that tell of a placement that was, or that the person feels about, rather than ask for it now
_TOLD = frozenset(
    {
        "yesterday",
        "earlier",
        "previously",
        "ago",
        "already",
        "was",
        "were",
        "did",
        "had",
        "used",
        "hate",
        "hated",
        "hates",
        "dislike",
        "disliked",
        "liked",
        "loved",
        "boring",
        "wrong",
        "ugly",
        "because",
        "cause",
        "cos",
        "coz",
        "since",
        "saw",
        "seen",
        "wanted",
        "told",
        "asked",
        "likes",
        "loves",
    }
)
_LIKE = frozenset({"like", "love"})  #: told after a subject ("i like ..."), unless asked ("would you like")
_SUBJECTS = frozenset({"i", "we", "you", "they", "he", "she", "really", "also", "kinda", "just", "always"})
_ASKING = frozenset({"would", "i'd", "we'd", "you'd", "'d", "d", "should"})
_TIME_AGO = frozenset({"time", "week", "night", "round", "attempt", "try", "month", "year", "session"})
#: "should I ...", "can I ...": a question about the person's own doing
_SELF_MODALS = frozenset({"should", "shall", "can", "could", "may", "must", "might", "do", "did", "would"})
_SELF_VERBS = frozenset({"put", "place", "stack", "move", "set", "pick", "lift", "grab", "take", "build", "pile"})
#: the person is not sure, or names only what not to use
_UNSURE = frozenset({"unsure", "uncertain", "undecided", "whether", "dunno", "wondering", "neither"})
_UNSURE_PHRASES = (
    ("not", "sure"),
    ("no", "idea"),
    ("not", "certain"),
    ("do", "not", "know"),
    ("not", "know"),
    ("can", "not", "decide"),
    ("cannot", "decide"),
    ("could", "not", "decide"),
    ("not", "decided"),
)
#: more than once, not now, or for a while: the planner does each placement once, now
_REPEAT = frozenset({"twice", "thrice", "repeatedly", "tomorrow", "tonight", "forever"})
_REPEAT_PHRASES = (
    ("again", "and", "again"),
    ("over", "and", "over"),
    ("upside", "down"),
    ("in", "a", "minute"),
    ("in", "an", "hour"),
    ("in", "a", "while"),
    ("in", "a", "moment"),
    ("next", "week"),
    ("this", "evening"),
)
#: the instruction taken back at its end ("..., just kidding", "... ignore that", "..., not really")
_UNSAID_PHRASES = (
    ("or", "not"),
    ("just", "kidding"),
    ("kidding",),
    ("joking",),
    ("jk",),
    ("ignore", "that"),
    ("ignore", "this"),
    ("ignore", "me"),
    ("ignore", "it"),
    ("disregard",),
    ("not", "really"),
    ("except", "not"),
    ("or", "maybe", "not"),
    ("psych",),
    ("lol", "no"),
    ("never", "mind"),
    ("nevermind",),
    ("actually", "no"),
    ("nah",),
    ("forget", "it"),
    ("forget", "that"),
    ("forget", "what", "i", "said"),
    ("changed", "my", "mind"),
    ("change", "my", "mind"),
    ("not", "now"),
    ("do", "not", "know"),
    ("dunno",),
    ("or", "whatever"),
    ("whatever",),
    ("cancel",),
    ("cancel", "that"),
    ("scratch", "that"),
    ("or", "rather", "not"),
    ("rather", "not"),
)
_COUNTS = frozenset(
    {
        "two",
        "three",
        "four",
        "five",
        "several",
        "many",
        "few",
        "couple",
        "multiple",
        "some",
        "ten",
        "2",
        "3",
        "4",
        "5",
        "6",
        "7",
        "8",
        "9",
        "10",
    }
)
_DURATION = frozenset(
    {"second", "seconds", "minute", "minutes", "hour", "hours", "moment", "while", "sec", "secs", "min", "mins", "s"}
)
#: holding a block in the air over another is not putting it on it
_HOLD = frozenset({"hold", "hover", "hovering", "keep", "dangle", "suspend", "hang"})
_RELEASE = frozenset(
    {"release", "drop", "let", "set", "put", "place", "lower", "down", "go", "open", "stack", "rest", "leave"}
)
_JUST_ABOVE = (("a", "bit"), ("a", "little"), ("slightly",), ("just",), ("little",), ("barely",), ("somewhat",))
_ABOVE = frozenset({"above", "over"})
#: a place named after a block ("blue's spot", "the blue side of the table")
_PLACE_NOUNS = frozenset(
    {
        "side",
        "spot",
        "place",
        "position",
        "location",
        "area",
        "half",
        "part",
        "end",
        "corner",
        "edge",
        "zone",
        "region",
        "territory",
        "section",
        "sides",
        "direction",
    }
)
_ORDINALS = frozenset({"second", "third", "fourth", "fifth", "2nd", "3rd", "4th", "5th"})
#: a place in a row or a stack said of a block ("the middle block", "the top cube", "the first one")
_ROW_PLACES = frozenset(
    {
        "first",
        "1st",
        "last",
        "middle",
        "top",
        "bottom",
        "upper",
        "lower",
        "topmost",
        "bottommost",
        "uppermost",
        "lowest",
        "highest",
        "central",
        "centre",
        "center",
    }
)
#: words a colour is followed by in a block's name: anything unknown there names something else ("the blue mat")
_NAMES = frozenset(
    {
        "block",
        "blocks",
        "cube",
        "cubes",
        "box",
        "boxes",
        "one",
        "ones",
        "piece",
        "pieces",
        "brick",
        "bricks",
        "cuboid",
        "cuboids",
        "blok",
    }
)
_COLOUR_WORDS = frozenset({"coloured", "colored", "colour", "color", "tinted", "toned", "hued", "shade", "shaded"})
_DETERMINERS = frozenset({"the", "a", "an", "that", "this", "your", "my", "its"})
_REST = (
    ("the", "rest"),
    ("the", "others"),
    ("the", "remaining"),
    ("rest", "of"),
    ("everything", "else"),
    ("the", "other", "blocks"),
    ("the", "other", "ones"),
    ("the", "other", "cubes"),
)
_ALL = frozenset({"all", "every", "four", "each"})
_PLURAL_PRONOUNS = frozenset({"them", "they", "those", "these"})
#: things of a colour that are not blocks, said where a block's name goes ("the blue tray", "the red stand")
_THINGS = frozenset(
    {
        "tray",
        "shelf",
        "basket",
        "bin",
        "trash",
        "table",
        "stand",
        "mat",
        "plate",
        "cup",
        "bowl",
        "bottle",
        "pen",
        "ball",
        "cone",
        "pyramid",
        "cylinder",
        "sphere",
        "book",
        "paper",
        "lid",
        "tape",
        "sticker",
        "marker",
        "pad",
        "mug",
        "container",
        "bucket",
        "cushion",
        "rug",
        "towel",
        "cloth",
        "coaster",
        "platform",
        "board",
        "surface",
        "floor",
        "ground",
        "circle",
        "line",
        "bag",
        "car",
        "truck",
        "sheet",
        "card",
        "folder",
        "binder",
        "can",
        "jar",
        "pencil",
        "crayon",
    }
)
#: colour names that are things first: as the head of a block's name they name the thing ("put the lemon on ...")
_THING_COLOURS = frozenset(
    {
        "lemon",
        "tomato",
        "cherry",
        "grass",
        "banana",
        "strawberry",
        "raspberry",
        "blueberry",
        "apple",
        "lime",
        "coffee",
        "chocolate",
        "wine",
        "blood",
        "sky",
        "ocean",
        "sea",
        "sun",
        "leaf",
        "egg",
        "cream",
        "butter",
        "sand",
        "mud",
        "rust",
        "plum",
        "grape",
        "peach",
        "pumpkin",
        "carrot",
        "corn",
        "cucumber",
        "pea",
        "avocado",
        "olive",
        "mango",
        "melon",
        "watermelon",
        "honey",
        "mustard",
        "ketchup",
        "tangerine",
        "berry",
        "rose",
        "gold",
        "silver",
        "kiwi",
        "pear",
        "lavender",
        "lilac",
        "forest",
        "moss",
        "pine",
        "fern",
        "denim",
        "ice",
        "snow",
        "coal",
        "ash",
        "slate",
        "stone",
        "salmon",
        "coral",
        "tea",
        "mint",
        "sage",
        "grapefruit",
        "flower",
        "water",
        "fire",
        "night",
        "sunflower",
    }
)
#: words after which a colour word is corrected: "red, or rather green", "the red, no the green one"
_CUES = frozenset(
    {"rather", "sorry", "oops", "whoops", "actually", "correction", "wait", "nope", "no", "mean", "meant"}
)
_CUE_FILL = frozenset(
    {
        "or",
        "the",
        "a",
        "that",
        "this",
        "one",
        "block",
        "cube",
        "i",
        "make",
        "on",
        "onto",
        "to",
        "wait",
        "no",
        "sorry",
        "actually",
        "oh",
        "um",
        "uh",
        "mean",
        "meant",
        "nope",
        "not",
        "rather",
        "oops",
        "whoops",
        "correction",
        "colour",
        "color",
    }
)


def _at(words: Sequence[str], i: int, phrase: tuple[str, ...]) -> bool:
    return i < len(words) and words[i] == phrase[0] and tuple(words[i : i + len(phrase)]) == phrase


def _find(words: Sequence[str], phrases: Sequence[tuple[str, ...]]) -> tuple[int, tuple[str, ...]] | None:
    for i, w in enumerate(words):
        for ph in phrases:
            if ph[0] == w and _at(words, i, ph):
                return i, ph
    return None


def _said(toks: Sequence[Token], i: int, j: int) -> str:
    out: list[str] = []
    for t in toks[i:j]:
        if not out or out[-1] != t.said:  # "blue's" is two tokens of one said word
            out.append(t.said)
    return " ".join(out)


def _clause_end(toks: Sequence[Token], i: int) -> int:
    j = i
    while j < len(toks) and toks[j].clause == toks[i].clause:
        j += 1
    return j


def _about_blocks(toks: Sequence[Token], i: int, j: int) -> bool:
    """Tokens i..j-1 name a block, a colour or a placement."""
    return any(t.colour is not None or t.word in _BLOCK_WORDS or t.word in COLOURS for t in toks[i:j])


def _condition(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    for i, w in enumerate(words):
        phrase = next((ph for ph in _CONDITION_PHRASES if _at(words, i, ph)), None)
        end = _clause_end(toks, i)
        if (
            w == "should"
            and (i == 0 or toks[i - 1].clause != toks[i].clause)
            and "be" in words[i + 1 : end]
            and _about_blocks(toks, i + 1, end)
        ):
            pass  # "should green be on yellow, put red on blue": "if green is on yellow"
        elif (
            w in ("if", "unless") and _FAILING & set(words[i + 1 : min(i + 5, end)]) and _about_blocks(toks, i + 1, end)
        ):
            pass  # "if you can't put red on blue, put it on green": a fallback, chosen by what happens
        elif any(_at(words, i, ph) for ph in _FALLBACK_PHRASES) and i > 0:
            pass  # "..., failing that, put it on green", "otherwise ...", "or else ...", "if not": a fallback
        elif w not in _CONDITION and phrase is None and w not in ("when", "once"):
            continue
        elif w in ("when", "once") and phrase is None:
            if i > 0 and toks[i - 1].clause == toks[i].clause and words[i - 1] not in ("and", "but", "so", "then"):
                continue  # "i once had ...": told (below), not a condition
            verb = next((k for k in range(i + 1, end) if words[k] in _MAIN_VERBS), end)
            if not (_about_blocks(toks, i + 1, verb) and _STATE_VERBS & set(words[i + 1 : verb])):
                continue  # "once that's done", "when you're ready", "when you have put red on blue"
        elif (
            w != "unless"
            and phrase not in (("only", "if"), ("only", "when"))
            and not _about_blocks(
                toks,
                i + (len(phrase) if phrase else 1),
                next((k for k in range(i + 1, end) if words[k] in _MAIN_VERBS), end),
            )
        ):
            continue  # "if you can", "if possible", "as soon as possible": about the person, not the blocks
        return (
            f"'{_said(toks, i, end)}' makes the request depend on a condition, which the planner does not "
            "check; nothing will move; say only what to do, for example 'put red on blue'"
        )
    return None


def _told(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    for i, w in enumerate(words):
        told = (
            w in _TOLD
            or (w in _LIKE and i > 0 and words[i - 1] in _SUBJECTS and not (i > 1 and words[i - 2] in _ASKING))
            or (w == "last" and i + 1 < len(words) and words[i + 1] in _TIME_AGO)
            or (w == "once" and i > 0 and words[i - 1] in ("i", "you", "we", "they", "he", "she"))
            or (
                w in ("put", "placed", "stacked", "moved", "set")
                and i > 0
                and words[i - 1] in ("i", "we")
                and (i == 1 or toks[i - 2].clause != toks[i].clause)
            )
        )
        if not told:
            continue
        start = i
        while start > 0 and toks[start - 1].clause == toks[i].clause:
            start -= 1
        end = _clause_end(toks, i)
        # a reason or a feeling tells of the blocks after it ("because green on yellow is boring"); a past
        # tense anywhere in its clause ("green on yellow was last time")
        after_only = (
            w in ("because", "cause", "cos", "coz", "since", "likes", "loves")
            or w in _LIKE
            or w.startswith(("hate", "dislik"))
        )
        lo = i + 1 if after_only else start
        if any(t.colour is not None for t in toks[lo:end]):
            return (
                f"'{_said(toks, start, end)}' tells of blocks ('{toks[i].said}') rather than asking for a "
                "placement now; nothing will move; say only what to do now, for example 'put red on blue'"
            )
    return None


def _unsure(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    hit = _find(words, _UNSURE_PHRASES)
    i = hit[0] if hit else next((k for k, w in enumerate(words) if w in _UNSURE), None)
    if i is None:
        return None
    if words[i] == "neither":
        return (
            f"'{_said(toks, i, _clause_end(toks, i))}' says which blocks not to use, not which to use; nothing "
            "will move; say which block goes on which, for example 'put red on blue'"
        )
    return (
        f"'{_said(toks, i, _clause_end(toks, i))}' says the instruction is not decided; nothing will move; say "
        "which block goes on which, for example 'put red on blue'"
    )


def _repeat(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    n = len(words)
    for i, w in enumerate(words):
        phrase = next((ph for ph in _REPEAT_PHRASES if _at(words, i, ph)), None)
        times = w in ("times", "time") and i > 0 and words[i - 1] in _COUNTS
        during = (
            w in _DURATION
            and i > 0
            and (
                words[i - 1] == "for"
                or (i > 1 and words[i - 2] == "for" and (words[i - 1] in _COUNTS or words[i - 1] in ("a", "an", "one")))
            )
        )
        later = w == "later" and (
            i + 1 == n
            or toks[i + 1].clause != toks[i].clause
            or i == 0
            or words[i - 1] in ("but", "maybe", "perhaps", "only")
        )
        if w in _REPEAT or phrase is not None or times or during or later:
            j = i + (len(phrase) if phrase else 1)
            k = i - 1 if times else (i - 2 if during and words[i - 2] == "for" else (i - 1 if during else i))
            return (
                f"'{_said(toks, max(k, 0), j)}': the planner does each placement once, when asked, and lets go "
                "of the block; nothing will move; say only which block goes on which, for example 'put red on "
                "blue'"
            )
    return None


def _unsaid(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    """The last clause takes the instruction back ("put red on blue, just kidding")."""
    if not toks:
        return None
    last = toks[-1].clause
    start = next(k for k, t in enumerate(toks) if t.clause == last)
    for i in range(start, len(toks)):
        for ph in _UNSAID_PHRASES:
            if _at(words, i, ph) and (i + len(ph) == len(toks) or i == start):
                return (
                    f"'{_said(toks, start, len(toks))}' takes the instruction back; nothing will move; say "
                    "only what to do, for example 'put red on blue'"
                )
    return None


def _hover(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    for i, w in enumerate(words):
        if w not in _ABOVE:
            continue
        just = next((ph for ph in _JUST_ABOVE if i >= len(ph) and tuple(words[i - len(ph) : i]) == ph), None)
        held = any(x in _HOLD for x in words[:i]) and not any(x in _RELEASE for x in words)
        if just is not None or held:
            k = i - len(just) if just else next(k for k, x in enumerate(words) if x in _HOLD)
            return (
                f"'{_said(toks, k, min(i + 2, len(toks)))}' asks to hold a block in the air; the planner can "
                "only put one block on another (and let go)"
            )
    return None


def _place_of_block(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    for i, t in enumerate(toks[:-1]):
        if t.colour is None:
            continue
        j = i + 1
        if words[j] == "is" and toks[j].said == t.said:  # "blue's" -> "blue", "is"
            j += 1
        if j < len(words) and words[j] in _PLACE_NOUNS and toks[j].clause == t.clause:
            return f"'{_said(toks, i, j + 1)}' is a place, not a block; the planner can only put one block on another"
    return None


def _ordinal(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    for i, t in enumerate(toks[:-1]):
        # "the middle block (of the tower)", "the second one", "the top cube": which block, said by a place in a
        # row or a stack that the planner does not read
        if (
            t.word in _ORDINALS | _ROW_PLACES
            and words[i + 1] in _NAMES
            and i > 0
            and words[i - 1] in _DETERMINERS
            and toks[i + 1].clause == t.clause
        ):
            return (
                f"'{_said(toks, i - 1, i + 2)}': the planner does not read which block that is; name the block "
                "by its colour, for example 'put red on blue'"
            )
        # "the second red block" (not "first red on blue, second green on red": an order)
        if t.word in _ORDINALS and toks[i + 1].colour is not None and i > 0 and words[i - 1] in _DETERMINERS:
            return (
                f"'{_said(toks, i, i + 2)}': there is one block of each colour; name the block by its colour, for "
                "example 'put red on blue'"
            )
    return None


def _rest(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    hit = _find(words, _REST)
    first_colour = next((k for k, t in enumerate(toks) if t.colour is not None), len(toks))
    them = next((k for k in range(first_colour) if words[k] in _PLURAL_PRONOUNS), None)
    if _ALL & set(words):
        return None  # "stack all four ...": the tower of every block (its order read by the tower parser)
    if hit is not None:
        i, ph = hit
        return (
            f"'{_said(toks, i, i + len(ph))}' does not say which blocks or in which order; name each placement, "
            "for example 'put red on blue, then green on red'"
        )
    if them is not None:
        return (
            f"'{toks[them].said}' does not say which blocks; name each placement, for example 'put red on blue, "
            "then green on red'"
        )
    return None


def _like_a_name(word: str) -> bool:
    """``word`` is one letter from a block's name ("bick": brick, "blok", "cub"): a typo of it."""
    from dreamplan.language.words import edit_distance

    return any(edit_distance(word.lower(), n) <= 1 for n in _NAMES)


def _odd(t: Token) -> bool:
    """``t`` is unknown, a thing, or a typo-read word that is no block's name ("twin": "thin")."""
    return (
        t.cls == "unknown"
        or t.word in _THINGS
        or (t.said.lower() != t.word and t.word not in _NAMES and not _like_a_name(t.said))
    )


def _not_a_block(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    """A colour after a determiner followed by a word the lexicon does not know: "the
    blue mat", "the red tray" name a thing of that colour, not the block."""
    for i in range(1, len(toks) - 1):
        t, nxt = toks[i], toks[i + 1]
        if t.colour is None or words[i - 1] not in _DETERMINERS or nxt.clause != t.clause:
            continue
        if nxt.said != t.said and _odd(nxt):  # (not the "is" of the colour's own "blue's")
            return nxt.said  # unknown, a thing, or read as a typo of a word that is not a block's name ("mat")
        if t.word in _THING_COLOURS and nxt.word not in _NAMES | _COLOUR_WORDS and t.said.split()[-1] in _THING_COLOURS:
            return t.said  # "the lemon on the green block": the colour name is the thing
    for i, t in enumerate(toks[:-2]):  # "blue's neighbour", "the blue block's box": something of the block's
        if t.colour is None:
            continue
        j = i + 1  # the "is" of the possessive: of the colour ("blue's") or of its name ("block's")
        if words[j] in _NAMES and j + 2 < len(toks) and words[j + 1] == "is" and toks[j + 1].said == toks[j].said:
            j += 1
        elif not (words[j] == "is" and toks[j].said == t.said):
            continue
        nxt = toks[j + 1] if j + 1 < len(toks) else None
        if nxt is not None and nxt.clause == t.clause and (_odd(nxt) or nxt.word in _NAMES):
            return nxt.said
    for i in range(len(toks) - 2):  # "the neighbour of red", "the lid of the blue box"
        if (
            words[i + 1] == "of"
            and _odd(toks[i])
            and any(x.colour is not None for x in toks[i + 2 : i + 4])
            and toks[i].clause == toks[i + 1].clause
        ):
            return toks[i].said
    for i in range(1, len(toks)):  # ... also at the end: "put red on the lemon"
        t = toks[i]
        if (
            t.colour is not None
            and t.word in _THING_COLOURS
            and words[i - 1] in _DETERMINERS
            and (i + 1 == len(toks) or toks[i + 1].clause != t.clause)
        ):
            return t.said
    return None


def corrections_said(toks: Sequence[Token]) -> list[tuple[str, str, str]]:
    """The colours the instruction corrects: (the colour taken back, the colour said
    instead, the words) for each colour word followed by a correction cue and another
    colour word with only filler between ("red, or rather green", "the red, no the
    green one", "on blue no yellow"); a "no" counts only before a colour ("no, on
    blue" and "no red on blue" are read by the parser)."""
    out = []
    colours = [k for k, t in enumerate(toks) if t.colour is not None]
    for a, b in zip(colours, colours[1:]):
        between = [t.word for t in toks[a + 1 : b]]
        cue = [k for k, w in enumerate(between) if w in _CUES]
        if not cue or not all(w in _CUE_FILL for w in between):
            continue
        if between[cue[-1]] == "no" and between[cue[-1] + 1 :] not in ([], ["the"]):
            continue  # "no, on blue": the place corrected, which the parser reads
        if (
            between == ["no"]
            and b + 1 < len(toks)
            and toks[b + 1].word in ("on", "onto")
            and toks[b + 1].clause == toks[b].clause
        ):
            continue  # "..., no red on blue": a placement forbidden, which the parser reads
        out.append((toks[a].colour or toks[a].word, toks[b].colour or toks[b].word, _said(toks, a, b + 1)))
    return out


def _late_first(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    """A placement said later that is to be done first ("put green on yellow, but start
    with red on blue", "do green on yellow last, red on blue first"): the order said
    and the order meant differ ("..., but first put red on blue" the sequence parser
    reads)."""
    first_colour = next((t.clause for t in toks if t.colour is not None), None)
    if first_colour is None:
        return None
    for i, w in enumerate(words):
        late = toks[i].clause > first_colour and any(t.colour is not None for t in toks[:i])
        if late and w in ("start", "begin") and i + 1 < len(words) and words[i + 1] in ("with", "by"):
            return (
                f"'{_said(toks, i, _clause_end(toks, i))}' asks for a placement said later to be done first; "
                "nothing will move; say the placements in the order to do them, for example 'put red on blue, "
                "then green on yellow'"
            )
        if w in ("last", "lastly") and any(x in ("first", "firstly") for x in words[i:]):
            return (
                "the instruction orders its placements with 'last' and 'first' against the order it says them "
                "in; nothing will move; say the placements in the order to do them"
            )
    return None


def _leave_on(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    """ "leave yellow on blue", "keep red on top of green": how the blocks should stay,
    which in a scene where they do not stand so would be a placement nobody asked for."""
    for i, w in enumerate(words[:-2]):
        if w in ("leave", "keep", "leaving", "keeping"):
            j = next((k for k in range(i + 1, min(i + 4, len(toks))) if toks[k].colour is not None), None)
            if (
                j is not None
                and j + 1 < len(words)
                and words[j + 1] in ("on", "onto", "atop", "upon", "top", "block", "cube", "one")
                and any(x in ("on", "onto", "atop", "upon") for x in words[j + 1 : j + 3])
            ):
                return (
                    f"'{_said(toks, i, _clause_end(toks, i))}' says how blocks should stay, not which block to "
                    "put on which; nothing will move; say only what to do, for example 'put red on blue'"
                )
    return None


def _asks_for_self(toks: Sequence[Token], words: Sequence[str]) -> str | None:
    """ "should I put red on blue?", "can I put ...": the person asks about their own
    doing (advice, permission), not for the robot's ("can I get red on blue?", "can I
    ask you to ..." ask)."""
    for i in range(len(words) - 2):
        if (
            (i == 0 or toks[i - 1].clause != toks[i].clause)
            and words[i] in _SELF_MODALS
            and words[i + 1] == "i"
            and words[i + 2] in _SELF_VERBS
        ):
            return (
                f"'{_said(toks, i, _clause_end(toks, i))}' asks what the person should or may do; the planner "
                "does not answer questions; nothing will move; say what the robot should do, for example 'put "
                "red on blue'"
            )
    return None


_RULES = (
    _unsure,
    _unsaid,
    _condition,
    _told,
    _repeat,
    _hover,
    _place_of_block,
    _ordinal,
    _rest,
    _late_first,
    _leave_on,
    _asks_for_self,
)


def _expanded(toks: Sequence[Token], k: int) -> bool:
    """Token ``k`` is one word of a contraction said as one ("dont": "do", "not")."""
    return (k > 0 and toks[k - 1].said == toks[k].said) or (k + 1 < len(toks) and toks[k + 1].said == toks[k].said)


def refusal(toks: Sequence[Token]) -> tuple[str, str, tuple[str, ...]] | None:
    """Why the instruction of ``toks`` is refused by one of this module's rules, as
    (verdict kind, the reason: a sentence for the person, unknown words named), or
    None when none applies."""
    from dreamplan.language.words import common_words

    # a common word corrected into a filler word is read as typed here ("know", not "now")
    words = [
        t.said.lower()
        if t.word != t.said.lower() and t.said.lower() in common_words() and not _expanded(toks, k)
        else t.word
        for k, t in enumerate(toks)
    ]
    thing = _not_a_block(toks, words)
    if thing is not None:
        return (
            "unknown",
            f"'{thing}' names something other than the four blocks; the planner knows only them, by "
            "colour; say, for example, 'put red on blue' or 'the lemon-coloured block'",
            (thing,),
        )
    for rule in _RULES:
        why = rule(toks, words)
        if why is not None:
            return "unsupported", why, ()
    return None
