"""Known answers for the SB3 side of Algorithm 1: ValueNetPolicy (its lookahead settings,
optimizer, target network and saved file) and the experience sets and n-step labels of
``agents.sb3.experience``. Each answer is worked out by hand from the README, the
docstrings or SB3's conventions, never read back from the code under test."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from agents.networks import CADRLValueNet, SymmetricValueNet
from agents.rollout import Rollout, simulate
from agents.sb3 import ValueNetPolicy, VLearning
from agents.sb3.experience import ExperienceSet, find_values
from agents.value_policy import CADRLPolicy, SACADRLPolicy
from crowdnav_gym import scenarios
from crowdnav_gym.actions import num_actions
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative
from crowdnav_gym.joint_state import DG, VPREF

# Two agents, one neighbour slot: joint states of 6 + 8 values, the V-learning tests' size.
CFG = CrowdNavConfig(num_agents=2, num_slots=1)
# Preferred speeds (m/s) that put an agent's horizon in the middle of its range, past its
# top and below its bottom.
SPEEDS = np.array([[1.0], [0.5], [5.0]])
# Settings where every lookahead field differs from its default, so that a field dropped
# or swapped on the way to the lookahead (or into the saved file) shows.
SETTINGS = {
    "horizon": 3.0,
    "horizon_distance": 2.5,
    "shortest_horizon": 1.0,
    "turn_cost": 0.5,
    "speed_cost": 0.25,
}
# With SETTINGS and dt = 0.1 s: 2.5 m at 1 m/s is 2.5 s; at 0.5 m/s 5 s, past the 3 s
# horizon; at 5 m/s 0.5 s, below the 1 s shortest horizon.
SETTINGS_HORIZONS = [2.5, 3.0, 1.0]


def policy_spaces(cfg: CrowdNavConfig = CFG) -> tuple[spaces.Box, spaces.Discrete]:
    """The env's joint-state Box and Discrete candidate set for ``cfg``."""
    box = spaces.Box(-np.inf, np.inf, (cfg.obs_dim,), dtype=np.float32)
    return box, spaces.Discrete(num_actions(cfg))


def make_policy(**kwargs: Any) -> ValueNetPolicy:
    return ValueNetPolicy(*policy_spaces(), config=CFG, **kwargs)


def horizons(policy: ValueNetPolicy) -> list[float]:
    """The lookahead time (s) of agents at SPEEDS, rounded off the float noise of whole
    norm intervals."""
    return np.round(policy.agent_policy.lookahead.horizons(SPEEDS).ravel(), 9).tolist()


# -- ValueNetPolicy: settings reach the lookahead -------------------------------------------
def test_a_new_policy_looks_2_m_ahead_within_1_5_to_4_s_and_pays_1_s_per_unit_of_change():
    """README: each agent looks ahead for the time it takes to travel 2 m at its
    preferred speed, within [1.5, 4] s; turning and speed change cost 1 s of travel per
    radian and per v_pref. At 1 m/s that is 2 s, at 0.5 m/s 4 s (not 4 m), at 5 m/s 1.5 s
    (not 0.4 s). The network is SA-CADRL's, trained with RMSprop as SB3's policies are."""
    policy = make_policy()
    assert horizons(policy) == [2.0, 4.0, 1.5]
    assert (policy.agent_policy.turn_cost, policy.agent_policy.speed_cost) == (1.0, 1.0)
    assert isinstance(policy.agent_policy, SACADRLPolicy)
    assert isinstance(policy.value_net, SymmetricValueNet)
    assert type(policy.optimizer) is torch.optim.RMSprop


def test_a_new_vlearning_model_gets_the_same_lookahead_as_the_readme():
    """VLearning fills in the lookahead's horizons itself; they are the README's too."""
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1)
    assert horizons(VLearning("ValueNetPolicy", env, init_cases=0).policy) == [2.0, 4.0, 1.5]


def test_an_unknown_network_is_refused_by_name_not_taken_for_cadrl():
    with pytest.raises(ValueError, match=r"network 'sacadrl'; allowed: symmetric \| cadrl"):
        make_policy(network="sacadrl")


def test_numpy_settings_are_kept_as_python_numbers():
    """The settings are saved with the policy: a numpy scalar there would need numpy's
    globals to unpickle (torch.load's weights_only refuses them)."""
    policy = make_policy(**{k: np.float32(v) for k, v in SETTINGS.items()})
    saved = policy._get_constructor_parameters()
    for key, value in SETTINGS.items():
        assert type(saved[key]) is float and saved[key] == value, key
    assert horizons(policy) == SETTINGS_HORIZONS


@pytest.mark.parametrize(
    ("network", "agent_class"), [("symmetric", SACADRLPolicy), ("cadrl", CADRLPolicy)]
)
def test_each_lookahead_setting_reaches_the_agents_policy(network: str, agent_class: type) -> None:
    policy = make_policy(network=network, **SETTINGS)
    assert isinstance(policy.agent_policy, agent_class)
    assert horizons(policy) == SETTINGS_HORIZONS
    assert (policy.agent_policy.turn_cost, policy.agent_policy.speed_cost) == (0.5, 0.25)


# -- ValueNetPolicy: the spaces it acts in ---------------------------------------------------
def test_an_action_space_of_another_size_is_refused():
    """The candidate set is the config's: 46 actions by default; a larger Discrete
    would let SB3 ask for actions the lookahead never scores."""
    box, act = policy_spaces()
    for n in (act.n - 1, act.n + 1):
        with pytest.raises(ValueError, match="needs the env's Discrete candidate set"):
            ValueNetPolicy(box, spaces.Discrete(n), config=CFG)


def test_an_observation_space_of_another_size_is_refused():
    """One neighbour slot: joint states of 6 + 8 = 14 values, not 22 (two slots)."""
    _, act = policy_spaces()
    other = spaces.Box(-np.inf, np.inf, (22,), dtype=np.float32)
    with pytest.raises(
        ValueError, match=r"\(22,\) does not match the config's joint state \(14,\)"
    ):
        ValueNetPolicy(other, act, config=CFG)


# -- ValueNetPolicy: optimizer and target network -------------------------------------------
def test_the_optimizer_starts_at_the_schedules_rate_at_progress_1():
    """SB3's schedules take the progress remaining, 1 at the start: a rate falling
    linearly from 0.01 starts at 0.01 (0 would be the end of training)."""
    policy = make_policy(lr_schedule=lambda progress: 0.01 * progress)
    assert policy.optimizer.param_groups[0]["lr"] == pytest.approx(0.01)


def test_without_a_schedule_the_rate_is_vlearnings_default():
    # A policy loaded alone (ValueNetPolicy.load) has no schedule: it gets VLearning's
    # default learning_rate of 1e-3.
    assert make_policy().optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)


def test_a_rate_given_as_a_number_is_refused_not_dropped_for_the_default():
    with pytest.raises(ValueError, match=r"lr_schedule 0.01; allowed: None \(rate 1e-3\) or"):
        make_policy(lr_schedule=0.01)


def test_optimizer_kwargs_reach_the_optimizer():
    policy = make_policy(optimizer_kwargs={"alpha": 0.9, "weight_decay": 0.01})
    group = policy.optimizer.param_groups[0]
    assert (group["alpha"], group["weight_decay"]) == (0.9, 0.01)


def test_the_target_network_takes_no_gradient():
    """V' is fixed between copies (Algorithm 1, line 16): no gradient may reach it, even
    through a loss that reads it."""
    policy = make_policy()
    assert not any(p.requires_grad for p in policy.value_net_target.parameters())
    assert all(p.requires_grad for p in policy.value_net.parameters())


def test_net_kwargs_are_copied_so_a_later_change_to_the_callers_dict_is_not_saved():
    given = {"hidden": [8]}
    policy = make_policy(net_kwargs=given)
    given["hidden"] = [99]
    assert policy.net_kwargs == {"hidden": [8]}
    assert policy._get_constructor_parameters()["net_kwargs"] == {"hidden": [8]}


# -- ValueNetPolicy: save and load -----------------------------------------------------------
@pytest.mark.parametrize("network", ["symmetric", "cadrl"])
def test_a_saved_policy_loads_with_its_settings_optimizer_and_weights(
    network: str, tmp_path: Path
) -> None:
    policy = make_policy(
        network=network,
        optimizer_class=torch.optim.Adam,
        optimizer_kwargs={"weight_decay": 0.01},
        net_kwargs={"hidden": [8]},
        **SETTINGS,
    )
    with torch.no_grad():
        for p in policy.value_net.parameters():
            p.fill_(0.125)  # not a fresh network's weights
    policy.save(str(tmp_path / "policy.pt"))
    loaded = ValueNetPolicy.load(str(tmp_path / "policy.pt"))
    assert horizons(loaded) == SETTINGS_HORIZONS
    assert (loaded.agent_policy.turn_cost, loaded.agent_policy.speed_cost) == (0.5, 0.25)
    assert type(loaded.optimizer) is torch.optim.Adam
    assert loaded.optimizer.param_groups[0]["weight_decay"] == 0.01
    net_class = SymmetricValueNet if network == "symmetric" else CADRLValueNet
    assert isinstance(loaded.value_net, net_class) and loaded.value_net.hidden == [8]
    assert all(torch.all(p == 0.125) for p in loaded.value_net.parameters())
    assert loaded.config == CFG


def test_loading_a_missing_policy_file_is_a_file_not_found_error(tmp_path: Path) -> None:
    # The docstring's ValueError is for a file that holds no policy; a missing one is
    # Python's own FileNotFoundError, as open() gives.
    with pytest.raises(FileNotFoundError):
        ValueNetPolicy.load(str(tmp_path / "none.pt"))


# -- ExperienceSet ---------------------------------------------------------------------------
def test_an_experience_set_of_no_room_is_refused():
    with pytest.raises(ValueError, match="capacity 0; allowed: >= 1"):
        ExperienceSet(0, 3)


def test_an_experience_set_of_one_keeps_the_newest_pair():
    e = ExperienceSet(1, 1)
    e.add(np.array([[1.0], [2.0], [3.0]]), np.array([10.0, 20.0, 30.0]))
    assert len(e) == 1 and e.values.tolist() == [30.0] and e.states.tolist() == [[3.0]]


def test_a_part_filled_set_samples_every_pair_it_holds_and_no_empty_slot():
    """Two pairs in room for 10: 400 draws with replacement miss one of them with
    probability 2 * 0.5^400, and never reach the 8 empty (all-zero) slots."""
    e = ExperienceSet(10, 1)
    e.add(np.array([[1.0], [2.0]]), np.array([1.0, 2.0]))
    s, v = e.sample(400, np.random.default_rng(0))
    assert set(v.tolist()) == {1.0, 2.0} and set(s[:, 0].tolist()) == {1.0, 2.0}


def test_pairs_are_kept_and_drawn_as_float32_whatever_they_came_as():
    """The network and its labels are float32; E holds up to experience_size pairs, and
    float64 would double its memory and the checkpoint's size."""
    e = ExperienceSet(4, 2)
    e.add(np.ones((3, 2), dtype=np.float64), np.ones(3, dtype=np.float64))
    s, v = e.sample(5, np.random.default_rng(0))
    assert s.dtype == np.float32 and v.dtype == np.float32


# -- findValues ------------------------------------------------------------------------------
def straight_run(time_limit: float | None = None) -> tuple[CrowdNavConfig, Rollout]:
    """One agent walking 5 m straight at 1 m/s: 50 steps of 0.1 s, d_g = 5 - 0.1 k at
    step k, arriving in the 50th (within the 0.1 m tolerance)."""
    cfg = CrowdNavConfig(num_agents=1, num_slots=1)
    if time_limit is not None:
        cfg = cfg.replace(time_limit=time_limit)
    case = scenarios.Case([[0.0, 0.0]], [[5.0, 0.0]], [0.3], [1.0])
    return cfg, simulate(case, NonCooperative(), cfg, record_states=True)


def test_n_step_labels_bootstrap_from_the_state_n_steps_on():
    """y_t = d^n V'(s_{t+n}) where no reward falls in the n steps (d = 0.9^0.1): with
    V' = d_g, s_{t+10} has d_g = 5 - 0.1 (t + 10), so y_0 = d^10 * 4.0 and y_39 =
    d^10 * 0.1; from t = 40 on the run ends within n steps: y_t = d^(49 - t)."""
    cfg, ro = straight_run()
    _, v, _ = find_values(ro, cfg, 0.9, lambda x: x[:, DG], n_step=10)
    d = 0.9**0.1
    t = np.arange(40)
    np.testing.assert_allclose(v[:40], d**10 * (5.0 - 0.1 * (t + 10)), rtol=0, atol=1e-5)
    np.testing.assert_allclose(v[40:], d ** np.arange(9, -1, -1), rtol=0, atol=1e-6)


def test_labels_and_states_are_float32_as_documented():
    """find_values returns float32 states and values (its docstring), whatever the
    bootstrap's dtype: E and the network take float32."""
    cfg, ro = straight_run(time_limit=1.0)
    s, v, bad = find_values(ro, cfg, 0.9, lambda x: np.full(len(x), 0.5, dtype=np.float64))
    assert s.dtype == np.float32 and v.dtype == np.float32 and bad.dtype == bool


def test_n_step_labels_discount_each_agent_at_its_own_preferred_speed():
    """Two agents 5 m apart: 2.05 m at 1 m/s (arrives in step 20) and 3.07 m at 0.5 m/s
    (in step 60), no reward before arrival. With V' = 0.25 and n = 10 each label is
    d_i^10 * 0.25 until the run ends within n steps, then d_i^(L_i - 1 - t), with
    d_i = 0.9^(0.1 v_pref_i): 0.9 and 0.9^0.5 for the ten steps."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    case = scenarios.Case(
        [[0.0, 0.0], [0.0, 5.0]], [[2.05, 0.0], [3.07, 5.0]], [0.3, 0.3], [1.0, 0.5]
    )
    ro = simulate(case, NonCooperative(), cfg, record_states=True)
    s, v, _ = find_values(ro, cfg, 0.9, lambda x: np.full(len(x), 0.25), n_step=10)
    fast = s[:, VPREF] == 1.0
    d0, d1 = 0.9**0.1, 0.9**0.05
    want0 = np.append(np.full(10, d0**10 * 0.25), d0 ** np.arange(9, -1, -1))
    want1 = np.append(np.full(50, d1**10 * 0.25), d1 ** np.arange(9, -1, -1))
    np.testing.assert_allclose(v[fast], want0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v[~fast], want1, rtol=0, atol=1e-6)


def test_r_norm_reads_the_agents_own_block_of_the_state_reached_from_the_first_step():
    """Overtaking (eq. 7, right-handed: 0 < p~x < 3, 0 < p~y < 1, |phi~ - psi| < pi/4,
    |v| > |v~|): agent 0 at 1 m/s comes up behind agent 1 at 0.5 m/s, 2 m ahead and
    0.9 m to its left (a 0.3 m gap: no proximity penalty). Both start at rest; in the
    state reached by step k p~x = 2 - 0.05 k and agent 0 is the faster, so steps 1 .. 39
    reach a state in S_ovtk and rewards 0 .. 38 are q_n dt / 0.5 s = -0.01. Judged on
    the state left instead, reward 0 would see agent 0 standing, not overtaking."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, norm="right", norm_penalty=-0.05)
    case = scenarios.Case(
        [[0.0, 0.0], [2.0, 0.9]], [[10.05, 0.0], [7.05, 0.9]], [0.3, 0.3], [1.0, 0.5]
    )
    ro = simulate(case, NonCooperative(), cfg, record_states=True)
    _, v, _ = find_values(ro, cfg, 0.9, lambda x: np.zeros(len(x)))
    y = v.reshape(-1, 2)[:, 0]  # both walk 100 steps: agent 0's labels
    r = y[:-1] - 0.9**0.1 * y[1:]  # its rewards, read back
    assert np.flatnonzero(np.abs(r) > 1e-4).tolist() == list(range(39))
    np.testing.assert_allclose(r[:39], -0.01, rtol=0, atol=1e-5)


# -- ValueNetPolicy.load of files that hold no ValueNetPolicy (regression) -----------------
def another_policys_file(tmp_path: Path) -> Path:
    """PPO's own policy saved with SB3's BasePolicy.save: a torch file of the same
    layout ("data", "state_dict") whose data are another policy's arguments."""
    from stable_baselines3 import PPO

    path = tmp_path / "ppo_policy.pt"
    PPO("MlpPolicy", gym.make("CartPole-v1"), device="cpu").policy.save(str(path))
    return path


def truncated_policy_file(tmp_path: Path) -> Path:
    """A saved ValueNetPolicy whose state dict lost one tensor."""
    path = tmp_path / "policy.pt"
    make_policy().save(str(path))
    saved = torch.load(path, weights_only=False)
    saved["state_dict"].pop(next(iter(saved["state_dict"])))
    torch.save(saved, path)
    return path


def list_data_file(tmp_path: Path) -> Path:
    path = tmp_path / "odd.pt"
    torch.save({"data": [1, 2], "state_dict": {}}, path)
    return path


@pytest.mark.parametrize("make_file", [another_policys_file, truncated_policy_file, list_data_file])
def test_a_file_that_holds_no_value_net_policy_is_refused_naming_it(
    make_file: Callable[[Path], Path], tmp_path: Path
) -> None:
    """load's docstring: ValueError naming the file when it holds no saved policy. These
    ended in a TypeError from the constructor (PPO's arguments), torch's RuntimeError of
    load_state_dict or Python's "not a mapping", none of them naming the file."""
    path = make_file(tmp_path)
    with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: not a saved ValueNetPolicy"):
        ValueNetPolicy.load(str(path))


# -- the experience sets across a save and a load with another experience_size -------------
def _saved_with_a_full_set(tmp_path: Path) -> tuple[Path, gym.Env]:
    """A model whose E (room for 5) took pairs valued 1 ... 7, saved: E holds 6, 7, 3, 4,
    5 in its slots and replaces slot 2 next, so the pairs oldest first are 3 ... 7."""
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1)
    model = VLearning("ValueNetPolicy", env, init_cases=0, experience_size=5)
    dim = model.experience.states.shape[1]
    values = np.arange(1.0, 8.0)
    model.experience.add(np.repeat(values[:, None], dim, axis=1), values)
    assert model.experience.values.tolist() == [6.0, 7.0, 3.0, 4.0, 5.0]
    path = tmp_path / "model.zip"
    model.save(path)
    return path, env


def test_a_full_set_loaded_into_less_room_keeps_its_newest_pairs(tmp_path: Path) -> None:
    """Room for 3: the newest three, 5, 6 and 7, added oldest first (3 ... 7 into 3
    slots: 6 and 7 land in slots 0 and 1), so that 5 is the next to go, as it would
    have been."""
    path, env = _saved_with_a_full_set(tmp_path)
    loaded = VLearning.load(path, env=env, experience_size=3)
    e = loaded.experience
    assert (e.capacity, len(e)) == (3, 3)
    assert e.values.tolist() == [6.0, 7.0, 5.0] and e.states[:, 0].tolist() == [6.0, 7.0, 5.0]
    e.add(np.full((1, e.states.shape[1]), 8.0), np.array([8.0]))
    assert e.values.tolist() == [6.0, 7.0, 8.0]


def test_a_full_set_loaded_into_more_room_lies_oldest_first(tmp_path: Path) -> None:
    """Room for 10: 3 ... 7 in slots 0-4, and the next pair goes to slot 5."""
    path, env = _saved_with_a_full_set(tmp_path)
    e = VLearning.load(path, env=env, experience_size=10).experience
    assert (e.capacity, len(e)) == (10, 5)
    assert e.values[:5].tolist() == [3.0, 4.0, 5.0, 6.0, 7.0]
    e.add(np.full((1, e.states.shape[1]), 8.0), np.array([8.0]))
    assert e.values[:6].tolist() == [3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
