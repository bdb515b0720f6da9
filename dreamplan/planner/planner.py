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
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dreamplan._deps import require
from dreamplan.errors import DreamplanError
from dreamplan.language.generator import OTHER_COLOURS, tokenize
from dreamplan.language.vocab import Vocabulary
from dreamplan.perception.blocks import locate_blocks
from dreamplan.planner.anchoring import anchor_blocks
from dreamplan.planner.graph_cache import GraphCache, optimise
from dreamplan.planner.model_dir import MODEL_FORMAT, ModelError, check_graphs, read_manifest_verified, verify_files
from dreamplan.robots.registry import DEFAULT_ROBOT, model_robot
from dreamplan.sim.loader import default_camera_vector
from dreamplan.sim.simulator import Observation
from dreamplan.tasks import COLOURS, SUBGOAL_CLASSES as K, PoseGoal, Subgoal

__all__ = [
    "MODEL_FORMAT",
    "ModelError",
    "InstructionError",
    "Planner",
    "ImaginedStep",
    "ImaginedPlan",
    "default_model_dir",
    "shipped_models",
    "default_threads",
    "FUNCTION_WORDS",
    "GRAPHS",
    "session_options",
    "Sessions",
]

#: the graphs of a format-3 model directory (inputs and outputs: dreamplan/training/export.py);
#: the manifest must list them all, and any further graph it lists is verified too
GRAPHS = ("encoder", "plan", "images", "actor", "decoder")

#: words that carry no task content: an instruction made only of these is refused
FUNCTION_WORDS = frozenset(
    "the a an it on onto to of top and then please now ok one block cube box piece you your me for can could "
    "would i i'd want like go ahead with in that this is up".split()
)


class InstructionError(DreamplanError):
    """An instruction the planner cannot act on."""


def shipped_models() -> dict[str, Path]:
    """The shipped models by the robot each was trained for (its manifest's ``robot``,
    :func:`~dreamplan.robots.registry.model_robot`): the model directories of
    ``models/`` in the repository, installed with the package as the data package
    ``dreamplan_models`` (wheel, ``pip install .`` and editable installs alike). Where
    two name one robot, the first by directory name is that robot's."""
    from importlib import resources

    try:
        root = Path(str(resources.files("dreamplan_models")))
    except ModuleNotFoundError as exc:
        raise ModelError(
            "the shipped models are not installed (package dreamplan_models is missing); "
            "reinstall dreamplan or give --model DIR"
        ) from exc
    found: dict[str, Path] = {}
    for d in sorted(root.iterdir()) if root.is_dir() else ():
        if d.is_dir() and not d.is_symlink() and (d / "manifest.json").is_file():
            found.setdefault(model_robot(d), d)
    return found


def default_model_dir(robot: str | None = None) -> Path:
    """The shipped model trained for the robot named ``robot`` (default:
    :data:`~dreamplan.robots.registry.DEFAULT_ROBOT`); :class:`ModelError` naming the
    robots that have one when none was trained for it."""
    name = robot or DEFAULT_ROBOT
    models = shipped_models()
    if name not in models:
        have = ", ".join(f"{r} ({d.name})" for r, d in models.items()) or "none"
        raise ModelError(
            f"no shipped model was trained for the robot {name!r} (shipped models: {have}); give --model DIR "
            f"with a model trained for it (docs/model.md), or run the true plan without a model: "
            f"dreamplan run --goal red:blue --robot {name}"
        )
    return models[name]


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
    #: the to_obj head's distribution over the four blocks {colour: p} (sums to 1)
    to_obj_probabilities: dict[str, float] = field(default_factory=dict, repr=False)
    #: where each block will be after this step: {colour: (x, y, z)} [m], world frame, and
    #: {colour: (u, v)} [px] in the observation (with the images): the world model's decode
    #: anchored to the blocks the camera sees (:mod:`dreamplan.planner.anchoring`; the
    #: decode itself when the observation carries no camera calibration)
    blocks: dict[str, tuple[float, float, float]] | None = field(default=None, repr=False)
    pixels: dict[str, tuple[float, float]] | None = field(default=None, repr=False)
    #: the world model's own decode of the imagined state after this step, [m] and [px]
    learned_blocks: dict[str, tuple[float, float, float]] | None = field(default=None, repr=False)
    learned_pixels: dict[str, tuple[float, float]] | None = field(default=None, repr=False)


@dataclass(frozen=True)
class ImaginedPlan:
    instruction: str
    tokens: list[str]
    unknown_words: list[str]
    steps: list[ImaginedStep]
    latency_s: float
    #: the referent resolver's distributions over the blocks, (pick, place) {colour: p}
    roles: tuple[dict[str, float], dict[str, float]] | None = None
    #: the model's probability that the plan ends after its last step (None: a model of
    #: one placement, whose plans always have five steps)
    end_probability: float | None = None

    def placements(self) -> list[tuple[str, str]]:
        """(pick, place) of every placement the plan makes, in order: what each release
        puts where."""
        return [
            (s.subgoal.with_obj, s.subgoal.to_obj)
            for s in self.steps
            if s.subgoal.verb == "release" and s.subgoal.with_obj is not None
        ]

    def implied_goal(self) -> tuple[str | None, str | None]:
        """(pick, place) the plan implies: what it grasps and where it releases."""
        pick = next((s.subgoal.to_obj for s in self.steps if s.subgoal.verb in ("align", "grasp")), None)
        place = next((s.subgoal.to_obj for s in reversed(self.steps) if s.subgoal.verb in ("release", "move")), None)
        return pick, place

    def role_probabilities(self) -> tuple[dict[str, float], dict[str, float]]:
        """The model's distributions over the blocks for the pick and the place role,
        {colour: p}: the referent resolver's when the model has one, else the to_obj
        head's at the grasp and at the release step (empty when there is no such step)."""
        if self.roles is not None:
            return dict(self.roles[0]), dict(self.roles[1])

        def at(verb: str) -> dict[str, float]:
            return next((dict(s.to_obj_probabilities) for s in self.steps if s.subgoal.verb == verb), {})

        return at("grasp"), at("release")

    def imagined_blocks(self, learned: bool = False) -> list[dict[str, list[float]]] | None:
        """Per imagined step, where every block will be after it: ``{colour: [x, y, z]}``
        [m] (None when the images were not decoded); anchored to the observation
        (:mod:`dreamplan.planner.anchoring`), or with ``learned`` the world model's own decode."""
        blocks = [s.learned_blocks if learned else s.blocks for s in self.steps]
        if any(b is None for b in blocks):
            return None
        return [{c: [round(float(v), 5) for v in p] for c, p in b.items()} for b in blocks]  # type: ignore[union-attr]

    def as_dict(self) -> dict[str, Any]:
        out = {
            "instruction": self.instruction,
            "tokens": self.tokens,
            "unknown_words": self.unknown_words,
            "plan": [
                {
                    **s.subgoal.as_dict(),
                    "probability": round(s.probability, 4),
                    "head_probabilities": [round(p, 4) for p in s.head_probabilities],
                    "goal": s.goal.as_dict(),
                }
                for s in self.steps
            ],
            "latency_ms": round(self.latency_s * 1000, 3),
        }
        if self.end_probability is not None:
            out["end_of_plan"] = {"after_step": len(self.steps), "probability": round(self.end_probability, 4)}
            out["placements"] = [{"pick": p, "place": q} for p, q in self.placements()]
        blocks = self.imagined_blocks()
        if blocks is not None:
            out["imagined_blocks"] = blocks
            out["imagined_pixels"] = [
                {c: [round(float(v), 2) for v in p] for c, p in s.pixels.items()}
                for s in self.steps
                if s.pixels is not None
            ]
            out["imagined_blocks_learned"] = self.imagined_blocks(learned=True)
            out["imagined_pixels_learned"] = [
                {c: [round(float(v), 2) for v in p] for c, p in s.learned_pixels.items()}
                for s in self.steps
                if s.learned_pixels is not None
            ]
        if self.roles is not None:
            out["roles"] = {
                "pick": {c: round(p, 4) for c, p in self.roles[0].items()},
                "place": {c: round(p, 4) for c, p in self.roles[1].items()},
            }
        return out


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


def default_threads() -> int:
    """Intra-op threads of an interactive planner: two where the machine has them. On
    the idle 2-core benchmark machine two threads plan faster than one, the images
    graph (five decoder passes) most (docs/benchmarks.md, "Plan latency"); planning
    and simulation never run at the same time in ``dreamplan run``. Processes that plan
    side by side (evaluation workers) use one thread each."""
    import os

    try:
        cores = len(os.sched_getaffinity(0))  # the cores this process may run on (taskset, cgroups)
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


def session_options(threads: int | None = None, *, optimise: bool = True) -> Any:
    """onnxruntime options for batch-1 planning: all graph optimisations (including the
    NCHWc convolution layout; ``optimise`` False: none, for a graph optimised already,
    :mod:`dreamplan.planner.graph_cache`), sequential execution, memory pattern reuse,
    ``threads`` intra-op threads (default :func:`default_threads`) and no spinning
    between calls."""
    ort = require("onnxruntime")
    opts = ort.SessionOptions()
    opts.graph_optimization_level = (
        ort.GraphOptimizationLevel.ORT_ENABLE_ALL if optimise else ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    )
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.enable_mem_pattern = True
    opts.intra_op_num_threads = default_threads() if threads is None else threads
    opts.inter_op_num_threads = 1
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.log_severity_level = 3
    return opts


class Sessions(Mapping[str, Any]):
    """A model's onnxruntime sessions by graph name, each created on its first use
    (``imagine`` needs three of the six graphs, ``run`` four): iterating, ``len`` and
    ``in`` open nothing; :attr:`opened` names the graphs opened so far."""

    def __init__(
        self, names: Iterable[str], open_graph: Callable[[str], Any], opened: dict[str, Any] | None = None
    ) -> None:
        self._names = tuple(names)
        self._open_graph = open_graph
        self._sessions: dict[str, Any] = dict(opened or {})

    def __getitem__(self, name: str) -> Any:
        if name not in self._sessions:
            if name not in self._names:
                raise KeyError(name)
            self._sessions[name] = self._open_graph(name)
        return self._sessions[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    @property
    def opened(self) -> tuple[str, ...]:
        """The graphs whose sessions exist, in the order they were opened."""
        return tuple(self._sessions)


def _source_session(
    ort: Any, root: Path, rel: str, digest: str, options: Any, scratch: Path | None
) -> tuple[Any, bytes | None]:
    """A session of the model's graph file ``rel`` (its bytes checked against ``digest``,
    the manifest's sha256) and, with ``scratch``, its optimised form (graph_cache.optimise)."""
    import hashlib

    path = root / rel
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ModelError(f"model file {path} cannot be read: {exc.strerror or exc}") from exc
    if hashlib.sha256(data).hexdigest() != digest:
        raise ModelError(
            f"model file {path} does not match its checksum in manifest.json "
            "(corrupt or replaced); re-export or restore the model"
        )
    try:
        return optimise(ort, data, options, scratch)
    except Exception as exc:
        raise ModelError(f"model file {path} cannot be loaded by onnxruntime: {exc}") from exc


def _names(session: Any) -> tuple[tuple[str, ...], tuple[str, ...]]:
    return tuple(a.name for a in session.get_inputs()), tuple(o.name for o in session.get_outputs())


class Planner:
    """A loaded model directory. Use :meth:`load`."""

    def __init__(
        self,
        root: Path,
        manifest: dict[str, Any],
        sessions: Mapping[str, Any],
        signatures: Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]] | None = None,
    ) -> None:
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
        if signatures is None:
            signatures = {g: _names(sess) for g, sess in sessions.items()}
        #: graphs that read the camera (a model that places blocks through it)
        self._camera_graphs = {g for g, (inputs, _) in signatures.items() if "camera" in inputs}
        #: each graph's output names, in order (the runtime reads outputs by name: formats differ)
        self._output_names = {g: list(outputs) for g, (_, outputs) in signatures.items()}

    @classmethod
    def load(
        cls, path: str | Path | None = None, *, threads: int | None = None, cache: Path | None | bool = True
    ) -> "Planner":
        """Load a model directory (default: the shipped model), verified completely or
        refused (the checks of :func:`dreamplan.planner.model_dir.load_model_dir`).
        ``threads``: onnxruntime intra-op threads per graph call (default
        :func:`default_threads`; give 1 where several planners run side by side).

        ``cache``: where onnxruntime's optimised graphs are kept
        (:mod:`dreamplan.planner.graph_cache`; True: the user cache directory, False:
        none). The first load of a model opens and checks every graph and stores their
        optimised forms; a later load finds them under the manifest's checksum and opens
        each graph only when it is first used, from the optimised file."""

        ort = require("onnxruntime")  # a missing runtime is named before anything else
        root = Path(path) if path is not None else default_model_dir()
        manifest = read_manifest_verified(root, required_graphs=GRAPHS)
        verify_files(root, manifest)
        graphs, files = manifest["graphs"], manifest["files"]
        store = (
            None
            if cache is False
            else GraphCache.for_model(manifest, ort.__version__, "all", None if cache is True else Path(cache))
        )
        entries = store.entries(graphs) if store is not None else None
        if entries is None:  # first load (or no cache): every graph opened and checked, then stored
            scratch = store.scratch() if store is not None else None
            sessions, blobs = {}, {}
            for g, rel in graphs.items():
                sessions[g], blob = _source_session(ort, root, rel, files[rel], session_options(threads), scratch)
                if blob is not None:
                    blobs[g] = blob
            check_graphs(root, manifest, sessions)
            signatures = {g: _names(sess) for g, sess in sessions.items()}
            if store is not None and len(blobs) == len(graphs):
                store.store(blobs, signatures)
            return cls(root, manifest, Sessions(graphs, lambda g: sessions[g], sessions), signatures)
        assert store is not None
        known = dict(entries)

        def open_graph(g: str) -> Any:
            data = store.read(known[g])
            if data is not None:
                try:
                    cached = ort.InferenceSession(
                        data, session_options(threads, optimise=False), providers=["CPUExecutionProvider"]
                    )
                    if _names(cached) == (known[g].inputs, known[g].outputs):
                        return cached  # else its entry does not describe it: built again below
                except Exception:  # a cached file onnxruntime refuses: built again below
                    pass
            rel = graphs[g]
            session, blob = _source_session(ort, root, rel, files[rel], session_options(threads), store.scratch())
            if _names(session) != (known[g].inputs, known[g].outputs):
                raise ModelError(
                    f"the graph cache entry {store.directory} does not describe graph {g!r} of {root} (its "
                    "input or output names differ from the model's): nothing was run; remove that directory "
                    "and load the model again"
                )
            if blob is not None:
                known.update(store.replace(known, g, blob))
            return session

        return cls(root, manifest, Sessions(graphs, open_graph), {g: (e.inputs, e.outputs) for g, e in entries.items()})

    # -- inputs ---------------------------------------------------------------------
    def encode_instruction(self, text: str) -> tuple[np.ndarray, list[str], list[str]]:
        """(token ids (1, n) int64 for the n words, tokens, unknown words (each once, in
        the order typed)); refuses
        unusable instructions. The plan graph reads any number of words up to
        ``max_tokens``."""
        toks = tokenize(text or "")
        if not toks:
            raise InstructionError("the instruction is empty; say what to stack, for example 'put red on blue'")
        others = [t for t in toks if t in OTHER_COLOURS]
        if others:
            raise InstructionError(f"there is no {others[0]} block in the scene; the blocks are {', '.join(COLOURS)}")
        known = [t for t in toks if t in self.vocab.index and t not in FUNCTION_WORDS]
        if not known:
            raise InstructionError(
                f"no word of {text!r} means anything to the model; name the blocks, for example "
                "'put red on blue' (colours: " + ", ".join(COLOURS) + ")"
            )
        T = int(self.manifest["max_tokens"])
        if len(toks) > T:
            raise InstructionError(f"the instruction has {len(toks)} words; the model reads at most {T}")
        return (
            self.vocab.ids(toks, len(toks))[None],
            toks,
            list(dict.fromkeys(t for t in toks if t not in self.vocab.index)),
        )

    def _image(self, obs: Observation) -> np.ndarray:
        """Normalised RGB-D (1, 4, s, s) float32 of ``obs``; refuses another image size."""
        if obs.rgb.shape[0] != self.size:
            raise ModelError(f"the model expects {self.size} px observations, got {obs.rgb.shape[0]} px")
        x = np.concatenate(
            [obs.rgb.astype(np.float32) * np.float32(1 / 255.0), obs.depth.astype(np.float32)[..., None]], -1
        )
        return np.ascontiguousarray(((x - self._mean) / self._std).transpose(2, 0, 1)[None], np.float32)

    def _joints(self, obs: Observation) -> np.ndarray:
        """Normalised joint state (1, 8) float32."""
        return ((obs.joints - self._jmean) / self._jstd).astype(np.float32)[None]

    def _run(self, graph: str, **feeds: np.ndarray) -> list[np.ndarray]:
        return self.sessions[graph].run(None, feeds)

    def _outputs(self, graph: str, **feeds: np.ndarray) -> dict[str, np.ndarray]:
        """The outputs of ``graph`` by name."""
        return dict(zip(self._output_names[graph], self._run(graph, **feeds)))

    @property
    def reads_camera(self) -> bool:
        """True when the model places blocks through the camera's calibration."""
        return bool(self._camera_graphs)

    def _camera(self, obs: Observation | None) -> dict[str, np.ndarray]:
        """The ``camera`` feed (1, 13) for graphs that read it: the observation's own
        calibration, else the default scene's camera."""
        if not self._camera_graphs:
            return {}
        if obs is not None and obs.camera is not None:
            return {"camera": obs.camera.vector()[None]}

        return {"camera": default_camera_vector()[None]}

    def encode(self, obs0: Observation, obst: Observation) -> np.ndarray:
        """Latent state z (1, C, s/4, s/4) of the initial and the current observation."""
        x0 = self._image(obs0)
        xt = x0 if obst is obs0 else self._image(obst)
        return self._run("encoder", obs0=x0, obst=xt, joints=self._joints(obst))[0]

    def _plan_latents(self, obs: Observation, obs0: Observation | None, restart: bool = False) -> np.ndarray:
        """The plan graph's z input: (1, C, q, q) when the instruction describes ``obs``
        itself, else (2, C, q, q): the latent of (obs0, obs) (of (obs, obs) when
        ``restart``), then of (obs0, obs0) (references are resolved in the first
        scene), in one encoder call."""
        xt = self._image(obs)
        if obs0 is None or obs0 is obs:
            return self._run("encoder", obs0=xt, obst=xt, joints=self._joints(obs))[0]
        x0 = self._image(obs0)
        return self._run(
            "encoder",
            obs0=np.concatenate([xt if restart else x0, x0]),
            obst=np.concatenate([xt, x0]),
            joints=np.concatenate([self._joints(obs), self._joints(obs0)]),
        )[0]

    def _g(self, sg: Subgoal) -> np.ndarray:
        g = np.zeros((1, 3 * K), np.float32)
        g[0, self.verbs.index(sg.verb)] = 1
        g[0, K + self.objects.index(sg.to_obj)] = 1
        g[0, 2 * K + self.objects.index(sg.with_obj or "none")] = 1
        return g

    @staticmethod
    def _goal(y: np.ndarray) -> PoseGoal:
        """(8,) actor output -> PoseGoal: position [m], unit quaternion, gripper in [0, 1]."""
        q = y[3:7] / max(float(np.linalg.norm(y[3:7])), 1e-8)
        return PoseGoal(tuple(float(v) for v in y[:3]), tuple(float(v) for v in q), float(np.clip(y[7], 0.0, 1.0)))

    def act(self, z: np.ndarray, subgoal: Subgoal, obs: Observation | None = None) -> PoseGoal:
        """The actor's end-effector goal for ``subgoal`` from latent ``z`` (1, C, s/4, s/4)
        of observation ``obs`` (whose camera calibration it reads, if the model does)."""
        cam = self._camera(obs)
        return self._goal(self._run("actor", z=z, g=self._g(subgoal), **cam)[0][0])

    def goal_for(self, obs0: Observation, obst: Observation, subgoal: Subgoal) -> PoseGoal:
        """Closed loop: encode the current observation, then the actor's goal."""
        return self.act(self.encode(obs0, obst), subgoal, obst)

    def _decoded(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised decoder output (N, 4, s/2, s/2) -> rgb (N, s/2, s/2, 3) uint8 and
        depth (N, s/2, s/2) float32 in [0, 1]."""
        x = x.transpose(0, 2, 3, 1) * self._std + self._mean
        rgb = (np.clip(x[..., :3], 0, 1) * 255).astype(np.uint8)
        return rgb, np.clip(x[..., 3], 0, 1).astype(np.float32)

    def decode_image(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted rgb (s/2, s/2, 3) uint8 and depth (s/2, s/2) in [0, 1] from latent z (1, C, s/4, s/4)."""
        rgb, depth = self._decoded(self._run("decoder", z=z)[0])
        return rgb[0], depth[0]

    # -- planning --------------------------------------------------------------------
    def imagine(
        self,
        obs: Observation,
        instruction: str,
        *,
        obs0: Observation | None = None,
        images: bool = True,
        restart: bool = False,
    ) -> ImaginedPlan:
        """The plan for ``instruction`` from observation ``obs`` (and initial ``obs0``,
        default ``obs``): five subgoals, their probabilities, the imagined future of each
        (decoded when ``images``) and the actor's goal for each from its imagined state.
        A block named by a property ("the leftmost cube") is looked up in ``obs0``, the
        scene the instruction was given in. ``restart``: plan as if the episode began
        in ``obs`` (both images of the world state are ``obs``; ``obs0`` still resolves
        the references), which is how a plan is made again after a failed step.

        A model that plans several placements (format 5 and later) predicts where its plan ends
        (to_obj "none"); the plan is cut there. Its ``plan`` graph holds one placement
        and the step after it; only a plan that goes on runs ``plan_long`` (all steps).

        Two onnxruntime calls (encoder, plan), three with images (the last predictor
        step and the decoder for all five imagined latents in one call)."""
        ids, toks, unknown = self.encode_instruction(instruction)
        t0 = time.perf_counter()
        cam = self._camera(obs)
        z = self._plan_latents(obs, obs0, restart)
        out = self._outputs("plan", tokens=ids, z=z, **cam)
        end_p = None
        n = None
        if self.ends_plans:
            n = self._plan_end(out["logits"][0])
            if n is None and "plan_long" in self.sessions:
                out = self._outputs("plan_long", tokens=ids, z=z, **cam)
                n = self._plan_end(out["logits"][0])
            n = len(out["logits"][0]) if n is None else n
            p_none = _softmax(out["logits"][0, :, 1])[:, self.objects.index("none")]
            end_p = float(p_none[n]) if n < len(p_none) else 1.0
        n = min(len(out["states"][0]) if n is None else n, len(out["states"][0]))  # an end probe has no state
        logits, subgoals, goals, states = (out[k][:, :n] for k in ("logits", "subgoals", "goals", "states"))
        roles = None
        if "roles" in out:
            roles = tuple({c: float(v) for c, v in zip(COLOURS, out["roles"][0, r])} for r in range(2))
        p = _softmax(logits[0])  # (H, 3, K)
        a = subgoals[0]  # (H, 3): verb, to_obj (always a block), with_obj
        sgs = [
            Subgoal(self.verbs[v], self.objects[t], None if self.objects[w] == "none" else self.objects[w])
            for v, t, w in a
        ]
        rgbs = depths = blocks = pixels = None
        if images and sgs:
            im = self._outputs("images", states=states, g=self._g(sgs[-1]), **cam)
            rgbs, depths = self._decoded(im["image"][0])
            if "last_blocks" in im:  # format 6: after step k the blocks of the state step k + 1 starts from
                blocks = np.concatenate([out["blocks"][0, 1:n], im["last_blocks"]])  # (H, 4, 3) [m]
                pixels = np.concatenate([out["pixels"][0, 1:n], im["last_pixels"]])  # (H, 4, 2) [px]
            elif "blocks" in im:
                blocks, pixels = im["blocks"][0], im["pixels"][0]
        learned = (
            None
            if blocks is None
            else [{c: tuple(float(v) for v in blocks[k, i]) for i, c in enumerate(COLOURS)} for k in range(len(sgs))]
        )
        learned_px = (
            None
            if pixels is None
            else [{c: tuple(float(v) for v in pixels[k, i]) for i, c in enumerate(COLOURS)} for k in range(len(sgs))]
        )
        anchored, anchored_px = self._anchored(obs, sgs, learned, learned_px)
        steps = []
        for k, sg in enumerate(sgs):
            heads = (float(p[k, 0, a[k, 0]]), float(p[k, 1, a[k, 1]]), float(p[k, 2, a[k, 2]]))
            to_obj = p[k, 1, : len(COLOURS)] / max(float(p[k, 1, : len(COLOURS)].sum()), 1e-12)
            steps.append(
                ImaginedStep(
                    sg,
                    math.prod(heads),
                    heads,
                    self._goal(goals[0, k]),
                    None if rgbs is None else rgbs[k],
                    None if depths is None else depths[k],
                    {c: float(v) for c, v in zip(COLOURS, to_obj)},
                    None if anchored is None else anchored[k],
                    None if anchored_px is None else anchored_px[k],
                    None if learned is None else learned[k],
                    None if learned_px is None else learned_px[k],
                )
            )
        return ImaginedPlan(instruction, toks, unknown, steps, time.perf_counter() - t0, roles, end_p)

    def _anchored(
        self, obs: Observation, sgs: list[Subgoal], learned: list[dict] | None, learned_px: list[dict] | None
    ) -> tuple[list[dict] | None, list[dict] | None]:
        """Per step, the decoded block positions [m] and pixels [px] anchored to the blocks
        seen in ``obs`` (:mod:`dreamplan.planner.anchoring`); the decodes unchanged when
        there are none or ``obs`` carries no camera calibration."""
        camera = getattr(obs, "camera", None)
        if learned is None or camera is None:
            return learned, learned_px

        seen = {c: None if s is None else s.position for c, s in locate_blocks(obs, camera).items()}
        anchored = anchor_blocks(sgs, learned, seen)
        pixels = []
        for step in anchored:
            uv = camera.project(np.array([step[c] for c in COLOURS]), self.size)
            pixels.append({c: (float(uv[i, 0]), float(uv[i, 1])) for i, c in enumerate(COLOURS)})
        return anchored, pixels

    @property
    def ends_plans(self) -> bool:
        """True when the model predicts where its plan ends (plans of 1 to 3 placements)."""
        return bool(self.manifest.get("end_of_plan", False))

    @property
    def max_steps(self) -> int:
        """The most subgoals a plan of this model can have."""
        return int(self.manifest["horizon"])

    def _plan_end(self, logits: np.ndarray) -> int | None:
        """Index of the first step whose to_obj head says "none" (the end), or None."""
        ends = np.nonzero(logits[:, 1].argmax(-1) == self.objects.index("none"))[0]
        return int(ends[0]) if len(ends) else None
