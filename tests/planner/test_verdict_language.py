"""The language front end of the verdict: everyday instructions, not the generator's."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest

from dreamplan.language.meaning import read as understand


@pytest.mark.parametrize(
    "text, kind",
    [
        # not stacking: locations, other relations, pick-only, push/throw, questions, chit-chat, negation
        ("move the red block to the left", "unsupported"),
        ("put red next to blue", "unsupported"),
        ("set the green cube beneath the yellow one", "unsupported"),
        ("put the red block in front of the blue block", "unsupported"),
        ("place red on the left of blue", "unsupported"),
        ("pick up the green cube", "unsupported"),
        ("grab yellow and hold it", "unsupported"),
        ("push the yellow block forward", "unsupported"),
        ("toss the blue cube", "unsupported"),
        ("bring me the yellow block", "unsupported"),
        ("don't move anything", "unsupported"),
        ("Do not touch the blocks!", "unsupported"),
        ("never put red on blue", "unsupported"),
        # said as what not to do, without "not": never executed
        ("no stacking red on blue", "unsupported"),
        ("no putting the red block on the blue one", "unsupported"),
        ("avoid putting red on blue", "unsupported"),
        ("please refrain from putting red on blue", "unsupported"),
        ("quit stacking red on blue", "unsupported"),
        ("no red on blue", "unsupported"),  # "no smoking", or "no -- red on blue"? asked, not guessed
        # taken back at the end
        ("red on blue? no", "unsupported"),
        ("put red on blue. wait, no", "unsupported"),
        ("put red on blue... actually, nevermind", "unsupported"),
        ("put red on blue, cancel that", "unsupported"),
        ("build a tower with red at the bottom, then green, then blue. cancel that", "unsupported"),
        ("put red on blue then green on red... never mind", "unsupported"),
        ("stack the blocks, actually no", "unsupported"),
        ("put red on blue, no, don't", "unsupported"),
        ("put red on blue, please don't", "unsupported"),
        ("red on blue? not a chance", "unsupported"),
        ("red on blue? hell no", "unsupported"),
        ("put red on blue, forget it please", "unsupported"),
        ("put red on blue, nvm", "unsupported"),
        ("i forbid you to put red on blue", "unsupported"),
        ("quit trying to put red on blue", "unsupported"),
        ("what colour is the leftmost block?", "unsupported"),
        ("Which block is nearest to you?", "unsupported"),
        ("is the red one on top of the blue one?", "unsupported"),
        ("hi there", "unsupported"),
        ("thanks a lot", "unsupported"),
        ("red blue green yellow", "unsupported"),
        ("put red on blue and green on yellow", "stack"),  # two stacks: a task of two placements (issue 12)
        ("stack all of the cubes", "stack"),  # all four, in the conventional order (said in the verdict's reason)
        ("", "unsupported"),
        # cannot be done
        ("put the biggest block on blue", "impossible"),
        ("put the blue block on top of itself", "impossible"),
        ("red red red", "unsupported"),
        # words it cannot interpret
        ("florp the red block onto the blue one", "unknown"),
        ("put the red zindle on the blue block", "unknown"),
        ("put \U0001f7e5 on green", "unknown"),
        ("qwxz vvbn", "unknown"),
        # stacking requests (readings decided with the scene)
        ("could you stack the green cube on the yellow one?", "stack"),
        ("gently set red atop blue, thanks", "stack"),
        ("red on blue", "stack"),
        ("put the yellow block on the blue block, not on the green one", "stack"),
        ("don't put red on blue, put it on green", "stack"),
        ("no, put red on blue", "stack"),  # "no" answering, then the request
        ("no. put the red block on the blue one", "stack"),
        ("put red on blue, sorry", "stack"),  # an apology after the request corrects nothing
        ("put red on blue, do it", "stack"),
        ("put red on blue, no rush", "stack"),  # "rush" is not a verb to refuse here
        ("no rush, put red on blue", "stack"),
        ("put red on blue. don't wait", "stack"),  # urging, not taking back
        ("put red on blue, don't forget", "stack"),
        ("you can put red on blue, no?", "stack"),  # a tag question
        ("no blue, red on green", "stack"),  # blue ruled out: red on green
        ("put red on blue... never mind", "unsupported"),
        ("stacking red on blue please", "stack"),
        ("put it on blue", "stack"),  # nothing said before 'it': the block to move is open (asked)
        ("red blue", "ambiguous"),  # which goes on which is asked
    ],
)
def test_everyday_instructions_get_their_kind(text, kind):
    assert understand(text).kind == kind, understand(text)


def test_a_correction_keeps_the_corrected_place():
    for text in (
        "put the yellow block on the blue block, not on the green one",
        "not on the green one, on the blue one: put the yellow one there",
        "put yellow on green... no, on blue",
    ):
        p = understand(text)
        assert p.kind == "stack" and p.pick.colour_words == ("yellow",), text
        assert p.place.colour_words == ("blue",), text
        assert "green" in p.place.exclude or p.place.colour_words == ("blue",)
    p = understand("don't put red on blue, put it on green")
    assert (p.pick.colour_words, p.place.colour_words) == (("red",), ("green",))


def test_typos_of_known_words_keep_working_and_are_reported():
    p = understand("plaec teh red blok ontop of teh bleu one")
    assert p.kind == "stack" and p.pick.colour_words == ("red",) and p.place.colour_words == ("blue",)
    assert p.corrections["bleu"] == "blue" and p.corrections["plaec"] == "place"
    assert understand("put the blüe cube on grene").place.colour_words == ("green",)
    # a three-letter word is not "corrected" into a colour by a substitution
    assert understand("put the bed on blue").kind != "stack" or understand("put the bed on blue").pick.colour_words != (
        "red",
    )


def test_unspecified_blocks_leave_the_role_open():
    for text in ("put the block on the blue one", "stack it on blue", "put a cube on top of blue"):
        p = understand(text)
        assert p.kind == "stack" and p.pick.unspecified and p.place.colour_words == ("blue",), text


def test_colour_names_beyond_the_four_are_kept_for_grounding():
    p = understand("set the crimson cube atop the sky blue one")
    assert p.kind == "stack" and p.pick.colour_words == ("crimson",) and p.place.colour_words == ("skyblue",)
    assert not p.model_readable  # the model never saw these words


def test_the_verdict_families_get_their_verdicts_from_language_and_perception():
    from dreamplan.language.verdict_families import VERDICT_FAMILIES, verdict_command
    from dreamplan.perception.blocks import HUES
    from dreamplan.planner.verdict import _Seen, readings
    from dreamplan.tasks import random_goal

    def rgb(h: float) -> tuple[float, float, float]:  # a block's mean colour, as vivid as its hue
        return tuple(255.0 * v for v in colorsys.hsv_to_rgb(h, 1.0, 0.8))

    seen = {c: _Seen(rgb(h), 360 * h, 0.2 + 0.2 * i, None) for i, (c, h) in enumerate(HUES.items())}
    held = 0
    for seed in range(9000, 9060):  # below the evaluation seeds (10000 and up): never tuned on them
        goal = random_goal(np.random.default_rng([seed, 1]))
        for k, fam in enumerate(VERDICT_FAMILIES):
            case = verdict_command(fam, goal, np.random.default_rng([seed, 11, k]), allow_held_out=True)
            held += case.sentence.held_out
            p = understand(case.sentence.text)
            kind = p.kind
            if kind in ("stack", "ambiguous"):
                rs, _, _ = readings(p, seen)
                kind = "impossible" if not rs else ("ok" if len(rs) == 1 else "ambiguous")
                if case.readings:
                    assert set(rs) == set(case.readings), case
            assert kind == case.expected, case
    assert held > 50  # held-out phrasing is exercised


def test_held_out_verdict_phrasing_never_reaches_train_or_validation():
    from dreamplan.language.verdict_families import VERDICT_FAMILIES, verdict_command
    from dreamplan.tasks import random_goal

    for seed in range(1, 400, 10):
        goal = random_goal(np.random.default_rng([seed, 1]))
        for k, fam in enumerate(VERDICT_FAMILIES):
            case = verdict_command(fam, goal, np.random.default_rng([seed, 11, k]))
            assert not case.sentence.held_out and all("held_out" not in r for r in case.sentence.rules)


@pytest.mark.parametrize(
    "text, placement",
    [
        ("put green on yellow, don't put red on blue", ("green", "yellow")),
        ("put green on yellow and no red on blue", ("green", "yellow")),  # a bare ", no" is asked back
        ("put green on yellow but no red on blue please", ("green", "yellow")),
        ("put red on blue; do not put green on yellow", ("red", "blue")),
        ("red on blue. never green on yellow", ("red", "blue")),
        ("put red on blue, no stacking green on yellow", ("red", "blue")),
        ("put red on blue, then don't put green on red", ("red", "blue")),  # once "red on red", refused oddly
        ("put red on blue and don't put green on yellow", ("red", "blue")),
    ],
)
def test_a_placement_named_only_to_forbid_it_lends_no_block(text, placement):
    """A clause that forbids a placement supplies neither of its blocks: the request is the
    other clause's, never a mix of the two (these once read "green on blue")."""
    p = understand(text)
    assert p.kind == "stack" and len(p.placements) == 1, p
    pick, place = p.placements[0]
    assert (pick.colour_words, place.colour_words) == ((placement[0],), (placement[1],)), p
