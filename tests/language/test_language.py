import numpy as np
import pytest

from dreamplan.language.generator import (
    HELD_OUT_RULES,
    TEMPLATES,
    WARM,
    SceneFacts,
    generate_commands,
    held_out_tokens,
    natural,
    templated,
    tokenize,
)
from dreamplan.tasks import COLOURS, Goal

FACTS = SceneFacts(
    image_x={"red": 0.1, "green": 0.4, "yellow": 0.6, "blue": 0.9},
    distance={"red": 0.50, "green": 0.30, "yellow": 0.45, "blue": 0.60},
)
HELD_WORDS = held_out_tokens()


def _many(goal, allow_held_out, n=400, seed=0):
    rng = np.random.default_rng(seed)
    return [natural(goal, rng, FACTS, allow_held_out=allow_held_out) for _ in range(n)]


def test_deterministic_given_the_generator():
    g = Goal("red", "blue")
    a = generate_commands(g, np.random.default_rng(5), FACTS)
    b = generate_commands(g, np.random.default_rng(5), FACTS)
    assert a == b and [s.family for s in a] == ["templated"] * 2 + ["natural"] * 3


def test_templates_are_unambiguous():
    rng = np.random.default_rng(0)
    for _ in range(50):
        s = templated(Goal("yellow", "green"), rng)
        toks = tokenize(s.text)
        assert toks.index("yellow") < toks.index("green")
        assert not set(toks) & {"red", "blue"}
    assert len(TEMPLATES) >= 5


def test_held_out_tokens_are_the_distinctive_words():
    assert {"deposit", "transfer", "brick", "upon", "kindly", "seize", "hoist"} <= HELD_WORDS
    assert not {"to", "the", "it", "and", "put"} & HELD_WORDS


def test_held_out_phrasing_never_appears_unless_allowed():
    for goal in (Goal("red", "blue"), Goal("green", "yellow")):
        seen = _many(goal, allow_held_out=False)
        for s in seen:
            assert not s.held_out and not HELD_OUT_RULES & set(s.rules), s
            assert not HELD_WORDS & set(tokenize(s.text)), s.text
        held = _many(goal, allow_held_out=True)
        assert sum(s.held_out for s in held) > 40
        assert {r for s in held for r in s.rules} >= HELD_OUT_RULES


def test_natural_language_is_varied_and_records_its_rules():
    sents = _many(Goal("red", "blue"), allow_held_out=False, n=600)
    rules = {r for s in sents for r in s.rules}
    for needed in (
        "stepwise",
        "order_place_first",
        "polite_prefix",
        "underspecified_no_verb",
        "noise_typo",
        "noise_no_punctuation",
        "ref_leftmost",
        "ref_farthest",
        "ref_temperature_side",
    ):
        assert needed in rules, needed
    assert len({s.text for s in sents}) > 500


def test_property_references_pick_out_the_right_block():
    """Red is leftmost, blue rightmost and farthest, green nearest (FACTS)."""
    expected = {
        "leftmost": "red",
        "far left": "red",
        "rightmost": "blue",
        "far right": "blue",
        "nearest": "green",
        "closest": "green",
        "farthest": "blue",
    }
    for goal in (Goal("red", "blue"), Goal("green", "blue"), Goal("blue", "red")):
        for s in _many(goal, allow_held_out=False):
            t = s.text.lower()
            for phrase, colour in expected.items():
                if phrase in t:
                    assert colour in (goal.pick, goal.place), (goal, s.text)


def test_sentences_stay_decidable():
    """Every sentence names each block by colour or by a reference rule; colours never get typos."""
    for goal in (Goal("red", "yellow"), Goal("blue", "green")):
        for s in _many(goal, allow_held_out=True, n=300):
            toks = set(tokenize(s.text))
            named = [c for c in COLOURS if c in toks]
            refs = [r for r in s.rules if r.startswith("ref_") and r != "ref_bare_colour"]
            other = "underspecified_other" in s.rules
            assert len(named) + len(refs) + other >= 2 or (len(named) == 2), s
            assert not (set(named) - {goal.pick, goal.place}), s
            if other:  # "the other warm/cool one" needs pick and place of the same temperature
                assert (goal.pick in WARM) == (goal.place in WARM)


@pytest.mark.parametrize(
    "text, tokens",
    [
        ("Put RED on blue!", ["put", "red", "on", "blue"]),
        ("i'd like you to, please:  stack", ["i'd", "like", "you", "to", "please", "stack"]),
    ],
)
def test_tokenize(text, tokens):
    assert tokenize(text) == tokens
