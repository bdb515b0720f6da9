"""The evaluation's conditions as typed objects, registered once by name.

Every condition ``dreamplan eval --condition`` accepts is one frozen object in
:data:`REGISTRY` (name -> :class:`Condition`), made when this module is imported, as
Gymnasium registers its environments by id. A name is looked up once
(:func:`condition`); what a condition is (where its plan comes from, whether it
runs a model, which look or task it uses, its scene seeds) is read from the object's
type and fields, never from the pieces of its name. Names that stand for several
conditions (``all``, ``appearance``, ``appearance:FAMILY``, ``sequences``,
``sequence:K``) are the groups of :data:`GROUPS`; :func:`expand_conditions` turns a
``--condition`` value into condition names.

The kinds (see :mod:`dreamplan.evaluation.runner` and
:mod:`dreamplan.evaluation.sequences` for what each measures):

- :class:`Published`: ``oracle``, ``gt-action``, ``template``, ``natural``;
- :class:`Prospection` (``prospection``) and :class:`Verdicts` (``verdicts``);
- :class:`Appearance`: ``appearance:FAMILY:inside|outside:template|natural``;
- :class:`SequenceCondition`: ``sequence:K:SOURCE`` (K = 1..3) and ``stacked``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dreamplan.errors import DreamplanError, UnknownNameError
from dreamplan.sim.scene import held_out_look, sample_layout
from dreamplan.tasks import COLOURS, MAX_PLACEMENTS, Task

__all__ = [
    "PLAN_SOURCES",
    "LOOK_FAMILIES",
    "LOOK_WHERE",
    "STACKED",
    "TASK_STREAM",
    "Condition",
    "Published",
    "Prospection",
    "Verdicts",
    "Appearance",
    "SequenceCondition",
    "REGISTRY",
    "GROUPS",
    "CONDITIONS",
    "EXTRA_CONDITIONS",
    "APPEARANCE_CONDITIONS",
    "SEQUENCE_CONDITIONS",
    "condition",
    "is_condition",
    "model_free",
    "expand_conditions",
    "stacked_task",
]

PLAN_SOURCES = ("oracle", "gt-action", "template", "natural")  #: where a condition's plan comes from
LOOK_FAMILIES = ("table", "light", "camera", "block")  #: appearance conditions: what part of the look is held out
LOOK_WHERE = ("inside", "outside")  #: appearance conditions: inside the training envelope, or just outside it
STACKED = "stacked"  #: the condition of one placement on a tower the scene starts with
TASK_STREAM = 7  #: the task of a sequence condition's scene seed s comes from default_rng([s, TASK_STREAM])
_MAX_SEED_SEARCH = 50  #: the stacked condition looks at most this many seeds per episode asked for


@dataclass(frozen=True)
class Condition:
    """One evaluation condition. ``name``: as given to ``--condition`` and written in
    every record; ``source``: where the plan comes from (one of :data:`PLAN_SOURCES`:
    the expert's true goals, the true subgoals, a templated or a natural command)."""

    name: str
    source: str

    @property
    def model_free(self) -> bool:
        """True when no model runs (the expert's goals): the condition runs once, whatever
        models are compared, and its records have no model."""
        return self.source == "oracle"

    @property
    def from_instruction(self) -> bool:
        """True when the plan is imagined from a command (templated or natural)."""
        return self.source in ("template", "natural")

    def seeds(self, start: int, episodes: int) -> list[int]:
        """The scene seeds of ``episodes`` episodes from seed ``start``: consecutive."""
        return list(range(start, start + episodes))


@dataclass(frozen=True)
class Published(Condition):
    """One of the paper's four conditions (``oracle``, ``gt-action``, ``template``,
    ``natural``); its name is its plan source."""


@dataclass(frozen=True)
class Prospection(Condition):
    """Templated commands whose imagined future is compared with what happens."""


@dataclass(frozen=True)
class Verdicts(Condition):
    """One command of every verdict family per seed: its verdict and, where it is ``ok``,
    its execution (:mod:`dreamplan.evaluation.verdicts`)."""


@dataclass(frozen=True)
class Appearance(Condition):
    """``template`` or ``natural`` (``source``) under a held-out look of ``family``
    (:data:`LOOK_FAMILIES`), ``where`` (:data:`LOOK_WHERE`) the training envelope."""

    family: str
    where: str

    def look(self, seed: int):  # noqa: ANN201 - a dreamplan.sim.look.Look
        """The scene look of scene ``seed`` (:func:`dreamplan.sim.scene.held_out_look`)."""
        return held_out_look(seed, self.family, outside=(self.where == "outside"))


@dataclass(frozen=True)
class SequenceCondition(Condition):
    """A task of ``k`` placements from a scene that starts ``arrangement`` (``flat``:
    ``sequence:K:SOURCE``; ``stacked``: one placement on the top of a tower of two,
    templated)."""

    k: int
    arrangement: str

    def seeds(self, start: int, episodes: int) -> list[int]:
        """Consecutive seeds; for ``stacked`` the first ``episodes`` seeds from ``start``
        on whose scene starts with a tower of two (:func:`stacked_task`)."""
        if self.arrangement != "stacked":
            return super().seeds(start, episodes)
        out: list[int] = []
        seed = start
        while len(out) < episodes:
            if seed - start > _MAX_SEED_SEARCH * episodes:  # pragma: no cover - two seeds in three qualify
                raise DreamplanError(f"found only {len(out)} scenes with a tower of two among seeds {start}-{seed}")
            if stacked_task(seed) is not None:
                out.append(seed)
            seed += 1
        return out


def stacked_task(seed: int) -> tuple[Task, dict[str, str]] | None:
    """The ``stacked`` condition's task on scene ``seed`` and the tower it starts with
    ({block: block under it}): X on Y, Y the top of a tower of two, X drawn from the
    two free blocks (``default_rng([seed, TASK_STREAM])``); None when the seed's
    stacked layout holds a tower of three."""
    on = dict(sample_layout(seed, "stacked").stacked_on)
    if len(on) != 1:
        return None
    ((top, _),) = on.items()
    free = [c for c in COLOURS if c not in on and c not in on.values()]
    pick = free[int(np.random.default_rng([seed, TASK_STREAM]).integers(len(free)))]
    return Task.of((pick, top)), on


def _all() -> tuple[Condition, ...]:
    published = tuple(Published(s, s) for s in PLAN_SOURCES)
    extra = (Verdicts("verdicts", "template"), Prospection("prospection", "template"))
    appearance = tuple(
        Appearance(f"appearance:{f}:{w}:{c}", c, f, w)
        for f in LOOK_FAMILIES
        for w in LOOK_WHERE
        for c in ("template", "natural")
    )
    sequences = tuple(
        SequenceCondition(f"sequence:{k}:{s}", s, k, "flat") for k in range(1, MAX_PLACEMENTS + 1) for s in PLAN_SOURCES
    ) + (SequenceCondition(STACKED, "template", 1, "stacked"),)
    return published + extra + appearance + sequences


REGISTRY: dict[str, Condition] = {c.name: c for c in _all()}  #: every condition, by name
CONDITIONS = tuple(c.name for c in REGISTRY.values() if isinstance(c, Published))  #: ``all``: the published four
#: conditions that measure more than the published ones (not part of ``all``)
EXTRA_CONDITIONS = tuple(c.name for c in REGISTRY.values() if isinstance(c, (Verdicts, Prospection)))
APPEARANCE_CONDITIONS = tuple(c.name for c in REGISTRY.values() if isinstance(c, Appearance))
#: every sequence condition, in the order ``--condition sequences`` runs them
SEQUENCE_CONDITIONS = tuple(c.name for c in REGISTRY.values() if isinstance(c, SequenceCondition))


def _groups() -> dict[str, tuple[str, ...]]:
    looks = [c for c in REGISTRY.values() if isinstance(c, Appearance)]
    tasks = [c for c in REGISTRY.values() if isinstance(c, SequenceCondition)]
    out = {"all": CONDITIONS, "appearance": APPEARANCE_CONDITIONS, "sequences": SEQUENCE_CONDITIONS}
    out.update({f"appearance:{f}": tuple(c.name for c in looks if c.family == f) for f in LOOK_FAMILIES})
    out.update(
        {
            f"sequence:{k}": tuple(c.name for c in tasks if c.k == k and c.arrangement == "flat")
            for k in range(1, MAX_PLACEMENTS + 1)
        }
    )
    return out


#: names that stand for several conditions, and the conditions they stand for, in order
GROUPS: dict[str, tuple[str, ...]] = _groups()


def condition(name: str) -> Condition:
    """The registered condition called ``name``; raises
    :class:`~dreamplan.errors.UnknownNameError` naming the valid ones (and the closest)."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise UnknownNameError(
            "condition",
            name,
            (
                *CONDITIONS,
                *EXTRA_CONDITIONS,
                "all",
                "appearance",
                *APPEARANCE_CONDITIONS,
                "sequences",
                *SEQUENCE_CONDITIONS,
            ),
        ) from None


def is_condition(name: str, kind: type[Condition] | tuple[type[Condition], ...]) -> bool:
    """True when ``name`` is a registered condition of type ``kind`` (or of one of the
    types ``kind`` holds); False for any other name: a record or a table row of
    something else."""
    return isinstance(REGISTRY.get(name), kind)


def model_free(name: str) -> bool:
    """True when ``name`` is a registered condition that runs no model
    (:attr:`Condition.model_free`); False for any other name."""
    found = REGISTRY.get(name)
    return found is not None and found.model_free


def expand_conditions(text: str) -> tuple[str, ...]:
    """The condition names a ``--condition`` value stands for: a comma-separated list of
    condition names and groups (:data:`GROUPS`), each once, in order. A name that is
    neither is kept, for :func:`condition` to refuse with the valid choices."""
    out: list[str] = []
    for part in (p.strip() for p in text.split(",")):
        if part:
            out += GROUPS.get(part, (part,))
    return tuple(dict.fromkeys(out))
