"""Known answers for the value policies' greedy and epsilon-greedy choice, worked out by
hand (choice mutation audit): which agents count as at rest for the rescoring of
standing, where exploration under a mask draws, and how many norm samples a window
charges."""

import math

import numpy as np
import pytest

from agents.lookahead import Lookahead
from agents.value_policy import SACADRLPolicy
from crowdnav_gym import CrowdNavEnv
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import DG, VX, VY
from crowdnav_gym.rewards import norm_charge
from crowdnav_gym.scenarios import Case
from tests.agents.test_lookahead import STRAIGHT
from tests.agents.test_step_kernel import numpy_only
from tests.test_known_answers_dynamics import _ConstantNet, _half_ring, _joint_state, _StillNet

STAND = 45


def _blocked_swap():
    """Agent 0 at rest heading for (6, 0), a standing agent 3 m ahead on its way."""
    return _joint_state([[0, 0], [3, 0]], [[6, 0], [3, 0.001]], [1.0, 0.5])


def test_an_agent_moving_sideways_is_not_at_rest_and_keeps_standings_score():
    """The agent moves across its goal direction only (vx 0, vy 0.5 m/s): standing
    changes the state (it stops), so it is scored as every action is, by the network's
    value of its next state. The network values an agent at rest at 1, above any way on,
    so the agent stops; were it taken as at rest, standing would be rescored by the best
    way on and the agent would set off."""
    cfg, js = _blocked_swap()
    js[0, VX], js[0, VY] = 0.0, 0.5
    policy = SACADRLPolicy(_StillNet(cfg.num_slots), cfg)
    assert not policy._at_rest_among_resting(js).any()
    expected = policy.lookahead_values(js) - policy.smoothness_cost(js)
    assert np.array_equal(policy.action_values(js), expected)
    assert expected[0].argmax() == STAND
    assert policy.act(js[0]) == STAND


def test_exploration_under_a_mask_draws_only_and_every_feasible_action():
    """With epsilon 1 and three feasible actions, every pick is one of the three, and
    each comes up about a third of the time."""
    cfg, js = _blocked_swap()
    policy = SACADRLPolicy(_StillNet(cfg.num_slots), cfg)
    feasible = [3, 17, STAND]
    mask = np.zeros(46, dtype=bool)
    mask[feasible] = True
    policy.rng = np.random.default_rng(3)
    policy.epsilon = 1.0
    picks = policy.act_batch(np.repeat(js, 600, axis=0), action_mask=mask)
    counts = np.bincount(picks, minlength=46)
    assert counts.sum() == counts[feasible].sum() == 600
    assert counts[feasible].min() > 150


def _wrong_side_pass():
    """An oncoming neighbour 1.5 m to the right, after two steps straight on (from then
    on its velocity is observed): driving straight on, the joint state enters the
    right-handed passing set 0.3 s later and stays for 1.5 s. The config, the joint
    state and the env."""
    case = Case([[0.0, 0.0], [4.9, -1.5]], [[30.0, 0.0], [-30.0, -1.5]], [0.3, 0.3], [1.0, 1.0])
    cfg = CrowdNavConfig(num_agents=2, crowd="noncooperative", num_slots=1, norm="right")
    env = CrowdNavEnv(config=cfg, case=case)
    obs, _ = env.reset(seed=0)
    for _ in range(2):
        obs, *_ = env.step(STRAIGHT)
    return cfg, obs[None].astype(np.float64), env


def _charged(env, steps):
    """What the env charges agent 0 for R_norm over ``steps`` more steps straight on."""
    charged = 0.0
    for _ in range(steps):
        _, _, term, trunc, info = env.step(STRAIGHT)
        charged += info["reward_norm"]
        assert not (term or trunc)
    return charged


@pytest.mark.parametrize("window, in_set", [(0.5, 3), (1.0, 8)])
def test_a_norm_window_charges_its_whole_steps_in_the_set_and_no_more(window, in_set, monkeypatch):
    """A window of 0.5 s holds five 0.1 s samples of the wrong-side pass, of which those
    at 0.3, 0.4 and 0.5 s are in the set: R_norm is the charge of 0.3 s in the set, what
    the env charges over the first five steps (1 s: ten samples, eight in the set)."""
    cfg, js, env = _wrong_side_pass()
    expected = norm_charge(cfg, in_set * cfg.dt)  # q_n -0.25 per 0.5 s: -0.05 a step
    assert expected == pytest.approx(-0.05 * in_set)
    la = Lookahead(cfg, horizon=2.0, norm_window=window)
    # The compiled R_norm and the numpy path alike.
    for penalty in numpy_only(monkeypatch, lambda: la.norm_penalty(js)[0, STRAIGHT]):
        assert penalty == pytest.approx(expected, rel=1e-9)
    assert _charged(env, round(window / cfg.dt)) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("horizon, in_set", [(0.3, 1), (0.7, 5)])
def test_a_fixed_horizon_is_sampled_every_env_step(horizon, in_set):
    """The wrong-side pass again, with one fixed horizon for every agent: 0.3 s
    (0.3 / 0.1 rounds down to 2 in floating point) is sampled at 0.1, 0.2 and 0.3 s,
    of which 0.3 s is in the set, 0.1 s of charge; 0.7 s at every tenth, five in the
    set. What the env charges over those steps."""
    cfg, js, env = _wrong_side_pass()
    expected = norm_charge(cfg, in_set * cfg.dt)
    la = Lookahead(cfg, horizon=horizon)
    assert la.norm_penalty(js)[0, STRAIGHT] == pytest.approx(expected, rel=1e-9)
    assert _charged(env, round(horizon / cfg.dt)) == pytest.approx(expected, rel=1e-9)


def test_the_network_estimate_is_capped_at_the_bound_without_free_runs():
    """With no free runs, every next state goes through the network; an estimate of 5,
    above any state's true value, is capped at the straight run's value
    gamma^(d_g - goal tolerance) of the next state: with nobody near and no arrival
    within the horizon, each action is worth its discount times that bound."""
    cfg, js = _joint_state([[0, 0], [0, 5]], [[6, 0], [0, 5.001]], [1.0, 0.5])
    la = Lookahead(cfg, horizon=1.0, free_run_clearance=None)
    nxt, reward, discount, terminal = la.step(js)
    assert not terminal.any() and not reward.any()
    q = la.action_values(lambda x: np.full(x.shape[:-1], 5.0, dtype=np.float32), js)
    bound = la.gamma ** (nxt[..., DG] - cfg.goal_tolerance)
    assert np.allclose(q, discount * bound, rtol=1e-12, atol=0)
    # Straight on at full speed: 1 m closer, discounted over 1 m, worth gamma^(6 - tol).
    assert q[0, STRAIGHT] == pytest.approx(la.gamma ** (6.0 - cfg.goal_tolerance), rel=1e-12)


def test_a_contact_predicted_within_half_a_second_only_rules_an_action_out():
    """A half ring of standing agents 1.2 m away (0.6 m gaps) and a 0.8 s lookahead with
    every state valued at -1: the best score is a step into the ring at 0.8 m/s, whose
    contact comes 0.75 s on, after the imminent-contact time (0.5 s): the greedy choice
    keeps it rather than the best of the ways that meet nobody."""
    angles = np.radians([-90, -60, -30, 0, 30, 60, 90])
    ring = [[1.2 * math.cos(a), 1.2 * math.sin(a)] for a in angles]
    goals = [[6.0, 0.0]] + [[x, y + 1e-3] for x, y in ring]
    cfg, js = _joint_state([[0.0, 0.0], *ring], goals, [1.0] + [0.5] * 7)
    js[0, VX] = 1.0
    policy = SACADRLPolicy(
        _ConstantNet(-1.0, cfg.num_slots), cfg, horizon=0.8, horizon_distance=None
    )
    q = policy.action_values(js)[0]
    best = int(q.argmax())
    hits = policy.lookahead.collisions
    assert q.max() < 0.0 and not hits(js, 0.5).any()
    assert hits(js, 0.8)[0, best] and not hits(js, 0.7)[0, best]
    assert (~hits(js, 0.8)[0]).any()
    assert np.hypot(*policy.unit_actions[best]) == pytest.approx(0.8)
    assert policy.act(js[0]) == best


def test_a_mask_that_rules_standing_out_keeps_it_out_where_everyone_is_at_rest(monkeypatch):
    """Agent 0 and the half ring all at rest, every state valued at -1: standing would be
    rescored as waiting for the best way on. A caller's mask that rules standing out
    must keep it out, on the compiled path and the numpy one; the greedy action is the
    best feasible one, here a way on (action 21)."""
    cfg, js = _half_ring()
    policy = SACADRLPolicy(_ConstantNet(-1.0, cfg.num_slots), cfg)
    mask = np.ones(len(policy.lookahead.actions_np), dtype=bool)
    mask[STAND] = False
    assert policy._at_rest_among_resting(js[:1]).all()
    compiled, numpy = numpy_only(monkeypatch, lambda: policy.act(js[0], action_mask=mask))
    assert compiled == numpy != STAND
    # Standing out of the way, the best of the rest by the scores as they are.
    free = np.where(mask, policy.action_values(js[0]), -np.inf)
    assert compiled == int(np.argmax(free))
