"""The evaluation's condition registry: every name parsed once into a typed object."""

from __future__ import annotations

import pytest

from dreamplan.errors import UnknownNameError
from dreamplan.evaluation.conditions import (
    APPEARANCE_CONDITIONS,
    CONDITIONS,
    GROUPS,
    REGISTRY,
    SEQUENCE_CONDITIONS,
    Appearance,
    Published,
    SequenceCondition,
    Verdicts,
    condition,
    expand_conditions,
    model_free,
)


def test_each_name_is_one_registered_object_of_its_kind():
    assert all(condition(name) is c and c.name == name for name, c in REGISTRY.items())
    assert [type(condition(n)) for n in CONDITIONS] == [Published] * 4
    assert isinstance(condition("verdicts"), Verdicts)
    look = condition("appearance:light:outside:natural")
    assert isinstance(look, Appearance) and (look.family, look.where, look.source) == ("light", "outside", "natural")
    seq = condition("sequence:3:gt-action")
    assert isinstance(seq, SequenceCondition) and (seq.k, seq.source, seq.arrangement) == (3, "gt-action", "flat")
    assert len(APPEARANCE_CONDITIONS) == 16 and len(SEQUENCE_CONDITIONS) == 13


def test_what_a_condition_runs_is_read_from_its_fields():
    assert [n for n, c in REGISTRY.items() if c.model_free] == [
        "oracle",
        "sequence:1:oracle",
        "sequence:2:oracle",
        "sequence:3:oracle",
    ]
    assert model_free("sequence:2:oracle") and not model_free("stacked") and not model_free("no such condition")
    assert condition("prospection").from_instruction and not condition("gt-action").from_instruction
    assert condition("template").seeds(10000, 3) == [10000, 10001, 10002]


def test_an_unknown_name_is_refused_with_the_closest_valid_one():
    with pytest.raises(
        UnknownNameError,
        match=r"unknown condition 'sequence:2:natrual' \(did you mean "
        r"'sequence:2:natural'\?\)",
    ):
        condition("sequence:2:natrual")


def test_groups_expand_in_order_without_repeats_and_keep_unknown_names_for_the_check():
    assert expand_conditions("all") == CONDITIONS == GROUPS["all"]
    assert expand_conditions("appearance:block") == tuple(
        n for n in APPEARANCE_CONDITIONS if REGISTRY[n].family == "block"
    )  # type: ignore[attr-defined]
    assert expand_conditions("sequence:1, template,all") == (
        *GROUPS["sequence:1"],
        "template",
        "oracle",
        "gt-action",
        "natural",
    )
    assert expand_conditions("sequence:9") == ("sequence:9",)
    assert all(set(members) <= set(REGISTRY) for members in GROUPS.values())
