"""Imagined block positions anchored to what the camera sees.

The world model decodes, for every imagined step, where each block will be
(``ImaginedStep.learned_blocks``, [m], world frame). Those decodes are a few mm off
even for a block that never moves (the keypoint head reads a latent, not the
image), and the moved block's resting height after a release is read from an
imagined latent too. A person checking the plan, and a program reading
``plan.json``, wants the plan's consequences in the scene as it is. So the positions
the runtime reports (``ImaginedStep.blocks``, ``imagined_blocks`` in ``plan.json``)
combine the world model's decode with the blocks located in the observation the plan
starts from (:func:`dreamplan.perception.blocks.locate_blocks`: the RGB-D image and
the camera's calibration, what the robot sees; never a simulator pose), step by step:

1. A block the step does not carry, whose decode stays within ``STILL_M`` of where it
   stood at the step before (where it is seen, before the first step), stays exactly
   there: the world model says it does not move, the camera says where it is. A block
   seen with another on top of it counts as not seen (its top face is hidden, and its
   centre, estimated from its sides, is 1.5 cm off at the median).
2. The block a ``release`` puts down, when its decode lies within ``REST_XY_M`` (xy)
   and ``REST_Z_M`` (z) of resting on the block it is released on, rests on that block:
   that block's x, y, and its centre plus one block (``BLOCK_SIZE``) up.
3. Otherwise the decode is kept: a carried block (from the step that carries it until
   a release rests it on a block), a block the camera does not see, or a block the
   world model imagines elsewhere without carrying it: shown there at that step (the
   person should see it), while the next step is compared with where it stood.

The decodes themselves stay in the plan (``learned_blocks``, ``imagined_blocks_learned``
in ``plan.json``). The thresholds were chosen on validation-split seeds
(docs/outputs.md, ``benchmarks/validation_seeds.py --conditions prospection``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from dreamplan.tasks import BLOCK_SIZE, COLOURS, Subgoal

__all__ = ["STILL_M", "REST_XY_M", "REST_Z_M", "anchor_blocks", "uncovered"]

STILL_M = 0.03  #: a decode this close [m] to where an uncarried block was means it stays there
REST_XY_M = 0.035  #: a released block decoded within a block's width [m, xy] of its support rests on it
REST_Z_M = 0.025  #: ... and within this [m, z] of one block above the support's centre (a block beside it on the table is 3.5 cm lower)

Position = tuple[float, float, float]


def anchor_blocks(
    subgoals: Sequence[Subgoal],
    learned: Sequence[Mapping[str, Sequence[float]]],
    seen: Mapping[str, Sequence[float] | None],
) -> list[dict[str, Position]]:
    """Per step, every block's anchored position ``{colour: (x, y, z)}`` [m].

    ``subgoals``: the plan's steps; ``learned``: per step the world model's decoded
    positions (one mapping per step, every colour); ``seen``: the block centres located
    in the observation the plan starts from (None: not seen). See the module docstring
    for the rules."""
    if len(subgoals) != len(learned):
        raise ValueError(f"{len(subgoals)} subgoals but {len(learned)} steps of decoded positions")
    before: dict[str, np.ndarray | None] = dict(uncovered(seen))
    out: list[dict[str, Position]] = []
    for sg, decoded in zip(subgoals, learned):
        d = {c: np.asarray(decoded[c], float) for c in COLOURS}
        now: dict[str, np.ndarray] = {}
        anchored: dict[str, np.ndarray | None] = {}  # where each block is known to stand after the step
        for c in COLOURS:
            was = before[c]
            stays = c != sg.with_obj and was is not None and float(np.linalg.norm(d[c] - was)) <= STILL_M
            now[c] = was if stays else d[c]  # type: ignore[assignment]
            # an uncarried block imagined elsewhere is shown there, and still stands where it stood
            anchored[c] = None if c == sg.with_obj else was
        if sg.verb == "release" and sg.with_obj in now and sg.to_obj in now:
            support = now[sg.to_obj]
            rest = np.array([support[0], support[1], support[2] + BLOCK_SIZE])
            off = d[sg.with_obj] - rest
            if float(np.linalg.norm(off[:2])) <= REST_XY_M and abs(float(off[2])) <= REST_Z_M:
                now[sg.with_obj] = anchored[sg.with_obj] = rest
        out.append({c: (float(p[0]), float(p[1]), float(p[2])) for c, p in now.items()})
        before = anchored
    return out


def uncovered(seen: Mapping[str, Sequence[float] | None]) -> dict[str, np.ndarray | None]:
    """The sightings anchoring may use, {colour: centre (3,) [m] or None}: a block seen
    with another seen block on top of it (within a block's width in xy, its centre more
    than half a block higher) is dropped, since its top face is hidden."""
    pos = {c: np.asarray(seen[c], float) for c in COLOURS if seen.get(c) is not None}
    out: dict[str, np.ndarray | None] = {c: None for c in COLOURS}
    for c, p in pos.items():
        covered = any(
            o != c and float(np.hypot(*(q[:2] - p[:2]))) < BLOCK_SIZE and q[2] - p[2] > BLOCK_SIZE / 2
            for o, q in pos.items()
        )
        out[c] = None if covered else p
    return out
