"""``dreamplan export``: a trained run -> ONNX graphs + ``manifest.json``.

Graphs (batch axis dynamic):

=================  ================================================  ==========================
graph              inputs                                            outputs
=================  ================================================  ==========================
encoder            obs0, obst (B, 4, S, S), joints (B, 8)            z (B, C, S/4, S/4)
language           tokens (B, 48) int64                              lang (B, 384): L, role vectors
subgoal_init       z, lang, z0 (the latent of the described scene)   h, c, x (B, 256)
subgoal_step       x, h, c                                           logits (B, 3, 5), h, c,
                                                                     x_next (greedy re-embedding)
predictor          z, g (B, 15)                                      z_next
decoder            z                                                 image (B, 4, S/2, S/2)
actor              z, g                                              goal (B, 8): position [m],
                                                                     quaternion, gripper
=================  ================================================  ==========================

Export checks parity with torch on real frames (max absolute difference per graph
and identical greedy plans) and fails loudly if it does not hold.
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
from dreamplan.planner.model_dir import load_model_dir, write_manifest
from dreamplan.planner.planner import MODEL_FORMAT
from dreamplan.tasks import VERBS
from dreamplan.language.vocab import MAX_TOKENS
from dreamplan.training.frames import POS_CENTER, POS_SCALE
from dreamplan.training.dreamcell import K, DreamCell
from dreamplan.training.train import load_run

__all__ = ["MODEL_FORMAT", "GRAPHS", "export_run", "ParityError"]

GRAPHS = ("encoder", "language", "subgoal_init", "subgoal_step", "predictor", "decoder", "actor")
PARITY_TOL = 1e-4


class ParityError(DreamplanError):
    """The ONNX graphs do not reproduce the torch model."""


class _Encoder(nn.Module):
    def __init__(self, m: DreamCell) -> None:
        super().__init__()
        self.m = m

    def forward(self, obs0, obst, joints):
        return self.m.encoder(obs0, obst, joints)


class _Language(_Encoder):
    def forward(self, tokens):
        return self.m.encode_language(tokens)


class _Init(_Encoder):
    def forward(self, z, lang, z0):
        return self.m.plan_initial(z, lang, z0)[:3]


class _Step(_Encoder):
    def forward(self, x, h, c):
        logits, h, c = self.m.subgoals.step(x, h, c)
        g = torch.cat([F.one_hot(logits[:, j].argmax(-1), K).float() for j in range(3)], 1)
        return logits, h, c, self.m.subgoals.embed(g)


class _Predictor(_Encoder):
    def forward(self, z, g):
        return self.m.predictor(z, g)


class _Decoder(_Encoder):
    def forward(self, z):
        return self.m.decoder(z)


class _Actor(_Encoder):
    def __init__(self, m: DreamCell) -> None:
        super().__init__(m)
        self.register_buffer("center", torch.as_tensor(POS_CENTER))
        self.register_buffer("scale", torch.as_tensor(POS_SCALE))

    def forward(self, z, g):
        y = self.m.actor(z, g)
        return torch.cat([self.center + self.scale * y[:, :3], y[:, 3:]], 1)


def _specs(m: DreamCell) -> dict[str, tuple[nn.Module, dict[str, torch.Tensor], list[str]]]:
    cfg = m.cfg
    s, q = cfg.image_size, cfg.image_size // 4
    z = torch.randn(2, cfg.z_ch, q, q)
    g = torch.zeros(2, 3 * K)
    g[:, 0] = g[:, K] = g[:, 2 * K + 4] = 1
    h = torch.zeros(2, cfg.dec_hidden)
    return {
        "encoder": (_Encoder(m), {"obs0": torch.randn(2, 4, s, s), "obst": torch.randn(2, 4, s, s),
                                  "joints": torch.randn(2, 8)}, ["z"]),
        "language": (_Language(m), {"tokens": torch.randint(1, cfg.vocab_size, (2, MAX_TOKENS))}, ["lang"]),
        "subgoal_init": (_Init(m), {"z": z, "lang": torch.randn(2, m.lang_dim), "z0": z.flip(0)},
                         ["h", "c", "x"]),
        "subgoal_step": (_Step(m), {"x": torch.randn(2, cfg.dec_hidden), "h": h, "c": h},
                         ["logits", "h_next", "c_next", "x_next"]),
        "predictor": (_Predictor(m), {"z": z, "g": g}, ["z_next"]),
        "decoder": (_Decoder(m), {"z": z}, ["image"]),
        "actor": (_Actor(m), {"z": z, "g": g}, ["goal"]),
    }


def _export_graph(module: nn.Module, inputs: dict[str, torch.Tensor], outputs: list[str], path: Path) -> None:
    dyn = {n: {0: "batch"} for n in [*inputs, *outputs]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), tuple(inputs.values()), str(path), input_names=list(inputs),
                          output_names=outputs, dynamic_axes=dyn, opset_version=17, dynamo=False)


def _parity(m: DreamCell, out: Path, specs, real: dict[str, np.ndarray]) -> dict[str, float]:
    """Max abs difference per graph on real and random inputs; greedy plans compared."""
    import onnxruntime as ort

    sess = {n: ort.InferenceSession(str(out / f"{n}.onnx"), providers=["CPUExecutionProvider"]) for n in GRAPHS}
    diffs: dict[str, float] = {}
    with torch.no_grad():
        z_real = m.encoder(torch.from_numpy(real["obs0"]), torch.from_numpy(real["obst"]),
                           torch.from_numpy(real["joints"])).numpy()
        for name, (mod, inputs, _) in specs.items():
            feeds = {k: v.numpy() for k, v in inputs.items()}
            if name == "encoder":
                feeds = {k: real[k] for k in ("obs0", "obst", "joints")}
            elif "z" in feeds:
                feeds["z"] = z_real[: len(feeds["z"])]
                if "z0" in feeds:
                    feeds["z0"] = z_real[::-1][: len(feeds["z0"])].copy()
            if name == "language":
                feeds["tokens"] = real["tokens"][: len(feeds["tokens"])]
            ref = mod(*[torch.from_numpy(v) for v in feeds.values()])
            ref = ref if isinstance(ref, tuple) else (ref,)
            got = sess[name].run(None, feeds)
            diffs[name] = max(float(np.abs(r.numpy() - g_).max()) for r, g_ in zip(ref, got))
        # whole greedy plans, torch against onnxruntime
        tok = torch.from_numpy(real["tokens"])
        want = m.decode_plan(torch.from_numpy(z_real), tok).argmax(-1).numpy()
    lang = sess["language"].run(None, {"tokens": real["tokens"]})[0]
    h, c, x = sess["subgoal_init"].run(None, {"z": z_real, "lang": lang, "z0": z_real})
    got = []
    for _ in range(m.cfg.horizon):
        logits, h, c, x = sess["subgoal_step"].run(None, {"x": x, "h": h, "c": c})
        got.append(logits.argmax(-1))
    got = np.stack(got, 1)
    if not np.array_equal(want, got):
        raise ParityError(f"ONNX greedy plans differ from torch on {(want != got).any((1, 2)).sum()} of "
                          f"{len(want)} inputs; the export is not used")
    bad = {k: v for k, v in diffs.items() if v > PARITY_TOL}
    if bad:
        raise ParityError(f"ONNX outputs differ from torch by more than {PARITY_TOL}: {bad}; the export is not used")
    return diffs


def export_run(run_dir: Path, out: Path, *, name: str | None = None, force: bool = False,
               real: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Export ``run_dir``'s model to ``out`` (graphs + manifest); returns the manifest."""
    model, vocab, norm, info = load_run(run_dir)
    metrics_path = run_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else None
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise DreamplanError(f"{out} is not empty; choose another --out or pass --force to replace its model files")
    out.mkdir(parents=True, exist_ok=True)
    specs = _specs(model)
    for g in GRAPHS:
        mod, inputs, outputs = specs[g]
        _export_graph(mod, inputs, outputs, out / f"{g}.onnx")
    if real is None:
        rng = np.random.default_rng(0)
        s = model.cfg.image_size
        real = {"obs0": rng.normal(size=(4, 4, s, s)).astype(np.float32),
                "obst": rng.normal(size=(4, 4, s, s)).astype(np.float32),
                "joints": rng.normal(size=(4, 8)).astype(np.float32),
                "tokens": rng.integers(1, len(vocab), (4, MAX_TOKENS)).astype(np.int64)}
    diffs = _parity(model, out, specs, real)
    torch.save(model.state_dict(), out / "dreamcell.pt")
    tc = info["train_config"]
    manifest = {
        "format": MODEL_FORMAT,
        "name": name or out.name,
        "dreamplan_version": __version__,
        "graphs": {g: f"{g}.onnx" for g in GRAPHS},
        "files": {**{f"{g}.onnx": sha256_file(out / f"{g}.onnx") for g in GRAPHS},
                  "dreamcell.pt": sha256_file(out / "dreamcell.pt")},
        "torch_weights": "dreamcell.pt (state dict; not used by the runtime)",
        "vocabulary": vocab.words,
        "max_tokens": MAX_TOKENS,
        "verbs": list(VERBS),
        "objects": list(OBJECTS),
        "horizon": model.cfg.horizon,
        "image": {"size": model.cfg.image_size, "channels": ["r", "g", "b", "depth"],
                  "rgb_scale": "value / 255", "depth": "metres / 2, capped at 2 m",
                  "mean": norm.image_mean, "std": norm.image_std, "decoded_size": model.cfg.image_size // 2},
        "joints": {"layout": "7 arm angles [rad], gripper opening [0, 1]", "mean": norm.joints_mean,
                   "std": norm.joints_std},
        "model_config": info["model"],
        "training": {"train_config": tc, "data": info["dataset"], "train_episodes": info["train_episodes"],
                     "train_frames": info["train_frames"],
                     "command": f"dreamplan train --data {info['dataset']['path']} --out {run_dir}"},
        "metrics": {"test_split": {k: v for k, v in (metrics or {}).items() if k != "log"},
                    "training_log": (metrics or {}).get("log", [])},
        "parity": {"max_abs_diff": diffs, "tolerance": PARITY_TOL, "greedy_plans": "identical"},
    }
    write_manifest(out, manifest)  # sealed with manifest_sha256, the digest of its content
    return load_model_dir(out).manifest  # what the runtime will accept, verified as it will verify it
