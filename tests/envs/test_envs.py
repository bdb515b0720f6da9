"""The Gymnasium environment dreamplan/Tabletop-v0 (seeds below 10000 only)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import dreamplan.envs  # noqa: E402
from dreamplan.envs import ENV_ID, action_from_goal, goal_from_action  # noqa: E402
from dreamplan.envs.spaces import ActionError  # noqa: E402
from dreamplan.envs.tabletop import EpisodeError  # noqa: E402
from dreamplan.errors import DreamplanError, UnknownNameError  # noqa: E402
from dreamplan.tasks import Goal, PoseGoal, random_goal, true_plan  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_env_passes_gymnasiums_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, controller="servo", render_mode="rgb_array")
    check_env(env.unwrapped)  # pytest turns the checker's warnings into errors
    env.close()


def test_true_plan_through_the_env_earns_the_reward_on_the_fifth_step():
    env = gym.make(ENV_ID, controller="servo")
    obs, info = env.reset(seed=3)
    assert obs in env.observation_space
    assert obs["rgb"].shape == (96, 96, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (96, 96) and obs["depth"].dtype == np.float32
    assert 0.0 <= obs["depth"].min() and obs["depth"].max() <= 1.0
    assert obs["joints"].shape == (8,) and obs["joints"].dtype == np.float32
    goal = random_goal(np.random.default_rng([3, 1]))  # the same episode as dreamplan eval's seed 3
    assert info["goal"] == goal.as_dict() and info["scene_seed"] == 3
    assert obs["instruction"] == info["instruction"]["text"] and info["instruction"]["family"] == "templated"
    assert info["true_plan"] == [s.as_dict() for s in true_plan(goal)]
    assert info["true_actions"].shape == (5, 8) and all(a in env.action_space for a in info["true_actions"])
    rewards, ends = [], []
    for k, action in enumerate(info["true_actions"]):
        true_goal = PoseGoal(**info["true_goals"][k])
        obs, reward, terminated, truncated, step_info = env.step(action)
        assert obs in env.observation_space
        assert step_info["control"]["reached"], step_info["control"]["message"]
        assert np.allclose(step_info["goal_executed"]["position"], true_goal.position, atol=1e-5)
        rewards.append(reward)
        ends.append((terminated, truncated))
    assert rewards == [0.0, 0.0, 0.0, 0.0, 1.0]
    assert ends == [(False, False)] * 4 + [(True, False)]
    assert step_info["success"] and step_info["placement_error_m"]["xy"] < 0.015
    with pytest.raises(EpisodeError, match="episode is over"):
        env.unwrapped.step(info["true_actions"][0])


def test_episode_is_truncated_after_five_steps_without_success():
    env = gym.make(ENV_ID, controller="servo").unwrapped
    _, info = env.reset(seed=5)
    hover = info["true_actions"][0]  # align over the pick block, five times: nothing is stacked
    for k in range(5):
        _, reward, terminated, truncated, step_info = env.step(hover)
        assert reward == 0.0 and not terminated
        assert truncated == (k == 4)
        assert step_info["step"] == k + 1


def test_reset_seeds_a_scene_and_options_choose_the_instruction():
    env = gym.make(ENV_ID, controller="servo").unwrapped
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=12)
    c, _ = env.reset(seed=11)
    assert np.array_equal(a["rgb"], c["rgb"]) and not np.array_equal(a["rgb"], b["rgb"])
    _, info = env.reset(seed=11, options={"language": "natural"})
    assert info["instruction"]["family"] == "natural"
    obs, info = env.reset(seed=11, options={"goal": "green:yellow", "instruction": "put green on yellow"})
    assert obs["instruction"] == "put green on yellow" and info["goal"] == {"pick": "green", "place": "yellow"}
    _, info = env.reset(seed=11, options={"goal": "green:yellow"})  # an instruction generated for that goal
    assert "green" in info["instruction"]["text"] and info["goal"]["pick"] == "green"
    _, info = env.reset()  # a drawn scene seed, below the evaluation seeds
    assert 0 <= info["scene_seed"] < 10000
    fixed = gym.make(ENV_ID, controller="servo", goal="red:blue", instruction="stack red on blue").unwrapped
    obs, info = fixed.reset(seed=2)
    assert obs["instruction"] == "stack red on blue" and info["goal"] == Goal("red", "blue").as_dict()


def test_bad_construction_and_reset_arguments_are_one_line_errors():
    with pytest.raises(UnknownNameError, match="unknown controller 'servoo'"):
        gym.make(ENV_ID, controller="servoo")
    with pytest.raises(UnknownNameError, match="unknown instruction language 'nat'"):
        gym.make(ENV_ID, language="nat")
    with pytest.raises(UnknownNameError, match="unknown render mode 'human'"):
        dreamplan.envs.TabletopEnv(render_mode="human")
    with pytest.raises(DreamplanError, match="needs the goal it means"):
        dreamplan.envs.TabletopEnv(instruction="put red on blue")
    env = dreamplan.envs.TabletopEnv(controller="servo")
    with pytest.raises(EpisodeError, match="reset"):
        env.step(np.zeros(8, np.float32))
    with pytest.raises(UnknownNameError, match="unknown reset option 'instr'"):
        env.reset(seed=1, options={"instr": "put red on blue"})
    with pytest.raises(DreamplanError, match="needs the goal it means"):
        env.reset(seed=1, options={"instruction": "put red on blue"})
    with pytest.raises(DreamplanError, match="printable ASCII"):
        env.reset(seed=1, options={"goal": "red:blue", "instruction": "put red on blue \u00e9"})
    with pytest.raises(DreamplanError, match="a block cannot be stacked on itself"):
        env.reset(seed=1, options={"goal": "red:red"})


def test_actions_that_are_not_one_goal_are_refused():
    env = dreamplan.envs.TabletopEnv(controller="servo")
    _, info = env.reset(seed=1)
    good = info["true_actions"][0]
    with pytest.raises(ActionError, match="8 numbers"):
        env.step(good[:7])
    with pytest.raises(ActionError, match="non-finite"):
        env.step(np.where(np.arange(8) == 0, np.nan, good))
    with pytest.raises(ActionError, match="nearly\\) zero"):
        env.step(np.concatenate([good[:3], np.zeros(4), good[7:]]))
    with pytest.raises(ActionError, match="outside \\[-1, 1\\]"):
        env.step(np.concatenate([[1.5], good[1:]]))
    with pytest.raises(ActionError, match="gripper command"):
        env.step(np.concatenate([good[:7], [1.5]]))
    assert env.step(good)[4]["step"] == 1  # the refused actions did not count


def test_actions_round_trip_end_effector_goals_in_metres():
    g = PoseGoal((0.45, -0.12, 0.118), (0.0, 0.0, 1.0, 0.0), 1.0)
    a = action_from_goal(g)
    assert a.dtype == np.float32 and np.all(np.abs(a[:3]) <= 1)
    back = goal_from_action(a)
    assert np.allclose(back.position, g.position, atol=1e-6) and np.allclose(back.quaternion, g.quaternion)
    assert back.gripper == 1.0
    q = goal_from_action(np.array([0, 0, 0, 0, 0, 2.0, 0, 0.5], np.float32)).quaternion  # normalised
    assert np.allclose(q, (0, 0, 1, 0))
    with pytest.raises(ActionError, match="outside the action space"):
        action_from_goal(PoseGoal((2.0, 0.0, 0.1), (0.0, 0.0, 1.0, 0.0), 0.0))


def test_render_rgb_array_shows_the_workspace_camera():
    env = gym.make(ENV_ID, controller="servo", render_mode="rgb_array", render_size=128)
    env.reset(seed=4)
    frame = env.render()
    assert frame.shape == (128, 128, 3) and frame.dtype == np.uint8 and frame.std() > 5
    quiet = dreamplan.envs.TabletopEnv(controller="servo")
    quiet.reset(seed=4)
    assert quiet.render() is None


def test_module_import_id_makes_the_env_without_importing_dreamplan_envs():
    code = (
        "import gymnasium as gym; env = gym.make('dreamplan.envs:dreamplan/Tabletop-v0', controller='servo'); "
        "obs, info = env.reset(seed=2); print(sorted(obs), info['scene_seed'])"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split("]")[0] == "['depth', 'instruction', 'joints', 'rgb'"
    assert res.stdout.strip().endswith("2")


def test_without_gymnasium_the_error_names_the_extra(monkeypatch):
    from dreamplan.errors import MissingDependencyError

    monkeypatch.setitem(sys.modules, "gymnasium", None)  # import gymnasium now fails
    for name in [m for m in sys.modules if m == "dreamplan.envs" or m.startswith("dreamplan.envs.")]:
        monkeypatch.delitem(sys.modules, name)
    with pytest.raises(MissingDependencyError, match=r"dreamplan\[gym\]"):
        import dreamplan.envs  # noqa: F401


def test_importing_dreamplan_loads_neither_gymnasium_nor_pillow():
    code = (
        "import sys, dreamplan, dreamplan.cli, dreamplan.execution.pipeline; "
        "print(sorted(m for m in ('gymnasium', 'PIL') if m in sys.modules))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"


def test_gym_planner_example_runs_the_shipped_planner_through_the_env():
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "gym_planner.py"),
            "--seed",
            "0",
            "--controller",
            "servo",
            "--language",
            "natural",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    lines = res.stdout.strip().splitlines()
    assert lines[0].startswith("instruction: ")
    assert lines[1].startswith("1. align ")
    assert lines[-1].startswith("reward: 1  terminated: True  truncated: False")


# -- the instruction as token ids (dreamplan.envs.TokenInstruction) ----------------------

# Stable-Baselines3's checker recommends, without failing, a 1-D or image-shaped depth and an action Box of
# [-1, 1] everywhere (the gripper is [0, 1]); docs/gym.md says so. Any other warning fails the test.
_SB3_ADVICE = (
    "ignore:Your observation depth has an unconventional shape:UserWarning",
    "ignore:We recommend you to use a symmetric and normalized Box action space:UserWarning",
)


def test_token_env_passes_gymnasiums_env_checker_and_says_its_words():
    from gymnasium.utils.env_checker import check_env

    from dreamplan.envs import TokenInstruction, make_token_env

    env = make_token_env(controller="servo")
    assert isinstance(env, TokenInstruction)
    space = env.observation_space["instruction"]
    assert isinstance(space, gym.spaces.Box) and space.shape == (48,) and space.dtype == np.int64
    assert space.high.max() == len(env.vocabulary) - 1 and env.vocabulary[:2] == ["<pad>", "<unk>"]
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert " ".join(env.decode(obs["instruction"])) == info["instruction"]["text"].lower()
    ids = env.encode("put red on the zorblax")
    assert env.decode(ids) == ["put", "red", "on", "the", "<unk>"] and ids[5:].tolist() == [0] * 43
    with pytest.warns(UserWarning, match="different from the unwrapped"):
        check_env(env)  # every check of the wrapped env (Gymnasium notes that it is wrapped)
    env.close()


def test_token_env_refuses_what_it_cannot_wrap():
    from dreamplan.envs import TokenInstruction

    with pytest.raises(DreamplanError, match="Dict with an 'instruction'"):
        TokenInstruction(gym.make("CartPole-v1"))
    with pytest.raises(DreamplanError, match="max_tokens must be a positive integer"):
        TokenInstruction(gym.make(ENV_ID, controller="servo"), max_tokens=0)
    env = TokenInstruction(gym.make(ENV_ID, controller="servo"), max_tokens=3)
    with pytest.raises(DreamplanError, match="at most 3 are understood"):
        env.reset(seed=0)


@pytest.mark.filterwarnings(*_SB3_ADVICE)
def test_stable_baselines3_checks_the_token_env_and_learns_from_it():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    from dreamplan.envs import make_token_env

    env = make_token_env(controller="servo")
    check_env(env)  # failed on the Text instruction before the wrapper
    model = sb3.PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, n_epochs=1, device="cpu", seed=0)
    model.learn(total_timesteps=16)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
    env.close()
