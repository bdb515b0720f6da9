"""The fused ``plan`` graph (format 3 and later) plans exactly as the model run part by
part, step by step (what the format-2 runtime did with seven graphs); the end probe of
format 6 and its block readouts; a format-5 model still plans the same; old formats are
refused."""

import json
import shutil

import numpy as np
import pytest

from dreamplan.planner.model_dir import write_manifest

torch = pytest.importorskip("torch")

from dreamplan.planner.planner import ModelError, Planner  # noqa: E402
from dreamplan.training.export import PlanGraph, reexport_model, reference_plan  # noqa: E402
from dreamplan.training.frames import POS_CENTER, POS_SCALE  # noqa: E402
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
    return model.encoder(
        torch.from_numpy(planner._image(obs0)),
        torch.from_numpy(planner._image(obst)),
        torch.from_numpy(planner._joints(obst)),
    )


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
def test_end_probe_skips_the_last_goal_and_reads_out_blocks(tiny_run, tiny_model):
    """The ``plan`` graph of a model that ends its plans: six subgoal heads, five goals
    and states (the sixth step only says whether the plan ends), and the block
    positions [m] / pixels [px] of every state it computes, as the model's keypoints."""
    model, vocab, _, _ = load_run(tiny_run)
    planner = Planner.load(tiny_model)
    graph = PlanGraph(model, 6, probe_end=True).eval()
    obs0, obst = _scene(4, planner)
    z = _latent(model, planner, obs0, obst)
    cam = torch.from_numpy(obst.camera.vector()[None])
    for text in TEXTS:
        words = torch.from_numpy(planner.encode_instruction(text)[0])
        logits, subgoals, goals, latents, _ = reference_plan(model, words, z, None, cam, 6)
        got_logits, got_sub, got_goals, states, _, blocks, pixels = graph(words, z, cam)
        assert got_logits.shape[1] == got_sub.shape[1] == 6
        assert goals.shape[1] == 6 and got_goals.shape[1] == states.shape[1] == blocks.shape[1] == 5
        assert torch.equal(got_sub, subgoals)
        assert float((got_goals - goals[:, :5]).abs().max()) < 1e-5
        want_states = torch.cat([z[:, None], latents[:, :4]], 1)
        assert float((states - want_states).abs().max()) < 1e-5
        uv, _, pos = model.keypoints(want_states[0], cam.expand(5, -1))
        assert float((blocks[0] - (torch.as_tensor(POS_CENTER) + torch.as_tensor(POS_SCALE) * pos)).abs().max()) < 1e-5
        assert float((pixels[0] - (uv + 1) * (model.cfg.image_size / 2)).abs().max()) < 1e-3


class _Format5Images(torch.nn.Module):
    """The ``images`` graph as format 5 exported it: block positions after every step."""

    def __init__(self, m) -> None:
        super().__init__()
        self.m = m

    def forward(self, states, g, cam):
        b, hz = states.shape[:2]
        z = torch.cat([states[:, 1:], self.m.predictor(states[:, -1], g)[:, None]], 1).flatten(0, 1)
        x = self.m.decoder(z)
        uv, _, pos = self.m.keypoints(z, cam[:, None].expand(-1, hz, -1).reshape(-1, cam.shape[1]))
        blocks = torch.as_tensor(POS_CENTER) + torch.as_tensor(POS_SCALE) * pos
        return (
            x.view(b, hz, *x.shape[1:]),
            blocks.view(b, hz, 4, 3),
            ((uv + 1) * (self.m.cfg.image_size / 2)).view(b, hz, 4, 2),
        )


class _Format5Plan(torch.nn.Module):
    """The ``plan`` graphs as format 5 exported them: a goal and a state for every step
    (the end probe too), no block readout."""

    def __init__(self, m, steps: int) -> None:
        super().__init__()
        self.graph = PlanGraph(m, steps, probe_end=False)

    def forward(self, tokens, z, cam):
        return self.graph(tokens, z, cam)[:5]


def test_a_format5_model_still_plans_and_places_blocks_the_same(tiny_run, tiny_model, tmp_path):
    """A model exported before format 6 (``plan`` and ``plan_long`` give a goal and a
    state for every step and no blocks, ``images`` the blocks after every step) is read
    as before: the same plan, goals, imagined blocks, pixels and images."""
    import warnings

    from dreamplan.data.shards import sha256_file
    from dreamplan.sim.loader import load_scene

    model, _, _, _ = load_run(tiny_run)
    old = tmp_path / "f5"
    shutil.copytree(tiny_model, old)
    q = model.cfg.image_size // 4
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            _Format5Images(model).eval(),
            (torch.randn(1, 5, model.cfg.z_ch, q, q), torch.zeros(1, 15), torch.zeros(1, 13)),
            str(old / "images.onnx"),
            input_names=["states", "g", "camera"],
            output_names=["image", "blocks", "pixels"],
            opset_version=17,
            dynamo=False,
            dynamic_axes={"states": {0: "batch", 1: "steps"}, "image": {0: "batch", 1: "steps"}},
        )
        tokens = torch.randint(1, 5, (1, 7))
        for name, steps in (("plan", 6), ("plan_long", model.cfg.horizon)):
            outs = ["logits", "subgoals", "goals", "states", "roles"]
            torch.onnx.export(
                _Format5Plan(model, steps).eval(),
                (tokens, torch.randn(2, model.cfg.z_ch, q, q), torch.zeros(1, 13)),
                str(old / f"{name}.onnx"),
                input_names=["tokens", "z", "camera"],
                output_names=outs,
                opset_version=17,
                dynamo=False,
                dynamic_axes={
                    "tokens": {0: "batch", 1: "words"},
                    "z": {0: "latents"},
                    "camera": {0: "batch"},
                    **{o: {0: "batch"} for o in outs},
                },
            )
    man = json.loads((old / "manifest.json").read_text())
    man["format"] = "dreamplan.model/5"
    for f in ("images.onnx", "plan.onnx", "plan_long.onnx"):
        man["files"][f] = sha256_file(old / f)
    write_manifest(old, man)
    obs = load_scene(seed=6).observe()
    new, was = Planner.load(tiny_model), Planner.load(old)
    assert [o.name for o in was.sessions["plan"].get_outputs()] == ["logits", "subgoals", "goals", "states", "roles"]
    for text in ("put red on blue", "put red on blue and then green on yellow"):
        _same_plans(new.imagine(obs, text), was.imagine(obs, text))


def _same_plans(a, b) -> None:
    """Two imagined plans alike: subgoals, goals [m], decoded blocks [m], pixels, images."""
    assert [s.subgoal for s in a.steps] == [s.subgoal for s in b.steps]
    for sa, sb in zip(a.steps, b.steps):
        assert np.abs(np.subtract(sa.goal.position, sb.goal.position)).max() < 1e-5
    assert len(a.imagined_blocks(learned=True)) == len(b.imagined_blocks(learned=True)) == len(a.steps)
    for x, y in zip(a.imagined_blocks(learned=True), b.imagined_blocks(learned=True)):
        assert max(abs(u - v) for c in x for u, v in zip(x[c], y[c])) < 1e-5
    for sa, sb in zip(a.steps, b.steps):
        assert (
            max(abs(u - v) for c in sa.learned_pixels for u, v in zip(sa.learned_pixels[c], sb.learned_pixels[c]))
            < 1e-3
        )
        assert np.abs(sa.rgb.astype(int) - sb.rgb.astype(int)).max() <= 1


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
                got = [
                    (
                        planner.verbs.index(s.subgoal.verb),
                        planner.objects.index(s.subgoal.to_obj),
                        planner.objects.index(s.subgoal.with_obj or "none"),
                    )
                    for s in plan.steps
                ]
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
    with pytest.raises(
        ModelError,
        match=r"format 'dreamplan.model/2', expected 'dreamplan.model/4' or "
        r"'dreamplan.model/5' or 'dreamplan.model/6'; re-export",
    ):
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
