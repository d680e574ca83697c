"""VLearning among SB3's own pieces: vector envs, callbacks, other algorithms and the
parameter API keep the contracts the README gives, or refuse by name."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
from test_vlearning import brisk_env, tiny_model

from agents.sb3 import VLearning


def _metres_to_decimetres(env: gym.Env) -> gym.Env:
    """A user's unit conversion of the joint state: the value network would read it
    wrong without a sign."""
    return gym.wrappers.TransformObservation(env, lambda o: o * 10.0, env.observation_space)


def test_an_observation_wrapper_in_any_env_of_a_vec_env_is_refused():
    """Inside a SubprocVecEnv the wrappers live in other processes, and in a
    DummyVecEnv the wrapped env need not be the first: both are still asked."""
    plain = lambda: brisk_env(time_limit=8.0)  # noqa: E731
    wrapped = lambda: _metres_to_decimetres(brisk_env(time_limit=8.0))  # noqa: E731
    dummy = DummyVecEnv([plain, wrapped])
    with pytest.raises(ValueError, match="pass through TransformObservation; allowed"):
        VLearning("ValueNetPolicy", dummy, init_cases=0)
    subproc = SubprocVecEnv([plain, wrapped], start_method="fork")
    try:
        with pytest.raises(ValueError, match=r"ObservationWrapper \(in env 1 of the VecEnv\)"):
            VLearning("ValueNetPolicy", subproc, init_cases=0)
    finally:
        subproc.close()
    # Unwrapped, the same vector env is taken.
    subproc = SubprocVecEnv([plain, plain], start_method="fork")
    try:
        model = VLearning("ValueNetPolicy", subproc, init_cases=0)
        assert model.predict(subproc.reset())[0].shape == (2,)
    finally:
        subproc.close()


def test_a_vec_env_of_envs_with_other_configs_is_refused_naming_the_fields():
    """The model trains and scores its lookahead in one world; env 0's config would
    otherwise be taken for all."""
    mixed = DummyVecEnv(
        [lambda: brisk_env(time_limit=8.0), lambda: brisk_env(time_limit=8.0, norm="left")]
    )
    with pytest.raises(
        ValueError, match=r"env 1 has another config than env 0: norm 'left' \(env 0: 'none'\)"
    ):
        VLearning("ValueNetPolicy", mixed, init_cases=0)


def test_the_envs_config_is_the_models_and_policy_kwargs_cannot_replace_it(tmp_path):
    env = brisk_env(time_limit=8.0, norm="none")
    with pytest.raises(ValueError, match="policy_kwargs 'config': the model takes its config"):
        VLearning("ValueNetPolicy", env, init_cases=0, policy_kwargs={"config": {"norm": "left"}})
    # A zip whose policy_kwargs carry a config (as older code let them) loads with the
    # env's config all the same.
    model = tiny_model(env, init_cases=0)
    model.policy_kwargs = {**model.policy_kwargs, "config": {"norm": "left", "num_agents": 6}}
    model.save(tmp_path / "m.zip")
    loaded = VLearning.load(tmp_path / "m.zip", env=env)
    assert loaded.config.norm == "none" and loaded.config == env.unwrapped.config
    assert loaded.policy.agent_policy.config.norm == "none"


def test_max_agents_left_to_the_env_follows_the_env_it_is_loaded_into(tmp_path):
    """Algorithm 1 draws p ~ U(2, n) with n the env's agent count unless asked: loaded
    into an env of more (or fewer) agents, a model that was not asked trains on that
    env's; one asked keeps its count, and load(max_agents=) sets another."""
    two, three = (gym.make("CrowdNav-v0", num_agents=n, num_slots=1) for n in (2, 3))
    tiny_model(two, init_cases=0).save(tmp_path / "free.zip")
    assert VLearning.load(tmp_path / "free.zip", env=three).max_agents == 3
    assert VLearning.load(tmp_path / "free.zip", env=two).max_agents == 2
    tiny_model(three, init_cases=0, max_agents=2).save(tmp_path / "asked.zip")
    assert VLearning.load(tmp_path / "asked.zip", env=three).max_agents == 2
    assert VLearning.load(tmp_path / "asked.zip", env=three, max_agents=3).max_agents == 3


def test_sb3s_episode_counting_callback_stops_after_as_many_algorithm_1_episodes():
    from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

    model = tiny_model(brisk_env(time_limit=8.0), init_cases=0)
    model.learn(10, callback=StopTrainingOnMaxEpisodes(max_episodes=2))
    assert model.num_timesteps == 2


def test_dqn_given_the_value_network_policy_says_which_policy_it_needs(tmp_path):
    from stable_baselines3 import DQN

    from agents.sb3 import ValueNetPolicy

    env = gym.make("CrowdNav-v0")
    with pytest.raises(TypeError, match="not a Q-network: with DQN use 'MlpPolicy'"):
        DQN(ValueNetPolicy, env)
    tiny_model(env, init_cases=0).save(tmp_path / "v.zip")
    with pytest.raises(TypeError, match="load a VLearning zip with VLearning.load"):
        DQN.load(tmp_path / "v.zip", env=env)


def test_set_parameters_with_a_part_names_what_is_missing_before_any_warning():
    model = tiny_model(brisk_env(time_limit=8.0), init_cases=0)
    params = model.get_parameters()
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"missing policy.optimizer; allowed: policy, "):
            model.set_parameters({"policy": params["policy"]})
        with pytest.raises(ValueError, match="unknown critic"):
            model.set_parameters({**params, "critic": {}})
    after = model.policy.state_dict()
    assert all(np.array_equal(before[k].numpy(), after[k].numpy()) for k in before)
    model.set_parameters({"policy": params["policy"]}, exact_match=False)  # a part, asked
    model.set_parameters(params)  # the whole, as get_parameters gives it
