"""The verdict on tasks of several placements (issue 12): parsing every phrasing of the
sequence generator and hand-written ones, refusals, the arrangement the camera sees
(stacked scenes), single placements unchanged, and the plan each reading gets (a
fake planner). No test needs the shipped model to carry out a sequence."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

import numpy as np
import pytest

from dreamplan.execution.options import RunOptions
from dreamplan.language.generator import SceneFacts
from dreamplan.language.sequences import (
    HELD_OUT_CONNECTORS,
    SEQUENCE_HELD_OUT_RULES,
    conventional_tower,
    natural_sequence,
    templated_sequence,
)
from dreamplan.language.meaning import read as understand
from dreamplan.language.reference import canonical_instruction, canonical_sequence
from dreamplan.language.tokens import tokenize
from dreamplan.language.words import common_words
from dreamplan.perception.blocks import HUES
from dreamplan.planner.verdict import Alternative, _Seen, decide, seen_arrangement, sequence_readings
from dreamplan.tasks import COLOURS, Task, random_task, sequence_problems

R, G, Y, B = "red", "green", "yellow", "blue"


def _scene_view(seed: int) -> tuple[dict[str, _Seen], SceneFacts]:
    """A made-up view of the four blocks (image x, distance) and the same as a person sees it."""
    rng = np.random.default_rng([seed, 99])
    xs, ds = rng.permutation([0.1, 0.35, 0.6, 0.85]), rng.permutation([0.3, 0.4, 0.5, 0.6])
    seen = {c: _Seen((0.0, 0.0, 0.0), 360 * h, float(xs[i]), float(ds[i])) for i, (c, h) in enumerate(HUES.items())}
    return seen, SceneFacts({c: v.image_x for c, v in seen.items()}, {c: v.distance for c, v in seen.items()})


def _read(
    text: str, seen: dict[str, _Seen] | None = None, below: dict[str, str | None] | None = None
) -> list[tuple[tuple[str, str], ...]]:
    """The readings of ``text`` that can be done from ``below`` (language only)."""
    seen = seen or _scene_view(0)[0]
    p = understand(text)
    assert p.kind in ("stack", "ambiguous"), (text, p)
    rs, why, _ = sequence_readings(p, seen)
    return [r for r in rs if not sequence_problems(Task.of(*r), below)]


# -- parsing ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text, placements",
    [
        ("put red on blue, then put green on red", ((R, B), (G, R))),
        ("put red on blue, then put green on it", ((R, B), (G, R))),
        (
            "Stack red onto blue and then place the green cube on top of it, finally put yellow on that one.",
            ((R, B), (G, R), (Y, G)),
        ),
        ("put red on blue, followed by green on the one you just placed", ((R, B), (G, R))),
        ("put red on blue. once that's done, pile green upon it", ((R, B), (G, R))),
        ("put red on blue, afterwards put yellow on green", ((R, B), (Y, G))),
        ("first put yellow on green, next put red on yellow", ((Y, G), (R, Y))),
        ("put red on blue thne green on red", ((R, B), (G, R))),  # a typo of the connector
        ("put red on blue and yellow on green", ((R, B), (Y, G))),
        ("set the red box atop that green cube and this yellow cube onto this blue block", ((R, G), (Y, B))),
        ("build a tower with blue at the bottom, then yellow, then red", ((Y, B), (R, Y))),
        ("make a tower with the green cube at the bottom, then red", ((R, G),)),
        ("build a tower: blue at the bottom, yellow on it, red on top", ((Y, B), (R, Y))),
        ("stack the blocks blue, yellow and red, from the bottom up", ((Y, B), (R, Y))),
        ("i want a tower with red on top, yellow under it, then blue at the bottom", ((Y, B), (R, Y))),
        (
            "i want a tower with green on top, red under it, then yellow under it, then blue at the bottom",
            ((Y, B), (R, Y), (G, R)),
        ),
        ("build a tower from the ground up: blue, yellow and red", ((Y, B), (R, Y))),
        ("Please bulid a towr with blue at the bottm, then yellow, then red", ((Y, B), (R, Y))),  # typos
        ("stack all four blocks with yellow at the bottom", ((R, Y), (G, R), (B, G))),
        ("make one tall stack of every cube, the blue one at the bottom", ((R, B), (G, R), (Y, G))),
    ],
)
def test_sequences_parse_into_their_placements(text, placements):
    p = understand(text)
    assert p.kind == "stack" and len(p.placements) == len(placements), p
    assert (p.pick.colour_words, p.place.colour_words) == ((placements[0][0],), (placements[0][1],))
    assert _read(text) == [placements]


def test_stack_all_four_is_the_conventional_order_and_says_so():
    for bottom in COLOURS:
        p = understand(f"stack all four blocks with {bottom} at the bottom")
        want = tuple((g.pick, g.place) for g in conventional_tower(bottom).placements)
        assert _read(f"stack all four blocks with {bottom} at the bottom") == [want]
        assert p.notes and "conventional order" in p.notes[0] and bottom in p.notes[0]
    # the order of the rest is the colour order red, green, yellow, blue without the bottom block
    assert [g.pick for g in conventional_tower(B).placements] == [R, G, Y]


def test_it_is_the_block_placed_just_before_even_when_named_by_a_property():
    seen, _ = _scene_view(0)
    leftmost = min(seen, key=lambda c: seen[c].image_x)
    place = next(c for c in COLOURS if c != leftmost)
    other = next(c for c in COLOURS if c not in (leftmost, place))
    text = f"put the leftmost block on {place}, then put {other} on it"
    p = understand(text)
    assert p.then[0][1].previous and not p.then[0][1].colour_words
    assert _read(text, seen) == [((leftmost, place), (other, leftmost))]


@pytest.mark.parametrize(
    "text, words",
    [
        ("put red on blue, then green on red, then yellow on green, then blue on yellow", "4 placements"),
        ("build a tower with red at the bottom, then green, then blue, then yellow, then red", "tower of 5 blocks"),
        ("build a tower", "does not say"),
        ("stack all four blocks with the leftmost one at the bottom", "order"),
        ("put red on blue, then move green to the left", "place"),
    ],
)
def test_what_the_planner_cannot_do_is_unsupported_with_a_reason(text, words):
    p = understand(text)
    assert p.refused and p.kind in ("unsupported", "unknown", "impossible"), p
    assert text in p.reason or words.strip("'") in p.reason, p.reason  # the person's own words


@pytest.mark.parametrize(
    "text, order",
    [
        ("stack all four blocks", (R, G, Y, B)),
        ("stack every block into a tower", (R, G, Y, B)),
        ("stack all of the cubes", (R, G, Y, B)),
        ("stack the blocks", (R, G, Y, B)),
        ("stack the blocks with yellow at the bottom and red at the top", (Y, G, B, R)),
        ("stack all four with blue at the top", (R, G, Y, B)),
        ("stack all four blocks: green first", (G, R, Y, B)),
    ],
)
def test_all_four_without_the_whole_order_is_the_conventional_order_and_says_so(text, order):
    """A tower of all four whose order is said in part (or not at all): the bottom block said
    (else the first in the colour order), the rest in the colour order, the top block said last."""
    p = understand(text)
    assert p.kind == "stack", p
    want = tuple((order[j + 1], order[j]) for j in range(3))
    assert _read(text) == [want]
    assert p.notes and "conventional order" in p.notes[0] and ", ".join(order) in p.notes[0]


@pytest.mark.parametrize(
    "text, placements",
    [
        ("build a 3 block tower from the bottom up: blue, red, green", ((R, B), (G, R))),
        ("build a 3-block tower: blue, red, green (bottom to top)", ((R, B), (G, R))),
        ("make 2 stacks: red on blue and green on yellow", ((R, B), (G, Y))),
        ("stack all 4 blocks", ((G, R), (Y, G), (B, Y))),
    ],
)
def test_a_count_typed_as_a_digit_is_read_as_the_word(text, placements):
    assert _read(text) == [placements]


def test_other_digits_stay_as_typed():
    p = understand("put block 2 on block 3")
    assert p.kind == "unknown" and p.unknown_words == ("2", "3"), p


@pytest.mark.parametrize(
    "text",
    [
        "make a tower of red, green and blue with blue on the bottom",
        "build a tower of red and green with blue at the bottom",
        "stack all four: red, green with blue at the bottom",
        "stack all four blocks: red, green, yellow with blue at the bottom",
    ],
)
def test_a_list_whose_direction_is_not_said_is_refused(text):
    p = understand(text)
    assert p.refused and not p.placements and text in p.reason, p


@pytest.mark.parametrize(
    "text, words",
    [
        ("don't stack the blocks", "not to do"),
        ("do not stack all four blocks", "not to do"),
        ("never stack the blocks", "not to do"),
        ("don't build a tower with red at the bottom, then green, then blue", "not to do"),
        ("stack the blocks on the left", "'left'"),
        ("stack all the small blocks", "'small'"),
        ("stack the blocks in a row", "'row'"),
        ("stack all four blocks with the big one at the bottom", "'big'"),
        ("stack all the blocks except the big one", ""),
        ("stack all blocks with blue at the bottom except red", ""),
    ],
)
def test_all_four_negated_or_restricted_is_never_the_conventional_tower(text, words):
    """Words that negate or restrict the request would be dropped by the conventional
    order: the instruction is refused, naming them."""
    p = understand(text)
    assert p.refused and p.kind in ("unsupported", "unknown", "impossible"), p
    assert text in p.reason or words.strip("'") in p.reason, p.reason  # the person's own words


def test_stacking_on_each_other_names_no_block():
    assert _read("could you stack all four blocks on top of each other please") == [((G, R), (Y, G), (B, Y))]
    assert _read("stack the cubes from the bottom: red, yellow, blue") == [((Y, R), (B, Y))]  # three, as listed


def test_a_tower_naming_a_block_twice_is_impossible():
    p = understand("build a tower with red at the bottom, then blue, then red")
    assert p.kind == "impossible" and "red block under itself" in p.reason


@pytest.mark.parametrize(
    "text",
    [
        "first grasp red, then lift it, then move it to blue and open the gripper",
        "go to red, grab it, lift it up, then put it down on blue",
        "put red on green, no, on blue",
        "put the red one on the green one... actually on the blue one",
        "place red onto blue and not onto green",
        "pick up red and put it on blue",
        "take the red block and put it on the blue block",
        "see the red block? put it on the blue one",
        "Put red on blue. Thanks!",
    ],
)
def test_one_placement_with_connector_words_stays_one_placement(text):
    p = understand(text)
    assert not p.refused and len(p.placements) == 1, (text, p.reason)


def _typo_made_a_word(s) -> bool:
    """The generator's typo in sentence ``s`` turned a word into another common English
    word the lexicon does not know."""
    return "noise_typo" in s.rules and any(
        w in common_words() and w in tokenize(w).unknown for w in re.findall(r"[a-z']+", s.text.lower())
    )


def _typo_near_another_word(s, p) -> bool:
    """The generator's typo in sentence ``s`` made a word that is one slip from more than one
    common English word ("twhen": "then", or "when", which would make it a condition): ``p`` is
    refused naming it, since which was meant is not clear."""
    from rapidfuzz.distance import OSA

    return (
        "noise_typo" in s.rules
        and p.kind == "unknown"
        and bool(p.unknown_words)
        and all(
            sum(OSA.distance(w, c) == 1 for c in common_words()) > 1  # "twhen": then, when
            for w in p.unknown_words
        )
    )


def test_every_phrasing_of_the_sequence_generator_is_understood():
    rules: set[str] = set()
    n = refused = alike = 0
    for seed in range(500):
        rng = np.random.default_rng([seed, 12])
        seen, facts = _scene_view(seed)
        stacked = seed % 2 == 1
        below = {c: None for c in COLOURS}
        if stacked:  # one tower of two blocks to start from
            a, b = (COLOURS[int(i)] for i in rng.permutation(4)[:2])
            below[a] = b
        task = random_task(rng, int(rng.integers(2, 4)), below)
        stacked_on = {c: v for c, v in below.items() if v}
        want = tuple((g.pick, g.place) for g in task.placements)
        sentences = [templated_sequence(task, rng, stacked_on)]
        sentences += [
            natural_sequence(task, rng, facts, allow_held_out=held, stacked_on=stacked_on)
            for held in (False, True, True)
        ]
        for s in sentences:
            rules |= set(s.rules)
            n += 1
            p = understand(s.text)
            if _typo_near_another_word(s, p):
                refused += 1
                continue
            if _typo_made_a_word(s) and p.kind not in ("stack", "ambiguous"):
                # a typo that made another English word ("pile" -> "pie") is not read as the word meant:
                # the instruction is refused with that word named, never read as something else
                assert set(p.unknown_words) & common_words(), (s, p)
                refused += 1
                continue
            if any(
                a.properties and a.properties == b.properties and a.text.lower().split() == b.text.lower().split()
                for a, b in p.placements
            ):
                # "the cube farthest from you on top of the cube farthest from you": the generator means the
                # farthest of the rest; a person is asked (tests/planner/test_verdict.py); 6 of 15,000 single commands
                alike += 1
                continue
            got = _read(s.text, seen, below)
            assert got == [want], (s, got, understand(s.text))
    for rule in (
        "seq_template_0",
        "seq_template_5",
        "seq_tower",
        "seq_two_stacks",
        "seq_stack_all",
        "seq_pronoun",
        "seq_first",
        "seq_finally",
        "seq_tower_bottom_up",
        "seq_tower_list",
        "seq_tower_order",
        "seq_tower_top_down",
        "ref_leftmost",
        "noise_typo",
        *SEQUENCE_HELD_OUT_RULES,
    ):
        assert rule in rules, rule
    assert n == 2000 and refused <= 10, refused  # measured: 2 of 2000
    assert alike <= 5, alike  # measured: 2 of 2000


@pytest.mark.parametrize("connector", HELD_OUT_CONNECTORS)
def test_each_held_out_connector(connector):
    text = f"put red on blue{connector} put green on it"
    assert _read(text) == [((R, B), (G, R))], text


def test_canonical_sequence():
    assert canonical_sequence([(R, B)]) == canonical_instruction(R, B)
    assert (
        canonical_sequence([(R, B), (G, R)])
        == "put the red block on the blue block, then put the green block on the red block"
    )
    assert _read(canonical_sequence([(R, B), (G, R), (Y, G)])) == [((R, B), (G, R), (Y, G))]
    with pytest.raises(ValueError):
        canonical_sequence([])


# -- the verdict from language and perception (no planner) -----------------------------------
@pytest.fixture(scope="module")
def stacked_scenes():
    from dreamplan.sim.loader import load_scene
    from dreamplan.sim.scene import sample_layout

    out = []
    for seed in (0, 2, 5, 8):  # towers of 3, 3, 3 and 3 blocks
        sim = load_scene(seed=seed, arrangement="stacked")
        out.append((seed, sim.observe(), dict(sample_layout(seed, "stacked").stacked_on)))
    return out


@pytest.fixture(scope="module")
def flat_scenes():
    from dreamplan.sim.loader import load_scene

    return [(seed, load_scene(seed=seed).observe()) for seed in (0, 5, 7)]


def test_the_arrangement_the_camera_sees(stacked_scenes, flat_scenes):
    for seed, obs, on in stacked_scenes:
        assert seen_arrangement(obs) == {c: on.get(c) for c in COLOURS}, seed
    for seed, obs in flat_scenes:
        assert seen_arrangement(obs) == dict.fromkeys(COLOURS), seed
    seed, obs, _ = stacked_scenes[0]
    no_cam = type(obs)(obs.rgb, obs.depth, obs.joints)  # no calibration: every block counts as on the table
    assert seen_arrangement(no_cam) == {}


def test_single_placements_in_a_stacked_scene(stacked_scenes):
    for seed, obs, on in stacked_scenes:
        top = {b: a for a, b in on.items()}  # {block: the block on it}
        covered = [c for c in COLOURS if c in top]
        free = [c for c in COLOURS if c not in top]
        for x in covered:
            dest = next(c for c in free if c != x and on.get(x) != c)
            v = decide(None, obs, f"put {x} on {dest}")
            assert v.kind == "impossible" and not v.alternatives, (seed, v.reason)
            assert v.reason.startswith(f"{x} on {dest}: the {top[x]} block stands on the {x} block"), v.reason
            pick = next(c for c in free if c != x)
            v = decide(None, obs, f"put {pick} on {x}")
            assert v.kind == "impossible" and f"the {top[x]} block already stands on the {x} block" in v.reason
        for p in free:
            for q in free:
                if p != q and on.get(p) != q:
                    v = decide(None, obs, f"put {p} on {q}")
                    assert v.kind == "ok" and v.best.placements == ((p, q),), v.reason
        # a role left open keeps only the readings that can be done
        dest = free[0]
        v = decide(None, obs, f"put the block on the {dest} one")
        movable = {c for c in free if c != dest and on.get(c) != dest}
        assert {a.pick for a in v.alternatives} == movable, v.reason


def test_flat_scenes_are_unaffected(flat_scenes):
    for seed, obs in flat_scenes:
        for p in COLOURS:
            for q in COLOURS:
                if p != q:
                    v = decide(None, obs, f"put the {p} block on the {q} block")
                    assert v.kind == "ok" and v.best.placements == ((p, q),) and v.reason == f"put {p} on {q}", seed
        v = decide(None, obs, "put the block on the blue one")
        assert v.kind == "ambiguous" and len(v.alternatives) == 3


def test_sequences_in_seeded_scenes(stacked_scenes, flat_scenes):
    seed, obs = flat_scenes[0]
    v = decide(None, obs, "put red on blue, then blue on red")
    assert v.kind == "impossible" and not v.alternatives
    assert v.reason == "placement 2 (blue on red): the red block stands on the blue block, so it cannot be picked up"
    v = decide(None, obs, "put red on blue, then green on red")
    assert v.kind == "ok" and v.best.placements == ((R, B), (G, R)) and v.reason == "put red on blue, then green on red"
    d = v.as_dict()
    assert d["alternatives"][0]["placements"] == [{"pick": R, "place": B}, {"pick": G, "place": R}]
    json.dumps(d)
    v = decide(None, obs, "stack all four blocks with blue at the bottom")
    assert v.kind == "ok" and v.best.placements == ((R, B), (G, R), (Y, G)) and "conventional order" in v.reason
    for seed, obs, on in stacked_scenes:
        below = {c: on.get(c) for c in COLOURS}
        rng = np.random.default_rng([seed, 3])
        for k in (2, 3):
            task = random_task(rng, k, below)
            want = tuple((g.pick, g.place) for g in task.placements)
            v = decide(None, obs, canonical_sequence(want))
            assert v.kind == "ok" and v.best.placements == want, (seed, v.reason)
        bottom = next(c for c in COLOURS if c in on.values() and c not in on)  # the tower's bottom block
        v = decide(
            None,
            obs,
            f"put {bottom} on {next(c for c in COLOURS if c not in on and c not in on.values())}, then put red on it",
        )
        assert v.kind == "impossible" and "placement 1" in v.reason and "cannot be picked up" in v.reason
        assert "the camera sees" in v.reason


# -- the plan of each reading (a fake planner) -----------------------------------------------
@dataclass
class _FakePlan:
    made: tuple[tuple[str, str], ...]
    roles: tuple[dict[str, float], dict[str, float]] = ({}, {})
    steps: list = field(default_factory=list)
    unknown_words: list = field(default_factory=list)

    def placements(self) -> list[tuple[str, str]]:
        return list(self.made)

    def implied_goal(self) -> tuple[str | None, str | None]:
        return (self.made[0][0], self.made[-1][1]) if self.made else (None, None)

    def role_probabilities(self) -> tuple[dict[str, float], dict[str, float]]:
        return dict(self.roles[0]), dict(self.roles[1])

    def as_dict(self) -> dict:
        return {"plan": [{"placement": list(x)} for x in self.made]}


class _FakePlanner:
    """Plans what a canonical sentence says; the instruction as said gets ``said_plan``."""

    def __init__(self, said_plan: tuple[tuple[str, str], ...]):
        self.said_plan = said_plan
        self.calls: list[str] = []

    def imagine(self, obs, text, *, obs0=None, images=True, restart=False):
        self.calls.append(text)
        if text.startswith("put the ") and " block on the " in text:
            made = tuple(
                tuple(c.removeprefix("put the ").split(" block on the "))
                for c in text.removesuffix(" block").split(" block, then ")
            )
            return _FakePlan(tuple((a, b.removesuffix(" block")) for a, b in made))
        return _FakePlan(self.said_plan)


def test_the_plan_as_said_is_kept_when_it_carries_out_the_reading(flat_scenes):
    _, obs = flat_scenes[0]
    text = "put red on blue, then put green on it"
    planner = _FakePlanner(((R, B), (G, R)))
    v = decide(planner, obs, text)
    assert v.kind == "ok" and v.best.instruction == text and v.best.plan.made == ((R, B), (G, R))
    assert v.best.carried_out and planner.calls == [text]


def test_a_plan_that_does_not_carry_out_the_reading_is_made_again_from_the_canonical_sentence(flat_scenes):
    _, obs = flat_scenes[0]
    text = "put red on blue, then put green on it"
    planner = _FakePlanner(((R, B),))  # a model of one placement stops after the first
    v = decide(planner, obs, text)
    want = canonical_sequence(((R, B), (G, R)))
    assert v.kind == "ok" and v.best.instruction == want and planner.calls == [text, want]
    assert v.best.plan.made == ((R, B), (G, R)) and v.best.carried_out
    # the canonical plan is carried out by this fake; a plan of other placements is not
    alt = Alternative(R, B, 1.0, text, _FakePlan(((R, B),)), then=((G, R),))
    assert not alt.carried_out and alt.placements == ((R, B), (G, R))
    assert not Alternative(R, B, 1.0, text, _FakePlan(((R, B), (Y, R))), then=((G, R),)).carried_out
    assert not Alternative(R, B, 1.0, text, None, then=((G, R),)).carried_out


def test_single_placement_plans_are_chosen_as_before(flat_scenes):
    _, obs = flat_scenes[0]
    planner = _FakePlanner(((R, B),))
    v = decide(planner, obs, "red on blue please")
    assert v.kind == "ok" and v.best.instruction == "red on blue please" and v.best.carried_out
    assert v.best.placements == ((R, B),) and v.best.then == ()
    planner = _FakePlanner(((G, B),))  # the model, a second reader, read it otherwise: asked, never ok
    v = decide(planner, obs, "red on blue please")
    assert v.kind == "ambiguous" and "green on blue" in v.reason and "red on blue" in v.reason
    assert v.best.instruction == canonical_instruction(R, B) and v.best.carried_out  # the reading's own plan
    planner = _FakePlanner(((G, B),))  # a sentence not in the model's wording is not cross-read
    v = decide(planner, obs, "red -> blue")
    assert v.kind == "ok" and v.best.instruction == canonical_instruction(R, B) and v.best.carried_out


def test_every_reading_of_an_open_role_gets_its_own_plan(flat_scenes):
    _, obs = flat_scenes[0]
    planner = _FakePlanner(((R, B), (G, R)))
    v = decide(planner, obs, "put red on blue, then put a block on it")
    assert v.kind == "ambiguous" and {a.then[0][0] for a in v.alternatives} == {G, Y}
    for a in v.alternatives:
        assert a.carried_out and a.plan.made == a.placements
        assert a.probability == pytest.approx(0.5)


def test_the_verdicts_condition_judges_the_sequence_families_in_a_stacked_scene():
    from dreamplan.evaluation.verdicts import aggregate_verdicts, evaluate_verdict_episode
    from dreamplan.language.verdict_families import ALL_VERDICT_FAMILIES, SEQUENCE_FAMILIES

    class NoPlans:
        """A planner whose plans make no placement: nothing is carried out, nothing executed."""

        size = 96

        def imagine(self, obs, text, **kw):
            return _FakePlan(())

    rec = evaluate_verdict_episode("fake", NoPlans(), 3, RunOptions(controller="servo"))
    assert not any(r["executed"] for r in rec["commands"])
    rows = rec["commands"]
    assert [r["family"] for r in rows] == list(ALL_VERDICT_FAMILIES)
    seq = [r for r in rows if r["family"] in SEQUENCE_FAMILIES]
    assert all(r["sequence"] and not r["executed"] for r in seq)
    ok = next(r for r in seq if r["family"] == "sequence")
    assert ok["verdict"]["kind"] == "ok" and ok["verdict"]["top_correct"], ok
    assert ok["verdict"]["alternatives"][0]["placements"] == ok["truth"] and ok["carried_out"] is False
    assert ok["arrangement"]  # the scene starts stacked
    bad = next(r for r in seq if r["family"] == "sequence_impossible")
    assert bad["verdict"]["kind"] == "impossible" and not bad["verdict"]["alternatives"], bad
    agg = aggregate_verdicts([json.loads(json.dumps(rec))])
    assert set(agg["families"]) == set(ALL_VERDICT_FAMILIES)
    assert agg["families"]["sequence"]["right_reading"]["count"] == 1


def test_held_out_sequence_phrasing_never_reaches_train_or_validation():
    from dreamplan.language.verdict_families import SEQUENCE_FAMILIES, sequence_command

    held = 0
    for seed in range(0, 300, 3):
        below = {R: B} if seed % 2 else None
        for k, fam in enumerate(SEQUENCE_FAMILIES):
            case = sequence_command(fam, np.random.default_rng([seed, 11, 6 + k]), below=below)
            assert not case.sentence.held_out and not any(
                "held_out" in r or r in SEQUENCE_HELD_OUT_RULES for r in case.sentence.rules
            ), case
            case = sequence_command(fam, np.random.default_rng([seed, 11, 6 + k]), below=below, allow_held_out=True)
            held += case.sentence.held_out
    assert held > 20
