"""The language front end (dreamplan.language: lexicon, tokens, grammar, meaning): what a
person relies on -- typos read as meant and reported, forms of saying a placement read
into the same placements, what must not run refused with the person's own words."""

from __future__ import annotations

import pytest

from dreamplan.language.grammar import GrammarError, parse
from dreamplan.language.meaning import Refusal, SpeechAct, read
from dreamplan.language.tokens import tokenize

R, G, Y, B = "red", "green", "yellow", "blue"


def _placements(text: str) -> tuple[tuple[str, str], ...]:
    m = read(text)
    assert not m.refused, (text, m.reason)
    return tuple((a.colour_words[0], b.colour_words[0] if b.colour_words else "(previous)") for a, b in m.placements)


@pytest.mark.parametrize(
    "said, read_as",
    [
        ("ylw", "yellow"),
        ("grn", "green"),
        ("blu", "blue"),
        ("rd", "red"),  # a colour's letters kept, in order
        ("yelllow", "yellow"),
        ("greeen", "green"),  # letters tripled / doubled
        ("placeblue", "place blue"),
        ("onthe", "on the"),  # two known words glued
        ("blcok", "block"),
        ("rde", "red"),  # one edit (a swap)
    ],
)
def test_typos_are_corrected_towards_the_lexicon_and_reported(said, read_as):
    toks = tokenize(f"put {said} now")
    assert toks.corrections == {said: read_as}


@pytest.mark.parametrize("word", ["bed", "fellow", "book", "mat", "pace"])
def test_a_common_english_word_is_never_read_as_another(word):
    toks = tokenize(f"put red on the {word}")
    assert word not in toks.corrections and word in toks.unknown


@pytest.mark.parametrize(
    "text, placements",
    [
        ("green -> red", ((G, R),)),
        ("red => blue, then green -> red", ((R, B), (G, R))),
        ("yellow gets green on top", ((G, Y),)),
        ("I want blue under red", ((R, B),)),
        ("green with yellow on top", ((Y, G),)),
        ("a tower of red on green on blue", ((G, B), (R, G))),  # said from the top, built from the bottom
        ("make a stack: blue, then red, then green on top", ((R, B), (G, R))),
        ("bottom to top: red, yellow, green", ((Y, R), (G, Y))),
        ("top to bottom: red, yellow, green", ((Y, G), (R, Y))),
        ("build a tower with blue at the foot, yellow in the middle, and red at the top", ((Y, B), (R, Y))),
        (
            "take the red block in your hand and lift it off the table and move it to the blue block and lower it and "
            "open your hand",
            ((R, B),),
        ),
        ("make a tower with the red block on top of the blue block", ((R, B),)),
        ("put the sky block on the lemon one", (("sky", "lemon"),)),  # grounded in the image by the verdict
    ],
)
def test_ways_of_saying_placements_are_read_into_them_in_order(text, placements):
    assert _placements(text) == placements
    assert read(text).reader == "grammar"


def test_a_placement_after_another_can_name_it_by_it_or_on_top():
    m = read("put red on blue, then green on top")
    assert m.placements[1][1].previous and m.placements[1][0].colour_words == (G,)


@pytest.mark.parametrize(
    "text, refusal, quoted",
    [
        ("would it be wise to put red on blue?", Refusal.QUESTION, "would it be"),
        ("is red on blue safe?", Refusal.QUESTION, "is red"),  # a question: "be" before a block
        ("should red go on blue?", Refusal.QUESTION, "should red"),
        ("The red block is on the blue block", Refusal.STATEMENT, "The red block is"),  # "be" after a block: as typed
        ("red sits on blue", Refusal.STATEMENT, "sits"),
        ("I think red on blue", Refusal.OPINION, "I think"),
        ("red on blue when green is on yellow", Refusal.CONDITION, "when"),
        ("thanks for putting red on blue", Refusal.REPORT, "thanks for"),
        ("imagine putting red on blue", Refusal.HYPOTHETICAL, "imagine"),
        ("I already put red on blue", Refusal.REPORT, "already"),
        ("put red on blue, otherwise on yellow", Refusal.FALLBACK, "otherwise"),
        ("put red on blue, or if you can't, on green", Refusal.FALLBACK, "if you can't"),
    ],
)
def test_what_is_not_a_request_is_refused_quoting_the_words_that_say_so(text, refusal, quoted):
    m = read(text)
    assert m.refusal is refusal and m.act is not SpeechAct.REQUEST
    assert f"'{quoted}'" in m.reason and "nothing will move" in m.reason


@pytest.mark.parametrize(
    "text, colour",
    [("red on blue on green on red", R), ("red -> blue -> red", R), ("I want blue under red under blue", B)],
)
def test_a_tower_that_names_a_block_twice_is_impossible_and_says_which(text, colour):
    m = read(text)
    assert m.refusal is Refusal.CYCLE and m.kind == "impossible" and f"the {colour} block" in m.reason


@pytest.mark.parametrize(
    "text",
    [
        "put red on blue but don't touch blue",
        "put red on blue and leave red alone",
        "put red on blue without moving red",
    ],
)
def test_a_block_to_keep_that_a_placement_uses_is_refused(text):
    assert read(text).refusal is Refusal.KEPT_MOVED


def test_a_block_to_keep_that_no_placement_uses_is_kept():
    m = read("put red on blue and leave green alone")
    assert not m.refused and m.kept == (G,) and _placements("put red on blue and leave green alone") == ((R, B),)


def test_more_placements_than_the_planner_does_are_refused_with_the_count():
    m = read("red on blue, green on red, yellow on green, blue on yellow")
    assert m.refusal is Refusal.TOO_MANY and "4 placements" in m.reason


def test_refusal_messages_quote_the_sentence_as_typed():
    m = read("RED -> BLUE -> RED")
    assert "'RED -> BLUE -> RED'" in m.reason  # not the normalised "red -> blue -> red"
    m = read("make a 3 block tower: red, green")  # a list without a direction: its quote as typed
    assert m.refusal is Refusal.TOWER_ORDER and m.reason.startswith("'make a 3 block tower: red, green'"), m.reason
    m = read("put the red block on the blue plate")
    assert m.refusal is Refusal.UNKNOWN and m.kind == "unknown" and "'plate'" in m.reason


def test_blocks_named_by_where_they_are_are_read_by_the_grammar_with_the_lexicons_values():
    m = read("put the warm one on the far left on the block farthest from you")
    assert m.reader == "grammar"
    ((pick, place),) = m.placements
    assert pick.properties == ("warm", "side_left") and not pick.colour_words and not pick.unspecified
    assert place.properties == ("farthest",) and not place.explicit
    # "on the left of" is a place beside a block, not a block's name: not read by the grammar
    with pytest.raises(GrammarError):
        parse([t for t in tokenize("put red on the block on the left of blue").tokens if t.cls != "filler"])


@pytest.mark.parametrize(
    "text, refusal",
    [
        ("don't put red on blue, put green on blue", Refusal.NEGATED),  # is blue to be used or not?
        ("put red in the corner", Refusal.PLACE),
        ("put red on the left of blue", Refusal.PLACE),
        ("Put red on blue. No, green.", Refusal.REPAIRED),
        ("hello, how are you", Refusal.CHIT_CHAT),
        ("the red one", Refusal.NO_PLACEMENT),
        ("red then blue", Refusal.NOT_READ),
    ],
)
def test_what_the_grammar_does_not_read_whole_is_refused_with_the_reason_its_words_give(text, refusal):
    m = read(text)
    assert m.refusal is refusal and m.kind == refusal.verdict_kind and not m.placements, (text, m.reason)


def test_a_negation_that_rules_out_a_block_it_also_asks_for_is_not_parsed():
    with pytest.raises(GrammarError):
        parse([t for t in tokenize("don't put red on blue, put green on blue").tokens if t.cls != "filler"])


def test_self_repairs_negations_numbered_steps_and_ordering_words_are_read_by_the_grammar():
    def said(text):
        m = read(text)
        assert m.reader == "grammar", text
        out: list[tuple[str, str]] = []
        for a, b in m.placements:  # "it" as the place: the block moved just before
            out.append((a.colour_words[0], b.colour_words[0] if not b.previous else out[-1][0]))
        return out

    assert said("put green, I mean red, on blue") == [("red", "blue")]
    assert said("put red on green, no, on blue") == [("red", "blue")]
    assert said("put red on blue, I mean green on yellow") == [("green", "yellow")]
    assert said("1. red on blue 2. green on red") == [("red", "blue"), ("green", "red")]
    assert said("red on blue green on red") == [("red", "blue"), ("green", "red")]  # dictated
    assert said("put green on red after red on blue") == [("red", "blue"), ("green", "red")]
    assert said("do green on yellow last, red on blue first") == [("red", "blue"), ("green", "yellow")]
    assert said("before putting green on red, put red on blue") == [("red", "blue"), ("green", "red")]
    assert said("don't put red on blue, put green on yellow") == [("green", "yellow")]
    assert said("put yellow on blue, not on green") == [("yellow", "blue")]
    assert said("put red, not green, on blue") == [("red", "blue")]
    assert said("after putting red on blue, put green on it") == [("red", "blue"), ("green", "red")]
    for unread in (
        "2. red on blue 1. green on yellow",  # a numbered list out of order
        "put red on blue, after that, oops, green on red",  # a repair after 'then' is not one
        "don't put red on blue green on yellow",
    ):  # neither, or only the first?
        assert read(unread).refused, unread


def test_the_grammar_builds_only_when_no_sentence_has_two_derivations():
    from lark import Lark
    from lark.exceptions import GrammarError as LarkGrammarError

    from dreamplan.language.grammar import _parser

    assert _parser().options.parser == "lalr" and _parser().options.strict
    with pytest.raises(LarkGrammarError):  # the same check refuses an ambiguous grammar
        Lark("start: a | b\na: X Y?\nb: X\n%declare X Y", parser="lalr", lexer=_parser().options.lexer, strict=True)


def test_the_meaning_as_json_names_its_reading_as_read_not_executed():
    d = read("put red on blue").as_dict()
    assert "placements" not in d and d["placements_read"][0]["pick"]["colour_words"] == [R]
    assert d["act"] == "request" and d["refusal"] is None


def test_each_refusal_of_the_language_doc_is_what_its_example_gets():
    """docs/language.md lists every Refusal with an example: each example gets that refusal, with that kind."""
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "language.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| ([A-Z_]+) \| (\w+) \| (.*) \|$", doc, re.M)
    assert {name for name, _, _ in rows} == {r.name for r in Refusal}
    for name, kind, example in rows:
        assert Refusal[name].verdict_kind == kind, name
        for sentence in re.findall(r'"([^"]+)"', example)[:1]:
            m = read(sentence)
            assert m.refusal is Refusal[name] and m.kind == kind, (sentence, m.refusal, m.kind)


@pytest.mark.parametrize(
    "text, refusal, said, instead",
    [
        # a relation other than "on": what would make the end state, with the block it moves instead
        ("put blue under red", Refusal.UNDER, "'put blue under red'", "'put red on blue' (that moves red, not blue)"),
        ("put red under blue", Refusal.UNDER, "'put red under blue'", "say 'put blue on red'"),
        ("put red next to blue", Refusal.PLACE, "'next to'", "say which block goes on which"),
        # "on top" said of a storey that is not the last: which block is on top?
        (
            "build a tower: blue, then red, then green on top, then yellow",
            Refusal.STOREY_MISPLACED,
            "'green on top'",
            "list the storeys from the bottom with the top one last",
        ),
        ("build a tower: red, green, blue", Refusal.TOWER_ORDER, "'build a tower: red, green, blue'", "at the bottom"),
        ("green on top", Refusal.NOTHING_BEFORE, "'green on top'", "name the block it goes on"),
        ("is red on blue?", Refusal.QUESTION, "'is red'", "makes it a question"),
    ],
)
def test_each_refusal_says_what_was_not_understood_and_what_to_type_instead(text, refusal, said, instead):
    m = read(text)
    assert m.refusal is refusal and not m.placements, (text, m.refusal, m.reason)
    assert m.reason.startswith(said) and instead in m.reason and "nothing will move" in m.reason, m.reason
    assert "is not read as placements" not in m.reason  # the generic message, which says no why


def test_unknown_words_are_named_with_the_verb_agreeing():
    assert read("put the red ball on blue").reason.startswith("'ball' means nothing to the planner")
    assert read("put red on the ball and the mug").reason.startswith("'ball' and 'mug' mean nothing")
    assert read("put the ball on the mug with the cup").reason.startswith("'ball', 'mug' and 'cup' mean nothing")


@pytest.mark.parametrize(
    "text, placements",
    [
        ("put red on blue, actually put it on green", ((R, G),)),
        ("put red on blue, no, put it on green", ((R, G),)),
        ("place the yellow block on red, no wait, put it on blue", ((Y, B),)),
    ],
)
def test_a_self_repair_with_it_moves_the_block_of_the_placement_it_repairs(text, placements):
    assert _placements(text) == placements


@pytest.mark.parametrize(
    "text",
    [
        "put red on blue, actually put it on red",  # red on itself
        "put red on blue, actually put green on it",  # on red or on blue?
        "put red on blue, actually put it down",
        "put red on blue, i mean green",
    ],
)
def test_a_self_repair_that_does_not_say_one_placement_is_still_refused(text):
    assert read(text).refused, text
