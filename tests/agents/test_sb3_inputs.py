"""Bad input to the SB3 side (VLearning, ValueNetPolicy) is refused with an error naming
the argument, the value and what is allowed, before any training work; numpy numbers
are taken wherever Python's are."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

# The brisk env and smallest model of the V-learning tests, shared rather than copied.
from test_vlearning import brisk_env, tiny_model

import agents
from agents.sb3 import VLearning
from agents.sb3.model_files import crowdnav_config

WEIGHTS = Path(agents.__file__).parent / "weights" / "sa-cadrl-right.pt"
DIM = 6 + 8 * 1  # brisk_env's joint state: one neighbour slot


def quick_model(**settings: Any) -> VLearning:
    """The smallest model, without line 1's ORCA regression: the tests here train at
    most one episode."""
    return tiny_model(brisk_env(time_limit=8.0), **{"init_cases": 0, **settings})


@pytest.fixture(scope="module")
def model() -> VLearning:
    return quick_model()


@pytest.fixture(scope="module")
def saved(model: VLearning, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "model.zip"
    model.save(path)
    return path


def assert_untrained(model: VLearning) -> None:
    assert model.num_timesteps == 0 and not model.initialised and len(model.experience) == 0


# -- predict ------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("batch", [False, True])
def test_predict_refuses_nan_and_inf_instead_of_returning_action_0(model, bad, batch):
    obs = np.zeros((3, DIM) if batch else DIM)
    obs[..., 4] = bad
    for predict in (model.predict, model.policy.predict):
        with pytest.raises(ValueError, match="observation contains NaN or inf"):
            predict(obs)
    # SB3's forward reaches the lookahead without predict: checked there too.
    with pytest.raises(ValueError, match="NaN or inf"):
        model.policy(torch.as_tensor(np.atleast_2d(obs), dtype=torch.float32))


@pytest.mark.parametrize("shape", [(5,), (2, 5), (2, 3, DIM), (DIM + 8,)])
def test_predict_names_a_wrong_shape_and_the_joint_state_size(model, shape):
    message = f"observation shape {shape}; allowed: ({DIM},) or (batch, {DIM})"
    for predict in (model.predict, model.policy.predict):
        with pytest.raises(ValueError, match=re.escape(message)):
            predict(np.zeros(shape))


def test_predict_refuses_non_numeric_observations(model):
    with pytest.raises(ValueError, match=f"observations must be numeric .*length {DIM}"):
        model.predict("abc")


def test_predict_still_takes_what_it_took(model):
    obs = np.zeros(DIM, dtype=np.float32)
    obs[:2] = 3.0, 1.0  # 3 m to go at 1 m/s
    obs[5] = 0.3  # radius (m): a live agent's
    single, _ = model.predict(obs)
    assert single.shape == ()
    assert model.predict(list(obs))[0] == single
    batch, _ = model.policy.predict(np.stack([obs, obs]))
    assert batch.tolist() == [single, single]


# -- VLearning's settings -----------------------------------------------------------
@pytest.mark.parametrize("gamma", [float("nan"), -1.0, 0.0, 2.0, float("inf"), "0.9", None])
def test_gamma_must_be_a_discount_in_0_1(gamma):
    message = f"gamma: got {gamma!r}; allowed: (0.0, 1.0] (discount per metre"
    with pytest.raises(ValueError, match=re.escape(message)):
        quick_model(gamma=gamma)


@pytest.mark.parametrize(
    ("name", "value", "allowed"),
    [
        ("max_agents", 2.5, "None (the env's num_agents) or an integer in [2, "),
        ("max_agents", "3", "None (the env's num_agents) or an integer in [2, "),
        ("mirror_both", "no", "True or False"),
        ("mirror_both", None, "True or False"),
        ("experience_size", 1.5, "an integer in [1, "),
        ("experience_size", 0, "an integer in [1, "),
        ("bad_experience_size", -1, "an integer in [1, "),
        ("num_validation_cases", 1.5, "an integer in [0, "),
        ("n_step", 0, "None (whole returns, bootstrapped only at a time-out) or an integer"),
    ],
)
def test_counts_and_flags_are_refused_by_name(name, value, allowed):
    with pytest.raises(ValueError, match=re.escape(f"{name}: got {value!r}; allowed: {allowed}")):
        quick_model(**{name: value})


@pytest.mark.parametrize("env_id", ["CartPole-v1", None])
def test_an_env_that_is_not_crowdnav_is_named(env_id):
    # A made env and an env id that SB3 makes: both refused with the env's name.
    env = gym.make("CartPole-v1") if env_id is None else env_id
    with pytest.raises(ValueError, match=r"needs a CrowdNav env \(CrowdNav-v0.*got CartPole-v1"):
        VLearning("ValueNetPolicy", env, init_cases=0)


@pytest.mark.parametrize("total", [-1, 0, float("nan"), 1.5, "2", None, True])
def test_learn_needs_an_integer_count_of_episodes(total):
    model = quick_model()
    message = f"total_timesteps: got {total!r}; allowed: an integer >= 1"
    with pytest.raises(ValueError, match=re.escape(message)):
        model.learn(total)
    assert_untrained(model)


def test_learn_without_an_env_says_how_to_give_one(saved):
    bare = VLearning.load(saved)
    with pytest.raises(ValueError, match=r"needs an env: .*VLearning.load\(path, env=env\)"):
        bare.learn(1)
    assert not bare.initialised


def test_numpy_numbers_are_taken_as_python_numbers(tmp_path):
    model = quick_model(
        learning_rate=np.float32(1e-3),
        gamma=np.float32(0.9),
        max_agents=np.int64(2),
        experience_size=np.int32(1000),
        mirror_both=np.bool_(True),
        batch_size=np.int64(16),
        policy_kwargs={"turn_cost": np.float32(1.0), "horizon": np.float64(2.0)},
    )
    assert type(model.learning_rate) is float and model.learning_rate == pytest.approx(1e-3)
    assert type(model.gamma) is float and model.max_agents == 2 and model.mirror_both is True
    assert model.value_policy.turn_cost == 1.0
    model.learn(np.int64(1))  # numpy counts too
    assert model.num_timesteps == 1
    model.save(tmp_path / "np.zip")
    again = VLearning.load(tmp_path / "np.zip", learning_rate=np.float32(5e-4))
    assert again.gamma == pytest.approx(0.9) and again.learning_rate == pytest.approx(5e-4)


def test_load_checks_the_settings_it_sets(saved):
    with pytest.raises(ValueError, match=re.escape("gamma: got 2.0; allowed: (0.0, 1.0]")):
        VLearning.load(saved, gamma=2.0)
    with pytest.raises(ValueError, match=re.escape("batch_size: got 0.5")):
        VLearning.load(saved, batch_size=0.5)


# -- VLearning.load -----------------------------------------------------------------
def test_load_of_a_weight_file_points_to_load_policy():
    with pytest.raises(ValueError, match=r"sa-cadrl-right\.pt is a weight file.*load_policy"):
        VLearning.load(WEIGHTS)


def test_load_of_a_policy_file_points_to_value_net_policy_load(model, tmp_path):
    model.policy.save(tmp_path / "policy.pt")
    with pytest.raises(ValueError, match=r"policy\.pt is a PyTorch file.*ValueNetPolicy\.load"):
        VLearning.load(tmp_path / "policy.pt")


def rewritten(saved: Path, out: Path, member: str, content: bytes) -> Path:
    """A copy of the model zip ``saved`` with ``member`` replaced by ``content``."""
    with zipfile.ZipFile(saved) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            dst.writestr(name, content if name == member else src.read(name))
    return out


def test_load_of_a_corrupt_file_names_it(saved, tmp_path):
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match=r"garbage\.zip is not a zip archive; allowed: a \.zip"):
        VLearning.load(garbage)
    for member, kind in (("data", "JSONDecodeError"), ("policy.pth", "UnpicklingError")):
        bad = rewritten(saved, tmp_path / f"bad-{member}.zip", member, b"{garbage")
        with pytest.raises(ValueError, match=rf"bad-{member}\.zip is corrupt \({kind}") as err:
            VLearning.load(bad)
        assert len(str(err.value)) < 300  # not torch's page of advice on weights_only


def test_load_of_another_algorithms_model_names_its_policy(tmp_path):
    from stable_baselines3 import DQN, PPO

    cartpole = gym.make("CartPole-v1")
    PPO("MlpPolicy", cartpole, n_steps=8, batch_size=8).save(tmp_path / "ppo.zip")
    DQN("MlpPolicy", cartpole, buffer_size=10).save(tmp_path / "dqn.zip")
    for algo, policy in (("ppo", "ActorCriticPolicy"), ("dqn", "DQNPolicy")):
        with pytest.raises(ValueError, match=rf"{algo}\.zip is another algorithm's model "):
            VLearning.load(tmp_path / f"{algo}.zip", env=brisk_env())
        with pytest.raises(ValueError, match=rf"\(policy {policy}\).*PPO\.load"):
            VLearning.load(tmp_path / f"{algo}.zip")


def test_load_of_a_missing_file_names_the_path_given(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no such file: .*x\.zip$"):
        VLearning.load(tmp_path / "x.zip")  # SB3 reported x.zip.zip
    with pytest.raises(FileNotFoundError, match=r"no such file: .*x \(nor .*x\.zip\)$"):
        VLearning.load(tmp_path / "x")
    with pytest.raises(ValueError, match="is a folder"):
        VLearning.load(tmp_path)


def test_load_into_another_env_says_what_differs(saved):
    env = gym.make("CrowdNav-v0", num_agents=4, num_slots=3)
    with pytest.raises(ValueError, match=r"trained with num_slots 1, .*env has num_slots 3") as e:
        VLearning.load(saved, env=env)
    assert "Box(" not in str(e.value) and len(str(e.value)) < 300
    with pytest.raises(ValueError, match="needs a CrowdNav env.*got CartPole-v1"):
        VLearning.load(saved, env=gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match=r"Discrete candidate set \(action_type='discrete'\)"):
        VLearning.load(saved, env=brisk_env(action_type="continuous"))


def test_sb3_load_still_works_every_way(model, saved):
    obs = np.stack([brisk_env().reset(seed=s)[0] for s in range(3)])
    expected = model.predict(obs)[0]
    with open(saved, "rb") as f:
        from_file = VLearning.load(f)
    for loaded in (
        VLearning.load(saved, env=brisk_env()),
        VLearning.load(str(saved)),
        VLearning.load(saved.with_suffix("")),  # SB3 adds the .zip
        from_file,
    ):
        assert np.array_equal(loaded.predict(obs)[0], expected)


def test_set_env_takes_an_env_of_the_models_config_and_refuses_another_by_name(saved):
    model = quick_model()
    model.set_env(brisk_env(time_limit=8.0))  # the same config: learns on
    model.learn(1)
    assert model.num_timesteps == 1
    with pytest.raises(
        ValueError, match=r"differs from the model's in norm 'right' \(model: 'none'\)"
    ):
        model.set_env(brisk_env(time_limit=8.0, norm="right"))
    with pytest.raises(ValueError, match=r"time_limit 12.0 \(model: 8.0\).*VLearning.load\(path"):
        model.set_env(brisk_env(time_limit=12.0))
    # Refused before SB3 takes it: the model keeps its env and trains where it did.
    assert crowdnav_config(model.get_env()) == model.config
    # A saved model goes on under another env's config through load, which takes it.
    other = brisk_env(time_limit=12.0)
    loaded = VLearning.load(saved, env=other)
    assert loaded.config == crowdnav_config(other) and loaded.config.time_limit == 12.0
    # Loaded without an env, a model sets one of its saved config.
    bare = VLearning.load(saved)
    bare.set_env(brisk_env(time_limit=8.0))
    with pytest.raises(ValueError, match="time_limit 12.0"):
        bare.set_env(brisk_env(time_limit=12.0))


def test_an_env_whose_observations_are_transformed_is_refused_by_wrapper(saved):
    """predict on normalised joint states would choose wrong actions without a sign, and
    training, whose episodes do not go through the env, would not show it."""
    from gymnasium.wrappers import NormalizeObservation
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    def vec():
        return DummyVecEnv([lambda: Monitor(brisk_env(time_limit=8.0))])

    for env, name in (
        (VecNormalize(vec()), r"VecNormalize \(norm_obs=True\)"),
        (NormalizeObservation(brisk_env(time_limit=8.0)), "NormalizeObservation"),
        (
            DummyVecEnv([lambda: NormalizeObservation(brisk_env(time_limit=8.0))]),
            "NormalizeObs\\w+",
        ),
    ):
        with pytest.raises(ValueError, match=f"observations pass through {name}; allowed"):
            VLearning("ValueNetPolicy", env, init_cases=0)
        with pytest.raises(ValueError, match=f"pass through {name}"):
            VLearning.load(saved, env=env)
        with pytest.raises(ValueError, match=f"pass through {name}"):
            quick_model().set_env(env)
    # What leaves the joint state as it is stays welcome: rewards normalised, a Monitor.
    rewards_only = VecNormalize(vec(), norm_obs=False)
    model = quick_model()
    model.set_env(rewards_only)
    model.learn(1)
    assert model.predict(rewards_only.reset())[0].shape == (1,)


def test_cadrl_training_needs_two_agent_joint_states_and_says_so_at_construction():
    env = gym.make("CrowdNav-v0", num_agents=2)  # the default num_slots, 3
    with pytest.raises(ValueError, match="CADRL learns from two-agent joint states; the env h"):
        VLearning("ValueNetPolicy", env, policy_kwargs={"network": "cadrl"})
    model = quick_model(policy_kwargs={"network": "cadrl"})  # brisk_env: one slot
    model.learn(1)
    assert model.num_timesteps == 1


def test_a_model_saved_with_narrower_observation_bounds_loads_with_an_env(tmp_path):
    # Distances were bounded by 1e4 m in the observation space before: a model saved then
    # holds that Box, which SB3's own check would refuse against today's env.
    from gymnasium import spaces

    env = brisk_env(time_limit=8.0)
    space = env.observation_space
    old = spaces.Box(np.maximum(space.low, -1e4), np.minimum(space.high, 1e4), dtype=np.float32)
    assert old != space
    model = quick_model()
    model.observation_space = old
    model.save(tmp_path / "old.zip")
    loaded = VLearning.load(tmp_path / "old.zip", env=env)
    assert loaded.observation_space == space
    loaded.learn(1)  # and training goes on
    assert loaded.num_timesteps == 1
    # Loaded without an env and given one after, it takes the env's bounds too.
    bare = VLearning.load(tmp_path / "old.zip")
    bare.set_env(brisk_env(time_limit=8.0))
    assert bare.observation_space == space and bare.policy.observation_space == space
    bare.learn(1)
    # Another slot count is still refused, in the model's terms.
    with pytest.raises(ValueError, match="num_slots"):
        VLearning.load(tmp_path / "old.zip", env=gym.make("CrowdNav-v0", num_slots=2))
