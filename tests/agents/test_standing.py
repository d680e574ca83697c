"""Standing still where it leaves the joint state as it is is scored by what follows it."""

import numpy as np
import pytest
import torch

import agents
from agents import value_policy
from agents.rollout import simulate
from crowdnav_gym import CrowdNavConfig, CrowdNavEnv
from crowdnav_gym.joint_state import EGO_DIM, OVX, VX, world_joint_states
from crowdnav_gym.scenarios import Case

# A cramped swap from the 2-agent gate set (test_set(400, 2, 4039, ...), case 285):
# 2.3 m apart, each agent's goal where the other stands.
CRAMPED_SWAP = Case(
    start=np.array(
        [[-0.7634612194034847, 0.9140238600848798], [0.8135381792290503, -0.7558864537358184]]
    ),
    goal=np.array(
        [[0.7039908690022916, -0.8677158208702476], [-0.8531616721553773, 0.6977909306635701]]
    ),
    radius=np.array([0.44715121288151627, 0.4418737324574909]),
    v_pref=np.array([1.7875705967846875, 1.7166546496946498]),
)


def _run(policy, cfg):
    return simulate(CRAMPED_SWAP, policy, cfg, np.random.default_rng(285)).trajectory


def test_agents_at_rest_in_a_cramped_swap_set_off_rather_than_stand_for_good(monkeypatch):
    cfg = CrowdNavConfig(num_agents=2)
    policy = agents.load_policy("sa-cadrl-right", cfg)
    traj = _run(policy, cfg)
    assert traj.reached.all() and not traj.collided.any()
    # Scored with the network's value of the unchanged state, standing stays a hair
    # above setting off (which pays the speed-change cost), step after step.
    monkeypatch.setattr(value_policy.ValuePolicy, "_score_standing", lambda self, obs, q: q)
    stuck = _run(agents.load_policy("sa-cadrl-right", cfg), cfg)
    assert not stuck.reached.any()
    assert np.allclose(stuck.position[-1], CRAMPED_SWAP.start)


def _resting_scene(cfg):
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=4)
    return world_joint_states(env.unwrapped.world, np.arange(cfg.num_agents), cfg)


@pytest.mark.parametrize("name", ["sa-cadrl-right", "sa-cadrl-none", "cadrl"])
def test_standing_at_rest_among_resting_agents_is_worth_its_step_then_the_best_way_on(name):
    cfg = CrowdNavConfig(num_agents=4)
    policy = agents.load_policy(name, cfg)
    js = _resting_scene(cfg)  # at reset every agent is at rest
    assert policy._at_rest_among_resting(js).all()
    stand = policy._stand
    assert np.hypot(*policy.lookahead.actions_np[stand]) == 0.0
    before = policy._scores(js)
    after = policy.action_values(js)
    _, reward, discount, _ = policy.lookahead.step(js)
    others = np.delete(before, stand, axis=1)
    expected = reward[:, stand] + discount[:, stand] * others.max(axis=1)
    assert np.allclose(after[:, stand], expected, rtol=0, atol=1e-12)
    assert np.array_equal(np.delete(after, stand, axis=1), others)  # the rest unchanged
    assert (after[:, stand] < others.max(axis=1)).all()  # no penalty to wait out here
    # The torch path agrees, and stays differentiable.
    exact = policy.action_values(torch.as_tensor(js, dtype=torch.float32))
    assert exact.requires_grad or name == "cadrl"
    assert np.allclose(exact.detach().numpy(), after, atol=1e-5)


def test_standing_keeps_its_score_once_anything_moves():
    cfg = CrowdNavConfig(num_agents=4, norm="right")
    policy = agents.load_policy("sa-cadrl-right", cfg)
    js = _resting_scene(cfg)
    moving = js.copy()
    moving[0, VX] = 0.3  # the agent itself moves
    moving[1, EGO_DIM + OVX] = 0.3  # a neighbour moves
    assert not policy._at_rest_among_resting(moving[:2]).any()
    assert np.array_equal(policy.action_values(moving[:2]), policy._scores(moving[:2]))


def test_standing_keeps_its_score_where_it_is_the_only_feasible_action():
    cfg = CrowdNavConfig(num_agents=2)
    policy = agents.load_policy("sa-cadrl-right", cfg)
    js = _resting_scene(cfg)
    mask = np.zeros((len(js), policy.lookahead.num_actions), dtype=bool)
    mask[:, policy._stand] = True
    assert (policy.act_batch(js, action_mask=mask) == policy._stand).all()


def test_the_greedy_choice_rescores_standing_over_feasible_actions_only():
    # At rest among resting agents, with the best moving actions infeasible: standing
    # is then scored by the best feasible way on, as over every feasible score.
    cfg = CrowdNavConfig(num_agents=4, norm="right")
    policy = agents.load_policy("sa-cadrl-right", cfg)
    js = _resting_scene(cfg)
    full = policy._scores(js)
    stand = policy._stand
    rng = np.random.default_rng(1)
    for _ in range(20):
        mask = rng.random(full.shape) < 0.3
        mask[:, stand] = True
        expected = policy._break_ties(js, policy._score_standing(js, np.where(mask, full, -np.inf)))
        assert np.array_equal(policy.act_batch(js, action_mask=mask), expected)
