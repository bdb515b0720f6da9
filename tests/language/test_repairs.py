"""Self-repairs ("put green, I mean red, on blue") are read as corrected; unmarked or
unclear ones are still refused. Each of the read ones was refused before (a person
correcting themselves had to say it all again); none may move the block taken back."""

import pytest

from dreamplan.language.repairs import self_repaired
from dreamplan.language.understanding import understand

R, G, Y, B = "red", "green", "yellow", "blue"


@pytest.mark.parametrize(
    "text, placements",
    [
        # a colour repaired, the pick
        ("put green, I mean red, on blue", [(R, B)]),
        ("put green i mean red on blue", [(R, B)]),
        ("put yellow, sorry red, on blue", [(R, B)]),
        ("put yellow (I mean red) on blue", [(R, B)]),
        ("put the red, no the green one on blue", [(G, B)]),
        ("put red, no green, on blue", [(G, B)]),
        ("put red -- no, green -- on blue", [(G, B)]),
        ("put red, or rather green, on blue", [(G, B)]),
        ("put red or rather green on blue", [(G, B)]),
        # a colour repaired, the place (said again with its relation, or followed by more)
        ("put red on yellow, oops I meant on blue", [(R, B)]),
        ("put red on yellow, sorry, blue, then green on red", [(R, B), (G, R)]),
        ("put red on green, no, on blue", [(R, B)]),
        ("put red on yellow no on blue", [(R, B)]),  # was: red on yellow
        ("put red on yellow no no on blue", [(R, B)]),
        ("put red on blue, or rather on green", [(R, G)]),
        ("place the red cube on the green, I mean the blue, cube", [(R, B)]),
        # a placement repaired
        ("put red on blue, i mean green on blue", [(G, B)]),
        ("red on green wait no red on blue", [(R, B)]),
        ("put red on blue, no sorry, blue on red", [(B, R)]),
        ("put green on blue, actually red on blue", [(R, B)]),
        ("red on blue. correction: yellow on blue", [(Y, B)]),
        ("put red on blue? no, green on blue", [(G, B)]),
        ("put red on blue... actually green on blue", [(G, B)]),
        ("put yellow on green, my bad, yellow on red", [(Y, R)]),  # was: both, in turn
        ("put red on green, my mistake, red on blue", [(R, B)]),
        ("red on green. sorry, typo, red on blue", [(R, B)]),
        ("put the red one on the blue one no the green one on the blue one", [(G, B)]),
        ("put red on blue - hang on - make that red on green", [(R, G)]),  # was: both in turn
        # the rest of a task stays
        ("put red on green, I mean blue, then green on red", [(R, B), (G, R)]),
    ],
)
def test_a_marked_repair_is_read_as_corrected(text, placements):
    p = understand(text)
    assert p.kind == "stack", (text, p.kind, p.reason)
    got = [(a.colour_words[0], b.colour_words[0]) for a, b in p.placements]
    assert got == placements, (text, got)
    assert p.notes and p.notes[0].startswith("read "), p.notes  # the verdict says how it was read
    assert not p.model_readable  # the model gets the reading's sentence, not the words taken back


@pytest.mark.parametrize(
    "text",
    [
        "put red on blue no yellow",  # no mark: "not yellow"?
        "put red on blue, no green",  # "no green" may forbid green
        "put red on blue, er, green",  # a hesitation is no repair: red or green?
        "Put red on blue. No, green.",  # green instead of red, or of blue? whatever the cue
        "Put red on blue. Actually, green.",
        "put red on blue sorry green",
        "put red on yellow, oops I meant blue",
        "put red on blue. Actually make that green.",
        "put the red one on blue.. no the yellow one",
        "put red on top of green... hmm no, blue",
        "put the yellow, errr, the green block onto red",
        "put green on red, sorry I mixed them up, red on green",  # more than a repair
        "put red on blue, then green on red, sorry, yellow on green",  # which placement is repaired?
        "put red on blue, then green on red, sorry, green on yellow",
        # what stands before the cue is no plain request of one placement (each was done as the words after it)
        "should I put red on blue, or rather green on blue?",
        "why did you put red on blue, I mean green on blue?",
        "if red is on blue, sorry, put green on yellow",
        "yesterday you put red on blue, sorry, I mean green on blue",
        "I hate red on blue, sorry, green on blue",
        "never put red on blue, sorry, green on blue",
        "don't put red on blue, I mean green on blue",
        # a next step, or an addition, not a repair (the first placement was dropped)
        "put red on blue, after that, oops, green on red",
        "red on blue, once that's done, sorry, green on red",
        "put red on blue, finally, oops, green on red",
        "step one red on blue step two sorry green on red",
        "1. red on blue 2. oops green on red",
        "put red on blue. actually, put green on red too",
        "put red on blue, actually also green on red",
        "put red on blue, sorry, I forgot, green on red too",
        "put red on blue, sorry, green on yellow as well",
        "put red on blue. wait, put green on yellow first",
        # no repair at all, or taken back and not read ("red on blue" was still done)
        "put red on blue, actually green is fine where it is",
        "put red on blue and leave green alone, I mean yellow",
        "put red on blue, I mean leave it alone",
        "put red on blue, actually no, leave it",
        "put red on blue, I mean, put nothing anywhere",
        "put red on blue never mind put green on red",
        "put red on blue, never mind that, put green on red",
        "put red on blue, no I mean put green there",
    ],
)
def test_an_unmarked_or_unclear_repair_is_not_executed(text):
    p = understand(text)
    assert p.kind != "stack", (text, [(a.colour_words, b.colour_words) for a, b in p.placements])
    assert p.reason


@pytest.mark.parametrize(
    "text",
    [
        "put red on blue",
        "put red on blue, sorry",
        "sorry, put red on blue",
        "put red on blue, no rush",
        "put red on blue, not on green",
        "put green on yellow, no red on blue",
        "no blue, red on green",
        "put red on blue, then, sorry, green on red",  # a next step, not a repair
        "put red on blue rather than on green",
        "put red, sorry, on blue",  # "rather than", a pick then its place
    ],
)
def test_text_without_a_repair_is_left_as_it_is(text):
    assert self_repaired(text) == (text, ())


def test_a_repair_says_what_it_read():
    text, notes = self_repaired("put green, I mean red, on blue")
    assert text == "put red, on blue" and notes == ("read 'green, I mean red' as 'red'",)
