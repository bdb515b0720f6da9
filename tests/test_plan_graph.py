"""The fused ``plan`` graph (format 3) plans exactly as the model run part by part, step
by step (what the format-2 runtime did with seven graphs); old formats are refused."""

import json
import shutil

import numpy as np
import pytest

from dreamplan.planner.model_dir import write_manifest

torch = pytest.importorskip("torch")

from dreamplan.planner.planner import ModelError, Planner  # noqa: E402
from dreamplan.training.export import PlanGraph, reexport_model, reference_plan  # noqa: E402
from dreamplan.training.train import load_run  # noqa: E402

TEXTS = ("put red on blue", "stack the yellow block on the green one", "green onto red please")


def _scene(seed: int, planner: Planner):
    from dreamplan.sim.loader import load_scene

    sim = load_scene(seed=seed)
    obs0 = sim.observe(planner.size)
    sim.command_arm(sim.arm_q + 0.2)  # a later observation: the arm has moved
    sim.step(50)
    return obs0, sim.observe(planner.size)


def _latent(model, planner: Planner, obs0, obst) -> torch.Tensor:
    return model.encoder(torch.from_numpy(planner._image(obs0)), torch.from_numpy(planner._image(obst)),
                         torch.from_numpy(planner._joints(obst)))


@torch.no_grad()
def test_torch_plan_graph_equals_the_parts(tiny_run, tiny_model):
    """The rewritten export module itself (nn.LSTM over the words only, shared keypoints,
    folded coordinate maps, padded predictor input) against the model's parts."""
    model, vocab, _, _ = load_run(tiny_run)
    planner = Planner.load(tiny_model)
    graph = PlanGraph(model).eval()
    for seed in (3, 7):
        obs0, obst = _scene(seed, planner)
        z, z0 = _latent(model, planner, obs0, obst), _latent(model, planner, obs0, obs0)
        for text in TEXTS:
            padded = torch.from_numpy(vocab.encode(text)[0][None])
            words = torch.from_numpy(planner.encode_instruction(text)[0])
            assert words.shape[1] < padded.shape[1] == 48
            for zin, ref_z0 in ((z, None), (torch.cat([z, z0]), z0)):
                cam = torch.from_numpy(obs0.camera.vector()[None])
                logits, subgoals, goals, latents, _ = reference_plan(model, padded, z, ref_z0, cam)
                want = (logits, subgoals, goals, torch.cat([z[:, None], latents[:, :-1]], 1))
                got = graph(words, zin, cam)
                assert torch.equal(want[1], got[1])
                for w, g in zip(want, got):
                    assert w.shape == g.shape
                    assert float((w.float() - g.float()).abs().max()) < 1e-5


@torch.no_grad()
def test_onnx_runtime_plans_equal_the_unfused_path(tiny_run, tiny_model):
    """Planner.imagine (encoder + fused plan + one batched decoder call) against torch
    run part by part: identical subgoals, goals within 1e-5, the same images."""
    model, vocab, _, _ = load_run(tiny_run)
    planner = Planner.load(tiny_model)
    checked = 0
    for seed in range(6):
        obs0, obst = _scene(seed, planner)
        for text in TEXTS:
            tokens = torch.from_numpy(vocab.encode(text)[0][None])
            for given in (None, obs0):
                z = _latent(model, planner, obs0 if given is not None else obst, obst)
                z0 = None if given is None else _latent(model, planner, obs0, obs0)
                cam = torch.from_numpy(obst.camera.vector()[None])
                logits, subgoals, goals, latents, _ = reference_plan(model, tokens, z, z0, cam)
                plan = planner.imagine(obst, text, obs0=given, images=True)
                got = [(planner.verbs.index(s.subgoal.verb), planner.objects.index(s.subgoal.to_obj),
                        planner.objects.index(s.subgoal.with_obj or "none")) for s in plan.steps]
                assert got == [tuple(int(v) for v in row) for row in subgoals[0]]
                p = torch.softmax(logits[0], -1)
                for k, step in enumerate(plan.steps):
                    want = goals[0, k].numpy()
                    q = want[3:7] / np.linalg.norm(want[3:7])
                    assert np.abs(np.array(step.goal.position) - want[:3]).max() < 1e-5
                    assert np.abs(np.array(step.goal.quaternion) - q).max() < 1e-5
                    heads = [float(p[k, j, subgoals[0, k, j]]) for j in range(3)]
                    assert np.allclose(step.head_probabilities, heads, atol=1e-5)
                image = model.decoder(latents[0]).numpy().transpose(0, 2, 3, 1) * planner._std + planner._mean
                rgb = (np.clip(image[..., :3], 0, 1) * 255).astype(np.uint8)
                assert max(np.abs(s.rgb.astype(int) - r).max() for s, r in zip(plan.steps, rgb)) <= 1
                checked += 1
    assert checked == 6 * len(TEXTS) * 2


def test_old_format_is_refused(tiny_model, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(tiny_model, old)
    man = json.loads((old / "manifest.json").read_text())
    man["format"] = "dreamplan.model/2"
    (old / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(ModelError, match=r"format 'dreamplan.model/2', expected 'dreamplan.model/4' or 'dreamplan.model/5'; re-export"):
        Planner.load(old)


def test_reexport_from_a_model_directory_keeps_weights_metrics_and_plans(cli, tiny_model, tmp_path):
    from dreamplan.sim.loader import load_scene

    src = tmp_path / "src"
    shutil.copytree(tiny_model, src)
    man = json.loads((src / "manifest.json").read_text())
    man["metrics"]["execution_held_out"] = {"command": "dreamplan eval --record", "conditions": {}}
    write_manifest(src, man)  # as eval --record does: sealed again
    res = cli("export", str(src), "--out", str(tmp_path / "again"))
    assert res.exit_code == 0, res.stderr
    new = json.loads((tmp_path / "again" / "manifest.json").read_text())
    assert new["files"]["dreamcell.pt"] == man["files"]["dreamcell.pt"]  # bitwise the same weights
    assert new["metrics"] == man["metrics"] and new["training"] == man["training"]
    a = Planner.load(src).imagine(load_scene(seed=5).observe(), "put red on blue", images=False)
    b = Planner.load(tmp_path / "again").imagine(load_scene(seed=5).observe(), "put red on blue", images=False)
    assert [s.subgoal for s in a.steps] == [s.subgoal for s in b.steps]
    assert [s.goal for s in a.steps] == [s.goal for s in b.steps]
    with pytest.raises(Exception, match="new output directory"):
        reexport_model(src, src)
