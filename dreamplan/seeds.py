"""The split of scene seeds: below :data:`EVAL_SEED_START` for collection, training and
tuning; from it on reserved for evaluation (held-out scenes, and held-out looks).

A module of its own, importing nothing, so the command line's ``--help`` can show the
split without loading :mod:`dreamplan.tasks` (which needs numpy); ``dreamplan.tasks``
exports the same name.
"""

from __future__ import annotations

__all__ = ["EVAL_SEED_START"]

EVAL_SEED_START = 10000  #: scene seeds from here on are reserved for evaluation
