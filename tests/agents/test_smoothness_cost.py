"""The value policies' smoothness costs (turning, speed change): their values, and the
chattering they remove."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents.lookahead import GAMMA_PER_METRE
from agents.rollout import simulate
from crowdnav_gym import CrowdNavConfig, scenarios
from crowdnav_gym.joint_state import DG, PSI, VPREF, VX, VY, R

EARLIER_NONE = Path(__file__).parent / "data" / "sa-cadrl-none-earlier.pt"
#: The SA-CADRL(rh) weights shipped until q_n = -0.05 (trained at -0.25), with which the
#: heading chatter below was measured; the network shipped since turns sharply less often
#: with the turning cost off as well.
EARLIER_RIGHT = Path(__file__).parent / "data" / "sa-cadrl-right-earlier.pt"


def _obs(cfg, psi, speed, dg=5.0, vp=1.2):
    js = np.zeros((1, cfg.obs_dim))
    js[0, [DG, VPREF, PSI, R]] = dg, vp, psi, 0.3
    js[0, [VX, VY]] = speed * math.cos(psi), speed * math.sin(psi)
    js[0, 6 + 7] = 0.0  # virtual neighbours only
    js[0, 6:8] = [-10.0, 0.0]
    return js


def test_turning_cost_is_seconds_of_travel_per_radian_of_turn():
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    policy = agents.load_policy("sa-cadrl-right", cfg, untrained=True)
    policy.turn_cost = 1.5
    policy.speed_cost = 0.0
    js = _obs(cfg, psi=0.4, speed=1.0)
    cost = policy.turning_cost(js)[0]
    ua = policy.unit_actions
    heading = np.arctan2(ua[:, 1], ua[:, 0])
    rate = -math.log(GAMMA_PER_METRE) * 1.2 * GAMMA_PER_METRE**5.0
    moving = np.hypot(ua[:, 0], ua[:, 1]) > 0
    beyond = np.maximum(np.abs(heading[moving] - 0.4) - math.pi / 12, 0.0)
    assert np.allclose(cost[moving], 1.5 * rate * beyond)
    assert (cost[moving] == 0).sum() >= 2  # the grid's neighbours of the heading are free
    assert cost[~moving].tolist() == [0.0]  # stopping turns nothing
    # An agent at rest pays nothing whichever way it sets off.
    assert not policy.turning_cost(_obs(cfg, psi=0.4, speed=0.0)).any()
    # The scores are the lookahead's values less the cost, in numpy and in torch.
    q = policy.action_values(js)
    assert np.allclose(q, policy.lookahead_values(js) - cost)
    qt = policy.action_values(torch.as_tensor(js, dtype=torch.float32))
    assert np.allclose(qt.detach().numpy(), q, atol=1e-5)


def test_speed_change_cost_is_seconds_of_travel_per_v_pref_of_change():
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    policy = agents.load_policy("sa-cadrl-none", cfg, untrained=True)
    policy.speed_cost = 2.0
    rate = -math.log(GAMMA_PER_METRE) * 1.2 * GAMMA_PER_METRE**5.0
    speed = np.hypot(*policy.unit_actions.T)
    for now, js in ((1.0, _obs(cfg, psi=0.3, speed=1.2)), (0.0, _obs(cfg, psi=0.3, speed=0.0))):
        cost = policy.speed_change_cost(js)[0]
        assert np.allclose(cost, 2.0 * rate * np.maximum(np.abs(speed - now) - 0.2, 0.0))
        # One step of the speed grid is free; stopping and setting off pay 0.8 v_pref.
        assert np.all(cost[np.abs(speed - now) < 0.2 + 1e-6] == 0.0)
        assert np.isclose(cost.max(), 2.0 * rate * 0.8)
    # The scores are the lookahead's values less both costs, in numpy and in torch (for
    # the agent in motion: at rest, with the neighbour at rest too, standing is
    # rescored, test_standing.py).
    js = _obs(cfg, psi=0.3, speed=1.2)
    cost = policy.speed_change_cost(js)[0]
    q = policy.action_values(js)
    assert np.allclose(q, policy.lookahead_values(js) - policy.turning_cost(js) - cost)
    qt = policy.action_values(torch.as_tensor(js, dtype=torch.float32))
    assert np.allclose(qt.detach().numpy(), q, atol=1e-5)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), "1", 1e3])
def test_bad_speed_change_cost_is_rejected(bad):
    from agents.value_policy import CADRLPolicy

    with pytest.raises(ValueError, match="speed_cost"):
        CADRLPolicy(config=CrowdNavConfig(), speed_cost=bad)


def _speed_jumps(traj, v_pref):
    """Steps whose speed changes by more than half the preferred speed."""
    v = traj.velocity
    speed = np.hypot(v[..., 0], v[..., 1]) / v_pref
    ok = traj.active[1:] & traj.active[:-1]
    return int(((np.abs(np.diff(speed, axis=0)) > 0.5) & ok).sum())


def test_speed_change_cost_stops_stop_and_go_in_self_play():
    from crowdnav_gym import metrics

    # A 2-agent circle case of the gate set where, with neither the cost nor the
    # velocity window, and a fixed 2 s horizon for both agents, one agent stopped and set
    # off on alternate steps for seconds (with the lookahead distance, the cycle does not
    # start here).
    cfg = CrowdNavConfig(num_agents=2, num_slots=3)
    case = scenarios.test_set(100, 2, 2019, cfg, interacting=True, symmetric_fraction=0.3)[178]
    runs = {}
    for window, cost in ((1, 0.0), (1, 1.0), (2, 0.0)):
        config = cfg.replace(velocity_window=window)
        # The network the case was found with (test_shipped_policies.EARLIER_NONE).
        policy = agents.load_policy("sa-cadrl-none", config, weights=EARLIER_NONE)
        policy.lookahead = replace(policy.lookahead, horizon=2.0, horizon_distance=None)
        policy.speed_cost = cost
        traj = simulate(case, policy, config, np.random.default_rng(0)).trajectory
        assert traj.reached.all()
        runs[window, cost] = (_speed_jumps(traj, case.v_pref), metrics.extra_time(traj))
    # Either breaks the cycle: the cost makes stopping and setting off pay, the window
    # shows the other agent's cycle as its mean.
    assert runs[1, 0.0][0] > 40 and runs[1, 1.0][0] <= 5 and runs[2, 0.0][0] <= 10
    assert max(runs[1, 1.0][1], runs[2, 0.0][1]) < runs[1, 0.0][1] - 1.0


def test_turning_cost_zero_leaves_the_lookahead_values():
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    policy = agents.load_policy("cadrl", cfg, untrained=True)
    policy.turn_cost = 0.0
    policy.speed_cost = 0.0
    js = _obs(cfg, psi=-0.7, speed=0.8)
    assert np.array_equal(policy.action_values(js), policy.lookahead_values(js))


@pytest.mark.parametrize("bad", [-0.1, float("nan"), "1", 1e3])
def test_bad_turning_cost_is_rejected(bad):
    from agents.value_policy import SACADRLPolicy

    with pytest.raises(ValueError, match="turn_cost"):
        SACADRLPolicy(config=CrowdNavConfig(), turn_cost=bad)


def _sharp_turns(policy, cases, cfg):
    """Share of moving steps whose heading turns by more than 45 degrees."""
    sharp = total = 0
    for i, case in enumerate(cases):
        tr = simulate(case, policy, cfg, np.random.default_rng(i)).trajectory
        v = tr.velocity
        ang = np.arctan2(v[..., 1], v[..., 0])
        moving = np.hypot(v[..., 0], v[..., 1]) > 0.05
        ok = moving[1:] & moving[:-1] & tr.active[1:] & tr.active[:-1]
        turn = np.abs((ang[1:] - ang[:-1] + np.pi) % (2 * np.pi) - np.pi)[ok]
        sharp += int((turn > np.pi / 4).sum())
        total += turn.size
    return sharp / total


@pytest.mark.slow
def test_turning_cost_stops_heading_chatter_in_self_play():
    # Chatter arises where each agent predicts the other at its last velocity; the
    # velocity window and the speed-change cost damp it too, so both are off here to
    # show the turning cost's own part (with them on, sharp turns are rare either way).
    cfg = CrowdNavConfig(num_agents=2, num_slots=3, velocity_window=1)
    cases = scenarios.test_set(6, 2, seed=2019, config=cfg, symmetric_fraction=1.0)
    for weights, ratio in ((EARLIER_RIGHT, 0.5), (None, 0.8)):
        smooth = agents.load_policy("sa-cadrl-right", cfg, weights=weights)
        free = agents.load_policy("sa-cadrl-right", cfg, weights=weights)
        smooth.speed_cost = free.speed_cost = free.turn_cost = 0.0
        assert _sharp_turns(smooth, cases, cfg) < ratio * _sharp_turns(free, cases, cfg)
