"""Gymnasium environments (the ``gym`` extra: ``pip install 'dreamplan[gym]'``).

Importing this package registers ``dreamplan/Tabletop-v0`` (:class:`TabletopEnv`)::

    import gymnasium as gym
    import dreamplan.envs
    env = gym.make("dreamplan/Tabletop-v0", controller="servo")

or, without the import, ``gym.make("dreamplan.envs:dreamplan/Tabletop-v0")``
(Gymnasium imports the module before the ``:``). Gymnasium 1.x has no plugin entry
points for environments, so registration happens on import.

For libraries that take only arrays (Stable-Baselines3, most PPO and behaviour-cloning
code), :func:`make_token_env` gives the same environment with the instruction as token
ids in a ``Box`` (:class:`TokenInstruction`, the vocabulary exposed).
"""

from __future__ import annotations

from dreamplan._deps import require

require("gymnasium")  # a missing extra is a MissingDependencyError naming it

from dreamplan.envs.spaces import action_from_goal, goal_from_action, to_observation  # noqa: E402
from dreamplan.envs.tabletop import MAX_STEPS, TabletopEnv  # noqa: E402
from dreamplan.envs.tokens import TokenInstruction, make_token_env, shipped_vocabulary  # noqa: E402

__all__ = [
    "ENV_ID",
    "TabletopEnv",
    "MAX_STEPS",
    "action_from_goal",
    "goal_from_action",
    "to_observation",
    "register",
    "TokenInstruction",
    "make_token_env",
    "shipped_vocabulary",
]

ENV_ID = "dreamplan/Tabletop-v0"


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (done on import; repeating it is harmless)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="dreamplan.envs.tabletop:TabletopEnv")


register()
