"""Tasks of several placements said the way people type them (not the training
generator): the verdict in a flat scene (seed 5) with no planner, and the rule that a
verdict ``ok`` never leaves out or changes a placement the sentence says."""

from __future__ import annotations

import numpy as np
import pytest

from corpus import not_yet
from dreamplan.language.meaning import read as understand
from dreamplan.planner.verdict import decide
from dreamplan.tasks import random_task

R, G, Y, B = "red", "green", "yellow", "blue"


@pytest.fixture(scope="module")
def obs():
    from dreamplan.sim.loader import load_scene

    return load_scene(seed=5).observe()  # flat: every block on the table


# (sentence, verdict kind, placements of the best reading for "ok")
PEOPLE = [
    # comma / ordinal / period joined, no "then": a sequence in the order said
    ("red on blue, green on red", "ok", ((R, B), (G, R))),
    ("put red on blue, green on red, and yellow on green", "ok", ((R, B), (G, R), (Y, G))),
    ("first red on blue, second green on red", "ok", ((R, B), (G, R))),
    ("first, red on blue. second, green on red. third, yellow on green.", "ok", ((R, B), (G, R), (Y, G))),
    ("firstly put red on blue, secondly put green on red", "ok", ((R, B), (G, R))),
    ("Red on blue. Green on red. Yellow on green.", "ok", ((R, B), (G, R), (Y, G))),
    ("put red on blue; green on red; yellow on green", "ok", ((R, B), (G, R), (Y, G))),
    ("red onto blue, green onto red, yellow onto green", "ok", ((R, B), (G, R), (Y, G))),
    ("red on blue,green on red", "ok", ((R, B), (G, R))),
    ("red on blue , green on red ,", "ok", ((R, B), (G, R))),
    ("red on blue... green on red", "ok", ((R, B), (G, R))),
    ("Red on blue! Green on red!", "ok", ((R, B), (G, R))),
    ("1) red on blue 2) green on red", "ok", ((R, B), (G, R))),
    ("1. put red on blue 2. put green on red", "ok", ((R, B), (G, R))),
    ("step 1: red on blue, step 2: green on red", "ok", ((R, B), (G, R))),
    ("put red on blue. put green on red.", "ok", ((R, B), (G, R))),
    # "then" and friends
    ("put red on blue, then green on red", "ok", ((R, B), (G, R))),
    ("red on blue -- then green on red", "ok", ((R, B), (G, R))),
    ("first red on blue, then green on red, and finally yellow on green", "ok", ((R, B), (G, R), (Y, G))),
    ("put red on blue, and then green on red, and then yellow on green", "ok", ((R, B), (G, R), (Y, G))),
    ("red on blue; then green on red; finally yellow on green", "ok", ((R, B), (G, R), (Y, G))),
    ("stack red onto blue; next, stack yellow onto red", "ok", ((R, B), (Y, R))),
    ("pile green on yellow followed by blue on green", "ok", ((G, Y), (B, G))),
    ("Put the yellow cube onto the green one, and afterwards the red cube onto the blue one.", "ok", ((Y, G), (R, B))),
    ("put yellow on green. after that put red on yellow", "ok", ((Y, G), (R, Y))),
    ("put red on blue, and once that's done put green on red", "ok", ((R, B), (G, R))),
    ("stack green on yellow, and when you're done, put red on green", "ok", ((G, Y), (R, G))),
    # "and" / "plus" / "&": two stacks or a chain
    ("put red on blue and yellow on green", "ok", ((R, B), (Y, G))),
    ("put red on blue plus green on yellow", "ok", ((R, B), (G, Y))),
    ("red on blue & green on yellow", "ok", ((R, B), (G, Y))),
    ("put red on blue, and put yellow on green too", "ok", ((R, B), (Y, G))),
    ("put red on blue and green on red and yellow on green", "ok", ((R, B), (G, R), (Y, G))),
    ("two stacks please: red on blue, green on yellow", "ok", ((R, B), (G, Y))),
    ("I want two stacks: red on blue and green on yellow", "ok", ((R, B), (G, Y))),
    ("make two piles: red on blue, yellow on green", "ok", ((R, B), (Y, G))),
    # pronouns and "on top": the block placed just before
    ("stack red on blue then green on top", "ok", ((R, B), (G, R))),
    ("put red on blue and green on top", "ok", ((R, B), (G, R))),
    ("put red on blue, then put green on top of the stack", "ok", ((R, B), (G, R))),
    ("stack red on blue, then yellow on top, then green on top", "ok", ((R, B), (Y, R), (G, Y))),
    ("put red on blue, and then put green on top of it", "ok", ((R, B), (G, R))),
    ("put red on blue and then put green on that one", "ok", ((R, B), (G, R))),
    ("put red on blue and green on it", "ok", ((R, B), (G, R))),
    ("put red on blue, then put green on it, then put yellow on it", "ok", ((R, B), (G, R), (Y, G))),
    (
        "put red on blue, then put green on top of it, and then put yellow on top of that",
        "ok",
        ((R, B), (G, R), (Y, G)),
    ),
    ("red on blue, then green on the one you just placed", "ok", ((R, B), (G, R))),
    ("Can you stack the red block on the blue block and then the green one on top of it?", "ok", ((R, B), (G, R))),
    # reordering words: the clause after "after"/"but first"/"before that" is done first
    ("put green on top of red after putting red on blue", "ok", ((R, B), (G, R))),
    ("put green on red after you put red on blue", "ok", ((R, B), (G, R))),
    ("put green on red after red on blue", "ok", ((R, B), (G, R))),
    ("put green on red, but first put red on blue", "ok", ((R, B), (G, R))),
    ("before putting green on red, put red on blue", "ok", ((R, B), (G, R))),
    ("before you put green on red, put red on blue please", "ok", ((R, B), (G, R))),
    ("after putting red on blue, put green on it", "ok", ((R, B), (G, R))),
    ("once you've put red on blue, put green on it", "ok", ((R, B), (G, R))),
    ("put the green block on the red block once you have put the red block on the blue block", "ok", ((R, B), (G, R))),
    ("put red on blue before putting green on red", "ok", ((R, B), (G, R))),
    ("put red on blue. before that, put yellow on green", "ok", ((Y, G), (R, B))),
    # towers: base / foot / lowest / first = bottom; top / highest / last = top; listed orders
    ("build a tower with green at the base, then red, then blue", "ok", ((R, G), (B, R))),
    ("build a tower with blue at the foot, yellow in the middle, and red at the top", "ok", ((Y, B), (R, Y))),
    ("make a tower: green lowest, then blue, then red highest", "ok", ((B, G), (R, B))),
    ("build a tower, red first, then green, then blue last", "ok", ((G, R), (B, G))),
    ("build a tower with blue at the base and red on top", "ok", ((R, B),)),
    ("tower: blue base, red middle, green top", "ok", ((R, B), (G, R))),
    ("build a tower of green, red and blue, green at the base", "ok", ((R, G), (B, R))),
    ("stack the blocks into a tower: green, blue, red, yellow (bottom to top)", "ok", ((B, G), (R, B), (Y, R))),
    ("build me a tower, bottom to top: yellow, blue, green", "ok", ((B, Y), (G, B))),
    ("stack the cubes from the bottom: red, yellow, blue", "ok", ((Y, R), (B, Y))),
    ("make a tower with yellow, green, red from top to bottom", "ok", ((G, R), (Y, G))),
    ("tower, top to bottom: red, green, blue", "ok", ((G, B), (R, G))),
    ("build a tower: blue at the bottom, then yellow, then red", "ok", ((Y, B), (R, Y))),
    ("I'd like a tower with red at the very bottom, then blue, with green on top", "ok", ((B, R), (G, B))),
    ("make a three block tower: green at the bottom, red in the middle, yellow on top", "ok", ((R, G), (Y, R))),
    ("build a three-block tower with red on the bottom, green in the middle and blue on top", "ok", ((G, R), (B, G))),
    ("I'd like a tower: yellow bottom, green middle, red top", "ok", ((G, Y), (R, G))),
    ("stack all four blocks, red at the bottom", "ok", ((G, R), (Y, G), (B, Y))),  # the conventional order
    # politeness, questions, odd case and typos
    ("could you put red on blue and then green on red?", "ok", ((R, B), (G, R))),
    ("Would you please put red on blue, and then yellow on red? Thank you!", "ok", ((R, B), (Y, R))),
    ("please stack red on blue, and after that green on red. thanks!", "ok", ((R, B), (G, R))),
    ("would you mind putting red on blue, then green on red please", "ok", ((R, B), (G, R))),
    ("hey robot, red on blue then green on red pls", "ok", ((R, B), (G, R))),
    ("put red on blue, green on red, thanks a lot", "ok", ((R, B), (G, R))),
    ("put red on blue. thanks! then green on red please", "ok", ((R, B), (G, R))),
    ("put red on blue? then green on red?", "ok", ((R, B), (G, R))),
    ("PUT RED ON BLUE THEN GREEN ON RED", "ok", ((R, B), (G, R))),
    ("rde on bleu, then gren on red", "ok", ((R, B), (G, R))),
    ("pleas put red on blue and than green on red", "ok", ((R, B), (G, R))),
    ("plaec red on bleu, then put green on red", "ok", ((R, B), (G, R))),
    ("put crimson on navy, then lime on crimson", "ok", ((R, B), (G, R))),
    # corrections: the corrected clause replaces the one taken back
    ("put red on green, no, on blue, then yellow on red", "ok", ((R, B), (Y, R))),
    ("put red on green, no wait, put red on blue, then green on red", "ok", ((R, B), (G, R))),
    ("don't put red on blue, put green on red and yellow on green", "ok", ((G, R), (Y, G))),
    # what cannot be done, or must be asked
    ("put red on blue then put blue on green", "impossible", None),  # blue is under red by then
    ("stack red on blue, then stack blue on red", "impossible", None),
    ("put red on blue, then green on blue", "impossible", None),  # blue already carries red
    ("put green on blue after putting red on blue", "impossible", None),
    ("put red on blue, green on red, yellow on green, blue on yellow", "unsupported", None),  # 4 placements
    ("put red on blue, or green on red", "unsupported", None),  # a choice, not two placements: ask which
    # "or" without a comma reads as two places for red (the one-placement parse): asked, never done
    ("put red on blue or green on red", "unsupported", None),
    ("put red on blue, then green on red, xd", "unknown", None),  # 'xd' blocks the cutting: never 1 of 2
    ("put red on blue, green on red, then stack the rest", "unsupported", None),  # "the rest": which order?
    ("put red on blue, then move green to the left", "unsupported", None),
    ("put red on blue, then put a block on it", "ambiguous", None),  # which block goes on red
    # a question about the plan, not a request: refused rather than guessed
    ("what if you put red on blue and then green on red", "unsupported", None),
    # one placement: unchanged
    ("put the red cube on the blue cube", "ok", ((R, B),)),
    ("stack green on yellow", "ok", ((G, Y),)),
    ("could you place the yellow one on top of the red one please?", "ok", ((Y, R),)),
    ("put red on green, no, on blue", "ok", ((R, B),)),
    ("put red on green, sorry, red on blue", "ok", ((R, B),)),
    ("put the red block on the blue block, thanks", "ok", ((R, B),)),
    ("red on blue", "ok", ((R, B),)),
    ("pick up red and put it on blue", "ok", ((R, B),)),
    ("put the yellow block on the blue block, not on the green one", "ok", ((Y, B),)),
]


@pytest.mark.parametrize("text, kind, placements", PEOPLE)
def test_what_people_type(obs, text, kind, placements, request):
    if text in not_yet():  # not read yet (refused): tests/language/corpus/not_yet.tsv
        request.applymarker(pytest.mark.xfail(strict=True, reason="listed in not_yet.tsv"))
    v = decide(None, obs, text)
    assert v.kind == kind, (text, v.kind, v.reason)
    if placements is not None:
        assert v.best.placements == placements, (text, v.best.placements, v.reason)


def test_the_list_is_broad():
    assert len(PEOPLE) >= 60
    assert sum(1 for _, k, p in PEOPLE if k == "ok" and p and len(p) > 1) >= 60


@pytest.mark.parametrize("text", [t for t, _, p in PEOPLE if p is not None and len(p) == 1 and "tower" not in t])
def test_single_placements_parse_as_one_placement(text):
    p = understand(text)
    assert not p.refused and len(p.placements) == 1, (text, p.reason)


# -- the rule: ok never drops or changes a placement said ------------------------------------
_CLAUSE = (
    "put {a} on {b}",
    "{a} on {b}",
    "place the {a} block onto the {b} one",
    "stack {a} on top of {b}",
    "put the {a} cube on the {b} cube",
    "{a} onto {b}",
    "set {a} on {b}",
)
_JOIN = (
    ", ",
    ", then ",
    " then ",
    " and ",
    ", and ",
    ". ",
    "; ",
    ", and then ",
    " and after that ",
    ". Then ",
    ", next ",
    "... ",
)
_BACK = (
    "put {a} on it",
    "{a} on top",
    "put {a} on top of it",
    "{a} on that one",
    "place {a} on top",
    "{a} on the one you just placed",
)
_WRAP = (
    "{}",
    "please {}",
    "could you {}?",
    "{} thanks",
    "hey robot, {}",
    "{}, please",
    "{}!",
    "ok so {}",
    "I'd like you to {}.",
)


def _typo(text: str, rng: np.random.Generator) -> str:
    """One transposition in a word that is not a colour (and not "on", "and")."""
    words = text.split(" ")
    cands = [k for k, w in enumerate(words) if w.isalpha() and len(w) >= 4 and w not in (R, G, Y, B)]
    if not cands:
        return text
    k = int(rng.choice(cands))
    w = words[k]
    j = int(rng.integers(1, len(w) - 2))
    words[k] = w[:j] + w[j + 1] + w[j] + w[j + 2 :]
    return " ".join(words)


def _variants(n: int):
    rng = np.random.default_rng(2024)
    flat = dict.fromkeys((R, G, Y, B))
    for i in range(n):
        task = random_task(rng, int(rng.integers(2, 4)), flat)
        want = tuple((g.pick, g.place) for g in task.placements)
        style = i % 4
        clauses = [str(rng.choice(_CLAUSE)).format(a=a, b=b) for a, b in want]
        for k in range(1, len(want)):  # the block placed just before, said as a pronoun or "on top"
            if want[k][1] == want[k - 1][0] and rng.random() < 0.4:
                clauses[k] = str(rng.choice(_BACK)).format(a=want[k][0])
        if rng.random() < 0.2:  # a word of manner inside a clause
            k = int(rng.integers(len(clauses)))
            clauses[k] = clauses[k] + " " + str(rng.choice(("carefully", "gently", "please", "for me", "now")))
        if style == 0:  # one joiner throughout
            j = str(rng.choice(_JOIN))
            text = j.join(clauses)
        elif style == 1:  # first / second / third
            text = ", ".join(f"{o} {c}" for o, c in zip(("first", "second", "third"), clauses))
        elif style == 2:  # mixed joiners, the last one with "and"
            text = clauses[0]
            for c in clauses[1:]:
                text += str(rng.choice(_JOIN[:9])) + c
        else:  # sentences
            text = " ".join(c[0].upper() + c[1:] + "." for c in clauses)
        text = str(rng.choice(_WRAP)).format(text)
        if rng.random() < 0.3:
            text = _typo(text, rng)
        yield text, want


def test_ok_never_drops_or_changes_a_placement_said(obs):
    n_ok = n = 0
    for text, want in _variants(240):
        v = decide(None, obs, text)
        n += 1
        if v.kind == "ok":
            assert v.best.placements == want, (text, v.best.placements, want)
            n_ok += 1
        else:  # never a shortened task: asked or refused with a reason
            assert v.kind in ("ambiguous", "unsupported", "unknown"), (text, v.kind, v.reason)
            assert v.reason
    assert n == 240 and n_ok >= 0.95 * n, n_ok


@pytest.mark.parametrize(
    "text",
    [
        "put red on blue, then green on red, xd",
        "red on blue, green on red, cheers mate xD",
        "red on blue 3 green on red 4 yellow on green 5 blue on yellow",
        "put red on blue, green on red, then stack the rest",
    ],
)
def test_a_sentence_with_more_placements_than_read_is_never_a_stack(text):
    p = understand(text)
    assert p.kind != "stack" or len(p.placements) >= 2, (text, p)
    if p.kind == "unsupported":
        assert p.reason
