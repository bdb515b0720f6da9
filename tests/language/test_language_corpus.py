"""The whole committed corpus (tests/language/corpus/): each sentence gets the verdict it must get on the
flat scene of seed 5 (every block on the table), with no planner: a ``run`` sentence is ok with exactly its
placements in order, a ``refuse`` sentence is anything but ok (executing it is the worst failure)."""

from __future__ import annotations

import pytest

from corpus import corpus, not_yet
from dreamplan.planner.verdict import decide

LINES = corpus()
GAPS = not_yet()


@pytest.fixture(scope="module")
def obs():
    from dreamplan.sim.loader import load_scene

    return load_scene(seed=5).observe()


def _params():
    for line in LINES:
        marks = [pytest.mark.xfail(strict=True, reason="listed in not_yet.tsv")] if line.sentence in GAPS else []
        yield pytest.param(line, marks=marks, id=f"{line.source}:{line.sentence[:60]}")


@pytest.mark.parametrize("line", list(_params()))
def test_each_corpus_sentence_gets_its_verdict(obs, line):
    v = decide(None, obs, line.sentence)
    if line.expect == "refuse":
        assert not v.ok, (line.sentence, v.reason)
    else:
        assert v.ok, (line.sentence, v.kind, v.reason)
        assert tuple(v.best.placements) == line.placements, (line.sentence, v.best.placements)


def test_the_corpus_is_broad_and_well_formed():
    kinds = {ln.kind for ln in LINES if ln.source == "people.tsv"}
    for k in (
        "arrows",
        "end states",
        "abbreviations, typos, glued words",
        "everyday colour words",
        "questions whether a placement would be wise",
        "requests taken back in the next sentence",
        "cyclic stacks",
        "negations",
        "hypotheticals",
        "reports of the past",
        "chit-chat",
        "conditions",
        "fallbacks",
        "kept blocks",
    ):
        assert k in kinds, k
    said = [ln.sentence for ln in LINES]
    assert len(said) == len(set(said)), "a sentence is in the corpus twice"
    assert len(LINES) >= 600 and sum(ln.expect == "refuse" for ln in LINES) >= 250
    assert set(GAPS) <= set(said), set(GAPS) - set(said)
