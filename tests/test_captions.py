"""Steps in English: one function says every subgoal the way a person reads it."""

from dreamplan.tasks import Goal, Subgoal, caption, true_plan


def test_a_placement_reads_as_five_english_steps():
    assert [str(s) for s in true_plan(Goal("red", "blue"))] == [
        "align over red",
        "grasp red",
        "lift red",
        "carry red over blue",
        "release red on blue",
    ]


def test_whatever_a_model_predicts_is_said_as_it_is():
    # a model can predict tuples no true plan has: they are said, never dressed up as a sensible step
    assert caption("grasp", "red", "green") == "grasp red holding green"
    assert caption("lift", "red", "green") == "lift red holding green"
    assert caption("lift", "red", None) == "lift red"
    assert caption("move", "blue", None) == "move over blue, hand empty"
    assert caption("release", "blue", None) == "release over blue, hand empty"
    assert caption("align", "red", "yellow") == "align over red holding yellow"
    assert caption("push", "red", None) == "push red"


def test_json_keeps_the_tuple():
    s = Subgoal("move", "blue", "red")
    assert s.as_dict() == {"verb": "move", "to_obj": "blue", "with_obj": "red"} and str(s) == "carry red over blue"
