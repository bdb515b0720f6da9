"""Re-planning after a failed step: which subgoals to run next.

When the step monitor (:mod:`dreamplan.perception.monitor`) finds that a step did not
do what its subgoal says, the planner imagines a new plan from the current
observation, with the instruction and the first observation (what was asked is still
what the person asked). The subgoal decoder was trained on demonstrations, which hold
no failures: from a scene after a fault its plan is often a sensible continuation
("grasp red, lift, move, release" when a grasp slipped at the block) but sometimes
not (after a drop it says "move" with an empty hand, because the fingers are closed).
So the new plan is accepted only when

- it continues the plan the person confirmed: after dropping repeats of its last
  step (the decoder pads a plan that ends early with more ``release``), it is a
  suffix of that plan, so it stacks the same block on the same block; and
- it agrees with what the monitor saw: with the block not in the hand it must
  start by going to the block (``align`` or ``grasp``).

Otherwise the whole placement is tried again from ``align``. Either way every goal is
computed by the actor from the current observation just before its step.
"""

from __future__ import annotations

from dataclasses import dataclass

from dreamplan.tasks import Subgoal

__all__ = ["DEFAULT_ATTEMPTS", "NextPlan", "next_plan", "trim_repeats"]

DEFAULT_ATTEMPTS = 3  #: attempts at a plan before a run gives up (the first one included)


@dataclass(frozen=True)
class NextPlan:
    """The subgoals to run next, and how they were chosen: ``"re-planned"`` (the
    planner's new plan was accepted) or ``"retry"`` (the placement again from the
    start), with a reason a person can read."""

    subgoals: tuple[Subgoal, ...]
    source: str
    reason: str


def trim_repeats(subgoals: list[Subgoal]) -> list[Subgoal]:
    """``subgoals`` without repeats of the last one at its end."""
    out = list(subgoals)
    while len(out) > 1 and out[-1] == out[-2]:
        out.pop()
    return out


def next_plan(confirmed: list[Subgoal], replanned: list[Subgoal], *, hand_empty: bool) -> NextPlan:
    """What to run after a failed step.

    confirmed: the plan the run started with (what the person accepted).
    replanned: the planner's plan from the current observation.
    hand_empty: the monitor saw no block in the hand.
    """
    new = trim_repeats(replanned)
    k = len(new)
    is_suffix = 0 < k <= len(confirmed) and list(confirmed[-k:]) == new
    starts_at_block = new[0].verb in ("align", "grasp") if new else False
    if is_suffix and (starts_at_block or not hand_empty):
        return NextPlan(tuple(new), "re-planned", "the planner's new plan continues the confirmed plan from "
                                                  f"'{new[0]}'")
    why = ("it does not continue the confirmed plan" if not is_suffix else
           f"it starts with '{new[0]}' although no block is in the hand")
    return NextPlan(tuple(confirmed), "retry", f"the planner's new plan was not used ({why}); "
                                               "trying the whole placement again")
