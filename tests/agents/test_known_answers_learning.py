"""Known answers for deep V-learning (paper, Algorithm 1) and the value networks: tiny
networks with weights set by hand, tiny scenes walked straight (``NonCooperative``) and
tiny runs of Algorithm 1 whose labels, counts, schedules and target-network copies are
worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger

from agents.networks import CADRLValueNet, SymmetricValueNet, fresh_network
from agents.rollout import simulate
from agents.sb3 import VLearning
from agents.sb3.experience import ExperienceSet, find_values
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative
from crowdnav_gym.joint_state import DG, EGO_DIM, OTHER_DIM, PX, mirror_joint_states
from tests.agents.test_vlearning import brisk_env, small_env  # the V-learning tests' scenes


def zero(x):
    return np.zeros(len(x))


def straight(case, cfg):
    """The rollout of ``case`` with every agent walking straight at its preferred speed."""
    return simulate(scenarios.Case(*case), NonCooperative(), cfg, record_states=True)


def per_agent(v, n):
    """Labels (T * n,) of a rollout where all n agents stay active throughout, as (T, n)."""
    return v.reshape(-1, n)


# -- the value networks ------------------------------------------------------------------
def hand_net(k, head_weight=(0.0, 1.0), head_bias=0.0):
    """A SymmetricValueNet of one unit per block and one hidden unit, its normalisation
    the identity, whose weights are all zero but for: layer 1 ego unit = d_g, layer 1
    neighbour unit = p~x (its own block, D), layer 2 passes both on (A = D = 1), head
    ``relu(head_weight . [ego, pooled] + head_bias)`` then times 1. So the value is
    ``relu(w_e relu(relu(d_g)) + w_n pool_j relu(relu(p~x_j)) + b)`` with pool = max."""
    net = SymmetricValueNet(
        num_slots=k,
        block_units=1,
        hidden=(1,),
        ego_offset=[0.0] * EGO_DIM,
        ego_scale=[1.0] * EGO_DIM,
        other_offset=[0.0] * OTHER_DIM,
        other_scale=[1.0] * OTHER_DIM,
    )
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        first, second = net.encoder.layers
        first.ego.weight[0, DG] = 1.0  # A: ego unit <- d_g (row 1, C, stays 0)
        first.self_nb.weight[0, PX] = 1.0  # D: neighbour unit <- its own p~x
        second.ego.weight[0, 0] = 1.0
        second.self_nb.weight[0, 0] = 1.0
        net.head[0].weight[0] = torch.tensor(head_weight)
        net.head[0].bias[0] = head_bias
        net.head[2].weight[0, 0] = 1.0
    return net.eval()


def joint_state(d_g, pxs):
    """A joint state with ego distance to goal ``d_g`` and neighbours at p~x ``pxs``
    (every other feature 0, b~on 1)."""
    js = torch.zeros(EGO_DIM + OTHER_DIM * len(pxs))
    js[DG] = d_g
    for j, px in enumerate(pxs):
        js[EGO_DIM + j * OTHER_DIM + PX] = px
        js[EGO_DIM + j * OTHER_DIM + OTHER_DIM - 1] = 1.0
    return js


def test_the_neighbour_blocks_are_max_pooled():
    """Fig. 4b: the neighbour blocks meet in a max-pool. Neighbours at p~x = 1, 3, 2 m
    give the pooled unit 3 (a sum would give 6, a mean 2, the first slot 1); the value
    is that, not its negative."""
    net = hand_net(3)
    with torch.no_grad():
        assert net(joint_state(0.0, [1.0, 3.0, 2.0])).item() == pytest.approx(3.0)
        assert net(joint_state(0.0, [2.0, 1.0, 3.0])).item() == pytest.approx(3.0)


def test_virtual_copies_of_the_closest_neighbour_leave_the_max_pool_alone():
    """Sec. III-B: empty slots hold virtual agents replicating the closest neighbour.
    Two real neighbours (p~x 2 and 1, closest first) with a virtual copy of the closest
    in the third slot pool to the value of the two alone: 2."""
    padded = joint_state(0.0, [1.0, 2.0, 1.0])
    padded[EGO_DIM + 2 * OTHER_DIM + OTHER_DIM - 1] = 0.0  # b~on = 0: virtual
    with torch.no_grad():
        assert hand_net(3)(padded).item() == pytest.approx(2.0)
        assert hand_net(2)(joint_state(0.0, [1.0, 2.0])).item() == pytest.approx(2.0)


def test_each_symmetric_layer_and_the_hidden_layer_apply_relu():
    """Fig. 4: ReLU after each symmetric layer (ego and neighbour blocks) and after each
    fully connected layer. Neighbours behind (p~x = -1, -2, -3) pool to 0, not -1;
    d_g = -2 (not a real state, but a plain input here) leaves the ego unit 0, not -2;
    a negative pre-activation of the hidden unit gives 0, not -3."""
    with torch.no_grad():
        pooled = hand_net(3, head_bias=5.0)(joint_state(0.0, [-1.0, -2.0, -3.0]))
        assert pooled.item() == pytest.approx(5.0)
        ego = hand_net(3, head_weight=(1.0, 0.0), head_bias=5.0)(joint_state(-2.0, [1, 1, 1]))
        assert ego.item() == pytest.approx(5.0)
        hidden = hand_net(3, head_weight=(0.0, -1.0))(joint_state(0.0, [1.0, 3.0, 2.0]))
        assert hidden.item() == pytest.approx(0.0)


def test_cadrl_normalises_the_ego_and_the_neighbour_block():
    """The CADRL net reads ``(x - offset) / scale`` of both blocks (defaults: d_g and p~x
    over 5 m): with its first layer summing normalised d_g and p~x and the rest passing
    that on, d_g = 5 m and p~x = 2.5 m give 1 + 0.5."""
    net = CADRLValueNet(hidden=(1, 1, 1))
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.mlp[0].weight[0, DG] = 1.0
        net.mlp[0].weight[0, EGO_DIM + PX] = 1.0
        for i in (2, 4, 6):
            net.mlp[i].weight[0, 0] = 1.0
        x = torch.zeros(EGO_DIM + OTHER_DIM)
        x[DG], x[EGO_DIM + PX] = 5.0, 2.5
        x[1], x[5] = 1.05, 0.35  # v_pref and r at their offsets
        x[EGO_DIM + 4], x[EGO_DIM + 7] = 0.35, 0.5  # r~ and b~on at theirs
        assert net(x).item() == pytest.approx(1.5)


def test_a_fresh_network_depends_on_its_seed_alone():
    """``fresh_network``'s weights come from its seed: equal for one seed, different for
    another, and torch's global generator is left where it was."""
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    a, b = fresh_network(False, 3, seed=1), fresh_network(False, 3, seed=1)
    c = fresh_network(False, 3, seed=2)
    assert torch.equal(torch.random.get_rng_state(), before)
    wa, wb, wc = (n.head[0].weight for n in (a, b, c))
    assert torch.equal(wa, wb) and not torch.equal(wa, wc)


# -- findValues: labels y = discounted value ---------------------------------------------
def test_labels_discount_per_metre_at_each_agents_preferred_speed():
    """y_t = r_t + gamma^(dt v_pref) y_{t+1} (the paper's value, Sec. II: discount
    gamma^(t v_pref)). Two discs of 0.3 m side by side 0.7 m apart (a 0.1 m gap) walk
    2.57 m at 0.5 m/s: within the 0.1 m goal tolerance after 50 steps (2.50 m). Each step
    before the last pays the proximity penalty -0.1 - (0.2 - 0.1)/2 = -0.15 for 0.1 s of
    its 0.5 s interval: -0.03; the last pays the arrival's +1. With d = 0.9^(0.1 * 0.5):
    y_t = d^(49 - t) - 0.03 (1 - d^(49 - t)) / (1 - d)."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    case = ([[0.0, 0.0], [0.0, 0.7]], [[2.57, 0.0], [2.57, 0.7]], [0.3, 0.3], [0.5, 0.5])
    ro = straight(case, cfg)
    _, v, bad = find_values(ro, cfg, 0.9, zero)
    d = 0.9 ** (0.1 * 0.5)
    k = 49 - np.arange(50)
    want = d**k - 0.03 * (1 - d**k) / (1 - d)
    got = per_agent(v, 2)
    assert got.shape == (50, 2) and not bad.any()
    np.testing.assert_allclose(got[:, 0], want, rtol=0, atol=1e-5)
    np.testing.assert_allclose(got[:, 1], want, rtol=0, atol=1e-5)


def test_agents_of_one_rollout_keep_their_own_lengths_and_discounts():
    """Two agents 5 m apart, 2.05 m at 1 m/s (arrives in step 20) and 3.07 m at 0.5 m/s
    (0.05 m a step: in step 60): each has labels only while active, d_i^(L_i - 1 - t)
    with d_i = 0.9^(0.1 v_pref_i)."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    case = ([[0.0, 0.0], [0.0, 5.0]], [[2.05, 0.0], [3.07, 5.0]], [0.3, 0.3], [1.0, 0.5])
    ro = straight(case, cfg)
    s, v, _ = find_values(ro, cfg, 0.9, zero)
    assert len(v) == 20 + 60
    # Agent 0's rows are those whose v_pref is 1 m/s.
    fast = s[:, 1] == 1.0
    np.testing.assert_allclose(v[fast], (0.9**0.1) ** np.arange(19, -1, -1), atol=1e-6)
    np.testing.assert_allclose(v[~fast], (0.9**0.05) ** np.arange(59, -1, -1), atol=1e-6)


def test_a_time_out_bootstraps_from_the_target_value_of_the_last_state():
    """Algorithm 1, line 10 (findValues with V'): a trajectory cut by the time limit ends
    with V'(s_T). 9 m at 1 m/s with a 1 s limit stops after 10 steps at d_g = 8 m; a V'
    that reads d_g gives the last label 0.9^0.1 * 8 and the first 0.9^1.0 * 8."""
    cfg = CrowdNavConfig(num_agents=1, num_slots=1, time_limit=1.0)
    ro = straight(([[0.0, 0.0]], [[9.0, 0.0]], [0.3], [1.0]), cfg)
    _, v, bad = find_values(ro, cfg, 0.9, lambda x: x[:, DG])
    assert len(v) == 10 and not bad.any()
    assert v[-1] == pytest.approx(0.9**0.1 * 8.0, abs=1e-6)
    assert v[0] == pytest.approx(0.9 * 8.0, abs=1e-5)


def test_a_collision_ends_the_return_without_bootstrapping():
    """A collision is terminal: the label after it is 0, not V'. Two discs of 0.3 m,
    8.05 m apart head-on at 1 m/s: the gap of 7.45 m is 0.25 m after 36 steps, 0.05 m
    after 37 (step 37 pays -0.1 - 0.15/2 = -0.175 for 0.1 s of 0.5 s: -0.035) and closes
    in step 38: R_col = -0.25. So, with d = 0.9^0.1 and any V': y_37 = -0.25,
    y_36 = -0.035 + d y_37, y_t = d^(36 - t) y_36 before; every pair goes to E_b."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    case = scenarios.passing(distance=8.05)
    ro = simulate(case, NonCooperative(), cfg, record_states=True)
    _, v, bad = find_values(ro, cfg, 0.9, lambda x: np.full(len(x), 0.5))
    d = 0.9**0.1
    y36 = -0.035 + d * -0.25
    want = np.append(y36 * d ** np.arange(36, -1, -1), -0.25)
    got = per_agent(v, 2)
    assert got.shape == (38, 2) and bad.all()
    np.testing.assert_allclose(got[:, 0], want, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got[:, 1], want, rtol=0, atol=1e-6)


# A right-handed world of three: agent 0 walks 10.05 m along +x; agent 1 comes head-on
# 1 m to its right (p~y = -1), 8.05 m ahead; agent 2 walks beside agent 0, 5 m to its
# left. p~x of agent 1 is 8.05 - 0.2 k after k steps: inside the passing set
# 1 < p~x < 4 (eq. 7: -2 < p~y < 0, |phi~ - psi| = pi, d_g > 3) for k = 21 .. 35, when
# it is agent 0's closest neighbour (agent 2 stays 5 m away). Everyone arrives in step
# 100 (10.0 m, within 0.1 m of the goal).
NORM_CASE = (
    [[0.0, 0.0], [8.05, -1.0], [0.0, 5.0]],
    [[10.05, 0.0], [-1.95, -1.0], [10.05, 5.0]],
    [0.3, 0.3, 0.3],
    [1.0, 1.0, 1.0],
)


def test_r_norm_is_charged_on_the_state_reached_against_the_closest_neighbour():
    """Eq. 6: R_norm = q_n I(s^jn in S_norm), judged (as the env scores a step) on the
    joint state each step reaches, against the closest neighbour. Steps 21 .. 35 reach
    a state in S_pass, so (0-based) rewards 20 .. 34 are q_n dt / 0.5 s = -0.05 * 0.2 =
    -0.01, and y_0 = d^99 - 0.01 sum_{t=20}^{34} d^t for agent 0, d = 0.9^0.1."""
    cfg = CrowdNavConfig(num_agents=3, num_slots=2, norm="right", norm_penalty=-0.05)
    ro = straight(NORM_CASE, cfg)
    _, v, _ = find_values(ro, cfg, 0.9, zero)
    d = 0.9**0.1
    y = per_agent(v, 3)[:, 0]
    assert len(y) == 100
    assert y[0] == pytest.approx(d**99 - 0.01 * np.sum(d ** np.arange(20, 35)), abs=1e-6)
    # The rewards, read back: y_t - d y_{t+1}.
    r = y[:-1] - d * y[1:]
    assert np.flatnonzero(np.abs(r) > 1e-4).tolist() == list(range(20, 35))


def test_the_mirrored_trajectory_is_labelled_in_its_own_handedness():
    """Algorithm 1, line 8: mirrored in the x-axis, agent 1 comes on agent 0's left,
    where the right-handed passing set charges nothing: agent 0's labels are the plain
    discounted arrival, d^(99 - t), and its states are the reflections of the plain
    ones."""
    cfg = CrowdNavConfig(num_agents=3, num_slots=2, norm="right", norm_penalty=-0.05)
    ro = straight(NORM_CASE, cfg)
    s_plain, _, _ = find_values(ro, cfg, 0.9, zero)
    s, v, _ = find_values(ro, cfg, 0.9, zero, mirror=True)
    np.testing.assert_allclose(s, mirror_joint_states(s_plain), atol=1e-6)
    np.testing.assert_allclose(
        per_agent(v, 3)[:, 0], (0.9**0.1) ** np.arange(99, -1, -1), rtol=0, atol=1e-6
    )


def test_an_experience_set_replaces_its_oldest_pairs_first():
    """E is bounded and drops its oldest pairs: 3 pairs, then 3 more, into room for 5
    keep pairs 1 .. 5 (pair 0, the oldest, replaced by pair 5 in its slot)."""
    e = ExperienceSet(5, 1)
    e.add(np.array([[0.0], [1.0], [2.0]]), np.array([0.0, 1.0, 2.0]))
    e.add(np.array([[3.0], [4.0], [5.0]]), np.array([3.0, 4.0, 5.0]))
    assert len(e) == 5
    assert e.values.tolist() == [5.0, 1.0, 2.0, 3.0, 4.0]
    assert e.states[:, 0].tolist() == [5.0, 1.0, 2.0, 3.0, 4.0]


# -- Algorithm 1 -------------------------------------------------------------------------
def quiet(model):
    """``model`` with a logger that writes nowhere: its steps called outside ``learn``
    record their learning rate there."""
    model.set_logger(Logger(None, []))
    return model


def bare_model(**kw):
    """A model before line 1 (nothing learnt, E and E_b empty)."""
    return quiet(VLearning("ValueNetPolicy", small_env(), seed=0, init_cases=0, **kw))


def make_constant(net, c):
    """Every weight of ``net`` 0 and its output bias ``c``: V(s) = c for every s."""
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.head[-1].bias.fill_(c)


def weights(net):
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def same(a, b):
    return all(torch.equal(a[k], b[k]) for k in a)


def observations(n=4):
    env = small_env()
    return np.stack([env.reset(seed=s)[0] for s in range(n)])


def test_one_fit_is_one_rmsprop_step_on_the_squared_error():
    """Line 13: theta <- RMSprop(e), at the model's learning rate, on the mean squared
    error. A V that outputs 0 everywhere (all weights 0) against labels 1 and 3: loss
    (1 + 9) / 2 = 5, and only the output bias has a gradient, g = 2 (0 - 2) = -4.
    RMSprop (alpha 0.99): s = 0.01 g^2, step lr g / sqrt(s) = 10 lr = 0.04 at lr 0.004.
    The second fit from there: loss ((0.96)^2 + (2.96)^2) / 2, g = 2 (0.04 - 2), s =
    0.99 * 0.16 + 0.01 g^2, bias 0.04 + 0.004 |g| / sqrt(s)."""
    model = bare_model(learning_rate=0.004)
    net = model.policy.value_net
    make_constant(net, 0.0)
    states = observations(2).astype(np.float32)
    labels = np.array([1.0, 3.0], dtype=np.float32)
    assert model._fit(states, labels) == pytest.approx(5.0)
    bias = net.head[-1].bias
    assert bias.item() == pytest.approx(0.04, rel=1e-5)
    assert model._fit(states, labels) == pytest.approx((0.96**2 + 2.96**2) / 2, rel=1e-5)
    g = 2 * (0.04 - 2.0)
    s = 0.99 * 0.01 * 16 + 0.01 * g**2
    assert bias.item() == pytest.approx(0.04 + 0.004 * abs(g) / math.sqrt(s), rel=1e-5)
    # No other weight moved: their gradients were 0.
    rest = [p for p in net.parameters() if p is not bias]
    assert all(torch.count_nonzero(p) == 0 for p in rest)


def test_values_of_time_outs_are_bootstrapped_with_the_target_network():
    """Line 10: findValues uses V', not V: with V' = 0.7 everywhere the bootstrap is 0.7
    whatever V says."""
    model = bare_model()
    make_constant(model.policy.value_net_target, 0.7)
    obs = observations()
    np.testing.assert_allclose(model._bootstrap(obs), 0.7, rtol=0, atol=1e-7)
    with torch.no_grad():
        v = model.policy.value_net(torch.as_tensor(obs)).numpy()
    assert not np.allclose(v, 0.7)


@pytest.mark.parametrize("mirror_prob", [0.0, 1.0])
def test_assimilate_sends_collisions_to_e_b_with_the_models_labels(mirror_prob):
    """Lines 8-11: each trajectory mirrored with probability eps_f (0: never, 1: always),
    labelled by findValues with the model's gamma, n-step and V', and assimilated into E,
    or into E_b when it ended in a collision. A clean pass (1.2 m apart) goes to E, a
    head-on crash to E_b, each in full."""
    model = bare_model(mirror_prob=mirror_prob, gamma=0.8, n_step=7)
    cfg = model.config
    clean = simulate(scenarios.passing(offset=1.2), NonCooperative(), cfg, record_states=True)
    crash = simulate(scenarios.passing(distance=8.05), NonCooperative(), cfg, record_states=True)
    assert not clean.trajectory.collided.any() and crash.trajectory.collided.all()
    model._assimilate([clean, crash])
    mirror = mirror_prob == 1.0
    for ro, e in ((clean, model.experience), (crash, model.bad_experience)):
        s, v, _ = find_values(ro, cfg, 0.8, model._bootstrap, mirror, 7)
        assert len(e) == len(s)
        np.testing.assert_allclose(e.states[: len(s)], s, atol=1e-6)
        np.testing.assert_allclose(e.values[: len(s)], v, atol=1e-6)
    # gamma, n-step and the mirror all mattered: other labels would have been found.
    _, whole, _ = find_values(clean, cfg, model.gamma, model._bootstrap, mirror)
    _, other_gamma, _ = find_values(clean, cfg, 0.9, model._bootstrap, mirror, 7)
    plain, _, _ = find_values(clean, cfg, 0.8, model._bootstrap, not mirror, 7)
    e_values = model.experience.values[: len(whole)]
    assert not np.allclose(e_values, whole) and not np.allclose(e_values, other_gamma)
    assert not np.allclose(model.experience.states[: len(plain)], plain)


def test_each_gradient_step_fits_a_batch_of_e_and_e_b_in_the_share_asked():
    """Line 12: e <- randSubset(E) u randSubset(E_b). batch_size 10 with bad_fraction 0.3:
    each of the 3 gradient steps fits 7 pairs of E (labelled 0 here) and 3 of E_b
    (labelled 1); with E_b empty, 10 of E."""
    model = bare_model(batch_size=10, bad_fraction=0.3, gradient_steps=3)
    dim = model.config.obs_dim
    calls = []
    model._fit = lambda s, v: calls.append((s.copy(), v.copy())) or 0.0
    model.experience.add(np.zeros((40, dim)), np.zeros(40))
    model._train_step()
    assert [v.tolist() for _, v in calls] == [[0.0] * 10] * 3
    calls.clear()
    model.bad_experience.add(np.ones((20, dim)), np.ones(20))
    model._train_step()
    assert [v.tolist() for _, v in calls] == [[0.0] * 7 + [1.0] * 3] * 3
    assert all(s.shape == (10, dim) and (s[:, 0] == v).all() for s, v in calls)


def test_line_1_fits_v_on_shuffled_orca_pairs_holds_out_a_tenth_and_copies_v_to_v_prime():
    """Line 1: V is fitted on ORCA trajectories' state-value pairs (bootstrapped with 0:
    no V' yet), 10 % held out, then V' <- V. With a 1 s time limit nobody arrives (3 m
    at most 1.2 m/s), so every label is a sum of penalties, <= 0. Each epoch fits every
    training pair once, in a fresh random order; the held-out loss after the last epoch
    is that of V (= V') on the held-out pairs."""
    model = quiet(
        VLearning(
            "ValueNetPolicy",
            brisk_env(time_limit=1.0),
            seed=0,
            init_cases=3,
            init_epochs=2,
            batch_size=16,
            num_validation_cases=0,
        )
    )
    before = weights(model.policy.value_net)
    batches = []
    fit = model._fit
    model._fit = lambda s, v: (batches.append(s.copy()), fit(s, v))[1]
    model.initialise()
    e = model.experience
    train = e.states[: len(e)]
    hold_s, hold_v = model._holdout
    n = len(train) + len(hold_s)
    assert len(hold_s) == max(1, n // 10)
    seen = {row.tobytes() for row in train}
    assert not any(row.tobytes() in seen for row in hold_s)
    assert (e.values[: len(e)] <= 1e-7).all() and (hold_v <= 1e-7).all()
    per_epoch = math.ceil(len(train) / 16)
    assert len(batches) == 2 * per_epoch
    key = lambda a: a[np.lexsort(a.T[::-1])]  # noqa: E731
    epochs = [np.concatenate(batches[i * per_epoch : (i + 1) * per_epoch]) for i in (0, 1)]
    for rows in epochs:
        np.testing.assert_array_equal(key(rows), key(train))
    assert not np.array_equal(epochs[0], train) and not np.array_equal(epochs[0], epochs[1])
    v, target = weights(model.policy.value_net), weights(model.policy.value_net_target)
    assert same(v, target) and not same(v, before)
    with torch.no_grad():
        pred = model.policy.value_net(torch.as_tensor(hold_s)).numpy()
    held_out = float(np.mean((pred - hold_v) ** 2))
    assert len(model.init_validation_loss) == 2
    assert model.init_validation_loss[-1] == pytest.approx(held_out, rel=1e-5)
    assert model.validation_loss() == pytest.approx(held_out, rel=1e-5)


class _Record(BaseCallback):
    """At the end of each episode (after its V' <- V, where one is due): the episode
    count, V, V' and the exploration the policy is left with."""

    def __init__(self, out):
        super().__init__()
        self.out = out

    def _on_step(self) -> bool:
        policy = self.model.policy
        self.out.append(
            (
                self.model.num_timesteps,
                weights(policy.value_net),
                weights(policy.value_net_target),
                self.model.value_policy.epsilon,
            )
        )
        return True


@pytest.fixture(scope="module")
def four_episodes():
    """Four episodes of Algorithm 1 with C = 2 and epsilon from 0.9 to 0.1 over the first
    half of the run, every rollout call (is it the validation set? its epsilon) and the
    weights after line 1 recorded."""
    model = VLearning(
        "ValueNetPolicy",
        brisk_env(time_limit=2.0),
        seed=0,
        cases_per_episode=1,
        init_cases=2,
        init_epochs=1,
        eval_interval=2,
        gradient_steps=1,
        num_validation_cases=0,
        exploration_initial_eps=0.9,
        exploration_final_eps=0.1,
        exploration_fraction=0.5,
    )
    calls, episodes, line_1 = [], [], {}
    rollouts, initialise = model._rollouts, model.initialise

    def spy(cases, epsilon):
        calls.append((cases is model.validation, epsilon))
        return rollouts(cases, epsilon)

    def init():
        initialise()
        line_1.update(weights(model.policy.value_net))

    model._rollouts, model.initialise = spy, init
    model.learn(4, callback=_Record(episodes))
    return model, calls, episodes, line_1


def test_epsilon_falls_linearly_to_its_end_point_and_validation_is_greedy(four_episodes):
    """Lines 5-7 drive the agents epsilon-greedily; epsilon goes linearly from 0.9 to
    0.1 over the first half of the run's 4 episodes and stays there: episodes 1 .. 4 at
    progress 0, 1/4, 1/2, 3/4 explore at 0.9, 0.5, 0.1, 0.1. Evaluate(V) (line 15, every
    C = 2 episodes) is greedy, and the policy is greedy again after each rollout."""
    model, calls, episodes, _ = four_episodes
    train = [eps for validation, eps in calls if not validation]
    assert train == pytest.approx([0.9, 0.5, 0.1, 0.1])
    assert [validation for validation, _ in calls] == [False, False, True] * 2
    assert [eps for validation, eps in calls if validation] == [0.0, 0.0]
    assert [e[3] for e in episodes] == [0.0] * 4
    assert model.num_timesteps == 4 and [e[0] for e in episodes] == [1, 2, 3, 4]


def test_the_target_network_is_copied_every_c_episodes_and_only_then(four_episodes):
    """Lines 1 and 14-15: V' <- V after line 1 and at episodes C = 2 and 4; in between V
    trains and V' keeps the last copy."""
    _, _, episodes, line_1 = four_episodes
    (_, v1, t1, _), (_, v2, t2, _), (_, v3, t3, _), (_, v4, t4, _) = episodes
    assert same(t1, line_1) and not same(v1, line_1)
    assert same(t2, v2) and not same(v2, v1)
    assert same(t3, v2) and not same(v3, v2)
    assert same(t4, v4) and not same(v4, v3)
