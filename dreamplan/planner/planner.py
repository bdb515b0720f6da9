"""The planner at run time: a DreamCell exported to ONNX, run with onnxruntime.

Importing this module never imports torch. Typical use::

    from dreamplan.planner.planner import Planner
    planner = Planner.load()                      # the shipped model in models/
    plan = planner.imagine(sim.observe(), "put red on blue")
    for step in plan.steps: print(step.subgoal, step.probability, step.goal.position)

The planner sees only what the robot sees: RGB-D images, joint state, instruction.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dreamplan._deps import require
from dreamplan.errors import DreamplanError
from dreamplan.language.generator import OTHER_COLOURS, tokenize
from dreamplan.sim.simulator import Observation
from dreamplan.tasks import COLOURS, SUBGOAL_CLASSES as K, PoseGoal, Subgoal
from dreamplan.language.vocab import Vocabulary
from dreamplan.planner.model_dir import MODEL_FORMAT, ModelError, load_model_dir

__all__ = ["MODEL_FORMAT", "ModelError", "InstructionError", "Planner", "ImaginedStep", "ImaginedPlan",
           "default_model_dir", "FUNCTION_WORDS", "REQUIRED_GRAPHS"]

#: the graphs this planner runs; the manifest may list more, each is verified
REQUIRED_GRAPHS = ("encoder", "language", "subgoal_init", "subgoal_step", "predictor", "decoder", "actor")

#: words that carry no task content: an instruction made only of these is refused
FUNCTION_WORDS = frozenset(
    "the a an it on onto to of top and then please now ok one block cube box piece you your me for can could "
    "would i i'd want like go ahead with in that this is up".split())


class InstructionError(DreamplanError):
    """An instruction the planner cannot act on."""


def default_model_dir() -> Path:
    """The shipped model: ``models/dreamcell`` of the repository, installed with the
    package as the data package ``dreamplan_models`` (wheel, ``pip install .`` and
    editable installs alike)."""
    from importlib import resources

    try:
        root = resources.files("dreamplan_models")
    except ModuleNotFoundError as exc:
        raise ModelError("the shipped model is not installed (package dreamplan_models is missing); "
                         "reinstall dreamplan or give --model DIR") from exc
    return Path(str(root)) / "dreamcell"


@dataclass(frozen=True)
class ImaginedStep:
    """One imagined step: the subgoal, its probability (product of the three heads'),
    per-head probabilities, the actor's goal, and the decoded future (rgb (s, s, 3)
    uint8, depth (s, s) in [0, 1])."""

    subgoal: Subgoal
    probability: float
    head_probabilities: tuple[float, float, float]
    goal: PoseGoal
    rgb: np.ndarray | None = field(default=None, repr=False)
    depth: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class ImaginedPlan:
    instruction: str
    tokens: list[str]
    unknown_words: list[str]
    steps: list[ImaginedStep]
    latency_s: float

    def implied_goal(self) -> tuple[str | None, str | None]:
        """(pick, place) the plan implies: what it grasps and where it releases."""
        pick = next((s.subgoal.to_obj for s in self.steps if s.subgoal.verb in ("align", "grasp")), None)
        place = next((s.subgoal.to_obj for s in reversed(self.steps) if s.subgoal.verb in ("release", "move")), None)
        return pick, place

    def as_dict(self) -> dict[str, Any]:
        return {
            "instruction": self.instruction,
            "tokens": self.tokens,
            "unknown_words": self.unknown_words,
            "plan": [{**s.subgoal.as_dict(), "probability": round(s.probability, 4),
                      "head_probabilities": [round(p, 4) for p in s.head_probabilities],
                      "goal": s.goal.as_dict()} for s in self.steps],
            "latency_ms": round(self.latency_s * 1000, 3),
        }


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


class Planner:
    """A loaded model directory. Use :meth:`load`."""

    def __init__(self, root: Path, manifest: dict[str, Any], sessions: dict[str, Any]) -> None:
        self.root = root
        self.manifest = manifest
        self.sessions = sessions
        self.vocab = Vocabulary(manifest["vocabulary"])
        img = manifest["image"]
        self.size = int(img["size"])
        self._mean = np.array(img["mean"], np.float32)
        self._std = np.array(img["std"], np.float32)
        self._jmean = np.array(manifest["joints"]["mean"], np.float32)
        self._jstd = np.array(manifest["joints"]["std"], np.float32)
        self.verbs = manifest["verbs"]
        self.objects = manifest["objects"]

    @classmethod
    def load(cls, path: str | Path | None = None) -> "Planner":
        """Load a model directory (default: the shipped model), verified completely by
        :func:`dreamplan.planner.model_dir.load_model_dir` or refused."""
        ort = require("onnxruntime")
        root = Path(path) if path is not None else default_model_dir()
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        model = load_model_dir(root, required_graphs=REQUIRED_GRAPHS, session_options=opts)
        return cls(model.root, model.manifest, model.sessions)

    # -- inputs ---------------------------------------------------------------------
    def encode_instruction(self, text: str) -> tuple[np.ndarray, list[str], list[str]]:
        """(token ids (1, T), tokens, unknown words); refuses unusable instructions."""
        toks = tokenize(text or "")
        if not toks:
            raise InstructionError("the instruction is empty; say what to stack, for example 'put red on blue'")
        others = [t for t in toks if t in OTHER_COLOURS]
        if others:
            raise InstructionError(f"there is no {others[0]} block in the scene; the blocks are "
                                   f"{', '.join(COLOURS)}")
        known = [t for t in toks if t in self.vocab.index and t not in FUNCTION_WORDS]
        if not known:
            raise InstructionError(
                f"no word of {text!r} means anything to the model; name the blocks, for example "
                "'put red on blue' (colours: " + ", ".join(COLOURS) + ")")
        T = int(self.manifest["max_tokens"])
        if len(toks) > T:
            raise InstructionError(f"the instruction has {len(toks)} words; the model reads at most {T}")
        return self.vocab.ids(toks, T)[None], toks, [t for t in toks if t not in self.vocab.index]

    def _image(self, obs: Observation) -> np.ndarray:
        x = np.concatenate([obs.rgb.astype(np.float32) / 255.0, obs.depth.astype(np.float32)[..., None]], -1)
        return ((x - self._mean) / self._std).transpose(2, 0, 1)[None].astype(np.float32)

    def _run(self, graph: str, **feeds: np.ndarray) -> list[np.ndarray]:
        return self.sessions[graph].run(None, feeds)

    def encode(self, obs0: Observation, obst: Observation) -> np.ndarray:
        """Latent state z (1, C, s, s) of the initial and the current observation."""
        if obs0.rgb.shape[0] != self.size:
            raise ModelError(f"the model expects {self.size} px observations, got {obs0.rgb.shape[0]} px")
        j = ((obst.joints - self._jmean) / self._jstd).astype(np.float32)[None]
        return self._run("encoder", obs0=self._image(obs0), obst=self._image(obst), joints=j)[0]

    def _g(self, sg: Subgoal) -> np.ndarray:
        g = np.zeros((1, 3 * K), np.float32)
        g[0, self.verbs.index(sg.verb)] = 1
        g[0, K + self.objects.index(sg.to_obj)] = 1
        g[0, 2 * K + self.objects.index(sg.with_obj or "none")] = 1
        return g

    def _goal(self, y: np.ndarray) -> PoseGoal:
        q = y[3:7] / max(float(np.linalg.norm(y[3:7])), 1e-8)
        return PoseGoal(tuple(float(v) for v in y[:3]), tuple(float(v) for v in q),
                        float(np.clip(y[7], 0.0, 1.0)))

    def act(self, z: np.ndarray, subgoal: Subgoal) -> PoseGoal:
        """The actor's end-effector goal for ``subgoal`` from latent ``z``."""
        return self._goal(self._run("actor", z=z, g=self._g(subgoal))[0][0])

    def goal_for(self, obs0: Observation, obst: Observation, subgoal: Subgoal) -> PoseGoal:
        """Closed loop: encode the current observation, then the actor's goal."""
        return self.act(self.encode(obs0, obst), subgoal)

    def decode_image(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted rgb (s, s, 3) uint8 and depth (s, s) in [0, 1] from latent z."""
        x = self._run("decoder", z=z)[0][0].transpose(1, 2, 0) * self._std + self._mean
        rgb = (np.clip(x[..., :3], 0, 1) * 255).astype(np.uint8)
        return rgb, np.clip(x[..., 3], 0, 1).astype(np.float32)

    # -- planning --------------------------------------------------------------------
    def imagine(self, obs: Observation, instruction: str, *, obs0: Observation | None = None,
                images: bool = True, restart: bool = False) -> ImaginedPlan:
        """The plan for ``instruction`` from observation ``obs`` (and initial ``obs0``,
        default ``obs``): five subgoals, their probabilities, the imagined future of each
        (decoded when ``images``) and the actor's goal for each from its imagined state.
        A block named by a property ("the leftmost cube") is looked up in ``obs0``, the
        scene the instruction was given in. ``restart``: plan as if the episode began
        in ``obs`` (both images of the world state are ``obs``; ``obs0`` still resolves
        the references), which is how a plan is made again after a failed step."""
        ids, toks, unknown = self.encode_instruction(instruction)
        t0 = time.perf_counter()
        z = self.encode(obs if restart else (obs0 or obs), obs)
        z0 = z if obs0 is None else self.encode(obs0, obs0)  # references are resolved in the first scene
        lang = self._run("language", tokens=ids)[0]
        h, c, x = self._run("subgoal_init", z=z, lang=lang, z0=z0)
        steps = []
        for _ in range(int(self.manifest["horizon"])):
            logits, h, c, x = self._run("subgoal_step", x=x, h=h, c=c)
            p = _softmax(logits[0])  # (3, K)
            a = p.argmax(-1)
            a[1] = int(p[1, : len(COLOURS)].argmax())  # to_obj is always a block, never "none"
            sg = Subgoal(self.verbs[a[0]], self.objects[a[1]],
                         None if self.objects[a[2]] == "none" else self.objects[a[2]])
            heads = tuple(float(p[j, a[j]]) for j in range(3))
            goal = self.act(z, sg)
            z = self._run("predictor", z=z, g=self._g(sg))[0]
            rgb = depth = None
            if images:
                rgb, depth = self.decode_image(z)
            steps.append(ImaginedStep(sg, math.prod(heads), heads, goal, rgb, depth))  # type: ignore[arg-type]
        return ImaginedPlan(instruction, toks, unknown, steps, time.perf_counter() - t0)
