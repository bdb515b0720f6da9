"""``dreamplan export``: a trained run -> ONNX graphs + ``manifest.json``.

Graphs (batch axis B dynamic; S image size, C x S/4 x S/4 the latent, H = 5 steps,
K = 5 classes per head, T words):

=========  ======================================  =======================================
graph      inputs                                  outputs
=========  ======================================  =======================================
encoder    obs0, obst (B, 4, S, S), joints (B, 8)  z (B, C, S/4, S/4)
plan       tokens (B, T) int64, T dynamic, 0 =     logits (B, H, 3, K); subgoals (B, H, 3)
           padding after the words;                int64 (greedy; to_obj always a block);
           z (N, C, S/4, S/4): the current         goals (B, H', 8): position [m],
           latents, then (N = 2B) the latents of   quaternion, gripper; states
           the described scene, or (N = B) none    (B, H', C, S/4, S/4): the (imagined)
           when that scene is the current one;     state each step starts from; roles
           camera (B, 13) *                        (B, 2, 4): pick / place distributions;
                                                   blocks (B, H', 4, 3) [m] and pixels
                                                   (B, H', 4, 2) [px]: each block in
                                                   each of those states
images     states (B, H, C, S/4, S/4), g (B, 15)   image (B, H, 4, S/2, S/2): the decoded
           the last step's subgoal (one-hots);     future after each step; last_blocks
           camera (B, 13) *                        (B, 4, 3) [m] and last_pixels (B, 4, 2)
                                                   [px]: each block after the last step
actor      z, g (B, 15), camera (B, 13) *          goal (B, 8)
decoder    z                                       image (B, 4, S/2, S/2)
=========  ======================================  =======================================

Inputs marked * exist only for a model that places blocks through the camera
(``camera_geometry``): its position (3) [m], rotation (9, row-major) and
tan(fovy / 2), ``CameraModel.vector()``.

``plan`` is the whole greedy plan in one graph: language encoder (an ONNX LSTM over
the instruction's own length), the subgoal decoder's initial state, then H times
subgoal step + argmax + actor (+ predictor, but for the last step); H' = H, or
H - 1 for the ``plan`` graph of a model that ends its plans, whose last step only
says whether the plan ends (:class:`PlanGraph` ``probe_end``). The actor and
the predictor get the subgoal with to_obj restricted to the four blocks; the
decoder's feedback is the re-embedding of the unrestricted argmax (as in training
and in the format-2 runtime). ``images`` runs the last predictor and decodes all H
imagined latents in one call. ``actor`` serves the closed loop (a goal from the
current observation), ``decoder`` :meth:`Planner.decode_image`.

Export checks parity with torch on real frames: the fused plan against the torch
model run part by part, step by step (:func:`reference_plan`, the computation the
format-2 runtime made with seven graphs): identical greedy subgoals, and max absolute
difference of logits, goals, states and images (and of the other graphs' outputs) within
``PARITY_TOL``; it fails loudly otherwise.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from dreamplan import __version__
from dreamplan.data.shards import OBJECTS, sha256_file
from dreamplan.errors import DreamplanError
from dreamplan.io import kind_of, read_json, write_json
from dreamplan.outdir import directory_or_nothing, shown_names
from dreamplan.planner.model_dir import MODEL_FORMAT, load_model_dir, write_manifest
from dreamplan.planner.planner import GRAPHS
from dreamplan.robots.registry import datasets_robot
from dreamplan.tasks import HORIZON, VERBS
from dreamplan.language.vocab import MAX_TOKENS
from dreamplan.training.frames import POS_CENTER, POS_SCALE
from dreamplan.training.dreamcell import K, DreamCell, LSTMCellSliced, Predictor
from dreamplan.training.train import load_run, run_datasets

__all__ = [
    "MODEL_FORMAT",
    "GRAPHS",
    "PARITY_TOL",
    "export_run",
    "claim_model_dir",
    "reexport_model",
    "run_dir_from_model",
    "ParityError",
    "PlanGraph",
    "ImagesGraph",
    "reference_plan",
]

PARITY_TOL = 1e-4
N_COLOURS = 4  #: to_obj is always one of the first four objects (a block), never "none"


class ParityError(DreamplanError):
    """The ONNX graphs do not reproduce the torch model."""


def _split_constant_input(conv: nn.Conv2d, n_var: int, const: torch.Tensor) -> tuple[nn.Conv2d, torch.Tensor]:
    """A convolution of ``cat([x, const])`` (``x``: the first ``n_var`` channels, ``const``
    (1, c, H, W) a fixed map) as a convolution of ``x`` alone (no bias) plus a constant
    (1, out, H', W'): the response to ``const`` plus the bias. Same function; the
    convolution's input channels become a multiple of onnxruntime's NCHWc block (16
    with AVX-512), which makes it use its fast blocked kernels."""
    var = nn.Conv2d(n_var, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, bias=False)
    with torch.no_grad():
        var.weight.copy_(conv.weight[:, :n_var])
        resp = F.conv2d(const, conv.weight[:, n_var:], conv.bias, conv.stride, conv.padding)
    return var, resp


class _FastEncoder(nn.Module):
    """:class:`Encoder` with the coordinate maps folded into constants (see
    :func:`_split_constant_input`)."""

    def __init__(self, enc: nn.Module) -> None:
        super().__init__()
        self.c1, self.joints, self.c4 = enc.c1, enc.joints, enc.c4
        self.c2, r2 = _split_constant_input(enc.c2, enc.c1.out_channels, enc.xy_half)
        self.c3, r3 = _split_constant_input(enc.c3, enc.c2.out_channels, enc.xy_quarter)
        self.register_buffer("r2", r2)
        self.register_buffer("r3", r3)

    def forward(self, obs0, obst, joints):
        x = F.relu(self.c1(torch.cat([obs0, obst], 1)))
        x = F.relu(self.c2(x) + self.r2 + self.joints(joints)[:, :, None, None])
        x = F.relu(self.c3(x) + self.r3)
        return self.c4(x)


class _FastKeypoints(nn.Module):
    """:class:`Keypoints` with the coordinate map folded into a constant."""

    def __init__(self, kp: nn.Module) -> None:
        super().__init__()
        self.c2, self.heat = kp.c2, kp.heat
        self.kp = [kp]  # its position readout (:meth:`Keypoints.position`); a list: not a submodule twice
        self.c1, r1 = _split_constant_input(kp.c1, kp.c1.in_channels - 2, kp.xy)
        self.register_buffer("r1", r1)
        self.register_buffer("xy_t", kp.xy.flatten(2)[0].T.contiguous())  # (N, 2)

    def forward(self, z, cam=None):
        x = F.relu(self.c1(z) + self.r1)
        x = F.relu(self.c2(x))
        n = self.xy_t.shape[0]
        p = torch.softmax(self.heat(x).reshape(-1, self.heat.out_channels, n), -1)  # (B, 4, N)
        uv = p @ self.xy_t
        feat = p @ x.reshape(-1, self.c2.out_channels, n).transpose(1, 2)  # (B, 4, F)
        return uv, feat, self.kp[0].position(uv, feat, cam)


class _FastPredictor(Predictor):
    """:class:`Predictor` with the subgoal padded by zeros to a multiple of 16 input
    channels of the first convolution (zero weights for the padding: same function)."""

    def __init__(self, pred: Predictor) -> None:
        nn.Module.__init__(self)  # the layers come from ``pred``, not from a config
        self.c2, self.c3, self.c4 = pred.c2, pred.c3, pred.c4
        n_in = pred.c1.in_channels
        self.pad = -n_in % 16
        c1 = pred.c1
        self.c1 = nn.Conv2d(n_in + self.pad, c1.out_channels, c1.kernel_size, c1.stride, c1.padding)
        with torch.no_grad():
            self.c1.weight.zero_()
            self.c1.weight[:, :n_in] = c1.weight
            self.c1.bias.copy_(c1.bias)

    def forward(self, z, g):
        return super().forward(z, F.pad(g, (0, self.pad)) if self.pad else g)


class _Encoder(nn.Module):
    def __init__(self, m: DreamCell) -> None:
        super().__init__()
        self.m = m
        self.enc = _FastEncoder(m.encoder)

    def forward(self, obs0, obst, joints):
        return self.enc(obs0, obst, joints)


class _Decoder(nn.Module):
    def __init__(self, m: DreamCell) -> None:
        super().__init__()
        self.m = m

    def forward(self, z):
        return self.m.decoder(z)


class _Actor(nn.Module):
    """The actor's goal in metres: (z, g) -> (B, 8); ``kp``: the keypoints of z if known."""

    def __init__(self, m: DreamCell, fast: bool = True) -> None:
        super().__init__()
        self.m = m
        self.kp = _FastKeypoints(m.keypoints) if fast and m.cfg.spatial_actor else None
        self.register_buffer("center", torch.as_tensor(POS_CENTER))
        self.register_buffer("scale", torch.as_tensor(POS_SCALE))

    def forward(self, z, g, cam=None, kp=None):
        if self.kp is None:  # the model's own actor (the reference, or the dense actor)
            y = self.m.actor(z, g, kp, cam)
            return torch.cat([self.center + self.scale * y[:, :3], y[:, 3:]], 1)
        return self.readout(self.kp(z, cam) if kp is None else kp, g, cam)

    def readout(self, kp, g, cam=None):
        """:meth:`Actor.forward` of the spatial actor with fewer graph nodes (the same
        function): the named block's keypoint and the verb's outputs picked by MatMuls."""
        actor = self.m.actor
        uv, feat, pos = kp
        sel = (g[:, None, K : K + 4] @ torch.cat([pos, uv, feat], -1))[:, 0]  # (B, 3 + 2 + F)
        extra = [cam] if actor.geometry else []
        y = actor.out(F.relu(actor.fc(torch.cat([sel, g, *extra], 1)))).view(-1, K, 8)
        y = (g[:, None, :K] @ y)[:, 0]  # (B, 8): the verb's outputs
        quat = y[:, 3:7] / (y[:, 3:7].norm(dim=1, keepdim=True) + 1e-8)
        return torch.cat([self.center + self.scale * (sel[:, :3] + y[:, :3]), quat, torch.sigmoid(y[:, 7:8])], 1)


def _one_hots(idx: torch.Tensor) -> torch.Tensor:
    """(B, 3) class indices -> (B, 3K) concatenated one-hots."""
    return torch.cat([F.one_hot(idx[:, j], K).float() for j in range(3)], 1)


def _greedy(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 3, K) logits -> (unrestricted argmax (B, 3), subgoal (B, 3) with to_obj a block)."""
    a = logits.argmax(-1)
    to = logits[:, 1, :N_COLOURS].argmax(-1)
    return a, torch.stack([a[:, 0], to, a[:, 2]], 1)


def _lstm_from_cell(cell: LSTMCellSliced) -> nn.LSTM:
    """An ``nn.LSTM`` (exported as one ONNX LSTM node, any sequence length) with the
    weights of ``cell``: gates reordered from (i, f, o, u) to torch's (i, f, u, o)."""
    n = cell.n
    order = torch.cat([torch.arange(0, 2 * n), torch.arange(3 * n, 4 * n), torch.arange(2 * n, 3 * n)])
    lstm = nn.LSTM(cell.ih.in_features, n, batch_first=True)
    with torch.no_grad():
        lstm.weight_ih_l0.copy_(cell.ih.weight[order])
        lstm.bias_ih_l0.copy_(cell.ih.bias[order])
        lstm.weight_hh_l0.copy_(cell.hh.weight[order])
        lstm.bias_hh_l0.zero_()
    return lstm


class _FastSubgoals(nn.Module):
    """:class:`SubgoalDecoder`'s step, greedy choice and re-embedding with fewer graph
    nodes (the same function): one Gemm for both LSTM matrices, one for the three heads,
    one MatMul for the tied re-embedding, one-hots by comparison, the to_obj
    restriction as a mask."""

    def __init__(self, sub: nn.Module) -> None:
        super().__init__()
        cell = sub.cell
        self.n = cell.n
        self.gates = nn.Linear(cell.ih.in_features + cell.n, 4 * cell.n)
        self.heads = nn.Linear(cell.n, 3 * K)
        with torch.no_grad():
            self.gates.weight.copy_(torch.cat([cell.ih.weight, cell.hh.weight], 1))
            self.gates.bias.copy_(cell.ih.bias)
            self.heads.weight.copy_(torch.cat([hd.weight for hd in sub.heads]))
            self.heads.bias.copy_(torch.cat([hd.bias for hd in sub.heads]))
        self.register_buffer("embed_w", self.heads.weight.detach().clone() / 3.0)  # (3K, n)
        self.register_buffer("classes", torch.arange(K))
        mask = torch.zeros(3, K)
        mask[1, N_COLOURS:] = float("-inf")
        self.register_buffer("block_only", mask)

    def forward(self, x, h, c):
        """-> logits (B, 3, K), subgoal (B, 3), its one-hots g (B, 3K), next x, h, c."""
        n = self.n
        gates = self.gates(torch.cat([x, h], 1))
        ifo = torch.sigmoid(gates[:, : 3 * n])
        i, f, o = ifo[:, :n], ifo[:, n : 2 * n], ifo[:, 2 * n :]
        c = f * c + i * torch.tanh(gates[:, 3 * n :])
        h = o * torch.tanh(c)
        logits = self.heads(h).view(-1, 3, K)
        free = (logits.argmax(-1)[:, :, None] == self.classes).float().flatten(1)
        sub = (logits + self.block_only).argmax(-1)
        g = (sub[:, :, None] == self.classes).float().flatten(1)
        return logits, sub, g, free @ self.embed_w, h, c


class _BlockReadout(nn.Module):
    """Keypoints (uv in [-1, 1], features, normalised positions) -> block positions
    (B, 4, 3) [m, world] and pixels (B, 4, 2) [px in the S-px observation]."""

    def __init__(self, m: DreamCell) -> None:
        super().__init__()
        self.register_buffer("center", torch.as_tensor(POS_CENTER))
        self.register_buffer("scale", torch.as_tensor(POS_SCALE))
        self.half_size = m.cfg.image_size / 2

    def forward(self, kp: tuple[torch.Tensor, torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        uv, _, pos = kp
        return self.center + self.scale * pos, (uv + 1) * self.half_size


class PlanGraph(nn.Module):
    """The exported ``plan`` graph (see the module docstring for inputs and outputs).

    Same weights as the model; it differs from running the parts one by one only in
    how it is computed: the language LSTM is an ``nn.LSTM`` over the given words (the
    sliced cell skips padding, which the fused graph never needs to read: L is taken
    after the last word and the role attention gives padding weight 0); the block
    keypoints of a latent are computed once, shared by the decoder's initial state and
    the first actor call; the convolutions and the subgoal step are rewritten for
    onnxruntime (:class:`_FastKeypoints`, :class:`_FastPredictor`,
    :class:`_FastSubgoals`). The last step's predictor only matters for images, so it
    runs in the ``images`` graph. The keypoints each step's actor reads are also the
    imagined block positions of the state that step starts from (outputs ``blocks``
    and ``pixels``), so ``images`` reads out only the state after the last step.

    ``probe_end``: the last of ``steps`` only says whether the plan ends there (the
    ``plan`` graph of a model that ends its plans, ``plan_long`` following when it does
    not): its subgoal head runs, its actor and the predictor before it do not, and
    ``goals``, ``states``, ``blocks`` and ``pixels`` have ``steps - 1`` rows.
    """

    def __init__(self, m: DreamCell, steps: int | None = None, probe_end: bool = False) -> None:
        super().__init__()
        self.m = m
        self.steps = steps or m.cfg.horizon
        self.probe_end = probe_end
        self.readout = _BlockReadout(m)
        self.lstm = _lstm_from_cell(m.language.cell)
        self.actor = _Actor(m)
        self.keypoints = _FastKeypoints(m.keypoints)
        self.predictor = _FastPredictor(m.predictor)
        self.subgoals = _FastSubgoals(m.subgoals)

    def encode_language(self, tokens: torch.Tensor) -> torch.Tensor:
        """Tokens (B, T), padding (0) only after the words -> (B, lang_dim), as
        :meth:`DreamCell.encode_language`."""
        mask = (tokens > 0).float()
        states, _ = self.lstm(self.m.language.embed(tokens))  # (B, T, n)
        last = (mask.sum(1).long() - 1).clamp(min=0)
        L = torch.gather(states, 1, last[:, None, None].expand(-1, 1, states.shape[2]))[:, 0]
        if not self.m.cfg.referents:
            return L
        return torch.cat([L, self.m.referents.attend(states, mask).flatten(1)], 1)

    def forward(self, tokens: torch.Tensor, z: torch.Tensor, cam: torch.Tensor | None = None):
        m = self.m
        b = tokens.shape[0]
        spatial = m.cfg.spatial_actor
        cam_all = None if cam is None else torch.cat([cam, cam])[: z.shape[0]]  # one camera per latent
        kp_all = self.keypoints(z, cam_all)
        zt, z0 = z[:b], z[z.shape[0] - b :]
        kp = tuple(t[:b] for t in kp_all)
        kp0 = tuple(t[z.shape[0] - b :] for t in kp_all) if m.cfg.plan_keypoints else None
        h, c, x, roles = m.plan_initial(zt, self.encode_language(tokens), z0, kp0=kp0, cam=cam)
        logits, subgoals, goals, states, blocks, pixels = [], [], [], [], [], []
        full = self.steps - 1 if self.probe_end else self.steps  # steps with a goal and a state
        for k in range(self.steps):
            lg, sub, g, x, h, c = self.subgoals(x, h, c)
            logits.append(lg)
            subgoals.append(sub)
            if k >= full:  # the end probe: only its subgoal head is read
                continue
            goals.append(self.actor(zt, g, cam, kp if spatial else None))
            states.append(zt)
            at, px = self.readout(kp)
            blocks.append(at)
            pixels.append(px)
            if k + 1 < full:
                zt = self.predictor(zt, g)
                kp = self.keypoints(zt, cam)
        roles = torch.softmax(roles, -1) if roles is not None else torch.full((b, 2, N_COLOURS), 1 / N_COLOURS)
        return (
            torch.stack(logits, 1),
            torch.stack(subgoals, 1),
            torch.stack(goals, 1),
            torch.stack(states, 1),
            roles,
            torch.stack(blocks, 1),
            torch.stack(pixels, 1),
        )


class ImagesGraph(nn.Module):
    """The exported ``images`` graph: the states each step started from (B, H, C, q, q),
    the last step's subgoal g (B, 15) (and the camera (B, 13) for a model that places
    blocks through it) -> the decoded imagined future of every step (B, H, 4, S/2, S/2),
    normalised RGB-D, and where the imagined latent after the last step puts each
    block: ``last_blocks`` (B, 4, 3) [m], world frame, and ``last_pixels`` (B, 4, 2)
    (u, v) in the S-px observation; colours in COLOURS order (the positions after the
    earlier steps are ``plan``'s ``blocks`` and ``pixels`` of the next state). The last
    predictor, then one decoder call for all B x H latents and one keypoint readout."""

    def __init__(self, m: DreamCell) -> None:
        super().__init__()
        self.m = m
        self.predictor = _FastPredictor(m.predictor)
        self.keypoints = _FastKeypoints(m.keypoints)
        self.readout = _BlockReadout(m)

    def forward(self, states: torch.Tensor, g: torch.Tensor, cam: torch.Tensor | None = None):
        b, hz = states.shape[0], states.shape[1]
        last = self.predictor(states[:, -1], g)
        x = self.m.decoder(torch.cat([states[:, 1:], last[:, None]], 1).flatten(0, 1))
        return (x.view(b, hz, *x.shape[1:]), *self.readout(self.keypoints(last, cam)))


@torch.no_grad()
def reference_plan(
    m: DreamCell,
    tokens: torch.Tensor,
    z: torch.Tensor,
    z0: torch.Tensor | None = None,
    cam: torch.Tensor | None = None,
    steps: int | None = None,
) -> tuple[torch.Tensor, ...]:
    """The plan computed part by part, one step at a time (what the format-2 runtime
    ran as seven graphs): tokens (B, T), latents z and z0 (B, C, S/4, S/4) ->
    logits (B, H, 3, K), subgoals (B, H, 3), goals (B, H, 8) [m] and the imagined
    latents after each step (B, H, C, S/4, S/4)."""
    actor = _Actor(m, fast=False)
    h, c, x, roles = m.plan_initial(z, m.encode_language(tokens), z if z0 is None else z0, cam=cam)
    out: list[list[torch.Tensor]] = [[], [], [], []]
    for _ in range(steps or m.cfg.horizon):
        lg, h, c = m.subgoals.step(x, h, c)
        a, sub = _greedy(lg)
        x = m.subgoals.embed(_one_hots(a))
        g = _one_hots(sub)
        out[2].append(actor(z, g, cam))
        z = m.predictor(z, g)
        out[0].append(lg)
        out[1].append(sub)
        out[3].append(z)
    return (*(torch.stack(o, 1) for o in out), None if roles is None else torch.softmax(roles, -1))


def _specs(m: DreamCell) -> dict[str, tuple[nn.Module, dict[str, torch.Tensor], list[str], dict]]:
    """Per graph: module, example inputs, output names and dynamic axes."""
    cfg = m.cfg
    s, q = cfg.image_size, cfg.image_size // 4
    z = torch.randn(2, cfg.z_ch, q, q)
    g = torch.zeros(2, 3 * K)
    g[:, 0] = g[:, K] = g[:, 2 * K + 4] = 1
    tokens = torch.randint(1, cfg.vocab_size, (2, 7))
    tokens[1, 4:] = 0
    cam = {"camera": torch.as_tensor(np.stack([_EXAMPLE_CAMERA] * 2))} if cfg.camera_geometry else {}
    plan_axes = {"tokens": {0: "batch", 1: "words"}, "z": {0: "latents"}}
    plan_in = {"tokens": tokens, "z": torch.randn(4, cfg.z_ch, q, q), **cam}
    plan_out = ["logits", "subgoals", "goals", "states", "roles", "blocks", "pixels"]
    steps_axes = {n: {0: "batch", 1: "steps"} for n in ("states", "image")}
    specs = {
        "encoder": (
            _Encoder(m),
            {"obs0": torch.randn(2, 4, s, s), "obst": torch.randn(2, 4, s, s), "joints": torch.randn(2, 8)},
            ["z"],
            {},
        ),
        "plan": (PlanGraph(m, plan_steps(cfg), probe_end=plan_steps(cfg) < cfg.horizon), plan_in, plan_out, plan_axes),
        "images": (
            ImagesGraph(m),
            {"states": torch.randn(2, cfg.horizon, cfg.z_ch, q, q), "g": g, **cam},
            ["image", "last_blocks", "last_pixels"],
            steps_axes,
        ),
        "actor": (_Actor(m), {"z": z, "g": g, **cam}, ["goal"], {}),
        "decoder": (_Decoder(m), {"z": z}, ["image"], {}),
    }
    if plan_steps(cfg) < cfg.horizon:
        specs["plan_long"] = (PlanGraph(m), plan_in, plan_out, plan_axes)
    return specs


def plan_steps(cfg) -> int:
    """Steps of the ``plan`` graph: with the end of the plan predicted, one placement and
    the step that says whether the plan ends there (``plan_long`` has all
    ``cfg.horizon``); else the horizon."""
    return min(cfg.horizon, HORIZON + 1) if getattr(cfg, "end_of_plan", False) else cfg.horizon


def model_graphs(cfg) -> tuple[str, ...]:
    """The graphs a model of ``cfg`` exports."""
    return GRAPHS + (("plan_long",) if plan_steps(cfg) < cfg.horizon else ())


#: a camera vector near the default scene's (position, rotation row-major, tan(fovy / 2)):
#: example input for tracing and the parity check
_EXAMPLE_CAMERA = np.array([0.80, 0.0, 0.56, 0.0, -0.6, 0.8, 1.0, 0.0, 0.0, 0.0, 0.8, 0.6, 0.4452], dtype=np.float32)


def _export_graph(
    module: nn.Module,
    inputs: dict[str, torch.Tensor],
    outputs: list[str],
    path: Path,
    axes: dict[str, dict[int, str]] | None = None,
) -> None:
    dyn = {n: {0: "batch"} for n in [*inputs, *outputs]}
    dyn.update(axes or {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module.eval(),
            tuple(inputs.values()),
            str(path),
            input_names=list(inputs),
            output_names=outputs,
            dynamic_axes=dyn,
            opset_version=17,
            dynamo=False,
        )


def _trim(tokens: np.ndarray) -> np.ndarray:
    """Token rows (B, T) cut after the longest row's last word (at least one column)."""
    n = int((tokens > 0).sum(1).max()) if tokens.size else 0
    return np.ascontiguousarray(tokens[:, : max(n, 1)])


def _block_readout(m: DreamCell, states: torch.Tensor, cam: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """The model's own block positions [m] (B, H, 4, 3) and pixels [px] (B, H, 4, 2) of
    latents (B, H, C, q, q) seen by cameras (B, 13) (or none)."""
    b, hz = states.shape[:2]
    cams = None if cam is None else cam[:, None].expand(-1, hz, -1).flatten(0, 1)
    uv, _, pos = m.keypoints(states.flatten(0, 1), cams)
    blocks = torch.as_tensor(POS_CENTER) + torch.as_tensor(POS_SCALE) * pos
    return blocks.view(b, hz, N_COLOURS, 3), ((uv + 1) * (m.cfg.image_size / 2)).view(b, hz, N_COLOURS, 2)


def _parity(m: DreamCell, out: Path, specs, real: dict[str, np.ndarray]) -> dict[str, float]:
    """Max abs difference per graph output, against the model's own parts (not the
    rewritten export modules), on real and random inputs; greedy plans compared."""
    import onnxruntime as ort

    sess = {
        n: ort.InferenceSession(str(out / f"{n}.onnx"), providers=["CPUExecutionProvider"]) for n in model_graphs(m.cfg)
    }
    diffs: dict[str, float] = {}
    refs = {"encoder": m.encoder, "actor": _Actor(m, fast=False), "decoder": m.decoder}
    geometry = m.cfg.camera_geometry
    with torch.no_grad():
        z_real = m.encoder(
            torch.from_numpy(real["obs0"]), torch.from_numpy(real["obst"]), torch.from_numpy(real["joints"])
        ).numpy()
        for name in ("encoder", "actor", "decoder"):
            _, inputs, _, _ = specs[name]
            feeds = {k: v.numpy() for k, v in inputs.items()}
            if name == "encoder":
                feeds = {k: real[k] for k in ("obs0", "obst", "joints")}
            else:
                feeds["z"] = z_real[: len(feeds["z"])]
            ref = refs[name](*[torch.from_numpy(v) for v in feeds.values()])
            diffs[name] = float(np.abs(ref.numpy() - sess[name].run(None, feeds)[0]).max())
        # the fused plan against the parts run one by one: the instruction padded to the
        # full window and cut to its words, the described scene the current one and another
        z0_real = np.ascontiguousarray(z_real[::-1])
        tok = real["tokens"]
        cams = real.get("camera", np.stack([_EXAMPLE_CAMERA] * len(tok)))
        cases = [
            (tok, _trim(tok), z_real, None, cams),
            (tok, tok, z_real, z0_real, cams),
            *[
                (tok[i : i + 1], _trim(tok[i : i + 1]), z_real[i : i + 1], None, cams[i : i + 1])
                for i in range(len(tok))
            ],
        ]
        worst = {
            k: 0.0
            for k in (
                "plan.logits",
                "plan.goals",
                "plan.states",
                "plan.roles",
                "plan.blocks",
                "plan.pixels",
                "images",
                "images.last_blocks",
                "images.last_pixels",
            )
        }
        plans = [("plan", plan_steps(m.cfg))] + ([("plan_long", m.cfg.horizon)] if "plan_long" in sess else [])
        for (padded, tokens, z, z0, cam), (pname, steps) in ((c, p) for c in cases for p in plans):
            cam_t = torch.from_numpy(cam) if geometry else None
            feed_cam = {"camera": cam} if geometry else {}
            want = reference_plan(
                m,
                torch.from_numpy(padded),
                torch.from_numpy(z),
                None if z0 is None else torch.from_numpy(z0),
                cam_t,
                steps,
            )
            zin = z if z0 is None else np.concatenate([z, z0])
            logits, subgoals, goals, states, roles, blocks, pixels = sess[pname].run(
                None, {"tokens": tokens, "z": zin, **feed_cam}
            )
            if not np.array_equal(want[1].numpy(), subgoals):
                bad = int((want[1].numpy() != subgoals).any((1, 2)).sum())
                raise ParityError(
                    f"the ONNX {pname} graph's greedy subgoals differ from torch on {bad} of "
                    f"{len(tokens)} inputs; the export is not used"
                )
            n = states.shape[1]  # steps with a state (one fewer than the subgoals when the last probes the end)
            want_states = torch.cat([torch.from_numpy(z)[:, None], want[3][:, : n - 1]], 1)
            image, last_blocks, last_pixels = sess["images"].run(
                None, {"states": states, "g": _one_hots(want[1][:, n - 1]).numpy(), **feed_cam}
            )
            want_image = m.decoder(want[3][:, :n].flatten(0, 1)).view(image.shape)
            # block positions: in each state a step starts from (plan), after the last step (images)
            want_blocks, want_pixels = _block_readout(m, torch.cat([want_states, want[3][:, n - 1 : n]], 1), cam_t)
            want_roles = want[4] if want[4] is not None else torch.full(roles.shape, 1 / N_COLOURS)
            for key, r, g_ in (
                ("plan.logits", want[0], logits),
                ("plan.goals", want[2][:, :n], goals),
                ("plan.states", want_states, states),
                ("plan.roles", want_roles, roles),
                ("plan.blocks", want_blocks[:, :n], blocks),
                ("plan.pixels", want_pixels[:, :n] / m.cfg.image_size, pixels / m.cfg.image_size),
                ("images", want_image, image),
                ("images.last_blocks", want_blocks[:, n], last_blocks),
                ("images.last_pixels", want_pixels[:, n] / m.cfg.image_size, last_pixels / m.cfg.image_size),
            ):
                worst[key] = max(worst[key], float(np.abs(r.numpy() - g_).max()))
        diffs.update(worst)
    bad = {k: v for k, v in diffs.items() if v > PARITY_TOL}
    if bad:
        raise ParityError(f"ONNX outputs differ from torch by more than {PARITY_TOL}: {bad}; the export is not used")
    return diffs


def export_run(
    run_dir: Path, out: Path, *, name: str | None = None, force: bool = False, real: dict[str, np.ndarray] | None = None
) -> dict[str, Any]:
    """Export ``run_dir``'s model to ``out`` (graphs + manifest); returns the manifest.
    ``out`` is checked by :func:`claim_model_dir` (``force``: replace the model there)."""
    if not str(out).strip():  # Path("") would be the current directory
        raise DreamplanError("the model directory to write is empty; give its name")
    try:
        return _export_run(run_dir, Path(out), name=name, force=force, real=real)
    except OSError as exc:  # a full disk, a directory made read-only meanwhile
        raise DreamplanError(f"cannot write the model to {out}: {exc.strerror or exc}") from exc


def _export_run(
    run_dir: Path, out: Path, *, name: str | None, force: bool, real: dict[str, np.ndarray] | None
) -> dict[str, Any]:
    model, vocab, norm, info = load_run(run_dir)
    metrics_path = run_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else None
    out = Path(out)
    graphs = model_graphs(model.cfg)
    replaced = claim_model_dir(out, force=force)
    specs = _specs(model)
    for g in graphs:
        mod, inputs, outputs, axes = specs[g]
        _export_graph(mod, inputs, outputs, out / f"{g}.onnx", axes)
    if real is None:
        rng = np.random.default_rng(0)
        s = model.cfg.image_size
        real = {
            "obs0": rng.normal(size=(4, 4, s, s)).astype(np.float32),
            "obst": rng.normal(size=(4, 4, s, s)).astype(np.float32),
            "joints": rng.normal(size=(4, 8)).astype(np.float32),
            "tokens": rng.integers(1, len(vocab), (4, MAX_TOKENS)).astype(np.int64),
            "camera": np.stack([_EXAMPLE_CAMERA] * 4),
        }
        for row, n in enumerate((MAX_TOKENS, 9, 5, 1)):  # instructions of several lengths
            real["tokens"][row, n:] = 0
    diffs = _parity(model, out, specs, real)
    torch.save(model.state_dict(), out / "dreamcell.pt")
    tc = info["train_config"]
    manifest = {
        "format": MODEL_FORMAT,
        "name": name or out.name,
        "dreamplan_version": __version__,
        "graphs": {g: f"{g}.onnx" for g in graphs},
        "files": {
            **{f"{g}.onnx": sha256_file(out / f"{g}.onnx") for g in graphs},
            "dreamcell.pt": sha256_file(out / "dreamcell.pt"),
        },
        "torch_weights": "dreamcell.pt (state dict; not used by the runtime)",
        "vocabulary": vocab.words,
        "max_tokens": MAX_TOKENS,
        "verbs": list(VERBS),
        "objects": list(OBJECTS),
        "horizon": model.cfg.horizon,
        "plan_steps": plan_steps(model.cfg),
        "end_of_plan": bool(model.cfg.end_of_plan),
        "image": {
            "size": model.cfg.image_size,
            "channels": ["r", "g", "b", "depth"],
            "rgb_scale": "value / 255",
            "depth": "metres / 2, capped at 2 m",
            "mean": norm.image_mean,
            "std": norm.image_std,
            "decoded_size": model.cfg.image_size // 2,
        },
        "joints": {
            "layout": "7 arm angles [rad], gripper opening [0, 1]",
            "mean": norm.joints_mean,
            "std": norm.joints_std,
        },
        "robot": datasets_robot([d["config"] for d in run_datasets(info)]),  # the robot the model knows
        "model_config": info["model"],
        "training": {
            "train_config": tc,
            "data": info.get("dataset") or info["datasets"],
            "train_episodes": info["train_episodes"],
            "train_frames": info["train_frames"],
            "command": "dreamplan train "
            + "".join(f"--data {d['path']} " for d in run_datasets(info))
            + f"--out {run_dir}",
        },
        "metrics": {
            "test_split": {k: v for k, v in (metrics or {}).items() if k != "log"},
            "training_log": (metrics or {}).get("log", []),
        },
        "parity": {"max_abs_diff": diffs, "tolerance": PARITY_TOL, "greedy_plans": "identical"},
    }
    write_manifest(out, manifest)  # sealed with manifest_sha256, the digest of its content
    for name in sorted(set(replaced) - set(manifest["files"])):  # the replaced model's files this one lacks
        (out / name).unlink(missing_ok=True)
    return load_model_dir(out).manifest  # what the runtime will accept, verified as it will verify it


#: the names a model directory holds beside the graphs its manifest lists: the manifest and the torch weights
_MODEL_NAMES = ("manifest.json", "dreamcell.pt")


def claim_model_dir(out: Path, *, force: bool = False) -> list[str]:
    """Check that ``out`` may receive an exported model, creating it if needed, and
    return the files of the model it replaces (empty: none).

    ``out`` must be a directory or nothing (a symbolic link or another kind of file is
    refused). A directory that holds anything is refused without ``force``; with it,
    only a dreamplan model directory is replaced: its ``manifest.json`` must be a
    dreamplan model manifest (format ``dreamplan.model/N``) and every entry must be a
    file that manifest lists. Anything else (a dataset, a run, a user's files) is
    refused, naming what would be lost, and nothing is written."""
    entries = sorted(p.name for p in out.iterdir()) if directory_or_nothing(out) else []
    listed: list[str] = []
    if entries:
        if not force:
            raise DreamplanError(
                f"{out} is not empty; choose another --out, or pass --force to replace the model in it"
            )
        try:
            man = read_json(out / "manifest.json", DreamplanError)
        except Exception:  # noqa: BLE001 - missing, unreadable or not JSON: not a model directory
            man = None
        fmt = man.get("format") if isinstance(man, dict) else None
        files = man.get("files") if isinstance(man, dict) else None
        if not (isinstance(fmt, str) and fmt.startswith("dreamplan.model/") and isinstance(files, dict)):
            only_graphs = all(n.endswith((".onnx", ".pt", ".tmp")) for n in entries)
            raise DreamplanError(
                f"{out} is not a dreamplan model directory (no model manifest.json), so --force does not "
                f"replace what it holds ({shown_names(map(repr, entries))}); choose another --out"
                + (
                    "; if an export into it was interrupted, remove the directory and export again"
                    if only_graphs
                    else ""
                )
            )
        listed = [n for n in files if isinstance(n, str) and "/" not in n and n not in (".", "..")]
        foreign = [n for n in entries if n not in (*listed, *_MODEL_NAMES)]
        if foreign:
            raise DreamplanError(
                f"{out} holds {shown_names(map(repr, foreign))}, which are not files of its model and would be "
                "left beside or lost with a new one; move them away or choose another --out"
            )
        odd = [n for n in entries if kind_of(out / n) != "a regular file"]
        if odd:  # a symbolic link would be followed by the writers: the file it points to overwritten
            raise DreamplanError(
                f"{out} holds {shown_names(map(repr, odd))}, which {'is' if len(odd) == 1 else 'are'} not a regular "
                "file; dreamplan only replaces regular files: choose another --out"
            )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DreamplanError(f"cannot create the model directory {out}: {exc.strerror or exc}") from exc
    return listed


def run_dir_from_model(model_dir: Path, run_dir: Path) -> dict[str, Any]:
    """Rebuild a minimal run directory (``checkpoint.pt``, ``run.json``, ``metrics.json``)
    from an exported model directory of any format: its ``dreamcell.pt`` weights and
    the manifest's model config, vocabulary, normalisation, training record and test
    metrics. Returns the old manifest. Used to re-export a model from its own weights."""
    model_dir, run_dir = Path(model_dir), Path(run_dir)
    try:
        old = json.loads((model_dir / "manifest.json").read_text())
        state = torch.load(model_dir / "dreamcell.pt", map_location="cpu", weights_only=True)
    except (OSError, ValueError, RuntimeError) as exc:
        raise DreamplanError(
            f"{model_dir} is not a model directory with manifest.json and dreamcell.pt: {exc}"
        ) from exc
    want = old.get("files", {}).get("dreamcell.pt")
    if want != sha256_file(model_dir / "dreamcell.pt"):
        raise DreamplanError(f"{model_dir / 'dreamcell.pt'} does not match its checksum in the manifest")
    tr = old["training"]
    info = {
        "format": "dreamplan.run/1",
        "train_config": tr["train_config"],
        "model": old["model_config"],
        "vocabulary": old["vocabulary"][2:],
        "normalisation": {
            "image_mean": old["image"]["mean"],
            "image_std": old["image"]["std"],
            "joints_mean": old["joints"]["mean"],
            "joints_std": old["joints"]["std"],
        },
        **({"datasets": tr["data"]} if isinstance(tr["data"], list) else {"dataset": tr["data"]}),
        "train_episodes": tr["train_episodes"],
        "train_frames": tr["train_frames"],
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.save({"model": state}, run_dir / "checkpoint.pt")
    write_json(run_dir / "run.json", info)
    metrics = old.get("metrics", {})
    write_json(run_dir / "metrics.json", {**metrics.get("test_split", {}), "log": metrics.get("training_log", [])})
    return old


def reexport_model(model_dir: Path, out: Path, *, force: bool = False) -> dict[str, Any]:
    """Export the model in ``model_dir`` again from its own ``dreamcell.pt`` (for a new
    model format). The weights are unchanged, so the manifest keeps the old training
    record and every metric (including ``metrics.execution_held_out`` of eval
    --record); ``out`` must differ from ``model_dir``. Returns the new manifest."""
    import tempfile

    if Path(out).resolve() == Path(model_dir).resolve():
        raise DreamplanError("re-export into a new output directory, then replace the old one")
    with tempfile.TemporaryDirectory(prefix="dreamplan-reexport-") as tmp:
        old = run_dir_from_model(model_dir, Path(tmp) / "run")
        man = export_run(Path(tmp) / "run", out, name=old.get("name"), force=force)
    if man["files"]["dreamcell.pt"] != old["files"]["dreamcell.pt"]:
        raise DreamplanError("the re-exported weights differ from the old ones; the export is not used")
    man["training"] = old["training"]
    man["metrics"] = old["metrics"]
    write_manifest(Path(out), man)  # re-sealed: the digest covers the kept record and metrics
    return load_model_dir(Path(out)).manifest
