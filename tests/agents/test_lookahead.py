import math

import numpy as np
import pytest
import torch

from agents.lookahead import Lookahead
from crowdnav_gym import CrowdNavEnv, scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.scenarios import Case

STRAIGHT = 40


def three_agent_case():
    # Well separated neighbours, so the nearest-first order cannot change in a step.
    return Case(
        start=np.array([[0.0, 0.0], [3.0, 3.0], [-5.0, -2.5]]),
        goal=np.array([[10.0, 1.0], [3.0, -10.0], [-5.0, 10.0]]),
        radius=np.array([0.3, 0.4, 0.25]),
        v_pref=np.array([1.2, 0.8, 0.5]),
    )


@pytest.mark.parametrize("action", [0, 17, STRAIGHT, 45])
def test_predicted_next_state_equals_the_envs_next_observation(action):
    # The non-cooperative crowd moves at constant velocity once it has started.
    cfg = CrowdNavConfig(num_agents=3, crowd="noncooperative", num_slots=3)
    env = CrowdNavEnv(config=cfg, case=three_agent_case())
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(STRAIGHT)
    la = Lookahead(cfg)
    nxt, reward, discount, terminal = la.step(obs[None].astype(np.float64))
    obs2, r, *_ = env.step(action)
    assert np.allclose(nxt[0, action], obs2, atol=1e-5)
    assert reward[0, action] == pytest.approx(r, abs=1e-9)
    assert not terminal[0, action]
    assert discount[0, action] == pytest.approx(la.gamma ** (0.1 * 1.2))


def test_norm_reward_and_collision_are_predicted_as_the_env_scores_them():
    cfg = CrowdNavConfig(
        num_agents=2, crowd="noncooperative", norm="right", norm_penalty=-0.05, num_slots=1
    )
    env = CrowdNavEnv(config=cfg, case=scenarios.passing(distance=10.03, offset=-0.5))
    obs, _ = env.reset(seed=0)
    la = Lookahead(cfg)
    seen_norm = False
    for _ in range(60):
        _, reward, _, terminal = la.step(obs[None].astype(np.float64))
        obs, r, term, trunc, info = env.step(STRAIGHT)
        if env.unwrapped.world.steps > 1:  # from step 2 on the crowd's velocity is known
            assert reward[0, STRAIGHT] == pytest.approx(r, abs=1e-6)
            assert bool(terminal[0, STRAIGHT]) == term
        seen_norm |= info["reward_norm"] < 0
        if term or trunc:
            break
    assert seen_norm and info["event"] == "collision"


def test_virtual_agents_stay_virtual_and_torch_matches_numpy():
    cfg = CrowdNavConfig(num_agents=2, crowd="noncooperative", num_slots=3, norm="left")
    env = CrowdNavEnv(config=cfg, case=scenarios.crossing())
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(STRAIGHT)
    la = Lookahead(cfg)
    nxt_np, r_np, d_np, t_np = la.step(obs[None].astype(np.float64))
    nxt_t, r_t, d_t, t_t = la.step(torch.as_tensor(obs[None], dtype=torch.float64))
    blocks = nxt_np[0].reshape(46, -1)[:, 6:].reshape(46, 3, 8)
    assert np.all(blocks[:, 0, 7] == 1) and np.all(blocks[:, 1:, 7] == 0)
    assert np.allclose(blocks[:, 1], blocks[:, 0] * [1, 1, 1, 1, 1, 1, 1, 0])
    assert np.allclose(nxt_t.numpy(), nxt_np) and np.allclose(r_t.numpy(), r_np)
    assert np.allclose(d_t.numpy(), d_np) and np.array_equal(t_t.numpy(), t_np)


def test_reaching_the_goal_is_terminal_with_the_goal_reward():
    cfg = CrowdNavConfig(num_agents=1, crowd="static", num_slots=1)
    env = CrowdNavEnv(config=cfg, case=Case([[0.0, 0]], [[0.15, 0]], [0.3], [1.0]))
    obs, _ = env.reset(seed=0)
    _, reward, _, terminal = Lookahead(cfg).step(obs[None].astype(np.float64))
    assert terminal[0, STRAIGHT] and reward[0, STRAIGHT] == pytest.approx(1.0)
    assert not terminal[0, 45] and reward[0, 45] == 0.0  # standing still


def test_one_batched_call_for_many_agents_and_actions():
    cfg = CrowdNavConfig(num_agents=10, crowd="noncooperative")
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=1)
    from crowdnav_gym.joint_state import world_joint_states

    js = world_joint_states(env.unwrapped.world, np.arange(10))
    nxt, reward, discount, terminal = Lookahead(cfg).step(js)
    assert nxt.shape == (10, 46, cfg.obs_dim) and reward.shape == (10, 46)
    for i in (0, 7):
        one = Lookahead(cfg).step(js[i : i + 1])[0]
        assert np.array_equal(one[0], nxt[i])


def test_over_a_long_horizon_later_contact_and_sooner_arrival_are_worth_more():
    # The neighbour's last velocity, not its mean over two steps from rest.
    cfg = CrowdNavConfig(num_agents=2, crowd="noncooperative", num_slots=1, velocity_window=1)
    # A neighbour 3 m ahead walks straight at the agent: every forward action collides
    # within 2 s, the slower the later.
    env = CrowdNavEnv(config=cfg, case=scenarios.passing(distance=3.0))
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(45)  # stand still one step; the neighbour starts walking
    la = Lookahead(cfg, horizon=2.0)
    _, reward, _, terminal = la.step(obs[None].astype(np.float64))
    straight = [4, 13, 22, 31, 40]  # heading index 4 at the five speeds, slow to fast
    assert terminal[0, straight].all()
    r = reward[0, straight]
    assert np.all(r < 0) and np.all(np.diff(r) < 0)  # faster: earlier contact, worse
    assert r[-1] > cfg.reward_collision and r[0] < 0.0
    goal = CrowdNavEnv(
        config=cfg.replace(crowd="static"),
        case=Case([[0.0, 0], [5, 5]], [[1.0, 0], [5, 9]], [0.3, 0.3], [1.0, 1.0]),
    )
    obs, _ = goal.reset(seed=0)
    _, reward, _, terminal = la.step(obs[None].astype(np.float64))
    assert terminal[0, 40] and terminal[0, 31]
    assert reward[0, 40] > reward[0, 31] > 0.9  # arriving sooner is worth more


def test_over_a_long_horizon_arrival_is_timed_at_the_goal_tolerance_so_straight_wins():
    # 0.35 m from the goal, full-speed headings 15 degrees either side pass within the
    # tolerance too, and their nearest points come sooner; the straight step enters the
    # tolerance soonest, at d_g - tolerance.
    cfg = CrowdNavConfig(num_agents=1, num_slots=1)
    env = CrowdNavEnv(config=cfg, case=Case([[0.0, 0.0]], [[0.35, 0.0]], [0.3], [1.0]))
    obs, _ = env.reset(seed=0)
    js = obs[None].astype(np.float64)
    for la in (Lookahead(cfg, horizon=2.0), Lookahead(cfg, horizon=2.0, free_run_clearance=None)):
        _, reward, _, terminal = la.step(js)
        assert terminal[0, [39, 40, 41]].all()  # full speed at -15, 0 and +15 degrees
        assert reward[0].argmax() == 40
        assert np.isclose(reward[0, 40], la.gamma ** (0.35 - cfg.goal_tolerance))
        tr = la.step(torch.as_tensor(js))[1]
        assert np.allclose(tr.numpy(), reward)


def test_over_a_long_horizon_a_near_miss_pays_only_for_the_time_spent_close():
    cfg = CrowdNavConfig(num_agents=2, crowd="static", num_slots=1)
    la = Lookahead(cfg, horizon=2.0)
    # A standing neighbour 1 m ahead and 0.7 m to the side (surface gap 0.1 m at the
    # closest point): driving straight at 1 m/s passes it within the comfort distance
    # for a fraction of the 2 s horizon.
    case = Case([[0.0, 0.0], [1.0, 0.7]], [[10.0, 0.0], [1.0, 9.0]], [0.3, 0.3], [1.0, 1.0])
    env = CrowdNavEnv(config=cfg, case=case)
    obs, _ = env.reset(seed=0)
    _, reward, _, terminal = la.step(obs[None].astype(np.float64))
    straight = 40  # full speed, straight at the goal
    assert not terminal[0, straight]
    # Centre distance < 0.8 m (radii 0.6 + comfort 0.2) while |x - 1| < sqrt(0.8^2 - 0.7^2).
    close = 2.0 * np.sqrt(0.8**2 - 0.7**2)
    gap = 0.1
    expected = (-0.1 - gap / 2.0) * close / cfg.penalty_interval
    assert reward[0, straight] == pytest.approx(expected, rel=1e-6)
    # Charged for the whole 2 s the same near miss would cost more than a collision.
    assert reward[0, straight] > cfg.reward_collision > (-0.1 - gap / 2.0) * 2.0 / 0.5


def _arrival_step(neighbour_at, backend=np.asarray):
    """The lookahead's reward (and terminal flag) of driving straight at full speed for
    an agent 1.5 m from its goal at 1 m/s, with a standing neighbour of radius 0.3 at
    ``neighbour_at``: the step enters the 0.1 m goal tolerance after 1.4 s."""
    cfg = CrowdNavConfig(num_agents=2, crowd="static", num_slots=1)
    la = Lookahead(cfg, horizon=2.0)
    case = Case(
        [[0.0, 0.0], neighbour_at], [[1.5, 0.0], [neighbour_at[0], 9.0]], [0.3, 0.3], [1.0, 1.0]
    )
    env = CrowdNavEnv(config=cfg, case=case)
    obs, _ = env.reset(seed=0)
    _, reward, _, terminal = la.step(backend(obs[None].astype(np.float64)))
    return float(reward[0, 40]), bool(terminal[0, 40]), cfg, la


@pytest.mark.parametrize("backend", [np.asarray, torch.as_tensor])
def test_over_a_long_horizon_a_close_pass_on_the_way_to_the_goal_still_pays(backend):
    # The neighbour stands 0.7 m beside the run at x = 0.7 (surface gap 0.1 m), passed
    # before the agent arrives: the env would charge each step within the comfort
    # distance before paying +1 on arrival; the goal's reward does not waive that.
    reward, terminal, cfg, la = _arrival_step([0.7, 0.7], backend)
    assert terminal
    arrival = la.gamma ** (1.5 - cfg.goal_tolerance)
    close = 2.0 * np.sqrt(0.8**2 - 0.7**2)  # time within the comfort distance (s)
    penalty = (-0.1 - 0.1 / 2.0) * close / cfg.penalty_interval
    assert reward == pytest.approx(arrival + penalty, rel=1e-6)
    clear, _, _, _ = _arrival_step([0.7, 3.0], backend)
    assert clear == pytest.approx(arrival, rel=1e-9)


@pytest.mark.parametrize("backend", [np.asarray, torch.as_tensor])
def test_over_a_long_horizon_what_lies_beyond_the_goal_does_not_count(backend):
    # A neighbour standing on the run 0.3 m past the goal: holding the velocity for the
    # whole 2 s would run into it, but the agent leaves the scene on entering the goal
    # tolerance at 1.4 s, 0.3 m short of contact and beyond the comfort distance of it.
    reward, terminal, cfg, la = _arrival_step([2.3, 0.0], backend)
    assert terminal
    assert reward == pytest.approx(la.gamma ** (1.5 - cfg.goal_tolerance), rel=1e-9)


def wrong_side_pass(norm_interval=None, backend=np.asarray):
    """An oncoming neighbour 1.5 m to the right, in the right-handed passing set for
    about 1.5 s of a 2 s horizon and out of it, behind, at the end. Returns the norm
    part of the lookahead's reward for driving straight at the goal, and what the env
    charges for driving straight for those 2 s."""
    case = Case([[0.0, 0.0], [4.9, -1.5]], [[30.0, 0.0], [-30.0, -1.5]], [0.3, 0.3], [1.0, 1.0])
    norms, charged = {}, 0.0
    for norm in ("right", "none"):
        cfg = CrowdNavConfig(num_agents=2, crowd="noncooperative", num_slots=1, norm=norm)
        env = CrowdNavEnv(config=cfg, case=case)
        obs, _ = env.reset(seed=0)
        for _ in range(2):  # from step 2 on the neighbour's velocity is observed
            obs, *_ = env.step(STRAIGHT)
        la = Lookahead(cfg, horizon=2.0, norm_interval=norm_interval)
        reward = la.step(backend(obs[None].astype(np.float64)))[1]
        norms[norm] = float(reward[0, STRAIGHT])
        for _ in range(20):
            obs, _, term, trunc, info = env.step(STRAIGHT)
            charged += info["reward_norm"]  # nothing under norm "none"
            assert not (term or trunc)
    return norms["right"] - norms["none"], charged


def test_over_a_long_horizon_a_pass_on_the_wrong_side_pays_for_its_time_in_the_set():
    predicted, charged = wrong_side_pass(norm_interval=0.5)
    q_n = CrowdNavConfig().norm_penalty
    # In the set for 1.5 s: the env charges q_n per 0.5 s; the lookahead's samples at
    # 0.5, 1.0 and 1.5 s fall in it, the one at 2 s (neighbour behind) does not. Judged
    # at the end of the horizon only, this pass would cost nothing.
    assert charged == pytest.approx(3 * q_n)
    assert predicted == pytest.approx(3 * q_n)
    # Sampled every env step (the default), the lookahead charges what the env charges.
    assert wrong_side_pass()[0] == pytest.approx(charged)
    assert wrong_side_pass(backend=torch.as_tensor)[0] == pytest.approx(charged)


@pytest.mark.parametrize("distance", [None, 2.0])
def test_r_norm_of_chosen_state_action_pairs_equals_the_grid_and_the_step(distance):
    cfg = CrowdNavConfig(num_agents=6, crowd="noncooperative", norm="right", area_size=5.0)
    la = Lookahead(cfg, horizon=2.0 if distance is None else 4.0, horizon_distance=distance)
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=1)
    from crowdnav_gym.joint_state import world_joint_states

    for _ in range(10):
        env.step(STRAIGHT)
    js = world_joint_states(env.unwrapped.world, np.arange(6), cfg)
    grid = la.norm_penalty(js)
    assert (grid < 0).any()
    rows, acts = np.nonzero(np.ones(grid.shape, dtype=bool))
    assert np.array_equal(la.norm_penalty(js, rows, acts), grid[rows, acts])
    with_norm, without = la.step(js)[1], la.step(js, norm=False)[1]
    assert np.array_equal(with_norm, without + grid)


@pytest.mark.parametrize("bad", [0.0, -0.5, 11.0, float("nan"), "0.1", True])
def test_a_bad_norm_interval_is_refused(bad):
    with pytest.raises(ValueError, match="norm_interval"):
        Lookahead(CrowdNavConfig(), horizon=2.0, norm_interval=bad)


@pytest.mark.parametrize("norm", ["none", "left", "right"])
@pytest.mark.parametrize("horizon", [0.1, 2.0, "2 m"])
def test_fast_numpy_path_matches_the_generic_torch_path_on_crowded_scenes(norm, horizon):
    # Dense random scenes, so that near misses, predicted collisions, arrivals and norm
    # penalties all occur among the candidate actions; "2 m": each agent's own horizon.
    from crowdnav_gym.joint_state import VPREF, world_joint_states

    cfg = CrowdNavConfig(num_agents=6, crowd="noncooperative", num_slots=3, norm=norm)
    if horizon == "2 m":
        la = Lookahead(cfg, horizon=4.0, horizon_distance=2.0)
    else:
        la = Lookahead(cfg, horizon=horizon)
    seen = {"close": False, "collided": False, "reached": False, "norm": False}
    for seed in range(6):
        env = CrowdNavEnv(config=cfg.replace(area_size=4.0, min_travel=1.0))
        env.reset(seed=seed)
        for _ in range(40):
            js = world_joint_states(env.unwrapped.world, np.arange(6), cfg)
            nxt, rew, disc, term = la.step(js)
            nxt_t, rew_t, disc_t, term_t = la.step(torch.as_tensor(js))
            assert np.allclose(nxt, nxt_t.numpy(), atol=1e-9)
            # Absolute, not relative: a norm penalty scaled in float32 is off by 1e-8.
            assert np.allclose(rew, rew_t.numpy(), rtol=0.0, atol=1e-12)
            assert np.allclose(disc, disc_t.numpy()) and np.array_equal(term, term_t.numpy())
            seen["close"] |= bool(((rew < 0) & ~term).any())
            seen["collided"] |= bool(((rew < 0) & term).any())
            seen["reached"] |= bool(((rew > 0) & term).any())
            # Proximity alone costs at most 0.2 per penalty interval, less than q_n.
            norm_cost = cfg.norm_penalty * la.horizons(js[:, VPREF, None]) / cfg.penalty_interval
            seen["norm"] |= bool(((rew <= norm_cost + 1e-12) & ~term).any())
            _, _, done, trunc, _ = env.step(STRAIGHT)
            if done or trunc:
                break
    assert seen["close"] and seen["collided"] and seen["reached"]
    assert seen["norm"] == (norm != "none")


def test_each_agent_looks_ahead_for_the_time_its_distance_takes_in_whole_steps():
    from crowdnav_gym.joint_state import VPREF

    la = Lookahead(CrowdNavConfig(), horizon=4.0, horizon_distance=2.0)
    vp = np.array([[0.3], [0.5], [0.8], [1.0], [1.3], [1.8], [30.0]])
    assert np.allclose(la.horizons(vp)[:, 0], [4.0, 4.0, 2.5, 2.0, 1.5, 1.1, 0.1])
    assert torch.allclose(la.horizons(torch.as_tensor(vp)), torch.as_tensor(la.horizons(vp)))
    # A fixed horizon without a distance; a floor for fast agents.
    assert Lookahead(CrowdNavConfig(), horizon=2.0).horizons(vp) == 2.0
    floor = Lookahead(CrowdNavConfig(), horizon=4.0, horizon_distance=2.0, shortest_horizon=1.5)
    assert np.allclose(floor.horizons(vp)[:, 0], [4.0, 4.0, 2.5, 2.0, 1.5, 1.5, 1.5])
    # Whole steps: at most the longest (rounded down), at least the shortest (rounded up);
    # the longest wins where they cross.
    odd = Lookahead(CrowdNavConfig(), horizon=3.05, horizon_distance=2.0, shortest_horizon=1.41)
    assert np.allclose(odd.horizons(vp)[:, 0], [3.0, 3.0, 2.5, 2.0, 1.5, 1.5, 1.5])
    crossed = Lookahead(CrowdNavConfig(), horizon=1.0, horizon_distance=2.0, shortest_horizon=1.5)
    assert np.allclose(crossed.horizons(vp)[:, 0], 1.0)
    js = np.zeros((1, CrowdNavConfig().obs_dim))
    js[0, VPREF] = 0.8
    assert np.allclose(la.step(js)[2], la.gamma**2.0)  # gamma^(2.5 s * 0.8 m/s)


@pytest.mark.parametrize("bad", [0.0, -1.0, 101.0, float("nan"), "2", True])
def test_a_bad_horizon_distance_is_refused(bad):
    with pytest.raises(ValueError, match="horizon_distance"):
        Lookahead(CrowdNavConfig(), horizon=4.0, horizon_distance=bad)
    with pytest.raises(ValueError, match="shortest_horizon"):
        Lookahead(CrowdNavConfig(), horizon=4.0, horizon_distance=2.0, shortest_horizon=bad)
    with pytest.raises(ValueError, match="shortest_horizon"):
        Lookahead(CrowdNavConfig(), horizon=4.0, horizon_distance=2.0, shortest_horizon=11.0)


@pytest.mark.parametrize("norm", ["none", "right"])
def test_per_agent_horizons_score_each_agent_as_its_own_fixed_horizon(norm):
    # A crowded scene of agents of many speeds: every agent's scores, rewards, discounts,
    # next states and R_norm equal those of a lookahead with that agent's horizon for all.
    from crowdnav_gym.joint_state import VPREF, world_joint_states

    cfg = CrowdNavConfig(num_agents=8, crowd="noncooperative", num_slots=3, norm=norm)
    la = Lookahead(cfg, horizon=4.0, horizon_distance=2.0)

    def value(x):
        return -0.05 * x[..., 0] - 1.0 / (x[..., 6 + 5] + 0.1)

    env = CrowdNavEnv(config=cfg.replace(area_size=5.0, min_travel=1.0))
    env.reset(seed=3)
    for _ in range(10):
        env.step(STRAIGHT)
    js = world_joint_states(env.unwrapped.world, np.arange(8), cfg)
    h = la.horizons(js[:, VPREF, None])[:, 0]
    assert len(np.unique(h)) >= 4
    got, q = la.step(js), la.action_values(value, js)
    for hv in np.unique(h):
        rows = h == hv
        fixed = Lookahead(cfg, horizon=float(hv))
        want = fixed.step(js[rows])
        for a, b in zip(got, want, strict=True):
            assert np.allclose(a[rows], b, rtol=0.0, atol=1e-12)
        assert np.allclose(q[rows], fixed.action_values(value, js[rows]), rtol=0.0, atol=1e-12)


def test_a_custom_action_set_scores_as_the_same_actions_of_the_env_set():
    from crowdnav_gym.joint_state import world_joint_states

    cfg = CrowdNavConfig(num_agents=6, crowd="noncooperative", num_slots=3, norm="right")
    env = CrowdNavEnv(config=cfg.replace(area_size=4.0, min_travel=1.0))
    env.reset(seed=1)
    js = world_joint_states(env.unwrapped.world, np.arange(6), cfg)
    la = Lookahead(cfg, horizon=2.0)
    full = la.step(js)
    some = la.step(js, la.actions_np[::3].copy())
    for a, b in zip(full, some, strict=True):
        assert np.array_equal(a[:, ::3], b)


def test_terminal_actions_are_worth_their_reward_and_the_others_add_the_discounted_value():
    from agents.fast_inference import NumpyValueNet
    from agents.networks import SymmetricValueNet
    from crowdnav_gym.joint_state import world_joint_states

    torch.manual_seed(0)
    cfg = CrowdNavConfig(num_agents=6, crowd="noncooperative", num_slots=3)
    env = CrowdNavEnv(config=cfg.replace(area_size=4.0, min_travel=1.0))
    env.reset(seed=0)
    js = world_joint_states(env.unwrapped.world, np.arange(6), cfg)
    la = Lookahead(cfg, horizon=2.0, free_run_clearance=None)
    net = NumpyValueNet(SymmetricValueNet(3))
    nxt, reward, discount, terminal = la.step(js)
    assert terminal.any() and not terminal.all()
    q = la.action_values(net, js)
    assert np.array_equal(q[terminal], reward[terminal])
    want = reward + discount * net(nxt.astype(np.float32))
    assert np.allclose(q[~terminal], want[~terminal], atol=1e-6)


def _ego_with(neighbour=None, num_slots=3, dg=6.0, v_pref=0.5):
    """A joint state: the agent at rest, its goal dg ahead, and one real neighbour
    ``(px, py, vx, vy)`` of radius 0.3 (or none: virtual agents far behind)."""
    from crowdnav_gym.joint_state import BON, DA, EGO_DIM, OR, OTHER_DIM, OVX, OVY, PX, PY

    js = np.zeros(EGO_DIM + OTHER_DIM * num_slots)
    js[:EGO_DIM] = [dg, v_pref, 0.0, 0.0, 0.0, 0.3]
    block = np.zeros(OTHER_DIM)
    block[[PX, OR, DA]] = [-10.0, 0.3, 10.0]
    if neighbour is not None:
        block[[PX, PY, OVX, OVY]] = neighbour
        block[DA], block[BON] = np.hypot(*neighbour[:2]), 1.0
    js[EGO_DIM:] = np.tile(block, num_slots)
    return js


@pytest.mark.parametrize(
    ("neighbour", "free"),
    [
        (None, True),  # alone
        ((3.0, 0.0, 0.0, 0.0), False),  # standing on the straight run
        ((3.0, 1.2, 0.0, 0.0), True),  # 1.2 m beside it: a 0.6 m surface gap
        ((3.0, 1.0, 0.0, 0.0), False),  # 0.4 m gap
        ((3.0, -4.0, 0.0, 1.0), False),  # walks into the run while the agent is there
        ((3.0, -4.0, 0.0, 3.0), True),  # has crossed it before the agent comes by
        ((-2.0, 0.0, 0.3, 0.0), True),  # follows behind, slower than the agent's 0.5 m/s
        ((-2.0, 0.0, 0.8, 0.0), False),  # ... faster, catching it up before its goal
    ],
)
def test_a_straight_run_that_meets_nobody_is_worth_what_it_is_worth(neighbour, free):
    cfg = CrowdNavConfig()
    la = Lookahead(cfg, horizon=2.0)
    js = _ego_with(neighbour)[None, None]  # (1, 1, D): as next states
    for backend in (np.asarray, torch.as_tensor):
        mask, values = la.free_run_values(backend(js))
        assert bool(mask[0, 0]) == free
        assert float(values[0, 0]) == pytest.approx(la.gamma ** (6.0 - cfg.goal_tolerance))


def test_free_runs_skip_the_network_and_torch_matches_numpy():
    from crowdnav_gym.joint_state import world_joint_states

    cfg = CrowdNavConfig(num_agents=4, crowd="noncooperative", num_slots=3, norm="right")
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=3)
    js = world_joint_states(env.unwrapped.world, np.arange(4), cfg)
    js = np.concatenate([js, _ego_with(None)[None]])  # and a lone agent
    la = Lookahead(cfg, horizon=2.0)
    asked = []

    def value_fn(x):
        asked.append(len(x))
        return np.full(x.shape[:-1], 0.5, dtype=np.float32)

    q = la.action_values(value_fn, js)
    nxt, reward, discount, terminal = la.step(js)
    mask, values = la.free_run_values(nxt)
    assert mask[-1].all() and mask.any() and not mask.all()  # some agents meet others
    assert asked == [int((~mask & ~terminal).sum())]
    want = reward + ~terminal * discount * np.where(mask, values, 0.5)
    assert np.allclose(q, want, rtol=0.0, atol=1e-12)
    q_t = la.action_values(
        lambda x: torch.full(x.shape[:-1], 0.5, dtype=x.dtype), torch.as_tensor(js)
    )
    assert np.allclose(q, q_t.numpy(), rtol=0.0, atol=1e-9)
    off = Lookahead(cfg, horizon=2.0, free_run_clearance=None)
    assert np.allclose(off.action_values(value_fn, js), reward + ~terminal * discount * 0.5)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), "1", True])
def test_a_bad_free_run_clearance_is_refused(bad):
    with pytest.raises(ValueError, match="free_run_clearance"):
        Lookahead(CrowdNavConfig(), horizon=2.0, free_run_clearance=bad)


@pytest.mark.parametrize("backend", [np.asarray, torch.as_tensor])
def test_under_a_norm_a_free_run_meets_no_penalty_set_on_the_way(backend):
    # Clear of contact and comfort, each neighbour below leaves the run free without a
    # norm; under one, a run on which R_norm would fire on the way is not free.
    from crowdnav_gym.joint_state import EGO_DIM, PHI

    def state(neighbour, phi):
        js = _ego_with(neighbour)
        js[EGO_DIM + PHI :: 8] = phi
        return backend(js[None, None])

    head_on_right = state((4.0, -1.5, -0.5, 0.0), math.pi)  # passing set of the right norm
    head_on_left = state((4.0, 1.5, -0.5, 0.0), math.pi)
    standing_beside = state((3.0, 3.0, 0.0, 0.0), 0.0)  # within 4.5 m, in no set
    cases = {
        "none": (True, True, True),
        "right": (False, True, True),
        "left": (True, False, True),
    }
    for norm, want in cases.items():
        la = Lookahead(CrowdNavConfig(norm=norm), horizon=2.0)
        got = [
            bool(la.free_run_values(js)[0][0, 0])
            for js in (head_on_right, head_on_left, standing_beside)
        ]
        assert got == list(want), norm


@pytest.mark.parametrize("backend", [np.asarray, torch.as_tensor])
def test_under_a_norm_a_free_run_within_3_m_of_the_goal_needs_only_the_clearance(backend):
    # Eq. 6-8 apply only farther than 3 m from the goal, and the run only comes nearer:
    # 2.5 m from the goal, a neighbour walking head-on 1.6 m to the right of the run (a
    # 1 m gap) leaves it free under the right-handed norm too; 6 m from the goal the
    # run meets it in the passing set.
    from crowdnav_gym.joint_state import EGO_DIM, PHI

    def state(dg):
        js = _ego_with((1.5, -1.6, -0.5, 0.0), dg=dg)
        js[EGO_DIM + PHI :: 8] = math.pi
        return backend(js[None, None])

    la = Lookahead(CrowdNavConfig(norm="right"), horizon=2.0)
    assert bool(la.free_run_values(state(2.5))[0][0, 0])
    assert not bool(la.free_run_values(state(6.0))[0][0, 0])
    plain = Lookahead(CrowdNavConfig(), horizon=2.0)
    assert bool(plain.free_run_values(state(6.0))[0][0, 0])


def test_the_value_bound_is_what_the_straight_run_is_worth():
    cfg = CrowdNavConfig()
    la = Lookahead(cfg, horizon=2.0)
    js = np.stack([_ego_with(None, dg=dg) for dg in (0.05, 0.1, 3.0, 12.0)])
    want = la.gamma ** np.array([0.0, 0.0, 2.9, 11.9])
    assert np.allclose(la.value_bound(js), want, rtol=1e-12, atol=0.0)
    assert np.allclose(la.value_bound(torch.as_tensor(js)).numpy(), want, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_next_state_values_are_capped_at_the_bound(backend):
    from crowdnav_gym.joint_state import world_joint_states

    cfg = CrowdNavConfig(num_agents=4, crowd="noncooperative", num_slots=3)
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=3)
    js = world_joint_states(env.unwrapped.world, np.arange(4), cfg)
    capped = Lookahead(cfg, horizon=2.0, free_run_clearance=None)
    raw = Lookahead(cfg, horizon=2.0, free_run_clearance=None, bound_values=False)
    nxt, reward, discount, terminal = capped.step(js)
    bound = capped.value_bound(nxt)

    def constant(value):
        if backend == "numpy":
            return lambda x: np.full(x.shape[:-1], value, dtype=np.float32)
        return lambda x: torch.full(x.shape[:-1], value, dtype=x.dtype)

    x = js if backend == "numpy" else torch.as_tensor(js)

    def q(la, value):
        out = la.action_values(constant(value), x)
        return out if backend == "numpy" else out.numpy()

    # Above every bound (at most 1): each next state is worth its bound ...
    assert np.allclose(q(capped, 2.0), reward + ~terminal * discount * bound, atol=1e-9)
    assert np.allclose(q(raw, 2.0), reward + ~terminal * discount * 2.0, atol=1e-9)
    # ... and below it the estimate stands.
    low = float(bound.min()) / 2
    assert np.allclose(q(capped, low), q(raw, low), atol=1e-9)


def _scene_states(cfg, seeds=range(4), steps=60):
    """Joint states of every agent along dense random scenes, up to arrival and after:
    agents near their goals, neighbours gone (virtual), and neighbours in the sets."""
    from crowdnav_gym.joint_state import world_joint_states

    states = []
    for seed in seeds:
        env = CrowdNavEnv(config=cfg.replace(area_size=4.0, min_travel=1.0))
        env.reset(seed=seed)
        for _ in range(steps):
            states.append(world_joint_states(env.unwrapped.world, np.arange(cfg.num_agents), cfg))
            _, _, done, trunc, _ = env.step(STRAIGHT)
            if done or trunc:
                break
    return np.concatenate(states)


@pytest.mark.parametrize("norm", ["left", "right"])
@pytest.mark.parametrize("window", [None, 0.5])
def test_r_norm_is_settled_as_zero_only_where_no_action_can_meet_a_set(norm, window, monkeypatch):
    from agents import lookahead
    from crowdnav_gym.joint_state import BON, DG, EGO_DIM

    # The settling test is the numpy path's; the compiled one computes every row.
    monkeypatch.setattr(lookahead, "_norm_kernel", None)

    cfg = CrowdNavConfig(num_agents=4, crowd="noncooperative", num_slots=3, norm=norm)
    la = Lookahead(cfg, horizon=4.0, horizon_distance=2.0, norm_window=window)
    js = _scene_states(cfg)
    live = la.norm_possible(js)
    fast, step = la.norm_penalty(js), la.step(js)[1]
    # Without the test every state is computed in full: the same penalties, bit for bit.
    monkeypatch.setattr(Lookahead, "_may_leave_goal_margin", lambda self, dg, *_: dg == dg)
    full = la.norm_penalty(js)
    assert np.array_equal(fast, full) and np.array_equal(step, la.step(js)[1])
    assert (full[live] < 0).any() and not full[~live].any()
    # Both reasons occur: the agent within 3 m of its goal whoever is near, and nobody real.
    alone = (js[:, EGO_DIM + BON :: 8] <= 0.5).all(axis=1)
    assert (~live & alone).any() and (~live & ~alone & (js[:, DG] <= 3.0)).any()
    # Settled rows are a good share of these scenes, or the test would save nothing.
    assert (~live).mean() > 0.2


def test_r_norm_is_settled_by_the_farthest_any_action_takes_the_agent_from_its_goal(r_norm_path):
    # A walker coming head-on on the agent's right, 2 m ahead: in the right-handed
    # passing set while the agent is farther than 3 m from its goal.
    cfg = CrowdNavConfig(num_agents=2, norm="right", num_slots=1)
    la = Lookahead(cfg, horizon=2.0, norm_window=0.5)

    def state(dg, ovx=-1.0):
        # [d_g, v_pref, v_x, v_y, psi, r] + [p~x, p~y, v~x, v~y, r~, d~a, phi~, b~on]
        phi = math.pi if ovx < 0 else 0.0
        return np.array([[dg, 1.0, 0.0, 0.0, 0.0, 0.3, 2.0, -0.5, ovx, 0.0, 0.3,
                          math.hypot(2.0, 0.5), phi, 1.0]])  # fmt: skip

    for dg, possible in [(3.2, True), (3.0 + 1e-6, True), (3.0 - 1e-6, False), (2.0, False)]:
        assert bool(la.norm_possible(state(dg))[0]) is possible
        assert bool((la.norm_penalty(state(dg)) < 0).any()) is possible
    # Candidates that can head away from the goal (a fan of +-160 degrees, headings all
    # round) take the agent from 2.8 m past 3 m within the 0.5 s of samples: backing away
    # from a walker who heads for the agent's goal ahead of it on its right puts the
    # walker in the passing set, so nothing is settled; the default fan only nears the
    # goal.
    span = math.pi * (1 - 1 / 9)
    back = Lookahead(cfg.replace(action_heading_span=span), horizon=2.0, norm_window=0.5)
    assert back.norm_possible(state(2.8, 1.0))[0]
    assert (back.norm_penalty(state(2.8, 1.0)) < 0).any()
    assert not la.norm_possible(state(2.8, 1.0))[0]


def test_collisions_of_a_one_step_lookahead_count_contact_after_arrival_as_step_does():
    """Over one env step, arrival does not end the step's contact test (only a longer
    horizon's): a straight step that arrives and touches a neighbour is a collision."""
    from crowdnav_gym.joint_state import BON, DA, DG, EGO_DIM, OR, OTHER_DIM, PX, VPREF, R

    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    la = Lookahead(cfg)  # horizon: one env step
    js = np.zeros((1, EGO_DIM + OTHER_DIM))
    js[0, DG], js[0, VPREF], js[0, R] = cfg.goal_tolerance + 0.05, 1.0, 0.3
    nb = js[0, EGO_DIM:]
    nb[PX], nb[OR], nb[BON], nb[DA] = 0.67, 0.3, 1.0, 0.67
    _, reward, _, terminal = la.step(js)
    straight = int(np.argmin(np.hypot(*(la.actions_np - [1.0, 0.0]).T)))
    assert terminal[0, straight] and reward[0, straight] < 0
    assert la.collisions(js, 0.5)[0, straight]
