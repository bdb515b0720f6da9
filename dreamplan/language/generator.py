"""Instructions for a goal in a scene: a templated and a natural-language family.

Every :class:`Sentence` records the family and the rules that produced it, so that
evaluation can tell apart phrasings a model has and has not seen.

Families
--------
templated
    A small fixed set of unambiguous templates (``TEMPLATES``).
natural
    A compositional generator emulating crowd-sourced commands: many verbs, nouns
    and prepositions, word orders, politeness and filler, step-by-step descriptions
    of the hand's movements, references by property where the property picks out
    one block (warm/cool colour, leftmost/rightmost as seen by the camera,
    nearest/farthest from the robot), under-specified but decidable phrasings
    ("the other warm one", no verb at all), and light noise (typos, missing
    punctuation, case).

Held-out phrasing
-----------------
``HELD_OUT_WORDS`` and the rules in ``HELD_OUT_RULES`` are used only for episodes in
the test split (``allow_held_out=True``); train and validation sentences never
contain them. Held-out words reach a model as its unknown token, so they test
robustness to unseen synonyms; held-out rules are new structures built from seen
words. Colour words are never misspelled, so every sentence stays decidable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from dreamplan.language.lexicon import lexicon
from dreamplan.perception.blocks import HUES
from dreamplan.tasks import COLOURS, Goal, Task

if TYPE_CHECKING:  # pragma: no cover
    from dreamplan.sim.simulator import Sim

__all__ = [
    "Sentence",
    "SceneFacts",
    "TEMPLATES",
    "HELD_OUT_WORDS",
    "HELD_OUT_RULES",
    "HELD_OUT_CONNECTORS",
    "WARM",
    "OTHER_COLOURS",
    "generate_commands",
    "templated",
    "natural",
    "tokenize",
    "held_out_tokens",
]

#: colour words of blocks that are not in the scene (an instruction naming one is refused): the lexicon's
#: basic colour terms other than the blocks' and its other colour names of no block
OTHER_COLOURS = lexicon().sets["other_basic_colours"] | lexicon().sets["other_colours"]
WARM_MAX_HUE_DEG = 90.0  #: a block whose nominal hue (perception's HUES) is this close to red's is warm [deg]
#: the warm colours (red, yellow); green and blue are cool
WARM = frozenset(c for c in COLOURS if min(360 * HUES[c], 360 - 360 * HUES[c]) < WARM_MAX_HUE_DEG)

TEMPLATES: tuple[str, ...] = (
    "put {a} on {b}",
    "place {a} block on the {b} block",
    "stack the {a} block on the {b} one",
    "put the {a} one on the {b} block",
    "place the {a} block on top of the {b} block",
    "stack {a} on {b}",
)

_VERBS = ("put", "place", "stack", "set", "move", "lay", "position", "get")
_NOUNS = ("block", "cube", "box", "one", "piece")
_PREPS = ("on", "onto", "on top of", "atop", "over on")
_POLITE_PRE = (
    "please",
    "could you",
    "can you",
    "would you",
    "i want you to",
    "i'd like you to",
    "now",
    "go ahead and",
    "ok",
    "robot,",
    "hey robot,",
    "alright,",
)
_POLITE_POST = ("please", "thanks", "thank you", "for me", "now", "if you can")
_STEPWISE = (
    "take {A} in your hand, lift it, carry it over {B} and let go",
    "grab {A}, pick it up, move it above {B} and release it",
    "pick up {A} and drop it on {B}",
    "first grasp {A}, then lift it, then move it to {B} and open the gripper",
    "reach for {A}, close your hand on it, raise it, bring it over {B} and set it down",
    "go to {A}, grab it, lift it up, then put it down on {B}",
)

HELD_OUT_WORDS: dict[str, tuple[str, ...]] = {
    "verb": ("deposit", "transfer", "plonk"),
    "noun": ("brick", "cuboid"),
    "prep": ("upon",),
    "polite_pre": ("kindly", "be so kind as to"),
}
_QUESTION = "see {A}? {verb} it {prep} {B}"  #: the held-out order_question structure
_HELD_OUT_STEPWISE = ("seize {A}, hoist it, bring it across to {B} and let it go",)
#: held-out phrasing of sequences (dreamplan.language.sequences), test split only
HELD_OUT_CONNECTORS = (", followed by", ". once that's done,", ", afterwards")
HELD_OUT_RULES: frozenset[str] = frozenset(
    {
        "held_out_vocab",  # a synonym from HELD_OUT_WORDS
        "order_question",  # "see the red block? put it on the blue one"
        "stepwise_held_out",  # a step-by-step description never seen in training
    }
)


@dataclass(frozen=True)
class Sentence:
    """One command: its text, its family and the rules that made it."""

    text: str
    family: str
    rules: tuple[str, ...]
    held_out: bool = False

    def as_dict(self) -> dict:
        return {"text": self.text, "family": self.family, "rules": list(self.rules), "held_out": self.held_out}


@dataclass(frozen=True)
class SceneFacts:
    """What a person sees: each block's horizontal image position (0 left .. 1 right,
    from the camera) and its distance from the robot's base [m]."""

    image_x: dict[str, float]
    distance: dict[str, float]

    @classmethod
    def from_positions(
        cls, positions: dict[str, np.ndarray], cam_pos: np.ndarray, cam_mat: np.ndarray, fovy_deg: float
    ) -> "SceneFacts":
        """From block centres (3,) [m] and the camera's pose (position (3,), (3, 3) axes)."""
        image_x, distance = {}, {}
        f = 0.5 / math.tan(math.radians(fovy_deg) / 2)
        for c, p in positions.items():
            rel = cam_mat.T @ (np.asarray(p, float) - cam_pos)  # camera frame: x right, -z forward
            image_x[c] = float(0.5 + f * rel[0] / max(-rel[2], 1e-6))
            distance[c] = float(np.hypot(p[0], p[1]))
        return cls(image_x, distance)

    @classmethod
    def from_sim(cls, sim: "Sim") -> "SceneFacts":
        """What the workspace camera of ``sim`` (its own pose and field of view) shows of its blocks now."""
        cam = sim.camera
        return cls.from_positions(
            {c: p.position for c, p in sim.block_poses().items()},
            sim.data.cam_xpos[cam].copy(),
            sim.data.cam_xmat[cam].reshape(3, 3).copy(),
            float(sim.model.cam_fovy[cam]),
        )


@dataclass
class _Ctx:
    rng: np.random.Generator
    facts: SceneFacts | None
    held_out: bool
    rules: list[str] = field(default_factory=list)

    def choice(self, options: tuple[str, ...], kind: str | None = None, p_held: float = 0.35) -> str:
        if self.held_out and kind in HELD_OUT_WORDS and self.rng.uniform() < p_held:
            self.rules.append("held_out_vocab")
            pool = HELD_OUT_WORDS[kind]
        else:
            pool = options
        return pool[int(self.rng.integers(len(pool)))]


def templated(goal: Goal, rng: np.random.Generator) -> Sentence:
    """One sentence from ``TEMPLATES``."""
    k = int(rng.integers(len(TEMPLATES)))
    return Sentence(TEMPLATES[k].format(a=goal.pick, b=goal.place), "templated", (f"template_{k}",))


# -- references --------------------------------------------------------------------
_MARGIN_X = 0.06  #: image-width fraction that makes left/right clear to a person
_MARGIN_D = 0.04  #: [m] that makes nearer/farther clear


def _property_refs(colour: str, facts: SceneFacts, exclude: str | None) -> list[tuple[str, str]]:
    """(phrase with {n} for the noun, rule) that pick out ``colour`` uniquely."""
    refs: list[tuple[str, str]] = []
    others = [c for c in COLOURS if c != colour and c != exclude]
    x, d = facts.image_x, facts.distance
    if all(x[colour] < x[o] - _MARGIN_X for o in others):
        refs += [("the leftmost {n}", "ref_leftmost"), ("the {n} on the far left", "ref_leftmost")]
    if all(x[colour] > x[o] + _MARGIN_X for o in others):
        refs += [("the rightmost {n}", "ref_rightmost"), ("the {n} on the far right", "ref_rightmost")]
    if all(d[colour] < d[o] - _MARGIN_D for o in others):
        refs += [("the {n} nearest to you", "ref_nearest"), ("the {n} closest to the robot", "ref_nearest")]
    if all(d[colour] > d[o] + _MARGIN_D for o in others):
        refs += [("the farthest {n}", "ref_farthest"), ("the {n} farthest from you", "ref_farthest")]
    temp = "warm" if colour in WARM else "cool"
    mates = [c for c in others if (c in WARM) == (colour in WARM)]
    if not mates:  # the only block of its temperature among the candidates
        refs.append((f"the {temp} {{n}}", "ref_temperature"))
    elif len(mates) == 1:
        m = mates[0]
        if x[colour] < x[m] - _MARGIN_X:
            refs.append((f"the {temp} {{n}} on the left", "ref_temperature_side"))
        if x[colour] > x[m] + _MARGIN_X:
            refs.append((f"the {temp} {{n}} on the right", "ref_temperature_side"))
        if d[colour] < d[m] - _MARGIN_D:
            refs.append((f"the {temp} {{n}} closer to you", "ref_temperature_distance"))
    return refs


def _colour_ref(ctx: _Ctx, colour: str) -> str:
    r = ctx.rng.uniform()
    if r < 0.2:
        ctx.rules.append("ref_bare_colour")
        return colour
    noun = ctx.choice(_NOUNS, "noun")
    det = "the" if r < 0.8 else ("that" if r < 0.9 else "this")
    return f"{det} {colour} {noun}"


def _ref(ctx: _Ctx, colour: str, *, exclude: str | None, allow_property: bool) -> str:
    if allow_property and ctx.facts is not None and ctx.rng.uniform() < 0.3:
        refs = _property_refs(colour, ctx.facts, exclude)
        if refs:
            phrase, rule = refs[int(ctx.rng.integers(len(refs)))]
            ctx.rules.append(rule)
            return phrase.format(n=ctx.choice(_NOUNS, "noun"))
    return _colour_ref(ctx, colour)


# -- noise -------------------------------------------------------------------------
_KEYBOARD = "abcdefghijklmnopqrstuvwxyz"


@lru_cache(maxsize=1)
def _protected() -> frozenset[str]:
    """Words that carry the meaning of a reference, never misspelled: the block colours and
    the lexicon's words that pick a block by where it is or its warmth."""
    return frozenset(COLOURS) | lexicon().property_words()


def _typo(ctx: _Ctx, text: str) -> str:
    words = text.split(" ")
    ok = [i for i, w in enumerate(words) if len(w) > 3 and w.isalpha() and w not in _protected()]
    if not ok:
        return text
    i = ok[int(ctx.rng.integers(len(ok)))]
    w = words[i]
    j = int(ctx.rng.integers(1, len(w) - 1))
    kind = int(ctx.rng.integers(3))
    if kind == 0:
        w = w[:j] + w[j + 1] + w[j] + w[j + 2 :]
    elif kind == 1:
        w = w[:j] + w[j + 1 :]
    else:
        w = w[:j] + _KEYBOARD[int(ctx.rng.integers(26))] + w[j:]
    words[i] = w
    ctx.rules.append("noise_typo")
    return " ".join(words)


def _finish(ctx: _Ctx, text: str) -> str:
    rng = ctx.rng
    if rng.uniform() < 0.15:
        text = _typo(ctx, text)
    r = rng.uniform()
    if r < 0.35:
        ctx.rules.append("noise_no_punctuation")
    else:
        text = text + ("." if r < 0.85 else "!")
    r = rng.uniform()
    if r < 0.45:
        text = text[0].upper() + text[1:]
    elif r < 0.5:
        text = text.upper()
        ctx.rules.append("noise_upper_case")
    if rng.uniform() < 0.05:
        text = text.replace(" ", "  ", 1)
        ctx.rules.append("noise_spacing")
    return text


# -- natural sentences ---------------------------------------------------------------
def natural(
    goal: Goal, rng: np.random.Generator, facts: SceneFacts | None = None, *, allow_held_out: bool = False
) -> Sentence:
    """One natural-language command for ``goal``."""
    ctx = _Ctx(rng, facts, allow_held_out)
    held_structure = allow_held_out and rng.uniform() < 0.3
    a = _ref(ctx, goal.pick, exclude=None, allow_property=True)
    same_temp = (goal.pick in WARM) == (goal.place in WARM)
    if same_temp and rng.uniform() < 0.15:
        b = f"the other {'warm' if goal.place in WARM else 'cool'} {ctx.choice(_NOUNS, 'noun')}"
        ctx.rules.append("underspecified_other")
    else:
        b = _ref(ctx, goal.place, exclude=goal.pick, allow_property=True)
    r = rng.uniform()
    if held_structure:
        if rng.uniform() < 0.5:
            ctx.rules.append("order_question")
            text = _QUESTION.format(A=a, verb=ctx.choice(_VERBS, "verb"), prep=ctx.choice(_PREPS, "prep"), B=b)
        else:
            ctx.rules.append("stepwise_held_out")
            text = _HELD_OUT_STEPWISE[0].format(A=a, B=b)
    elif r < 0.2:
        ctx.rules.append("stepwise")
        text = _STEPWISE[int(rng.integers(len(_STEPWISE)))].format(A=a, B=b)
    elif r < 0.32:
        ctx.rules.append("order_place_first")
        text = f"{ctx.choice(_PREPS, 'prep')} {b}, {ctx.choice(_VERBS, 'verb')} {a}"
    elif r < 0.4:
        ctx.rules.append("underspecified_no_verb")
        text = f"{a} {ctx.choice(_PREPS, 'prep')} {b}"
    elif r < 0.48:
        ctx.rules.append("pick_up_then_place")
        text = f"pick up {a} and {ctx.choice(_VERBS, 'verb')} it {ctx.choice(_PREPS, 'prep')} {b}"
    else:
        ctx.rules.append("order_imperative")
        text = f"{ctx.choice(_VERBS, 'verb')} {a} {ctx.choice(_PREPS, 'prep')} {b}"
    fronted = "order_place_first" in ctx.rules or "underspecified_no_verb" in ctx.rules
    if not fronted and rng.uniform() < 0.35:
        ctx.rules.append("polite_prefix")
        text = f"{ctx.choice(_POLITE_PRE, 'polite_pre')} {text}"
    if rng.uniform() < (0.3 if fronted else 0.15):
        ctx.rules.append("polite_suffix")
        text = f"{text} {_POLITE_POST[int(rng.integers(len(_POLITE_POST)))]}"
    text = _finish(ctx, text)
    rules = tuple(dict.fromkeys(ctx.rules))
    return Sentence(text, "natural", rules, held_out=bool(HELD_OUT_RULES & set(rules)))


def generate_commands(
    goal: "Goal | Task",
    rng: np.random.Generator,
    facts: SceneFacts | None = None,
    *,
    n_templated: int = 2,
    n_natural: int = 3,
    allow_held_out: bool = False,
) -> list[Sentence]:
    """The commands of one episode: ``n_templated`` templated then ``n_natural`` natural.

    ``goal``: one placement (or a :class:`~dreamplan.tasks.Task` of one; several are
    said by :func:`dreamplan.language.sequences.sequence_commands`).
    ``allow_held_out`` (test split only) lets natural commands 0, 2, ... use held-out
    phrasing; commands 1, 3, ... never do.
    """
    if isinstance(goal, Task):
        if len(goal) > 1:
            raise ValueError("a task of several placements is said by dreamplan.language.sequences.sequence_commands")
        goal = goal.first
    out = [templated(goal, rng) for _ in range(n_templated)]
    # with held-out phrasing allowed, every second natural command still uses seen
    # phrasing only, so that the test split measures both
    out += [natural(goal, rng, facts, allow_held_out=allow_held_out and i % 2 == 0) for i in range(n_natural)]
    return out


def _seen_tokens() -> set[str]:
    phrases = [
        *TEMPLATES,
        *_VERBS,
        *_NOUNS,
        *_PREPS,
        *_POLITE_PRE,
        *_POLITE_POST,
        *_STEPWISE,
        *COLOURS,
        "the that this it and pick up left right leftmost rightmost far nearest closest closer farthest",
        "warm cool other on to you robot from",
        # sequences (dreamplan.language.sequences)
        "then and after that next first finally lastly also build make a tower with at bottom top stack all "
        "four blocks put the in one tall of every cubes boxes ones pieces under i want it just placed "
        "one you is that them s",
    ]
    return {t for p in phrases for t in tokenize(p)}


def held_out_tokens() -> frozenset[str]:
    """Words that only held-out phrasing uses (never produced for train or val)."""
    held = [
        *(w for ws in HELD_OUT_WORDS.values() for w in ws),
        *_HELD_OUT_STEPWISE,
        _QUESTION.format(A="", B="", verb="", prep=""),
        *HELD_OUT_CONNECTORS,
        "pile",
        "from the ground up",
    ]
    return frozenset({t for p in held for t in tokenize(p)} - _seen_tokens())


def tokenize(text: str) -> list[str]:
    """Lower-case word tokens; punctuation other than apostrophes is dropped."""
    keep = "".join(ch.lower() if ch.isalnum() or ch == "'" else " " for ch in text)
    return keep.split()
