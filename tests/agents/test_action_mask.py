"""Value policies choose the best feasible action under the env's action mask."""

import numpy as np
import pytest

from agents import load_policy
from crowdnav_gym import CrowdNavConfig, CrowdNavEnv, maps
from crowdnav_gym.scenarios import Case


def test_masked_argmax_is_the_best_feasible_action():
    cfg = CrowdNavConfig(num_agents=2)
    policy = load_policy("sa-cadrl-right", cfg, untrained=True)
    env = CrowdNavEnv(config=cfg)
    obs, _ = env.reset(seed=0)
    q = policy.action_values(obs[None].astype(np.float64))[0]
    best = int(np.argmax(q))
    mask = np.ones(len(q), dtype=bool)
    mask[best] = False
    chosen = policy.act(obs, action_mask=mask)
    assert chosen != best and chosen == int(np.argmax(np.where(mask, q, -np.inf)))
    assert policy.act(obs) == best
    policy.epsilon = 1.0  # exploration stays among feasible actions too
    assert all(mask[policy.act(obs, action_mask=mask)] for _ in range(50))


def test_bad_masks_are_rejected():
    policy = load_policy("sa-cadrl-right", CrowdNavConfig(), untrained=True)
    obs = np.zeros(CrowdNavConfig().obs_dim) + 1.0
    with pytest.raises(ValueError, match="action_mask"):
        policy.act(obs, action_mask=np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="every action"):
        policy.act(obs, action_mask=np.zeros(46, dtype=bool))
    with pytest.raises(ValueError, match="action_mask"):
        load_policy("orca", CrowdNavConfig()).act(obs, action_mask=np.ones(46, dtype=bool))


def test_masked_policy_never_drives_into_a_wall():
    wall = maps.segment((1.5, -3.0), (1.5, 3.0))
    case = Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0], obstacles=(wall,))
    env = CrowdNavEnv(num_agents=1, case=case, use_subgoals=False)
    policy = load_policy("sa-cadrl-right", env.unwrapped.config, untrained=True)
    obs, info = env.reset(seed=0)
    for _ in range(60):
        obs, _, term, trunc, info = env.step(policy.act(obs, action_mask=info["action_mask"]))
        assert info["event"] != "collision"
        if term or trunc:
            break
