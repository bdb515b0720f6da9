"""What a sentence says besides its placements (dreamplan.language.guards): conditions,
placements told rather than asked for, uncertainty, repetition and timing, holding in
the air, places named after a block, things of a block's colour, corrections. Each of
these sentences was executed before (a block moved that nobody asked for, or not as
asked): found by a person probing the parser with sentences as people type them."""

from __future__ import annotations

import pytest

from dreamplan.language.understanding import common_words, understand

NOT_EXECUTED = [
    # a condition the planner does not check (was: the condition done as an extra placement)
    "if green is on yellow, put red on blue",
    "if yellow is on top of green, put red on blue",
    "if yellow's on blue then put green on red",
    "when green is on yellow, put red on blue",
    "if the red block is on the left, put it on blue",
    "put red on blue if red is bigger than blue",
    "put red on blue unless it is wobbly",
    "as soon as green is on yellow, put red on blue",
    "put red on blue in case green is on yellow",
    "put red on blue, but only if it won't fall",
    # placements told, not asked for (was: done as well)
    "yesterday you put green on yellow. today put red on blue",
    "you already put green on yellow, now put red on blue",
    "I hate green on yellow. put red on blue",
    "I once had green on yellow. put red on blue",
    "green on yellow was last time; this time red on blue",
    "put red on blue, because green on yellow is boring",
    "my daughter likes green on yellow, put red on blue",
    # not decided, or only what not to use (was: the block left over, never named, moved)
    "I'm not sure whether red or green should go on blue",
    "I don't know whether to put red or green on blue",
    "put neither red nor green on blue",
    # more than once, not now, for a while, upside down, taken back
    "put red on blue twice",
    "put red on blue three times",
    "put red on blue again and again",
    "put red on blue tomorrow",
    "put red on blue later",
    "put red on blue for 5 seconds",
    "put red on blue upside down",
    "put red on blue. or not.",
    "put red on blue, just kidding",
    "put red on blue. ignore that",
    "put red on blue, not really",
    # taken back, not now (were executed)
    "put blue on red um actually no",
    "put red on blue, nah forget it",
    "put red on blue nah",
    "put red on blue never mind",
    "put red on blue, forget what I said",
    "put red on blue, I changed my mind",
    "put red on blue or um i dont know",
    "later put red on blue",
    "not now, but later put red on blue",
    "put red on blue but not now",
    # a condition said as a question, a fallback (were executed)
    "should green be on yellow, put red on blue",
    "if you can't put red on blue, put it on green",
    "if you cannot put red on green, put it on blue",
    # the person asks about their own doing; how blocks should stay (were executed)
    "should I put red on blue?",
    "can I put red on blue?",
    "put green on red and leave yellow on blue",
    "I put red on blue",
    # fallbacks, and words close to filler words (were executed: "failing" was read as "darling")
    "put red on blue, failing that green on yellow",
    "put red on blue, or failing that, on green",
    "put red on blue; failing that, put it on green",
    "put red on blue, otherwise on green",
    "put red on blue, if not put green on red",
    "put red on blue, or rather not",
    # a negation with a keyboard's other apostrophes
    "Don\u2019t put red on blue green on yellow",
    "don`t put red on blue",
    "don\u00b4t put red on blue",
    # which block, said by a place in a row or a stack
    "put the first block on blue",
    "put red on the top block",
    "put the middle one of the stack on yellow",
    # in the air, toward, a place named after a block
    "hold red above blue",
    "hold red over blue for a second",
    "put red a bit above blue",
    "move red towards blue",
    "put red toward blue",
    "lean red on blue",
    "put red on blue's spot",
    "put red on the blue side of the table",
    # things of a colour, a relation to a block, a second block of one colour
    "put red on the blue mat",
    "put the red block on the blue tray",
    "put the red sticker on the blue block",
    "put red on the blue stand",
    "put the lemon on the green block",
    "put the tomato on the blue block",
    "put the second red block on blue",
    "put the neighbour of red on blue",
    "put red on blue's neighbour",
    "put red on blue's twin",
    # corrections not marked as such (the block taken back was moved; tests/language/test_repairs.py reads marked ones)
    "put red on blue no yellow",
    "put red on blue, no green",
    "put green on red, sorry I mixed them up, red on green",
    # towers whose order is not said, blocks not named
    "make a tower of red and blue",
    "stack red and blue into a tower",
    "stack red on blue and then stack the rest",
    "put them in a pile with blue at the bottom and yellow on top",
    # common English words are not typos of the words that say what to do
    "put the red book on blue",
    "put red on the blue fellow",
    "put the read block on blue",
]


@pytest.mark.parametrize("text", NOT_EXECUTED)
def test_what_the_parser_must_not_execute(text):
    p = understand(text)
    assert p.kind not in ("stack",), (text, [(a.text, b.text) for a, b in p.placements])
    assert p.reason  # and says why


@pytest.mark.parametrize(
    "text, placements",
    [
        # conditions about the person, orders, requests, a colour of a thing said as a colour
        ("if you can, put red on blue", [("red", "blue")]),
        ("put red on blue if you can", [("red", "blue")]),
        ("if possible put red on blue", [("red", "blue")]),
        ("put red on blue as soon as possible", [("red", "blue")]),
        ("put red on blue when you can", [("red", "blue")]),
        ("when you're ready, put red on blue", [("red", "blue")]),
        ("whenever you like, stack the green block on yellow", [("green", "yellow")]),
        ("could you put red on blue if it's not too much trouble", [("red", "blue")]),
        ("put red on blue, and once that's done put green on red", [("red", "blue"), ("green", "red")]),
        ("put red on blue, then when you're done put green on red", [("red", "blue"), ("green", "red")]),
        ("I'd like red on blue", [("red", "blue")]),
        ("i would like red on blue and green on yellow", [("red", "blue"), ("green", "yellow")]),
        ("put the tomato coloured cube on the sky-blue cube", [("tomato", "skyblue")]),
        ("put the lemon block on the green block", [("lemon", "green")]),
        ("first red on blue, second green on red", [("red", "blue"), ("green", "red")]),
        ("put red on blue again", [("red", "blue")]),
        ("put red on blue, not on green", [("red", "blue")]),
        ("put red, not green, on blue", [("red", "blue")]),
        ("put red on green, sorry, on blue", [("red", "blue")]),
        ("no blue, red on green", [("red", "green")]),
        ("put green on yellow, don't put red on blue", [("green", "yellow")]),
        ("build a tower with blue at the bottom, then red, then green", [("red", "blue"), ("green", "red")]),
        ("stack the blocks blue, yellow and red, from the bottom up", [("yellow", "blue"), ("red", "yellow")]),
        ("put the red blok on the blue bick", [("red", "blue")]),  # typos of a block's name
        ("can I get red on blue?", [("red", "blue")]),  # a request, not a question about the person's doing
        ("could I ask you to put red on blue", [("red", "blue")]),
        ("Task: red on blue.", [("red", "blue")]),  # words that change nothing (were unknown: refused)
        ("red on bleu asap", [("red", "blue")]),
        ("put the red guy on the blue guy", [("red", "blue")]),
    ],
)
def test_what_the_parser_still_reads(text, placements):
    p = understand(text)
    assert p.kind == "stack", (text, p.kind, p.reason)
    got = [
        (a.colour_words[0] if a.colour_words else None, b.colour_words[0] if b.colour_words else None)
        for a, b in p.placements
    ]
    assert got == placements, (text, got)


def test_a_common_word_is_no_typo_of_a_word_that_says_what_to_do():
    assert {"book", "fellow", "read", "more", "know"} <= common_words()
    p = understand("put the red book on blue")
    assert p.kind == "unknown" and "book" in p.unknown_words and "book" not in p.corrections
    # ... but may be one of a word that changes nothing ("kid" for "kind")
    p = understand("be so kid as to put red on blue")
    assert p.kind == "stack" and p.corrections.get("kid") == "kind"


def test_the_reason_names_what_was_said():
    assert "'if green is on yellow'" in understand("if green is on yellow, put red on blue").reason
    assert "'twice'" in understand("put red on blue twice").reason
    assert (
        "'yesterday you put green on yellow'"
        in understand("yesterday you put green on yellow. today put red on blue").reason
    )
    assert "'mat'" in understand("put red on the blue mat").reason


@pytest.mark.parametrize("text", ["put red on blue, not on blue", "dont put red on blue, put green on blue"])
def test_a_block_named_as_the_place_and_as_no_place_is_said_plainly(text):
    # these were refused as "impossible: no block in the scene is 'blue'" with blue in plain view
    p = understand(text)
    assert p.kind == "unsupported" and "'blue' is named both" in p.reason
