"""Placements dictated one after another are read in the order said (each was refused,
or read backwards, before); nothing is joined where a negation could cover both."""

import pytest

from dreamplan.language.chains import joined
from dreamplan.language.understanding import understand

R, G, Y, B = "red", "green", "yellow", "blue"


@pytest.mark.parametrize(
    "text, placements",
    [
        ("red on blue green on red yellow on green", [(R, B), (G, R), (Y, G)]),  # speech, no punctuation
        ("put red on blue green on red", [(R, B), (G, R)]),
        ("ok step one red on blue step two green on red", [(R, B), (G, R)]),
        ("put red on blue also put green on yellow", [(R, B), (G, Y)]),
        ("put red on blue as well as green on yellow", [(R, B), (G, Y)]),
        ("1. red on blue 2. green on red", [(R, B), (G, R)]),
        ("start with red on blue, then do green on yellow", [(R, B), (G, Y)]),
        ("do red on blue first and then green on red", [(R, B), (G, R)]),
        ("put red on blue and after put green on red", [(R, B), (G, R)]),  # was: green on red first
        ("red on blue and after green on yellow", [(R, B), (G, Y)]),
    ],
)
def test_dictated_placements_are_read_in_order(text, placements):
    p = understand(text)
    assert p.kind == "stack", (text, p.kind, p.reason)
    assert [
        (a.colour_words[0], b.colour_words[0] if b.colour_words else "(previous)") for a, b in p.placements
    ] == placements


@pytest.mark.parametrize(
    "text",
    [
        "don't put red on blue green on yellow",
        "never put red on blue green on yellow",
        "put the red block on the blue block on the green block",
        # steps numbered against the order said (were done in the order said)
        "step two red on blue step one green on yellow",
        "2. red on blue 1. green on yellow",
        "do green on yellow last, red on blue first",
        "put green on yellow, but start with red on blue",
        "i put red on blue green on red",
    ],
)  # told, not asked
def test_no_joint_is_made_up_where_a_negation_or_a_relation_could_cover_both(text):
    assert understand(text).kind != "stack"


@pytest.mark.parametrize(
    "text",
    [
        "put red on blue",
        "put red on blue, then green on red",
        "put red on blue after you put green on yellow",
        "step back and put red on blue",
    ],
)
def test_text_without_such_a_joint_is_unchanged(text):
    assert joined(text) == text


def test_long_or_repetitive_input_is_read_and_too_long_input_refused():
    # nested repeats in the separators took 15-30 s on these 60-100 characters, and one never ended:
    # this test would hang again if they came back
    from dreamplan.language.understanding import PARSE_MAX_CHARS

    for text in (
        "put red on blue" + " and" * 20 + " x",
        "put red on blue" + " !  " * 11 + "ok",
        "put red on blue" + " ?  " * 13 + "x",
        ("put red on blue " * 40)[:PARSE_MAX_CHARS],
    ):
        assert understand(text).kind in ("stack", "ambiguous", "unsupported", "unknown", "impossible")
    p = understand("put red on blue " * 40)
    assert p.kind == "unsupported" and f"at most {PARSE_MAX_CHARS}" in p.reason
