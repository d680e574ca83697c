import gymnasium as gym
import numpy as np
import pytest
import torch

import agents
from agents import value_policy
from agents.networks import CADRLValueNet, SymmetricValueNet
from agents.value_policy import CADRLPolicy, SACADRLPolicy
from agents.weights_io import save_network
from crowdnav_gym import CrowdNavEnv, scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import VX, world_joint_states


def test_unknown_policy_name_lists_the_allowed_ones():
    with pytest.raises(ValueError, match="unknown policy 'sa-cadrl'.*sa-cadrl-right"):
        agents.load_policy("sa-cadrl")


def test_missing_corrupt_and_mismatched_weight_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.pt"):
        agents.load_policy("sa-cadrl-right", weights=tmp_path / "nowhere.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a weight file at all")
    with pytest.raises(ValueError, match="corrupt.pt"):
        agents.load_policy("sa-cadrl-right", weights=bad)
    five = tmp_path / "five-slots.pt"
    save_network(SymmetricValueNet(num_slots=5), five, {})
    with pytest.raises(ValueError, match="5.*3|3.*5"):
        agents.load_policy("sa-cadrl-right", weights=five)
    cadrl = tmp_path / "cadrl.pt"
    save_network(CADRLValueNet(), cadrl, {})
    with pytest.raises(ValueError, match="SymmetricValueNet"):
        agents.load_policy("sa-cadrl-left", weights=cadrl)
    # Weights trained for one norm are not another norm's policy.
    right = tmp_path / "right.pt"
    save_network(SymmetricValueNet(num_slots=3), right, {"norm": "right"})
    with pytest.raises(ValueError, match="trained with norm 'right'.*load it as sa-cadrl-right"):
        agents.load_policy("sa-cadrl-left", weights=right)
    with pytest.raises(ValueError, match="trained with norm 'right'"):
        agents.load_policy("sa-cadrl-none", weights=right)
    none = tmp_path / "cadrl-none.pt"
    save_network(CADRLValueNet(), none, {"norm": "none"})
    assert agents.load_policy("cadrl", weights=none).config.norm == "none"
    shipped = {"cadrl": "none", "sa-cadrl-none": "none", "sa-cadrl-left": "left"}
    for name, norm in {**shipped, "sa-cadrl-right": "right"}.items():
        assert agents.load_policy(name).config.norm == norm  # their records agree


def test_loaded_policy_acts_like_the_saved_one(tmp_path):
    torch.manual_seed(0)
    net = SymmetricValueNet(num_slots=3)
    path = tmp_path / "w.pt"
    save_network(net, path, {"norm": "right"})
    a = SACADRLPolicy(net, CrowdNavConfig(norm="right"))
    b = agents.load_policy("sa-cadrl-right", weights=path)
    env = CrowdNavEnv(crowd="noncooperative")
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs] + [env.step(40)[0] for _ in range(5)])
    assert np.array_equal(a.act(batch), b.act(batch))
    assert np.allclose(a.action_values(batch), b.action_values(batch))


def _close_pass_batch() -> np.ndarray:
    """Joint states of a 2-agent swap seen from agent 0 as the agents close in, where the
    proximity and norm penalties decide the action values."""
    env = CrowdNavEnv(num_agents=2, scenario="swap", crowd="noncooperative")
    env.reset(seed=0)
    states = [env.step(40)[0] for _ in range(34)]  # they collide at the 36th step
    return np.stack(states[18::2])


def test_a_policy_scores_its_lookahead_with_the_reward_its_weight_file_records(tmp_path):
    torch.manual_seed(0)
    net = SymmetricValueNet(num_slots=3)
    trained = {"proximity_penalty": "literal", "penalty_interval": 0.2, "norm_penalty": -0.1}
    path = tmp_path / "w.pt"
    save_network(net, path, {"reward": {**CrowdNavConfig().reward(), **trained}})
    env_config = CrowdNavConfig()  # the env's own reward differs in all three fields
    loaded = agents.load_policy("sa-cadrl-right", env_config, weights=path)
    assert {k: getattr(loaded.config, k) for k in trained} == trained
    assert loaded.lookahead.config.penalty_interval == 0.2
    batch = _close_pass_batch()
    as_trained = SACADRLPolicy(net, CrowdNavConfig(norm="right", **trained))
    with_env_reward = SACADRLPolicy(net, env_config.replace(norm="right"))
    assert np.array_equal(loaded.action_values(batch), as_trained.action_values(batch))
    assert not np.allclose(loaded.action_values(batch), with_env_reward.action_values(batch))
    # A lookahead reward overrides the learnt one field by field.
    both = tmp_path / "both.pt"
    meta = {"reward": trained, "lookahead_reward": {"proximity_penalty": "monotone"}}
    save_network(net, both, meta)
    policy = agents.load_policy("sa-cadrl-right", env_config, weights=both)
    assert (policy.config.proximity_penalty, policy.config.penalty_interval) == ("monotone", 0.2)
    # A file that records no reward keeps the env config's.
    bare = tmp_path / "bare.pt"
    save_network(net, bare, {})
    bare_policy = agents.load_policy("sa-cadrl-right", env_config, weights=bare)
    assert bare_policy.config.reward() == env_config.reward()


@pytest.mark.parametrize(
    ("meta", "match"),
    [
        ({"reward": {"penalty_interval": -1.0}}, "training reward is invalid.*penalty_interval"),
        ({"reward": {"time_step": 0.1}}, "allowed fields: goal_tolerance"),
        ({"reward": "literal"}, "metadata 'reward'"),
        ({"lookahead_reward": [0.2]}, "metadata 'lookahead_reward'"),
    ],
)
def test_a_bad_recorded_reward_is_refused_by_name(tmp_path, meta, match):
    path = tmp_path / "w.pt"
    save_network(CADRLValueNet(), path, meta)
    with pytest.raises(ValueError, match=match):
        agents.load_policy("cadrl", weights=path)


@pytest.mark.parametrize("name", agents.POLICY_NAMES)
def test_every_policy_acts_on_one_or_many_observations_and_drives_a_crowd(name):
    policy = (
        agents.load_policy(name, untrained=True) if name != "orca" else (agents.load_policy(name))
    )
    env = CrowdNavEnv(crowd="noncooperative")
    obs, _ = env.reset(seed=3)
    a = policy.act(obs)
    assert isinstance(a, int) and env.action_space.contains(a)
    many = policy.act(np.stack([obs, obs, obs]))
    assert many.shape == (3,) and many.dtype == np.int64 and np.all(many == a)
    crowd_env = gym.make("CrowdNav-v0", crowd=policy, num_agents=3)
    obs, _ = crowd_env.reset(seed=0)
    for _ in range(20):
        obs, _, term, trunc, _ = crowd_env.step(policy.act(obs))
        if term or trunc:
            break
    # A batch of nobody (every agent of a scene arrived): no actions, no velocities.
    none = policy.act(np.empty((0, policy.config.obs_dim)))
    assert none.shape == (0,) and none.dtype == np.int64
    world = crowd_env.unwrapped.world
    assert policy.velocities(world, np.arange(0)).shape == (0, 2)


@pytest.mark.parametrize(
    ("obs", "match"),
    [
        (np.zeros(29), "shape"),
        (np.zeros((2, 31)), "shape"),
        ("abc", "numeric"),
        (np.full(30, np.nan), "NaN"),
    ],
)
def test_bad_observations_raise_clearly(obs, match):
    with pytest.raises(ValueError, match=match):
        agents.load_policy("sa-cadrl-none", untrained=True).act(obs)


def test_one_call_for_all_agents_equals_one_call_per_agent():
    cfg = CrowdNavConfig(num_agents=6, crowd="noncooperative")
    policy = agents.load_policy("sa-cadrl-right", cfg, untrained=True)
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=4)
    js = world_joint_states(env.unwrapped.world, np.arange(6))
    together = policy.act(js)
    assert [policy.act(j) for j in js] == together.tolist()


@pytest.mark.parametrize("first_round", [1, 8])
@pytest.mark.parametrize("norm", ["left", "right"])
def test_greedy_choice_computing_r_norm_for_few_actions_equals_the_full_argmax(
    norm, first_round, monkeypatch, r_norm_path
):
    # Dense scenes, where R_norm changes many rows' best action; with and without a
    # mask of feasible actions. With a first round of one action, most of those rows
    # take the second round (numpy path; the compiled one scores every action).
    if r_norm_path == "compiled" and first_round == 1:
        pytest.skip("the compiled path has no rounds")
    monkeypatch.setattr(value_policy, "FIRST_ROUND", first_round)
    cfg = CrowdNavConfig(num_agents=6, crowd="noncooperative", norm=norm, area_size=5.0)
    policy = agents.load_policy(f"sa-cadrl-{norm}", cfg)
    rng = np.random.default_rng(0)
    changed, mixed = 0, False
    for seed in range(4):
        env = CrowdNavEnv(config=cfg)
        env.reset(seed=seed)
        for _ in range(15):
            js = world_joint_states(env.unwrapped.world, np.arange(6), cfg)
            # Batches in which R_norm is settled as zero for some rows and not others.
            live = policy.lookahead.norm_possible(js)
            mixed |= bool(live.any() and not live.all())
            # The same choice, exact ties broken alike, as over every action's score
            # (imminent collisions ruled out first, as the greedy choice does).
            full, _ = policy._without_collisions(js, policy.action_values(js), None, True)
            chosen = policy.act_batch(js)
            assert np.array_equal(chosen, policy._break_ties(js, full))
            assert np.array_equal(full[np.arange(len(js)), chosen], full.max(axis=1))
            mask = rng.random(full.shape) < 0.7
            mask[:, 40] = True
            # Standing is rescored over the feasible actions alone (test_standing.py).
            scores = np.where(mask, policy._scores(js), -np.inf)
            scores, feasible = policy._without_collisions(js, scores, mask, True)
            masked = policy._score_standing(js, np.where(feasible, scores, -np.inf))
            assert np.array_equal(
                policy.act_batch(js, action_mask=mask), policy._break_ties(js, masked)
            )
            changed += int((full.argmax(axis=1) != policy._values_before_norm(js).argmax(1)).sum())
            _, _, done, trunc, _ = env.step(40)
            if done or trunc:
                break
    assert changed > 0 and mixed


class DistanceNet(torch.nn.Module):
    """Value = -0.1 / (distance to the neighbour + 0.1) - 0.005 * distance to goal: above
    a collision's reward near the neighbours below, so that no predicted collision is
    the best score and the choice is the minimax's alone."""

    num_slots = None

    def forward(self, x):
        return -0.1 / (x[..., 6 + 5] + 0.1) - 0.005 * x[..., 0]


class ConstantNet(torch.nn.Module):
    """Values every state at ``value``."""

    def __init__(self, value: float, num_slots: int | None = None):
        super().__init__()
        self.value, self.num_slots = value, num_slots

    def forward(self, x):
        return torch.full(x.shape[:-1], self.value, dtype=x.dtype)


@pytest.mark.parametrize("kind", ["sa-cadrl", "cadrl"])
def test_a_predicted_collision_is_not_chosen_over_a_way_that_avoids_it(kind):
    # Boxed in by three standing agents 0.05 m away, with every state valued at -1:
    # standing scores about -0.9, a step into a neighbour (within 0.5 s) its reward
    # alone, about -0.25.
    case = scenarios.Case(
        start=[[0.0, 0.0], [0.65, 0.0], [0.0, 0.65], [0.0, -0.65]],
        goal=[[6.0, 0.0], [0.65, 1e-3], [0.0, 0.651], [0.0, -0.651]],
        radius=[0.3] * 4,
        v_pref=[1.0, 0.5, 0.5, 0.5],
    )
    cfg = CrowdNavConfig(num_agents=4, crowd="static")
    obs, _ = CrowdNavEnv(config=cfg, case=case).reset(seed=0)
    if kind == "sa-cadrl":
        policy = SACADRLPolicy(ConstantNet(-1.0, cfg.num_slots), cfg)
    else:
        policy = CADRLPolicy(ConstantNet(-1.0), cfg)
    js = obs[None].astype(np.float64)
    q, hits = policy.action_values(js)[0], policy.lookahead.collisions(js, 0.5)[0]
    assert hits[q.argmax()] and q.max() < 0.0  # the best score is a collision's
    assert hits.sum() > 10 and not hits[45]  # standing meets nobody
    assert policy.act(obs) == int(np.where(hits, -np.inf, q).argmax()) == 45
    # Where every feasible action collides, the best of them stands.
    mask = np.ones(len(q), dtype=bool)
    mask[~hits] = False
    assert policy.act(obs, action_mask=mask) == int(q.argmax())


def test_lookahead_collisions_are_the_steps_that_meet_a_neighbour_before_the_goal():
    # The goal 1 m ahead, a standing neighbour ahead on the right: straight on arrives,
    # a wide turn right meets the neighbour first, standing does neither.
    case = scenarios.Case(
        start=[[0.0, 0.0], [0.9, 0.5]], goal=[[0.0, 1.0], [0.9, 0.501]], radius=[0.3, 0.3],
        v_pref=[1.0, 0.5],
    )  # fmt: skip
    cfg = CrowdNavConfig(num_agents=2, crowd="static")
    obs, _ = CrowdNavEnv(config=cfg, case=case).reset(seed=0)
    policy = agents.load_policy("sa-cadrl-none", cfg)
    js = obs[None].astype(np.float64)
    hits = policy.lookahead.collisions(js, 0.5)[0]
    _, reward, _, terminal = policy.lookahead.step(js)
    units = policy.lookahead.actions_np  # goal frame: +x to the goal, -y to the right
    straight = int(np.argmin(np.hypot(*(units - [1.0, 0.0]).T)))
    right = int(np.argmin(np.hypot(*(units - [0.5, -np.sqrt(0.75)]).T)))
    assert hits[right] and terminal[0, right] and reward[0, right] < 0
    assert terminal[0, straight] and not hits[straight] and reward[0, straight] > 0
    assert not hits[45] and not terminal[0, 45]
    # The turn meets the neighbour about 0.4 s on: within 0.5 s, not within 0.2 s.
    assert not policy.lookahead.collisions(js, 0.2)[0, right]
    # Every hit ends the lookahead's step with a collision's (negative) reward.
    assert np.all(terminal[0, hits] & (reward[0, hits] < 0))


def test_minimax_picks_the_action_whose_worst_neighbour_is_best():
    # Two neighbours ahead, one left and one right: each alone pushes the agent to the
    # other side; the minimax choice keeps away from both.
    case = scenarios.Case(
        start=[[0.0, 0.0], [1.6, 0.9], [1.6, -0.9]],
        goal=[[8.0, 0.0], [1.6, 5.0], [1.6, -5.0]],
        radius=[0.3, 0.3, 0.3],
        v_pref=[1.0, 0.1, 0.1],
    )
    cfg = CrowdNavConfig(num_agents=3, crowd="static")
    env = CrowdNavEnv(config=cfg, case=case)
    obs, _ = env.reset(seed=0)
    policy = CADRLPolicy(DistanceNet(), cfg)
    js = obs[None].astype(np.float64)
    # The agent creeps forward at 1 mm/s (below the turning cost's threshold), so that
    # the scene is not one that standing leaves as it is: with DistanceNet's negative
    # values standing would be rescored above every way on (tested apart).
    js[0, VX] = 1e-3
    per_neighbour = []
    for slot in range(cfg.num_slots):
        block = js[:, 6 + 8 * slot : 14 + 8 * slot]
        pair = np.concatenate([js[:, :6], block], axis=1)
        per_neighbour.append(policy.pair_lookahead.action_values(policy.value_fn(pair), pair)[0])
    q = np.stack(per_neighbour[:2])  # slot 2 is virtual
    expected = int(q.min(axis=0).argmax())
    assert q.min(axis=0).max() > -0.25 and not policy.lookahead.collisions(js, 0.5)[0, expected]
    assert policy.act(js[0]) == expected
    assert expected != int(q[0].argmax()) and expected != int(q[1].argmax())


def test_orca_policy_dodges_a_head_on_neighbour():
    cfg = CrowdNavConfig(num_agents=2, crowd="noncooperative", num_slots=1)
    env = CrowdNavEnv(config=cfg, case=scenarios.passing(distance=4.0, offset=0.05))
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(40)
    policy = agents.load_policy("orca", cfg)
    vel = policy.goal_frame_velocities(obs[None].astype(np.float64))[0]
    assert abs(vel[1]) > 0.05  # sidesteps instead of driving straight on
    assert np.allclose(policy.unit_actions[policy.act(obs)], vel / obs[1], atol=0.25)


@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-right"])
def test_numpy_query_path_matches_the_differentiable_torch_path(name):
    torch.manual_seed(1)
    cfg = CrowdNavConfig(num_agents=4, crowd="noncooperative")
    policy = agents.load_policy(name, cfg, untrained=True)
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=2)
    for _ in range(8):
        env.step(40)
    js = world_joint_states(env.unwrapped.world, np.arange(4))
    fast = policy.action_values(js)
    exact = policy.action_values(torch.as_tensor(js, dtype=torch.float32))
    assert isinstance(fast, np.ndarray) and isinstance(exact, torch.Tensor)
    assert exact.requires_grad
    assert np.allclose(fast, exact.detach().numpy(), atol=1e-5)


def test_lookahead_reward_overrides_the_recorded_reward_field_by_field():
    shipped = agents.load_policy("sa-cadrl-right")
    traded = agents.load_policy("sa-cadrl-right", lookahead_reward={"norm_penalty": -0.025})
    assert traded.config.norm_penalty == traded.lookahead.config.norm_penalty == -0.025
    # The file's own lookahead q_n (-0.25) and R_norm window (0.5 s), not the -0.05 its
    # network learnt over the whole horizon.
    assert shipped.config.norm_penalty == shipped.lookahead.config.norm_penalty == -0.25
    assert shipped.lookahead.norm_window == traded.lookahead.norm_window == 0.5
    # The other recorded fields stay (the file's 0.3 m lookahead comfort distance).
    assert traded.config.comfort_distance == shipped.config.comfort_distance == 0.3
    # A head-on neighbour on the agent's right, inside the right-handed passing set:
    # the smaller q_n charges the same pass less.
    from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM

    js = np.zeros((1, EGO_DIM + 3 * OTHER_DIM))
    js[0, :EGO_DIM] = [8.0, 1.0, 1.0, 0.0, 0.0, 0.3]
    block = [3.0, -1.0, -1.0, 0.0, 0.3, np.hypot(3.0, 1.0), np.pi, 1.0]
    js[0, EGO_DIM:] = np.tile(block, 3)
    full = shipped.lookahead.norm_penalty(js)
    part = traded.lookahead.norm_penalty(js)
    assert full.min() < 0.0
    assert np.allclose(part, full * 0.025 / 0.25)


@pytest.mark.parametrize(
    ("name", "override", "match"),
    [
        ("sa-cadrl-right", {"q_n": -0.1}, "allowed fields: goal_tolerance"),
        ("sa-cadrl-right", {"norm_penalty": 0.5}, "lookahead_reward is invalid.*norm_penalty"),
        ("cadrl", [("norm_penalty", -0.1)], "lookahead_reward must map reward fields"),
        ("orca", {"norm_penalty": -0.1}, "ORCA has no lookahead"),
    ],
)
def test_a_bad_lookahead_reward_is_refused_by_name(name, override, match):
    with pytest.raises(ValueError, match=match):
        agents.load_policy(name, lookahead_reward=override)


def test_a_value_policy_with_a_short_horizon_caps_its_floor():
    # The policies' 1.5 s floor for fast agents gives way to a shorter longest horizon.
    from agents.value_policy import CADRLPolicy, SACADRLPolicy

    vp = np.array([[0.3], [1.8]])
    for cls in (SACADRLPolicy, CADRLPolicy):
        policy = cls(config=CrowdNavConfig(), horizon=1.0)
        assert np.allclose(policy.lookahead.horizons(vp), 1.0)
        default = cls(config=CrowdNavConfig())
        assert np.allclose(default.lookahead.horizons(vp)[:, 0], [4.0, 1.5])


@pytest.mark.parametrize("norm", ["right", "left"])
def test_exact_ties_go_to_the_action_the_network_values_more(norm):
    # At the start of the canonical overtaking case the walker ahead has no observed
    # velocity yet, and the wide steps 45 degrees to either side both leave the way to
    # the goal free: their scores tie exactly (free runs are worth their run's value).
    # The network's estimate decides, not the action's place in the list: rh steps to
    # the left of the slower agent, lh to its right.
    from agents.rollout import simulate

    cfg = CrowdNavConfig(num_agents=4, num_slots=3)
    policy = agents.load_policy(f"sa-cadrl-{norm}", cfg)
    run = simulate(
        scenarios.overtaking(), policy, cfg, np.random.default_rng(0), record_states=True
    )
    js = run.states[0, :1].astype(np.float64)
    q = policy.action_values(js)[0]
    tied = np.flatnonzero(q == q.max())
    assert len(tied) >= 2
    chosen = int(policy.act(js[0]))
    est = policy.next_state_values(js, np.zeros(len(tied), dtype=int), tied)
    assert chosen == tied[est.argmax()] and est.max() > est.min()
    heading = np.arctan2(*policy.lookahead.actions_np[chosen, ::-1])
    assert heading == pytest.approx(np.pi / 4 if norm == "right" else -np.pi / 4)


def test_cadrl_values_a_next_state_by_its_worst_real_neighbour():
    # The tie-break's estimate for CADRL: the two-agent network on the next pair state
    # with each real neighbour alone, the worst of them.
    from crowdnav_gym.joint_state import BON, EGO_DIM, OTHER_DIM

    cfg = CrowdNavConfig(num_agents=4, crowd="noncooperative")
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=1)
    for _ in range(5):
        env.step(40)
    js = world_joint_states(env.unwrapped.world, np.arange(4), cfg)
    policy = agents.load_policy("cadrl", cfg)
    rows, acts = np.array([0, 1, 2, 3, 0]), np.array([3, 10, 40, 45, 20])
    got = policy.next_state_values(js, rows, acts)
    for value, r, a in zip(got, rows, acts, strict=True):
        worst = np.inf
        for k in range(cfg.num_slots):
            block = js[r, EGO_DIM + OTHER_DIM * k : EGO_DIM + OTHER_DIM * (k + 1)]
            if k > 0 and block[BON] < 0.5:
                continue
            pair = np.concatenate([js[r, :EGO_DIM], block])[None]
            nxt = policy.pair_lookahead.step(pair, norm=False)[0][0, a]
            worst = min(worst, float(policy.value_fn(pair)(nxt[None].astype(np.float32))[0]))
        assert value == pytest.approx(worst, abs=1e-6)
    assert len(set(np.round(got, 6))) == len(got)  # distinct states, distinct values


def test_a_norm_window_charges_r_norm_only_early_in_the_horizon():
    # A walker head-on 1 m to the agent's right, 6 m ahead, closing at 2 m/s: walking
    # straight on, the agent meets it in the right-handed passing set (p~x < 4) after
    # 1 s of its 2 s horizon. Charged over the whole horizon that costs; within a 0.5 s
    # window it does not. The horizons themselves do not change.
    from crowdnav_gym.joint_state import BON, DA, EGO_DIM, OR, OVX, PHI, PX, PY

    cfg = CrowdNavConfig(num_agents=2, num_slots=3, norm="right")
    js = np.zeros((1, EGO_DIM + 3 * 8))
    js[0, :EGO_DIM] = [8.0, 1.0, 1.0, 0.0, 0.0, 0.3]
    nb = np.zeros(8)
    nb[[PX, PY, OVX, OR, PHI, BON]] = [6.0, -1.0, -1.0, 0.3, np.pi, 1.0]
    nb[DA] = np.hypot(6.0, -1.0)
    js[0, EGO_DIM:] = np.tile(nb, 3)
    js[0, EGO_DIM + 8 + BON :: 8] = 0.0  # the empty slots: virtual copies
    whole = agents.load_policy("sa-cadrl-right", cfg, norm_window=10.0)
    early = agents.load_policy("sa-cadrl-right", cfg, norm_window=0.5)
    assert early.lookahead.norm_window == 0.5
    straight = int(np.argmin(np.hypot(*(whole.lookahead.actions_np - [1.0, 0.0]).T)))
    assert whole.lookahead.norm_penalty(js)[0, straight] < 0.0
    assert early.lookahead.norm_penalty(js)[0, straight] == 0.0
    vp = np.array([[0.3], [1.0], [1.8]])
    assert np.array_equal(whole.lookahead.horizons(vp), early.lookahead.horizons(vp))
    # Never more than over the whole horizon, anywhere, and the torch path agrees.
    env = CrowdNavEnv(config=CrowdNavConfig(num_agents=4, crowd="noncooperative", norm="right"))
    env.reset(seed=2)
    scene = world_joint_states(env.unwrapped.world, np.arange(4))
    cfg4 = CrowdNavConfig(num_agents=4, norm="right")
    whole4 = agents.load_policy("sa-cadrl-right", cfg4, norm_window=10.0)
    early4 = agents.load_policy("sa-cadrl-right", cfg4, norm_window=0.5)
    assert (early4.lookahead.norm_penalty(scene) >= whole4.lookahead.norm_penalty(scene)).all()
    q = early4.action_values(torch.as_tensor(scene)).detach().numpy()
    assert np.allclose(q, early4.action_values(scene), atol=1e-5)


def test_a_weight_files_recorded_norm_window_is_acted_with_unless_overridden(tmp_path):
    from agents.weights_io import load_network, save_network

    net, meta = load_network(agents.weights_path("sa-cadrl-right"))
    plain = {k: v for k, v in meta.items() if k != "lookahead"}
    save_network(net, tmp_path / "plain.pt", plain)
    save_network(net, tmp_path / "early.pt", {**plain, "lookahead": {"norm_window": 1.0}})
    cfg = CrowdNavConfig(num_agents=4, crowd="noncooperative", norm="right")
    env = CrowdNavEnv(config=cfg)
    env.reset(seed=3)
    for _ in range(6):
        env.step(env.action_space.sample())
    scene = world_joint_states(env.unwrapped.world, np.arange(4))

    def load(path, **kw):
        return agents.load_policy("sa-cadrl-right", cfg, weights=tmp_path / path, **kw)

    assert load("plain.pt").lookahead.norm_window is None
    assert load("early.pt").lookahead.norm_window == 1.0
    assert load("early.pt", norm_window=0.5).lookahead.norm_window == 0.5
    # The longest window allowed charges every horizon whole: the file's record undone.
    whole = load("early.pt", norm_window=10.0).action_values(scene)
    assert np.array_equal(whole, load("plain.pt").action_values(scene))
    assert not np.array_equal(whole, load("early.pt").action_values(scene))


@pytest.mark.parametrize(
    "record, named",
    [
        ({"norm_window": -1.0}, "norm_window -1.0; allowed"),
        ({"norm_window": "0.5"}, "norm_window '0.5'; allowed"),
        ({"horizon": 2.0}, "must map 'norm_window' to seconds"),
        (0.5, "must map 'norm_window' to seconds"),
    ],
)
def test_a_bad_recorded_norm_window_names_the_file(record, named, tmp_path):
    from agents.weights_io import load_network, save_network

    net, meta = load_network(agents.weights_path("sa-cadrl-right"))
    path = save_network(net, tmp_path / "bad.pt", {**meta, "lookahead": record})
    with pytest.raises(ValueError, match="bad.pt: metadata 'lookahead'") as err:
        agents.load_policy("sa-cadrl-right", weights=path)
    assert named in str(err.value)


@pytest.mark.parametrize("bad", [0.0, -1.0, 11.0, "0.5", True])
def test_a_bad_norm_window_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="norm_window"):
        agents.load_policy("sa-cadrl-right", norm_window=bad)
    with pytest.raises(ValueError, match="ORCA has no lookahead to take norm_window"):
        agents.load_policy("orca", norm_window=0.5)


@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-right"])
def test_untrained_networks_come_from_their_seed_alone(name):
    """Two fresh networks of one seed are equal whatever torch's global state; another
    seed gives another network; the global state is left as it was."""

    def weights(policy):
        return [t.clone() for t in policy.net.state_dict().values()]

    torch.manual_seed(123)
    state = torch.get_rng_state()
    a = weights(agents.load_policy(name, untrained=True))
    assert torch.equal(torch.get_rng_state(), state)
    torch.rand(7)  # another global state
    b = weights(agents.load_policy(name, untrained=True, seed=0))
    c = weights(agents.load_policy(name, untrained=True, seed=1))
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(a, c, strict=True))
    cls = CADRLPolicy if name == "cadrl" else SACADRLPolicy
    assert all(torch.equal(x, y) for x, y in zip(a, weights(cls()), strict=True))


def test_a_seed_is_refused_where_no_network_is_drawn():
    with pytest.raises(ValueError, match="seed=3 without untrained=True"):
        agents.load_policy("sa-cadrl-none", seed=3)
    with pytest.raises(ValueError, match="ORCA has no network to take seed"):
        agents.load_policy("orca", seed=3)
    for bad in (-1, 1.5, True, "0"):
        with pytest.raises(ValueError, match="seed .*allowed: an integer"):
            agents.load_policy("cadrl", untrained=True, seed=bad)
