"""Instruction families for the verdict: commands that should be executed after a
correction or a colour synonym, asked about, or refused, each with the verdict and
the readings it should get.

Families (``VERDICT_FAMILIES``) and the verdict each expects:

=============  ===============  ==========================================================
family         verdict          example
=============  ===============  ==========================================================
correction     ok (the goal)    "put red on green, no, on blue"; "not on the green one ..."
synonym        ok (the goal)    "put the crimson block on the navy one" (CSS colour names)
ambiguous      ambiguous        "put the block on the blue one"; "red blue"; "put it on blue"
impossible     impossible       "put red on red"; "put the purple block on blue"; "the biggest"
unsupported    unsupported      "move red to the left"; "pick up red"; "what colour is ..."
unknown        unknown          "put red on the dax block" (made-up words where meaning is)
=============  ===============  ==========================================================

Sequence families (``SEQUENCE_FAMILIES``, tasks of 2 or 3 placements; commands from
:func:`sequence_command`, for a scene whose blocks may start stacked):

===================  ============  ===================================================
family               verdict       example
===================  ============  ===================================================
sequence             ok (the task) "put red on blue, then put green on it"; "build a
                                   tower with blue at the bottom, then yellow"; "stack
                                   all four blocks with red at the bottom"; two stacks
sequence_impossible  impossible    "put red on blue, then put blue on red"; "stack red
                                   on green and blue on green"; a block picked up from
                                   under another; "a tower with red, blue, then red"
===================  ============  ===================================================

A sequence case's ``readings`` are readings of several placements each (a tuple of
(pick, place) pairs per reading) and its ``truth`` is the task's placements.

As in :mod:`dreamplan.language.generator`, every family has phrasings used only in
the test split (``allow_held_out=True``): held-out templates, and for ``synonym``
held-out colour names (every second CSS name that grounds to a block colour, by
sorted order). Nothing here is used to train the DreamCell.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from dreamplan.errors import UnknownNameError
from dreamplan.language.generator import SceneFacts, Sentence
from dreamplan.language.lexicon import (
    GROUND_MARGIN_DEG,
    GROUND_MAX_HUE_DEG,
    MIN_NAMED_SATURATION,
    MIN_NAMED_VALUE,
    _css_names,
    colour_name_rgb,
    lexicon,
)
from dreamplan.language.sequences import natural_sequence, templated_sequence
from dreamplan.language.tokens import tokenize
from dreamplan.perception.blocks import HUES
from dreamplan.perception.hues import between_blocks
from dreamplan.tasks import COLOURS, Goal, random_task

__all__ = [
    "VERDICT_FAMILIES",
    "SEQUENCE_FAMILIES",
    "ALL_VERDICT_FAMILIES",
    "VerdictCase",
    "verdict_command",
    "sequence_command",
    "synonym_names",
]

VERDICT_FAMILIES = ("correction", "synonym", "ambiguous", "impossible", "unsupported", "unknown")
SEQUENCE_FAMILIES = ("sequence", "sequence_impossible")  #: tasks of several placements
ALL_VERDICT_FAMILIES = VERDICT_FAMILIES + SEQUENCE_FAMILIES


@dataclass(frozen=True)
class VerdictCase:
    """A command with the verdict kind it should get and the readings that are right
    (for ``ok`` the one reading; for ``ambiguous`` every plausible one; else none).
    ``truth``: the reading the person meant (for calibration: it is always one of
    ``readings`` when there are readings). ``sequence``: a task of several placements;
    then each reading is a tuple of (pick, place) pairs and ``truth`` is one."""

    sentence: Sentence
    expected: str
    readings: tuple
    truth: tuple | None
    sequence: bool = False

    @property
    def truth_placements(self) -> tuple[tuple[str, str], ...] | None:
        """The reading meant as (pick, place) pairs, for single and sequence cases alike."""
        if self.truth is None:
            return None
        return tuple(tuple(x) for x in self.truth) if self.sequence else (tuple(self.truth),)

    def as_dict(self) -> dict:
        def pairs(r):
            return [list(x) for x in r] if self.sequence else list(r)

        return {
            **self.sentence.as_dict(),
            "expected": self.expected,
            "readings": [pairs(r) for r in self.readings],
            "truth": None if self.truth is None else pairs(self.truth),
            "sequence": self.sequence,
        }


_CORRECTION = (
    "put {A} on {C}, no, on {B}",
    "put {A} on {B}, not on {C}",
    "don't put {A} on {C}, put it on {B}",
    "stack the {A} block on the {B} block, not the {C} one",
    "not on {C}, on {B}: put {A} there",
)
_CORRECTION_HELD = (
    "put {A} on {C} -- sorry, I mean on {B}",
    "place {A} onto {B} and not onto {C}",
    "put the {A} one on the {C} one... actually on the {B} one",
)
_SYNONYM = (
    "put the {a} block on the {b} block",
    "stack the {a} cube on the {b} one",
    "{a} on {b}",
    "place the {a} one on top of the {b} block",
)
_SYNONYM_HELD = ("could you set the {a} cube atop the {b} one", "move the {a} box onto the {b} box please")
_AMBIGUOUS = (
    "put the block on {B}",
    "stack {A} on another block",
    "put it on {B}",
    "{A} {B}",
    "put a cube on the {B} one",
)
_AMBIGUOUS_HELD = ("place something on top of {B}", "move {A} onto some other cube", "stack one block on another")
_IMPOSSIBLE = (
    "put {A} on {A}",
    "put the {A} block on top of itself",
    "put the {X} block on {B}",
    "put the biggest block on {B}",
    "stack {A} onto the {X} one",
    "build a tower with {A} at the bottom, then {B}, then {C}, then {D}, then {A}",  # {A} under itself
)
_IMPOSSIBLE_HELD = (
    "place the smallest cube on {B}",
    "put the round one on the {A} block",
    "stack the {A} cube on the {A} cube",
)
_UNSUPPORTED = (
    "move {A} to the left",
    "put {A} next to {B}",
    "pick up {A}",
    "push {A} forward",
    "what colour is the leftmost block?",
    "hello robot",
    "don't move anything",
    "put {A} under {B}",
    "throw the {A} block",
    "stack all the blocks in a row",
    "rotate {A}",
    "bring me the {A} block",
    "is {A} on {B}?",
    "thank you",
    "put {A} or {C} on {B}",  # a choice: the planner carries out one plan and does not choose (Refusal.CHOICE)
)
_UNSUPPORTED_HELD = (
    "slide {A} towards {B}",
    "could you tell me where {A} is?",
    "put {A} behind {B}",
    "grab {A} and hold it",
    "move {A} a bit closer to me",
    "good morning!",
    "never put {A} on {B}",
    "put {A} beside the {B} cube",
)
_UNKNOWN = ("put {A} on the {N} block", "{N} {A} onto {B}", "put the {N} on {B}", "put the {N} {A} block on {B}")
_UNKNOWN_HELD = ("stack {A} {N} {B}", "place the {A} cube {N} the {B} cube")
_NOT_HERE = tuple(sorted(lexicon().sets["other_basic_colours"]))  #: basic colour terms of no block
_SYLLABLES = ("bl", "dr", "gl", "kw", "sn", "tr", "zib", "fem", "dax", "wug", "lorp", "mib", "tov", "pim")
_VOWELS = ("a", "e", "i", "o", "u", "ee", "oo")


def _nonce(rng: np.random.Generator) -> str:
    """A made-up word (not in the lexicon, not a typo of a known word)."""
    while True:
        w = "".join(str(rng.choice(_SYLLABLES)) + str(rng.choice(_VOWELS)) for _ in range(2)) + str(
            rng.choice(("x", "g", "p", "nk", "z", "t"))
        )
        if tokenize(w).unknown == (w,) and not tokenize(w).readings and colour_name_rgb(w) is None:
            return w


@lru_cache(maxsize=1)
def synonym_names() -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
    """Per block colour, the CSS colour names that ground to it against the blocks'
    nominal hues (perception's ``HUES``), split into (seen, held-out): every second
    name in sorted order is held out, then a name the verdict would ask back is left out
    (:func:`dreamplan.perception.hues.between_blocks`: "olive"). Names containing a block
    colour word as a block colour ("darkred") are written as two words ("dark red")."""
    out: dict[str, list[tuple[str, tuple[int, int, int], float]]] = {c: [] for c in COLOURS}
    for name, rgb in sorted(_css_names().items()):
        if name in COLOURS or any(name.endswith(x) for x in _NOT_HERE):
            continue
        h, s, v = colorsys.rgb_to_hsv(*(np.asarray(rgb, float) / 255.0))
        if s < MIN_NAMED_SATURATION or v < MIN_NAMED_VALUE:
            continue
        gaps = sorted(
            (min(abs(360 * h - 360 * hue) % 360, 360 - abs(360 * h - 360 * hue) % 360), c) for c, hue in HUES.items()
        )
        if gaps[0][0] <= GROUND_MAX_HUE_DEG - 5 and gaps[1][0] - gaps[0][0] >= GROUND_MARGIN_DEG + 5:
            # as a person writes it: "sky blue", "forest green"
            for c in COLOURS:
                if name.endswith(c) and len(name) > len(c):
                    name = name[: -len(c)] + " " + c
            out[gaps[0][1]].append((name, rgb, 360 * h))

    # a name the verdict asks back (perceptually between yellow and green, "olive") is no synonym; left
    # out after the split, so that every other name keeps its split
    def clear(names: list[tuple[str, tuple[int, int, int], float]], c: str) -> tuple[str, ...]:
        return tuple(n for n, rgb, hue in names if between_blocks(rgb, hue, {}) in (None, (c,)))

    return {c: (clear(n[0::2], c), clear(n[1::2], c)) for c, n in out.items()}


def _pick(rng: np.random.Generator, pool: tuple[str, ...]) -> str:
    return pool[int(rng.integers(len(pool)))]


def verdict_command(family: str, goal: Goal, rng: np.random.Generator, *, allow_held_out: bool = False) -> VerdictCase:
    """One command of ``family`` for a scene whose intended goal is ``goal``. With
    ``allow_held_out`` (test split only) about half of them use held-out phrasing."""
    if family not in VERDICT_FAMILIES:
        raise UnknownNameError("verdict family", family, VERDICT_FAMILIES)
    held = allow_held_out and rng.uniform() < 0.5
    a, b = goal.pick, goal.place
    rest = [c for c in COLOURS if c not in (a, b)]
    c, d = rest[int(rng.integers(2))], None
    d = [x for x in rest if x != c][0]
    rules: list[str] = []

    def choose(seen: tuple[str, ...], held_out: tuple[str, ...]) -> str:
        pool = held_out if held else seen
        k = int(rng.integers(len(pool)))
        rules.append(f"{family}_{'held_out' if held else 'seen'}_{k}")
        return pool[k]

    readings: tuple[tuple[str, str], ...] = ()
    truth: tuple[str, str] | None = None
    if family == "correction":
        text = choose(_CORRECTION, _CORRECTION_HELD).format(A=a, B=b, C=c)
        expected, readings, truth = "ok", ((a, b),), (a, b)
    elif family == "synonym":
        names = synonym_names()
        k = 1 if held else 0
        a_word = _pick(rng, names[a][k]) if names[a][k] and rng.uniform() < 0.7 else a
        b_word = _pick(rng, names[b][k]) if names[b][k] and (a_word == a or rng.uniform() < 0.6) else b
        if a_word == a and b_word == b and names[a][k]:
            a_word = _pick(rng, names[a][k])
        text = choose(_SYNONYM, _SYNONYM_HELD).format(a=a_word, b=b_word)
        rules.append("synonym_names_held_out" if held else "synonym_names_seen")
        expected, readings, truth = "ok", ((a, b),), (a, b)
    elif family == "ambiguous":
        tpl = choose(_AMBIGUOUS, _AMBIGUOUS_HELD)
        text = tpl.format(A=a, B=b, C=c)
        if "{A} {B}" == tpl:
            readings = ((a, b), (b, a))
        elif "{A}" in tpl:
            readings = tuple((a, x) for x in COLOURS if x != a)
        elif "{B}" in tpl:
            readings = tuple((x, b) for x in COLOURS if x != b)
        else:
            readings = tuple((x, y) for x in COLOURS for y in COLOURS if x != y)
        expected, truth = "ambiguous", (a, b)
    elif family == "impossible":
        x = _NOT_HERE[int(rng.integers(len(_NOT_HERE)))]
        text = choose(_IMPOSSIBLE, _IMPOSSIBLE_HELD).format(A=a, B=b, C=c, D=d, X=x)
        expected = "impossible"
    elif family == "unsupported":
        text = choose(_UNSUPPORTED, _UNSUPPORTED_HELD).format(A=a, B=b, C=c, D=d)
        expected = "unsupported"
    else:
        text = choose(_UNKNOWN, _UNKNOWN_HELD).format(A=a, B=b, N=_nonce(rng))
        expected = "unknown"
    if rng.uniform() < 0.3:
        text = text[0].upper() + text[1:]
    return VerdictCase(Sentence(text, f"verdict-{family}", tuple(rules), held_out=held), expected, readings, truth)


# -- sequences ------------------------------------------------------------------------------
_SEQ_IMPOSSIBLE = (
    "put {A} on {B}, then put {B} on {A}",
    "stack {A} on {C} and {B} on {C}",
    "build a tower with {A} at the bottom, then {B}, then {A}",
    "put {A} on {B}, then {C} on {B}",
    "put {A} on {B}, and then put {B} on top of it",
)
_SEQ_IMPOSSIBLE_HELD = (
    "place {A} onto {B}, followed by {B} onto {A}",
    "put {A} on {C}. once that's done, put {B} on {C}",
    "pile {A} on {B}, afterwards pile {C} on {B}",
    "build a tower from the ground up: {A}, {B} and {A}",
)
#: a placement the start arrangement forbids: {X} has a block on it ({Y} free, {Z} another block)
_SEQ_IMPOSSIBLE_SCENE = (
    "put {X} on {Y}, then put {Z} on {X}",
    "stack the {X} block on the {Y} block and then {Z} on it",
)
_SEQ_IMPOSSIBLE_SCENE_HELD = ("pile {X} on {Y}, followed by {Z} on {X}",)


def sequence_command(
    family: str,
    rng: np.random.Generator,
    *,
    below: dict[str, str | None] | None = None,
    facts: "SceneFacts | None" = None,
    allow_held_out: bool = False,
) -> VerdictCase:
    """One command of sequence ``family`` (``SEQUENCE_FAMILIES``) for a scene whose
    blocks start in the arrangement ``below`` ({block: block it stands on, or None};
    default every block on the table); ``facts``: what a person sees (references by
    property in a first clause). ``sequence`` draws a task of 2 or 3 placements that can
    be done from ``below`` (:func:`dreamplan.tasks.random_task`) and says it with the
    generator of :mod:`dreamplan.language.sequences` (templated or natural);
    ``sequence_impossible`` says one that cannot be done. With ``allow_held_out``
    (test split only) about half of them may use held-out phrasing."""
    if family not in SEQUENCE_FAMILIES:
        raise UnknownNameError("sequence verdict family", family, SEQUENCE_FAMILIES)
    on = {c: None for c in COLOURS} if below is None else {c: below.get(c) for c in COLOURS}
    stacked_on = {c: b for c, b in on.items() if b is not None}
    held = allow_held_out and rng.uniform() < 0.5
    if family == "sequence":
        task = random_task(rng, int(rng.integers(2, 4)), on)
        if rng.uniform() < 0.4:
            sentence = templated_sequence(task, rng, stacked_on)
        else:
            sentence = natural_sequence(task, rng, facts, allow_held_out=held, stacked_on=stacked_on)
        sentence = Sentence(sentence.text, "verdict-sequence", sentence.rules, held_out=sentence.held_out)
        truth = tuple((g.pick, g.place) for g in task.placements)
        return VerdictCase(sentence, "ok", (truth,), truth, sequence=True)
    rules: list[str] = []

    def choose(seen: tuple[str, ...], held_out: tuple[str, ...], name: str) -> str:
        pool = held_out if held else seen
        k = int(rng.integers(len(pool)))
        rules.append(f"{name}_{'held_out' if held else 'seen'}_{k}")
        return pool[k]

    covered = [c for c in COLOURS if c in set(stacked_on.values())]
    if covered and rng.uniform() < 0.5:
        x = covered[int(rng.integers(len(covered)))]
        top = {v: k for k, v in stacked_on.items()}
        free = [c for c in COLOURS if c != x and c not in top and c != top[x]]
        y = free[int(rng.integers(len(free)))] if free else top[x]
        z = [c for c in COLOURS if c not in (x, y)][int(rng.integers(2))]
        text = choose(_SEQ_IMPOSSIBLE_SCENE, _SEQ_IMPOSSIBLE_SCENE_HELD, "sequence_impossible_scene").format(
            X=x, Y=y, Z=z
        )
    else:
        a, b, c = (COLOURS[int(i)] for i in rng.permutation(len(COLOURS))[:3])
        text = choose(_SEQ_IMPOSSIBLE, _SEQ_IMPOSSIBLE_HELD, "sequence_impossible").format(A=a, B=b, C=c)
    if rng.uniform() < 0.3:
        text = text[0].upper() + text[1:]
    return VerdictCase(
        Sentence(text, "verdict-sequence_impossible", tuple(rules), held_out=held),
        "impossible",
        (),
        None,
        sequence=True,
    )
