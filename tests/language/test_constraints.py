"""Blocks to leave as they are ("put green on red and leave yellow alone") are not read
as blocks to move: the placement runs, and a reading that would use a kept block is
refused. Each sentence of the first list was asked about before (two blocks to move)."""

import pytest

from dreamplan.language.constraints import KEPT_REST, kept_still
from dreamplan.language.understanding import understand


@pytest.mark.parametrize(
    "text, placements, kept",
    [
        ("put green on red and leave yellow alone", [("green", "red")], ("yellow",)),
        ("leave blue where it is and put green on red", [("green", "red")], ("blue",)),
        ("put red on blue, leave green and yellow alone", [("red", "blue")], ("green", "yellow")),
        ("put red on blue, green and yellow stay put", [("red", "blue")], ("green", "yellow")),
        ("put yellow on blue but stay away from the red block", [("yellow", "blue")], ("red",)),
        ("put red on blue without touching green", [("red", "blue")], ("green",)),
        ("put red on blue while keeping green still", [("red", "blue")], ("green",)),
        ("put red on blue, leave the rest alone", [("red", "blue")], (KEPT_REST,)),
        ("just red on blue, nothing else", [("red", "blue")], (KEPT_REST,)),
        (
            "put red on blue, then green on red, and leave yellow alone",
            [("red", "blue"), ("green", "red")],
            ("yellow",),
        ),
    ],
)
def test_blocks_to_leave_alone_are_not_blocks_to_move(text, placements, kept):
    assert kept_still(text)[1] == kept
    p = understand(text)
    assert p.kind == "stack", (text, p.kind, p.reason)
    assert [(a.colour_words[0], b.colour_words[0]) for a, b in p.placements] == placements
    assert any(n.startswith("leaving ") for n in p.notes) and not p.model_readable


@pytest.mark.parametrize("text", ["put red on blue and leave blue alone", "put red on blue, leave red where it is"])
def test_a_block_to_leave_alone_that_the_placement_uses_is_refused(text):
    p = understand(text)
    assert p.kind == "unsupported" and "says to leave" in p.reason


def test_a_block_not_named_is_not_one_to_leave_alone():
    p = understand("put a block on red but leave yellow and blue alone")
    assert p.kind == "stack" and set(p.pick.exclude) >= {"yellow", "blue"}


@pytest.mark.parametrize("text", ["put red on blue", "leave the red block alone", "put red on blue and leave it"])
def test_text_without_such_a_phrase_or_with_nothing_else_is_read_as_said(text):
    assert kept_still(text) == (text, (), ())


@pytest.mark.parametrize("text", ["don't leave red alone, put it on blue", "leave green alone, put it on blue"])
def test_a_phrase_under_a_negation_or_before_a_pronoun_is_not_taken_out(text):
    # "it" would have been read with red (green) excluded: some other block moved
    assert kept_still(text)[1] == () and understand(text).kind != "stack"


def test_a_block_followed_by_its_place_is_no_block_to_leave_alone():
    p = understand("put red on blue without touching yellow and green on red")
    assert [(a.colour_words[0], b.colour_words[0]) for a, b in p.placements] == [("red", "blue"), ("green", "red")]
