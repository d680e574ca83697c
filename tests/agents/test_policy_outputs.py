"""What a user's ``agents.base.Policy`` subclass returns from ``act_batch`` is checked
wherever it is used (``act``, a crowd's ``velocities``, lockstep rollouts, ``evaluate``),
and refused by the policy's name with what it returned and what is allowed."""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from agents.base import Policy
from agents.evaluation import evaluate
from agents.rollout import simulate_many
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig

NUM_ACTIONS = 46  # the default candidate set


def returning(out: Callable[[int], Any], config: CrowdNavConfig | None = None) -> Policy:
    """A policy called "mine" whose ``act_batch`` returns ``out(batch size)``."""

    class Mine(Policy):
        name = "mine"

        def act_batch(self, obs: np.ndarray) -> np.ndarray:
            return out(len(obs))

    return Mine(config)


def observation(**config: Any) -> np.ndarray:
    obs, _ = gym.make("CrowdNav-v0", **config).reset(seed=0)
    return obs


#: (what act_batch returns for n joint states, what the message says it returned)
BAD = [
    (lambda n: np.full(max(n - 1, 0), 40), r"shape \(\d,\) for \d joint states"),
    (lambda n: np.full((n, 1), 40), r"shape \(\d, 1\) for \d joint states"),
    (lambda n: np.full(n, -1), "action -1 for joint state 0"),
    (lambda n: np.full(n, NUM_ACTIONS), f"action {NUM_ACTIONS} for joint state 0"),
    (lambda n: np.full(n, 40.0), "dtype float64"),
    (lambda n: np.full(n, True), "dtype bool"),
    (lambda n: [40] * n, "type list"),
    (lambda n: 40, "type int"),
]
ALLOWED = re.escape(f"in [0, {NUM_ACTIONS})")


@pytest.mark.parametrize(("out", "got"), BAD)
def test_act_refuses_bad_outputs_by_the_policys_name(out: Callable, got: str) -> None:
    obs = observation()
    policy = returning(out)
    message = f"^mine: act_batch returned {got}; allowed: .*{ALLOWED}"
    for query in (obs, np.stack([obs, obs, obs])):
        with pytest.raises(ValueError, match=message):
            policy.act(query)


@pytest.mark.parametrize(("out", "got"), BAD)
def test_a_crowd_refuses_bad_outputs_in_the_env_rollouts_and_evaluate(
    out: Callable, got: str
) -> None:
    policy = returning(out)
    env = gym.make("CrowdNav-v0", num_agents=3, crowd=policy)
    env.reset(seed=0)
    message = f"mine: act_batch returned {got}; allowed: .*{ALLOWED}"
    with pytest.raises(ValueError, match=message):
        env.step(0)
    cfg = CrowdNavConfig(num_agents=3)
    cases = scenarios.test_set(1, 3, 0, cfg)
    with pytest.raises(ValueError, match=message):
        simulate_many(cases, policy, cfg)  # the lockstep rollouts of V-learning
    with pytest.raises(ValueError, match=message):
        evaluate(policy, cases, cfg)


def test_the_offending_row_of_a_batch_is_named() -> None:
    obs = observation()
    policy = returning(lambda n: np.array([40, 3, 50, -2])[:n])
    with pytest.raises(ValueError, match="returned action 50 for joint state 2"):
        policy.act(np.stack([obs] * 4))
    big = returning(lambda n: np.where(np.arange(n) == 30, -7, 1))  # past the small-batch path
    with pytest.raises(ValueError, match="returned action -7 for joint state 30"):
        big.act(np.stack([obs] * 40))


def test_a_policy_without_its_own_name_is_named_by_its_class() -> None:
    class Unnamed(Policy):
        def act_batch(self, obs: np.ndarray) -> np.ndarray:
            return np.full(len(obs), -1)

    with pytest.raises(ValueError, match="^Unnamed: act_batch returned action -1"):
        Unnamed().act(observation())


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.uint8])
def test_any_integer_indices_in_range_are_taken(dtype: type) -> None:
    obs = observation()
    policy = returning(lambda n: np.arange(n, dtype=dtype) + NUM_ACTIONS - n)
    assert policy.act(obs) == NUM_ACTIONS - 1
    many = policy.act(np.stack([obs] * 20))
    assert many.dtype == np.int64 and many.tolist() == list(range(NUM_ACTIONS - 20, NUM_ACTIONS))
    assert returning(lambda n: np.zeros(n, dtype=dtype)).act(obs) == 0


def test_velocities_are_refused_from_a_policy_of_the_discrete_set() -> None:
    with pytest.raises(ValueError, match=r"returned shape \(1, 2\) for 1 joint states"):
        returning(lambda n: np.zeros((n, 2))).act(observation())


CONTINUOUS = CrowdNavConfig(action_type="continuous")


def test_a_continuous_policy_may_return_velocities_or_indices() -> None:
    obs = observation(action_type="continuous")
    vel = returning(lambda n: np.tile([0.6, -0.8], (n, 1)), CONTINUOUS).act(obs)
    assert vel.dtype == np.float32 and np.allclose(vel, [0.6, -0.8])
    stop = returning(lambda n: np.full(n, NUM_ACTIONS - 1), CONTINUOUS).act(obs)
    assert np.array_equal(stop, [0.0, 0.0])  # the last candidate: stopping


@pytest.mark.parametrize(
    ("out", "got"),
    [
        (lambda n: np.tile([1.5, 0.0], (n, 1)), r"velocity \[1.5, 0.0\] for joint state 0"),
        (lambda n: np.tile([np.nan, 0.0], (n, 1)), r"velocity \[nan, 0.0\] for joint state 0"),
        (lambda n: np.tile([0.0, -np.inf], (n, 1)), r"velocity \[0.0, -inf\] for joint state 0"),
        (lambda n: np.zeros((n, 3)), r"shape \(\d, 3\) for \d joint states"),
        (lambda n: np.zeros((n, 2), dtype=np.int64), r"shape \(\d, 2\) for \d joint states"),
        (lambda n: np.full(n, -1), "action -1 for joint state 0"),
    ],
)
def test_a_continuous_policy_is_refused_bad_velocities(out: Callable, got: str) -> None:
    obs = observation(action_type="continuous")
    policy = returning(out, CONTINUOUS)
    allowed = re.escape("floats of shape (1, 2) with each component in [-1, 1]")
    with pytest.raises(ValueError, match=f"^mine: act_batch returned {got}; allowed: .*{allowed}"):
        policy.act(obs)
    env = gym.make("CrowdNav-v0", num_agents=3, crowd=policy)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"mine: act_batch returned {got}"):
        env.step(0)


def test_orcas_continuous_velocities_pass_the_check() -> None:
    """ORCA returns its velocity itself in a continuous env, within v_pref up to
    rounding: it must not be refused for that rounding."""
    import agents

    cfg = CrowdNavConfig(num_agents=4, action_type="continuous")
    orca = agents.load_policy("orca", cfg)
    env = gym.make("CrowdNav-v0", num_agents=4, action_type="continuous", crowd=orca)
    obs, _ = env.reset(seed=1)
    for _ in range(30):
        obs, _, terminated, truncated, _ = env.step(orca.act(obs))
        if terminated or truncated:
            obs, _ = env.reset()


def test_action_values_takes_one_observation_or_a_batch_and_refuses_bad_ones() -> None:
    import torch

    import agents

    env = gym.make("CrowdNav-v0")
    obs, _ = env.reset(seed=0)
    policy = agents.load_policy("sa-cadrl-right")
    one, batch = policy.action_values(obs), policy.action_values(obs[None])
    assert one.shape == (46,) and batch.shape == (1, 46)
    # As act reads the observation: float64, so the argmax is act's choice here.
    assert np.array_equal(one, batch[0]) and int(one.argmax()) == policy.act(obs)
    as_list = policy.action_values(obs.tolist())
    assert np.array_equal(as_list, one)
    t = torch.as_tensor(obs)
    assert torch.equal(policy.action_values(t), policy.action_values(t[None])[0])
    for bad, message in (
        (obs[:5], r"sa-cadrl-right: observation shape \(5,\); allowed: \(30,\) or \(batch, 30\)"),
        (np.full_like(obs, np.nan), "sa-cadrl-right: observation contains NaN"),
        (torch.zeros(3, 5), r"sa-cadrl-right: observation shape \(3, 5\); allowed: \(30,\)"),
        (torch.zeros(2, 2, 30), r"observation shape \(2, 2, 30\)"),
    ):
        with pytest.raises(ValueError, match=message):
            policy.action_values(bad)
