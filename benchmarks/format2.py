"""The format-2 runtime (seven graphs called one by one), kept only for comparisons.

A model directory of format ``dreamplan.model/2`` (the shipped model up to commit
a9d6a99; get it with ``git archive a9d6a99 models/dreamcell | tar -x -C /tmp/old``)
is run exactly as ``Planner.imagine`` ran it then: encoder, language (48-word window),
subgoal_init, then per step subgoal_step, actor, predictor (and decoder). The
benchmarks use it as the "before" of the latency table and to check that the
re-exported model plans exactly as the old one. Not part of the package.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dreamplan.planner.planner import Planner, _softmax
from dreamplan.sim.simulator import Observation
from dreamplan.tasks import COLOURS, PoseGoal, Subgoal

__all__ = ["Format2Planner"]

FORMAT2 = "dreamplan.model/2"
GRAPHS2 = ("encoder", "language", "subgoal_init", "subgoal_step", "predictor", "decoder", "actor")


class Format2Planner:
    """Loads a format-2 directory; :meth:`imagine` returns (subgoals, head probabilities
    (H, 3), goals, rgbs or None) as the old runtime computed them."""

    def __init__(self, root: str | Path, planner: Planner, threads: int = 1) -> None:
        import onnxruntime as ort

        self.root = Path(root)
        man = json.loads((self.root / "manifest.json").read_text())
        if man.get("format") != FORMAT2:
            raise SystemExit(f"{self.root} has format {man.get('format')!r}, expected {FORMAT2!r}")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        self.sessions = {g: ort.InferenceSession(str(self.root / man["graphs"][g]), opts,
                                                 providers=["CPUExecutionProvider"]) for g in GRAPHS2}
        self.max_tokens = int(man["max_tokens"])
        self.horizon = int(man["horizon"])
        self.p = planner  # the new runtime's input normalisation and vocabulary (the same manifest values)
        self.verbs, self.objects = man["verbs"], man["objects"]

    def _run(self, graph: str, **feeds: np.ndarray) -> list[np.ndarray]:
        return self.sessions[graph].run(None, feeds)

    def _encode(self, obs0: Observation, obst: Observation) -> np.ndarray:
        return self._run("encoder", obs0=self.p._image(obs0), obst=self.p._image(obst),
                         joints=self.p._joints(obst))[0]

    def _decode(self, z: np.ndarray) -> np.ndarray:
        x = self._run("decoder", z=z)[0][0].transpose(1, 2, 0) * self.p._std + self.p._mean
        return (np.clip(x[..., :3], 0, 1) * 255).astype(np.uint8)

    def imagine(self, obs: Observation, instruction: str, *, obs0: Observation | None = None,
                images: bool = True) -> tuple[list[Subgoal], np.ndarray, list[PoseGoal], list[np.ndarray] | None]:
        _, toks, _ = self.p.encode_instruction(instruction)
        ids = self.p.vocab.ids(toks, self.max_tokens)[None]
        z = self._encode(obs0 or obs, obs)
        z0 = z if obs0 is None else self._encode(obs0, obs0)
        lang = self._run("language", tokens=ids)[0]
        h, c, x = self._run("subgoal_init", z=z, lang=lang, z0=z0)
        subgoals, probs, goals, rgbs = [], [], [], []
        for _ in range(self.horizon):
            logits, h, c, x = self._run("subgoal_step", x=x, h=h, c=c)
            p = _softmax(logits[0])
            a = p.argmax(-1)
            a[1] = int(p[1, : len(COLOURS)].argmax())
            sg = Subgoal(self.verbs[a[0]], self.objects[a[1]],
                         None if self.objects[a[2]] == "none" else self.objects[a[2]])
            g = self.p._g(sg)
            goals.append(self.p._goal(self._run("actor", z=z, g=g)[0][0]))
            z = self._run("predictor", z=z, g=g)[0]
            if images:
                rgbs.append(self._decode(z))
            subgoals.append(sg)
            probs.append([p[j, a[j]] for j in range(3)])
        return subgoals, np.array(probs), goals, (rgbs if images else None)
