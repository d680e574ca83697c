"""``load_policy("orca", orca_params=...)`` and ``evaluate(policy_options={"orca_params":
...})``: the baseline's ORCA parameters chosen by the caller, reaching the policy, its
crowd and evaluate's worker processes; refused where they cannot apply."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.evaluation import POLICY_OPTIONS, evaluate
from agents.orca import BASELINE_MARGIN, ORCAPolicy
from agents.rollout import simulate
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.orca import ORCAParams
from crowdnav_gym.scenarios import Case

CONFIG = CrowdNavConfig(num_agents=2)
#: Two agents of radius 0.3 m at 1 m/s, 5 m apart head-on, starting at rest. With the
#: 0.1 m margin their combined radius is R = 0.8 m. Head-on, ORCA only slows them (the
#: half-plane's normal lies along their line), so agent 0's x-velocity each step is
#: min(1, v + u / 2), u from the cut-off circle: u = |p / tau - v_rel| - R / tau.
HEAD_ON = Case(
    start=[[-2.5, 0.0], [2.5, 0.0]],
    goal=[[2.5, 0.0], [-2.5, 0.0]],
    radius=[0.3, 0.3],
    v_pref=[1.0, 1.0],
)


def _x_of_agent_0(policy: agents.Policy) -> np.ndarray:
    ro = simulate(HEAD_ON, policy, CONFIG, np.random.default_rng(0))
    assert np.all(ro.trajectory.position[:, :, 1] == 0.0)  # head-on: no lateral move
    return ro.trajectory.position[:, 0, 0]


def test_a_one_second_horizon_lets_the_pair_run_at_full_speed_until_2_8_m_apart():
    """tau = 1 s: with v_rel = 2 m/s and the distance d > 2 m, u / 2 = (d - 2 - 0.8) / 2,
    so the bound 1 + u / 2 reaches full speed while d >= 2.8 m: d = 5 - 0.2 k at step k,
    full speed (0.1 m per step) for k = 0 ... 11, then 1 + (2.6 - 2.8) / 2 = 0.9 m/s."""
    policy = agents.load_policy(
        "orca", CONFIG, orca_params=ORCAParams(time_horizon=1.0, safety_margin=BASELINE_MARGIN)
    )
    x = _x_of_agent_0(policy)
    np.testing.assert_allclose(x[:13], -2.5 + 0.1 * np.arange(13), atol=1e-12)
    assert x[13] - x[12] == pytest.approx(0.09, abs=1e-12)


def test_the_default_five_second_horizon_slows_the_pair_from_its_first_step():
    """tau = 5 s, at rest: w = -p / tau = -1 m/s, u = |w| - R / tau = 1 - 0.16 = 0.84,
    so agent 0's speed is bounded by 0 + 0.84 / 2 = 0.42 m/s: 0.042 m in its first step.
    ``load_policy("orca")`` without orca_params is the same baseline, bit for bit."""
    five = agents.load_policy(
        "orca", CONFIG, orca_params=ORCAParams(time_horizon=5.0, safety_margin=BASELINE_MARGIN)
    )
    x = _x_of_agent_0(five)
    assert x[1] - x[0] == pytest.approx(0.042, abs=1e-12)
    np.testing.assert_array_equal(x, _x_of_agent_0(agents.load_policy("orca", CONFIG)))


def test_the_parameters_given_are_the_policys_and_its_crowds():
    params = ORCAParams(time_horizon=2.0, neighbor_dist=4.0, safety_margin=0.05)
    policy = agents.load_policy("orca", CONFIG, orca_params=params)
    assert isinstance(policy, ORCAPolicy)
    assert policy.params is params and policy.crowd.params is params
    assert agents.load_policy("orca", CONFIG).params == ORCAParams(safety_margin=BASELINE_MARGIN)


def test_evaluate_passes_the_parameters_to_its_worker_processes():
    """Two worker processes given ``orca_params`` by name give what one process gives
    with the policy object built from them, case by case; other parameters do not."""
    cases = scenarios.test_set(2, 2, seed=11, config=CONFIG, interacting=True)
    params = ORCAParams(time_horizon=0.5, safety_margin=BASELINE_MARGIN)
    by_name = evaluate(
        "orca", cases, CONFIG, processes=2, seed=3, policy_options={"orca_params": params}
    )
    by_object = evaluate(ORCAPolicy(CONFIG, params=params), cases, CONFIG, seed=3)
    assert by_name["cases"] == by_object["cases"]
    default = evaluate("orca", cases, CONFIG, seed=3)
    assert default["cases"] != by_name["cases"]


def test_orca_params_are_refused_for_a_value_policy_and_when_not_orca_params():
    params = ORCAParams(time_horizon=2.0)
    with pytest.raises(ValueError, match=r"load_policy\('cadrl'\): orca_params are ORCA's"):
        agents.load_policy("cadrl", CONFIG, orca_params=params)
    with pytest.raises(TypeError, match=r"orca_params: got dict .*allowed: None or a "):
        agents.load_policy("orca", CONFIG, orca_params={"time_horizon": 2.0})
    with pytest.raises(ValueError, match="orca_params are ORCA's parameters"):
        evaluate("sa-cadrl-none", [HEAD_ON], CONFIG, policy_options={"orca_params": params})


def test_evaluate_names_orca_params_among_the_options_it_takes():
    assert POLICY_OPTIONS == ("lookahead_reward", "norm_window", "orca_params")
    with pytest.raises(ValueError) as err:
        evaluate("orca", [HEAD_ON], CONFIG, policy_options={"time_horizon": 2.0})
    assert str(err.value) == (
        "evaluate: policy_options time_horizon; allowed: lookahead_reward, norm_window, orca_params"
    )
