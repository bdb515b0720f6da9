"""Instructions for tasks of several placements: towers, chains and separate stacks.

The same two families as single placements (:mod:`dreamplan.language.generator`):

templated
    A placement template repeated with ``then`` ("put red on blue, then put green on
    red"), a tower from the bottom up ("build a tower with blue at the bottom, then
    yellow, then red"), two stacks with ``and`` ("put red on blue and yellow on
    green") and, for a four-block tower in the conventional order, "stack all four
    blocks with red at the bottom".
natural
    Clauses in the style of the natural single-placement commands joined by many
    connectors (then, after that, next, first ... then ... finally), the block just
    placed referred to as "it", towers said many ways ("make a tower: blue at the
    bottom, yellow on it, red on top"), references by property in the first clause
    only (later clauses name blocks whose place has changed), and the same noise.

The conventional order of "stack all four ... with X at the bottom" (the order is not
said): the other blocks in the order of :data:`~dreamplan.tasks.COLOURS`.

Held-out phrasing (test split only): the connectors in ``HELD_OUT_CONNECTORS``, the
verb "pile" and the tower rule "from the ground up: A, B, C".
"""

from __future__ import annotations

import numpy as np

from dreamplan.language.generator import (
    HELD_OUT_CONNECTORS,
    HELD_OUT_RULES,
    TEMPLATES,
    SceneFacts,
    Sentence,
    _Ctx,
    _finish,
    _ref,
    _NOUNS,
    _POLITE_POST,
    _POLITE_PRE,
    _PREPS,
    _VERBS,
)
from dreamplan.tasks import COLOURS, Task

__all__ = [
    "HELD_OUT_CONNECTORS",
    "SEQUENCE_HELD_OUT_RULES",
    "tower_of",
    "conventional_tower",
    "two_stacks",
    "templated_sequence",
    "natural_sequence",
    "sequence_commands",
]

_CONNECTORS = (", then", " and then", ". then", ", after that", ", next", "; then", " and after that", ", and then")
SEQUENCE_HELD_OUT_RULES = frozenset({"held_out_connector", "tower_ground_up", "held_out_pile"})
_ORDINAL_LAST = ("finally", "lastly", "and finally", "then finally")


def tower_of(task: Task) -> list[str] | None:
    """The blocks bottom first when ``task`` builds one tower upwards (each placement
    puts a block on the one placed just before), else None."""
    ps = task.placements
    if any(ps[j].place != ps[j - 1].pick for j in range(1, len(ps))):
        return None
    return [ps[0].place] + [g.pick for g in ps]


def conventional_tower(bottom: str) -> Task:
    """The four-block tower "stack all four with ``bottom`` at the bottom" means: the
    other blocks in COLOURS order."""
    order = [bottom] + [c for c in COLOURS if c != bottom]
    return Task.of(*[(order[j + 1], order[j]) for j in range(3)])


def two_stacks(task: Task) -> bool:
    """True for two placements that share no block (two separate stacks)."""
    ps = task.placements
    return len(ps) == 2 and not ({ps[0].pick, ps[0].place} & {ps[1].pick, ps[1].place})


def _bottom_free(tower: list[str], stacked_on: dict[str, str] | None) -> bool:
    return not stacked_on or tower[0] not in stacked_on


def templated_sequence(task: Task, rng: np.random.Generator, stacked_on: dict[str, str] | None = None) -> Sentence:
    """One templated sentence for a task of two or three placements. ``stacked_on``:
    {block: block under it} at the start (a tower's "bottom" must stand on the table)."""
    tower = tower_of(task)
    r = rng.uniform()
    if (
        tower is not None
        and len(tower) == 4
        and task == conventional_tower(tower[0])
        and r < 0.5
        and _bottom_free(tower, stacked_on)
    ):
        return Sentence(f"stack all four blocks with {tower[0]} at the bottom", "templated", ("seq_stack_all",))
    if tower is not None and r < 0.45 and _bottom_free(tower, stacked_on):
        rest = ", then ".join(tower[1:])
        return Sentence(f"build a tower with {tower[0]} at the bottom, then {rest}", "templated", ("seq_tower",))
    if two_stacks(task) and r < 0.6:
        a, b = task.placements
        return Sentence(f"put {a.pick} on {a.place} and {b.pick} on {b.place}", "templated", ("seq_two_stacks",))
    k = int(rng.integers(len(TEMPLATES)))
    clauses = [TEMPLATES[k].format(a=g.pick, b=g.place) for g in task.placements]
    return Sentence(", then ".join(clauses), "templated", (f"seq_template_{k}",))


def _clause(ctx: _Ctx, pick: str, place: str, *, first: bool, prev_pick: str | None) -> str:
    """One placement as a clause: verb, the block, a preposition, where."""
    a = _ref(ctx, pick, exclude=None, allow_property=first)
    if prev_pick is not None and place == prev_pick and ctx.rng.uniform() < 0.5:
        b = ("it", "top of it", "that one", "the one you just placed")[int(ctx.rng.integers(4))]
        ctx.rules.append("seq_pronoun")
        prep = "on"
    else:
        b = _ref(ctx, place, exclude=pick, allow_property=first)
        prep = ctx.choice(_PREPS, "prep")
    if ctx.held_out and ctx.rng.uniform() < 0.2:
        ctx.rules.append("held_out_pile")
        verb = "pile"
    else:
        verb = ctx.choice(_VERBS, "verb")
    return f"{verb} {a} {prep} {b}"


def _connector(ctx: _Ctx, last: bool) -> str:
    if ctx.held_out and ctx.rng.uniform() < 0.35:
        ctx.rules.append("held_out_connector")
        return HELD_OUT_CONNECTORS[int(ctx.rng.integers(len(HELD_OUT_CONNECTORS)))]
    if last and ctx.rng.uniform() < 0.3:
        ctx.rules.append("seq_finally")
        return ", " + _ORDINAL_LAST[int(ctx.rng.integers(len(_ORDINAL_LAST)))]
    return _CONNECTORS[int(ctx.rng.integers(len(_CONNECTORS)))]


def _tower_sentence(ctx: _Ctx, tower: list[str], task: Task) -> str:
    rng = ctx.rng
    noun = ctx.choice(_NOUNS, "noun")
    if ctx.held_out and rng.uniform() < 0.3:
        ctx.rules.append("tower_ground_up")
        return f"build a tower from the ground up: {', '.join(tower[:-1])} and {tower[-1]}"
    if len(tower) == 4 and task == conventional_tower(tower[0]) and rng.uniform() < 0.4:
        ctx.rules.append("seq_stack_all")
        return (
            "stack all four {n}s, {b} at the bottom",
            "put all the {n}s in one tower with {b} at the bottom",
            "make one tall stack of every {n}, the {b} one at the bottom",
        )[int(rng.integers(3))].format(n=noun, b=tower[0])
    r = rng.uniform()
    if r < 0.3:
        ctx.rules.append("seq_tower_bottom_up")
        return f"make a tower with the {tower[0]} {noun} at the bottom, then {', then '.join(tower[1:])}"
    if r < 0.55:
        ctx.rules.append("seq_tower_list")
        top = "on top" if len(tower) > 2 else "on it"
        mid = "".join(f", {c} on it" for c in tower[1:-1])
        return f"build a tower: {tower[0]} at the bottom{mid}, {tower[-1]} {top}"
    if r < 0.75:
        ctx.rules.append("seq_tower_order")
        return f"stack the {noun}s {', '.join(tower[:-1])} and {tower[-1]}, from the bottom up"
    ctx.rules.append("seq_tower_top_down")
    return f"i want a tower with {tower[-1]} on top, {' under it, then '.join(reversed(tower[:-1]))} at the bottom"


def natural_sequence(
    task: Task,
    rng: np.random.Generator,
    facts: SceneFacts | None = None,
    *,
    allow_held_out: bool = False,
    stacked_on: dict[str, str] | None = None,
) -> Sentence:
    """One natural-language command for a task of two or three placements."""
    ctx = _Ctx(rng, facts, allow_held_out)
    tower = tower_of(task)
    if tower is not None and _bottom_free(tower, stacked_on) and rng.uniform() < 0.35:
        text = _tower_sentence(ctx, tower, task)
    elif two_stacks(task) and rng.uniform() < 0.4:
        ctx.rules.append("seq_two_stacks")
        a, b = task.placements
        text = (
            f"{_clause(ctx, a.pick, a.place, first=True, prev_pick=None)} and "
            f"{ctx.choice(('', 'also ', 'then '))}{_ref(ctx, b.pick, exclude=None, allow_property=False)} "
            f"{ctx.choice(_PREPS, 'prep')} {_ref(ctx, b.place, exclude=b.pick, allow_property=False)}"
        )
    else:
        ps = task.placements
        first_word = rng.uniform() < 0.3
        parts = [("first " if first_word else "") + _clause(ctx, ps[0].pick, ps[0].place, first=True, prev_pick=None)]
        if first_word:
            ctx.rules.append("seq_first")
        for j in range(1, len(ps)):
            conn = _connector(ctx, last=(j == len(ps) - 1))
            parts.append(f"{conn} {_clause(ctx, ps[j].pick, ps[j].place, first=False, prev_pick=ps[j - 1].pick)}")
        text = "".join(parts)
        ctx.rules.append("seq_chain")
    if not text.startswith("i want") and rng.uniform() < 0.25:
        ctx.rules.append("polite_prefix")
        text = f"{ctx.choice(_POLITE_PRE, 'polite_pre')} {text}"
    if rng.uniform() < 0.1:
        ctx.rules.append("polite_suffix")
        text = f"{text} {_POLITE_POST[int(rng.integers(len(_POLITE_POST)))]}"
    text = _finish(ctx, text)
    rules = tuple(dict.fromkeys(ctx.rules))
    return Sentence(text, "natural", rules, held_out=bool((HELD_OUT_RULES | SEQUENCE_HELD_OUT_RULES) & set(rules)))


def sequence_commands(
    task: Task,
    rng: np.random.Generator,
    facts: SceneFacts | None = None,
    *,
    n_templated: int = 2,
    n_natural: int = 3,
    allow_held_out: bool = False,
    stacked_on: dict[str, str] | None = None,
) -> list[Sentence]:
    """The commands of one episode of several placements, as
    :func:`~dreamplan.language.generator.generate_commands` for one: ``n_templated``
    templated, then ``n_natural`` natural (held-out phrasing, with ``allow_held_out``,
    for commands 0, 2, ... only). ``stacked_on``: {block: block under it} at the start
    (a tower's "bottom" must stand on the table)."""
    out = [templated_sequence(task, rng, stacked_on) for _ in range(n_templated)]
    out += [
        natural_sequence(task, rng, facts, allow_held_out=allow_held_out and i % 2 == 0, stacked_on=stacked_on)
        for i in range(n_natural)
    ]
    return out
