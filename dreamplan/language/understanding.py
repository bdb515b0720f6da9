"""What an instruction asks for, before any model reads it: readings and a verdict kind.

:func:`understand` parses an instruction with a broad English lexicon (not the
generator's templates) into a :class:`Parse`: either a stacking request with one
:class:`Reference` per role (the block to pick, the block to place it on), or the
reason it is not one. It sees no image; colour words beyond the four block colours
("crimson", "sky blue") are kept as said, and :mod:`dreamplan.planner.verdict`
grounds them in what the camera sees.

Parse kinds
-----------
``stack``        a request to put one block on another (its references may still
                 leave several readings: the verdict decides);
``ambiguous``    two blocks named without saying which goes on which ("red blue");
``impossible``   the request exists but cannot be done (the same block twice, a
                 property no block has: "the biggest block" when all are equal);
``unsupported``  anything but stacking one block on another: a location, a relation
                 other than "on", pick-only, push, throw, a question, chit-chat,
                 a request not to act;
``unknown``      words that carry meaning and are not understood (named).

Typos of known words are corrected (edit distance 1, or 2 for words of 7 letters
and more; transpositions count 1); accents are ignored ("blüe" reads as "blue").
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache

from dreamplan.language.words import common_words, edit_distance
from dreamplan.language.lexicon import (  # noqa: F401  (re-exported: the rule-based reader's names)
    GROUND_MARGIN_DEG,
    GROUND_MAX_HUE_DEG,
    MIN_NAMED_SATURATION,
    MIN_NAMED_VALUE,
    _css_names,
    colour_name_rgb,
)
from dreamplan.tasks import COLOURS, MAX_PLACEMENTS

__all__ = [
    "Reference",
    "Parse",
    "PARSE_KINDS",
    "GROUND_MAX_HUE_DEG",
    "GROUND_MARGIN_DEG",
    "MIN_NAMED_SATURATION",
    "MIN_NAMED_VALUE",
    "PARSE_MAX_CHARS",
    "understand",
    "understand_one",
    "colour_name_rgb",
    "edit_distance",
    "canonical_instruction",
    "canonical_sequence",
    "LEXICON",
]

PARSE_KINDS = ("stack", "ambiguous", "impossible", "unsupported", "unknown")
# grounding a colour word in the blocks the camera sees (dreamplan.planner.verdict.ground_colour)


# -- the lexicon ------------------------------------------------------------------------
_FILLER = set(
    """
the a an this that these those please pls plz kindly now ok okay alright go ahead and then first next finally
just simply carefully gently slowly quickly softly safely could can would will you i i'd id we want wanted like
need needs to for me be so kind as if thanks thank thx cheers robot robo buddy friend hey mate let's lets let
also again now gonna wanna try attempt yourself your with hand gripper claw fingers up down is are it's its
there here time over there well um uh hmm oh right yeah sir okey mind would've should must shall may might
after before once when you're you've i'm i'll that's which who whose where what whats how why did does do
done make sure good nice very really bit little of top by way all set finished lot much bunch
""".split()
)
#: filler words read only as typed, never as the correction of a typo ("failing" is not "darling", "ask" not "task")
_EXACT_FILLER = frozenset(
    "asap basically k chance possibly advance appreciated appreciate darling dear directly".split()
)
#: a header naming what follows ("Task: red on blue"): only at the start, with its colon or dash
_HEADER = re.compile(r"^\s*(?:task|goal|instruction|command|request|todo|to\s+do)\s*[:\-]\s*", re.IGNORECASE)
_FILLER |= _EXACT_FILLER
_NOUNS = {
    "block",
    "cube",
    "box",
    "one",
    "piece",
    "brick",
    "cuboid",
    "thing",
    "object",
    "item",
    "square",
    "toy",
    "chunk",
    "cubie",
    "blok",
    "guy",
    "thingy",
}
_PLURAL_NOUNS = {
    "blocks",
    "cubes",
    "boxes",
    "ones",
    "pieces",
    "bricks",
    "cuboids",
    "things",
    "objects",
    "items",
    "squares",
    "toys",
    "them",
    "they",
    "both",
    "all",
    "everything",
    "every",
    "each",
    "others",
}
_PRONOUNS = {"it", "that", "this"}  # "that" / "this" only when standing alone
_UNSPECIFIED = {
    "a",
    "an",
    "any",
    "some",
    "another",
    "something",
    "anything",
    "whichever",
    "either",
    "whatever",
    "somebody",
    "someone",
}
_REFLEXIVE = {"itself", "himself", "herself", "self"}
_PROPERTY = {
    "leftmost",
    "rightmost",
    "nearest",
    "closest",
    "closer",
    "nearer",
    "farthest",
    "furthest",
    "farther",
    "further",
    "warm",
    "cool",
    "cold",
    "warmer",
    "cooler",
    "hot",
    "other",
    "far",
    "left",
    "right",
    "remaining",
    "last",
    "first",
    "second",
    "third",
    "middle",
    "center",
    "centre",
    "same",
    "different",
}
_SIZE_SHAPE = {
    "biggest",
    "bigger",
    "big",
    "large",
    "larger",
    "largest",
    "huge",
    "giant",
    "small",
    "smaller",
    "smallest",
    "little",
    "tiny",
    "tall",
    "taller",
    "tallest",
    "short",
    "shorter",
    "shortest",
    "heavy",
    "heavier",
    "heaviest",
    "lightest",
    "lighter",
    "round",
    "ball",
    "balls",
    "sphere",
    "cylinder",
    "pyramid",
    "triangle",
    "triangular",
    "star",
    "wooden",
    "metal",
    "plastic",
    "shiny",
    "striped",
    "spotted",
    "dotted",
    "soft",
    "hard",
    "new",
    "old",
    "broken",
    "wet",
    "empty",
    "full",
    "circular",
    "oval",
    "rectangular",
    "long",
    "longest",
    "wide",
    "widest",
    "narrow",
    "thin",
    "thick",
    "fat",
    "skinny",
    "cone",
    "cup",
    "bowl",
    "apple",
    "banana",
    "bottle",
    "can's",
    "pen",
    "plate",
    "prettiest",
    "ugliest",
    "best",
    "worst",
    "favourite",
    "favorite",
    "lucky",
    "dirty",
    "clean",
}
_REL_ON = {"on", "onto", "atop", "upon", "over", "above", "ontop", "overtop"}
_REL_TO = {"to", "across", "at"}  # weak: a destination only when no "on" word says one
_REL_BAD = {
    "toward",
    "towards",
    "beside",
    "besides",
    "near",
    "nearby",
    "by",
    "alongside",
    "under",
    "underneath",
    "below",
    "beneath",
    "behind",
    "between",
    "inside",
    "into",
    "in",
    "around",
    "against",
    "off",
    "away",
    "from",
    "next",
    "within",
    "among",
    "amongst",
    "along",
    "past",
    "through",
    "without",
    "outside",
    "around",
    "round",
    "close",
    "adjacent",
    "opposite",
    "apart",
    "aside",
    "together",
    "beyond",
    "underside",
    "bottom",
    "front",
    "back",
    "side",
    "sides",
}
_LOCATION = {
    "left",
    "right",
    "corner",
    "edge",
    "middle",
    "center",
    "centre",
    "side",
    "table",
    "floor",
    "ground",
    "forward",
    "forwards",
    "backward",
    "backwards",
    "backwards",
    "north",
    "south",
    "east",
    "west",
    "somewhere",
    "anywhere",
    "elsewhere",
    "home",
    "origin",
    "start",
    "bin",
    "trash",
    "basket",
    "tray",
    "shelf",
    "air",
    "sky",
    "up",
    "upward",
    "upwards",
    "downward",
    "downwards",
    "sideways",
    "aside",
    "back",
    "front",
    "closer",
    "further",
    "farther",
    "far",
    "position",
    "place",
    "spot",
    "line",
    "row",
    "circle",
    "tower",
    "pile",
    "pyramid",
    "square",
    "top",
}
_VERB_STACK = {
    "put",
    "place",
    "set",
    "stack",
    "move",
    "lay",
    "position",
    "get",
    "deposit",
    "transfer",
    "plonk",
    "drop",
    "carry",
    "pile",
    "rest",
    "stand",
    "sit",
    "pop",
    "stick",
    "plop",
    "lower",
    "perch",
    "balance",
    "mount",
    "land",
    "release",
    "reach",
    "go",
    "bring",
    "relocate",
    "shift",
    "settle",
    "leave",
    "load",
    "arrange",
}
_VERB_PICK = {
    "pick",
    "lift",
    "grab",
    "hold",
    "take",
    "raise",
    "grasp",
    "seize",
    "hoist",
    "fetch",
    "collect",
    "retrieve",
    "catch",
    "snatch",
    "clutch",
    "grip",
    "bring",
    "give",
    "hand",
    "pass",
    "close",
    "open",
    "let",
    "carry",
    "elevate",
}
_VERB_BAD = {
    "push",
    "pull",
    "slide",
    "shove",
    "nudge",
    "throw",
    "toss",
    "fling",
    "hurl",
    "chuck",
    "rotate",
    "turn",
    "spin",
    "flip",
    "roll",
    "twist",
    "knock",
    "topple",
    "tip",
    "hit",
    "tap",
    "poke",
    "squeeze",
    "crush",
    "shake",
    "wave",
    "point",
    "touch",
    "paint",
    "colour",
    "color",
    "wipe",
    "sort",
    "swap",
    "switch",
    "exchange",
    "unstack",
    "remove",
    "separate",
    "hide",
    "kick",
    "juggle",
    "eat",
    "break",
    "smash",
    "count",
    "find",
    "show",
    "tell",
    "describe",
    "name",
    "look",
    "identify",
    "say",
    "sing",
    "dance",
    "build",
    "tidy",
    "organise",
    "organize",
    "scatter",
    "spread",
    "mix",
    "shuffle",
    "replace",
    "order",
    "align",
    "line",
    "drag",
    "tilt",
    "bump",
    "shuffle",
    "wiggle",
    "jiggle",
    "squash",
    "punch",
    "bounce",
    "launch",
    "drink",
    "explain",
    "guess",
    "choose",
    "select",
    "pick's",
    "keep",
    "stay",
    "stop",
    "cancel",
    "undo",
    "reset",
    "clear",
    "rearrange",
    "reorder",
    "dismantle",
    "destroy",
    "tickle",
    "sweep",
    "clap",
    "stir",
    "cook",
    "fly",
    "jump",
    "run",
    "walk",
}
_QUESTION = {
    "what",
    "which",
    "where",
    "why",
    "who",
    "whose",
    "when",
    "how",
    "is",
    "are",
    "does",
    "do",
    "did",
    "was",
    "were",
    "has",
    "have",
    "whats",
    "what's",
    "where's",
    "how's",
    "isn't",
    "aren't",
    "am",
}
_POLITE_ASK = {"can", "could", "would", "will", "won't", "wouldn't", "couldn't", "please"}
_CHAT = {
    "hello",
    "hi",
    "hey",
    "thanks",
    "thank",
    "thx",
    "bye",
    "goodbye",
    "morning",
    "evening",
    "afternoon",
    "night",
    "good",
    "great",
    "nice",
    "awesome",
    "lol",
    "yes",
    "no",
    "yeah",
    "nope",
    "sorry",
    "sure",
    "wow",
    "welcome",
    "cheers",
    "howdy",
    "greetings",
    "ok",
    "okay",
    "cool",
    "fine",
    "love",
    "hate",
    "beautiful",
    "weather",
    "today",
    "name",
    "doing",
    "going",
    "up",
    "joke",
    "story",
    "help",
    "day",
    "job",
    "work",
}
_NEG = {
    "not",
    "never",
    "no",
    "nothing",
    "nor",
    "neither",
    "none",
    "nobody",
    "avoid",
    "without",
    "instead",
    "rather",
    "except",
    "but",
}
_CORRECTION = {
    "no",
    "not",
    "actually",
    "sorry",
    "mean",
    "instead",
    "rather",
    "wait",
    "correction",
    "oops",
    "scratch",
    "change",
    "oh",
    "wrong",
    "mistake",
    "meant",
}
_CONJ_OR = {"or"}
_CONJ_AND = {"and", "plus", "&"}
_COLOUR_SUFFIX = re.compile(r"^(red|green|yellow|blue|blu)(dish|ish|ie|y)$")
_CONTRACTIONS = {
    "don't": "do not",
    "dont": "do not",
    "doesn't": "does not",
    "doesnt": "does not",
    "didn't": "did not",
    "isn't": "is not",
    "isnt": "is not",
    "aren't": "are not",
    "won't": "will not",
    "wont": "will not",
    "can't": "can not",
    "cant": "can not",
    "cannot": "can not",
    "shouldn't": "should not",
    "mustn't": "must not",
    "wouldn't": "would not",
    "couldn't": "could not",
    "that's": "that is",
    "it's": "it is",
    "what's": "what is",
    "where's": "where is",
    "let's": "let us",
    "there's": "there is",
    "how's": "how is",
    "who's": "who is",
    "here's": "here is",
}

#: every word the parser knows (colour names from the CSS table are recognised besides these)
LEXICON = frozenset(
    set(COLOURS)
    | _FILLER
    | _NOUNS
    | _PLURAL_NOUNS
    | _PRONOUNS
    | _UNSPECIFIED
    | _REFLEXIVE
    | _PROPERTY
    | _SIZE_SHAPE
    | _REL_ON
    | _REL_TO
    | _REL_BAD
    | _LOCATION
    | _VERB_STACK
    | _VERB_PICK
    | _VERB_BAD
    | _QUESTION
    | _POLITE_ASK
    | _CHAT
    | _NEG
    | _CORRECTION
    | _CONJ_OR
    | _CONJ_AND
    | {
        "us",
        "see",
        "put",
        "you",
        "robot",
        "seen",
        "notice",
        "spot",
        "watch",
        "hand",
        "your",
        "gripper",
        "it",
        "itself",
        "from",
        "then",
        "top",
        "of",
        "down",
        "ish",
        "coloured",
        "colored",
        "color",
        "colour",
        "one",
        "is",
        "onto",
        "let",
        "go",
        "sure",
        "i",
        "mean",
        "meant",
        "tone",
        "shade",
        "hue",
        "light",
        "dark",
        "pale",
        "bright",
        "deep",
        "dull",
        "vivid",
        "pure",
        "only",
        "must",
        "should",
        "right",
    }
)
_COLOUR_MODIFIERS = {
    "light",
    "dark",
    "pale",
    "bright",
    "deep",
    "dull",
    "vivid",
    "pure",
    "medium",
    "brilliant",
    "strong",
    "soft",
    "neon",
    "hot",
}


@lru_cache(maxsize=1)
def _tiers() -> dict[str, int]:
    """Which known word a typo is most likely of: 0 the colours, 1 the words of
    everyday stacking commands (the generator's seen and held-out words), 2 the rest."""
    from dreamplan.language.generator import _PROTECTED, _seen_tokens, held_out_tokens

    core = (
        _seen_tokens()
        | held_out_tokens()
        | {
            "block",
            "cube",
            "onto",
            "upon",
            "atop",
            "then",
            "that",
            "lift",
            "drop",
            "hand",
            "pick",
            "move",
            "place",
            "put",
            "stack",
        }
    )
    # words that name a property are rarely the intended word of a tie ("lft": lift, not left)
    return {w: 0 if w in COLOURS else (1 if w in core and w not in _PROTECTED else 2) for w in LEXICON}


@lru_cache(maxsize=4096)
def _correct(word: str) -> str | None:
    """The known word ``word`` is a typo of, or None: the nearest by edit distance (1,
    or 2 for words of 7 letters and more), ties going to colour words, then to the
    words of everyday stacking commands. A word of three letters is corrected only
    by a transposition or a missing letter ("mve" -> "move", never "bed" -> "red").
    A common English word (:func:`common_words`) is never read as a word that changes
    what is done (:func:`_meaningful`): "book" is not "blok", "fellow" not "yellow";
    it stays unknown."""
    n = len(word)
    if n <= 2 or not word.isalpha():
        return None
    common = word in common_words()
    limit = 1 if n <= 6 else 2
    tiers = _tiers()
    best, best_key = None, (limit + 1, 9, True, "")
    for cand, tier in tiers.items():
        if abs(len(cand) - n) > limit or cand == word:
            continue
        if n <= 3 and not ((len(cand) == n and sorted(cand) == sorted(word)) or len(cand) == n + 1):
            continue
        if (common and cand in _meaningful()) or cand in _EXACT_FILLER:
            continue
        dist = edit_distance(word, cand)
        key = (dist, tier, len(cand) != n, cand)
        if dist <= limit and key < best_key:
            best, best_key = cand, key
    return best


@lru_cache(maxsize=1)
def _meaningful() -> frozenset[str]:
    """The words that change what is done (colours, block names, verbs, relations,
    negations, order and place words, questions): a common English word is never read
    as a typo of one of them ("book" is not "blok", "fellow" not "yellow", "more" not
    "move"), only of a filler word ("kid" -> "kind", "tank you" -> "thank you")."""
    return (
        frozenset(COLOURS)
        | _NOUNS
        | _PLURAL_NOUNS
        | _PRONOUNS
        | _UNSPECIFIED
        | _REFLEXIVE
        | _PROPERTY
        | _SIZE_SHAPE
        | _REL_ON
        | _REL_TO
        | _REL_BAD
        | _LOCATION
        | _VERB_STACK
        | _VERB_PICK
        | _VERB_BAD
        | _QUESTION
        | _NEG
        | _CORRECTION
        | _SEQ_WORDS
        | _TOWER_BOTTOM
        | _TOWER_TOP
        | _TAKE_BACK
        | _TAKE_BACK_CUE
        | _ALL_WORDS
    )


def _lemma(word: str) -> str | None:
    """The dictionary form of an inflected verb or plural noun the lexicon knows
    ("sitting" -> "sit", "goes" -> "go", "placed" -> "place", "cubes" -> "cubes"), or None."""
    known = _VERB_STACK | _VERB_PICK | _VERB_BAD | _NOUNS
    cands = []
    for suf in ("ing", "ed", "es", "s"):
        if word.endswith(suf) and len(word) > len(suf) + 1:
            stem = word[: -len(suf)]
            cands += [stem, stem + "e"]
            if len(stem) > 2 and stem[-1] == stem[-2]:
                cands.append(stem[:-1])  # "sitting" -> "sit", "dropped" -> "drop"
    for c in cands:
        if c in known:
            return c + "s" if word.endswith("s") and c in _NOUNS and c + "s" in _PLURAL_NOUNS else c
    return None


@dataclass(frozen=True)
class Reference:
    """How the instruction names the block of one role.

    ``colour_words``: colour words as said (after typo correction; "crimson", "red"),
    several when joined by "or"; ``properties``: words that pick a block by where it
    is or its warmth ("leftmost", "warm", "other"); ``unspecified``: no colour or
    property ("the block", "it" without antecedent, "a cube"); ``same_as_pick``: the
    place role is the pick ("itself"); ``exclude``: colour words the instruction
    rules out for this role ("not on the green one"); ``previous``: in a placement
    after the first, the block the placement just before moved ("put green on it",
    "that one", "the one you just placed", the next storey of a tower; its colour
    words are copied when that block was named by one colour)."""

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


@dataclass(frozen=True)
class Parse:
    """The instruction understood: a kind from ``PARSE_KINDS``, a human-readable
    reason (empty for a plain stacking request), the two references (``stack``,
    ``ambiguous``), unknown words (named, in order), typo corrections {said: read},
    and whether the model could read the instruction as it is (``model_readable``:
    no colour word outside the four, nothing corrected away by a correction).

    An instruction of several placements (a task: "put red on blue, then green on
    red", a tower, two stacks) keeps its first placement in ``pick`` / ``place`` and
    the later ones, in order, in ``then`` ((pick, place) references each);
    ``notes`` says how it was read where that is not said word for word (the
    conventional order of "stack all four blocks with red at the bottom")."""

    kind: str
    reason: str = ""
    pick: Reference | None = None
    place: Reference | None = None
    unknown_words: tuple[str, ...] = ()
    corrections: dict[str, str] = field(default_factory=dict)
    both_orders: bool = False
    model_readable: bool = True
    then: tuple[tuple[Reference, Reference], ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def placements(self) -> tuple[tuple[Reference, Reference], ...]:
        """Every placement's (pick, place) references, in order (empty without roles)."""
        if self.pick is None or self.place is None:
            return ()
        return ((self.pick, self.place), *self.then)

    @property
    def is_sequence(self) -> bool:
        """More than one placement."""
        return bool(self.then)

    def as_dict(self) -> dict:
        out = {
            "kind": self.kind,
            "reason": self.reason,
            "pick": None if self.pick is None else self.pick.as_dict(),
            "place": None if self.place is None else self.place.as_dict(),
            "unknown_words": list(self.unknown_words),
            "corrections": dict(self.corrections),
            "both_orders": self.both_orders,
        }
        if self.then:
            out["then"] = [{"pick": a.as_dict(), "place": b.as_dict()} for a, b in self.then]
        if self.notes:
            out["notes"] = list(self.notes)
        return out


def canonical_instruction(pick: str, place: str) -> str:
    """The templated sentence for a reading, which the model reads reliably."""
    return f"put the {pick} block on the {place} block"


def canonical_sequence(placements: "tuple[tuple[str, str], ...] | list[tuple[str, str]]") -> str:
    """The templated sentence for a reading of one or more placements ((pick, place)
    pairs, in order): the placements' :func:`canonical_instruction` joined by ", then"
    ("put the red block on the blue block, then put the green block on the red
    block"); for one placement exactly :func:`canonical_instruction`."""
    if not placements:
        raise ValueError("a reading has at least one placement")
    return ", then ".join(canonical_instruction(p, q) for p, q in placements)


# -- tokens -------------------------------------------------------------------------------
@dataclass(eq=False)  # two tokens of the same word are two tokens ("put red on blue and don't put ...")
class _Tok:
    word: str  # normalised
    said: str
    clause: int
    cls: str = ""
    colour: str | None = None  # the colour word (basic or CSS)


def _strip_accents(text: str) -> str:
    return "".join(ch for ch in unicodedata.normalize("NFKD", text) if not unicodedata.combining(ch))


def _symbols(text: str) -> list[str]:
    """Characters that are neither letters, digits, spaces nor ordinary punctuation (emoji, pictographs)."""
    out = []
    for ch in text:
        cat = unicodedata.category(ch)
        if cat.startswith(("S", "C")) and ch not in "\n\t\r" and ch not in "+&$%#@*=/\\<>|^~`":
            out.append(ch)
        elif cat.startswith(("L", "N")) and not ch.isascii() and not _strip_accents(ch).isascii():
            out.append(ch)  # a letter of another script: not a word the lexicon can read
    return list(dict.fromkeys(out))


def _tokens(text: str) -> tuple[list[_Tok], dict[str, str], list[str], bool]:
    """(tokens, typo corrections, unknown words, question mark present)."""
    plain = _apostrophes(_strip_accents(text).lower())
    question = "?" in plain
    clauses = re.split(r"[,;:.!?()\[\]\"]+|\s-\s|\s--\s", plain)
    toks: list[_Tok] = []
    corrections: dict[str, str] = {}
    unknown: list[str] = []
    for ci, clause in enumerate(clauses):
        words = re.findall(r"[a-z0-9']+|&", clause.replace("-", " "))
        expanded: list[tuple[str, str]] = []
        for w in words:
            w2 = w.strip("'")
            if not w2:
                continue
            if w2 in _CONTRACTIONS:
                expanded += [(x, w) for x in _CONTRACTIONS[w2].split()]
            elif w2.endswith("'s") and w2[:-2] in LEXICON:
                expanded += [(w2[:-2], w), ("is", w)]
            elif w2.endswith("n't"):
                expanded += [(w2[:-3], w), ("not", w)]
            else:
                expanded.append((w2, w))
        i = 0
        while i < len(expanded):
            w, said = expanded[i]
            # two-word colour names: "sky blue", "dark red" (CSS: skyblue, darkred)
            if i + 1 < len(expanded):
                joined = w + expanded[i + 1][0]
                if colour_name_rgb(joined) is not None and (w not in COLOURS):
                    toks.append(_Tok(joined, said + " " + expanded[i + 1][1], ci, "colour", joined))
                    i += 2
                    continue
            m = _COLOUR_SUFFIX.match(w)
            if w in COLOURS or m:
                base = (m.group(1) if m else w).replace("blu", "blue").replace("bluee", "blue")
                toks.append(_Tok(base, said, ci, "colour", base))
            elif w in LEXICON:
                toks.append(_Tok(w, said, ci))
            elif colour_name_rgb(w) is not None:
                toks.append(_Tok(w, said, ci, "colour", w))
            elif w.isdigit():
                toks.append(_Tok(w, said, ci, "unknown"))
                unknown.append(said)
            elif _lemma(w) is not None:
                toks.append(_Tok(_lemma(w) or w, said, ci))
            else:
                fix = _correct(w)
                if fix is not None:
                    corrections[said] = fix
                    toks.append(
                        _Tok(fix, said, ci, "colour" if fix in COLOURS else "", fix if fix in COLOURS else None)
                    )
                else:
                    toks.append(_Tok(w, said, ci, "unknown"))
                    unknown.append(said)
            i += 1
    return toks, corrections, list(dict.fromkeys(unknown)), question


# -- mentions -----------------------------------------------------------------------------
@dataclass
class _Mention:
    start: int
    end: int  # exclusive
    colours: list[str] = field(default_factory=list)
    props: list[str] = field(default_factory=list)
    sizes: list[str] = field(default_factory=list)
    unspecified: bool = False
    pronoun: bool = False
    reflexive: bool = False
    plural: bool = False
    joined_and: bool = False
    negated: bool = False
    rel: str | None = None  # "on", "to", "bad" or None: the relation word before it
    rel_word: str = ""
    text: str = ""
    unknown_mods: list[str] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)  # "the block that is not red"


_SIDE_PROPS = {"left", "right"}
#: single words and their class, in the order :func:`_label` tries them (after phrases)
_WORD_CLASSES = (
    (_REL_TO, "rel_to"),
    (_REL_BAD, "rel_bad"),
    (_VERB_BAD, "verb_bad"),
    (_VERB_STACK, "verb_stack"),
    (_VERB_PICK, "verb_pick"),
    (_NEG, "neg"),
)


def _label(toks: list[_Tok]) -> None:
    """Give each token a class, using its neighbours for multi-word phrases."""
    n = len(toks)
    w = [t.word for t in toks]
    for i, t in enumerate(toks):
        if t.cls:
            continue
        prev = w[i - 1] if i > 0 and toks[i - 1].clause == t.clause else ""
        nxt = w[i + 1] if i + 1 < n and toks[i + 1].clause == t.clause else ""
        nxt2 = w[i + 2] if i + 2 < n and toks[i + 2].clause == t.clause else ""
        word = t.word
        if word in ("on", "to") and nxt == "top" and nxt2 == "of":
            t.cls = "rel_on"
        elif word == "top" and (nxt == "of" or prev == "on"):
            t.cls = "rel_on" if prev not in ("on", "to") else "skip"
        elif word == "of" and prev == "top":
            t.cls = "skip"
        elif word in _REL_ON:
            t.cls = "rel_on"
        elif word in ("next", "close") and nxt == "to":
            t.cls = "rel_bad"
        elif word in ("in", "at") and nxt in ("front", "back"):
            t.cls = "rel_bad"
        elif word in ("pick", "picks") and nxt == "up":
            t.cls = "verb_pick"
        elif word == "up" and prev in ("pick", "lift", "raise", "hold", "take", "grab", "hoist"):
            t.cls = "skip"
        elif word == "let" and nxt == "go":
            t.cls = "verb_pick"
        elif word == "go" and prev == "let":
            t.cls = "skip"
        elif word in ("bring", "give", "hand", "pass", "fetch", "show") and nxt in ("me", "us", "him", "her"):
            t.cls = "to_person"
        else:  # a word that is its class on its own, first listed set first
            t.cls = next((cls for words, cls in _WORD_CLASSES if word in words), "word")


def _mentions(toks: list[_Tok]) -> list[_Mention]:
    """Block mentions in order: determiners, modifiers, colour words, a noun; a lone
    pronoun; "X or Y"; property phrases such as "the cube on the far left"."""
    out: list[_Mention] = []
    i, n = 0, len(toks)
    w = [t.word for t in toks]

    def same(j: int, k: int) -> bool:
        return 0 <= j < n and 0 <= k < n and toks[j].clause == toks[k].clause

    while i < n:
        t = toks[i]
        starts = (
            t.cls == "colour"
            or t.word
            in _NOUNS
            | _PLURAL_NOUNS
            | _UNSPECIFIED
            | _REFLEXIVE
            | {
                "the",
                "that",
                "this",
                "it",
                "leftmost",
                "rightmost",
                "farthest",
                "furthest",
                "nearest",
                "closest",
                "warm",
                "cool",
                "cold",
                "other",
                "warmer",
                "cooler",
            }
            | _SIZE_SHAPE
            or (t.word in _COLOUR_MODIFIERS and i + 1 < n and toks[i + 1].cls == "colour")
        )
        if not starts or t.cls in (
            "rel_on",
            "rel_to",
            "rel_bad",
            "verb_bad",
            "verb_stack",
            "verb_pick",
            "neg",
            "to_person",
            "skip",
        ):
            i += 1
            continue
        m = _Mention(i, i)
        j = i
        got_head = False
        while j < n and same(j, i):
            u = toks[j]
            x = u.word
            if u.cls == "colour":
                if m.colours and toks[j - 1].word not in _CONJ_OR | _CONJ_AND:
                    break  # "red blue": two mentions
                m.colours.append(u.colour or x)
                got_head = True
            elif x in (
                "the",
                "that",
                "this",
                "these",
                "those",
                "of",
                "is",
                "are",
                "which",
                "whose",
                "coloured",
                "colored",
                "color",
                "colour",
                "shade",
                "tone",
                "hue",
                "ish",
                "one's",
            ):
                if (
                    x in ("that", "this")
                    and not got_head
                    and not (
                        j + 1 < n
                        and same(j, j + 1)
                        and (toks[j + 1].cls == "colour" or toks[j + 1].word in _NOUNS | _PROPERTY | _SIZE_SHAPE)
                    )
                ):
                    m.pronoun = True
                    got_head = True
                    j += 1
                    break
                if x in ("is", "are", "which") and not got_head:
                    break
            elif x in _UNSPECIFIED:
                m.unspecified = True
                if x in ("something", "anything", "whatever", "someone", "somebody") or not (
                    j + 1 < n
                    and same(j, j + 1)
                    and (
                        toks[j + 1].cls == "colour"
                        or toks[j + 1].word in _NOUNS | _PROPERTY | _SIZE_SHAPE | _COLOUR_MODIFIERS | {"of"}
                    )
                ):
                    got_head = True  # "another", "something": a block, not said which
                    j += 1
                    break
            elif x in _COLOUR_MODIFIERS and j + 1 < n and toks[j + 1].cls == "colour":
                pass
            elif x in (
                "leftmost",
                "rightmost",
                "nearest",
                "closest",
                "farthest",
                "furthest",
                "warm",
                "cool",
                "cold",
                "other",
                "warmer",
                "cooler",
                "closer",
                "nearer",
                "farther",
                "further",
                "remaining",
            ):
                m.props.append(x)
            elif x in _SIZE_SHAPE:
                m.sizes.append(x)
                got_head = got_head or x in ("ball", "balls", "sphere", "cylinder", "pyramid", "cone", "cup")
            elif x == "one" and j + 1 < n and same(j, j + 1) and toks[j + 1].word in _NOUNS | {"of"}:
                m.unspecified = True  # "one block", "one of ..."
            elif x in _NOUNS:
                got_head = True
                j += 1
                break
            elif x in _PLURAL_NOUNS:
                m.plural = True
                got_head = True
                j += 1
                break
            elif x == "it":
                m.pronoun = True
                got_head = True
                j += 1
                break
            elif x in _REFLEXIVE:
                m.reflexive = True
                got_head = True
                j += 1
                break
            elif u.cls == "neg" and x == "not" and m.colours == [] and j + 1 < n and toks[j + 1].cls == "colour":
                # "the block that is not red": the colour is excluded, not named
                m.negated = True
            elif (
                x in _CONJ_OR
                and m.colours
                and j + 1 < n
                and (toks[j + 1].cls == "colour" or toks[j + 1].word in ("the", "a"))
            ):
                pass
            elif x in _CONJ_AND and m.colours and j + 1 < n and toks[j + 1].cls == "colour":
                m.joined_and = True
            elif (
                u.cls == "unknown"
                and j + 1 < n
                and same(j, j + 1)
                and (toks[j + 1].cls == "colour" or toks[j + 1].word in _NOUNS)
            ):
                m.unknown_mods.append(u.said)
            else:
                break
            j += 1
        # a relative clause naming the colour: "the block that is red", "the cube which isn't red or blue"
        if (
            got_head
            and not m.colours
            and j + 2 < n
            and same(j, i)
            and w[j] in ("that", "which")
            and w[j + 1] in ("is", "are")
            and same(j + 2, i)
        ):
            q, neg = j + 2, False
            if w[q] == "not" and q + 1 < n and same(q + 1, i):
                neg, q = True, q + 1
            named = []
            while q < n and same(q, i) and (toks[q].cls == "colour" or w[q] in _CONJ_OR | {"either", "neither", "nor"}):
                if toks[q].cls == "colour":
                    named.append(toks[q].colour or w[q])
                q += 1
            if named:
                if neg:
                    m.excluded += named
                else:
                    m.colours += named
                j = q
        # trailing property phrases: "on the (far) left/right", "nearest to you", "farthest from the robot"
        k = j
        while k < n and same(k, i):
            seq = w[k : k + 4]
            if seq[:1] == ["on"] and (
                seq[1:3] in (["the", "left"], ["the", "right"])
                or seq[1:4] in (["the", "far", "left"], ["the", "far", "right"])
            ):
                after = k + (3 if seq[2] in _SIDE_PROPS else 4)
                if after < n and same(after, i) and w[after] in ("of", "side", "hand"):
                    break  # "on the left of blue": a location
                m.props.append("side_" + seq[2 if seq[2] in _SIDE_PROPS else 3])
                k = after
            elif (
                seq[:1] == ["to"]
                and seq[1:2] in (["you"], ["the"])
                and w[k - 1]
                in ("nearest", "closest", "closer", "nearer", "farthest", "furthest", "farther", "near", "close")
            ):
                k += 2 if seq[1] == "you" else (3 if k + 2 < n and w[k + 2] in ("robot", "arm", "base") else 2)
            elif seq[:1] == ["from"] and w[k - 1] in ("farthest", "furthest", "farther", "away"):
                k += 2 if seq[1:2] == ["you"] else (3 if seq[1:2] == ["the"] else 1)
            elif seq[0] in ("nearest", "closest", "farthest", "furthest", "closer", "nearer", "farther"):
                m.props.append(seq[0])
                k += 1
            else:
                break
        j = k
        if got_head or m.colours or m.props or m.sizes:
            if not (m.colours or m.props or m.sizes or m.pronoun or m.reflexive) and not got_head:
                i += 1
                continue
            if not m.colours and not m.props and not m.pronoun and not m.reflexive and not m.plural:
                m.unspecified = True
            if m.excluded and not m.colours:
                m.unspecified = True
            m.start, m.end = i, max(j, i + 1)
            m.text = " ".join(tt.said for tt in toks[m.start : m.end])
            out.append(m)
            i = m.end
        else:
            i += 1
    return out


def _related_mentions(toks: list[_Tok]) -> list[_Mention]:
    """The block mentions of labelled ``toks``, each with its relation word and
    whether it is negated (read up to the previous mention's end)."""
    ments = _mentions(toks)
    prev_end = 0
    for m in ments:
        m.rel, m.rel_word = _relation(toks, m, prev_end)
        m.negated = m.negated or _neg_before(toks, m, prev_end)
        prev_end = m.end
    return ments


def _neg_before(toks: list[_Tok], m: _Mention, prev_end: int) -> bool:
    """A negation word in the same clause between the previous mention and ``m``."""
    return any(
        toks[k].cls == "neg" and toks[k].word != "but" and toks[k].clause == toks[m.start].clause
        for k in range(max(prev_end, 0), m.start)
    )


def _relation(toks: list[_Tok], m: _Mention, prev_end: int) -> tuple[str | None, str]:
    """The relation word directly before ``m`` (only determiners, negation and
    corrections may stand between), as "on", "to" or "bad"."""
    k = m.start - 1
    while k >= max(prev_end, 0) and toks[k].clause == toks[m.start].clause:
        c, x = toks[k].cls, toks[k].word
        if c == "rel_on":
            return "on", x
        if c == "rel_to":
            return "to", x
        if c == "rel_bad":
            return "bad", x
        if (
            c == "neg"
            or x in _CORRECTION
            or x in ("the", "that", "a", "an", "skip", "of", "top", "just", "right", "directly", "instead")
        ):
            k -= 1
            continue
        if c == "skip":
            k -= 1
            continue
        break
    return None, ""


def _any(toks: list[_Tok], cls: str) -> list[_Tok]:
    return [t for t in toks if t.cls == cls]


_NUMBER_WORDS = {"1": "one", "2": "two", "3": "three", "4": "four"}


def _numbers_as_words(text: str) -> str:
    """``text`` with a count of 1 to 4 blocks, stacks or towers written as a word ("a 3
    block tower", "2 stacks", "all 4"); any other digit stays as typed."""
    count = r"(?<![\w.])([1-4])(?=\s*(?:-\s*)?(?:blocks?|cubes?|stacks?|towers?|piles?|high|tall)\b)"
    text = re.sub(count, lambda m: _NUMBER_WORDS[m.group(1)], text, flags=re.I)
    return re.sub(r"(?<=\ball )([1-4])(?![\w.])", lambda m: _NUMBER_WORDS[m.group(1)], text, flags=re.I)


def understand(text: str) -> Parse:
    """Parse an instruction (any text) into a :class:`Parse`; never raises. An
    instruction of several placements (see :mod:`dreamplan.language.sequence_parse`)
    gets every placement in order (``Parse.then``; see "Sequences" in the module
    docstring); anything else is read as one placement (:func:`understand_one`).
    A count of 1 to 4 blocks counts as its word ("a 3 block tower", "all 4")."""
    if not (text and text.strip()):
        return understand_one(text)
    if len(text) > PARSE_MAX_CHARS:
        return _too_long(text)
    from dreamplan.language.chains import joined

    text = _normalised(text)
    # "red on blue green on red", "step one ... step two ...": the joints the sequence parser reads
    return _repaired(joined(_numbers_as_words(text)), _understand_repaired)


def _repaired(text: str, parse: Callable[[str], Parse]) -> Parse:
    """``parse`` of ``text`` after the passes that read what a person says around the
    placements: self-repairs applied ("put green, I mean red, on blue": as corrected,
    :mod:`dreamplan.language.repairs`), blocks to leave as they are taken out
    (:mod:`dreamplan.language.constraints`), and a correction that is not read refused
    (:func:`dreamplan.language.repairs.unread_repair`); the notes say how each was read."""
    from dreamplan.language.constraints import KEPT_REST, kept_still
    from dreamplan.language.repairs import self_repaired, unread_repair

    # a repair of the placement before a cue only when those words are a plain request of it
    asked = "?" if text.rstrip().endswith("?") else ""  # "should I put red on blue, or rather ...?"
    text, repairs = self_repaired(text, lambda words: _understand_one(words + asked).kind == "stack")
    unread = None if repairs else unread_repair(text)
    text, kept, said = kept_still(text)  # "..., and leave yellow alone": a block not to touch, not to move
    p = parse(text)
    if unread is not None and p.kind in ("stack", "ambiguous"):
        cue, before, adds = unread
        pairs = [(a.colour_words[:1], b.colour_words[:1]) for a, b in p.placements]
        if adds or ((before[0],), (before[1],)) in pairs:
            # "put red on blue, sorry, I forgot, green on red too": added or taken back? "..., I mean leave it
            # alone": red on blue would still be done
            return Parse(
                "unsupported",
                f"'{cue}' corrects or adds to '{before[0]} on {before[1]}', and what is "
                "meant is not clear; nothing will move; say it again the way it should be "
                "done, for example 'put red on blue, then green on red'",
                corrections=p.corrections,
                unknown_words=p.unknown_words,
            )
    if kept and p.kind in ("stack", "ambiguous"):
        named = [c for c in kept if c != KEPT_REST]
        used = [c for a, b in p.placements for c in (*a.colour_words, *b.colour_words) if c in named]
        if used:
            phrase = next((x for x in said if used[0] in x.lower()), said[0])
            return Parse(
                "unsupported",
                f"'{phrase}' says to leave {used[0]} as it is, but the instruction also "
                f"names {used[0]} to stack; nothing will move; say only what to do, for "
                "example 'put red on blue'",
                corrections=p.corrections,
                unknown_words=p.unknown_words,
            )
        keep = tuple(named)
        p = replace(
            p,
            pick=_keeping(p.pick, keep),
            place=_keeping(p.place, keep),
            then=tuple((_keeping(a, keep), _keeping(b, keep)) for a, b in p.then),
            notes=(
                *p.notes,
                "leaving "
                + (" and ".join(named) if named else "the other blocks")
                + (" as it is" if len(named) == 1 else " as they are"),
            ),
            model_readable=False,
        )
    if repairs and p.kind in ("stack", "ambiguous"):  # the model reads the reading's sentence, not these words
        p = replace(p, notes=(*repairs, *p.notes), model_readable=False)
    return p


def _keeping(ref: "Reference | None", kept: tuple[str, ...]) -> "Reference | None":
    """``ref`` that may not be one of the ``kept`` blocks (a block not named: "a block")."""
    if ref is None or not kept or ref.colour_words or ref.previous:
        return ref
    return replace(ref, exclude=tuple(dict.fromkeys((*ref.exclude, *kept))))


def _understand_repaired(text: str) -> Parse:
    """:func:`understand` of a text the passes of :func:`_repaired` have read."""
    toks, corrections, unknown, _ = _tokens(text)
    back = _taken_back(toks, corrections, unknown, text)  # before any reading: a tower taken back is no tower
    if back is not None:
        return back
    guarded = _guarded(toks, corrections, unknown)  # a condition, a story, "twice", ...: before any reading too
    if guarded is not None:
        return guarded
    p = _understand_sequence(text)
    if p is None:
        p = _understand_one(text)
    if p.kind in ("stack", "ambiguous"):
        clauses = _said_clauses(text)
        pairs = _on_pairs(text)
        if len(pairs) > len(clauses):
            clauses = pairs
        if len(clauses) > len(p.placements):
            # never a shortened task: every placement said is done, in order, or the person is asked
            if any(c.split()[0] in ("or", "either", "alternatively", "otherwise") for c in clauses[1:]):
                return Parse(
                    "unsupported",
                    "the instruction offers a choice between placements ("
                    + "; ".join(f"'{c}'" for c in clauses)
                    + "); say which one to do",
                    corrections=p.corrections,
                    unknown_words=p.unknown_words,
                )
            return Parse(
                "unsupported",
                f"the instruction says {len(clauses)} placements ("
                + "; ".join(f"'{c}'" for c in clauses)
                + f") but only {len(p.placements)} could be read "
                f"as one task in order; {_ORDER_HELP}",
                corrections=p.corrections,
                unknown_words=p.unknown_words,
            )
        # a colour taken back ("red, or rather green") must not be in what is done
        from dreamplan.language.guards import corrections_said

        used = {c for a, b in p.placements for c in (*a.colour_words, *b.colour_words)}
        for old, new, said in corrections_said(toks):
            if old in used:
                return Parse(
                    "unsupported",
                    f"'{said}' corrects itself, and which block is meant is not clear; "
                    f"nothing will move; say it again the way it should be done, for "
                    f"example 'put {new} on ...'",
                    corrections=p.corrections,
                    unknown_words=p.unknown_words,
                )
    return p


def understand_one(text: str) -> Parse:
    """Parse an instruction as a request of (at most) one placement; never raises.
    Self-repairs are read as corrected, as by :func:`understand`."""
    if not text or not text.strip():
        return _understand_one(text)
    if len(text) > PARSE_MAX_CHARS:
        return _too_long(text)
    return _repaired(_normalised(text), _understand_one)


PARSE_MAX_CHARS = 500  #: a longer instruction is refused: no request of up to 3 placements needs more


def _too_long(text: str) -> Parse:
    return Parse(
        "unsupported",
        f"the instruction is {len(text)} characters long; say it in at most "
        f"{PARSE_MAX_CHARS}, for example 'put red on blue, then green on red'",
    )


def _normalised(text: str) -> str:
    """``text`` as every pass reads it: its apostrophes one kind, a leading header ("Task:") gone."""
    return _HEADER.sub("", _apostrophes(text))


def _apostrophes(text: str) -> str:
    """``text`` with every apostrophe a keyboard types ("don’t", "don`t", "don´t") as "'"."""
    return re.sub("[\u2019\u2018`\u00b4\u02bc]", "'", text)


def _understand_one(text: str) -> Parse:
    """:func:`understand_one` of a text the passes of :func:`_repaired` have read (the
    sequence parser reads each part with it: the passes run once, on the whole text)."""
    if not text or not text.strip():
        return Parse(
            "unsupported", "the instruction is empty; say which block goes on which, for example 'put red on blue'"
        )
    symbols = _symbols(text)
    toks, corrections, unknown, question = _tokens(text)
    unknown = list(dict.fromkeys(symbols + unknown))
    if not toks:
        if symbols:
            return Parse(
                "unknown",
                f"{_quote(symbols)} cannot be read as words; name the blocks by colour, for example 'put red on blue'",
                unknown_words=tuple(symbols),
            )
        return Parse(
            "unsupported", "the instruction has no words; say which block goes on which, for example 'put red on blue'"
        )
    _label(toks)
    words = [t.word for t in toks]
    ments = _related_mentions(toks)
    covered = {k for m in ments for k in range(m.start, m.end)}
    verbs_bad = [t for k, t in enumerate(toks) if t.cls == "verb_bad" and k not in covered]
    to_person = _any(toks, "to_person")
    has_stack_verb = bool(_any(toks, "verb_stack"))
    has_pick_verb = bool(_any(toks, "verb_pick"))
    neg_words = [t for t in toks if t.cls == "neg" and t.word != "but"]

    # a verb under negation ("don't move anything", "never put red on blue", "no stacking red on blue")
    negated_verbs = [t for k, t in enumerate(toks) if t.cls in _VERB_CLASSES and _verb_negated(toks, k)]
    positive_verbs = [t for t in toks if t.cls in ("verb_stack", "verb_pick") and t not in negated_verbs]
    _negate_forbidden_placements(toks, ments, negated_verbs)

    content = ments or verbs_bad or to_person or has_stack_verb or has_pick_verb
    # -- what is not a stacking request ----------------------------------------------
    first = words[0]
    place_ments = [m for m in ments if m.rel == "on" and not m.pronoun and not m.negated]
    chat = [t for t in toks if t.word in _CHAT and t.word not in ("cool", "up", "ok", "okay", "sure", "good")]
    if not content:
        if chat:
            return Parse(
                "unsupported",
                "that is conversation, not an instruction to stack a block; say which block "
                "goes on which, for example 'put red on blue'",
                corrections=corrections,
                unknown_words=tuple(unknown),
            )
        if unknown:
            return Parse(
                "unknown",
                f"{_meaningless(unknown)}; say which block goes on which, for example 'put red on blue'",
                unknown_words=tuple(unknown),
                corrections=corrections,
            )
        if negated_verbs or neg_words:
            return Parse(
                "unsupported",
                "the instruction asks for nothing to be stacked; nothing will move",
                corrections=corrections,
            )
        if question or first in _QUESTION:
            return Parse(
                "unsupported",
                "that is a question; the planner only stacks one block on another (for example 'put red on blue')",
                corrections=corrections,
            )
        return Parse(
            "unsupported",
            "that is not an instruction to stack a block; say which block goes on which, for example 'put red on blue'",
            corrections=corrections,
        )
    back = _taken_back(toks, corrections, unknown, text)
    if back is not None:
        return back
    guarded = _guarded(toks, corrections, unknown)
    if guarded is not None:
        return guarded
    # "no red on blue" to begin with: a prohibition ("no smoking") or a correction ("no -- red on blue")?
    lead = next((k for k, t in enumerate(toks) if t.word not in _LEAD_FILLER), 0)
    if _forbidding_at(toks, toks[0].clause) == lead and toks[lead].word == "no" and not positive_verbs:
        said_first = " ".join(t.said for t in toks if t.clause == toks[0].clause)
        return Parse(
            "unsupported",
            f"'{said_first}' can be read as forbidding that placement or as "
            "asking for it; nothing will move; say 'put ... on ...' to ask for a placement",
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    asks = first in _QUESTION and not (first in ("will", "can", "could", "would"))
    if (
        first == "when"
        and toks[-1].clause != toks[0].clause
        and not any(t.colour is not None or t.word in _NOUNS for t in toks if t.clause == toks[0].clause)
    ):
        asks = False  # "when you're ready, put red on blue": about the person, then the request
    if (
        asks
        and first in ("is", "are", "does", "do", "did", "was", "were", "has", "have", "am")
        and (len(words) > 1 and words[1] in ("not",) and words[0] == "do")
    ):
        asks = False  # "do not ...": a negated imperative, handled below
    if asks and first == "do" and len(words) > 1 and words[1] in ("you", "it") and not question:
        asks = True
    if asks or (question and not positive_verbs and not place_ments):
        return Parse(
            "unsupported",
            "that is a question; the planner only stacks one block on another "
            "(for example 'put red on blue'), it does not answer questions",
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    if verbs_bad and verbs_bad[0] not in negated_verbs:
        v = verbs_bad[0].said
        return Parse(
            "unsupported",
            f"'{v}' is not something the planner can do; it can only pick one block up and put it on another",
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    if to_person:
        return Parse(
            "unsupported",
            f"'{to_person[0].said} me' asks to hand a block over; the planner can only put one block on another",
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    # a verb negated and no positive request left
    if (
        negated_verbs
        and not [t for t in positive_verbs]
        and not (place_ments and not place_ments[-1].negated and _clause_positive(toks, place_ments[-1]))
    ):
        return Parse(
            "unsupported",
            f"the instruction says what not to do ('{_phrase(toks, negated_verbs[0])}'); nothing will move",
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    # locations and relations other than "on"
    for k, t in enumerate(toks):
        if t.cls == "rel_bad" and k not in covered:
            nxt = words[k + 1] if k + 1 < len(words) else ""
            if t.word in ("from", "off", "away") and (
                k == 0 or words[k - 1] in ("farthest", "furthest", "farther", "away", "far")
            ):
                continue
            if (
                t.word == "in"
                and nxt in ("your", "the", "hand", "my")
                and words[k + 1 : k + 3] in (["your", "hand"], ["the", "gripper"], ["your", "gripper"], ["hand"])
            ):
                continue  # "take red in your hand"
            if t.word == "by" and nxt in ("itself",):
                continue
            if t.word == "close" and nxt != "to":
                continue  # "close your hand on it"
            if t.word in ("front", "back", "side", "sides") and not (
                k > 0 and words[k - 1] in ("in", "the", "at", "to", "on", "its", "of")
            ):
                continue
            if t.word == "from" and any(m.start == k + 1 or m.start == k + 2 for m in ments) and place_ments:
                # "move red from green to blue": where it starts does not change the request
                continue
            if t.word == "next" and nxt != "to":
                continue
            return Parse(
                "unsupported",
                f"'{_phrase(toks, t)}' asks for a place other than on top of another "
                "block; the planner can only stack one block on another",
                corrections=corrections,
                unknown_words=tuple(unknown),
            )
    for k in range(len(toks)):
        seq = words[k : k + 4]
        if (
            seq[:3]
            in (
                ["to", "the", "left"],
                ["to", "the", "right"],
                ["to", "your", "left"],
                ["to", "your", "right"],
                ["to", "my", "left"],
                ["to", "my", "right"],
            )
            or seq[:2] in (["left", "of"], ["right", "of"])
            or (
                seq[:1] in (["on"], ["to"])
                and len(seq) > 2
                and seq[2] in ("side", "edge", "corner", "table", "floor", "middle", "center", "centre")
                and seq[1] in ("the", "its", "your", "one")
            )
            or (
                seq[:1] in (["to"], ["on"], ["at"], ["toward"], ["towards"])
                and len(seq) > 2
                and seq[1] == "the"
                and seq[2]
                in _LOCATION
                - {"top", "left", "right", "far", "closer", "further", "farther", "position", "place", "spot"}
            )
            or (
                seq[:1]
                in (
                    ["left"],
                    ["right"],
                    ["forward"],
                    ["forwards"],
                    ["backward"],
                    ["backwards"],
                    ["aside"],
                    ["sideways"],
                    ["away"],
                    ["upward"],
                    ["upwards"],
                    ["around"],
                    ["back"],
                )
                and k > 0
                and toks[k - 1].cls in ("verb_stack", "verb_pick", "verb_bad", "word", "colour")
                and not (k > 0 and words[k - 1] in ("the", "far", "on", "warm", "cool"))
                and k not in covered
            )
        ):
            return Parse(
                "unsupported",
                f"'{' '.join(t.said for t in toks[k : k + 3])}' asks to move a block to a "
                "place; the planner can only stack one block on another",
                corrections=corrections,
                unknown_words=tuple(unknown),
            )
    # more than one block to move, all the blocks
    for m in ments:
        if (m.plural and not m.negated) or m.joined_and:
            return Parse(
                "unsupported",
                f"'{m.text}' is more than one block; the planner moves one block at a time, "
                "onto one other block: name each placement ('put red on blue, then green "
                "on red') or the tower's order ('build a tower with blue at the bottom, then "
                "red, then green')",
                corrections=corrections,
                unknown_words=tuple(unknown),
            )
    # -- the roles ---------------------------------------------------------------------
    sizes = [s for m in ments for s in m.sizes]
    on_places = [m for m in ments if m.rel == "on" and not m.pronoun]
    to_places = [m for m in ments if m.rel == "to" and not m.pronoun and (m.colours or m.props or m.reflexive)]
    places_all = on_places or to_places
    pos_places = [m for m in places_all if not m.negated]
    neg_places = [m for m in places_all if m.negated]
    if len(pos_places) > 1:
        # a correction between them ("on green, no, on blue") keeps the last one
        corrected = []
        for a, b in zip(pos_places, pos_places[1:]):
            between = words[a.end : b.start]
            if any(x in _CORRECTION for x in between) or toks[b.start].clause != toks[a.start].clause:
                corrected.append(a)
        keep = [m for m in pos_places if m not in corrected]
        if len(keep) > 1:
            picks_between = [m for m in ments if m not in places_all and pos_places[0].end <= m.start and not m.pronoun]
            if picks_between:
                return Parse(
                    "unsupported",
                    "the instruction asks for more than one stacking; the planner moves one block at a time",
                    corrections=corrections,
                    unknown_words=tuple(unknown),
                )
            return Parse(
                "ambiguous",
                "it names more than one block to put the block on: " + ", ".join(f"'{m.text}'" for m in keep),
                corrections=corrections,
                unknown_words=tuple(unknown),
                pick=_pick_ref(ments, places_all),
                place=Reference(
                    colour_words=tuple(c for m in keep for c in m.colours), text=" / ".join(m.text for m in keep)
                ),
            )
        neg_places = neg_places + corrected
        pos_places = keep
    pick_cands = [m for m in ments if m not in places_all and not m.pronoun and not m.reflexive]
    pos_picks = [m for m in pick_cands if not m.negated]
    neg_picks = [m for m in pick_cands if m.negated]
    if not pos_places:
        # no place said
        if neg_places and (pos_picks or any(m.pronoun for m in ments)):
            return Parse(
                "unsupported" if not has_stack_verb else "ambiguous",
                "the instruction only says where the block should not go; say which block it should be put on",
                corrections=corrections,
                unknown_words=tuple(unknown),
                pick=_pick_ref(ments, places_all),
                place=Reference(
                    unspecified=True, exclude=tuple(c for m in neg_places for c in m.colours), text="(not said)"
                ),
            )
        named = [m for m in pos_picks if m.colours]
        colours_named = list(dict.fromkeys(c for m in named for c in m.colours))
        if (
            not has_stack_verb
            and not has_pick_verb
            and len(named) == 2
            and len(colours_named) == 2
            and all(len(m.colours) == 1 for m in named)
        ):
            return Parse(
                "ambiguous",
                "two blocks are named without saying which goes on which",
                pick=Reference(colour_words=(colours_named[0],), text=named[0].text),
                place=Reference(colour_words=(colours_named[1],), text=named[1].text),
                both_orders=True,
                corrections=corrections,
                unknown_words=tuple(unknown),
                model_readable=all(c in COLOURS for c in colours_named),
            )
        if not has_stack_verb and not has_pick_verb and len(named) >= 2 and len(colours_named) == 1:
            return Parse(
                "impossible",
                f"'{colours_named[0]}' is named {len(named)} times: a block cannot be stacked on itself",
                corrections=corrections,
                unknown_words=tuple(unknown),
            )
        if unknown:
            return Parse(
                "unknown",
                f"the instruction does not say where the block should go, and {_meaningless(unknown)}",
                unknown_words=tuple(unknown),
                corrections=corrections,
            )
        if has_pick_verb or has_stack_verb:
            return Parse(
                "unsupported",
                "the instruction does not say which block to put it on (picking a block "
                "up alone is not something the planner does); say, for example, "
                "'put red on blue'",
                corrections=corrections,
            )
        return Parse(
            "unsupported",
            "that is not an instruction to stack a block; say which block goes on which, for example 'put red on blue'",
            corrections=corrections,
        )
    place_m = pos_places[-1]
    place_excl = [c for m in neg_places for c in m.colours]
    both = [c for c in place_m.colours if c in place_excl]
    if both:  # "put red on blue, not on blue"; "don't put red on blue, put green on blue"
        return Parse(
            "unsupported",
            f"'{both[0]}' is named both as the block to put it on and as one not to put a "
            "block on; nothing will move; say only the placement to do, for example 'put "
            f"green on {both[0]}'",
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    if place_m.reflexive:
        pick_ref = _pick_ref(ments, places_all)
        return Parse(
            "impossible",
            f"'{place_m.text}' is the block being moved: a block cannot be stacked on itself",
            pick=pick_ref,
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    # the pick: the first positive non-place mention; a pronoun refers back to it
    pick_excl = [c for m in neg_picks for c in m.colours]
    if len(pos_picks) > 1:
        cols = [tuple(m.colours) for m in pos_picks if m.colours]
        distinct = list(dict.fromkeys(cols))
        if len(distinct) > 1:
            # "pick up red, ... put it on blue" names red once; two different named picks are two readings
            return Parse(
                "ambiguous",
                "more than one block could be the one to move: " + ", ".join(f"'{m.text}'" for m in pos_picks),
                pick=Reference(
                    colour_words=tuple(dict.fromkeys(c for m in pos_picks for c in m.colours)),
                    text=" / ".join(m.text for m in pos_picks),
                ),
                place=_ref(place_m, place_excl),
                corrections=corrections,
                unknown_words=tuple(unknown),
            )
    if pos_picks:
        pick_m = pos_picks[0]
        pick = _ref(pick_m, pick_excl)
        if pick_m.negated and not pick_m.colours:
            pick = Reference(unspecified=True, exclude=tuple(pick_excl), text=pick_m.text)
    else:
        pron = [m for m in ments if m.pronoun]
        antecedent = [m for m in neg_picks if m.colours]
        if antecedent and pron:  # "don't put red on green, put it on blue"
            pick = Reference(colour_words=tuple(antecedent[0].colours), text=antecedent[0].text)
            pick_excl = []
        else:
            pick = Reference(unspecified=True, exclude=tuple(pick_excl), text=pron[0].text if pron else "(not said)")
    # negated colours inside the pick mention ("the block that is not red")
    if pos_picks and pos_picks[0].negated and pos_picks[0].colours and not pos_picks[0].props:
        pick = Reference(unspecified=True, exclude=tuple(pos_picks[0].colours), text=pos_picks[0].text)
    place = _ref(place_m, place_excl)
    if sizes:
        return Parse(
            "impossible",
            f"'{sizes[0]}' does not tell the blocks apart: they are four equal cubes that differ only in colour",
            pick=pick,
            place=place,
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    # unknown words that could change the meaning: inside a mention, or where the verb is
    mods = [u for m in ments for u in m.unknown_mods]
    verb_slot = not positive_verbs and not [m for m in ments if m.rel == "on" and m.start == 1]
    core = set(range(min(m.start for m in ments), place_m.end))
    unk_core = [toks[k].said for k in core if toks[k].cls == "unknown"]
    explicit = pick.explicit and place.explicit and not pick.exclude and not place.exclude
    risky = mods or unk_core or (unknown and (verb_slot or not explicit))
    if unknown and risky:
        return Parse(
            "unknown",
            f"{_meaningless(unknown)} and could change which block "
            "is meant; say it with the block colours, for example 'put red on blue'",
            pick=pick,
            place=place,
            unknown_words=tuple(unknown),
            corrections=corrections,
        )
    readable = (
        all(c in COLOURS for c in pick.colour_words + place.colour_words)
        and not place_excl
        and not pick_excl
        and not neg_places
        and not unknown
        and not symbols
    )
    return Parse(
        "stack",
        "",
        pick=pick,
        place=place,
        unknown_words=tuple(unknown),
        corrections=corrections,
        model_readable=readable,
    )


_VERB_CLASSES = ("verb_stack", "verb_pick", "verb_bad")
_NOT = frozenset({"not", "never"})  #: negate a verb after them in its clause, in any form
#: ... and so do these ("i forbid you to put red on blue", "quit trying to put ...")
_FORBID = frozenset({"forbid", "forbids", "forbidden", "prohibit", "prohibited", "refuse", "quit"})
#: negate a verb after them in its clause when it is said in its -ing form ("no stacking
#: red on blue", "avoid putting", "refrain from putting"); "no put red on blue" is a correction
_GERUND_NOT = frozenset(
    {"no", "avoid", "avoiding", "without", "cease", "refrain", "prevent", "forget", "skip", "bother"}
)  # ("quit", "forbid": _FORBID, before any form)


_NO_BEFORE_BLOCK = frozenset({"no", "not", "never", "avoid"})  #: "..., no red on blue": that placement is forbidden
_LEAD_FILLER = frozenset({"please", "ok", "okay", "and", "but", "so", "also", "just"})


def _forbidding_at(toks: list[_Tok], c: int) -> int | None:
    """Where clause ``c`` forbids a placement by naming it after "no", "not", "never" or
    "avoid" ("no red on blue", "... but no red on blue please"): the index of that word,
    when a block follows it directly and the clause goes on to say "on <block>"; else None."""
    ks = [k for k, t in enumerate(toks) if t.clause == c]
    for i, k in enumerate(ks[:-1]):
        if toks[k].word in _NO_BEFORE_BLOCK and toks[ks[i + 1]].cls == "colour":
            rest = [toks[j] for j in ks[i + 2 :]]
            on = next((j for j, t in enumerate(rest) if t.cls == "rel_on"), None)
            if on is not None and any(t.cls == "colour" for t in rest[on + 1 :]):
                return k
    return None


def _negate_forbidden_placements(toks: list[_Tok], ments: list["_Mention"], negated_verbs: list[_Tok]) -> None:
    """Mark as negated every block mention that a clause names only to forbid it: the
    mentions after a negated verb in its clause ("put green on yellow, don't put red on
    blue": neither red nor blue is asked for) and those of a clause that starts by
    forbidding a placement ("put green on yellow, no red on blue")."""
    after: dict[int, int] = {}
    for t in negated_verbs:
        k = toks.index(t)
        after[t.clause] = min(after.get(t.clause, k), k)
    for c in {t.clause for t in toks}:
        k = _forbidding_at(toks, c)
        if k is not None:
            after[c] = min(after.get(c, k), k)
    for m in ments:
        c = toks[m.start].clause
        if c in after and m.start > after[c]:
            m.negated = True


def _taken_back(toks: list[_Tok], corrections: dict[str, str], unknown: list[str], text: str) -> Parse | None:
    """The refusal of an instruction taken back at its end ("red on blue? no", "put red on
    blue... wait, cancel that", "..., no, don't", "build a tower ... . never mind"), else
    None: the last clause (of several) holds only take-back words and filler, with a cue
    among them; "don't wait", "don't stop", "don't forget" urge rather than take back, and
    a lone "no?" after a request is a tag question ("you can put red on blue, no?")."""
    if not toks or toks[-1].clause == toks[0].clause:
        return None
    tail = [t for t in toks if t.clause == toks[-1].clause]
    # each word as read, or as typed when only that is one of these ("hell" is not "help" here)
    last = [t.said if t.word not in _TAKE_BACK_ANY and t.said in _TAKE_BACK_ANY else t.word for t in tail]
    if not set(last) <= _TAKE_BACK_ANY:
        return None
    if last == ["no"] and text.rstrip().endswith("?"):
        return None
    negated = {i + 1 for i, w in enumerate(last) if w in ("not", "never")}
    cues = [
        w
        for i, w in enumerate(last)
        if (w in _TAKE_BACK_CUE and not (w in _URGED and i in negated))
        or (w in ("not", "never") and not (i + 1 < len(last) and last[i + 1] in _URGED))
    ]
    if not cues:
        return None
    said_last = " ".join(t.said for i, t in enumerate(tail) if i == 0 or t.said != tail[i - 1].said)  # "don't" once
    return Parse(
        "unsupported",
        f"the instruction takes back what it asks ('{said_last}' at its end); nothing "
        "will move; say what to do, for example 'put red on blue'",
        corrections=corrections,
        unknown_words=tuple(unknown),
    )


def _guarded(toks: list[_Tok], corrections: dict[str, str], unknown: list[str]) -> Parse | None:
    """The refusal of :func:`dreamplan.language.guards.refusal` as a Parse, or None."""
    from dreamplan.language.guards import refusal

    why = refusal(toks)
    if why is None:
        return None
    kind, reason, named = why
    return Parse(kind, reason, corrections=corrections, unknown_words=tuple(dict.fromkeys([*named, *unknown])))


def _verb_negated(toks: list[_Tok], k: int) -> bool:
    """Verb ``toks[k]`` stands under a negation: one of :data:`_NOT` or :data:`_FORBID`, or
    of :data:`_GERUND_NOT` before its -ing form, within the three words before it in its
    clause; or "no" right before a verb the planner cannot do ("no rush")."""
    t = toks[k]
    back = {toks[j].word for j in range(max(0, k - 3), k) if toks[j].clause == t.clause}
    if t.cls == "verb_bad" and k > 0 and toks[k - 1].word == "no" and toks[k - 1].clause == t.clause:
        return True  # "no rush", "no pushing": not a request to do it
    return bool(back & (_NOT | _FORBID)) or (t.said.endswith("ing") and bool(back & _GERUND_NOT))


def _clause_positive(toks: list[_Tok], m: _Mention) -> bool:
    """No negated verb in the clause of mention ``m``."""
    c = toks[m.start].clause
    return not any(
        t.clause == c and (t.word in _NOT or (t.cls in _VERB_CLASSES and _verb_negated(toks, k)))
        for k, t in enumerate(toks)
    )


def _ref(m: _Mention, exclude: list[str]) -> Reference:
    props = []
    for p in m.props:
        props.append(p)
    return Reference(
        colour_words=() if m.negated and not m.props else tuple(dict.fromkeys(m.colours)),
        properties=tuple(props),
        unspecified=m.unspecified and not m.colours and not m.props,
        exclude=tuple(dict.fromkeys(exclude + (m.colours if m.negated else []) + m.excluded)),
        text=m.text,
    )


def _pick_ref(ments: list[_Mention], places: list[_Mention]) -> Reference:
    cands = [m for m in ments if m not in places and not m.pronoun and not m.reflexive and not m.negated]
    if cands:
        return _ref(cands[0], [])
    return Reference(unspecified=True, text="(not said)")


#: the word before a quoted phrase that belongs to it ("in front of", "not put", "avoid putting")
_PHRASE_LEAD = frozenset({"in", "at", "to", "on", "its", "not", "never", "no", "avoid", "quit", "from", "without"})
_ARTICLES = frozenset({"the", "a", "an"})
#: a last clause of only these words, one of them from _TAKE_BACK_CUE, takes the
#: instruction back ("red on blue? no", "..., cancel that", "... never mind"; not "..., do it")
_TAKE_BACK = frozenset(
    {
        "no",
        "nope",
        "not",
        "wait",
        "cancel",
        "nevermind",
        "never",
        "mind",
        "scratch",
        "that",
        "forget",
        "it",
        "actually",
        "stop",
        "do",
        "oops",
    }
)  # "don't" is read as "do", "not"
_TAKE_BACK_CUE = frozenset(
    {"no", "nope", "wait", "cancel", "nevermind", "mind", "scratch", "forget", "stop", "oops", "nvm", "jk"}
)
#: words that may stand beside a take-back ("oh never mind", "forget it please", "no thanks", "not a chance")
_TAKE_BACK_FILLER = frozenset(
    {
        "please",
        "oh",
        "ugh",
        "hmm",
        "um",
        "uh",
        "sorry",
        "thanks",
        "thank",
        "you",
        "about",
        "one",
        "way",
        "hell",
        "chance",
        "a",
        "idea",
        "yet",
        "anymore",
        "need",
        "bother",
        "maybe",
        "let",
        "lets",
        "us",
        "s",
        "i",
        "that's",
        "now",
        "again",
        "then",
    }
)
_URGED = frozenset({"wait", "stop", "forget"})  #: "don't wait": go on
_TAKE_BACK_ANY = _TAKE_BACK | _TAKE_BACK_CUE | _TAKE_BACK_FILLER


def _phrase(toks: list[_Tok], t: _Tok) -> str:
    """The words around ``t`` as the person typed them: ``t`` and the two after it in its
    clause, with the articles before it and a word before those that belongs to the
    phrase ("in front of", "at the back of")."""
    k = toks.index(t)
    lo = k
    while lo > 0 and toks[lo - 1].word in _ARTICLES and toks[lo - 1].clause == t.clause:
        lo -= 1  # "the back of blue"
    if lo > 0 and toks[lo - 1].word in _PHRASE_LEAD and toks[lo - 1].clause == t.clause:
        lo -= 1  # "at the back of blue"
    return " ".join(x.said for x in toks[lo : k + 3] if x.clause == t.clause)


def _quote(words: list[str]) -> str:
    return ", ".join(f"'{w}'" for w in words)


def _meaningless(words: list[str]) -> str:
    """ "'florp' means nothing to the planner", or "'asdf', 'qwer' mean ..." for several."""
    return f"{_quote(words)} {'means' if len(words) == 1 else 'mean'} nothing to the planner"


# -- sequences ------------------------------------------------------------------------------
# An instruction of several placements is found before the one-placement parse: a
# tower description ("build a tower with blue at the bottom, then yellow, then red"),
# or clauses of which at least two say a placement (a block named and where it goes),
# joined by connectors ("then", "after that", "next", "finally", "followed by", "once
# that's done", ...), sentence ends, commas, colons, "and", or ordinals ("first ...,
# second ..."). Order words reorder: "Y after X-ing", "Y, but first X", "before X-ing, Y"
# (X is done first). Each clause is read by understand_one; "it" / "that one" / "the
# one you just placed" / "on top" after the first is the block the clause before
# moved. Anything else (a stepwise description, a correction) is left to
# understand_one, exactly as before; and no reading may leave out a placement clause
# the sentence contains (see _said_clauses).

#: words that say where a block goes in a tower: at the bottom, at the top
_TOWER_BOTTOM = frozenset({"bottom", "base", "foot", "lowest", "bottommost", "first"})
_TOWER_TOP = frozenset({"top", "summit", "highest", "topmost", "uppermost", "peak", "last"})
#: ordinals that start a new placement ("first red on blue, second green on red")
_ORDINAL_JOINS = frozenset({"second", "secondly", "third", "thirdly", "fourth", "fourthly", "2nd", "3rd", "4th"})
#: words that describe the task as a whole and name no block ("two stacks please:")
_STRUCTURE_WORDS = frozenset(
    {
        "two",
        "three",
        "four",
        "stack",
        "tower",
        "pile",
        "towers",
        "stacks",
        "piles",
        "separate",
        "different",
        "single",
        "following",
        "steps",
        "step",
        "order",
        "task",
        "plan",
        "instructions",
        "build",
        "make",
        "do",
        "this",
        "these",
        "here",
        "is",
        "are",
        "what",
        "want",
        "like",
        "need",
        "blocks",
        "cubes",
        "tall",
        "small",
    }
)
#: words of sequence instructions the one-placement lexicon lacks or reads otherwise
_SEQ_WORDS = frozenset(
    {
        "then",
        "after",
        "afterwards",
        "afterward",
        "next",
        "finally",
        "lastly",
        "followed",
        "once",
        "done",
        "tower",
        "stack",
        "bottom",
        "top",
        "ground",
        "up",
        "down",
        "all",
        "four",
        "every",
        "under",
        "below",
        "beneath",
        "underneath",
        "build",
        "make",
        "pile",
        "tall",
        "placed",
        "before",
        "two",
        "three",
        "secondly",
        "thirdly",
        "firstly",
        "towers",
        "stacks",
        "piles",
        "putting",
        "placing",
        "stacking",
        "step",
        "steps",
    }
    | _TOWER_BOTTOM
    | _TOWER_TOP
    | _ORDINAL_JOINS
)
#: connectors between placements (normalised words), longest first
_SEQ_CONNECTORS: tuple[tuple[str, ...], ...] = tuple(
    sorted(
        (
            ("and", "then", "finally"),
            ("and", "after", "that"),
            ("and", "after", "this"),
            ("once", "that", "is", "done"),
            ("once", "that's", "done"),
            ("when", "that's", "done"),
            ("when", "that", "is", "done"),
            ("one", "that's", "done"),
            ("one", "that", "is", "done"),
            ("after", "that"),  # "one": "once" mistyped
            ("after", "this"),
            ("after", "which"),
            ("and", "then"),
            ("then", "finally"),
            ("and", "finally"),
            ("and", "lastly"),
            ("and", "afterwards"),
            ("followed", "by"),
            ("once", "done"),
            ("afterwards",),
            ("afterward",),
            ("then",),
            ("finally",),
            ("lastly",),
            ("next",),
        ),
        key=len,
        reverse=True,
    )
)
#: connectors after which the part is done before the part said just before it ("A, but first B")
_SEQ_CONNECTORS_EARLIER: tuple[tuple[str, ...], ...] = (
    ("but", "before", "that"),
    ("but", "first"),
    ("before", "that"),
    ("before", "this"),
)
#: order words before a clause of their own ("after putting red on blue", "before you put ...", "once you've put")
_ORDER_MARKS = {"after": "after", "once": "after", "when": "after", "before": "before"}
#: words between an order word and the verb of its clause ("after you have put", "once you're done placing")
_ORDER_SUBJECT = frozenset(
    {
        "you",
        "you've",
        "youve",
        "you're",
        "we",
        "we've",
        "i",
        "i've",
        "have",
        "having",
        "are",
        "done",
        "finished",
        "with",
        "ve",
    }
)
_SENTENCE_END = {".", ";", "!", "?", "..."}
_CORRECTION_START = {
    "no",
    "not",
    "actually",
    "sorry",
    "wait",
    "instead",
    "rather",
    "oops",
    "correction",
    "mean",
    "meant",
    "scratch",
}
#: words that take back what was said before them ("put red on green, no, red on blue")
_RETRACT = frozenset(
    {"no", "actually", "sorry", "wait", "oops", "correction", "mean", "meant", "scratch", "nope", "instead"}
)
#: a pronoun for the block placed just before, after an "on" word (said text, lower case)
_PRONOUN_PLACE = re.compile(
    r"\b(?:on|onto|upon|atop|over|above)\s+(?:the\s+)?(?:top\s+of\s+)?"
    r"(?P<pron>the\s+(?:one|block|cube|box|piece)\s+(?:that\s+)?you\s+(?:just\s+)?(?:placed|put\s+down|put|moved|"
    r"stacked|set\s+down|set)|the\s+(?:last|previous)\s+(?:one|block|cube)|that\s+one|this\s+one|it|that|this)\b"
)
#: the top of what was just built, after the first placement ("then green on top", "on top of the stack")
_TOP_PLACE = re.compile(
    r"\b(?:on|onto|at|to|atop)\s+(?:the\s+)?(?:very\s+)?"
    r"(?P<pron>top(?:\s+of\s+(?:the\s+)?(?:stack|tower|pile|them|those|everything))?)\b(?!\s+of\b)"
)
_PRONOUN_WORDS = {"it", "that", "this", "them", "(not said)", ""}
_ORDER_UP = (
    ("from", "the", "bottom", "up"),
    ("from", "the", "ground", "up"),
    ("bottom", "to", "top"),
    ("bottom", "up"),
    ("ground", "up"),
    ("from", "the", "bottom"),
    ("from", "bottom"),
    ("lowest", "to", "highest"),
    ("bottom", "first"),
    ("base", "up"),
    ("from", "the", "base"),
)
_ORDER_DOWN = (
    ("from", "the", "top", "down"),
    ("top", "to", "bottom"),
    ("top", "down"),
    ("from", "the", "top"),
    ("from", "top"),
    ("highest", "to", "lowest"),
    ("top", "first"),
)
_ALL_WORDS = {"all", "every", "four"}
#: a list of a tower's blocks in the order of building: "red, then green, then blue", "first red, ..."
_LISTED_IN_ORDER = frozenset(
    {
        "then",
        "next",
        "after",
        "afterwards",
        "followed",
        "first",
        "finally",
        "lastly",
        "last",
        "second",
        "third",
        "fourth",
    }
)
#: filler words that may say where or which, not allowed around a tower of all four
_PLACE_FILLER = frozenset(
    {
        "right",
        "there",
        "here",
        "where",
        "down",
        "over",
        "hand",
        "gripper",
        "claw",
        "fingers",
        "before",
        "after",
        "which",
        "who",
        "whose",
        "what",
        "whats",
        "how",
        "why",
        "when",
    }
)
#: what negates or restricts a request, as typed ("don't stack the blocks", "all except red")
_NEG_SAID = frozenset(_NEG | {c for c, full in _CONTRACTIONS.items() if "not" in full.split()})
#: the only words a tower of all four said without its whole order may hold besides the colours
#: and the words of a place in the tower: anything else ("on the left", "the small ones",
#: "in a row") restricts or changes the request, which the conventional order would drop
_ALL_FOUR_WORDS = frozenset(
    {
        "stack",
        "pile",
        "up",
        "the",
        "all",
        "four",
        "every",
        "block",
        "blocks",
        "cube",
        "cubes",
        "box",
        "boxes",
        "into",
        "in",
        "a",
        "one",
        "single",
        "tower",
        "please",
        "can",
        "could",
        "would",
        "will",
        "you",
        "of",
        "them",
        "together",
        "on",
        "top",
        "each",
        "other",
        "now",
        "just",
        "i",
        "want",
        "like",
        "to",
        "make",
        "build",
        "with",
        "at",
        "and",
        "then",
        "it",
        "goes",
        "go",
        "should",
        "be",
        "let",
        "lets",
        "us",
        "kindly",
        "thanks",
        "thank",
        "for",
        "me",
        "that",
        "is",
        "as",
        "put",
        "place",
        "set",
        "tall",
        "high",
        "piece",
        "pieces",
        "cubes",
        "bricks",
        "brick",
        "ones",
        "boxs",
        "ahead",
        "ok",
        "okay",
        "robot",
        "hey",
        "alright",
        "id",
        "blue",
        "red",
        "green",
        "yellow",
    }
)
_BLOCK_NOUNS = ("blocks", "cubes", "boxes")  #: "stack the blocks": all of them
#: a reference to the block placed just before, for reading a clause on its own
_PREVIOUS = Reference(text="(the block placed before)", previous=True)


@dataclass
class _SeqTok:
    said: str  # as written (lower case, accents stripped)
    norm: str  # typo-corrected for finding the structure
    punct: bool


@lru_cache(maxsize=4096)
def _seq_norm(word: str) -> str:
    """``word`` as the structure of a sequence reads it: a word of ``_SEQ_WORDS`` it is a
    typo of (the same limits as :func:`_correct`), else the lexicon's correction."""
    if (
        word in COLOURS
        or word in _SEQ_WORDS
        or word in LEXICON
        or not word.isalpha()
        or len(word) <= 2
        or _COLOUR_SUFFIX.match(word)
        or colour_name_rgb(word) is not None
    ):
        return word
    limit = 1 if len(word) <= 6 else 2
    best: tuple[int, str] | None = None
    for cand in sorted(_SEQ_WORDS):
        if abs(len(cand) - len(word)) > limit:
            continue
        if len(word) <= 3 and not (len(cand) == len(word) + 1 or sorted(cand) == sorted(word)):
            continue
        d = edit_distance(word, cand)
        if d <= limit and (best is None or d < best[0]):
            best = (d, cand)
    if best is not None:
        return best[1]
    return _correct(word) or word


def _seq_tokens(text: str) -> list[_SeqTok]:
    plain = _apostrophes(_strip_accents(text).lower())
    plain = re.sub(r"\s--?\s|--", " , ", plain).replace("-", " ")
    out = []
    for m in re.finditer(r"[a-z0-9']+|\.\.\.|[,;:.!?()&]", plain):
        w = m.group(0)
        if w == "&":
            out.append(_SeqTok(w, "and", False))
        elif w[0].isalnum() or w[0] == "'":
            w2 = w.strip("'")
            if w2:
                out.append(_SeqTok(w2, _seq_norm(w2), False))
        else:
            out.append(_SeqTok(w, w, True))
    return out


def _said(toks: list[_SeqTok]) -> str:
    return " ".join(t.said for t in toks).strip(" ,")


def _has(words: list[str], phrase: tuple[str, ...]) -> bool:
    n = len(phrase)
    return any(tuple(words[i : i + n]) == phrase for i in range(len(words) - n + 1))


@dataclass
class _Part:
    """The words between two connectors, and how the part is joined to the one before:
    ``then`` (a connector, a sentence end, or the first part), ``earlier`` (done before
    the part said just before it: "A after B-ing", "A, but first B"), ``lead_after``
    ("after B-ing, A": in the order said), ``lead_before`` ("before B-ing, A": A first),
    ``before`` ("A before B-ing": in the order said)."""

    toks: list[_SeqTok]
    join: str = "then"


def _verb_next(toks: list[_SeqTok], i: int) -> int | None:
    """The index of the stacking verb an order word at ``i`` leads to ("after (you have)
    put(ting)"), or None when the order word does not start a clause of its own."""
    j = i + 1
    while j < len(toks) and not toks[j].punct and toks[j].norm in _ORDER_SUBJECT:
        j += 1
    if j >= len(toks) or toks[j].punct:
        return None
    w = toks[j].norm
    named = w in COLOURS and j == i + 1  # "green on red after red on blue"
    return j if w in _VERB_STACK or _lemma(w) in _VERB_STACK or named else None


def _split_connectors(toks: list[_SeqTok]) -> list[_Part]:
    """The parts between connectors, order words and sentence ends."""
    parts: list[_Part] = [_Part([])]
    i = 0
    while i < len(toks):
        t = toks[i]
        if t.punct and t.said in _SENTENCE_END:
            parts.append(_Part([]))
            i += 1
            continue
        if not t.punct:
            words = [x.norm for x in toks[i : i + 4]]
            hit = next((c for c in _SEQ_CONNECTORS if tuple(words[: len(c)]) == c), None)
            if hit == ("next",):
                before = toks[i - 1] if i > 0 else None
                after = toks[i + 1].norm if i + 1 < len(toks) else ""
                if not (before is None or before.punct or before.norm == "and") or after == "to":
                    hit = None
            earlier = next((c for c in _SEQ_CONNECTORS_EARLIER if tuple(words[: len(c)]) == c), None)
            if earlier is not None and (hit is None or len(earlier) > len(hit)):
                parts.append(_Part([], "earlier"))
                i += len(earlier)
                continue
            if hit is not None:
                parts.append(_Part([]))
                i += len(hit)
                continue
            verb = _verb_next(toks, i) if t.norm in _ORDER_MARKS else None
            if verb is not None:
                lead = _empty_part(parts[-1].toks)
                kind = _ORDER_MARKS[t.norm]
                if lead:
                    parts[-1] = _Part([], "lead_" + kind)
                else:
                    parts.append(_Part([], "earlier" if kind == "after" else "before"))
                i = verb
                continue
        parts[-1].toks.append(t)
        i += 1
    return [p for p in parts if any(not t.punct for t in p.toks)]


def _empty_part(toks: list[_SeqTok], header: bool = False) -> bool:
    """Only politeness and filler ("thanks", "please", "for me", "step 1"); in a
    ``header`` (what comes before the first placement) also words about the task as a
    whole that name no block ("two stacks please:", "here is what I want:")."""
    allowed = _FILLER | _CHAT | _POLITE_ASK | {"step"} | (_STRUCTURE_WORDS if header else set())
    return all(t.punct or t.norm in allowed or t.norm.isdigit() for t in toks) and not _retracts(toks)


def _offers_choice(toks: list[_SeqTok]) -> bool:
    """The piece starts with "or" ("put red on blue, or green on red"): a choice, not a
    placement more."""
    first = next((t for t in toks if not t.punct), None)
    return first is not None and first.norm in ("or", "either", "alternatively", "otherwise")


def _retracts(toks: list[_SeqTok]) -> bool:
    """A word that takes back what was said before ("no", "actually", "sorry", "I mean")."""
    return any(not t.punct and t.norm in _RETRACT for t in toks)


@dataclass
class _Placement:
    parse: Parse
    pick: Reference
    place: Reference
    text: str


def _is_pronoun(m: "re.Match[str]", text: str) -> bool:
    """A match of ``_PRONOUN_PLACE`` stands for a block ("on it", "on that one"), not a
    determiner ("on that green cube", "on this block")."""
    if m.group("pron") not in ("that", "this", "that one", "this one"):
        return True
    after = text[m.end("pron") :].split()
    nxt = after[0] if after else ""
    if m.group("pron") in ("that one", "this one"):  # "that one's top" is rare; "that one block" is not a pronoun
        return nxt not in _NOUNS
    return not (
        nxt in COLOURS
        or nxt in _NOUNS
        or nxt in _PLURAL_NOUNS
        or nxt in _PROPERTY
        or nxt in _SIZE_SHAPE
        or nxt in _COLOUR_MODIFIERS
        or _COLOUR_SUFFIX.match(nxt)
        or (nxt.isalpha() and len(nxt) > 2 and colour_name_rgb(nxt) is not None)
        or nxt == "one"
    )


def _placement_part(
    toks: list[_SeqTok], prev: Reference | None, prev_place: Reference | None = None
) -> _Placement | Parse:
    """One part read as a placement (a block named and where it goes), or its parse when
    it is not one. ``prev``, ``prev_place``: the pick and the place of the placement
    before (None for the first)."""
    text = _said(toks)
    if toks and toks[0].norm in _CORRECTION_START:
        return _understand_one(text)
    place_override = None
    extra: dict[str, str] = {}
    if prev is not None:
        # the pronoun found in the typo-corrected words ("on taht one", "the one you juts placed")
        fixed = _said([_SeqTok(t.norm if t.said not in LEXICON else t.said, t.norm, t.punct) for t in toks])
        m = next((x for x in _PRONOUN_PLACE.finditer(fixed) if _is_pronoun(x, fixed)), None)
        top = _TOP_PLACE.search(fixed) if m is None else None
        if m is not None or top is not None:
            if m is not None:
                pron = m.group("pron")
                text = fixed[: m.start("pron")] + "the block" + fixed[m.end("pron") :]
            else:
                pron = top.group("pron")
                text = fixed[: top.start()] + "on the block" + fixed[top.end() :]
            extra = {
                t.said: t.norm
                for t in toks
                if not t.punct
                and t.said not in LEXICON
                and t.norm != t.said
                and re.search(rf"\b{re.escape(t.norm)}\b", fixed)
            }
            place_override = Reference(
                colour_words=prev.colour_words if prev.explicit else (), text=pron, previous=True
            )
    p = _understand_one(text)
    if extra:
        p = replace(p, corrections={**p.corrections, **extra})
    if p.kind not in ("stack", "ambiguous") or p.pick is None or p.place is None or p.both_orders:
        return p
    place = place_override or p.place
    if p.pick.unspecified and p.pick.text in _PRONOUN_WORDS:
        again = prev is not None and prev.explicit and p.pick.text in _PRONOUNS and not place.unspecified
        if (
            again
            and not (prev_place is not None and place.colour_words == prev_place.colour_words)
            and not any(t.norm in ("instead", "rather") for t in toks)
        ):
            # "put red on blue, then put it on green": the block just placed, moved again (not "move red to
            # blue, then put it on blue", one placement in two steps; not "..., then put it on green instead")
            return _Placement(p, prev, place, text)
        return p  # "pick red up, then put it down on blue": a step of one placement, not a new one
    if place.unspecified and not place.previous:
        return p
    return _Placement(p, p.pick, place, text)


def _cuts(toks: list[_SeqTok]) -> list[int]:
    """Where a part may be cut between two placements: a comma or colon, "and" /
    "plus", an ordinal starting a clause ("..., second green on red"), a number ("1)")."""
    out = []
    for k, t in enumerate(toks):
        before = toks[k - 1] if k > 0 else None
        if t.punct and t.said in (",", ":", "(", ")"):
            out.append(k)
        elif not t.punct and t.norm in ("and", "plus") and 0 < k < len(toks) - 1:
            out.append(k)
        elif not t.punct and t.norm.isdigit():
            out.append(k)  # "1) red on blue 2) green on red"
        elif (
            not t.punct
            and t.norm in _ORDINAL_JOINS
            and (before is None or before.punct or before.norm in ("and", "then"))
        ):
            out.append(k)
    return out


def _segments(toks: list[_SeqTok]) -> list[list[_SeqTok]]:
    """``toks`` cut at every cut point (the cut words left out), empty pieces dropped."""
    bounds = [-1, *_cuts(toks), len(toks)]
    segs = [toks[a + 1 : b] for a, b in zip(bounds, bounds[1:])]
    return [s for s in segs if any(not t.punct for t in s)]


def _split_joins(toks: list[_SeqTok], header: bool = False) -> list[list[_SeqTok]]:
    """``toks`` cut into the most whole placements it holds ("red on blue, green on red",
    "put red on blue and yellow on green", "first red on blue, second green on red"):
    every piece a placement or only filler, fewest cuts among the best; ``[toks]``
    when no such cutting has two placements. A piece that takes back what came before
    ("no", "actually") stops the cutting: the correction is read as one placement.
    ``header``: ``toks`` start the instruction (a first piece may describe the task)."""
    cuts = _cuts(toks)
    if not cuts:
        return [toks]
    starts = [0] + [c + 1 for c in cuts]
    ends = cuts + [len(toks)]
    memo: dict[int, tuple[int, int, list[list[_SeqTok]]] | None] = {}

    def value(seg: list[_SeqTok], first: bool) -> int | None:
        if not any(not t.punct for t in seg):
            return 0
        if _retracts(seg) or _offers_choice(seg):
            return None
        if _empty_part(seg, header and first):
            return 0
        return 1 if isinstance(_placement_part(seg, _PREVIOUS), _Placement) else None

    def best(s: int) -> tuple[int, int, list[list[_SeqTok]]] | None:
        """(placements, -cuts, pieces) of the best cutting of toks[s:]."""
        if s in memo:
            return memo[s]
        out = None
        for e in ends:
            if e < s:
                continue
            seg = toks[s:e]
            v = value(seg, s == 0)
            if v is None:
                continue
            if e == len(toks):
                cand = (v, 0, [seg] if v else [])
            else:
                rest = best(e + 1)
                if rest is None:
                    continue
                cand = (v + rest[0], rest[1] - 1, ([seg] if v else []) + rest[2])
            if out is None or cand[:2] > out[:2]:
                out = cand
        memo[s] = out
        return out

    got = best(starts[0])
    if got is None or got[0] < 2:
        return [toks]
    return got[2]


def _merge(parses: list[Parse]) -> tuple[dict[str, str], tuple[str, ...]]:
    corrections: dict[str, str] = {}
    unknown: list[str] = []
    for p in parses:
        corrections.update(p.corrections)
        unknown += list(p.unknown_words)
    return corrections, tuple(dict.fromkeys(unknown))


def _too_many(n: int, what: str) -> str:
    return (
        f"{what} asks for {n} placements; the planner does at most {MAX_PLACEMENTS} in one instruction "
        f"(a tower of all four blocks); say the first {MAX_PLACEMENTS} and the rest afterwards"
    )


_ORDER_HELP = "say the placements in the order to do them, for example 'put red on blue, then green on red'"


def _in_order(parts: list[_Part]) -> list[list[_SeqTok]] | str:
    """The pieces of ``parts`` in the order to do them, or why that order is not clear.
    "A after B" / "A, but first B": B then A; "before B, A": A then B; "after B, A" and
    "A before B": as said. An order word may only move a single placement past a
    single placement ("A and C after B" could mean B before A or only before C)."""
    out: list[list[_SeqTok]] = []
    sizes: list[int] = []  # pieces of each part in out, in order
    moved = False
    for k, part in enumerate(parts):
        if _empty_part(part.toks, k == 0):
            continue
        pieces = [q for j, q in enumerate(_split_joins(part.toks, k == 0)) if not _empty_part(q, k == j == 0)]
        pieces = pieces or [part.toks]
        if part.join == "earlier":
            if not out or moved or len(pieces) != 1 or sizes[-1] != 1:
                return (
                    f"the order of '{_said(part.toks)}' against the rest of the instruction is not clear; "
                    + _ORDER_HELP
                )
            out.insert(len(out) - 1, pieces[0])
            sizes[-1] += 1
            moved = True
            continue
        if part.join == "lead_before":
            if len(pieces) != 2 or moved:
                return f"the order of 'before {_said(part.toks)}' is not clear; " + _ORDER_HELP
            pieces = pieces[::-1]
            moved = True
        out += pieces
        sizes.append(len(pieces))
    return out


def _understand_sequence(text: str) -> Parse | None:
    """The parse of an instruction of several placements, or None when it is not one."""
    toks = _seq_tokens(text)
    words = [t.norm for t in toks if not t.punct]
    tower = _tower(text, toks, words)
    if tower is not None:
        return tower
    parts = _split_connectors(toks)
    if len(parts) < 2 and not _cuts(toks):
        return None
    ordered = _in_order(parts)
    if isinstance(ordered, str):
        clauses = _said_clauses(text)
        if len(clauses) < 2:
            return None
        return Parse("unsupported", ordered)
    pieces: list[list[_SeqTok]] = []
    results: list[_Placement | Parse] = []
    prev: Reference | None = None
    prev_place: Reference | None = None
    for k, piece in enumerate(ordered):
        cue = next((t for t in piece if not t.punct), None)
        if (
            k > 0
            and cue is not None
            and cue.norm in _RETRACT
            and isinstance(results[-1], _Placement)
            and isinstance(_placement_part([t for t in piece if t is not cue], prev), _Placement)
        ):
            # "1) red on blue 2) oops green on red", "..., then sorry green on red": the next step, or the one
            # before taken back? (it was read as the last placement alone)
            return Parse(
                "unsupported",
                f"part {k + 1} of the instruction ('{_said(piece)}') starts with "
                f"'{cue.said}': a next placement, or one taken back? nothing will move; "
                f"{_ORDER_HELP}",
            )
        got = _placement_part(piece, prev, prev_place)
        pieces.append(piece)
        results.append(got)
        prev = got.pick if isinstance(got, _Placement) else None
        prev_place = got.place if isinstance(got, _Placement) else None
    placements = [r for r in results if isinstance(r, _Placement)]
    if len(placements) < 2:
        return None
    parses = [r.parse if isinstance(r, _Placement) else r for r in results]
    corrections, unknown = _merge(parses)
    for k, r in enumerate(results, 1):
        if not isinstance(r, _Placement):
            kind = r.kind if r.kind in ("unsupported", "unknown", "impossible") else "unsupported"
            why = r.reason or "it does not say which block goes on which"
            return Parse(
                kind,
                f"part {k} of the instruction ('{_said(pieces[k - 1])}') is not a placement the planner can do: {why}",
                corrections=corrections,
                unknown_words=unknown,
            )
    if len(placements) > MAX_PLACEMENTS:
        return Parse(
            "unsupported", _too_many(len(placements), "the instruction"), corrections=corrections, unknown_words=unknown
        )
    for k, r in enumerate(placements, 1):
        if r.parse.kind == "ambiguous":  # e.g. two blocks named for one role: the clause's own reason
            return Parse(
                "ambiguous",
                f"placement {k} ('{r.text}'): {r.parse.reason}",
                pick=placements[0].pick,
                place=placements[0].place,
                then=tuple((x.pick, x.place) for x in placements[1:]),
                corrections=corrections,
                unknown_words=unknown,
                model_readable=False,
            )
    readable = all(r.parse.model_readable for r in placements)
    return Parse(
        "stack",
        "",
        pick=placements[0].pick,
        place=placements[0].place,
        then=tuple((r.pick, r.place) for r in placements[1:]),
        corrections=corrections,
        unknown_words=unknown,
        model_readable=readable,
    )


def _on_pairs(text: str) -> list[str]:
    """Every "<block> on <block>" the words say, whatever joins them ("red on blue 2
    green on red": two): a block named (by colour or property) followed by an "on"
    relation to a block (named, or "it"), not negated; a pair after a word that takes
    back ("no", "sorry") replaces the pair before it."""
    toks, _, _, _ = _tokens(text)
    _label(toks)
    ments = _related_mentions(toks)
    out: list[str] = []
    pick: _Mention | None = None
    last_end = 0
    for m in ments:
        named = bool(m.colours or m.props) and not m.plural and not m.joined_and
        if m.rel == "on" and not m.negated and (named or m.pronoun) and pick is not None:
            taken_back = out and any(t.word in _RETRACT for t in toks[last_end : pick.start])
            if taken_back:
                out.pop()
            out.append(f"{pick.text} on {m.text}")
            pick, last_end = None, m.end
        elif m.rel is None and named and not m.negated:
            pick = m
    return out


def _said_clauses(text: str) -> list[str]:
    """Every placement clause ``text`` says and does not take back: the text cut at
    every connector, order word, sentence end, comma, colon, "and" and ordinal, each
    piece read on its own (a pronoun or "on top" as the block placed before); a piece
    with a word that takes back ("no", "actually", "sorry", "I mean") drops the clause
    before it."""
    out: list[str] = []
    for part in _split_connectors(_seq_tokens(text)):
        for seg in _segments(part.toks):
            if _retracts(seg) and out:
                out.pop()
            if isinstance(_placement_part(seg, _PREVIOUS), _Placement) or (
                _offers_choice(seg) and isinstance(_placement_part(seg[1:], _PREVIOUS), _Placement)
            ):
                out.append(_said(seg))
    return out


def _order_said(words: list[str], phrases: tuple[tuple[str, ...], ...]) -> bool:
    """One of ``phrases`` (an order of the whole tower: "from the bottom", "top to
    bottom") is in ``words``, not as a place ("from the top of the blue one")."""
    for ph in phrases:
        n = len(ph)
        for i in range(len(words) - n + 1):
            if tuple(words[i : i + n]) == ph and (i + n >= len(words) or words[i + n] != "of"):
                return True
    return False


def _blanked(words: list[str], phrases: tuple[tuple[str, ...], ...]) -> list[str]:
    """``words`` with every occurrence of ``phrases`` replaced by empty strings."""
    out = list(words)
    for ph in sorted(phrases, key=len, reverse=True):
        n = len(ph)
        for i in range(len(out) - n + 1):
            if tuple(out[i : i + n]) == ph:
                out[i : i + n] = [""] * n
    return out


def _tower_tag(words: list[str]) -> str:
    """Where the words after a block in a tower description put it: "bottom", "top",
    "on" (on the one before), "under" (under the one before) or "" (not said). The
    bottom is also the base, the foot, the lowest, first; the top also the highest,
    the summit, last."""
    if _TOWER_BOTTOM & set(words) and not _has(words, ("bottom", "up")):
        return "bottom"
    if (
        _has(words, ("top", "of", "it"))
        or _has(words, ("top", "of", "that"))
        or _has(words, ("on", "it"))
        or _has(words, ("above", "it"))
        or _has(words, ("on", "that"))
        or _has(words, ("over", "it"))
    ):
        return "on"
    if _TOWER_TOP & set(words):
        return "top"
    if {"under", "below", "beneath", "underneath"} & set(words):
        return "under"
    return ""


def _partial_tower(items: list[tuple[Reference, str]]) -> tuple[list[str], str] | None:
    """The four-block tower "all four" with fewer than four blocks placed (the
    conventional order, :func:`dreamplan.language.sequences.conventional_tower`,
    generalised): the block said to be at the bottom first (the first block in the
    colour order when none is), then the unnamed ones in the colour order, the block
    said to be at the top last. Returns (order bottom first, what was said, e.g. " with
    red at the bottom"), ([], "") when a block is not named by one of the four colours,
    or None when the places said do not fit this reading (a block listed without its
    place, another block "on" the one before, two bottoms)."""
    tags = [t for _, t in items]
    if any(t not in ("bottom", "top") for t in tags) or tags.count("bottom") > 1 or tags.count("top") > 1:
        return None  # blocks listed without their place: which way the list runs is not said
    if not all(r.explicit and len(r.colour_words) == 1 and r.colour_words[0] in COLOURS for r, _ in items):
        return [], ""
    colour = {t: r.colour_words[0] for r, t in items}
    rest = [c for c in COLOURS if c not in colour.values()]
    bottom = colour["bottom"] if "bottom" in colour else rest.pop(0)
    order = [bottom, *rest] + ([colour["top"]] if "top" in colour else [])
    said_of = "".join(
        f" with {colour[t]} at the {t}" if i == 0 else f" and {colour[t]} at the {t}"
        for i, t in enumerate(t for t in ("bottom", "top") if t in colour)
    )
    return order, said_of


def _tower(text: str, stoks: list[_SeqTok], words: list[str]) -> Parse | None:
    """A tower description as its placements (bottom first), or None when ``text`` does
    not describe a tower."""
    up = _order_said(words, _ORDER_UP)
    down = _order_said(words, _ORDER_DOWN)
    bare = re.sub(r"\b(?:on top of|on to|onto|on|upon|atop)\s+(?:each other|one another)\b", " ", text, flags=re.I)
    if bare != text:  # "stack the blocks on top of each other": a tower, no block named "other"
        text, stoks = bare, _seq_tokens(bare)
        words = [t.norm for t in stoks if not t.punct]
    typed = {t.said for t in stoks if not t.punct}
    if typed & _NEG_SAID:
        return None  # "don't stack the blocks", "a tower without red": read by understand_one (refused)
    stack_verb = bool({"stack", "pile"} & set(words))
    all_of = bool(_ALL_WORDS & set(words))
    # "stack the blocks" / "... with yellow at the bottom and red at the top": all of them (not
    # when the blocks are listed: "stack the cubes from the bottom: red, yellow, blue" is three)
    the_blocks = stack_verb and not (up or down) and any(_has(words, ("the", b)) for b in _BLOCK_NOUNS)
    noun = any(_has(words, (a, b)) for a in ("a", "one", "tall", "single") for b in ("stack", "pile"))
    bare_all = stack_verb and (all_of or the_blocks) and not any(w in COLOURS for w in words)  # "stack all four"
    if not (
        "tower" in words
        or up
        or down
        or (noun and _has(words, ("at", "the", "bottom")))
        or (stack_verb and (all_of or the_blocks) and (_TOWER_BOTTOM | _TOWER_TOP) & set(words))
        or bare_all
    ):
        return None
    toks, corrections, unknown, _ = _tokens(text)
    # the structure words are the sequence lexicon's ("four" is not a typo of "for")
    corrections = {s: f for s, f in corrections.items() if s not in _SEQ_WORDS and _seq_norm(s) == f}
    unknown = [u for u in unknown if _seq_norm(u) == u and u not in _SEQ_WORDS]
    for t in toks:  # "highest" is the top of a tower, not a typo of "lightest"
        if t.said in _TOWER_BOTTOM | _TOWER_TOP and t.word != t.said:
            t.word, t.cls, t.colour = t.said, "", None
    _label(toks)
    ments = _mentions(toks)
    prev_end = 0
    for m in ments:
        m.rel, m.rel_word = _relation(toks, m, prev_end)
        prev_end = m.end
    blocks = [m for m in ments if (m.colours or m.props) and not m.plural and not m.pronoun]
    tag_words = _blanked([t.word for t in toks], _ORDER_UP + _ORDER_DOWN)  # "(bottom to top)" tags no block
    if any(m.rel == "on" for m in blocks):
        return None  # "... on the red block": placements said one by one
    said = " ".join(t.said for t in toks)
    if unknown:
        return Parse(
            "unknown",
            f"{_meaningless(unknown)}; describe the tower with the "
            "block colours, for example 'build a tower with red at the bottom, then green, then "
            "blue'",
            corrections=corrections,
            unknown_words=tuple(unknown),
        )
    items: list[tuple[Reference, str]] = []  # (block, tag)
    for k, m in enumerate(blocks):
        nxt = blocks[k + 1].start if k + 1 < len(blocks) else len(toks)
        tag = _tower_tag(tag_words[m.end : nxt])
        if m.joined_and:  # "yellow and red": one item per colour, the tag on the last
            for j, c in enumerate(m.colours):
                items.append((Reference(colour_words=(c,), text=c), tag if j == len(m.colours) - 1 else ""))
        else:
            ref = _ref(m, [])
            same = next(
                (
                    j
                    for j, (r, t) in enumerate(items)
                    if ref.explicit and r.explicit and not t and r.colour_words == ref.colour_words
                ),
                None,
            )
            if same is not None and tag in ("bottom", "top"):
                # "a tower of green, red and blue, green at the base": the place of a block listed before
                items[same] = (items[same][0], tag)
            else:
                items.append((ref, tag))
    notes: tuple[str, ...] = ()
    order_help = (
        "say which block goes at the bottom and the order of the rest, for example 'build a tower with "
        "red at the bottom, then green, then blue'"
    )
    if the_blocks and not all_of:
        all_of = len(items) <= 1 or sorted(t for _, t in items) == ["bottom", "top"]
    four = all_of and not ({"two", "three"} & set(words))  # "all three" is a tower of three
    partial = _partial_tower(items) if four and len(items) < len(COLOURS) else None
    if partial is not None:
        extra = [
            w
            for w in words
            if w
            not in _ALL_FOUR_WORDS | _TOWER_BOTTOM | _TOWER_TOP | _NOUNS | _PLURAL_NOUNS | (_FILLER - _PLACE_FILLER)
        ]
        if extra:
            return Parse(
                "unsupported",
                f"'{said}' asks for a tower of all four blocks and says more than the order "
                f"({_quote(list(dict.fromkeys(extra)))}), which the planner cannot do; "
                f"{order_help}",
                corrections=corrections,
            )
        order, said_of = partial
        if not order:
            return Parse(
                "unsupported",
                f"'{said}' does not say the order of the tower; name the bottom block by its colour or {order_help}",
                corrections=corrections,
            )
        named = {r.colour_words[0]: r for r, _ in items}
        items = [(named.get(c, Reference(colour_words=(c,), text=c)), "") for c in order]
        rest, other = ("the rest", "other ") if said_of else ("the blocks", "")
        unsaid = [c for c in COLOURS if c not in named]
        notes = (
            f"a tower of all four blocks{said_of}; the order of {rest} is not said: read in the conventional "
            f"order (the {other}blocks, {', '.join(unsaid)}, in the colour order {', '.join(COLOURS)}), "
            f"{', '.join(order)} from the bottom up",
        )
    elif len(items) < 2:
        if all_of:
            what = "the order of the blocks"
        elif not items:  # "build a tower": of two, three or all four blocks?
            what = "which blocks or their order"
            order_help += f" (or 'stack all four blocks' for all four in the colour order {', '.join(COLOURS)})"
        else:
            what = "which blocks go on it"
        return Parse("unsupported", f"'{said}' does not say {what}; {order_help}", corrections=corrections)
    else:
        tags = [t for _, t in items]
        if down or tags[0] == "top":
            if "on" in tags or "bottom" in tags[:-1] or "top" in tags[1:]:
                return Parse(
                    "unsupported",
                    f"the order of the tower in '{said}' is not clear; {order_help}",
                    corrections=corrections,
                )
            items = items[::-1]
        elif "under" in tags or "top" in tags[:-1] or "bottom" in tags[1:]:
            return Parse(
                "unsupported", f"the order of the tower in '{said}' is not clear; {order_help}", corrections=corrections
            )
        elif not up and not any(tags) and not (_LISTED_IN_ORDER & set(words)):
            # "a tower of red and blue": the blocks, but not which goes at the bottom
            return Parse(
                "unsupported",
                f"'{said}' names the blocks of the tower but not their order; {order_help}",
                corrections=corrections,
            )
    if len(items) > MAX_PLACEMENTS + 1:
        return Parse(
            "unsupported",
            f"'{said}' is a tower of {len(items)} blocks; there are four blocks and the planner "
            f"does at most {MAX_PLACEMENTS} placements in one instruction (a tower of all "
            "four)",
            corrections=corrections,
        )
    named = [r.colour_words[0] for r, _ in items if r.explicit]
    twice = next((c for c in named if named.count(c) > 1), None)
    if twice is not None:
        return Parse(
            "impossible",
            f"the {twice} block is named twice in the tower; a block can be in one place only",
            corrections=corrections,
        )
    refs = [r for r, _ in items]
    then = tuple(
        (
            refs[j + 1],
            Reference(colour_words=refs[j].colour_words if refs[j].explicit else (), text=refs[j].text, previous=True),
        )
        for j in range(1, len(refs) - 1)
    )
    readable = all(c in COLOURS for r in refs for c in r.colour_words) and not unknown
    return Parse(
        "stack",
        "",
        pick=refs[1],
        place=refs[0],
        then=then,
        corrections=corrections,
        model_readable=readable,
        notes=notes,
    )
